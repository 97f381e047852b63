"""`drivelog repeat`: the run's true sections come from the dataset that holds it (or that the
memory was taught from), and a drive of other cameras than the model is refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import NavigateError
from drivelog.evaluate.sections import SectionSource
from drivelog.evaluate.teach import build_memory
from drivelog.io.dataset import read_dataset, write_dataset
from drivelog.io.memory import write_memory
from drivelog.model.mcn_scorer import load_scorer
from drivelog.navigate.navigator import Navigator
from drivelog.navigate.repeat import repeat_drive_log
from drivelog.navigate.steer_checkpoint import load_steer_model
from tests.factories import make_drive_log, steering_profile
from tests.navigate.conftest import COURSE, HEIGHT, WIDTH, Course

runner = CliRunner()
SHIFT = 3  # frames the shifted dataset moves run1's first section end earlier


@pytest.fixture(scope="module")
def shifted(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The navigate dataset with run1's first section end moved `SHIFT` frames earlier, written
    by the dataset writer (the drives are found by their sha256)."""
    data = read_dataset(dataset)
    sections = data.sections.copy()
    first = (sections.run_id == "run1") & (sections.section_index == 0)
    second = (sections.run_id == "run1") & (sections.section_index == 1)
    sections.loc[first, "stop_frame"] -= SHIFT
    sections.loc[second, "start_frame"] -= SHIFT
    for rows in (first, second):
        sections.loc[rows, "n_frames"] = sections.stop_frame[rows] - sections.start_frame[rows]
        sections.loc[rows, "end_start_frame"] = sections.stop_frame[rows] - 15
        sections.loc[rows, "buffer_start_frame"] = sections.end_start_frame[rows] - 10
    root = tmp_path_factory.mktemp("shifted") / "dataset"
    write_dataset(
        root,
        info=data.info,
        drives=data.drives,
        sections=pd.DataFrame(sections),
        frames=data.frames,
    )
    return root


def test_repeat_scores_against_the_datasets_sections(
    dataset: Path,
    shifted: Path,
    mcn_checkpoint: Path,
    steer_checkpoint: Path,
    tmp_path: Path,
) -> None:
    run1 = read_dataset(dataset).drive_path("course", "run1")
    rule_stop = 52  # run1 drives every section 2 frames longer: straight 52, left 42, ...
    teach = read_dataset(dataset).drive_path("course", "run0")
    memory = build_memory(
        teach, label_config=SectionSource.from_dataset(shifted), height=HEIGHT, width=WIDTH
    )
    memory_path = tmp_path / "memory.npz"
    write_memory(memory_path, memory)
    kwargs = {"memory": memory_path, "model": mcn_checkpoint, "steer": steer_checkpoint}
    plain = repeat_drive_log(run1, tmp_path / "plain.mcap", sections=SectionSource(), **kwargs)
    assert plain.sections[0].switch.section_stop == rule_stop
    assert plain.sections_source == "the paper's rule (default)"
    given = repeat_drive_log(
        run1, tmp_path / "given.mcap", sections=SectionSource.from_dataset(shifted), **kwargs
    )
    assert given.sections[0].switch.section_stop == rule_stop - SHIFT
    assert given.sections[1].switch.section_start == rule_stop - SHIFT
    assert given.sections_source == f"from dataset {shifted}"
    # by default, the dataset the memory was taught from
    default = repeat_drive_log(run1, tmp_path / "default.mcap", **kwargs)
    assert default.summary() == {**given.summary(), "run": str(run1)}
    # the CLI says which, and records it
    out = tmp_path / "cli.mcap"
    args = ["repeat", str(run1), "-o", str(out), "--memory", str(memory_path)]
    args += ["--model", str(mcn_checkpoint), "--steer", str(steer_checkpoint), "-q"]
    result = runner.invoke(app, [*args, "--dataset", str(shifted)])
    assert result.exit_code == 0, result.output
    assert f"sections: from dataset {shifted}\n" in result.output
    result = runner.invoke(app, [*args, "--min-section-frames", "5", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["sections_source"] == ("label rule paper, min_section_frames=5 (label options)")
    assert summary["sections"][0]["section_stop"] == rule_stop


@pytest.fixture(scope="module")
def mono_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_drive_log(
        path=tmp_path_factory.mktemp("mono") / "mono.mcap",
        steering_norm=steering_profile(COURSE),
        cameras=("center",),
        width=96,
        height=64,
        seed=13,
        run_id="mono",
    )


def test_a_mono_run_for_a_stereo_model_is_refused_in_one_line(
    course: Course,
    mono_run: Path,
    mcn_checkpoint: Path,
    steer_checkpoint: Path,
    tmp_path: Path,
) -> None:
    out = tmp_path / "out.mcap"
    with pytest.raises(
        NavigateError,
        match=(
            r"the model \S+mcn\.pt \(and memory \S+memory\.npz\) takes 6 channels \(stereo\), "
            r"the drive log \S+mono\.mcap has 3 \(mono, camera center\): use a model trained on "
            r"mono drives, or ingest the recording with both cameras"
        ),
    ):
        repeat_drive_log(
            mono_run, out, memory=course.memory_path, model=mcn_checkpoint, steer=steer_checkpoint
        )
    assert not out.exists()
    args = ["repeat", str(mono_run), "-o", str(out), "--memory", str(course.memory_path)]
    args += ["--model", str(mcn_checkpoint), "--steer", str(steer_checkpoint), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    assert result.output.startswith("error: ")
    assert result.output.count("\n") == 1
    assert "takes 6 channels (stereo)" in result.output


def test_a_mono_memory_for_a_stereo_mcn_names_both(
    mono_run: Path, mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    memory = build_memory(mono_run, height=HEIGHT, width=WIDTH)
    with pytest.raises(
        NavigateError,
        match=(
            r"the MCN \S+ takes 6 channels \(stereo\), memory \S+mono\.mcap has 3 \(mono, camera "
            r"center\): use a model trained on mono drives"
        ),
    ):
        Navigator(memory, load_scorer(mcn_checkpoint), load_steer_model(steer_checkpoint))
