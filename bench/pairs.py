"""Benchmarks of `drivelog pairs`, each against the naive way or the bare library in the same run.

    .venv/bin/python bench/pairs.py [--quick] [--only index,decode,memory,reader]

- index:  the pair index of a paper-scale dataset (13 courses + mirror = 26 courses x 3 runs x 12
          sections, ~300,000 pairs) from synthetic section tables, vs the same pairing in Python
          loops.
- decode: preprocessing frames/s (`build_pairs`, one process) vs a bare OpenCV decode loop with
          the same flags (IMREAD_REDUCED_COLOR_8) over the same JPEGs held in memory; and the
          1/8 DCT decode vs full decode + INTER_AREA (speed and mean difference).
- memory: peak RSS of `build_pairs` in a fresh process at two dataset sizes.
- reader: `PairReader` batches/s through the memory-mapped cache vs windows read from the
          Parquet shards.

Timings are medians of repeats; other work on the machine makes them noisy: compare ratios.
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from bench._timing import median_time  # noqa: E402
from drivelog.contracts.shards import Augmentation  # noqa: E402
from drivelog.io.drive_log import DriveLogReader  # noqa: E402
from drivelog.pairs import PairsConfig, build_pairs  # noqa: E402
from drivelog.pairs.augment import augment_sections  # noqa: E402
from drivelog.pairs.config import SplitMode  # noqa: E402
from drivelog.pairs.index import build_pair_index, plan_split  # noqa: E402
from tests.pairs.conftest import CourseSpec, build_dataset  # noqa: E402

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator


def _table(title: str, rows: list[tuple[str, ...]]) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    print(f"\n## {title}\n")
    for k, row in enumerate(rows):
        print("| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |")
        if k == 0:
            print("| " + " | ".join("-" * w for w in widths) + " |")


# --- index ------------------------------------------------------------------------------------


def paper_sections(courses: int = 13, runs: int = 3, sections: int = 12) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    directions = ["straight", "left", "straight", "right"]
    for c in range(courses):
        lengths = 50 + rng.integers(0, 120, size=sections)
        for r in range(runs):
            start = 0
            for j, base in enumerate(lengths):
                n = int(base + rng.integers(-5, 6))
                stop = start + n
                rows.append(
                    {
                        "course_id": f"course-{c:02d}",
                        "run_id": f"run-{r}",
                        "section_index": j,
                        "direction": directions[j % 4],
                        "start_frame": start,
                        "stop_frame": stop,
                        "start_time_ns": 0,
                        "end_time_ns": 0,
                        "end_start_frame": stop - 15,
                        "buffer_start_frame": stop - 25,
                        "n_frames": n,
                    }
                )
                start = stop
    return pd.DataFrame(rows)


def naive_pairs(sections: pd.DataFrame, seed: int = 0) -> list[tuple[Any, ...]]:
    """docs/spec.md §5 in plain Python loops: the way one writes it first."""
    rnd = random.Random(seed)
    out: list[tuple[Any, ...]] = []
    for (course, j), rows in sections.groupby(["course_id", "section_index"], sort=True):
        refs, candidates, weights = [], [], []
        for row in rows.itertuples():
            refs.extend((row.run_id, s) for s in range(row.end_start_frame, row.stop_frame - 9))
            for s in range(row.start_frame, row.buffer_start_frame - 9):
                candidates.append((row.run_id, s))
                weights.append(2.0 if s + 9 >= row.buffer_start_frame - 15 else 1.0)
        for ref in refs:
            out.extend((course, j, 1, *ref, *test) for test in refs)
            if candidates:
                tests = rnd.choices(candidates, weights=weights, k=2 * len(refs))
                out.extend((course, j, 0, *ref, *test) for test in tests)
    return out


def bench_index(repeats: int) -> None:
    import pyarrow.parquet as pq

    sections = paper_sections()
    variants = (Augmentation.NONE, Augmentation.MIRROR)
    augmented = augment_sections(sections, variants)
    config = PairsConfig()
    runs = {c: sorted(g["run_id"].unique()) for c, g in sections.groupby("course_id")}
    holder: dict[str, Any] = {}

    def vectorised() -> None:
        plan = plan_split(runs, mode=SplitMode.RANDOM, fraction=0.15, seed=0)
        holder["index"], _ = build_pair_index(augmented, config=config, plan=plan)

    t_index = median_time(vectorised, repeats)
    index = holder["index"]
    with tempfile.TemporaryDirectory() as tmp:
        t_write = median_time(
            lambda: pq.write_table(index.to_arrow(), Path(tmp) / "pairs.parquet"), repeats
        )
        size = (Path(tmp) / "pairs.parquet").stat().st_size
    t_naive = median_time(lambda: holder.__setitem__("naive", naive_pairs(augmented)), 1)
    _table(
        f"pair index, paper scale: 26 courses x 3 runs x 12 sections, {len(index):,} pairs",
        [
            ("", "seconds", "pairs/s", "vs naive"),
            (
                "drivelog build_pair_index (numpy)",
                f"{t_index:.3f}",
                f"{len(index) / t_index:,.0f}",
                f"{t_naive / t_index:.1f}x",
            ),
            (
                "naive Python loops (same pairing, no split/batches)",
                f"{t_naive:.3f}",
                f"{len(holder['naive']) / t_naive:,.0f}",
                "1.0x",
            ),
            ("write the pair shard (zstd 3)", f"{t_write:.3f}", f"{size / 1e6:.1f} MB", ""),
        ],
    )


# --- decode ----------------------------------------------------------------------------------


def decode_course(name: str, scale: int, pool: int = 16) -> CourseSpec:
    lengths = [("straight", 100), ("left", 60), ("straight", 100), ("right", 60)]
    return CourseSpec(
        name,
        [(d, n // scale) for d, n in lengths],
        runs=2,
        width=672,
        height=376,
        pool=pool,
    )


def _jpegs(path: Path) -> list[tuple[bytes, ...]]:
    with DriveLogReader(path) as reader:
        return [frame.images for frame in reader.iter_frames()]


def _bare_loop(frames: list[tuple[bytes, ...]], flag: int, resize: bool) -> np.ndarray:
    out = np.empty((len(frames), 6, 47, 84), dtype=np.uint8)
    for i, images in enumerate(frames):
        for k, data in enumerate(images):
            image = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
            if resize:
                image = cv2.resize(image, (84, 47), interpolation=cv2.INTER_AREA)
            out[i, 3 * k : 3 * k + 3] = image[:, :, ::-1].transpose(2, 0, 1)
    return out


class TimingProgress:
    """A `Progress` that records how long each task took (seconds by description)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def task(self, description: str, total: float | None = None) -> Iterator[Any]:
        del total
        start = time.perf_counter()

        class _Task:
            def advance(self, n: float = 1) -> None:
                pass

            def update(self, **kwargs: Any) -> None:
                pass

        try:
            yield _Task()
        finally:
            self.seconds[description] = time.perf_counter() - start

    def log(self, message: str) -> None:
        del message


