"""The Donkey Car part: camera images in, angle, throttle and task out, as the runtime navigator
steers; and in the real donkeycar package's vehicle loop, a recorded tub driven frame by frame.

donkeycar 5.3 requires numpy < 2, so it has an environment of its own (drivelog[car] beside it,
no torch): .ci/install-check builds it and runs this file with DRIVELOG_DONKEY_PYTHON naming its
python. Without that variable the vehicle-loop test skips and says so; the part's own tests run.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import NavigateError
from drivelog.export.onnx import export_onnx
from drivelog.runtime import RuntimeNavigator
from drivelog.runtime.donkey import DrivelogPilot
from tests.navigate.conftest import Course

REPO = Path(__file__).resolve().parents[2]
TUB = REPO / "tests" / "fixtures" / "real" / "donkey-room-4passes"
REPLAY = REPO / "examples" / "donkey" / "replay_tub.py"
DONKEY_PYTHON = os.environ.get("DRIVELOG_DONKEY_PYTHON")
# the car's environment has its own onnxruntime, numpy, OpenCV and Pillow (.ci/install-check: the
# floors): the same graphs on the same pixels agree to float rounding
ANGLE_ATOL = 1e-5


@pytest.fixture(scope="module")
def export_dir(
    centred_mcn_checkpoint: Path, steer_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    out = tmp_path_factory.mktemp("donkey") / "car"
    export_onnx(centred_mcn_checkpoint, out, steer=steer_checkpoint)
    return out


def _cameras(frame: np.ndarray) -> list[np.ndarray]:
    """A model-size [C, H, W] frame as each camera's H x W x 3 image at twice the size (the
    course is stereo: two inputs, as two cam/image_array keys)."""
    image = frame.transpose(1, 2, 0).repeat(2, axis=0).repeat(2, axis=1)
    return [np.ascontiguousarray(image[:, :, k : k + 3]) for k in range(0, frame.shape[0], 3)]


def _expected(record: dict[str, object], throttle: float) -> tuple[float, float, object]:
    if record["stop"]:
        return 0.0, 0.0, None
    return float(record["steering"]), throttle, record["task"]  # type: ignore[arg-type]


def test_it_steers_like_the_runtime_navigator(course: Course, export_dir: Path) -> None:
    part = DrivelogPilot(course.memory_path, export_dir, throttle=0.3)
    got = [part.run(*_cameras(f)) for f in course.repeat_frames]
    nav = RuntimeNavigator.from_files(course.memory_path, export_dir)
    want = [nav.step(f, 1 + k).to_dict() for k, f in enumerate(course.repeat_frames)]
    assert got == [_expected(r, 0.3) for r in want]
    assert len({task for _, _, task in got}) >= 2  # the path switches task on the way
    assert part.last_record is not None
    assert part.last_record.frame_index == len(course.repeat_frames) - 1
    part.reset()
    assert [part.run(*_cameras(f)) for f in course.repeat_frames] == got


def test_before_the_first_image_it_steps_nothing(course: Course, export_dir: Path) -> None:
    part = DrivelogPilot(course.memory_path, export_dir, clock=lambda: 7)  # a clock that stalls
    assert part.run(None) == (0.0, 0.0, None)
    assert part.navigator.frames_seen == 0
    for frame in course.repeat_frames[:3]:
        part.run(*_cameras(frame))  # the part keeps the navigator's times increasing
    assert part.navigator.frames_seen == 3
    part.shutdown()
    assert part.last_record is None


def test_bad_images_and_throttles_are_named(course: Course, export_dir: Path) -> None:
    part = DrivelogPilot(course.memory_path, export_dir)
    left, right = _cameras(course.repeat_frames[0])
    with pytest.raises(NavigateError, match=r"camera 1 gave uint8 \(32, 48\).*H x W x 3 uint8"):
        part.run(left, np.zeros((32, 48), np.uint8))
    with pytest.raises(NavigateError, match=r"camera 0 gave float32"):
        part.run(left.astype(np.float32), right)
    with pytest.raises(NavigateError, match=r"1 camera image.*the model takes 2"):
        part.run(_cameras(course.repeat_frames[0])[0])
    with pytest.raises(NavigateError, match=r"throttle 1\.5 is outside"):
        DrivelogPilot(course.memory_path, export_dir, throttle=1.5)


# the fixture keeps the last 354 records of a longer tub, renumbered, so Donkey's own Tub reader
# (which skips the manifest's deleted indexes by line) reads none of them: Donkey's TubWriter
# records its frames again, as the car's recording loop would have written them
RECORD_TUB = """
import json, sys
from pathlib import Path
import numpy as np
from PIL import Image
from donkeycar.parts.tub_v2 import TubWriter
source, out = Path(sys.argv[1]), sys.argv[2]
keys = ["cam/image_array", "user/angle", "user/throttle", "user/mode"]
writer = TubWriter(out, inputs=keys, types=["image_array", "float", "float", "str"])
for line in (source / "catalog_0.catalog").read_text().splitlines():
    r = json.loads(line)
    with Image.open(source / "images" / r["cam/image_array"]) as image:
        pixels = np.asarray(image.convert("RGB"))
    writer.run(pixels, r["user/angle"], r["user/throttle"], r["user/mode"])
