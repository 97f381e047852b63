"""The training run's config (`TrainConfig`): a frozen dataclass with documented defaults,
``to_dict()`` / ``from_dict()``, stored in every checkpoint beside the model's
(`drivelog.model.config.MCNConfig`), so resuming trains what was trained. This module imports no
torch: the CLI builds configs before torch is loaded.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Final, TypeVar, get_args

from drivelog.config_dict import check_choice, config_from_dict
from drivelog.errors import TrainError
from drivelog.model.config import DeviceName, MCNConfig, Precision

_T = TypeVar("_T")


@dataclass(frozen=True, slots=True)
class TrainConfig:
    """One training run (`drivelog train`). Flags map one to one onto these fields."""

    model: MCNConfig = dataclasses.field(default_factory=MCNConfig)
    """The model to train (`--model` and the model options)."""
    epochs: int = 10
    """Passes over the training pairs (the paper trained 10)."""
    max_steps: int | None = None
    """Stop after this many optimizer steps in total (None = no limit)."""
    max_minutes: float | None = None
    """Stop once this much wall-clock time (minutes) has been spent training (None = no limit);
    the run then validates and checkpoints, and `--resume` continues it."""
    learning_rate: float = 1e-3
    """Adam's step size."""
    weight_decay: float = 0.0
    """Adam's L2 weight decay."""
    positive_weight: float = 1.0
    """Weight of a positive pair in the binary cross-entropy (torch's ``pos_weight``). The pairs
    hold two negatives per positive (docs/spec.md §5); 2.0 weighs the classes equally (the paper:
    1.0; on the simulator's lab courses 2.0 did not score better than 1.0)."""
    views: bool = False
    """Each step, the frames of the reference windows and those of the test windows are seen
    through two random cameras (`drivelog.train.views`: shift ~ yaw, exposure, gamma, white
    balance, noise). On the demo's lab courses this made a single model's perturbed split (dim
    light, camera turned 4 deg) score like its clean one, without raising the clean score; an
    ensemble of 3 with views passed 7 of 12 lab drives against 10 without, so the demo leaves
    it off."""
    sections_per_step: int = 1
    """Section batches (8 pairs of one section each, docs/spec.md §5) stacked into one optimizer
    step. 1 is the paper's batch. More gives more pairs/s on the CPU but fewer updates per pair: at
    the same learning rate 8 (64 pairs a step) learned far less from the same pairs
    (bench/train.py --quality), so raise the learning rate with it."""
    precision: Precision = "auto"
    """Extractor arithmetic: "bf16" autocast, "fp32", or "auto" (bf16 where the CPU or GPU has
    native bf16 support, else fp32). The memory layer and differentiator always run in fp32."""
    channels_last: bool = True
    """Run the convolutions in channels-last memory layout (faster on CPU)."""
    device: DeviceName = "auto"
    """"cpu", "cuda", or "auto" (CUDA when present, else CPU)."""
    threads: int | None = None
    """torch CPU threads (None = torch's default, one per core)."""
    seed: int = 0
    """Seeds the initial weights and the batch order; same seed + data + threads => same weights."""
    val_batches: int | None = None
    """Validate on at most this many validation section batches (None = all of them)."""
    keep_freed_memory: bool = True
    """Ask glibc to keep freed memory for reuse (mallopt, the runtime form of GLIBC_TUNABLES in
    docs/performance.md): 1.2-1.3x faster bf16 training at 8 pairs a step, the process holding ~1.3
    GB. Not applied with sections_per_step > 1: the larger, varying blocks fragment the heap
    (13 GB after 60 steps of 64 pairs)."""
    calibrate_threshold: bool = True
    """Naive classifier: after each epoch, set its cosine threshold to the one that separates
    a sample of training pairs best (the paper gives no rule; validation pairs stay unseen)."""
    val_pairs: str | None = None
    """A TOML file of held-out (teach, repeat) drive logs (`drivelog eval --pairs` format): at
    every validation point the one-shot score (docs/spec.md §8) of each pair is taken with the model
    being trained, its mean logged as ``val_oneshot`` in metrics.jsonl, and ``best.pt`` is the
    checkpoint with the highest mean (ties: the lower validation loss). Runs are cut by the
    dataset's label rule for their course. None: best.pt by validation loss, as the paper."""
    val_held_out_runs: bool = True
    """Without ``val_pairs``, where the pair shards hold out whole runs (`drivelog pairs build
    --split run`): take the one-shot score on pairs of those runs
    (`drivelog.train.oneshot_val.held_out_run_pairs`) at every validation point, as with
    ``val_pairs``, and choose ``best.pt`` by it. Off: best.pt by validation loss. Other
    splits hold out no whole run, so it does nothing there."""
    val_every_steps: int | None = None
    """Also validate (and write last.pt, and best.pt when better) every this many optimizer
    steps, not only at each epoch's end (None = at epoch ends only)."""
    resume: bool = False
    """Continue the run in the output folder from its last checkpoint."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if self.epochs < 1:
            raise TrainError(f"train config: epochs must be >= 1, got {self.epochs}")
        if self.max_steps is not None and self.max_steps < 1:
            raise TrainError(f"train config: max_steps must be >= 1, got {self.max_steps}")
        if self.max_minutes is not None and self.max_minutes <= 0:
            raise TrainError(f"train config: max_minutes must be > 0, got {self.max_minutes}")
        if self.sections_per_step < 1:
            raise TrainError(
                f"train config: sections_per_step must be >= 1, got {self.sections_per_step}"
            )
        if not self.positive_weight > 0:
            raise TrainError(
                f"train config: positive_weight must be > 0, got {self.positive_weight}"
            )
        if self.learning_rate <= 0:
            raise TrainError(f"train config: learning_rate must be > 0, got {self.learning_rate}")
        if self.threads is not None and self.threads < 1:
            raise TrainError(f"train config: threads must be >= 1, got {self.threads}")
        if self.val_every_steps is not None and self.val_every_steps < 1:
            raise TrainError(
                f"train config: val_every_steps must be >= 1, got {self.val_every_steps}"
            )
        if self.val_batches is not None and self.val_batches < 1:
            raise TrainError(f"train config: val_batches must be >= 1, got {self.val_batches}")
        if not isinstance(self.model, MCNConfig):
            raise TrainError(f"train config: model must be an MCNConfig, got {self.model!r}")
        _check_choice("precision", self.precision, get_args(Precision))
        _check_choice("device", self.device, get_args(DeviceName))

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["model"] = self.model.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        data = dict(data)
        if isinstance(data.get("model"), dict):
            data["model"] = MCNConfig.from_dict(data["model"])
        return _from_dict(cls, data, "train config")


# Fields that may change when a run is resumed (a budget, where it runs), not what it trains.
RESUMABLE_FIELDS: Final = frozenset(
    {"epochs", "max_steps", "max_minutes", "device", "threads", "val_batches", "keep_freed_memory"}
)


def _check_choice(name: str, value: object, choices: tuple[object, ...]) -> None:
    check_choice(name, value, choices, error=TrainError)


def _from_dict(cls: type[_T], data: dict[str, Any], what: str) -> _T:
    return config_from_dict(cls, data, what, error=TrainError)
