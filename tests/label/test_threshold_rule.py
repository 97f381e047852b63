"""docs/spec.md §2's splitter: worked examples written out by hand, and properties."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from drivelog.contracts.dataset import Direction
from drivelog.contracts.sections import Section
from drivelog.errors import LabelError
from drivelog.label.threshold_rule import label_frames, split_sections

S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT


def test_a_turn_is_the_run_beyond_25_that_peaks_at_90() -> None:
    #        0  1   2   3   4   5  6
    steer = [0, 10, 30, 95, 30, 10, 0]
    assert split_sections(steer) == [Section(S, 0, 2), Section(R, 2, 5), Section(S, 5, 7)]


def test_a_run_beyond_25_that_never_reaches_90_stays_straight() -> None:
    assert split_sections([0, 50, 89.9, 50, 0]) == [Section(S, 0, 5)]
    assert split_sections([0, -50, -89.9, -50, 0]) == [Section(S, 0, 5)]


def test_thresholds_are_strict_for_the_turn_and_inclusive_for_the_peak() -> None:
    # 25 itself is not beyond 25, so the run is the single frame at 90; 90 reaches the peak.
    assert split_sections([0, 25, 90, 25, 0]) == [
        Section(S, 0, 2),
        Section(R, 2, 3),
        Section(S, 3, 5),
    ]
    assert split_sections([0, -26, -90, -26, 0]) == [
        Section(S, 0, 1),
        Section(L, 1, 4),
        Section(S, 4, 5),
    ]


def test_left_then_right_without_a_straight_frame_gives_two_sections() -> None:
    assert split_sections([95, 95, -95, -95]) == [Section(R, 0, 2), Section(L, 2, 4)]


def test_two_runs_of_one_side_split_by_a_dip_are_judged_separately() -> None:
    # frames 1-2 peak at 95 (a turn); frames 4-5 peak at 60 (straight); frame 3 is at 20.
    steer = [0, 40, 95, 20, 60, 40, 0]
    assert split_sections(steer) == [Section(S, 0, 1), Section(R, 1, 3), Section(S, 3, 7)]


def test_section_end_and_buffer_by_hand() -> None:
    section = Section(S, 100, 140)  # 40 frames
    assert section.end_start(15) == 125  # the last 15 frames: 125..139
    assert section.buffer_start(15, 10) == 115  # the 10 before: 115..124; body 100..114
    short = Section(L, 0, 20)
    assert short.end_start(15) == 5
    assert short.buffer_start(15, 10) == 0  # the buffer is cut at the section start
    tiny = Section(R, 7, 17)  # shorter than its end
    assert tiny.end_start(15) == 7
    assert tiny.buffer_start(15, 10) == 7


def test_constant_steering_is_one_section() -> None:
    assert split_sections(np.zeros(30)) == [Section(S, 0, 30)]
    assert split_sections(np.full(30, 100.0)) == [Section(R, 0, 30)]
    assert split_sections(np.full(30, -60.0)) == [Section(S, 0, 30)]


def test_empty_steering_has_no_sections() -> None:
    assert split_sections([]) == []


def test_nan_steering_names_the_frame() -> None:
    with pytest.raises(LabelError, match=r"NaN at frame 3 \(2 frames\)"):
        split_sections([0, 0, 0, np.nan, np.nan])


def test_steering_must_be_one_value_per_frame() -> None:
    with pytest.raises(LabelError, match="one value per frame"):
        split_sections(np.zeros((4, 2)))


def test_thresholds_must_be_ordered() -> None:
    with pytest.raises(LabelError, match="0 < turn"):
        label_frames([0.0], turn_threshold=90, peak_threshold=25)


steering_arrays = arrays(
    np.float64,
    st.integers(1, 300),
    elements=st.floats(-100, 100, allow_nan=False),
)


@settings(max_examples=150, deadline=None)
@given(steering_arrays)
def test_sections_are_contiguous_and_cover_every_frame(steering: np.ndarray) -> None:
    sections = split_sections(steering)
    assert sections[0].start == 0
    assert sections[-1].stop == len(steering)
    for a, b in itertools.pairwise(sections):
        assert a.stop == b.start
        assert a.direction != b.direction
    assert all(s.n_frames > 0 for s in sections)


@settings(max_examples=150, deadline=None)
@given(steering_arrays)
def test_no_turn_without_a_peak_beyond_90(steering: np.ndarray) -> None:
    for s in split_sections(steering):
        part = steering[s.start : s.stop]
        if s.direction == R:
            assert part.max() >= 90
            assert (part > 25).all()
        elif s.direction == L:
            assert part.min() <= -90
            assert (part < -25).all()


@settings(max_examples=150, deadline=None)
@given(steering_arrays)
def test_negating_steering_swaps_left_and_right_and_nothing_else(steering: np.ndarray) -> None:
    plain = split_sections(steering)
    mirrored = split_sections(-steering)
    assert mirrored == [Section(s.direction.mirrored(), s.start, s.stop) for s in plain]
