"""The canonical drive log: one MCAP file per run.

Layout (format version 2)
-------------------------
A drive log is a sequence of *frames*. Frame ``k`` is written as:

- one ``foxglove.CompressedImage`` (protobuf) per camera on ``/camera/<name>/image/compressed``,
  with ``log_time`` = that camera's capture time,
- one ``drivelog.Control`` (JSON) on ``/control``, with ``log_time`` = the frame time (the first
  camera's capture time) and the control sample in force at that time (zero-order hold); the
  ``/control`` channel's metadata repeats the steering calibration (``steering_calibration``,
  JSON) at the front of the file, so a drive log cut short still says how to read its steering,

and every message of frame ``k`` carries MCAP ``sequence = k``, so readers group a frame without
guessing from timestamps. Frame indexes run 0..N-1 without holes; a frame the recorder dropped shows
as a time gap, not as a missing index. Timestamps are int64 nanoseconds.

The control table (new in version 2): every frame's control sample again, as one MCAP attachment
named ``drivelog.controls`` (media type ``application/x-npy``: a NumPy ``.npy`` array of
`CONTROL_TABLE_DTYPE`, one row per frame in frame order), written when the drive log is finished
(the mcap writer keeps the open chunk until its summary, so the table lies before the last chunk;
the summary's attachment index points at it; log time = the first frame's, create time 0).
The ``/control`` messages share the chunks with the images (so a viewer plays them together and a
drive log cut short still holds its steering); the table lets a reader of the steering alone (label,
plot, teach, repeat) read a few bytes a frame instead of every chunk: `DriveLogReader.controls`
reads it where it is present and the ``/control`` messages otherwise (version 1, which has no table,
stays readable).

Cameras: ``cameras`` in the metadata lists the cameras in channel order. Stereo is
``["left", "right"]``; a mono recording has one camera (any name, usually ``"center"``), and later
stages build 3 instead of 6 image channels. Where the intrinsics are known, a
``foxglove.CameraCalibration`` is written once per camera on ``/camera/<name>/calibration``.

The metadata record named ``drivelog`` (MCAP metadata is ``str -> str``; structured values are JSON)
holds everything a later stage needs to trust the file; see `DriveLogMeta`.

Chunk compression: none by default. JPEG payloads do not compress (zstd gave 0.99x the payload at
222 MB/s, lz4 533 MB/s, none 816 MB/s on 3,000 stereo 672x376 frames with the mcap Writer), and the
control messages are a fraction of a percent of the file. Paying zstd on image chunks would cost
3.7x the write time for 1 % of disk. ``lz4``/``zstd`` stay available as a writer option.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Final

from drivelog.errors import ContractError, FormatVersionError

if TYPE_CHECKING:
    from collections.abc import Mapping

    import numpy as np
    import numpy.typing as npt

DRIVE_LOG_FORMAT_VERSION: Final = 2
# Versions this drivelog reads: 1 has no control table (its controls come from /control).
READABLE_DRIVE_LOG_VERSIONS: Final = (1, 2)
METADATA_NAME: Final = "drivelog"
MCAP_PROFILE: Final = ""  # no ROS profile: the messages are protobuf and JSON

CONTROL_TOPIC: Final = "/control"
CONTROL_TABLE_ATTACHMENT: Final = "drivelog.controls"  # format version 2
CONTROL_TABLE_MEDIA_TYPE: Final = "application/x-npy"
# One row per frame, little-endian (the .npy header names it).
CONTROL_TABLE_DTYPE: Final = (
    ("frame_index", "<i8"),
    ("log_time_ns", "<i8"),
    ("steering_raw", "<f8"),
    ("steering_norm", "<f8"),
    ("throttle", "<f8"),
    ("control_time_ns", "<i8"),
)
CONTROL_SCHEMA_NAME: Final = "drivelog.Control"
IMAGE_SCHEMA_NAME: Final = "foxglove.CompressedImage"
CALIBRATION_SCHEMA_NAME: Final = "foxglove.CameraCalibration"

STEREO_CAMERAS: Final = ("left", "right")
DEFAULT_CHUNK_SIZE_BYTES: Final = 4 * 1024 * 1024
DEFAULT_CHUNK_COMPRESSION: Final = "none"
CHUNK_COMPRESSIONS: Final = ("none", "lz4", "zstd")
DEFAULT_JPEG_QUALITY: Final = 90

STEERING_NORM_LIMIT: Final = 100.0
_COMPACT_JSON: Final = json.JSONEncoder(separators=(",", ":"))

# The JSON schema of the control message. Field names carry their units.
CONTROL_JSON_SCHEMA: Final[dict[str, Any]] = {
    "title": CONTROL_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "frame_index": {"type": "integer", "description": "index of the frame in this drive log"},
        "steering_raw": {"type": "number", "description": "steering as recorded, raw units"},
        "steering_norm": {
            "type": "number",
            "description": "steering normalised to -100 (full left) .. +100 (full right)",
        },
        "throttle": {"type": "number", "description": "throttle as recorded (usually -1..1)"},
        "control_time_ns": {
            "type": "integer",
            "description": "log time of the control sample held for this frame (zero-order hold)",
        },
    },
    "required": ["frame_index", "steering_raw", "steering_norm", "throttle"],
}


def image_topic(camera: str) -> str:
    """The topic of one camera's images."""
    return f"/camera/{camera}/image/compressed"


