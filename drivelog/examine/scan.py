"""One streaming pass over a drive log: its structure, metadata, and per-frame times and controls.

`scan_drive_log` reads the summary and the ``drivelog`` metadata record, then every chunk once
(one chunk in memory at a time) collecting, per frame, the control sample and each camera image's
log time. The arrays are 8 bytes a message; the images themselves are never kept. `info` and
`doctor` both work from the `DriveLogScan` it returns; a file too damaged to scan raises
`DriveLogFileError` (and `doctor` reports it as a problem).

Integrity: the summary's CRC, the data section's CRC (where the writer put one), every chunk's
CRC, header and record lengths, and (``check_indexes``) every chunk's message index records are
verified; a part that fails is skipped and listed in `DriveLogScan.damage` (its byte range, the
time span it held, what failed), never passed over.

What a file is: anything but an MCAP (a ROS 1 bag, an HDF5 file, an empty file, a Git LFS
pointer, a folder) raises `DriveLogFileError` naming what it is and what reads it; an MCAP whose
metadata is ``drivelog.label`` is a label file (``label --foxglove``): ``kind`` says so.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.drive_log import (
    CONTROL_TOPIC,
    METADATA_NAME,
    DriveLogMeta,
    image_topic,
)
from drivelog.errors import ContractError, DriveLogFileError
from drivelog.io.detect import not_an_mcap
from drivelog.io.drive_log import control_table_index, read_control_table
from drivelog.io.mcap_stream import (
    DamageError,
    check_data_section,
    check_summary,
    iter_chunked,
)

if TYPE_CHECKING:
    from collections.abc import Iterator

    from drivelog.io.drive_log import ControlTable


DRIVE_LOG = "drive log"
LABELS = "labels"
LABEL_METADATA_NAME = "drivelog.label"  # `drivelog.label.foxglove.METADATA_NAME`
LABELS_TOPIC = "/labels"


@dataclass(slots=True)
class ImageTimes:
    """Per camera: the log time and frame index (MCAP sequence) of every image."""

    log_time_ns: np.ndarray
    sequence: np.ndarray


@dataclass(slots=True)
class DriveLogScan:
    """What one pass over a drive log found."""

    path: Path
    size_bytes: int
    has_summary: bool
    has_chunk_indexes: bool
    has_message_indexes: bool
    has_statistics: bool
    topic_counts: dict[str, int]
    record: dict[str, str] | None  # the raw metadata record
    meta: DriveLogMeta | None
    meta_error: str | None  # why ``meta`` is None
    control_time_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    frame_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    steering_raw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    steering_norm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    throttle: np.ndarray = field(default_factory=lambda: np.zeros(0))
    images: dict[str, ImageTimes] = field(default_factory=dict)
    first_images: dict[str, bytes] = field(default_factory=dict)  # first frame's image per camera
    last_images: dict[str, bytes] = field(default_factory=dict)
    bad_control_messages: int = 0
    kind: str = DRIVE_LOG
    label_record: dict[str, str] | None = None  # the ``drivelog.label`` record of a label file
    label_count: int = 0  # messages on /labels
    damage: list[str] = field(default_factory=list)  # one line per damaged part
    # the control table attachment (format version 2): None when absent or unreadable
    has_control_table: bool = False
    control_table: ControlTable | None = None
    control_table_error: str | None = None  # why a present table could not be read


def _read_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    return (McapError, struct.error, ValueError, EOFError, OSError, zlib.error, KeyError)


def _image_data(message_data: bytes) -> bytes:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    return bytes(CompressedImage.FromString(message_data).data)


def scan_drive_log(path: Path, *, check_indexes: bool = True) -> DriveLogScan:
    """Scan a drive log (see module doc); `DriveLogFileError` when it is not a readable MCAP."""
    from mcap.reader import SeekingReader

    path = Path(path)
    why = not_an_mcap(path)
    if why is not None:
        raise DriveLogFileError(why)
    size = path.stat().st_size
    with path.open("rb") as stream:
        summary_damage = check_summary(stream, size)
        stream.seek(0)
        try:
            reader = SeekingReader(stream)
            summary = reader.get_summary()
        except _read_errors() as err:
            if summary_damage is not None:
                raise DriveLogFileError(
                    f"{path}: damaged: {summary_damage.describe()}; copy the file again, or "
                    f"recover its readable part with `drivelog ingest {path} -o DIR`"
                ) from err
            raise DriveLogFileError(
                f"{path}: not a readable MCAP file, truncated or corrupt ({err}); recover its "
                f"readable part with `drivelog ingest {path} -o DIR`"
            ) from err
        if summary is None:
            return DriveLogScan(
                path, size, False, False, False, False, {}, None, None, "no summary section"
            )
        stats = summary.statistics
        counts = {
            ch.topic: int(stats.channel_message_counts.get(cid, 0)) if stats else 0
            for cid, ch in summary.channels.items()
        }
        damage: list[str] = []
        data_damage = None
        if summary_damage is not None:
            damage.append(summary_damage.describe())
        else:
            data_damage = check_data_section(stream, size)
        record: dict[str, str] | None = None
        label_record: dict[str, str] | None = None
        try:
            for metadata in reader.iter_metadata():
                if metadata.name == METADATA_NAME:
                    record = dict(metadata.metadata)
                elif metadata.name == LABEL_METADATA_NAME:
                    label_record = dict(metadata.metadata)
        except _read_errors() as err:
            raise DriveLogFileError(f"{path}: cannot read the metadata records ({err})") from err
        meta: DriveLogMeta | None = None
        meta_error: str | None = None
        if record is None and label_record is not None:
            meta_error = "a label file, not a drive log"
        elif record is None:
            meta_error = (
                f"no '{METADATA_NAME}' metadata record (not a drive log written by drivelog)"
            )
        else:
            try:
                meta = DriveLogMeta.from_record(record, path=path)
            except ContractError as err:
                meta_error = str(err)
        scan = DriveLogScan(
            path=path,
            size_bytes=size,
            has_summary=True,
            has_chunk_indexes=bool(summary.chunk_indexes),
            has_message_indexes=all(c.message_index_offsets for c in summary.chunk_indexes),
            has_statistics=stats is not None,
            topic_counts=counts,
            record=record,
            meta=meta,
            meta_error=meta_error,
            kind=LABELS if record is None and label_record is not None else DRIVE_LOG,
            label_record=label_record,
            label_count=counts.get(LABELS_TOPIC, 0),
            damage=damage,
        )
        origin = (
            int(stats.message_start_time)
            if stats is not None and stats.message_count
            else min((int(c.message_start_time) for c in summary.chunk_indexes), default=None)
        )

        def skipped(part: DamageError) -> None:
            damage.append(part.describe(origin))

        table_index = control_table_index(summary)
        if table_index is not None:
            scan.has_control_table = True
            try:
                scan.control_table = read_control_table(stream, table_index, path)
            except DriveLogFileError as err:
                scan.control_table_error = str(err).removeprefix(f"{path}: ")
        if summary.chunk_indexes:
            try:
                _collect(
                    scan,
                    iter_chunked(stream, summary, on_damage=skipped, check_indexes=check_indexes),
                )
            except _read_errors() as err:
                raise DriveLogFileError(f"{path}: a chunk is unreadable ({err})") from err
        if data_damage is not None and not damage:  # else it only repeats what the chunks say
            damage.append(
                f"{data_damage.describe()}, though every chunk passes its own: the damage lies "
                "in the metadata record, a message index or a chunk's header"
            )
        return scan


def _collect(scan: DriveLogScan, messages: Iterator[tuple[Any, Any]]) -> None:
    cameras = scan.meta.cameras if scan.meta is not None else ()
    topics = {image_topic(c): c for c in cameras}
    times: dict[str, list[int]] = {c: [] for c in cameras}
    sequences: dict[str, list[int]] = {c: [] for c in cameras}
    rows: list[tuple[int, int, float, float, float]] = []
    last: dict[str, tuple[int, bytes]] = {}
    bad = 0
    for channel, message in messages:
        topic = channel.topic
        if topic == CONTROL_TOPIC:
            try:
                data = json.loads(message.data)
                rows.append(
                    (
                        int(message.log_time),
                        int(data["frame_index"]),
                        float(data["steering_raw"]),
                        float(data["steering_norm"]),
                        float(data["throttle"]),
                    )
                )
            except (ValueError, KeyError, TypeError):
                bad += 1
        elif topic in topics:
            camera = topics[topic]
            times[camera].append(int(message.log_time))
            sequences[camera].append(int(message.sequence))
            if message.sequence == 0 and camera not in scan.first_images:
                scan.first_images[camera] = _image_data(message.data)
            if camera not in last or message.sequence >= last[camera][0]:
                last[camera] = (int(message.sequence), message.data)
    scan.last_images = {c: _image_data(data) for c, (_s, data) in last.items()}
    scan.bad_control_messages = bad
    table = np.array(rows, dtype=np.float64).reshape(-1, 5)
    order = np.argsort(np.array([r[1] for r in rows], dtype=np.int64), kind="stable")
    scan.control_time_ns = np.array([rows[i][0] for i in order], dtype=np.int64)
    scan.frame_index = np.array([rows[i][1] for i in order], dtype=np.int64)
    scan.steering_raw = table[order, 2]
    scan.steering_norm = table[order, 3]
    scan.throttle = table[order, 4]
    for camera in cameras:
        seq = np.array(sequences[camera], dtype=np.int64)
        by_frame = np.argsort(seq, kind="stable")
        scan.images[camera] = ImageTimes(
            log_time_ns=np.array(times[camera], dtype=np.int64)[by_frame], sequence=seq[by_frame]
        )
