"""What an MCN run records of each epoch (`EpochMetrics`: no wall-clock figures, so checkpoints and
logs are reproducible), the run's `TrainResult`, and its metrics log and curve.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivelog.model.config import MCNConfig
from drivelog.train.config import TrainConfig
from drivelog.train.core import (
    CURVE_PNG,
    EpochTiming,
    curve_figure,
    epoch_timing,
    write_metrics_log,
)


@dataclass(frozen=True, slots=True)
class EpochMetrics:
    """One validated epoch (or the part of one that a budget allowed); no wall-clock figures,
    so checkpoints and metrics logs are reproducible (those are `EpochTiming`)."""

    epoch: int  # 1-based
    step: int  # optimizer steps so far, all epochs
    train_loss: float
    train_examples: int
    val_loss: float | None
    val_accuracy: float | None
    val_auroc: float | None
    val_examples: int
    partial: bool  # a budget (max_steps / max_minutes) ended the epoch early
    threshold: float | None = None  # remDIF / naive classifier: the cosine threshold
    val_oneshot: float | None = None  # mean one-shot score on --val-pairs (None: not given)
    val_oneshot_passed: int | None = None  # of those pairs, how many passed

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, slots=True)
class TrainResult:
    """What a training run wrote and how it went."""

    run_dir: Path
    best_checkpoint: Path
    last_checkpoint: Path
    epochs: tuple[EpochMetrics, ...]  # every validated epoch of the run, resumed ones included
    steps: int
    stopped: str  # "epochs" | "max_steps" | "max_minutes"
    model_config: MCNConfig
    config: TrainConfig
    device: str
    precision: str  # "bf16" | "fp32": what the extractor ran in
    warnings: tuple[str, ...] = ()
    timings: tuple[EpochTiming, ...] = ()  # those known: timings.json may predate a resume

    def timing(self, metrics: EpochMetrics) -> EpochTiming | None:
        """The timing of an epoch of `epochs` (None when it was not kept)."""
        return epoch_timing(self.timings, metrics.epoch, metrics.step)


def write_metrics(out_dir: Path, log: list[dict[str, Any]]) -> None:
    """``metrics.jsonl`` (every record), ``metrics.csv`` (epochs) and ``training-curve.png``."""
    write_metrics_log(out_dir, log, [f.name for f in dataclasses.fields(EpochMetrics)])
    plot_training_curve(out_dir / CURVE_PNG, log)


def plot_training_curve(path: Path, log: list[dict[str, Any]]) -> None:
    """Loss (training steps and validation) and validation accuracy / AUROC over the steps."""
    with curve_figure(path, log, loss="binary cross-entropy") as (left, right, epochs):
        val = [r for r in epochs if r.get("val_loss") is not None]
        if val:
            steps = [r["step"] for r in val]
            left.plot(steps, [r["val_loss"] for r in val], "s-", label="validation")
            right.plot(steps, [r["val_accuracy"] for r in val], "o-", label="val accuracy")
            auc = [r for r in val if r.get("val_auroc") is not None]
            right.plot(
                [r["step"] for r in auc], [r["val_auroc"] for r in auc], "s-", label="val AUROC"
            )
        right.set(xlabel="optimizer step", ylim=(0.0, 1.02), title="validation")
