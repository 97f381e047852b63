"""Build tiny real drive logs for tests: real JPEG frames written with drivelog's MCAP writer.

Frames are smooth colour fields whose hue follows the frame index (so frames differ and resize
cleanly), plus a little deterministic noise. Steering is given in normalised units and written raw
through a PWM-like calibration (1000/1500/2000 us), so normalisation runs for real.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from drivelog.contracts.drive_log import DriveLogMeta, SteeringCalibration
from drivelog.io.drive_log import CameraImage, DriveLogWriter
from drivelog.io.images import encode_jpeg

if TYPE_CHECKING:
    from collections.abc import Sequence

PWM = SteeringCalibration(raw_left=1000.0, raw_center=1500.0, raw_right=2000.0)


def synthetic_image(index: int, camera: int, width: int, height: int, seed: int = 0) -> np.ndarray:
    """A deterministic HxWx3 uint8 BGR test image for frame ``index`` of camera ``camera``."""
    rng = np.random.default_rng(seed * 1_000_003 + index * 7 + camera)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    phase = index * 0.15 + camera * 0.5
    b = 127 + 100 * np.sin(xs / width * 6.28 + phase)
    g = 127 + 100 * np.cos(ys / height * 6.28 + phase * 0.7)
    r = 127 + 100 * np.sin((xs + ys) / (width + height) * 12.0 - phase)
    image = np.stack([b, g, r], axis=-1) + rng.normal(0, 4, (height, width, 3))
    return np.clip(image, 0, 255).astype(np.uint8)


def steering_profile(sections: Sequence[tuple[str, int]], peak: float = 100.0) -> np.ndarray:
    """Normalised steering for ``[(direction, n_frames), ...]``: turns ramp up to ``peak``."""
    parts = []
    for direction, n in sections:
        if direction == "straight":
            parts.append(np.zeros(n))
        else:
            sign = 1.0 if direction == "right" else -1.0
            ramp = np.sin(np.linspace(0.0, np.pi, n)) * 0.2 + 0.8
            parts.append(sign * peak * ramp)
    return np.concatenate(parts) if parts else np.zeros(0)


def make_drive_log(
    *,
    path: Path,
    steering_norm: Sequence[float] | np.ndarray | None = None,
    n_frames: int = 60,
    course_id: str = "course",
    run_id: str = "run",
    cameras: Sequence[str] = ("left", "right"),
    width: int = 672,
    height: int = 376,
    fps: float = 30.0,
    seed: int = 0,
    calibration: SteeringCalibration = PWM,
    quality: int = 85,
    start_time_ns: int = 1_700_000_000_000_000_000,
) -> Path:
    """Write a real drive log and return its path."""
    steering = (
        np.zeros(n_frames) if steering_norm is None else np.asarray(steering_norm, dtype=float)
    )
    period_ns = round(1e9 / fps)
    # invert the piecewise-linear normalisation to get raw units
    raw = np.where(
        steering >= 0,
        calibration.raw_center
        + steering / 100.0 * (calibration.raw_right - calibration.raw_center),
        calibration.raw_center + steering / 100.0 * (calibration.raw_center - calibration.raw_left),
    )
    with DriveLogWriter(path, cameras=cameras) as writer:
        for i, (s_raw, s_norm) in enumerate(zip(raw, steering, strict=True)):
            t = start_time_ns + i * period_ns
            images = [
                CameraImage(
                    t + k * 1000, encode_jpeg(synthetic_image(i, k, width, height, seed), quality)
                )
                for k in range(len(cameras))
            ]
            writer.add_frame(
                images,
                log_time_ns=t,
                steering_raw=float(s_raw),
                steering_norm=float(s_norm),
                throttle=0.3,
            )
        writer.finish(
            DriveLogMeta(
                course_id=course_id,
                run_id=run_id,
                fps=fps,
                cameras=tuple(cameras),
                steering_calibration=calibration,
                source_file=str(path),
                source_format="test-factory",
                image_width=width,
                image_height=height,
            )
        )
    return path


def course_runs(
    drives: Path,
    sections: Sequence[tuple[str, int]],
    *,
    runs: int = 3,
    width: int = 96,
    height: int = 64,
) -> list[Path]:
    """``runs`` drive logs of one course ("course") into ``drives``: run k drives every section
    2k frames longer (as a human's runs differ), each with its own image noise."""
    return [
        make_drive_log(
            path=drives / f"run{run}.mcap",
            steering_norm=steering_profile([(d, n + 2 * run) for d, n in sections]),
            course_id="course",
            run_id=f"run{run}",
            width=width,
            height=height,
            seed=run,
        )
        for run in range(runs)
    ]
