"""`drivelog pairs build | stats | show | verify` through the CLI."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import pyarrow.parquet as pq
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.shards import PAIRS_SECTIONS_COLUMNS, PAIRS_SECTIONS_PATH
from drivelog.io.dataset import write_table
from drivelog.pairs import pairs_stats

if TYPE_CHECKING:
    from collections.abc import Callable

runner = CliRunner()


def test_build_warns_about_sections_without_negatives_and_exits_3(
    small_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    result = runner.invoke(app, ["pairs", "build", str(root), "-q", "-j", "1"])
    assert result.exit_code == 3, result.output
    assert "12,312: 4,536 positive" in result.output
    assert "warning: 2 section(s) have no negatives" in result.output
    assert "alpha#1, alpha+mirror#1" in result.output


def test_the_group_builds_by_default_and_options_map_to_the_config(
    small_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    result = runner.invoke(
        app,
        [
            "pairs",
            str(root),
            "-q",
            "--augment",
            "none",
            "--negatives-reach-back",
            "--split",
            "run",
            "--seed",
            "4",
            "--batch-size",
            "4",
        ],
    )
    assert result.exit_code == 0, result.output
    stats = pairs_stats(root)
    assert stats.config["split"] == "run"
    assert stats.config["seed"] == 4
    assert stats.config["batch_size"] == 4
    assert stats.config["augment"] == []
    assert stats.mismatches == ()
    assert sorted(stats.split["val_runs"]) == ["alpha", "beta"]
    assert all(len(v) == 1 for v in stats.split["val_runs"].values())  # 1 of 3 runs each


def test_build_errors_are_one_line(tmp_path: Path) -> None:
    result = runner.invoke(app, ["pairs", "build", str(tmp_path)])
    assert result.exit_code == 1
    assert result.output.startswith("error: ")
    assert "not a drivelog dataset" in result.output
    assert len(result.output.strip().splitlines()) == 1
    result = runner.invoke(app, ["pairs", "build", str(tmp_path), "--size", "47"])
    assert result.exit_code == 1
    assert "error: size '47' is not HEIGHTxWIDTH" in result.output
    result = runner.invoke(app, ["pairs", "build", str(tmp_path), "--augment", "flip"])
    assert "unknown augmenter(s) flip" in result.output


def test_stats_by_section_and_course(built_dataset: Path) -> None:
    result = runner.invoke(app, ["pairs", "stats", str(built_dataset)])
    assert result.exit_code == 0, result.output
    assert "docs/spec.md §5: 4 courses x 3.5 sections" in result.output
    assert "expected 12,312, found 12,312" in result.output
    assert "2 section(s) without negatives" in result.output
    result = runner.invoke(app, ["pairs", "stats", str(built_dataset), "--by", "course"])
    assert result.exit_code == 0
    assert "alpha+mirror" in result.output
    result = runner.invoke(app, ["pairs", "stats", str(built_dataset), "--by", "run"])
    assert result.exit_code == 1
    assert "error: --by 'run'" in result.output


def test_stats_exits_3_when_counts_break_the_formula(
    built_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(built_dataset)
    sections = pq.read_table(root / PAIRS_SECTIONS_PATH).to_pandas()
    first = (sections["course_id"] == "beta") & (sections["section_index"] == 0)
    sections.loc[first & (sections["run_id"] == "run0"), "end_start_frame"] -= 1  # a 7th window
    write_table(root / PAIRS_SECTIONS_PATH, sections, PAIRS_SECTIONS_COLUMNS, {})
    result = runner.invoke(app, ["pairs", "stats", str(root)])
    assert result.exit_code == 3
    assert "warning: beta section 0: 324 positives, 648 negatives; docs/spec.md §5 gives 361" in (
        result.output
    )


def test_show_writes_a_contact_sheet(built_dataset: Path, tmp_path: Path) -> None:
    output = tmp_path / "sheet.png"
    result = runner.invoke(
        app, ["pairs", "show", str(built_dataset), "-o", str(output), "--negatives", "4"]
    )
    assert result.exit_code == 0, result.output
    assert "7 pairs" in result.output
    image = cv2.imread(str(output))
    assert image is not None
    assert image.shape[0] > 800
    assert image.shape[1] > 1000
    result = runner.invoke(
        app, ["pairs", "show", str(built_dataset), "-o", str(output), "--split", "nope"]
    )
    assert result.exit_code == 1
    assert "error: unknown split 'nope'; use train or val" in result.output
