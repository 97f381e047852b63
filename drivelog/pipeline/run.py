"""Run the pipeline stage by stage, skipping the stages that are complete and unchanged."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from drivelog.errors import PipelineError
from drivelog.pipeline.config import STAGES
from drivelog.pipeline.stages import STAGE_FUNCTIONS, StageContext, source_inputs
from drivelog.pipeline.state import PipelineState, StageRecord, fingerprint
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from pathlib import Path

    from drivelog.pipeline.config import PipelineConfig


@dataclass(frozen=True)
class StageOutcome:
    stage: str
    ran: bool  # False: complete and unchanged, skipped
    seconds: float
    outputs: tuple[str, ...]


@dataclass(frozen=True)
class PipelineResult:
    out_dir: Path
    stages: tuple[StageOutcome, ...]
    records: dict[str, dict[str, Any]]
    warnings: tuple[str, ...]

    @property
    def report(self) -> Path:
        from drivelog.pipeline.report import REPORT_HTML

        return self.out_dir / REPORT_HTML


def run_pipeline(
    config: PipelineConfig,
    *,
    from_stage: str | None = None,
    progress: Progress = NULL_PROGRESS,
) -> PipelineResult:
    """Run every stage in order (`STAGES`).

    A stage is skipped when its marker says it completed with the same fingerprint (its config,
    the fingerprints of the stages before it, and for ingest the source files' names, sizes and
    modification times) and its outputs still exist. ``from_stage`` forces that stage and every
    later one. An interrupted stage left no completion marker, so the next run does it again:
    training resumes from its last checkpoint (which reproduces the uninterrupted weights), the
    other stages start over (they are deterministic, so the result is the same).
    """
    if from_stage is not None and from_stage not in STAGES:
        raise PipelineError(f"unknown stage {from_stage!r}; stages are {', '.join(STAGES)}")
    config.out_dir.mkdir(parents=True, exist_ok=True)
    state = PipelineState(config.out_dir)
    ctx = StageContext(config=config, progress=progress)
    upstream: list[str] = []
    forced = False
    outcomes = []
    for stage in STAGES:
        inputs = source_inputs(config) if stage == "drives" else []
        print_ = fingerprint(stage, config.stage_config(stage), upstream, inputs)
        forced = forced or stage == from_stage
        started = time.perf_counter()
        record = state.load(stage)
        if not forced and record is not None and state.is_complete(stage, print_):
            ctx.records[stage] = record.summary
            progress.log(f"[{stage}] complete and unchanged: skipped")
            outcomes.append(StageOutcome(stage, False, 0.0, record.outputs))
        else:
            state.invalidate(stage)
            ctx.resume = not forced and state.started_with(stage) == print_
            state.mark_started(stage, print_)
            progress.log(f"[{stage}] {'resuming' if ctx.resume else 'running'}")
            outputs, summary = STAGE_FUNCTIONS[stage](ctx)
            ctx.records[stage] = summary
            state.mark_complete(StageRecord(stage, print_, tuple(outputs), summary))
            seconds = time.perf_counter() - started
            progress.log(f"[{stage}] done in {seconds:.1f} s")
            outcomes.append(StageOutcome(stage, True, seconds, tuple(outputs)))
        upstream.append(print_)
    return PipelineResult(
        out_dir=config.out_dir,
        stages=tuple(outcomes),
        records=ctx.records,
        warnings=tuple(ctx.warnings),
    )
