"""Benchmark: `drivelog label` of a dataset of drives, before and after the control table.

    .venv/bin/python bench/label_drives.py [--quick] [--drives 10] [--minutes 5] [--fps 20]
                                           [--repeats 3] [--keep DIR]

Writes ``--drives`` stereo drive logs of ``--minutes`` each (672x376 JPEGs of
`tests.factories.synthetic_image`, ~30 kB an image; one course, straight-left-straight-right
laps) twice, from the same frames: once in drive log format version 1 (no control table: the
steering is read from the ``/control`` messages, which share every chunk with the images: the
naive way, what drivelog did before) and once in version 2 (the ``drivelog.controls``
attachment). Then, alternating the two, it times

- labelling the drives as ``drivelog label DRIVES -o OUT -q`` does (`label_drives` with the
  default `LabelConfig`, in a fresh interpreter each time, imports included; wall time and the
  child's CPU time, user + system), and
- ``DriveLogReader.controls()`` of every drive in this process, counting the bytes it read from
  the files (the files opened unbuffered behind a counting wrapper).

and, for where the rest of label's time goes, the SHA-256 of every drive log (label records each
drive log's hash in the dataset, so it still reads every byte once, at hashing speed).

It checks that both layouts give the same dataset sections and prints JSON: medians, the ratios
before / after, the CPU and the load. Other work on the machine makes the times noisy: compare
the ratios of one run. The files are read from the page cache after the first pass (both
layouts alike), which favours the "before" layout: from a cold disk its every-byte read costs
more.

Measured 2026-12-22 (AMD EPYC, 2 cores, AVX2; load average 11 from other work), defaults (ten
5-minute stereo drives at 20 fps, 6000 frames and 358 MB each, 3.58 GB a layout, 490 sections),
medians of 3: label 26.4 s wall / 6.3 s CPU before, 20.3 s / 3.6 s after (1.30x wall, 1.78x
CPU); controls() of the ten drives 9.53 s reading 100 % of the bytes before, 0.126 s reading
0.09 % after (76x). What is left of label's time is mostly the SHA-256 of every drive log
(17.0 s wall for the 3.58 GB under that load).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from drivelog.contracts.drive_log import DriveLogMeta  # noqa: E402
from drivelog.io.dataset import read_dataset  # noqa: E402
from drivelog.io.drive_log import CameraImage, DriveLogReader, DriveLogWriter  # noqa: E402
from drivelog.io.images import encode_jpeg  # noqa: E402
from tests.factories import PWM, steering_profile, synthetic_image  # noqa: E402

LAYOUTS = {"before (v1, /control)": 1, "after (v2, table)": 2}
DISTINCT_FRAMES = 40  # JPEGs encoded per camera, then repeated (label never decodes them)


class CountingFile(io.RawIOBase):
    """A file opened unbuffered whose bytes read are counted."""

    def __init__(self, path: Path) -> None:
        self._file = path.open("rb", buffering=0)
        self.bytes_read = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def readinto(self, buffer: bytearray | memoryview) -> int:  # type: ignore[override]
        n = self._file.readinto(buffer) or 0
        self.bytes_read += n
        return n

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def close(self) -> None:
        self._file.close()
        super().close()


def lap_steering(frames: int, fps: float, shift: int) -> np.ndarray:
    """Whole laps of straight, left, straight, right (6 s each at ``fps``), then straight to
    ``frames`` frames; the laps start ``shift`` frames late (so runs differ a little)."""
    n = round(6 * fps)
    lap = steering_profile([("straight", n), ("left", n), ("straight", n), ("right", n)])
    laps = max((frames - shift - n) // lap.size, 1)
    steering = np.zeros(frames)
    steering[shift : shift + laps * lap.size] = np.tile(lap, laps)[: frames - shift]
    return steering


def write_drives(folders: dict[int, Path], drives: int, frames: int, fps: float) -> int:
    """The same drives written once per layout (format version -> folder); bytes per layout."""
    jpegs = [
        [encode_jpeg(synthetic_image(i, k, 672, 376), 85) for i in range(DISTINCT_FRAMES)]
        for k in range(2)
    ]
    period = round(1e9 / fps)
    for folder in folders.values():
        folder.mkdir(parents=True)
    for d in range(drives):
        steering = lap_steering(frames, fps, shift=3 * d)
        raw = PWM.raw_center + steering / 100.0 * (PWM.raw_right - PWM.raw_center)
        writers = [
            DriveLogWriter(folder / f"run{d:02d}.mcap", cameras=("left", "right"), format_version=v)
            for v, folder in folders.items()
        ]
        t0 = 1_700_000_000_000_000_000 + d * 10**12
        for i in range(frames):
            t = t0 + i * period
            images = [CameraImage(t + k * 1000, jpegs[k][i % DISTINCT_FRAMES]) for k in range(2)]
            for writer in writers:
                writer.add_frame(
                    images,
                    log_time_ns=t,
                    steering_raw=float(raw[i]),
                    steering_norm=float(steering[i]),
                    throttle=0.3,
                )
        meta = DriveLogMeta(
            course_id="bench",
            run_id=f"run{d:02d}",
            fps=fps,
            cameras=("left", "right"),
            steering_calibration=PWM,
            source_file="bench/label_drives.py",
            source_format="bench",
            image_width=672,
            image_height=376,
        )
        for writer in writers:
            writer.finish(meta)
    return sum(p.stat().st_size for p in next(iter(folders.values())).glob("*.mcap"))


# what `drivelog label DRIVES -o OUT -q` runs (the CLI parses its options into this call), in a
# fresh interpreter as a user's command starts one; imports included
LABEL_SCRIPT = """
import sys
from pathlib import Path
from drivelog.label.build import label_drives
from drivelog.label.config import LabelConfig
label_drives([Path(sys.argv[1])], Path(sys.argv[2]), LabelConfig())
"""


def time_label(drives: Path, out: Path) -> tuple[float, float]:
    """(wall s, child CPU s) of one labelling of ``drives`` in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-c", LABEL_SCRIPT, str(drives), str(out)],
        capture_output=True,
        cwd=ROOT,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise SystemExit(f"drivelog label {drives} failed: {result.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def time_controls(drives: Path) -> tuple[float, int, int]:
    """(s, bytes read, bytes of the files) of `controls()` of every drive log in ``drives``."""
    paths = sorted(drives.glob("*.mcap"))
    read = 0
    started = time.perf_counter()
    for path in paths:
        raw = CountingFile(path)
        with DriveLogReader(path, stream=io.BufferedReader(raw)) as reader:
            reader.controls()
        read += raw.bytes_read
    return time.perf_counter() - started, read, sum(p.stat().st_size for p in paths)


def time_hashes(drives: Path) -> float:
    """Seconds to SHA-256 every drive log in ``drives``, as `label_drives` does (the dataset
    records each drive log's hash): the part of labelling that still reads every byte."""
    from drivelog.io.atomic import sha256_file

    started = time.perf_counter()
    for path in sorted(drives.glob("*.mcap")):
        sha256_file(path)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 drives of 1 minute, 1 repeat")
    parser.add_argument("--drives", type=int, default=10)
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--fps", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--keep", type=Path, help="write the drives here and keep them")
    args = parser.parse_args()
    drives, minutes, repeats = args.drives, args.minutes, args.repeats
    if args.quick:
        drives, minutes, repeats = 3, 1.0, 1
    frames = round(minutes * 60 * args.fps)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="label-drives-"))
    folders = {v: root / f"v{v}" for v in LAYOUTS.values()}
    try:
        started = time.perf_counter()
        size = write_drives(folders, drives, frames, args.fps)
        write_s = time.perf_counter() - started
        label: dict[int, list[tuple[float, float]]] = {v: [] for v in folders}
        controls: dict[int, list[tuple[float, int, int]]] = {v: [] for v in folders}
        hashes: list[float] = []
        for r in range(repeats):
            order = list(folders) if r % 2 == 0 else list(folders)[::-1]
            for v in order:
                out = root / f"dataset-v{v}-{r}"
                label[v].append(time_label(folders[v], out))
                controls[v].append(time_controls(folders[v]))
            hashes.append(time_hashes(folders[2]))
        sections = {v: read_dataset(root / f"dataset-v{v}-0").sections for v in folders}
        if not sections[1].equals(sections[2]):
            raise SystemExit("the two layouts labelled the drives differently")
        results: dict[str, object] = {}
        for name, v in LAYOUTS.items():
            results[name] = {
                "label_wall_s": round(statistics.median(w for w, _ in label[v]), 2),
                "label_cpu_s": round(statistics.median(c for _, c in label[v]), 2),
                "controls_s": round(statistics.median(t for t, _, _ in controls[v]), 3),
                "controls_bytes_read": controls[v][0][1],
                "controls_fraction_of_bytes": round(controls[v][0][1] / controls[v][0][2], 4),
            }
        b, a = results["before (v1, /control)"], results["after (v2, table)"]
        assert isinstance(b, dict)
        assert isinstance(a, dict)
        results["ratio_before_over_after"] = {
            key: round(b[key] / a[key], 2) if a[key] else None
            for key in ("label_wall_s", "label_cpu_s", "controls_s")
        }
        results["setup"] = {
            "drives": drives,
            "minutes_each": minutes,
            "fps": args.fps,
            "frames_each": frames,
            "bytes_per_layout": size,
            "sections": len(sections[2]),
            "repeats": repeats,
            "write_both_layouts_s": round(write_s, 1),
            "sha256_of_the_drives_s": round(statistics.median(hashes), 2),
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "load_1min_at_end": round(os.getloadavg()[0], 2),
        }
        print(json.dumps(results, indent=2))
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


if __name__ == "__main__":
    main()
