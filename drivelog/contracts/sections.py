"""A drive's sections: the `Section` type every stage passes around (label writes them, pairs,
train, evaluate and navigate read them) and the per-frame direction codes (0 straight, -1 left,
+1 right) that sections are runs of.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from drivelog.contracts.dataset import Direction

STRAIGHT_CODE, LEFT_CODE, RIGHT_CODE = 0, -1, 1
_CODE_TO_DIRECTION = {
    STRAIGHT_CODE: Direction.STRAIGHT,
    LEFT_CODE: Direction.LEFT,
    RIGHT_CODE: Direction.RIGHT,
}
DIRECTION_CODE = {direction: code for code, direction in _CODE_TO_DIRECTION.items()}


@dataclass(frozen=True, slots=True)
class Section:
    """A section: direction and frame range ``[start, stop)``."""

    direction: Direction
    start: int
    stop: int

    @property
    def n_frames(self) -> int:
        return self.stop - self.start

    def end_start(self, end_frames: int) -> int:
        """First frame of the section end (its last ``end_frames`` frames)."""
        return max(self.start, self.stop - end_frames)

    def buffer_start(self, end_frames: int, buffer_frames: int) -> int:
        """First frame of the training buffer (the ``buffer_frames`` before the end)."""
        return max(self.start, self.end_start(end_frames) - buffer_frames)


def runs(values: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of equal values as ``[start, stop)`` ranges, in order."""
    n = int(values.shape[0])
    if n == 0:
        return []
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    bounds = np.concatenate(([0], change, [n]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


def sections_from_labels(labels: np.ndarray) -> list[Section]:
    """Maximal runs of equal labels, as sections in order."""
    return [Section(_CODE_TO_DIRECTION[int(labels[a])], a, b) for a, b in runs(labels)]


def labels_from_sections(sections: list[Section], n_frames: int) -> np.ndarray:
    """Per-frame direction codes (int8) of contiguous ``sections`` covering ``n_frames``."""
    labels = np.zeros(n_frames, dtype=np.int8)
    for section in sections:
        labels[section.start : section.stop] = DIRECTION_CODE[section.direction]
    return labels
