"""What evaluation, teaching and navigation need from a section-end detector.

The MCN, its ablations, the naive classifier and the training-free SeqSLAM baseline all implement
`WindowScorer`: embed frames once (each frame of a stream is embedded exactly once), then score
(reference window, test window) pairs of embeddings. Evaluation code is written against this
protocol only, so every detector is scored by the same code.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class WindowScorer(Protocol):
    """A detector of "the test window is the end of the reference's section"."""

    name: str
    window: int  # frames per window (10)

    def embed(self, frames: np.ndarray) -> np.ndarray:
        """uint8 ``[N, C, H, W]`` model-size frames -> float32 ``[N, E]`` embeddings."""
        ...

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        """float32 ``[B, T, E]`` reference and test window embeddings -> ``[B]`` probabilities
        in [0, 1] that each test window is its reference's section end (threshold 0.5)."""
        ...
