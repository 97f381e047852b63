"""Read frame and pair shards for training (see `drivelog.contracts.shards` for the layout).

The training stage consumes `PairBatch`es from a `PairReader`. A batch holds each *distinct* frame
of its pairs once (`frames`), and the pairs' reference and test windows as row indexes into it:
the windows of one section overlap heavily, so the extractor runs once per distinct frame.

Frames come from a memory-mapped raw uint8 cache (`open_frame_cache`) built once from the frame
shards, never from Parquet per window (docs/performance.md: memmap 330k frames/s, row-group reads
0.9k). `read_frames_manifest` / `read_pairs_manifest` read and version-check the manifests.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterator


@dataclass(frozen=True, slots=True)
class PairBatch:
    """Up to 8 pairs from one section of one course (docs/spec.md §5)."""

    frames: np.ndarray  # uint8 [F, C, H, W]: the distinct frames of the batch
    ref_index: np.ndarray  # int64 [B, 10]: rows of `frames` forming each reference window
    test_index: np.ndarray  # int64 [B, 10]: rows of `frames` forming each test window
    label: np.ndarray  # float32 [B]: 1 = positive (section end), 0 = negative
    pair_id: np.ndarray  # int64 [B]
    batch_id: int
    course_id: str
    section_index: int

    def __len__(self) -> int:
        return int(self.label.shape[0])

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """(reference, test) as uint8 [B, 10, C, H, W] each: the naive layout."""
        return self.frames[self.ref_index], self.frames[self.test_index]


# --- manifests -------------------------------------------------------------------------------

REBUILD_HINT = "rebuild the shards with `drivelog pairs build DATASET`"


@dataclass(frozen=True, slots=True)
class FrameRunEntry:
    """One run of one course (augmented ones included) in the frame shards."""

    course_id: str
    run_id: str
    source_course_id: str
    augmentation: str
    n_frames: int


@dataclass(frozen=True, slots=True)
class ShardEntry:
    """One shard as the manifest lists it; ``path`` relative to the manifest's folder."""

    path: str
    rows: int
    bytes: int
    sha256: str
    course_id: str = ""
    run_id: str = ""
    start_frame: int = 0
    stop_frame: int = 0


@dataclass(frozen=True)
class Manifest:
    """A frames or pairs manifest: its folder, its own sha256 and what it lists."""

    folder: Path
    sha256: str
    data: dict[str, Any]
    shards: tuple[ShardEntry, ...]

    @property
    def config(self) -> dict[str, Any]:
        config: dict[str, Any] = self.data.get("config", {})
        return config


@dataclass(frozen=True)
class FramesManifest(Manifest):
    runs: tuple[FrameRunEntry, ...] = ()
    channels: int = 0
    height: int = 0
    width: int = 0

    @property
    def frame_bytes(self) -> int:
        return self.channels * self.height * self.width

    def run_offsets(self) -> dict[tuple[str, str], tuple[int, int]]:
        """(course, run) -> (first row in the frame cache, frames): runs in manifest order."""
        offsets: dict[tuple[str, str], tuple[int, int]] = {}
        row = 0
        for run in self.runs:
            offsets[run.course_id, run.run_id] = (row, run.n_frames)
            row += run.n_frames
        return offsets


def _read_manifest_json(path: Path, expected_format: str) -> tuple[dict[str, Any], str]:
    from drivelog.contracts.shards import SHARDS_FORMAT_VERSION
    from drivelog.errors import ContractError, FormatVersionError

    if not path.is_file():
        raise ContractError(
            f"{path.parent.parent}: no {path.parent.name}/{path.name} (no complete "
            f"`drivelog pairs build` here); {REBUILD_HINT}"
        )
    raw = path.read_bytes()
    try:
        data: dict[str, Any] = json.loads(raw)
    except ValueError as err:
        raise ContractError(f"{path}: not readable JSON ({err}); {REBUILD_HINT}") from err
    if data.get("format") != expected_format:
        raise ContractError(f"{path}: format is {data.get('format')!r}, not {expected_format!r}")
    if data.get("format_version") != SHARDS_FORMAT_VERSION:
        raise FormatVersionError(
            path, expected_format, data.get("format_version"), SHARDS_FORMAT_VERSION, REBUILD_HINT
        )
    return data, hashlib.sha256(raw).hexdigest()


