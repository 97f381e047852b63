"""Steering calibration for labelling: how far a car steers, and rescaling to its full lock.

Many small cars never reach the full lock of their normalised range (a Donkey car may steer at most
+-0.4), so docs/spec.md §2's peak of 90 is never reached and no turn is found. ``--calibrate auto``
takes full lock = a high percentile of |steering| over a course's runs and rescales steering so that
it reads 100 there.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from drivelog.contracts.drive_log import STEERING_NORM_LIMIT

if TYPE_CHECKING:
    from collections.abc import Sequence

# Below this |steering_norm| a "full lock" is noise, not steering: auto calibration leaves the
# steering as it is (and the caller warns).
MIN_FULL_LOCK_NORM = 5.0


def full_lock_norm(steering_runs: Sequence[np.ndarray], percentile: float) -> float:
    """The ``percentile`` of |steering_norm| over all finite frames of ``steering_runs``.

    Returns 0.0 when there is no finite frame.
    """
    parts = [np.abs(np.asarray(s, dtype=np.float64)) for s in steering_runs]
    values = np.concatenate(parts) if parts else np.zeros(0)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return 0.0
    return float(np.percentile(values, percentile))


def rescale_to_full_lock(steering_norm: np.ndarray, full_lock: float) -> np.ndarray:
    """Steering scaled so that ``full_lock`` reads 100, clipped to +-100.

    A ``full_lock`` below `MIN_FULL_LOCK_NORM` leaves the steering unchanged.
    """
    steering = np.asarray(steering_norm, dtype=np.float64)
    if full_lock < MIN_FULL_LOCK_NORM:
        return steering.copy()
    scaled: np.ndarray = np.clip(
        steering * (STEERING_NORM_LIMIT / full_lock), -STEERING_NORM_LIMIT, STEERING_NORM_LIMIT
    )
    return scaled
