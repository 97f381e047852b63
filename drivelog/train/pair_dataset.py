"""A dataset's pair shards as a torch ``Dataset``, and the sampler `drivelog train` deals them with.

For your own training loop::

    from torch.utils.data import DataLoader
    from drivelog.train.pair_dataset import PairBatches, PairBatchSampler, pair_tensors

    data = PairBatches("dataset", split="train")   # item k: section batch k (a PairBatch)
    sampler = PairBatchSampler(len(data), seed=0)  # under torchrun: this rank's share
    loader = DataLoader(data, sampler=sampler, batch_size=None, num_workers=2)
    for epoch in range(10):
        sampler.set_epoch(epoch)
        for batch in loader:
            t = pair_tensors(batch)  # frames uint8 [F, C, H, W]; ref/test_index [8, 10]; label
            logits = model.forward_batch(t["frames"], t["ref_index"], t["test_index"])

An item is one whole batch of the paper's (8 pairs from one section of one course, docs/spec.md §5)
with the distinct frames of its windows, so ``batch_size=None``: the loader does not stack items.
Frames come from the memory-mapped frame cache (`drivelog.io.shards.PairReader`); a worker
process opens its own.

`PairBatchSampler` yields the batch order `drivelog train` trains on: for epoch e the
permutation drawn from ``epoch_seed(seed, e)``, cut into steps of ``sections_per_step`` batches,
and with ``world_size`` processes step k's batches go to rank ``k mod world_size`` (the epoch's
steps padded from its start to a multiple of the world size, so every rank takes as many). The
order depends on the seed, the epoch and the world size only: at world size 1 it is the
single-process order.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from drivelog.train.distributed import World, world_from_env

if TYPE_CHECKING:
    from drivelog.io.shards import PairBatch, PairReader


class IndexedPairs(Protocol):
    """A source of section batches by index (`PairReader`, `PairBatches`)."""

    @property
    def num_batches(self) -> int: ...

    def batch(self, index: int) -> PairBatch: ...


def batch_order(num_batches: int, seed: int, *, shuffle: bool = True) -> np.ndarray:
    """The order `PairReader.batches` yields an epoch seeded ``seed`` in."""
    if not shuffle:
        return np.arange(num_batches)
    return np.random.default_rng(seed).permutation(num_batches)


def rank_steps(num_batches: int, sections_per_step: int, world_size: int) -> int:
    """Optimizer steps of an epoch: one takes ``sections_per_step`` batches on every rank."""
    return math.ceil(math.ceil(num_batches / sections_per_step) / world_size)


def rank_batch_indices(
    num_batches: int,
    *,
    seed: int,
    world_size: int = 1,
    rank: int = 0,
    sections_per_step: int = 1,
    shuffle: bool = True,
) -> np.ndarray:
    """The batch indexes rank ``rank`` of ``world_size`` trains on in an epoch seeded ``seed``,
    in order (module docstring). Every rank gets `rank_steps` groups; the last group of the
    epoch may be shorter than ``sections_per_step``."""
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} of world size {world_size}")
    order = batch_order(num_batches, seed, shuffle=shuffle)
    if world_size == 1:
        return order
    groups = [order[k : k + sections_per_step] for k in range(0, num_batches, sections_per_step)]
    if not groups:
        return order
    steps = rank_steps(num_batches, sections_per_step, world_size)
    padded = [groups[k % len(groups)] for k in range(steps * world_size)]
    mine = padded[rank::world_size]
    return np.concatenate(mine)


class RankShare:
    """One rank's share of an indexed source as a `drivelog.train.batches.PairSource`: its
    ``batches(seed=...)`` yields `rank_batch_indices` of that seed."""

    def __init__(self, source: IndexedPairs, world: World, sections_per_step: int) -> None:
        self.source = source
        self.world = world
        self.sections_per_step = sections_per_step

    @property
    def num_batches(self) -> int:
        """Batches this rank trains on in an epoch (padding included; the same every epoch)."""
        return int(
            rank_batch_indices(
                self.source.num_batches,
                seed=0,
                world_size=self.world.world_size,
                rank=self.world.rank,
                sections_per_step=self.sections_per_step,
                shuffle=False,
            ).shape[0]
        )

    def batches(self, *, seed: int) -> Iterator[PairBatch]:
        indices = rank_batch_indices(
            self.source.num_batches,
            seed=seed,
            world_size=self.world.world_size,
            rank=self.world.rank,
            sections_per_step=self.sections_per_step,
        )
        for index in indices:
            yield self.source.batch(int(index))


class PairBatches(Dataset["PairBatch"]):
    """The section batches of one split of ``DATASET``'s pair shards; item k is batch k in
    batch-id order (`PairReader.batch`). Picklable: a `DataLoader` worker reopens the reader."""

    def __init__(
        self, dataset_root: Path | str, *, split: str = "train", cache_dir: Path | None = None
    ) -> None:
        self.dataset_root = Path(dataset_root)
        self.split = split
        self.cache_dir = cache_dir
        self._reader: PairReader | None = None
        self.reader  # noqa: B018 - open now: a bad dataset fails here, not in a worker

    @property
    def reader(self) -> PairReader:
        if self._reader is None:
            from drivelog.io.shards import PairReader

            self._reader = PairReader(self.dataset_root, split=self.split, cache_dir=self.cache_dir)
        return self._reader

    @property
    def num_batches(self) -> int:
        return self.reader.num_batches

    def __len__(self) -> int:
        return self.reader.num_batches

    def __getitem__(self, index: int) -> PairBatch:
        return self.reader.batch(int(index))

    def batch(self, index: int) -> PairBatch:
        return self.reader.batch(index)

    def __getstate__(self) -> dict[str, Any]:
        return {"dataset_root": self.dataset_root, "split": self.split, "cache_dir": self.cache_dir}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._reader = None


class PairBatchSampler(Sampler[int]):
    """Batch indexes of one rank for one epoch (module docstring); call `set_epoch` before
    each epoch, as with torch's ``DistributedSampler``. ``world_size`` and ``rank`` default to
    torchrun's (1 and 0 without it)."""

    def __init__(
        self,
        num_batches: int,
        *,
        seed: int = 0,
        world_size: int | None = None,
        rank: int | None = None,
        sections_per_step: int = 1,
        shuffle: bool = True,
    ) -> None:
        env = world_from_env()
        self.num_batches = num_batches
        self.seed = seed
        self.world_size = env.world_size if world_size is None else world_size
        self.rank = env.rank if rank is None else rank
        if not 0 <= self.rank < self.world_size:
            raise ValueError(f"rank {self.rank} of world size {self.world_size}")
        if sections_per_step < 1:
            raise ValueError(f"sections_per_step must be >= 1, got {sections_per_step}")
        self.sections_per_step = sections_per_step
        self.shuffle = shuffle
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """The 0-based epoch the next iteration deals."""
        self.epoch = epoch

    def indices(self) -> np.ndarray:
        from drivelog.train.core import epoch_seed

        return rank_batch_indices(
            self.num_batches,
            seed=epoch_seed(self.seed, self.epoch),
            world_size=self.world_size,
            rank=self.rank,
            sections_per_step=self.sections_per_step,
            shuffle=self.shuffle,
        )

    def __iter__(self) -> Iterator[int]:
        return iter(int(i) for i in self.indices())

    def __len__(self) -> int:
        return int(self.indices().shape[0])


def pair_tensors(batch: PairBatch, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """A `PairBatch` as tensors on ``device``: ``frames`` uint8 [F, C, H, W] (the model scales
    them), ``ref_index`` / ``test_index`` int64 [B, window] rows of ``frames``, ``label``
    float32 [B] (1: the test window ends the reference's section)."""

    def tensor(array: np.ndarray) -> torch.Tensor:
        array = np.ascontiguousarray(array)
        if not array.flags.writeable:
            array = array.copy()
        return torch.from_numpy(array).to(device)

    return {
        "frames": tensor(batch.frames),
        "ref_index": tensor(batch.ref_index.astype(np.int64)),
        "test_index": tensor(batch.test_index.astype(np.int64)),
        "label": tensor(batch.label.astype(np.float32)),
    }
