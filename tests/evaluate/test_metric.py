"""The one-shot metric (docs/spec.md §8) against cases computed by hand, and its properties.

Layout used by most cases: one section [0, 60) of 60 frames:
  E = [45, 60) (last 15), B = [30, 45) (the 15 before), body = [0, 30), n_j = 29.
  Body weights (n_j - i) for i = 0..29 are 29, 28, ..., 0; their sum is 29 * 30 / 2 = 435.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.contracts.dataset import Direction
from drivelog.contracts.sections import Section
from drivelog.errors import EvalError
from drivelog.evaluate.metric import MetricConfig, score_one_shot


def perfect(n: int, sections: list[tuple[int, int]], end: int = 15) -> np.ndarray:
    """0 everywhere, 1 on each section's last ``end`` frames."""
    p = np.zeros(n)
    for start, stop in sections:
        p[max(start, stop - end) : stop] = 1.0
    return p


def test_perfect_predictions_score_one() -> None:
    p = perfect(60, [(0, 60)])
    report = score_one_shot(p, [(0, 60)])
    (s,) = report.sections
    assert (s.buffer_start, s.end_start) == (30, 45)
    assert s.body_accuracy == 1.0
    assert s.end_accuracy == 1.0
    assert not s.failure
    assert s.trigger_success
    # the trigger completes on the 5th frame of E: 45 + 4
    assert s.first_trigger_frame == 49
    assert report.score == 1.0
    assert report.passed


def test_always_zero_scores_zero() -> None:
    # body accuracy 435/435 = 1, end accuracy 0/15 = 0, no trigger:
    # section score sqrt(1 * 0) = 0, score = 0 * 0.5^1 = 0
    report = score_one_shot(np.zeros(60), [(0, 60)])
    (s,) = report.sections
    assert s.body_accuracy == 1.0
    assert s.end_accuracy == 0.0
    assert not s.failure
    assert not s.trigger_success
    assert s.first_trigger_frame is None
    assert report.score == 0.0
    assert report.n_penalised == 1


def test_always_one_scores_zero_and_fails() -> None:
    # body accuracy 0/435 = 0; end accuracy 15/15 = 1; the body is one stretch of 30 positives
    # running on through B into E: an early trigger with 30 > 10 body frames -> failure.
    # section score sqrt(0 * 1) = 0; score = 0. The first trigger completes at frame 4.
    report = score_one_shot(np.ones(60), [(0, 60)])
    (s,) = report.sections
    assert s.body_accuracy == 0.0
    assert s.end_accuracy == 1.0
    assert s.failure
    assert s.trigger_success
    assert s.first_trigger_frame == 4
    assert report.score == 0.0


def test_always_one_with_a_ten_frame_body_is_an_early_trigger_not_a_failure() -> None:
    # [0, 40): E = [25, 40), B = [10, 25), body = [0, 10): the stretch of 1s has exactly 10 body
    # frames and runs on into E -> not a failure (needs > 10). Body accuracy 0/45 = 0 (weights
    # 9..0 sum to 45), so the score is sqrt(0 * 1) = 0 all the same.
    report = score_one_shot(np.ones(40), [(0, 40)])
    (s,) = report.sections
    assert not s.failure
    assert s.trigger_success
    assert s.body_accuracy == 0.0
    assert report.score == 0.0
    # 41 frames: 11 body frames -> failure
    assert score_one_shot(np.ones(41), [(0, 41)]).sections[0].failure


@pytest.mark.parametrize(
    ("first_positive", "failure", "body_accuracy", "score"),
    [
        # p = 1 from frame 20 on: body frames 20..29 (10 frames) wrong, weights 9..0 sum 45;
        # body accuracy (435 - 45) / 435 = 390/435; end 15/15; early trigger of 10 <= 10: pass.
        # score = sqrt(390/435 * 1) = 0.94686...
        (20, False, 390 / 435, math.sqrt(390 / 435)),
        # p = 1 from frame 19 on: 11 body frames wrong, weights 10..0 sum 55; body accuracy
        # 380/435; early trigger of 11 > 10: failure. score = sqrt(380/435) * 0.5 = 0.46732...
        (19, True, 380 / 435, math.sqrt(380 / 435) * 0.5),
    ],
)
def test_early_trigger_of_ten_versus_eleven_body_frames(
    first_positive: int, failure: bool, body_accuracy: float, score: float
) -> None:
    p = np.zeros(60)
    p[first_positive:] = 1.0
    report = score_one_shot(p, [(0, 60)])
    (s,) = report.sections
    assert s.failure is failure
    assert s.body_accuracy == pytest.approx(body_accuracy)
    assert s.end_accuracy == 1.0
    assert s.trigger_success
    assert s.first_trigger_frame == first_positive + 4
    assert report.score == pytest.approx(score)
    assert math.sqrt(390 / 435) == pytest.approx(0.946864, abs=1e-6)


