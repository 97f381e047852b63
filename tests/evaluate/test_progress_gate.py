"""The progress gate (issue 18): where the live drive is along the taught section."""

from __future__ import annotations

import numpy as np
import pytest

from drivelog.errors import EvalError
from drivelog.evaluate.progress_gate import (
    GateConfig,
    ProgressTracker,
    gate_for,
    gate_probabilities,
    progress_features,
)


def taught(n: int = 120, dim: int = 16, seed: int = 0) -> np.ndarray:
    """A random walk: neighbouring frames alike, far frames apart (like a drive)."""
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(n, dim)), axis=0).astype(np.float32)


def test_the_same_drive_is_followed_frame_by_frame() -> None:
    features = taught()
    opened, positions = gate_for(features, features, GateConfig(open_frames=30))
    np.testing.assert_array_equal(positions, np.arange(120))
    np.testing.assert_array_equal(opened, np.arange(120) >= 120 - 1 - 30)


def test_a_slower_repeat_opens_the_gate_only_near_the_end() -> None:
    features = taught()
    slow = np.repeat(features, 2, axis=0)  # every taught frame seen twice
    opened, positions = gate_for(slow, features, GateConfig(open_frames=30))
    assert abs(int(positions[119]) - 59) <= 2  # halfway through the live drive: halfway taught
    first_open = int(np.flatnonzero(opened)[0])
    assert abs(first_open - 2 * (120 - 1 - 30)) <= 3
    assert opened[first_open:].all()


def test_a_look_alike_of_the_end_far_from_it_keeps_the_gate_closed() -> None:
    features = taught()
    live = features.copy()
    live[20:30] = features[-10:]  # frames 20..29 look exactly like the taught end
    opened, positions = gate_for(live, features, GateConfig(open_frames=30))
    assert not opened[:80].any()  # monotone, at most 2 taught frames a live frame
    assert opened[-1]
    assert int(positions[-1]) == 119


def test_frame_by_frame_updates_equal_the_array_gate() -> None:
    features = taught(seed=3)
    live = np.repeat(features, 3, axis=0)[::2] + 0.1
    config = GateConfig(open_frames=20, start_slack=5, max_step=3, off_diagonal=0.2)
    opened, positions = gate_for(live, features, config)
    tracker = ProgressTracker(features, config)
    assert not tracker.is_open
    assert tracker.position == -1
    for k, row in enumerate(live):
        assert tracker.update(row) == opened[k]
        assert tracker.position == positions[k]


def test_closed_frames_count_as_zero_and_nan_stays() -> None:
    p = np.array([np.nan, 0.9, 0.9, 0.2])
    out = gate_probabilities(p, np.array([False, False, True, True]))
    np.testing.assert_array_equal(out, [np.nan, 0.0, 0.9, 0.2])


def test_progress_features_are_the_seqslam_thumbnail() -> None:
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (4, 6, 47, 84), dtype=np.uint8)
    features = progress_features(frames)
    assert features.shape == (4, 2 * 32 * 16)
    assert features.dtype == np.float32
    np.testing.assert_array_equal(progress_features(frames[1:2])[0], features[1])
    with pytest.raises(EvalError, match="need frames"):
        progress_features(frames[0])


def test_config_is_checked_and_round_trips() -> None:
    config = GateConfig(open_frames=25)
    assert GateConfig.from_dict(config.to_dict()) == config
    with pytest.raises(
        EvalError,
        match=r"m\.npz: gate: unknown key\(s\) unknown; valid keys are open_frames, start_slack, "
        r"max_step, off_diagonal; the memory",
    ):
        GateConfig.from_dict({**config.to_dict(), "unknown": 1}, "m.npz: gate")
    with pytest.raises(EvalError, match="max_step >= 1"):
        GateConfig(max_step=0)
    with pytest.raises(EvalError, match="off_diagonal"):
        GateConfig(off_diagonal=-1.0)
    with pytest.raises(EvalError, match=r"taught features must be \[L, D\]"):
        ProgressTracker(np.zeros((0, 4)))
