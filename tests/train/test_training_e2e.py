"""End to end on a real tiny dataset: drive logs -> `label_drives` -> `build_pairs` -> `drivelog
train` (library and CLI), the checkpoint loaded back as a scorer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import TrainError
from drivelog.io.shards import PairReader
from drivelog.label import LabelConfig, label_drives
from drivelog.model.config import model_preset
from drivelog.model.mcn_scorer import load_scorer
from drivelog.pairs import PairsConfig, build_pairs
from drivelog.train.config import TrainConfig
from drivelog.train.core import LAST_NAME
from drivelog.train.training import train_mcn
from tests.factories import course_runs

torch.set_num_threads(1)

HEIGHT, WIDTH = 16, 24  # model-size frames of the test dataset (the paper's are 47 x 84)
SECTIONS = [("straight", 50), ("left", 40), ("straight", 45)]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One course, 3 runs, 3 sections, stereo 96x64 JPEG -> 16x24 model frames, with pairs."""
    root = tmp_path_factory.mktemp("train-e2e")
    drives = root / "drives"
    course_runs(drives, SECTIONS)
    dataset = root / "dataset"
    label_drives([drives], dataset, LabelConfig())
    build_pairs(dataset, PairsConfig(height=HEIGHT, width=WIDTH, augment=()))
    return dataset


def _model() -> dict[str, object]:
    return {"height": HEIGHT, "width": WIDTH, "filters": 8, "embedding": 8, "layers": 3}


@pytest.mark.slow
def test_train_mcn_on_pair_shards(dataset: Path, tmp_path: Path) -> None:
    train = PairReader(dataset, split="train")
    config = TrainConfig(
        model=model_preset("lstm", **_model()),  # type: ignore[arg-type]
        epochs=1,
        max_steps=3,
        sections_per_step=2,
        threads=1,
        precision="fp32",
        keep_freed_memory=False,
    )
    result = train_mcn(dataset, tmp_path / "run", config)
    assert result.steps == min(3, -(-train.num_batches // 2))
    assert result.epochs[-1].val_examples > 0
    scorer = load_scorer(result.best_checkpoint)
    frames = train.run_frames("course", "run0")[:12]
    embeddings = scorer.embed(np.asarray(frames))
    assert embeddings.shape == (12, 8)
    p = scorer.score(embeddings[None, :10], embeddings[None, 2:])
    assert 0.0 <= float(p[0]) <= 1.0


@pytest.mark.slow
def test_the_naive_classifier_learns_the_datasets_section_ends(
    dataset: Path, tmp_path: Path
) -> None:
    config = TrainConfig(
        model=model_preset("naive", **_model()),  # type: ignore[arg-type]
        epochs=1,
        max_steps=2,
        threads=1,
        precision="fp32",
        keep_freed_memory=False,
    )
    result = train_mcn(dataset, tmp_path / "run", config)
    assert result.model_config.classes == len(SECTIONS)
    assert result.epochs[-1].threshold is not None


def test_a_model_of_another_frame_size_is_refused(dataset: Path, tmp_path: Path) -> None:
    config = TrainConfig(model=model_preset("lstm"), max_steps=1)
    with pytest.raises(TrainError, match=r"frames are 6x16x24 \(CxHxW\) but the model expects"):
        train_mcn(dataset, tmp_path / "run", config)


@pytest.mark.slow
def test_the_cli_trains_resumes_and_reports(dataset: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    run = tmp_path / "run"
    base = ["train", str(dataset), "-o", str(run), "--filters", "8", "--embedding", "8"]
    base += ["--layers", "3", "--threads", "1", "--precision", "fp32", "-q"]
    base += ["--no-keep-freed-memory"]
    args = [*base, "--max-steps", "2"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "best checkpoint" in result.output
    assert (run / LAST_NAME).is_file()
    config = json.loads((run / "config.json").read_text())
    assert config["model_config"]["height"] == HEIGHT  # taken from the dataset
    again = runner.invoke(app, args)
    assert again.exit_code == 1
    assert "already holds a training run" in again.output
    resumed = runner.invoke(app, [*base, "--max-steps", "3", "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert "after 3 steps" in resumed.output
    explicit = runner.invoke(app, ["train", "mcn", *base[1:4], "--help"])
    assert explicit.exit_code == 0
    bad = runner.invoke(app, ["train", str(dataset), "-o", str(tmp_path / "x"), "--memory", "l5"])
    assert bad.exit_code == 1
    assert "error: memory 'l5': unknown distance 'l5'" in bad.output
