"""Time `drivelog demo` stage by stage: wall time, CPU time (user + sys, this process and its
worker processes) and the disk the output folder holds after each stage.

    .venv/bin/python bench/demo.py -o /tmp/demo-out          # the whole demo, from scratch
    .venv/bin/python bench/demo.py -o /tmp/demo-out --from train
    .venv/bin/python bench/demo.py -o /tmp/small --set train_courses=2 --set train_steps=50

On a shared machine wall time depends on the load; CPU time much less so: on a quiet 2-core
machine the wall time of a stage is about its CPU time divided by the cores it keeps busy.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path
from typing import Any


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def disk_bytes(path: Path) -> int:
    """Bytes the files under ``path`` occupy on disk (allocated blocks, as `du` counts)."""
    total = 0
    for root, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.lstat(Path(root) / name).st_blocks * 512
            except OSError:
                continue
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path, default=Path("demo-out"))
    parser.add_argument("--from", dest="from_stage", default=None)
    parser.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="a DemoSize field"
    )
    args = parser.parse_args()

    from drivelog.pipeline import DemoSize, demo_config, run_pipeline
    from drivelog.pipeline import stages as stages_module

    changes = {}
    for item in args.set:
        name, _, value = item.partition("=")
        changes[name] = json.loads(value)
    config = demo_config(str(args.output), DemoSize(**changes))
    rows: list[tuple[str, float, float, int]] = []
    functions = dict(stages_module.STAGE_FUNCTIONS)

    def timed(stage: str) -> Any:
        def run(ctx: Any) -> Any:
            wall, cpu = time.perf_counter(), _cpu()
            result = functions[stage](ctx)
            rows.append(
                (stage, time.perf_counter() - wall, _cpu() - cpu, disk_bytes(config.out_dir))
            )
            return result

        return run

    for stage in functions:
        stages_module.STAGE_FUNCTIONS[stage] = timed(stage)
    started = time.perf_counter()
    result = run_pipeline(config, from_stage=args.from_stage)
    total = time.perf_counter() - started

    print(f"{'stage':<10} {'wall s':>8} {'cpu s':>8} {'disk MB':>9}")
    for stage, wall, cpu, disk in rows:
        print(f"{stage:<10} {wall:8.1f} {cpu:8.1f} {disk / 1e6:9.0f}")
    print(f"{'total':<10} {total:8.1f} {sum(r[2] for r in rows):8.1f}")
    print("disk by folder (MB):")
    for child in sorted(config.out_dir.iterdir()):
        print(f"  {child.name:<12} {disk_bytes(child) / 1e6:9.1f}")
    dataset = config.out_dir / "dataset"
    if dataset.is_dir():
        for child in sorted(dataset.iterdir()):
            print(f"  dataset/{child.name:<12} {disk_bytes(child) / 1e6:9.1f}")
    for name, data in result.records.get("eval", {}).get("sets", {}).items():
        for row in data["summary"]:
            cells = " ".join(f"{row.get(p, float('nan')):.3f}" for p in data["pairs"])
            print(f"{name:<10} {row['detector']:<24} {cells}  passed {row['passed']}")


if __name__ == "__main__":
    main()
