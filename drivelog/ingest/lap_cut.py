"""Cut a drive log of repeated laps into one drive log per lap (`drivelog laps`).

`cut_session(session, out_dir, config)` reads the session's frames as thumbnails, finds the laps
(`drivelog.ingest.laps`), and writes into ``out_dir``:

- ``<run>-lNN.mcap`` for every complete lap NN = 00, 01, ... (``<run>`` is the session's run id):
  a drive log of the lap's frames, images and controls copied byte for byte, frame indexes from
  0, the session's metadata with the lap's course id and run id, its ground-truth sections
  clipped to the lap and re-indexed, and ``extra["lap"]`` saying which session and lap it came
  from and the config that cut it. `drivelog label OUT_DIR` reads them as runs of one course.
- ``<run>.laps.json``: every lap (start, stop, frames, match strength, speed against the anchor's
  lap; ``seconds``: its frames' time span, ``driven_s``: the seconds driven, that span without
  the recorder's pauses, `drivelog.ingest.laps.driven_time_s`), the partial laps left out, the
  best matches that were too weak, the config.
- ``<run>.laps.png``: the anchor's match strength over the whole drive against the seconds
  driven (pauses cut out, marked dashed) with the cuts, and the view at every lap start side by
  side (a picture to trust the cut by).

Several sessions of one course can be cut into one folder: their files do not collide. Every
file is written under a temporary name and renamed when complete; the report comes last, so a
session whose report exists is cut (a re-run skips it unless ``overwrite``).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog import __version__
from drivelog.contracts.drive_log import GroundTruthSection, SyncStats, image_topic
from drivelog.errors import DrivelogError
from drivelog.ingest.laps import (
    Lap,
    LapConfig,
    LapCut,
    LapError,
    cut_laps,
    driven_time_s,
    manual_laps,
    normalise_thumbnails,
    parse_cut,
    pauses,
    thumbnail,
    thumbnail_size,
)
from drivelog.io.atomic import atomic_open, atomic_path, write_json_atomic
from drivelog.io.paths import check_name
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.contracts.drive_log import DriveLogMeta
    from drivelog.io.drive_log import DriveLogReader

LAPS_FORMAT_VERSION: Final = 1
# The simulator's ground truth in ``meta.extra`` (`drivelog.simulate.config`), by how a lap's
# drive log keeps it: a session's laps are dropped (the lap is one of them); [start, stop)
# frame ranges are clipped to the lap and re-indexed; per-frame lists are sliced.
SESSION_KEYS: Final = (
    "ground_truth_laps",
    "ground_truth_lap_sections",
    "ground_truth_lap_speed_factors",
)
RANGE_KEYS: Final = ("ground_truth_people", "ground_truth_lookalike")
PER_FRAME_KEYS: Final = ("ground_truth_lap_position",)
LAP_KEY: Final = "lap"  # extra["lap"] of every lap's drive log
_REDUCED_GREY: Final = {8: "IMREAD_REDUCED_GRAYSCALE_8", 4: "IMREAD_REDUCED_GRAYSCALE_4"}
_REDUCED_GREY_2: Final = "IMREAD_REDUCED_GRAYSCALE_2"
_VIEW_WIDTH: Final = 160  # width of each lap start's view in laps.png, pixels


def lap_run_id(session_run_id: str, lap: int) -> str:
    """The run id (and file stem) of lap ``lap`` of a session: ``<run>-lNN``."""
    return f"{session_run_id}-l{lap:02d}"


def report_path(out_dir: Path, session_run_id: str) -> Path:
    return Path(out_dir) / f"{session_run_id}.laps.json"


def plot_path(out_dir: Path, session_run_id: str) -> Path:
    return Path(out_dir) / f"{session_run_id}.laps.png"


# -- reading --------------------------------------------------------------------------------


def _grey_flag(width: int, height: int, size: tuple[int, int]) -> int:
    """The OpenCV decode flag that reduces most in the DCT while staying >= ``size``."""
    import cv2

    for factor, name in _REDUCED_GREY.items():
        if width // factor >= size[0] and height // factor >= size[1]:
            return int(getattr(cv2, name))
    if width // 2 >= size[0] and height // 2 >= size[1]:
        return int(getattr(cv2, _REDUCED_GREY_2))
    return int(cv2.IMREAD_GRAYSCALE)


def _decode_grey(data: Any, flag: int) -> np.ndarray | None:
    import cv2

    image: np.ndarray | None = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flag)
    return image


def _image_payload(data: Any) -> Any:
    from drivelog.io.protobuf_wire import WireFormatError, read_compressed_image

    try:
        return read_compressed_image(data).data
    except WireFormatError:
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

        return CompressedImage.FromString(bytes(data)).data


def read_thumbnails(
    reader: DriveLogReader, config: LapConfig, *, progress: Progress = NULL_PROGRESS
) -> np.ndarray:
    """Every frame of one camera as a ``[N, h, w]`` uint8 grey thumbnail, decoded at 1/2, 1/4
    or 1/8 in the JPEG's DCT where that still covers the thumbnail."""
    meta = reader.meta
    camera = config.camera or meta.cameras[0]
    if camera not in meta.cameras:
        raise LapError(
            f"{reader.path}: no camera {camera!r}; the drive log has {', '.join(meta.cameras)}"
        )
    n = len(reader.controls())
    width, height = meta.image_width, meta.image_height
    size: tuple[int, int] | None = None
    flag = 0
    thumbs: np.ndarray | None = None
    seen = np.zeros(n, dtype=bool)
    with progress.task(f"thumbnails of {reader.path.name}", total=n) as bar:
        for _channel, message in reader.messages([image_topic(camera)], views=True):
            index = int(message.sequence)
            if not 0 <= index < n:
                continue
            payload = _image_payload(message.data)
            if size is None:
                if not width or not height:
                    first = _decode_grey(payload, 0)
                    if first is None:
                        raise LapError(f"{reader.path}: frame {index} has an undecodable image")
                    height, width = first.shape[:2]
                size = thumbnail_size(width, height, config.thumb_width)
                flag = _grey_flag(width, height, size)
                thumbs = np.empty((n, size[1], size[0]), dtype=np.uint8)
            grey = _decode_grey(payload, flag)
            if grey is None or thumbs is None:
                raise LapError(
                    f"{reader.path}: frame {index} of camera {camera} has an undecodable image; "
                    "re-ingest the recording (ingest skips and counts corrupt frames)"
                )
            thumbs[index] = thumbnail(grey, size)
            seen[index] = True
            bar.advance()
    if thumbs is None or not seen.all():
        missing = int(np.flatnonzero(~seen)[0]) if n else 0
        raise LapError(
            f"{reader.path}: frame {missing} has no image on camera {camera}; check it with "
            f"`drivelog doctor {reader.path}`"
        )
    return thumbs


