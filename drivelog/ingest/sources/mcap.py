"""MCAP recordings: Foxglove images (protobuf or JSON) and ROS 2 / ROS 1 images and controls.

Images: ``foxglove.CompressedImage`` / ``foxglove.RawImage`` in protobuf or JSON encoding,
``sensor_msgs/(msg/)CompressedImage`` / ``Image`` in CDR (ROS 2) or ROS 1 encoding. Controls: any
JSON, protobuf, CDR or ROS 1 message with a number in it (see `drivelog.ingest.mapping`).
Calibration: ``foxglove.CameraCalibration`` or ``sensor_msgs/CameraInfo`` topics, each given to
the camera whose source stream shares its namespace (`drivelog.ingest.mapping.calibration_topics`).

A file with a summary is read through its chunk index, only the chunks holding mapped topics; in
file order when its chunks follow each other in time (they do for every recorder we know), else in
log-time order. A file without a readable summary (a recorder killed mid-write, a truncated copy)
or with a damaged chunk is read linearly up to the first unreadable byte: the readable prefix is
kept and the report says how much was recovered. Every chunk is checked against its CRC: a file
with a summary skips a chunk that fails (the report names its bytes and time span) and reads on;
a summary that fails its own CRC is not trusted and the file is read linearly.

A drive log written by drivelog that lost its metadata record (truncated) still says how its
steering was calibrated: the ``/control`` channel's metadata holds ``steering_calibration``, so
a salvaged drive log keeps the raw and normalised steering it had.
"""

from __future__ import annotations

import base64
import json
import struct
import zlib
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Final

from drivelog.contracts.drive_log import (
    CONTROL_SCHEMA_NAME,
    METADATA_NAME,
    SteeringCalibration,
)
from drivelog.errors import ContractError, IngestError
from drivelog.ingest.frames import normalise_format
from drivelog.ingest.mapping import (
    ImageCandidate,
    as_number,
    calibration_topics,
    choose_cameras,
    choose_controls,
    field_getter,
    numeric_fields,
)
from drivelog.ingest.ros_messages import (
    CAMERA_INFO_TYPES,
    COMPRESSED_IMAGE_TYPES,
    RAW_IMAGE_TYPES,
    MessageLayoutError,
    read_compressed_image,
    read_raw_image,
)
from drivelog.ingest.ros_types import (
    camera_model_from_message,
    no_camera_images,
    ros2_type_name,
    typestore_with,
)
from drivelog.ingest.source import (
    ClosingSource,
    ControlSample,
    ImageSample,
    RawPixels,
    ReadReport,
    Sample,
    SourceLayout,
)
from drivelog.ingest.sources.mcap_linear import LinearReader
from drivelog.io.mcap_stream import DamageError, check_summary, chunks_in_time_order, iter_chunked
from drivelog.io.protobuf_wire import WireFormatError
from drivelog.io.protobuf_wire import read_compressed_image as read_wire_image

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from drivelog.contracts.drive_log import CameraModel
    from drivelog.ingest.config import IngestConfig

FORMAT: Final = "mcap"
_COMPRESSED: Final = frozenset({"foxglove.CompressedImage", *COMPRESSED_IMAGE_TYPES})
_RAW: Final = frozenset({"foxglove.RawImage", *RAW_IMAGE_TYPES})
_CALIBRATION: Final = frozenset({"foxglove.CameraCalibration", *CAMERA_INFO_TYPES})
_ROS_ENCODINGS: Final = frozenset({"cdr", "ros1"})
_MAX_PENDING: Final = 64  # images held back waiting for a control sample


def _read_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    return (McapError, struct.error, ValueError, EOFError, OSError, zlib.error, RuntimeError)


