"""Streaming detection equals offline scoring on the same frames."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drivelog.errors import TrainError
from drivelog.evaluate.stream import StreamingDetector
from drivelog.model.config import PRESETS
from drivelog.model.mcn import build_model
from drivelog.model.mcn_scorer import MCNScorer
from tests.train.mcn_batches import tiny_config

torch.set_num_threads(1)


def _frames(n: int, seed: int = 0) -> np.ndarray:
    config = tiny_config()
    shape = (n, config.channels, config.height, config.width)
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def _offline(scorer: MCNScorer, reference: np.ndarray, frames: np.ndarray) -> np.ndarray:
    embeddings = scorer.embed(frames)
    ref = np.repeat(scorer.embed(reference)[None], len(frames) - 9, axis=0)
    windows = np.stack([embeddings[i : i + 10] for i in range(len(frames) - 9)])
    return scorer.score(ref, windows)


@pytest.mark.parametrize("preset", ["lstm", "transformer", "conv3d", "remMEM", "remDIF", "dense"])
@pytest.mark.parametrize("trace", [True, False])
def test_streaming_equals_offline_scoring(preset: str, trace: bool) -> None:
    config = tiny_config(**PRESETS[preset])
    scorer = MCNScorer(build_model(config, seed=0))
    reference, live = _frames(10, seed=1), _frames(25, seed=2)
    offline = _offline(scorer, reference, live)
    detector = StreamingDetector(build_model(config, seed=0), trace=trace)
    detector.set_reference(reference)
    streamed = [detector.push(frame) for frame in live]
    assert streamed[:9] == [None] * 9
    np.testing.assert_allclose(np.array(streamed[9:], dtype=float), offline, atol=1e-5)
    assert detector.frames_seen == 25


def test_a_new_reference_keeps_the_live_frames() -> None:
    model = build_model(tiny_config(), seed=0)
    scorer = MCNScorer(model)
    first, second, live = _frames(10, 1), _frames(10, 3), _frames(14, 2)
    detector = StreamingDetector(scorer)
    detector.set_reference(first)
    for frame in live[:-1]:
        detector.push(frame)
    detector.set_reference(second)
    p = detector.push(live[-1])
    assert p == pytest.approx(float(_offline(scorer, second, live)[-1]), abs=1e-5)
    detector.reset()
    assert detector.push(live[0]) is None


class _MeanScorer:
    """A training-free WindowScorer in numpy (like SeqSLAM): embedding = mean pixel per channel."""

    name = "mean"
    window = 10

    def embed(self, frames: np.ndarray) -> np.ndarray:
        return frames.reshape(len(frames), frames.shape[1], -1).mean(axis=2).astype(np.float32)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        distance = np.abs(reference - test).mean(axis=(1, 2))
        return (1.0 / (1.0 + distance)).astype(np.float32)


def test_any_window_scorer_streams() -> None:
    scorer = _MeanScorer()
    reference, live = _frames(10, 1), _frames(12, 2)
    detector = StreamingDetector(scorer)
    detector.set_reference(reference)
    streamed = [detector.push(frame) for frame in live]
    e = scorer.embed(live)
    expected = [
        float(scorer.score(scorer.embed(reference)[None], e[None, i : i + 10])[0])
        for i in (0, 1, 2)
    ]
    np.testing.assert_allclose(np.array(streamed[9:], dtype=float), expected, rtol=1e-6)


def test_streaming_errors_say_what_to_do() -> None:
    detector = StreamingDetector(build_model(tiny_config(), seed=0))
    with pytest.raises(TrainError, match="set_reference"):
        detector.push(_frames(1)[0])
    with pytest.raises(TrainError, match="a reference is 10 frames"):
        detector.set_reference(_frames(9))
    detector.set_reference(_frames(10))
    with pytest.raises(TrainError, match=r"a live frame is \[C, H, W\]"):
        detector.push(_frames(2))
    with pytest.raises(TrainError, match="needs an MCN or a WindowScorer"):
        StreamingDetector(object())
