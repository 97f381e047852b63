"""`CheckedProgress`: a `drivelog.progress.Progress` that checks each bar with a total fills."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass


@dataclass
class Bar:
    description: str
    total: float | None
    done: float = 0.0

    def advance(self, n: float = 1) -> None:
        self.done += n

    def update(self, *, total: float | None = None, description: str | None = None) -> None:
        if total is not None:
            self.total = total


class CheckedProgress:
    """Remembers every bar and line; `unfilled` lists the bars whose total was not reached."""

    def __init__(self) -> None:
        self.bars: list[Bar] = []
        self.lines: list[str] = []

    @contextmanager
    def task(self, description: str, total: float | None = None) -> Iterator[Bar]:
        bar = Bar(description, total)
        self.bars.append(bar)
        yield bar

    def log(self, message: str) -> None:
        self.lines.append(message)

    def unfilled(self) -> list[str]:
        return [
            f"{b.description}: {b.done:g} of {b.total:g}"
            for b in self.bars
            if b.total is not None and abs(b.done - b.total) > 1e-9
        ]
