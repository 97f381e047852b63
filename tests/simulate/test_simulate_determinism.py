"""`drivelog simulate` twice with the same config and seed: the same drive logs, previews and
manifest, byte for byte."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from tests.determinism import assert_same_outputs


def test_simulate_twice_writes_the_same_bytes(tmp_path: Path) -> None:
    runner = CliRunner()
    for out in ("out-1", "out-2"):
        args = ["simulate", "-o", str(tmp_path / out), "--world", "driveway", "--courses", "1"]
        args += ["--runs", "1", "--sections", "2", "--image-size", "84x47", "--seed", "3"]
        result = runner.invoke(app, [*args, "--preview", "-q"])
        assert result.exit_code == 0, result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"simulate.json", "driveway-c00/r0.mcap", "driveway-c00/r0.preview.png"} <= set(files)
