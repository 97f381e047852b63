"""Recordings -> canonical drive logs: the ingest stage's one entry point, `ingest_sources`.

Per source: detect the format, open its adapter, check every image (`drivelog.ingest.frames`),
synchronise (`drivelog.ingest.sync`), write one drive log per run (`drivelog.ingest.runs`), compare
what was read with what the source says it holds, then move the finished files into
``OUT_DIR/<course>/<run>.mcap`` and leave a receipt (``.<run>.ingest.json``) that lets a re-run skip
the source. Many sources run in a process pool; a source that fails is reported and the others go
on.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from drivelog import __version__
from drivelog.allocator import keep_freed_memory
from drivelog.contracts.drive_log import UNIT_CALIBRATION
from drivelog.errors import DrivelogError, IngestError
from drivelog.ingest.detect import detect_format, discover_sources
from drivelog.ingest.frames import FrameChecker
from drivelog.ingest.naming import default_ids, sanitise_id
from drivelog.ingest.runs import RunOutput, RunWriter
from drivelog.ingest.source import ControlSample, ImageSample
from drivelog.ingest.sources import open_source
from drivelog.ingest.sync import CORRUPT, LATE, NO_CONTROL, UNMATCHED, Synchroniser
from drivelog.io.atomic import write_json_atomic
from drivelog.progress import NULL_PROGRESS

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.contracts.drive_log import SteeringCalibration
    from drivelog.ingest.config import IngestConfig
    from drivelog.ingest.source import Source, SourceLayout
    from drivelog.progress import Progress, ProgressTask

RECEIPT_VERSION: Final = 1


@dataclass(frozen=True, slots=True)
class SourceFailure:
    """A source that could not be ingested; nothing was written for it."""

    source: Path
    message: str


@dataclass(frozen=True, slots=True)
class SourceOutcome:
    """What one source gave: its drive logs (one per run) and its warnings."""

    source: Path
    source_format: str
    outputs: tuple[RunOutput, ...]
    warnings: tuple[str, ...]
    skipped: bool = False


@dataclass(frozen=True, slots=True)
class IngestResult:
    """Everything `ingest_sources` did, in the order of the sources."""

    sources: tuple[SourceOutcome, ...]
    failures: tuple[SourceFailure, ...]

    @property
    def outputs(self) -> tuple[RunOutput, ...]:
        return tuple(o for s in self.sources for o in s.outputs)

    @property
    def warnings(self) -> tuple[str, ...]:
        """Every warning once, as one line naming its file (the source's own, then each drive
        log's; `RunOutput.warnings` holds both for that drive log)."""
        lines: list[str] = []
        for source in self.sources:
            lines.extend(f"{source.source}: {w}" for w in source.warnings)
            for output in source.outputs:
                lines.extend(
                    f"{output.path}: {w}" for w in output.warnings if w not in source.warnings
                )
        return tuple(lines)

    @property
    def exit_code(self) -> int:
        """0 all clean, 1 a source failed, 3 everything written but with warnings."""
        if self.failures:
            return 1
        return 3 if self.warnings else 0

    def raise_on_failure(self) -> None:
        """Raise an `IngestError` (one line) when any source failed."""
        if not self.failures:
            return
        first = self.failures[0]
        more = len(self.failures) - 1
        suffix = f" (and {more} more source{'s' if more > 1 else ''} failed)" if more else ""
        raise IngestError(f"{first.message}{suffix}")


def _ids(source: Path, config: IngestConfig) -> tuple[str, str]:
    course, run = default_ids(source)
    return (
        sanitise_id(config.course) if config.course else course,
        sanitise_id(config.run) if config.run else run,
    )


def _receipt_path(course_dir: Path, run_id: str) -> Path:
    return course_dir / f".{run_id}.ingest.json"


def _read_receipt(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("version") == RECEIPT_VERSION else None


def _finished(
    source: Path, course_dir: Path, run_id: str, config: IngestConfig
) -> SourceOutcome | None:
    """The earlier outcome when this source was ingested before with the same settings."""
    receipt = _read_receipt(_receipt_path(course_dir, run_id))
    if receipt is None:
        return None
    outputs = [
        RunOutput.from_dict({**o, "path": str(course_dir / o["path"])}, skipped=True)
        for o in receipt.get("outputs", [])
    ]
    if not outputs or not all(o.path.is_file() for o in outputs):
        return None
    if receipt.get("config") != config.to_dict():
        raise IngestError(
            f"{source}: already ingested into {outputs[0].path} with other settings; pass "
            "--overwrite to ingest it again"
        )
    return SourceOutcome(
        source=source,
        source_format=str(receipt.get("source_format", "")),
        outputs=tuple(outputs),
        warnings=tuple(receipt.get("warnings", [])),
        skipped=True,
    )


def _calibration(layout: SourceLayout, config: IngestConfig) -> tuple[SteeringCalibration, str]:
    if config.calibration is not None:
        return config.calibration, "config"
    if layout.calibration_from_source is not None:
        return layout.calibration_from_source, "recording"
    if layout.default_calibration is not None:
        return layout.default_calibration, "format default"
    return UNIT_CALIBRATION, "assumed"


def _explain_empty(
    path: Path, layout: SourceLayout, runs: RunWriter, counts: dict[str, int]
) -> str:
    images = {role: counts.get(role, 0) for role in layout.cameras}
    losses = runs.loss_totals
    declared = layout.declared_counts
    if not any(images.values()):
        said = ", ".join(f"{role} {n}" for role, n in declared.items() if n)
        note = f" although the source declares {said}" if said else ""
        streams = ", ".join(f"{r}={layout.streams.get(r, '?')}" for r in layout.cameras)
        return f"{path}: read no images from {streams}{note}; nothing was written"
    corrupt = sum(n for (kind, _c), n in losses.items() if kind == CORRUPT)
    if corrupt and corrupt >= sum(images.values()):
        return f"{path}: all {corrupt} images were corrupt or missing; nothing was written"
    if losses.get((NO_CONTROL, -1)):
        return (
            f"{path}: every frame came before the first {layout.streams.get('steering')} sample "
            "(zero-order hold needs a control sample at or before each frame); nothing was written"
        )
    unmatched = {layout.cameras[c]: n for (k, c), n in losses.items() if k in (UNMATCHED, LATE)}
    return (
        f"{path}: no image of {layout.cameras[0]} had a partner in every other camera within "
        f"the stereo tolerance (unmatched: {unmatched}); check the cameras' clocks or raise "
        "--stereo-tolerance-ms; nothing was written"
    )


def _require_frames(
    staged: Sequence[Any],
    path: Path,
    layout: SourceLayout,
    runs: RunWriter,
    counts: dict[str, int],
) -> None:
    """Never an empty drive log without telling: no frame at all is an error saying why."""
    if not staged:
        raise IngestError(_explain_empty(path, layout, runs, counts))


def _read(
    source: Source,
    runs: RunWriter,
    sync: Synchroniser,
    checker: FrameChecker,
    bar: ProgressTask,
) -> None:
    add_image = sync.add_image
    add_control = sync.add_control
    drain = sync.drain
    ok = checker.ok
    for sample in source.samples():
        if isinstance(sample, ImageSample):
            if ok(sample):
                add_image(sample.camera, sample.time_ns, sample)
            else:
                sync.add_loss(sample.time_ns, CORRUPT, sample.camera)
        elif isinstance(sample, ControlSample):
            add_control(sample.time_ns, sample.steering, sample.throttle)
        else:
            checker.fail(sample.reason)
            sync.add_loss(sample.time_ns, CORRUPT, sample.camera)
        events = drain()
        if events:
            runs.tolerance_ns = sync.tolerance_ns
            runs.period_ns = sync.period_ns
            runs.image_size = runs.image_size or checker.size
            bar.advance(runs.consume(events))
    events = sync.finish()
    runs.tolerance_ns = sync.tolerance_ns
    runs.image_size = runs.image_size or checker.size
    bar.advance(runs.consume(events))


def _source_warnings(
    source: Source, checker: FrameChecker, sync: Synchroniser, calibration_note: str
) -> list[str]:
    layout = source.layout
    warnings = list(source.report.warnings)
    for role, declared in layout.declared_counts.items():
        read = source.report.counts.get(role, 0)
        if read != declared and not source.report.recovered:
            stream = layout.streams.get(role, role)
            warnings.append(
                f"{stream} ({role}) should hold {declared} messages by the source's own count, "
                f"{read} were read"
            )
    if checker.reasons:
        detail = ", ".join(f"{n} {reason}" for reason, n in sorted(checker.reasons.items()))
        warnings.append(f"images skipped: {detail}")
    if calibration_note == "assumed":
        warnings.append(
            f"no steering calibration given for this {layout.format} recording; assumed raw "
            "-1 (full left), 0, +1 (full right); pass --calibration LEFT,CENTER,RIGHT"
        )
    if not layout.has_throttle:
        warnings.append("no throttle stream found; throttle written as 0 (map one with --throttle)")
    if sync.late_controls:
        warnings.append(
            f"{sync.late_controls} control samples arrived more than the reorder window out of "
            "time order; raise --reorder-window"
        )
    return warnings


def ingest_source(
    source: Path,
    out_dir: Path,
    config: IngestConfig,
    *,
    overwrite: bool = False,
    progress: Progress = NULL_PROGRESS,
) -> SourceOutcome:
    """Ingest one recording into ``out_dir/<course>/``; raises `IngestError` on bad input."""
    source = Path(source)
    fmt = detect_format(source) if config.format == "auto" else config.format
    course_id, run_id = _ids(source, config)
    course_dir = Path(out_dir) / course_id
    if not overwrite:
        earlier = _finished(source, course_dir, run_id, config)
        if earlier is not None:
            return earlier
        plain = course_dir / f"{run_id}.mcap"
        if plain.exists():
            raise IngestError(
                f"{source}: {plain} exists and was not written by this ingest; pass --overwrite "
                "to replace it"
            )
    created = [d for d in (course_dir, Path(out_dir)) if not d.exists()]
    with open_source(source, fmt, config) as opened:
        layout = opened.layout
        calibration, calibration_note = _calibration(layout, config)
        sync = Synchroniser(
            len(layout.cameras),
            period_ns=config.period_ns,
            tolerance_ns=config.tolerance_ns,
            reorder_ns=round(config.reorder_window_s * 1e9),
            throttle_required=layout.has_throttle,
        )
        checker = FrameChecker(config.jpeg_check)
        staging = course_dir / f".{run_id}.staging-{os.getpid()}"
        extra = {
            "ingest_config": config.to_dict(),
            "ingest_streams": dict(layout.streams),
            "ingest_calibration": calibration_note,
            "ingest_version": __version__,
        }
        runs = RunWriter(
            staging=staging,
            course_id=course_id,
            run_id=run_id,
            layout=layout,
            calibration=calibration,
            config=config,
            source=source,
            image_size=None,
            extra=extra,
        )
        try:
            with progress.task(f"ingest {source.name}", total=layout.frames_hint) as bar:
                _read(opened, runs, sync, checker, bar)
                staged = runs.finish(tolerance_ns=sync.tolerance_ns, period_ns=sync.period_ns)
                # the total was the source's own count: frames lost to sync or bad images end
                # the bar short of it, so it closes at the frames written
                bar.update(total=sum(part.frames for part in staged))
            _require_frames(staged, source, layout, runs, opened.report.counts)
            warnings = _source_warnings(opened, checker, sync, calibration_note)
            outputs = _publish(source, fmt, course_dir, run_id, staged, overwrite=overwrite)
        except BaseException:
            runs.abort()
            for folder in created:  # leave no trace of a failed source
                with contextlib.suppress(OSError):
                    folder.rmdir()
            raise
        shutil.rmtree(staging, ignore_errors=True)
    outputs = [dataclasses.replace(o, warnings=(*warnings, *o.warnings)) for o in outputs]
    outcome = SourceOutcome(source, fmt, tuple(outputs), tuple(warnings))
    _write_receipt(course_dir, run_id, outcome, config)
    return outcome


def _publish(
    source: Path,
    fmt: str,
    course_dir: Path,
    run_id: str,
    staged: Sequence[Any],
    *,
    overwrite: bool,
) -> list[RunOutput]:
    """Move staged parts to their final names; drop parts of an earlier ingest they replace."""
    finals = [course_dir / f"{part.run_id}.mcap" for part in staged]
    receipt = _read_receipt(_receipt_path(course_dir, run_id)) or {}
    earlier = {course_dir / o["path"] for o in receipt.get("outputs", []) if "path" in o}
    if not overwrite:
        clash = [f for f in finals if f.exists() and f not in earlier]
        if clash:
            raise IngestError(
                f"{source}: {clash[0]} exists and was not written by this ingest; pass "
                "--overwrite to replace it"
            )
    outputs: list[RunOutput] = []
    for part, final in zip(staged, finals, strict=True):  # (source warnings are added after)
        part.staged.replace(final)
        outputs.append(
            RunOutput(
                path=final,
                source=source,
                source_format=fmt,
                course_id=course_dir.name,
                run_id=part.run_id,
                frames=part.frames,
                duration_s=part.duration_s,
                fps=part.fps,
                sync=part.sync,
                warnings=part.warnings,
            )
        )
    for stale in earlier - set(finals):
        stale.unlink(missing_ok=True)
    return outputs


def _write_receipt(
    course_dir: Path, run_id: str, outcome: SourceOutcome, config: IngestConfig
) -> None:
    write_json_atomic(
        _receipt_path(course_dir, run_id),
        {
            "version": RECEIPT_VERSION,
            "source": str(outcome.source),
            "source_format": outcome.source_format,
            "config": config.to_dict(),
            "outputs": [_receipt_output(o, course_dir) for o in outcome.outputs],
            "warnings": list(outcome.warnings),
        },
    )


def _receipt_output(output: RunOutput, course_dir: Path) -> dict[str, Any]:
    """An output as the receipt keeps it: its path relative to the course folder (so two ingests
    into two folders write the same receipt, and a moved folder still finds its drive logs)."""
    data = output.to_dict()
    if output.path.parent == course_dir:
        data["path"] = output.path.name
    return data


def _job(source: Path, out_dir: Path, config: IngestConfig, overwrite: bool) -> Any:
    """One source in a worker process: its outcome, or its failure (never a traceback for bad
    input)."""
    keep_freed_memory()
    try:
        return ingest_source(source, out_dir, config, overwrite=overwrite)
    except DrivelogError as err:
        return SourceFailure(source, " ".join(str(err).split()))


def ingest_sources(
    sources: Sequence[Path],
    out_dir: Path,
    config: IngestConfig,
    *,
    jobs: int = 1,
    progress: Progress = NULL_PROGRESS,
    overwrite: bool = False,
) -> IngestResult:
    """Ingest recordings into ``out_dir`` (one drive log per run); see the module doc.

    ``sources`` may name recordings or folders of recordings. A source that fails is listed in
    `IngestResult.failures` and the others go on; call `IngestResult.raise_on_failure` to make any
    failure an error. ``jobs`` > 1 ingests that many sources at once in worker processes. The
    process asks glibc to keep freed memory (`drivelog.allocator`).
    """
    paths: list[Path] = []
    unusable: dict[int, SourceFailure] = {}
    for given in sources:  # a path that is no recording fails alone; the others go on
        try:
            paths.extend(discover_sources([Path(given)]))
        except IngestError as err:
            unusable[len(paths)] = SourceFailure(Path(given), " ".join(str(err).split()))
            paths.append(Path(given))
            progress.log(f"error: {unusable[len(paths) - 1].message}")
    keep_freed_memory()
    if config.run and len(paths) > 1:
        raise IngestError(
            f"--run names one run, but {len(paths)} sources were given; leave --run out (each "
            "source is named after itself) or ingest them one at a time"
        )
    results: dict[int, Any] = dict(unusable)
    todo = [k for k in range(len(paths)) if k not in unusable]
    if jobs <= 1 or len(todo) <= 1:
        for k in todo:
            path = paths[k]
            try:
                results[k] = ingest_source(
                    path, out_dir, config, overwrite=overwrite, progress=progress
                )
            except DrivelogError as err:
                results[k] = SourceFailure(path, " ".join(str(err).split()))
                progress.log(f"error: {results[k].message}")
    else:
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with (
            progress.task("ingest sources", total=len(todo)) as bar,
            ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=context) as pool,
        ):
            futures = {
                pool.submit(_job, paths[k], Path(out_dir), config, overwrite): k for k in todo
            }
            for future in as_completed(futures):
                k = futures[future]
                results[k] = future.result()
                item = results[k]
                if isinstance(item, SourceFailure):
                    progress.log(f"error: {item.message}")
                else:
                    frames = sum(o.frames for o in item.outputs)
                    progress.log(f"{paths[k]}: {frames} frames")
                bar.advance()
    ordered = [results[k] for k in range(len(paths))]
    return IngestResult(
        sources=tuple(r for r in ordered if isinstance(r, SourceOutcome)),
        failures=tuple(r for r in ordered if isinstance(r, SourceFailure)),
    )
