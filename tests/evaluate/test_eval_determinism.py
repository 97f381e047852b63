"""`drivelog train`, `teach`, `eval` and `study` twice on the same inputs and seeds: the same
checkpoints, metrics, memory, results tables, per-run JSON and PNG plots, byte for byte; the
seconds go to ``timings.json`` (the one file that may differ)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.evaluate.seqslam import SeqSLAMCalibration, save_baseline
from drivelog.model.checkpoint import save_checkpoint
from drivelog.model.config import MCNConfig
from drivelog.model.mcn import build_model
from drivelog.train.config import TrainConfig
from tests.determinism import assert_same_outputs
from tests.factories import make_drive_log, steering_profile

COURSE = [("straight", 45), ("left", 40), ("straight", 45)]
runner = CliRunner()


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two runs of a course and two of a test course, 84 x 47."""
    root = tmp_path_factory.mktemp("determinism-drives")
    for course, offset in (("c1", 0), ("t", 10)):
        for run, seed in (("a", 1), ("b", 2)):
            make_drive_log(
                path=root / course / f"{run}.mcap",
                steering_norm=steering_profile(COURSE),
                width=84,
                height=47,
                course_id=course,
                run_id=run,
                seed=seed + offset,
            )
    return root


def test_teach_and_eval_twice_write_the_same_bytes(drives: Path, tmp_path: Path) -> None:
    import torch

    torch.set_num_threads(1)
    config = MCNConfig(channels=6, height=16, width=24, filters=8, layers=2, embedding=8, hidden=6)
    mcn = save_checkpoint(
        tmp_path / "mcn.pt", model=build_model(config, seed=0), train_config=TrainConfig(config)
    )
    seqslam = tmp_path / "seqslam.json"
    save_baseline(seqslam, SeqSLAMCalibration(threshold=0.6, mean_score=1.0, pairs=(), scores=()))
    for out in (tmp_path / "out-1", tmp_path / "out-2"):
        memory = out / "memory.npz"
        result = runner.invoke(app, ["teach", str(drives / "t/a.mcap"), "-o", str(memory), "-q"])
        assert result.exit_code == 0, result.output
        args = ["eval", "-m", str(mcn), "-m", str(seqslam), "-o", str(out / "eval"), "-q"]
        args += ["--teach", str(drives / "t/a.mcap"), "--repeat", str(drives / "t/b.mcap")]
        args += ["--teach", str(drives / "c1/b.mcap"), "--repeat", str(drives / "c1/a.mcap")]
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"memory.npz", "eval/results.json", "eval/results.md", "eval/results.csv"} <= set(files)
    assert sum(name.endswith(".png") for name in files) == 4
    timings = json.loads((tmp_path / "out-1/eval/timings.json").read_text())
    assert len(timings["rows"]) == 4
    assert all(r["seconds"] >= 0 for r in timings["rows"])


@pytest.fixture(scope="module")
def dataset(drives: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Course c1 labelled, with pair shards at 16 x 24."""
    from drivelog.label import LabelConfig, label_drives
    from drivelog.pairs.build import build_pairs
    from drivelog.pairs.config import PairsConfig

    root = tmp_path_factory.mktemp("determinism-dataset") / "dataset"
    label_drives([drives / "c1"], root, LabelConfig())
    build_pairs(root, PairsConfig(height=16, width=24, augment=()))
    return root


def test_train_twice_writes_the_same_bytes(dataset: Path, tmp_path: Path) -> None:
    for out in ("out-1", "out-2"):
        args = ["train", str(dataset), "-o", str(tmp_path / out), "--filters", "8", "--layers"]
        args += ["2", "--embedding", "8", "--hidden", "6", "--max-steps", "3", "--threads", "1"]
        result = runner.invoke(app, [*args, "--precision", "fp32", "--no-keep-freed-memory", "-q"])
        assert result.exit_code == 0, result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"best.pt", "last.pt", "metrics.jsonl", "metrics.csv", "training-curve.png"} <= set(
        files
    )
    timings = json.loads((tmp_path / "out-1" / "timings.json").read_text())
    assert timings["epochs"][0]["train_seconds"] > 0


def test_a_study_twice_writes_the_same_bytes(drives: Path, dataset: Path, tmp_path: Path) -> None:
    grid = tmp_path / "grid.toml"
    grid.write_text(
        "[base]\n"
        "train = { epochs = 1, max_steps = 2, threads = 1, keep_freed_memory = false }\n"
        "model = { height = 16, width = 24, filters = 8, layers = 2, embedding = 8, hidden = 6 }\n"
        '[[config]]\nname = "lstm"\n'
        f'[[pair]]\nteach = "{drives / "t/a.mcap"}"\nrepeat = "{drives / "t/b.mcap"}"\n'
    )
    for out in ("out-1", "out-2"):
        args = ["study", str(dataset), "--grid", str(grid), "-o", str(tmp_path / out), "-q"]
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"study.json", "models/lstm/best.pt", "eval/results.json"} <= set(files)
    row = json.loads(files["study.json"])["rows"][0]
    assert row["checkpoint"] == "models/lstm/best.pt"
    assert "lstm" in json.loads((tmp_path / "out-1/timings.json").read_text())["train_minutes"]
