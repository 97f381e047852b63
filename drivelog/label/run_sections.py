"""The full per-run rule: calibration, smoothing, the rule (docs/spec.md §2's thresholds or the
heading rule), merging, minimum length.

`split_run` is the one function every stage calls to turn one drive log's steering into
sections (teach, eval and the navigator read the `LabelConfig` back from a dataset's
``meta/info.json`` with `drivelog.label.config.course_label_config`); `split_run_report`
returns the same sections plus what each option did. With the default config both are exactly
`drivelog.label.threshold_rule.split_sections`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivelog.contracts.sections import Section, sections_from_labels
from drivelog.label.calibration import MIN_FULL_LOCK_NORM, full_lock_norm, rescale_to_full_lock
from drivelog.label.config import Calibration, LabelConfig, Rule
from drivelog.label.heading import HeadingParams, HeadingTrace, heading_labels
from drivelog.label.options import (
    absorb_short_sections,
    count_changed,
    merge_turn_gaps,
    smooth_steering,
)
from drivelog.label.threshold_rule import label_frames


@dataclass(frozen=True, slots=True)
class RunSplit:
    """The sections of one run and what each step of the rule did.

    ``steering_norm`` is the steering the rule saw before smoothing (after calibration);
    ``max_abs_norm`` is how far the thresholded signal got (the smoothed steering with the
    paper's rule, the heading rate with the heading rule), so a run that never reaches the peak
    (``peak_threshold`` or ``heading_peak``) can say how far it was. ``heading`` is the heading
    rule's trace (None with the paper's rule).
    """

    sections: list[Section]
    labels: np.ndarray  # int8 per frame: 0 straight, -1 left, +1 right
    steering_norm: np.ndarray  # float64 per frame, calibrated, unsmoothed
    full_lock_norm: float | None  # the full lock the steering was rescaled by, else None
    max_abs_norm: float
    peak_reached: bool
    changed_by_smoothing: int
    changed_by_merging: int
    changed_by_min_length: int
    heading: HeadingTrace | None = None


def heading_params(config: LabelConfig) -> HeadingParams:
    """The heading rule's parameters of ``config``."""
    return HeadingParams(
        window_s=config.heading_window_s,
        edge_norm=config.heading_edge,
        peak_norm=config.heading_peak,
        turn_heading_s=config.turn_heading_s,
        gap_s=config.heading_gap_s,
        turn_threshold=config.turn_threshold,
        use_throttle=config.heading_throttle,
        end_frames=config.end_frames,
    )


def calibrate_steering(
    steering_norm: np.ndarray, config: LabelConfig, *, full_lock: float | None = None
) -> tuple[np.ndarray, float | None]:
    """The steering the rule sees and the full lock it was rescaled by (None: as recorded).

    ``calibrate=auto`` always rescales; the heading rule with ``calibrate=log`` rescales a weak
    course (full lock at least `MIN_FULL_LOCK_NORM` and below ``heading_weak_lock``). The full
    lock is ``full_lock`` when given (`label_drives` passes the course's), else the
    ``full_lock_percentile`` of this run's |steering|.
    """
    raw = np.asarray(steering_norm, dtype=np.float64)
    weak = config.rule is Rule.HEADING and config.heading_weak_lock > 0
    if config.calibrate is not Calibration.AUTO and not weak:
        return raw, None
    lock = full_lock_norm([raw], config.full_lock_percentile) if full_lock is None else full_lock
    if config.calibrate is Calibration.AUTO:
        return rescale_to_full_lock(raw, lock), lock
    if MIN_FULL_LOCK_NORM <= lock < config.heading_weak_lock:
        return rescale_to_full_lock(raw, lock), lock
    return raw, None


def split_run_report(
    steering_norm: np.ndarray,
    config: LabelConfig,
    *,
    full_lock: float | None = None,
    fps: float | None = None,
    throttle: np.ndarray | None = None,
    throttle_reference: float | None = None,
) -> RunSplit:
    """Apply the per-run rule and count the sections each option changed.

    With ``calibrate=auto`` (or a weak course under the heading rule) the full lock is
    ``full_lock`` when given (`label_drives` passes the course's), else this run's. The heading
    rule needs ``fps``; ``throttle`` (per frame) is its speed proxy, relative to
    ``throttle_reference`` (the course's typical throttle; default this run's). Raises
    `LabelError` on NaN steering, an array that is not one value per frame, or the heading rule
    without ``fps``.
    """
    raw = np.asarray(steering_norm, dtype=np.float64)
    thresholds = {"turn_threshold": config.turn_threshold, "peak_threshold": config.peak_threshold}
    label_frames(raw, **thresholds)  # rejects NaN and a wrong shape before anything else
    steering, lock = calibrate_steering(raw, config, full_lock=full_lock)
    heading = config.rule is Rule.HEADING
    params = heading_params(config)

    def apply(values: np.ndarray) -> tuple[np.ndarray, HeadingTrace | None]:
        if not heading:
            return label_frames(values, **thresholds), None
        return heading_labels(
            values, params, fps=fps, throttle=throttle, throttle_reference=throttle_reference
        )

    seen = smooth_steering(steering, config.smooth_frames)
    labels, trace = apply(seen)
    smoothed = sections_from_labels(labels)
    plain = sections_from_labels(apply(steering)[0]) if config.smooth_frames > 1 else smoothed
    labels = merge_turn_gaps(labels, config.merge_gap_frames)
    merged = sections_from_labels(labels)
    labels = absorb_short_sections(labels, config.min_section_frames)
    final = sections_from_labels(labels)
    if trace is not None:
        max_abs = float(np.abs(trace.rate_norm).max()) if seen.size else 0.0
        peak = config.heading_peak
    else:
        max_abs = float(np.abs(seen).max()) if seen.size else 0.0
        peak = config.peak_threshold
    return RunSplit(
        sections=final,
        labels=labels,
        steering_norm=steering,
        full_lock_norm=lock,
        max_abs_norm=max_abs,
        peak_reached=max_abs >= peak,
        changed_by_smoothing=count_changed(plain, smoothed),
        changed_by_merging=count_changed(smoothed, merged),
        changed_by_min_length=count_changed(merged, final),
        heading=trace,
    )


def split_run(
    steering_norm: np.ndarray,
    config: LabelConfig,
    *,
    fps: float | None = None,
    throttle: np.ndarray | None = None,
) -> list[Section]:
    """One run's steering (normalised, -100..+100, + right) to its sections under ``config``.

    The stable entry point for every stage: ``split_run(steering, course_label_config(
    dataset.info, course_id), fps=meta.fps, throttle=controls.throttle)``. ``fps`` (frames per
    second of the drive log) and ``throttle`` (per frame, the log's throttle, or None where it
    has none) are the time base and speed proxy of the heading rule (``rule=heading`` raises
    `LabelError` without ``fps``); the paper's rule ignores them. Course-level options
    (``align``, ``refine_ends``) need the other runs of a course and are applied by
    `label_drives` only; the full lock (``calibrate=auto``, a weak course under the heading
    rule) and the typical throttle here come from this one run.
    """
    return split_run_report(steering_norm, config, fps=fps, throttle=throttle).sections
