"""MCN checkpoints: data, never code (format version 1).

A checkpoint is ``torch.save`` of a plain dict, written atomically and read back with
``torch.load(..., weights_only=True)`` (tensors, numbers, strings, lists and dicts only)::

    format             "drivelog-mcn-checkpoint"
    format_version     1
    drivelog_version   the writer's version
    model_config       MCNConfig.to_dict(): rebuilds the exact model
    train_config       TrainConfig.to_dict() without the model and ``resume``
    model              the model's state dict (tensors)
    optimizer          Adam's state dict (tensors and numbers), for --resume
    progress           {"epoch": completed epochs, "epoch_step": optimizer steps into the next
                        epoch, "step": total optimizer steps, "examples": pairs seen}
                       (no wall-clock figure: those are in the run's timings.json)
    metrics            one dict per validated epoch (EpochMetrics.to_dict())
    best               {"epoch", "val_loss"} of the best checkpoint so far, or {}
    classes            the naive classifier's section-end classes ("course/section"), else []

The steering checkpoints (`drivelog.navigate.steer_checkpoint`) are written and read the same way,
through `save_payload`, `load_payload`, `check_format_version` and `load_weights`.
"""

from __future__ import annotations

import dataclasses
import pickle
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Protocol

from drivelog import __version__
from drivelog.errors import TrainError
from drivelog.io.atomic import atomic_path
from drivelog.model.config import MCNConfig

if TYPE_CHECKING:
    from drivelog.model.mcn import MCN


class StoredConfig(Protocol):
    """The training options a checkpoint stores (`drivelog.train.config.TrainConfig`)."""

    def to_dict(self) -> dict[str, Any]: ...


CHECKPOINT_FORMAT: Final = "drivelog-mcn-checkpoint"
CHECKPOINT_FORMAT_VERSION: Final = 1
CHECKPOINT_SUFFIX: Final = ".pt"


@dataclass(frozen=True, slots=True)
class Checkpoint:
    """A checkpoint as read back: configs rebuilt, tensors as saved."""

    path: Path
    model_config: MCNConfig
    train_config: dict[str, Any]
    model_state: dict[str, Any]
    optimizer_state: dict[str, Any] = field(default_factory=dict)
    progress: dict[str, Any] = field(default_factory=dict)
    metrics: list[dict[str, Any]] = field(default_factory=list)
    best: dict[str, Any] = field(default_factory=dict)
    classes: list[str] = field(default_factory=list)


def save_checkpoint(
    path: Path,
    *,
    model: MCN,
    train_config: StoredConfig,
    optimizer_state: dict[str, Any] | None = None,
    progress: dict[str, Any] | None = None,
    metrics: list[dict[str, Any]] | None = None,
    best: dict[str, Any] | None = None,
    classes: list[str] | None = None,
) -> Path:
    """Write a checkpoint atomically (a crash never leaves a file that looks valid)."""

    train = train_config.to_dict()
    train.pop("model", None)
    train.pop("resume", None)  # how this invocation started, not what the run trains
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "drivelog_version": __version__,
        "model_config": model.config.to_dict(),
        "train_config": train,
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": optimizer_state or {},
        "progress": progress or {},
        "metrics": metrics or [],
        "best": best or {},
        "classes": classes or [],
    }
    return save_payload(path, payload)


def save_payload(path: Path, payload: dict[str, Any]) -> Path:
    """``torch.save`` a checkpoint's dict atomically (a crash never leaves a file that looks
    valid); returns the path."""
    import torch

    with atomic_path(Path(path)) as tmp:
        torch.save(_interned(payload), tmp)
    return Path(path)


def _interned(data: Any) -> Any:
    """``data`` with every string interned. Pickle writes a string object it has written before
    as a back-reference: without this, equal strings that are one object in a fresh run (field
    names) and two in a resumed one (read back from its checkpoint) give other bytes."""
    if isinstance(data, str):
        return sys.intern(data)
    if type(data) is dict:  # an OrderedDict (a state dict's `_metadata`) is kept as it is
        return {_interned(k): _interned(v) for k, v in data.items()}
    if type(data) is list:
        return [_interned(v) for v in data]
    if type(data) is tuple:
        return tuple(_interned(v) for v in data)
    return data