def calibration_topic(camera: str) -> str:
    """The topic of one camera's calibration."""
    return f"/camera/{camera}/calibration"


def camera_frame_id(camera: str) -> str:
    """The coordinate frame name of one camera (Foxglove's ``frame_id``)."""
    return f"camera_{camera}"


@dataclass(frozen=True, slots=True)
class SteeringCalibration:
    """Raw steering values at full left, centre and full right (any units, either orientation).

    Normalisation (docs/spec.md §2) is piecewise linear through these three points onto
    -100 (full left) .. 0 .. +100 (full right), clipped to [-100, 100].
    """

    raw_left: float
    raw_center: float
    raw_right: float

    def __post_init__(self) -> None:
        values = (self.raw_left, self.raw_center, self.raw_right)
        if not all(math.isfinite(v) for v in values):
            raise ContractError(f"steering calibration {values} has a non-finite value")
        low, high = sorted((self.raw_left, self.raw_right))
        if not low < self.raw_center < high:
            raise ContractError(
                f"steering calibration raw_left={self.raw_left}, raw_center={self.raw_center}, "
                f"raw_right={self.raw_right}: the centre must lie strictly between left and right"
            )

    def normalise(self, raw: npt.ArrayLike) -> np.ndarray:
        """Map raw steering onto -100..+100 (+ = right)."""
        import numpy as np

        values = np.asarray(raw, dtype=np.float64)
        if self.raw_left < self.raw_right:
            xs = [self.raw_left, self.raw_center, self.raw_right]
            ys = [-STEERING_NORM_LIMIT, 0.0, STEERING_NORM_LIMIT]
        else:
            xs = [self.raw_right, self.raw_center, self.raw_left]
            ys = [STEERING_NORM_LIMIT, 0.0, -STEERING_NORM_LIMIT]
        # asarray: np.interp gives a numpy scalar for a scalar, which cannot take the NaN mask
        out: np.ndarray = np.asarray(np.interp(values, xs, ys), dtype=np.float64)
        out[~np.isfinite(values)] = np.nan
        return out

    def to_dict(self) -> dict[str, float]:
        return {
            "raw_left": self.raw_left,
            "raw_center": self.raw_center,
            "raw_right": self.raw_right,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SteeringCalibration:
        try:
            return cls(float(data["raw_left"]), float(data["raw_center"]), float(data["raw_right"]))
        except (KeyError, TypeError, ValueError) as err:
            raise ContractError(
                f"steering calibration {dict(data)!r} needs numbers raw_left, raw_center, raw_right"
            ) from err


# Donkey Car and most joystick drivers already record -1..1 (+ = right).
UNIT_CALIBRATION: Final = SteeringCalibration(-1.0, 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Pinhole intrinsics of one camera, in pixels (written as foxglove.CameraCalibration)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = "plumb_bob"
    distortion: tuple[float, ...] = ()
    baseline_m: float = 0.0  # the right camera's offset from the left (stereo), metres

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["distortion"] = list(self.distortion)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CameraModel:
        values = dict(data)
        values["distortion"] = tuple(values.get("distortion", ()))
        return cls(**values)


@dataclass(frozen=True, slots=True)
class SyncStats:
    """What synchronisation kept and lost (docs/spec.md §1). Counts are frames or messages."""

    images_in: dict[str, int] = field(default_factory=dict)  # per camera, as read from the source
    frames_out: int = 0
    unmatched: dict[str, int] = field(
        default_factory=dict
    )  # images with no partner within tolerance
    corrupt_images: int = 0  # undecodable images skipped
    frames_without_control: int = 0  # frames before the first control sample (dropped)
    control_samples: int = 0
    dropped_frames: int = 0  # frames missing in time gaps longer than 1.5 frame periods
    gaps: int = 0  # number of such gaps
    tolerance_ns: int = 0
    max_stereo_offset_ns: int = 0
    median_stereo_offset_ns: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SyncStats:
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})


@dataclass(frozen=True, slots=True)
class GroundTruthSection:
    """A section as the simulator drove it: direction and frame range [start, stop)."""

    direction: str
    start: int
    stop: int


