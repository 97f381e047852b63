"""Ensembles: K seeds trained by `drivelog train --members K`, their probabilities averaged."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import TrainError
from drivelog.evaluate.table import load_detector
from drivelog.label import LabelConfig, label_drives
from drivelog.model.ensemble import (
    ENSEMBLE_NAME,
    EnsembleScorer,
    is_ensemble_file,
    load_any_scorer,
    load_ensemble,
    save_ensemble,
)
from drivelog.model.mcn_scorer import MCNScorer, load_scorer
from drivelog.pairs import PairsConfig, build_pairs
from tests.factories import course_runs

torch.set_num_threads(1)

HEIGHT, WIDTH = 16, 24
SECTIONS = [("straight", 50), ("left", 40), ("straight", 45)]
runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(drives folder, ensemble run folder): one course, 3 runs, an ensemble of 2 members."""
    root = tmp_path_factory.mktemp("ensemble")
    drives = root / "drives"
    course_runs(drives, SECTIONS)
    dataset = root / "dataset"
    label_drives([drives], dataset, LabelConfig())
    build_pairs(dataset, PairsConfig(height=HEIGHT, width=WIDTH, augment=()))
    run = root / "run"
    args = ["train", str(dataset), "-o", str(run), "--filters", "8", "--embedding", "8"]
    args += ["--layers", "3", "--threads", "1", "--precision", "fp32", "-q"]
    args += ["--no-keep-freed-memory", "--max-steps", "3", "--members", "2", "--seed", "5"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert f"ensemble: {run / ENSEMBLE_NAME}" in result.output
    return drives, run


def test_members_are_runs_of_their_own_seeds(trained: tuple[Path, Path]) -> None:
    _, run = trained
    data = json.loads((run / ENSEMBLE_NAME).read_text())
    assert data["format"] == "drivelog-ensemble"
    assert data["members"] == ["member-0/best.pt", "member-1/best.pt"]
    seeds = [
        json.loads((run / f"member-{k}/config.json").read_text())["train_config"]["seed"]
        for k in range(2)
    ]
    assert seeds == [5, 6]
    a, b = (load_scorer(run / f"member-{k}/best.pt") for k in range(2))
    weights_a, weights_b = a.model.state_dict(), b.model.state_dict()
    assert any(not torch.equal(weights_a[k], weights_b[k]) for k in weights_a)


def test_the_ensemble_scores_the_mean_of_its_members(trained: tuple[Path, Path]) -> None:
    _, run = trained
    ensemble = load_ensemble(run / ENSEMBLE_NAME)
    assert isinstance(ensemble, EnsembleScorer)
    member = "mcn-lstm(layers=3,filters=8,embedding=8,height=16,width=24)"
    assert ensemble.name == f"ensemble(2x {member})"
    frames = np.random.default_rng(0).integers(0, 256, (25, 6, HEIGHT, WIDTH), dtype=np.uint8)
    embedded = ensemble.embed(frames)
    assert embedded.shape == (25, 16)  # the two members' 8-d embeddings side by side
    ref = np.stack([embedded[i : i + 10] for i in (0, 5)])
    test = np.stack([embedded[i : i + 10] for i in (10, 15)])
    members = [
        m.score(ref[:, :, s], test[:, :, s])
        for m, s in zip(ensemble.members, (slice(0, 8), slice(8, 16)), strict=True)
    ]
    assert np.allclose(ensemble.score(ref, test), np.mean(members, axis=0), atol=1e-6)
    with pytest.raises(TrainError, match="do not fit the ensemble"):
        ensemble.score(ref[:, :, :8], test[:, :, :8])


def test_ensemble_files_load_wherever_a_checkpoint_does(trained: tuple[Path, Path]) -> None:
    _, run = trained
    path = run / ENSEMBLE_NAME
    assert is_ensemble_file(path)
    assert not is_ensemble_file(run / "member-0/best.pt")
    assert isinstance(load_detector(path), EnsembleScorer)
    assert isinstance(load_any_scorer(run / "member-0/best.pt"), MCNScorer)


def test_eval_scores_an_ensemble_beside_its_member(trained: tuple[Path, Path]) -> None:
    drives, run = trained
    args = ["eval", "-m", str(run / ENSEMBLE_NAME), "-m", str(run / "member-0/best.pt")]
    args += ["--teach", str(drives / "run0.mcap"), "--repeat", str(drives / "run1.mcap")]
    result = runner.invoke(app, [*args, "--json", "-q"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)["rows"]
    names = [r["detector"] for r in rows]
    assert names[0].startswith("ensemble(2x ")
    assert names[1].startswith("mcn-lstm")
    assert all(0.0 <= r["score"] <= 1.0 for r in rows)


def test_a_broken_ensemble_file_names_the_fix(tmp_path: Path) -> None:
    path = tmp_path / ENSEMBLE_NAME
    save_ensemble(path, [tmp_path / "member-0/best.pt"])
    with pytest.raises(TrainError, match=r"member checkpoint\(s\) missing: .*member-0/best.pt"):
        load_ensemble(path)
    path.write_text(json.dumps({"format": "drivelog-ensemble", "format_version": 9}))
    with pytest.raises(TrainError, match="format version 9"):
        load_ensemble(path)
    result = runner.invoke(app, ["eval", "-m", str(path), "--teach", "a", "--repeat", "b"])
    assert result.exit_code == 1
    assert "format version 9" in result.output
    assert "Traceback" not in result.output
