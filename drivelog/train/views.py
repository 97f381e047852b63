"""Training-time views: the reference and the test side of a batch seen through different cameras.

Teach and repeat drives of a path differ in light, white balance and where the camera points
(a car held a little to one side, a camera mounted a few degrees off). The pair shards hold what
was recorded; `two_views` draws, for each optimizer step, one random camera for the frames of the
reference windows and another for the frames of the test windows, so that the extractor learns
to match places across such changes instead of matching pixels of one world's paint.

A camera here is: a horizontal shift (the yaw: 1 px at 84 px wide is about 1 deg), a gain, a
gamma, per-channel gains (white balance) and sensor noise. Both eyes of a stereo frame get the
same camera. The frames of one side share it, so a window stays a consistent sequence.

Pure numpy on uint8 ``[F, C, H, W]`` frames; the batch keeps its distinct-frames layout (a
frame used by both sides is stored twice, once per view).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ViewConfig:
    """How far the two views of a step may differ (`TrainConfig.views`)."""

    shift_px: int = 4
    """Largest horizontal shift, model-size pixels (either way)."""
    gain: float = 0.35
    """Largest log gain (exposure), either way: 0.35 is x0.70..x1.42."""
    gamma: float = 0.25
    """Largest log gamma, either way."""
    white_balance: float = 0.06
    """Std of the log gain of each colour channel."""
    noise: float = 3.0
    """Largest std of added pixel noise, 8-bit levels."""


@dataclass(frozen=True, slots=True)
class Camera:
    """One random view: what `apply_camera` does to a side's frames."""

    shift: int
    gain: float
    gamma: float
    channel_gain: tuple[float, float, float]
    noise: float


def view_rng(seed: int, step: int) -> np.random.Generator:
    """The cameras of optimizer step ``step``: a function of the run's seed and the step alone,
    so a resumed run draws what an unbroken one would."""
    return np.random.default_rng([seed, 404, step])


def draw_camera(rng: np.random.Generator, config: ViewConfig) -> Camera:
    shift = int(rng.integers(-config.shift_px, config.shift_px + 1))
    gain = float(np.exp(rng.uniform(-config.gain, config.gain)))
    gamma = float(np.exp(rng.uniform(-config.gamma, config.gamma)))
    red, green, blue = (float(g) for g in np.exp(rng.normal(0.0, config.white_balance, 3)))
    noise = float(rng.uniform(0.0, config.noise))
    return Camera(shift, gain, gamma, (red, green, blue), noise)


def apply_camera(frames: np.ndarray, camera: Camera, rng: np.random.Generator) -> np.ndarray:
    """``frames`` (uint8 ``[F, C, H, W]``, C = 3 per eye) through ``camera``; a new array."""
    out = frames.astype(np.float32) * (1.0 / 255.0)
    if camera.shift:
        shift = camera.shift
        out = np.roll(out, shift, axis=3)
        if shift > 0:  # the edge column fills the strip the shift uncovered
            out[..., :shift] = out[..., shift : shift + 1]
        else:
            out[..., shift:] = out[..., shift - 1 : shift]
    eyes = out.shape[1] // 3
    gains = np.tile(np.asarray(camera.channel_gain, np.float32), eyes) * camera.gain
    out *= gains[None, :, None, None]
    np.clip(out, 0.0, 1.0, out=out)
    out **= camera.gamma
    out *= 255.0
    if camera.noise > 0:
        out += rng.normal(0.0, camera.noise, out.shape).astype(np.float32)
    result: np.ndarray = np.clip(out + 0.5, 0.0, 255.0).astype(np.uint8)
    return result


def two_views(
    frames: np.ndarray,
    ref_index: np.ndarray,
    test_index: np.ndarray,
    rng: np.random.Generator,
    config: ViewConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frames, ref_index, test_index) with the reference frames seen by one random camera and
    the test frames by another; only the frames the windows use are kept."""
    ref_rows, ref_new = np.unique(ref_index, return_inverse=True)
    test_rows, test_new = np.unique(test_index, return_inverse=True)
    ref_frames = apply_camera(frames[ref_rows], draw_camera(rng, config), rng)
    test_frames = apply_camera(frames[test_rows], draw_camera(rng, config), rng)
    return (
        np.concatenate([ref_frames, test_frames]),
        ref_new.reshape(ref_index.shape).astype(np.int64),
        (test_new.reshape(test_index.shape) + ref_rows.size).astype(np.int64),
    )
