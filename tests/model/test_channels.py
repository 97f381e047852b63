"""A model of one channel count given a drive of another: one line naming both and the fix.

Real tiny MCN checkpoints (6 channels = stereo, 3 = mono, 16 x 24) and real drive logs of one
course, stereo (cameras left, right) and mono (camera center).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import EvalError
from drivelog.evaluate.one_shot import evaluate_one_shot
from drivelog.evaluate.teach import teach_memory
from drivelog.model.channels import channel_mismatch, describe_channels
from drivelog.model.checkpoint import save_checkpoint
from drivelog.model.config import MCNConfig
from drivelog.model.mcn import build_model
from drivelog.model.mcn_scorer import load_scorer
from drivelog.train.config import TrainConfig
from tests.factories import make_drive_log, steering_profile

torch.set_num_threads(1)
COURSE = [("straight", 30), ("left", 25), ("straight", 31)]
runner = CliRunner()
STEREO_TO_MONO = (
    r"takes 6 channels \(stereo\), the drive log \S*mono-a\.mcap has 3 \(mono, camera "
    r"center\): use a model trained on mono drives, or ingest the recording with both cameras"
)


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("channels")
    steering = steering_profile(COURSE)
    out = {}
    for kind, cameras in (("stereo", ("left", "right")), ("mono", ("center",))):
        for run, seed in (("a", 1), ("b", 2)):
            out[f"{kind}-{run}"] = make_drive_log(
                path=root / f"{kind}-{run}.mcap",
                steering_norm=steering,
                cameras=cameras,
                width=48,
                height=32,
                seed=seed,
                run_id=run,
            )
    return out


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("channel-models")
    out = {}
    for kind, channels in (("stereo", 6), ("mono", 3)):
        config = MCNConfig(
            channels=channels, height=16, width=24, filters=4, layers=2, embedding=4, hidden=4
        )
        out[kind] = save_checkpoint(
            root / f"{kind}.pt",
            model=build_model(config, seed=0),
            train_config=TrainConfig(model=config),
        )
    return out


def test_the_message_names_both_counts_and_the_fix() -> None:
    assert describe_channels(6, ("left", "right")) == "6 (stereo, cameras left, right)"
    assert describe_channels(9) == "9 (3 cameras)"
    message = channel_mismatch("the model m", 3, "the drive log d.mcap", 6, ("left", "right"))
    assert message == (
        "the model m takes 3 channels (mono), the drive log d.mcap has 6 (stereo, cameras "
        "left, right): use a model trained on stereo drives, or ingest the recording as mono "
        "(`drivelog ingest ... --cameras NAME`)"
    )


def test_eval_refuses_a_mono_drive_for_a_stereo_model(
    drives: dict[str, Path], models: dict[str, Path], tmp_path: Path
) -> None:
    stereo = load_scorer(models["stereo"])
    with pytest.raises(EvalError, match=STEREO_TO_MONO):
        evaluate_one_shot(stereo, drives["mono-a"], drives["mono-b"])
    # a memory taught from the mono drive: the memory is named, with its camera
    memory = tmp_path / "mono.npz"
    teach_memory(drives["mono-a"], memory, height=16, width=24)
    with pytest.raises(
        EvalError, match=r"takes 6 channels \(stereo\), the memory of \S+ has 3 \(mono, camera"
    ):
        evaluate_one_shot(stereo, memory, drives["mono-b"])
    # the matching model runs on the same drives
    mono = load_scorer(models["mono"])
    result = evaluate_one_shot(mono, drives["mono-a"], drives["mono-b"], height=16, width=24)
    assert 0.0 <= result.score <= 1.0


@pytest.mark.parametrize(
    ("model", "drive", "message"),
    [
        ("stereo", "mono", STEREO_TO_MONO),
        (
            "mono",
            "stereo",
            (
                r"takes 3 channels \(mono\), the drive log \S*stereo-a\.mcap has 6 \(stereo, "
                r"cameras left, right\): use a model trained on stereo drives, or ingest the "
                r"recording as mono"
            ),
        ),
    ],
)
def test_eval_cli_says_it_in_one_line(
    drives: dict[str, Path], models: dict[str, Path], model: str, drive: str, message: str
) -> None:
    args = ["eval", "-m", str(models[model]), "--teach", str(drives[f"{drive}-a"])]
    result = runner.invoke(app, [*args, "--repeat", str(drives[f"{drive}-b"]), "-q"])
    assert result.exit_code == 1
    assert result.output.startswith("error: ")
    assert result.output.count("\n") == 1
    assert "do not fit the model" not in result.output
    assert re.search(message, result.output), result.output


def test_teach_refuses_a_drive_of_other_channels_than_the_datasets(
    drives: dict[str, Path], tmp_path: Path
) -> None:
    from drivelog.label import LabelConfig, label_drives
    from drivelog.pairs import PairsConfig, build_pairs

    dataset = tmp_path / "dataset"
    label_drives([drives["stereo-a"], drives["stereo-b"]], dataset, LabelConfig())
    build_pairs(dataset, PairsConfig(height=16, width=24))
    out = tmp_path / "m.npz"
    args = ["teach", str(drives["mono-a"]), "-o", str(out), "--dataset", str(dataset), "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    assert result.output.count("\n") == 1
    assert f"the dataset {dataset} (the frames its models train on) takes 6 channels" in (
        result.output
    )
    assert "has 3 (mono, camera center): use a model trained on mono drives" in result.output
    assert not out.exists()
    args[1] = str(drives["stereo-a"])
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output


def test_a_channel_agnostic_detector_still_needs_teach_and_repeat_to_agree(
    drives: dict[str, Path], tmp_path: Path
) -> None:
    from drivelog.evaluate.seqslam import SeqSLAMCalibration, save_baseline

    seqslam = tmp_path / "seqslam.json"
    save_baseline(seqslam, SeqSLAMCalibration(threshold=0.6, mean_score=1.0, pairs=(), scores=()))
    args = ["eval", "-m", str(seqslam), "--teach", str(drives["stereo-a"])]
    result = runner.invoke(app, [*args, "--repeat", str(drives["mono-b"]), "-q"])
    assert result.exit_code == 1
    assert result.output.count("\n") == 1
    assert re.search(
        r"the teach run \S+stereo-a\.mcap \(the memory\) has 6 channels \(stereo, cameras left, "
        r"right\) but the repeat run \S+mono-b\.mcap has 3 \(mono, camera center\): teach and "
        r"repeat on drives of the same cameras",
        result.output,
    ), result.output
