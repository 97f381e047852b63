"""`drivelog label` and the `drivelog plot` group (`plot sections`, `plot course`).

Other stages may add their figures to the same group: ``from cli.commands.label import plot_app``
and ``@plot_app.command("NAME")``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from drivelog.label.config import Calibration, LabelConfig, Rule

from ..label_options import (
    SPLIT_PANEL,
    BufferFrames,
    CalibrateOption,
    EndFrames,
    FullLockPercentile,
    HeadingEdge,
    HeadingGap,
    HeadingPeak,
    HeadingThrottle,
    HeadingWeakLock,
    HeadingWindow,
    MergeGapFrames,
    MinSectionFrames,
    PeakThreshold,
    RuleOption,
    SmoothFrames,
    TurnHeading,
    TurnThreshold,
    label_config,
)
from ..options import Quiet

if TYPE_CHECKING:
    from drivelog.label.build import LabelResult

_D = LabelConfig()

# Help texts as paragraphs (typer keeps a docstring's line breaks; these reflow to the terminal).
LABEL_HELP = (
    "Label drive logs: every frame left, right or straight, every run split into "
    "sections.\n\n"
    "Thresholds are docs/spec.md §2's (a turn = frames beyond +-25 that peak at +-90 or more; a "
    "section end = its last 15 frames; the training buffer = the 10 before). All runs of "
    "a course must give the same sequence of directions; runs that disagree are listed "
    "and left out of pairing. Writes a dataset (meta/info.json, meta/drives.parquet, "
    "meta/sections.parquet, data/chunk-000/file-000.parquet) that `drivelog pairs` reads.\n\n"
    "Pulsed steering (keyboard or button taps of a few frames at full lock) and weak "
    "steering (a car that never passes 0.3-0.5 of full lock) need --rule heading: turns "
    "from the heading the steering integrates to over --heading-window-s (the steering "
    "averaged over a second), so a sweep driven as taps is one turn and a correction tap "
    "none; a course whose full lock stays below --heading-weak-lock is rescaled to it. "
    "--course-rule COURSE=RULE sets one course's rule; meta/info.json records every "
    "course's (course_label).\n\n"
    "Exits 3 when the dataset is usable but has warnings (runs that disagree, runs that "
    "never reach the peak, runs too short to use); each is printed. A course whose runs "
    "share no sequence (none given by more than half of them) has no ok run: the warning "
    "says what to try.\n\n"
    "Examples:\n\n"
    "drivelog label drives/ -o dataset\n\n"
    "drivelog label drives/ -o dataset --rule heading\n\n"
    "drivelog label drives/ -o dataset --course-rule donkey-lap=heading\n\n"
    "drivelog label drives/*.mcap -o dataset --calibrate auto --align --refine-ends\n\n"
    "drivelog label drives/ -o dataset --smooth-frames 5 --merge-gap-frames 10 --foxglove"
)
PLOT_SECTIONS_HELP = (
    "Plot one run's split, the way the paper's figure does: steering over frames, the "
    "+-25 and +-90 guides (red dotted), section starts (gold), section ends shaded red "
    "and training buffers hatched grey.\n\n"
    "Examples:\n\n"
    "drivelog plot sections drives/run-1.mcap -o run-1.png\n\n"
    "drivelog plot sections drives/run-1.mcap -o run-1.png --calibrate auto\n\n"
    "drivelog plot sections drives/run-1.mcap -o run-1.png --rule heading (adds the "
    "heading rate and heading the rule used, with its thresholds and each candidate "
    "turn's heading change)\n\n"
    "drivelog plot sections drives/run-1.mcap -o run-1.png --dataset dataset"
)
PLOT_COURSE_HELP = (
    "Overlay the runs of one course of a dataset, aligned by section (each section "
    "stretched to the course's median length), above a strip per run of its sections in "
    "its own frames.\n\n"
    "Example:\n\n"
    "drivelog plot course dataset course-1 -o course-1.png"
)
_COURSE = "Course options"


def _course_rules(values: list[str]) -> dict[str, Rule]:
    from drivelog.errors import LabelError

    rules: dict[str, Rule] = {}
    choices = ", ".join(r.value for r in Rule)
    for value in values:
        course, sep, name = value.partition("=")
        if not sep or not course or name.strip().lower() not in {r.value for r in Rule}:
            raise LabelError(
                f"--course-rule {value!r}: write COURSE=RULE with RULE one of {choices}, "
                "e.g. --course-rule lap-1=heading"
            )
        rules[course.strip()] = Rule(name.strip().lower())
    return rules


def _course_sequences(values: list[str]) -> dict[str, str]:
    from drivelog.errors import LabelError
    from drivelog.label.consistency import format_sequence, parse_sequence

    sequences: dict[str, str] = {}
    for value in values:
        course, sep, text = value.partition("=")
        example = "e.g. --course-sequence real=S,R"
        if not sep or not course.strip():
            raise LabelError(f"--course-sequence {value!r}: write COURSE=SEQUENCE, {example}")
        try:
            sequences[course.strip()] = format_sequence(parse_sequence(text))
        except ValueError as exc:
            raise LabelError(f"--course-sequence {value!r}: {exc}; {example}") from None
    return sequences


def label(  # noqa: PLR0917 - typer maps every flag to an argument
    drives: Annotated[
        list[Path],
        typer.Argument(
            help="Drive logs (.mcap) or folders of them (searched recursively).",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path,
        typer.Option("--output", "-o", help="The dataset folder to write.", show_default=False),
    ],
    rule: RuleOption = _D.rule,
    course_rule: Annotated[
        list[str] | None,
        typer.Option(
            help=(
                "COURSE=RULE: label this course with RULE (paper or heading), the others with "
                "--rule. Repeatable."
            ),
            show_default=False,
            rich_help_panel=SPLIT_PANEL,
        ),
    ] = None,
    course_sequence: Annotated[
        list[str] | None,
        typer.Option(
            help=(
                "COURSE=SEQ: the sequence of directions COURSE was driven as (S, L, R, e.g. "
                "real=S,R), in place of its runs' majority; runs that give another are left out "
                "of pairing. For a recording whose runs take several routes. Repeatable."
            ),
            show_default=False,
            rich_help_panel=SPLIT_PANEL,
        ),
    ] = None,
    turn_threshold: TurnThreshold = _D.turn_threshold,
    peak_threshold: PeakThreshold = _D.peak_threshold,
    end_frames: EndFrames = _D.end_frames,
    buffer_frames: BufferFrames = _D.buffer_frames,
    calibrate: CalibrateOption = _D.calibrate,
    full_lock_percentile: FullLockPercentile = _D.full_lock_percentile,
    smooth_frames: SmoothFrames = _D.smooth_frames,
    merge_gap_frames: MergeGapFrames = _D.merge_gap_frames,
    min_section_frames: MinSectionFrames = _D.min_section_frames,
    heading_window_s: HeadingWindow = _D.heading_window_s,
    heading_edge: HeadingEdge = _D.heading_edge,
    heading_peak: HeadingPeak = _D.heading_peak,
    turn_heading_s: TurnHeading = _D.turn_heading_s,
    heading_gap_s: HeadingGap = _D.heading_gap_s,
    heading_weak_lock: HeadingWeakLock = _D.heading_weak_lock,
    heading_throttle: HeadingThrottle = _D.heading_throttle,
    align: Annotated[
        bool,
        typer.Option(
            "--align/--no-align",
            help=(
                "Repair runs whose sequence disagrees with the course's majority by dropping or "
                "merging short sections (edit distance over directions); every repair is listed."
            ),
            rich_help_panel=_COURSE,
        ),
    ] = _D.align,
    align_max_frames: Annotated[
        int,
        typer.Option(help="Longest section --align may drop or merge.", rich_help_panel=_COURSE),
    ] = _D.align_max_frames,
    check_ends: Annotated[
        bool,
        typer.Option(
            "--check-ends/--no-check-ends",
            help=(
                "Leave out of pairing a run whose section end lies elsewhere than the course's "
                "other runs' (their images match its end more than --check-ends-frames from "
                "their own ends): a pass that stopped short or was aborted. Reads the frames; "
                "needs 3 ok runs a course."
            ),
            rich_help_panel=_COURSE,
        ),
    ] = _D.check_ends,
    check_ends_frames: Annotated[
        int,
        typer.Option(
            help="Most frames a run's end may lie from the others' ends (median).",
            rich_help_panel=_COURSE,
        ),
    ] = _D.check_ends_frames,
    refine_ends: Annotated[
        bool,
        typer.Option(
            "--refine-ends/--no-refine-ends",
            help=(
                "Move each section end (within --refine-window-frames) to where its images best "
                "match the same end in the course's other runs; every shift is listed."
            ),
            rich_help_panel=_COURSE,
        ),
    ] = _D.refine_ends,
    refine_window_frames: Annotated[
        int,
        typer.Option(help="Most a section end may move, frames.", rich_help_panel=_COURSE),
    ] = _D.refine_window_frames,
    refine_height: Annotated[
        int,
        typer.Option(help="Image height ends are compared at (<= 47).", rich_help_panel=_COURSE),
    ] = _D.refine_height,
    refine_width: Annotated[
        int,
        typer.Option(help="Image width ends are compared at (<= 84).", rich_help_panel=_COURSE),
    ] = _D.refine_width,
    foxglove: Annotated[
        bool,
        typer.Option(
            "--foxglove",
            help=(
                "Also write RUN.labels.mcap beside each drive log: per-frame labels on /labels, "
                "sections on /labels/sections and /labels/log. Open it together with RUN.mcap "
                "in Foxglove; import the foxglove-layout.json written beside the runs for the "
                "cameras, steering and throttle plots and the section states."
            ),
        ),
    ] = False,
    quiet: Quiet = False,
) -> None:
    """Label drive logs into a dataset (help text: `LABEL_HELP`)."""
    from drivelog.label.build import label_drives

    from ..progress import RichProgress

    per_run = label_config(locals())
    config = dataclasses.replace(
        per_run,
        align=align,
        align_max_frames=align_max_frames,
        check_ends=check_ends,
        check_ends_frames=check_ends_frames,
        refine_ends=refine_ends,
        refine_window_frames=refine_window_frames,
        refine_height=refine_height,
        refine_width=refine_width,
    )
    result = label_drives(
        drives,
        output,
        config,
        course_rules=_course_rules(course_rule or []),
        course_sequences=_course_sequences(course_sequence or []),
        foxglove=foxglove,
        progress=RichProgress(quiet=quiet),
    )
    _print_summary(result)
    if result.exit_code:
        raise typer.Exit(result.exit_code)


_SHOWN = 20


def _print_summary(result: LabelResult) -> None:
    from collections import Counter

    from rich.table import Table

    from drivelog.contracts.dataset import RunStatus
    from drivelog.label.consistency import format_sequence

    from ..progress import stderr, stdout

    table = Table(title=f"drivelog label -> {result.dataset}", title_justify="left")
    for column in ("course", "run", "frames", "sections", "sequence", "max |steer|", "status"):
        table.add_column(column, overflow="fold")
    style = {
        RunStatus.OK: "green",
        RunStatus.INCONSISTENT: "yellow",
        RunStatus.UNUSABLE: "red",
        RunStatus.EXCLUDED: "magenta",
    }
    for run in result.runs:
        table.add_row(
            run.course_id,
            run.run_id,
            str(run.n_frames),
            str(run.n_sections),
            format_sequence(run.sequence),
            f"{run.max_abs_norm:.1f}",
            f"[{style[run.status]}]{run.status}[/]",
        )
    stdout.print(table)
    config = result.config
    changes = result.option_changes
    parts = []
    rules = Counter(str(c.rule) for c in result.course_configs.values())
    if any(rule != str(Rule.PAPER) for rule in rules):
        parts.append(
            "rule "
            + ", ".join(f"{rule} ({n} courses)" for rule, n in sorted(rules.items()))
            + f"; heading: window {config.heading_window_s:g} s, edge {config.heading_edge:g}, "
            f"peak {config.heading_peak:g}, turn heading {config.turn_heading_s:g} full-lock s"
        )
    if config.smooth_frames > 1:
        parts.append(
            f"smoothing ({config.smooth_frames} frames) changed {changes['smoothing']} sections"
        )
    if config.merge_gap_frames > 0:
        parts.append(
            f"merging gaps < {config.merge_gap_frames} frames changed {changes['merging']} sections"
        )
    if config.min_section_frames > 0:
        parts.append(
            f"minimum length {config.min_section_frames} frames changed "
            f"{changes['min_length']} sections"
        )
    if config.calibrate is Calibration.AUTO:
        parts.append("auto calibration (full lock per course in the notes)")
    if config.align:
        parts.append(f"--align repaired {changes['align']} sections")
    if config.check_ends:
        parts.append(f"--check-ends left out {changes.get('check_ends', 0)} runs")
    if config.refine_ends:
        parts.append(f"--refine-ends moved {changes['refine_ends']} section ends")
    stdout.print(
        "options: " + ("; ".join(parts) if parts else "none (the paper's rule, docs/spec.md §2)"),
        markup=False,
        highlight=False,
    )
    for title, lines in (
        ("repairs", [r.describe() for r in result.repairs]),
        ("end shifts", [s.describe() for s in result.shifts]),
        ("refined ends", [s.describe() for s in result.refine]),
        ("notes", list(result.notes)),
    ):
        if not lines:
            continue
        stdout.print(f"{title}:", highlight=False)
        for line in lines[:_SHOWN]:
            stdout.print(f"  {line}", markup=False, highlight=False)
        if len(lines) > _SHOWN:
            stdout.print(f"  ... {len(lines) - _SHOWN} more (all in meta/info.json)")
    stdout.print(
        f"wrote {result.dataset}: {len(result.runs)} runs ({result.count(RunStatus.OK)} ok, "
        f"{result.count(RunStatus.INCONSISTENT)} inconsistent, "
        f"{result.count(RunStatus.UNUSABLE)} unusable"
        + (f", {n} excluded by hand" if (n := result.count(RunStatus.EXCLUDED)) else "")
        + f"), {result.n_sections} sections, "
        f"{result.n_frames} frames",
        highlight=False,
    )
    if result.no_majority:
        stdout.print(
            f"no majority in {len(result.no_majority)} course(s), so none of their runs is ok: "
            + ", ".join(result.no_majority)
            + " (the warnings say what to try)",
            markup=False,
            highlight=False,
        )
    for path in result.foxglove_files:
        stdout.print(f"foxglove labels: {path}", markup=False, highlight=False)
    for path in result.foxglove_layouts:
        stdout.print(f"foxglove layout: {path}", markup=False, highlight=False)
    for warning in result.warnings:
        stderr.print(f"warning: {warning}", markup=False, highlight=False, soft_wrap=True)


plot_app = typer.Typer(
    name="plot",
    help="Figures: a run's section split, a course's runs aligned by section.",
    no_args_is_help=True,
)


def plot_sections(  # noqa: PLR0917 - typer maps every flag to an argument
    drive_log: Annotated[
        Path, typer.Argument(help="A drive log (.mcap).", show_default=False, exists=False)
    ],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The PNG to write.", show_default=False)
    ],
    dataset: Annotated[
        Path | None,
        typer.Option(
            help="Draw the labels this dataset holds for the run (after --align/--refine-ends) "
            "instead of splitting it again with the options below.",
            show_default=False,
        ),
    ] = None,
    rule: RuleOption = _D.rule,
    turn_threshold: TurnThreshold = _D.turn_threshold,
    peak_threshold: PeakThreshold = _D.peak_threshold,
    end_frames: EndFrames = _D.end_frames,
    buffer_frames: BufferFrames = _D.buffer_frames,
    calibrate: CalibrateOption = _D.calibrate,
    full_lock_percentile: FullLockPercentile = _D.full_lock_percentile,
    smooth_frames: SmoothFrames = _D.smooth_frames,
    merge_gap_frames: MergeGapFrames = _D.merge_gap_frames,
    min_section_frames: MinSectionFrames = _D.min_section_frames,
    heading_window_s: HeadingWindow = _D.heading_window_s,
    heading_edge: HeadingEdge = _D.heading_edge,
    heading_peak: HeadingPeak = _D.heading_peak,
    turn_heading_s: TurnHeading = _D.turn_heading_s,
    heading_gap_s: HeadingGap = _D.heading_gap_s,
    heading_weak_lock: HeadingWeakLock = _D.heading_weak_lock,
    heading_throttle: HeadingThrottle = _D.heading_throttle,
) -> None:
    """Plot one run's split (help text: `PLOT_SECTIONS_HELP`)."""
    from drivelog.label.plots import plot_run

    from ..progress import stdout

    config = label_config(locals())
    path = plot_run(drive_log, output, config=config, dataset=dataset)
    stdout.print(f"wrote {path}", markup=False, highlight=False)


def plot_course(
    dataset: Annotated[Path, typer.Argument(help="A labelled dataset.", show_default=False)],
    course: Annotated[str, typer.Argument(help="The course id.", show_default=False)],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The PNG to write.", show_default=False)
    ],
) -> None:
    """Plot a course (help text: `PLOT_COURSE_HELP`)."""
    from drivelog.label.plots import plot_course as draw

    from ..progress import stdout

    path = draw(dataset, course, output)
    stdout.print(f"wrote {path}", markup=False, highlight=False)


plot_app.command("sections", help=PLOT_SECTIONS_HELP)(plot_sections)
plot_app.command("course", help=PLOT_COURSE_HELP)(plot_course)


def register(app: typer.Typer) -> None:
    app.command("label", help=LABEL_HELP)(label)
    app.add_typer(plot_app, name="plot")
