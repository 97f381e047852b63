"""Labelled test datasets for the pairs stage, built directly (real drive logs, real Parquet).

`build_dataset` writes drive logs with `tests.factories.make_drive_log`, splits their steering
with `drivelog.label.threshold_rule.split_sections` and writes the tables with
`drivelog.io.dataset.write_dataset`, exactly in the layout `drivelog label` writes.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pytest

from drivelog.contracts.dataset import Role, RunStatus
from drivelog.contracts.drive_log import DriveLogMeta
from drivelog.io.atomic import sha256_file
from drivelog.io.dataset import write_dataset
from drivelog.io.drive_log import CameraImage, DriveLogWriter
from drivelog.io.images import encode_jpeg
from drivelog.label.threshold_rule import split_sections
from drivelog.pairs import PairsConfig, build_pairs
from tests.factories import PWM, make_drive_log, steering_profile, synthetic_image

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

END_FRAMES = 15
BUFFER_FRAMES = 10
FPS = 30.0
START_NS = 1_700_000_000_000_000_000


@dataclass(frozen=True)
class CourseSpec:
    """One course: its section sequence (direction, frames) and how many runs of it.

    ``stretch[r]`` frames are added to every section of run ``r`` (runs differ in length).
    """

    course_id: str
    sections: Sequence[tuple[str, int]]
    runs: int = 3
    stretch: Sequence[int] = ()
    width: int = 168
    height: int = 94
    cameras: tuple[str, ...] = ("left", "right")
    status: dict[str, str] = field(default_factory=dict)  # run id -> non-ok status
    pool: int = 0  # > 0: cycle through this many pre-encoded images (fast large drives)


def write_pooled_drive_log(
    path: Path, steering: np.ndarray, spec: CourseSpec, run_id: str, seed: int
) -> Path:
    """A drive log whose images cycle through ``spec.pool`` distinct JPEGs per camera."""
    images = [
        [
            encode_jpeg(synthetic_image(i, k, spec.width, spec.height, seed), 90)
            for k in range(len(spec.cameras))
        ]
        for i in range(spec.pool)
    ]
    period = round(1e9 / FPS)
    raw = PWM.raw_center + steering / 100.0 * (PWM.raw_right - PWM.raw_center)
    with DriveLogWriter(path, cameras=spec.cameras) as writer:
        for i, (s_raw, s_norm) in enumerate(zip(raw, steering, strict=True)):
            t = START_NS + i * period
            writer.add_frame(
                [CameraImage(t + k, data) for k, data in enumerate(images[i % spec.pool])],
                log_time_ns=t,
                steering_raw=float(s_raw),
                steering_norm=float(s_norm),
                throttle=0.3,
            )
        writer.finish(
            DriveLogMeta(
                course_id=spec.course_id,
                run_id=run_id,
                fps=FPS,
                cameras=spec.cameras,
                steering_calibration=PWM,
                source_file=str(path),
                source_format="test-factory",
                image_width=spec.width,
                image_height=spec.height,
            )
        )
    return path


def run_ids(spec: CourseSpec) -> list[str]:
    return [f"run{k}" for k in range(spec.runs)]


def build_dataset(root: Path, courses: Sequence[CourseSpec], *, seed: int = 0) -> Path:
    """Write drive logs under ``root/drives`` and a labelled dataset at ``root``."""
    drives, sections, frames = [], [], []
    period = round(1e9 / FPS)
    for c, spec in enumerate(courses):
        for r, run_id in enumerate(run_ids(spec)):
            extra = spec.stretch[r] if r < len(spec.stretch) else 0
            profile = [(d, n + extra) for d, n in spec.sections]
            steering = steering_profile(profile)
            relative = f"drives/{spec.course_id}-{run_id}.mcap"
            drive_seed = seed * 1000 + c * 10 + r
            if spec.pool:
                path = write_pooled_drive_log(root / relative, steering, spec, run_id, drive_seed)
            else:
                path = make_drive_log(
                    path=root / relative,
                    steering_norm=steering,
                    course_id=spec.course_id,
                    run_id=run_id,
                    cameras=spec.cameras,
                    width=spec.width,
                    height=spec.height,
                    fps=FPS,
                    seed=drive_seed,
                    start_time_ns=START_NS,
                )
            found = split_sections(steering)
            n = len(steering)
            times = START_NS + np.arange(n, dtype=np.int64) * period
            label = np.empty(n, dtype=object)
            section_of = np.zeros(n, dtype=np.int32)
            role = np.empty(n, dtype=object)
            for j, s in enumerate(found):
                end = s.end_start(END_FRAMES)
                buffer = s.buffer_start(END_FRAMES, BUFFER_FRAMES)
                sections.append(
                    {
                        "course_id": spec.course_id,
                        "run_id": run_id,
                        "section_index": j,
                        "direction": s.direction.value,
                        "start_frame": s.start,
                        "stop_frame": s.stop,
                        "start_time_ns": int(times[s.start]),
                        "end_time_ns": int(times[s.stop - 1]),
                        "end_start_frame": end,
                        "buffer_start_frame": buffer,
                        "n_frames": s.n_frames,
                    }
                )
                label[s.start : s.stop] = s.direction.value
                section_of[s.start : s.stop] = j
                role[s.start : buffer] = Role.BODY.value
                role[buffer:end] = Role.BUFFER.value
                role[end : s.stop] = Role.END.value
            raw = PWM.raw_center + steering / 100.0 * (PWM.raw_right - PWM.raw_center)
            frames.append(
                pd.DataFrame(
                    {
                        "course_id": spec.course_id,
                        "run_id": run_id,
                        "frame_index": np.arange(n, dtype=np.int32),
                        "log_time_ns": times,
                        "steering_raw": raw,
                        "steering_norm": steering.astype(np.float32),
                        "throttle": np.full(n, 0.3, dtype=np.float32),
                        "label": label,
                        "section_index": section_of,
                        "role": role,
                    }
                )
            )
            status = spec.status.get(run_id, RunStatus.OK.value)
            drives.append(
                {
                    "course_id": spec.course_id,
                    "run_id": run_id,
                    "path": relative,
                    "sha256": sha256_file(path),
                    "n_frames": n,
                    "fps": FPS,
                    "cameras": ",".join(spec.cameras),
                    "status": status,
                    "reason": "" if status == RunStatus.OK.value else "test says so",
                    "sequence": " ".join(s.direction.value for s in found),
                }
            )
    drives_df = pd.DataFrame(drives).astype({"n_frames": "int32"})
    int_columns = ("section_index", "start_frame", "stop_frame", "end_start_frame")
    int_columns += ("buffer_start_frame", "n_frames")
    sections_df = pd.DataFrame(sections).astype(dict.fromkeys(int_columns, "int32"))
    write_dataset(
        root,
        info={
            "fps": FPS,
            "label": {
                "turn_threshold": 25.0,
                "peak_threshold": 90.0,
                "end_frames": END_FRAMES,
                "buffer_frames": BUFFER_FRAMES,
            },
        },
        drives=drives_df,
        sections=sections_df,
        frames=pd.concat(frames, ignore_index=True),
    )
    return root


# Sections: straight 45 (body 20 -> negatives), left 30 (body 5: none), straight 50, right 40.
SMALL_COURSES = (
    CourseSpec("alpha", [("straight", 45), ("left", 30), ("straight", 50), ("right", 40)]),
    CourseSpec("beta", [("straight", 40), ("right", 45), ("straight", 40)], stretch=(0, 3, 6)),
)

# Few, small frames: fast configs for tests (2 shards a run at 40 frames a shard).
TINY_SHARDS = 40 * 6 * 47 * 84


def copy_dataset(source: Path, target: Path) -> Path:
    shutil.copytree(source, target)
    return target


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A labelled dataset of two stereo courses x 3 runs at 168x94 (do not modify: copy it)."""
    return build_dataset(tmp_path_factory.mktemp("small") / "dataset", SMALL_COURSES)


@pytest.fixture(scope="session")
def built_dataset(tmp_path_factory: pytest.TempPathFactory, small_dataset: Path) -> Path:
    """`small_dataset` with pairs built by the default config (do not modify: copy it)."""
    root = copy_dataset(small_dataset, tmp_path_factory.mktemp("built") / "dataset")
    build_pairs(root, PairsConfig(frame_shard_bytes=TINY_SHARDS))
    return root


@pytest.fixture
def dataset_copy(tmp_path: Path) -> Callable[[Path], Path]:
    """``dataset_copy(source)``: a private copy of a session dataset."""
    counter = iter(range(1000))

    def copy(source: Path) -> Path:
        return copy_dataset(source, tmp_path / f"copy-{next(counter)}")

    return copy
