"""Commands of the navigate stage: `drivelog train steer` (the task networks) and `drivelog repeat`.

`register(app)` adds ``repeat`` to the root app and ``steer`` to the `drivelog train` group
(`cli.commands.train.train_app`), so ``drivelog train steer DATASET -o RUN`` trains the steering
networks next to ``drivelog train mcn``.
"""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from drivelog.label.config import LabelConfig

from ..label_options import label_rule_flags
from ..options import (
    TRAINING_PANEL,
    ChannelsLast,
    Device,
    DeviceName,
    KeepFreedMemory,
    LearningRate,
    MaxSteps,
    Precision,
    PrecisionName,
    Quiet,
    Threads,
    WeightDecay,
)
from .evaluate import SECTIONS_HELP

if TYPE_CHECKING:
    from drivelog.navigate.repeat import RepeatResult
    from drivelog.navigate.steer_training import SteerTrainResult

_MODEL = "Model (docs/spec.md §9)"
_DATA = "Data"

STEER_HELP = (
    "Train the task networks (docs/spec.md §9): one steering regressor per task (left, right, "
    "straight) from a dataset's model-size frames, or one network conditioned on the task (--arch "
    "conditioned), so the two can be compared.\n\n"
    "Frames come from the frame shards (`drivelog pairs build`), steering and tasks from the "
    "dataset's frame table (a frame's task = its section's direction). Mirror augmentation "
    "(--mirror, on by default): mirrored frames with negated steering train the opposite task "
    "(the shards' mirrored courses, else frames mirrored on the fly). Whole runs are held out "
    "for validation (--split run).\n\n"
    "Each epoch reports the validation MAE of the steering (-100..100 scale) per task and over "
    "all held-out frames, against the baseline of predicting each task's mean steering, and "
    "writes RUN/last.pt, best.pt (lowest validation MAE), checkpoints/epoch-NNN.pt, "
    "metrics.jsonl, metrics.csv and training-curve.png.\n\n"
    "Examples:\n\n"
    "drivelog train steer dataset -o runs/steer\n\n"
    "drivelog train steer dataset -o runs/steer-shared --arch conditioned\n\n"
    "drivelog train steer dataset -o runs/pilotnet --backbone pilotnet --epochs 20 --loss huber"
)
REPEAT_HELP = (
    "Play a drive log through the navigator as if it were the camera, and score it.\n\n"
    "The navigator starts at the memory's first entry (straight), steers every frame with the "
    "active task's network (--steer), and streams it into the MCN (--model); 5 consecutive "
    "frames with p > 0.5 load the next entry (the rule of `drivelog eval`'s closed loop); it "
    "stops when the queue is empty. It sees only past frames.\n\n"
    "OUT.mcap holds the recording's messages byte for byte (images, /control with the human's "
    "steering) plus, one per input frame, /navigator/command (steering_norm, stop, task) and "
    "/navigator/state (task, entry, MCN probability, switch, the run's own label): open it in "
    "Foxglove to see what the vehicle would have done.\n\n"
    "The summary scores the run against its true sections: each switch against the section's "
    "buffer + end (on time, early, late, missed; offset = next task start - next section "
    "start, frames), the steering MAE against the human per section, and PASS when the switch "
    "is on time and the MAE is at most --max-mae.\n\n"
    + SECTIONS_HELP.format(
        default=(
            "by the source the memory was taught with (its dataset where it was taught with "
            "--dataset, else its rule)"
        ),
        record="the summary (sections_source) and OUT.mcap's drivelog-repeat metadata",
    )
    + "\n\n"
    "Examples:\n\n"
    "drivelog repeat --memory path.npz --model mcn/best.pt --steer steer/best.pt "
    "drives/repeat.mcap -o repeat-out.mcap\n\n"
    "drivelog repeat --memory path.npz --model mcn/best.pt --steer steer/best.pt "
    "drives/repeat.mcap -o out.mcap --json\n\n"
    "drivelog repeat --memory path.npz --model mcn/best.pt --steer steer/best.pt "
    "drives/repeat.mcap -o out.mcap --dataset dataset"
)
_D = LabelConfig()


