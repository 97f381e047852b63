"""Train the task networks (docs/spec.md §9) on a dataset's frames: `drivelog train steer`.

``train_steer(DATASET, RUN_DIR, SteerTrainConfig(...))`` reads every model-size frame of the frame
shards with its steering and task (`drivelog.navigate.steer_data`; mirrored frames train the
opposite task), holds out whole runs for validation (``split``), and trains with Adam on batches
of ``batch_size`` frames. In a per-task model each frame goes through its own task's network only,
so the three networks learn independently from one loop; its batches hold one task each, the tasks
taking turns (``balance_tasks``), so each step runs one network on a full batch. A conditioned
model's batches hold every task alike.

Each epoch ends with a validation pass: the mean absolute error of the clipped prediction against
the human's steering, on the -100..100 scale, per task and over all held-out frames, next to the
baseline that predicts each task's mean training steering. Checkpoints (`steer_checkpoint`):
``checkpoints/epoch-NNN.pt``, ``last.pt`` and ``best.pt`` (lowest validation MAE). Run folder::

    RUN_DIR/config.json            train + model config, dataset, task frames and means
    RUN_DIR/last.pt, best.pt       checkpoints
    RUN_DIR/metrics.jsonl          one record per logged step ("kind": "step") and epoch ("epoch")
    RUN_DIR/metrics.csv            one row per epoch
    RUN_DIR/training-curve.png     loss, and validation MAE per task against the baseline
    RUN_DIR/timings.json           seconds and frames/s per epoch (`drivelog.timings`): the one
                                   file that differs between two runs of the same data and seed

`train_steer_on_samples` is the same loop over any frame array (tests, synthetic tasks). The
run folder, timings, device, precision, seeds, metrics log and curve are the core both
trainers share (`drivelog.train.core`); the glibc helper is `drivelog.allocator`'s.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog.allocator import keep_freed_memory
from drivelog.errors import TrainError
from drivelog.io.atomic import write_json_atomic
from drivelog.navigate.config import STEERING_SCALE, TASKS, SteerModelConfig, SteerTrainConfig
from drivelog.navigate.steer_checkpoint import save_steer_checkpoint
from drivelog.navigate.steer_data import SteerSamples, load_samples, mirror_frames
from drivelog.progress import NULL_PROGRESS, Progress
from drivelog.timings import write_timings
from drivelog.train.core import (
    BEST_NAME,
    CONFIG_NAME,
    CURVE_PNG,
    EPOCH_CHECKPOINT,
    LAST_NAME,
    LOG_EVERY_STEPS,
    EpochTiming,
    curve_figure,
    epoch_seed,
    epoch_timing,
    resolve_device,
    resolve_precision,
    torch_threads,
    write_metrics_log,
)

if TYPE_CHECKING:
    import torch

    from drivelog.navigate.steer_model import SteerNet

PREDICT_BATCH: Final = 256  # frames per validation forward
HUBER_DELTA: Final = 0.1  # normalised steering (10 on the -100..100 scale)


# --- the figures -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class MaeReport:
    """Mean absolute steering error on the -100..100 scale, overall and per task."""

    mae: float | None  # over every frame (None without frames)
    per_task: tuple[float | None, ...]  # TASKS order; None for a task without frames
    frames: tuple[int, ...]  # frames per task

    def to_dict(self, prefix: str) -> dict[str, Any]:
        data: dict[str, Any] = {f"{prefix}_mae": self.mae}
        for task, mae, n in zip(TASKS, self.per_task, self.frames, strict=True):
            data[f"{prefix}_mae_{task}"] = mae
            data[f"{prefix}_frames_{task}"] = n
        return data


def mae_report(predicted: np.ndarray, target: np.ndarray, task: np.ndarray) -> MaeReport:
    """`MaeReport` of normalised predictions against normalised targets (pure)."""
    error = np.abs(np.asarray(predicted, np.float64) - np.asarray(target, np.float64))
    error *= STEERING_SCALE
    task = np.asarray(task)
    per_task = tuple(
        float(error[task == k].mean()) if (task == k).any() else None for k in range(len(TASKS))
    )
    frames = tuple(int((task == k).sum()) for k in range(len(TASKS)))
    return MaeReport(float(error.mean()) if error.size else None, per_task, frames)


def baseline_report(means: list[float], samples: SteerSamples) -> MaeReport:
    """The baseline: every frame predicted as its task's mean training steering."""
    return mae_report(np.asarray(means)[samples.task], samples.steering, samples.task)


