"""Model-size frame shards and pair shards that `drivelog pairs build` adds to a dataset.

Format version 1.

::

    DATASET/
      frames/chunk-000/file-000.parquet   one row per frame at model size (FRAME_SHARD_COLUMNS)
      frames/manifest.json                written last: shards, rows, sha256, config, image shape
      pairs/sections.parquet              sections of every course, augmented ones included
      pairs/chunk-000/file-000.parquet    one row per (reference window, test window) pair
      pairs/manifest.json                 written last
      cache/                              memory-mapped frame arrays built from the shards

Pixels: ``C x H x W`` uint8, row-major, channels camera-major in RGB order: ``[L.R, L.G, L.B, R.R,
R.G, R.B]`` for stereo (C = 6), ``[R, G, B]`` for mono (C = 3). Default H x W = 47 x 84
(docs/spec.md §4).

Augmented courses are courses of their own (docs/spec.md §3) with ids derived from the original:
``<course>+mirror``, ``<course>+crop``, ``<course>+mirror+crop``; `augmented_course_id` builds them.

A window is 10 consecutive frames ``[start, start + 10)`` of one run. A pair row holds indexes only,
never pixels: the training reader looks frames up in the frame shards (through the cache).
"""

from __future__ import annotations

from enum import StrEnum
from typing import Final

from drivelog.contracts.dataset import SECTIONS_COLUMNS
from drivelog.contracts.tables import Column

SHARDS_FORMAT_VERSION: Final = 1
FRAMES_FORMAT: Final = "drivelog-frames"
PAIRS_FORMAT: Final = "drivelog-pairs"

FRAMES_DIR: Final = "frames"
PAIRS_DIR: Final = "pairs"
CACHE_DIR: Final = "cache"
MANIFEST_NAME: Final = "manifest.json"
SHARD_PATH_PATTERN: Final = "chunk-{chunk:03d}/file-{file:03d}.parquet"
SHARDS_PER_CHUNK: Final = 1000
FRAME_SHARD_TARGET_BYTES: Final = 100 * 1024 * 1024
PAIRS_SECTIONS_PATH: Final = "pairs/sections.parquet"

WINDOW_FRAMES: Final = 10
DEFAULT_HEIGHT: Final = 47
DEFAULT_WIDTH: Final = 84

PARQUET_META_KEY: Final = "drivelog"  # key-value metadata key holding the JSON config


class Augmentation(StrEnum):
    NONE = "none"
    MIRROR = "mirror"
    CROP = "crop"
    MIRROR_CROP = "mirror+crop"


class PairKind(StrEnum):
    POSITIVE = "positive"
    NEGATIVE = "negative"
    NEAR_NEGATIVE = "near-negative"


class Split(StrEnum):
    TRAIN = "train"
    VAL = "val"


def augmented_course_id(course_id: str, augmentation: Augmentation) -> str:
    """The id of an augmented copy of a course (docs/spec.md §3: its own id, derived from the
    original)."""
    if augmentation is Augmentation.NONE:
        return course_id
    return f"{course_id}+{augmentation.value}"


FRAME_SHARD_COLUMNS: Final = (
    Column("course_id", "string", "course id (augmented courses have their own)"),
    Column("run_id", "string", "run id"),
    Column("frame_index", "int32", "index in the run's drive log"),
    Column("augmentation", "string", "Augmentation applied to this frame"),
    Column("pixels", "binary", "C*H*W uint8, channels camera-major RGB"),
)

PAIR_SHARD_COLUMNS: Final = (
    Column("pair_id", "int64", "unique, dense 0..N-1"),
    Column("batch_id", "int64", "batch of up to 8 pairs from one section of one course"),
    Column("split", "string", "Split: train | val"),
    Column("course_id", "string", "course id"),
    Column("section_index", "int32", "section of the course"),
    Column("label", "int8", "1 = the test window is the section end (positive), 0 = not"),
    Column("kind", "string", "PairKind: positive | negative | near-negative"),
    Column("augmentation", "string", "Augmentation of the course"),
    Column("ref_run", "string", "run of the reference window"),
    Column("ref_start", "int32", "first frame of the reference window"),
    Column("test_run", "string", "run of the test window"),
    Column("test_start", "int32", "first frame of the test window"),
)

PAIRS_SECTIONS_COLUMNS: Final = (
    *SECTIONS_COLUMNS,
    Column("source_course_id", "string", "the original course an augmented course derives from"),
    Column("augmentation", "string", "Augmentation of the course"),
)