@dataclass(frozen=True, slots=True)
class DriveLogMeta:
    """The ``drivelog`` metadata record of a drive log.

    ``extra`` carries the producing stage's frozen config (ingest mapping, simulator world and
    seed), so every file says how it was made.
    """

    course_id: str
    run_id: str
    fps: float
    cameras: tuple[str, ...]
    steering_calibration: SteeringCalibration
    source_file: str
    source_format: str
    vehicle: str = "unknown"
    environment: str = "unknown"
    image_width: int = 0
    image_height: int = 0
    frame_count: int = 0
    sync: SyncStats = field(default_factory=SyncStats)
    camera_models: dict[str, CameraModel] = field(default_factory=dict)
    ground_truth: tuple[GroundTruthSection, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)
    format_version: int = DRIVE_LOG_FORMAT_VERSION
    drivelog_version: str = ""

    @property
    def is_stereo(self) -> bool:
        return tuple(self.cameras[:2]) == STEREO_CAMERAS

    def to_record(self) -> dict[str, str]:
        """The MCAP metadata record (str -> str)."""

        def dump(value: Any) -> str:
            return json.dumps(value, sort_keys=True, separators=(",", ":"))

        return {
            "format_version": str(self.format_version),
            "drivelog_version": self.drivelog_version,
            "course_id": self.course_id,
            "run_id": self.run_id,
            "vehicle": self.vehicle,
            "environment": self.environment,
            "fps": repr(float(self.fps)),
            "cameras": dump(list(self.cameras)),
            "image_width": str(self.image_width),
            "image_height": str(self.image_height),
            "frame_count": str(self.frame_count),
            "steering_calibration": dump(self.steering_calibration.to_dict()),
            "source_file": self.source_file,
            "source_format": self.source_format,
            "sync": dump(self.sync.to_dict()),
            "camera_models": dump({k: v.to_dict() for k, v in self.camera_models.items()}),
            "ground_truth": dump([asdict(s) for s in self.ground_truth]),
            "extra": dump(self.extra),
        }

    @classmethod
    def from_record(cls, record: Mapping[str, str], *, path: object) -> DriveLogMeta:
        """Parse and check a metadata record; errors name ``path``."""
        version_text = record.get("format_version")
        if version_text is None:
            raise ContractError(
                f"{path}: the drivelog metadata record has no format_version; "
                "this is not a drive log written by drivelog (run `drivelog ingest` on it)"
            )
        try:
            version = int(version_text)
        except ValueError as err:
            raise ContractError(f"{path}: format_version {version_text!r} is not a number") from err
        if version not in READABLE_DRIVE_LOG_VERSIONS:
            raise FormatVersionError(
                path,
                "drive log",
                version,
                " or ".join(map(str, READABLE_DRIVE_LOG_VERSIONS)),
                "re-ingest the original recording with this drivelog (`drivelog ingest`)",
            )
        required = ("course_id", "run_id", "fps", "cameras", "steering_calibration")
        missing = [key for key in required if key not in record]
        if missing:
            raise ContractError(
                f"{path}: the drivelog metadata record lacks {', '.join(missing)}; "
                "re-ingest the recording with `drivelog ingest`"
            )
        try:
            return cls(
                course_id=record["course_id"],
                run_id=record["run_id"],
                fps=float(record["fps"]),
                cameras=tuple(json.loads(record["cameras"])),
                steering_calibration=SteeringCalibration.from_dict(
                    json.loads(record["steering_calibration"])
                ),
                source_file=record.get("source_file", ""),
                source_format=record.get("source_format", ""),
                vehicle=record.get("vehicle", "unknown"),
                environment=record.get("environment", "unknown"),
                image_width=int(record.get("image_width", "0")),
                image_height=int(record.get("image_height", "0")),
                frame_count=int(record.get("frame_count", "0")),
                sync=SyncStats.from_dict(json.loads(record.get("sync", "{}"))),
                camera_models={
                    k: CameraModel.from_dict(v)
                    for k, v in json.loads(record.get("camera_models", "{}")).items()
                },
                ground_truth=tuple(
                    GroundTruthSection(**s) for s in json.loads(record.get("ground_truth", "[]"))
                ),
                extra=json.loads(record.get("extra", "{}")),
                format_version=version,
                drivelog_version=record.get("drivelog_version", ""),
            )
        except (ValueError, TypeError, KeyError) as err:
            raise ContractError(
                f"{path}: the drivelog metadata record is malformed ({err})"
            ) from err


@dataclass(frozen=True, slots=True)
class Control:
    """One frame's control sample, as written on ``/control``."""

    frame_index: int
    steering_raw: float
    steering_norm: float
    throttle: float
    control_time_ns: int

    def to_json_bytes(self) -> bytes:
        # one shared encoder: json.dumps with separators builds a new one per call (~10 us)
        return _COMPACT_JSON.encode(
            {
                "frame_index": self.frame_index,
                "steering_raw": self.steering_raw,
                "steering_norm": self.steering_norm,
                "throttle": self.throttle,
                "control_time_ns": self.control_time_ns,
            }
        ).encode()


# A step between two frames longer than this many frame periods is a gap (ingest's
# sync counts them, `drivelog info` and `drivelog doctor` report them).
GAP_OF_PERIOD: Final = 1.5