def _shard_entries(data: dict[str, Any]) -> tuple[ShardEntry, ...]:
    keys = set(ShardEntry.__dataclass_fields__)
    return tuple(ShardEntry(**{k: v for k, v in s.items() if k in keys}) for s in data["shards"])


def read_frames_manifest(dataset_root: Path) -> FramesManifest:
    """``DATASET/frames/manifest.json``, version-checked."""
    from drivelog.contracts.shards import FRAMES_DIR, FRAMES_FORMAT, MANIFEST_NAME

    folder = Path(dataset_root) / FRAMES_DIR
    data, digest = _read_manifest_json(folder / MANIFEST_NAME, FRAMES_FORMAT)
    keys = set(FrameRunEntry.__dataclass_fields__)
    runs = tuple(FrameRunEntry(**{k: v for k, v in r.items() if k in keys}) for r in data["runs"])
    return FramesManifest(
        folder=folder,
        sha256=digest,
        data=data,
        shards=_shard_entries(data),
        runs=runs,
        channels=int(data["channels"]),
        height=int(data["height"]),
        width=int(data["width"]),
    )


def read_pairs_manifest(dataset_root: Path) -> Manifest:
    """``DATASET/pairs/manifest.json``, version-checked."""
    from drivelog.contracts.shards import MANIFEST_NAME, PAIRS_DIR, PAIRS_FORMAT

    folder = Path(dataset_root) / PAIRS_DIR
    data, digest = _read_manifest_json(folder / MANIFEST_NAME, PAIRS_FORMAT)
    return Manifest(folder=folder, sha256=digest, data=data, shards=_shard_entries(data))


# --- the frame cache -------------------------------------------------------------------------

CACHE_PREFIX = "frames-"
CACHE_ARRAY = "frames.npy"  # raw uint8 behind a 128-byte .npy header
CACHE_INDEX = "index.json"


@dataclass(frozen=True)
class FrameCache:
    """Every frame of the shards in one memory-mapped uint8 ``[N, C, H, W]`` array."""

    path: Path
    array: np.ndarray
    offsets: dict[tuple[str, str], tuple[int, int]]


