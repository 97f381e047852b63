"""Training-time views: two random cameras a step, one for the reference side, one for the test."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from drivelog.model.checkpoint import load_checkpoint
from drivelog.train.config import TrainConfig
from drivelog.train.training import train_on_batches
from drivelog.train.views import Camera, ViewConfig, apply_camera, two_views, view_rng
from tests.train.mcn_batches import SyntheticPairs, tiny_config

NO_CHANGE = ViewConfig(shift_px=0, gain=0.0, gamma=0.0, white_balance=0.0, noise=0.0)


def _batch(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 256, (30, 6, 12, 20), dtype=np.uint8)
    ref = np.stack([np.arange(s, s + 10) for s in (0, 1, 2)])
    test = np.stack([np.arange(s, s + 10) for s in (5, 15, 20)])  # frames 5..11 on both sides
    return frames, ref, test


def test_without_any_change_the_windows_see_the_same_pixels() -> None:
    frames, ref, test = _batch()
    out, ref2, test2 = two_views(frames, ref, test, np.random.default_rng(0), NO_CHANGE)
    assert np.array_equal(out[ref2], frames[ref])
    assert np.array_equal(out[test2], frames[test])
    # a frame both sides use is stored once per side; frames no window uses are dropped
    assert out.shape[0] == len(np.unique(ref)) + len(np.unique(test))


def test_the_two_sides_see_one_frame_through_different_cameras() -> None:
    frames, ref, test = _batch()
    out, ref2, test2 = two_views(frames, ref, test, np.random.default_rng(3), ViewConfig())
    shared = 7  # frame 7 is in reference window 0 and test window 0
    as_ref = out[ref2[0, shared]].astype(int)
    as_test = out[test2[0, shared - 5]].astype(int)
    assert np.abs(as_ref - as_test).mean() > 2.0


def test_one_side_shares_one_camera() -> None:
    flat = np.full((20, 6, 8, 16), 100, dtype=np.uint8)
    ref = np.stack([np.arange(0, 10), np.arange(2, 12)])
    test = np.stack([np.arange(10, 20), np.arange(8, 18)])
    config = ViewConfig(shift_px=0, noise=0.0)
    out, ref2, test2 = two_views(flat, ref, test, np.random.default_rng(1), config)
    for side in (ref2, test2):
        values = out[side].reshape(side.size, 6, -1)[:, :, 0]  # one pixel a channel, each frame
        assert (values == values[0]).all()  # every frame of a side: the same gains


def test_a_shift_moves_the_picture_and_repeats_the_edge() -> None:
    frame = np.zeros((1, 6, 4, 10), dtype=np.uint8)
    frame[..., 2] = 200  # a bright column at x = 2
    camera = Camera(shift=3, gain=1.0, gamma=1.0, channel_gain=(1.0, 1.0, 1.0), noise=0.0)
    out = apply_camera(frame, camera, np.random.default_rng(0))
    assert np.flatnonzero(out[0, 0, 0] == 200).tolist() == [5]
    left = Camera(shift=-3, gain=1.0, gamma=1.0, channel_gain=(1.0, 1.0, 1.0), noise=0.0)
    wrapped = frame.copy()
    wrapped[..., 9] = 50
    out = apply_camera(wrapped, left, np.random.default_rng(0))
    assert out[0, 0, 0, 6:].tolist() == [50, 50, 50, 50]  # the right edge fills the gap


def test_a_steps_cameras_depend_on_the_seed_and_step_alone() -> None:
    frames, ref, test = _batch()
    a = two_views(frames, ref, test, view_rng(5, 17), ViewConfig())
    b = two_views(frames, ref, test, view_rng(5, 17), ViewConfig())
    c = two_views(frames, ref, test, view_rng(5, 18), ViewConfig())
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("views", [False, True])
def test_training_with_views_is_deterministic_and_differs(tmp_path: Path, views: bool) -> None:
    torch.set_num_threads(1)
    config = TrainConfig(
        model=tiny_config(),
        epochs=1,
        sections_per_step=2,
        learning_rate=1e-2,
        precision="fp32",
        threads=1,
        keep_freed_memory=False,
        views=views,
    )
    train, val = SyntheticPairs(), SyntheticPairs(seed=1, batches_per_section=2)
    runs = [train_on_batches(train, val, tmp_path / f"{views}-{k}", config) for k in range(2)]
    weights = [load_checkpoint(r.last_checkpoint).model_state for r in runs]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    plain = train_on_batches(
        train, val, tmp_path / f"{views}-plain", dataclasses.replace(config, views=False)
    )
    other = load_checkpoint(plain.last_checkpoint).model_state
    same = all(torch.equal(weights[0][k], other[k]) for k in other)
    assert same == (not views)
    assert load_checkpoint(runs[0].last_checkpoint).train_config["views"] is views
