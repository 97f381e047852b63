"""Floor plans and routes: valid junction graphs, walls facing the corridors, courses that fit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.errors import SimulateError
from drivelog.simulate import WORLDS, SimConfig, plan_courses
from drivelog.simulate.layout import CELL_M, carve, grid_layout, heading_vector, wall_segments
from drivelog.simulate.route import LEFT, RIGHT, STRAIGHT, max_sections
from drivelog.simulate.worlds import world_layout


@pytest.mark.parametrize("world", list(WORLDS))
def test_world_plans_have_real_junctions(world: str) -> None:
    layout = world_layout(world)
    assert len(layout.junctions) >= 9
    for j in layout.junctions:
        assert j.degree >= 2
        if j.degree == 2:  # a corner, never a straight corridor posing as a junction
            a, b = (h for h, e in enumerate(j.exits) if e >= 0)
            assert (a - b) % 2 == 1
        for heading, other in enumerate(j.exits):
            if other >= 0:
                assert layout.junctions[other].exits[(heading + 2) % 4] == j.index


def test_worlds_are_laid_out_differently() -> None:
    office, lab = world_layout("office"), world_layout("lab")
    assert len(office.junctions) != len(lab.junctions) or office.bounds_m != lab.bounds_m
    assert world_layout("office") == office  # fixed: a world is a function of its name


def test_other_buildings_of_a_world_have_their_own_plan_and_building_0_is_the_world() -> None:
    office = world_layout("office")
    assert world_layout("office", 0) == office
    others = [world_layout("office", b) for b in (1, 2, 3)]
    for layout in others:
        assert layout != office
        assert len(layout.junctions) >= 9
    assert others[0] != others[1]
    assert world_layout("office", 2) == others[1]  # a building is a function of its number


def test_courses_are_spread_over_the_buildings_and_each_fits_its_own() -> None:
    config = SimConfig(courses=5, buildings=3, seed=4)
    courses = plan_courses(config)
    assert [c.building for c in courses] == [0, 1, 2, 0, 1]
    assert [c.course_id for c in courses] == [f"office-c{k:02d}" for k in range(5)]
    for course in courses:
        layout = world_layout("office", course.building)
        assert all(0 <= m.junction < len(layout.junctions) for m in course.moves)
        assert course.to_dict()["building"] == course.building
    # one building: the courses of the world itself, as before the option existed
    single = plan_courses(SimConfig(courses=2, seed=4))
    assert [c.building for c in single] == [0, 0]
    assert single[0] == courses[0]


def test_buildings_are_checked() -> None:
    with pytest.raises(SimulateError, match=r"buildings must lie in 1\.\.64"):
        SimConfig(buildings=0)


def test_walls_face_empty_cells() -> None:
    layout = grid_layout(
        columns=3, rows=2, spacing_m=(4.0, 4.0), widths_m=(2.0,), remove=0, margin_m=2.0, seed=0
    )
    solid = carve(layout)
    segments = wall_segments(solid, height_m=2.5)
    assert segments
    for s in segments:
        along = (s.a0_m + s.a1_m) / 2
        x, y = s.point(along, CELL_M / 2)  # just in front of the face
        bx, by = s.point(along, -CELL_M / 2)  # just behind it
        assert not solid[int(y / CELL_M), int(x / CELL_M)]
        assert solid[int(by / CELL_M), int(bx / CELL_M)]
    # every junction centre is free
    for j in layout.junctions:
        assert not solid[int(j.y_m / CELL_M), int(j.x_m / CELL_M)]


def _check_route(config: SimConfig) -> None:
    layout = world_layout(config.world)
    for course in plan_courses(config):
        low, high = config.sections
        assert low <= len(course.directions) <= high
        assert course.directions[0] == STRAIGHT
        assert all(d == STRAIGHT for d in course.directions[::2])
        assert all(d in (LEFT, RIGHT) for d in course.directions[1::2])
        junctions = [m.junction for m in course.moves]
        assert len(junctions) == len(set(junctions))
        for move in course.moves:  # each move leaves by an existing corridor
            assert layout.neighbour(move.junction, move.heading_out) >= 0
        # consecutive junctions are neighbours along the heading
        for a, b in zip(course.moves, course.moves[1:], strict=False):
            assert layout.neighbour(a.junction, a.heading_out) == b.junction
            assert b.heading_in == a.heading_out
        dx, dy = heading_vector(course.start_heading)
        first = layout.junctions[course.moves[0].junction] if course.moves else None
        if first is not None:
            ahead = (first.x_m - course.start_m[0]) * dx + (first.y_m - course.start_m[1]) * dy
            assert ahead > 0


@settings(max_examples=25, deadline=None)
@given(
    world=st.sampled_from(list(WORLDS)),
    seed=st.integers(0, 10_000),
    sections=st.integers(1, 10),
)
def test_routes_fit_the_plan(world: str, seed: int, sections: int) -> None:
    _check_route(SimConfig(world=world, courses=2, seed=seed, sections=(sections, sections)))


def test_courses_differ_and_reuse_junctions() -> None:
    courses = plan_courses(SimConfig(courses=4, seed=3))
    routes = [tuple((m.junction, m.turn) for m in c.moves) for c in courses]
    assert len(set(routes)) == len(routes)
    used = [{m.junction for m in c.turns} for c in courses]
    assert any(a & b for i, a in enumerate(used) for b in used[i + 1 :])
    assert [c.course_id for c in courses] == [
        "office-c00",
        "office-c01",
        "office-c02",
        "office-c03",
    ]


def test_routes_are_reproducible_and_independent_of_the_course_count() -> None:
    few = plan_courses(SimConfig(courses=2, seed=11))
    many = plan_courses(SimConfig(courses=4, seed=11))
    assert few == many[:2]


def test_too_many_sections_for_the_world() -> None:
    layout = world_layout("driveway")
    too_many = max_sections(layout) + 2
    with pytest.raises(SimulateError, match=r"has 12 junctions .* ask for fewer sections"):
        plan_courses(SimConfig(world="driveway", sections=(too_many, too_many)))
    with pytest.raises(SimulateError, match=r"no route of 21 sections fits world 'driveway'"):
        plan_courses(SimConfig(world="driveway", sections=(21, 21)))


@pytest.mark.parametrize("world", list(WORLDS))
def test_every_world_holds_routes_of_8_to_15_sections(world: str) -> None:
    for n in (8, 15):
        for seed in range(3):
            courses = plan_courses(SimConfig(world=world, courses=1, seed=seed, sections=(n, n)))
            assert len(courses[0].directions) == n


def test_straight_limits_shape_the_route() -> None:
    config = SimConfig(courses=3, seed=5)
    for course in plan_courses(dataclasses.replace(config, straight_frames=(45, 400))):
        assert course.directions[0] == STRAIGHT
    with pytest.raises(SimulateError, match="--straight-frames"):
        plan_courses(dataclasses.replace(config, straight_frames=(400, 500)))


def test_max_sections_counts_one_turn_per_junction() -> None:
    layout = world_layout("office")
    assert max_sections(layout) == 2 * len(layout.junctions) + 1
    assert np.isfinite(layout.bounds_m).all()
