"""The ingest stage's configuration: one frozen dataclass, flags map onto its fields one to one.

`IngestConfig.to_dict` is written into every drive log's metadata (``extra["ingest_config"]``) and
into the per-source receipt; `IngestConfig.from_dict` reads a TOML table back and refuses keys it
does not know (so a typo never silently falls back to a default).

The mapping (which topic/field is which) can also come from a small TOML file, see
``examples/mapping.toml``; `load_mapping_file` reads it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from drivelog.config_dict import check_keys, field_names
from drivelog.contracts.drive_log import (
    CHUNK_COMPRESSIONS,
    DEFAULT_JPEG_QUALITY,
    SteeringCalibration,
)
from drivelog.errors import ContractError, IngestError

FORMATS: Final = (
    "auto",
    "mcap",
    "rosbag1",
    "rosbag2",
    "donkey-v1",
    "donkey-v2",
    "udacity",
    "hdf5",
)
JPEG_CHECKS: Final = ("structure", "decode", "none")
TIME_SOURCES: Final = ("header", "log")
DEFAULT_REORDER_WINDOW_S: Final = 1.0


@dataclass(frozen=True, slots=True)
class TopicMapping:
    """Which stream of a source is which. Empty = auto-detect where unambiguous.

    The names mean what the source calls its streams: a topic for MCAP and ROS bags, a record key
    for Donkey tubs (``user/angle``), a dataset path for HDF5 (``/steering``), a column for Udacity
    logs (``center``). ``*_field`` is a dotted path inside a message (``data``,
    ``drive.steering_angle``); empty = the message's only number, or its one field whose name says
    steering/throttle.

    ``cameras`` chooses the drive log's eyes, each by a camera role (``left``, ``right``,
    ``center``: as mapped above or auto-detected) or by a stream name: one name makes a mono drive
    log (its camera is ``center``), two a stereo one (``left``, ``right``, in that order), three
    adds the third as ``center``. Empty = every camera auto-detection finds (today's default).
    """

    left: str = ""
    right: str = ""
    center: str = ""  # the one camera of a mono recording, or a third camera
    steering: str = ""
    steering_field: str = ""
    throttle: str = ""
    throttle_field: str = ""
    time: str = ""  # a time field/dataset for table-like sources (Donkey, HDF5)
    cameras: tuple[str, ...] = ()  # the drive log's eyes by role or stream name; () = all found

    def __post_init__(self) -> None:
        check_camera_choice(self.cameras, where="cameras")

    def to_dict(self) -> dict[str, Any]:
        """Every name; ``cameras`` only when chosen (a list), so drive logs ingested with the
        default keep the metadata and receipts they always had."""
        data: dict[str, Any] = dataclasses.asdict(self)
        if self.cameras:
            data["cameras"] = list(self.cameras)
        else:
            del data["cameras"]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, where: str = "mapping") -> TopicMapping:
        check_keys(data, field_names(cls), where, error=IngestError)
        values = dict(data)
        cameras = values.pop("cameras", ())
        bad = [k for k, v in values.items() if not isinstance(v, str)]
        if bad:
            raise IngestError(f"{where}: {', '.join(bad)} must be strings (topic or field names)")
        if isinstance(cameras, str):
            chosen = parse_cameras(cameras, where=f"{where}.cameras")
        elif isinstance(cameras, list | tuple) and all(isinstance(c, str) for c in cameras):
            chosen = tuple(cameras)
        else:
            raise IngestError(
                f"{where}.cameras = {cameras!r} must be a list of camera names, e.g. "
                '["center"] (mono) or ["left", "right"] (stereo)'
            )
        check_camera_choice(chosen, where=f"{where}.cameras")
        return cls(**values, cameras=chosen)

    def merged(self, override: TopicMapping) -> TopicMapping:
        """This mapping with every non-empty field of ``override`` taking precedence."""
        changes = {
            k: getattr(override, k) for k in self.__dataclass_fields__ if getattr(override, k)
        }
        return dataclasses.replace(self, **changes)


MAX_CAMERAS: Final = 3


def parse_cameras(text: str, *, where: str = "--cameras") -> tuple[str, ...]:
    """``"left,right"`` -> ``("left", "right")``; blanks around names are dropped."""
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if text.strip() and not names:
        raise IngestError(f"{where} {text!r}: give camera names, e.g. center or left,right")
    check_camera_choice(names, where=where)
    return names


def check_camera_choice(names: tuple[str, ...], *, where: str) -> None:
    """One to three distinct, non-empty names (or none: every camera found)."""
    if any(not n.strip() or n != n.strip() for n in names):
        raise IngestError(
            f"{where} {list(names)!r}: a camera name is empty or has blanks around it"
        )
    if len(names) > MAX_CAMERAS:
        raise IngestError(
            f"{where} {list(names)!r}: at most {MAX_CAMERAS} cameras (one = mono, two = stereo "
            "left,right, three = left,right and a centre camera)"
        )
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise IngestError(f"{where} {list(names)!r}: {', '.join(repeated)} named twice")


@dataclass(frozen=True, slots=True)
class IngestConfig:
    """How `drivelog ingest` turns a recording into drive logs. Defaults in brackets.

    - ``format``: source format, or ``auto`` to detect it from the file or folder [auto].
    - ``mapping``: which topic/field is left, right, steering, throttle, and which cameras the
      drive log keeps (``mapping.cameras``: mono or stereo) [auto-detect, every camera].
    - ``calibration``: raw steering at full left, centre, full right; None = the format's default
      (Donkey, Udacity: -1..1) or -1..1 with a warning [None].
    - ``course`` / ``run``: ids; empty = the source's parent folder / own name [""].
    - ``vehicle`` / ``environment``: free text stored in the metadata ["unknown"].
    - ``fps``: nominal frame rate; 0 = estimated from the left camera's timestamps [0].
    - ``stereo_tolerance_ms``: the most a right image may be off its left; 0 = half a frame [0].
    - ``split_gap_s``: split a source into runs at time gaps longer than this; 0 = never [0].
    - ``drop_center``: drop a third (centre) camera instead of keeping it; the same as
      ``mapping.cameras = ["left", "right"]``, which says it for every source [False].
    - ``jpeg_quality``: quality for encoding raw frames (JPEG frames pass through) [90].
    - ``jpeg_check``: ``structure`` (markers and size, ~1 us), ``decode`` (full decode,
      ~1 ms a frame), ``none`` [structure].
    - ``time_source``: ``header`` (capture stamp in the message, else the log time) or ``log``.
    - ``reorder_window_s``: how far out of time order samples may arrive [1.0].
    - ``chunk_compression``: MCAP chunk compression of the output [none].
    """

    format: str = "auto"
    mapping: TopicMapping = field(default_factory=TopicMapping)
    calibration: SteeringCalibration | None = None
    course: str = ""
    run: str = ""
    vehicle: str = "unknown"
    environment: str = "unknown"
    fps: float = 0.0
    stereo_tolerance_ms: float = 0.0
    split_gap_s: float = 0.0
    drop_center: bool = False
    jpeg_quality: int = DEFAULT_JPEG_QUALITY
    jpeg_check: str = "structure"
    time_source: str = "header"
    reorder_window_s: float = DEFAULT_REORDER_WINDOW_S
    chunk_compression: str = "none"

    def __post_init__(self) -> None:
        def fail(message: str) -> None:
            raise IngestError(f"ingest config: {message}")

        if self.format not in FORMATS:
            fail(f"format {self.format!r} is not one of {', '.join(FORMATS)}")
        if self.jpeg_check not in JPEG_CHECKS:
            fail(f"jpeg_check {self.jpeg_check!r} is not one of {', '.join(JPEG_CHECKS)}")
        if self.time_source not in TIME_SOURCES:
            fail(f"time_source {self.time_source!r} is not one of {', '.join(TIME_SOURCES)}")
        if self.chunk_compression not in CHUNK_COMPRESSIONS:
            fail(
                f"chunk_compression {self.chunk_compression!r} is not one of "
                f"{', '.join(CHUNK_COMPRESSIONS)}"
            )
        if not 1 <= self.jpeg_quality <= 100:
            fail(f"jpeg_quality {self.jpeg_quality} must lie in 1..100")
        for name in ("fps", "stereo_tolerance_ms", "split_gap_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                fail(f"{name} {value} must be a finite number >= 0 (0 = automatic/off)")
        if not math.isfinite(self.reorder_window_s) or self.reorder_window_s <= 0:
            fail(f"reorder_window_s {self.reorder_window_s} must be > 0")
        if self.drop_center and self.mapping.cameras:
            fail(
                f"drop_center and cameras {list(self.mapping.cameras)} both choose the cameras; "
                "give only cameras (left,right drops the centre camera)"
            )

    @property
    def period_ns(self) -> int | None:
        return round(1e9 / self.fps) if self.fps > 0 else None

    @property
    def tolerance_ns(self) -> int | None:
        return round(self.stereo_tolerance_ms * 1e6) if self.stereo_tolerance_ms > 0 else None

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, TopicMapping | SteeringCalibration):
                data[name] = value.to_dict()
            elif value is not None:
                data[name] = value
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, where: str = "ingest") -> IngestConfig:
        """Build from a TOML/JSON table; unknown keys and wrong types are errors naming them."""
        check_keys(data, field_names(cls), where, error=IngestError)
        values = dict(data)
        if "mapping" in values:
            if not isinstance(values["mapping"], dict):
                raise IngestError(f"{where}.mapping must be a table of topic/field names")
            values["mapping"] = TopicMapping.from_dict(values["mapping"], where=f"{where}.mapping")
        if values.get("calibration") is not None:
            values["calibration"] = calibration_from_dict(
                values["calibration"], where=f"{where}.calibration"
            )
        kinds: dict[str, tuple[type, ...]] = {
            "format": (str,),
            "course": (str,),
            "run": (str,),
            "vehicle": (str,),
            "environment": (str,),
            "jpeg_check": (str,),
            "time_source": (str,),
            "chunk_compression": (str,),
            "fps": (int, float),
            "stereo_tolerance_ms": (int, float),
            "split_gap_s": (int, float),
            "reorder_window_s": (int, float),
            "jpeg_quality": (int,),
            "drop_center": (bool,),
        }
        for key, types in kinds.items():
            if key not in values:
                continue
            value = values[key]
            wrong_bool = isinstance(value, bool) and bool not in types
            if wrong_bool or not isinstance(value, types):
                expected = " or ".join(t.__name__ for t in types)
                raise IngestError(f"{where}.{key} = {value!r} must be {expected}")
            if float in types and isinstance(value, int | float):
                values[key] = float(value)
        return cls(**values)


def calibration_from_dict(data: Any, *, where: str) -> SteeringCalibration:
    if not isinstance(data, dict):
        raise IngestError(f"{where} must be a table with raw_left, raw_center, raw_right")
    check_keys(data, ("raw_left", "raw_center", "raw_right"), where, error=IngestError)
    try:
        return SteeringCalibration.from_dict(data)
    except ContractError as err:
        raise IngestError(f"{where}: {err}") from err


def parse_calibration(text: str) -> SteeringCalibration:
    """``"LEFT,CENTER,RIGHT"`` (raw steering at full left, centre, full right)."""
    parts = [p.strip() for p in text.split(",")]
    expected = (
        f"--calibration {text!r}: expected three numbers LEFT,CENTER,RIGHT "
        "(raw steering at full left, centre, full right), e.g. 1000,1500,2000"
    )
    if len(parts) != 3:
        raise IngestError(expected)
    try:
        left, center, right = (float(p) for p in parts)
    except ValueError as err:
        raise IngestError(expected) from err
    try:
        return SteeringCalibration(left, center, right)
    except ContractError as err:
        raise IngestError(f"--calibration {text!r}: {err}") from err


@dataclass(frozen=True, slots=True)
class MappingFile:
    """What a mapping TOML file holds: the mapping and, optionally, the calibration."""

    mapping: TopicMapping
    calibration: SteeringCalibration | None


def load_mapping_file(path: Path) -> MappingFile:
    """Read a mapping TOML file (see ``examples/mapping.toml``)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise IngestError(
            f"{path}: cannot read the mapping file ({err.strerror}); give the path of a TOML "
            "mapping file (start from examples/mapping.toml)"
        ) from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise IngestError(f"{path}: not valid TOML ({err})") from err
    calibration_data = data.pop("calibration", None)
    mapping = TopicMapping.from_dict(data, where=str(path))
    calibration = (
        None
        if calibration_data is None
        else calibration_from_dict(calibration_data, where=f"{path} [calibration]")
    )
    return MappingFile(mapping, calibration)
