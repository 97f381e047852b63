"""Per-course rules in the dataset, and a course with no majority: no run is ok, and why."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.dataset import INFO_PATH, Direction, RunStatus
from drivelog.errors import LabelError
from drivelog.io.dataset import read_dataset
from drivelog.label import LabelConfig, Rule, course_label_config, label_drives
from drivelog.label.consistency import majority_sequence
from drivelog.label.plots import plot_course, plot_run
from tests.factories import make_drive_log, steering_profile
from tests.label.conftest import COURSE, NOISY
from tests.label.pulses import LAP, pulse_density, smooth_profile

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT
FPS = 20.0


@pytest.fixture(scope="module")
def two_courses(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Course ``keys``: three laps driven as keyboard taps; course ``stick``: two runs steered
    smoothly (20 fps)."""
    folder = tmp_path_factory.mktemp("drives")
    smooth = smooth_profile(LAP, fps=FPS)
    for k in range(3):
        make_drive_log(
            path=folder / f"keys-r{k}.mcap",
            steering_norm=pulse_density(smooth, seed=k),
            course_id="keys",
            run_id=f"r{k}",
            width=84,
            height=47,
            fps=FPS,
            cameras=("center",),
        )
    for k in range(2):
        make_drive_log(
            path=folder / f"stick-r{k}.mcap",
            steering_norm=steering_profile(COURSE),
            course_id="stick",
            run_id=f"r{k}",
            width=84,
            height=47,
            fps=FPS,
            cameras=("center",),
        )
    return folder


def test_one_course_labelled_by_heading_is_recorded_and_read_back(
    two_courses: Path, tmp_path: Path
) -> None:
    result = label_drives(
        [two_courses], tmp_path / "ds", LabelConfig(), course_rules={"keys": "heading"}
    )
    assert result.course_config("keys").rule is Rule.HEADING
    assert result.course_config("stick").rule is Rule.PAPER
    keys = [r for r in result.runs if r.course_id == "keys"]
    assert {r.status for r in result.runs} == {RunStatus.OK}
    assert {r.sequence for r in keys} == {(S, L, S, R, S, L, S, R, S, R, S)}
    info = json.loads((tmp_path / "ds" / INFO_PATH).read_text())
    assert LabelConfig.from_dict(info["label"]) == LabelConfig()
    assert set(info["course_label"]) == {"keys", "stick"}
    assert course_label_config(info, "keys") == LabelConfig(rule=Rule.HEADING)
    assert course_label_config(info, "stick") == LabelConfig()
    assert info["courses"]["keys"]["throttle_reference"] == pytest.approx(0.3)
    assert info["courses"]["keys"]["majority"] is True
    # a dataset written before per-course rules: every course reads the global config
    old = {"label": LabelConfig(smooth_frames=3).to_dict()}
    assert course_label_config(old, "keys") == LabelConfig(smooth_frames=3)
    assert course_label_config({}, "keys") == LabelConfig()
    # the paper's rule on the tapped course: every lap its own sequence, so no majority
    paper = label_drives([two_courses], tmp_path / "paper", LabelConfig())
    assert paper.no_majority == ("keys",)


def test_plot_sections_draws_the_heading_the_rule_used(two_courses: Path, tmp_path: Path) -> None:
    label_drives([two_courses], tmp_path / "ds", LabelConfig(rule=Rule.HEADING))
    run = two_courses / "keys-r1.mcap"
    heading = plot_run(run, tmp_path / "h.png", config=LabelConfig(rule=Rule.HEADING))
    again = plot_run(run, tmp_path / "h2.png", config=LabelConfig(rule=Rule.HEADING))
    paper = plot_run(run, tmp_path / "p.png")
    stored = plot_run(run, tmp_path / "s.png", dataset=tmp_path / "ds")
    assert heading.read_bytes() == again.read_bytes()
    assert heading.read_bytes() != paper.read_bytes()
    # the stored labels with the trace re-drawn from the stored steering: the same figure
    # but for its title
    assert stored.stat().st_size > paper.stat().st_size
    # the course figure overlays the runs' heading rates (the taps themselves are a blur)
    course = plot_course(tmp_path / "ds", "keys", tmp_path / "c.png")
    assert plot_course(tmp_path / "ds", "keys", tmp_path / "c2.png").read_bytes() == (
        course.read_bytes()
    )
    stick = plot_course(tmp_path / "ds", "stick", tmp_path / "stick.png")
    assert stick.read_bytes()[:4] == course.read_bytes()[:4] == b"\x89PNG"


def test_an_unknown_course_rule_is_an_error(two_courses: Path, tmp_path: Path) -> None:
    with pytest.raises(LabelError, match=r"--course-rule names course\(s\) nope .*keys, stick"):
        label_drives(
            [two_courses], tmp_path / "ds", LabelConfig(), course_rules={"nope": "heading"}
        )
    with pytest.raises(LabelError, match="rule must be one of paper, heading"):
        label_drives([two_courses], tmp_path / "ds", LabelConfig(), course_rules={"keys": "x"})


