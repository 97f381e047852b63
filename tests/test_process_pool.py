"""The one process pool (`drivelog.process_pool.run_pool`): results in the order of the calls
whatever order they finish in, an error stops what has not started, workers start clean (an
initializer, forkserver's preload), and the caller can drain what workers report."""

from __future__ import annotations

import os
import time
from pathlib import Path
from queue import Empty
from typing import Any

import pytest

from drivelog.process_pool import pool_context, run_pool

_STATE: dict[str, str] = {}


def _wait_for(marker: str, k: int) -> int:
    """Call 0 finishes only after the caller has taken call 1's result (it waits for the file
    the caller then writes: a state, not a time; the deadline only keeps a broken pool from
    hanging the suite)."""
    deadline = time.monotonic() + 120
    while k == 0 and not Path(marker).exists():
        if time.monotonic() > deadline:
            raise TimeoutError(marker)
        time.sleep(0.01)
    return k * 10


def _mark(folder: str, k: int) -> int:
    Path(folder, str(k)).write_text("started")
    if k == 1:
        raise ValueError(f"call {k} fails")
    return k


def _set(value: str) -> None:
    _STATE["value"] = value


def _get(k: int) -> tuple[int, str, int]:
    return k, _STATE.get("value", ""), os.getpid()


def test_results_come_in_the_order_of_the_calls(tmp_path: Path) -> None:
    marker = tmp_path / "one-taken"
    seen: list[int] = []

    def taken(k: int, _: int) -> None:
        seen.append(k)
        marker.write_text("taken")

    results = run_pool(_wait_for, [(str(marker), 0), (str(marker), 1)], jobs=2, on_result=taken)
    assert results == [0, 10]
    assert seen == [1, 0]  # call 1 finished first


def test_an_error_is_raised_and_later_calls_never_start(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="call 1 fails"):
        run_pool(_mark, [(str(tmp_path), k) for k in range(6)], jobs=1, in_flight=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["0", "1"]


@pytest.mark.parametrize("start", ["spawn", "forkserver"])
def test_every_worker_runs_the_initializer(start: str) -> None:
    results = run_pool(
        _get,
        [(k,) for k in range(4)],
        jobs=2,
        start=start,  # type: ignore[arg-type]
        preload=["drivelog.process_pool"],
        initializer=_set,
        initargs=("ready",),
    )
    assert [(k, value) for k, value, _ in results] == [(k, "ready") for k in range(4)]
    assert os.getpid() not in {pid for _, _, pid in results}
    assert _STATE == {}  # the caller's process is left alone


_QUEUE: list[Any] = []


def _install(queue: Any) -> None:
    _QUEUE.append(queue)


def _put(k: int) -> int:
    _QUEUE[0].put(k)
    return k


def test_the_caller_drains_what_the_workers_report() -> None:
    """A queue from the pool's context, given to every worker by the initializer (as the
    simulator's progress is), drained while the caller waits and once at the end."""
    context = pool_context()
    queue = context.Queue()
    drained: list[int] = []

    def drain() -> None:
        while True:
            try:
                drained.append(queue.get_nowait())
            except Empty:
                return

    results = run_pool(
        _put,
        [(k,) for k in range(3)],
        jobs=2,
        context=context,
        initializer=_install,
        initargs=(queue,),
        poll_s=0.05,
        on_poll=drain,
    )
    assert results == [0, 1, 2]
    assert sorted(drained) == [0, 1, 2]


def test_no_calls_start_no_workers_and_bad_sizes_are_refused() -> None:
    assert run_pool(_get, [], jobs=4) == []
    with pytest.raises(ValueError, match="jobs"):
        run_pool(_get, [(1,)], jobs=0)