def _fresh_build(root: Path, config: PairsConfig, jobs: int) -> tuple[float, float]:
    """(frames phase seconds, whole build seconds) of a build from scratch."""
    for name in ("frames", "pairs", "cache"):
        shutil.rmtree(root / name, ignore_errors=True)
    progress = TimingProgress()
    start = time.perf_counter()
    build_pairs(root, config, jobs=jobs, progress=progress)
    return progress.seconds["frames"], time.perf_counter() - start


def _bare_mcap_loop(paths: list[Path]) -> int:
    """The bare libraries doing the whole read: mcap iter_messages + protobuf + 1/8 decode."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap.reader import make_reader

    topics = {"/camera/left/image/compressed": 0, "/camera/right/image/compressed": 1}
    n = 0
    for path in paths:
        out = np.empty((4096, 6, 47, 84), dtype=np.uint8)
        with path.open("rb") as stream:
            for _s, channel, message in make_reader(stream).iter_messages(
                topics=list(topics), log_time_order=False
            ):
                data = CompressedImage.FromString(message.data).data
                image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_REDUCED_COLOR_8)
                k = topics[channel.topic]
                out[message.sequence, 3 * k : 3 * k + 3] = image[:, :, ::-1].transpose(2, 0, 1)
                n += k
    return n


def _best_interleaved(tasks: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Run every task once per round, ``repeats`` rounds; keep each task's fastest time.

    Interleaving spreads the load other processes put on the machine over all tasks alike; the
    fastest of several runs is the one least disturbed.
    """
    best = dict.fromkeys(tasks, float("inf"))
    for _ in range(repeats):
        for name, task in tasks.items():
            best[name] = min(best[name], task())
    return best