def _fps(meta: DriveLogMeta, times_ns: np.ndarray) -> float:
    if meta.fps > 0:
        return float(meta.fps)
    steps = np.diff(times_ns)
    if steps.size and np.median(steps) > 0:
        return float(1e9 / np.median(steps))
    raise LapError("the drive log has no frame rate and too few frames to estimate one")


def _frame_at(times_ns: np.ndarray, seconds: float, what: str) -> int:
    target = int(times_ns[0]) + round(seconds * 1e9)
    frame = int(np.searchsorted(times_ns, target, side="left"))
    duration = (int(times_ns[-1]) - int(times_ns[0])) / 1e9
    if frame >= len(times_ns):
        raise LapError(f"{what} {seconds:g} s lies after the drive's end at {duration:.2f} s")
    return frame


def _cut_frames(cuts: Sequence[str], times_ns: np.ndarray) -> list[int]:
    out = []
    for text in cuts:
        kind, value = parse_cut(text)
        out.append(_frame_at(times_ns, value, "cut") if kind == "time" else int(value))
    return out


# -- writing --------------------------------------------------------------------------------


def _clip_sections(
    sections: Sequence[GroundTruthSection], start: int, stop: int
) -> tuple[GroundTruthSection, ...]:
    return tuple(
        GroundTruthSection(s.direction, max(s.start, start) - start, min(s.stop, stop) - start)
        for s in sections
        if s.start < stop and s.stop > start
    )


