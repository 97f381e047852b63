"""The task networks: shapes, routing by task, the one-frame path, configs and checkpoints."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from drivelog.errors import NavigateError, TrainError
from drivelog.navigate.config import (
    TASKS,
    SteerModelConfig,
    SteerTrainConfig,
    task_index,
)
from drivelog.navigate.steer_checkpoint import (
    load_steer_checkpoint,
    load_steer_model,
    save_steer_checkpoint,
)
from drivelog.navigate.steer_model import SteerNet, build_steer_model
from tests.navigate.conftest import tiny_steer_config

torch.set_num_threads(1)


def _frames(n: int, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    return torch.from_numpy(rng.integers(0, 256, (n, 6, 16, 24), dtype=np.uint8))


@pytest.mark.parametrize("arch", ["per-task", "conditioned"])
@pytest.mark.parametrize("backbone", ["conv", "pilotnet"])
def test_every_variant_steers_a_batch_of_mixed_tasks(arch: str, backbone: str) -> None:
    model = build_steer_model(tiny_steer_config(arch=arch, backbone=backbone), seed=0).eval()
    frames, tasks = _frames(7), torch.tensor([0, 1, 2, 0, 2, 1, 1])
    with torch.inference_mode():
        out = model(frames, tasks)
        assert out.shape == (7,)
        assert torch.isfinite(out).all()
        for i in range(7):  # the one-frame path of the navigator gives the same, clipped
            one = model.steer_one(frames[i], int(tasks[i]))
            assert one == pytest.approx(float(out[i].clamp(-1, 1)), abs=1e-5)
        # the task matters: the same frames under other tasks steer otherwise
        assert not torch.allclose(out, model(frames, (tasks + 1) % 3))


def test_per_task_networks_are_independent() -> None:
    model = build_steer_model(tiny_steer_config(), seed=0).eval()
    assert isinstance(model.networks, torch.nn.ModuleList)
    assert len(model.networks) == len(TASKS)
    frames = _frames(4)
    tasks = torch.tensor([1, 1, 2, 0])
    with torch.inference_mode():
        out = model(frames, tasks)
        for i in range(4):
            alone = model.networks[int(tasks[i])](frames[i : i + 1].float() / 255)
            assert float(alone[0]) == pytest.approx(float(out[i]), abs=1e-5)
    # a gradient step on left frames only touches the left network
    model.train()
    model.zero_grad()
    model(frames[:2], torch.tensor([1, 1])).sum().backward()
    grads = [
        any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
        for net in model.networks
    ]
    assert grads == [False, True, False]


def test_channels_last_gives_the_same_steering() -> None:
    model = build_steer_model(tiny_steer_config(), seed=0).eval()
    frames, tasks = _frames(3), torch.tensor([0, 1, 2])
    with torch.inference_mode():
        plain = model(frames, tasks)
        fast = model.use_channels_last()(frames, tasks)
    torch.testing.assert_close(plain, fast, atol=1e-5, rtol=1e-4)


def test_predictions_are_clipped_to_full_lock() -> None:
    model = build_steer_model(tiny_steer_config(arch="conditioned"), seed=0).eval()
    with torch.no_grad():
        model.head.out.bias.fill_(5.0)
        assert model.predict(_frames(2), torch.tensor([0, 1])).tolist() == [1.0, 1.0]
        assert model.steer_one(_frames(1)[0], 2) == 1.0


def test_tasks_have_a_fixed_order() -> None:
    assert [str(t) for t in TASKS] == ["straight", "left", "right"]
    assert [task_index(t) for t in ("straight", "left", "right")] == [0, 1, 2]
    with pytest.raises(NavigateError, match="unknown task 'up'"):
        task_index("up")


def test_configs_are_checked_and_round_trip() -> None:
    config = SteerTrainConfig(model=tiny_steer_config(arch="conditioned"), loss="huber")
    assert SteerTrainConfig.from_dict(config.to_dict()) == config
    assert SteerModelConfig.from_dict(config.model.to_dict()) == config.model
    with pytest.raises(TrainError, match="arch must be one of per-task, conditioned"):
        SteerModelConfig(arch="shared")  # type: ignore[arg-type]
    with pytest.raises(TrainError, match="filters must be >= 1"):
        SteerModelConfig(filters=0)
    with pytest.raises(TrainError, match="val_fraction must lie in"):
        SteerTrainConfig(val_fraction=1.0)
    with pytest.raises(TrainError, match="split must be one of run, course, block"):
        SteerTrainConfig(split="frame")  # type: ignore[arg-type]
    with pytest.raises(TrainError, match=r"unknown key\(s\) dropout; valid keys are"):
        SteerModelConfig.from_dict({**config.model.to_dict(), "dropout": 0.5})


def test_a_checkpoint_round_trips(tmp_path: Path) -> None:
    config = tiny_steer_config(backbone="pilotnet")
    model = build_steer_model(config, seed=3).eval().use_channels_last()
    path = save_steer_checkpoint(
        tmp_path / "steer.pt",
        model=model,
        train_config=SteerTrainConfig(model=config),
        task_means=[0.0, -0.8, 0.8],
        task_frames=[10, 4, 4],
        dataset={"path": "somewhere"},
    )
    loaded = load_steer_checkpoint(path, expect=config)
    assert loaded.model_config == config
    assert loaded.task_means == [0.0, -0.8, 0.8]
    assert loaded.dataset == {"path": "somewhere"}
    again = load_steer_model(path)
    assert isinstance(again, SteerNet)
    frames, tasks = _frames(3), torch.tensor([2, 0, 1])
    with torch.inference_mode():
        torch.testing.assert_close(again(frames, tasks), model(frames, tasks), atol=1e-5, rtol=0)
    with pytest.raises(TrainError, match=r"another model config \(backbone: expected 'conv'"):
        load_steer_checkpoint(path, expect=dataclasses.replace(config, backbone="conv"))


def test_bad_checkpoints_are_named(tmp_path: Path) -> None:
    with pytest.raises(TrainError, match="no such steering checkpoint; train one with"):
        load_steer_checkpoint(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(TrainError, match="not a loadable drivelog checkpoint"):
        load_steer_checkpoint(junk)
    code = tmp_path / "code.pt"
    torch.save({"format": "drivelog-steer-checkpoint", "hook": np.random.default_rng}, code)
    with pytest.raises(TrainError, match="weights_only=True"):
        load_steer_checkpoint(code)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    with pytest.raises(TrainError, match="format 'something-else'"):
        load_steer_checkpoint(other)
    old = tmp_path / "old.pt"
    torch.save({"format": "drivelog-steer-checkpoint", "format_version": 0}, old)
    with pytest.raises(TrainError, match="format version 0 is not supported"):
        load_steer_checkpoint(old)
    broken = tmp_path / "broken.pt"
    torch.save({"format": "drivelog-steer-checkpoint", "format_version": 1}, broken)
    with pytest.raises(TrainError, match="incomplete"):
        load_steer_checkpoint(broken)
