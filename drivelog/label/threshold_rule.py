"""The steering-threshold section splitter (docs/spec.md §2), a pure function over arrays.

Every frame is straight by default. A turn is a maximal run of consecutive frames with steering
beyond ``turn_threshold`` (> +25 right, < -25 left) whose peak reaches ``peak_threshold`` (>= 90,
<= -90); runs that never reach the peak stay straight. Sections are maximal runs of frames with the
same label, in order.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from drivelog.contracts.sections import LEFT_CODE, RIGHT_CODE, Section, runs, sections_from_labels
from drivelog.errors import LabelError

if TYPE_CHECKING:
    import numpy.typing as npt


def label_frames(
    steering_norm: npt.ArrayLike,
    *,
    turn_threshold: float = 25.0,
    peak_threshold: float = 90.0,
) -> np.ndarray:
    """Per-frame direction codes (int8: 0 straight, -1 left, +1 right) by docs/spec.md §2's rule."""
    steering = np.asarray(steering_norm, dtype=np.float64)
    if steering.ndim != 1:
        raise LabelError(f"steering must be one value per frame, got shape {steering.shape}")
    if np.isnan(steering).any():
        first = int(np.flatnonzero(np.isnan(steering))[0])
        raise LabelError(
            f"steering is NaN at frame {first} ({int(np.isnan(steering).sum())} frames); "
            "fix the recording's control topic or its steering calibration"
        )
    if not 0 < turn_threshold < peak_threshold:
        raise LabelError(
            f"thresholds must satisfy 0 < turn ({turn_threshold}) < peak ({peak_threshold})"
        )
    side = np.zeros(steering.shape[0], dtype=np.int8)
    side[steering > turn_threshold] = RIGHT_CODE
    side[steering < -turn_threshold] = LEFT_CODE
    labels = np.zeros_like(side)
    for start, stop in runs(side):
        code = int(side[start])
        if code == RIGHT_CODE and steering[start:stop].max() >= peak_threshold:
            labels[start:stop] = RIGHT_CODE
        elif code == LEFT_CODE and steering[start:stop].min() <= -peak_threshold:
            labels[start:stop] = LEFT_CODE
    return labels


def split_sections(
    steering_norm: npt.ArrayLike,
    *,
    turn_threshold: float = 25.0,
    peak_threshold: float = 90.0,
) -> list[Section]:
    """docs/spec.md §2 by default: label every frame, then cut at label changes."""
    labels = label_frames(
        steering_norm, turn_threshold=turn_threshold, peak_threshold=peak_threshold
    )
    return sections_from_labels(labels)
