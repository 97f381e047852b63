"""What both training loops share, the MCN's (`drivelog.train.training`) and the task networks'
(`drivelog.navigate.steer_training`): the run folder's file names, the per-epoch timings, the
device and precision, each epoch's seed, the metrics log and the training curve.

Run folder::

    RUN_DIR/config.json           the run's configs and what it trained on
    RUN_DIR/last.pt, best.pt      checkpoints (the last, the best validated)
    RUN_DIR/checkpoints/epoch-001.pt ...
    RUN_DIR/metrics.jsonl         one record per logged step ("kind": "step")
                                  and epoch ("epoch")
    RUN_DIR/metrics.csv           one row per epoch
    RUN_DIR/training-curve.png    the loss and the validation figures
    RUN_DIR/timings.json          seconds and examples/s per epoch
                                  (`drivelog.timings`)
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from drivelog.errors import TrainError
from drivelog.io.atomic import atomic_open, atomic_path

CONFIG_NAME: Final = "config.json"
LAST_NAME: Final = "last.pt"
BEST_NAME: Final = "best.pt"
EPOCH_CHECKPOINT: Final = "checkpoints/epoch-{epoch:03d}.pt"
METRICS_JSONL: Final = "metrics.jsonl"
METRICS_CSV: Final = "metrics.csv"
CURVE_PNG: Final = "training-curve.png"
LOG_EVERY_STEPS: Final = 10


@dataclass(frozen=True, slots=True)
class EpochTiming:
    """The wall-clock figures of one validated epoch: printed, and kept in ``timings.json``."""

    epoch: int  # 1-based, as its `EpochMetrics`
    step: int
    train_seconds: float  # in training steps
    val_seconds: float
    examples_per_s: float  # training examples (pairs; frames for steering) per training second

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """torch's CPU threads set to ``threads`` for the block and put back after it (None: left
    as they are): a training run asks for its threads without changing the caller's."""
    if threads is None:
        yield
        return
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def epoch_timing(timings: Iterable[EpochTiming], epoch: int, step: int) -> EpochTiming | None:
    """The timing of the epoch validated at (``epoch``, ``step``), or None when it was not kept."""
    return next((t for t in timings if (t.epoch, t.step) == (epoch, step)), None)


def epoch_seed(seed: int, epoch: int) -> int:
    """The batch-order seed of epoch ``epoch`` (0-based) of a run seeded ``seed``."""
    return seed * 1_000_003 + epoch


def resolve_device(name: str) -> str:
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: no CUDA device is visible to torch; use --device cpu")
    return name


def native_bf16(device: str) -> bool:
    """Whether ``device`` has native bf16 arithmetic (CPU: AVX512-BF16 or AMX; CUDA: Ampere+)."""
    import torch

    if device == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def resolve_precision(precision: str, device: str) -> str:
    if precision == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    return precision


def write_metrics_log(out_dir: Path, log: list[dict[str, Any]], columns: Sequence[str]) -> None:
    """``metrics.jsonl``: every record of ``log``; ``metrics.csv``: the epoch records'
    ``columns`` (the MCN's and the steering trainer's logs alike)."""
    with atomic_open(out_dir / METRICS_JSONL, "w") as handle:
        for record in log:
            handle.write(json.dumps(record, sort_keys=True) + "\n")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for record in log:
        if record["kind"] == "epoch":
            writer.writerow({k: record.get(k) for k in columns})
    with atomic_open(out_dir / METRICS_CSV, "w") as handle:
        handle.write(buffer.getvalue())


@contextmanager
def curve_figure(
    path: Path, log: list[dict[str, Any]], *, loss: str
) -> Iterator[tuple[Any, Any, list[dict[str, Any]]]]:
    """A two-panel training curve, written to ``path`` on exit (matplotlib Agg, PNG without a
    Software stamp: the same log gives the same bytes). The left panel already holds the
    training loss (each logged step and each epoch's mean; y label ``loss``); yields (left axes,
    right axes, the log's epoch records) for the caller to draw the rest; then every panel gets
    a grid and a legend."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # the backend stays the caller's
    from matplotlib.figure import Figure

    steps = [r for r in log if r["kind"] == "step"]
    epochs = [r for r in log if r["kind"] == "epoch"]
    figure = Figure(figsize=(10, 4), constrained_layout=True)
    FigureCanvasAgg(figure)
    left, right = figure.subplots(1, 2)
    try:
        if steps:
            left.plot([r["step"] for r in steps], [r["loss"] for r in steps], label="train (steps)")
        left.plot(
            [r["step"] for r in epochs],
            [r["train_loss"] for r in epochs],
            "o-",
            label="train (epoch)",
        )
        left.set(xlabel="optimizer step", ylabel=loss, title="loss")
        yield left, right, epochs
        for axes in (left, right):
            axes.grid(alpha=0.3)
            if axes.get_legend_handles_labels()[0]:
                axes.legend()
        with atomic_path(path) as tmp:
            figure.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
    finally:
        figure.clear()
