"""Real small-car conditions, planned without rendering: loops and sessions of laps, pulsed and
weak steering, people crossing, and the ground truth the metadata will carry."""

from __future__ import annotations

import dataclasses
import hashlib
import math
from typing import Final

import numpy as np
import pytest

from drivelog.errors import SimulateError
from drivelog.label.threshold_rule import split_sections
from drivelog.simulate import SimConfig, plan_courses, plan_run
from drivelog.simulate.config import LATER_FIELDS, SteeringStyle
from drivelog.simulate.drive import RunPlan
from drivelog.simulate.layout import heading_vector, right_vector
from drivelog.simulate.route import STRAIGHT
from drivelog.simulate.steering import pulse_train
from drivelog.simulate.worlds import world_layout

SESSION = SimConfig(courses=2, runs=2, seed=1, laps=3).with_preset("small-car")


def _plans(config: SimConfig) -> list[RunPlan]:
    return [
        plan_run(world_layout(config.world, course.building), course, r, config)
        for course in plan_courses(config)
        for r in config.run_indexes()
    ]


def _tap_runs(values: np.ndarray) -> list[tuple[int, int, float]]:
    """(start, length, value) of every maximal run of equal non-zero values."""
    out = []
    i = 0
    while i < values.shape[0]:
        if values[i] == 0:
            i += 1
            continue
        j = i
        while j < values.shape[0] and values[j] == values[i]:
            j += 1
        out.append((i, j - i, float(values[i])))
        i = j
    return out


def _turn_frames(plan: RunPlan) -> np.ndarray:
    turn = np.zeros(plan.n_frames, dtype=bool)
    for s in plan.ground_truth:
        if s.direction != STRAIGHT:
            turn[s.start : s.stop] = True
    return turn


def test_a_loop_course_is_one_lap_from_the_middle_of_a_straight_back_to_it() -> None:
    for course in plan_courses(SESSION):
        assert course.closed
        assert course.to_dict()["closed"] is True
        directions = course.directions
        assert directions[0] == directions[-1] == STRAIGHT
        assert len(directions) == 2 * len(course.turns) + 1
        assert SESSION.sections[0] <= len(directions) <= SESSION.sections[1]
        # it returns to its start with its start heading
        last = course.moves[-1]
        assert last.heading_out == course.start_heading
        j = world_layout(SESSION.world).junctions[last.junction]
        fx, fy = heading_vector(last.heading_out)
        end = (j.x_m + fx * course.end_distance_m, j.y_m + fy * course.end_distance_m)
        assert end == pytest.approx(course.start_m)
        # every junction once
        assert len({m.junction for m in course.moves}) == len(course.moves)


def test_a_session_holds_n_complete_laps_that_start_at_the_same_place() -> None:
    for plan in _plans(SESSION):
        truth = plan.session
        assert truth is not None
        assert len(truth.laps) == SESSION.laps
        assert truth.lead_in_frames > 0
        assert truth.lead_out_frames > 0
        assert truth.laps[0][0] == truth.lead_in_frames
        assert truth.laps[-1][1] == plan.n_frames - truth.lead_out_frames
        for (_, stop), (start, _) in zip(truth.laps, truth.laps[1:], strict=False):
            assert stop == start  # laps follow each other without a gap
        fx, fy = heading_vector(truth.lap_start_heading)
        rx, ry = right_vector(truth.lap_start_heading)
        px, py = truth.lap_start_m
        for k, (start, _stop) in enumerate(truth.laps):
            # the camera at each lap's first frame: just past the line, within a frame's travel
            along = (plan.x_m[start] - px) * fx + (plan.y_m[start] - py) * fy
            before = (plan.x_m[start - 1] - px) * fx + (plan.y_m[start - 1] - py) * fy
            lateral = (plan.x_m[start] - px) * rx + (plan.y_m[start] - py) * ry
            step = math.hypot(
                plan.x_m[start] - plan.x_m[start - 1], plan.y_m[start] - plan.y_m[start - 1]
            )
            assert before < 0 <= along <= step + 1e-9
            assert along < 0.12  # a few cm: at most one frame at up to twice the speed
            assert abs(lateral) < 0.35  # the driver's lateral offset, not another corridor
            assert truth.lap_start_along_m[k] == pytest.approx(along, abs=1e-6)
        # each complete lap's sections: the loop's directions, straight first and last
        for lap in truth.lap_sections(plan.ground_truth):
            assert tuple(d for d, _, _ in lap) == truth.lap_directions
            assert all(stop > start for _, start, stop in lap)


