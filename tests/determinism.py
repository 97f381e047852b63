"""Two runs of a stage on the same inputs and seed write the same files, byte for byte.

`assert_same_outputs(a, b)` compares every file under two output folders (or two files) except
``timings.json`` (`drivelog.timings`: the wall-clock figures, the one file allowed to differ) and
names every file that differs or is missing on one side.
"""

from __future__ import annotations

from pathlib import Path

from drivelog.timings import TIMINGS_NAME


def output_files(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (or ``root`` itself) but ``timings.json``: path -> bytes."""
    root = Path(root)
    if root.is_file():
        return {root.name: root.read_bytes()}
    return {
        path.relative_to(root).as_posix(): path.read_bytes()
        for path in sorted(root.rglob("*"))
        if path.is_file() and path.name != TIMINGS_NAME
    }


def assert_same_outputs(a: Path, b: Path) -> dict[str, bytes]:
    """``a`` and ``b`` hold the same files with the same bytes (``timings.json`` aside); returns
    the files of ``a``."""
    first, second = output_files(a), output_files(b)
    assert first, f"{a}: no output files"
    only = sorted(set(first) ^ set(second))
    assert not only, f"files written by one run only: {only}"
    differ = sorted(name for name in first if first[name] != second[name])
    assert not differ, f"files that differ between two runs of the same inputs: {differ}"
    return first
