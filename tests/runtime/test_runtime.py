"""The vehicle runtime: the exported graphs drive a recorded drive like the torch Navigator does,
and the runtime imports without torch, pandas or pyarrow."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from drivelog.errors import ExportError, NavigateError
from drivelog.export.onnx import OnnxExportConfig, export_onnx
from drivelog.io.drive_log import DriveLogReader, read_model_frames
from drivelog.navigate import Navigator
from drivelog.runtime import RuntimeNavigator
from tests.navigate.conftest import Course

STEERING_ATOL = 1e-5
REPO = Path(__file__).resolve().parents[2]


def _drive(nav: Navigator | RuntimeNavigator, frames: np.ndarray) -> list[dict[str, object]]:
    return [nav.step(f, 1_000 + k).to_dict() for k, f in enumerate(frames)]


def _switches(records: list[dict[str, object]]) -> list[int]:
    return [int(r["frame_index"]) for r in records if r["switched"]]  # type: ignore[call-overload]


@pytest.fixture(scope="module")
def export_dir(
    centred_mcn_checkpoint: Path, steer_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    out = tmp_path_factory.mktemp("runtime") / "car"
    export_onnx(centred_mcn_checkpoint, out, steer=steer_checkpoint)
    return out


def test_it_switches_at_the_same_frames_as_the_torch_navigator(
    course: Course, export_dir: Path, centred_mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    torch_nav = Navigator.from_files(
        course.memory_path, centred_mcn_checkpoint, steer_checkpoint, threads=1
    )
    runtime = RuntimeNavigator.from_files(course.memory_path, export_dir, threads=1)
    want, got = _drive(torch_nav, course.repeat_frames), _drive(runtime, course.repeat_frames)
    assert _switches(got) == _switches(want)
    assert len(_switches(want)) >= 1  # the centred model does switch
    for a, b in zip(got, want, strict=True):
        assert a["task"] == b["task"]
        assert a["entry"] == b["entry"]
        assert a["state"] == b["state"]
        assert (a["probability"] is None) == (b["probability"] is None)
        if a["probability"] is not None:
            assert abs(a["probability"] - b["probability"]) < 1e-5  # type: ignore[operator]
        assert abs(a["steering"] - b["steering"]) < STEERING_ATOL  # type: ignore[operator]
    runtime.reset()
    assert _drive(runtime, course.repeat_frames) == got  # reset starts the path again


def test_it_takes_the_cameras_jpegs(course: Course, export_dir: Path) -> None:
    """Encoded images in, as from the camera: the same records as for decoded frames."""
    with DriveLogReader(course.repeat) as reader:
        images = [list(frame.images) for frame in reader.iter_frames(0, 30)]
    frames = read_model_frames(course.repeat, height=16, width=24)[:30]
    a = RuntimeNavigator.from_files(course.memory_path, export_dir)
    b = RuntimeNavigator.from_files(course.memory_path, export_dir)
    assert [a.step(img, 1_000 + k).to_dict() for k, img in enumerate(images)] == _drive(b, frames)


def test_bad_inputs_are_named(course: Course, export_dir: Path, tmp_path: Path) -> None:
    nav = RuntimeNavigator.from_files(course.memory_path, export_dir)
    with pytest.raises(NavigateError, match=r"frame 0 is uint8 \(3, 16, 24\)"):
        nav.step(np.zeros((3, 16, 24), np.uint8), 1)
    nav.step(course.repeat_frames[0], 5)
    with pytest.raises(NavigateError, match="is not after the previous frame"):
        nav.step(course.repeat_frames[1], 5)
    with pytest.raises(ExportError, match=r"no drivelog-onnx\.json"):
        RuntimeNavigator.from_files(course.memory_path, tmp_path)
    detector_only = tmp_path / "detector-only"
    member = json.loads((export_dir / "drivelog-onnx.json").read_text())["detector"]["sources"][0]
    export_onnx(Path(member), detector_only, config=OnnxExportConfig(check_frames=2))
    with pytest.raises(ExportError, match="no task networks"):
        RuntimeNavigator.from_files(course.memory_path, detector_only)


def test_the_runtime_runs_without_torch_pandas_or_pyarrow(
    course: Course, export_dir: Path, tmp_path: Path
) -> None:
    frames = tmp_path / "frames.npy"
    np.save(frames, course.repeat_frames)
    script = textwrap.dedent(
        f"""
        import json, sys
        for name in ("torch", "pandas", "pyarrow"):
            sys.modules[name] = None  # any import of them fails
        import numpy as np
        from drivelog.runtime import RuntimeNavigator
        nav = RuntimeNavigator.from_files({str(course.memory_path)!r}, {str(export_dir)!r})
        frames = np.load({str(frames)!r})
        records = [nav.step(f, 1_000 + k).to_dict() for k, f in enumerate(frames)]
        heavy = [m for m in ("torch", "pandas", "pyarrow") if sys.modules.get(m) is not None]
        print(json.dumps({{"records": records, "heavy": heavy}}))
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["heavy"] == []
    in_process = _drive(
        RuntimeNavigator.from_files(course.memory_path, export_dir), course.repeat_frames
    )
    assert out["records"] == json.loads(json.dumps(in_process))


