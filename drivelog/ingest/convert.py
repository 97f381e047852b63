"""Recordings -> canonical drive logs: the ingest stage's one entry point, `ingest_sources`.

Per source: detect the format, open its adapter, check every image (`drivelog.ingest.frames`),
synchronise (`drivelog.ingest.sync`), write one drive log per run (`drivelog.ingest.runs`), compare
what was read with what the source says it holds, then move the finished files into
``OUT_DIR/<course>/<run>.mcap`` and leave a receipt (``.<run>.ingest.json``) that lets a re-run skip
the source. Many sources run in a process pool; a source that fails is reported and the others go
on.

No two recordings share a drive log: sources of one call that map to one course/run id all fail,
each naming the others (`_collisions`); a recording whose id another one was ingested under is
refused, naming it. A re-run skips a source whose receipt matches its fingerprint, ingests a
changed one again (and says so), and recovers from an ingest killed at any point
(`drivelog.ingest.receipts`, `drivelog.ingest.locking`).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelog import __version__
from drivelog.allocator import keep_freed_memory
from drivelog.contracts.drive_log import UNIT_CALIBRATION
from drivelog.errors import DrivelogError, IngestError
from drivelog.ingest.frames import FrameChecker
from drivelog.ingest.locking import (
    LOCK_SUFFIX,
    PUBLISH_LOCK,
    STAGING_MARK,
    hold_lock,
    remove_leftovers,
)
from drivelog.ingest.naming import default_ids, source_ids
from drivelog.ingest.receipts import (
    Fingerprint,
    FingerprintBeside,
    claimant,
    fingerprint_source,
    read_receipt,
    receipt_path,
    write_complete,
    write_pending,
)
from drivelog.ingest.runs import RunOutput, RunWriter, StagedRun
from drivelog.ingest.source import ControlSample, ImageSample
from drivelog.ingest.sources import open_source
from drivelog.ingest.sync import CORRUPT, LATE, NO_CONTROL, UNMATCHED, Synchroniser
from drivelog.io.detect import detect_format, discover_sources
from drivelog.io.paths import remove_tree
from drivelog.progress import NULL_PROGRESS

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.contracts.drive_log import SteeringCalibration
    from drivelog.ingest.config import IngestConfig
    from drivelog.ingest.source import Source, SourceLayout
    from drivelog.progress import Progress, ProgressTask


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
    return source_ids(source, course=config.course, run=config.run)


@dataclass(frozen=True, slots=True)
class _Plan:
    """What to do with a source whose receipt was read: skip it (``earlier``) or ingest it,
    free to replace the drive logs in ``claims``; ``note`` says why it is ingested again.
    ``fingerprint`` None: not needed to decide, so hashed while the source is read."""

    fingerprint: Fingerprint | None
    earlier: SourceOutcome | None = None
    claims: tuple[str, ...] = ()
    note: str = ""
    overwrite: bool = False
    log: str = ""  # a line for the user that is no warning


def _taken(source: Path, drive_log: Path, other: str, *, replaceable: bool) -> IngestError:
    """Another recording's drive log stands where this source's would go."""
    fix = ", or pass --overwrite to replace the other" if replaceable else ""
    return IngestError(
        f"{source}: {drive_log} was ingested from another recording, {other}; give this one "
        f"its own id (--run NAME, or --course NAME){fix}"
    )


def _plan(source: Path, course_dir: Path, run_id: str, config: IngestConfig) -> _Plan:
    """Skip a source ingested before from the same recording with the same settings; ingest
    it again when it changed or a kill cut its publishing short; refuse another recording's id
    or other settings (see `drivelog.ingest.receipts`)."""
    receipt = read_receipt(receipt_path(course_dir, run_id))
    if receipt is None:
        plain = course_dir / f"{run_id}.mcap"
        if plain.exists():
            owner = claimant(course_dir, plain.name, own_run=run_id)
            if owner is not None:  # a part of a split source: --overwrite would not help
                raise _taken(source, plain, owner.source, replaceable=False)
            raise IngestError(
                f"{source}: {plain} exists and was not written by this ingest; pass --overwrite "
                "to replace it"
            )
        return _Plan(None)
    known = receipt.fingerprint
    # the same path needs no hash to tell it is the same source; another path does (a copy?)
    fingerprint = (
        None
        if known is None or known.path == str(source.resolve())
        else (fingerprint_source(source))
    )
    if not receipt.same_source(source, fingerprint):
        raise _taken(source, course_dir / f"{run_id}.mcap", receipt.source, replaceable=True)
    claims = receipt.claims
    outputs = [
        RunOutput.from_dict({**o, "path": str(course_dir / o["path"])}, skipped=True)
        for o in receipt.outputs
    ]
    if not receipt.complete or not outputs or not all(o.path.is_file() for o in outputs):
        what = "was cut short" if not receipt.complete else "lost a drive log since"
        return _Plan(
            fingerprint, claims=claims, log=f"{source}: its earlier ingest {what}; ingesting again"
        )
    if receipt.config != config.to_dict():
        raise IngestError(
            f"{source}: already ingested into {outputs[0].path} with other settings; pass "
            "--overwrite to ingest it again"
        )
    if known is not None:  # (a receipt of drivelog before fingerprints cannot tell)
        if fingerprint is None:  # unchanged unless its size, time or hash say otherwise
            fingerprint = fingerprint_source(source, earlier=known)
        if fingerprint.changed_since(known):
            return _changed(fingerprint, known, claims, outputs)
    earlier = SourceOutcome(
        source=source,
        source_format=receipt.source_format,
        outputs=tuple(outputs),
        warnings=receipt.warnings,
        skipped=True,
    )
    return _Plan(fingerprint, earlier=earlier)


def _changed(
    fingerprint: Fingerprint,
    known: Fingerprint,
    claims: tuple[str, ...],
    outputs: Sequence[RunOutput],
) -> _Plan:
    change = fingerprint.describe_change(known)
    names = ", ".join(o.path.name for o in outputs)
    return _Plan(
        fingerprint,
        claims=claims,
        note=(
            f"changed since it was ingested ({change}); ingested again, replacing {names} "
            "(labels and pairs made from the old drive logs are out of date)"
        ),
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
    """Ingest one recording into ``out_dir/<course>/``; raises `IngestError` on bad input.

    Holds the run's lock throughout (a second ingest of the same run waits, then finds it
    done) and first removes what killed ingests left in the course folder."""
    source = Path(source)
    fmt = detect_format(source) if config.format == "auto" else config.format
    course_id, run_id = _ids(source, config)
    course_dir = Path(out_dir) / course_id
    created = [d for d in (course_dir, Path(out_dir)) if not d.exists()]
    try:
        with hold_lock(course_dir / f".{run_id}{LOCK_SUFFIX}", on_wait=progress.log):
            remove_leftovers(course_dir, own_run=run_id, on_remove=progress.log)
            if overwrite:
                receipt = read_receipt(receipt_path(course_dir, run_id))
                plan = _Plan(
                    None,
                    claims=receipt.claims if receipt is not None else (),
                    overwrite=True,
                )
            else:
                plan = _plan(source, course_dir, run_id, config)
            if plan.earlier is not None:
                return plan.earlier
            if plan.log:
                progress.log(plan.log)
            return _ingest(
                source,
                fmt=fmt,
                course_dir=course_dir,
                run_id=run_id,
                config=config,
                plan=plan,
                progress=progress,
            )
    except BaseException:
        for folder in created:  # leave no trace of a failed source
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


def _ingest(
    source: Path,
    *,
    fmt: str,
    course_dir: Path,
    run_id: str,
    config: IngestConfig,
    plan: _Plan,
    progress: Progress,
) -> SourceOutcome:
    with (
        FingerprintBeside(source, plan.fingerprint) as fingerprint,
        open_source(source, fmt, config) as opened,
    ):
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
        staging = course_dir / f".{run_id}{STAGING_MARK}{os.getpid()}"
        extra = {
            "ingest_config": config.to_dict(),
            "ingest_streams": dict(layout.streams),
            "ingest_calibration": calibration_note,
            "ingest_version": __version__,
        }
        runs = RunWriter(
            staging=staging,
            course_id=course_dir.name,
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
            with hold_lock(course_dir / PUBLISH_LOCK, on_wait=progress.log):
                outputs = _publish(
                    source,
                    fingerprint=fingerprint.result(),
                    fmt=fmt,
                    course_dir=course_dir,
                    run_id=run_id,
                    staged=staged,
                    config=config,
                    plan=plan,
                    warnings=warnings,
                )
        except BaseException:
            runs.abort()
            raise
        remove_tree(staging, root=course_dir)
    notes = [plan.note] if plan.note else []  # said now, not kept in the receipt
    return SourceOutcome(source, fmt, tuple(outputs), (*notes, *warnings))


def _publish(
    source: Path,
    *,
    fingerprint: Fingerprint,
    fmt: str,
    course_dir: Path,
    run_id: str,
    staged: Sequence[StagedRun],
    config: IngestConfig,
    plan: _Plan,
    warnings: Sequence[str],
) -> list[RunOutput]:
    """Move staged parts to their final names, drop parts of an earlier ingest they replace,
    with a pending and then a complete receipt around it (`drivelog.ingest.receipts`); run
    under the course folder's publish lock."""
    finals = [course_dir / f"{part.run_id}.mcap" for part in staged]
    mine = set(plan.claims)
    for final in finals:
        owner = claimant(course_dir, final.name, own_run=run_id)
        if owner is not None:
            raise _taken(source, final, owner.source, replaceable=False)
        if final.exists() and final.name not in mine and not plan.overwrite:
            raise IngestError(
                f"{source}: {final} exists and was not written by this ingest; pass "
                "--overwrite to replace it"
            )
    receipt = receipt_path(course_dir, run_id)
    settings = config.to_dict()
    write_pending(
        receipt,
        source=source,
        source_format=fmt,
        fingerprint=fingerprint,
        config=settings,
        claims=[*mine, *(f.name for f in finals)],
    )
    outputs: list[RunOutput] = []
    for part, final in zip(staged, finals, strict=True):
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
                warnings=(*warnings, *part.warnings),
            )
        )
    for stale in sorted(mine - {f.name for f in finals}):
        (course_dir / stale).unlink(missing_ok=True)
    write_complete(
        receipt,
        source=source,
        source_format=fmt,
        fingerprint=fingerprint,
        config=settings,
        outputs=outputs,
        warnings=warnings,
    )
    return outputs


