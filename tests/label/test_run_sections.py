"""`split_run`: the per-run rule with its options (smoothing, merging, minimum length, auto)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from drivelog.contracts.dataset import Direction
from drivelog.contracts.sections import labels_from_sections, sections_from_labels
from drivelog.errors import LabelError
from drivelog.label import (
    Calibration,
    LabelConfig,
    Section,
    split_run,
    split_run_report,
    split_sections,
)
from drivelog.label.calibration import full_lock_norm, rescale_to_full_lock
from drivelog.label.options import absorb_short_sections, merge_turn_gaps, smooth_steering
from tests.factories import steering_profile

S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT


def _steer(*parts: tuple[float, int]) -> np.ndarray:
    return np.concatenate([np.full(n, v, dtype=float) for v, n in parts])


def test_default_config_is_exactly_spec_section_2() -> None:
    steering = steering_profile([("straight", 30), ("left", 20), ("straight", 30)])
    assert split_run(steering, LabelConfig()) == split_sections(steering)
    report = split_run_report(steering, LabelConfig())
    assert report.full_lock_norm is None
    assert report.peak_reached
    assert (report.changed_by_smoothing, report.changed_by_merging) == (0, 0)


def test_smoothing_removes_a_one_frame_spike() -> None:
    steering = _steer((0, 20), (100, 1), (0, 20))
    assert [s.direction for s in split_run(steering, LabelConfig())] == [S, R, S]
    report = split_run_report(steering, LabelConfig(smooth_frames=5))
    # 100/5 = 20 < 25: no frame is turning any more
    assert report.sections == [Section(S, 0, 41)]
    assert report.changed_by_smoothing == 3


def test_smoothing_is_a_centred_moving_average_with_shrinking_edges() -> None:
    out = smooth_steering(np.array([0.0, 0, 9, 0, 0]), 3)
    np.testing.assert_allclose(out, [0, 3, 3, 3, 0])
    np.testing.assert_allclose(smooth_steering(np.array([6.0, 0, 0]), 3), [3, 2, 0])
    np.testing.assert_allclose(smooth_steering(np.array([1.0, 2.0]), 1), [1, 2])


def test_merging_joins_turns_of_one_direction_across_a_short_gap() -> None:
    steering = _steer((0, 10), (95, 10), (0, 3), (95, 10), (0, 10))
    assert [s.direction for s in split_run(steering, LabelConfig())] == [S, R, S, R, S]
    report = split_run_report(steering, LabelConfig(merge_gap_frames=4))
    assert report.sections == [Section(S, 0, 10), Section(R, 10, 33), Section(S, 33, 43)]
    assert report.changed_by_merging == 3
    # a gap of 3 is not shorter than 3
    assert len(split_run(steering, LabelConfig(merge_gap_frames=3))) == 5


def test_merging_never_joins_opposite_turns() -> None:
    labels = labels_from_sections([Section(R, 0, 5), Section(S, 5, 7), Section(L, 7, 12)], 12)
    np.testing.assert_array_equal(merge_turn_gaps(labels, 10), labels)


def test_minimum_length_drops_a_short_turn() -> None:
    steering = _steer((0, 30), (95, 4), (0, 30))
    report = split_run_report(steering, LabelConfig(min_section_frames=5))
    assert report.sections == [Section(S, 0, 64)]
    assert report.changed_by_min_length == 3


def test_minimum_length_splits_a_short_straight_between_opposite_turns() -> None:
    labels = labels_from_sections(
        [Section(S, 0, 20), Section(L, 20, 40), Section(S, 40, 45), Section(R, 45, 60)], 60
    )
    out = absorb_short_sections(labels, 10)
    assert sections_from_labels(out) == [Section(S, 0, 20), Section(L, 20, 42), Section(R, 42, 60)]


def test_minimum_length_keeps_straights_at_the_run_edges() -> None:
    labels = labels_from_sections([Section(S, 0, 3), Section(L, 3, 40), Section(S, 40, 42)], 42)
    np.testing.assert_array_equal(absorb_short_sections(labels, 10), labels)


def test_a_car_that_never_reaches_full_lock_says_how_far_it_got() -> None:
    steering = 0.4 * steering_profile([("straight", 30), ("right", 20), ("straight", 30)])
    report = split_run_report(steering, LabelConfig())
    assert [s.direction for s in report.sections] == [S]
    assert not report.peak_reached
    assert report.max_abs_norm == pytest.approx(40.0, abs=0.1)
    auto = split_run_report(steering, LabelConfig(calibrate=Calibration.AUTO))
    assert [s.direction for s in auto.sections] == [S, R, S]
    assert auto.full_lock_norm == pytest.approx(np.percentile(np.abs(steering), 99))
    assert auto.steering_norm.max() == 100.0


def test_auto_calibration_with_the_course_full_lock() -> None:
    steering = _steer((0, 10), (30, 10), (0, 10))
    report = split_run_report(steering, LabelConfig(calibrate=Calibration.AUTO), full_lock=32.0)
    np.testing.assert_allclose(report.steering_norm[10:20], 30 * 100 / 32)
    assert [s.direction for s in report.sections] == [S, R, S]


def test_full_lock_is_a_percentile_of_absolute_steering_over_runs() -> None:
    runs = [np.array([0.0, -40.0, np.nan]), np.array([10.0, 20.0])]
    assert full_lock_norm(runs, 100.0) == 40.0
    assert full_lock_norm(runs, 50.0) == 15.0
    assert full_lock_norm([], 99.0) == 0.0
    flat = np.array([0.0, 1.0, -2.0])
    np.testing.assert_array_equal(rescale_to_full_lock(flat, 2.0), flat)  # below 5: unchanged


def test_empty_steering_has_no_sections() -> None:
    assert split_run(np.zeros(0), LabelConfig(smooth_frames=5, min_section_frames=3)) == []


def test_nan_steering_is_an_error() -> None:
    with pytest.raises(LabelError, match="NaN at frame 1"):
        split_run(np.array([0.0, np.nan]), LabelConfig(smooth_frames=3))


options = st.builds(
    LabelConfig,
    smooth_frames=st.integers(0, 9),
    merge_gap_frames=st.integers(0, 20),
    min_section_frames=st.integers(0, 20),
    calibrate=st.sampled_from(["log", "auto"]),
)
steering_arrays = arrays(
    np.float64, st.integers(1, 200), elements=st.floats(-100, 100, allow_nan=False)
)


@settings(max_examples=120, deadline=None)
@given(steering_arrays, options)
def test_with_any_options_sections_cover_every_frame(
    steering: np.ndarray, config: LabelConfig
) -> None:
    sections = split_run(steering, config)
    assert sections[0].start == 0
    assert sections[-1].stop == len(steering)
    for a, b in itertools.pairwise(sections):
        assert a.stop == b.start
        assert a.direction != b.direction


@settings(max_examples=120, deadline=None)
@given(steering_arrays, options)
def test_with_any_options_a_turn_holds_a_peak(steering: np.ndarray, config: LabelConfig) -> None:
    report = split_run_report(steering, config)
    seen = smooth_steering(report.steering_norm, config.smooth_frames)
    for s in report.sections:
        part = seen[s.start : s.stop]
        if s.direction == R:
            assert part.max() >= config.peak_threshold
        elif s.direction == L:
            assert part.min() <= -config.peak_threshold


@settings(max_examples=120, deadline=None)
@given(steering_arrays, options)
def test_with_any_options_negating_swaps_left_and_right(
    steering: np.ndarray, config: LabelConfig
) -> None:
    plain = split_run_report(steering, config)
    mirrored = split_run_report(-steering, config)
    assert mirrored.sections == [
        Section(s.direction.mirrored(), s.start, s.stop) for s in plain.sections
    ]
    assert (
        mirrored.changed_by_smoothing,
        mirrored.changed_by_merging,
        mirrored.changed_by_min_length,
    ) == (plain.changed_by_smoothing, plain.changed_by_merging, plain.changed_by_min_length)