def load_payload(path: Path, *, missing: str) -> Any:
    """What ``torch.load(path, weights_only=True)`` reads (data only, never code); `TrainError`
    ``PATH: missing`` where there is no file, and one naming the cause where it does not load."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise TrainError(f"{path}: {missing}")
    # `save_payload` writes torch's zip archive; anything else would reach torch's legacy pickle
    # reader, whose errors on foreign bytes are open-ended (KeyError, IndexError, warnings)
    if not zipfile.is_zipfile(path):
        raise TrainError(
            f"{path}: not a loadable drivelog checkpoint: not a torch.save archive (another kind "
            "of file, or cut short); copy it again or retrain"
        )
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (
        pickle.UnpicklingError,
        zipfile.BadZipFile,
        RuntimeError,
        EOFError,
        LookupError,
        ValueError,
    ) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise TrainError(
            f"{path}: not a loadable drivelog checkpoint (it must hold data only, loaded with "
            f"weights_only=True): {first}"
        ) from err


def check_format_version(path: Path, data: dict[str, Any], version: int, *, what: str) -> None:
    """`TrainError` unless the checkpoint dict ``data`` is of format version ``version``."""
    found = data.get("format_version")
    if found != version:
        raise TrainError(
            f"{path}: {what} format version {found} is not supported (this drivelog reads "
            f"version {version}); retrain with this drivelog or use the drivelog version that "
            f"wrote it ({data.get('drivelog_version')})"
        )


def load_weights(model: Any, state: dict[str, Any], *, path: Path, what: str) -> None:
    """``model.load_state_dict(state, strict=True)``; weights that do not fit are `TrainError`."""
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise TrainError(
            f"{path}: weights do not fit the {what} they were saved with: {first}; the file is "
            "damaged, retrain"
        ) from err


def load_checkpoint(path: Path, *, expect: MCNConfig | None = None) -> Checkpoint:
    """Read a checkpoint (``weights_only=True``); with ``expect``, insist on that model config.

    Raises `TrainError` naming the problem: a missing file, a file that is not a drivelog
    checkpoint or holds code, another format version, or (with ``expect``) each differing field.
    """
    path = Path(path)
    data = load_payload(path, missing="no such checkpoint; train one with `drivelog train`")
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise TrainError(
            f"{path}: not a drivelog MCN checkpoint (format {found!r}, expected "
            f"{CHECKPOINT_FORMAT!r})"
        )
    check_format_version(path, data, CHECKPOINT_FORMAT_VERSION, what="checkpoint")
    try:
        model_config = MCNConfig.from_dict(data["model_config"])
        checkpoint = Checkpoint(
            path=path,
            model_config=model_config,
            train_config=dict(data["train_config"]),
            model_state=dict(data["model"]),
            optimizer_state=dict(data.get("optimizer") or {}),
            progress=dict(data.get("progress") or {}),
            metrics=list(data.get("metrics") or []),
            best=dict(data.get("best") or {}),
            classes=list(data.get("classes") or []),
        )
    except (KeyError, TypeError) as err:
        raise TrainError(f"{path}: checkpoint is incomplete ({err}); retrain") from err
    except TrainError as err:
        raise TrainError(f"{path}: {err}") from err
    if expect is not None:
        check_same_model(expect, model_config, where=path)
    return checkpoint


def config_differences(expected: object, found: object) -> list[str]:
    """``"field: expected X, checkpoint has Y"`` for every differing dataclass field."""
    assert dataclasses.is_dataclass(expected)
    assert dataclasses.is_dataclass(found)
    return [
        f"{f.name}: expected {getattr(expected, f.name)!r}, "
        f"checkpoint has {getattr(found, f.name)!r}"
        for f in dataclasses.fields(expected)
        if getattr(expected, f.name) != getattr(found, f.name)
    ]


def check_same_model(expected: MCNConfig, found: MCNConfig, *, where: Path) -> None:
    """Raise `TrainError` listing every field where ``found`` differs from ``expected``."""
    diffs = config_differences(expected, found)
    if diffs:
        raise TrainError(
            f"{where}: checkpoint was trained with another model config ({'; '.join(diffs)}); "
            f"use the same --model options, or another output folder for a new run"
        )


def restore_model(checkpoint: Checkpoint) -> MCN:
    """The model a checkpoint describes, with its weights (on the CPU, in eval mode)."""
    from drivelog.model.mcn import MCN

    model = MCN(checkpoint.model_config)
    load_weights(model, checkpoint.model_state, path=checkpoint.path, what="model config")
    return model.eval()
