"""MCN training throughput on 1 and 2 processes (torchrun, DistributedDataParallel), and where
a step's time goes: reading the batch, the extractor's forward, the backward (with DDP's
gradient all-reduce inside it), the optimizer; and one all-reduce of the gradients on its own.

    .venv/bin/python bench/train_dist.py [--dataset DATASET] [--steps 40] [--procs 1 2]
        [--threads 1] [--sections-per-step 1]

Each process count runs in a fresh ``torchrun --standalone`` with the training step of
`drivelog.train.training` (the paper's model at 47x84, its defaults: bf16 where native, else
fp32; channels-last), each rank on its share of the pair batches
(`drivelog.train.pair_dataset.RankShare`), one thread a rank (torchrun's default). Pairs/s is
every rank's pairs over rank 0's wall time of the timed steps (after 5 warm-up steps). The dataset
defaults to bench/train.py's (one course, built under bench/out/ on first use).

Measured 2026-12-22, ``bench/train_dist.py --steps 20`` three times, AMD EPYC (2 cores, AVX2
only, so fp32), the bench dataset of 1 course, one thread a rank, under a load average of 10 to
14 (other sessions' tests on the same 2 cores):

    procs  pairs/s     fwd    bwd+AR   AR alone   CPU ms a step (rank 0)
        1  2.8-3.5   670-840  1610-1990     -        715-728
        2  4.9-6.2   700-800  1890-2470  0.8-7.6     694-717
    2 processes / 1: 1.76x, 1.96x, 1.53x (ms: wall a step, each rank)

What it says: a rank's CPU time a step is the same at 1 and 2 processes (~0.7 s for 8 pairs:
~11 pairs/s a free core), so on cores of their own 2 ranks are 2x less the all-reduce, which
moves 0.70 MB of fp32 gradients a step in 1-8 ms (at most 1% of the step; DDP overlaps it with
the backward). The extractor is 90-99% of a forward's CPU time, the backward ~70% of a step's
wall; reading a batch from the memory-mapped frames is 1-4 ms (under 0.5%). The wall-clock
ratios above are what a loaded host's scheduler gave each process (a rank had about a quarter
of a core), not the scaling: CPU per step is the figure to scale from. Past one host the same
holds while the interconnect moves 0.7 MB a step well under the step's time (1 GbE: ~6 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

WARMUP = 5


def worker(args: argparse.Namespace) -> None:
    """One rank (under torchrun): time ``args.steps`` training steps, write rank 0's figures."""
    import torch
    import torch.distributed as dist

    from drivelog.io.shards import PairReader
    from drivelog.model.config import model_preset
    from drivelog.model.mcn import build_model
    from drivelog.train.batches import group_batches, merge_batches
    from drivelog.train.core import resolve_precision
    from drivelog.train.distributed import session, world_from_env, wrap_model
    from drivelog.train.pair_dataset import RankShare
    from drivelog.train.step import device_tensor, step_loss, step_module

    torch.set_num_threads(args.threads)
    world = world_from_env()
    reader = PairReader(Path(args.dataset), split="train")
    config = model_preset(
        "lstm", channels=reader.channels, height=reader.height, width=reader.width
    )
    bf16 = resolve_precision("auto", "cpu") == "bf16"
    with session(world, "cpu"):
        model = build_model(config, seed=0)
        model.use_channels_last()
        wrapped = wrap_model(step_module(model), world, "cpu")
        optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
        source = RankShare(reader, world, args.sections_per_step)
        groups = group_batches(source.batches(seed=0), args.sections_per_step)
        parts = {"read": 0.0, "forward": 0.0, "backward": 0.0, "optimizer": 0.0}
        pairs, started, cpu = 0, 0.0, 0.0
        for k in range(WARMUP + args.steps):
            if k == WARMUP:
                if world.distributed:
                    dist.barrier()
                started = time.perf_counter()
                cpu = time.process_time()
                parts = dict.fromkeys(parts, 0.0)
                pairs = 0
            tick = time.perf_counter()
            group = next(groups)
            merged = merge_batches(group)
            frames = device_tensor(merged.frames, "cpu")
            t_read = time.perf_counter()
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                if world.distributed:
                    loss = wrapped(frames, merged, device="cpu", positive_weight=1.0)
                else:
                    loss = step_loss(model, frames, merged, device="cpu", positive_weight=1.0)
            t_forward = time.perf_counter()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            t_backward = time.perf_counter()
            optimizer.step()
            t_step = time.perf_counter()
            parts["read"] += t_read - tick
            parts["forward"] += t_forward - t_read
            parts["backward"] += t_backward - t_forward
            parts["optimizer"] += t_step - t_backward
            pairs += int(merged.label.shape[0])
        wall = time.perf_counter() - started
        cpu = time.process_time() - cpu  # this rank's CPU seconds: what load does not change
        total_pairs = pairs
        allreduce = 0.0
        if world.distributed:
            counts = torch.tensor([float(pairs)])
            dist.all_reduce(counts)
            total_pairs = round(float(counts[0]))
            flat = torch.cat([p.detach().reshape(-1).float() for p in model.parameters()])
            times = []
            for _ in range(20):
                dist.barrier()
                tick = time.perf_counter()
                dist.all_reduce(flat)
                times.append(time.perf_counter() - tick)
            allreduce = float(np.median(times))
        if world.main:  # the extractor's part of a forward, in CPU time (load-independent)
            extractor, forward = [], []
            for _ in range(5):
                merged = merge_batches(next(groups))
                frames = device_tensor(merged.frames, "cpu")
                tick = time.process_time()
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                    model.embed(frames)
                    middle = time.process_time()
                    step_loss(model, frames, merged, device="cpu", positive_weight=1.0)
                forward.append(time.process_time() - middle)
                extractor.append(middle - tick)
            parameters = sum(p.numel() for p in model.parameters())
            figures = {
                "procs": world.world_size,
                "steps": args.steps,
                "pairs": total_pairs,
                "wall_s": wall,
                "pairs_per_s": total_pairs / wall,
                "ms_per_step": {name: 1000 * t / args.steps for name, t in parts.items()},
                "cpu_ms_per_step": 1000 * cpu / args.steps,
                "allreduce_ms": 1000 * allreduce,
                "extractor_share": float(np.median(extractor) / np.median(forward)),
                "gradient_mb": 4 * parameters / 1e6,
                "precision": "bf16" if bf16 else "fp32",
            }
            Path(args.out).write_text(json.dumps(figures))


