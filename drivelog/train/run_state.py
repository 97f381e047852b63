"""A run across invocations: what a run folder holds on disk when it starts (``config.json``;
``--resume`` or a refusal to overwrite), what ``last.pt`` resumes, the checkpoints an epoch
writes (``last.pt`` last, so a run killed anywhere resumes from a complete epoch), and a
finished run completed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelog.errors import TrainError
from drivelog.io.atomic import remove_stale_leftovers_of, write_json_atomic
from drivelog.model.checkpoint import check_same_model, load_checkpoint, save_checkpoint
from drivelog.timings import read_timings, write_timings
from drivelog.train.config import RESUMABLE_FIELDS, TrainConfig
from drivelog.train.core import BEST_NAME, CONFIG_NAME, EPOCH_CHECKPOINT, LAST_NAME
from drivelog.train.epochs import EpochMetrics, write_metrics

if TYPE_CHECKING:
    import torch

    from drivelog.model.mcn import MCN
    from drivelog.train.distributed import World


def start_run(
    out_dir: Path,
    *,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    classes: list[str],
    dataset: dict[str, Any] | None,
    device: str,
    precision: str,
    world_size: int = 1,
) -> RunState:
    """Clear what a killed run left, resume (or refuse to overwrite a run) and write
    ``config.json``; the state to train on from."""
    last_path = out_dir / LAST_NAME
    remove_stale_leftovers_of(out_dir)  # what a killed run left half-written
    state = RunState(world_size=world_size)
    if config.resume:
        state = resume_run(last_path, model, optimizer, config, classes, world_size=world_size)
    elif last_path.exists():
        raise TrainError(
            f"{out_dir}: already holds a training run ({LAST_NAME}); pass --resume to continue "
            f"it, or choose another output folder"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {
        "dataset": dataset or {},
        "model_config": config.model.to_dict(),
        "train_config": plain_train_config(config),
        "classes": classes,
        "device": device,
        "precision": precision,
    }
    if world_size > 1:
        record["world_size"] = world_size
    write_json_atomic(out_dir / CONFIG_NAME, record)
    return state


def start_ranks(
    world: World,
    out_dir: Path,
    *,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    classes: list[str],
    dataset: dict[str, Any] | None,
    device: str,
    precision: str,
) -> RunState:
    """`start_run` on rank 0; the others resume from the bytes of rank 0's ``last.pt``, sent
    through the process group (their own view of ``out_dir``, if any, is never read). An
    error of rank 0's is raised on every rank."""
    import tempfile

    from drivelog.errors import DrivelogError
    from drivelog.train.distributed import share_from_main

    state, error, data = None, None, None
    if world.main:
        try:
            state = start_run(
                out_dir, model=model, optimizer=optimizer, config=config, classes=classes,
                dataset=dataset, device=device, precision=precision, world_size=world.world_size,
            )  # fmt: skip
            if config.resume:
                data = (out_dir / LAST_NAME).read_bytes()
        except DrivelogError as err:
            error = str(err)
            share_from_main(world, (error, None))
            raise
    error, data = share_from_main(world, (error, data))
    if world.main:
        assert state is not None
        return state
    if error is not None:
        raise TrainError(f"rank 0: {error}")
    if data is None:
        return RunState(world_size=world.world_size)
    with tempfile.TemporaryDirectory(prefix="drivelog-rank-") as folder:
        path = Path(folder) / LAST_NAME
        path.write_bytes(data)
        return resume_run(path, model, optimizer, config, classes, world_size=world.world_size)


@dataclass
class RunState:
    epoch: int = 0  # completed epochs
    epoch_step: int = 0  # optimizer steps done in the current epoch
    step: int = 0
    examples: int = 0
    log: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    best: dict[str, Any] = dataclasses.field(default_factory=dict)
    timings: list[dict[str, Any]] = dataclasses.field(default_factory=list)  # timings.json
    world_size: int = 1  # processes the run trains on (kept in checkpoints only when > 1)

    def progress(self) -> dict[str, Any]:
        done = {
            "epoch": self.epoch,
            "epoch_step": self.epoch_step,
            "step": self.step,
            "examples": self.examples,
        }
        if self.world_size > 1:
            done["world_size"] = self.world_size
        return done


