"""The augmenters of docs/spec.md §3 as pure functions on frame arrays and section tables.

Frames are uint8 ``[N, C, H, W]`` at model size, channels camera-major RGB (``contracts.shards``).
Each augmented course is a course of its own; `course_variants` lists which exist for a config and
`pixel_transform` fixes, from the seed and the course id alone, what is done to its frames:

- mirror: flip every image horizontally AND swap the left and right eyes (a mirrored stereo rig);
  steering is negated and left/right labels swap (`mirror_sections`, `mirror_steering`).
- crop: one crop box per augmented course, resized back to the model size (INTER_LINEAR, since it
  enlarges). The box is chosen in the model-size frame, the same for both eyes.
- jitter (optional): one brightness offset and contrast factor per run, applied as a lookup table.
- rotate (optional): one small rotation per augmented course, about the image centre.

Order of application: mirror, crop, rotate, jitter.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.dataset import Direction
from drivelog.contracts.shards import Augmentation, augmented_course_id
from drivelog.pairs.config import Augmenter, PairsConfig

if TYPE_CHECKING:
    import pandas as pd


def stable_rng(seed: int, *keys: str | int) -> np.random.Generator:
    """A generator that depends only on ``seed`` and ``keys`` (not on process or order)."""
    words = [int(seed) & 0xFFFFFFFF]
    for key in keys:
        digest = hashlib.sha256(str(key).encode()).digest()
        words.extend(int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4))
    return np.random.default_rng(np.random.SeedSequence(words))


@dataclass(frozen=True, slots=True)
class CropBox:
    """A crop box in model-size pixels: rows ``[top, top+height)``, cols ``[left, left+width)``."""

    top: int
    left: int
    height: int
    width: int


def choose_crop_box(
    rng: np.random.Generator, *, height: int, width: int, min_scale: float, max_scale: float
) -> CropBox:
    """A box of ``scale`` x the frame's sides (same scale on both), at a random position."""
    scale = float(rng.uniform(min_scale, max_scale))
    box_h = max(1, min(height, round(height * scale)))
    box_w = max(1, min(width, round(width * scale)))
    top = int(rng.integers(0, height - box_h + 1))
    left = int(rng.integers(0, width - box_w + 1))
    return CropBox(top, left, box_h, box_w)


def mirror_frames(frames: np.ndarray) -> np.ndarray:
    """Flip horizontally and swap the eyes: new left = flipped right, new right = flipped left."""
    channels = frames.shape[1]
    if channels == 6:
        order = [3, 4, 5, 0, 1, 2]
        return np.ascontiguousarray(frames[:, order, :, ::-1])
    return np.ascontiguousarray(frames[:, :, :, ::-1])


def crop_frames(frames: np.ndarray, box: CropBox) -> np.ndarray:
    """Crop every frame to ``box`` and resize back to the frame size."""
    import cv2

    n, channels, height, width = frames.shape
    out = np.empty_like(frames)
    region = frames[:, :, box.top : box.top + box.height, box.left : box.left + box.width]
    for i in range(n):
        for c0 in range(0, channels, 3):
            image = np.ascontiguousarray(region[i, c0 : c0 + 3].transpose(1, 2, 0))
            resized = cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR)
            out[i, c0 : c0 + 3] = resized.transpose(2, 0, 1)
    return out


def rotate_frames(frames: np.ndarray, angle_deg: float) -> np.ndarray:
    """Rotate every image by ``angle_deg`` (counter-clockwise) about its centre, edges reflected."""
    import cv2

    n, channels, height, width = frames.shape
    matrix = cv2.getRotationMatrix2D(((width - 1) / 2.0, (height - 1) / 2.0), angle_deg, 1.0)
    out = np.empty_like(frames)
    for i in range(n):
        for c0 in range(0, channels, 3):
            image = np.ascontiguousarray(frames[i, c0 : c0 + 3].transpose(1, 2, 0))
            rotated = cv2.warpAffine(
                image,
                matrix,
                (width, height),
                flags=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REFLECT_101,
            )
            out[i, c0 : c0 + 3] = rotated.transpose(2, 0, 1)
    return out


def jitter_frames(frames: np.ndarray, *, brightness: float, contrast: float) -> np.ndarray:
    """``(x - 127.5) * contrast + 127.5 + brightness * 255``, rounded and clipped, via a table."""
    values = np.arange(256, dtype=np.float64)
    table = np.clip(np.rint((values - 127.5) * contrast + 127.5 + brightness * 255.0), 0, 255)
    lookup: np.ndarray = table.astype(np.uint8)[frames]
    return lookup


def mirror_steering(steering_norm: np.ndarray) -> np.ndarray:
    """Steering of a mirrored course: negated (-100 full left <-> +100 full right)."""
    return np.negative(np.asarray(steering_norm, dtype=np.float64))