class ArchName(StrEnum):
    PER_TASK = "per-task"
    CONDITIONED = "conditioned"


class BackboneName(StrEnum):
    CONV = "conv"
    PILOTNET = "pilotnet"


class LossName(StrEnum):
    MSE = "mse"
    L1 = "l1"
    HUBER = "huber"


class SplitName(StrEnum):
    RUN = "run"
    COURSE = "course"
    BLOCK = "block"


# `SteerModelConfig` / `SteerTrainConfig` defaults, written out so that `drivelog --help` imports
# no numpy (a test checks that they agree).
STEER_DEFAULTS: dict[str, int] = {
    "layers": 4,
    "kernel": 3,
    "filters": 32,
    "embedding": 50,
    "hidden": 32,
    "epochs": 10,
    "batch_size": 64,
    "block_frames": 30,
    "seed": 0,
}
STEER_FLOAT_DEFAULTS: dict[str, float] = {
    "learning_rate": 1e-3,
    "weight_decay": 0.0,
    "val_fraction": 0.15,
}
REPEAT_DEFAULTS: dict[str, int] = {"end_frames": 15, "buffer_frames": 15, "trigger_frames": 5}
REPEAT_FLOAT_DEFAULTS: dict[str, float] = {"max_mae": 20.0, "threshold": 0.5}


