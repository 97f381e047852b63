"""Training frames of the task networks: every model-size frame of a dataset, its steering and task.

Pixels come from the frame shards of `drivelog pairs build` through the memory-mapped frame cache
(`drivelog.io.shards.open_frame_cache`); the steering (``steering_norm``) and the task (``label``:
the direction of the frame's section, docs/spec.md §2) from the dataset's frame table. Augmented
courses (docs/spec.md §3) reuse their source course's rows: a mirrored course negates the steering
and swaps left and right, so the mirrored frames of a left section train the right network; a
cropped course keeps both. Where the shards hold no mirrored copy of a run, `SteerSamples.mirror`
marks frames to mirror on the fly (`mirror_frames`, the transform `drivelog pairs build` applies).

`build_samples` is the pure core (arrays in, arrays out); `load_samples` reads a dataset.
"""

from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.dataset import Direction
from drivelog.contracts.shards import Augmentation
from drivelog.errors import TrainError
from drivelog.navigate.config import STEERING_SCALE, TASKS, SteerTrainConfig

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.io.shards import FrameCache

REBUILD = "rebuild the frame shards with `drivelog pairs build DATASET`"
_MIRRORED = (Augmentation.MIRROR.value, Augmentation.MIRROR_CROP.value)
_CROPPED = (Augmentation.CROP.value, Augmentation.MIRROR_CROP.value)
_STEREO_MIRROR_ORDER = (3, 4, 5, 0, 1, 2)  # new left eye = old right eye, flipped


@dataclass(frozen=True, slots=True)
class RunFrames:
    """One run of the frame shards with its labels, ready to sample from."""

    course_id: str  # as in the shards (augmented courses have their own id)
    run_id: str
    source_course_id: str
    augmentation: str  # an `Augmentation` value
    first_row: int  # row of its frame 0 in the frame cache
    steering_norm: np.ndarray  # float [n], of the SOURCE run, -100..100 (+ right)
    labels: np.ndarray  # str [n], of the SOURCE run: straight | left | right

    @property
    def n_frames(self) -> int:
        return int(self.steering_norm.shape[0])


@dataclass(frozen=True, slots=True)
class SteerSamples:
    """Every training and validation frame of the task networks, one row each."""

    rows: np.ndarray  # int64 [N]: row in the frame cache
    steering: np.ndarray  # float32 [N]: target, normalised (-1 .. 1), negated when mirrored
    task: np.ndarray  # int64 [N]: index into TASKS, swapped when mirrored
    mirror: np.ndarray  # bool [N]: mirror the cached frame on the fly
    val: np.ndarray  # bool [N]: held out for validation
    courses: tuple[str, ...]  # source courses
    val_runs: tuple[str, ...]  # "course/run" of the held-out runs (split run/course)
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def subset(self, mask: np.ndarray) -> SteerSamples:
        return SteerSamples(
            rows=self.rows[mask],
            steering=self.steering[mask],
            task=self.task[mask],
            mirror=self.mirror[mask],
            val=self.val[mask],
            courses=self.courses,
            val_runs=self.val_runs,
            warnings=self.warnings,
        )

    def task_counts(self) -> list[int]:
        return [int((self.task == k).sum()) for k in range(len(TASKS))]

    def task_means(self) -> list[float]:
        """Mean normalised steering per task (0 for a task without frames): the baseline."""
        return [
            float(self.steering[self.task == k].mean()) if (self.task == k).any() else 0.0
            for k in range(len(TASKS))
        ]


def mirror_frames(frames: np.ndarray) -> np.ndarray:
    """uint8 ``[N, C, H, W]``: flip horizontally and, for stereo, swap the eyes (docs/spec.md
    §3)."""
    if frames.shape[1] == 6:
        frames = frames[:, _STEREO_MIRROR_ORDER]
    return np.ascontiguousarray(frames[:, :, :, ::-1])


def _rng(seed: int, *keys: str) -> np.random.Generator:
    words = [int(seed) & 0xFFFFFFFF, *(zlib.crc32(k.encode()) for k in keys)]
    return np.random.default_rng(np.random.SeedSequence(words))