def _timed(fn: Callable[[], object]) -> Callable[[], float]:
    def run() -> float:
        start = time.perf_counter()
        fn()
        return time.perf_counter() - start

    return run


def bench_decode(repeats: int, scale: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        # 64 distinct images a camera: their 1.5 MB cycle is beyond zstd's window (no free wins)
        root = build_dataset(Path(tmp) / "dataset", [decode_course("wide", scale, pool=64)])
        paths = [root / "drives/wide-run0.mcap", root / "drives/wide-run1.mcap"]
        frames = _jpegs(paths[0]) + _jpegs(paths[1])
        n = len(frames)
        reduced = _bare_loop(frames, cv2.IMREAD_REDUCED_COLOR_8, resize=False)
        full = _bare_loop(frames, cv2.IMREAD_COLOR, resize=True)
        difference = float(np.abs(reduced.astype(np.int16) - full.astype(np.int16)).mean())
        builds = {
            "drivelog frames phase -j 1, --augment none (zstd 1, the default level)": (
                PairsConfig(augment=()),
                1,
            ),
            "drivelog frames phase -j 1, --augment none --frame-zstd-level -1": (
                PairsConfig(augment=(), frame_zstd_level=-1),
                1,
            ),
            "drivelog frames phase -j 1, --augment none --frame-zstd-level 0": (
                PairsConfig(augment=(), frame_zstd_level=0),
                1,
            ),
            "drivelog frames phase -j 1, default (+ mirror course: 2 shards a frame)": (
                PairsConfig(),
                1,
            ),
            "drivelog frames phase -j 2, --augment none (pool start-up included)": (
                PairsConfig(augment=()),
                2,
            ),
        }
        tasks: dict[str, Callable[[], float]] = {
            "bare OpenCV loop over JPEGs in memory, IMREAD_REDUCED_COLOR_8": _timed(
                lambda: _bare_loop(frames, cv2.IMREAD_REDUCED_COLOR_8, resize=False)
            ),
            "bare OpenCV loop over JPEGs in memory, IMREAD_COLOR + INTER_AREA": _timed(
                lambda: _bare_loop(frames, cv2.IMREAD_COLOR, resize=True)
            ),
            "bare mcap read + protobuf + IMREAD_REDUCED_COLOR_8 (no output)": _timed(
                lambda: _bare_mcap_loop(paths)
            ),
        }
        for name, (config, jobs) in builds.items():
            tasks[name] = lambda c=config, j=jobs: _fresh_build(root, c, j)[0]
        best = _best_interleaved(tasks, repeats)
        whole = _fresh_build(root, PairsConfig(), 1)[1]
    base = best["bare OpenCV loop over JPEGs in memory, IMREAD_REDUCED_COLOR_8"]
    rows: list[tuple[str, ...]] = [("", "stereo frames/s", "vs bare 1/8 loop")]
    rows += [(name, f"{n / t:,.0f}", f"{base / t:.2f}") for name, t in best.items()]
    _table(
        f"preprocessing, {n} stereo frames of 672x376 JPEG -> 6x47x84, best of {repeats} "
        "interleaved runs (one process unless -j)",
        rows,
    )
    full_t = best["bare OpenCV loop over JPEGs in memory, IMREAD_COLOR + INTER_AREA"]
    print(
        f"\n1/8 DCT decode vs full decode + INTER_AREA: {full_t / base:.2f}x faster, "
        f"mean difference {difference:.2f}/255 ({n} stereo frames)"
    )
    print(f"whole `build_pairs` (default config) on these {n} frames: {whole:.2f} s")


# --- memory ----------------------------------------------------------------------------------

_CHILD = """
import json, os, resource, sys, threading, time
from pathlib import Path
from drivelog.pairs import PairsConfig, build_pairs

peaks = {}
done = threading.Event()

def descendants():
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
                parent[int(entry)] = int(fields[1])
            except OSError:
                pass
    me, out = os.getpid(), []
    for pid in parent:
        p = pid
        while p in parent and p != me:
            p = parent[p]
        if p == me and pid != me:
            out.append(pid)
    return out

def watch():
    while not done.is_set():
        for pid in descendants():
            try:
                for line in open(f"/proc/{pid}/status"):
                    if line.startswith("VmRSS:"):
                        peaks[pid] = max(peaks.get(pid, 0), int(line.split()[1]))
            except OSError:
                pass
        time.sleep(0.02)

thread = threading.Thread(target=watch, daemon=True)
thread.start()
start = time.perf_counter()
result = build_pairs(Path(sys.argv[1]), PairsConfig(), jobs=int(sys.argv[2]))
seconds = time.perf_counter() - start
done.set()
thread.join()
print(json.dumps({
    "self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "worker_mb": max(peaks.values(), default=0) / 1024,
    "frames": result.frames, "pairs": result.pairs, "seconds": seconds,
}))
"""


def _peak(root: Path, jobs: int) -> dict[str, Any]:
    for name in ("frames", "pairs", "cache"):
        shutil.rmtree(root / name, ignore_errors=True)
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(root), str(jobs)],
        check=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    data: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return data


