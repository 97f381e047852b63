"""The heading rule against the simulator's ground truth: a small car steered by keyboard taps
(and one whose steering never reaches full lock) gives the turns the car drove, in every run and
every lap of a course."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.dataset import RunStatus
from drivelog.contracts.sections import labels_from_sections, sections_from_labels
from drivelog.io.drive_log import DriveLogReader
from drivelog.label import LabelConfig, Rule, label_drives, split_run

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
# Boundaries within 6 frames at 20 fps. Over 27 simulated runs (3 seeds x 3 courses x 3 runs) a
# turn's taps start -1..+3 and end -1..+4 frames from the path's turn; over 32 laps of 1x-2x
# speed sessions every boundary lies within 9 frames, 90 % within 3.
TOLERANCE_S = 0.3


def _simulate(out: Path, *args: str) -> Path:
    common = ["--preset", "small-car", "--courses", "1", "--seed", "2", "-q", "-j", "1"]
    result = runner.invoke(app, ["simulate", "-o", str(out), *common, *args])
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def pulsed_course(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _simulate(tmp_path_factory.mktemp("pulsed"), "--steering", "pulsed", "--runs", "3")


def test_every_run_of_a_tapped_course_gives_the_ground_truth_turns(
    pulsed_course: Path, tmp_path: Path
) -> None:
    result = label_drives([pulsed_course], tmp_path / "ds", LabelConfig(rule=Rule.HEADING))
    assert [r.status for r in result.runs] == [RunStatus.OK] * 3
    assert len({r.sequence for r in result.runs}) == 1  # every run of the course agrees
    for run in result.runs:
        with DriveLogReader(run.path) as reader:
            meta, controls = reader.meta, reader.controls()
        truth = meta.ground_truth
        assert len(truth) >= 5
        sections = split_run(
            controls.steering_norm, result.config, fps=meta.fps, throttle=controls.throttle
        )
        assert [str(s.direction) for s in sections] == [t.direction for t in truth]
        assert run.sequence == tuple(s.direction for s in sections)
        tolerance = round(TOLERANCE_S * meta.fps)
        for found, true in zip(sections, truth, strict=True):
            assert abs(found.start - true.start) <= tolerance, (run.run_id, found, true)
    # the paper's rule: every lap its own sequence, no run ok
    paper = label_drives([pulsed_course], tmp_path / "paper", LabelConfig())
    assert paper.count(RunStatus.OK) == 0
    assert paper.no_majority == (result.runs[0].course_id,)


@pytest.mark.parametrize("steering", ["pulsed", "weak"])
def test_every_lap_of_a_session_gives_the_ground_truth_turns(steering: str, tmp_path: Path) -> None:
    folder = _simulate(
        tmp_path, "--steering", steering, "--laps", "3", "--lap-speed-spread", "1", "--runs", "1"
    )
    [path] = sorted(folder.rglob("*.mcap"))
    with DriveLogReader(path) as reader:
        meta, controls = reader.meta, reader.controls()
    config = LabelConfig(rule=Rule.HEADING)
    sections = split_run(controls.steering_norm, config, fps=meta.fps, throttle=controls.throttle)
    assert [str(s.direction) for s in sections] == [t.direction for t in meta.ground_truth]
    labels = labels_from_sections(sections, len(controls.steering_norm))
    laps = meta.extra["ground_truth_laps"]
    lap_truth = meta.extra["ground_truth_lap_sections"]
    assert len(laps) == 3
    tolerance = round(TOLERANCE_S * meta.fps)
    sequences = set()
    for (start, stop), truth in zip(laps, lap_truth, strict=True):
        found = sections_from_labels(labels[start:stop])
        sequences.add(tuple(s.direction for s in found))
        assert [str(s.direction) for s in found] == [t[0] for t in truth]
        for section, (_direction, true_start, _stop) in zip(found, truth, strict=True):
            assert abs(section.start + start - true_start) <= tolerance
    assert len(sequences) == 1  # laps at 1x to 2x speed agree
