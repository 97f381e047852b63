"""Course consistency: majority sequence, edit distance, and `--align`'s repairs."""

from __future__ import annotations

from drivelog.contracts.dataset import Direction
from drivelog.contracts.sections import Section, sections_from_labels
from drivelog.label.consistency import (
    align_sections,
    edit_distance,
    format_sequence,
    majority_sequence,
    sequence_of,
)

S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT


def _sections(*parts: tuple[Direction, int]) -> list[Section]:
    out, start = [], 0
    for direction, n in parts:
        out.append(Section(direction, start, start + n))
        start += n
    return out


def test_edit_distance_over_directions() -> None:
    assert edit_distance((S, L, S), (S, L, S)) == 0
    assert edit_distance((S, L, S, R, S), (S, L, S)) == 2
    assert edit_distance((S, R, S), (S, L, S)) == 1
    assert format_sequence((S, L, S, R)) == "S L S R"
    assert format_sequence(()) == "(none)"


def test_the_majority_sequence_wins_and_ties_go_to_the_shorter() -> None:
    a, b = (S, L, S), (S, L, S, R, S)
    majority = majority_sequence({"r0": a, "r1": b, "r2": a})
    assert majority is not None
    assert (majority.sequence, majority.runs, majority.tie) == (a, 2, False)
    tie = majority_sequence({"r0": b, "r1": a})
    assert tie is not None
    assert (tie.sequence, tie.tie) == (a, True)
    assert majority_sequence({}) is None


def test_align_drops_a_short_extra_turn() -> None:
    run = _sections((S, 60), (L, 40), (S, 20), (R, 6), (S, 30))
    alignment = align_sections(run, (S, L, S), max_frames=10, course_id="c", run_id="r")
    assert alignment is not None
    assert sections_from_labels(alignment.labels) == _sections((S, 60), (L, 40), (S, 56))
    [repair] = alignment.repairs
    assert (repair.section_index, repair.direction, repair.action) == (3, R, "dropped")
    assert repair.describe() == (
        "course c run r: section 3 (right, frames 120-125, 6 frames) dropped (now straight)"
    )


def test_align_merges_a_turn_broken_by_a_short_straight() -> None:
    run = _sections((S, 60), (R, 20), (S, 4), (R, 20), (S, 30))
    alignment = align_sections(run, (S, R, S), max_frames=10)
    assert alignment is not None
    assert sequence_of(sections_from_labels(alignment.labels)) == (S, R, S)
    assert [(r.section_index, r.action, r.becomes) for r in alignment.repairs] == [
        (2, "merged", "right")
    ]


def test_align_splits_a_short_straight_between_opposite_turns() -> None:
    run = _sections((S, 30), (L, 20), (S, 4), (R, 20), (S, 30))
    alignment = align_sections(run, (S, L, R, S), max_frames=10)
    assert alignment is not None
    assert sections_from_labels(alignment.labels) == _sections((S, 30), (L, 22), (R, 22), (S, 30))
    assert alignment.repairs[0].action == "split"


def test_align_prefers_the_cheapest_repair() -> None:
    # dropping the 3-frame left is cheaper than dropping the 8-frame one
    run = _sections((S, 30), (L, 8), (S, 30), (L, 3), (S, 30))
    alignment = align_sections(run, (S, L, S), max_frames=10)
    assert alignment is not None
    assert [r.section_index for r in alignment.repairs] == [3]


def test_align_never_drops_a_long_section_or_invents_one() -> None:
    run = _sections((S, 60), (L, 40), (S, 20), (R, 40), (S, 30))
    assert align_sections(run, (S, L, S), max_frames=30) is None
    assert align_sections(_sections((S, 60)), (S, L, S), max_frames=30) is None
    assert align_sections([], (S,), max_frames=30) is None


def test_align_leaves_a_matching_run_alone() -> None:
    run = _sections((S, 10), (L, 10), (S, 10))
    alignment = align_sections(run, (S, L, S), max_frames=30)
    assert alignment is not None
    assert alignment.repairs == []
    assert sections_from_labels(alignment.labels) == run