def explain(rows: list[dict[str, Any]]) -> str:
    """How the figures would scale (printed under the table)."""
    one = next((r for r in rows if r["procs"] == 1), None)
    lines = [
        f"{row['procs']} processes: {row['pairs_per_s'] / one['pairs_per_s']:.2f}x the "
        f"pairs/s of one (ideal {row['procs']}x)"
        for row in rows
        if one is not None and row is not one
    ]
    lines.append(
        "Each rank's step is its own extractor forward/backward on 8 pairs a section batch, so "
        "compute scales with the processes as long as each has a core (or GPU) of its own; "
        "the only traffic is one all-reduce of the gradients a step (the MB above), overlapped "
        "with the backward by DDP's buckets, and one of the step's loss. Reading is a "
        "memory-mapped copy of the batch's distinct frames. On a host whose cores are "
        "already busy, a second process only shares them: CPU (rank 0's CPU ms a step) is "
        "the figure load does not change; wall ms per step over it says how much of a core "
        "each rank had."
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", type=Path, default=None)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--procs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--sections-per-step", type=int, default=1)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return
    if args.dataset is None:
        from bench.train import ensure_dataset

        args.dataset = ensure_dataset(None, courses=1)
    torchrun = str(Path(sys.executable).parent / "torchrun")
    started_load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    rows = []
    for procs in args.procs:
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder) / "figures.json"
            command = [
                torchrun, "--nproc-per-node", str(procs), "--standalone", __file__, "--worker",
                "--out", str(out), "--dataset", str(args.dataset), "--steps", str(args.steps),
                "--threads", str(args.threads), "--sections-per-step",
                str(args.sections_per_step),
            ]  # fmt: skip
            env = {k: v for k, v in os.environ.items() if k not in {"RANK", "WORLD_SIZE"}}
            subprocess.run(command, check=True, env=env)
            rows.append(json.loads(out.read_text()))
    print(f"{'procs':>5} {'pairs/s':>8} {'read':>7} {'fwd':>7} {'bwd+AR':>7} {'opt':>6} "
          f"{'AR alone':>8} {'CPU':>7}  (ms a step, rank 0; precision {rows[0]['precision']}, "
          f"gradients {rows[0]['gradient_mb']:.2f} MB)")  # fmt: skip
    for row in rows:
        ms = row["ms_per_step"]
        print(
            f"{row['procs']:>5} {row['pairs_per_s']:>8.1f} {ms['read']:>7.1f} "
            f"{ms['forward']:>7.1f} {ms['backward']:>7.1f} {ms['optimizer']:>6.1f} "
            f"{row['allreduce_ms']:>8.2f} {row['cpu_ms_per_step']:>7.1f}"
        )
    print(
        f"the extractor is {rows[0]['extractor_share']:.0%} of a forward's CPU time "
        f"(the rest: the memory features and the LSTM differentiator)"
    )
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"load average at the end {load} on {os.cpu_count()} CPUs ({started_load} at the start)")
    print(explain(rows))
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
