"""Commands of the one-shot use and evaluation: `drivelog teach`, `eval` and `study`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from drivelog.label.config import LabelConfig

from ..label_options import label_rule_flags
from ..options import Quiet

if TYPE_CHECKING:
    from drivelog.evaluate.one_shot import EvalResult
    from drivelog.evaluate.progress_gate import GateConfig, TeachGate
    from drivelog.evaluate.table import EvalTable
    from drivelog.io.memory import Memory
    from drivelog.train.study import StudyResult

_D = LabelConfig()

# Which sections a command uses: the same paragraph in teach, eval and repeat --help.
SECTIONS_HELP = (
    "Sections: with --dataset, a run the dataset holds (same course/run id, same file) takes "
    "the sections the dataset holds for it (meta/sections.parquet, ends refined by `drivelog "
    "label --refine-ends` included), and any other run is cut by the dataset's label rule for "
    "its course. Without --dataset, runs are cut by the label options (the flags of `drivelog "
    "label`); without those, {default}. The command says which, e.g. "
    "'sections: from dataset D (refined ends)', 'sections: label rule heading (dataset D's "
    "config for course X)' or 'sections: the paper's rule (default)', and records it in "
    "{record}."
)

TEACH_HELP = (
    "Teach a path from one drive: write the memory queue a detector repeats it with.\n\n"
    "For each section of the drive, in order, its direction and its LAST 10 frames at model "
    "size go into MEMORY.npz (a numpy archive; see drivelog.contracts.memory), with a small "
    "progress feature of every frame. Nothing is trained. The same drive and options give a "
    "byte-identical file.\n\n"
    "Progress gate (default on; --no-gate for the paper's rule): eval, repeat and the runtime "
    "let a frame count towards a trigger only when the live drive, aligned with the taught "
    "section, is within --gate-open-frames of its end, so a look-alike stretch far from the end "
    "cannot switch.\n\n"
    "With --model CKPT, teach also says per section whether its end is distinctive: the "
    "highest p of the end's memory entry against every other window of the teach drive, and "
    "whether 5 such windows in a row would trigger (anywhere: 'elsewhere'; where the gate is "
    "open: 'in gate'). A section marked NO may switch early; re-teach it with a more "
    "distinctive end.\n\n"
    + SECTIONS_HELP.format(
        default="by the paper's rule (docs/spec.md §2)", record="the memory's meta (key sections)"
    )
    + "\n\n"
    "Examples:\n\n"
    "drivelog teach drives/new-path.mcap -o new-path.npz\n\n"
    "drivelog teach drives/new-path.mcap -o new-path.npz --dataset dataset\n\n"
    "drivelog teach drives/new-path.mcap -o new-path.npz --dataset dataset --model "
    "mcn/best.pt\n\n"
    "drivelog teach drives/keyboard-lap.mcap -o lap.npz --smooth-frames 10 --merge-gap-frames "
    "10 --min-section-frames 25"
)
EVAL_HELP = (
    "One-shot test detectors the way the paper does (docs/spec.md §8): teach on run A, stream run "
    "B.\n\nFor every frame of the repeat run with 10 frames behind it, the detector scores the "
    "live window against the memory entry of the section the frame belongs to; the paper's metric "
    "scores the result (per section: body accuracy, end accuracy, failure, trigger success, "
    "first trigger frame; a score above 0.5 means every section passed). The closed-loop "
    "replay then drives the queue as the vehicle would (5 frames above 0.5 load the next "
    "entry) and reports every task switch against the true section end.\n\n"
    "Give several --model values and/or --baseline seqslam to get rows side by side, and "
    "several --teach/--repeat pairs (or --pairs FILE) for columns, each named "
    "<course>:<teach run>-><repeat run> (e.g. lab-c00:r0->r1) unless the pairs file names it. "
    "With -o, writes "
    "results.md/.csv/.json and, per detector and pair, a JSON and a PNG of p over the frames.\n\n"
    + SECTIONS_HELP.format(
        default=(
            "a --teach memory's pair by the source it was taught with, other pairs by the "
            "paper's rule (docs/spec.md §2)"
        ),
        record="results.json (sections) and each run's JSON (sections_source)",
    )
    + "\n\n"
    "Examples:\n\n"
    "drivelog eval --model run/best.pt --teach test/a.mcap --repeat test/b.mcap\n\n"
    "drivelog eval --model run/best.pt --baseline seqslam --dataset dataset "
    "--teach t1/a.mcap --repeat t1/b.mcap --teach t2/a.mcap --repeat t2/b.mcap -o eval-out\n\n"
    "drivelog eval --model eval-out/seqslam.json --pairs tests.toml --json"
)
STUDY_HELP = (
    "Train and one-shot test a grid of model configurations and tabulate them like the "
    "paper's tables.\n\n"
    "GRID is a TOML file: \\[base] train/model overrides, one \\[\\[config]] per row (name, "
    "optional preset, model and train overrides), \\[\\[pair]] held-out (teach, repeat) drives "
    "and optional baselines = \\['seqslam']; see examples/study.toml. Writes "
    "OUT/models/<name>/ (each training run), OUT/eval/ (every one-shot test) and "
    "OUT/study.md/.csv/.json.\n\n"
    "Example:\n\n"
    "drivelog study dataset --grid examples/study.toml -o study-out"
)

_METRIC = "The metric (docs/spec.md §8; the defaults are the paper's)"
# `MetricConfig`'s defaults, written out so `drivelog --help` need not import numpy (a test
# checks that they agree).
METRIC_DEFAULTS = {"end_frames": 15, "buffer_frames": 15, "trigger_frames": 5}
GATE_OPEN_HELP = (
    "(default: one second of the teach drive, 30 frames at 30 fps and 20 at 20 fps: "
    "drivelog.evaluate.progress_gate.OPEN_SECONDS)"
)

DatasetOption = Annotated[
    Path | None,
    typer.Option(
        "--dataset",
        help=(
            "The training dataset: a run it holds takes its sections (refined ends included), "
            "any other run is cut by its label rule for the run's course; its frame size is "
            "the model size (and eval's --baseline seqslam calibrates on its courses)."
        ),
        show_default=False,
    ),
]


@label_rule_flags
def teach(  # noqa: PLR0917 - typer maps every flag to an argument
    drive_log: Annotated[
        Path, typer.Argument(help="The teach drive log (.mcap).", show_default=False)
    ],
    output: Annotated[
        Path,
        typer.Option("--output", "-o", help="The memory file to write (.npz).", show_default=False),
    ],
    dataset: DatasetOption = None,
    height: Annotated[
        int | None,
        typer.Option(help="Model-size frame height (default: the dataset's, else 47).", min=1),
    ] = None,
    width: Annotated[
        int | None,
        typer.Option(help="Model-size frame width (default: the dataset's, else 84).", min=1),
    ] = None,
    model: Annotated[
        Path | None,
        typer.Option(
            "--model",
            "-m",
            metavar="CKPT",
            help="A detector (best.pt, ensemble.json or seqslam.json): report per section "
            "whether its end is distinctive in the teach drive.",
            show_default=False,
        ),
    ] = None,
    gate: Annotated[
        bool,
        typer.Option(
            "--gate/--no-gate",
            help="Store the progress gate: a trigger counts only near the taught end.",
        ),
    ] = True,
    gate_open_frames: Annotated[
        int | None,
        typer.Option(
            help=f"The gate opens within N taught frames of a section's end {GATE_OPEN_HELP}.",
            min=0,
            show_default=False,
        ),
    ] = None,
    label: LabelConfig | None = None,
    quiet: Quiet = False,
) -> None:
    from drivelog.evaluate.sections import section_source
    from drivelog.evaluate.teach import dataset_channels, dataset_frame_size, teach_memory

    from ..progress import RichProgress

    scorer = None
    if model is not None:
        from drivelog.evaluate.table import load_detector

        scorer = load_detector(model)
    source = section_source(dataset, label)
    size = (47, 84)
    channels = None
    if dataset is not None:
        size = dataset_frame_size(dataset)
        channels = dataset_channels(dataset)
    memory = teach_memory(
        drive_log,
        output,
        label_config=source,
        height=height or size[0],
        width=width or size[1],
        channels=channels,
        channels_of=f"the dataset {dataset} (the frames its models train on)",
        gate=_teach_gate(gate_open_frames) if gate else None,
        scorer=scorer,
        progress=RichProgress(quiet=quiet),
    )
    _print_memory(memory, output)


def _teach_gate(open_frames: int | None) -> GateConfig | TeachGate:
    """``--gate-open-frames N``: that many frames; not given: one second of the teach drive."""
    from drivelog.evaluate.progress_gate import GateConfig, TeachGate

    return TeachGate() if open_frames is None else GateConfig(open_frames=open_frames)


def _print_memory(memory: Memory, output: Path) -> None:
    from rich.table import Table

    from ..progress import stdout

    c, h, w = memory.frame_shape
    table = Table(title=f"{output}: {len(memory)} entries, {memory.window} frames of {c}x{h}x{w}")
    report = memory.meta.get("distinctiveness") or {}
    rows = report.get("sections") or [None] * len(memory)
    columns = ["entry", "direction", "section frames", "memory frames"]
    if report:
        columns += ["max p elsewhere (frame)", "fires elsewhere", "fires in gate", "distinct"]
    for column in columns:
        table.add_column(column, justify="right" if column != "direction" else "left")
    for k, (direction, (start, stop), row) in enumerate(
        zip(memory.directions, memory.section_ranges.tolist(), rows, strict=True)
    ):
        cells = [
            str(k),
            str(direction),
            f"{start}..{stop - 1}",
            f"{stop - memory.window}..{stop - 1}",
        ]
        if row is not None:
            best = row["max_other"]
            cells += [
                "-" if best is None else f"{best:.2f} ({row['max_other_frame']})",
                "yes" if row["fires_elsewhere"] else "no",
                "yes" if row["fires_in_gate"] else "no",
                "yes" if row["distinct"] else "[red]NO[/red]",
            ]
        table.add_row(*cells)
    stdout.print(table)
    gate = memory.gate
    stdout.print(
        "progress gate: "
        + (
            "off (the paper's rule)"
            if gate is None
            else f"opens {gate['open_frames']} taught frames before each section's end"
        ),
        markup=False,
        highlight=False,
    )
    if report:
        weak = [str(k) for k, row in enumerate(rows) if row is not None and not row["distinct"]]
        stdout.print(
            f"distinctiveness by {report.get('detector', '?')}: "
            + (f"sections {', '.join(weak)} may switch early" if weak else "every end distinct"),
            markup=False,
            highlight=False,
        )
    sections = memory.meta.get("sections") or {}
    stdout.print(
        f"sections: {sections.get('source', '?')}", markup=False, highlight=False, soft_wrap=True
    )


@label_rule_flags
def evaluate(  # noqa: PLR0917 - typer maps every flag to an argument
    model: Annotated[
        list[Path] | None,
        typer.Option(
            "--model",
            "-m",
            metavar="CKPT",
            help=(
                "A detector checkpoint: a trained model (best.pt from `drivelog train`), an "
                "ensemble (ensemble.json from `drivelog train --members K`) or a calibrated "
                "seqslam.json. Repeat for rows side by side."
            ),
            show_default=False,
        ),
    ] = None,
    teach_run: Annotated[
        list[Path] | None,
        typer.Option(
            "--teach",
            metavar="RUN.mcap",
            help="Teach drive log (run A); repeat --teach/--repeat for more pairs.",
            show_default=False,
        ),
    ] = None,
    repeat_run: Annotated[
        list[Path] | None,
        typer.Option(
            "--repeat",
            metavar="RUN.mcap",
            help="Repeat drive log (run B) of the same path, paired with the --teach before it.",
            show_default=False,
        ),
    ] = None,
    pairs: Annotated[
        Path | None,
        typer.Option(
            "--pairs",
            help=(
                'A TOML file of \\[\\[pair]] tables (teach = "A.mcap", repeat = "B.mcap", '
                "optional name), paths relative to the file."
            ),
            show_default=False,
        ),
    ] = None,
    baseline: Annotated[
        list[str] | None,
        typer.Option(
            "--baseline",
            metavar="NAME",
            help=(
                "A training-free baseline to add: seqslam (its one threshold is calibrated on "
                "the --dataset's training courses, and saved as OUT/seqslam.json)."
            ),
            show_default=False,
        ),
    ] = None,
    dataset: DatasetOption = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Folder for results.md/.csv/.json and per-run JSON + PNG.",
            show_default=False,
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the results as JSON instead of tables.")
    ] = False,
    plots: Annotated[
        bool, typer.Option("--plots/--no-plots", help="Draw a PNG per run (with -o).")
    ] = True,
    sections: Annotated[
        bool,
        typer.Option(
            "--sections/--no-sections", help="Print every section's figures, not only the summary."
        ),
    ] = True,
    end_frames: Annotated[
        int,
        typer.Option(help="Section end E_j = its last N frames.", min=1, rich_help_panel=_METRIC),
    ] = METRIC_DEFAULTS["end_frames"],
    buffer_frames: Annotated[
        int,
        typer.Option(
            help="Test buffer B_j = the N frames before E_j (neither rewarded nor punished).",
            min=0,
            rich_help_panel=_METRIC,
        ),
    ] = METRIC_DEFAULTS["buffer_frames"],
    trigger_frames: Annotated[
        int,
        typer.Option(
            help="A trigger = N consecutive frames with p > 0.5 (metric and closed loop).",
            min=1,
            rich_help_panel=_METRIC,
        ),
    ] = METRIC_DEFAULTS["trigger_frames"],
    gate: Annotated[
        str,
        typer.Option(
            "--gate",
            metavar="MODE",
            help="The progress gate: memory (the memory's; a memory taught here from a drive "
            "log has the default gate), off (the paper's rule), both (also rows '<detector> "
            "(no gate)').",
        ),
    ] = "memory",
    gate_open_frames: Annotated[
        int | None,
        typer.Option(
            help="The gate of a memory taught here from a drive log opens within N taught "
            f"frames of a section's end {GATE_OPEN_HELP}; a memory file keeps its own.",
            min=0,
            show_default=False,
        ),
    ] = None,
    label: LabelConfig | None = None,
    quiet: Quiet = False,
) -> None:
    from drivelog.errors import EvalError
    from drivelog.evaluate.metric import MetricConfig
    from drivelog.evaluate.one_shot import EvalConfig
    from drivelog.evaluate.table import EvalPair, EvalRequest, read_pairs_file, run_evaluation

    from ..progress import RichProgress, stdout

    teach_runs, repeat_runs = teach_run or [], repeat_run or []
    if len(teach_runs) != len(repeat_runs):
        raise EvalError(
            f"{len(teach_runs)} --teach but {len(repeat_runs)} --repeat; give them in pairs "
            "(--teach A --repeat B)"
        )
    all_pairs = [EvalPair(a, b) for a, b in zip(teach_runs, repeat_runs, strict=True)]
    if pairs is not None:
        all_pairs += read_pairs_file(pairs)
    metric = MetricConfig(
        end_frames=end_frames, buffer_frames=buffer_frames, trigger_frames=trigger_frames
    )
    request = EvalRequest(
        pairs=tuple(all_pairs),
        models=tuple(model or ()),
        baselines=tuple(baseline or ()),
        dataset=dataset,
        out_dir=output,
        plots=plots,
        config=EvalConfig(
            metric=metric,
            gate=gate,  # type: ignore[arg-type]
            teach_gate=_teach_gate(gate_open_frames),
        ),
        label=label,
    )
    table = run_evaluation(request, progress=RichProgress(quiet=quiet or as_json))
    if as_json:
        stdout.print_json(json.dumps(table.to_dict()))
        return
    if sections:
        for result in table.results:
            _print_sections(result)
    _print_table(table)
    _print_sources(table)
    if output is not None:
        stdout.print(
            f"wrote {output}/results.md, results.csv, results.json, runs/ and timings.json"
        )


def _print_sections(result: EvalResult) -> None:
    from rich.table import Table

    from ..progress import stdout

    report = result.report
    table = Table(
        title=(
            f"{result.detector}: {Path(result.teach).name} -> {Path(result.repeat).name}: "
            f"score {report.score:.3f}"
        ),
        caption="body/end: accuracy; switch: frame (next task start - next section start)",
    )
    head = ("#", "dir", "frames", "body", "end", "fail", "trig", "1st trig", "switch", "timing")
    for column in head:
        table.add_column(column, justify="right")
    for section, figures, switch in zip(
        result.sections, report.sections, result.closed_loop.switches, strict=True
    ):
        table.add_row(
            str(figures.index),
            str(section.direction),
            f"{section.start}..{section.stop - 1}",
            f"{figures.body_accuracy:.3f}",
            f"{figures.end_accuracy:.3f}",
            "[red]FAIL[/red]" if figures.failure else "no",
            "yes" if figures.trigger_success else "[red]NO[/red]",
            "-" if figures.first_trigger_frame is None else str(figures.first_trigger_frame),
            _switch_cell(switch.switch_frame, switch.offset_frames),
            str(switch.timing),
        )
    stdout.print(table)


def _switch_cell(frame: int | None, offset: int | None) -> str:
    """The switch frame and how far the next task started from the next section (< 0: early)."""
    if frame is None or offset is None:
        return "-"
    return f"{frame} ({offset:+d})"


def _print_table(table: EvalTable) -> None:
    from rich.table import Table

    from ..progress import stdout

    names = [p.label for p in table.pairs]
    summary = Table(title="one-shot score (docs/spec.md §8): > 0.5 = every section passed")
    summary.add_column("detector")
    for column in (*names, "mean", "passed"):
        summary.add_column(column, justify="right")
    for row in table.summary():
        cells = [f"{row[n]:.3f}" for n in names]
        summary.add_row(row["detector"], *cells, f"{row['mean']:.3f}", row["passed"])
    stdout.print(summary)
    detail = Table(title="per pair")
    for column in ("detector", "pair", "score", "sections passed", "switches on time", "s"):
        detail.add_column(column, justify="left" if column in ("detector", "pair") else "right")
    for r in table.rows:
        detail.add_row(
            r.detector,
            r.pair,
            f"{r.score:.3f}",
            f"{r.sections_passed}/{r.sections}",
            f"{r.switches_on_time}/{r.sections}",
            f"{table.seconds(r):.1f}",
        )
    stdout.print(detail)


def _print_sources(table: EvalTable) -> None:
    """``sections: SOURCE`` once when every run took its sections from one place, else one line
    per pair (teach and repeat)."""
    from ..progress import stdout

    pairs: dict[str, dict[str, str]] = table.meta.get("sections", {}).get("pairs", {})
    texts = {text for sources in pairs.values() for text in sources.values()}
    lines = [f"sections: {next(iter(texts))}"] if len(texts) == 1 else []
    if len(texts) > 1:
        for pair, sources in pairs.items():
            lines.append(f"sections of {pair}: teach {sources.get('teach', '?')}")
            lines.append(f"sections of {pair}: repeat {sources.get('repeat', '?')}")
    for line in lines:
        stdout.print(line, markup=False, highlight=False, soft_wrap=True)


def study(
    dataset: Annotated[
        Path, typer.Argument(help="The training dataset (with pair shards).", show_default=False)
    ],
    grid: Annotated[Path, typer.Option("--grid", help="The grid TOML file.", show_default=False)],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The study folder.", show_default=False)
    ],
    resume: Annotated[
        bool,
        typer.Option(
            "--resume", help="Continue configurations whose run folder already holds a run."
        ),
    ] = False,
    quiet: Quiet = False,
) -> None:
    from drivelog.train.study import run_study

    from ..progress import RichProgress, stdout

    result = run_study(dataset, grid, output, resume=resume, progress=RichProgress(quiet=quiet))
    _print_study(result)
    stdout.print(f"wrote {output}/study.md, study.csv, study.json, models/ and eval/")


def _print_study(result: StudyResult) -> None:
    from rich.table import Table

    from ..progress import stdout

    table = Table(title="study: one-shot score per held-out pair")
    table.add_column("configuration")
    for column in (*result.pairs, "mean", "passed", "val AUROC", "train min"):
        table.add_column(column, justify="right")
    for row in result.rows:
        auroc = "-" if row.val_auroc is None else f"{row.val_auroc:.3f}"
        minutes = result.train_minutes.get(row.name)
        table.add_row(
            row.name,
            *(f"{row.scores[p]:.3f}" for p in result.pairs),
            f"{row.mean:.3f}",
            f"{row.passed}/{len(result.pairs)}",
            auroc,
            "-" if minutes is None else f"{minutes:.1f}",
        )
    stdout.print(table)


def register(app: typer.Typer) -> None:
    app.command("teach", help=TEACH_HELP)(teach)
    app.command("eval", help=EVAL_HELP)(evaluate)
    app.command("study", help=STUDY_HELP)(study)
