"""The named options on top of docs/spec.md §2's rule: smoothing, merging gaps, a minimum section
length.

Pure functions over arrays: per-frame steering in, per-frame direction codes (int8: 0 straight,
-1 left, +1 right, see `drivelog.label.threshold_rule`) in and out. All of them are symmetric under
negating the steering (left and right swap, nothing else changes).
"""

from __future__ import annotations

import numpy as np

from drivelog.contracts.sections import STRAIGHT_CODE, Section, runs


def smooth_steering(steering_norm: np.ndarray, frames: int) -> np.ndarray:
    """Centred moving average over ``frames`` frames; the window shrinks at the run's edges.

    ``frames`` of 0 or 1 returns a copy. For an even ``frames`` the window reaches one frame
    further forward than back.
    """
    steering = np.asarray(steering_norm, dtype=np.float64)
    n = int(steering.shape[0])
    if frames <= 1 or n == 0:
        return steering.copy()
    back = (frames - 1) // 2
    forward = frames - 1 - back
    index = np.arange(n)
    lo = np.clip(index - back, 0, n)
    hi = np.clip(index + forward + 1, 0, n)
    total = np.concatenate(([0.0], np.cumsum(steering)))
    smoothed: np.ndarray = (total[hi] - total[lo]) / (hi - lo)
    return smoothed


def merge_turn_gaps(labels: np.ndarray, gap_frames: int) -> np.ndarray:
    """Join two turns of the same direction across a straight shorter than ``gap_frames``."""
    out = np.array(labels, dtype=np.int8, copy=True)
    if gap_frames <= 0:
        return out
    spans = runs(out)
    for k in range(1, len(spans) - 1):
        start, stop = spans[k]
        before = int(out[spans[k - 1][0]])
        after = int(labels[spans[k + 1][0]])
        if (
            int(labels[start]) == STRAIGHT_CODE
            and before == after != STRAIGHT_CODE
            and stop - start < gap_frames
        ):
            out[start:stop] = before
    return out


def absorb_short_sections(labels: np.ndarray, min_frames: int) -> np.ndarray:
    """Absorb sections shorter than ``min_frames``, shortest first, until none is left.

    A short turn becomes straight. A short straight between two turns of one direction joins
    them; between opposite turns it is split between them at its middle. Straights at the start
    or end of the run are kept (the first task is straight).
    """
    out = np.array(labels, dtype=np.int8, copy=True)
    if min_frames <= 0:
        return out
    while True:
        spans = runs(out)
        candidates = []
        for k, (start, stop) in enumerate(spans):
            length = stop - start
            if length >= min_frames:
                continue
            code = int(out[start])
            inner = 0 < k < len(spans) - 1
            if code != STRAIGHT_CODE or inner:
                candidates.append((length, start, k))
        if not candidates:
            return out
        _length, start, k = min(candidates)
        stop = spans[k][1]
        code = int(out[start])
        if code != STRAIGHT_CODE:
            out[start:stop] = STRAIGHT_CODE
            continue
        before = int(out[spans[k - 1][0]])
        after = int(out[spans[k + 1][0]])
        if before == after:
            out[start:stop] = before
        else:
            middle = start + (stop - start) // 2
            out[start:middle] = before
            out[middle:stop] = after


def count_changed(before: list[Section], after: list[Section]) -> int:
    """Sections of ``before`` that do not appear unchanged in ``after``."""
    kept = set(after)
    return sum(1 for s in before if s not in kept)