def test_the_lap_position_places_every_frame_on_the_loop() -> None:
    for plan in _plans(SESSION):
        truth = plan.session
        assert truth is not None
        position = truth.lap_position
        assert position.shape == (plan.n_frames,)
        assert np.all(np.diff(position) > 0)  # the car never drives backwards
        assert -1 < position[0] < 0
        assert SESSION.laps <= position[-1] < SESSION.laps + 1
        for i, (start, stop) in enumerate(truth.laps):
            assert np.all(np.floor(position[start:stop]) == i)
            assert position[start - 1] < i
        # any other place of the loop: one frame a lap, all at the same place
        for fraction in (0.1, 0.37, 0.8):
            frames = [
                int(np.argmax(position >= i + fraction))
                for i in range(-1, SESSION.laps + 1)
                if position[0] < i + fraction <= position[-1]
            ]
            assert len(frames) >= SESSION.laps
            xy = np.stack([plan.x_m[frames], plan.y_m[frames]], axis=1)
            spread = np.hypot(*(xy - xy.mean(axis=0)).T)
            assert float(spread.max()) < 0.4  # lateral offset and a frame's travel


def test_session_sections_are_the_laps_turns_and_the_partial_laps() -> None:
    for plan in _plans(SESSION):
        truth = plan.session
        assert truth is not None
        turns_per_lap = sum(d != STRAIGHT for d in truth.lap_directions)
        turns = sum(s.direction != STRAIGHT for s in plan.ground_truth)
        assert SESSION.laps * turns_per_lap <= turns <= (SESSION.laps + 2) * turns_per_lap
        # analog steering: docs/spec.md §2's rule finds exactly the ground truth
        found = split_sections(plan.steering_norm)
        assert [(s.direction, s.start, s.stop) for s in found] == [
            (s.direction, s.start, s.stop) for s in plan.ground_truth
        ]


def test_laps_at_different_speeds_have_different_frame_counts() -> None:
    slow = SimConfig(courses=1, runs=1, seed=2, laps=3).with_preset("small-car")
    fast = dataclasses.replace(slow, lap_speed_spread=1.0)
    (plain,) = _plans(slow)
    (spread,) = _plans(fast)
    assert plain.session is not None
    assert spread.session is not None
    assert spread.session.speed_factors != (1.0, 1.0, 1.0)
    assert all(1.0 <= f <= 2.0 for f in spread.session.speed_factors)
    assert plain.session.speed_factors == (1.0, 1.0, 1.0)
    lengths = [b - a for a, b in spread.session.laps]
    plain_lengths = [b - a for a, b in plain.session.laps]
    assert len(set(lengths)) == len(lengths)
    # a faster lap takes fewer frames, in proportion (within the run's slow speed wobble)
    for factor, frames, base in zip(
        spread.session.speed_factors, lengths, plain_lengths, strict=True
    ):
        assert frames * factor == pytest.approx(base, rel=0.2)


