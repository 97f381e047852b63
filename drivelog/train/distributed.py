"""Training on several processes: `drivelog train` under torch's launcher, ``torchrun``.

``torchrun --nproc-per-node N --no-python drivelog train DATASET -o RUN`` starts N copies of the
command; each reads its rank from the variables torchrun sets (``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK``, ``MASTER_ADDR``, ``MASTER_PORT``) and `session` joins them into one process group:
gloo on the CPU, nccl on CUDA (each rank on GPU ``LOCAL_RANK``). Several machines: the same
command on each with ``--nnodes M --node-rank K --rdzv-endpoint HOST:PORT`` (README, "More than
one machine").

What each rank does (`drivelog.train.training`): every rank builds the same model from the seed
and wraps it in DistributedDataParallel, which averages the gradients of every step; one step
takes ``WORLD_SIZE`` groups of ``sections_per_step`` section batches, rank r the r-th of them
(`drivelog.train.pair_dataset.rank_batch_indices`: the single-process order of the epoch's
seed, dealt out). Only rank 0 validates and writes the run folder (config, checkpoints,
metrics, curve, timings); the others write nothing. A resumed run (``--resume``) starts every
rank from rank 0's ``last.pt``, sent to the others through the process group, so only rank 0
needs to see the run folder; every rank reads the dataset, so on several machines it must lie
on a filesystem they share (or a copy of the same bytes on each: the ranks check that they
agree on the dataset, the options and the world size before training).

World size 1 (plain ``drivelog train``, or ``torchrun --nproc-per-node 1``) joins no group and
trains exactly as one process always has, byte for byte.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Final

from drivelog.errors import TrainError

TIMEOUT_ENV: Final = "DRIVELOG_DIST_TIMEOUT_MINUTES"
DEFAULT_TIMEOUT_MINUTES: Final = 60.0  # rank 0 validates while the others wait at the next step
RANK_SEED_STRIDE: Final = 1 << 32  # rank r's torch seed: the epoch's + r * this


@dataclass(frozen=True, slots=True)
class World:
    """Where this process stands among the training processes (one process: rank 0 of 1)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def main(self) -> bool:
        """Rank 0: the one that validates, prints and writes the run folder."""
        return self.rank == 0


SINGLE: Final = World()


def world_from_env(env: dict[str, str] | None = None) -> World:
    """The `World` torchrun's variables describe (`SINGLE` without them)."""
    env = dict(os.environ) if env is None else env
    if "WORLD_SIZE" not in env:
        return SINGLE
    try:
        world = World(
            rank=int(env.get("RANK", "0")),
            world_size=int(env["WORLD_SIZE"]),
            local_rank=int(env.get("LOCAL_RANK", "0")),
        )
    except ValueError as err:
        raise TrainError(
            f"torchrun variables RANK/WORLD_SIZE/LOCAL_RANK are not integers ({err}); start "
            f"the ranks with torchrun, or unset them for one process"
        ) from err
    if world.world_size < 1 or not 0 <= world.rank < world.world_size:
        raise TrainError(
            f"RANK {world.rank} of WORLD_SIZE {world.world_size} is out of range; start the "
            f"ranks with torchrun, or unset them for one process"
        )
    return world


def backend_for(device: str) -> str:
    """The process-group backend of a device: nccl for CUDA, gloo for the CPU."""
    return "nccl" if device.startswith("cuda") else "gloo"


@contextmanager
def session(world: World, device: str) -> Iterator[World]:
    """Join the process group of ``world`` for the duration (nothing at world size 1).

    A group another part of the program already started is used as it is and left running;
    one started here is destroyed on exit, so a library call leaves no process-global state.
    CUDA: this rank's GPU is ``LOCAL_RANK`` (``torch.cuda.set_device``).
    """
    if not world.distributed:
        yield world
        return
    import torch
    import torch.distributed as dist

    if device.startswith("cuda"):
        if torch.cuda.device_count() <= world.local_rank:
            raise TrainError(
                f"rank {world.rank}: LOCAL_RANK {world.local_rank} but torch sees "
                f"{torch.cuda.device_count()} GPU(s) on {socket.gethostname()}; start at most "
                f"that many processes a node (--nproc-per-node)"
            )
        torch.cuda.set_device(world.local_rank)
    started = False
    if not dist.is_initialized():
        dist.init_process_group(
            backend=backend_for(device),
            rank=world.rank,
            world_size=world.world_size,
            timeout=dt.timedelta(minutes=_timeout_minutes()),
        )
        started = True
    try:
        yield world
    finally:
        if started:
            dist.destroy_process_group()


def _timeout_minutes() -> float:
    text = os.environ.get(TIMEOUT_ENV)
    if not text:
        return DEFAULT_TIMEOUT_MINUTES
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if value <= 0:
        raise TrainError(f"{TIMEOUT_ENV}={text!r}: not a positive number of minutes; unset it")
    return value


def fingerprint(data: Any) -> str:
    """A short hash of a JSON-able value (what the ranks compare to agree)."""
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def check_agreement(world: World, what: dict[str, Any]) -> None:
    """Every rank must run the same ``what`` (options, dataset identity, world size): raises the
    same one-line `TrainError` on every rank when one differs from rank 0's."""
    if not world.distributed:
        return
    import torch.distributed as dist

    mine = {key: fingerprint(value) for key, value in what.items()}
    every: list[Any] = [None] * world.world_size
    dist.all_gather_object(every, (socket.gethostname(), mine))
    host0, first = every[0]
    for rank, (host, theirs) in enumerate(every):
        differing = sorted(k for k in first if theirs.get(k) != first[k])
        if differing:
            raise TrainError(
                f"rank {rank} on {host} differs from rank 0 on {host0} in "
                f"{', '.join(differing)}; start every rank with the same command on the same "
                f"dataset (the dataset folder must hold the same files on every node)"
            )


def share_from_main(world: World, value: Any) -> Any:
    """Rank 0's ``value``, on every rank (pickled through the process group)."""
    if not world.distributed:
        return value
    import torch.distributed as dist

    box = [value if world.main else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def all_step_figures(
    world: World, loss: float, pairs: int, late: bool, *, device: str = "cpu"
) -> tuple[float, int, bool]:
    """One step's figures over every rank, in one all-reduce: the mean loss, the pairs of all
    ranks, and whether any rank is past its ``max_minutes`` deadline (they stop together). nccl
    reduces on the GPU, so ``device`` is where the tensor goes."""
    if not world.distributed:
        return loss, pairs, late
    import torch
    import torch.distributed as dist

    figures = torch.tensor([loss, float(pairs), float(late)], dtype=torch.float64, device=device)
    dist.all_reduce(figures)
    total = figures.cpu()
    return float(total[0]) / world.world_size, round(float(total[1])), bool(total[2] > 0)


def wrap_model(module: Any, world: World, device: str, *, unused: bool = False) -> Any:
    """``module`` in DistributedDataParallel (as it is at world size 1). ``unused``: some of its
    parameters take no part in a step (the naive classifier leaves the differentiator out), so
    DDP looks for them after each forward."""
    if not world.distributed:
        return module
    from torch.nn.parallel import DistributedDataParallel

    ids = [world.local_rank] if device.startswith("cuda") else None
    return DistributedDataParallel(module, device_ids=ids, find_unused_parameters=unused)
