"""`drivelog doctor`: what is wrong with a drive log, one `Problem` per finding.

An **error** makes the file unusable for later stages (they would fail or learn from wrong data);
a **warning** leaves it usable. The checks, in order:

- structure: a readable MCAP with a summary section, chunk indexes, message indexes and
  statistics (a file without them was not finished: recover it with ``drivelog ingest``);
- metadata: the ``drivelog`` record exists, parses, and has this drivelog's format version;
- topics: an image topic per camera the metadata lists, and ``/control``;
- frames: at least one; every camera and the control topic hold one message per frame, frame
  indexes run 0..N-1; control values are finite numbers;
- time: frame times never go back;
- images: the first and last frame's images decode and have the metadata's size;
- stereo sync: each camera's image within the sync tolerance of the first camera's;
- gaps: frame intervals over 1.5 periods (frames the recorder dropped);
- steering: raw values within the calibration's range, and the normalised values agree with it;
- frame rate: the metadata's fps within 10 % of the measured median;
- control table (format version 2, the ``drivelog.controls`` attachment): present, readable, and
  holding exactly the ``/control`` messages' values frame by frame (steering readers use the
  table; a viewer shows the messages). A version 1 drive log has none: a note says so.

Before all of these, integrity: the summary's CRC, the data section's CRC (the metadata record,
message indexes and chunk headers; drive logs carry it), every chunk's CRC, record header and
record lengths, and every chunk's message index records; each damaged part is an error naming its
byte range and the time span it held (the frame checks are then skipped: they would only repeat
it).
``deep`` also decodes every image of every frame. A label file (``RUN.labels.mcap``, written by
``drivelog label --foxglove``) is checked for integrity and reported as a note, not a problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from drivelog.contracts.drive_log import (
    CONTROL_TABLE_ATTACHMENT,
    CONTROL_TOPIC,
    READABLE_DRIVE_LOG_VERSIONS,
    image_topic,
)
from drivelog.errors import DriveLogFileError
from drivelog.examine.info import frame_rate, gaps, nominal_period_ns, stereo_offsets_ns
from drivelog.examine.scan import LABELS, DriveLogScan, scan_drive_log

if TYPE_CHECKING:
    from drivelog.contracts.drive_log import DriveLogMeta

ERROR: Final = "error"
WARNING: Final = "warning"
NOTE: Final = "note"  # what a file is, no problem
FPS_TOLERANCE: Final = 0.10
NORM_TOLERANCE: Final = 1e-6


@dataclass(frozen=True, slots=True)
class Problem:
    """One finding: ``severity`` is "error" (unusable), "warning" (usable) or "note" (what the
    file is; no problem)."""

    severity: str
    check: str
    message: str

    def line(self, path: Path | str) -> str:
        return f"{path}: {self.severity}: {self.message}"


def exit_code(problems: list[Problem]) -> int:
    """0 clean, 1 unusable (any error), 3 usable with warnings."""
    if any(p.severity == ERROR for p in problems):
        return 1
    return 3 if any(p.severity == WARNING for p in problems) else 0


def check_drive_log(path: Path, *, deep: bool = False) -> list[Problem]:
    """Every problem found in the drive log at ``path`` (an empty list when it is clean); with
    ``deep``, every image is decoded too."""
    path = Path(path)
    try:
        scan = scan_drive_log(path)
    except DriveLogFileError as err:
        return [Problem(ERROR, "structure", str(err).removeprefix(f"{path}: "))]
    problems = _structure(scan) + _damage(scan)
    if not scan.has_summary or scan.damage or scan.kind == LABELS:
        return problems
    meta = scan.meta
    if meta is None:
        problems.append(Problem(ERROR, "metadata", scan.meta_error or "no metadata"))
        return problems
    problems.extend(_topics(scan, meta))
    frames = _frames(scan, meta)
    problems.extend(frames)
    if any(p.severity == ERROR for p in frames):
        return problems
    problems.extend(_time(scan))
    problems.extend(_images(scan, meta))
    problems.extend(_stereo(scan, meta))
    problems.extend(_gaps(scan, meta))
    problems.extend(_steering(scan, meta))
    problems.extend(_frame_rate(scan, meta))
    problems.extend(_control_table(scan, meta))
    if deep and not any(p.severity == ERROR for p in problems):
        problems.extend(_every_image(path, meta))
    return problems


def _damage(scan: DriveLogScan) -> list[Problem]:
    """Each damaged part an error; a clean label file a note saying what it is."""
    out = [
        Problem(ERROR, "damage", f"damaged: {line}; copy the file again or re-ingest it")
        for line in scan.damage
    ]
    if scan.kind == LABELS and not out and scan.has_summary:
        record = scan.label_record or {}
        course, run = record.get("course_id", "?"), record.get("run_id", "?")
        drive_log = scan.path.name.removesuffix(".labels.mcap") + ".mcap"
        out.append(
            Problem(
                NOTE,
                "kind",
                f"a label file written by `drivelog label --foxglove` (course {course}, run "
                f"{run}, {scan.label_count} frame labels, status {record.get('status', '?')}), "
                f"not a drive log; open it in Foxglove beside {drive_log}",
            )
        )
    return out


def _every_image(path: Path, meta: DriveLogMeta) -> list[Problem]:
    """Decode every image (``--deep``): those that do not decode, or not at the metadata's size."""
    import cv2

    from drivelog.io.drive_log import DriveLogReader

    bad: list[tuple[int, str]] = []
    wrong_size: list[tuple[int, str]] = []
    total = 0
    try:
        with DriveLogReader(path) as reader:
            for frame in reader.iter_frames():
                for camera, data in zip(meta.cameras, frame.images, strict=True):
                    total += 1
                    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
                    if image is None:
                        bad.append((frame.index, camera))
                    elif meta.image_width and image.shape[:2] != (
                        meta.image_height,
                        meta.image_width,
                    ):
                        wrong_size.append((frame.index, camera))
    except DriveLogFileError as err:
        return [Problem(ERROR, "images", str(err).removeprefix(f"{path}: "))]
    out = []
    for found, what in ((bad, "do not decode"), (wrong_size, "are not at the metadata's size")):
        if found:
            first, camera = found[0]
            out.append(
                Problem(
                    ERROR,
                    "images",
                    f"{len(found)} of {total} images {what} (the first: frame {first}, {camera})",
                )
            )
    return out


