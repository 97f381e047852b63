"""`drivelog export onnx`: onnxruntime reproduces torch on the same frames (tolerance below)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch
from safetensors.numpy import load_file
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts import vehicle as v
from drivelog.errors import ExportError
from drivelog.export.onnx import OnnxExportConfig, export_onnx
from drivelog.model.checkpoint import save_checkpoint
from drivelog.model.config import PRESETS, model_preset
from drivelog.model.ensemble import ensemble_members, load_any_scorer
from drivelog.model.mcn import build_model
from drivelog.navigate.config import TASKS, SteerTrainConfig
from drivelog.navigate.steer_checkpoint import load_steer_model, save_steer_checkpoint
from drivelog.navigate.steer_model import build_steer_model
from drivelog.train.config import TrainConfig
from tests.navigate.conftest import Course, tiny_steer_config

RTOL, ATOL = 1e-4, 1e-5  # |onnxruntime - torch| <= RTOL * |torch| + ATOL (fp32 on CPU)
runner = CliRunner()


def _run(path: Path, **inputs: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    out: np.ndarray = session.run(None, inputs)[0]
    return out


@pytest.fixture(scope="module")
def exported(trained: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    ensemble, steer = trained
    out = tmp_path_factory.mktemp("export") / "car"
    args = ["export", "onnx", str(ensemble), "--steer", str(steer), "-o", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "onnxruntime matches torch" in result.output
    return out


def test_onnxruntime_matches_torch_on_real_frames(
    exported: Path, trained: tuple[Path, Path], course: Course
) -> None:
    ensemble, steer = trained
    frames = np.ascontiguousarray(course.repeat_frames[:40])
    scorer = load_any_scorer(ensemble)
    want = scorer.embed(frames)
    got = _run(exported / v.EXTRACTOR_NAME, frames=frames)
    assert got.shape == want.shape == (40, 16)  # two members' 8-d embeddings side by side
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)

    reference = np.ascontiguousarray(scorer.embed(course.memory.frames[1])[None].repeat(31, 0))
    windows = np.stack([want[i : i + 10] for i in range(31)])
    want_p = scorer.score(reference, windows)
    got_p = _run(exported / v.HEAD_NAME, reference=reference, window=windows)
    np.testing.assert_allclose(got_p, want_p, rtol=RTOL, atol=ATOL)
    assert want_p.std() > 0  # the windows do differ

    net = load_steer_model(steer).eval()
    for k, task in enumerate(TASKS):
        got_s = _run(exported / v.steer_file_name(str(task)), frames=frames)
        with torch.inference_mode():
            want_s = [net.steer_one(torch.from_numpy(f.copy()), k) for f in frames]
        np.testing.assert_allclose(got_s, want_s, rtol=RTOL, atol=ATOL)

    manifest = json.loads((exported / v.MANIFEST_NAME).read_text())
    assert manifest["format"] == v.VEHICLE_FORMAT
    assert manifest["frame_shape"] == [6, 16, 24]
    assert manifest["window"] == 10
    assert manifest["detector"]["name"].startswith("ensemble(2x ")
    assert manifest["check"]["embeddings_max_abs_diff"] <= ATOL
    assert set(manifest["steer"]["tasks"]) == {"straight", "left", "right"}


def test_weights_for_release_are_safetensors_with_their_configs(
    exported: Path, trained: tuple[Path, Path]
) -> None:
    ensemble, steer = trained
    weights = load_file(str(exported / v.DETECTOR_WEIGHTS_NAME))
    members = [load_any_scorer(p).model for p in ensemble_members(ensemble)]
    for k, member in enumerate(members):
        for name, tensor in member.state_dict().items():
            assert np.array_equal(weights[f"member-{k}.{name}"], tensor.numpy()), name
    configs = json.loads((exported / v.DETECTOR_CONFIG_NAME).read_text())["members"]
    assert configs == [m.config.to_dict() for m in members]
    net = load_steer_model(steer)
    steer_weights = load_file(str(exported / v.STEER_WEIGHTS_NAME))
    assert set(steer_weights) == set(net.state_dict())
    assert json.loads((exported / v.STEER_CONFIG_NAME).read_text()) == net.config.to_dict()


def test_a_single_checkpoint_exports_the_same_way(
    trained: tuple[Path, Path], course: Course, tmp_path: Path
) -> None:
    member = ensemble_members(trained[0])[0]
    result = export_onnx(member, tmp_path / "one", config=OnnxExportConfig(check_frames=4))
    assert result.manifest["steer"] is None
    assert not (tmp_path / "one" / v.STEER_WEIGHTS_NAME).exists()
    frames = np.ascontiguousarray(course.repeat_frames[:12])
    got = _run(tmp_path / "one" / v.EXTRACTOR_NAME, frames=frames)
    np.testing.assert_allclose(got, load_any_scorer(member).embed(frames), rtol=RTOL, atol=ATOL)
    again = export_onnx(member, tmp_path / "two", config=OnnxExportConfig(check_frames=4))
    for name in (v.EXTRACTOR_NAME, v.HEAD_NAME, v.DETECTOR_WEIGHTS_NAME):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    assert again.manifest["check"] == result.manifest["check"]


def test_bad_inputs_are_one_line_errors(
    tmp_path: Path, mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    result = runner.invoke(app, ["export", "onnx", str(junk), "-o", str(tmp_path / "out")])
    assert result.exit_code == 1
    assert str(junk) in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists()
    with pytest.raises(ExportError, match="--steer: "):  # a detector given as --steer
        export_onnx(mcn_checkpoint, tmp_path / "out", steer=mcn_checkpoint)
    with pytest.raises(ExportError, match="MODEL: "):  # task networks given as MODEL
        export_onnx(steer_checkpoint, tmp_path / "out")
    with pytest.raises(ExportError, match="opset must lie"):
        OnnxExportConfig(opset=5)
    assert not (tmp_path / "out").exists()


VARIANTS = [
    *[(name, {}) for name in PRESETS],
    ("lstm", {"input_norm": "local"}),
    ("lstm", {"input_norm": "frame", "unit_embedding": True}),
]


@pytest.mark.parametrize(("preset", "overrides"), VARIANTS)
def test_every_model_variant_exports(
    preset: str, overrides: dict[str, object], course: Course, tmp_path: Path
) -> None:
    config = model_preset(
        preset, channels=6, height=16, width=24, filters=8, layers=2, embedding=8, **overrides
    )
    checkpoint = save_checkpoint(
        tmp_path / "m.pt", model=build_model(config, seed=1), train_config=TrainConfig(model=config)
    )
    export_onnx(checkpoint, tmp_path / "out", config=OnnxExportConfig(check_frames=12))
    scorer = load_any_scorer(checkpoint)
    frames = np.ascontiguousarray(course.repeat_frames[:20])
    want = scorer.embed(frames)
    np.testing.assert_allclose(
        _run(tmp_path / "out" / v.EXTRACTOR_NAME, frames=frames), want, rtol=RTOL, atol=ATOL
    )
    windows = np.stack([want[i : i + 10] for i in range(11)])
    reference = np.ascontiguousarray(windows[::-1])
    got_p = _run(tmp_path / "out" / v.HEAD_NAME, reference=reference, window=windows)
    np.testing.assert_allclose(got_p, scorer.score(reference, windows), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize(("arch", "backbone"), [("conditioned", "conv"), ("per-task", "pilotnet")])
def test_every_steering_variant_exports(
    arch: str, backbone: str, mcn_checkpoint: Path, course: Course, tmp_path: Path
) -> None:
    config = tiny_steer_config(arch=arch, backbone=backbone)
    steer = save_steer_checkpoint(
        tmp_path / "s.pt",
        model=build_steer_model(config, seed=2),
        train_config=SteerTrainConfig(model=config),
        task_means=[0.0, -0.9, 0.9],
        task_frames=[1, 1, 1],
    )
    export_onnx(
        mcn_checkpoint, tmp_path / "out", steer=steer, config=OnnxExportConfig(check_frames=4)
    )
    net = load_steer_model(steer).eval()
    frames = np.ascontiguousarray(course.repeat_frames[:10])
    for k, task in enumerate(TASKS):
        got = _run(tmp_path / "out" / v.steer_file_name(str(task)), frames=frames)
        with torch.inference_mode():
            want = [net.steer_one(torch.from_numpy(f.copy()), k) for f in frames]
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)