@pytest.mark.parametrize(
    ("stop", "failure", "body_accuracy", "score"),
    [
        # false positives at body frames 5..9 (5 frames), weights 24+23+22+21+20 = 110:
        # body accuracy (435 - 110)/435 = 325/435; 5 is not > 5: no failure.
        # score = sqrt(325/435 * 1) = 0.86436...
        (10, False, 325 / 435, math.sqrt(325 / 435)),
        # 5..10 (6 frames): weights 110 + 19 = 129; 306/435; 6 > 5: failure.
        # score = sqrt(306/435) * 0.5 = 0.41936...
        (11, True, 306 / 435, math.sqrt(306 / 435) * 0.5),
    ],
)
def test_false_positive_stretch_of_five_versus_six(
    stop: int, failure: bool, body_accuracy: float, score: float
) -> None:
    p = perfect(60, [(0, 60)])
    p[5:stop] = 1.0
    report = score_one_shot(p, [(0, 60)])
    (s,) = report.sections
    assert s.failure is failure
    assert s.body_accuracy == pytest.approx(body_accuracy)
    assert s.trigger_success
    # both stretches hold 5 consecutive p > 0.5: the vehicle would switch at frame 9 already
    assert s.first_trigger_frame == 9
    assert report.score == pytest.approx(score)
    assert math.sqrt(325 / 435) == pytest.approx(0.864365, abs=1e-6)


def test_stretch_into_the_buffer_but_not_the_end_uses_the_five_frame_rule() -> None:
    # positives 24..35: 6 body frames (24..29) then 6 buffer frames, then 0 before E.
    # It does not run on into E, so 6 > 5 -> failure. Weights 5..0 sum 15: 420/435.
    # Trigger success: 30..35 (6 frames of B) already trigger, and so does E.
    p = perfect(60, [(0, 60)])
    p[24:36] = 1.0
    (s,) = score_one_shot(p, [(0, 60)]).sections
    assert s.failure
    assert s.trigger_success
    assert s.body_accuracy == pytest.approx(420 / 435)
    # 25..35: 5 body frames -> no failure
    p = perfect(60, [(0, 60)])
    p[25:36] = 1.0
    assert not score_one_shot(p, [(0, 60)]).sections[0].failure


def test_buffer_frames_are_neither_rewarded_nor_punished() -> None:
    # every B frame positive, separated from E by nothing: the body stays clean, so it is an
    # "early trigger" with 0 body frames; body accuracy 1, end accuracy 1, score 1.
    p = perfect(60, [(0, 60)])
    p[30:45] = 1.0
    report = score_one_shot(p, [(0, 60)])
    assert report.score == 1.0
    assert report.sections[0].first_trigger_frame == 34


def test_empty_body_has_body_accuracy_one() -> None:
    # [0, 25): E = [10, 25), B = [0, 10), body empty -> denominator 0 -> body accuracy 1.
    p = np.ones(25)
    (s,) = score_one_shot(p, [(0, 25)]).sections
    assert (s.buffer_start, s.end_start) == (0, 10)
    assert s.body_accuracy == 1.0
    assert not s.failure
    # one body frame [0, 31): its weight n_j - i = 0 - 0 = 0 -> denominator 0 -> 1 as well
    (s,) = score_one_shot(np.ones(31), [(0, 31)]).sections
    assert (s.start, s.buffer_start) == (0, 1)
    assert s.body_accuracy == 1.0


def test_section_shorter_than_thirty_frames() -> None:
    # [0, 20): E = [5, 20), B = [0, 5), no body. p = 1 on 10..19 only:
    # end accuracy 10/15; trigger 10..14 -> success at frame 14; score sqrt(1 * 2/3) = 0.81650
    p = np.zeros(20)
    p[10:] = 1.0
    report = score_one_shot(p, [(0, 20)])
    (s,) = report.sections
    assert (s.buffer_start, s.end_start) == (0, 5)
    assert s.end_accuracy == pytest.approx(10 / 15)
    assert s.trigger_success
    assert s.first_trigger_frame == 14
    assert report.score == pytest.approx(math.sqrt(2 / 3))


def test_section_shorter_than_a_trigger_cannot_pass() -> None:
    # [0, 4): E = the 4 frames, all 1: end accuracy 1, but 4 < 5 consecutive -> no trigger;
    # score = sqrt(1 * 1) * 0.5 = 0.5 (the one case where 0.5 does not mean "all passed")
    report = score_one_shot(np.ones(4), [(0, 4)])
    assert report.sections[0].end_accuracy == 1.0
    assert not report.sections[0].trigger_success
    assert report.score == 0.5
    assert not report.passed


