"""`drivelog run` end to end on a tiny simulated fleet: every stage's outputs exist and read
back, the score is a number in [0, 1], a second run skips everything, and an interrupted run
resumes to the same outputs as an uninterrupted one."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.io.dataset import read_dataset
from drivelog.io.drive_log import DriveLogReader
from drivelog.io.shards import PairReader
from drivelog.model.mcn_scorer import load_scorer
from tests.signals import default_sigint

pytestmark = pytest.mark.slow

# files that hold wall-clock measurements, the documented exception to byte-identical outputs
TIMING_FILES = {"timings.json"}


def _outputs(root: Path) -> dict[str, bytes]:
    files = {}
    for path in sorted(root.rglob("*")):
        relative = path.relative_to(root)
        if not path.is_file() or path.name in TIMING_FILES:
            continue
        if relative.parts[0] in (".pipeline", "cache") or "cache" in relative.parts:
            continue
        files[str(relative)] = path.read_bytes()
    return files


def test_run_writes_every_stage_and_skips_when_unchanged(tiny_config: Path) -> None:
    out = tiny_config.parent / "out"
    result = CliRunner().invoke(app, ["run", str(tiny_config), "-q"])
    assert result.exit_code in (0, 3), result.output
    for stage in ("drives", "label", "pairs", "train", "baselines", "eval", "report"):
        assert (out / ".pipeline" / f"{stage}.json").is_file()
    drive = next((out / "drives" / "train").rglob("*.mcap"))
    with DriveLogReader(drive) as reader:
        assert reader.meta.frame_count > 0
    dataset = read_dataset(out / "dataset")
    assert (dataset.drives.status == "ok").all()
    assert PairReader(out / "dataset", split="train").num_pairs > 0
    assert load_scorer(out / "models" / "mcn" / "best.pt").window == 10
    report = json.loads((out / "report.json").read_text())
    rows = report["stages"]["eval"]["sets"]["test"]["rows"]
    assert {r["detector"] for r in rows} == {"mcn-lstm", "naive-classifier", "seqslam"}
    for row in rows:
        assert math.isfinite(row["score"])
        assert 0.0 <= row["score"] <= 1.0
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 4
    again = CliRunner().invoke(app, ["run", str(tiny_config), "-q"])
    assert again.exit_code in (0, 3), again.output
    assert again.output.count("skipped (unchanged)") == 7


def test_train_members_make_the_pipeline_score_an_ensemble(tiny_config: Path) -> None:
    text = tiny_config.read_text().replace("[train]\n", "[train]\nmembers = 2\n", 1)
    tiny_config.write_text(text)
    out = tiny_config.parent / "out"
    result = CliRunner().invoke(app, ["run", str(tiny_config), "-q"])
    assert result.exit_code in (0, 3), result.output
    mcn = out / "models" / "mcn"
    assert json.loads((mcn / "ensemble.json").read_text())["members"] == [
        "member-0/best.pt",
        "member-1/best.pt",
    ]
    report = json.loads((out / "report.json").read_text())
    train = report["stages"]["train"]
    assert [m["seed"] for m in train["members"]] == [0, 1]
    assert train["checkpoint"] == "models/mcn/ensemble.json"
    rows = report["stages"]["eval"]["sets"]["test"]["rows"]
    assert "ensemble(2x mcn-lstm)" in {r["detector"] for r in rows}


def test_interrupted_run_resumes_to_the_same_outputs(tiny_config: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "cli", "run", str(tiny_config), "-q"]
    out = tiny_config.parent / "out"
    done = subprocess.run(command, env=env, capture_output=True, check=False)
    assert done.returncode in (0, 3), done.stderr.decode()
    reference = tmp_path / "reference"
    out.rename(reference)  # the same path for both runs: outputs may name their own folder

    # a suite started in the background (`nohup make test &`) hands its children SIGINT as
    # ignored; the child gets the default disposition back so Ctrl-C reaches it as a user's would
    process = subprocess.Popen(
        command,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=default_sigint,  # noqa: PLW1509 (no threads start before the fork here)
    )
    deadline = time.monotonic() + 240
    while not (out / ".pipeline" / "pairs.json").exists():
        assert process.poll() is None, process.stderr.read().decode() if process.stderr else ""
        assert time.monotonic() < deadline
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    # 130, or killed by the signal itself (-2) when it lands while torch's C code starts up
    assert process.returncode in (130, -signal.SIGINT), stderr.decode()
    assert b"Traceback" not in stderr
    assert not (out / ".pipeline" / "report.json").exists()
    assert not (out / "report.html").exists()
    marker = out / ".pipeline" / "pairs.json"
    written = marker.stat().st_mtime_ns

    resumed = subprocess.run(command, env=env, capture_output=True, check=False)
    assert resumed.returncode in (0, 3), resumed.stderr.decode()
    assert marker.stat().st_mtime_ns == written  # pairs was complete: skipped, not redone
    ours, theirs = _outputs(out), _outputs(reference)
    assert sorted(ours) == sorted(theirs)
    different = [name for name in ours if ours[name] != theirs[name]]
    assert different == [], [(n, _first_difference(ours[n], theirs[n])) for n in different]


def _first_difference(a: bytes, b: bytes) -> str:
    at = next(
        (k for k, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), min(len(a), len(b))
    )
    return f"{a[max(at - 40, 0) : at + 40]!r} vs {b[max(at - 40, 0) : at + 40]!r}"