def _lap_sync(sync: SyncStats, times_ns: np.ndarray, fps: float, cameras: Sequence[str]) -> Any:
    from drivelog.ingest.sync import count_gaps

    gaps, dropped = count_gaps(times_ns, round(1e9 / fps) if fps > 0 else 0)
    return dataclasses.replace(
        sync,
        images_in=dict.fromkeys(cameras, len(times_ns)),
        frames_out=len(times_ns),
        unmatched={},
        corrupt_images=0,
        frames_without_control=0,
        control_samples=len(times_ns),
        gaps=gaps,
        dropped_frames=dropped,
    )


def _image_format(data: bytes) -> str:
    return "png" if data[:4] == b"\x89PNG" else "jpeg"


def _write_lap(
    reader: DriveLogReader,
    lap: Lap,
    path: Path,
    meta: DriveLogMeta,
    advance: Any,
) -> None:
    from drivelog.io.drive_log import CameraImage, DriveLogWriter

    with (
        atomic_path(path) as tmp,
        DriveLogWriter(tmp, cameras=meta.cameras, camera_models=meta.camera_models) as writer,
    ):
        for frame in reader.iter_frames(lap.start, lap.stop):
            images = [
                CameraImage(t, data, _image_format(data))
                for t, data in zip(frame.image_times_ns, frame.images, strict=True)
            ]
            writer.add_frame(
                images,
                log_time_ns=frame.log_time_ns,
                steering_raw=frame.control.steering_raw,
                steering_norm=frame.control.steering_norm,
                throttle=frame.control.throttle,
                control_time_ns=frame.control.control_time_ns,
            )
            advance(1)
        writer.finish(meta)


def _round(value: float, places: int = 4) -> float | None:
    return None if not math.isfinite(value) else round(float(value), places)


@dataclass(frozen=True, slots=True)
class LapsResult:
    """What `cut_session` did: the report it wrote (or found) and whether it skipped."""

    report: dict[str, Any]
    report_path: Path
    plot_path: Path | None  # None: matplotlib (`drivelog[plots]`) is not installed
    lap_files: tuple[Path, ...]
    skipped: bool = False

    def summary_lines(self) -> list[str]:
        """The lines `drivelog laps` prints."""
        report = self.report
        session = report["session"]
        lines = []
        if self.skipped:
            lines.append(
                f"{session['file']}: already cut ({self.report_path}); --overwrite cuts it again"
            )
        anchor = report["anchor"]
        how = {"auto": "chosen", "given": "given", "manual": "manual cuts"}[anchor["chosen"]]
        where = (
            "manual cuts"
            if anchor["frame"] is None
            else f"every lap starts at frame {anchor['frame']} ({anchor['time_s']:.2f} s, {how})"
        )
        lines.append(
            f"{session['file']}: {len(report['laps'])} laps of course {report['course_id']}; "
            f"{where}"
        )
        for lap in report["laps"]:
            strength = "-" if lap["strength"] is None else f"{lap['strength']:.2f}"
            lines.append(
                f"  {lap['run_id']}: frames {lap['start_frame']}-{lap['stop_frame']} "
                f"({lap['frames']} frames, {_duration(lap)}), match strength {strength}"
            )
        lines.extend(
            f"  partial lap {part['where']}: frames {part['start_frame']}-"
            f"{part['stop_frame']} ({_duration(part)}), left out"
            for part in report["partial"]
        )
        picture = (
            f"picture {self.plot_path}"
            if self.plot_path is not None
            else "no picture (drawing laps.png needs matplotlib: pip install 'drivelog[plots]')"
        )
        lines.append(f"report {self.report_path}, {picture}")
        return lines


def _duration(lap: dict[str, Any]) -> str:
    """A lap's seconds for the summary: its frames' time span, and the seconds driven where the
    recorder paused in it (an older report has no ``driven_s``)."""
    span, driven = lap["seconds"], lap.get("driven_s")
    if driven is None or abs(span - driven) < 0.01:
        return f"{span:.2f} s"
    return f"{span:.2f} s, {driven:.2f} s driven, the rest recorder pauses"