def test_nan_frames_are_left_out_of_every_sum() -> None:
    # frames 0..8 have no history (NaN). [0, 60): the scored body frames are 9..29 with weights
    # 20..0, sum 210. A false positive at frame 9 alone (weight 20): (210 - 20)/210 = 19/21.
    p = perfect(60, [(0, 60)])
    p[:9] = np.nan
    p[9] = 0.9
    (s,) = score_one_shot(p, [(0, 60)]).sections
    assert s.body_accuracy == pytest.approx(190 / 210)
    # had frames 0..8 been scored correct, the sum would be 435 and the accuracy (435-20)/435
    assert s.body_accuracy != pytest.approx(415 / 435)
    assert not s.failure


def test_nan_in_the_end_counts_out_of_its_size_and_breaks_a_trigger() -> None:
    # [0, 20): E = [5, 20). NaN on 0..8, 1 on 9..19: end accuracy = 11 scored, 11 above -> 1.
    p = np.ones(20)
    p[:9] = np.nan
    (s,) = score_one_shot(p, [(0, 20)]).sections
    assert s.end_accuracy == 1.0
    assert s.trigger_success
    assert s.first_trigger_frame == 13
    # an end with no scored frame at all has end accuracy 0
    (s,) = score_one_shot(np.full(8, np.nan), [(0, 8)]).sections
    assert s.end_accuracy == 0.0
    assert not s.trigger_success
    # NaN inside a run of positives breaks it: 4 + NaN + 4 is no trigger
    p = np.zeros(15)
    p[5:9] = 1.0
    p[9] = np.nan
    p[10:14] = 1.0
    assert not score_one_shot(p, [(0, 15)]).sections[0].trigger_success


def test_exactly_threshold_is_wrong_everywhere() -> None:
    # p = 0.5: not < 0.5 in the body (a false positive), not > 0.5 in the end
    p = np.full(60, 0.5)
    (s,) = score_one_shot(p, [(0, 60)]).sections
    assert s.body_accuracy == 0.0
    assert s.end_accuracy == 0.0
    assert s.failure
    assert not s.trigger_success


def test_three_sections_by_hand() -> None:
    # sections [0, 40), [40, 70), [70, 100):
    #  s0: E = [25, 40), B = [10, 25), body [0, 10), weights 9..0 sum 45; perfect except p = 0
    #      on 35..39 -> end accuracy 10/15; trigger on 25..34: success. score0 = sqrt(2/3).
    #  s1: E = [55, 70), B = [40, 55), no body; p = 1 on 55..57 and 60..69 only -> end 13/15,
    #      trigger 60..64 (completes at 64). score1 = sqrt(13/15).
    #  s2: E = [85, 100), B = [70, 85), no body; perfect -> 1.
    #  score = (sqrt(2/3) * sqrt(13/15) * 1) ** (1/3) = (26/45) ** (1/6) = 0.91263...
    p = perfect(100, [(0, 40), (40, 70), (70, 100)])
    p[35:40] = 0.0
    p[58:60] = 0.0
    report = score_one_shot(p, [(0, 40), (40, 70), (70, 100)])
    s0, s1, s2 = report.sections
    assert s0.end_accuracy == pytest.approx(10 / 15)
    assert s1.end_accuracy == pytest.approx(13 / 15)
    assert s1.first_trigger_frame == 64
    assert s2.section_score == 1.0
    assert report.passed
    assert report.score == pytest.approx((26 / 45) ** (1 / 6))
    assert pytest.approx(0.912627, abs=1e-6) == (26 / 45) ** (1 / 6)


def test_penalty_per_failed_section() -> None:
    # two perfect sections of 60, the second also has a 6-frame false positive at 65..70
    # (relative 5..10, the 5-vs-6 case above): scores 1 and sqrt(306/435);
    # score = (1 * sqrt(306/435)) ** (1/2) * 0.5 = (306/435) ** 0.25 * 0.5 = 0.45792...
    p = perfect(120, [(0, 60), (60, 120)])
    p[65:71] = 1.0
    report = score_one_shot(p, [(0, 60), (60, 120)])
    assert report.n_penalised == 1
    assert report.score == pytest.approx((306 / 435) ** 0.25 * 0.5)


def test_accepts_section_objects_and_a_custom_config() -> None:
    p = perfect(60, [(0, 30), (30, 60)], end=10)
    sections = [Section(Direction.STRAIGHT, 0, 30), Section(Direction.LEFT, 30, 60)]
    config = MetricConfig(end_frames=10, buffer_frames=5)
    report = score_one_shot(p, sections, config=config)
    assert report.score == 1.0
    assert report.sections[1].end_start == 50
    assert report.sections[1].buffer_start == 45
    assert report.to_dict()["config"]["end_frames"] == 10
    assert report.to_dict()["sections"][0]["passed"] is True


