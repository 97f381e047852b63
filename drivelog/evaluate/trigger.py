"""The trigger rule of docs/spec.md §7: a section is complete after 5 consecutive frames with p >
0.5.

One implementation for every place that switches tasks: the closed-loop replay of
`drivelog.evaluate.one_shot` (`first_trigger`, over arrays of frames) and the frame-by-frame
`drivelog.navigate.Navigator` (`TriggerCounter`, one frame at a time). A frame without a
probability (``None`` or NaN: fewer than 10 frames seen) breaks a run, like a frame at or below the
threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from collections.abc import Iterable

TRIGGER_FRAMES: Final = 5  # docs/spec.md §7: consecutive frames ...
TRIGGER_THRESHOLD: Final = 0.5  # ... with p above this


@dataclass(slots=True)
class TriggerCounter:
    """Counts consecutive frames above the threshold; `update` says when they reach ``frames``.

    The count is not reset by a trigger: the caller loads the next queue entry and calls `reset`
    (the count restarts at every switch).
    """

    frames: int = TRIGGER_FRAMES
    threshold: float = TRIGGER_THRESHOLD
    count: int = 0

    def update_above(self, above: bool) -> bool:
        """One frame that is (or is not) above the threshold -> whether the trigger completes."""
        self.count = self.count + 1 if above else 0
        return self.count >= self.frames

    def update(self, probability: float | None) -> bool:
        """One frame's probability (None or NaN: no window yet) -> whether the trigger completes."""
        if probability is None or math.isnan(probability):
            return self.update_above(False)
        return self.update_above(probability > self.threshold)

    def reset(self) -> None:
        self.count = 0


def first_trigger(
    above: Iterable[bool], trigger_frames: int, count: int = 0
) -> tuple[int | None, int]:
    """Position in ``above`` (bools) where ``trigger_frames`` consecutive Trues complete, given
    ``count`` Trues just before it; also the running count at the end (to carry on)."""
    counter = TriggerCounter(frames=trigger_frames, count=count)
    for k, value in enumerate(above):
        if counter.update_above(bool(value)):
            return k, counter.count
    return None, counter.count
