"""Lap cutting: frames/s of drivelog's lap finder against a bare thumbnail-and-match loop.

    .venv/bin/python bench/laps.py [--laps 6] [--session PATH] [--naive-rows N] [--work DIR]

Both find the laps of the SAME drive in the same run:

- naive: decode every frame in full (OpenCV, colour), grey, area-resize to the same thumbnail,
  zero mean and unit norm; compare every frame with every other in a Python loop (one numpy dot
  product of a frame against all frames per iteration: the N x N similarity); the laps are the
  peaks of the true first lap start's row at least ``min_lap_s`` apart, above the same strength
  rule as drivelog's (single frames, no sequences, no speeds).
- drivelog: `read_thumbnails` (grey, decoded at 1/2-1/8 in the JPEG's DCT) and `cut_laps` with the
  anchor chosen automatically (the coarse self-similarity pass, then sequences over 13 speeds),
  and again at the given true first lap start; then the whole `cut_session` (finding the laps and
  writing every lap's drive log, laps.json and laps.png).

The drive: a simulated small-car session (one 160x120 camera, 20 fps) of ``--laps`` laps at 1x-2x
with 2 people crossing (`drivelog simulate --preset small-car --laps N --lap-speed-spread 1
--people 2`), or ``--session`` (a drive log; errors against the truth where it has
``ground_truth_laps``). The naive loop costs N^2: ``--naive-rows R`` times R rows of it and
scales the time by N/R (said in the output). The default run takes well under a minute.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from drivelog.ingest.laps import (  # noqa: E402
    LapConfig,
    cut_laps,
    normalise_thumbnails,
    strength_of,
    thumbnail_size,
)
from drivelog.io.drive_log import DriveLogReader  # noqa: E402


def _simulate(work: Path, laps: int) -> Path:
    from drivelog.simulate import SimConfig, simulate_fleet

    config = SimConfig(
        world="lab", courses=1, runs=1, seed=7, laps=laps, lap_speed_spread=1.0, people=2
    ).with_preset("small-car")
    simulate_fleet(work / "sim", config)
    return next((work / "sim").rglob("*.mcap"))


def _naive_thumbnails(path: Path, config: LapConfig) -> np.ndarray:
    import cv2

    from drivelog.io.protobuf_wire import read_compressed_image

    with DriveLogReader(path) as reader:
        meta = reader.meta
        n = len(reader.controls())
        size = thumbnail_size(meta.image_width, meta.image_height, config.thumb_width)
        out = np.empty((n, size[1], size[0]), dtype=np.uint8)
        topic = f"/camera/{meta.cameras[0]}/image/compressed"
        for _channel, message in reader.messages([topic]):
            data = read_compressed_image(message.data).data
            image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
            grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            out[int(message.sequence)] = cv2.resize(grey, size, interpolation=cv2.INTER_AREA)
    return out


def _naive_laps(
    features: np.ndarray, anchor: int, rows: int, *, separation: int, min_strength: float
) -> tuple[list[int], float]:
    """Every frame against every other (``rows`` rows of it timed), then the anchor row's peaks."""
    n = len(features)
    similarity = np.empty((n, n), dtype=np.float32)
    order = [anchor, *(i for i in range(n) if i != anchor)][:rows]
    started = time.perf_counter()
    for i in order:
        similarity[i] = features @ features[i]
    elapsed = (time.perf_counter() - started) * n / len(order)
    row = similarity[anchor]
    strength = strength_of(row, float(row[anchor]))
    starts = []
    for j in np.argsort(-strength, kind="stable").tolist():
        if strength[j] < min_strength:
            break
        if all(abs(j - s) >= separation for s in starts):
            starts.append(j)
    return sorted(starts), elapsed