@dataclass(frozen=True, slots=True)
class SteerEpochMetrics:
    """One validated epoch (or the part of one that ``max_steps`` allowed); no wall-clock
    figures, so checkpoints and metrics logs are reproducible (those are `EpochTiming`s, whose
    ``examples_per_s`` counts training frames)."""

    epoch: int  # 1-based
    step: int  # optimizer steps so far
    train_loss: float
    train_frames: int
    val: MaeReport
    partial: bool

    def to_dict(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "val"}
        return {**data, **self.val.to_dict("val")}


def epoch_fields() -> list[str]:
    """The columns of ``metrics.csv``."""
    base = ["epoch", "step", "train_loss", "train_frames"]
    return [*base, *MaeReport(None, (None,) * 3, (0,) * 3).to_dict("val"), "partial"]


@dataclass(frozen=True, slots=True)
class SteerTrainResult:
    """What a steering run wrote and how it went."""

    run_dir: Path
    best_checkpoint: Path
    last_checkpoint: Path
    epochs: tuple[SteerEpochMetrics, ...]
    steps: int
    stopped: str  # "epochs" | "max_steps"
    model_config: SteerModelConfig
    config: SteerTrainConfig
    device: str
    precision: str
    validation: MaeReport  # of the best checkpoint
    baseline: MaeReport  # each task's mean training steering, on the same frames
    task_frames: tuple[int, ...]  # training frames per task
    task_means: tuple[float, ...]  # normalised
    val_runs: tuple[str, ...]
    warnings: tuple[str, ...] = ()
    timings: tuple[EpochTiming, ...] = ()  # one per epoch, as timings.json holds them

    def timing(self, metrics: SteerEpochMetrics) -> EpochTiming | None:
        """The timing of an epoch of `epochs` (None when it was not kept)."""
        return epoch_timing(self.timings, metrics.epoch, metrics.step)

    def to_dict(self) -> dict[str, Any]:
        return {
            "run_dir": str(self.run_dir),
            "best_checkpoint": str(self.best_checkpoint),
            "model": self.model_config.name,
            "steps": self.steps,
            "stopped": self.stopped,
            "device": self.device,
            "precision": self.precision,
            "validation": self.validation.to_dict("val"),
            "baseline": self.baseline.to_dict("baseline"),
            "task_frames": dict(zip(map(str, TASKS), self.task_frames, strict=True)),
            "task_means_norm": {
                str(t): m * STEERING_SCALE for t, m in zip(TASKS, self.task_means, strict=True)
            },
            "val_runs": list(self.val_runs),
            "warnings": list(self.warnings),
        }


# --- batches ---------------------------------------------------------------------------------


class _TaskStream:
    """One task's training frames, drawn without replacement, reshuffled when they run out."""

    def __init__(self, pool: np.ndarray, rng: np.random.Generator) -> None:
        self.pool, self.rng = pool, rng
        self.order, self.cursor = rng.permutation(pool), 0

    def take(self, n: int) -> np.ndarray:
        parts = []
        while n > 0:
            if self.cursor >= self.order.size:
                self.order, self.cursor = self.rng.permutation(self.pool), 0
            chunk = self.order[self.cursor : self.cursor + n]
            self.cursor += chunk.size
            n -= chunk.size
            parts.append(chunk)
        return np.concatenate(parts)


def epoch_batches(
    task: np.ndarray,
    *,
    batch_size: int,
    balance: bool,
    rng: np.random.Generator,
    one_task: bool = False,
) -> Iterator[np.ndarray]:
    """Indexes into the training samples, ``ceil(len(task) / batch_size)`` batches an epoch.

    Mixed batches (``one_task=False``): with ``balance`` each holds ``batch_size / T`` frames of
    each of the T tasks present (the first ``batch_size % T`` tasks one more), each task's frames
    drawn without replacement and reshuffled when they run out; otherwise a permutation of all
    frames. One-task batches (per-task networks: one network runs on a full batch a step, three
    times faster than three thirds): every batch is ``batch_size`` frames of one task; with
    ``balance`` the tasks take turns, otherwise a step's task is drawn in proportion to its
    frames.
    """
    n = int(task.shape[0])
    steps = math.ceil(n / batch_size)
    present = [k for k in range(len(TASKS)) if (task == k).any()]
    streams = [_TaskStream(np.flatnonzero(task == k), rng) for k in present]
    if one_task:
        weights = np.array([s.pool.size for s in streams], dtype=np.float64)
        for step in range(steps):
            k = step % len(streams) if balance else int(rng.choice(len(streams), p=weights / n))
            yield streams[k].take(batch_size)
        return
    if not balance:
        order = rng.permutation(n)
        for step in range(steps):
            yield order[step * batch_size : (step + 1) * batch_size]
        return
    quotas = [
        batch_size // len(streams) + (k < batch_size % len(streams)) for k in range(len(streams))
    ]
    for _ in range(steps):
        yield np.concatenate([s.take(q) for s, q in zip(streams, quotas, strict=True)])


