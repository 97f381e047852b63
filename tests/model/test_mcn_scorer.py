"""`load_scorer`: any trained checkpoint as a `WindowScorer`."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from drivelog.errors import TrainError
from drivelog.model.checkpoint import save_checkpoint
from drivelog.model.config import PRESETS
from drivelog.model.detector import WindowScorer
from drivelog.model.mcn import build_model
from drivelog.model.mcn_scorer import load_scorer
from drivelog.train.config import TrainConfig
from tests.train.mcn_batches import tiny_config

torch.set_num_threads(1)


def _checkpoint(path: Path, preset: str) -> Path:
    config = tiny_config(**PRESETS[preset])
    if config.head == "classifier":
        config = dataclasses.replace(config, classes=4)
    model = build_model(config, seed=0)
    return save_checkpoint(path, model=model, train_config=TrainConfig(model=config))


def _frames(n: int) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (n, 3, 16, 24), dtype=np.uint8)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_variant_loads_as_a_window_scorer(tmp_path: Path, preset: str) -> None:
    scorer: WindowScorer = load_scorer(_checkpoint(tmp_path / "m.pt", preset), threads=1)
    assert scorer.window == 10
    assert scorer.name == tiny_config(**PRESETS[preset]).name
    frames = _frames(14)
    embeddings = scorer.embed(frames)
    assert embeddings.dtype == np.float32
    assert embeddings.shape[0] == 14
    windows = np.stack([embeddings[i : i + 10] for i in range(5)])
    p = scorer.score(windows[:1].repeat(5, axis=0), windows)
    assert p.shape == (5,)
    assert ((p >= 0) & (p <= 1)).all()


def test_scores_match_the_model(tmp_path: Path) -> None:
    path = _checkpoint(tmp_path / "m.pt", "lstm")
    scorer = load_scorer(path)
    model = build_model(tiny_config(), seed=0).eval()
    frames = _frames(12)
    e = scorer.embed(frames)
    p = scorer.score(e[None, :10], e[None, 2:12])
    with torch.no_grad():
        logits = model.forward_batch(
            torch.from_numpy(frames), torch.arange(10)[None], torch.arange(2, 12)[None]
        )
    np.testing.assert_allclose(p, torch.sigmoid(logits).numpy(), atol=1e-5)


def test_wrong_shapes_are_named(tmp_path: Path) -> None:
    scorer = load_scorer(_checkpoint(tmp_path / "m.pt", "lstm"))
    with pytest.raises(TrainError, match=r"do not fit the model, which takes \[N, 3, 16, 24\]"):
        scorer.embed(np.zeros((2, 6, 47, 84), np.uint8))
    e = scorer.embed(_frames(10))[None]
    with pytest.raises(TrainError, match="must both be"):
        scorer.score(e, e[:, :5])
    with pytest.raises(TrainError, match="do not fit the model"):
        scorer.score(e[:, :5], e[:, :5])
    with pytest.raises(TrainError, match="threads must be >= 1"):
        load_scorer(tmp_path / "m.pt", threads=0)
    with pytest.raises(TrainError, match="no such checkpoint"):
        load_scorer(tmp_path / "missing.pt")