def mirror_directions(directions: pd.Series) -> pd.Series:
    """Left <-> right, straight stays."""
    return directions.map(lambda d: Direction(d).mirrored().value)


def course_variants(config: PairsConfig) -> tuple[Augmentation, ...]:
    """The courses made from each source course: itself, then its augmented copies."""
    variants = [Augmentation.NONE]
    if config.uses(Augmenter.MIRROR):
        variants.append(Augmentation.MIRROR)
    if config.uses(Augmenter.CROP):
        variants.append(Augmentation.CROP)
        if config.uses(Augmenter.MIRROR):
            variants.append(Augmentation.MIRROR_CROP)
    return tuple(variants)


@dataclass(frozen=True, slots=True)
class PixelTransform:
    """Everything done to the frames of one run of one (augmented) course."""

    augmentation: Augmentation
    mirror: bool = False
    crop: CropBox | None = None
    rotation_deg: float = 0.0
    brightness: float = 0.0  # offset, fraction of 255
    contrast: float = 1.0  # factor

    @property
    def is_identity(self) -> bool:
        return (
            not self.mirror
            and self.crop is None
            and self.rotation_deg == 0.0
            and self.brightness == 0.0
            and self.contrast == 1.0
        )

    def to_dict(self) -> dict[str, Any]:
        crop = self.crop
        return {
            "augmentation": self.augmentation.value,
            "mirror": self.mirror,
            "crop": None if crop is None else [crop.top, crop.left, crop.height, crop.width],
            "rotation_deg": self.rotation_deg,
            "brightness": self.brightness,
            "contrast": self.contrast,
        }


def pixel_transform(
    config: PairsConfig, source_course_id: str, run_id: str, augmentation: Augmentation
) -> PixelTransform:
    """What happens to the frames of ``run_id`` in the ``augmentation`` copy of a course.

    Crop box and rotation depend on (seed, augmented course id): one per augmented course.
    Jitter depends on (seed, augmented course id, run id): one per run.
    """
    if augmentation is Augmentation.NONE:
        return PixelTransform(augmentation)
    course_id = augmented_course_id(source_course_id, augmentation)
    mirror = augmentation in (Augmentation.MIRROR, Augmentation.MIRROR_CROP)
    crop = None
    if augmentation in (Augmentation.CROP, Augmentation.MIRROR_CROP):
        crop = choose_crop_box(
            stable_rng(config.seed, "crop", course_id),
            height=config.height,
            width=config.width,
            min_scale=config.crop_min_scale,
            max_scale=config.crop_max_scale,
        )
    rotation = 0.0
    if config.uses(Augmenter.ROTATE):
        rng = stable_rng(config.seed, "rotate", course_id)
        rotation = round(float(rng.uniform(-1, 1)) * config.rotation_max_deg, 3)
    brightness, contrast = 0.0, 1.0
    if config.uses(Augmenter.JITTER):
        rng = stable_rng(config.seed, "jitter", course_id, run_id)
        brightness = round(float(rng.uniform(-1, 1)) * config.jitter_brightness, 4)
        contrast = round(1.0 + float(rng.uniform(-1, 1)) * config.jitter_contrast, 4)
    return PixelTransform(augmentation, mirror, crop, rotation, brightness, contrast)


def apply_transform(frames: np.ndarray, transform: PixelTransform) -> np.ndarray:
    """The frames of an augmented run from the source run's frames (pure)."""
    out = frames
    if transform.mirror:
        out = mirror_frames(out)
    if transform.crop is not None:
        out = crop_frames(out, transform.crop)
    if transform.rotation_deg != 0.0:
        out = rotate_frames(out, transform.rotation_deg)
    if transform.brightness != 0.0 or transform.contrast != 1.0:
        out = jitter_frames(out, brightness=transform.brightness, contrast=transform.contrast)
    return out


def augment_sections(sections: pd.DataFrame, variants: tuple[Augmentation, ...]) -> pd.DataFrame:
    """Sections of every course and its augmented copies (``PAIRS_SECTIONS_COLUMNS``).

    Frame ranges stay; a mirrored course's left and right sections swap direction.
    """
    import pandas as pd

    parts = []
    for augmentation in variants:
        part = sections.copy()
        part["source_course_id"] = sections["course_id"]
        part["augmentation"] = augmentation.value
        part["course_id"] = sections["course_id"].map(
            lambda c, a=augmentation: augmented_course_id(str(c), a)
        )
        if augmentation in (Augmentation.MIRROR, Augmentation.MIRROR_CROP):
            part["direction"] = mirror_directions(sections["direction"])
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    return out.sort_values(
        ["course_id", "run_id", "section_index"], kind="stable", ignore_index=True
    )