class McapSource(ClosingSource):
    """An MCAP recording opened for ingest."""

    def __init__(self, path: Path, config: IngestConfig) -> None:
        self.path = Path(path)
        self.report = ReadReport()
        self._config = config
        self._stream: IO[bytes] = self.path.open("rb")
        self._size = self.path.stat().st_size
        try:
            self._open()
        except BaseException:
            self._stream.close()
            raise

    # -- opening -------------------------------------------------------------------------------

    def _open(self) -> None:
        from mcap.reader import SeekingReader

        self._summary: Any = None
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._linear_counts: dict[int, int] = {}
        self._recovery_error: str | None = None
        self._first: dict[int, Any] = {}  # channel id -> first message (for field discovery)
        self._decoders: dict[tuple[int, str], Callable[[bytes], Any] | None] = {}
        self._skipped: list[DamageError] = []
        self._origin_ns: int | None = None
        metadata: dict[str, str] | None = None
        try:
            reader = SeekingReader(self._stream)
            summary = reader.get_summary()
            if summary is None or not summary.channels:
                raise ValueError("the file has no summary section")
            damage = check_summary(self._stream, self._size)
            self._stream.seek(0)
            if damage is not None:
                raise damage
            self._summary = summary
            self._reader = reader
            self._schemas = dict(summary.schemas)
            self._channels = dict(summary.channels)
            self._origin_ns = min(
                (int(c.message_start_time) for c in summary.chunk_indexes), default=None
            )
            for record in reader.iter_metadata():
                if record.name == METADATA_NAME:
                    metadata = dict(record.metadata)
        except _read_errors() as err:
            self._summary = None
            self._recovery_error = _describe(err)
            self._scan_linearly()
        self._resolve(metadata)

    def _scan_linearly(self) -> None:
        """First pass over a damaged file: its schemas, channels, first messages and counts."""
        from mcap.records import Channel, Message, Schema

        self._schemas = {}
        self._channels = {}
        self._linear_counts = {}
        reader = LinearReader(self._stream, self._size)
        for record in reader.records():
            if isinstance(record, Schema):
                self._schemas[record.id] = record
            elif isinstance(record, Channel):
                self._channels[record.id] = record
            elif isinstance(record, Message):
                self._linear_counts[record.channel_id] = (
                    self._linear_counts.get(record.channel_id, 0) + 1
                )
                self._first.setdefault(record.channel_id, record)
        why = reader.error or self._recovery_error
        # a file read to its end without error was merely written without a summary (valid)
        self._recovery_error = reader.error
        if not self._channels:
            raise IngestError(
                f"{self.path}: not a readable MCAP file ({why}); expected an MCAP recording with "
                "image topics"
            )

    def _first_message(self, channel_id: int) -> Any:
        if channel_id in self._first:
            return self._first[channel_id]
        topic = self._channels[channel_id].topic
        try:
            if self._summary.chunk_indexes:
                messages = iter_chunked(
                    self._stream, self._summary, topics=[topic], on_damage=lambda _d: None
                )
            else:
                messages = (
                    (c, m)
                    for _s, c, m in self._reader.iter_messages(topics=[topic], log_time_order=True)
                )
            for channel, message in messages:
                if channel.id == channel_id:
                    self._first[channel_id] = message
                    return message
        except _read_errors():
            return None
        return None

    def _schema_of(self, channel: Any) -> Any:
        return self._schemas.get(channel.schema_id)

    def _resolve(self, metadata: dict[str, str] | None) -> None:
        config = self._config
        mapping = config.mapping
        images: list[ImageCandidate] = []
        image_channels: dict[str, Any] = {}
        calibrations: dict[str, Any] = {}
        controls: dict[str, list[str]] = {}
        control_channels: dict[str, Any] = {}
        for channel in self._channels.values():
            schema = self._schema_of(channel)
            name = schema.name if schema is not None else ""
            if name in _COMPRESSED or name in _RAW:
                images.append(ImageCandidate(channel.topic, name in _COMPRESSED))
                image_channels[channel.topic] = channel
            elif name in _CALIBRATION:
                calibrations[channel.topic] = channel
            else:
                control_channels[channel.topic] = channel
        if not images:
            no_camera_images(
                self.path,
                {
                    c.topic: getattr(self._schema_of(c), "name", "") or c.message_encoding
                    for c in self._channels.values()
                },
                mapping,
            )
        cameras = choose_cameras(
            images, mapping, source=self.path, keep_center=not config.drop_center
        )
        for topic, channel in control_channels.items():
            try:
                decoder = self._control_decoder(channel)
            except IngestError:
                decoder = None
            if decoder is None:
                continue
            first = self._first_message(channel.id)
            fields: list[str] = []
            if first is not None:
                try:
                    fields = numeric_fields(decoder(first.data))
                except (ValueError, KeyError, TypeError, IngestError):
                    fields = []
            controls[topic] = fields
        steering, throttle = choose_controls(controls, mapping, source=self.path)
        self._camera_topics = cameras
        self._steering = steering
        self._throttle = throttle
        streams = dict(cameras.items())
        streams["steering"] = steering.describe()
        if throttle is not None:
            streams["throttle"] = throttle.describe()
        declared: dict[str, int] = {}
        if self._summary is not None and self._summary.statistics is not None:
            counts = self._summary.statistics.channel_message_counts
            for role, topic in cameras.items():
                declared[role] = int(counts.get(image_channels[topic].id, 0))
        self._image_channels = {role: image_channels[t] for role, t in cameras.items()}
        self._control_channels = {
            c.stream: control_channels[c.stream] for c in (steering, throttle) if c is not None
        }
        frames_hint = declared.get(next(iter(cameras)))
        if frames_hint is None and self._summary is None:
            first_channel = self._image_channels[next(iter(cameras))]
            frames_hint = self._linear_counts.get(first_channel.id)
        self.layout = SourceLayout(
            format=FORMAT,
            cameras=tuple(cameras),
            streams=streams,
            has_throttle=throttle is not None,
            declared_counts=declared,
            calibration_from_source=self._calibration_from(metadata, steering),
            camera_models=self._camera_models(calibrations, cameras, images),
            frames_hint=frames_hint,
        )

    def _calibration_from(
        self, metadata: dict[str, str] | None, steering: Any
    ) -> SteeringCalibration | None:
        """A drivelog drive log being re-ingested keeps the calibration it was made with: its
        metadata record's, else (a salvaged file lost that record) its /control channel's."""
        from drivelog.io.drive_log import CONTROL_CALIBRATION_KEY

        channel = self._control_channels.get(steering.stream)
        schema = self._schema_of(channel) if channel is not None else None
        if schema is None or schema.name != CONTROL_SCHEMA_NAME:
            return None
        for where in (metadata, dict(getattr(channel, "metadata", None) or {})):
            if where is None:
                continue
            key = "steering_calibration" if where is metadata else CONTROL_CALIBRATION_KEY
            try:
                return SteeringCalibration.from_dict(json.loads(where[key]))
            except (KeyError, ValueError, TypeError, ContractError):
                continue
        return None

    def _camera_models(
        self,
        calibrations: dict[str, Any],
        cameras: dict[str, str],
        candidates: list[ImageCandidate],
    ) -> dict[str, CameraModel]:
        """Each camera's intrinsics from the calibration topic of its own source stream."""
        models: dict[str, CameraModel] = {}
        images = [c.name for c in candidates]
        for camera, topic in calibration_topics(cameras, calibrations, images).items():
            channel = calibrations[topic]
            decoder = self._control_decoder(channel)
            first = self._first_message(channel.id)
            if decoder is None or first is None:
                continue
            try:
                model = camera_model_from_message(decoder(first.data))
            except (ValueError, KeyError, TypeError, IngestError):
                model = None
            if model is not None:
                models[camera] = model
        return models

    # -- decoding ------------------------------------------------------------------------------

    def _control_decoder(self, channel: Any) -> Callable[[bytes], Any] | None:
        key = (channel.schema_id, channel.message_encoding)
        if key not in self._decoders:
            self._decoders[key] = self._build_decoder(channel)
        return self._decoders[key]

    def _build_decoder(self, channel: Any) -> Callable[[bytes], Any] | None:
        schema = self._schema_of(channel)
        encoding = channel.message_encoding
        if encoding == "json":
            return json.loads
        if encoding == "protobuf" and schema is not None:
            from mcap.exceptions import McapError
            from mcap_protobuf.decoder import DecoderFactory

            try:
                return DecoderFactory().decoder_for(encoding, schema)
            except (McapError, TypeError, ValueError) as err:
                raise IngestError(
                    f"{self.path}: cannot build a protobuf decoder for {channel.topic} ({err})"
                ) from err
        if encoding in _ROS_ENCODINGS and schema is not None:
            ros1 = encoding == "ros1"
            name = ros2_type_name(schema.name)
            store = typestore_with(
                [(schema.name, schema.data.decode("utf-8", "replace"))], ros1=ros1, where=self.path
            )
            if ros1:
                return lambda data: store.deserialize_ros1(data, name)
            return lambda data: store.deserialize_cdr(data, name)
        return None

    def _image_reader(self, role: str, camera: int) -> Callable[[Any], Sample]:
        channel = self._image_channels[role]
        schema = self._schema_of(channel)
        name = schema.name
        encoding = channel.message_encoding
        use_header = self._config.time_source == "header"
        where = f"{self.path}: {channel.topic}"

        def stamp(header_ns: int, log_ns: int) -> int:
            return header_ns if use_header and header_ns > 0 else log_ns

        if name == "foxglove.CompressedImage" and encoding == "protobuf":
            from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

            parse = CompressedImage.FromString

            def read_foxglove(message: Any) -> Sample:
                try:
                    wire = read_wire_image(message.data)
                except WireFormatError:
                    image = parse(bytes(message.data))
                    ts = image.timestamp
                    t = stamp(ts.seconds * 1_000_000_000 + ts.nanos, message.log_time)
                    return ImageSample(camera, t, image.data, normalise_format(image.format))
                t = wire.stamp_ns if use_header and wire.stamp_ns > 0 else message.log_time
                return ImageSample(camera, t, wire.data, normalise_format(wire.format))

            return read_foxglove
        if name == "foxglove.RawImage" and encoding == "protobuf":
            from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

            def read_foxglove_raw(message: Any) -> Sample:
                image = RawImage.FromString(bytes(message.data))
                ts = image.timestamp
                t = stamp(ts.seconds * 1_000_000_000 + ts.nanos, message.log_time)
                pixels = RawPixels(
                    image.width, image.height, image.encoding, image.step, image.data
                )
                return ImageSample(camera, t, pixels, "raw")

            return read_foxglove_raw
        if name.startswith("foxglove.") and encoding == "json":
            raw_image = name == "foxglove.RawImage"

            def read_foxglove_json(message: Any) -> Sample:
                image = json.loads(bytes(message.data))
                ts = image.get("timestamp") or {}
                t = stamp(
                    int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0)),
                    message.log_time,
                )
                data = base64.b64decode(image.get("data", ""))
                if raw_image:
                    pixels = RawPixels(
                        int(image["width"]),
                        int(image["height"]),
                        str(image["encoding"]),
                        int(image["step"]),
                        data,
                    )
                    return ImageSample(camera, t, pixels, "raw")
                return ImageSample(camera, t, data, normalise_format(str(image.get("format", ""))))

            return read_foxglove_json
        if encoding in _ROS_ENCODINGS:
            ros1 = encoding == "ros1"
            if name in COMPRESSED_IMAGE_TYPES:

                def read_ros_compressed(message: Any) -> Sample:
                    frame = read_compressed_image(message.data, ros1=ros1)
                    t = stamp(frame.stamp_ns, message.log_time)
                    return ImageSample(camera, t, frame.data, normalise_format(frame.format))

                return read_ros_compressed

            def read_ros_raw(message: Any) -> Sample:
                header_ns, pixels = read_raw_image(message.data, ros1=ros1)
                return ImageSample(camera, stamp(header_ns, message.log_time), pixels, "raw")

            return read_ros_raw
        raise IngestError(
            f"{where}: {name} images in {encoding!r} encoding are not supported; use "
            "foxglove.CompressedImage/RawImage (protobuf or JSON) or sensor_msgs images (CDR)"
        )

    def _control_reader(self) -> dict[int, Callable[[Any], Sample]]:
        use_header = self._config.time_source == "header"
        readers: dict[int, Callable[[Any], Sample]] = {}
        choices = [(self._steering, True)]
        if self._throttle is not None:
            choices.append((self._throttle, False))
        by_channel: dict[int, list[tuple[Callable[[Any], Any], bool, str]]] = {}
        for choice, is_steering in choices:
            channel = self._control_channels[choice.stream]
            by_channel.setdefault(channel.id, []).append(
                (field_getter(choice.field), is_steering, choice.describe())
            )
        for channel_id, getters in by_channel.items():
            channel = self._channels[channel_id]
            decoder = self._control_decoder(channel)
            if decoder is None:
                raise IngestError(
                    f"{self.path}: cannot decode {channel.topic} "
                    f"({channel.message_encoding} messages); map a JSON, protobuf or ROS topic"
                )
            readers[channel_id] = _make_control_reader(decoder, getters, use_header, self.path)
        return readers

    # -- streaming -----------------------------------------------------------------------------

    def _messages(self, topics: list[str]) -> Iterator[Any]:
        if self._summary is not None:
            slack_ns = int(self._config.reorder_window_s * 1e9) // 2
            if self._summary.chunk_indexes and chunks_in_time_order(self._summary, slack_ns):
                # views: an image's payload goes from the chunk read to the chunk written
                # without a copy in between
                chunks = iter_chunked(
                    self._stream,
                    self._summary,
                    topics=topics,
                    views=True,
                    on_damage=self._skipped.append,
                )
                for channel, message in chunks:
                    yield None, channel, message
            else:  # overlapping chunks (merged files) or none: the library orders by log time
                yield from self._reader.iter_messages(topics=topics, log_time_order=True)
            return
        from mcap.records import Channel, Message

        channels: dict[int, Any] = {}
        reader = LinearReader(self._stream, self._size)
        for record in reader.records():
            if isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None and channel.topic in topics:
                    yield None, channel, record
            elif isinstance(record, Channel):
                channels[record.id] = record
        if reader.error is not None:
            self._recovery_error = reader.error
        self._skipped.extend(reader.skipped)

    def _guarded(self, messages: Iterator[Any]) -> Iterator[Any]:
        """``messages`` up to the first unreadable one (a damaged chunk ends the read)."""
        try:
            yield from messages
        except _read_errors() as err:
            self._recovery_error = _describe(err)

    def samples(self) -> Iterator[Sample]:
        handlers: dict[int, tuple[str, Callable[[Any], Sample]]] = {}
        for k, role in enumerate(self.layout.cameras):
            handlers[self._image_channels[role].id] = (role, self._image_reader(role, k))
        for channel_id, reader in self._control_reader().items():
            handlers[channel_id] = ("control", reader)
        topics = sorted({self._channels[c].topic for c in handlers})
        counts = self.report.counts
        # Images since the last control sample wait for the next one (file order is kept):
        # where the read ends early or skips a damaged part, they are dropped, for the
        # control in force at their time may be among what was lost.
        pending: list[Sample] = []
        dropped = 0
        damaged = 0
        for _schema, channel, message in self._guarded(self._messages(topics)):
            handler = handlers.get(channel.id)
            if handler is None:
                continue
            role, read = handler
            try:
                sample = read(message)
            except MessageLayoutError as err:
                raise IngestError(f"{self.path}: {channel.topic}: {err}") from err
            counts[role] = counts.get(role, 0) + 1
            if len(self._skipped) != damaged:
                damaged = len(self._skipped)
                dropped += len(pending)
                pending.clear()
            if role != "control":
                pending.append(sample)
                if len(pending) > _MAX_PENDING:
                    yield pending.pop(0)
                continue
            yield from pending
            pending.clear()
            yield sample
        if self._recovery_error is None and len(self._skipped) == damaged:
            yield from pending
        else:
            dropped += len(pending)
        if dropped:
            self.report.warnings.append(
                f"{dropped} images logged after the last control sample before a damaged or "
                "missing part were dropped (the steering in force at their time is unknown)"
            )
        for damage in self._skipped:
            self.report.recovered = True
            self.report.warnings.append(
                f"skipped a damaged part: {damage.describe(self._origin_ns)}; its messages are "
                "lost, the rest was read"
            )
        if self._recovery_error is not None:
            recovered = sum(self.report.counts.values())
            self.report.recovered = True
            self.report.warnings.append(
                f"truncated or corrupt MCAP ({self._recovery_error}); kept the readable part: "
                f"{recovered} messages of the mapped topics were recovered"
            )

    def close(self) -> None:
        self._stream.close()