def test_cli_rule_and_course_rule(two_courses: Path, tmp_path: Path) -> None:
    args = ["label", str(two_courses), "-o", str(tmp_path / "ds"), "-q"]
    result = runner.invoke(app, [*args, "--course-rule", "keys=heading"])
    assert result.exit_code == 0, result.output
    out = " ".join(result.stdout.split())
    assert "rule heading (1 courses), paper (1 courses)" in out
    info = read_dataset(tmp_path / "ds").info
    assert course_label_config(info, "keys").rule is Rule.HEADING
    result = runner.invoke(app, [*args, "--rule", "heading", "--heading-peak", "50"])
    assert result.exit_code == 0, result.output
    info = read_dataset(tmp_path / "ds").info
    assert course_label_config(info, "stick") == LabelConfig(rule=Rule.HEADING, heading_peak=50)
    result = runner.invoke(app, [*args, "--course-rule", "keys:heading"])
    assert result.exit_code == 1
    assert "write COURSE=RULE with RULE one of paper, heading" in result.output
    run, png = str(two_courses / "keys-r0.mcap"), str(tmp_path / "h.png")
    result = runner.invoke(app, ["plot", "sections", run, "-o", png, "--rule", "heading"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "h.png").read_bytes()[:4] == b"\x89PNG"


def _course_c(folder: Path, profiles: tuple[list[tuple[str, int]], ...]) -> None:
    """Runs r0, r1, ... of course ``c``, one a steering profile."""
    for k, profile in enumerate(profiles):
        make_drive_log(
            path=folder / f"c-r{k}.mcap",
            steering_norm=steering_profile(profile),
            course_id="c",
            run_id=f"r{k}",
            width=84,
            height=47,
        )


def test_no_majority_marks_no_run_ok_and_says_what_to_try(tmp_path: Path) -> None:
    _course_c(tmp_path / "drives", (COURSE, NOISY))
    result = label_drives([tmp_path / "drives"], tmp_path / "ds", LabelConfig())
    assert result.no_majority == ("c",)
    assert {r.status for r in result.runs} == {RunStatus.INCONSISTENT}
    assert result.course_sequences == {}
    [warning] = [w for w in result.warnings if "no majority" in w]
    assert warning.startswith(
        "course c: no majority: its 2 runs give 2 different sequences (at most 1 the same, not "
        "more than half), so no run is ok and none is paired; try --rule heading"
    )
    assert "--calibrate auto" in warning
    assert "--align" in warning
    assert "`drivelog plot course DATASET c`" in warning
    assert any("no run is ok" in w for w in result.warnings)
    assert result.exit_code == 3
    data = read_dataset(tmp_path / "ds")
    assert data.info["courses"]["c"]["majority"] is False
    assert data.info["courses"]["c"]["ok_runs"] == []
    reasons = data.drives.set_index("run_id").reason
    assert reasons["r0"].startswith("no majority: the course's 2 runs give 2 different sequences")
    assert len(data.sections) > 0  # the labels stay in the dataset for the plots
    cli = runner.invoke(app, ["label", str(tmp_path / "drives"), "-o", str(tmp_path / "d2"), "-q"])
    assert cli.exit_code == 3
    assert "no majority in 1 course(s), so none of their runs is ok: c" in " ".join(
        cli.stdout.split()
    )


def test_majority_means_more_than_half() -> None:
    a, b, c = (S,), (S, L, S), (S, R, S)
    assert majority_sequence({"r0": a, "r1": a, "r2": b}).strict  # type: ignore[union-attr]
    assert not majority_sequence({"r0": a, "r1": b}).strict  # type: ignore[union-attr]
    plurality = majority_sequence({"r0": a, "r1": a, "r2": b, "r3": c, "r4": b})
    assert plurality is not None
    assert not plurality.strict
    assert majority_sequence({"r0": a}).strict  # type: ignore[union-attr]


def test_course_sequence_says_which_route_a_course_is(tmp_path: Path) -> None:
    """A recording whose runs take two routes, neither a majority: --course-sequence names the
    route, so its runs are ok and the other route's are inconsistent (and stored with why)."""
    _course_c(tmp_path / "drives", (COURSE, NOISY, COURSE, NOISY))
    plain = label_drives([tmp_path / "drives"], tmp_path / "d0", LabelConfig())
    assert plain.no_majority == ("c",)
    [hint] = [w for w in plain.warnings if "no majority" in w]
    assert "--course-sequence c=SEQ (e.g. c=S,R)" in hint
    result = label_drives(
        [tmp_path / "drives"], tmp_path / "ds", LabelConfig(), course_sequences={"c": "S,L,S,R,S"}
    )
    assert result.no_majority == ()
    assert result.course_sequences == {"c": (S, L, S, R, S)}
    status = {r.run_id: r.status for r in result.runs}
    assert status == {
        "r0": RunStatus.OK,
        "r1": RunStatus.INCONSISTENT,
        "r2": RunStatus.OK,
        "r3": RunStatus.INCONSISTENT,
    }
    data = read_dataset(tmp_path / "ds")
    reasons = data.drives.set_index("run_id").reason
    assert reasons["r1"] == (
        "sections S L S R S R S disagree with the course's S L S R S (given by "
        "--course-sequence, 2 of 4 runs)"
    )
    assert data.info["courses"]["c"]["ok_runs"] == ["r0", "r2"]
    assert course_label_config(data.info, "c").sequence == "S,L,S,R,S"
    # the CLI: letters or words, stored in one form; a bad one is a one-line error
    args = ["label", str(tmp_path / "drives"), "-o", str(tmp_path / "d2"), "-q"]
    cli = runner.invoke(app, [*args, "--course-sequence", "c=straight left straight right S"])
    assert cli.exit_code == 3, cli.output
    assert course_label_config(read_dataset(tmp_path / "d2").info, "c").sequence == "S L S R S"
    bad = runner.invoke(app, [*args, "--course-sequence", "c=S,Q"])
    assert bad.exit_code == 1
    assert "--course-sequence 'c=S,Q': 'Q' is no direction: write S, L, R" in bad.output
    with pytest.raises(LabelError, match=r"--course-sequence names course\(s\) nope"):
        label_drives(
            [tmp_path / "drives"], tmp_path / "d3", LabelConfig(), course_sequences={"nope": "S"}
        )
    with pytest.raises(LabelError, match="sequence 'S X': 'X' is no direction"):
        LabelConfig(sequence="S X")