def train_steer_command(  # noqa: PLR0917 - typer maps every flag to an argument
    dataset: Annotated[
        Path,
        typer.Argument(
            help="A labelled dataset with frame shards (`drivelog pairs build`).",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The run folder to write.", show_default=False)
    ],
    arch: Annotated[
        ArchName,
        typer.Option(
            help="per-task: one network per task; conditioned: one network, task as a one-hot.",
            case_sensitive=False,
            rich_help_panel=_MODEL,
        ),
    ] = ArchName.PER_TASK,
    backbone: Annotated[
        BackboneName,
        typer.Option(
            help="conv: the MCN's Conv-k blocks; pilotnet: NVIDIA PilotNet's convolutions.",
            case_sensitive=False,
            rich_help_panel=_MODEL,
        ),
    ] = BackboneName.CONV,
    layers: Annotated[
        int, typer.Option(help="Conv blocks (conv backbone).", min=1, rich_help_panel=_MODEL)
    ] = STEER_DEFAULTS["layers"],
    kernel: Annotated[
        int, typer.Option(help="Conv kernel side (conv backbone).", min=1, rich_help_panel=_MODEL)
    ] = STEER_DEFAULTS["kernel"],
    filters: Annotated[
        int,
        typer.Option(help="Filters per conv block (conv backbone).", min=1, rich_help_panel=_MODEL),
    ] = STEER_DEFAULTS["filters"],
    embedding: Annotated[
        int,
        typer.Option(
            help="Features after the backbone's dense layer.", min=1, rich_help_panel=_MODEL
        ),
    ] = STEER_DEFAULTS["embedding"],
    hidden: Annotated[
        int, typer.Option(help="Units of the head's hidden layer.", min=1, rich_help_panel=_MODEL)
    ] = STEER_DEFAULTS["hidden"],
    epochs: Annotated[
        int,
        typer.Option(
            help="Passes over the training frames.", min=1, rich_help_panel=TRAINING_PANEL
        ),
    ] = STEER_DEFAULTS["epochs"],
    max_steps: MaxSteps = None,
    batch_size: Annotated[
        int, typer.Option(help="Frames per optimizer step.", min=1, rich_help_panel=TRAINING_PANEL)
    ] = STEER_DEFAULTS["batch_size"],
    learning_rate: LearningRate = STEER_FLOAT_DEFAULTS["learning_rate"],
    weight_decay: WeightDecay = STEER_FLOAT_DEFAULTS["weight_decay"],
    loss: Annotated[
        LossName,
        typer.Option(
            help="mse, l1 (= the reported MAE) or huber (delta 10 on the -100..100 scale).",
            case_sensitive=False,
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = LossName.MSE,
    balance_tasks: Annotated[
        bool,
        typer.Option(
            "--balance-tasks/--no-balance-tasks",
            help="Equally many frames of every task in each batch.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = True,
    seed: Annotated[
        int,
        typer.Option(
            help="Seeds the weights, the split and the batch order.", rich_help_panel=TRAINING_PANEL
        ),
    ] = STEER_DEFAULTS["seed"],
    split: Annotated[
        SplitName,
        typer.Option(
            help=(
                "Validation frames: whole runs of each course (run), whole courses (course), or "
                "blocks of --block-frames frames of every run (block)."
            ),
            case_sensitive=False,
            rich_help_panel=_DATA,
        ),
    ] = SplitName.RUN,
    val_fraction: Annotated[
        float,
        typer.Option(help="Fraction of runs / courses / blocks held out.", rich_help_panel=_DATA),
    ] = STEER_FLOAT_DEFAULTS["val_fraction"],
    block_frames: Annotated[
        int, typer.Option(help="Frames per block (--split block).", min=1, rich_help_panel=_DATA)
    ] = STEER_DEFAULTS["block_frames"],
    val_frames: Annotated[
        int | None,
        typer.Option(
            help="Validate on at most N held-out frames, evenly spaced (default: all).",
            rich_help_panel=_DATA,
        ),
    ] = None,
    mirror: Annotated[
        bool,
        typer.Option(
            "--mirror/--no-mirror",
            help="Mirrored frames (negated steering) train the opposite task (docs/spec.md §3).",
            rich_help_panel=_DATA,
        ),
    ] = True,
    crop: Annotated[
        bool,
        typer.Option(
            "--crop/--no-crop",
            help="Also train on the shards' cropped courses (when they exist).",
            rich_help_panel=_DATA,
        ),
    ] = True,
    device: Device = DeviceName.AUTO,
    precision: Precision = PrecisionName.AUTO,
    channels_last: ChannelsLast = True,
    threads: Threads = None,
    keep_freed_memory: KeepFreedMemory = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
    quiet: Quiet = False,
) -> None:
    """Train the task networks (help text: `STEER_HELP`)."""
    from drivelog.io.shards import read_frames_manifest
    from drivelog.navigate.config import SteerModelConfig, SteerTrainConfig
    from drivelog.navigate.steer_training import train_steer

    from ..progress import RichProgress, stdout

    frames = read_frames_manifest(dataset)
    model = SteerModelConfig(
        arch=arch.value,
        backbone=backbone.value,
        layers=layers,
        kernel=kernel,
        filters=filters,
        embedding=embedding,
        hidden=hidden,
        channels=frames.channels,
        height=frames.height,
        width=frames.width,
    )
    config = SteerTrainConfig(
        model=model,
        epochs=epochs,
        max_steps=max_steps,
        batch_size=batch_size,
        learning_rate=learning_rate,
        weight_decay=weight_decay,
        loss=loss.value,
        split=split.value,
        val_fraction=val_fraction,
        block_frames=block_frames,
        val_frames=val_frames,
        mirror=mirror,
        crop=crop,
        balance_tasks=balance_tasks,
        precision=precision.value,
        channels_last=channels_last,
        device=device.value,
        threads=threads,
        seed=seed,
        keep_freed_memory=keep_freed_memory,
    )
    result = train_steer(dataset, output, config, progress=RichProgress(quiet=quiet or as_json))
    if as_json:
        stdout.print_json(json.dumps(result.to_dict()))
    else:
        _print_steer(result)
    if result.warnings:
        _print_warnings(result.warnings)
        raise typer.Exit(3)


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _print_steer(result: SteerTrainResult) -> None:
    from rich.table import Table

    from drivelog.navigate.config import STEERING_SCALE, TASKS

    from ..progress import stdout

    epochs = Table(
        title=f"drivelog train steer -> {result.run_dir} ({result.model_config.name}, "
        f"{result.device}, {result.precision})",
        title_justify="left",
    )
    for column in ("epoch", "step", "train loss", "val MAE", *map(str, TASKS), "frames/s"):
        epochs.add_column(column, justify="right")
    for m in result.epochs:
        timing = result.timing(m)
        epochs.add_row(
            f"{m.epoch}{'*' if m.partial else ''}",
            str(m.step),
            _fmt(m.train_loss, 4),
            _fmt(m.val.mae),
            *(_fmt(v) for v in m.val.per_task),
            "-" if timing is None else f"{timing.examples_per_s:.0f}",
        )
    stdout.print(epochs)
    final = Table(
        title="validation steering MAE (-100..100) of the best checkpoint vs each task's mean",
        title_justify="left",
    )
    for column in ("task", "train frames", "mean steering", "val frames", "MAE", "baseline MAE"):
        final.add_column(column, justify="left" if column == "task" else "right")
    for k, task in enumerate(TASKS):
        final.add_row(
            str(task),
            str(result.task_frames[k]),
            f"{result.task_means[k] * STEERING_SCALE:+.1f}",
            str(result.validation.frames[k]),
            _fmt(result.validation.per_task[k]),
            _fmt(result.baseline.per_task[k]),
        )
    final.add_row(
        "all",
        str(sum(result.task_frames)),
        "",
        str(sum(result.validation.frames)),
        _fmt(result.validation.mae),
        _fmt(result.baseline.mae),
    )
    stdout.print(final)
    if any(m.partial for m in result.epochs):
        stdout.print("* stopped before the epoch's end", highlight=False)
    held_out = ", ".join(result.val_runs) if result.val_runs else "-"
    stdout.print(
        f"held out: {held_out}\nstopped by: {result.stopped} after {result.steps} steps\n"
        f"best checkpoint: {result.best_checkpoint}\nlast checkpoint: {result.last_checkpoint}",
        markup=False,
        highlight=False,
    )


def _print_warnings(warnings: tuple[str, ...]) -> None:
    from ..progress import stderr

    for warning in warnings:
        stderr.print(f"warning: {warning}", markup=False, highlight=False, soft_wrap=True)


@label_rule_flags
def repeat(  # noqa: PLR0917 - typer maps every flag to an argument
    drive_log: Annotated[
        Path, typer.Argument(help="The repeat drive log (.mcap) to play.", show_default=False)
    ],
    output: Annotated[
        Path,
        typer.Option("--output", "-o", help="The MCAP to write.", show_default=False),
    ],
    memory: Annotated[
        Path,
        typer.Option(help="The memory queue of the path (`drivelog teach`).", show_default=False),
    ],
    model: Annotated[
        Path,
        typer.Option(
            help="The MCN checkpoint that detects section ends (`drivelog train`: best.pt, "
            "or ensemble.json of --members K).",
            show_default=False,
        ),
    ],
    steer: Annotated[
        Path,
        typer.Option(
            help="The steering checkpoint of the task networks (`drivelog train steer`).",
            show_default=False,
        ),
    ],
    max_mae: Annotated[
        float,
        typer.Option(
            help="A section passes only with a steering MAE of at most this (-100..100).", min=0
        ),
    ] = REPEAT_FLOAT_DEFAULTS["max_mae"],
    trigger_frames: Annotated[
        int,
        typer.Option(help="A trigger = N consecutive frames with p > --threshold.", min=1),
    ] = REPEAT_DEFAULTS["trigger_frames"],
    threshold: Annotated[
        float, typer.Option(help="MCN probability that counts towards a trigger.")
    ] = REPEAT_FLOAT_DEFAULTS["threshold"],
    end_frames: Annotated[
        int, typer.Option(help="Section end E_j = its last N frames (docs/spec.md §8).", min=1)
    ] = REPEAT_DEFAULTS["end_frames"],
    buffer_frames: Annotated[
        int,
        typer.Option(
            help="Buffer B_j = the N frames before E_j; a switch in B_j or E_j is on time.", min=0
        ),
    ] = REPEAT_DEFAULTS["buffer_frames"],
    threads: Annotated[
        int, typer.Option(help="torch CPU threads (the vehicle's budget: 1).", min=1)
    ] = 1,
    dataset: Annotated[
        Path | None,
        typer.Option(
            "--dataset",
            help=(
                "A labelled dataset: the run's true sections are the ones it holds for the run "
                "(refined ends included), else its label rule for the run's course."
            ),
            show_default=False,
        ),
    ] = None,
    label: LabelConfig | None = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    quiet: Quiet = False,
) -> None:
    from drivelog.evaluate.sections import section_source
    from drivelog.navigate.config import NavigatorConfig
    from drivelog.navigate.repeat import RepeatConfig, repeat_drive_log

    from ..progress import RichProgress, stdout

    config = RepeatConfig(
        navigator=NavigatorConfig(trigger_frames=trigger_frames, threshold=threshold),
        end_frames=end_frames,
        buffer_frames=buffer_frames,
        max_mae=max_mae,
        threads=threads,
    )
    result = repeat_drive_log(
        drive_log,
        output,
        memory=memory,
        model=model,
        steer=steer,
        config=config,
        sections=section_source(
            dataset,
            label,
        ),
        progress=RichProgress(quiet=quiet or as_json),
    )
    if as_json:
        stdout.print_json(json.dumps(result.to_dict()))
    else:
        _print_repeat(result)
    if result.warnings:
        _print_warnings(result.warnings)
        raise typer.Exit(3)


def _print_repeat(result: RepeatResult) -> None:
    from rich.table import Table

    from ..progress import stdout

    verdict = "PASS" if result.passed else "FAIL"
    table = Table(
        title=(
            f"drivelog repeat {result.run.name} -> {result.output}: {verdict} "
            f"({sum(s.passed for s in result.sections)}/{len(result.sections)} sections)"
        ),
        caption=(
            "switch: frame (next task start - next section start); on time = inside the "
            f"section's buffer + end; pass = on time and MAE <= {result.config.max_mae:g}"
        ),
        title_justify="left",
    )
    head = ("#", "dir", "frames", "switch", "timing", "MAE", "MAE on task", "pass")
    for column in head:
        table.add_column(column, justify="right")
    for k, s in enumerate(result.sections):
        sw = s.switch
        switch = "-" if sw.switch_frame is None else f"{sw.switch_frame} ({sw.offset_frames:+d})"
        table.add_row(
            str(k),
            sw.direction,
            f"{sw.section_start}..{sw.section_stop - 1}",
            switch,
            str(sw.timing),
            _fmt(s.mae, 1),
            _fmt(s.mae_on_task, 1),
            "yes" if s.passed else "[red]NO[/red]",
        )
    stdout.print(table)
    done = (
        "the queue never emptied"
        if result.emptied_frame is None
        else f"the queue emptied at frame {result.emptied_frame}"
    )
    stdout.print(
        f"{result.commands} commands for {result.n_frames} frames; steering MAE "
        f"{result.mae:.1f}; {done}; navigator {result.frames_per_s:.0f} frames/s "
        f"({result.config.threads or 'default'} thread(s), decode + both networks)",
        markup=False,
        highlight=False,
    )
    stdout.print(
        f"sections: {result.sections_source}", markup=False, highlight=False, soft_wrap=True
    )


def register(app: typer.Typer) -> None:
    from .train import train_app

    train_app.command("steer", help=STEER_HELP)(train_steer_command)
    app.command("repeat", help=REPEAT_HELP)(repeat)