def _collisions(
    paths: Sequence[Path], config: IngestConfig, *, skip: set[int]
) -> dict[int, SourceFailure]:
    """A failure for every source that maps to the course/run id of another one (ids compared
    without case, as a case-insensitive disk would), naming the others and what to do."""
    groups: dict[tuple[str, str], list[int]] = {}
    failures: dict[int, SourceFailure] = {}
    for k, path in enumerate(paths):
        if k in skip:
            continue
        try:
            course, run = _ids(path, config)
        except DrivelogError as err:
            failures[k] = SourceFailure(path, " ".join(str(err).split()))
            continue
        groups.setdefault((course.casefold(), run.casefold()), []).append(k)
    for members in groups.values():
        if len({paths[k].resolve() for k in members}) < 2:  # one recording named twice
            continue
        course, run = _ids(paths[members[0]], config)
        defaults = {default_ids(paths[k])[0] for k in members}
        if config.course and len(defaults) == len(members):
            fix = (
                "leave out --course (each keeps its folder's name: "
                f"{', '.join(sorted(defaults))}), or ingest them one at a time with --run NAME"
            )
        else:
            fix = "rename one, or ingest them one at a time with --run NAME"
        for k in members:
            others = ", ".join(str(paths[j]) for j in members if j != k)
            which = "neither" if len(members) == 2 else "none of them"
            failures[k] = SourceFailure(
                paths[k],
                f"{paths[k]}: would be written to the same drive log {Path(course) / run}.mcap "
                f"as {others}, so {which} was ingested; {fix}",
            )
    return failures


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
    failure an error. ``jobs`` > 1 ingests that many sources at once in worker processes, which
    ask glibc to keep freed memory (`drivelog.allocator`); this process's allocator is left as it
    is (`drivelog ingest` sets it, see docs/performance.md).
    """
    paths: list[Path] = []
    unusable: dict[int, SourceFailure] = {}
    for given in sources:  # a path that is no recording fails alone; the others go on
        notes: list[str] = []
        try:
            paths.extend(discover_sources([Path(given)], notes=notes))
        except IngestError as err:
            unusable[len(paths)] = SourceFailure(Path(given), " ".join(str(err).split()))
            paths.append(Path(given))
            progress.log(f"error: {unusable[len(paths) - 1].message}")
        for note in notes:
            progress.log(f"note: {note}")
    if config.run and len(paths) > 1:
        raise IngestError(
            f"--run names one run, but {len(paths)} sources were given; leave --run out (each "
            "source is named after itself) or ingest them one at a time"
        )
    for k, failure in _collisions(paths, config, skip=set(unusable)).items():
        unusable[k] = failure
        progress.log(f"error: {failure.message}")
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
        from drivelog.process_pool import run_pool

        with progress.task("ingest sources", total=len(todo)) as bar:

            def taken(i: int, item: Any) -> None:
                results[todo[i]] = item
                if isinstance(item, SourceFailure):
                    progress.log(f"error: {item.message}")
                else:
                    frames = sum(o.frames for o in item.outputs)
                    progress.log(f"{paths[todo[i]]}: {frames} frames")
                bar.advance()

            calls = [(paths[k], Path(out_dir), config, overwrite) for k in todo]
            run_pool(_job, calls, jobs=min(jobs, len(todo)), on_result=taken)
    ordered = [results[k] for k in range(len(paths))]
    return IngestResult(
        sources=tuple(r for r in ordered if isinstance(r, SourceOutcome)),
        failures=tuple(r for r in ordered if isinstance(r, SourceFailure)),
    )
