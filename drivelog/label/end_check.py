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
  s's end (`drivelog.label.refine.best_match`, the search ``--refine-ends`` uses);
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

Pure over arrays: the frames of each run, as `drivelog.label.refine.EndClip` (``low``: the
earliest end a match may take, the section's start + ``end_frames``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivelog.label.refine import best_match

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.label.refine import EndClip

MIN_RUNS = 3  # a course needs this many ok runs for a majority to say which ends are elsewhere


def normalised(frames: np.ndarray) -> np.ndarray:
    """uint8 or float ``[N, C, H, W]`` -> float32 ``[N, H * W]``: grey, each frame zero mean and
    unit standard deviation."""
    grey = np.asarray(frames, dtype=np.float32).mean(axis=1)
    grey = grey - grey.mean(axis=(1, 2), keepdims=True)
    grey /= grey.std(axis=(1, 2), keepdims=True) + 1e-6
    out: np.ndarray = grey.reshape(len(grey), -1)
    return out


def course_offsets(windows: Sequence[EndClip], *, end_frames: int, search: int) -> list[int]:
    """Every run's offset at one boundary, in frames (negative: before the others'), rounded.

    Two medians over the other runs: where they see its window (`best_match` of it in each) and,
    negated, where it sees theirs. A window that is not in the other run (its end lies past the
    other's frames) matches badly anywhere, so the median whose matches are closer (the lower
    median distance) is the one taken. 0 where no window fits."""

    def median(values: list[float]) -> float:
        return float(np.median(values)) if values else float("inf")

    # seen_in[s][r]: where run s sees run r's window, each ordered pair searched once
    seen_in = [
        [
            None if s is r else best_match(s, r, end_frames=end_frames, search=search, low=s.low)
            for r in windows
        ]
        for s in windows
    ]
    out = []
    for i in range(len(windows)):
        others = [k for k in range(len(windows)) if k != i]
        seen = [m for k in others if (m := seen_in[k][i]) is not None]
        sees = [m for k in others if (m := seen_in[i][k]) is not None]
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