def test_pulsed_steering_is_taps_whose_windowed_mean_tracks_the_analog() -> None:
    config = dataclasses.replace(SESSION, courses=1, runs=1, steering_style=SteeringStyle.PULSED)
    (plan,) = _plans(config)
    norm = plan.steering_norm
    assert set(np.unique(norm)) <= {-100.0, 0.0, 100.0}
    taps = _tap_runs(norm)
    assert taps
    assert all(1 <= length <= 5 for _, length, _ in taps)
    turn = _turn_frames(plan)
    straight_taps = [length for start, length, _ in taps if not turn[start]]
    assert straight_taps  # the driver corrects on straights ...
    assert max(straight_taps) <= 3  # ... with short taps
    # a turn is a train of taps: several taps in every turn, more than half of it on
    for s in plan.ground_truth:
        if s.direction != STRAIGHT and s.stop - s.start >= 12:
            inside = norm[s.start : s.stop]
            sign = 1 if s.direction == "right" else -1
            assert len(_tap_runs(inside)) >= 2
            assert np.mean(inside * sign) > 50
    window = np.ones(20) / 20
    pulsed = np.convolve(norm, window, mode="same")
    analog = np.convolve(plan.steering_clean, window, mode="same")
    assert np.corrcoef(pulsed, analog)[0, 1] > 0.9
    assert float(np.abs(pulsed - analog).mean()) < 12.0
    # docs/spec.md §2's rule counts correction taps as turns: that is the condition being simulated
    assert len(split_sections(norm)) > len(plan.ground_truth)


def test_pulse_train_holds_a_steady_duty_cycle() -> None:
    rng = np.random.default_rng(0)
    for level in (10.0, 30.0, 60.0):
        taps = pulse_train(np.full(400, level), np.ones(400, dtype=bool), rng)
        assert float(taps.mean()) == pytest.approx(level, abs=3.0)
    held = pulse_train(np.full(400, -100.0), np.ones(400, dtype=bool), rng)
    assert -90 < float(held.mean()) < -75  # at most 5 frames of every 6 on
    assert pulse_train(np.zeros(50), np.zeros(50, dtype=bool), rng).tolist() == [0.0] * 50


def test_weak_steering_never_exceeds_its_peak() -> None:
    config = dataclasses.replace(SESSION, courses=2, runs=2, steering_style=SteeringStyle.WEAK)
    peaks = set()
    for plan in _plans(config):
        peak = plan.steering_peak
        peaks.add((plan.course_id, peak))
        assert 0.3 <= peak <= 0.5
        assert float(np.abs(plan.steering_norm).max()) <= 100 * peak
        assert float(np.abs(plan.steering_norm).max()) >= 90 * peak  # it does reach it
        assert np.corrcoef(plan.steering_norm, plan.steering_clean)[0, 1] > 0.98
        assert all(s.direction == STRAIGHT for s in split_sections(plan.steering_norm))
    assert len({peak for _, peak in peaks}) == 2  # drawn per course, shared by its runs


def test_people_cross_in_front_of_the_car_at_their_times() -> None:
    config = dataclasses.replace(SESSION, courses=1, runs=1, people=3)
    (plan,) = _plans(config)
    assert len(plan.crossings) == len(plan.people_frames) == 3
    t = (plan.time_ns - plan.time_ns[0]) / 1e9
    for crossing, (start, stop) in zip(plan.crossings, plan.people_frames, strict=True):
        assert 0 < start < stop <= plan.n_frames
        assert crossing.position(crossing.start_s - 0.01) is None
        mid = (crossing.start_s + crossing.stop_s) / 2
        k = int(np.searchsorted(t, mid))
        where = crossing.position(mid)
        assert where is not None
        yaw = plan.yaw_rad[k]
        ahead = (where[0] - plan.x_m[k]) * math.cos(yaw) + (where[1] - plan.y_m[k]) * math.sin(yaw)
        assert 0.5 < ahead < 4.0
    # people are off by default
    (plain,) = _plans(dataclasses.replace(config, people=0))
    assert plain.crossings == ()


