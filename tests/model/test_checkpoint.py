"""Checkpoints are data, never code: round trip, weights_only loading, mismatch errors."""

from __future__ import annotations

import collections
import dataclasses
from pathlib import Path

import pytest
import torch

from drivelog.errors import TrainError
from drivelog.model.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_FORMAT_VERSION,
    load_checkpoint,
    restore_model,
    save_checkpoint,
)
from drivelog.model.mcn import build_model
from drivelog.train.config import TrainConfig
from tests.train.mcn_batches import tiny_config

torch.set_num_threads(1)


class _Code:
    """Anything that is not plain data: loading it would run code."""


def _save(path: Path, **overrides: object) -> Path:
    config = tiny_config(**overrides)  # type: ignore[arg-type]
    model = build_model(config, seed=0)
    return save_checkpoint(
        path,
        model=model,
        train_config=TrainConfig(model=config, epochs=2),
        progress={"epoch": 1, "epoch_step": 0, "step": 5, "examples": 40},
        metrics=[{"kind": "epoch", "epoch": 1, "val_loss": 0.5}],
        best={"epoch": 1, "loss": 0.5},
    )


def test_round_trip_restores_the_exact_model(tmp_path: Path) -> None:
    path = _save(tmp_path / "model.pt", layers=3, memory="l2cross")
    checkpoint = load_checkpoint(path, expect=tiny_config(layers=3, memory="l2cross"))
    assert checkpoint.model_config == tiny_config(layers=3, memory="l2cross")
    assert checkpoint.train_config["epochs"] == 2
    assert "model" not in checkpoint.train_config
    assert checkpoint.progress["step"] == 5
    assert checkpoint.metrics == [{"kind": "epoch", "epoch": 1, "val_loss": 0.5}]
    model = restore_model(checkpoint)
    original = build_model(tiny_config(layers=3, memory="l2cross"), seed=0)
    for (name, a), (_, b) in zip(
        model.state_dict().items(), original.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name
    assert not model.training
    assert not list(tmp_path.glob(".*partial*"))  # written under a temporary name, renamed


def test_a_checkpoint_is_plain_data_for_weights_only(tmp_path: Path) -> None:
    path = _save(tmp_path / "model.pt")
    data = torch.load(path, weights_only=True)
    assert data["format"] == CHECKPOINT_FORMAT
    assert data["format_version"] == CHECKPOINT_FORMAT_VERSION
    assert isinstance(data["model_config"], dict)
    assert all(isinstance(v, torch.Tensor) for v in data["model"].values())


def test_a_checkpoint_holding_code_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "payload": _Code()}, path)
    with pytest.raises(TrainError, match="weights_only=True"):
        load_checkpoint(path)


def test_another_model_config_is_named(tmp_path: Path) -> None:
    path = _save(tmp_path / "model.pt", layers=3)
    with pytest.raises(TrainError, match=r"another model config \(layers: expected 2, "):
        load_checkpoint(path, expect=tiny_config())


def test_another_format_version_is_named(tmp_path: Path) -> None:
    path = _save(tmp_path / "model.pt")
    data = torch.load(path, weights_only=True)
    data["format_version"] = 99
    torch.save(data, path)
    with pytest.raises(TrainError, match="format version 99 is not supported"):
        load_checkpoint(path)


@pytest.mark.parametrize("content", [b"hello\n", b"", b"\x80\x02", b"\x80\x02q\x00h\x01"])
def test_foreign_bytes_are_a_train_error(tmp_path: Path, content: bytes) -> None:
    # torch's legacy pickle reader raised KeyError / IndexError / EOFError on these, which
    # `drivelog eval -m FILE` and `drivelog repeat --model/--steer FILE` showed as a traceback
    path = tmp_path / "notes.pt"
    path.write_bytes(content)
    with pytest.raises(TrainError, match=r"notes\.pt: not a loadable drivelog checkpoint"):
        load_checkpoint(path)


def test_files_that_are_not_checkpoints(tmp_path: Path) -> None:
    with pytest.raises(TrainError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(TrainError, match="not a loadable drivelog checkpoint"):
        load_checkpoint(garbage)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(_save(tmp_path / "whole.pt").read_bytes()[:3000])
    with pytest.raises(TrainError, match=r"cut\.pt: not a loadable drivelog checkpoint"):
        load_checkpoint(cut)
    other = tmp_path / "other.pt"
    torch.save(collections.OrderedDict(weight=torch.zeros(2)), other)
    with pytest.raises(TrainError, match="not a drivelog MCN checkpoint"):
        load_checkpoint(other)
    newer = tmp_path / "newer.pt"
    data = torch.load(_save(tmp_path / "model.pt"), weights_only=True)
    data["model_config"]["dropout"] = 0.1
    torch.save(data, newer)
    with pytest.raises(TrainError, match=r"unknown key\(s\) dropout; valid keys are extractor,"):
        load_checkpoint(newer)


def test_weights_that_do_not_fit_their_config(tmp_path: Path) -> None:
    path = _save(tmp_path / "model.pt")
    data = torch.load(path, weights_only=True)
    data["model_config"] = dataclasses.replace(tiny_config(), embedding=5).to_dict()
    torch.save(data, path)
    with pytest.raises(TrainError, match="do not fit the model config"):
        restore_model(load_checkpoint(path))
