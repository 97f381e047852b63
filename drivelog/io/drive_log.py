"""Write and read canonical drive logs (see `drivelog.contracts.drive_log` for the layout)."""

from __future__ import annotations

import dataclasses
import json
import struct
from dataclasses import dataclass
from math import isfinite
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Final, Self

import numpy as np

from drivelog import __version__
from drivelog.contracts.drive_log import (
    CALIBRATION_SCHEMA_NAME,
    CHUNK_COMPRESSIONS,
    CONTROL_JSON_SCHEMA,
    CONTROL_SCHEMA_NAME,
    CONTROL_TABLE_ATTACHMENT,
    CONTROL_TABLE_DTYPE,
    CONTROL_TABLE_MEDIA_TYPE,
    CONTROL_TOPIC,
    DEFAULT_CHUNK_COMPRESSION,
    DEFAULT_CHUNK_SIZE_BYTES,
    DRIVE_LOG_FORMAT_VERSION,
    IMAGE_SCHEMA_NAME,
    MCAP_PROFILE,
    METADATA_NAME,
    READABLE_DRIVE_LOG_VERSIONS,
    CameraModel,
    Control,
    DriveLogMeta,
    SteeringCalibration,
    calibration_topic,
    camera_frame_id,
    image_topic,
)
from drivelog.errors import ContractError, DriveLogFileError
from drivelog.io.atomic import is_partial, partial_path
from drivelog.io.mcap_stream import StockWriter
from drivelog.io.protobuf_wire import (
    compressed_image_head,
    image_trailer,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence
    from types import TracebackType

LIBRARY = f"drivelog/{__version__}"
# The MCAP writer drive logs are written with (`bench/ingest.py` puts another in its place to
# compare): the mcap library's `Writer`, with the data section's CRC.
MCAP_WRITER: Callable[..., Any] = StockWriter
CONTROL_CALIBRATION_KEY: Final = "steering_calibration"  # in the /control channel's metadata


def _compression(name: str) -> str:
    if name not in CHUNK_COMPRESSIONS:
        raise DriveLogFileError(
            f"unknown chunk compression {name!r}; use one of {CHUNK_COMPRESSIONS}"
        )
    return name


def _timestamp(message: Any, time_ns: int) -> None:
    message.timestamp.seconds = time_ns // 1_000_000_000
    message.timestamp.nanos = time_ns % 1_000_000_000


def control_json_bytes(
    frame_index: int,
    steering_raw: float,
    steering_norm: float,
    throttle: float,
    control_time_ns: int,
) -> bytes:
    """``Control(...).to_json_bytes()`` for these values, formatted directly (a test checks the
    two agree): the JSON encoder costs a few microseconds a frame more."""
    if isfinite(steering_raw) and isfinite(steering_norm) and isfinite(throttle):
        return _CONTROL_JSON % (
            int(frame_index),
            float(steering_raw),
            float(steering_norm),
            float(throttle),
            int(control_time_ns),
        )
    return Control(
        frame_index=int(frame_index),
        steering_raw=float(steering_raw),
        steering_norm=float(steering_norm),
        throttle=float(throttle),
        control_time_ns=int(control_time_ns),
    ).to_json_bytes()


_CONTROL_JSON: Final = (
    b'{"frame_index":%d,"steering_raw":%r,"steering_norm":%r,"throttle":%r,"control_time_ns":%d}'
)


@dataclass(frozen=True, slots=True)
class CameraImage:
    """One camera's encoded image of a frame."""

    capture_time_ns: int
    data: bytes | memoryview
    format: str = "jpeg"


class DriveLogWriter:
    """Stream frames into a drive log; the file appears at ``path`` only after `finish`.

    Use as a context manager: leaving the block by an exception removes the partial file.

    ``steering_calibration``, when the caller knows it before the first frame, is also written
    into the ``/control`` channel's metadata (``steering_calibration``, JSON), at the front of
    the file: a drive log cut short (its metadata record lost with its end) still says how its
    raw steering maps onto -100..+100, and `drivelog ingest` salvages it with the true values.
    `finish` refuses metadata naming another calibration.
    """

    def __init__(
        self,
        path: Path,
        *,
        cameras: Sequence[str],
        camera_models: dict[str, CameraModel] | None = None,
        compression: str = DEFAULT_CHUNK_COMPRESSION,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        steering_calibration: SteeringCalibration | None = None,
        format_version: int = DRIVE_LOG_FORMAT_VERSION,
    ) -> None:
        from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from mcap_protobuf.schema import build_file_descriptor_set

        if not cameras:
            raise DriveLogFileError(f"{path}: a drive log needs at least one camera")
        if format_version not in READABLE_DRIVE_LOG_VERSIONS:
            raise DriveLogFileError(
                f"{path}: drivelog writes drive log format versions "
                f"{', '.join(map(str, READABLE_DRIVE_LOG_VERSIONS))}, not {format_version}"
            )
        self.format_version = format_version
        self.path = Path(path)
        self.cameras = tuple(cameras)
        self.camera_models = dict(camera_models or {})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # a path `atomic_path` handed out is already a temporary name: written in place
        self._tmp = self.path if is_partial(self.path) else partial_path(self.path)
        self._stream: IO[bytes] = self._tmp.open("wb")
        self._writer = MCAP_WRITER(
            self._stream,
            chunk_size=chunk_size_bytes,
            compression=_compression(compression),
            data_crc=True,  # `drivelog doctor` verifies every byte (the metadata record too)
        )
        self._writer.start(profile=MCAP_PROFILE, library=LIBRARY)
        self._calibration_cls = CameraCalibration
        image_schema = self._writer.register_schema(
            IMAGE_SCHEMA_NAME,
            "protobuf",
            build_file_descriptor_set(CompressedImage).SerializeToString(),
        )
        control_schema = self._writer.register_schema(
            CONTROL_SCHEMA_NAME,
            "jsonschema",
            json.dumps(CONTROL_JSON_SCHEMA, sort_keys=True).encode(),
        )
        self._image_channels = [
            self._writer.register_channel(image_topic(c), "protobuf", image_schema)
            for c in self.cameras
        ]
        self._frame_ids = [camera_frame_id(c) for c in self.cameras]
        self.steering_calibration = steering_calibration
        control_metadata = (
            {}
            if steering_calibration is None
            else {
                CONTROL_CALIBRATION_KEY: json.dumps(steering_calibration.to_dict(), sort_keys=True)
            }
        )
        self._control_channel = self._writer.register_channel(
            CONTROL_TOPIC, "json", control_schema, control_metadata
        )
        self._calibration_channels: dict[str, int] = {}
        if self.camera_models:
            calib_schema = self._writer.register_schema(
                CALIBRATION_SCHEMA_NAME,
                "protobuf",
                build_file_descriptor_set(CameraCalibration).SerializeToString(),
            )
            for camera in self.cameras:
                if camera in self.camera_models:
                    self._calibration_channels[camera] = self._writer.register_channel(
                        calibration_topic(camera), "protobuf", calib_schema
                    )
        self.frame_count = 0
        self.first_time_ns: int | None = None
        self.last_time_ns: int | None = None
        self._control_rows: list[tuple[int, int, float, float, float, int]] = []
        self._done = False

    def _write_calibrations(self, time_ns: int) -> None:
        for camera, channel in self._calibration_channels.items():
            model = self.camera_models[camera]
            msg = self._calibration_cls()
            _timestamp(msg, time_ns)
            msg.frame_id = camera_frame_id(camera)
            msg.width = model.width
            msg.height = model.height
            msg.distortion_model = model.distortion_model
            msg.D.extend(model.distortion)
            msg.K.extend([model.fx, 0.0, model.cx, 0.0, model.fy, model.cy, 0.0, 0.0, 1.0])
            msg.R.extend([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
            tx = -model.fx * model.baseline_m
            msg.P.extend(
                [model.fx, 0.0, model.cx, tx, 0.0, model.fy, model.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
            )
            self._writer.add_message(channel, time_ns, msg.SerializeToString(), time_ns, 0)

    def add_frame(
        self,
        images: Sequence[CameraImage],
        *,
        log_time_ns: int,
        steering_raw: float,
        steering_norm: float,
        throttle: float,
        control_time_ns: int | None = None,
    ) -> int:
        """Append one frame (an image per camera, in camera order); returns its index."""
        if len(images) != len(self.cameras):
            raise DriveLogFileError(
                f"{self.path}: frame {self.frame_count} has {len(images)} images "
                f"for {len(self.cameras)} cameras"
            )
        if self.last_time_ns is not None and log_time_ns < self.last_time_ns:
            raise DriveLogFileError(
                f"{self.path}: frame {self.frame_count} at {log_time_ns} ns goes back in time "
                f"(previous frame at {self.last_time_ns} ns)"
            )
        index = self.frame_count
        if self.first_time_ns is None:
            self.first_time_ns = log_time_ns
            self._write_calibrations(log_time_ns)
        add = self._writer.add_message_parts
        for channel, frame_id, image in zip(
            self._image_channels, self._frame_ids, images, strict=True
        ):
            # Not a protobuf message: upb never frees a message's arena on Clear(), so reusing
            # one grew memory by one image per frame (and cost ~100 us a set); the bytes equal
            # `compressed_image_bytes`.
            t = image.capture_time_ns
            data = image.data
            parts = (
                compressed_image_head(t, len(data)),
                data,
                image_trailer(image.format, frame_id),
            )
            add(channel, t, t, index, parts)
        held_ns = log_time_ns if control_time_ns is None else control_time_ns
        control = control_json_bytes(index, steering_raw, steering_norm, throttle, held_ns)
        self._control_rows.append(
            (
                index,
                log_time_ns,
                float(steering_raw),
                float(steering_norm),
                float(throttle),
                int(held_ns),
            )
        )
        add(self._control_channel, log_time_ns, log_time_ns, index, (control,))
        self.frame_count += 1
        self.last_time_ns = log_time_ns
        return index

    def finish(self, meta: DriveLogMeta) -> DriveLogMeta:
        """Write the metadata record, close the file and rename it into place."""
        if tuple(meta.cameras) != self.cameras:
            raise DriveLogFileError(
                f"{self.path}: metadata lists cameras {meta.cameras}, the writer has {self.cameras}"
            )
        if (
            self.steering_calibration is not None
            and meta.steering_calibration != self.steering_calibration
        ):
            raise DriveLogFileError(
                f"{self.path}: metadata's steering calibration {meta.steering_calibration} is not "
                f"the one written with /control ({self.steering_calibration})"
            )
        meta = dataclasses.replace(
            meta,
            frame_count=self.frame_count,
            camera_models=meta.camera_models or self.camera_models,
            drivelog_version=meta.drivelog_version or __version__,
            # the layout this writer wrote (a meta read from an older drive log says its own);
            # a version this drivelog does not know is written as given (tests of refusal)
            format_version=(
                self.format_version
                if meta.format_version in READABLE_DRIVE_LOG_VERSIONS
                else meta.format_version
            ),
        )
        if self.format_version >= 2:
            self._writer.add_attachment(
                CONTROL_TABLE_ATTACHMENT,
                CONTROL_TABLE_MEDIA_TYPE,
                control_table_bytes(self._control_rows),
                log_time=self.first_time_ns or 0,
            )
        self._writer.add_metadata(METADATA_NAME, meta.to_record())
        self._writer.finish()
        self._stream.close()
        self._done = True
        self._tmp.replace(self.path)
        return meta

    def abort(self) -> None:
        """Drop the partial file (nothing appears at ``path``)."""
        if not self._done:
            self._done = True
            self._stream.close()
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None or not self._done:
            self.abort()


def control_table_bytes(rows: Sequence[tuple[int, int, float, float, float, int]]) -> bytes:
    """The control table attachment's bytes (a ``.npy`` of `CONTROL_TABLE_DTYPE`)."""
    import io

    table = np.array(rows, dtype=np.dtype(list(CONTROL_TABLE_DTYPE)))
    out = io.BytesIO()
    np.lib.format.write_array(out, table, allow_pickle=False)
    return out.getvalue()


def read_attachment(stream: IO[bytes], index: Any) -> bytes:
    """The data of the attachment an ``AttachmentIndex`` points at: one read of its record,
    its CRC checked where written. `DriveLogFileError` if the record is not what the index says."""
    from drivelog.io.mcap_records import RecordError, parse_attachment

    stream.seek(int(index.offset))
    record = stream.read(int(index.length))
    try:
        attachment = parse_attachment(record)
    except RecordError as err:
        raise DriveLogFileError(
            f"the attachment {index.name!r} at byte {index.offset}: {err}"
        ) from err
    if attachment.name != index.name:
        raise DriveLogFileError(
            f"the attachment at byte {index.offset} is {attachment.name!r}, the summary says "
            f"{index.name!r}"
        )
    return attachment.data


def control_table_index(summary: Any) -> Any | None:
    """The summary's ``AttachmentIndex`` of the control table (None: the drive log has none,
    as version 1 and a salvaged-from-cut file before re-ingest do not)."""
    indexes = getattr(summary, "attachment_indexes", None) or []
    return next((a for a in indexes if a.name == CONTROL_TABLE_ATTACHMENT), None)


def read_control_table(stream: IO[bytes], index: Any, path: Path) -> ControlTable:
    """The control table an ``AttachmentIndex`` points at: one read of its record, its CRC and
    columns checked. `DriveLogFileError` naming ``path`` when it is damaged or not a control
    table."""
    import io

    try:
        data = read_attachment(stream, index)
    except DriveLogFileError as err:
        raise DriveLogFileError(
            f"{path}: {err}; check it with `drivelog doctor {path}`, re-ingest it to rewrite it"
        ) from err
    try:
        table = np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)
    except (ValueError, EOFError, OSError) as err:
        raise DriveLogFileError(
            f"{path}: the control table is not a readable .npy ({err}); check it with "
            f"`drivelog doctor {path}`"
        ) from err
    names = tuple(name for name, _ in CONTROL_TABLE_DTYPE)
    if (
        table.ndim != 1
        or table.dtype.names != names
        or not np.array_equal(table["frame_index"], np.arange(len(table)))
    ):
        raise DriveLogFileError(
            f"{path}: the control table's columns or frame indexes are not "
            f"{CONTROL_TABLE_ATTACHMENT}'s; check it with `drivelog doctor {path}`"
        )
    return ControlTable(
        frame_index=table["frame_index"].astype(np.int64),
        log_time_ns=table["log_time_ns"].astype(np.int64),
        steering_raw=table["steering_raw"].astype(np.float64),
        steering_norm=table["steering_norm"].astype(np.float64),
        throttle=table["throttle"].astype(np.float64),
    )


@dataclass(frozen=True, slots=True)
class ControlTable:
    """The control column of a drive log, one row per frame (numpy arrays)."""

    frame_index: np.ndarray  # int64
    log_time_ns: np.ndarray  # int64
    steering_raw: np.ndarray  # float64
    steering_norm: np.ndarray  # float64
    throttle: np.ndarray  # float64

    def __len__(self) -> int:
        return int(self.frame_index.shape[0])


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame of a drive log: an encoded image per camera (channel order) and its control."""

    index: int
    log_time_ns: int
    images: tuple[bytes, ...]
    image_times_ns: tuple[int, ...]
    control: Control


class DriveLogReader:
    """Read a drive log. Raises `DriveLogFileError`/`ContractError` naming the file on bad input."""

    def __init__(self, path: Path, *, stream: IO[bytes] | None = None) -> None:
        """``stream``: the file opened (binary, seekable) by the caller, who may wrap it; the
        reader closes it. Default: ``path`` opened for reading."""
        from mcap.exceptions import McapError
        from mcap.reader import SeekingReader

        self.path = Path(path)
        if not self.path.is_file():
            raise DriveLogFileError(f"{self.path}: no such drive log file")
        from drivelog.io.mcap_stream import check_summary

        self._stream = self.path.open("rb") if stream is None else stream
        damage = check_summary(self._stream, self.path.stat().st_size)
        if damage is not None and damage.start_ns is None and "CRC" in damage.what:
            self._stream.close()
            raise DriveLogFileError(damage_message(self.path, damage))
        self._stream.seek(0)
        try:
            self._reader = SeekingReader(self._stream)
            summary = self._reader.get_summary()
        except (McapError, ValueError, OSError, EOFError, struct.error) as err:
            # struct.error: a file shorter than the MCAP magic (the mcap reader unpacks it raw)
            self._stream.close()
            from drivelog.io.detect import not_an_mcap

            what = not_an_mcap(self.path)
            if what is not None:
                raise DriveLogFileError(what) from err
            raise DriveLogFileError(
                f"{self.path}: not a readable MCAP file, truncated or corrupt ({err}); check it "
                f"with `drivelog doctor {self.path}`; recover its readable part with "
                "`drivelog ingest`"
            ) from err
        if summary is None or (not summary.chunk_indexes and not summary.statistics):
            self._stream.close()
            raise DriveLogFileError(
                f"{self.path}: the MCAP has no summary section (unfinished or truncated); "
                f"re-ingest it with `drivelog ingest {self.path}` to recover the readable part"
            )
        self._summary = summary
        self._verified: set[int] = set()  # chunks whose CRC passed (checked once per open file)
        stats = summary.statistics
        self._origin_ns: int | None = (
            int(stats.message_start_time)
            if stats is not None and stats.message_count
            else min((int(c.message_start_time) for c in summary.chunk_indexes), default=None)
        )
        record = None
        try:
            for metadata in self._reader.iter_metadata():
                if metadata.name == METADATA_NAME:
                    record = metadata.metadata
        except (McapError, ValueError, OSError, EOFError, struct.error) as err:
            self._stream.close()
            raise DriveLogFileError(
                f"{self.path}: cannot read the metadata records ({err})"
            ) from err
        if record is None:
            self._stream.close()
            raise ContractError(
                f"{self.path}: no '{METADATA_NAME}' metadata record; this MCAP is a recording, "
                f"not a drive log: convert it with `drivelog ingest {self.path} -o DIR`"
            )
        try:
            self.meta = DriveLogMeta.from_record(record, path=self.path)
        except BaseException:
            self._stream.close()
            raise
        self._topics = {image_topic(c): k for k, c in enumerate(self.meta.cameras)}
        self._controls: ControlTable | None = None
        self._control_table = control_table_index(summary)

    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def topic_counts(self) -> dict[str, int]:
        """Messages per topic, from the summary's statistics."""
        stats = self._summary.statistics
        counts: dict[str, int] = {}
        for channel_id, channel in self._summary.channels.items():
            counts[channel.topic] = (
                int(stats.channel_message_counts.get(channel_id, 0)) if stats else 0
            )
        return counts

    def messages(
        self,
        topics: list[str],
        *,
        start_ns: int | None = None,
        stop_ns: int | None = None,
        views: bool = False,
    ) -> Iterator[tuple[Any, Any]]:
        """(channel, message) of ``topics`` with log time in ``[start_ns, stop_ns)``, chunk by
        chunk in file order, one chunk in memory at a time (``iter_messages(log_time_order=False)``
        would queue every matching chunk first). With ``views``, a message's ``data`` may be a
        memoryview into its chunk (`iter_chunked`): read it before the next message."""
        from drivelog.io.mcap_stream import DamageError, iter_chunked

        if self._summary.chunk_indexes:
            try:
                yield from iter_chunked(
                    self._stream,
                    self._summary,
                    topics=topics,
                    start_ns=start_ns,
                    stop_ns=stop_ns,
                    views=views,
                    verified=self._verified,
                )
            except DamageError as damage:
                raise DriveLogFileError(
                    damage_message(self.path, damage, self._origin_ns)
                ) from damage
            return
        for _schema, channel, message in self._reader.iter_messages(
            topics=topics, starting_at=start_ns, ending_before=stop_ns
        ):
            yield channel, message

    def controls(self) -> ControlTable:
        """The control sample of every frame: from the control table (format version 2: a few
        bytes a frame), else from the ``/control`` messages (version 1: every chunk they share
        with the images)."""
        if self._controls is None and self._control_table is not None:
            table = read_control_table(self._stream, self._control_table, self.path)
            if self.meta.frame_count and len(table) != self.meta.frame_count:
                raise DriveLogFileError(
                    f"{self.path}: the control table holds {len(table)} frames, the metadata "
                    f"says {self.meta.frame_count}; check it with `drivelog doctor {self.path}`"
                )
            self._controls = table
        if self._controls is None:
            rows: list[tuple[int, int, float, float, float]] = []
            for _channel, message in self.messages([CONTROL_TOPIC]):
                data = json.loads(message.data)
                rows.append(
                    (
                        int(data["frame_index"]),
                        int(message.log_time),
                        float(data["steering_raw"]),
                        float(data["steering_norm"]),
                        float(data["throttle"]),
                    )
                )
            rows.sort()
            array = np.array(rows, dtype=np.float64).reshape(-1, 5)
            frame_index = np.array([r[0] for r in rows], dtype=np.int64)
            if len(frame_index) and not np.array_equal(frame_index, np.arange(len(frame_index))):
                raise DriveLogFileError(
                    f"{self.path}: control frame indexes are not 0..{len(frame_index) - 1}; "
                    f"check it with `drivelog doctor {self.path}`"
                )
            self._controls = ControlTable(
                frame_index=frame_index,
                log_time_ns=np.array([r[1] for r in rows], dtype=np.int64),
                steering_raw=array[:, 2].copy(),
                steering_norm=array[:, 3].copy(),
                throttle=array[:, 4].copy(),
            )
        return self._controls

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        """Frames ``[start, stop)`` in order, each with one image per camera."""
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

        controls = self.controls()
        n = len(controls)
        stop = n if stop is None else min(stop, n)
        if start >= stop:
            return
        period = int(1e9 / self.meta.fps) if self.meta.fps > 0 else 0
        starting_at = int(controls.log_time_ns[start]) - period
        ending_before = int(controls.log_time_ns[stop]) + period if stop < n else None
        n_cameras = len(self.meta.cameras)
        pending: dict[int, list[Any]] = {}
        next_index = start
        topics = [CONTROL_TOPIC, *self._topics]
        for channel, message in self.messages(
            topics, start_ns=max(starting_at, 0), stop_ns=ending_before
        ):
            seq = int(message.sequence)
            if seq < start or seq >= stop:
                continue
            slot = pending.setdefault(seq, [None] * (n_cameras + 1))
            if channel.topic == CONTROL_TOPIC:
                slot[n_cameras] = (message.log_time, message.data)
            else:
                image = CompressedImage.FromString(message.data)
                slot[self._topics[channel.topic]] = (message.log_time, image.data)
            while next_index in pending and all(s is not None for s in pending[next_index]):
                parts = pending.pop(next_index)
                yield self._frame(next_index, parts, controls)
                next_index += 1
        if next_index < stop:
            raise DriveLogFileError(
                f"{self.path}: frame {next_index} is incomplete (a camera image or its control is "
                f"missing); check it with `drivelog doctor {self.path}`"
            )

    def _frame(self, index: int, parts: list[Any], controls: ControlTable) -> Frame:
        images = tuple(p[1] for p in parts[:-1])
        times = tuple(int(p[0]) for p in parts[:-1])
        control = Control(
            frame_index=index,
            steering_raw=float(controls.steering_raw[index]),
            steering_norm=float(controls.steering_norm[index]),
            throttle=float(controls.throttle[index]),
            control_time_ns=int(json.loads(parts[-1][1]).get("control_time_ns", parts[-1][0])),
        )
        return Frame(
            index=index,
            log_time_ns=int(controls.log_time_ns[index]),
            images=images,
            image_times_ns=times,
            control=control,
        )


def damage_message(path: Path, damage: Any, origin_ns: int | None = None) -> str:
    """The one-line error for a damaged part of a drive log (a `DamageError`): the file, the
    byte range, the time span it held, and what to do."""
    return (
        f"{path}: damaged: {damage.describe(origin_ns)}; nothing of it can be trusted: copy the "
        f"file again, or re-ingest its recording; `drivelog ingest {path} -o DIR` keeps the rest "
        f"of this file (skipping the damaged part); `drivelog doctor {path}` lists all the damage"
    )


def read_model_frames(
    path: Path,
    *,
    height: int,
    width: int,
    start: int = 0,
    stop: int | None = None,
) -> np.ndarray:
    """Frames ``[start, stop)`` of a drive log at model size: uint8 ``[N, C, H, W]`` (docs/spec.md
    §4).

    Decodes straight to model size in the DCT where the source is 2, 4 or 8 times larger. One
    process; `drivelog pairs build` parallelises this over runs.
    """
    from drivelog.io.images import ImageDecodeError, frame_to_model_size

    with DriveLogReader(path) as reader:
        n = len(reader.controls())
        stop = n if stop is None else min(stop, n)
        count = max(stop - start, 0)
        channels = 3 * len(reader.meta.cameras)
        out = np.empty((count, channels, height, width), dtype=np.uint8)
        size = (
            (reader.meta.image_width, reader.meta.image_height) if reader.meta.image_width else None
        )
        for k, frame in enumerate(reader.iter_frames(start, stop)):
            try:
                frame_to_model_size(frame.images, height, width, source_size=size, out=out[k])
            except ImageDecodeError as err:
                raise DriveLogFileError(
                    f"{path}: frame {frame.index} has an undecodable image; "
                    f"re-ingest the recording (ingest skips and counts corrupt frames)"
                ) from err
        return out
