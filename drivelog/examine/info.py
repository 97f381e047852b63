"""`drivelog info`: what a drive log holds, as a plain dict (``--json`` prints it as is).

Keys: ``path``, ``size_bytes``, ``format_version``, ``course_id``, ``run_id``, ``vehicle``,
``environment``, ``cameras``, ``image_size`` ([width, height]), ``frames``, ``duration_s``,
``start_time_ns``, ``fps`` (``metadata``, ``median``, ``min``, ``max``: the last three from the
frame intervals), ``topics`` (messages per topic), ``steering_raw`` / ``steering_norm`` /
``throttle`` (``min``, ``max``, ``mean``), ``gaps`` (``count``, ``dropped_frames``,
``longest_s``: intervals over 1.5 frame periods), ``stereo_offset_ms`` (``median``, ``max`` of
each frame's largest camera offset from the first camera), ``steering_calibration``, ``sync``
(what ingest kept and lost), ``source`` (``file``, ``format``), ``drivelog_version``, ``extra``,
and ``kind`` ("drive log"). A label file (``label --foxglove``) gives ``kind`` "labels" and the
keys of `describe_labels`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.drive_log import GAP_OF_PERIOD
from drivelog.errors import DriveLogFileError
from drivelog.examine.scan import DRIVE_LOG, LABELS, DriveLogScan, scan_drive_log

if TYPE_CHECKING:
    from drivelog.contracts.drive_log import DriveLogMeta


def _range(values: np.ndarray) -> dict[str, float | None]:
    finite = values[np.isfinite(values)] if values.size else values
    if finite.size == 0:
        return {"min": None, "max": None, "mean": None}
    return {
        "min": float(finite.min()),
        "max": float(finite.max()),
        "mean": float(finite.mean()),
    }


def frame_rate(times_ns: np.ndarray) -> dict[str, float | None]:
    """Median, min and max frames/s over the intervals between consecutive frames."""
    steps = np.diff(times_ns.astype(np.int64)) if times_ns.size > 1 else np.zeros(0, np.int64)
    steps = steps[steps > 0]
    if steps.size == 0:
        return {"median": None, "min": None, "max": None}
    return {
        "median": 1e9 / float(np.median(steps)),
        "min": 1e9 / float(steps.max()),
        "max": 1e9 / float(steps.min()),
    }


def gaps(times_ns: np.ndarray, period_ns: float) -> dict[str, float | int]:
    """Intervals longer than 1.5 frame periods: how many, the frames they hide, the longest."""
    steps = np.diff(times_ns.astype(np.int64)) if times_ns.size > 1 else np.zeros(0, np.int64)
    if period_ns <= 0 or steps.size == 0:
        return {"count": 0, "dropped_frames": 0, "longest_s": 0.0}
    long = steps[steps > round(GAP_OF_PERIOD * period_ns)]
    dropped = np.maximum(np.rint(long / period_ns).astype(np.int64) - 1, 1)
    return {
        "count": int(long.size),
        "dropped_frames": int(dropped.sum()),
        "longest_s": float(long.max() / 1e9) if long.size else 0.0,
    }


def stereo_offsets_ns(scan: DriveLogScan) -> np.ndarray:
    """Per frame, the largest offset of another camera's image from the first camera's."""
    meta = scan.meta
    if meta is None or len(meta.cameras) < 2:
        return np.zeros(0, np.int64)
    first = scan.images.get(meta.cameras[0])
    if first is None:
        return np.zeros(0, np.int64)
    n = first.log_time_ns.size
    worst = np.zeros(n, dtype=np.int64)
    for camera in meta.cameras[1:]:
        other = scan.images.get(camera)
        if other is None or other.log_time_ns.size != n:
            return np.zeros(0, np.int64)
        worst = np.maximum(worst, np.abs(other.log_time_ns - first.log_time_ns))
    return worst


def nominal_period_ns(meta: DriveLogMeta | None, times_ns: np.ndarray) -> float:
    if meta is not None and meta.fps > 0:
        return 1e9 / meta.fps
    rate = frame_rate(times_ns)["median"]
    return 1e9 / rate if rate else 0.0


def describe_scan(scan: DriveLogScan) -> dict[str, Any]:
    meta = scan.meta
    if meta is None:
        raise DriveLogFileError(
            f"{scan.path}: {scan.meta_error}; check it with `drivelog doctor {scan.path}`"
        )
    times = scan.control_time_ns
    offsets = stereo_offsets_ns(scan)
    rate = frame_rate(times)
    return {
        "path": str(scan.path),
        "size_bytes": scan.size_bytes,
        "format_version": meta.format_version,
        "course_id": meta.course_id,
        "run_id": meta.run_id,
        "vehicle": meta.vehicle,
        "environment": meta.environment,
        "cameras": list(meta.cameras),
        "image_size": [meta.image_width, meta.image_height],
        "frames": int(times.size),
        "duration_s": float((times[-1] - times[0]) / 1e9) if times.size > 1 else 0.0,
        "start_time_ns": int(times[0]) if times.size else None,
        "fps": {"metadata": meta.fps, **rate},
        "topics": dict(sorted(scan.topic_counts.items())),
        "steering_raw": _range(scan.steering_raw),
        "steering_norm": _range(scan.steering_norm),
        "throttle": _range(scan.throttle),
        "gaps": gaps(times, nominal_period_ns(meta, times)),
        "stereo_offset_ms": {
            "median": float(np.median(offsets)) / 1e6 if offsets.size else None,
            "max": float(offsets.max()) / 1e6 if offsets.size else None,
        },
        "steering_calibration": meta.steering_calibration.to_dict(),
        "sync": meta.sync.to_dict(),
        "source": {"file": meta.source_file, "format": meta.source_format},
        "drivelog_version": meta.drivelog_version,
        "extra": meta.extra,
    }


def describe_labels(scan: DriveLogScan) -> dict[str, Any]:
    """A label file (``RUN.labels.mcap``): ``kind`` "labels", whose run, how many labels."""
    record = scan.label_record or {}
    return {
        "path": str(scan.path),
        "kind": LABELS,
        "size_bytes": scan.size_bytes,
        "course_id": record.get("course_id", ""),
        "run_id": record.get("run_id", ""),
        "status": record.get("status", ""),
        "labels": scan.label_count,
        "topics": dict(sorted(scan.topic_counts.items())),
        "drivelog_version": record.get("drivelog_version", ""),
        "written_by": "drivelog label --foxglove",
    }


def describe_drive_log(path: Path) -> dict[str, Any]:
    """What a drive log holds (see module doc), or a label file (`describe_labels`);
    `DriveLogFileError` when it is unreadable or damaged (naming the first damaged part)."""
    scan = scan_drive_log(Path(path))
    if not scan.has_summary:
        raise DriveLogFileError(
            f"{path}: the MCAP has no summary section (unfinished or truncated); recover its "
            f"readable part with `drivelog ingest {path} -o DIR`"
        )
    if scan.damage:
        more = f" (and {len(scan.damage) - 1} more damaged parts)" if len(scan.damage) > 1 else ""
        raise DriveLogFileError(
            f"{path}: damaged: {scan.damage[0]}{more}; `drivelog doctor {path}` lists them; "
            f"copy the file again, or `drivelog ingest {path} -o DIR` keeps the rest"
        )
    if scan.kind == LABELS:
        return describe_labels(scan)
    return {"kind": DRIVE_LOG, **describe_scan(scan)}
