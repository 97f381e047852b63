"""`drivelog train`: the group, its default command, help and errors."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from cli.commands.train import ModelName, TrainGroup, train_app
from drivelog.model.config import PRESETS


def test_the_group_defaults_to_the_mcn() -> None:
    assert TrainGroup.default_command == "mcn"
    assert train_app.info.cls is TrainGroup
    assert [m.value for m in ModelName] == list(PRESETS)


def test_help_teaches() -> None:
    runner = CliRunner()
    group = runner.invoke(app, ["train", "--help"])
    assert group.exit_code == 0
    assert "mcn" in group.output
    command = runner.invoke(app, ["train", "mcn", "--help"])
    assert command.exit_code == 0
    for text in ("--max-minutes", "--resume", "--model", "remMEM", "Examples", "--input-norm"):
        assert text in command.output, text


def test_a_missing_dataset_is_one_line_and_exit_1(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["train", str(tmp_path / "nowhere"), "-o", str(tmp_path)])
    assert result.exit_code == 1
    assert "error:" in result.output
    assert "no frames/manifest.json" in result.output
    assert "Traceback" not in result.output


def test_an_unknown_model_is_a_usage_error(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["train", str(tmp_path), "-o", str(tmp_path), "--model", "gru"]
    )
    assert result.exit_code == 2
    assert "gru" in result.output
