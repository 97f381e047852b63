"""Trained checkpoints as `WindowScorer`s: the one way evaluation, teach and navigation load models.

``load_scorer(CKPT)`` rebuilds the checkpoint's model (any variant of `MCNConfig`) and wraps it:
``embed`` runs the extractor once per frame (batched, fp32, channels-last, inference mode) and
``score`` runs the memory layer and differentiator on windows of embeddings. Scores are
probabilities in [0, 1] with the decision threshold at 0.5: the sigmoid of the logit, or for remDIF
and the naive classifier the mean cosine similarity mapped so that its threshold lands on 0.5.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from drivelog.errors import TrainError
from drivelog.model.checkpoint import load_checkpoint, restore_model

if TYPE_CHECKING:
    from drivelog.model.mcn import MCN

EMBED_BATCH: Final = 256  # frames per extractor call: bounds memory, keeps the batch efficient


def _writable(array: np.ndarray) -> np.ndarray:
    """A contiguous array torch may wrap (a read-only memory map is copied)."""
    array = np.ascontiguousarray(array)
    return array if array.flags.writeable else array.copy()


def window_pair(
    name: str, reference: np.ndarray, test: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(reference, test) as arrays, checked to be windows of one shape ``[B, T, E]``."""
    reference, test = np.asarray(reference), np.asarray(test)
    if reference.shape != test.shape or reference.ndim != 3:
        raise TrainError(
            f"{name}: reference {reference.shape} and test {test.shape} windows must both be "
            f"[B, T, E]"
        )
    return reference, test


class MCNScorer:
    """A trained `MCN` behind the `WindowScorer` protocol (numpy in, numpy out)."""

    def __init__(self, model: MCN, *, name: str | None = None, source: Path | None = None) -> None:
        self.model = model.eval()
        self.config = model.config
        self.name = name or model.config.name
        self.window = model.config.window
        self.source = source

    def embed(self, frames: np.ndarray) -> np.ndarray:
        """uint8 ``[N, C, H, W]`` model-size frames -> float32 ``[N, E]``."""
        import torch

        frames = np.asarray(frames)
        expected = (self.config.channels, self.config.height, self.config.width)
        if frames.ndim != 4 or tuple(frames.shape[1:]) != expected:
            raise TrainError(
                f"{self.name}: frames of shape {tuple(frames.shape)} do not fit the model, which "
                f"takes [N, {expected[0]}, {expected[1]}, {expected[2]}] (N, C, H, W); read them "
                f"at the model's size"
            )
        out = np.empty((frames.shape[0], self.config.frame_features), dtype=np.float32)
        with torch.inference_mode():
            for start in range(0, frames.shape[0], EMBED_BATCH):
                chunk = torch.from_numpy(_writable(frames[start : start + EMBED_BATCH]))
                out[start : start + chunk.shape[0]] = self.model.embed(chunk).float().cpu().numpy()
        return out

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        """float32 ``[B, T, E]`` reference and test windows -> ``[B]`` probabilities."""
        import torch

        reference, test = window_pair(self.name, reference, test)
        if reference.shape[1] != self.window or reference.shape[2] != self.config.frame_features:
            raise TrainError(
                f"{self.name}: windows of {reference.shape[1]} x {reference.shape[2]} do not fit "
                f"the model ({self.window} frames x {self.config.frame_features} features)"
            )
        with torch.inference_mode():
            ref = torch.from_numpy(np.ascontiguousarray(reference, dtype=np.float32))
            tst = torch.from_numpy(np.ascontiguousarray(test, dtype=np.float32))
            device = self.model.device
            probabilities = self.model.probabilities(ref.to(device), tst.to(device))
            return probabilities.float().cpu().numpy()


def load_scorer(checkpoint: Path, *, threads: int | None = None, device: str = "cpu") -> MCNScorer:
    """The `WindowScorer` of a checkpoint (any trained variant); ``threads`` sets torch's CPU
    threads for this process (None leaves torch's default)."""
    import torch

    if threads is not None:
        if threads < 1:
            raise TrainError(f"threads must be >= 1, got {threads}")
        torch.set_num_threads(threads)
    loaded = load_checkpoint(Path(checkpoint))
    model = restore_model(loaded).to(device)
    if model.config.extractor in ("conv2d", "conv3d"):
        model.use_channels_last()
    return MCNScorer(model, source=Path(checkpoint))