def _shard_pixels(path: Path, entry: ShardEntry, manifest: FramesManifest) -> Iterator[np.ndarray]:
    """The pixels of one frame shard, row group by row group, as ``[n, C, H, W]`` views."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from drivelog.errors import ContractError

    shape = (manifest.channels, manifest.height, manifest.width)
    expected = entry.start_frame
    try:
        handle = pq.ParquetFile(path)
        for group in range(handle.num_row_groups):
            table = handle.read_row_group(group, columns=["frame_index", "pixels"])
            index = table.column("frame_index").to_numpy()
            if not np.array_equal(index, np.arange(expected, expected + len(index))):
                raise ContractError(
                    f"{path}: frame indexes {index[:1]}.. are not the manifest's "
                    f"{entry.start_frame}..{entry.stop_frame}; {REBUILD_HINT}"
                )
            expected += len(index)
            for chunk in table.column("pixels").chunks:
                n = len(chunk)
                offsets = np.frombuffer(chunk.buffers()[1], dtype=np.int32)[
                    chunk.offset : chunk.offset + n + 1
                ]
                if not (np.diff(offsets) == manifest.frame_bytes).all():
                    raise ContractError(
                        f"{path}: a frame is not {manifest.frame_bytes} bytes; {REBUILD_HINT}"
                    )
                data = np.frombuffer(chunk.buffers()[2], dtype=np.uint8)
                yield data[offsets[0] : offsets[-1]].reshape(n, *shape)
    except (OSError, pa.ArrowException) as err:
        raise ContractError(
            f"{path}: unreadable frame shard ({err}); check with `drivelog pairs verify`, "
            f"then {REBUILD_HINT}"
        ) from err
    if expected != entry.stop_frame:
        raise ContractError(
            f"{path}: holds frames up to {expected}, the manifest says {entry.stop_frame}; "
            f"check with `drivelog pairs verify`, then {REBUILD_HINT}"
        )


def open_frame_cache(
    dataset_root: Path,
    manifest: FramesManifest | None = None,
    *,
    cache_dir: Path | None = None,
) -> FrameCache:
    """The frame cache of a dataset, built once from the frame shards when missing or stale.

    It lives in ``cache_dir`` (default ``DATASET/cache``) under a folder named by the frames
    manifest's checksum, written under a temporary name and renamed when complete. In the default
    folder, caches of older manifests are removed; in any, those a killed process left half-built.
    """
    from drivelog.contracts.shards import CACHE_DIR
    from drivelog.io.atomic import (
        atomic_path,
        is_partial,
        remove_stale_leftovers,
        write_json_atomic,
    )

    root = Path(dataset_root)
    manifest = manifest or read_frames_manifest(root)
    default_dir = root / CACHE_DIR
    folder_root = Path(cache_dir) if cache_dir is not None else default_dir
    folder = folder_root / f"{CACHE_PREFIX}{manifest.sha256[:24]}"
    offsets = manifest.run_offsets()
    total = sum(n for _, n in offsets.values())
    shape = (total, manifest.channels, manifest.height, manifest.width)
    index = {
        "frames_manifest_sha256": manifest.sha256,
        "shape": list(shape),
        "runs": [[c, r, o, n] for (c, r), (o, n) in offsets.items()],
    }
    index_path = folder / CACHE_INDEX
    remove_stale_leftovers(folder_root)  # caches half-built by a killed process
    if not (index_path.is_file() and json.loads(index_path.read_text()) == index):
        with atomic_path(folder) as tmp:
            tmp.mkdir(parents=True)
            array = np.lib.format.open_memmap(
                tmp / CACHE_ARRAY, mode="w+", dtype=np.uint8, shape=shape
            )
            for entry in manifest.shards:
                row, _ = offsets[entry.course_id, entry.run_id]
                row += entry.start_frame
                for block in _shard_pixels(manifest.folder / entry.path, entry, manifest):
                    array[row : row + block.shape[0]] = block
                    row += block.shape[0]
            array.flush()
            del array
            write_json_atomic(tmp / CACHE_INDEX, index)
        if folder_root == default_dir:
            for old in folder_root.glob(f"{CACHE_PREFIX}*"):
                if old != folder and not is_partial(old):
                    shutil.rmtree(old, ignore_errors=True)
    array = np.load(folder / CACHE_ARRAY, mmap_mode="r")
    return FrameCache(path=folder, array=array, offsets=offsets)


def read_shard_frames(
    dataset_root: Path, course_id: str, run_id: str, start: int, stop: int
) -> np.ndarray:
    """Frames ``[start, stop)`` of one run straight from the shards (row groups, no cache).

    For a few windows (a contact sheet); training reads through `PairReader`'s cache.
    """
    import pyarrow.parquet as pq

    from drivelog.errors import ContractError

    manifest = read_frames_manifest(dataset_root)
    out = np.empty((stop - start, manifest.channels, manifest.height, manifest.width), np.uint8)
    filled = 0
    for entry in manifest.shards:
        if (entry.course_id, entry.run_id) != (course_id, run_id):
            continue
        lo, hi = max(start, entry.start_frame), min(stop, entry.stop_frame)
        if lo >= hi:
            continue
        handle = pq.ParquetFile(manifest.folder / entry.path)
        first = entry.start_frame
        for group in range(handle.num_row_groups):
            n = handle.metadata.row_group(group).num_rows
            g_lo, g_hi = max(lo, first), min(hi, first + n)
            if g_lo < g_hi:
                table = handle.read_row_group(group, columns=["pixels"])
                rows = table.column("pixels").to_pylist()[g_lo - first : g_hi - first]
                for k, data in enumerate(rows):
                    out[g_lo - start + k] = np.frombuffer(data, np.uint8).reshape(out.shape[1:])
                filled += g_hi - g_lo
            first += n
    if filled != stop - start:
        raise ContractError(
            f"{manifest.folder}: course {course_id!r} run {run_id!r} has no frames "
            f"{start}..{stop} in the shards; {REBUILD_HINT}"
        )
    return out


# --- the reader ------------------------------------------------------------------------------


class PairReader:
    """Batches of pairs for training, frames from a memory-mapped cache of the frame shards.

    ``PairReader(DATASET, split="train")`` reads the pair index of one split (``train`` or
    ``val``); the frame cache is built on first use under ``DATASET/cache`` (or ``cache_dir``).
    Nothing but the pair index (a few ints a pair) is held in memory.
    """

    def __init__(
        self, dataset_root: Path, *, split: str = "train", cache_dir: Path | None = None
    ) -> None:
        from drivelog.contracts.shards import WINDOW_FRAMES, Split
        from drivelog.errors import ContractError, PairsError

        self.dataset_root = Path(dataset_root)
        if split not in {s.value for s in Split}:
            raise PairsError(f"unknown split {split!r}; use train or val")
        self.split = split
        self._cache_dir = cache_dir
        self.frames_manifest = read_frames_manifest(self.dataset_root)
        self.pairs_manifest = read_pairs_manifest(self.dataset_root)
        if self.pairs_manifest.data.get("frames_manifest_sha256") != self.frames_manifest.sha256:
            raise ContractError(
                f"{self.pairs_manifest.folder}: the pair shards were built for other frame "
                f"shards than {self.frames_manifest.folder} holds; {REBUILD_HINT}"
            )
        self.channels = self.frames_manifest.channels
        self.height = self.frames_manifest.height
        self.width = self.frames_manifest.width
        self.window = WINDOW_FRAMES
        self.config: dict[str, Any] = self.pairs_manifest.config
        self._offsets = self.frames_manifest.run_offsets()
        self._load_index()
        self._cache: FrameCache | None = None

    def _load_index(self) -> None:
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        from drivelog.contracts.shards import PAIR_SHARD_COLUMNS
        from drivelog.contracts.tables import check_columns
        from drivelog.errors import ContractError

        tables = []
        for entry in self.pairs_manifest.shards:
            path = self.pairs_manifest.folder / entry.path
            try:
                table = pq.read_table(path)
            except (OSError, pa.ArrowException) as err:
                raise ContractError(
                    f"{path}: unreadable pair shard ({err}); check with `drivelog pairs verify`, "
                    f"then {REBUILD_HINT}"
                ) from err
            check_columns(path, table.column_names, PAIR_SHARD_COLUMNS, REBUILD_HINT)
            tables.append(table.filter(pc.equal(table.column("split"), self.split)))
        names = [c.name for c in PAIR_SHARD_COLUMNS]
        table = pa.concat_tables([t.select(names) for t in tables]) if tables else None
        if table is None or table.num_rows == 0:
            self._set_empty()
            return
        table = table.sort_by([("batch_id", "ascending"), ("pair_id", "ascending")])
        course = table.column("course_id").combine_chunks().dictionary_encode()
        courses = [str(c) for c in course.dictionary.to_pylist()]
        course_code = course.indices.to_numpy(zero_copy_only=False).astype(np.int64)
        n = table.num_rows
        ref_row = np.empty(n, dtype=np.int64)
        test_row = np.empty(n, dtype=np.int64)
        for name, out in (("ref", ref_row), ("test", test_row)):
            runs = table.column(f"{name}_run").combine_chunks().dictionary_encode()
            run_names = [str(r) for r in runs.dictionary.to_pylist()]
            run_code = runs.indices.to_numpy(zero_copy_only=False).astype(np.int64)
            starts = table.column(f"{name}_start").to_numpy().astype(np.int64)
            lookup_offset = np.full((len(courses), len(run_names)), -1, dtype=np.int64)
            lookup_frames = np.zeros((len(courses), len(run_names)), dtype=np.int64)
            for c, course_id in enumerate(courses):
                for r, run_id in enumerate(run_names):
                    if (course_id, run_id) in self._offsets:
                        lookup_offset[c, r], lookup_frames[c, r] = self._offsets[course_id, run_id]
            offset = lookup_offset[course_code, run_code]
            frames = lookup_frames[course_code, run_code]
            bad = (offset < 0) | (starts < 0) | (starts + self.window > frames)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise ContractError(
                    f"{self.pairs_manifest.folder}: pair {table.column('pair_id')[k]} has a "
                    f"{name} window (course {courses[course_code[k]]!r}, run "
                    f"{run_names[run_code[k]]!r}, start {starts[k]}) outside the frame shards; "
                    f"{REBUILD_HINT}"
                )
            out[:] = offset + starts
        batch_id = table.column("batch_id").to_numpy()
        starts_at = np.flatnonzero(np.concatenate(([True], batch_id[1:] != batch_id[:-1])))
        self._ref_row, self._test_row = ref_row, test_row
        self._label = table.column("label").to_numpy().astype(np.float32)
        self._pair_id = table.column("pair_id").to_numpy().astype(np.int64)
        self._section = table.column("section_index").to_numpy().astype(np.int64)
        self._course_code = course_code
        self._course_names = courses
        self._batch_bounds = np.append(starts_at, n)
        self._batch_ids = batch_id[starts_at].astype(np.int64)
        self.courses: tuple[str, ...] = tuple(sorted(courses))

    def _set_empty(self) -> None:
        empty = np.zeros(0, dtype=np.int64)
        self._ref_row = self._test_row = self._pair_id = self._section = empty
        self._course_code = empty
        self._label = np.zeros(0, dtype=np.float32)
        self._course_names = []
        self._batch_bounds = np.zeros(1, dtype=np.int64)
        self._batch_ids = empty
        self.courses = ()

    @property
    def num_pairs(self) -> int:
        return int(self._label.shape[0])

    @property
    def num_batches(self) -> int:
        return int(self._batch_ids.shape[0])

    @property
    def runs(self) -> tuple[tuple[str, str], ...]:
        """Every (course, run) in the frame shards, augmented courses included."""
        return tuple(self._offsets)

    @property
    def cache(self) -> FrameCache:
        """The frame cache (built from the shards on first use)."""
        if self._cache is None:
            self._cache = open_frame_cache(
                self.dataset_root, self.frames_manifest, cache_dir=self._cache_dir
            )
        return self._cache

    def batches(self, *, seed: int, shuffle: bool = True) -> Iterator[PairBatch]:
        """One epoch of batches; with ``shuffle`` their order is a permutation drawn from ``seed``.

        Each batch is one section of one course; its frames are the distinct frames of its
        windows, read from the memory-mapped cache (a copy of a few MB per batch).
        """
        order = (
            np.random.default_rng(seed).permutation(self.num_batches)
            if shuffle
            else np.arange(self.num_batches)
        )
        for b in order:
            yield self.batch(int(b))

    def batch(self, index: int) -> PairBatch:
        """Batch ``index`` (0 .. num_batches - 1, in batch-id order) of the split: what
        `batches` yields, read on its own (`drivelog.train.pair_dataset` samples by index)."""
        if not 0 <= index < self.num_batches:
            raise IndexError(f"batch {index} of {self.num_batches}")
        steps = np.arange(self.window, dtype=np.int64)
        lo, hi = int(self._batch_bounds[index]), int(self._batch_bounds[index + 1])
        rows = np.concatenate(
            [self._ref_row[lo:hi, None] + steps, self._test_row[lo:hi, None] + steps]
        )
        distinct, inverse = np.unique(rows, return_inverse=True)
        inverse = inverse.reshape(rows.shape).astype(np.int64)
        return PairBatch(
            frames=self.cache.array[distinct],
            ref_index=inverse[: hi - lo],
            test_index=inverse[hi - lo :],
            label=self._label[lo:hi].copy(),
            pair_id=self._pair_id[lo:hi].copy(),
            batch_id=int(self._batch_ids[index]),
            course_id=self._course_names[int(self._course_code[lo])],
            section_index=int(self._section[lo]),
        )

    def run_frames(self, course_id: str, run_id: str) -> np.ndarray:
        """Every frame of one run, uint8 ``[N, C, H, W]``, a memory-mapped view (no copy)."""
        from drivelog.errors import PairsError

        if (course_id, run_id) not in self._offsets:
            known = ", ".join(f"{c}/{r}" for c, r in list(self._offsets)[:8])
            raise PairsError(
                f"{self.dataset_root}: no frames of course {course_id!r} run {run_id!r} in the "
                f"frame shards (runs with status ok only; e.g. {known})"
            )
        offset, n = self._offsets[course_id, run_id]
        view: np.ndarray = self.cache.array[offset : offset + n]
        return view