writer.close()
"""


def _tub_images(tub: Path) -> list[np.ndarray]:
    lines = (tub / "catalog_0.catalog").read_text().splitlines()
    names = [json.loads(line)["cam/image_array"] for line in lines]
    images = []
    for name in names:
        with Image.open(tub / "images" / name) as image:
            images.append(np.asarray(image.convert("RGB")))
    return images


def _taught_tub(root: Path) -> tuple[Path, Path, Path]:
    """(the tub, a path taught on it at 16 x 24, a mono export): the tub ingested and taught with
    the heading rule (keyboard taps), tiny untrained mono networks whose MCN output is centred on
    the tub (the median logit of its windows against the memory is 0, so p crosses 0.5 often)."""
    import torch

    from drivelog.evaluate.one_shot import frame_windows
    from drivelog.io.drive_log import read_model_frames
    from drivelog.io.memory import read_memory
    from drivelog.model.checkpoint import save_checkpoint
    from drivelog.model.mcn import build_model
    from drivelog.model.mcn_scorer import MCNScorer
    from drivelog.navigate.steer_checkpoint import save_steer_checkpoint
    from drivelog.navigate.steer_model import build_steer_model
    from drivelog.train.config import TrainConfig
    from tests.navigate.conftest import tiny_mcn_config, tiny_steer_config

    tub = shutil.copytree(TUB, root / "tub")
    runner = CliRunner()
    result = runner.invoke(app, ["ingest", str(tub), "-o", str(root / "drives"), "-q"])
    assert result.exit_code == 3, result.output  # written, warning about the recorder's pauses
    (drive,) = (root / "drives").rglob("*.mcap")
    memory = root / "path.npz"
    teach = ["teach", str(drive), "-o", str(memory), "--height", "16", "--width", "24", "-q"]
    result = runner.invoke(app, [*teach, "--rule", "heading"])
    assert result.exit_code == 0, result.output

    config = replace(tiny_mcn_config(), channels=3)
    model = build_model(config, seed=0)
    scorer = MCNScorer(model)
    live = frame_windows(scorer.embed(read_model_frames(drive, height=16, width=24)), 10)
    with torch.inference_mode():
        logits = [
            model.score_embeddings(
                torch.from_numpy(np.repeat(scorer.embed(entry)[None], live.shape[0], axis=0)),
                torch.from_numpy(live.copy()),
            )
            for entry in read_memory(memory).frames
        ]
        model.differentiator.out.bias -= float(torch.cat(logits).median())  # type: ignore[operator, union-attr]
    mcn = save_checkpoint(root / "mcn.pt", model=model, train_config=TrainConfig(model=config))
    steer_config = tiny_steer_config(channels=3)
    from drivelog.navigate.config import SteerTrainConfig

    steer = save_steer_checkpoint(
        root / "steer.pt",
        model=build_steer_model(steer_config, seed=0),
        train_config=SteerTrainConfig(model=steer_config),
        task_means=[0.0, -0.9, 0.9],
        task_frames=[1, 1, 1],
    )
    export_onnx(mcn, root / "car", steer=steer)
    return tub, memory, root / "car"


@pytest.mark.slow
@pytest.mark.skipif(
    DONKEY_PYTHON is None,
    reason="donkeycar needs numpy < 2: .ci/install-check runs this in its own environment "
    "(DRIVELOG_DONKEY_PYTHON)",
)
def test_a_donkey_vehicle_loop_drives_a_recorded_tub(tmp_path: Path) -> None:
    assert DONKEY_PYTHON is not None
    python = Path(DONKEY_PYTHON)
    probe = (
        "import donkeycar, importlib.util as u; print(donkeycar.__version__, u.find_spec('torch'))"
    )
    found = subprocess.run(
        [python, "-c", probe], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    version, torch = found.stdout.splitlines()[-1].split()  # donkeycar prints its banner first
    assert version.startswith("5."), found.stdout
    assert torch == "None"  # the car's environment has no torch
    _, memory, export = _taught_tub(tmp_path)
    tub = tmp_path / "recorded"
    subprocess.run([python, "-c", RECORD_TUB, TUB, tub], capture_output=True, text=True, check=True)
    out = tmp_path / "replayed"
    done = subprocess.run(
        [python, REPLAY, tub, memory, export, "-o", out, "--throttle", "0.25"],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{out}: 354 frames driven" in done.stdout
    records = [json.loads(line) for line in (out / "catalog_0.catalog").read_text().splitlines()]
    assert len(records) == 354
    assert len(list((out / "images").glob("*.jpg"))) == 354

    part = DrivelogPilot(memory, export, throttle=0.25)
    want = [part.run(image) for image in _tub_images(tub)]
    angles = np.array([[r["pilot/angle"], w[0]] for r, w in zip(records, want, strict=True)])
    np.testing.assert_allclose(angles[:, 0], angles[:, 1], atol=ANGLE_ATOL)
    assert [r["pilot/throttle"] for r in records] == [w[1] for w in want]
    assert [r.get("pilot/task") for r in records] == [w[2] for w in want]
    assert len({w[2] for w in want}) >= 2  # the taught path's tasks change along the tub
