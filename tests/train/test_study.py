"""`drivelog study`: the grid file, and a real (tiny) study from drive logs to the study table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import EvalError
from drivelog.train.study import parse_grid, read_grid, run_study
from tests.factories import make_drive_log, steering_profile

EXAMPLE = Path(__file__).resolve().parents[2] / "examples/study.toml"
COURSE = [("straight", 45), ("left", 40), ("straight", 45)]


def grid(**changes: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "base": {"train": {"epochs": 1, "max_steps": 2, "threads": 1}, "model": {"filters": 8}},
        "config": [{"name": "lstm"}, {"name": "dense", "preset": "dense"}],
        "pair": [{"name": "test", "teach": "test-a.mcap", "repeat": "test-b.mcap"}],
    }
    data.update(changes)
    return data


def test_the_example_grid_parses() -> None:
    study = read_grid(EXAMPLE)
    names = [e.name for e in study.entries]
    assert names[0] == "cnn-lstm"
    assert "naive-classifier" in names
    assert study.baselines == ("seqslam",)
    entry = {e.name: e for e in study.entries}["embedding-25"]
    assert entry.train.model.embedding == 25
    assert entry.train.epochs == 2  # from [base]
    assert [p.name for p in study.pairs] == ["test-1", "test-2"]
    assert study.pairs[0].teach == EXAMPLE.parent / "../sim-test/drives/test-c00-r0.mcap"


def test_overrides_merge_base_preset_and_entry(tmp_path: Path) -> None:
    config = {
        "name": "x",
        "preset": "transformer",
        "model": {"embedding": 25},
        "train": {"seed": 3},
    }
    study = parse_grid(grid(config=[config]), base_dir=tmp_path, where="g.toml")
    (entry,) = study.entries
    assert entry.train.model.differentiator == "transformer"
    assert entry.train.model.embedding == 25
    assert entry.train.model.filters == 8  # [base] model
    assert (entry.train.seed, entry.train.max_steps) == (3, 2)
    assert study.to_dict()["configs"][0]["overrides"]["preset"] == "transformer"


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"extra": 1}, "unknown key.*extra"),
        ({"config": []}, r"no \[\[config\]\] tables"),
        ({"config": [{"name": "a b"}]}, "needs a name of letters"),
        ({"config": [{"name": "a"}, {"name": "a"}]}, "used twice: a"),
        ({"config": [{"name": "a", "colour": 1}]}, "config a has unknown key.*colour"),
        ({"config": [{"name": "a", "preset": "nope"}]}, "config a: unknown model 'nope'"),
        (
            {"config": [{"name": "a", "model": {"layerz": 4}}]},
            "config a: .*unknown key.*layerz; valid keys are extractor",
        ),
        ({"config": [{"name": "a", "train": {"model": {}}}]}, "put model fields under model"),
        ({"baselines": ["orb"]}, "baselines must be a list drawn from"),
        ({"pair": [{"teach": "a.mcap"}]}, "pair 1 needs both teach and repeat"),
    ],
)
def test_grid_errors_name_the_entry(changes: dict[str, Any], message: str, tmp_path: Path) -> None:
    with pytest.raises(EvalError, match=message):
        parse_grid(grid(**changes), base_dir=tmp_path, where="g.toml")


def test_a_grid_with_missing_drives_fails_before_training(tmp_path: Path) -> None:
    path = tmp_path / "g.toml"
    path.write_text(
        '[[config]]\nname = "a"\n[[pair]]\nteach = "gone-a.mcap"\nrepeat = "gone-b.mcap"\n'
    )
    result = CliRunner().invoke(app, ["study", str(tmp_path), "--grid", str(path), "-o", "x"])
    assert result.exit_code == 1
    assert "2 drive log(s) of the [[pair]] tables do not exist" in result.output
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_a_tiny_study_from_drive_logs_to_the_table(tmp_path: Path) -> None:
    from drivelog.label import LabelConfig, label_drives
    from drivelog.pairs.build import build_pairs
    from drivelog.pairs.config import PairsConfig

    for course, offset in (("c1", 0), ("c2", 10)):
        for run, seed in (("a", 1), ("b", 2)):
            make_drive_log(
                path=tmp_path / "drives" / f"{course}-{run}.mcap",
                steering_norm=steering_profile(COURSE),
                width=84,
                height=47,
                course_id=course,
                run_id=run,
                seed=seed + offset,
            )
    for run, seed in (("a", 5), ("b", 6)):
        make_drive_log(
            path=tmp_path / f"test-{run}.mcap",
            steering_norm=steering_profile(COURSE),
            width=84,
            height=47,
            course_id="t",
            run_id=run,
            seed=seed,
        )
    label_drives([tmp_path / "drives"], tmp_path / "dataset", LabelConfig())
    build_pairs(tmp_path / "dataset", PairsConfig(augment=()))
    study = parse_grid(grid(baselines=["seqslam"]), base_dir=tmp_path, where="grid")
    result = run_study(tmp_path / "dataset", study, tmp_path / "out")
    assert [r.name for r in result.rows] == ["lstm", "dense", "seqslam"]
    assert result.pairs == ("test",)
    for row in result.rows:
        assert 0.0 <= row.scores["test"] <= 1.0
    assert result.rows[0].steps == 2
    assert result.rows[0].val_auroc is not None
    assert result.rows[2].val_loss is None
    out = tmp_path / "out"
    assert (out / "models/lstm/best.pt").is_file()
    assert (out / "seqslam.json").is_file()
    assert (out / "eval/runs/dense/test.png").is_file()
    table = (out / "study.md").read_text()
    assert table.splitlines()[0].startswith("| configuration | test | mean | passed")
    assert json.loads((out / "study.json").read_text())["rows"][1]["name"] == "dense"
    assert (out / "study.csv").read_text().splitlines()[0].startswith("configuration,test,mean")
