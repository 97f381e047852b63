"""A rich progress bar on stderr that implements `drivelog.progress.Progress`."""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

if TYPE_CHECKING:
    from collections.abc import Iterator

    from drivelog.progress import ProgressTask

# soft_wrap: a line is never broken at the terminal's width (80 columns when piped), so a path
# stays whole for the user to copy and for a script to read; tables still fit the width
stderr = Console(stderr=True, soft_wrap=True)
stdout = Console(soft_wrap=True)


class _RichTask:
    def __init__(self, bar: Progress, task_id: object) -> None:
        self._bar = bar
        self._id = task_id

    def advance(self, n: float = 1) -> None:
        self._bar.advance(self._id, n)  # type: ignore[arg-type]

    def update(self, *, total: float | None = None, description: str | None = None) -> None:
        kwargs: dict[str, object] = {}
        if total is not None:
            kwargs["total"] = total
        if description is not None:
            kwargs["description"] = description
        self._bar.update(self._id, **kwargs)  # type: ignore[arg-type]


class RichProgress:
    """Bars on stderr; disabled when ``quiet``.

    Each top-level task (with the tasks opened inside it) is drawn once: when it ends its bars are
    left on the screen and dropped from the display, so the next one (the next source, the next
    pipeline stage) does not draw them again.
    """

    def __init__(self, *, quiet: bool = False, console: Console | None = None) -> None:
        self._quiet = quiet
        self._bar = Progress(
            SpinnerColumn(),
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=stderr if console is None else console,
            disable=quiet,
            transient=False,
        )
        self._depth = 0

    @contextmanager
    def task(self, description: str, total: float | None = None) -> Iterator[ProgressTask]:
        if self._depth == 0:
            self._bar.start()
        self._depth += 1
        task_id = self._bar.add_task(description, total=total)
        try:
            yield _RichTask(self._bar, task_id)
        finally:
            # a bar of unknown length ends as what it counted (N/N, no spinner left turning)
            task = next(t for t in self._bar.tasks if t.id == task_id)
            if task.total is None:
                self._bar.update(task_id, total=task.completed)
            self._bar.stop_task(task_id)
            self._depth -= 1
            if self._depth == 0:
                self._bar.stop()
                for done in list(self._bar.task_ids):
                    self._bar.remove_task(done)

    def log(self, message: str) -> None:
        """One line above the bars, never wrapped (scripts grep them)."""
        if not self._quiet:
            self._bar.console.print(message, markup=False, highlight=False, soft_wrap=True)