def _report(
    *,
    session: Path,
    meta: DriveLogMeta,
    course: str,
    cut: LapCut,
    config: LapConfig,
    times_ns: np.ndarray,
    fps: float,
    files: Sequence[Path],
) -> dict[str, Any]:
    t0 = int(times_ns[0])

    def seconds(frame: int) -> float:
        # a lap's stop is the next lap's start; the drive's end is one period after its last frame
        if frame >= len(times_ns):
            return (int(times_ns[-1]) - t0) / 1e9 + 1.0 / fps
        return (int(times_ns[frame]) - t0) / 1e9

    driven = driven_time_s(times_ns, fps)

    def driven_s(a: int, b: int) -> float | None:
        return _round(float(driven[min(b, len(times_ns))] - driven[a]))

    paused = pauses(times_ns, fps)
    laps = []
    speed = dict(
        zip([lap.start for lap in cut.laps if lap.complete], cut.speed_ratio, strict=False)
    )
    for lap, path in zip(cut.complete, files, strict=True):
        laps.append(
            {
                "lap": lap.index,
                "run_id": path.stem,
                "file": path.name,
                "start_frame": lap.start,
                "stop_frame": lap.stop,
                "frames": lap.frames,
                "start_time_s": _round(seconds(lap.start)),
                "stop_time_s": _round(seconds(lap.stop)),
                "seconds": _round(seconds(lap.stop) - seconds(lap.start)),
                "driven_s": driven_s(lap.start, lap.stop),
                "pauses": int(np.count_nonzero((paused > lap.start) & (paused <= lap.stop))),
                "strength": _round(lap.strength),
                "speed_ratio": _round(speed.get(lap.start, math.nan), 3),
            }
        )
    partial = [
        {
            "where": "before the first lap" if lap.start == 0 else "after the last lap",
            "start_frame": lap.start,
            "stop_frame": lap.stop,
            "frames": lap.frames,
            "seconds": _round(seconds(lap.stop) - seconds(lap.start)),
            "driven_s": driven_s(lap.start, lap.stop),
        }
        for lap in cut.laps
        if not lap.complete
    ]
    anchor = None if cut.anchor < 0 else cut.anchor
    return {
        "format_version": LAPS_FORMAT_VERSION,
        "drivelog_version": __version__,
        "session": {
            "file": session.name,
            "course_id": meta.course_id,
            "run_id": meta.run_id,
            "frames": len(times_ns),
            "fps": _round(fps),
            "seconds": _round(seconds(len(times_ns))),
            "driven_s": driven_s(0, len(times_ns)),
            "pauses": len(paused),
        },
        "course_id": course,
        "anchor": {
            "frame": anchor,
            "time_s": None if anchor is None else _round(seconds(anchor)),
            "chosen": "manual" if anchor is None else ("auto" if cut.anchor_chosen else "given"),
            "sequence_frames": cut.sequence_frames,
            "separation_frames": cut.separation_frames,
        },
        "laps": laps,
        "partial": partial,
        "weaker_matches": [
            {"frame": f, "time_s": _round(seconds(f)), "strength": _round(s)}
            for f, s in cut.rejected
        ],
        "config": config.to_dict(),
    }


def _lap_meta(
    *,
    meta: DriveLogMeta,
    session: Path,
    lap: Lap,
    run_id: str,
    course: str,
    config: LapConfig,
    times_ns: np.ndarray,
    fps: float,
) -> DriveLogMeta:
    extra = _lap_extra(meta.extra, lap)
    extra[LAP_KEY] = {
        "session_file": session.name,
        "session_course_id": meta.course_id,
        "session_run_id": meta.run_id,
        "lap": lap.index,
        "start_frame": lap.start,
        "stop_frame": lap.stop,
        "strength": _round(lap.strength),
        "config": config.to_dict(),
    }
    return dataclasses.replace(
        meta,
        course_id=course,
        run_id=run_id,
        frame_count=lap.frames,
        sync=_lap_sync(meta.sync, times_ns[lap.start : lap.stop], fps, meta.cameras),
        ground_truth=_clip_sections(meta.ground_truth, lap.start, lap.stop),
        extra=extra,
        drivelog_version="",
    )


