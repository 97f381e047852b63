"""`drivelog train steer` and `drivelog repeat` twice on the same inputs and seed: the same run
folder (checkpoints, metrics, curve) and the same repeat MCAP, byte for byte; the seconds and
frames/s go to the run's ``timings.json`` (the one file that may differ)."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from tests.determinism import assert_same_outputs
from tests.navigate.conftest import Course

runner = CliRunner()


def test_train_steer_twice_writes_the_same_bytes(dataset: Path, tmp_path: Path) -> None:
    for out in ("out-1", "out-2"):
        args = ["train", "steer", str(dataset), "-o", str(tmp_path / out), "--filters", "8"]
        args += ["--layers", "2", "--embedding", "8", "--hidden", "8", "--epochs", "2"]
        args += ["--max-steps", "3", "--batch-size", "8", "--threads", "1", "--precision", "fp32"]
        result = runner.invoke(app, [*args, "-q"])
        assert result.exit_code == 0, result.output
        assert "frames/s" in result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"best.pt", "last.pt", "metrics.jsonl", "metrics.csv", "training-curve.png"} <= set(
        files
    )
    assert "seconds" not in files["metrics.jsonl"].decode()
    timings = json.loads((tmp_path / "out-1" / "timings.json").read_text())
    assert [t["epoch"] for t in timings["epochs"]] == [1]
    assert timings["epochs"][0]["examples_per_s"] > 0


def test_repeat_twice_writes_the_same_bytes(
    course: Course, mcn_checkpoint: Path, steer_checkpoint: Path, tmp_path: Path
) -> None:
    for out in ("out-1", "out-2"):
        args = ["repeat", str(course.repeat), "-o", str(tmp_path / out / "repeat.mcap")]
        args += ["--memory", str(course.memory_path), "--model", str(mcn_checkpoint)]
        result = runner.invoke(app, [*args, "--steer", str(steer_checkpoint), "-q"])
        assert result.exit_code in (0, 3), result.output
        assert "frames/s" in result.output
    assert set(assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")) == {"repeat.mcap"}