def test_later_fields_stay_out_of_todays_config_record() -> None:
    record = SimConfig().to_dict()
    assert not set(LATER_FIELDS) & set(record)
    assert set(record) == {
        "world",
        "courses",
        "runs",
        "buildings",
        "seed",
        "sections",
        "first_run",
        "straight_frames",
        "speed_mps",
        "fps",
        "image_width",
        "image_height",
        "jpeg_quality",
        "variation",
        "perturb",
    }
    config = dataclasses.replace(
        SESSION, steering_style=SteeringStyle.WEAK, weak_peak=(0.35, 0.4), people=2
    )
    again = SimConfig.from_dict(config.to_dict())
    assert again == config
    assert again.to_dict() == config.to_dict()


def test_todays_runs_are_unchanged() -> None:
    """A default office run's plan, pinned: the new conditions must not move today's fleets."""
    config = SimConfig(courses=1, runs=1, seed=5, sections=(3, 3))
    (plan,) = _plans(config)
    digest = hashlib.sha256()
    for values in (plan.steering_raw, np.round(plan.x_m, 9), np.round(plan.y_m, 9)):
        digest.update(np.ascontiguousarray(values).tobytes())
    digest.update(plan.time_ns.tobytes())
    assert plan.session is None
    assert plan.crossings == ()
    assert digest.hexdigest() == TODAY


TODAY: Final = "158bfe4d2c7ba2f35d118d9a4e1802ead32a2e4d8a2c64290b02170fa35aa4bf"  # before sessions


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"preset": "bus"}, r"unknown preset 'bus'"),
        ({"steering_style": "joystick"}, r"steering_style must be one of analog, pulsed, weak"),
        ({"weak_peak": (0.5, 0.3)}, r"weak_peak"),
        ({"laps": -1}, r"laps must lie in 0\.\.50"),
        ({"lap_speed_spread": 0.5}, r"lap_speed_spread needs laps"),
        ({"laps": 2, "lap_speed_spread": 1.5}, r"lap_speed_spread must lie in \[0, 1\]"),
        ({"people": 99}, r"people must lie in 0\.\.50"),
    ],
)
def test_bad_conditions_are_clear_errors(changes: dict[str, object], match: str) -> None:
    with pytest.raises(SimulateError, match=match):
        dataclasses.replace(SimConfig(), **changes)  # type: ignore[arg-type]


def test_laps_with_no_loop_that_fits_says_so() -> None:
    config = SimConfig(laps=2, sections=(3, 7))
    with pytest.raises(SimulateError, match=r"--laps: world 'office' .* loops .* --sections"):
        plan_courses(config)


def test_lookalike_corridors_look_alike() -> None:
    """The same poses in the plain office and in its look-alike twin: the views from the middle
    of its corridors are closer to each other there (shared scheme, no landmarks)."""
    from drivelog.simulate.fleet import camera_models
    from drivelog.simulate.render import Pose, Renderer
    from drivelog.simulate.worlds import build_world, corridor_mask, lookalike_corridors

    config = dataclasses.replace(
        SESSION, courses=1, runs=1, laps=1, image_width=84, image_height=63
    )
    (plan,) = _plans(config)
    layout = world_layout(config.world)
    alike = lookalike_corridors(config.world, 0, 1.0)
    assert alike == frozenset(range(len(layout.corridors)))
    assert len(lookalike_corridors(config.world, 0, 0.3)) == round(0.3 * len(layout.corridors))
    inside = corridor_mask(layout, alike, plan.x_m, plan.y_m)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], inside.astype(np.int8), [0]))))
    middles = [(a + b) // 2 for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a > 10]
    assert len(middles) >= 4
    spread = {}
    for fraction in (0.0, 1.0):
        world = build_world(config.world, 0, fraction)
        renderer = Renderer(world.scene, camera_models(config)["center"], baseline_m=0, eyes=1)
        views = [
            renderer.render(
                Pose(float(plan.x_m[k]), float(plan.y_m[k]), float(plan.yaw_rad[k]))
            ).astype(np.float32)
            for k in middles
        ]
        spread[fraction] = np.mean(
            [np.abs(a - b).mean() for i, a in enumerate(views) for b in views[i + 1 :]]
        )
    assert spread[1.0] < 0.85 * spread[0.0]


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"lookalike": 1.5}, r"lookalike must lie in \[0, 1\]"),
        ({"lookalike": 0.5, "world": "driveway"}, r"lookalike corridors need an indoor world"),
    ],
)
def test_bad_lookalike_is_a_clear_error(changes: dict[str, object], match: str) -> None:
    with pytest.raises(SimulateError, match=match):
        dataclasses.replace(SimConfig(), **changes)  # type: ignore[arg-type]


