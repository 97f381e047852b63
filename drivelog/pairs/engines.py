"""Run the frame units: in this process, in a local process pool (``-j N``), or as Ray tasks.

Every engine runs the same `process_frame_unit` on the same planned units, so they write the same
shards byte for byte; results come back in plan order whatever order the work finishes in.

Ray: ``ray`` is imported here only (the optional extra ``drivelog[ray]``). An already initialised
Ray is used as it is; otherwise ``ray.init()`` connects to the cluster in ``RAY_ADDRESS`` when set,
or starts a local one (shut down again afterwards). Workers read the drive logs and write the shards
by (absolute) path, so on a cluster the dataset must sit on a filesystem every node shares: a first
task on every node checks that it sees the dataset and the drive logs, and one that does not is a
one-line error before any work. At most 2 tasks a cluster CPU are in flight (`in_flight_limit`).
On one machine Ray adds nothing over the process pool (the same processes, plus Ray's own
start-up and object store): use it for a cluster only.
"""

from __future__ import annotations

import dataclasses
import os
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelog.errors import PairsError
from drivelog.pairs.frames import FrameUnit, ShardRecord, process_frame_unit

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.progress import ProgressTask


class Engine(StrEnum):
    LOCAL = "local"
    RAY = "ray"


def _quiet_worker() -> None:
    """One OpenCV thread per worker: the processes are the parallelism."""
    import cv2

    cv2.setNumThreads(1)


def _run_local(
    units: Sequence[FrameUnit], jobs: int, task: ProgressTask
) -> list[list[ShardRecord]]:
    if jobs <= 1 or len(units) <= 1:
        results = []
        for unit in units:
            results.append(process_frame_unit(unit))
            task.advance(unit.stop_frame - unit.start_frame)
        return results
    from drivelog.process_pool import run_pool

    def taken(k: int, _: list[ShardRecord]) -> None:
        task.advance(units[k].stop_frame - units[k].start_frame)

    # workers fork from a server that imported the worker's modules once (fast start); at most
    # 2 units a worker in flight: bounded memory
    return run_pool(
        process_frame_unit,
        [(unit,) for unit in units],
        jobs=jobs,
        start="forkserver",
        preload=["drivelog.pairs.frames"],
        initializer=_quiet_worker,
        on_result=taken,
    )


def _visible(paths: list[str]) -> tuple[str, list[str]]:
    """(this host, those of ``paths`` it cannot see): the Ray engine's first task on each node."""
    import socket

    return socket.gethostname(), [path for path in paths if not Path(path).exists()]


def _check_nodes_see(ray: Any, units: Sequence[FrameUnit]) -> None:
    """One task on every alive node of the cluster checks that it sees the dataset's frames
    folder and every drive log; the first node that does not is one `PairsError` line."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    frames_dirs = sorted({unit.frames_dir for unit in units})
    paths = [str(Path(d).parent) for d in frames_dirs] + sorted({u.drive_path for u in units})
    check = ray.remote(num_cpus=0, max_retries=0)(_visible)
    nodes = [n for n in ray.nodes() if n.get("Alive") and n.get("Resources", {}).get("CPU")]
    refs = [
        check.options(
            scheduling_strategy=NodeAffinitySchedulingStrategy(node["NodeID"], soft=False)
        ).remote(paths)
        for node in nodes
    ]
    for node, (host, missing) in zip(nodes, ray.get(refs), strict=True):
        if missing:
            more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
            raise PairsError(
                f"{missing[0]}: Ray node {host} ({node.get('NodeManagerAddress')}) cannot see "
                f"it{more}; with --engine ray the dataset and its drive logs must lie on a "
                f"filesystem every node shares, at the same path (or use --engine local)"
            )


def in_flight_limit(cpus: float) -> int:
    """Ray tasks kept in flight: 2 a CPU of the cluster (as the process pool's 2 a worker), so
    results and their memory stay bounded whatever the number of units."""
    return max(2, 2 * int(cpus))


def _run_ray(units: Sequence[FrameUnit], task: ProgressTask) -> list[list[ShardRecord]]:
    try:
        import ray
    except ImportError as err:
        raise PairsError(
            "--engine ray needs Ray: pip install 'drivelog[ray]' (or use --engine local)"
        ) from err
    # workers run elsewhere (another cwd, another node): they get absolute paths; the records
    # they return name shards relative to the frames folder, so the manifest does not change
    units = [
        dataclasses.replace(
            unit,
            frames_dir=str(Path(unit.frames_dir).absolute()),
            drive_path=str(Path(unit.drive_path).absolute()),
        )
        for unit in units
    ]
    started = False
    if not ray.is_initialized():
        address = os.environ.get("RAY_ADDRESS") or None
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        if units:
            _check_nodes_see(ray, units)
        remote = ray.remote(num_cpus=1, max_retries=0)(process_frame_unit)
        limit = in_flight_limit(ray.cluster_resources().get("CPU", 1))
        results: list[list[ShardRecord] | None] = [None] * len(units)
        index: dict[Any, int] = {}
        queue = iter(enumerate(units))
        for k, unit in queue:  # at most `limit` tasks in flight: bounded memory
            index[remote.remote(unit)] = k
            if len(index) >= limit:
                break
        while index:
            done, _ = ray.wait(list(index), num_returns=1)
            for ref in done:
                k = index.pop(ref)
                try:
                    results[k] = ray.get(ref)
                except ray.exceptions.RayTaskError as err:
                    cause = getattr(err, "cause", None)
                    if isinstance(cause, PairsError):
                        raise PairsError(str(cause)) from err
                    raise PairsError(
                        f"a Ray task failed on {units[k].drive_path} frames "
                        f"{units[k].start_frame}..{units[k].stop_frame}: {err}"
                    ) from err
                task.advance(units[k].stop_frame - units[k].start_frame)
                nxt = next(queue, None)
                if nxt is not None:
                    index[remote.remote(nxt[1])] = nxt[0]
        return [r for r in results if r is not None]
    finally:
        if started:
            ray.shutdown()


def run_units(
    units: Sequence[FrameUnit], *, engine: str, jobs: int, task: ProgressTask
) -> list[list[ShardRecord]]:
    """Run every unit with ``engine``; one list of shard records per unit, in plan order."""
    if engine == Engine.LOCAL:
        return _run_local(units, jobs, task)
    if engine == Engine.RAY:
        return _run_ray(units, task)
    raise PairsError(f"unknown engine {engine!r}; use local or ray")
