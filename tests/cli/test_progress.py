"""The CLI's rich progress: each bar is drawn once, log lines are never wrapped."""

from __future__ import annotations

import io

from rich.console import Console

from cli.progress import RichProgress


def _progress() -> tuple[RichProgress, io.StringIO]:
    out = io.StringIO()
    return RichProgress(console=Console(file=out, width=40, force_terminal=False)), out


def test_a_finished_top_level_task_is_not_drawn_again_by_the_next() -> None:
    # one RichProgress serves a whole command (every source of an ingest, every pipeline
    # stage): the tasks of an earlier one were drawn again under each later one
    progress, out = _progress()
    for name in ("first-source", "second-source", "third-source"):
        with progress.task(name, total=2) as bar:
            with progress.task(f"{name}-inner", total=1) as inner:
                inner.advance()
            bar.advance(2)
    text = out.getvalue()
    for name in ("first-source", "second-source", "third-source"):
        assert text.count(f"{name}-inner") == 1, text
        assert text.count(f"{name} ") + text.count(f"{name}\n") == 1, text


def test_log_lines_are_one_line_each() -> None:
    progress, out = _progress()
    message = "error: " + "a-long-path/" * 10 + "run.mcap: not a readable MCAP file"
    progress.log(message)
    assert out.getvalue() == message + "\n"


def test_quiet_draws_and_logs_nothing() -> None:
    out = io.StringIO()
    progress = RichProgress(quiet=True, console=Console(file=out, force_terminal=False))
    with progress.task("work", total=1) as bar:
        bar.advance()
    progress.log("a line")
    assert out.getvalue() == ""


def test_a_bar_of_unknown_length_ends_as_what_it_counted() -> None:
    out = io.StringIO()
    progress = RichProgress(console=Console(file=out, width=80, force_terminal=False))
    with progress.task("write", total=None) as bar:
        bar.advance(7)
    text = out.getvalue()
    assert "7/7" in text, text
    assert "/?" not in text, text