def test_errors_name_the_problem() -> None:
    with pytest.raises(EvalError, match="no sections"):
        score_one_shot(np.zeros(10), [])
    with pytest.raises(EvalError, match=r"section 0 \[0, 11\) is empty or outside the 10"):
        score_one_shot(np.zeros(10), [(0, 11)])
    with pytest.raises(EvalError, match="overlaps or precedes section 0"):
        score_one_shot(np.zeros(10), [(0, 6), (5, 10)])
    with pytest.raises(EvalError, match=r"prediction 3.0 at frame 3 is not a probability.*logits"):
        score_one_shot(np.array([0.0, 0.1, 0.2, 3.0]), [(0, 4)])
    with pytest.raises(EvalError, match="one value per frame"):
        score_one_shot(np.zeros((2, 5)), [(0, 2)])
    with pytest.raises(EvalError, match="threshold must lie in"):
        MetricConfig(threshold=1.0)
    with pytest.raises(EvalError, match="frame counts"):
        MetricConfig(trigger_frames=0)


# ---- properties ---------------------------------------------------------------------------

lengths = st.lists(st.integers(1, 80), min_size=1, max_size=6)
probability = st.one_of(st.floats(0.0, 1.0), st.just(np.nan), st.sampled_from([0.0, 0.5, 1.0]))


def bounds(section_lengths: list[int]) -> list[tuple[int, int]]:
    edges = np.concatenate(([0], np.cumsum(section_lengths)))
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges)]


@st.composite
def runs(draw: st.DrawFn) -> tuple[np.ndarray, list[tuple[int, int]]]:
    ranges = bounds(draw(lengths))
    n = ranges[-1][1]
    p = np.array(draw(st.lists(probability, min_size=n, max_size=n)))
    return p, ranges


@settings(max_examples=200, deadline=None)
@given(runs())
def test_score_lies_in_unit_interval_and_above_half_means_all_passed(
    run: tuple[np.ndarray, list[tuple[int, int]]],
) -> None:
    p, ranges = run
    report = score_one_shot(p, ranges)
    assert 0.0 <= report.score <= 1.0
    assert report.score <= 0.5**report.n_penalised
    if report.score > 0.5:
        assert report.passed
    for s in report.sections:
        assert 0.0 <= s.body_accuracy <= 1.0
        assert 0.0 <= s.end_accuracy <= 1.0
        if s.first_trigger_frame is not None:
            assert s.start + 4 <= s.first_trigger_frame < s.stop


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(5, 80), min_size=1, max_size=6), st.booleans())
def test_perfect_predictions_always_score_one(section_lengths: list[int], history: bool) -> None:
    ranges = bounds(section_lengths)
    p = perfect(ranges[-1][1], ranges)
    if history and ranges[0][1] - ranges[0][0] >= 24:
        p[:9] = np.nan  # no history: the first section's end still lies after frame 8
    assert score_one_shot(p, ranges).score == 1.0


@settings(max_examples=100, deadline=None)
@given(runs(), st.data())
def test_a_section_depends_only_on_its_own_frames(
    run: tuple[np.ndarray, list[tuple[int, int]]], data: st.DataObject
) -> None:
    p, ranges = run
    j = data.draw(st.integers(0, len(ranges) - 1))
    start, stop = ranges[j]
    other = p.copy()
    outside = np.ones(p.shape[0], bool)
    outside[start:stop] = False
    other[outside] = data.draw(st.floats(0.0, 1.0))
    assert score_one_shot(p, ranges).sections[j] == score_one_shot(other, ranges).sections[j]


@settings(max_examples=100, deadline=None)
@given(runs(), st.integers(0, 30))
def test_leading_unscored_frames_outside_the_sections_change_nothing(
    run: tuple[np.ndarray, list[tuple[int, int]]], shift: int
) -> None:
    p, ranges = run
    shifted = np.concatenate((np.full(shift, np.nan), p))
    moved = [(a + shift, b + shift) for a, b in ranges]
    before, after = score_one_shot(p, ranges), score_one_shot(shifted, moved)
    assert after.score == before.score
    assert [s.body_accuracy for s in after.sections] == [s.body_accuracy for s in before.sections]


@settings(max_examples=100, deadline=None)
@given(runs())
def test_clearing_body_false_positives_never_hurts(
    run: tuple[np.ndarray, list[tuple[int, int]]],
) -> None:
    p, ranges = run
    report = score_one_shot(p, ranges)
    cleaned = p.copy()
    for s in report.sections:
        cleaned[s.start : s.buffer_start] = np.where(
            np.isnan(cleaned[s.start : s.buffer_start]), np.nan, 0.0
        )
    better = score_one_shot(cleaned, ranges)
    for a, b in zip(report.sections, better.sections, strict=True):
        assert b.body_accuracy == 1.0
        assert b.body_accuracy >= a.body_accuracy
        assert not b.failure
    assert better.score >= report.score
