"""The Manager Classifier Network (docs/spec.md §6) and every variant of the paper's studies.

``MCN(config)`` builds the model that `MCNConfig` describes::

    frames --embed--> per-frame embeddings --(3-D extractor)--> step embeddings
    (reference, test) step embeddings --memory layer--> [B, T, D] --differentiator--> logit

The same four entry points serve every variant, so training, evaluation and streaming share code:

- ``embed(frames)``: ``[N, C, H, W]`` uint8 (scaled to [0, 1] here) or float in [0, 1] ->
  ``[N, E]``, one extractor pass per frame;
- ``score_embeddings(ref, test)``: ``[B, T, E]`` each -> logits ``[B]``;
- ``forward_batch(frames, ref_index, test_index)``: the deduplicated training forward: each distinct
  frame of a batch goes through the extractor once, windows are rows of ``frames``;
- ``forward(ref, test)``: ``[B, T, C, H, W]`` each, the naive layout (the benchmark's baseline).

The memory layer and the differentiator always run in fp32, also inside a bf16 autocast region: only
the extractor (where the time goes) runs in reduced precision.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from drivelog.errors import TrainError
from drivelog.model.config import MCNConfig, model_preset
from drivelog.model.differentiator import ThresholdHead, build_differentiator
from drivelog.model.distances import memory_layer
from drivelog.model.extractor import Conv3dExtractor, ConvExtractor, PixelExtractor

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = ["MCN", "MCNConfig", "build_model", "model_preset", "scale_frames"]


def scale_frames(frames: torch.Tensor) -> torch.Tensor:
    """uint8 pixels -> float32 in [0, 1]; floating-point input is taken as already scaled."""
    if frames.dtype == torch.uint8:
        return frames.to(torch.float32).mul_(1.0 / 255.0)
    if not frames.is_floating_point():
        raise TrainError(f"frames must be uint8 or floating point, got {frames.dtype}")
    return frames


class MCN(nn.Module):
    """The Manager Classifier Network, its ablations and the naive classifier (`MCNConfig`)."""

    def __init__(self, config: MCNConfig) -> None:
        super().__init__()
        self.config = config
        self.extractor: nn.Module = (
            ConvExtractor(config) if config.extractor == "conv2d" else PixelExtractor()
        )
        self.window_extractor: nn.Module | None = (
            Conv3dExtractor(config) if config.extractor == "conv3d" else None
        )
        self.differentiator = build_differentiator(config)
        self.classifier: nn.Linear | None = (
            nn.Linear(config.embedding, max(config.classes, 1))
            if config.head == "classifier"
            else None
        )
        self._memory_terms = config.memory_terms
        self.channels_last = False

    # --- layout --------------------------------------------------------------------------------
    def use_channels_last(self, enabled: bool = True) -> MCN:
        """Run the convolutions in channels-last layout (weights converted, inputs on the fly)."""
        self.channels_last = enabled
        if self.config.extractor == "conv2d":
            layout = torch.channels_last if enabled else torch.contiguous_format
            self.extractor.to(memory_format=layout)  # type: ignore[call-overload]
        if self.window_extractor is not None:
            layout = torch.channels_last_3d if enabled else torch.contiguous_format
            self.window_extractor.to(memory_format=layout)  # type: ignore[call-overload]
        return self

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    # --- the four entry points -----------------------------------------------------------------
    def embed(self, frames: torch.Tensor) -> torch.Tensor:
        """``[N, C, H, W]`` uint8 or float in [0, 1] -> ``[N, E]`` (one extractor pass a frame)."""
        x = scale_frames(frames.to(self.device, non_blocking=True))
        if self.channels_last and self.config.extractor == "conv2d":
            x = x.contiguous(memory_format=torch.channels_last)
        embeddings: torch.Tensor = self.extractor(x)
        return embeddings

    def score_embeddings(self, ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
        """Reference and test windows of embeddings ``[B, T, E]`` -> logits ``[B]``."""
        if self.window_extractor is not None:
            ref, test = self._window_features(ref, test)
        with torch.autocast(ref.device.type, enabled=False):
            logits: torch.Tensor = self.differentiator(self._memory(ref.float(), test.float()))
            return logits

    def forward_batch(
        self, frames: torch.Tensor, ref_index: torch.Tensor, test_index: torch.Tensor
    ) -> torch.Tensor:
        """Deduplicated forward: distinct ``frames [F, C, H, W]``, windows as row indexes
        ``[B, T]`` into them -> logits ``[B]``. The extractor runs once per distinct frame."""
        embeddings = self.embed(frames)
        ref_index = ref_index.to(embeddings.device)
        test_index = test_index.to(embeddings.device)
        return self.score_embeddings(embeddings[ref_index], embeddings[test_index])

    def forward(self, ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
        """Naive forward of ``[B, T, C, H, W]`` windows: all 2*B*T images through the extractor."""
        return self.score_embeddings(self._embed_windows(ref), self._embed_windows(test))

    # --- probabilities and the naive classifier ------------------------------------------------
    def probabilities(self, ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
        """``[B]`` in [0, 1], threshold 0.5: sigmoid of the logit, or for remDIF and the naive
        classifier the mean cosine similarity mapped so that its threshold lands on 0.5."""
        if isinstance(self.differentiator, ThresholdHead):
            if self.window_extractor is not None:
                ref, test = self._window_features(ref, test)
            with torch.autocast(ref.device.type, enabled=False):
                memory = self._memory(ref.float(), test.float())
                return self.differentiator.probability(memory)
        return torch.sigmoid(self.score_embeddings(ref, test).float())

    def classify(self, frames: torch.Tensor) -> torch.Tensor:
        """Naive classifier only: ``[N, C, H, W]`` -> section-end class logits ``[N, classes]``."""
        if self.classifier is None:
            raise TrainError(f"model {self.config.name} has no classifier head")
        embeddings = self.embed(frames)
        with torch.autocast(embeddings.device.type, enabled=False):
            logits: torch.Tensor = self.classifier(embeddings.float())
            return logits

    def scoring_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters the pair loss trains (all of them but the naive classifier's class layer)."""
        skip = set() if self.classifier is None else {id(p) for p in self.classifier.parameters()}
        return (p for p in self.parameters() if id(p) not in skip)

    # --- internals -----------------------------------------------------------------------------
    def _embed_windows(self, windows: torch.Tensor) -> torch.Tensor:
        B, T = windows.shape[:2]
        return self.embed(windows.flatten(0, 1)).reshape(B, T, -1)

    def _window_features(
        self, ref: torch.Tensor, test: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        assert self.window_extractor is not None
        B = ref.shape[0]
        both = torch.cat([ref, test]).to(self.device)
        steps: torch.Tensor = self.window_extractor(both)
        return steps[:B], steps[B:]

    def _memory(self, ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
        return memory_layer(ref, test, self._memory_terms)


def build_model(config: MCNConfig, *, seed: int | None = None) -> MCN:
    """A freshly initialised `MCN`; ``seed`` makes the initial weights reproducible."""
    if seed is None:
        return MCN(config)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return MCN(config)
