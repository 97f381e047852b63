"""Configs of the navigate stage: the task networks (`SteerModelConfig`), their training
(`SteerTrainConfig`) and the navigator (`NavigatorConfig`).

Frozen dataclasses with documented defaults, ``to_dict()`` / ``from_dict()``; the model and training
configs are stored in every steering checkpoint, so the navigator rebuilds exactly the network that
was trained. This module imports no torch: the CLI builds configs before torch is loaded.

The tasks (docs/spec.md §9) are the section directions, in the fixed order `TASKS`: the order of the
per-task networks and of the conditioned network's one-hot input.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Final, Literal, get_args

from drivelog.config_dict import check_choice, config_from_dict
from drivelog.contracts.dataset import Direction
from drivelog.errors import NavigateError, TrainError
from drivelog.evaluate.trigger import TRIGGER_FRAMES, TRIGGER_THRESHOLD
from drivelog.model.config import DeviceName, Precision

Arch = Literal["per-task", "conditioned"]
Backbone = Literal["conv", "pilotnet"]
Loss = Literal["mse", "l1", "huber"]
SteerSplit = Literal["run", "course", "block"]

ARCHS: Final = get_args(Arch)
BACKBONES: Final = get_args(Backbone)
LOSSES: Final = get_args(Loss)
STEER_SPLITS: Final = get_args(SteerSplit)

TASKS: Final = (Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT)
"""The tasks in network order: per-task network k / one-hot position k steers ``TASKS[k]``."""
STEERING_SCALE: Final = 100.0
"""Networks predict ``steering_norm / STEERING_SCALE`` (-1 full left .. +1 full right)."""


def task_index(direction: str) -> int:
    """The network index of a direction (``"straight"`` -> 0, ``"left"`` -> 1, ``"right"`` -> 2)."""
    try:
        return TASKS.index(Direction(str(direction)))
    except ValueError as err:
        names = ", ".join(str(t) for t in TASKS)
        raise NavigateError(f"unknown task {direction!r}; the tasks are {names}") from err


@dataclass(frozen=True, slots=True)
class SteerModelConfig:
    """The steering regressors of docs/spec.md §9: model-size frames -> normalised steering."""

    arch: Arch = "per-task"
    """"per-task": one network per task (left, right, straight), the paper's hierarchy (Solomon
    et al. 2019); "conditioned": one shared network with the task as a one-hot input, which the
    same group used later. Compare the two with `drivelog train steer --arch`."""
    backbone: Backbone = "conv"
    """"conv": the MCN's Conv-k blocks [conv, ReLU, 2x2 max-pool, batch norm] then a dense layer
    to ``embedding`` features; "pilotnet": NVIDIA's PilotNet convolutions (24, 36, 48 filters 5x5
    stride 2, then 64, 64 filters 3x3, "same" padding) then a dense layer to ``embedding``."""
    layers: int = 4
    """Conv blocks of the "conv" backbone (ignored by "pilotnet")."""
    kernel: int = 3
    """Conv kernel side of the "conv" backbone (ignored by "pilotnet")."""
    filters: int = 32
    """Filters of every "conv" block (ignored by "pilotnet"); 32 keeps the navigator fast."""
    embedding: int = 50
    """Features after the backbone's dense layer."""
    hidden: int = 32
    """Units of the head's hidden layer (embedding [+ one-hot task] -> hidden -> steering)."""
    channels: int = 6
    """Input channels: 6 (stereo, two RGB eyes stacked) or 3 (mono)."""
    height: int = 47
    """Input height in pixels (docs/spec.md §4)."""
    width: int = 84
    """Input width in pixels (docs/spec.md §4)."""

    def __post_init__(self) -> None:
        check_choice("arch", self.arch, ARCHS, error=TrainError)
        check_choice("backbone", self.backbone, BACKBONES, error=TrainError)
        for name in ("layers", "kernel", "filters", "embedding", "hidden", "channels"):
            if getattr(self, name) < 1:
                raise TrainError(
                    f"steer model config: {name} must be >= 1, got {getattr(self, name)}"
                )
        if self.height < 8 or self.width < 8:
            raise TrainError(
                f"steer model config: frames of {self.height}x{self.width} are too small (>= 8x8)"
            )

    @property
    def name(self) -> str:
        return f"steer-{self.arch}-{self.backbone}"

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self.channels, self.height, self.width

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SteerModelConfig:
        return config_from_dict(cls, data, "steer model config", error=TrainError)


