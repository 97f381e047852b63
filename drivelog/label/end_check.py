"""``--check-ends``: find runs whose section ends lie elsewhere than the course's other runs'.

The steering says where a section ends, not where the car is. A run of the right sequence can
still stop short of the course's end (a Donkey tub whose recorder stopped while the car was mid
sweep, or a pass aborted at an obstacle) or turn far from where the others turn. Such a run is
no repeat of the course: taught, its memory ends at a place the other runs pass through early;
repeated, its ends come before (or after) the taught ones. On hzy/mycar/data_3 (16 passes that
all label S R) two passes stop 24 and 26 frames short, and every detector fails every pair that
holds one of them.

Every section end is checked, the run's last frame included. A run's window at an end is its
``end_frames`` frames before it, grey at ``refine`` size, each frame normalised to zero mean and
unit deviation (light changes little). For a run r and another run s of the course:

- where s sees r's window: the end in s, within ``search`` frames of s's own end and inside s's
  section, whose window best matches r's (least mean absolute difference), as an offset from
  s's end (`best_match`);
- and where r sees s's window, the other way round.

r's offset at the end is one of the two medians over the other runs (the second negated): the
first finds a run that stops short (its end lies in the others' frames before their end), the
second one that goes on further (the others' end lies in its frames, before its own). A window
that is not in the other run at all matches badly wherever it is put, so the median whose
matches are closer is taken. Ends that wander with the driver's hands stay within -12..+19
frames on data_3 and -14..+12 on the simulator's laps; a run beyond ``check_ends_frames`` (20) at
any end is ``inconsistent``. A course needs three ok runs (with two, neither can be told the odd
one). Starts are not checked: on the simulator's laps, cut where a lap crosses the start line,
the first frames match as loosely as -18..+11.

Pure over arrays: the frames of each run (`EndWindow`).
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


def best_match(
    r: EndWindow, s: EndWindow, *, end_frames: int, search: int
) -> tuple[int, float] | None:
    """Where ``s``'s frames best match ``r``'s window: (the anchor's offset from ``s.end`` within
    ``+-search``, the mean absolute difference there). Ties go to the smallest shift. None when
    neither window fits in its run."""
    target = r.window(r.end, end_frames)
    if target is None:
        return None
    best: tuple[int, float] | None = None
    for shift in sorted(range(-search, search + 1), key=abs):
        if s.end + shift < s.low:
            continue
        candidate = s.window(s.end + shift, end_frames)
        if candidate is None:
            continue
        distance = float(np.abs(candidate - target).mean())
        if best is None or distance < best[1]:
            best = (shift, distance)
    return best


def end_offset(r: EndWindow, s: EndWindow, *, end_frames: int, search: int) -> int | None:
    """`best_match`'s offset alone."""
    match = best_match(r, s, end_frames=end_frames, search=search)
    return None if match is None else match[0]


def course_offsets(windows: Sequence[EndWindow], *, end_frames: int, search: int) -> list[int]:
    """Every run's offset at one boundary, in frames (negative: before the others'), rounded.

    Two medians over the other runs: where they see its window (`best_match` of it in each) and,
    negated, where it sees theirs. A window that is not in the other run (its end lies past the
    other's frames) matches badly anywhere, so the median whose matches are closer (the lower
    median distance) is the one taken. 0 where no window fits."""

    def median(values: list[float]) -> float:
        return float(np.median(values)) if values else float("inf")

    out = []
    for i, r in enumerate(windows):
        others = [s for k, s in enumerate(windows) if k != i]
        seen = [m for s in others if (m := best_match(r, s, end_frames=end_frames, search=search))]
        sees = [m for s in others if (m := best_match(s, r, end_frames=end_frames, search=search))]
        if not seen and not sees:
            out.append(0)
            continue
        use_seen = median([d for _, d in seen]) <= median([d for _, d in sees])
        offsets = [o for o, _ in seen] if use_seen else [-o for o, _ in sees]
        out.append(int(np.round(np.median(offsets))))
    return out


@dataclass(frozen=True, slots=True)
class EndElsewhere:
    """A run one of whose section ends lies elsewhere than the course's other runs'."""

    course_id: str
    run_id: str
    section_index: int
    direction: str
    offset_frames: int  # `course_offsets`: negative, before the others'
    runs: int  # ok runs compared

    def reason(self) -> str:
        where = "before" if self.offset_frames < 0 else "after"
        goes = "stops short" if self.offset_frames < 0 else "goes on further"
        return (
            f"section {self.section_index} ({self.direction}) ends {abs(self.offset_frames)} "
            f"frames {where} where the course's other {self.runs - 1} runs end, so it {goes} "
            "(median; --check-ends): it is no repeat of the course"
        )
