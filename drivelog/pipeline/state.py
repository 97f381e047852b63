"""Which pipeline stages are complete, and whether their inputs or configuration changed.

A stage is complete when ``OUT/.pipeline/<stage>.json`` exists (written atomically after the
stage's outputs) and records the same *fingerprint*: a hash of the stage's config, the
fingerprints of the stages it reads, and the drivelog version. A stage whose marker is missing,
stale, or whose recorded outputs are gone runs again; every later stage then runs too, because its
fingerprint includes this one's.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivelog import __version__
from drivelog.io.atomic import write_json_atomic

STATE_DIR = ".pipeline"


def fingerprint(
    stage: str, config: Any, upstream: list[str], inputs: list[str] | None = None
) -> str:
    """A stable hash of what determines a stage's outputs."""
    payload = {
        "stage": stage,
        "config": config,
        "upstream": upstream,
        "inputs": inputs or [],
        "drivelog_version": __version__,
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, slots=True)
class StageRecord:
    stage: str
    fingerprint: str
    outputs: tuple[str, ...]  # paths relative to the pipeline's output folder
    summary: dict[str, Any]


class PipelineState:
    """Reads and writes the stage markers under ``OUT/.pipeline/``."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.dir = self.out_dir / STATE_DIR

    def _marker(self, stage: str) -> Path:
        return self.dir / f"{stage}.json"

    def load(self, stage: str) -> StageRecord | None:
        path = self._marker(stage)
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text())
            return StageRecord(
                stage=data["stage"],
                fingerprint=data["fingerprint"],
                outputs=tuple(data["outputs"]),
                summary=dict(data.get("summary", {})),
            )
        except (ValueError, KeyError, TypeError):
            return None

    def is_complete(self, stage: str, fingerprint_: str) -> bool:
        record = self.load(stage)
        if record is None or record.fingerprint != fingerprint_:
            return False
        return all((self.out_dir / p).exists() for p in record.outputs)

    def mark_complete(self, record: StageRecord) -> None:
        write_json_atomic(
            self._marker(record.stage),
            {
                "stage": record.stage,
                "fingerprint": record.fingerprint,
                "outputs": list(record.outputs),
                "summary": record.summary,
            },
        )

    def invalidate(self, stage: str) -> None:
        self._marker(stage).unlink(missing_ok=True)

    def mark_started(self, stage: str, fingerprint_: str) -> None:
        """Note that ``stage`` began with this fingerprint (so an interrupted run can resume)."""
        write_json_atomic(self.dir / f"{stage}.started.json", {"fingerprint": fingerprint_})

    def started_with(self, stage: str) -> str | None:
        """The fingerprint ``stage`` last began with, or None."""
        path = self.dir / f"{stage}.started.json"
        try:
            return str(json.loads(path.read_text())["fingerprint"])
        except (OSError, ValueError, KeyError, TypeError):
            return None