def _lap_extra(extra: dict[str, Any], lap: Lap) -> dict[str, Any]:
    """A lap's ``meta.extra``: the session's, its frame-indexed ground truth cut to the lap."""
    out: dict[str, Any] = {}
    for key, value in extra.items():
        if key in SESSION_KEYS:
            continue
        if key in RANGE_KEYS and isinstance(value, list):
            out[key] = [
                [max(int(a), lap.start) - lap.start, min(int(b), lap.stop) - lap.start]
                for a, b in value
                if int(a) < lap.stop and int(b) > lap.start
            ]
        elif key in PER_FRAME_KEYS and isinstance(value, list):
            out[key] = value[lap.start : lap.stop]
        else:
            out[key] = value
    return out


def _old_lap_files(out_dir: Path, receipt: Path) -> list[Path]:
    import json

    try:
        old = json.loads(receipt.read_text())
        names = [str(lap["file"]) for lap in old.get("laps", [])]
    except (OSError, ValueError, TypeError, KeyError):
        return []
    return [out_dir / check_name(name, what=f"{receipt} lap file") for name in names]


def _placed(config: LapConfig, times_ns: np.ndarray) -> tuple[int | None, list[int] | None]:
    n = len(times_ns)
    if config.cuts:
        cuts = _cut_frames(config.cuts, times_ns)
        bad = [f for f in cuts if not 0 <= f < n]
        if bad:
            raise LapError(f"cut at frame {bad[0]} lies outside the drive's frames 0..{n - 1}")
        return None, cuts
    anchor = config.start_frame
    if config.start_time_s is not None:
        anchor = _frame_at(times_ns, config.start_time_s, "start time")
    if anchor is not None and anchor >= n:
        raise LapError(f"start frame {anchor} lies outside the drive's frames 0..{n - 1}")
    return anchor, None


def _placed_frames(
    session: Path, config: LapConfig, times_ns: np.ndarray
) -> tuple[int | None, list[int] | None]:
    """(anchor, cuts) in frames as ``config`` gives them (None: chosen / not cut by hand),
    checked against the drive's frames before any image is decoded."""
    try:
        return _placed(config, times_ns)
    except LapError as err:
        raise LapError(f"{session}: {err}") from err


def _find(
    session: Path,
    features: np.ndarray,
    config: LapConfig,
    placed: tuple[int | None, list[int] | None],
    fps: float,
) -> LapCut:
    """The laps by ``config``'s way of cutting; errors name the session."""
    anchor, cuts = placed
    try:
        if cuts is not None:
            return manual_laps(features, cuts, config, fps=fps)
        return cut_laps(features, config, fps=fps, anchor=anchor)
    except LapError as err:
        raise LapError(f"{session}: {err}") from err


