"""One run's plan: ground truth equals docs/spec.md §2's labeller, human-like steering, PWM,
drops."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.label.threshold_rule import split_sections
from drivelog.simulate import WORLDS, Perturbations, SimConfig, Variation, plan_courses, plan_run
from drivelog.simulate.drive import KAPPA_MAX, PWM
from drivelog.simulate.layout import CELL_M, carve
from drivelog.simulate.path import DS_M, Bump, integrate, straight_profile, turn_profile
from drivelog.simulate.worlds import build_world, world_layout


def _sections(steering: np.ndarray) -> list[tuple[str, int, int]]:
    return [(str(s.direction), s.start, s.stop) for s in split_sections(steering)]


def _plans(config: SimConfig) -> list[object]:
    layout = world_layout(config.world)
    return [
        plan_run(layout, course, r, config)
        for course in plan_courses(config)
        for r in config.run_indexes()
    ]


@settings(max_examples=30, deadline=None)
@given(
    world=st.sampled_from(list(WORLDS)),
    seed=st.integers(0, 100_000),
    scale=st.sampled_from([0.0, 0.5, 1.0, 1.5]),
    speed_scale=st.sampled_from([0.7, 1.0, 1.3]),
)
def test_ground_truth_is_what_the_labeller_finds(
    world: str, seed: int, scale: float, speed_scale: float
) -> None:
    config = SimConfig(
        world=world,
        courses=1,
        runs=2,
        seed=seed,
        sections=(4, 9),
        variation=Variation().scaled(scale),
        perturb=Perturbations(speed_scale=speed_scale),
    )
    for plan in _plans(config):
        truth = [(s.direction, s.start, s.stop) for s in plan.ground_truth]  # type: ignore[attr-defined]
        assert truth == _sections(plan.steering_clean)  # type: ignore[attr-defined]
        assert truth == _sections(plan.steering_norm)  # type: ignore[attr-defined]


def test_sections_follow_the_course_and_have_the_default_lengths() -> None:
    config = SimConfig(courses=4, runs=3, seed=2)
    straight, turn = [], []
    for plan, course in zip(
        _plans(config), [c for c in plan_courses(config) for _ in range(3)], strict=True
    ):
        assert tuple(s.direction for s in plan.ground_truth) == course.directions  # type: ignore[attr-defined]
        for s in plan.ground_truth:  # type: ignore[attr-defined]
            (straight if s.direction == "straight" else turn).append(s.stop - s.start)
    assert 40 <= np.median(straight) <= 120
    assert (
        np.mean(np.array(straight) > 35) > 0.9
    )  # docs/spec.md §5 negatives exist for most straights
    assert min(turn) >= 20
    assert max(turn) <= 50
    assert 24 <= np.median(turn) <= 40


def test_steering_crosses_full_lock_in_turns_and_never_on_straights() -> None:
    config = SimConfig(courses=4, runs=3, seed=9)
    corrections = 0
    for plan in _plans(config):
        clean = plan.steering_clean  # type: ignore[attr-defined]
        for s in plan.ground_truth:  # type: ignore[attr-defined]
            part = np.abs(clean[s.start : s.stop])
            if s.direction == "straight":
                assert part.max() < 90
                corrections += int(part.max() > 25)
            else:
                assert (part >= 90).sum() >= 5  # a stretch at (nearly) full lock
    assert corrections >= 10  # small corrections beyond +-25 happen on straights


def test_recorded_steering_is_integer_pwm_that_normalises_to_the_norm_column() -> None:
    plan = _plans(SimConfig(courses=1, runs=1, seed=4))[0]
    raw = plan.steering_raw  # type: ignore[attr-defined]
    assert np.array_equal(raw, np.round(raw))
    assert raw.min() >= PWM.raw_left
    assert raw.max() <= PWM.raw_right
    assert np.allclose(PWM.normalise(raw), plan.steering_norm)  # type: ignore[attr-defined]
    noise = plan.steering_norm - plan.steering_clean  # type: ignore[attr-defined]
    assert 0.5 < np.std(noise) < 4.0  # jitter is there, and small


def test_runs_of_a_course_differ_and_are_reproducible() -> None:
    config = SimConfig(courses=1, runs=3, seed=1)
    a, b, c = _plans(config)
    again = _plans(config)[0]
    assert np.array_equal(a.x_m, again.x_m)
    assert a.ground_truth == again.ground_truth
    lengths = {p.n_frames for p in (a, b, c)}  # type: ignore[attr-defined]
    assert len(lengths) == 3
    assert a.variation != b.variation  # type: ignore[attr-defined]


def test_no_variation_gives_the_same_path_up_to_noise() -> None:
    config = SimConfig(courses=1, runs=2, seed=1, variation=Variation().scaled(0.0))
    a, b = _plans(config)
    assert a.ground_truth == b.ground_truth  # type: ignore[attr-defined]
    assert np.allclose(a.x_m, b.x_m, atol=0.005)  # the straights are rounded to DS_M
    assert np.allclose(a.yaw_rad, b.yaw_rad, atol=0.02)


def test_dropped_frames_are_time_gaps() -> None:
    config = SimConfig(
        courses=1, runs=1, seed=0, variation=dataclasses.replace(Variation(), drop_rate=0.05)
    )
    plan = _plans(config)[0]
    gaps = np.diff(plan.time_ns)  # type: ignore[attr-defined]
    period = 1e9 / config.fps
    assert plan.dropped > 0  # type: ignore[attr-defined]
    assert int((gaps > 1.5 * period).sum()) == plan.dropped  # type: ignore[attr-defined]
    assert gaps.max() < 2.5 * period  # never two in a row


def test_speed_scale_shortens_sections() -> None:
    slow = _plans(SimConfig(courses=1, runs=1, seed=3))[0]
    fast = _plans(SimConfig(courses=1, runs=1, seed=3, perturb=Perturbations(speed_scale=1.5)))[0]
    assert fast.n_frames < 0.8 * slow.n_frames  # type: ignore[attr-defined]


def test_yaw_offset_turns_the_camera_not_the_path() -> None:
    base = _plans(SimConfig(courses=1, runs=1, seed=3))[0]
    turned = _plans(
        SimConfig(courses=1, runs=1, seed=3, perturb=Perturbations(yaw_offset_deg=6.0))
    )[0]
    assert np.allclose(turned.x_m, base.x_m)  # type: ignore[attr-defined]
    assert np.allclose(turned.yaw_rad - base.yaw_rad, math.radians(6.0))  # type: ignore[attr-defined]


def test_turn_profile_turns_exactly_ninety_degrees_at_the_peak() -> None:
    turn = turn_profile(kappa_max=KAPPA_MAX, peak=0.95, ramp_in_m=0.2, ramp_out_m=0.25)
    assert turn.kappa.sum() * DS_M == pytest.approx(math.pi / 2, abs=1e-9)
    assert turn.kappa.max() == pytest.approx(0.95 * KAPPA_MAX, rel=0.02)
    assert 0.6 < turn.tangent_in_m < 1.0
    assert 0.6 < turn.tangent_out_m < 1.0


def test_straight_profile_comes_back_on_its_line() -> None:
    bumps = [
        Bump("wobble", 0.3, 2.5, math.radians(2.0)),
        Bump("correction", 1.0, 0.8, 0.15),
        Bump("shift", 0.4, 2.0, 0.05),
    ]
    kappa, theta = straight_profile(forward_m=3.5, bumps=bumps, kappa_max=KAPPA_MAX)
    heading, x, y = integrate(kappa, 0.0)
    assert abs(theta[-1]) < 1e-12
    assert abs(heading[-1] + kappa[-1] * DS_M) < 1e-9
    assert x[-1] == pytest.approx(3.5, abs=0.01)
    assert y[-1] == pytest.approx(0.05 * 2.0 / 2, rel=0.1)  # the shift moved it sideways
    assert np.abs(kappa).max() <= 0.82 * KAPPA_MAX + 1e-9


@pytest.mark.parametrize("world", ["office", "lab"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_indoor_paths_keep_clear_of_the_walls(world: str, seed: int) -> None:
    layout = world_layout(world)
    solid = carve(layout)
    things = build_world(world).scene.sprites  # plants, bins, signs standing by the walls
    config = SimConfig(world=world, courses=3, runs=2, seed=seed, sections=(8, 12))
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = 0.3 * np.stack([np.cos(angles), np.sin(angles)], axis=1)  # the car's half width+
    for plan in _plans(config):
        points = np.stack([plan.x_m, plan.y_m], axis=1)[:, None, :] + ring[None]  # type: ignore[attr-defined]
        cells = np.floor(points / CELL_M).astype(int)
        assert not solid[cells[..., 1], cells[..., 0]].any(), plan.course_id  # type: ignore[attr-defined]
        centres = np.stack([plan.x_m, plan.y_m], axis=1)  # type: ignore[attr-defined]
        gap = np.sqrt(((centres[:, None, :] - things.xy_m[None]) ** 2).sum(-1))
        assert (gap - things.size_m[None, :, 0] / 2).min() > 0.15


def test_driveway_paths_keep_clear_of_the_cones() -> None:
    scene = build_world("driveway").scene
    cones = scene.sprites.xy_m
    config = SimConfig(world="driveway", courses=3, runs=2, seed=4, sections=(8, 12))
    for plan in _plans(config):
        points = np.stack([plan.x_m, plan.y_m], axis=1)  # type: ignore[attr-defined]
        nearest = np.sqrt(((points[:, None, :] - cones[None]) ** 2).sum(-1)).min()
        assert nearest > 0.3
