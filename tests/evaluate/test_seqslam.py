"""The SeqSLAM-style baseline: it finds a place again when the repeat drive is slower.

Synthetic drives look through a window onto a long random panorama: the camera at position x
(in teach frames) sees columns 3x .. 3x + 84. A repeat run at 0.8x speed reaches position x at
frame x / 0.8, so its sections are 1.25 times longer, as a slower second drive would be.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivelog.contracts.drive_log import DriveLogMeta
from drivelog.errors import EvalError
from drivelog.evaluate.one_shot import evaluate_one_shot
from drivelog.evaluate.seqslam import (
    SeqSLAMConfig,
    SeqSLAMScorer,
    alignment_masks,
    calibrate_seqslam,
    is_baseline_file,
    load_baseline,
    pick_threshold,
    save_baseline,
)
from drivelog.io.drive_log import CameraImage, DriveLogWriter
from drivelog.io.images import encode_jpeg
from tests.factories import PWM

H, W, PX_PER_FRAME = 47, 84, 3
# (direction, length in teach frames)
COURSE = [("straight", 60), ("left", 40), ("straight", 50), ("right", 40), ("straight", 40)]


def panorama(seed: int, length_px: int) -> np.ndarray:
    """A smooth random colour panorama, H x length x 3 uint8."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, 1.0, (H, length_px, 3)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 3.0)
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min())
    return (smooth * 255).astype(np.uint8)


def steering_at(position: np.ndarray) -> np.ndarray:
    edges = np.cumsum([0] + [n for _, n in COURSE])
    out = np.zeros(position.shape[0])
    for (direction, _), a, b in zip(COURSE, edges[:-1], edges[1:], strict=True):
        inside = (position >= a) & (position < b)
        out[inside] = {"straight": 0.0, "left": -100.0, "right": 100.0}[direction]
    return out


def write_drive(path: Path, scene: np.ndarray, speed: float, run_id: str) -> Path:
    total = sum(n for _, n in COURSE)
    positions = np.arange(0.0, total, speed)
    steering = steering_at(positions)
    with DriveLogWriter(path, cameras=("left", "right")) as writer:
        for i, (x, s) in enumerate(zip(positions, steering, strict=True)):
            t = 1_700_000_000_000_000_000 + i * 33_333_333
            column = round(x * PX_PER_FRAME)
            images = [
                CameraImage(t, encode_jpeg(scene[:, column + k * 20 : column + k * 20 + W], 90))
                for k in range(2)
            ]
            writer.add_frame(
                images,
                log_time_ns=t,
                steering_raw=float(PWM.raw_center + s * 5),
                steering_norm=float(s),
                throttle=0.3,
            )
        writer.finish(
            DriveLogMeta(
                course_id=path.stem,
                run_id=run_id,
                fps=30.0,
                cameras=("left", "right"),
                steering_calibration=PWM,
                source_file=str(path),
                source_format="test-panorama",
                image_width=W,
                image_height=H,
            )
        )
    return path


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("seqslam")
    length = sum(n for _, n in COURSE) * PX_PER_FRAME + W + 40
    out = {}
    for course, seed in (("train", 1), ("test", 2)):
        scene = panorama(seed, length)
        out[f"{course}-teach"] = write_drive(root / f"{course}-teach.mcap", scene, 1.0, "teach")
        out[f"{course}-repeat"] = write_drive(root / f"{course}-repeat.mcap", scene, 0.8, "rep")
    return out


