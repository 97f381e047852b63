"""`drivelog train`: a group whose default command trains the MCN (`drivelog train mcn`).

``drivelog train DATASET -o RUN`` is ``drivelog train mcn DATASET -o RUN``. Other trainers join the
group: ``from cli.commands.train import train_app`` and ``@train_app.command("steer")``.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from drivelog.model.config import model_preset
from drivelog.train.config import TrainConfig

from ..groups import DefaultCommandGroup
from ..options import (
    SPEED_PANEL,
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

if TYPE_CHECKING:
    from drivelog.train.epochs import TrainResult

_D = TrainConfig()
_MODEL = "Model (docs/spec.md §6; defaults: the preset's)"

TRAIN_HELP = (
    "Train section-end detectors. Without a subcommand, `drivelog train DATASET -o RUN` "
    "trains the Manager Classifier Network (`drivelog train mcn`)."
)
MCN_HELP = (
    "Train the Manager Classifier Network (or a variant of the paper's studies) on a dataset's "
    "pair shards (`drivelog pairs build`).\n\n"
    "Adam and binary cross-entropy on the paper's batches: 8 pairs from one section of one "
    "course; --sections-per-step of them make one optimizer step. Each epoch ends with a "
    "validation pass (loss, accuracy, AUROC) and checkpoints in RUN: checkpoints/epoch-NNN.pt, "
    "last.pt and best.pt (lowest validation loss), with metrics.jsonl, metrics.csv and "
    "training-curve.png. --max-steps / --max-minutes stop early (validated and saved); "
    "--resume continues a run where it stopped. --members K trains K runs from seeds "
    "seed..seed+K-1 into RUN/member-k and writes RUN/ensemble.json, a detector that averages "
    "their probabilities (use it wherever a checkpoint goes).\n\n"
    "Models (--model): lstm (the paper's MCN: Conv-4, 50-d embedding, l1cross+l2cross memory, "
    "LSTM(10)), rnn, dense, transformer, conv3d, and the ablations remFE, remMEM, remDIF and "
    "the naive classifier baseline (naive). The options under 'Model' change one field of the "
    "preset, e.g. --layers 5 or --memory l2cross.\n\n"
    "Speed: bf16 autocast where the CPU has native bf16 (--precision auto), channels-last "
    "convolutions, and glibc told to keep freed memory (the runtime form of "
    "GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736); these "
    "defaults are verified against fp32 with bench/train.py.\n\n"
    "Examples:\n\n"
    "drivelog train dataset -o runs/mcn\n\n"
    "drivelog train dataset -o runs/mcn --max-minutes 10\n\n"
    "drivelog train dataset -o runs/ens --members 3 --max-steps 2000\n\n"
    "drivelog train dataset -o runs/mcn --resume --epochs 20\n\n"
    "drivelog train dataset -o runs/mcn --val-pairs held-out.toml --val-every-steps 200\n\n"
    "drivelog train dataset -o runs/transformer --model transformer --seed 3\n\n"
    "drivelog train dataset -o runs/l5 --layers 5 --memory l1cross+l2cross\n\n"
    "More than one process: start the same command under torch's launcher, e.g. "
    "`torchrun --nproc-per-node 2 --no-python drivelog train dataset -o runs/mcn` (add "
    "--nnodes, --node-rank and --rdzv-endpoint for several machines). DistributedDataParallel "
    "(gloo on the CPU, nccl on CUDA): one step takes one --sections-per-step group on every "
    "process, and rank 0 alone validates, prints and writes RUN. --resume starts every rank "
    "from rank 0's last.pt, with the run's number of processes; every rank reads DATASET. "
    "At one process the run is the plain command's, byte for byte. Under torchrun a run with "
    "warnings exits 0 (torchrun counts any other status as a failed rank)."
)


class ModelName(StrEnum):
    """`--model`: the presets of `drivelog.model.config.PRESETS`."""

    LSTM = "lstm"
    RNN = "rnn"
    DENSE = "dense"
    TRANSFORMER = "transformer"
    CONV3D = "conv3d"
    REM_FE = "remFE"
    REM_MEM = "remMEM"
    REM_DIF = "remDIF"
    NAIVE = "naive"


class TrainGroup(DefaultCommandGroup):
    """`drivelog train ARGS` runs `drivelog train mcn ARGS` unless ARGS name a subcommand."""

    default_command = "mcn"


train_app = typer.Typer(
    cls=TrainGroup,
    name="train",
    help=TRAIN_HELP,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)


@train_app.callback()
def _train_group() -> None:
    """Train section-end detectors (default: the MCN)."""


def train_mcn_command(  # noqa: PLR0917 - typer maps every flag to an argument
    dataset: Annotated[
        Path,
        typer.Argument(
            help="A dataset with pair shards (`drivelog pairs build`).", show_default=False
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "--output", "-o", help="The run folder to write (or --resume).", show_default=False
        ),
    ],
    model: Annotated[
        ModelName,
        typer.Option(help="Model preset.", case_sensitive=False, rich_help_panel=_MODEL),
    ] = ModelName.LSTM,
    layers: Annotated[
        int | None, typer.Option(help="Conv blocks (paper: 4/5/6).", rich_help_panel=_MODEL)
    ] = None,
    kernel: Annotated[
        int | None, typer.Option(help="Conv kernel side (paper: 3/4/5).", rich_help_panel=_MODEL)
    ] = None,
    filters: Annotated[
        int | None,
        typer.Option(help="Filters per conv block (paper: 32/64/128).", rich_help_panel=_MODEL),
    ] = None,
    embedding: Annotated[
        int | None,
        typer.Option(help="Embedding size (paper: 25/50/100).", rich_help_panel=_MODEL),
    ] = None,
    memory: Annotated[
        str | None,
        typer.Option(
            help=(
                "Memory-layer distances joined by '+': diff, absdiff, sqdiff, l1, l2, cossim, "
                "each paired or with 'cross' (e.g. l1cross+l2cross); none = remMEM."
            ),
            rich_help_panel=_MODEL,
        ),
    ] = None,
    hidden: Annotated[
        int | None,
        typer.Option(help="LSTM / RNN hidden units (paper: 10).", rich_help_panel=_MODEL),
    ] = None,
    time_kernel: Annotated[
        int | None,
        typer.Option(
            help="Transformer time-convolution / 3-D conv kernel length, frames.",
            rich_help_panel=_MODEL,
        ),
    ] = None,
    transformer_heads: Annotated[
        int | None, typer.Option(help="Transformer attention heads.", rich_help_panel=_MODEL)
    ] = None,
    input_norm: Annotated[
        str | None,
        typer.Option(
            help="Conv extractor input: none (pixels / 255, the paper), frame (each frame's "
            "channels standardised, so exposure and lighting cancel out) or local (each pixel "
            "against its 9x9 neighbourhood, SeqSLAM's patch normalisation).",
            rich_help_panel=_MODEL,
        ),
    ] = None,
    unit_embedding: Annotated[
        bool | None,
        typer.Option(
            "--unit-embedding/--no-unit-embedding",
            help="Scale every Conv embedding to unit length (default: off, the paper).",
            rich_help_panel=_MODEL,
        ),
    ] = None,
    epochs: Annotated[
        int, typer.Option(help="Passes over the training pairs.", rich_help_panel=TRAINING_PANEL)
    ] = _D.epochs,
    max_steps: MaxSteps = None,
    max_minutes: Annotated[
        float | None,
        typer.Option(
            help="Stop training after this many minutes (this invocation), then validate.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume",
            help="Continue the run in --output from last.pt.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = False,
    seed: Annotated[
        int,
        typer.Option(help="Seeds the weights and the batch order.", rich_help_panel=TRAINING_PANEL),
    ] = _D.seed,
    learning_rate: LearningRate = _D.learning_rate,
    weight_decay: WeightDecay = _D.weight_decay,
    positive_weight: Annotated[
        float,
        typer.Option(
            help="Weight of a positive pair in the loss (1.0, the paper's; 2.0 weighs docs/spec.md "
            "§5's two negatives per positive equally).",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = _D.positive_weight,
    members: Annotated[
        int,
        typer.Option(
            help="Train an ensemble of this many runs (seeds seed, seed+1, ...) into "
            "RUN/member-k and write RUN/ensemble.json (their mean probability).",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = 1,
    views: Annotated[
        bool,
        typer.Option(
            "--views/--no-views",
            help="Each step, show the reference frames and the test frames through two random "
            "cameras (shift of up to 4 px ~ 4 deg of yaw, exposure, gamma, white balance, "
            "noise): robustness to a repeat drive under other light or a turned camera.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = _D.views,
    val_batches: Annotated[
        int | None,
        typer.Option(
            help="Validate on at most N section batches (default: all).",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = None,
    val_pairs: Annotated[
        Path | None,
        typer.Option(
            help="A TOML file of held-out (teach, repeat) drive logs (eval's --pairs format): "
            "each validation also takes their one-shot score (logged as val_oneshot) and "
            "best.pt is the checkpoint that scores highest, not the lowest val loss. E.g. "
            "laps of a recording the dataset does not hold.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = None,
    val_held_out_runs: Annotated[
        bool,
        typer.Option(
            help="Without --val-pairs, on a dataset whose pairs hold out whole runs (`drivelog "
            "pairs build --split run`): take the one-shot score on pairs of those runs at each "
            "validation (val_oneshot) and choose best.pt by it.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = _D.val_held_out_runs,
    val_every_steps: Annotated[
        int | None,
        typer.Option(
            help="Also validate and checkpoint every N optimizer steps (default: at epoch "
            "ends only).",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = None,
    calibrate_threshold: Annotated[
        bool,
        typer.Option(
            "--calibrate-threshold/--no-calibrate-threshold",
            help="Naive classifier: fit its cosine threshold on training pairs each epoch.",
            rich_help_panel=TRAINING_PANEL,
        ),
    ] = _D.calibrate_threshold,
    device: Device = DeviceName.AUTO,
    precision: Precision = PrecisionName.AUTO,
    sections_per_step: Annotated[
        int,
        typer.Option(
            help="Section batches (8 pairs each) per optimizer step.", rich_help_panel=SPEED_PANEL
        ),
    ] = _D.sections_per_step,
    channels_last: ChannelsLast = _D.channels_last,
    threads: Threads = None,
    keep_freed_memory: KeepFreedMemory = _D.keep_freed_memory,
    quiet: Quiet = False,
) -> None:
    """Train the MCN (help text: `MCN_HELP`)."""
    from drivelog.errors import TrainError
    from drivelog.io.shards import read_frames_manifest
    from drivelog.train.distributed import world_from_env
    from drivelog.train.training import train_mcn

    from ..progress import RichProgress

    world = world_from_env()
    if world.distributed and members > 1:
        raise TrainError(
            f"--members {members} under torchrun ({world.world_size} processes): train the "
            f"members one by one (--seed k -o RUN/member-k), or drop torchrun"
        )
    quiet = quiet or not world.main

    frames = read_frames_manifest(dataset)
    overrides = {
        "layers": layers,
        "kernel": kernel,
        "filters": filters,
        "embedding": embedding,
        "memory": memory,
        "hidden": hidden,
        "time_kernel": time_kernel,
        "transformer_heads": transformer_heads,
        "input_norm": input_norm,
        "unit_embedding": unit_embedding,
    }
    model_config = model_preset(
        model.value,
        channels=frames.channels,
        height=frames.height,
        width=frames.width,
        **{k: v for k, v in overrides.items() if v is not None},
    )
    config = TrainConfig(
        model=model_config,
        epochs=epochs,
        max_steps=max_steps,
        max_minutes=max_minutes,
        learning_rate=learning_rate,
        weight_decay=weight_decay,
        positive_weight=positive_weight,
        views=views,
        sections_per_step=sections_per_step,
        precision=precision.value,
        channels_last=channels_last,
        device=device.value,
        threads=threads,
        seed=seed,
        val_batches=val_batches,
        keep_freed_memory=keep_freed_memory,
        calibrate_threshold=calibrate_threshold,
        val_pairs=None if val_pairs is None else str(val_pairs),
        val_held_out_runs=val_held_out_runs,
        val_every_steps=val_every_steps,
        resume=resume,
    )
    if members > 1:
        from drivelog.model.ensemble import ENSEMBLE_NAME
        from drivelog.train.ensemble import train_ensemble

        from ..progress import stdout

        results = train_ensemble(
            dataset, output, config, members, progress=RichProgress(quiet=quiet)
        )
        for result in results:
            _print_summary(result)
        stdout.print(f"ensemble: {output / ENSEMBLE_NAME}", markup=False, highlight=False)
        if any(r.warnings for r in results):
            raise typer.Exit(3)
        return
    result = train_mcn(dataset, output, config, progress=RichProgress(quiet=quiet))
    if not world.main:
        return
    _print_summary(result)
    if result.warnings and not world.distributed:
        raise typer.Exit(3)


def _print_summary(result: TrainResult) -> None:
    from rich.table import Table

    from ..progress import stderr, stdout

    table = Table(
        title=f"drivelog train -> {result.run_dir} ({result.model_config.name}, "
        f"{result.device}, {result.precision})",
        title_justify="left",
    )
    for column in ("epoch", "step", "train loss", "val loss", "val acc", "val AUROC", "pairs/s"):
        table.add_column(column, justify="right")

    def fmt(value: float | None, digits: int = 4) -> str:
        return "-" if value is None else f"{value:.{digits}f}"

    for m in result.epochs:
        timing = result.timing(m)
        table.add_row(
            f"{m.epoch}{'*' if m.partial else ''}",
            str(m.step),
            fmt(m.train_loss),
            fmt(m.val_loss),
            fmt(m.val_accuracy, 3),
            fmt(m.val_auroc, 3),
            "-" if timing is None else f"{timing.examples_per_s:.1f}",
        )
    stdout.print(table)
    if any(m.partial for m in result.epochs):
        stdout.print("* stopped before the epoch's end (--resume continues it)", highlight=False)
    stdout.print(
        f"stopped by: {result.stopped} after {result.steps} steps\n"
        f"best checkpoint: {result.best_checkpoint}\nlast checkpoint: {result.last_checkpoint}",
        markup=False,
        highlight=False,
    )
    for warning in result.warnings:
        stderr.print(f"warning: {warning}", markup=False, highlight=False, soft_wrap=True)


train_app.command("mcn", help=MCN_HELP)(train_mcn_command)


def register(app: typer.Typer) -> None:
    app.add_typer(train_app, name="train")
