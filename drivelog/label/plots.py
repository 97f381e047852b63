"""Figures of the split, in the style of the paper's "section splitting" figure (matplotlib, Agg).

`plot_sections`: one run's normalised steering over frames (blue), the +-turn and +-peak
thresholds (red dotted guides), section starts (gold lines), each section end shaded red and its
training buffer shaded grey, the direction of each section written above it. With the heading
rule (a ``heading`` trace) it also draws the heading rate the rule thresholded (orange, with its
+-edge and +-peak guides) and, in a panel below, the cumulative heading in full-lock seconds with
every candidate turn shaded and its heading change written on it (a turn in its direction's
colour, a rejected candidate in grey with the reason), so a user sees why a turn was found.

`plot_course`: the runs of one course overlaid, aligned by section (each section stretched to the
course's median length, so the runs' section boundaries coincide), above a strip per run that
shows its sections in its own frames. Runs that disagree with the course are drawn in the strip
only, marked "inconsistent". A course labelled by the heading rule overlays each run's heading
rate (the steering averaged over ``heading_window_s``) instead of its taps.

The same input gives byte-identical PNG files (no software/date metadata; Agg is deterministic).
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog.contracts.dataset import Direction, RunStatus
from drivelog.contracts.sections import Section
from drivelog.errors import LabelError
from drivelog.io.atomic import atomic_open
from drivelog.io.dataset import Dataset, read_dataset
from drivelog.label.config import LabelConfig, Rule, course_label_config
from drivelog.label.options import smooth_steering

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from drivelog.label.heading import HeadingTrace

STEERING_COLOR: Final = "#1f5fb4"
GUIDE_COLOR: Final = "#d62728"
START_COLOR: Final = "#e6b800"
END_COLOR: Final = "#d62728"
BUFFER_COLOR: Final = "#7f7f7f"
HEADING_COLOR: Final = "#ff7f0e"
DIRECTION_COLORS: Final = {
    Direction.STRAIGHT: "#d9d9d9",
    Direction.LEFT: "#8172b3",
    Direction.RIGHT: "#55a868",
}
_LETTER: Final = {Direction.STRAIGHT: "S", Direction.LEFT: "L", Direction.RIGHT: "R"}
DPI: Final = 110


def _figure(width: float, height: float, rows: int = 1, ratios: Sequence[int] = (1,)) -> Any:
    from matplotlib.figure import Figure  # drawn on an Agg canvas: the backend stays the caller's

    figure = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    axes = figure.subplots(rows, 1, gridspec_kw={"height_ratios": list(ratios)}, squeeze=False)
    return figure, [a[0] for a in axes]


def _save(figure: Any, out_path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(out_path) as handle:
        handle.write(buffer.getvalue())
    return out_path


def _guides(axis: Any, config: LabelConfig, *, heading: bool = False) -> None:
    levels = [(config.turn_threshold, "turn", GUIDE_COLOR)]
    if heading:
        levels += [
            (config.heading_edge, "heading edge", HEADING_COLOR),
            (config.heading_peak, "heading peak", HEADING_COLOR),
        ]
    else:
        levels.append((config.peak_threshold, "peak", GUIDE_COLOR))
    for level, name, color in levels:
        for sign in (1, -1):
            axis.axhline(
                sign * level,
                color=color,
                linestyle=":",
                linewidth=1.0,
                label=f"+-{level:g} ({name})" if sign == 1 else None,
            )


def _heading_panel(axis: Any, trace: HeadingTrace, config: LabelConfig, n: int) -> None:
    """The cumulative heading with every candidate turn shaded and its heading change."""
    for candidate in trace.candidates:
        turn = candidate.turn is not None
        direction = Direction.RIGHT if candidate.code > 0 else Direction.LEFT
        color = DIRECTION_COLORS[direction] if turn else BUFFER_COLOR
        axis.axvspan(
            candidate.start - 0.5,
            candidate.stop - 0.5,
            color=color,
            alpha=0.3 if turn else 0.15,
            linewidth=0,
        )
        why = ""
        if not turn:
            short = candidate.heading_s < config.turn_heading_s
            why = " < turn" if short else " (rate < peak)"
        axis.text(
            (candidate.start + candidate.stop - 1) / 2,
            0.98,
            f"{candidate.heading_s:.2f}{why}",
            transform=axis.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=7,
            color="#333333" if turn else "#7f7f7f",
        )
    axis.plot(np.arange(n), trace.heading_s, color=HEADING_COLOR, linewidth=1.3, label="heading")
    axis.set_xlim(-0.5, n - 0.5)
    axis.set_xlabel("frame")
    axis.set_ylabel("heading, full-lock s")
    axis.set_title(
        f"heading change of each candidate, full-lock s (a turn: >= {config.turn_heading_s:g} "
        f"and a rate of +-{config.heading_peak:g}; window {config.heading_window_s:g} s = "
        f"{trace.window_frames} frames)",
        fontsize=8,
    )


def plot_sections(
    steering_norm: np.ndarray,
    sections: Sequence[Section],
    out_path: Path,
    *,
    config: LabelConfig | None = None,
    title: str = "",
    heading: HeadingTrace | None = None,
) -> Path:
    """Draw one run's split (see the module docstring) and write it as a PNG to ``out_path``.

    ``heading`` is the heading rule's trace (`drivelog.label.run_sections.RunSplit.heading`); with
    it the figure shows the heading rate and a heading panel below.
    """
    config = config or LabelConfig()
    steering = np.asarray(steering_norm, dtype=np.float64)
    n = int(steering.shape[0])
    if n == 0 or not sections:
        raise LabelError(f"{out_path}: nothing to plot (no frames)")
    width = max(8.0, min(24.0, n / 60.0))
    if heading is None:
        figure, (axis,) = _figure(width, 3.8)
    else:
        figure, (axis, lower) = _figure(width, 6.2, 2, (3, 2))
        _heading_panel(lower, heading, config, n)
    frames = np.arange(n)
    for k, s in enumerate(sections):
        end_start = s.end_start(config.end_frames)
        buffer_start = s.buffer_start(config.end_frames, config.buffer_frames)
        axis.axvspan(
            end_start - 0.5,
            s.stop - 0.5,
            color=END_COLOR,
            alpha=0.18,
            linewidth=0,
            label="section end" if k == 0 else None,
        )
        if buffer_start < end_start:
            axis.axvspan(
                buffer_start - 0.5,
                end_start - 0.5,
                facecolor=BUFFER_COLOR,
                edgecolor="#b0b0b0",
                alpha=0.25,
                hatch="//",
                linewidth=0,
                label="training buffer" if k == 0 else None,
            )
        if k > 0:
            axis.axvline(
                s.start - 0.5,
                color=START_COLOR,
                linewidth=1.6,
                label="section start" if k == 1 else None,
            )
        axis.text(
            (s.start + s.stop - 1) / 2,
            104,
            _LETTER[s.direction],
            ha="center",
            va="bottom",
            fontsize=8,
            color="#333333",
        )
    _guides(axis, config, heading=heading is not None)
    if heading is not None:
        axis.plot(
            frames,
            heading.rate_norm,
            color=HEADING_COLOR,
            linewidth=1.2,
            label=f"heading rate ({config.heading_window_s:g} s)",
        )
    if config.smooth_frames > 1:
        axis.plot(
            frames,
            smooth_steering(steering, config.smooth_frames),
            color="#9ecae1",
            linewidth=1.0,
            label=f"smoothed ({config.smooth_frames} frames)",
        )
    axis.plot(frames, steering, color=STEERING_COLOR, linewidth=1.3, label="steering")
    axis.set_xlim(-0.5, n - 0.5)
    axis.set_ylim(-112, 118)
    axis.set_xlabel("frame" if heading is None else "")
    axis.set_ylabel("normalised steering")
    axis.set_title(title or f"{len(sections)} sections", fontsize=10)
    axis.legend(loc="lower left", fontsize=7, ncols=6 if heading is None else 4, framealpha=0.85)
    return _save(figure, out_path)


def plot_run(
    drive_log: Path,
    out_path: Path,
    *,
    config: LabelConfig | None = None,
    dataset: Path | None = None,
) -> Path:
    """`plot_sections` of one drive log: split with ``config`` (default: docs/spec.md §2), or, with
    ``dataset``, the labels that dataset holds for the run (after ``--align``/``--refine-ends``).
    """
    from drivelog.io.drive_log import DriveLogReader
    from drivelog.label.consistency import format_sequence, sequence_of
    from drivelog.label.heading import heading_labels
    from drivelog.label.run_sections import heading_params, split_run_report

    with DriveLogReader(drive_log) as reader:
        meta = reader.meta
        controls = reader.controls()
    name = f"course {meta.course_id} run {meta.run_id}"
    trace: HeadingTrace | None = None
    if dataset is None:
        config = config or LabelConfig()
        split = split_run_report(
            controls.steering_norm, config, fps=meta.fps, throttle=controls.throttle
        )
        steering, sections, trace = split.steering_norm, split.sections, split.heading
        source = "split with " + (
            ", ".join(f"{name}={getattr(config, name)}" for name in config.options_on)
            or "the paper's rule"
        )
    else:
        data = read_dataset(dataset)
        config = course_label_config(data.info, meta.course_id)
        rows = data.sections[
            (data.sections.course_id == meta.course_id) & (data.sections.run_id == meta.run_id)
        ].sort_values("section_index")
        if rows.empty:
            raise LabelError(
                f"{dataset}: has no sections for {name} ({drive_log}); "
                "label the run into it with `drivelog label`"
            )
        sections = [
            Section(Direction(d), int(a), int(b))
            for d, a, b in zip(rows.direction, rows.start_frame, rows.stop_frame, strict=True)
        ]
        frames = data.frames[
            (data.frames.course_id == meta.course_id) & (data.frames.run_id == meta.run_id)
        ].sort_values("frame_index")
        steering = frames.steering_norm.to_numpy(dtype=np.float64)
        source = f"labels of {dataset}"
        if config.rule is Rule.HEADING:  # the trace the rule saw: stored (calibrated) steering
            course = data.info.get("courses", {}).get(meta.course_id, {})
            _labels, trace = heading_labels(
                smooth_steering(steering, config.smooth_frames),
                heading_params(config),
                fps=meta.fps,
                throttle=frames.throttle.to_numpy(dtype=np.float64),
                throttle_reference=course.get("throttle_reference"),
            )
            source += ", heading rule"
    title = f"{name}: {format_sequence(sequence_of(sections))} ({source})"
    return plot_sections(steering, sections, out_path, config=config, title=title, heading=trace)


def _heading_rate(
    dataset: Dataset, course_id: str, config: LabelConfig, run_frames: Any, fps: float
) -> np.ndarray:
    """The heading rate the heading rule saw for one run of the dataset (its stored steering)."""
    from drivelog.label.heading import heading_labels
    from drivelog.label.run_sections import heading_params

    course = dataset.info.get("courses", {}).get(course_id, {})
    _labels, trace = heading_labels(
        smooth_steering(run_frames.steering_norm.to_numpy(dtype=np.float64), config.smooth_frames),
        heading_params(config),
        fps=fps,
        throttle=run_frames.throttle.to_numpy(dtype=np.float64),
        throttle_reference=course.get("throttle_reference"),
    )
    return trace.rate_norm


def _warp(sections: Sequence[tuple[int, int]], targets: np.ndarray) -> np.ndarray:
    """x positions of every frame when each section [start, stop) is stretched onto its target."""
    xs = []
    offset = 0.0
    for (start, stop), length in zip(sections, targets, strict=True):
        n = stop - start
        xs.append(offset + (np.arange(n) + 0.5) * (length / n))
        offset += length
    return np.concatenate(xs) if xs else np.zeros(0)


def plot_course(
    dataset: Dataset | Path,
    course_id: str,
    out_path: Path,
    *,
    title: str = "",
) -> Path:
    """Overlay the runs of ``course_id`` aligned by section; write a PNG to ``out_path``.

    ``dataset`` is a dataset folder or one already read with `drivelog.io.dataset.read_dataset`.
    """
    if not isinstance(dataset, Dataset):
        dataset = read_dataset(dataset)
    drives = dataset.drives[dataset.drives.course_id == course_id].sort_values("run_id")
    if drives.empty:
        known = ", ".join(sorted(map(str, dataset.drives.course_id.unique())))
        raise LabelError(f"{dataset.root}: no course {course_id!r}; courses: {known}")
    config = course_label_config(dataset.info, course_id)
    sections = dataset.sections[dataset.sections.course_id == course_id]
    frames = dataset.frames[dataset.frames.course_id == course_id]
    runs = []
    rates = drives.fps.to_numpy(dtype=np.float64)
    for row, fps in zip(drives.itertuples(), rates, strict=True):
        rows = sections[sections.run_id == row.run_id].sort_values("section_index")
        if rows.empty:
            continue
        spans = list(zip(rows.start_frame.astype(int), rows.stop_frame.astype(int), strict=True))
        directions = [Direction(d) for d in rows.direction]
        run_frames = frames[frames.run_id == row.run_id].sort_values("frame_index")
        steering = run_frames.steering_norm.to_numpy(dtype=np.float64)
        if config.rule is Rule.HEADING:  # taps overlaid are a blur: draw what the rule saw
            steering = _heading_rate(dataset, course_id, config, run_frames, float(fps))
        runs.append((str(row.run_id), str(row.status), spans, directions, steering))
    if not runs:
        raise LabelError(f"{dataset.root}: course {course_id!r} has no labelled run to plot")
    aligned = [r for r in runs if r[1] == str(RunStatus.OK)]
    lengths = (
        np.median(np.array([[b - a for a, b in r[2]] for r in aligned]), axis=0)
        if aligned
        else np.zeros(0)
    )
    figure, (top, strip) = _figure(11.0, 4.2 + 0.28 * len(runs), 2, (3, 1 + len(runs) // 3))
    colors = [f"C{k % 10}" for k in range(len(runs))]
    cumulative = np.concatenate(([0.0], np.cumsum(lengths)))
    for k, length in enumerate(lengths):
        stop = cumulative[k + 1]
        end = min(config.end_frames, length)
        top.axvspan(stop - end, stop, color=END_COLOR, alpha=0.15, linewidth=0)
        buffer = min(config.buffer_frames, length - end)
        if buffer > 0:
            top.axvspan(
                stop - end - buffer,
                stop - end,
                facecolor=BUFFER_COLOR,
                edgecolor="#b0b0b0",
                alpha=0.2,
                hatch="//",
                linewidth=0,
            )
        if k > 0:
            top.axvline(cumulative[k], color=START_COLOR, linewidth=1.4)
        direction = aligned[0][3][k]
        top.text(cumulative[k] + length / 2, 104, _LETTER[direction], ha="center", fontsize=8)
    for (run_id, status, spans, _directions, steering), color in zip(runs, colors, strict=True):
        if status != str(RunStatus.OK):
            continue
        top.plot(_warp(spans, lengths), steering, color=color, linewidth=1.0, label=run_id)
    heading = config.rule is Rule.HEADING
    _guides(top, config, heading=heading)
    top.set_xlim(0, max(float(cumulative[-1]), 1.0))
    top.set_ylim(-112, 118)
    top.set_xlabel("frames, each section stretched to the course's median length")
    top.set_ylabel(
        f"heading rate ({config.heading_window_s:g} s), normalised"
        if heading
        else "normalised steering"
    )
    top.legend(loc="lower left", fontsize=7, ncols=8, framealpha=0.85)
    top.set_title(
        title or f"course {course_id}: {len(aligned)} runs aligned by section", fontsize=10
    )
    for y, (_run_id, status, spans, directions, _steering) in enumerate(runs):
        bars = [(a - 0.5, b - a) for a, b in spans]
        strip.broken_barh(
            bars,
            (y - 0.4, 0.8),
            facecolors=[DIRECTION_COLORS[d] for d in directions],
            edgecolor="white",
            linewidth=0.5,
        )
        if status != str(RunStatus.OK):
            strip.text(spans[-1][1], y, f"  {status}", va="center", fontsize=7, color=END_COLOR)
    strip.set_yticks(range(len(runs)), [r[0] for r in runs], fontsize=7)
    strip.invert_yaxis()
    strip.set_xlabel("frame of each run")
    strip.set_xlim(-0.5, max(r[2][-1][1] for r in runs) * 1.08)
    handles = [
        _patch(DIRECTION_COLORS[d], str(d))
        for d in (Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT)
    ]
    strip.legend(handles=handles, loc="upper right", fontsize=7, ncols=3, framealpha=0.85)
    return _save(figure, out_path)


def _patch(color: str, label: str) -> Any:
    from matplotlib.patches import Patch

    return Patch(facecolor=color, label=label)