def cut_session(
    session: Path,
    out_dir: Path,
    config: LapConfig,
    *,
    overwrite: bool = False,
    progress: Progress = NULL_PROGRESS,
) -> LapsResult:
    """Find the laps of drive log ``session`` and write them into ``out_dir`` (module docstring).

    A session already cut into ``out_dir`` (its report exists) is skipped unless ``overwrite``;
    overwriting removes laps of the old report that the new cut does not write again.
    """
    import json

    from drivelog.io.drive_log import DriveLogReader

    session = Path(session)
    out_dir = Path(out_dir)
    with DriveLogReader(session) as reader:
        meta = reader.meta
        stem = check_name(meta.run_id, what=f"{session} run id")
        course = check_name(config.course or meta.course_id, what="course id")
        receipt = report_path(out_dir, stem)
        picture = plot_path(out_dir, stem)
        if receipt.exists() and not overwrite:
            try:
                report = json.loads(receipt.read_text())
            except (OSError, ValueError) as err:
                raise LapError(
                    f"{receipt}: unreadable laps report ({err}); pass --overwrite to cut again"
                ) from err
            cut_from = report.get("session", {}) if isinstance(report, dict) else {}
            ours = {"file": session.name, "course_id": meta.course_id, "run_id": meta.run_id}
            theirs = {key: cut_from.get(key) for key in ours}
            if theirs != ours:
                raise LapError(
                    f"{receipt}: {out_dir} already holds the laps of another session with run id "
                    f"{stem} ({theirs['file']}, course {theirs['course_id']}); cut each session "
                    "into its own folder, give it its own run id (`drivelog ingest --run`), or "
                    "pass --overwrite to replace those laps"
                )
            return LapsResult(
                report=report,
                report_path=receipt,
                plot_path=picture if picture.exists() else None,
                lap_files=tuple(_old_lap_files(out_dir, receipt)),
                skipped=True,
            )
        times_ns = reader.controls().log_time_ns
        if len(times_ns) == 0:
            raise LapError(f"{session}: the drive log has no frames")
        fps = _fps(meta, times_ns)
        placed = _placed_frames(session, config, times_ns)
        features = normalise_thumbnails(read_thumbnails(reader, config, progress=progress))
        with progress.task("find laps", total=1) as finding:
            cut = _find(session, features, config, placed, fps)
            finding.advance()
        complete = cut.complete
        files = [out_dir / f"{lap_run_id(stem, lap.index)}.mcap" for lap in complete]
        stale = [p for p in _old_lap_files(out_dir, receipt) if p not in files]
        total = sum(lap.frames for lap in complete)
        with progress.task(f"write {len(files)} laps", total=total) as bar:
            for lap, path in zip(complete, files, strict=True):
                lap_meta = _lap_meta(
                    meta=meta,
                    session=session,
                    lap=lap,
                    run_id=path.stem,
                    course=course,
                    config=config,
                    times_ns=times_ns,
                    fps=fps,
                )
                _write_lap(reader, lap, path, lap_meta, bar.advance)
        report = _report(
            session=session,
            meta=meta,
            course=course,
            cut=cut,
            config=config,
            times_ns=times_ns,
            fps=fps,
            files=files,
        )
        views = _start_views(reader, [lap.start for lap in complete], config)
    drawn: Path | None = None
    if importlib.util.find_spec("matplotlib") is not None:  # the `plots` extra
        plot_laps(cut, report, views, picture, times_ns=times_ns)
        drawn = picture
    else:  # a picture of an earlier cut would not show these laps
        picture.unlink(missing_ok=True)
    for path in stale:
        path.unlink(missing_ok=True)
    write_json_atomic(receipt, report)
    return LapsResult(report=report, report_path=receipt, plot_path=drawn, lap_files=tuple(files))


def run_laps(
    session: Path,
    out_dir: Path,
    config: LapConfig,
    *,
    overwrite: bool = False,
    progress: Progress = NULL_PROGRESS,
) -> LapsResult:
    """`cut_session` with every unexpected library error named after the session."""
    try:
        return cut_session(session, out_dir, config, overwrite=overwrite, progress=progress)
    except DrivelogError:
        raise
    except OSError as err:
        raise LapError(f"{session}: {err.strerror or err} ({err.filename or out_dir})") from err


# -- the picture ----------------------------------------------------------------------------


def _start_views(
    reader: DriveLogReader, starts: Sequence[int], config: LapConfig
) -> list[np.ndarray]:
    """The matched camera's RGB image at each lap start, about `_VIEW_WIDTH` wide."""
    import cv2

    camera = config.camera or reader.meta.cameras[0]
    k = reader.meta.cameras.index(camera)
    views = []
    for start in starts:
        for frame in reader.iter_frames(start, start + 1):
            image = cv2.imdecode(np.frombuffer(frame.images[k], dtype=np.uint8), cv2.IMREAD_COLOR)
            if image is None:
                continue
            h, w = image.shape[:2]
            size = (_VIEW_WIDTH, max(round(_VIEW_WIDTH * h / w), 1))
            views.append(cv2.resize(image, size, interpolation=cv2.INTER_AREA)[:, :, ::-1])
    return views


