"""Hand corrections (meta/overrides.json): parsed strictly, applied by `drivelog label`, kept."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pandas as pd
import pytest

from drivelog.contracts.dataset import SECTIONS_PATH, Direction, RunStatus
from drivelog.contracts.overrides import (
    OVERRIDES_PATH,
    Edit,
    EditOp,
    Overrides,
    OverridesError,
    RunOverride,
)
from drivelog.contracts.sections import Section
from drivelog.label import LabelConfig, label_drives
from drivelog.label.overrides import (
    merge_sections,
    move_boundary,
    parse_overrides,
    read_overrides,
    set_direction,
    spans_of,
    split_section,
    write_overrides,
)
from tests.label.conftest import write_course

if TYPE_CHECKING:
    from pathlib import Path

S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT
RUN = [Section(S, 0, 60), Section(L, 60, 100), Section(S, 100, 150)]


def test_edits_move_merge_split_and_redirect_sections() -> None:
    assert move_boundary(RUN, 1, 95) == [Section(S, 0, 60), Section(L, 60, 95), Section(S, 95, 150)]
    assert merge_sections(RUN, 0) == [Section(S, 0, 100), Section(S, 100, 150)]
    assert split_section(RUN, 2, 120, R) == [*RUN[:2], Section(S, 100, 120), Section(R, 120, 150)]
    assert set_direction(RUN, 1, R)[1] == Section(R, 60, 100)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda: move_boundary(RUN, 1, 150), r"frame 150 is outside 61\.\.149"),
        (lambda: move_boundary(RUN, 2, 140), "is the run's last"),
        (lambda: merge_sections(RUN, 5), r"no section 5; the run has sections 0\.\.2"),
        (lambda: split_section(RUN, 0, 0), "not inside section 0"),
    ],
)
def test_an_edit_that_does_not_fit_says_why(edit: object, match: str) -> None:
    with pytest.raises(OverridesError, match=match):
        edit()  # type: ignore[operator]


def _document(**run: object) -> dict[str, object]:
    base: dict[str, object] = {"course_id": "c1", "run_id": "r0", "n_frames": 150}
    return {"format": "drivelog-overrides", "format_version": 1, "runs": [{**base, **run}]}


@pytest.mark.parametrize(
    ("document", "match"),
    [
        ([], "not a JSON object"),
        ({**_document(), "format_version": 2}, "format_version is 2; this drivelog reads 1"),
        (_document(n_frames=0), "n_frames must be a positive integer"),
        (_document(excluded="yes"), "excluded must be true or false"),
        (
            _document(sections=[{"direction": "up", "start_frame": 0, "stop_frame": 150}]),
            "direction 'up' is not one of straight, left, right",
        ),
        (
            _document(sections=[{"direction": "left", "start_frame": 0, "stop_frame": 160}]),
            "the last section stops at frame 160, but the run has 150 frames",
        ),
        (
            _document(
                sections=[
                    {"direction": "left", "start_frame": 0, "stop_frame": 50},
                    {"direction": "right", "start_frame": 60, "stop_frame": 150},
                ]
            ),
            "section 1 starts at frame 60, not at 50",
        ),
        (_document(edits=[{"op": "teleport", "section": 0}]), "op 'teleport' is not one of"),
    ],
)
def test_a_malformed_file_is_one_error_naming_it_and_the_fix(document: object, match: str) -> None:
    with pytest.raises(OverridesError, match=match) as caught:
        parse_overrides(json.dumps(document).encode(), where="DS/meta/overrides.json")
    message = str(caught.value)
    assert message.startswith("DS/meta/overrides.json: ")
    assert "\n" not in message
    assert "drivelog review" in message


def test_the_file_round_trips_byte_stable(tmp_path: Path) -> None:
    overrides = Overrides(
        runs=(
            RunOverride(
                "c1",
                "r0",
                150,
                sections=spans_of(move_boundary(RUN, 1, 95)),
                edits=(Edit(EditOp.MOVE_END, 1, 95),),
            ),
            RunOverride("c1", "r1", 150, excluded=True, reason="tap taken for a turn"),
        )
    )
    path = write_overrides(tmp_path, overrides)
    first = path.read_bytes()
    read = read_overrides(tmp_path)
    assert read is not None
    assert read.overrides == overrides
    write_overrides(tmp_path, read.overrides)
    assert path.read_bytes() == first
    assert list(tmp_path.rglob(".*partial*")) == []


def _sections(dataset: Path, run_id: str) -> pd.DataFrame:
    table = pd.read_parquet(dataset / SECTIONS_PATH)
    return table[table.run_id == run_id].sort_values("section_index")


def test_label_applies_the_corrections_keeps_the_file_and_records_it(tmp_path: Path) -> None:
    drives = tmp_path / "drives"
    write_course(drives)
    dataset = tmp_path / "ds"
    first = label_drives([drives], dataset, LabelConfig())
    r0 = _sections(dataset, "r0")
    rule = [
        Section(Direction(d), int(a), int(b))
        for d, a, b in zip(r0.direction, r0.start_frame, r0.stop_frame, strict=True)
    ]
    moved = move_boundary(rule, 1, rule[1].stop - 6)
    n_frames = first.runs[0].n_frames
    write_overrides(
        dataset,
        Overrides(
            runs=(
                RunOverride("c1", "r0", n_frames, sections=spans_of(moved)),
                RunOverride("c1", "r2", n_frames, excluded=True, reason="wrong lane"),
            )
        ),
    )
    saved = (dataset / OVERRIDES_PATH).read_bytes()

    second = label_drives([drives], dataset, LabelConfig())

    after = _sections(dataset, "r0")
    assert int(after.stop_frame.iloc[1]) == rule[1].stop - 6
    assert int(after.start_frame.iloc[2]) == rule[1].stop - 6
    assert int(after.end_start_frame.iloc[1]) == rule[1].stop - 6 - 15
    status = {r.run_id: r.status for r in second.runs}
    assert status == {"r0": RunStatus.OK, "r1": RunStatus.OK, "r2": RunStatus.EXCLUDED}
    assert (dataset / OVERRIDES_PATH).read_bytes() == saved  # kept, byte for byte
    info = json.loads((dataset / "meta/info.json").read_text())
    applied = info["overrides"]
    assert [(a["run_id"], a["sections"], a["excluded"]) for a in applied["applied"]] == [
        ("r0", True, False),
        ("r2", False, True),
    ]
    assert len(applied["sha256"]) == 64
    excluded = info["courses"]["c1"]["excluded_runs"]
    assert excluded[0]["status"] == "excluded"
    assert "wrong lane" in excluded[0]["reason"]


def test_a_correction_that_no_longer_fits_is_warned_and_not_applied(tmp_path: Path) -> None:
    drives = tmp_path / "drives"
    write_course(drives, shifts=(0, 4))
    dataset = tmp_path / "ds"
    label_drives([drives], dataset, LabelConfig())
    write_overrides(
        dataset,
        Overrides(
            runs=(
                RunOverride("c1", "r9", 250, excluded=True),
                RunOverride("c1", "r0", 999, excluded=True),
            )
        ),
    )
    result = label_drives([drives], dataset, LabelConfig())
    text = "\n".join(result.warnings)
    assert "course c1 run r9: no drive log given holds this run" in text
    assert "made on 999 frames, the drive log has 250" in text
    assert all(r.status is RunStatus.OK for r in result.runs)
    assert result.exit_code == 3


def test_a_malformed_file_stops_label_before_anything_is_replaced(tmp_path: Path) -> None:
    drives = tmp_path / "drives"
    write_course(drives, shifts=(0,))
    dataset = tmp_path / "ds"
    label_drives([drives], dataset, LabelConfig())
    before = (dataset / SECTIONS_PATH).read_bytes()
    (dataset / OVERRIDES_PATH).write_text("{not json")
    with pytest.raises(OverridesError, match=r"overrides\.json: not readable JSON"):
        label_drives([drives], dataset, LabelConfig())
    assert (dataset / SECTIONS_PATH).read_bytes() == before


def _rule_sections(dataset: Path, run_id: str) -> list[Section]:
    table = _sections(dataset, run_id)
    return [
        Section(Direction(d), int(a), int(b))
        for d, a, b in zip(table.direction, table.start_frame, table.stop_frame, strict=True)
    ]


def test_align_and_refine_ends_keep_hand_corrected_sections(tmp_path: Path) -> None:
    drives = tmp_path / "drives"
    write_course(drives)
    dataset = tmp_path / "ds"
    label_drives([drives], dataset, LabelConfig())
    r0, r1 = _rule_sections(dataset, "r0"), _rule_sections(dataset, "r1")
    # r0: a short right turn inside the middle straight, which --align would drop
    middle = r0[2]
    extra = split_section(split_section(r0, 2, middle.start + 20, R), 3, middle.start + 30, S)
    # r1: an end moved by hand, which --refine-ends would move again
    moved = move_boundary(r1, 0, r1[0].stop - 6)
    n = r0[-1].stop
    write_overrides(
        dataset,
        Overrides(
            runs=(
                RunOverride("c1", "r0", n, sections=spans_of(extra)),
                RunOverride("c1", "r1", n, sections=spans_of(moved)),
            )
        ),
    )
    result = label_drives([drives], dataset, LabelConfig(align=True, refine_ends=True))
    status = {r.run_id: r.status for r in result.runs}
    assert status["r0"] is RunStatus.INCONSISTENT  # shown as corrected, not repaired away
    assert _rule_sections(dataset, "r0") == extra
    assert _rule_sections(dataset, "r1") == moved
    assert all(s.run_id != "r1" for s in result.shifts)