@dataclass(frozen=True, slots=True)
class SteerTrainConfig:
    """One run of `drivelog train steer`. Flags map one to one onto these fields."""

    model: SteerModelConfig = dataclasses.field(default_factory=SteerModelConfig)
    """The networks to train (`--arch`, `--backbone` and the model options)."""
    epochs: int = 10
    """Passes over the training frames (an epoch = training frames / batch size steps)."""
    max_steps: int | None = None
    """Stop after this many optimizer steps in total (None = no limit)."""
    batch_size: int = 64
    """Frames per optimizer step."""
    learning_rate: float = 1e-3
    """Adam's step size."""
    weight_decay: float = 0.0
    """Adam's L2 weight decay."""
    loss: Loss = "mse"
    """"mse" (PilotNet's), "l1" (the reported metric, MAE) or "huber" (smooth L1, delta 0.1 in
    normalised steering = 10 on the -100..100 scale)."""
    split: SteerSplit = "run"
    """Validation frames: "run" holds out whole runs of each course that has two or more runs
    (their mirrored and cropped copies too), "course" whole courses, "block" blocks of
    `block_frames` consecutive frames of every run (neighbouring frames are near copies, so a
    split by frame would measure memory, not steering)."""
    val_fraction: float = 0.15
    """Fraction of the runs / courses / blocks held out (at least one run of a course with two
    or more runs, at least one course of two or more)."""
    block_frames: int = 30
    """Frames per block of the "block" split."""
    val_frames: int | None = None
    """Validate on at most this many held-out frames, evenly spaced (None = all of them)."""
    mirror: bool = True
    """Mirror augmentation (docs/spec.md §3): mirrored frames with negated steering train the
    opposite task (a left section mirrored trains the right network). The frame shards' mirrored
    courses are used where `drivelog pairs build` made them; otherwise frames are mirrored on the
    fly (flip, swap the eyes) with the same transform."""
    crop: bool = True
    """Also train on the frame shards' cropped courses (when `drivelog pairs build` made them)."""
    balance_tasks: bool = True
    """Every task gets as many training examples (straight frames dominate a course): per-task
    networks take turns, one task a batch; a conditioned network's batches hold equally many
    frames of every task. Off: tasks in proportion to their frames."""
    precision: Precision = "auto"
    """Backbone arithmetic in training: "bf16" autocast, "fp32", or "auto" (bf16 where the CPU or
    GPU has native bf16). Validation and the navigator run in fp32."""
    channels_last: bool = True
    """Run the convolutions in channels-last memory layout (faster on CPU)."""
    device: DeviceName = "auto"
    """"cpu", "cuda", or "auto" (CUDA when present, else CPU)."""
    threads: int | None = None
    """torch CPU threads (None = torch's default, one per core)."""
    seed: int = 0
    """Seeds the initial weights, the split and the batch order: same seed, data and thread
    count => the same weights on the CPU."""
    keep_freed_memory: bool = True
    """Ask glibc to keep freed memory for reuse (`drivelog.allocator.keep_freed_memory`)."""

    def __post_init__(self) -> None:
        if not isinstance(self.model, SteerModelConfig):
            raise TrainError(
                f"steer train config: model must be a SteerModelConfig, got {self.model!r}"
            )
        positive = {"epochs": self.epochs, "batch_size": self.batch_size}
        positive |= {"block_frames": self.block_frames}
        for name, value in positive.items():
            if value < 1:
                raise TrainError(f"steer train config: {name} must be >= 1, got {value}")
        for name in ("max_steps", "threads", "val_frames"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise TrainError(f"steer train config: {name} must be >= 1, got {value}")
        if self.learning_rate <= 0:
            raise TrainError(
                f"steer train config: learning_rate must be > 0, got {self.learning_rate}"
            )
        if not 0.0 <= self.val_fraction < 1.0:
            raise TrainError(
                f"steer train config: val_fraction must lie in [0, 1), got {self.val_fraction}"
            )
        check_choice("loss", self.loss, LOSSES, error=TrainError)
        check_choice("split", self.split, STEER_SPLITS, error=TrainError)
        check_choice("precision", self.precision, get_args(Precision), error=TrainError)
        check_choice("device", self.device, get_args(DeviceName), error=TrainError)

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["model"] = self.model.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SteerTrainConfig:
        data = dict(data)
        if isinstance(data.get("model"), dict):
            data["model"] = SteerModelConfig.from_dict(data["model"])
        return config_from_dict(cls, data, "steer train config", error=TrainError)


@dataclass(frozen=True, slots=True)
class NavigatorConfig:
    """How the `Navigator` switches tasks (docs/spec.md §7) and what it commands when done."""

    trigger_frames: int = TRIGGER_FRAMES
    """A trigger = this many consecutive frames with p > ``threshold`` (the metric's rule)."""
    threshold: float = TRIGGER_THRESHOLD
    """The MCN probability above which a frame counts towards a trigger."""
    channels_last: bool = True
    """Run both networks' convolutions in channels-last layout (faster on CPU)."""

    def __post_init__(self) -> None:
        if self.trigger_frames < 1:
            raise NavigateError(
                f"navigator config: trigger_frames must be >= 1, got {self.trigger_frames}"
            )
        if not 0.0 < self.threshold < 1.0:
            raise NavigateError(
                f"navigator config: threshold must lie in (0, 1), got {self.threshold}"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
