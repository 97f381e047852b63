"""Wall-clock figures of a run: the one file of an output folder that differs between runs.

The same inputs and seed give the same outputs, byte for byte. Seconds and throughputs cannot, so
they never go into checkpoints, metrics logs, results tables or MCAP metadata: a command prints
them, and writes them into ``timings.json`` beside its outputs (`write_timings`), the only file of
the folder that two runs of the same command write differently. Nothing reads it back to decide
anything; `read_timings` only lets a resumed run keep the figures of its earlier invocations.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Final

from drivelog.io.atomic import write_json_atomic

TIMINGS_NAME: Final = "timings.json"
TIMINGS_NOTE: Final = (
    "wall-clock figures of the run (seconds, throughput): the one file of this folder that "
    "differs between two runs of the same inputs and seed"
)


def write_timings(out_dir: Path, figures: dict[str, Any]) -> Path:
    """Write ``out_dir/timings.json`` (atomically): ``figures`` and a note saying what it is."""
    path = Path(out_dir) / TIMINGS_NAME
    write_json_atomic(path, {"note": TIMINGS_NOTE, **figures})
    return path


def read_timings(out_dir: Path) -> dict[str, Any]:
    """The figures of an earlier `write_timings` in ``out_dir``; ``{}`` when there are none or
    the file is unreadable (they only inform, so a lost sidecar costs nothing but figures)."""
    path = Path(out_dir) / TIMINGS_NAME
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
