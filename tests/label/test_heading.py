"""The heading rule: pulsed and weak steering give the turns a human sees; the paper's does not."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drivelog.contracts.dataset import Direction
from drivelog.errors import LabelError
from drivelog.label import LabelConfig, Rule, split_run, split_run_report
from drivelog.label.consistency import sequence_of
from drivelog.label.heading import HeadingParams, heading_labels, speed_proxy, window_frames
from tests.label.pulses import LAP, correction_taps, pulse_density, smooth_profile

HEADING = LabelConfig(rule=Rule.HEADING)
PAPER = LabelConfig()
S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT


@pytest.mark.parametrize("fps", [15.0, 20.0, 30.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lap_driven_as_taps_gives_exactly_the_turns_of_the_smooth_lap(
    fps: float, seed: int
) -> None:
    smooth = smooth_profile(LAP, fps=fps)
    truth = split_run(smooth, PAPER)
    assert sequence_of(truth) == (S, L, S, R, S, L, S, R, S, R, S)  # the chicane crosses 0
    taps = pulse_density(smooth, seed=seed)
    assert set(np.unique(taps)) <= {-100.0, 0.0, 100.0}
    sections = split_run(taps, HEADING, fps=fps)
    assert sequence_of(sections) == sequence_of(truth)
    tolerance = round(0.3 * fps)  # the taps start and stop where the owed steering says
    for found, true in zip(sections, truth, strict=True):
        assert abs(found.start - true.start) <= tolerance, (found, true)
        assert abs(found.stop - true.stop) <= tolerance, (found, true)
    # the long sweep keeps a body before its end and buffer (docs/spec.md's 15 + 10 frames)
    sweep = max((s for s in sections if s.direction is R), key=lambda s: s.n_frames)
    assert sweep.n_frames > 2.5 * fps > 25 + 10
    # the paper's rule sees the taps as many turns
    assert len(split_run(taps, PAPER)) > len(truth) + 5


@pytest.mark.parametrize("fps", [15.0, 20.0, 30.0])
def test_lone_correction_taps_are_no_turn(fps: float) -> None:
    taps = correction_taps(round(40 * fps), fps=fps, seed=int(fps))
    assert np.count_nonzero(taps) > 0
    report = split_run_report(taps, HEADING, fps=fps)
    assert sequence_of(report.sections) == (S,)
    assert report.heading is not None
    # a tap whose heading rate reaches the turn threshold is looked at, and rejected
    assert all(c.turn is None for c in report.heading.candidates)
    assert all(c.heading_s <= 5 / fps + 1e-9 for c in report.heading.candidates)
    assert float(np.abs(report.heading.rate_norm).max()) <= 100 * 5 / round(fps) + 1e-9
    assert len(split_run(taps, PAPER)) > 10


def test_correction_taps_on_the_straights_of_a_tapped_lap_change_nothing() -> None:
    fps = 20.0
    smooth = smooth_profile(LAP, fps=fps)
    taps = pulse_density(smooth, seed=4)
    quiet = smooth == 0
    extra = correction_taps(taps.shape[0], fps=fps, seed=9, every_s=3.0)
    noisy = np.where(quiet & (taps == 0), extra, taps)
    assert sequence_of(split_run(noisy, HEADING, fps=fps)) == sequence_of(split_run(smooth, PAPER))


@pytest.mark.parametrize("fps", [20.0, 30.0])
def test_weak_steering_that_never_passes_035_gives_the_turns(fps: float) -> None:
    truth = sequence_of(split_run(smooth_profile(LAP, fps=fps), PAPER))
    weak = smooth_profile(LAP, fps=fps, peak=35.0)
    assert sequence_of(split_run(weak, PAPER)) == (S,)  # never reaches 90
    report = split_run_report(weak, HEADING, fps=fps)
    assert sequence_of(report.sections) == truth
    assert report.full_lock_norm == pytest.approx(35.0)  # self-calibrated to the car's lock
    tapped = pulse_density(smooth_profile(LAP, fps=fps), seed=2, level=35.0)
    assert np.abs(tapped).max() == 35.0
    assert sequence_of(split_run(tapped, HEADING, fps=fps)) == truth
    # without self-calibration the weak taps are too little heading for the thresholds
    off = LabelConfig(rule=Rule.HEADING, heading_weak_lock=0.0)
    assert split_run_report(weak, off, fps=fps).full_lock_norm is None


def test_the_rule_means_the_same_in_seconds_at_any_frame_rate() -> None:
    sequences = {
        fps: sequence_of(
            split_run(pulse_density(smooth_profile(LAP, fps=fps), seed=1), HEADING, fps=fps)
        )
        for fps in (10.0, 20.0, 30.0, 60.0)
    }
    assert len(set(sequences.values())) == 1
    assert window_frames(1.0, 20.0) == 20
    assert window_frames(1.0, 30.0) == 30
    assert window_frames(0.01, 20.0) == 1


def test_left_and_right_mirror() -> None:
    taps = pulse_density(smooth_profile(LAP, fps=20.0), seed=3)
    right = split_run(taps, HEADING, fps=20.0)
    left = split_run(-taps, HEADING, fps=20.0)
    assert [(s.start, s.stop) for s in right] == [(s.start, s.stop) for s in left]
    assert [s.direction.mirrored() for s in right] == [s.direction for s in left]


def test_no_throttle_while_stopped_means_no_heading_change() -> None:
    fps = 20.0
    smooth = smooth_profile(LAP, fps=fps)
    taps = pulse_density(smooth, seed=0)
    moving = np.full(taps.shape, 0.4)
    turns_at = split_run(taps, HEADING, fps=fps, throttle=moving)
    assert sequence_of(turns_at) == sequence_of(split_run(smooth, PAPER))
    # the car stands still through the long right sweep (steering the wheels on the spot)
    sweep = next(s for s in split_run(smooth, PAPER) if s.direction is R)
    stopped = moving.copy()
    stopped[sweep.start - 30 : sweep.stop + 30] = 0.0
    sections = split_run(taps, HEADING, fps=fps, throttle=stopped)
    assert sequence_of(sections).count(R) == sequence_of(turns_at).count(R) - 1
    # the throttle is a speed proxy only where asked
    plain = LabelConfig(rule=Rule.HEADING, heading_throttle=False)
    assert split_run(taps, plain, fps=fps, throttle=stopped) == split_run(taps, plain, fps=fps)


def test_speed_proxy_is_relative_to_the_typical_throttle() -> None:
    throttle = np.array([0.0, 0.2, 0.2, 0.4, 0.4, 2.0])
    speed = speed_proxy(throttle, frames=1)
    assert speed is not None
    assert speed.tolist() == pytest.approx([0.0, 0.5, 0.5, 1.0, 1.0, 2.0])
    assert speed_proxy(None, frames=5) is None
    assert speed_proxy(np.zeros(6), frames=5) is None  # a log without throttle
    assert speed_proxy(np.array([0.3, np.nan]), frames=1) is None
    # keyboard throttle in taps (0.5 half of the time): averaged over the window it is the
    # car's typical speed, not half of it
    taps = np.tile([0.5, 0.5, 0.0, 0.0], 25)
    tapped = speed_proxy(taps, frames=20)
    assert tapped is not None
    assert np.median(tapped) == pytest.approx(1.0, abs=0.05)


def test_the_heading_rule_needs_the_frame_rate() -> None:
    with pytest.raises(LabelError, match=r"needs the drive log's frame rate: pass fps="):
        split_run(np.zeros(10), HEADING)
    with pytest.raises(LabelError, match="positive frame rate"):
        split_run(np.zeros(10), HEADING, fps=0.0)
    with pytest.raises(LabelError, match="one throttle value per frame"):
        split_run(np.zeros(10), HEADING, fps=20.0, throttle=np.zeros(3))
    # the paper's rule ignores both
    assert split_run(np.zeros(10), PAPER, throttle=np.zeros(3)) == split_run(np.zeros(10), PAPER)


def test_thresholds_decide_a_single_held_turn() -> None:
    fps = 20.0
    steering = np.zeros(200)
    steering[80:90] = 100.0  # half a second at full lock: heading 0.5 full-lock seconds
    params = HeadingParams()
    labels, trace = heading_labels(steering, params, fps=fps)
    [candidate] = trace.candidates
    assert candidate.heading_s == pytest.approx(0.5)
    assert candidate.peak_norm == pytest.approx(50.0)
    assert candidate.turn == (80, 90)  # the turn sits where the steering does, not the window
    assert np.flatnonzero(labels).tolist() == list(range(80, 90))
    stricter = HeadingParams(turn_heading_s=0.6)
    assert not heading_labels(steering, stricter, fps=fps)[0].any()
    assert not heading_labels(steering, HeadingParams(peak_norm=60.0), fps=fps)[0].any()
    assert trace.heading_s[-1] == pytest.approx(0.5)


def test_a_correction_tap_between_two_turns_does_not_join_them() -> None:
    fps = 20.0
    lap = (("straight", 2.0), ("right", 1.0), ("straight", 2.0), ("right", 1.0), ("straight", 2.0))
    smooth = smooth_profile(lap, fps=fps)
    taps = pulse_density(smooth, seed=5)
    taps[round(3.9 * fps) : round(3.9 * fps) + 3] = 100.0  # 3 frames, a second from both
    assert sequence_of(split_run(taps, HEADING, fps=fps)) == (S, R, S, R, S)


def test_a_run_that_ends_a_few_frames_after_a_turn_ends_in_it() -> None:
    fps = 20.0
    steering = np.zeros(100)
    steering[40:96] = 100.0  # the recorder stops 4 frames (0.2 s) after the turn
    sections = split_run(steering, HEADING, fps=fps)
    assert [(s.direction, s.start, s.stop) for s in sections] == [(S, 0, 40), (R, 40, 100)]
    assert split_run(steering, PAPER)[-1].direction is S  # the paper's rule keeps 4 frames
    steering[40:85] = 100.0
    steering[85:] = 0.0  # 15 frames of straight after it are a section
    assert sequence_of(split_run(steering, HEADING, fps=fps)) == (S, R, S)


def test_a_trailing_straight_shorter_than_a_section_end_is_no_section() -> None:
    fps = 20.0
    steering = np.zeros(100)
    steering[12:88] = 100.0  # 12 straight frames at both ends: more than heading_gap_s (10)
    sections = split_run(steering, HEADING, fps=fps)
    # the start keeps docs/spec.md's first straight; the end's 12 frames have no body: the turn ends
    # it
    assert [(s.direction, s.start, s.stop) for s in sections] == [(S, 0, 12), (R, 12, 100)]
    end = dataclasses.replace(HEADING, end_frames=10)
    assert sequence_of(split_run(steering, end, fps=fps)) == (S, R, S)
    assert sequence_of(split_run(steering, PAPER)) == (S, R, S)  # docs/spec.md §2: maximal runs
