"""The augmenters (docs/spec.md §3) as pure functions on frame arrays and section tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from drivelog.contracts.shards import Augmentation
from drivelog.pairs.augment import (
    CropBox,
    apply_transform,
    augment_sections,
    choose_crop_box,
    course_variants,
    crop_frames,
    jitter_frames,
    mirror_frames,
    mirror_steering,
    pixel_transform,
    rotate_frames,
    stable_rng,
)
from drivelog.pairs.config import PairsConfig


def _frames(n: int = 2, channels: int = 6, h: int = 47, w: int = 84) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, size=(n, channels, h, w), dtype=np.uint8)


def test_mirror_flips_and_swaps_the_eyes() -> None:
    frames = _frames()
    out = mirror_frames(frames)
    w = frames.shape[3]
    for x in (0, 1, 40, w - 1):
        # new left eye = the right eye seen in a mirror, and the other way round
        assert np.array_equal(out[:, 0:3, :, x], frames[:, 3:6, :, w - 1 - x])
        assert np.array_equal(out[:, 3:6, :, x], frames[:, 0:3, :, w - 1 - x])
    assert out.flags.c_contiguous


def test_mirror_of_mono_frames_only_flips() -> None:
    frames = _frames(channels=3)
    assert np.array_equal(mirror_frames(frames), frames[:, :, :, ::-1])


@settings(max_examples=30, deadline=None)
@given(
    frames=arrays(
        np.uint8,
        st.tuples(st.integers(1, 3), st.sampled_from([3, 6]), st.integers(1, 9), st.integers(1, 9)),
    )
)
def test_mirroring_twice_is_the_identity(frames: np.ndarray) -> None:
    assert np.array_equal(mirror_frames(mirror_frames(frames)), frames)


def test_mirror_negates_steering_and_swaps_left_and_right() -> None:
    assert mirror_steering(np.array([-100.0, 0.0, 42.0])).tolist() == [100.0, -0.0, -42.0]
    sections = pd.DataFrame(
        {
            "course_id": ["c"] * 3,
            "run_id": ["r"] * 3,
            "section_index": [0, 1, 2],
            "direction": ["straight", "left", "right"],
            "start_frame": [0, 10, 20],
        }
    )
    out = augment_sections(sections, (Augmentation.NONE, Augmentation.MIRROR))
    mirrored = out[out["course_id"] == "c+mirror"]
    assert mirrored["direction"].tolist() == ["straight", "right", "left"]
    assert mirrored["source_course_id"].tolist() == ["c"] * 3
    assert mirrored["augmentation"].tolist() == ["mirror"] * 3
    assert mirrored["start_frame"].tolist() == [0, 10, 20]
    assert out[out["course_id"] == "c"]["direction"].tolist() == ["straight", "left", "right"]


def test_course_variants_follow_the_augment_option() -> None:
    assert course_variants(PairsConfig(augment=())) == (Augmentation.NONE,)
    assert course_variants(PairsConfig()) == (Augmentation.NONE, Augmentation.MIRROR)
    assert course_variants(PairsConfig(augment=("crop",))) == (Augmentation.NONE, Augmentation.CROP)
    assert course_variants(PairsConfig(augment=("mirror", "crop"))) == tuple(Augmentation)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), low=st.floats(0.1, 1.0), span=st.floats(0.0, 1.0))
def test_crop_boxes_lie_inside_the_frame_at_the_asked_scale(
    seed: int, low: float, span: float
) -> None:
    high = min(1.0, low + span)
    box = choose_crop_box(
        np.random.default_rng(seed), height=47, width=84, min_scale=low, max_scale=high
    )
    assert box.top >= 0
    assert box.top + box.height <= 47
    assert box.left >= 0
    assert box.left + box.width <= 84
    assert round(47 * low) - 1 <= box.height <= round(47 * high) + 1


def test_crop_resizes_back_to_the_frame_size() -> None:
    frames = np.full((2, 6, 47, 84), 77, dtype=np.uint8)
    out = crop_frames(frames, CropBox(3, 5, 40, 70))
    assert out.shape == frames.shape
    assert (out == 77).all()
    assert np.array_equal(crop_frames(_frames(), CropBox(0, 0, 47, 84)), _frames())
    # a box over the left half of a left-dark, right-bright frame gives a dark frame
    half = np.zeros((1, 3, 47, 84), dtype=np.uint8)
    half[..., 42:] = 255
    assert crop_frames(half, CropBox(0, 0, 47, 40)).max() == 0


def test_one_crop_box_per_augmented_course_seeded() -> None:
    config = PairsConfig(augment=("crop",), seed=3)
    a = pixel_transform(config, "c1", "r0", Augmentation.CROP)
    b = pixel_transform(config, "c1", "r1", Augmentation.CROP)
    c = pixel_transform(config, "c2", "r0", Augmentation.CROP)
    other_seed = pixel_transform(
        PairsConfig(augment=("crop",), seed=4), "c1", "r0", Augmentation.CROP
    )
    assert a.crop is not None
    assert a.crop == b.crop  # every run of the course
    assert a.crop != c.crop or a.crop != other_seed.crop
    assert pixel_transform(config, "c1", "r0", Augmentation.NONE).is_identity


def test_jitter_is_a_table_and_identity_at_zero() -> None:
    frames = _frames()
    assert np.array_equal(jitter_frames(frames, brightness=0.0, contrast=1.0), frames)
    brighter = jitter_frames(frames, brightness=0.1, contrast=1.0).astype(int)
    assert (brighter >= frames).all()
    assert np.abs(brighter - np.minimum(frames.astype(int) + 26, 255)).max() <= 1
    flat = jitter_frames(frames, brightness=0.0, contrast=0.5).astype(int)
    assert flat.std() < frames.std()


def test_rotation_keeps_shape_and_zero_is_identity() -> None:
    frames = _frames()
    assert np.array_equal(rotate_frames(frames, 0.0), frames)
    out = rotate_frames(frames, 4.0)
    assert out.shape == frames.shape
    assert not np.array_equal(out, frames)


def test_transforms_apply_in_order_and_depend_only_on_seed_and_ids() -> None:
    config = PairsConfig(augment=("mirror", "crop", "jitter", "rotate"), seed=5)
    t1 = pixel_transform(config, "c", "r0", Augmentation.MIRROR_CROP)
    t2 = pixel_transform(config, "c", "r0", Augmentation.MIRROR_CROP)
    assert t1 == t2
    assert t1.mirror
    assert t1.crop is not None
    assert t1.rotation_deg != 0
    assert t1.contrast != 1
    jittered_r1 = pixel_transform(config, "c", "r1", Augmentation.MIRROR_CROP)
    assert jittered_r1.crop == t1.crop
    assert jittered_r1.brightness != t1.brightness
    frames = _frames()
    expected = jitter_frames(
        rotate_frames(crop_frames(mirror_frames(frames), t1.crop), t1.rotation_deg),
        brightness=t1.brightness,
        contrast=t1.contrast,
    )
    assert np.array_equal(apply_transform(frames, t1), expected)


def test_stable_rng_depends_on_keys_not_on_order_of_calls() -> None:
    a = stable_rng(1, "x", 2).integers(0, 1 << 30, 4)
    stable_rng(1, "y").integers(0, 10)
    b = stable_rng(1, "x", 2).integers(0, 1 << 30, 4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, stable_rng(1, "x", 3).integers(0, 1 << 30, 4))


@pytest.mark.parametrize("augmentation", list(Augmentation))
def test_augmented_course_ids_are_derived_from_the_source(augmentation: Augmentation) -> None:
    sections = pd.DataFrame(
        {"course_id": ["c"], "run_id": ["r"], "section_index": [0], "direction": ["left"]}
    )
    out = augment_sections(sections, (augmentation,))
    expected = "c" if augmentation is Augmentation.NONE else f"c+{augmentation.value}"
    assert out["course_id"].tolist() == [expected]
