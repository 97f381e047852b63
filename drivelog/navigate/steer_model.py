"""The task networks of docs/spec.md §9: model-size frames -> normalised steering, one task at a
time.

``SteerNet(config)`` holds, for ``arch="per-task"``, one regressor per task (`TASKS` order:
straight, left, right), each a backbone and a head; for ``arch="conditioned"``, one backbone and
one head that also reads the task as a one-hot vector::

    per-task:     frame --backbone_k--> embedding --ReLU--> dense(hidden) --ReLU--> steering
    conditioned:  frame --backbone--> embedding --ReLU--> [., one-hot task] --> dense(hidden) ...

Outputs are normalised steering (``steering_norm / 100``: -1 full left, +1 full right), unbounded
in training and clipped to [-1, 1] by `predict`. Backbones: "conv" is the MCN's Conv-k extractor
(`drivelog.model.extractor.ConvExtractor`: [conv, ReLU, 2x2 max-pool, batch norm] x layers, dense
to the embedding), "pilotnet" NVIDIA's PilotNet convolutions. Frames are uint8 (scaled to [0, 1]
here) or float in [0, 1], like the MCN's.

Two entry points: ``forward(frames, tasks)`` for a batch of mixed tasks (training; each frame goes
through its own task's network only) and `steer_one` for the navigator's one frame of one task.
"""

from __future__ import annotations

import torch
from torch import nn

from drivelog.model.config import MCNConfig
from drivelog.model.extractor import ConvExtractor, same_padding
from drivelog.model.mcn import scale_frames
from drivelog.navigate.config import TASKS, SteerModelConfig

PILOTNET_LAYERS = ((24, 5, 2), (36, 5, 2), (48, 5, 2), (64, 3, 1), (64, 3, 1))
"""(filters, kernel, stride) of PilotNet's five convolutions (Bojarski et al. 2016)."""


class PilotNetBackbone(nn.Module):
    """PilotNet's convolutions ("same" padding so that 47x84 frames fit) then a dense layer."""

    def __init__(self, config: SteerModelConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        channels = config.channels
        for filters, kernel, stride in PILOTNET_LAYERS:
            before, after = same_padding(kernel)
            layers += [
                nn.ZeroPad2d((before, after, before, after)),
                nn.Conv2d(channels, filters, kernel, stride=stride),
                nn.ELU(inplace=True),
            ]
            channels = filters
        self.blocks = nn.Sequential(*layers)
        with torch.no_grad():
            probe = torch.zeros(1, config.channels, config.height, config.width)
            features = int(self.blocks(probe).flatten(1).shape[1])
        self.dense = nn.Linear(features, config.embedding)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        embedding: torch.Tensor = self.dense(self.blocks(frames).flatten(1))
        return embedding


def build_backbone(config: SteerModelConfig) -> nn.Module:
    """A frame -> ``[N, embedding]`` feature extractor of the configured kind."""
    if config.backbone == "pilotnet":
        return PilotNetBackbone(config)
    conv = MCNConfig(
        layers=config.layers,
        kernel=config.kernel,
        filters=config.filters,
        embedding=config.embedding,
        channels=config.channels,
        height=config.height,
        width=config.width,
    )
    return ConvExtractor(conv)


class SteerHead(nn.Module):
    """embedding [+ one-hot task] -> ReLU -> dense(hidden) -> ReLU -> dense(1)."""

    def __init__(self, features: int, hidden: int) -> None:
        super().__init__()
        self.hidden = nn.Linear(features, hidden)
        self.out = nn.Linear(hidden, 1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        steering: torch.Tensor = self.out(torch.relu(self.hidden(features))).squeeze(-1)
        return steering


class TaskNetwork(nn.Module):
    """One task's regressor: backbone and head."""

    def __init__(self, config: SteerModelConfig) -> None:
        super().__init__()
        self.backbone = build_backbone(config)
        self.head = SteerHead(config.embedding, config.hidden)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        steering: torch.Tensor = self.head(torch.relu(self.backbone(frames)))
        return steering


class SteerNet(nn.Module):
    """The task networks (`SteerModelConfig`): per task, or one conditioned on the task."""

    def __init__(self, config: SteerModelConfig) -> None:
        super().__init__()
        self.config = config
        self.tasks = len(TASKS)
        if config.arch == "per-task":
            self.networks = nn.ModuleList(TaskNetwork(config) for _ in TASKS)
        else:
            self.backbone = build_backbone(config)
            self.head = SteerHead(config.embedding + self.tasks, config.hidden)
        self.channels_last = False

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def use_channels_last(self, enabled: bool = True) -> SteerNet:
        """Run the convolutions in channels-last layout (weights converted, inputs on the fly)."""
        self.channels_last = enabled
        layout = torch.channels_last if enabled else torch.contiguous_format
        self.to(memory_format=layout)  # type: ignore[call-overload]
        return self

    def _input(self, frames: torch.Tensor) -> torch.Tensor:
        x = scale_frames(frames.to(self.device, non_blocking=True))
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return x

    def forward(self, frames: torch.Tensor, tasks: torch.Tensor) -> torch.Tensor:
        """``[N, C, H, W]`` frames and ``[N]`` task indexes -> ``[N]`` normalised steering."""
        x = self._input(frames)
        tasks = tasks.to(x.device)
        if self.config.arch == "conditioned":
            return self._conditioned(x, tasks)
        out = x.new_zeros(x.shape[0])
        for k, network in enumerate(self.networks):
            rows = torch.nonzero(tasks == k).squeeze(1)
            if rows.numel():
                out = out.index_put((rows,), network(x[rows]).to(out.dtype))
        return out

    def steer_one(self, frame: torch.Tensor, task: int) -> float:
        """One ``[C, H, W]`` frame driven by task ``task`` -> steering in [-1, 1] (the navigator).

        Only that task's network runs (per-task), so the cost is one backbone pass.
        """
        x = self._input(frame.unsqueeze(0))
        if self.config.arch == "conditioned":
            tasks = torch.full((1,), task, dtype=torch.int64, device=x.device)
            steering = self._conditioned(x, tasks)
        else:
            steering = self.networks[task](x)
        return float(steering.clamp(-1.0, 1.0)[0])

    def predict(self, frames: torch.Tensor, tasks: torch.Tensor) -> torch.Tensor:
        """`forward` clipped to [-1, 1]: what the vehicle would be told."""
        return self.forward(frames, tasks).clamp(-1.0, 1.0)

    def _conditioned(self, x: torch.Tensor, tasks: torch.Tensor) -> torch.Tensor:
        features = torch.relu(self.backbone(x))
        one_hot = nn.functional.one_hot(tasks, self.tasks).to(features.dtype)
        steering: torch.Tensor = self.head(torch.cat([features, one_hot], dim=1))
        return steering


def build_steer_model(config: SteerModelConfig, *, seed: int | None = None) -> SteerNet:
    """A freshly initialised `SteerNet`; ``seed`` makes the initial weights reproducible."""
    if seed is None:
        return SteerNet(config)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return SteerNet(config)
