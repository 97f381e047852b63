"""Fixtures of the navigate tests: real tiny drive logs, a dataset with frame shards, and tiny real
checkpoints (an MCN and the task networks), all at 16 x 24 model-size frames.

Course: straight 50, left 40, straight 45 frames (135; the teach and repeat runs differ by seed,
i.e. by their image noise). Cut by docs/spec.md §2 with E = the last 15 and B = the 15 before:
  s0 [0, 50):    B = [20, 35), E = [35, 50)
  s1 [50, 90):   B = [60, 75), E = [75, 90)
  s2 [90, 135):  B = [105, 120), E = [120, 135)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from drivelog.contracts.sections import Section
from drivelog.evaluate.teach import build_memory
from drivelog.io.drive_log import read_model_frames
from drivelog.io.memory import Memory
from drivelog.label import LabelConfig, label_drives
from drivelog.model.checkpoint import save_checkpoint
from drivelog.model.config import MCNConfig
from drivelog.model.mcn import build_model
from drivelog.navigate.config import SteerModelConfig
from drivelog.navigate.steer_checkpoint import save_steer_checkpoint
from drivelog.navigate.steer_model import build_steer_model
from drivelog.pairs import PairsConfig, build_pairs
from drivelog.train.config import TrainConfig
from tests.factories import course_runs, make_drive_log, steering_profile

torch.set_num_threads(1)

HEIGHT, WIDTH = 16, 24  # model-size frames (the paper's are 47 x 84); the JPEGs are 4x that
COURSE = [("straight", 50), ("left", 40), ("straight", 45)]
TRUE_SECTIONS = [("straight", 0, 50), ("left", 50, 90), ("straight", 90, 135)]


def tiny_mcn_config() -> MCNConfig:
    return MCNConfig(
        channels=6, height=HEIGHT, width=WIDTH, filters=8, layers=2, embedding=8, hidden=6
    )


def tiny_steer_config(**overrides: object) -> SteerModelConfig:
    base: dict[str, object] = {
        "height": HEIGHT,
        "width": WIDTH,
        "filters": 8,
        "layers": 2,
        "embedding": 8,
        "hidden": 8,
    }
    base.update(overrides)
    return SteerModelConfig(**base)  # type: ignore[arg-type]


class OracleScorer:
    """A `WindowScorer` that knows the repeat run: p = 1 exactly when the live window's last frame
    lies in the last 15 frames of the section whose memory entry it is compared with."""

    name = "oracle"
    window = 10

    def __init__(self, memory: Memory, frames: np.ndarray, sections: list[Section]) -> None:
        self.codes: dict[bytes, tuple[float, float]] = {}
        for k in range(len(memory)):
            for frame in memory.frames[k]:
                self.codes[frame.tobytes()] = (k, 1.0)
        for k, s in enumerate(sections):
            for i in range(s.start, s.stop):
                self.codes.setdefault(frames[i].tobytes(), (k, float(i >= s.stop - 15)))

    def embed(self, frames: np.ndarray) -> np.ndarray:
        return np.array([self.codes[f.tobytes()] for f in frames], np.float32)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        same = reference[:, -1, 0] == test[:, -1, 0]
        return (same & (test[:, -1, 1] == 1.0)).astype(np.float32)


@dataclass(frozen=True)
class Course:
    """A teach and a repeat drive log of `COURSE`, the teach memory and the repeat frames."""

    teach: Path
    repeat: Path
    memory_path: Path
    memory: Memory
    repeat_frames: np.ndarray  # uint8 [135, 6, 16, 24]


@pytest.fixture(scope="session")
def course(tmp_path_factory: pytest.TempPathFactory) -> Course:
    from drivelog.io.memory import write_memory

    root = tmp_path_factory.mktemp("navigate-course")
    steering = steering_profile(COURSE)
    teach = make_drive_log(
        path=root / "teach.mcap", steering_norm=steering, width=96, height=64, seed=11,
        run_id="teach",
    )  # fmt: skip
    repeat = make_drive_log(
        path=root / "repeat.mcap", steering_norm=steering, width=96, height=64, seed=12,
        run_id="repeat",
    )  # fmt: skip
    memory = build_memory(teach, height=HEIGHT, width=WIDTH)
    write_memory(root / "memory.npz", memory)
    frames = read_model_frames(repeat, height=HEIGHT, width=WIDTH)
    return Course(teach, repeat, root / "memory.npz", memory, frames)


@pytest.fixture(scope="session")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One course, 3 runs of `COURSE` (runs 2 frames a section longer each), frame shards at
    16 x 24 with the mirrored course (and the pair shards)."""
    root = tmp_path_factory.mktemp("navigate-dataset")
    course_runs(root / "drives", COURSE)
    dataset = root / "dataset"
    label_drives([root / "drives"], dataset, LabelConfig())
    build_pairs(dataset, PairsConfig(height=HEIGHT, width=WIDTH, augment=("mirror",)))
    return dataset


@pytest.fixture(scope="session")
def mcn_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real tiny MCN checkpoint (untrained weights; the navigator tests centre its output)."""
    config = tiny_mcn_config()
    path = tmp_path_factory.mktemp("navigate-mcn") / "mcn.pt"
    return save_checkpoint(
        path, model=build_model(config, seed=0), train_config=TrainConfig(model=config)
    )


@pytest.fixture(scope="session")
def steer_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real tiny steering checkpoint (untrained per-task networks)."""
    from drivelog.navigate.config import SteerTrainConfig

    config = tiny_steer_config()
    path = tmp_path_factory.mktemp("navigate-steer") / "steer.pt"
    return save_steer_checkpoint(
        path,
        model=build_steer_model(config, seed=0),
        train_config=SteerTrainConfig(model=config),
        task_means=[0.0, -0.9, 0.9],
        task_frames=[1, 1, 1],
    )


@pytest.fixture(scope="session")
def centred_mcn_checkpoint(
    tmp_path_factory: pytest.TempPathFactory, course: Course, mcn_checkpoint: Path
) -> Path:
    """The tiny MCN with its output bias moved so that the median logit over the repeat run's
    windows (against every memory entry) is 0: p crosses 0.5 often, so the real model switches
    at frames that depend on its every output."""
    from drivelog.evaluate.one_shot import frame_windows
    from drivelog.model.checkpoint import load_checkpoint, restore_model
    from drivelog.model.mcn_scorer import MCNScorer

    model = restore_model(load_checkpoint(mcn_checkpoint))
    scorer = MCNScorer(model)
    live = frame_windows(scorer.embed(course.repeat_frames), 10)
    logits = []
    with torch.inference_mode():
        for entry in course.memory.frames:
            ref = np.repeat(scorer.embed(entry)[None], live.shape[0], axis=0)
            logits.append(
                model.score_embeddings(torch.from_numpy(ref), torch.from_numpy(live.copy()))
            )
        median = float(torch.cat(logits).median())
        model.differentiator.out.bias -= median  # type: ignore[operator, union-attr]
    path = tmp_path_factory.mktemp("navigate-centred") / "mcn.pt"
    return save_checkpoint(path, model=model, train_config=TrainConfig(model=model.config))
