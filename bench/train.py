"""MCN training speed: the naive way against each speed step in one run; and the quality check.

    .venv/bin/python bench/train.py [--quick] [--dataset DATASET] [--steps N] [--threads 2]
    .venv/bin/python bench/train.py --quality [--quality-pairs 6400] [--seeds 2]

Speed: examples (pairs) per second of training steps on the same pair batches of a real dataset
(drive logs -> `drivelog label` -> `drivelog pairs build`; by default one built here under
bench/out/ from procedurally drawn stereo drives at 672x376, 47x84 model frames). Every variant runs
in a fresh process (the malloc setting is process-wide): the naive way (all 20 images of each pair
through the extractor, fp32, NCHW, 8 pairs a step, glibc's default malloc), then one speed step
added at a time. The last row is `TrainConfig()`'s defaults.

Quality (`--quality`): the same number of training pairs, the same seeds, through `train_mcn`:
fp32 at the paper's 8 pairs a step, fp32 at 8 sections (64 pairs) a step, and the fast path (bf16,
64 pairs a step); validation loss / accuracy / AUROC in fp32 on the same validation batches. Seeds
give the noise: the fast path matches fp32 when its gap is within the seed-to-seed spread.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

OUT = ROOT / "bench" / "out"
DEFAULT_DATASET = OUT / "train-dataset"

TUNABLES = "glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736"

# name: (naive forward, channels_last, bf16, sections per step, keep freed memory, GLIBC_TUNABLES)
VARIANTS: dict[str, tuple[bool, bool, bool, int, bool, bool]] = {
    "naive (20 images a pair, fp32, batch 8)": (True, False, False, 1, False, False),
    "+ extractor once per distinct frame": (False, False, False, 1, False, False),
    "+ channels_last": (False, True, False, 1, False, False),
    "+ bf16 autocast": (False, True, True, 1, False, False),
    "+ keep freed memory (= TrainConfig defaults)": (False, True, True, 1, True, False),
    "defaults, GLIBC_TUNABLES instead of mallopt": (False, True, True, 1, False, True),
    "defaults at 8 sections a step (64 pairs)": (False, True, True, 8, True, False),
    "fp32 defaults (channels_last, keep memory)": (False, True, False, 1, True, False),
    "naive + keep freed memory": (True, False, False, 1, True, False),
}


# --- a real dataset --------------------------------------------------------------------------

SECTIONS = (
    ("straight", 70),
    ("left", 45),
    ("straight", 60),
    ("right", 50),
    ("straight", 55),
    ("left", 40),
)


def _world(rng: np.random.Generator, frames: int) -> np.ndarray:
    """A course's scenery: a long BGR strip of smooth random structure, 376 px high."""
    import cv2

    width = frames * 8 + 800
    coarse = rng.integers(0, 256, (12, width // 24, 3)).astype(np.uint8)
    fine = rng.integers(0, 256, (48, width // 6, 3)).astype(np.uint8)
    world = 0.7 * cv2.resize(coarse, (width, 376), interpolation=cv2.INTER_CUBIC)
    world += 0.3 * cv2.resize(fine, (width, 376), interpolation=cv2.INTER_LINEAR)
    return np.clip(world, 0, 255).astype(np.uint8)


def build_dataset(root: Path, *, courses: int, runs: int = 3) -> Path:
    """Drive logs of ``courses`` courses x ``runs`` runs, labelled, with pair shards."""
    from drivelog.contracts.drive_log import DriveLogMeta
    from drivelog.io.drive_log import CameraImage, DriveLogWriter
    from drivelog.io.images import encode_jpeg
    from drivelog.label import LabelConfig, label_drives
    from drivelog.pairs import PairsConfig, build_pairs
    from tests.factories import PWM, steering_profile

    drives = root / "drives"
    for course in range(courses):
        rng = np.random.default_rng(course)
        total = sum(n for _, n in SECTIONS)
        world = _world(rng, int(total * 1.2))
        for run in range(runs):
            speed = 1.0 + 0.08 * (run - 1)  # runs drive the course at different speeds
            steering = steering_profile([(d, round(n / speed)) for d, n in SECTIONS])
            brightness = 1.0 + 0.1 * (run - 1)
            run_rng = np.random.default_rng((course, run))
            path = drives / f"course{course}-run{run}.mcap"
            with DriveLogWriter(path, cameras=("left", "right")) as writer:
                for i, s in enumerate(steering):
                    x = int(i * 8 * speed)
                    images = []
                    for camera in range(2):
                        view = world[:, x + 24 * camera : x + 24 * camera + 672].astype(np.float32)
                        view = view * brightness + run_rng.normal(0, 5, view.shape)
                        image = np.clip(view, 0, 255).astype(np.uint8)
                        t = 1_700_000_000_000_000_000 + i * 33_333_333
                        images.append(CameraImage(t + camera, encode_jpeg(image, 85)))
                    raw = PWM.raw_center + s / 100.0 * (PWM.raw_right - PWM.raw_center)
                    writer.add_frame(
                        images,
                        log_time_ns=1_700_000_000_000_000_000 + i * 33_333_333,
                        steering_raw=float(raw),
                        steering_norm=float(s),
                        throttle=0.3,
                    )
                writer.finish(
                    DriveLogMeta(
                        course_id=f"course{course}",
                        run_id=f"run{run}",
                        fps=30.0,
                        cameras=("left", "right"),
                        steering_calibration=PWM,
                        source_file=str(path),
                        source_format="bench",
                        image_width=672,
                        image_height=376,
                    )
                )
    dataset = root / "dataset"
    label_drives([drives], dataset, LabelConfig())
    build_pairs(dataset, PairsConfig(), jobs=2)
    return dataset


def ensure_dataset(path: Path | None, *, courses: int) -> Path:
    if path is not None:
        return path
    dataset = DEFAULT_DATASET / f"courses-{courses}" / "dataset"
    if not (dataset / "pairs" / "manifest.json").is_file():
        print(f"building a bench dataset of {courses} courses under {dataset.parent} ...")
        build_dataset(dataset.parent, courses=courses)
    return dataset


# --- one speed variant (run in its own process) ----------------------------------------------


def measure(dataset: Path, variant: str, *, steps: int, threads: int) -> dict[str, Any]:
    import torch
    import torch.nn.functional as nnf

    from drivelog.allocator import keep_freed_memory
    from drivelog.io.shards import PairReader
    from drivelog.model.config import MCNConfig
    from drivelog.model.mcn import build_model
    from drivelog.train.batches import group_batches, merge_batches
    from drivelog.train.step import train_step

    naive, channels_last, bf16, sections, keep, _ = VARIANTS[variant]
    torch.set_num_threads(threads)
    if keep:
        keep_freed_memory()
    reader = PairReader(dataset, split="train")
    model = build_model(MCNConfig(), seed=0)
    if channels_last:
        model.use_channels_last()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    warmup = 2
    groups = group_batches(reader.batches(seed=0), sections)
    examples, frames = 0, 0
    rates: list[float] = []  # pairs/s of each timed step: the median resists other loads
    for k, group in enumerate(groups):
        if k >= warmup + steps:
            break
        merged = merge_batches(group)
        tick = time.perf_counter()
        if naive:
            ref = torch.from_numpy(merged.frames[merged.ref_index])
            test = torch.from_numpy(merged.frames[merged.test_index])
            loss = nnf.binary_cross_entropy_with_logits(
                model(ref, test), torch.from_numpy(merged.label)
            )
            optimizer.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            optimizer.step()
        else:
            train_step(model, optimizer, merged, device="cpu", bf16=bf16)
        if k >= warmup:
            rates.append(merged.label.shape[0] / (time.perf_counter() - tick))
            examples += merged.label.shape[0]
            frames += 2 * merged.ref_index.size if naive else merged.frames.shape[0]
    return {
        "variant": variant,
        "examples_per_s": float(np.median(rates)),
        "images_per_example": frames / examples,
        "steps": steps,
        "examples": examples,
    }


def speed(dataset: Path, *, steps: int, threads: int, rounds: int, only: str = "") -> None:
    chosen = [v for k, v in enumerate(VARIANTS) if not only or str(k) in only.split(",")]
    best: dict[str, dict[str, Any]] = {}
    for round_ in range(rounds):  # rounds interleave the variants; each keeps its best round
        for variant in chosen:
            n = max(4, steps // VARIANTS[variant][3])
            command = [sys.executable, __file__, "--measure", variant, "--dataset", str(dataset)]
            command += ["--steps", str(n), "--threads", str(threads)]
            env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
            if VARIANTS[variant][5]:
                env["GLIBC_TUNABLES"] = TUNABLES
            done = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
            row = json.loads(done.stdout.strip().splitlines()[-1])
            if variant not in best or row["examples_per_s"] > best[variant]["examples_per_s"]:
                best[variant] = row
            print(
                f"  round {round_ + 1}: {variant}: {row['examples_per_s']:.1f} pairs/s", flush=True
            )
    rows = [best[v] for v in chosen]
    base = rows[0]["examples_per_s"]
    print(f"\nMCN training, {threads} threads, median step, best of {rounds} rounds, {dataset}")
    print(f"{'variant':<54} {'pairs/s':>8} {'images/pair':>12} {'x naive':>8}")
    for row in rows:
        print(
            f"{row['variant']:<54} {row['examples_per_s']:>8.1f} "
            f"{row['images_per_example']:>12.1f} {row['examples_per_s'] / base:>8.2f}"
        )


# --- the quality check -----------------------------------------------------------------------


# name: TrainConfig fields. The same pairs for each: 8 pairs a step takes 8x the steps of 64.
QUALITY_CONFIGS: dict[str, dict[str, Any]] = {
    "fp32-8": {"precision": "fp32", "sections_per_step": 1},
    "bf16-8": {"precision": "bf16", "sections_per_step": 1},
    "fp32-64": {"precision": "fp32", "sections_per_step": 8},
    "bf16-64": {"precision": "bf16", "sections_per_step": 8},
    "bf16-32-lr2e-3": {"precision": "bf16", "sections_per_step": 4, "learning_rate": 2e-3},
    "bf16-64-lr3e-3": {"precision": "bf16", "sections_per_step": 8, "learning_rate": 3e-3},
}


def quality(
    dataset: Path,
    *,
    pairs: int,
    seeds: int,
    threads: int,
    val_batches: int,
    names: list[str],
) -> None:
    from drivelog.io.shards import PairReader
    from drivelog.train.config import TrainConfig
    from drivelog.train.training import train_mcn

    unknown = sorted(set(names) - set(QUALITY_CONFIGS))
    if unknown:
        raise SystemExit(f"unknown --configs {unknown}; choose from {list(QUALITY_CONFIGS)}")
    configs = {name: QUALITY_CONFIGS[name] for name in names}
    batch = 8
    reader = PairReader(dataset, split="train")
    print(
        f"quality: {pairs} training pairs per run ({reader.num_pairs} in the train split), "
        f"{seeds} seeds, validation on {val_batches} batches in fp32"
    )
    results: dict[str, list[Any]] = {}
    rates: dict[str, list[float]] = {}  # pairs/s of each run (timings, not metrics)
    for name, options in configs.items():
        for seed in range(seeds):
            steps = max(1, pairs // (batch * int(options["sections_per_step"])))
            config = TrainConfig(
                epochs=100,
                max_steps=steps,
                seed=seed,
                threads=threads,
                val_batches=val_batches,
                **options,  # type: ignore[arg-type]
            )
            out = OUT / "quality" / f"{name}-seed{seed}"
            _remove(out)
            started = time.perf_counter()
            result = train_mcn(dataset, out, config)
            last = result.epochs[-1]
            timing = result.timing(last)
            rate = timing.examples_per_s if timing is not None else float("nan")
            results.setdefault(name, []).append(last)
            rates.setdefault(name, []).append(rate)
            print(
                f"  {name} seed {seed}: {steps} steps in {time.perf_counter() - started:.0f} s, "
                f"val loss {last.val_loss:.4f} acc {last.val_accuracy:.3f} "
                f"AUROC {last.val_auroc:.4f}, {rate:.1f} pairs/s",
                flush=True,
            )
    print(f"\n{'config':<40} {'val loss':>16} {'val acc':>16} {'val AUROC':>16} {'pairs/s':>8}")
    for name, runs in results.items():

        def spread(key: str, runs: list[Any] = runs) -> str:
            values = np.array([getattr(r, key) for r in runs], dtype=float)
            return f"{values.mean():.4f}+-{values.std():.4f}"

        speed_mean = np.mean(rates[name])
        print(
            f"{name:<40} {spread('val_loss'):>16} {spread('val_accuracy'):>16} "
            f"{spread('val_auroc'):>16} {speed_mean:>8.1f}"
        )


def _remove(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, help="a dataset with pair shards")
    parser.add_argument("--courses", type=int, default=4, help="courses of the built dataset")
    parser.add_argument("--steps", type=int, default=32, help="timed pairs / 8 (8 pairs a step)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds, best kept")
    parser.add_argument("--quick", action="store_true", help="fewer steps, one round")
    parser.add_argument("--variants", default="", help="only these rows, e.g. 0,4 (0 = naive)")
    parser.add_argument("--quality", action="store_true", help="the bf16 vs fp32 check")
    parser.add_argument("--quality-pairs", type=int, default=6400)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--val-batches", type=int, default=150)
    parser.add_argument(
        "--configs",
        default="fp32-8,bf16-8,fp32-64,bf16-64",
        help=f"quality configs, comma-separated, from {','.join(QUALITY_CONFIGS)}",
    )
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        row = measure(args.dataset, args.measure, steps=args.steps, threads=args.threads)
        print(json.dumps(row))
        return
    dataset = ensure_dataset(args.dataset, courses=args.courses)
    if args.quality:
        quality(
            dataset,
            pairs=args.quality_pairs,
            seeds=args.seeds,
            threads=args.threads,
            val_batches=args.val_batches,
            names=args.configs.split(","),
        )
        return
    speed(
        dataset,
        steps=8 if args.quick else args.steps,
        threads=args.threads,
        rounds=1 if args.quick else args.rounds,
        only=args.variants,
    )


if __name__ == "__main__":
    main()