def _structure(scan: DriveLogScan) -> list[Problem]:
    if not scan.has_summary:
        return [
            Problem(
                ERROR,
                "structure",
                "no summary section (the writer never finished: truncated or killed); recover "
                f"the readable part with `drivelog ingest {scan.path} -o DIR`",
            )
        ]
    out = []
    if not scan.has_chunk_indexes:
        out.append(Problem(ERROR, "structure", "no chunk indexes: frames cannot be read by index"))
    elif not scan.has_message_indexes:
        out.append(Problem(WARNING, "structure", "chunks lack message indexes (slower reads)"))
    if not scan.has_statistics:
        out.append(Problem(WARNING, "structure", "no statistics record (message counts unknown)"))
    return out


def _topics(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    if meta.format_version not in READABLE_DRIVE_LOG_VERSIONS:  # from_record refuses others
        return [Problem(ERROR, "metadata", f"format version {meta.format_version}")]
    required = [image_topic(c) for c in meta.cameras] + [CONTROL_TOPIC]
    missing = [t for t in required if t not in scan.topic_counts]
    if missing:
        return [Problem(ERROR, "topics", f"required topics missing: {', '.join(missing)}")]
    return []


def _frames(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    n = int(scan.frame_index.size)
    out: list[Problem] = []
    if n == 0:
        return [Problem(ERROR, "frames", "no frames")]
    if scan.bad_control_messages:
        out.append(
            Problem(ERROR, "frames", f"{scan.bad_control_messages} control messages do not parse")
        )
    if not np.array_equal(scan.frame_index, np.arange(n)):
        out.append(Problem(ERROR, "frames", f"control frame indexes are not 0..{n - 1}"))
    if meta.frame_count and meta.frame_count != n:
        out.append(
            Problem(ERROR, "frames", f"metadata says {meta.frame_count} frames, /control has {n}")
        )
    for camera in meta.cameras:
        times = scan.images.get(camera)
        count = 0 if times is None else int(times.sequence.size)
        if count != n:
            out.append(
                Problem(ERROR, "frames", f"{image_topic(camera)} has {count} images for {n} frames")
            )
        elif times is not None and not np.array_equal(times.sequence, np.arange(n)):
            out.append(Problem(ERROR, "frames", f"{image_topic(camera)} frame indexes have holes"))
    bad = ~np.isfinite(scan.steering_raw) | ~np.isfinite(scan.steering_norm)
    bad |= ~np.isfinite(scan.throttle)
    if bad.any():
        out.append(Problem(ERROR, "frames", f"{int(bad.sum())} frames hold a non-finite control"))
    return out


def _time(scan: DriveLogScan) -> list[Problem]:
    steps = np.diff(scan.control_time_ns)
    back = np.flatnonzero(steps < 0)
    if back.size:
        return [
            Problem(
                ERROR,
                "time",
                f"frame times go back {back.size} times (first at frame {int(back[0]) + 1})",
            )
        ]
    return []


def _images(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    import cv2

    out = []
    for which, images in (("first", scan.first_images), ("last", scan.last_images)):
        for camera in meta.cameras:
            data = images.get(camera)
            decoded = (
                None
                if data is None
                else cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            )
            if decoded is None:
                out.append(Problem(ERROR, "images", f"the {which} {camera} image does not decode"))
                continue
            height, width = decoded.shape[:2]
            if meta.image_width and (width, height) != (meta.image_width, meta.image_height):
                out.append(
                    Problem(
                        ERROR,
                        "images",
                        f"the {which} {camera} image is {width}x{height}, the metadata says "
                        f"{meta.image_width}x{meta.image_height}",
                    )
                )
    return out


def _stereo(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    offsets = stereo_offsets_ns(scan)
    if offsets.size == 0:
        return []
    tolerance = meta.sync.tolerance_ns or 0.5 * nominal_period_ns(meta, scan.control_time_ns)
    late = offsets > tolerance
    if not late.any():
        return []
    return [
        Problem(
            WARNING,
            "stereo",
            f"{int(late.sum())} frames have cameras more than {tolerance / 1e6:.1f} ms apart "
            f"(worst {offsets.max() / 1e6:.1f} ms)",
        )
    ]


def _gaps(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    found = gaps(scan.control_time_ns, nominal_period_ns(meta, scan.control_time_ns))
    if not found["count"]:
        return []
    return [
        Problem(
            WARNING,
            "gaps",
            f"{found['count']} time gaps hide about {found['dropped_frames']} dropped frames "
            f"(longest {found['longest_s']:.2f} s)",
        )
    ]


def _steering(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    calibration = meta.steering_calibration
    low, high = sorted((calibration.raw_left, calibration.raw_right))
    raw = scan.steering_raw
    out = []
    outside = (raw < low) | (raw > high)
    if outside.any():
        out.append(
            Problem(
                WARNING,
                "steering",
                f"{int(outside.sum())} frames' raw steering lies outside the calibration "
                f"[{low:g}, {high:g}] (seen {raw.min():g}..{raw.max():g}); check the calibration",
            )
        )
    disagree = np.abs(calibration.normalise(raw) - scan.steering_norm) > NORM_TOLERANCE
    if disagree.any():
        out.append(
            Problem(
                WARNING,
                "steering",
                f"{int(disagree.sum())} frames' steering_norm disagrees with the calibration",
            )
        )
    return out


def _frame_rate(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    median = frame_rate(scan.control_time_ns)["median"]
    if not median or meta.fps <= 0:
        return []
    if abs(median - meta.fps) > FPS_TOLERANCE * meta.fps:
        return [
            Problem(
                WARNING,
                "fps",
                f"metadata says {meta.fps:.2f} fps, the frames run at {median:.2f} fps (median)",
            )
        ]
    return []


def _control_table(scan: DriveLogScan, meta: DriveLogMeta) -> list[Problem]:
    """The control table against the /control messages (the frame checks passed)."""
    name = CONTROL_TABLE_ATTACHMENT
    if scan.control_table_error is not None:
        return [Problem(ERROR, "controls", f"{scan.control_table_error}; re-ingest the drive log")]
    table = scan.control_table
    if table is None:
        if meta.format_version < 2:
            return [
                Problem(
                    NOTE,
                    "controls",
                    f"format version {meta.format_version}: no control table ({name}), so "
                    "reading the steering reads every chunk; `drivelog ingest` of this file "
                    "writes one",
                )
            ]
        return [
            Problem(
                WARNING,
                "controls",
                f"no control table ({name}) in a version {meta.format_version} drive log: "
                "steering is read from /control (every chunk); re-ingest the file to add it",
            )
        ]
    n = int(scan.frame_index.size)
    if len(table) != n:
        return [
            Problem(
                ERROR,
                "controls",
                f"the control table ({name}) holds {len(table)} frames, /control {n}; "
                "re-ingest the drive log",
            )
        ]
    differ = (
        (table.log_time_ns != scan.control_time_ns)
        | (table.steering_raw != scan.steering_raw)
        | (table.steering_norm != scan.steering_norm)
        | (table.throttle != scan.throttle)
    )
    if differ.any():
        first = int(np.flatnonzero(differ)[0])
        return [
            Problem(
                ERROR,
                "controls",
                f"the control table ({name}) disagrees with /control at {int(differ.sum())} "
                f"frames (the first: frame {first}); re-ingest the drive log",
            )
        ]
    return []
