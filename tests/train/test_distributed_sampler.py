"""The pair reader as a torch Dataset and the sampler that deals batches to ranks (in-process)."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from drivelog.errors import TrainError
from drivelog.io.shards import PairReader
from drivelog.label import LabelConfig, label_drives
from drivelog.pairs import PairsConfig, build_pairs
from drivelog.train.core import epoch_seed
from drivelog.train.distributed import SINGLE, World, world_from_env
from drivelog.train.pair_dataset import (
    PairBatches,
    PairBatchSampler,
    RankShare,
    pair_tensors,
    rank_batch_indices,
    rank_steps,
)
from tests.factories import course_runs


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sampler")
    course_runs(root / "drives", [("straight", 40), ("left", 35)], runs=2)
    label_drives([root / "drives"], root / "dataset", LabelConfig())
    build_pairs(root / "dataset", PairsConfig(height=16, width=24, augment=()))
    return root / "dataset"


def test_world_size_one_is_the_readers_own_order() -> None:
    for n in (0, 1, 7, 40):
        expected = np.random.default_rng(5).permutation(n)
        assert np.array_equal(rank_batch_indices(n, seed=5), expected)
        assert np.array_equal(
            rank_batch_indices(n, seed=5, sections_per_step=3), expected
        )  # grouping changes nothing at one rank


@pytest.mark.parametrize(("n", "world", "group"), [(10, 2, 1), (11, 2, 1), (11, 3, 2), (5, 4, 2)])
def test_ranks_deal_every_batch_evenly_and_deterministically(
    n: int, world: int, group: int
) -> None:
    order = np.random.default_rng(9).permutation(n)
    shares = [
        rank_batch_indices(n, seed=9, world_size=world, rank=r, sections_per_step=group)
        for r in range(world)
    ]
    steps = rank_steps(n, group, world)
    # step k: rank r takes group k * world + r of the single-process order (padded from its start)
    groups = [order[k : k + group] for k in range(0, n, group)]
    for r, share in enumerate(shares):
        expected = [groups[(k * world + r) % len(groups)] for k in range(steps)]
        assert np.array_equal(share, np.concatenate(expected))
    assert set(np.concatenate(shares).tolist()) == set(range(n))
    again = rank_batch_indices(n, seed=9, world_size=world, rank=1, sections_per_step=group)
    assert np.array_equal(again, shares[1])
    other = rank_batch_indices(n, seed=10, world_size=world, rank=1, sections_per_step=group)
    assert n < 3 or not np.array_equal(other, shares[1])


def test_the_dataset_items_are_the_readers_batches(dataset: Path) -> None:
    reader = PairReader(dataset, split="train")
    data = PairBatches(dataset, split="train")
    assert len(data) == reader.num_batches > 4
    for got, want in zip(
        (data[int(i)] for i in rank_batch_indices(len(data), seed=3)),
        reader.batches(seed=3),
        strict=True,
    ):
        assert got.batch_id == want.batch_id
        assert np.array_equal(got.frames, want.frames)
        assert np.array_equal(got.ref_index, want.ref_index)
        assert np.array_equal(got.label, want.label)
    with pytest.raises(IndexError):
        reader.batch(len(data))


def test_a_dataloader_with_workers_reads_a_ranks_share(dataset: Path) -> None:
    data = pickle.loads(pickle.dumps(PairBatches(dataset)))  # what a worker gets
    sampler = PairBatchSampler(len(data), seed=2, world_size=2, rank=1)
    sampler.set_epoch(1)
    wanted = rank_batch_indices(len(data), seed=epoch_seed(2, 1), world_size=2, rank=1)
    assert list(sampler) == wanted.tolist()
    assert len(sampler) == len(wanted)
    loader = DataLoader(data, sampler=sampler, batch_size=None, num_workers=1)
    ids = [batch.batch_id for batch in loader]
    assert ids == [data[i].batch_id for i in wanted.tolist()]
    tensors = pair_tensors(data[0])
    assert tensors["frames"].dtype == torch.uint8
    assert tensors["ref_index"].shape == tensors["test_index"].shape == (len(data[0]), 10)
    assert int(tensors["ref_index"].max()) < tensors["frames"].shape[0]


def test_a_rank_share_is_a_pair_source(dataset: Path) -> None:
    reader = PairReader(dataset, split="train")
    share = RankShare(reader, World(rank=1, world_size=3), 2)
    ids = [b.batch_id for b in share.batches(seed=4)]
    wanted = rank_batch_indices(
        reader.num_batches, seed=4, world_size=3, rank=1, sections_per_step=2
    )
    assert ids == [reader.batch(int(i)).batch_id for i in wanted]
    assert share.num_batches == len(wanted)


def test_torchruns_variables_make_the_world() -> None:
    assert world_from_env({}) is SINGLE
    world = world_from_env({"RANK": "1", "WORLD_SIZE": "2", "LOCAL_RANK": "1"})
    assert world == World(rank=1, world_size=2, local_rank=1)
    assert world.distributed
    assert not world.main
    assert not world_from_env({"WORLD_SIZE": "1", "RANK": "0"}).distributed
    with pytest.raises(TrainError, match="out of range"):
        world_from_env({"RANK": "2", "WORLD_SIZE": "2"})
    with pytest.raises(TrainError, match="not integers"):
        world_from_env({"RANK": "x", "WORLD_SIZE": "2"})