def save_epoch(
    out_dir: Path,
    *,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    state: RunState,
    metrics: EpochMetrics,
    classes: list[str],
    complete: bool,
) -> None:
    score = metrics.val_loss if metrics.val_loss is not None else metrics.train_loss
    improved = not state.best or (
        not math.isnan(score) and (math.isnan(state.best["loss"]) or score < state.best["loss"])
    )
    if metrics.val_oneshot is not None:  # --val-pairs: the highest one-shot score, then loss
        best = state.best.get("oneshot")
        improved = (
            best is None or metrics.val_oneshot > best or (metrics.val_oneshot == best and improved)
        )
    if improved:
        state.best = {"epoch": metrics.epoch, "step": metrics.step, "loss": score}
        if metrics.val_oneshot is not None:
            state.best["oneshot"] = metrics.val_oneshot
    payload: dict[str, Any] = {
        "model": model,
        "train_config": config,
        "optimizer_state": optimizer.state_dict(),
        "progress": state.progress(),
        "metrics": state.log,
        "best": state.best,
        "classes": classes,
    }
    # `last.pt` goes last: it is what a rerun resumes from, so a kill anywhere before it leaves
    # the previous `last.pt` (or none) and the rerun redoes this epoch, rewriting every file
    if complete:
        save_checkpoint(out_dir / EPOCH_CHECKPOINT.format(epoch=metrics.epoch), **payload)
    if improved:
        save_checkpoint(out_dir / BEST_NAME, **payload)
    write_metrics(out_dir, state.log)
    write_timings(out_dir, {"epochs": state.timings})
    save_checkpoint(out_dir / LAST_NAME, **payload)


def finish_saved_run(out_dir: Path, state: RunState) -> bool:
    """A finished run whose ``best.pt`` is missing (an older drivelog wrote ``last.pt`` first,
    and a kill between the two left it so): write ``best.pt`` from the checkpoint of
    the best epoch, ``last.pt`` or ``checkpoints/epoch-NNN.pt``, and the metrics again.
    Returns whether it had anything to complete."""
    from drivelog.model.checkpoint import load_payload, save_payload

    best_path = out_dir / BEST_NAME
    if best_path.is_file() or not state.best:
        return False
    candidates = [out_dir / LAST_NAME, out_dir / EPOCH_CHECKPOINT.format(epoch=state.best["epoch"])]
    for candidate in candidates:
        if not candidate.is_file():
            continue
        data = load_payload(candidate, missing="no such checkpoint")
        if dict(data.get("progress") or {}).get("step") == state.best.get("step"):
            save_payload(best_path, data)
            write_metrics(out_dir, state.log)
            write_timings(out_dir, {"epochs": state.timings})
            return True
    raise TrainError(
        f"{out_dir}: the run is finished but its {BEST_NAME} (epoch {state.best['epoch']}, "
        f"step {state.best['step']}) is missing and no checkpoint holds it; use {LAST_NAME}, "
        f"or train again into a new folder"
    )


def plain_train_config(config: TrainConfig) -> dict[str, Any]:
    """The training options as stored: no model (stored beside), no ``resume`` (how this
    invocation started, not what the run trains: a resumed run stores what an uninterrupted one
    does)."""
    data = config.to_dict()
    data.pop("model", None)
    data.pop("resume", None)
    return data


def resume_run(
    last_path: Path,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    classes: list[str],
    *,
    world_size: int = 1,
) -> RunState:
    if not last_path.is_file():
        raise TrainError(
            f"{last_path.parent}: nothing to resume (no {LAST_NAME}); drop --resume to start a "
            f"new run there"
        )
    checkpoint = load_checkpoint(last_path)
    check_same_model(config.model, checkpoint.model_config, where=last_path)
    saved = dict(checkpoint.train_config)
    current = plain_train_config(config)
    diffs = [
        f"{name}: now {current.get(name)!r}, the run has {saved.get(name)!r}"
        for name in sorted(set(current) | set(saved))
        if name not in RESUMABLE_FIELDS | {"resume"} and current.get(name) != saved.get(name)
    ]
    if diffs:
        raise TrainError(
            f"{last_path}: --resume with other training options ({'; '.join(diffs)}); use the "
            f"run's options (see {CONFIG_NAME}) or start a new run"
        )
    if checkpoint.classes != classes:
        raise TrainError(
            f"{last_path}: the run's section-end classes differ from the dataset's now; the pair "
            f"shards changed, start a new run"
        )
    p = checkpoint.progress
    trained_on = int(p.get("world_size", 1))
    if trained_on != world_size:
        raise TrainError(
            f"{last_path}: the run trains on {trained_on} process(es), this invocation has "
            f"{world_size}; resume it with torchrun --nproc-per-node (x --nnodes) giving "
            f"{trained_on} (1: plain drivelog train), or start a new run"
        )
    model.load_state_dict(checkpoint.model_state)
    optimizer.load_state_dict(checkpoint.optimizer_state)
    return RunState(
        epoch=int(p.get("epoch", 0)),
        epoch_step=int(p.get("epoch_step", 0)),
        step=int(p.get("step", 0)),
        examples=int(p.get("examples", 0)),
        log=list(checkpoint.metrics),
        best=dict(checkpoint.best),
        timings=_earlier_timings(last_path.parent),
        world_size=world_size,
    )


def _earlier_timings(out_dir: Path) -> list[dict[str, Any]]:
    """The epoch timings an earlier invocation left in ``timings.json`` (none if it is lost)."""
    epochs = read_timings(out_dir).get("epochs")
    return [t for t in epochs if isinstance(t, dict)] if isinstance(epochs, list) else []