def _held_out(n: int, fraction: float) -> int:
    """How many of ``n`` items to hold out: ``round(fraction * n)``, at least 1, at most n - 1."""
    if n < 2 or fraction <= 0:
        return 0
    return min(max(round(fraction * n), 1), n - 1)


def validation_masks(
    runs: Sequence[tuple[str, str, int]], config: SteerTrainConfig
) -> dict[tuple[str, str], np.ndarray]:
    """(source course, run) -> bool ``[n_frames]``: which frames are held out (`split`).

    ``runs``: (source course, run id, frames) of the original runs; augmented copies of a run
    take its mask, so a held-out run is held out in every copy. Deterministic in the seed.
    """
    masks = {(c, r): np.zeros(n, dtype=bool) for c, r, n in runs}
    fraction = config.val_fraction
    if config.split == "course":
        courses = sorted({c for c, _, _ in runs})
        chosen = _rng(config.seed, "course").permutation(len(courses))
        held = {courses[k] for k in chosen[: _held_out(len(courses), fraction)]}
        for (c, _), mask in masks.items():
            mask[:] = c in held
    elif config.split == "run":
        for course in sorted({c for c, _, _ in runs}):
            ids = sorted(r for c, r, _ in runs if c == course)
            chosen = _rng(config.seed, "run", course).permutation(len(ids))
            for k in chosen[: _held_out(len(ids), fraction)]:
                masks[course, ids[k]][:] = True
    else:
        for (c, r), mask in masks.items():
            blocks = -(-mask.shape[0] // config.block_frames)
            chosen = _rng(config.seed, "block", c, r).permutation(blocks)
            for b in chosen[: _held_out(blocks, fraction)]:
                mask[b * config.block_frames : (b + 1) * config.block_frames] = True
    return masks


def build_samples(runs: Sequence[RunFrames], config: SteerTrainConfig) -> SteerSamples:
    """The samples of ``runs`` under ``config`` (augmentations, mirror, split); pure."""
    wanted = {Augmentation.NONE.value}
    if config.mirror:
        wanted.add(Augmentation.MIRROR.value)
    if config.crop:
        wanted.add(Augmentation.CROP.value)
    if config.mirror and config.crop:
        wanted.add(Augmentation.MIRROR_CROP.value)
    originals = {(r.source_course_id, r.run_id): r.n_frames for r in runs}
    masks = validation_masks([(c, r, n) for (c, r), n in sorted(originals.items())], config)
    mirrored_in_shards = {
        (r.source_course_id, r.run_id) for r in runs if r.augmentation == Augmentation.MIRROR.value
    }
    parts: list[tuple[np.ndarray, ...]] = []
    for run in runs:
        if run.augmentation not in wanted:
            continue
        key = (run.source_course_id, run.run_id)
        passes = [run.augmentation in _MIRRORED]
        on_the_fly = (
            config.mirror
            and run.augmentation == Augmentation.NONE.value
            and key not in mirrored_in_shards
        )
        if on_the_fly:
            passes.append(True)
        parts.extend(_run_samples(run, m, on_the_fly and m, masks[key]) for m in passes)
    if not parts:
        raise TrainError(f"no frames to train the task networks on; {REBUILD}")
    rows, steering, task, mirror, val = (np.concatenate(p) for p in zip(*parts, strict=True))
    samples = SteerSamples(
        rows=rows,
        steering=steering,
        task=task,
        mirror=mirror,
        val=val,
        courses=tuple(sorted({r.source_course_id for r in runs})),
        val_runs=tuple(f"{c}/{r}" for (c, r), m in sorted(masks.items()) if m.all() and m.size),
    )
    return _with_warnings(samples, config)


def _run_samples(
    run: RunFrames, mirrored: bool, on_the_fly: bool, val: np.ndarray
) -> tuple[np.ndarray, ...]:
    n = run.n_frames
    steering = np.asarray(run.steering_norm, dtype=np.float64) / STEERING_SCALE
    directions = [Direction(str(d)) for d in run.labels]
    if mirrored:
        steering = -steering
        directions = [d.mirrored() for d in directions]
    return (
        run.first_row + np.arange(n, dtype=np.int64),
        np.clip(steering, -1.0, 1.0).astype(np.float32),
        np.array([TASKS.index(d) for d in directions], dtype=np.int64),
        np.full(n, on_the_fly, dtype=bool),
        val.copy(),
    )


def _with_warnings(samples: SteerSamples, config: SteerTrainConfig) -> SteerSamples:
    warnings: list[str] = []
    train = samples.subset(~samples.val)
    missing = [str(TASKS[k]) for k, n in enumerate(train.task_counts()) if n == 0]
    if missing:
        effect = (
            "their networks stay untrained"
            if config.model.arch == "per-task"
            else "the shared network never sees them"
        )
        warnings.append(
            f"no training frames of task(s) {', '.join(missing)}: {effect} (drive courses with "
            f"those turns, or keep --mirror on)"
        )
    if not samples.val.any() and config.val_fraction > 0:
        what = "courses" if config.split == "course" else "runs of a course"
        warnings.append(
            f"no validation frames (split {config.split!r} needs at least two {what}); the best "
            f"checkpoint is chosen by training loss"
        )
    return dataclasses.replace(samples, warnings=tuple(warnings))


def dataset_runs(dataset_root: Path) -> tuple[list[RunFrames], FrameCache, dict[str, Any]]:
    """Every run of a dataset's frame shards with its source run's steering and labels, the frame
    cache, and the dataset's ``meta/info.json``."""
    from drivelog.io.dataset import read_dataset
    from drivelog.io.shards import open_frame_cache, read_frames_manifest

    root = Path(dataset_root)
    manifest = read_frames_manifest(root)
    dataset = read_dataset(root)
    table = dataset.frames
    grouped = {
        (str(c), str(r)): g.sort_values("frame_index")
        for (c, r), g in table.groupby(["course_id", "run_id"], sort=False)
    }
    cache = open_frame_cache(root, manifest)
    runs: list[RunFrames] = []
    for entry in manifest.runs:
        key = (entry.source_course_id, entry.run_id)
        rows = grouped.get(key)
        where = f"{root}: course {entry.source_course_id!r} run {entry.run_id!r}"
        if rows is None:
            raise TrainError(
                f"{where} is in the frame shards but not in the frame table; {REBUILD}"
            )
        index = rows["frame_index"].to_numpy()
        if index.shape[0] != entry.n_frames or not np.array_equal(index, np.arange(entry.n_frames)):
            raise TrainError(
                f"{where}: the frame table has {index.shape[0]} frames, the frame shards "
                f"{entry.n_frames}; {REBUILD}"
            )
        first_row, _ = cache.offsets[entry.course_id, entry.run_id]
        runs.append(
            RunFrames(
                course_id=entry.course_id,
                run_id=entry.run_id,
                source_course_id=entry.source_course_id,
                augmentation=entry.augmentation,
                first_row=first_row,
                steering_norm=rows["steering_norm"].to_numpy(dtype=np.float64),
                labels=rows["label"].to_numpy(dtype=str),
            )
        )
    if manifest.channels != 0 and not runs:
        raise TrainError(f"{root}: the frame shards list no runs; {REBUILD}")
    return runs, cache, dataset.info


def load_samples(
    dataset_root: Path, config: SteerTrainConfig
) -> tuple[SteerSamples, FrameCache, dict[str, Any]]:
    """`build_samples` over a dataset: the samples, the frame cache and ``meta/info.json``."""
    runs, cache, info = dataset_runs(dataset_root)
    shape = tuple(int(s) for s in cache.array.shape[1:])
    if shape != config.model.frame_shape:
        c, h, w = shape
        mc, mh, mw = config.model.frame_shape
        raise TrainError(
            f"{dataset_root}: frames are {c}x{h}x{w} (CxHxW) but the steering model expects "
            f"{mc}x{mh}x{mw}; set the model's channels/height/width to the dataset's"
        )
    return build_samples(runs, config), cache, info
