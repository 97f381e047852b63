"""The one process pool of drivelog's parallel stages: ingest's sources, pairs' frame units and
the simulator's runs (``-j N``).

``run_pool(fn, calls, jobs=N)`` calls ``fn(*args)`` for each argument tuple of ``calls`` in N
worker processes and returns the results in the order of ``calls``, whatever order they finish
in, so a parallel run writes what a serial one does. At most ``in_flight`` calls a worker are
submitted at a time (the others wait in the caller), which bounds the memory of results not yet
taken; ``on_result(k, result)`` sees each result as it comes (progress, logs). An exception of a
call is raised in the caller after the calls not yet started are cancelled and the workers have
stopped, so nothing runs on behind an error.

Workers start by ``spawn`` (a fresh interpreter: nothing of the caller's state, threads or locks
comes along) or ``forkserver`` (forked from a server process that imported ``preload`` once: a
fast start for short calls). Either way ``fn``, its arguments and ``initializer`` must be
importable by name: module-level functions, and a script that uses the pool keeps its own code
under ``if __name__ == "__main__":``. A worker that dies (killed, out of memory) is raised as
`concurrent.futures.process.BrokenProcessPool`; callers turn it into their stage's error.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing.context import BaseContext, ForkServerContext
from typing import TYPE_CHECKING, Any, Literal, TypeVar

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

StartMethod = Literal["spawn", "forkserver"]
R = TypeVar("R")


def pool_context(start: StartMethod = "spawn", *, preload: Sequence[str] = ()) -> BaseContext:
    """The multiprocessing context the pool's workers start from (for a queue the workers share:
    ``pool_context().Queue()``, then ``run_pool(..., context=that)``)."""
    context = multiprocessing.get_context(start)
    if preload and isinstance(context, ForkServerContext):
        context.set_forkserver_preload(list(preload))
    return context


def run_pool(
    fn: Callable[..., R],
    calls: Sequence[tuple[Any, ...]],
    *,
    jobs: int,
    start: StartMethod = "spawn",
    preload: Sequence[str] = (),
    context: BaseContext | None = None,
    initializer: Callable[..., object] | None = None,
    initargs: tuple[Any, ...] = (),
    in_flight: int = 2,
    on_result: Callable[[int, R], None] | None = None,
    poll_s: float | None = None,
    on_poll: Callable[[], None] | None = None,
) -> list[R]:
    """``[fn(*args) for args in calls]``, computed in ``jobs`` worker processes (module
    docstring). ``poll_s``: with ``on_poll``, how often the caller wakes while it waits (to drain
    a queue the workers report on); ``on_poll`` also runs once after the workers have stopped."""
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    if in_flight < 1:
        raise ValueError(f"in_flight must be at least 1, got {in_flight}")
    results: dict[int, R] = {}
    if not calls:
        return []
    context = context if context is not None else pool_context(start, preload=preload)
    workers = min(jobs, len(calls))
    limit = in_flight * workers
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=initializer, initargs=initargs
    ) as pool:
        pending: dict[Future[R], int] = {}
        queue = iter(enumerate(calls))
        try:
            for k, args in queue:
                pending[pool.submit(fn, *args)] = k
                if len(pending) >= limit:
                    break
            while pending:
                done, _ = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
                if on_poll is not None:
                    on_poll()
                for future in done:
                    k = pending.pop(future)
                    results[k] = future.result()
                    if on_result is not None:
                        on_result(k, results[k])
                    nxt = next(queue, None)
                    if nxt is not None:
                        pending[pool.submit(fn, *nxt[1])] = nxt[0]
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    if on_poll is not None:  # what the workers reported just before they stopped
        on_poll()
    return [results[k] for k in range(len(calls))]
