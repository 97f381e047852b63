"""`LabelConfig`: docs/spec.md §2's defaults, validation, and a strict round trip through JSON."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.errors import LabelError
from drivelog.label import Calibration, LabelConfig, Rule


def test_defaults_are_the_papers_rule() -> None:
    config = LabelConfig()
    assert (config.turn_threshold, config.peak_threshold) == (25.0, 90.0)
    assert (config.end_frames, config.buffer_frames) == (15, 10)
    assert config.calibrate is Calibration.LOG
    assert config.rule is Rule.PAPER
    assert config.options_on == ()
    assert LabelConfig(rule=Rule.HEADING).options_on == ("rule",)
    assert LabelConfig(smooth_frames=3, align=True).options_on == ("smooth_frames", "align")


configs = st.builds(
    LabelConfig,
    turn_threshold=st.floats(1, 50),
    peak_threshold=st.floats(51, 100),
    end_frames=st.integers(1, 40),
    buffer_frames=st.integers(0, 40),
    calibrate=st.sampled_from(list(Calibration)),
    full_lock_percentile=st.floats(50, 100),
    smooth_frames=st.integers(0, 30),
    merge_gap_frames=st.integers(0, 30),
    min_section_frames=st.integers(0, 30),
    align=st.booleans(),
    align_max_frames=st.integers(0, 100),
    refine_ends=st.booleans(),
    refine_window_frames=st.integers(0, 30),
    refine_height=st.integers(1, 47),
    refine_width=st.integers(1, 84),
    rule=st.sampled_from(list(Rule)),
    heading_window_s=st.floats(0.05, 5),
    heading_edge=st.floats(1, 30),
    heading_peak=st.floats(31, 100),
    turn_heading_s=st.floats(0, 5),
    heading_gap_s=st.floats(0, 5),
    heading_weak_lock=st.floats(0, 100),
    heading_throttle=st.booleans(),
)


@settings(max_examples=100, deadline=None)
@given(configs)
def test_parameters_round_trip_through_json(config: LabelConfig) -> None:
    data = json.loads(json.dumps(config.to_dict()))
    assert LabelConfig.from_dict(data) == config


def test_missing_keys_take_their_defaults() -> None:
    assert LabelConfig.from_dict({"smooth_frames": 5}) == LabelConfig(smooth_frames=5)


def test_unknown_keys_are_rejected() -> None:
    with pytest.raises(LabelError, match=r"unknown key.*smoothing"):
        LabelConfig.from_dict({"smoothing": 5})


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"end_frames": 15.0}, "end_frames = 15.0 should be int"),
        ({"align": 1}, "align = 1 should be bool"),
        ({"turn_threshold": "25"}, "turn_threshold = '25' should be float"),
        ({"turn_threshold": True}, "should be float"),
        ({"calibrate": "percentile"}, "calibrate must be one of log, auto"),
        ({"calibrate": 1}, "calibrate = 1 should be Calibration"),
        ({"peak_threshold": float("nan")}, "should be float"),
        ({"rule": "pulsed"}, "rule must be one of paper, heading"),
        ({"heading_throttle": "yes"}, "heading_throttle = 'yes' should be bool"),
    ],
)
def test_wrongly_typed_values_are_rejected(data: dict[str, object], match: str) -> None:
    with pytest.raises(LabelError, match=match):
        LabelConfig.from_dict(data)


def test_from_dict_needs_a_mapping() -> None:
    with pytest.raises(LabelError, match="must be a mapping"):
        LabelConfig.from_dict([1, 2])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"turn_threshold": 95.0}, "0 < turn_threshold"),
        ({"peak_threshold": 120.0}, "<= 100"),
        ({"end_frames": 0}, "end_frames must be at least 1"),
        ({"buffer_frames": -1}, "buffer_frames must be >= 0"),
        ({"full_lock_percentile": 10.0}, "full_lock_percentile must lie in"),
        ({"refine_height": 94, "refine_width": 168}, "at most 47x84"),
        ({"heading_edge": 40.0}, r"0 < heading_edge \(40.0\) < heading_peak \(35.0\)"),
        ({"heading_window_s": 0.0}, "heading_window_s must be > 0 seconds"),
        ({"turn_heading_s": -1.0}, "turn_heading_s must be >= 0"),
        ({"heading_weak_lock": 101.0}, r"heading_weak_lock must lie in \[0, 100\]"),
    ],
)
def test_invalid_values_are_rejected_with_every_problem_named(
    kwargs: dict[str, object], match: str
) -> None:
    with pytest.raises(LabelError, match=match):
        LabelConfig(**kwargs)  # type: ignore[arg-type]


def test_calibrate_accepts_its_name() -> None:
    assert LabelConfig(calibrate="auto").calibrate is Calibration.AUTO  # type: ignore[arg-type]


def test_rule_accepts_its_name() -> None:
    assert LabelConfig(rule="heading").rule is Rule.HEADING  # type: ignore[arg-type]
    assert LabelConfig.from_dict({"rule": "heading"}) == LabelConfig(rule=Rule.HEADING)
