"""``--check-ends``: find runs whose section ends lie elsewhere than the course's other runs'.

The steering says where a section ends, not where the car is. A run of the right sequence can
still stop short of the course's end (a Donkey tub whose recorder stopped while the car was mid
sweep, or a pass aborted at an obstacle), or start its first straight elsewhere. Such a run is no
repeat of the course: taught, its memory ends at a place the other runs pass through early;
repeated, its ends come before the taught ones. On hzy/mycar/data_3 (16 passes that all label
S R), two passes are such runs, and every detector fails every pair that holds one of them.

For one boundary (the stop of section j, the run's last frame included) of every ok run r of a
course, and every other ok run s:

1. r's end window: its last ``end_frames`` frames of section j, grey at ``refine`` size, each
   frame normalised to zero mean and unit deviation (light changes little);
2. the end e of s, within ``search`` frames of s's own end (and inside s's section j), whose
   window best matches r's (least mean absolute difference): the offset o_rs = e - end_s.

r's offset at the boundary is the median of o_rs over the other runs: where the course's runs
see r's end, in their frames from their own ends. Ends that wander with the driver's hands stay
within a few frames (-10..+6 on data_3); a run that stops short sits 20 or more before. A run
whose offset exceeds ``check_ends_frames`` (default the section end, 15 frames) at any boundary
is ``inconsistent``. A course needs three ok runs (with two, neither can be told the odd one).

Pure over arrays: the frames around each boundary per run (`EndWindow`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

MIN_RUNS = 3  # a course needs this many ok runs for a majority to say which ends are elsewhere


def normalised(frames: np.ndarray) -> np.ndarray:
    """uint8 or float ``[N, C, H, W]`` -> float32 ``[N, H * W]``: grey, each frame zero mean and
    unit standard deviation."""
    grey = np.asarray(frames, dtype=np.float32).mean(axis=1)
    grey = grey - grey.mean(axis=(1, 2), keepdims=True)
    grey /= grey.std(axis=(1, 2), keepdims=True) + 1e-6
    out: np.ndarray = grey.reshape(len(grey), -1)
    return out


@dataclass(frozen=True, slots=True)
class EndWindow:
    """Normalised frames ``[origin, origin + len(features))`` of one run around one boundary."""

    features: np.ndarray  # float32 [N, D] (`normalised`)
    origin: int
    end: int  # the boundary: one past the section's last frame
    low: int  # the earliest end a match may take (section start + end_frames)

    def window(self, end: int, end_frames: int) -> np.ndarray | None:
        """The ``end_frames`` features before ``end`` (None: not inside the clip)."""
        first = end - end_frames - self.origin
        if first < 0 or first + end_frames > len(self.features):
            return None
        return self.features[first : first + end_frames]


def end_offset(r: EndWindow, s: EndWindow, *, end_frames: int, search: int) -> int | None:
    """Where ``s``'s frames best match ``r``'s end window: the end's offset from ``s.end``, within
    ``+-search`` (ties: the smallest shift). None when neither window fits in its clip."""
    target = r.window(r.end, end_frames)
    if target is None:
        return None
    best, best_distance = None, float("inf")
    for shift in sorted(range(-search, search + 1), key=abs):
        if s.end + shift < s.low:
            continue
        candidate = s.window(s.end + shift, end_frames)
        if candidate is None:
            continue
        distance = float(np.abs(candidate - target).mean())
        if distance < best_distance:
            best, best_distance = shift, distance
    return best


def course_offsets(windows: Sequence[EndWindow], *, end_frames: int, search: int) -> list[int]:
    """Every run's offset at one boundary: the median over the other runs of `end_offset`
    (rounded to a frame; 0 where no window fits)."""
    out = []
    for i, r in enumerate(windows):
        found = [
            o
            for k, s in enumerate(windows)
            if k != i and (o := end_offset(r, s, end_frames=end_frames, search=search)) is not None
        ]
        out.append(int(np.round(np.median(found))) if found else 0)
    return out


@dataclass(frozen=True, slots=True)
class EndElsewhere:
    """A run one of whose section ends lies elsewhere than the course's other runs'."""

    course_id: str
    run_id: str
    section_index: int
    direction: str
    offset_frames: int  # median over the other runs: where they see this run's end
    runs: int  # ok runs compared

    def reason(self) -> str:
        where = "before" if self.offset_frames < 0 else "after"
        return (
            f"section {self.section_index} ({self.direction}) ends where the course's other "
            f"{self.runs - 1} runs are {abs(self.offset_frames)} frames {where} their end (median; "
            "--check-ends): it stops short or goes on elsewhere, so it is no repeat of the course"
        )