def test_finds_the_same_place_in_a_slower_repeat(drives: dict[str, Path]) -> None:
    from drivelog.io.drive_log import read_model_frames

    teach_frames = read_model_frames(drives["test-teach"], height=H, width=W)
    repeat_frames = read_model_frames(drives["test-repeat"], height=H, width=W)
    # reference: teach frames 50..59 (the end of the first section, position 59);
    # the repeat reaches position 59 at frame 59 / 0.8 = 73.75
    costs = {}
    for name, config in (("whole", SeqSLAMConfig(min_overlap=10)), ("default", SeqSLAMConfig())):
        scorer = SeqSLAMScorer(config)
        teach, repeat = scorer.embed(teach_frames), scorer.embed(repeat_frames)
        reference = np.repeat(teach[None, 50:60], repeat.shape[0] - 9, axis=0)
        windows = np.stack([repeat[i - 9 : i + 1] for i in range(9, repeat.shape[0])])
        costs[name] = np.r_[np.full(9, np.nan), scorer.cost(reference, windows)]
    # whole windows aligned end to end: only a speed ratio near 0.8 lines them up, at frame ~74
    whole = costs["whole"]
    assert 72 <= int(np.nanargmin(whole)) <= 76
    far = np.r_[whole[9:54], whole[94:]]
    assert np.nanmin(whole) < 0.3 * np.median(far)
    # the default also accepts the newest live frame in the reference's second half: a plateau
    # of low cost while the car closes in on the place, ending at it
    default = costs["default"]
    low = np.flatnonzero(default < 0.3 * np.nanmedian(default))
    assert low.min() >= 62
    assert 73 <= low.max() <= 77


def test_alignment_masks_are_paths_with_unit_weight() -> None:
    masks = alignment_masks(SeqSLAMConfig())
    np.testing.assert_allclose(masks.sum(axis=(1, 2)), 1.0, rtol=1e-6)
    # the identity path (speed 1, newest live frame on the newest reference frame) is searched
    identity = np.eye(10, dtype=np.float32) / 10
    assert any(np.array_equal(m, identity) for m in masks)
    # every path uses at most one reference frame per live frame and at least min_overlap cells
    assert ((masks > 0).sum(axis=2) <= 1).all()
    assert ((masks > 0).sum(axis=(1, 2)) >= 5).all()


def test_calibrated_on_training_courses_it_passes_a_held_out_course(
    drives: dict[str, Path], tmp_path: Path
) -> None:
    calibration = calibrate_seqslam([(drives["train-teach"], drives["train-repeat"])])
    assert calibration.pairs == ((str(drives["train-teach"]), str(drives["train-repeat"])),)
    assert calibration.mean_score > 0.5
    path = tmp_path / "seqslam.json"
    save_baseline(path, calibration)
    assert is_baseline_file(path)
    scorer = load_baseline(path)
    assert scorer.threshold == calibration.threshold
    result = evaluate_one_shot(scorer, drives["test-teach"], drives["test-repeat"])
    assert result.report.passed, result.report
    assert result.score > 0.5
    assert result.closed_loop.completed
    # byte-stable checkpoint
    first = path.read_bytes()
    save_baseline(path, calibration)
    assert path.read_bytes() == first


def test_probability_is_one_half_at_the_threshold() -> None:
    scorer = SeqSLAMScorer(threshold=0.3)
    rng = np.random.default_rng(0)
    ref = rng.normal(size=(4, 10, 16)).astype(np.float32)
    test = ref + rng.normal(0, 0.5, size=ref.shape).astype(np.float32)
    cost = scorer.cost(ref, test)
    p = scorer.score(ref, test)
    assert ((p > 0.5) == (cost < 0.3)).all()
    assert ((p >= 0) & (p <= 1)).all()
    assert scorer.cost(ref, ref).max() == pytest.approx(0.0, abs=1e-6)


def test_pick_threshold_maximises_the_mean_score() -> None:
    # costs low exactly on the last 15 frames of a 60-frame section: any threshold between the
    # two cost levels (0.2 and 0.8) scores 1; the middle candidate is chosen.
    costs = np.full(60, 0.8)
    costs[45:] = 0.2
    costs[:9] = np.nan
    threshold, scores = pick_threshold([costs], [[(0, 60)]])
    assert 0.2 < threshold <= 0.8
    assert scores == [1.0]


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(EvalError, match="patch 7 must be >= 2 and divide 32x16"):
        SeqSLAMConfig(patch=7)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something-else"}))
    assert not is_baseline_file(bad)
    with pytest.raises(EvalError, match="not a seqslam checkpoint"):
        load_baseline(bad)
    with pytest.raises(EvalError, match="not a readable seqslam checkpoint"):
        load_baseline(tmp_path / "missing.json")
    with pytest.raises(EvalError, match="no \\(teach, repeat\\) pairs"):
        calibrate_seqslam([])
    with pytest.raises(EvalError, match="RGB cameras"):
        SeqSLAMScorer().embed(np.zeros((2, 4, 47, 84), np.uint8))
