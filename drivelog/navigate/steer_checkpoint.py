"""Steering checkpoints: data, never code (format version 1).

Like the MCN's (`drivelog.model.checkpoint`): ``torch.save`` of a plain dict, written atomically,
read back with ``torch.load(..., weights_only=True)``::

    format             "drivelog-steer-checkpoint"
    format_version     1
    drivelog_version   the writer's version
    model_config       SteerModelConfig.to_dict(): rebuilds the exact networks
    train_config       SteerTrainConfig.to_dict() without the model
    model              the state dict (tensors)
    optimizer          Adam's state dict
    progress           {"epoch", "step"} (no wall-clock figure: those are in timings.json)
    metrics            every logged record (metrics.jsonl)
    best               {"epoch", "step", "val_mae"} of the best checkpoint so far, or {}
    task_means         mean normalised steering per task (TASKS order) of the training frames
    task_frames        training frames per task
    dataset            the dataset it was trained on, and its label config
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from drivelog import __version__
from drivelog.errors import TrainError
from drivelog.model.checkpoint import CHECKPOINT_FORMAT as MCN_CHECKPOINT_FORMAT
from drivelog.model.checkpoint import (
    check_format_version,
    config_differences,
    load_payload,
    load_weights,
    save_payload,
)
from drivelog.navigate.config import SteerModelConfig, SteerTrainConfig

if TYPE_CHECKING:
    from drivelog.navigate.steer_model import SteerNet

STEER_CHECKPOINT_FORMAT: Final = "drivelog-steer-checkpoint"
STEER_CHECKPOINT_FORMAT_VERSION: Final = 1


@dataclass(frozen=True, slots=True)
class SteerCheckpoint:
    """A steering checkpoint as read back."""

    path: Path
    model_config: SteerModelConfig
    train_config: dict[str, Any]
    model_state: dict[str, Any]
    optimizer_state: dict[str, Any] = field(default_factory=dict)
    progress: dict[str, Any] = field(default_factory=dict)
    metrics: list[dict[str, Any]] = field(default_factory=list)
    best: dict[str, Any] = field(default_factory=dict)
    task_means: list[float] = field(default_factory=list)
    task_frames: list[int] = field(default_factory=list)
    dataset: dict[str, Any] = field(default_factory=dict)


def save_steer_checkpoint(
    path: Path,
    *,
    model: SteerNet,
    train_config: SteerTrainConfig,
    optimizer_state: dict[str, Any] | None = None,
    progress: dict[str, Any] | None = None,
    metrics: list[dict[str, Any]] | None = None,
    best: dict[str, Any] | None = None,
    task_means: list[float] | None = None,
    task_frames: list[int] | None = None,
    dataset: dict[str, Any] | None = None,
) -> Path:
    """Write a steering checkpoint atomically (a crash never leaves a file that looks valid)."""
    import torch

    train = train_config.to_dict()
    train.pop("model", None)
    state = {
        k: v.detach().cpu().contiguous(memory_format=torch.contiguous_format)
        for k, v in model.state_dict().items()
    }
    payload = {
        "format": STEER_CHECKPOINT_FORMAT,
        "format_version": STEER_CHECKPOINT_FORMAT_VERSION,
        "drivelog_version": __version__,
        "model_config": model.config.to_dict(),
        "train_config": train,
        "model": state,
        "optimizer": optimizer_state or {},
        "progress": progress or {},
        "metrics": metrics or [],
        "best": best or {},
        "task_means": list(task_means or []),
        "task_frames": list(task_frames or []),
        "dataset": dataset or {},
    }
    return save_payload(path, payload)


def load_steer_checkpoint(path: Path, *, expect: SteerModelConfig | None = None) -> SteerCheckpoint:
    """Read a steering checkpoint (``weights_only=True``); with ``expect``, insist on that config.

    Raises `TrainError` naming the problem: a missing file, a file that is not a drivelog steering
    checkpoint (an MCN checkpoint is named as such) or holds code, another format version, or
    (with ``expect``) each differing field.
    """
    path = Path(path)
    data = load_payload(
        path, missing="no such steering checkpoint; train one with `drivelog train steer`"
    )
    found = data.get("format") if isinstance(data, dict) else type(data).__name__
    if found == MCN_CHECKPOINT_FORMAT:
        raise TrainError(
            f"{path}: is an MCN checkpoint (section-end detector), not a steering checkpoint; "
            f"pass it as --model and a `drivelog train steer` checkpoint as --steer"
        )
    if found != STEER_CHECKPOINT_FORMAT:
        raise TrainError(
            f"{path}: not a drivelog steering checkpoint (format {found!r}, expected "
            f"{STEER_CHECKPOINT_FORMAT!r})"
        )
    check_format_version(path, data, STEER_CHECKPOINT_FORMAT_VERSION, what="steering checkpoint")
    try:
        checkpoint = SteerCheckpoint(
            path=path,
            model_config=SteerModelConfig.from_dict(data["model_config"]),
            train_config=dict(data["train_config"]),
            model_state=dict(data["model"]),
            optimizer_state=dict(data.get("optimizer") or {}),
            progress=dict(data.get("progress") or {}),
            metrics=list(data.get("metrics") or []),
            best=dict(data.get("best") or {}),
            task_means=[float(m) for m in data.get("task_means") or []],
            task_frames=[int(n) for n in data.get("task_frames") or []],
            dataset=dict(data.get("dataset") or {}),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise TrainError(f"{path}: steering checkpoint is incomplete ({err}); retrain") from err
    except TrainError as err:
        raise TrainError(f"{path}: {err}") from err
    if expect is not None:
        diffs = config_differences(expect, checkpoint.model_config)
        if diffs:
            raise TrainError(
                f"{path}: the steering checkpoint was trained with another model config "
                f"({'; '.join(diffs)})"
            )
    return checkpoint


def restore_steer_model(checkpoint: SteerCheckpoint) -> SteerNet:
    """The networks a checkpoint describes, with their weights (on the CPU, in eval mode)."""
    from drivelog.navigate.steer_model import SteerNet

    model = SteerNet(checkpoint.model_config)
    load_weights(model, checkpoint.model_state, path=checkpoint.path, what="steering model config")
    return model.eval()


def load_steer_model(path: Path) -> SteerNet:
    """`restore_steer_model` of `load_steer_checkpoint`: the trained networks, ready to drive."""
    return restore_steer_model(load_steer_checkpoint(path))
