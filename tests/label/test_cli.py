"""`drivelog label` and `drivelog plot` through the CLI (typer's CliRunner)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from cli.app import app
from drivelog.io.dataset import read_dataset
from drivelog.label import LabelConfig
from tests.label.conftest import write_course, write_future_drive_log

runner = CliRunner()


def test_label_a_consistent_course_exits_0_and_prints_the_summary(tmp_path: Path) -> None:
    write_course(tmp_path / "drives", shifts=(0, 4))
    result = runner.invoke(
        app,
        [
            "label",
            str(tmp_path / "drives"),
            "-o",
            str(tmp_path / "ds"),
            "-q",
            "--smooth-frames",
            "3",
        ],
    )
    assert result.exit_code == 0, result.output
    out = " ".join(result.stdout.split())
    assert "S L S R S" in out
    assert "smoothing (3 frames) changed 10 sections" in out
    assert "2 runs (2 ok, 0 inconsistent, 0 unusable), 10 sections, 500 frames" in out
    info = read_dataset(tmp_path / "ds").info
    assert LabelConfig.from_dict(info["label"]) == LabelConfig(smooth_frames=3)


def test_label_lists_disagreeing_runs_and_exits_3(course_folder: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["label", str(course_folder), "-o", str(tmp_path / "ds"), "-q"])
    assert result.exit_code == 3, result.output
    assert "warning: course c1 run r3: sections S L S R S R S, expected S L S R S" in " ".join(
        result.stderr.split()
    )
    assert "inconsistent" in result.stdout
    drives = read_dataset(tmp_path / "ds").drives
    assert list(drives[drives.run_id == "r3"].status) == ["inconsistent"]


def test_label_align_and_refine_ends_report_what_they_did(
    course_folder: Path, tmp_path: Path
) -> None:
    result = runner.invoke(
        app,
        ["label", str(course_folder), "-o", str(tmp_path / "ds"), "-q", "--align", "--refine-ends"],
    )
    assert result.exit_code == 0, result.output
    out = " ".join(result.stdout.split())
    assert "--align repaired 1 sections" in out
    assert "course c1 run r3: section 4 (straight, frames 190-199, 10 frames) merged" in out
    assert "end of section 0 moved -4 frames (64 -> 60)" in out
    assert "offset between runs' ends" in out


def test_label_errors_are_one_line_with_exit_1(tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["label", str(tmp_path / "nope.mcap"), "-o", str(tmp_path / "d"), "-q"]
    )
    assert result.exit_code == 1
    assert (
        result.stderr.strip()
        == f"error: {tmp_path / 'nope.mcap'}: no such drive log file or folder"
    )
    bad = runner.invoke(
        app, ["label", str(tmp_path), "-o", str(tmp_path / "d"), "--turn-threshold", "95"]
    )
    assert bad.exit_code == 1
    assert (
        "error: label parameters: thresholds must satisfy 0 < turn_threshold (95.0)" in bad.stderr
    )


def test_label_refuses_an_unknown_drive_log_version(tmp_path: Path) -> None:
    path = write_future_drive_log(tmp_path / "future.mcap")
    result = runner.invoke(app, ["label", str(path), "-o", str(tmp_path / "d"), "-q"])
    assert result.exit_code == 1
    assert result.stderr.startswith(
        f"error: {path}: drive log format version 99 is not supported (this drivelog reads "
        "version 1 or 2); re-ingest the original recording"
    )
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n")
    result = runner.invoke(app, ["label", str(junk), "-o", str(tmp_path / "d"), "-q"])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"error: {junk}: not a readable MCAP file")


def test_a_long_output_path_is_printed_whole_on_one_line(
    course_folder: Path, tmp_path: Path
) -> None:
    # rich breaks lines at the terminal's width (80 columns when piped) unless told not to: a
    # path cut in two cannot be copied or read by a script
    ds = tmp_path / "ds"
    runner.invoke(app, ["label", str(course_folder), "-o", str(ds), "-q"])
    out = tmp_path / ("a-folder-name-long-enough-to-pass-eighty-columns-" * 2) / "course.png"
    result = runner.invoke(app, ["plot", "course", str(ds), "c1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert len(f"wrote {out}") > 120
    assert f"wrote {out}\n" in result.stdout


def test_plot_sections_and_course(course_folder: Path, tmp_path: Path) -> None:
    runner.invoke(app, ["label", str(course_folder), "-o", str(tmp_path / "ds"), "-q"])
    run = course_folder / "c1-r0.mcap"
    result = runner.invoke(app, ["plot", "sections", str(run), "-o", str(tmp_path / "s.png")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"
    result = runner.invoke(
        app,
        [
            "plot",
            "sections",
            str(run),
            "-o",
            str(tmp_path / "d.png"),
            "--dataset",
            str(tmp_path / "ds"),
        ],
    )
    assert result.exit_code == 0, result.output
    result = runner.invoke(
        app, ["plot", "course", str(tmp_path / "ds"), "c1", "-o", str(tmp_path / "c.png")]
    )
    assert result.exit_code == 0, result.output
    assert f"wrote {tmp_path / 'c.png'}" in result.stdout
    missing = runner.invoke(
        app, ["plot", "course", str(tmp_path / "ds"), "zz", "-o", str(tmp_path / "c.png")]
    )
    assert missing.exit_code == 1
    assert "no course 'zz'" in missing.stderr
    nodata = runner.invoke(
        app, ["plot", "course", str(tmp_path), "c1", "-o", str(tmp_path / "c.png")]
    )
    assert nodata.exit_code == 1
    assert "not a drivelog dataset" in nodata.stderr
    assert np.frombuffer((tmp_path / "c.png").read_bytes()[:4], np.uint8)[0] == 0x89
