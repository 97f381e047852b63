"""Feature extractors of the MCN (docs/spec.md §6): one set of weights for both Siamese branches.

- `ConvExtractor` (2-D, per frame): ``layers`` blocks of [Conv kxk, ReLU, MaxPool 2x2 (ceil mode),
  BatchNorm] with "same" padding, then a dense layer to the embedding:
  47x84 -> 24x42 -> 12x21 -> 6x11 -> 3x6 -> 3*6*64 = 1152 features -> 50.
- `Conv3dExtractor` (per window, C3D style): the same blocks in 3-D over [time, height, width];
  the first pooling keeps time, the later ones halve it (10 -> 10 -> 5 -> 3 -> 2 steps); then a
  dense layer per remaining step.
- `PixelExtractor` (remFE): no extractor; the scaled pixels, flattened, are the embedding.
"""

from __future__ import annotations

import torch
from torch import nn

from drivelog.model.config import MCNConfig


def same_padding(kernel: int) -> tuple[int, int]:
    """(before, after) zero padding that keeps a side's size: even kernels pad one more after."""
    return (kernel - 1) // 2, kernel // 2


def _pad2d(kernel: int) -> nn.Module:
    before, after = same_padding(kernel)
    return nn.ZeroPad2d((before, after, before, after))


LOCAL_NORM_SIDE = 9
"""Side of the neighbourhood of `local_contrast`, model-size pixels (47 x 84 frames)."""


def local_contrast(frames: torch.Tensor, side: int = LOCAL_NORM_SIDE) -> torch.Tensor:
    """Every pixel minus its ``side`` x ``side`` neighbourhood's mean, over the neighbourhood's
    spread (+0.02, so flat regions stay flat instead of amplifying noise); per channel."""
    pool = nn.functional.avg_pool2d
    pad = side // 2
    mean = pool(frames, side, stride=1, padding=pad, count_include_pad=False)
    square = pool(frames * frames, side, stride=1, padding=pad, count_include_pad=False)
    spread = (square - mean * mean).clamp_min(0.0).sqrt()
    return (frames - mean) / (spread + 0.02)


class ConvExtractor(nn.Module):
    """Siamese Conv-k extractor: ``[N, C, H, W]`` float in [0, 1] -> ``[N, embedding]``."""

    def __init__(self, config: MCNConfig) -> None:
        super().__init__()
        blocks: list[nn.Module] = []
        channels = config.channels
        for _ in range(config.layers):
            blocks += [
                _pad2d(config.kernel),
                nn.Conv2d(channels, config.filters, config.kernel),
                nn.ReLU(inplace=True),
                nn.MaxPool2d(2, ceil_mode=True),
                nn.BatchNorm2d(config.filters),
            ]
            channels = config.filters
        self.blocks = nn.Sequential(*blocks)
        self.dense = nn.Linear(config.conv_features, config.embedding)
        self.input_norm = config.input_norm
        self.unit_embedding = config.unit_embedding

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        if self.input_norm == "frame":  # each frame's channels to zero mean and unit spread
            mean = frames.mean(dim=(2, 3), keepdim=True)
            std = frames.std(dim=(2, 3), keepdim=True)
            frames = (frames - mean) / (std + 1e-3)
        elif self.input_norm == "local":
            frames = local_contrast(frames)
        embedding: torch.Tensor = self.dense(self.blocks(frames).flatten(1))
        if self.unit_embedding:
            embedding = nn.functional.normalize(embedding.float(), dim=1)
        return embedding


class PixelExtractor(nn.Module):
    """remFE (and the per-frame half of the 3-D extractor): ``[N, C, H, W]`` -> ``[N, C*H*W]``."""

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return frames.flatten(1)


class Conv3dExtractor(nn.Module):
    """C3D-style window extractor: ``[B, T, C*H*W]`` scaled pixels -> ``[B, T', embedding]``."""

    def __init__(self, config: MCNConfig) -> None:
        super().__init__()
        self.shape = (config.channels, config.height, config.width)
        kt, k = config.time_kernel, config.kernel
        (t0, t1), (s0, s1) = same_padding(kt), same_padding(k)
        blocks: list[nn.Module] = []
        channels = config.channels
        for layer in range(config.layers):
            blocks += [
                nn.ConstantPad3d((s0, s1, s0, s1, t0, t1), 0.0),
                nn.Conv3d(channels, config.filters, (kt, k, k)),
                nn.ReLU(inplace=True),
                nn.MaxPool3d((1 if layer == 0 else 2, 2, 2), ceil_mode=True),
                nn.BatchNorm3d(config.filters),
            ]
            channels = config.filters
        self.blocks = nn.Sequential(*blocks)
        self.dense = nn.Linear(config.conv_features, config.embedding)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        B, T = windows.shape[:2]
        volume = windows.reshape(B, T, *self.shape).transpose(1, 2)  # [B, C, T, H, W]
        features = self.blocks(volume)  # [B, F, T', H', W']
        steps = features.transpose(1, 2).flatten(2)  # [B, T', F*H'*W']
        embedding: torch.Tensor = self.dense(steps)
        return embedding