def test_gentle_turns_sweep_the_same_corners_in_every_lap() -> None:
    config = dataclasses.replace(SESSION, courses=1, runs=2, gentle_turns=0.5, seed=1)
    plans = _plans(config)
    for plan in plans:
        truth = plan.session
        assert truth is not None
        peaks_per_lap = [
            [
                float(np.abs(plan.steering_clean[start:stop]).max())
                for direction, start, stop in lap
                if direction != STRAIGHT
            ]
            for lap in truth.lap_sections(plan.ground_truth)
        ]
        swept = [[peak < 80 for peak in lap] for lap in peaks_per_lap]
        assert all(flags == swept[0] for flags in swept)  # the same corners, lap after lap
        assert any(swept[0])
        assert not all(swept[0])
        for lap in peaks_per_lap:
            assert all(40 < peak < 80 or peak > 92 for peak in lap)
        # docs/spec.md §2's rule misses the sweeps (their steering never reaches 90)
        found = sum(s.direction != STRAIGHT for s in split_sections(plan.steering_norm))
        truth_turns = sum(s.direction != STRAIGHT for s in plan.ground_truth)
        assert found < truth_turns
    sharp = _plans(dataclasses.replace(config, gentle_turns=0.0))[0]
    assert all(
        float(np.abs(sharp.steering_clean[s.start : s.stop]).max()) > 92
        for s in sharp.ground_truth
        if s.direction != STRAIGHT
    )


def test_a_session_preview_shows_every_lap_start_first() -> None:
    from drivelog.simulate.preview import preview_rows

    (plan,) = _plans(dataclasses.replace(SESSION, courses=1, runs=1))
    assert plan.session is not None
    rows = preview_rows(plan.ground_truth, plan.session.laps)
    for k, (start, stop) in enumerate(plan.session.laps):
        label, frames = rows[k]
        assert label == f"lap {k}: frames {start}..{stop - 1}"
        assert frames[1] == start
    turns = sum(s.direction != STRAIGHT for s in plan.ground_truth)
    assert len(rows) == SESSION.laps + turns


def test_a_crossing_person_is_in_view_while_crossing() -> None:
    from drivelog.simulate.fleet import _moving_sprites, camera_models
    from drivelog.simulate.render import Pose, Renderer
    from drivelog.simulate.worlds import build_world

    config = dataclasses.replace(
        SESSION, courses=1, runs=1, laps=1, people=2, image_width=84, image_height=63
    )
    (plan,) = _plans(config)
    world = build_world(config.world)
    renderer = Renderer(world.scene, camera_models(config)["center"], baseline_m=0, eyes=1)
    t0 = int(plan.time_ns[0])
    for start, stop in plan.people_frames:
        changed = 0
        for k in range(start, stop):
            pose = Pose(float(plan.x_m[k]), float(plan.y_m[k]), float(plan.yaw_rad[k]))
            moving = _moving_sprites(plan, renderer, (int(plan.time_ns[k]) - t0) / 1e9)
            assert moving is not None
            seen = renderer.render(pose, moving).astype(np.int16)
            empty = renderer.render(pose).astype(np.int16)
            changed += int(np.abs(seen - empty).sum() > 500)
        assert changed >= (stop - start) // 2  # in view for most of the crossing
        k = max(start - 3, 0)
        assert _moving_sprites(plan, renderer, (int(plan.time_ns[k]) - t0) / 1e9) is None