def test_an_exported_trained_ensemble_drives_like_the_torch_navigator(
    course: Course, trained: tuple[Path, Path], tmp_path: Path
) -> None:
    ensemble, steer = trained
    export_onnx(ensemble, tmp_path / "car", steer=steer)
    torch_nav = Navigator.from_files(course.memory_path, ensemble, steer, threads=1)
    runtime = RuntimeNavigator.from_files(course.memory_path, tmp_path / "car")
    assert runtime.detector_name == torch_nav.detector_name
    want, got = _drive(torch_nav, course.repeat_frames), _drive(runtime, course.repeat_frames)
    assert _switches(got) == _switches(want)
    p_got = np.array([r["probability"] for r in got[9:]], dtype=np.float64)
    p_want = np.array([r["probability"] for r in want[9:]], dtype=np.float64)
    np.testing.assert_allclose(p_got, p_want, atol=1e-5)
    steering = np.array([[a["steering"], b["steering"]] for a, b in zip(got, want, strict=True)])
    np.testing.assert_allclose(steering[:, 0], steering[:, 1], atol=STEERING_ATOL)


def test_with_a_tight_progress_gate_both_navigators_and_the_replay_switch_at_the_same_frames(
    course: Course,
    export_dir: Path,
    centred_mcn_checkpoint: Path,
    steer_checkpoint: Path,
    tmp_path: Path,
) -> None:
    """The gate (issue 18) is one rule: a memory whose gate opens 8 taught frames before each
    end changes where the centred model switches, the same way in the torch navigator, the
    torch-free runtime and eval's closed-loop replay."""
    from drivelog.evaluate.one_shot import evaluate_loaded, load_repeat_run
    from drivelog.evaluate.progress_gate import GateConfig
    from drivelog.evaluate.teach import build_memory
    from drivelog.io.memory import write_memory
    from drivelog.model.mcn_scorer import load_scorer

    memory = build_memory(
        course.teach, height=16, width=24, gate=GateConfig(open_frames=8, start_slack=4)
    )
    path = tmp_path / "tight.npz"
    write_memory(path, memory)
    torch_nav = Navigator.from_files(path, centred_mcn_checkpoint, steer_checkpoint, threads=1)
    runtime = RuntimeNavigator.from_files(path, export_dir, threads=1)
    want, got = _drive(torch_nav, course.repeat_frames), _drive(runtime, course.repeat_frames)
    assert _switches(got) == _switches(want)
    assert [r["gate_open"] for r in got] == [r["gate_open"] for r in want]
    assert {r["gate_open"] for r in got} >= {True, False}  # the gate did shut and open
    replay = evaluate_loaded(
        load_scorer(centred_mcn_checkpoint),
        memory,
        load_repeat_run(course.repeat, height=16, width=24),
    ).closed_loop
    assert [s.switch_frame for s in replay.switches if s.switch_frame is not None] == _switches(got)
    plain = tmp_path / "plain.npz"
    write_memory(plain, build_memory(course.teach, height=16, width=24, gate=None))
    ungated = _drive(
        RuntimeNavigator.from_files(plain, export_dir, threads=1), course.repeat_frames
    )
    assert _switches(ungated) != _switches(got)  # the gate moved the switches
