"""`drivelog pairs build` (and `pairs show`) twice on the same dataset: the same frame shards,
pair shards, manifests and contact sheet, byte for byte; the seconds go to pairs/timings.json."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from drivelog.label import LabelConfig, label_drives
from tests.determinism import assert_same_outputs
from tests.factories import make_drive_log, steering_profile

COURSE = [("straight", 45), ("left", 30), ("straight", 40)]


def test_pairs_build_twice_writes_the_same_bytes(tmp_path: Path) -> None:
    for run in range(2):
        make_drive_log(
            path=tmp_path / "drives" / f"r{run}.mcap",
            steering_norm=steering_profile(COURSE),
            course_id="c",
            run_id=f"r{run}",
            width=84,
            height=47,
            seed=run,
        )
    runner = CliRunner()
    for out in ("out-1", "out-2"):
        dataset = tmp_path / out / "dataset"
        label_drives([tmp_path / "drives"], dataset, LabelConfig())
        args = ["pairs", "build", str(dataset), "--size", "16x24", "--augment", "mirror,crop"]
        result = runner.invoke(app, [*args, "-j", "1", "-q"])
        assert result.exit_code in (0, 3), result.output
        assert " s" in result.stdout  # the time is printed
        sheet = tmp_path / out / "pairs.png"
        result = runner.invoke(app, ["pairs", "show", str(dataset), "-o", str(sheet)])
        assert result.exit_code == 0, result.output
    files = assert_same_outputs(tmp_path / "out-1", tmp_path / "out-2")
    assert {"dataset/frames/manifest.json", "dataset/pairs/manifest.json", "pairs.png"} <= set(
        files
    )
    timings = json.loads((tmp_path / "out-1/dataset/pairs/timings.json").read_text())
    assert timings["seconds"] > 0
