"""What `drivelog pairs build` made of a section, for `drivelog review`'s pairs panel.

`PairsView` reads the pair index (``pairs/chunk-*/*.parquet``) once per pairs manifest and
answers: how many pairs a section of a course has (by kind and split, and in its augmented
courses), a few of them (those that involve the shown run first), and one pair as a PNG: the
reference window above the test window at model size, read from the frame shards the network
trains on (so a mirrored or cropped course shows its own pixels), one request per pair.

`drivelog label` removes a dataset's pairs when it rewrites the sections (a correction applied),
so the pairs shown are always those of the sections shown; the page then says to build them again.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.shards import (
    PAIR_SHARD_COLUMNS,
    PAIRS_DIR,
    PAIRS_SECTIONS_COLUMNS,
    PAIRS_SECTIONS_PATH,
    WINDOW_FRAMES,
    PairKind,
)

if TYPE_CHECKING:
    import pandas as pd

    from drivelog.io.shards import FramesManifest

MANIFEST = f"{PAIRS_DIR}/manifest.json"
KINDS = tuple(k.value for k in PairKind)
DEFAULT_SHOWN = 4  # pairs of each kind listed for a section
MAX_SHOWN = 50
_GROUPS_KEPT = 16  # decoded row groups of the frame shards kept (a section's windows share them)


@dataclass
class _Index:
    stamp: float
    pairs: pd.DataFrame
    sections: pd.DataFrame  # pairs/sections.parquet: what the pairs were built from


@dataclass
class PairsView:
    """The pairs of one dataset folder (read again when `drivelog pairs build` rewrote them)."""

    root: Path
    _index: _Index | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _frames: tuple[float, FramesManifest, list[tuple[str, str, int, int, str, int]]] | None = None
    _groups: OrderedDict[tuple[str, int], np.ndarray] = field(default_factory=OrderedDict)
    _group_lock: threading.Lock = field(default_factory=threading.Lock)

    def built(self) -> bool:
        return (self.root / MANIFEST).is_file()

    def index(self) -> _Index:
        import pandas as pd
        import pyarrow.parquet as pq

        from drivelog.io.dataset import read_table
        from drivelog.io.shards import REBUILD_HINT, read_pairs_manifest

        stamp = (self.root / MANIFEST).stat().st_mtime
        with self._lock:
            if self._index is None or self._index.stamp != stamp:
                manifest = read_pairs_manifest(self.root)
                names = [c.name for c in PAIR_SHARD_COLUMNS]
                tables = [
                    pq.read_table(manifest.folder / e.path, columns=names).to_pandas()
                    for e in manifest.shards
                ]
                pairs = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
                sections = read_table(
                    self.root / PAIRS_SECTIONS_PATH, PAIRS_SECTIONS_COLUMNS, REBUILD_HINT
                )
                self._index = _Index(stamp, pairs, sections)
            return self._index

    def section(
        self, course_id: str, run_id: str, section_index: int, shown: int
    ) -> dict[str, Any]:
        """Counts of a section's pairs and up to ``shown`` of each kind (this run's first)."""
        index = self.index()
        pairs = index.pairs
        sections = index.sections
        related = sections[
            (sections.source_course_id == course_id) & (sections.course_id != course_id)
        ]
        augmented = sorted({str(c) for c in related.course_id})
        mine = pairs[(pairs.section_index == section_index) & (pairs.course_id == course_id)]
        counts = {
            kind: {
                split: int(((mine.kind == kind) & (mine.split == split)).sum())
                for split in ("train", "val")
            }
            for kind in KINDS
        }
        in_augmented = {
            c: int(((pairs.course_id == c) & (pairs.section_index == section_index)).sum())
            for c in augmented
        }
        involves = (mine.ref_run == run_id) | (mine.test_run == run_id)
        ordered = mine.assign(_own=~involves).sort_values(["_own", "pair_id"], kind="stable")
        listed = [
            _pair_record(row)
            for kind in KINDS
            for row in ordered[ordered.kind == kind].head(shown).to_dict("records")
        ]
        return {
            "built": True,
            "section": section_index,
            "course_id": course_id,
            "total": len(mine),
            "involving_run": int(involves.sum()),
            "counts": counts,
            "augmented": in_augmented,
            "pairs": listed,
            "window_frames": WINDOW_FRAMES,
        }

    def pair(self, pair_id: int) -> dict[str, Any] | None:
        pairs = self.index().pairs
        found = pairs[pairs.pair_id == pair_id]
        return None if found.empty else _pair_record(found.iloc[0].to_dict())

    def pair_png(self, pair: dict[str, Any]) -> bytes:
        """The reference window above the test window (first camera, model size) as a PNG."""
        import cv2

        from drivelog.pairs.show import window_strip

        course = str(pair["course_id"])
        strips = []
        for run, start in (
            (pair["ref_run"], pair["ref_start"]),
            (pair["test_run"], pair["test_start"]),
        ):
            strips.append(window_strip(self.window(course, str(run), int(start))))
        gap = np.full((3, strips[0].shape[1], 3), 255, np.uint8)
        image = np.concatenate([strips[0], gap, strips[1]], axis=0)
        ok, data = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
            raise ValueError("cannot encode the pair image")
        return bytes(data)

    def window(self, course_id: str, run_id: str, start: int) -> np.ndarray:
        """Frames ``[start, start + 10)`` of a run from the frame shards, ``[10, C, H, W]``: the
        row groups they lie in are decoded once and kept (a few, least recently used out)."""
        from drivelog.errors import ContractError
        from drivelog.io.shards import REBUILD_HINT

        manifest, groups = self._frame_groups()
        stop = start + WINDOW_FRAMES
        shape = (manifest.channels, manifest.height, manifest.width)
        out = np.empty((WINDOW_FRAMES, *shape), np.uint8)
        filled = 0
        for course, run, first, last, path, group in groups:
            if (course, run) != (course_id, run_id) or last <= start or first >= stop:
                continue
            pixels = self._group(manifest, path, group, shape)
            lo, hi = max(start, first), min(stop, last)
            out[lo - start : hi - start] = pixels[lo - first : hi - first]
            filled += hi - lo
        if filled != WINDOW_FRAMES:
            raise ContractError(
                f"{manifest.folder}: course {course_id!r} run {run_id!r} has no frames "
                f"{start}..{stop} in the shards; {REBUILD_HINT}"
            )
        return out

    def _frame_groups(self) -> tuple[FramesManifest, list[tuple[str, str, int, int, str, int]]]:
        """The frames manifest and every row group as (course, run, first, stop, shard, group)."""
        import pyarrow.parquet as pq

        from drivelog.contracts.shards import FRAMES_DIR
        from drivelog.io.shards import read_frames_manifest

        stamp = (self.root / FRAMES_DIR / "manifest.json").stat().st_mtime
        with self._group_lock:
            if self._frames is None or self._frames[0] != stamp:
                manifest = read_frames_manifest(self.root)
                groups = []
                for entry in manifest.shards:
                    meta = pq.ParquetFile(manifest.folder / entry.path).metadata
                    first = entry.start_frame
                    for group in range(meta.num_row_groups):
                        rows = meta.row_group(group).num_rows
                        groups.append(
                            (entry.course_id, entry.run_id, first, first + rows, entry.path, group)
                        )
                        first += rows
                self._frames = (stamp, manifest, groups)
                self._groups.clear()
            return self._frames[1], self._frames[2]

    def _group(
        self, manifest: FramesManifest, path: str, group: int, shape: tuple[int, int, int]
    ) -> np.ndarray:
        import pyarrow.parquet as pq

        key = (path, group)
        with self._group_lock:
            if key in self._groups:
                self._groups.move_to_end(key)
                return self._groups[key]
        table = pq.ParquetFile(manifest.folder / path).read_row_group(group, columns=["pixels"])
        column = table.column("pixels").to_pylist()
        pixels = np.frombuffer(b"".join(column), np.uint8).reshape(len(column), *shape)
        with self._group_lock:
            self._groups[key] = pixels
            while len(self._groups) > _GROUPS_KEPT:
                self._groups.popitem(last=False)
        return pixels


def _pair_record(row: dict[Any, Any]) -> dict[str, Any]:
    pair_id = int(row["pair_id"])
    return {
        "pair_id": pair_id,
        "kind": str(row["kind"]),
        "split": str(row["split"]),
        "batch_id": int(row["batch_id"]),
        "course_id": str(row["course_id"]),
        "section_index": int(row["section_index"]),
        "augmentation": str(row["augmentation"]),
        "ref_run": str(row["ref_run"]),
        "ref_start": int(row["ref_start"]),
        "test_run": str(row["test_run"]),
        "test_start": int(row["test_start"]),
        "image": f"/api/pairs/{pair_id}.png",
    }