def batch_frames(frames: np.ndarray, rows: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """uint8 ``[B, C, H, W]``: ``frames[rows]``, mirrored where ``mirror`` (rows read in order)."""
    order = np.argsort(rows, kind="stable")
    out = np.empty((rows.shape[0], *frames.shape[1:]), dtype=np.uint8)
    out[order] = frames[rows[order]]
    if mirror.any():
        out[mirror] = mirror_frames(out[mirror])
    return out


def predict_samples(
    model: SteerNet, frames: np.ndarray, samples: SteerSamples, *, device: str
) -> np.ndarray:
    """Normalised steering, clipped to [-1, 1], of every sample (eval mode, fp32)."""
    import torch

    out = np.empty(len(samples), dtype=np.float32)
    was_training = model.training
    model.eval()
    with torch.inference_mode():
        for begin in range(0, len(samples), PREDICT_BATCH):
            part = slice(begin, begin + PREDICT_BATCH)
            x = torch.from_numpy(batch_frames(frames, samples.rows[part], samples.mirror[part]))
            tasks = torch.from_numpy(samples.task[part])
            out[part] = model.predict(x.to(device), tasks.to(device)).float().cpu().numpy()
    model.train(was_training)
    return out


def _loss(name: str, predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    import torch.nn.functional as nnf

    if name == "l1":
        return nnf.l1_loss(predicted, target)
    if name == "huber":
        return nnf.huber_loss(predicted, target, delta=HUBER_DELTA)
    return nnf.mse_loss(predicted, target)


def _evenly(samples: SteerSamples, limit: int | None) -> SteerSamples:
    if limit is None or len(samples) <= limit:
        return samples
    keep = np.zeros(len(samples), dtype=bool)
    keep[np.linspace(0, len(samples) - 1, limit).round().astype(np.int64)] = True
    return samples.subset(keep)


# --- the run ---------------------------------------------------------------------------------


def train_steer(
    dataset_root: Path,
    out_dir: Path,
    config: SteerTrainConfig,
    *,
    progress: Progress = NULL_PROGRESS,
) -> SteerTrainResult:
    """Train ``config.model`` on ``DATASET``'s frames into ``out_dir`` (module docstring)."""
    samples, cache, info = load_samples(Path(dataset_root), config)
    dataset = {"path": str(dataset_root), "label_config": info.get("label")}
    return train_steer_on_samples(
        samples, cache.array, out_dir, config, progress=progress, dataset=dataset
    )


def train_steer_on_samples(
    samples: SteerSamples,
    frames: np.ndarray,
    out_dir: Path,
    config: SteerTrainConfig,
    *,
    progress: Progress = NULL_PROGRESS,
    dataset: dict[str, Any] | None = None,
) -> SteerTrainResult:
    """The training loop over ``samples`` whose ``rows`` index ``frames`` (uint8 [R, C, H, W]);
    torch's threads are ``config.threads`` while it runs and the caller's again after it."""
    with torch_threads(config.threads):
        return _train_steer_on_samples(
            samples, frames, out_dir, config, progress=progress, dataset=dataset
        )


def _train_steer_on_samples(
    samples: SteerSamples,
    frames: np.ndarray,
    out_dir: Path,
    config: SteerTrainConfig,
    *,
    progress: Progress,
    dataset: dict[str, Any] | None,
) -> SteerTrainResult:
    import torch

    from drivelog.navigate.steer_model import build_steer_model

    out_dir = Path(out_dir)
    last_path, best_path = out_dir / LAST_NAME, out_dir / BEST_NAME
    if last_path.exists():
        raise TrainError(
            f"{out_dir}: already holds a steering run ({LAST_NAME}); choose another output folder"
        )
    shape = tuple(int(s) for s in frames.shape[1:])
    if shape != config.model.frame_shape:
        raise TrainError(
            f"frames are {'x'.join(map(str, shape))} (CxHxW) but the steering model expects "
            f"{'x'.join(map(str, config.model.frame_shape))}"
        )
    train = samples.subset(~samples.val)
    val = _evenly(samples.subset(samples.val), config.val_frames)
    if len(train) == 0:
        raise TrainError(
            "every frame is held out for validation; lower --val-fraction or use --split block"
        )
    if config.keep_freed_memory:
        keep_freed_memory()
    device = resolve_device(config.device)
    precision = resolve_precision(config.precision, device)
    bf16 = precision == "bf16"

    model = build_steer_model(config.model, seed=config.seed).to(device)
    if config.channels_last:
        model.use_channels_last()
    optimizer = torch.optim.Adam(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    means = train.task_means()
    counts = train.task_counts()
    baseline = baseline_report(means, val)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(
        out_dir / CONFIG_NAME,
        {
            "dataset": dataset or {},
            "model_config": config.model.to_dict(),
            "train_config": {k: v for k, v in config.to_dict().items() if k != "model"},
            "task_frames": dict(zip(map(str, TASKS), counts, strict=True)),
            "task_means_norm": {
                str(t): m * STEERING_SCALE for t, m in zip(TASKS, means, strict=True)
            },
            "val_frames": len(val),
            "val_runs": list(samples.val_runs),
            "device": device,
            "precision": precision,
        },
    )
    log: list[dict[str, Any]] = []
    timings: list[EpochTiming] = []
    best: dict[str, Any] = {}
    step = 0
    stopped = "epochs"
    best_report = MaeReport(None, (None,) * len(TASKS), (0,) * len(TASKS))
    steps_per_epoch = math.ceil(len(train) / config.batch_size)
    for epoch in range(config.epochs):
        torch.manual_seed(epoch_seed(config.seed, epoch))
        rng = np.random.default_rng(epoch_seed(config.seed, epoch))
        model.train()
        losses: list[float] = []
        seen, seconds = 0, 0.0
        complete = True
        description = f"steer epoch {epoch + 1}/{config.epochs}"
        with progress.task(description, total=steps_per_epoch) as bar:
            batches = epoch_batches(
                train.task,
                batch_size=config.batch_size,
                balance=config.balance_tasks,
                rng=rng,
                one_task=config.model.arch == "per-task",
            )
            for k, index in enumerate(batches):
                tick = time.perf_counter()
                x = torch.from_numpy(batch_frames(frames, train.rows[index], train.mirror[index]))
                target = torch.from_numpy(train.steering[index]).to(device)
                tasks = torch.from_numpy(train.task[index]).to(device)
                with torch.autocast(device, dtype=torch.bfloat16, enabled=bf16):
                    predicted = model(x.to(device), tasks)
                loss = _loss(config.loss, predicted.float(), target)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()  # type: ignore[no-untyped-call]
                optimizer.step()
                seconds += time.perf_counter() - tick
                losses.append(float(loss.detach()))
                seen += int(index.shape[0])
                step += 1
                bar.advance()
                if step % LOG_EVERY_STEPS == 0:
                    recent = float(np.mean(losses[-LOG_EVERY_STEPS:]))
                    log.append({"kind": "step", "epoch": epoch + 1, "step": step, "loss": recent})
                    bar.update(description=f"{description} loss {recent:.4f}")
                if config.max_steps is not None and step >= config.max_steps:
                    stopped = "max_steps"
                    complete = k + 1 >= steps_per_epoch
                    break
        tick = time.perf_counter()
        with progress.task(f"validate epoch {epoch + 1}", total=None):
            report = (
                mae_report(
                    predict_samples(model, frames, val, device=device), val.steering, val.task
                )
                if len(val)
                else MaeReport(None, (None,) * len(TASKS), (0,) * len(TASKS))
            )
        metrics = SteerEpochMetrics(
            epoch=epoch + 1,
            step=step,
            train_loss=float(np.mean(losses)) if losses else math.nan,
            train_frames=seen,
            val=report,
            partial=not complete,
        )
        timing = EpochTiming(
            epoch=epoch + 1,
            step=step,
            train_seconds=seconds,
            val_seconds=time.perf_counter() - tick,
            examples_per_s=seen / seconds if seconds > 0 else 0.0,
        )
        log.append({"kind": "epoch", **metrics.to_dict()})
        timings.append(timing)
        score = report.mae if report.mae is not None else metrics.train_loss
        improved = not best or (not math.isnan(score) and score < best["score"])
        if improved:
            best = {"epoch": epoch + 1, "step": step, "score": score, "val_mae": report.mae}
            best_report = report
        payload: dict[str, Any] = {
            "model": model,
            "train_config": config,
            "optimizer_state": optimizer.state_dict(),
            "progress": {"epoch": epoch + 1, "step": step},
            "metrics": log,
            "best": best,
            "task_means": means,
            "task_frames": counts,
            "dataset": dataset or {},
        }
        if complete:
            save_steer_checkpoint(out_dir / EPOCH_CHECKPOINT.format(epoch=epoch + 1), **payload)
        save_steer_checkpoint(last_path, **payload)
        if improved:
            save_steer_checkpoint(best_path, **payload)
        write_steer_metrics(out_dir, log, baseline)
        write_timings(out_dir, {"epochs": [t.to_dict() for t in timings]})
        progress.log(_epoch_line(metrics, timing, baseline))
        if stopped != "epochs":
            break

    epochs = tuple(
        SteerEpochMetrics(
            epoch=r["epoch"],
            step=r["step"],
            train_loss=r["train_loss"],
            train_frames=r["train_frames"],
            val=_report_of(r, "val"),
            partial=r["partial"],
        )
        for r in log
        if r["kind"] == "epoch"
    )
    return SteerTrainResult(
        run_dir=out_dir,
        best_checkpoint=best_path,
        last_checkpoint=last_path,
        epochs=epochs,
        steps=step,
        stopped=stopped,
        model_config=config.model,
        config=config,
        device=device,
        precision=precision,
        validation=best_report,
        baseline=baseline,
        task_frames=tuple(counts),
        task_means=tuple(means),
        val_runs=samples.val_runs,
        warnings=samples.warnings,
        timings=tuple(timings),
    )


def _report_of(record: dict[str, Any], prefix: str) -> MaeReport:
    return MaeReport(
        record[f"{prefix}_mae"],
        tuple(record[f"{prefix}_mae_{t}"] for t in TASKS),
        tuple(record[f"{prefix}_frames_{t}"] for t in TASKS),
    )


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def _epoch_line(m: SteerEpochMetrics, timing: EpochTiming, baseline: MaeReport) -> str:
    part = " (stopped early)" if m.partial else ""
    tasks = ", ".join(
        f"{t} {_fmt(v)}" for t, v in zip(TASKS, m.val.per_task, strict=True) if v is not None
    )
    return (
        f"epoch {m.epoch}{part}: step {m.step}, train loss {m.train_loss:.4f}, val MAE "
        f"{_fmt(m.val.mae)} ({tasks}; baseline {_fmt(baseline.mae)}), "
        f"{timing.examples_per_s:.0f} frames/s"
    )


# --- the metrics log and the curve -----------------------------------------------------------


def write_steer_metrics(out_dir: Path, log: list[dict[str, Any]], baseline: MaeReport) -> None:
    """``metrics.jsonl`` (every record), ``metrics.csv`` (epochs) and ``training-curve.png``."""
    write_metrics_log(out_dir, log, epoch_fields())
    plot_steer_curve(out_dir / CURVE_PNG, log, baseline)


def plot_steer_curve(path: Path, log: list[dict[str, Any]], baseline: MaeReport) -> None:
    """Loss over the steps; validation MAE overall and per task, the baseline dashed."""
    colours = {
        "val": "black",
        **dict(zip(map(str, TASKS), ("#1b9e77", "#d95f02", "#7570b3"), strict=True)),
    }
    series = [("val", "val_mae", baseline.mae)] + [
        (str(t), f"val_mae_{t}", b) for t, b in zip(TASKS, baseline.per_task, strict=True)
    ]
    loss = "loss (normalised steering)"
    with curve_figure(path, log, loss=loss) as (_, right, epochs):
        for name, key, base in series:
            points = [r for r in epochs if r.get(key) is not None]
            if not points:
                continue
            label = "all frames" if name == "val" else name
            right.plot(
                [r["step"] for r in points],
                [r[key] for r in points],
                "o-",
                label=label,
                color=colours[name],
            )
            if base is not None:
                right.axhline(base, ls="--", lw=1, color=colours[name], alpha=0.7)
        right.set(
            xlabel="optimizer step",
            ylabel="MAE, steering -100..100",
            title="validation MAE (dashed: each task's mean steering)",
        )
