"""Options several commands share, defined once so that they read and behave alike.

`Quiet` is every stage command's ``--quiet``. The rest are the trainers' (`drivelog train mcn`,
`drivelog train steer`): their optimiser, budget and speed flags, under the help panels
`TRAINING_PANEL` and `SPEED_PANEL`. Defaults stay with each command (its config's).
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Final

import typer

TRAINING_PANEL: Final = "Training"
SPEED_PANEL: Final = "Speed"


class PrecisionName(StrEnum):
    AUTO = "auto"
    BF16 = "bf16"
    FP32 = "fp32"


class DeviceName(StrEnum):
    AUTO = "auto"
    CPU = "cpu"
    CUDA = "cuda"


Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]

MaxSteps = Annotated[
    int | None,
    typer.Option(
        help="Stop after this many optimizer steps in all.", rich_help_panel=TRAINING_PANEL
    ),
]
LearningRate = Annotated[
    float, typer.Option("--lr", help="Adam's learning rate.", rich_help_panel=TRAINING_PANEL)
]
WeightDecay = Annotated[
    float, typer.Option(help="Adam's weight decay.", rich_help_panel=TRAINING_PANEL)
]
Device = Annotated[
    DeviceName,
    typer.Option(help="cpu, cuda, or auto (CUDA when present).", rich_help_panel=SPEED_PANEL),
]
Precision = Annotated[
    PrecisionName,
    typer.Option(
        help="Convolution arithmetic in training: bf16, fp32, or auto (bf16 where native).",
        rich_help_panel=SPEED_PANEL,
    ),
]
ChannelsLast = Annotated[
    bool,
    typer.Option(
        "--channels-last/--no-channels-last",
        help="Channels-last convolutions.",
        rich_help_panel=SPEED_PANEL,
    ),
]
Threads = Annotated[
    int | None,
    typer.Option(help="torch CPU threads (default: one per core).", rich_help_panel=SPEED_PANEL),
]
KeepFreedMemory = Annotated[
    bool,
    typer.Option(
        "--keep-freed-memory/--no-keep-freed-memory",
        help="Let glibc keep freed memory for reuse (faster; the process keeps its peak).",
        rich_help_panel=SPEED_PANEL,
    ),
]