def _errors(found: list[int], truth: list[int]) -> str:
    if not truth:
        return "(no ground truth)"
    matched = [min(found, key=lambda f: abs(f - t)) for t in truth] if found else []
    errors = [abs(m - t) for m, t in zip(matched, truth, strict=True)]
    near = sum(e <= 5 for e in errors)
    worst = max(errors) if errors else "-"
    return f"{near}/{len(truth)} lap starts within 5 frames, worst {worst}, {len(found)} cuts"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laps", type=int, default=6, help="laps of the simulated session")
    parser.add_argument("--session", type=Path, help="a drive log instead of the simulated one")
    parser.add_argument("--naive-rows", type=int, default=0, help="rows of the naive N x N timed")
    parser.add_argument("--work", type=Path, help="folder for the drive logs (default: temp)")
    args = parser.parse_args()

    from drivelog.ingest.lap_cut import cut_session, read_thumbnails

    work = args.work or Path(tempfile.mkdtemp(prefix="bench-laps-"))
    started = time.perf_counter()
    path = args.session or _simulate(work, args.laps)
    simulate_s = time.perf_counter() - started
    config = LapConfig()
    with DriveLogReader(path) as reader:
        meta = reader.meta
        n = len(reader.controls())
    fps = meta.fps
    truth_laps = meta.extra.get("ground_truth_laps") or []
    truth = [int(a) for a, _ in truth_laps] + ([int(truth_laps[-1][1])] if truth_laps else [])
    anchor = truth[0] if truth else 0
    separation = max(round(config.min_lap_s * fps), round(config.sequence_s * fps))
    print(f"drive: {path} ({n} frames, {n / fps:.0f} s at {fps:g} fps, {meta.cameras[0]} camera)")
    if not args.session:
        print(f"  simulated in {simulate_s:.1f} s")
    print(
        f"cpu: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load "
        f"{os.getloadavg()[0]:.2f}"
    )

    # naive
    t0 = time.perf_counter()
    naive_thumbs = _naive_thumbnails(path, config)
    decode_naive = time.perf_counter() - t0
    naive_features = normalise_thumbnails(naive_thumbs)
    rows = args.naive_rows or n
    naive_found, match_naive = _naive_laps(
        naive_features, anchor, rows, separation=separation, min_strength=config.min_strength
    )
    naive_s = decode_naive + match_naive

    # drivelog
    t0 = time.perf_counter()
    with DriveLogReader(path) as reader:
        thumbs = read_thumbnails(reader, config)
    decode_s = time.perf_counter() - t0
    features = normalise_thumbnails(thumbs)
    t0 = time.perf_counter()
    auto = cut_laps(features, config, fps=fps, anchor=None)
    auto_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    given = cut_laps(features, config, fps=fps, anchor=anchor)
    given_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cut_session(path, work / "laps", dataclasses.replace(config), overwrite=True)
    whole_s = time.perf_counter() - t0

    def starts(cut: object) -> list[int]:
        laps = [lap for lap in cut.laps if lap.complete]  # type: ignore[attr-defined]
        return [lap.start for lap in laps] + [laps[-1].stop]

    scaled = "" if rows >= n else f" ({rows} of {n} rows timed, scaled by {n / rows:.1f})"
    print(f"\n{'':38s}{'seconds':>9s}{'frames/s':>10s}")
    lines = [
        ("naive: full decode + thumbnail", decode_naive),
        ("naive: N x N Python loop" + ("*" if scaled else ""), match_naive),
        ("naive: total, given the first start", naive_s),
        ("drivelog: thumbnails (DCT-reduced grey)", decode_s),
        ("drivelog: find laps, anchor chosen", auto_s),
        ("drivelog: find laps, anchor given", given_s),
        ("drivelog: thumbnails + chosen anchor", decode_s + auto_s),
        ("drivelog laps: whole (+ writes laps)", whole_s),
    ]
    for name, seconds in lines:
        print(f"{name:38s}{seconds:9.2f}{n / seconds:10.0f}")
    if scaled:
        print(f"* {scaled.strip(' ()')}")
    ratio = naive_s / (decode_s + auto_s)
    print(f"\nratio naive / drivelog (thumbnails + chosen anchor): {ratio:.1f}x")
    given_ratio = naive_s / (decode_s + given_s)
    print(f"ratio naive / drivelog (thumbnails + given anchor):  {given_ratio:.1f}x")
    if truth:
        print("\naccuracy against ground_truth_laps (given the true first start):")
        print(f"  naive:    {_errors(naive_found, truth)}")
        print(f"  drivelog: {_errors(starts(given), truth)}")
        print(
            f"  drivelog, chosen anchor at frame {auto.anchor}: {len(auto.complete)} laps, "
            f"strengths {min(lap.strength for lap in auto.complete):.2f}.."
            f"{max(lap.strength for lap in auto.complete):.2f}"
        )
    print(f"\noutputs in {work}")


if __name__ == "__main__":
    main()