def _make_control_reader(
    decoder: Callable[[bytes], Any],
    getters: list[tuple[Callable[[Any], Any], bool, str]],
    use_header: bool,
    path: Path,
) -> Callable[[Any], Sample]:
    def read(message: Any) -> Sample:
        try:
            decoded = decoder(bytes(message.data))
        except (ValueError, KeyError, TypeError) as err:
            raise IngestError(f"{path}: cannot decode a control message ({err})") from err
        steering: float | None = None
        throttle: float | None = None
        for get, is_steering, name in getters:
            try:
                value = as_number(get(decoded), what=f"{path}: {name}")
            except (KeyError, AttributeError, TypeError) as err:
                raise IngestError(
                    f"{path}: a {name} message lacks that field ({err}); check the mapping"
                ) from err
            if is_steering:
                steering = value
            else:
                throttle = value
        t = message.log_time
        if use_header:
            t = _header_stamp(decoded) or t
        return ControlSample(t, steering, throttle)

    return read


def _header_stamp(message: Any) -> int | None:
    header = getattr(message, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return None
    sec = getattr(stamp, "sec", None)
    nanosec = getattr(stamp, "nanosec", None)
    if sec is None or nanosec is None:
        return None
    value = int(sec) * 1_000_000_000 + int(nanosec)
    return value if value > 0 else None


def _describe(err: BaseException) -> str:
    text = str(err).strip()
    kind = type(err).__name__
    if not text or kind == "EndOfFile":
        return "the file ends mid-record"
    return f"{kind}: {text}"[:200]


def open_mcap(path: Path, config: IngestConfig) -> McapSource:
    return McapSource(path, config)
