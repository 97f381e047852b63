"""One optimizer step's input: the section batches of a step grouped, merged into one (frames
concatenated, window indexes offset) and, with ``views``, seen through two random cameras.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from drivelog.errors import TrainError
from drivelog.model.naive import class_name, section_end_rows
from drivelog.train.views import ViewConfig, two_views

if TYPE_CHECKING:
    from drivelog.io.shards import PairBatch


class PairSource(Protocol):
    """Anything that yields an epoch of `PairBatch`es for a seed (`PairReader` does)."""

    def batches(self, *, seed: int) -> Iterable[PairBatch]: ...


@dataclass(frozen=True, slots=True)
class MergedBatch:
    """Several section batches as one: frames concatenated, window indexes offset."""

    frames: np.ndarray
    ref_index: np.ndarray
    test_index: np.ndarray
    label: np.ndarray
    class_rows: np.ndarray  # naive classifier: rows of `frames` with a known section-end class
    class_ids: np.ndarray


def merge_batches(
    batches: Sequence[PairBatch], class_index: dict[str, int] | None = None
) -> MergedBatch:
    """Stack section batches into one step's input (each keeps its own frames)."""
    offsets = np.cumsum([0] + [b.frames.shape[0] for b in batches])
    rows: list[np.ndarray] = []
    ids: list[np.ndarray] = []
    if class_index is not None:
        for batch, offset in zip(batches, offsets, strict=False):
            key = class_name(batch.course_id, batch.section_index)
            if key not in class_index:
                raise TrainError(
                    f"batch {batch.batch_id}: section end {key!r} is not one of the naive "
                    f"classifier's {len(class_index)} classes; the pair shards changed since "
                    f"training started, start a new run"
                )
            end_rows = section_end_rows(batch) + offset
            rows.append(end_rows)
            ids.append(np.full(end_rows.shape, class_index[key], dtype=np.int64))
    frames = batches[0].frames if len(batches) == 1 else np.concatenate([b.frames for b in batches])
    return MergedBatch(
        frames=frames,
        ref_index=np.concatenate([b.ref_index + o for b, o in zip(batches, offsets, strict=False)]),
        test_index=np.concatenate(
            [b.test_index + o for b, o in zip(batches, offsets, strict=False)]
        ),
        label=np.concatenate([b.label for b in batches]).astype(np.float32),
        class_rows=np.concatenate(rows) if rows else np.zeros(0, np.int64),
        class_ids=np.concatenate(ids) if ids else np.zeros(0, np.int64),
    )


def two_views_batch(merged: MergedBatch, rng: np.random.Generator) -> MergedBatch:
    """``merged`` with its reference and test frames seen through two random cameras
    (`TrainConfig.views`, `drivelog.train.views`)."""
    frames, ref_index, test_index = two_views(
        merged.frames, merged.ref_index, merged.test_index, rng, ViewConfig()
    )
    return dataclasses.replace(merged, frames=frames, ref_index=ref_index, test_index=test_index)


def group_batches(batches: Iterable[PairBatch], size: int) -> Iterator[list[PairBatch]]:
    """Consecutive groups of ``size`` batches (the last one may be smaller)."""
    group: list[PairBatch] = []
    for batch in batches:
        group.append(batch)
        if len(group) == size:
            yield group
            group = []
    if group:
        yield group