def plot_laps(
    cut: LapCut,
    report: dict[str, Any],
    views: Sequence[np.ndarray],
    out_path: Path,
    *,
    times_ns: np.ndarray,
) -> Path:
    """laps.png: the anchor's match strength over the drive (grey below the threshold), the cuts
    (gold) with each lap's number and strength, the partial laps shaded, and below it the view
    at every lap start side by side. Byte-identical for the same input."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # the backend stays the caller's
    from matplotlib.figure import Figure

    fps = float(report["session"]["fps"] or 0.0)
    seconds = driven_time_s(times_ns, fps)[: len(times_ns)]
    paused = pauses(times_ns, fps)
    n_views = max(len(views), 1)
    figure = Figure(figsize=(12.0, 6.2), dpi=110, layout="constrained")
    grid = figure.add_gridspec(2, n_views, height_ratios=[2.2, 1.0])
    axis = figure.add_subplot(grid[0, :])
    strength = np.where(cut.curve > -1.0, np.minimum(cut.strength, 1.05), np.nan)
    axis.plot(seconds, strength, color="#1f5fb4", linewidth=0.9, label="match with the anchor")
    threshold = float(report["config"]["min_strength"])
    if cut.anchor >= 0:
        axis.axhline(threshold, color="#d62728", linestyle=":", label=f"min strength {threshold:g}")
    for part in report["partial"]:
        stop = min(part["stop_frame"], len(seconds) - 1)
        axis.axvspan(
            seconds[part["start_frame"]], seconds[stop], color="#7f7f7f", alpha=0.2, linewidth=0
        )
    for k, lap in enumerate(report["laps"]):
        x = seconds[lap["start_frame"]]
        axis.axvline(x, color="#e6b800", linewidth=1.6, label="lap start" if k == 0 else None)
        strength_text = "" if lap["strength"] is None else f" {lap['strength']:.2f}"
        axis.text(x, 1.08, f"l{lap['lap']:02d}{strength_text}", fontsize=7, ha="left", va="bottom")
    marked = [(lap["start_frame"], lap["strength"]) for lap in report["laps"]]
    marked = [(f, v) for f, v in marked if v is not None]
    if marked:  # a lap start's own strength (a line through one frame's spike may hide it)
        axis.plot(
            [seconds[f] for f, _ in marked], [v for _, v in marked], "o", color="#e6b800", ms=4
        )
    if report["laps"]:
        last = report["laps"][-1]["stop_frame"]
        if last < len(seconds):
            axis.axvline(seconds[last], color="#e6b800", linewidth=1.6)
    for frame, value in cut.rejected:
        axis.plot(seconds[frame], value, "x", color="#d62728", markersize=6)
    for k, frame in enumerate(paused.tolist()):
        axis.axvline(
            seconds[frame],
            color="#7f7f7f",
            linestyle="--",
            linewidth=0.7,
            label="recorder paused (cut out)" if k == 0 else None,
        )
    session = report["session"]
    anchor = report["anchor"]
    title = f"{session['file']}: {len(report['laps'])} laps"
    if anchor["frame"] is not None:
        title += f", every lap starts at the view of frame {anchor['frame']}"
        axis.plot(seconds[cut.anchor], 1.0, "v", color="#e6b800", markersize=8)
    axis.set_title(title, fontsize=10)
    axis.set_xlabel(
        "seconds driven (recorder pauses cut out); grey: partial laps, left out; x: weaker matches"
    )
    axis.set_ylabel("match strength")
    axis.set_ylim(
        min(float(np.nanmin(strength)) if np.isfinite(strength).any() else 0, 0) - 0.05, 1.2
    )
    axis.set_xlim(0, max(float(seconds[-1]), 1e-3))
    axis.legend(loc="lower right", fontsize=7)
    for k in range(n_views):
        view_axis = figure.add_subplot(grid[1, k])
        view_axis.set_xticks([])
        view_axis.set_yticks([])
        if k < len(views):
            view_axis.imshow(views[k])
            lap = report["laps"][k]
            view_axis.set_title(f"l{lap['lap']:02d} @ {lap['start_frame']}", fontsize=7)
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    with atomic_open(out_path) as handle:
        handle.write(buffer.getvalue())
    return out_path
