"""Differentiators: the memory layer's ``[B, T, D]`` sequence -> one logit per pair (docs/spec.md
§6).

- `RecurrentDifferentiator`: LSTM (the paper's best, 10 hidden units) or a plain RNN over the T
  steps; the last step's hidden state -> dense -> logit.
- `DenseDifferentiator`: fully connected layers over the flattened sequence.
- `TransformerDifferentiator`: a time convolution (in place of a positional encoding, as the paper
  did) -> transformer encoder -> mean over time -> dense -> logit.
- `ThresholdHead` (remDIF and the naive classifier): no differentiator; the mean cosine similarity
  of the memory layer against a threshold. Training logit = temperature * (cosine - threshold).
"""

from __future__ import annotations

import torch
from torch import nn

from drivelog.model.config import MCNConfig
from drivelog.model.extractor import same_padding

THRESHOLD_LIMIT = 1.0 - 1e-4  # a cosine threshold stays strictly inside (-1, 1)


class RecurrentDifferentiator(nn.Module):
    def __init__(self, features: int, hidden: int, *, kind: str) -> None:
        super().__init__()
        cell = nn.LSTM if kind == "lstm" else nn.RNN
        self.rnn = cell(features, hidden, batch_first=True)
        self.out = nn.Linear(hidden, 1)

    def forward(self, sequence: torch.Tensor) -> torch.Tensor:
        states, _ = self.rnn(sequence)
        logits: torch.Tensor = self.out(states[:, -1]).squeeze(-1)
        return logits


class DenseDifferentiator(nn.Module):
    def __init__(self, features: int, steps: int, units: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = features * steps
        for n in units:
            layers += [nn.Linear(width, n), nn.ReLU(inplace=True)]
            width = n
        layers.append(nn.Linear(width, 1))
        self.mlp = nn.Sequential(*layers)

    def forward(self, sequence: torch.Tensor) -> torch.Tensor:
        logits: torch.Tensor = self.mlp(sequence.flatten(1)).squeeze(-1)
        return logits


class TransformerDifferentiator(nn.Module):
    def __init__(self, features: int, config: MCNConfig) -> None:
        super().__init__()
        before, after = same_padding(config.time_kernel)
        self.pad = nn.ConstantPad1d((before, after), 0.0)
        self.time_conv = nn.Conv1d(features, config.transformer_dim, config.time_kernel)
        layer = nn.TransformerEncoderLayer(
            config.transformer_dim,
            config.transformer_heads,
            dim_feedforward=2 * config.transformer_dim,
            dropout=0.0,
            batch_first=True,
        )
        self.encoder = nn.TransformerEncoder(
            layer, config.transformer_layers, enable_nested_tensor=False
        )
        self.out = nn.Linear(config.transformer_dim, 1)

    def forward(self, sequence: torch.Tensor) -> torch.Tensor:
        encoded = torch.relu(self.time_conv(self.pad(sequence.transpose(1, 2))))  # [B, dim, T]
        states = self.encoder(encoded.transpose(1, 2))  # [B, T, dim]
        logits: torch.Tensor = self.out(states.mean(dim=1)).squeeze(-1)
        return logits


class ThresholdHead(nn.Module):
    """remDIF / naive classifier: ``mean cosine - threshold``, scaled by a fixed temperature."""

    def __init__(self, threshold: float, temperature: float) -> None:
        super().__init__()
        self.threshold = nn.Parameter(torch.tensor(float(threshold)))
        self.temperature = temperature

    def similarity(self, sequence: torch.Tensor) -> torch.Tensor:
        """``[B, T, 1]`` cosine similarities -> ``[B]`` mean cosine in [-1, 1]."""
        return sequence.mean(dim=(1, 2))

    def forward(self, sequence: torch.Tensor) -> torch.Tensor:
        return self.temperature * (self.similarity(sequence) - self.threshold)

    def probability(self, sequence: torch.Tensor) -> torch.Tensor:
        """The mean cosine mapped piecewise-linearly onto [0, 1], the threshold onto 0.5."""
        cosine = self.similarity(sequence).clamp(-1.0, 1.0)
        threshold = self.threshold.detach().clamp(-THRESHOLD_LIMIT, THRESHOLD_LIMIT)
        below = 0.5 * (cosine + 1.0) / (threshold + 1.0)
        above = 0.5 + 0.5 * (cosine - threshold) / (1.0 - threshold)
        return torch.where(cosine < threshold, below, above)


def build_differentiator(config: MCNConfig) -> nn.Module:
    features, steps = config.memory_features, config.steps
    if config.differentiator in ("lstm", "rnn"):
        return RecurrentDifferentiator(features, config.hidden, kind=config.differentiator)
    if config.differentiator == "dense":
        return DenseDifferentiator(features, steps, config.dense_units)
    if config.differentiator == "transformer":
        return TransformerDifferentiator(features, config)
    return ThresholdHead(config.cosine_threshold, config.cosine_temperature)
