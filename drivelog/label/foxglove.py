"""``--foxglove``: a small MCAP of a run's labels, to open in Foxglove beside its drive log.

Foxglove merges several files opened together onto one timeline, so opening ``RUN.mcap`` and
``RUN.labels.mcap`` at once shows the camera with the labels (`drivelog.label.foxglove_layout`
sets up the panels). Topics (the per-frame labels JSON with a JSON schema of drivelog's; the
section events and the log in protobuf with Foxglove's own schemas, `foxglove_schemas_protobuf`):

``/labels`` (``drivelog.FrameLabel``)
    One message per frame at the frame's log time: ``label`` (straight | left | right),
    ``label_code`` (-1 left, 0 straight, +1 right), ``section_index``, ``role``
    (body | buffer | end), ``steering_norm``, ``frame_index``. A State Transitions panel on
    ``/labels.label`` and ``/labels.role`` draws the sections as coloured bars over time; a Plot
    panel on ``/labels.steering_norm`` and ``/labels.label_code`` draws the steering with them.
``/labels/sections`` (``foxglove.Event``)
    One message per section at its first frame: ``start_time``/``end_time`` (first and last
    frame, inclusive) and ``metadata`` key-value pairs (direction, section index, frame range,
    end and buffer starts). Foxglove's timeline shows *Events* from its data platform, not from
    a topic, so these are for the Raw Messages panel and for scripts.
``/labels/log`` (``foxglove.Log``)
    An INFO line at each section start and each section-end start; the Log panel lists them and
    clicking one seeks there.

The MCAP metadata record ``drivelog.label`` holds the course, run, status and label parameters.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, Final

from drivelog import __version__
from drivelog.contracts.dataset import Role
from drivelog.contracts.sections import DIRECTION_CODE
from drivelog.io.atomic import atomic_open

if TYPE_CHECKING:
    from pathlib import Path

    import numpy as np

    from drivelog.contracts.dataset import RunStatus
    from drivelog.contracts.sections import Section
    from drivelog.label.config import LabelConfig

LABELS_TOPIC: Final = "/labels"
SECTIONS_TOPIC: Final = "/labels/sections"
LOG_TOPIC: Final = "/labels/log"
METADATA_NAME: Final = "drivelog.label"
FRAME_LABEL_SCHEMA_NAME: Final = "drivelog.FrameLabel"

FRAME_LABEL_SCHEMA: Final[dict[str, Any]] = {
    "title": FRAME_LABEL_SCHEMA_NAME,
    "description": "The section label of one frame (drivelog label)",
    "type": "object",
    "properties": {
        "frame_index": {"type": "integer", "description": "index in the drive log"},
        "label": {"type": "string", "enum": ["straight", "left", "right"]},
        "label_code": {"type": "integer", "description": "-1 left, 0 straight, +1 right"},
        "section_index": {"type": "integer", "description": "0-based section of the frame"},
        "role": {"type": "string", "enum": [str(r) for r in Role]},
        "steering_norm": {"type": "number", "description": "-100 (left) .. +100 (right)"},
    },
    "required": ["frame_index", "label", "label_code", "section_index", "role", "steering_norm"],
}


def _dump(value: Any) -> bytes:
    return json.dumps(value, separators=(",", ":"), sort_keys=True).encode()


def write_label_mcap(
    path: Path,
    *,
    course_id: str,
    run_id: str,
    status: RunStatus,
    log_time_ns: np.ndarray,
    steering_norm: np.ndarray,
    sections: list[Section],
    config: LabelConfig,
) -> Path:
    """Write the labels of one run as an MCAP (see the module docstring); atomically."""
    from foxglove_schemas_protobuf.Event_pb2 import Event
    from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from google.protobuf.timestamp_pb2 import Timestamp
    from mcap.writer import CompressionType, Writer
    from mcap_protobuf.schema import build_file_descriptor_set

    def stamp(ns: int) -> Timestamp:
        return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)

    with atomic_open(path) as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"drivelog/{__version__}")

        def protobuf_channel(topic: str, message_class: Any) -> int:
            schema_id = writer.register_schema(
                message_class.DESCRIPTOR.full_name,
                "protobuf",
                build_file_descriptor_set(message_class).SerializeToString(),
            )
            return int(writer.register_channel(topic, "protobuf", schema_id))

        labels_schema = writer.register_schema(
            FRAME_LABEL_SCHEMA_NAME, "jsonschema", _dump(FRAME_LABEL_SCHEMA)
        )
        labels_channel = int(writer.register_channel(LABELS_TOPIC, "json", labels_schema))
        events_channel = protobuf_channel(SECTIONS_TOPIC, Event)
        log_channel = protobuf_channel(LOG_TOPIC, Log)
        times = [int(t) for t in log_time_ns]

        def log(frame: int, message: str, sequence: int) -> None:
            t = times[frame]
            record = Log(
                timestamp=stamp(t),
                level=Log.Level.INFO,
                message=message,
                name=f"label/{course_id}/{run_id}",
                file="",
                line=0,
            )
            writer.add_message(log_channel, t, record.SerializeToString(), t, sequence)

        for k, section in enumerate(sections):
            end_start = section.end_start(config.end_frames)
            buffer_start = section.buffer_start(config.end_frames, config.buffer_frames)
            first, last = times[section.start], times[section.stop - 1]
            pairs = {
                "direction": str(section.direction),
                "section_index": str(k),
                "start_frame": str(section.start),
                "stop_frame": str(section.stop),
                "buffer_start_frame": str(buffer_start),
                "end_start_frame": str(end_start),
                "course_id": course_id,
                "run_id": run_id,
            }
            event = Event(
                start_time=stamp(first),
                end_time=stamp(last),
                metadata=[KeyValuePair(key=key, value=value) for key, value in pairs.items()],
            )
            writer.add_message(events_channel, first, event.SerializeToString(), first, k)
            log(
                section.start,
                f"section {k} {section.direction} starts: frames {section.start}-"
                f"{section.stop - 1} (buffer from {buffer_start}, end from {end_start})",
                2 * k,
            )
            log(end_start, f"section {k} {section.direction}: its end begins", 2 * k + 1)
            for i in range(section.start, section.stop):
                role = (
                    Role.END if i >= end_start else Role.BUFFER if i >= buffer_start else Role.BODY
                )
                record = {
                    "frame_index": i,
                    "label": str(section.direction),
                    "label_code": DIRECTION_CODE[section.direction],
                    "section_index": k,
                    "role": str(role),
                    "steering_norm": round(float(steering_norm[i]), 4),
                }
                writer.add_message(labels_channel, times[i], _dump(record), times[i], i)
        writer.add_metadata(
            METADATA_NAME,
            {
                "course_id": course_id,
                "run_id": run_id,
                "status": str(status),
                "label": json.dumps(config.to_dict(), sort_keys=True),
                "drivelog_version": __version__,
            },
        )
        writer.finish()  # type: ignore[no-untyped-call]
    return path