def bench_memory(scale: int) -> None:
    rows: list[tuple[str, ...]] = [
        (
            "courses",
            "source frames",
            "frames written",
            "pairs",
            "peak RSS -j 1",
            "peak RSS -j 2: main (largest worker)",
            "build s, -j 1 / -j 2",
        )
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for courses in (2, 6):
            specs = [decode_course(f"c{k}", scale) for k in range(courses)]
            root = build_dataset(Path(tmp) / f"d{courses}", specs)
            one = _peak(root, 1)
            two = _peak(root, 2)
            rows.append(
                (
                    str(courses),
                    f"{one['frames'] // 2:,}",
                    f"{one['frames']:,}",
                    f"{one['pairs']:,}",
                    f"{one['self_mb']:.0f} MB",
                    f"{two['self_mb']:.0f} MB ({two['worker_mb']:.0f} MB)",
                    f"{one['seconds']:.1f} / {two['seconds']:.1f}",
                )
            )
    _table("peak memory of build_pairs as courses are added (fresh process each)", rows)


# --- reader ----------------------------------------------------------------------------------


def bench_reader(scale: int) -> None:
    import pyarrow.parquet as pq

    from drivelog.io.shards import PairReader, read_pairs_manifest, read_shard_frames

    with tempfile.TemporaryDirectory() as tmp:
        specs = [decode_course(f"c{k}", scale) for k in range(2)]
        root = build_dataset(Path(tmp) / "dataset", specs)
        build_pairs(root, PairsConfig())
        reader = PairReader(root)
        start = time.perf_counter()
        _ = reader.cache
        t_cache = time.perf_counter() - start
        start = time.perf_counter()
        pairs = distinct = 0
        for batch in reader.batches(seed=0):
            pairs += len(batch)
            distinct += batch.frames.shape[0]
        t_epoch = time.perf_counter() - start
        manifest = read_pairs_manifest(root)
        rows = pq.read_table(manifest.folder / manifest.shards[0].path).to_pandas()
        sample = rows.sample(n=100, random_state=0).to_dict("records")
        start = time.perf_counter()
        for row in sample:
            for run, first in (
                (row["ref_run"], row["ref_start"]),
                (row["test_run"], row["test_start"]),
            ):
                read_shard_frames(root, row["course_id"], run, int(first), int(first) + 10)
        t_parquet = time.perf_counter() - start
    memmap_rate = 20 * pairs / t_epoch
    parquet_rate = 20 * len(sample) / t_parquet
    _table(
        f"reader: one epoch of {reader.num_batches:,} batches ({pairs:,} train pairs)",
        [
            ("", "window frames/s", "vs Parquet"),
            (
                "PairReader.batches (memory-mapped cache, distinct frames once)",
                f"{memmap_rate:,.0f}",
                f"{memmap_rate / parquet_rate:.0f}x",
            ),
            ("windows read from the Parquet shards (row groups)", f"{parquet_rate:,.0f}", "1x"),
        ],
    )
    print(
        f"\ncache built once in {t_cache:.2f} s; epoch {t_epoch:.2f} s "
        f"({reader.num_batches / t_epoch:,.0f} batches/s, {distinct / pairs / 20:.0%} of the "
        "window frames are distinct)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller data, fewer repeats")
    parser.add_argument("--only", default="index,decode,memory,reader")
    args = parser.parse_args()
    repeats = 2 if args.quick else 5
    scale = 2 if args.quick else 1
    only = set(args.only.split(","))
    if "index" in only:
        bench_index(3)
    if "decode" in only:
        bench_decode(repeats, scale)
    if "memory" in only:
        bench_memory(scale)
    if "reader" in only:
        bench_reader(scale)


if __name__ == "__main__":
    main()
