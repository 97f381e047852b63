"""Where the live drive is along the taught section: the progress gate (issue 18).

A detector that sees only the last 10 frames cannot tell a look-alike stretch far from a section's
end from the end itself: on long slow-changing stretches p climbs above 0.5 50-100 frames early.
The teach drive holds more than the last 10 frames of each section, so the memory keeps a small
feature of EVERY frame of the teach run (`progress_features`: SeqSLAM's patch-normalised grey
thumbnail, numpy and OpenCV only, so the torch-free runtime computes it too), and a section's
live frames are aligned with its taught frames by an online monotone alignment (`ProgressTracker`,
dynamic time warping whose end is free): every live frame advances the aligned position by 0, 1
or up to ``max_step`` taught frames, staying and skipping cost ``off_diagonal`` (in units of the
frame's mean distance), so in an ambiguous stretch the position moves at the taught speed. The
gate is open when the aligned position lies within ``open_frames`` taught frames of the section's
end; a trigger counts only frames where the gate is open (`gate_probabilities`: p is 0 where it
is closed). A section starts where the previous one was switched from (closed loop) or at its
true start (open loop).

One implementation for every place that switches: `drivelog.evaluate.one_shot` (open loop and the
closed-loop replay, over arrays: `gate_for`) and both navigators (`ProgressTracker.update`, one
frame at a time), so eval, repeat and the runtime switch at the same frames.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cache
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog.config_dict import check_keys, field_names
from drivelog.errors import EvalError

if TYPE_CHECKING:
    from drivelog.evaluate.seqslam import SeqSLAMScorer
    from drivelog.io.memory import Memory

PROGRESS_FEATURES: Final = "seqslam-grey-32x16-patch8"  # what `progress_features` computes


@dataclass(frozen=True, slots=True)
class GateConfig:
    """The progress gate's parameters (stored in the memory; the defaults are the recipe's)."""

    open_frames: int = 30
    """The gate opens when the aligned position is within this many taught frames of the end. A
    memory taught with the default (`TeachGate`) holds one second of its teach drive here: 30
    frames at 30 fps, 20 at 20 fps."""
    start_slack: int = 10
    """The alignment may begin on any of the taught section's first frames up to this one (a
    switch a little late starts the next section a little in)."""
    max_step: int = 2
    """Taught frames the aligned position may advance per live frame (the repeat up to twice as
    fast as the teach drive)."""
    off_diagonal: float = 0.1
    """Cost of staying or skipping a taught frame, in units of the frame's mean distance."""

    def __post_init__(self) -> None:
        if self.open_frames < 0 or self.start_slack < 0 or self.max_step < 1:
            raise EvalError(
                f"progress gate: open_frames and start_slack must be >= 0 and max_step >= 1, got "
                f"{self.open_frames}, {self.start_slack}, {self.max_step}"
            )
        if self.off_diagonal < 0:
            raise EvalError(f"progress gate: off_diagonal must be >= 0, got {self.off_diagonal}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], what: str = "progress gate") -> GateConfig:
        """The inverse of `to_dict`; an unknown key is an error naming the valid ones."""
        check_keys(
            data,
            field_names(cls),
            what,
            error=EvalError,
            hint="the memory was written by another drivelog version: teach it again",
        )
        return cls(**data)


OPEN_SECONDS: Final = 1.0
"""The default gate opens one second of the teach drive before each end (`TeachGate`).

Measured with `bench/oneshot_laps.py --quick --unseen 4` (the small car: 20 fps; one MCN trained
on the simulator only; MCN + gate, pairs passing) at 15 / 20 / 25 / 30 frames: held-out laps 12
of 12 at each (mean 0.935 / 0.944 / 0.944 / 0.945); 4 never-trained courses 21 / 22 / 23 / 19 of
24 (mean 0.81 / 0.86 / 0.84 / 0.69); real passes of hzy/mycar/data_3 52 / 52 / 49 / 49 of 56
(mean 0.88 / 0.93 / 0.89 / 0.89); real passes of mycar/data_2, never trained, 27 / 29 / 27 / 19
of 56 (mean 0.45 / 0.45 / 0.45 / 0.29). On the demo's 30 fps lab courses 20 and 25 frames fail
the perturbed lab-c01 (0.41) that 30 passes (0.865); an earlier measurement had 40 below 30
there. One second is the best measured at both rates."""


@dataclass(frozen=True, slots=True)
class TeachGate:
    """The default progress gate of a memory: `GateConfig` whose ``open_frames`` is ``open_s``
    seconds of the teach drive (rounded, at least 1), fixed when the memory is taught."""

    open_s: float = OPEN_SECONDS

    def resolve(self, fps: float) -> GateConfig:
        return GateConfig(open_frames=max(1, round(self.open_s * fps)))

    def to_dict(self) -> dict[str, Any]:
        return {"open_s": self.open_s}


def resolve_gate(gate: GateConfig | TeachGate | None, fps: float) -> GateConfig | None:
    """The gate a memory taught from a drive of ``fps`` frames a second stores."""
    return gate.resolve(fps) if isinstance(gate, TeachGate) else gate


def memory_gate(memory: Memory) -> GateConfig | None:
    """The progress gate a memory was taught with (None: a version 1 memory, or no gate)."""
    gate = memory.gate
    return None if gate is None else GateConfig.from_dict(gate, f"memory {memory.source}: gate")


def progress_features(frames: np.ndarray) -> np.ndarray:
    """uint8 ``[N, C, H, W]`` model-size frames -> float32 ``[N, D]`` (SeqSLAM's `embed`:
    grey, 32 x 16 a camera, every 8 x 8 patch normalised)."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[0] == 0:
        raise EvalError(f"progress features need frames [N, C, H, W], got {frames.shape}")
    return _features().embed(frames)


@cache
def _features() -> SeqSLAMScorer:
    from drivelog.evaluate.seqslam import SeqSLAMScorer

    return SeqSLAMScorer()


def distances(live: np.ndarray, taught: np.ndarray) -> np.ndarray:
    """float64 ``[N, L]``: Euclidean distance of each live feature to each taught one, divided
    by its row's mean (so the alignment's penalties are relative)."""
    live = np.asarray(live, dtype=np.float64)
    taught = np.asarray(taught, dtype=np.float64)
    squared = (
        np.square(live).sum(axis=1)[:, None]
        + np.square(taught).sum(axis=1)[None, :]
        - 2.0 * live @ taught.T
    )
    d = np.sqrt(np.maximum(squared, 0.0))
    mean = d.mean(axis=1, keepdims=True)
    out: np.ndarray = d / np.where(mean > 0, mean, 1.0)
    return out


class ProgressTracker:
    """The online alignment of one section's live frames with its taught frames."""

    def __init__(self, taught: np.ndarray, config: GateConfig | None = None) -> None:
        """``taught``: float32 ``[L, D]`` `progress_features` of the taught section's frames."""
        self.config = config or GateConfig()
        self.taught = np.asarray(taught, dtype=np.float64)
        if self.taught.ndim != 2 or self.taught.shape[0] == 0:
            raise EvalError(f"progress gate: taught features must be [L, D], got {taught.shape}")
        self._cost: np.ndarray | None = None
        self.position = -1  # the aligned taught frame of the last live frame (-1: none yet)

    @property
    def length(self) -> int:
        return int(self.taught.shape[0])

    @property
    def is_open(self) -> bool:
        """Whether the last live frame lies within ``open_frames`` of the taught end."""
        return self.position >= 0 and self.length - 1 - self.position <= self.config.open_frames

    def step_distances(self, d: np.ndarray) -> bool:
        """One live frame's `distances` row (``[L]``) -> whether the gate is open after it."""
        c = self.config
        if self._cost is None:
            cost = np.full(self.length, np.inf)
            first = min(c.start_slack + 1, self.length)
            cost[:first] = d[:first]
        else:
            prev = self._cost
            best = prev + c.off_diagonal  # stay
            for step in range(1, c.max_step + 1):
                moved = np.full(self.length, np.inf)
                moved[step:] = prev[:-step] + (0.0 if step == 1 else c.off_diagonal)
                best = np.minimum(best, moved)
            cost = d + best
            cost -= cost.min()  # only the argmin matters: keep the numbers small
        self._cost = cost
        self.position = int(np.argmin(cost))
        return self.is_open

    def update(self, feature: np.ndarray) -> bool:
        """One live frame's progress feature (``[D]``) -> whether the gate is open after it."""
        row = distances(np.asarray(feature)[None], self.taught)[0]
        return self.step_distances(row)


def gate_for(
    live: np.ndarray, taught: np.ndarray, config: GateConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The gate over a section's live frames: bool ``[N]`` open and int64 ``[N]`` aligned
    taught positions, for ``live`` ``[N, D]`` features from the section's first live frame on."""
    tracker = ProgressTracker(taught, config)
    d = distances(live, tracker.taught)
    opened = np.zeros(live.shape[0], dtype=bool)
    positions = np.zeros(live.shape[0], dtype=np.int64)
    for k in range(live.shape[0]):
        opened[k] = tracker.step_distances(d[k])
        positions[k] = tracker.position
    return opened, positions


def gate_probabilities(p: np.ndarray, opened: np.ndarray) -> np.ndarray:
    """``p`` where the gate is open, 0 where it is closed (NaN stays NaN)."""
    p = np.asarray(p, dtype=np.float64)
    return np.where(np.isnan(p), np.nan, np.where(opened, p, 0.0))
