"""`drivelog teach` and `drivelog eval` as a user runs them: outputs, tables, JSON and errors."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.evaluate.seqslam import SeqSLAMCalibration, save_baseline
from drivelog.io.memory import read_memory
from tests.factories import steering_profile

COURSE = [("straight", 30), ("left", 25), ("straight", 31)]
runner = CliRunner()


@pytest.fixture
def runs(drive_log_factory: Callable[..., Path]) -> tuple[Path, Path]:
    steering = steering_profile(COURSE)
    a = drive_log_factory(steering_norm=steering, width=84, height=47, seed=1, run_id="a")
    b = drive_log_factory(steering_norm=steering, width=84, height=47, seed=2, run_id="b")
    return a, b


@pytest.fixture
def seqslam_json(tmp_path: Path) -> Path:
    path = tmp_path / "seqslam.json"
    save_baseline(path, SeqSLAMCalibration(threshold=0.6, mean_score=1.0, pairs=(), scores=()))
    return path


def test_cli_metric_defaults_are_the_metrics() -> None:
    from cli.commands.evaluate import METRIC_DEFAULTS
    from drivelog.evaluate.metric import MetricConfig

    defaults = MetricConfig().to_dict()
    assert {k: defaults[k] for k in METRIC_DEFAULTS} == METRIC_DEFAULTS


def test_cli_gate_default_is_one_second_of_the_teach_drive() -> None:
    from cli.commands.evaluate import GATE_OPEN_HELP, _teach_gate
    from drivelog.evaluate.progress_gate import OPEN_SECONDS, GateConfig, TeachGate

    assert _teach_gate(None) == TeachGate()
    assert _teach_gate(12) == GateConfig(open_frames=12)
    assert TeachGate().resolve(30.0).open_frames == 30
    assert TeachGate().resolve(19.99995).open_frames == 20  # a Donkey tub's 20 fps
    assert f"{OPEN_SECONDS:g}" == "1"
    assert "one second" in GATE_OPEN_HELP


def test_teach_writes_the_memory_and_lists_it(runs: tuple[Path, Path], tmp_path: Path) -> None:
    out = tmp_path / "memory.npz"
    result = runner.invoke(app, ["teach", str(runs[0]), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert "3 entries" in result.output
    assert "left" in result.output
    assert read_memory(out).sequence == ("straight", "left", "straight")


def test_teach_reports_each_ends_distinctiveness_and_the_gate(
    runs: tuple[Path, Path], seqslam_json: Path, tmp_path: Path
) -> None:
    out = tmp_path / "memory.npz"
    args = ["teach", str(runs[0]), "-o", str(out), "--model", str(seqslam_json), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert (
        "progress gate: opens 30 taught frames before each section's end" in result.output
    )  # 1 s at 30 fps
    assert "distinctiveness by seqslam" in result.output
    memory = read_memory(out)
    report = memory.meta["distinctiveness"]
    assert report["detector"] == "seqslam"
    assert len(report["sections"]) == 3
    assert all(isinstance(row["distinct"], bool) for row in report["sections"])
    assert memory.gate is not None
    assert memory.gate["open_frames"] == 30
    plain = tmp_path / "plain.npz"
    result = runner.invoke(app, ["teach", str(runs[0]), "-o", str(plain), "--no-gate", "-q"])
    assert result.exit_code == 0, result.output
    assert "progress gate: off (the paper's rule)" in result.output
    assert read_memory(plain).gate is None


def test_teach_takes_sections_and_size_from_a_dataset(
    runs: tuple[Path, Path], tmp_path: Path
) -> None:
    from drivelog.label import LabelConfig, label_drives

    dataset = tmp_path / "dataset"
    label_drives([runs[0]], dataset, LabelConfig(peak_threshold=100.0))
    (dataset / "frames").mkdir()
    (dataset / "frames/manifest.json").write_text(json.dumps({"height": 24, "width": 42}))
    out = tmp_path / "m.npz"
    args = ["teach", str(runs[0]), "-o", str(out), "--dataset", str(dataset), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert f"sections: from dataset {dataset}\n" in result.output
    memory = read_memory(out)
    assert memory.frame_shape == (6, 24, 42)
    assert memory.meta["label_config"]["peak_threshold"] == 100.0
    assert memory.meta["sections"]["from_dataset"]
    # run b is not in the dataset: the dataset's rule for its course cuts it
    result = runner.invoke(app, [*args[:1], str(runs[1]), *args[2:]])
    assert result.exit_code == 0, result.output
    assert (
        f"sections: label rule paper, peak_threshold=100 (dataset {dataset}'s config for "
        "course course)\n"
    ) in result.output
    # label options and --dataset at once: the dataset decides, say so
    result = runner.invoke(app, [*args, "--min-section-frames", "20"])
    assert result.exit_code == 1
    assert "decides the sections" in result.output


def test_teach_errors_are_one_line(tmp_path: Path) -> None:
    result = runner.invoke(app, ["teach", str(tmp_path / "none.mcap"), "-o", str(tmp_path / "m")])
    assert result.exit_code == 1
    assert result.output.startswith("error: ")
    assert "none.mcap: no such drive log file" in result.output


def test_eval_many_pairs_with_tables_and_outputs(
    runs: tuple[Path, Path], seqslam_json: Path, tmp_path: Path
) -> None:
    a, b = runs
    pairs = tmp_path / "pairs.toml"
    pairs.write_text(f'[[pair]]\nname = "back"\nteach = "{b.name}"\nrepeat = "{a.name}"\n')
    out = tmp_path / "out"
    args = ["eval", "-m", str(seqslam_json), "-m", str(seqslam_json)]
    args += ["--teach", str(a), "--repeat", str(b), "--pairs", str(pairs), "-o", str(out), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "one-shot score" in result.output
    assert "seqslam#2" in result.output  # two rows for two models, even of one name
    for name in ("results.md", "results.csv", "results.json"):
        assert (out / name).is_file()
    data = json.loads((out / "results.json").read_text())
    assert [r["pair"] for r in data["rows"]] == ["course:a->b"] * 2 + ["back"] * 2
    assert [r["detector"] for r in data["rows"]] == ["seqslam", "seqslam#2"] * 2
    assert (out / "runs/seqslam/course_a_to_b.png").is_file()
    run = json.loads((out / "runs/seqslam/back.json").read_text())
    assert len(run["predictions"]) == 86
    assert run["predictions"][:9] == [None] * 9
    assert len(run["report"]["sections"]) == 3
    assert [s["entry"] for s in run["closed_loop"]["switches"]] == [0, 1, 2]


def test_eval_json_goes_to_stdout(runs: tuple[Path, Path], seqslam_json: Path) -> None:
    a, b = runs
    result = runner.invoke(
        app, ["eval", "-m", str(seqslam_json), "--teach", str(a), "--repeat", str(b), "--json"]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["detectors"] == ["seqslam"]
    assert 0.0 <= data["rows"][0]["score"] <= 1.0


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--teach", "A.mcap"], "1 --teach but 0 --repeat; give them in pairs"),
        (["--teach", "A.mcap", "--repeat", "B.mcap"], "no detector to evaluate"),
        (["--baseline", "seqslam", "--teach", "A", "--repeat", "B"], "give --dataset DATASET"),
        (
            ["--baseline", "orb", "--teach", "A", "--repeat", "B"],
            "unknown baseline(s) orb; choose from seqslam\n",
        ),
        (["-m", "nothing.pt", "--teach", "A", "--repeat", "B"], "nothing.pt: no such model"),
    ],
)
def test_eval_errors_are_one_line(extra: list[str], message: str) -> None:
    result = runner.invoke(app, ["eval", *extra])
    assert result.exit_code == 1
    assert result.output.startswith("error: ")
    assert message in result.output


def test_eval_with_no_pair_and_a_bad_pairs_file(seqslam_json: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["eval", "-m", str(seqslam_json)])
    assert result.exit_code == 1
    assert "no (teach, repeat) pair" in result.output
    bad = tmp_path / "pairs.toml"
    bad.write_text('[[pair]]\nteach = "a.mcap"\n')
    result = runner.invoke(app, ["eval", "-m", str(seqslam_json), "--pairs", str(bad)])
    assert result.exit_code == 1
    assert "pair 1 needs both teach and repeat" in result.output


def test_eval_names_both_runs_when_their_paths_differ(
    runs: tuple[Path, Path], seqslam_json: Path, drive_log_factory: Callable[..., Path]
) -> None:
    other = drive_log_factory(
        steering_norm=steering_profile([("straight", 30), ("right", 25), ("straight", 31)]),
        width=84,
        height=47,
    )
    args = ["eval", "-m", str(seqslam_json), "--teach", str(runs[0]), "--repeat", str(other)]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    assert "(straight left straight)" in result.output
    assert "(straight right straight)" in result.output
