"""One section table from label to metric: teach, eval and repeat take a dataset's sections.

The dataset: three real runs of one course (straight 40, left 30, straight 40; run k drives every
section 2k frames longer) labelled by `drivelog label --refine-ends`. The frames' images follow
the frame index, so refining moves run 0's ends 2 and 4 frames later and run 2's 2 and 4 frames
earlier: the dataset's sections are NOT what the label rule cuts, and every test below can tell
which of the two a command used.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import EvalError
from drivelog.evaluate.one_shot import evaluate_one_shot, load_repeat_run
from drivelog.evaluate.sections import SectionSource
from drivelog.evaluate.seqslam import SeqSLAMCalibration, save_baseline
from drivelog.evaluate.teach import build_memory, split_drive_log
from drivelog.io.dataset import read_dataset, write_dataset
from drivelog.io.drive_log import read_model_frames
from drivelog.label import LabelConfig, label_drives, split_run
from tests.factories import course_runs, steering_profile

COURSE = [("straight", 40), ("left", 30), ("straight", 40)]
runner = CliRunner()


def _flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture(scope="module")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    root = tmp_path_factory.mktemp("sections")
    runs = course_runs(root / "drives", COURSE, runs=3, width=84, height=47)
    label_drives([root / "drives"], root / "dataset", LabelConfig(refine_ends=True))
    return root / "dataset", runs


def _dataset_ranges(dataset: Path, run_id: str) -> list[tuple[int, int]]:
    table = read_dataset(dataset).sections
    rows = table[table.run_id == run_id].sort_values("section_index")
    return [(int(a), int(b)) for a, b in zip(rows.start_frame, rows.stop_frame, strict=True)]


def _rule_ranges(run: Path) -> list[tuple[int, int]]:
    return [(s.start, s.stop) for s in split_drive_log(run, None)]


def test_the_refined_dataset_differs_from_the_rule(labelled: tuple[Path, list[Path]]) -> None:
    dataset, runs = labelled
    assert _rule_ranges(runs[0]) == [(0, 40), (40, 70), (70, 110)]
    assert _dataset_ranges(dataset, "run0") == [(0, 42), (42, 74), (74, 110)]
    assert _dataset_ranges(dataset, "run2") == [(0, 42), (42, 74), (74, 122)]


def test_teach_memory_holds_the_datasets_refined_ends(labelled: tuple[Path, list[Path]]) -> None:
    dataset, runs = labelled
    memory = build_memory(runs[0], label_config=SectionSource.from_dataset(dataset))
    expected = _dataset_ranges(dataset, "run0")
    assert [tuple(r) for r in memory.section_ranges.tolist()] == expected
    frames = read_model_frames(runs[0], height=47, width=84)
    for k, (_, stop) in enumerate(expected):
        np.testing.assert_array_equal(memory.frames[k], frames[stop - 10 : stop])
    recorded = memory.meta["sections"]
    assert recorded["source"] == f"from dataset {dataset} (refined ends)"
    assert recorded["from_dataset"] is True
    assert recorded["ranges"] == [list(r) for r in expected]
    # the rule alone would have taken other frames
    plain = build_memory(runs[0])
    assert [tuple(r) for r in plain.section_ranges.tolist()] == _rule_ranges(runs[0])
    assert plain.meta["sections"]["source"] == "the paper's rule (default)"


class EndScorer:
    """p = 1 exactly when the live window ends on one of ``end_frames`` of the repeat run."""

    name = "ends"
    window = 10

    def __init__(self, repeat_frames: np.ndarray, end_frames: set[int]) -> None:
        self.index = {f.tobytes(): i for i, f in enumerate(repeat_frames)}
        self.ends = end_frames

    def embed(self, frames: np.ndarray) -> np.ndarray:
        return np.array([[self.index.get(f.tobytes(), -1)] for f in frames], np.float32)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        return np.array([float(int(t) in self.ends) for t in test[:, -1, 0]], np.float32)


def test_eval_scores_against_exactly_the_datasets_sections(
    labelled: tuple[Path, list[Path]],
) -> None:
    dataset, runs = labelled
    truth = _dataset_ranges(dataset, "run2")
    ends = {i for _, stop in truth for i in range(stop - 15, stop)}
    scorer = EndScorer(read_model_frames(runs[2], height=47, width=84), ends)
    source = SectionSource.from_dataset(dataset)
    result = evaluate_one_shot(scorer, runs[0], runs[2], label_config=source)
    assert [(s.start, s.stop) for s in result.sections] == truth
    # the metric's end frames E_j are exactly the dataset's section ends
    assert [(s.end_start, s.stop) for s in result.report.sections] == [
        (stop - 15, stop) for _, stop in truth
    ]
    assert [s.end_accuracy for s in result.report.sections] == [1.0, 1.0, 1.0]
    assert result.sections_source == {
        "teach": f"from dataset {dataset} (refined ends)",
        "repeat": f"from dataset {dataset} (refined ends)",
    }
    # cut by the rule, the ends lie elsewhere and the same detector misses some of them
    plain = evaluate_one_shot(scorer, runs[0], runs[2])
    assert [s.stop for s in plain.report.sections] == [44, 78, 122]
    assert min(s.end_accuracy for s in plain.report.sections) < 1.0


def test_a_drive_not_in_the_dataset_takes_its_courses_rule(
    labelled: tuple[Path, list[Path]],
    drive_log_factory: Callable[..., Path],
    tmp_path: Path,
) -> None:
    dataset, runs = labelled
    data = read_dataset(dataset)
    per_course = tmp_path / "per-course"
    strict = LabelConfig(peak_threshold=100.0)
    write_dataset(
        per_course,
        info={**data.info, "course_label": {"course": strict.to_dict()}},
        drives=data.drives,
        sections=data.sections,
        frames=data.frames,
    )
    # a 25-frame turn peaks at 100, a 20-frame one at 99.7 (see tests.factories)
    steering = steering_profile([("straight", 30), ("left", 25), ("straight", 30), ("right", 20)])
    source = SectionSource.from_dataset(per_course)
    new = drive_log_factory(steering_norm=steering, width=84, height=47, run_id="new")
    drive = source.sections_of(new)
    assert drive.sequence == ("straight", "left", "straight")  # the course's peak 100
    assert drive.config == strict
    assert drive.source == (
        f"label rule paper, peak_threshold=100 (dataset {per_course}'s config for course course)"
    )
    assert not drive.from_dataset
    # another course takes the dataset's global rule (the paper's, plus its course options)
    other = drive_log_factory(steering_norm=steering, width=84, height=47, course_id="other")
    drive = source.sections_of(other)
    assert drive.sequence == ("straight", "left", "straight", "right")
    assert drive.source == f"label rule paper (dataset {per_course}'s config for course other)"
    # a file with a dataset run's ids that is not that run is cut by the rule, and says why
    impostor = drive_log_factory(steering_norm=steering, width=84, height=47, run_id="run1")
    drive = source.sections_of(impostor)
    assert not drive.from_dataset
    assert "its run course/run1 is another file" in drive.source
    # a memory taught from the dataset takes it along: repeat and eval find the same sections
    dataset_memory = build_memory(runs[2], label_config=source)
    assert dataset_memory.meta["sections"]["from_dataset"]  # found by its sha256
    again = SectionSource.from_memory_meta(dataset_memory.meta)
    assert again.dataset is not None
    assert again.dataset.root == per_course


def test_the_sections_must_cover_the_drive(
    labelled: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    dataset, runs = labelled
    data = read_dataset(dataset)
    broken = tmp_path / "broken"
    sections = data.sections[data.sections.section_index != 1]  # a hole in every run
    write_dataset(broken, info=data.info, drives=data.drives, sections=sections, frames=data.frames)
    with pytest.raises(EvalError, match=r"do not cover the drive's 110 frames .* re-label"):
        load_repeat_run(runs[0], label_config=SectionSource.from_dataset(broken))


@pytest.fixture
def seqslam_json(tmp_path: Path) -> Path:
    path = tmp_path / "seqslam.json"
    save_baseline(path, SeqSLAMCalibration(threshold=0.6, mean_score=1.0, pairs=(), scores=()))
    return path


def test_eval_cli_says_and_records_the_datasets_sections(
    labelled: tuple[Path, list[Path]], seqslam_json: Path, tmp_path: Path
) -> None:
    import json

    dataset, runs = labelled
    out = tmp_path / "out"
    args = ["eval", "-m", str(seqslam_json), "--teach", str(runs[0]), "--repeat", str(runs[2])]
    result = runner.invoke(app, [*args, "--dataset", str(dataset), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert f"sections: from dataset {dataset} (refined ends)\n" in result.output
    results = json.loads((out / "results.json").read_text())
    assert results["sections"]["pairs"]["course:run0->run2"] == {
        "teach": f"from dataset {dataset} (refined ends)",
        "repeat": f"from dataset {dataset} (refined ends)",
    }
    run = json.loads((out / "runs/seqslam/course_run0_to_run2.json").read_text())
    truth = _dataset_ranges(dataset, "run2")
    assert [(s["end_start"], s["stop"]) for s in run["report"]["sections"]] == [
        (stop - 15, stop) for _, stop in truth
    ]
    # without --dataset: the paper's rule, said as much
    result = runner.invoke(app, [*args, "-q"])
    assert result.exit_code == 0, result.output
    assert "sections: the paper's rule (default)\n" in result.output


def test_a_drive_too_short_for_its_sections_gets_the_reason_and_the_fix(
    drive_log_factory: Callable[..., Path], seqslam_json: Path
) -> None:
    steering = steering_profile([("straight", 30), ("left", 6), ("straight", 30)])
    a = drive_log_factory(steering_norm=steering, width=84, height=47, seed=1, run_id="a")
    b = drive_log_factory(steering_norm=steering, width=84, height=47, seed=2, run_id="b")
    args = ["eval", "-m", str(seqslam_json), "--teach", str(a), "--repeat", str(b), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    assert result.output.startswith("error: ")
    assert result.output.count("\n") == 1  # one line
    message = result.output
    assert "section 1 (left, frames 30..35) has 6 frames, fewer than the 10" in message
    assert "sections: the paper's rule (default)" in message
    assert "--min-section-frames 25" in message
    assert "end 15 + window 10" in message
    assert "--dataset DATASET" in message
    assert "longer drive" in message
    # the fix works, and the command says which rule it used
    result = runner.invoke(app, [*args, "--min-section-frames", "10"])
    assert result.exit_code == 0, result.output
    assert "sections: label rule paper, min_section_frames=10 (label options)\n" in result.output
    # a repeat run shorter than one window
    short = drive_log_factory(n_frames=8, width=84, height=47, run_id="c")
    with pytest.raises(EvalError, match=r"8 frames are fewer than one 10-frame window"):
        load_repeat_run(short)


@pytest.mark.parametrize("command", ["teach", "eval", "repeat"])
def test_help_says_which_sections_are_used(command: str) -> None:
    result = runner.invoke(app, [command, "--help"], terminal_width=200)
    assert result.exit_code == 0
    text = _flat(result.output)
    assert "Sections: with --dataset, a run the dataset holds" in text
    assert "ends refined by `drivelog label --refine-ends` included" in text
    assert "'sections: from dataset D (refined ends)'" in text
    assert "'sections: the paper's rule (default)'" in text
    for flag in ("--min-section-frames", "--smooth-frames", "--merge-gap-frames", "--calibrate"):
        assert flag in text


def test_split_run_gets_the_drive_logs_rule_inputs(
    labelled: tuple[Path, list[Path]],
) -> None:
    # the sections of a rule-cut drive are split_run's on the drive's own steering
    _, runs = labelled
    from drivelog.io.drive_log import DriveLogReader

    with DriveLogReader(runs[1]) as reader:
        steering = reader.controls().steering_norm
    assert split_drive_log(runs[1], None) == split_run(steering, LabelConfig())


def test_a_tapped_lap_needs_the_heading_rule_and_says_so(
    drive_log_factory: Callable[..., Path], seqslam_json: Path, tmp_path: Path
) -> None:
    from tests.label.pulses import LAP, pulse_density, smooth_profile

    fps = 20.0
    smooth = smooth_profile(LAP, fps=fps)
    laps = [
        drive_log_factory(
            steering_norm=pulse_density(smooth, seed=seed),
            fps=fps,
            cameras=("center",),
            width=84,
            height=47,
            seed=seed,
            run_id=f"lap{seed}",
        )
        for seed in (0, 1)
    ]
    memory = tmp_path / "lap.npz"
    result = runner.invoke(app, ["teach", str(laps[0]), "-o", str(memory), "-q"])
    assert result.exit_code == 1
    assert "frames, fewer than the 10 a memory entry needs" in result.output
    assert "--rule heading for pulsed or weak steering" in result.output
    # the heading rule finds the lap's turns; its chicane leaves a 7-frame straight between a
    # left and a right turn, which the message says how to absorb
    heading = ["teach", str(laps[0]), "-o", str(memory), "--rule", "heading", "-q"]
    result = runner.invoke(app, heading)
    assert result.exit_code == 1
    assert "(straight, frames 242..248) has 7 frames" in result.output
    assert "sections: label rule heading (label options)" in result.output
    assert "--rule heading for" not in result.output  # it is in use already
    assert "--min-section-frames 25" in result.output
    result = runner.invoke(app, [*heading[:-1], "--min-section-frames", "10"])
    assert result.exit_code == 0, result.output
    assert "sections: label rule heading, min_section_frames=10 (label options)\n" in (
        result.output
    )
    # the smooth lap's turns, the chicane's straight split between its two turns
    assert read_memory_sequence(memory) == (
        *("straight", "left", "straight", "right", "straight"),
        *("left", "right", "straight", "right", "straight"),
    )
    args = ["eval", "-m", str(seqslam_json), "--teach", str(memory), "--repeat", str(laps[1])]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output  # the memory's rule cuts the repeat run too
    assert (
        "sections of course:lap0->lap1: repeat label rule heading, min_section_frames=10 "
        "(the memory's, as taught)\n"
    ) in result.output


def read_memory_sequence(path: Path) -> tuple[str, ...]:
    from drivelog.io.memory import read_memory

    return read_memory(path).sequence
