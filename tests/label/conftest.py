"""Drive logs for the label stage's tests: small real MCAPs (84x47 or 168x94 stereo JPEG)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from drivelog.contracts.drive_log import DriveLogMeta
from drivelog.io.drive_log import CameraImage, DriveLogWriter
from drivelog.io.images import encode_jpeg
from tests.factories import PWM, make_drive_log, steering_profile, synthetic_image

if TYPE_CHECKING:
    from collections.abc import Callable

# A course: straight, left, straight, right, straight (250 frames).
COURSE = [("straight", 60), ("left", 40), ("straight", 50), ("right", 40), ("straight", 60)]
# The same course with an extra short right turn near the end (a "noisy lap").
NOISY = [
    ("straight", 60),
    ("left", 40),
    ("straight", 50),
    ("right", 40),
    ("straight", 10),
    ("right", 30),
    ("straight", 20),
]


def write_course(
    folder: Path,
    *,
    course_id: str = "c1",
    shifts: tuple[int, ...] = (0, 4, -3),
    profile: list[tuple[str, int]] | None = None,
    width: int = 84,
    height: int = 47,
    peak: float = 100.0,
) -> list[Path]:
    """Runs of one course with the same images (same place per frame index) and the steering
    shifted by ``shifts`` frames: the steering-defined ends wander, the place does not."""
    base = steering_profile(profile or COURSE, peak=peak)
    return [
        make_drive_log(
            path=folder / f"{course_id}-r{k}.mcap",
            steering_norm=np.roll(base, shift),
            course_id=course_id,
            run_id=f"r{k}",
            width=width,
            height=height,
            seed=k,
        )
        for k, shift in enumerate(shifts)
    ]


def write_future_drive_log(path: Path) -> Path:
    """A drive log that says it is format version 99 (this drivelog reads 1 and 2)."""
    with DriveLogWriter(path, cameras=["center"]) as writer:
        for i in range(3):
            image = encode_jpeg(synthetic_image(i, 0, 84, 47), 80)
            writer.add_frame(
                [CameraImage(i, image)], log_time_ns=i, steering_raw=0, steering_norm=0, throttle=0
            )
        writer.finish(
            DriveLogMeta("c", "r", 30.0, ("center",), PWM, "x", "test", format_version=99)
        )
    return path


@pytest.fixture(scope="module")
def course_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three consistent runs of course c1 and one noisy run r3 (an extra short right turn)."""
    folder = tmp_path_factory.mktemp("drives")
    write_course(folder)
    make_drive_log(
        path=folder / "c1-r3.mcap",
        steering_norm=steering_profile(NOISY),
        course_id="c1",
        run_id="r3",
        width=84,
        height=47,
        seed=3,
    )
    return folder


@pytest.fixture
def drive(tmp_path: Path) -> Callable[..., Path]:
    """``drive(steering, run_id=..., course_id=...)``: one small real drive log."""
    counter = iter(range(1_000))

    def build(steering: np.ndarray, **kwargs: object) -> Path:
        k = next(counter)
        kwargs.setdefault("run_id", f"r{k}")
        kwargs.setdefault("course_id", "c")
        kwargs.setdefault("width", 84)
        kwargs.setdefault("height", 47)
        path = tmp_path / "drives" / f"{kwargs['course_id']}-{kwargs['run_id']}.mcap"
        return make_drive_log(path=path, steering_norm=steering, **kwargs)  # type: ignore[arg-type]

    return build
