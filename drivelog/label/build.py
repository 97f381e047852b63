"""`label_drives`: drive logs in, a labelled dataset out (the I/O edge of the label stage).

For every run: read its steering, apply the per-run rule (`split_run_report`). For every course:
check that its runs agree on the sequence of directions (docs/spec.md §2), optionally repair the
ones that do not (``align``) and refine the section ends against each other's images
(``refine_ends``). Then write the dataset (`drivelog.contracts.dataset`) atomically: the whole
folder appears only when complete, and an existing dataset at ``out_dir`` is replaced only then.

Every run has a row in ``meta/drives.parquet`` with its status and reason. Runs that could be
labelled (``ok`` and ``inconsistent``) have their sections and frames in the tables, so plots can
show them; pairing reads only the ``ok`` ones. ``meta/info.json`` adds to the contract's keys:
``label`` (the global `LabelConfig`), ``course_label`` (every course's `LabelConfig`: the
global one with the course's ``--course-rule``; read it with
`drivelog.label.config.course_label_config`), ``drives`` (path, sha256, status), ``courses``
(sequence, whether its runs have a majority, runs, ok and excluded runs with reasons, full lock,
typical throttle, refine summary), ``option_changes``, ``repairs``, ``end_shifts``,
``warnings`` and ``summary`` (counts).

A course's expected sequence is the one more than half of its usable runs give (docs/spec.md §2),
or the one the user gives (``course_sequences``, `LabelConfig.sequence`).
When none does (a tie, or every run its own), no run of the course is ok: each is ``inconsistent``
with the reason, and the warning says what to try.
"""

from __future__ import annotations

import dataclasses
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.config_dict import enum_choice
from drivelog.contracts.dataset import DATASET_FORMAT, INFO_PATH, Direction, Role, RunStatus
from drivelog.contracts.overrides import OVERRIDES_PATH
from drivelog.contracts.sections import Section, labels_from_sections, sections_from_labels
from drivelog.errors import LabelError
from drivelog.io.atomic import atomic_path, sha256_file
from drivelog.label.calibration import MIN_FULL_LOCK_NORM, full_lock_norm
from drivelog.label.config import Calibration, LabelConfig, Rule
from drivelog.label.consistency import (
    Majority,
    Repair,
    align_sections,
    edit_distance,
    format_sequence,
    majority_sequence,
    parse_sequence,
    sequence_of,
)
from drivelog.label.end_check import EndElsewhere
from drivelog.label.heading import typical_throttle, window_frames
from drivelog.label.overrides import (
    AppliedOverrides,
    OverridesFile,
    apply_overrides,
    read_overrides,
)
from drivelog.label.refine import EndClip, EndShift, clip_range, refine_boundary
from drivelog.label.run_sections import split_run_report
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    import pandas as pd

    from drivelog.contracts.drive_log import DriveLogMeta

LABELS_SUFFIX = ".labels.mcap"


def labels_path(drive_log: Path) -> Path:
    """Where ``--foxglove`` writes a run's labels: ``RUN.labels.mcap`` beside ``RUN.mcap``."""
    return drive_log.with_name(drive_log.name.removesuffix(".mcap") + LABELS_SUFFIX)


def _write_layouts(runs: Sequence[Any]) -> list[Path]:
    """``foxglove-layout.json`` in each folder of ``runs`` (its cameras: the folder's runs')."""
    from drivelog.label.foxglove_layout import LAYOUT_NAME, write_foxglove_layout

    folders: dict[Path, list[str]] = {}
    for run in runs:
        cameras = folders.setdefault(run.path.parent, [])
        cameras += [c for c in run.meta.cameras if c not in cameras]
    return [write_foxglove_layout(f / LAYOUT_NAME, cameras) for f, cameras in folders.items()]


def find_drive_logs(paths: Sequence[Path]) -> list[Path]:
    """Files as given; folders expand to the ``*.mcap`` under them (sorted, recursive).

    Skipped in folders: label MCAPs written by ``--foxglove`` (``*.labels.mcap``), hidden
    files and folders, and partial files.
    """
    found: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            for candidate in sorted(path.rglob("*.mcap")):
                parts = candidate.relative_to(path).parts
                if any(p.startswith(".") for p in parts) or candidate.name.endswith(LABELS_SUFFIX):
                    continue
                found.append(candidate)
        elif path.is_file():
            found.append(path)
        else:
            raise LabelError(f"{path}: no such drive log file or folder")
    unique = list(dict.fromkeys(p.resolve() for p in found))
    if not unique:
        raise LabelError(
            f"no drive logs (*.mcap) in {', '.join(map(str, paths)) or 'the arguments'}; "
            "record some with `drivelog simulate` or convert recordings with `drivelog ingest`"
        )
    return unique


@dataclass(frozen=True, slots=True)
class RunLabel:
    """What labelling did to one run."""

    course_id: str
    run_id: str
    path: Path
    status: RunStatus
    reason: str
    sequence: tuple[Direction, ...]
    n_frames: int
    max_abs_norm: float  # how far the thresholded steering got (|steering_norm|)
    peak_reached: bool

    @property
    def n_sections(self) -> int:
        return len(self.sequence)


@dataclass(frozen=True, slots=True)
class Inconsistency:
    """A run whose sequence of directions disagrees with its course's."""

    course_id: str
    run_id: str
    expected: tuple[Direction, ...]
    found: tuple[Direction, ...]

    @property
    def edit_distance(self) -> int:
        return edit_distance(self.found, self.expected)

    def describe(self) -> str:
        return (
            f"course {self.course_id} run {self.run_id}: sections {format_sequence(self.found)}, "
            f"expected {format_sequence(self.expected)} (edit distance {self.edit_distance}); "
            "left out of pairing"
        )


@dataclass(frozen=True, slots=True)
class RefineSummary:
    """How much ``--refine-ends`` tightened one course's section ends across its runs.

    Offsets: mean over boundaries and run pairs of the misalignment between runs' ends as their
    images measure it, in frames. Distances: mean end-window image distance (0..255).
    """

    course_id: str
    boundaries: int
    runs: int
    offset_before_frames: float
    offset_after_frames: float
    distance_before: float
    distance_after: float
    shifted_ends: int

    def describe(self) -> str:
        return (
            f"course {self.course_id}: {self.shifted_ends} of {self.boundaries * self.runs} ends "
            f"moved; offset between runs' ends {self.offset_before_frames:.2f} -> "
            f"{self.offset_after_frames:.2f} frames, end-image distance "
            f"{self.distance_before:.2f} -> {self.distance_after:.2f}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "boundaries": self.boundaries,
            "runs": self.runs,
            "offset_before_frames": round(self.offset_before_frames, 4),
            "offset_after_frames": round(self.offset_after_frames, 4),
            "distance_before": round(self.distance_before, 4),
            "distance_after": round(self.distance_after, 4),
            "shifted_ends": self.shifted_ends,
        }


@dataclass(frozen=True, slots=True)
class LabelResult:
    """Everything `label_drives` did: per-run status, warnings, repairs, shifts."""

    dataset: Path
    config: LabelConfig
    runs: tuple[RunLabel, ...]
    course_sequences: dict[str, tuple[Direction, ...]]
    full_locks: dict[str, float]  # per course, with calibrate=auto
    warnings: tuple[str, ...]
    notes: tuple[str, ...]
    inconsistencies: tuple[Inconsistency, ...]
    repairs: tuple[Repair, ...]
    shifts: tuple[EndShift, ...]
    refine: tuple[RefineSummary, ...]
    option_changes: dict[str, int]  # sections changed per option
    n_sections: int
    n_frames: int
    foxglove_files: tuple[Path, ...] = ()
    foxglove_layouts: tuple[Path, ...] = ()  # foxglove-layout.json, one a folder of runs
    course_configs: dict[str, LabelConfig] = field(default_factory=dict)
    no_majority: tuple[str, ...] = ()  # courses whose runs have no majority sequence

    def course_config(self, course_id: str) -> LabelConfig:
        """The `LabelConfig` ``course_id`` was labelled with."""
        return self.course_configs.get(course_id, self.config)

    def count(self, status: RunStatus) -> int:
        return sum(1 for r in self.runs if r.status is status)

    @property
    def exit_code(self) -> int:
        """0 when clean, 3 when usable with warnings (the CLI's convention)."""
        return 3 if self.warnings else 0


@dataclass
class _Run:
    path: Path
    sha256: str
    meta: DriveLogMeta
    log_time_ns: np.ndarray
    steering_raw: np.ndarray
    steering_norm: np.ndarray  # as recorded
    throttle: np.ndarray
    status: RunStatus = RunStatus.OK
    reason: str = ""
    calibrated: np.ndarray | None = None
    labels: np.ndarray | None = None
    sections: list[Section] = field(default_factory=list)
    max_abs_norm: float = 0.0
    peak_reached: bool = False
    hand_labelled: bool = False  # sections from meta/overrides.json, kept by align/refine

    @property
    def key(self) -> tuple[str, str]:
        return self.meta.course_id, self.meta.run_id

    @property
    def name(self) -> str:
        return f"course {self.meta.course_id} run {self.meta.run_id}"

    @property
    def n_frames(self) -> int:
        return int(self.log_time_ns.shape[0])


def _read_run(path: Path) -> _Run:
    from drivelog.io.drive_log import DriveLogReader

    with DriveLogReader(path) as reader:
        controls = reader.controls()
        meta = reader.meta
    return _Run(
        path=path,
        sha256=sha256_file(path),
        meta=meta,
        log_time_ns=controls.log_time_ns,
        steering_raw=controls.steering_raw,
        steering_norm=controls.steering_norm,
        throttle=controls.throttle,
    )


def _check_out_dir(out_dir: Path, drives: Sequence[Path]) -> None:
    root = out_dir.resolve()
    for drive in drives:
        if drive.is_relative_to(root):
            raise LabelError(
                f"{out_dir}: the dataset folder would replace the drive log {drive}; "
                "write the dataset somewhere else (-o)"
            )
    if root.exists() and not root.is_dir():
        raise LabelError(f"{out_dir}: exists and is not a folder; choose another -o")
    if root.is_dir() and any(root.iterdir()):
        info = root / INFO_PATH
        text = info.read_text(errors="replace") if info.is_file() else ""
        if DATASET_FORMAT not in text:
            raise LabelError(
                f"{out_dir}: exists, is not empty and is not a drivelog dataset; "
                "choose another -o or remove it (label replaces only a dataset it wrote)"
            )


@dataclass
class _Labelling:
    """What labelling one dataset finds on the way: the courses' runs and configs, the figures
    ``meta/info.json`` records, and the warnings and notes."""

    runs: list[_Run]
    courses: dict[str, list[_Run]]
    configs: dict[str, LabelConfig]
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    changes: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("smoothing", "merging", "min_length", "align", "refine_ends"), 0
        )
    )
    full_locks: dict[str, float] = field(default_factory=dict)
    throttle_refs: dict[str, float] = field(default_factory=dict)
    applied: AppliedOverrides | None = None
    inconsistencies: list[Inconsistency] = field(default_factory=list)
    repairs: list[Repair] = field(default_factory=list)
    sequences: dict[str, tuple[Direction, ...]] = field(default_factory=dict)
    no_majority: list[str] = field(default_factory=list)
    shifts: list[EndShift] = field(default_factory=list)
    summaries: list[RefineSummary] = field(default_factory=list)
    end_offsets: dict[str, dict[str, list[int]]] = field(default_factory=dict)  # --check-ends

    @property
    def labelled(self) -> list[_Run]:
        return [r for r in self.runs if r.status is not RunStatus.UNUSABLE]


def label_drives(
    drive_logs: Sequence[Path],
    out_dir: Path,
    config: LabelConfig,
    *,
    course_rules: Mapping[str, Rule | str] | None = None,
    course_sequences: Mapping[str, str] | None = None,
    foxglove: bool = False,
    progress: Progress = NULL_PROGRESS,
) -> LabelResult:
    """Label drive logs (files or folders of them) into a dataset at ``out_dir``.

    ``config`` applies to every course; ``course_rules`` gives some courses another rule
    (``{course_id: "heading"}``) and ``course_sequences`` the sequence some courses are
    expected to give (``{course_id: "S R"}``, in place of their runs' majority); an unknown
    course in either is a `LabelError`.

    Runs that cannot be labelled (too short, NaN steering) are ``unusable``; runs whose sequence
    disagrees with their course's are ``inconsistent``; both stay in ``meta/drives.parquet`` with
    the reason and are left out of pairing, and the result carries a warning for each (the CLI
    exits 3). ``foxglove`` also writes ``RUN.labels.mcap`` beside each labelled drive log.
    Raises `LabelError` when no run at all can be labelled.
    """
    out_dir = Path(out_dir)
    paths = find_drive_logs(drive_logs)
    _check_out_dir(out_dir, paths)
    overrides = read_overrides(out_dir)  # hand corrections (`drivelog review`), kept on relabel
    runs = _read_runs(paths, progress)
    courses: dict[str, list[_Run]] = {}
    for run in sorted(runs, key=lambda r: r.key):
        courses.setdefault(run.meta.course_id, []).append(run)
    configs = _course_configs(config, course_rules or {}, course_sequences or {}, courses)
    job = _Labelling(runs, courses, configs)
    _split_runs(job, progress)
    if overrides is not None:
        _apply_overrides(job, overrides)
    _check_courses(job)
    if any(c.check_ends for c in job.configs.values()):
        _check_ends(job, progress)
    if config.refine_ends:
        _refine_ends(job, progress)
    fps = _dataset_fps(job)
    _check_labelled(job, config)
    drives_table, sections_table, frames_table = _tables(courses, out_dir, config)
    _write(
        out_dir,
        info=_dataset_info(job, config, out_dir, fps),
        drives=drives_table,
        sections=sections_table,
        frames=frames_table,
        progress=progress,
        overrides=None if overrides is None else overrides.data,
    )
    written, layouts = _write_foxglove(job, progress) if foxglove else ([], [])
    labelled = job.labelled
    return LabelResult(
        dataset=out_dir,
        config=config,
        runs=tuple(_run_label(r) for c in courses.values() for r in c),
        course_sequences=job.sequences,
        full_locks=job.full_locks,
        warnings=tuple(job.warnings),
        notes=tuple(job.notes),
        inconsistencies=tuple(job.inconsistencies),
        repairs=tuple(job.repairs),
        shifts=tuple(job.shifts),
        refine=tuple(job.summaries),
        option_changes=job.changes,
        n_sections=sum(len(r.sections) for r in labelled),
        n_frames=sum(r.n_frames for r in labelled),
        foxglove_files=tuple(written),
        foxglove_layouts=tuple(layouts),
        course_configs=job.configs,
        no_majority=tuple(job.no_majority),
    )


def _read_runs(paths: Sequence[Path], progress: Progress) -> list[_Run]:
    """Every drive log's steering; two drive logs of one run are a `LabelError`."""
    runs: list[_Run] = []
    with progress.task("read drive logs", total=len(paths)) as task:
        for path in paths:
            runs.append(_read_run(path))
            task.advance()
    seen: dict[tuple[str, str], Path] = {}
    for run in runs:
        if run.key in seen:
            raise LabelError(
                f"{run.path} and {seen[run.key]} are both {run.name}; label them in separate "
                "datasets or give one another run id when ingesting it"
            )
        seen[run.key] = run.path
    return runs


def _split_runs(job: _Labelling, progress: Progress) -> None:
    """The per-run rule on every run, with its course's full lock and typical throttle."""
    with progress.task("split runs", total=len(job.runs)) as task:
        for course_id, course_runs in job.courses.items():
            course_config = job.configs[course_id]
            lock, rescaled = _course_full_lock(
                course_id, course_runs, course_config, job.warnings, job.notes
            )
            if rescaled and lock is not None:
                job.full_locks[course_id] = lock
            reference = None
            if course_config.rule is Rule.HEADING:
                reference = typical_throttle(
                    [r.throttle for r in course_runs],
                    frames=window_frames(course_config.heading_window_s, course_runs[0].meta.fps),
                )
                job.throttle_refs[course_id] = reference
            for run in course_runs:
                _split(run, course_config, lock, reference, job.changes, job.warnings)
                task.advance()


def _apply_overrides(job: _Labelling, overrides: OverridesFile) -> None:
    """The hand corrections of ``meta/overrides.json``: sections replaced, runs excluded."""
    keyed = {r.key: (r.n_frames, r.sections if r.labels is not None else None) for r in job.runs}
    applied = apply_overrides(overrides, keyed)
    for run in job.runs:
        if run.key in applied.sections:
            run.sections = applied.sections[run.key]
            run.labels = labels_from_sections(run.sections, run.n_frames)
            run.hand_labelled = True
        if run.key in applied.excluded and run.status is RunStatus.OK:
            run.status = RunStatus.EXCLUDED
            run.reason = f"excluded by hand ({OVERRIDES_PATH}): {applied.excluded[run.key]}"
    job.warnings.extend(applied.warnings)
    job.applied = applied


def _check_courses(job: _Labelling) -> None:
    """Every course's expected sequence (its runs' majority), the runs that disagree, and the
    repairs of ``align``."""
    for course_id, course_runs in job.courses.items():
        expected = _check_course(
            course_id,
            course_runs,
            job.configs[course_id],
            inconsistencies=job.inconsistencies,
            repairs=job.repairs,
            warnings=job.warnings,
        )
        if expected is not None:
            job.sequences[course_id] = expected
        elif any(r.status is RunStatus.INCONSISTENT for r in course_runs):
            job.no_majority.append(course_id)
    job.changes["align"] = len(job.repairs)
    job.warnings.extend(i.describe() for i in job.inconsistencies)


def _check_ends(job: _Labelling, progress: Progress) -> None:
    """``check_ends``: the ok runs of each course (three or more) whose section ends lie
    elsewhere than the others' become ``inconsistent`` (`drivelog.label.end_check`)."""
    from drivelog.io.drive_log import read_model_frames
    from drivelog.label.end_check import MIN_RUNS, course_offsets, normalised

    checked = {
        c: [r for r in rs if r.status is RunStatus.OK]
        for c, rs in job.courses.items()
        if job.configs[c].check_ends
    }
    checked = {c: ok for c, ok in checked.items() if len(ok) >= MIN_RUNS}
    found: list[EndElsewhere] = []
    with progress.task("check section ends", total=sum(map(len, checked.values()))) as task:
        for course_id, ok in checked.items():
            config = job.configs[course_id]
            search, n_sections = 3 * config.end_frames, len(ok[0].sections)
            size = {"height": config.refine_height, "width": config.refine_width}
            windows: list[list[EndClip]] = [[] for _ in range(n_sections)]
            for run in ok:
                frames = normalised(read_model_frames(run.path, **size))
                for j, section in enumerate(run.sections):
                    low = section.start + config.end_frames
                    windows[j].append(EndClip(frames, 0, section.stop, low, len(frames)))
                task.advance()
            flagged: dict[str, EndElsewhere] = {}
            seen = job.end_offsets.setdefault(course_id, {r.meta.run_id: [] for r in ok})
            for j, boundary in enumerate(windows):
                offsets = course_offsets(boundary, end_frames=config.end_frames, search=search)
                for run, offset in zip(ok, offsets, strict=True):
                    seen[run.meta.run_id].append(offset)
                    if abs(offset) > config.check_ends_frames and run.meta.run_id not in flagged:
                        flagged[run.meta.run_id] = EndElsewhere(
                            course_id,
                            run.meta.run_id,
                            j,
                            str(run.sections[j].direction),
                            offset,
                            len(ok),
                        )
            for run in ok:
                elsewhere = flagged.get(run.meta.run_id)
                if elsewhere is None or run.hand_labelled:
                    continue
                run.status = RunStatus.INCONSISTENT
                run.reason = elsewhere.reason()
                job.warnings.append(f"{run.name}: {run.reason}; left out of pairing")
                found.append(elsewhere)
    job.changes["check_ends"] = len(found)


def _refine_ends(job: _Labelling, progress: Progress) -> None:
    """``refine_ends``: the section ends of every course with two ok runs or more, refined
    against each other's steering."""
    total = sum(
        max(len(job.sequences.get(c, ())) - 1, 0)
        for c, rs in job.courses.items()
        if sum(r.status is RunStatus.OK for r in rs) >= 2
    )
    with progress.task("refine section ends", total=total) as task:
        for course_id, course_runs in job.courses.items():
            summary = _refine_course(
                course_id,
                course_runs,
                job.configs[course_id],
                shifts=job.shifts,
                warnings=job.warnings,
                task=task,
            )
            if summary is not None:
                job.summaries.append(summary)
    job.changes["refine_ends"] = len(job.shifts)


def _dataset_fps(job: _Labelling) -> float:
    """The frame rate the dataset records: the runs' most common one (a warning when they
    differ)."""
    fps_values = Counter(r.meta.fps for r in job.runs)
    fps = fps_values.most_common(1)[0][0]
    if len(fps_values) > 1:
        job.warnings.append(
            "drive logs differ in frame rate ("
            + ", ".join(f"{v:g} fps: {n} runs" for v, n in sorted(fps_values.items()))
            + f"); the dataset records {fps:g}"
        )
    return fps


def _check_labelled(job: _Labelling, config: LabelConfig) -> None:
    """A `LabelError` when no run could be labelled; a warning when none is ok, a note for the
    sections shorter than one section end."""
    labelled = job.labelled
    if not labelled:
        raise LabelError(
            "no run could be labelled: " + "; ".join(f"{r.name}: {r.reason}" for r in job.runs)
        )
    if not any(r.status is RunStatus.OK for r in job.runs):
        job.warnings.append(
            "no run is ok, so `drivelog pairs` has nothing to pair; the dataset holds every "
            "labelled run's sections for `drivelog plot sections --dataset` and `drivelog plot "
            "course`"
        )
    short = sum(1 for r in labelled for s in r.sections if s.n_frames < config.end_frames)
    if short:
        job.notes.append(
            f"{short} sections are shorter than one section end ({config.end_frames} frames); "
            "--min-section-frames absorbs them"
        )


def _run_label(run: _Run) -> RunLabel:
    return RunLabel(
        course_id=run.meta.course_id,
        run_id=run.meta.run_id,
        path=run.path,
        status=run.status,
        reason=run.reason,
        sequence=sequence_of(run.sections),
        n_frames=run.n_frames,
        max_abs_norm=run.max_abs_norm,
        peak_reached=run.peak_reached,
    )


def _dataset_info(
    job: _Labelling, config: LabelConfig, out_dir: Path, fps: float
) -> dict[str, Any]:
    """``meta/info.json`` (the module docstring lists its keys)."""
    runs, courses, labelled = job.runs, job.courses, job.labelled
    return {
        "created_by": "drivelog label",
        "fps": fps,
        "label": config.to_dict(),
        "course_label": {course_id: job.configs[course_id].to_dict() for course_id in courses},
        "drives": [
            {
                "course_id": r.meta.course_id,
                "run_id": r.meta.run_id,
                "path": _relative(r.path, out_dir),
                "sha256": r.sha256,
                "status": str(r.status),
            }
            for c in courses.values()
            for r in c
        ],
        "courses": {
            course_id: _course_info(
                course_id,
                course_runs,
                job.sequences,
                job.full_locks,
                job.summaries,
                throttle_refs=job.throttle_refs,
                no_majority=course_id in job.no_majority,
                end_offsets=job.end_offsets.get(course_id),
            )
            for course_id, course_runs in courses.items()
        },
        "option_changes": job.changes,
        "repairs": [r.to_dict() for r in job.repairs],
        "end_shifts": [s.to_dict() for s in job.shifts],
        "overrides": None if job.applied is None else job.applied.info,
        "warnings": job.warnings,
        "summary": {
            "courses": len(courses),
            "runs": len(runs),
            **{str(s): sum(r.status is s for r in runs) for s in RunStatus},
            "sections": sum(len(r.sections) for r in labelled),
            "frames": sum(r.n_frames for r in labelled),
        },
    }


def _write_foxglove(job: _Labelling, progress: Progress) -> tuple[list[Path], list[Path]]:
    """``RUN.labels.mcap`` beside every labelled drive log, and the Foxglove layouts."""
    from drivelog.label.foxglove import write_label_mcap

    written: list[Path] = []
    steered = [(run, run.calibrated) for run in job.labelled if run.calibrated is not None]
    with progress.task("write Foxglove label files", total=len(steered)) as task:
        for run, calibrated in steered:
            target = labels_path(run.path)
            write_label_mcap(
                target,
                course_id=run.meta.course_id,
                run_id=run.meta.run_id,
                status=run.status,
                log_time_ns=run.log_time_ns,
                steering_norm=calibrated,
                sections=run.sections,
                config=job.configs[run.meta.course_id],
            )
            written.append(target)
            task.advance()
    return written, _write_layouts([run for run, _ in steered])


def _course_configs(
    config: LabelConfig,
    course_rules: Mapping[str, Rule | str],
    course_sequences: Mapping[str, str],
    courses: dict[str, list[_Run]],
) -> dict[str, LabelConfig]:
    for flag, given in (("--course-rule", course_rules), ("--course-sequence", course_sequences)):
        unknown = sorted(set(given) - set(courses))
        if unknown:
            raise LabelError(
                f"{flag} names course(s) {', '.join(unknown)} that no drive log has; "
                f"courses: {', '.join(courses) or '(none)'}"
            )
    configs = {}
    for course_id in courses:
        course_config = config
        if course_id in course_rules:
            rule = enum_choice(Rule, "rule", course_rules[course_id], error=LabelError)
            course_config = dataclasses.replace(course_config, rule=rule)
        if course_id in course_sequences:
            course_config = dataclasses.replace(course_config, sequence=course_sequences[course_id])
        configs[course_id] = course_config
    return configs


def _course_full_lock(
    course_id: str,
    runs: list[_Run],
    config: LabelConfig,
    warnings: list[str],
    notes: list[str],
) -> tuple[float | None, bool]:
    """The course's full lock for `split_run_report` (None: the steering is used as recorded)
    and whether the course is rescaled by it (calibrate=auto, or a weak course under the heading
    rule), with a note or a warning."""
    auto = config.calibrate is Calibration.AUTO
    weak = config.rule is Rule.HEADING and config.heading_weak_lock > 0
    if not (auto or weak):
        return None, False
    lock = full_lock_norm([r.steering_norm for r in runs], config.full_lock_percentile)
    where = f"percentile {config.full_lock_percentile:g} over {len(runs)} runs"
    if lock < MIN_FULL_LOCK_NORM:
        if auto:
            warnings.append(
                f"course {course_id}: auto calibration found full lock at |steering| "
                f"{lock:.2f} (percentile {config.full_lock_percentile:g}), too little to "
                "calibrate; the steering is left as recorded"
            )
        return lock, auto
    if auto:
        notes.append(
            f"course {course_id}: auto calibration: full lock = |steering_norm| {lock:.2f} "
            f"({where}), rescaled to 100"
        )
        return lock, True
    if lock < config.heading_weak_lock:
        notes.append(
            f"course {course_id}: weak steering: full lock = |steering_norm| {lock:.2f} ({where}) "
            f"< --heading-weak-lock {config.heading_weak_lock:g}, rescaled to 100"
        )
        return lock, True
    return lock, False


def _split(  # noqa: PLR0917 - one run and its course's facts
    run: _Run,
    config: LabelConfig,
    lock: float | None,
    throttle_reference: float | None,
    changes: dict[str, int],
    warnings: list[str],
) -> None:
    if run.n_frames < config.end_frames:
        run.status = RunStatus.UNUSABLE
        run.reason = (
            f"{run.n_frames} frames, shorter than one section end ({config.end_frames} frames)"
        )
        warnings.append(f"{run.name} ({run.path}): {run.reason}; left out")
        return
    try:
        split = split_run_report(
            run.steering_norm,
            config,
            full_lock=lock,
            fps=run.meta.fps,
            throttle=run.throttle,
            throttle_reference=throttle_reference,
        )
    except LabelError as err:
        run.status = RunStatus.UNUSABLE
        run.reason = str(err)
        warnings.append(f"{run.name} ({run.path}): {err}; left out")
        return
    run.calibrated = split.steering_norm
    run.labels = split.labels
    run.sections = split.sections
    run.max_abs_norm = split.max_abs_norm
    run.peak_reached = split.peak_reached
    changes["smoothing"] += split.changed_by_smoothing
    changes["merging"] += split.changed_by_merging
    changes["min_length"] += split.changed_by_min_length
    steering = run.steering_norm
    if float(np.ptp(steering)) == 0.0:
        warnings.append(
            f"{run.name}: steering is constant ({float(steering[0]):g}) over all "
            f"{run.n_frames} frames, so the run is one {split.sections[0].direction} section; "
            "check the recording's steering topic and its mapping"
        )
    elif not split.peak_reached and config.rule is Rule.HEADING:
        warnings.append(
            f"{run.name}: the heading rate (steering averaged over {config.heading_window_s:g} "
            f"s) never reaches --heading-peak {config.heading_peak:g} (it gets to "
            f"{split.max_abs_norm:.1f}), so no turn is found; lower --heading-peak, or "
            "--calibrate auto for weak steering"
        )
    elif not split.peak_reached:
        hint = (
            "--calibrate auto rescales to the car's own full lock"
            if config.calibrate is Calibration.LOG
            else "lower --peak-threshold or --full-lock-percentile"
        )
        warnings.append(
            f"{run.name}: no frame reaches the peak |steering| {config.peak_threshold:g} "
            f"(it gets to {split.max_abs_norm:.1f}), so no turn is found; {hint}"
        )


def _check_course(
    course_id: str,
    runs: list[_Run],
    config: LabelConfig,
    *,
    inconsistencies: list[Inconsistency],
    repairs: list[Repair],
    warnings: list[str],
) -> tuple[Direction, ...] | None:
    usable = [r for r in runs if r.status not in {RunStatus.UNUSABLE, RunStatus.EXCLUDED}]
    found_by_run = {r.meta.run_id: sequence_of(r.sections) for r in usable}
    majority = majority_sequence(found_by_run)
    if majority is None:
        return None
    given = parse_sequence(config.sequence) if config.sequence else None
    if given is not None:  # --course-sequence: the user's word, not the runs' majority
        runs_giving = sum(found == given for found in found_by_run.values())
        majority = Majority(sequence=given, runs=runs_giving, tie=False, total=len(found_by_run))
    elif not majority.strict:
        distinct = len(set(found_by_run.values()))
        for run in usable:
            run.status = RunStatus.INCONSISTENT
            run.reason = (
                f"no majority: the course's {len(usable)} runs give {distinct} different "
                f"sequences, at most {majority.runs} the same; this run gives "
                f"{format_sequence(found_by_run[run.meta.run_id])}"
            )
        warnings.append(
            no_majority_message(course_id, len(usable), distinct, majority.runs, config)
        )
        return None
    for run in usable:
        found = sequence_of(run.sections)
        if found == majority.sequence:
            continue
        if config.align and not run.hand_labelled:
            alignment = align_sections(
                run.sections,
                majority.sequence,
                max_frames=config.align_max_frames,
                course_id=course_id,
                run_id=run.meta.run_id,
            )
            if alignment is not None:
                run.labels = alignment.labels
                run.sections = sections_from_labels(alignment.labels)
                repairs.extend(alignment.repairs)
                continue
        run.status = RunStatus.INCONSISTENT
        whose = "given by --course-sequence, " if given is not None else ""
        run.reason = (
            f"sections {format_sequence(found)} disagree with the course's "
            f"{format_sequence(majority.sequence)} ({whose}{majority.runs} of {len(usable)} runs)"
            + ("; --align found no repair within --align-max-frames" if config.align else "")
        )
        inconsistencies.append(Inconsistency(course_id, run.meta.run_id, majority.sequence, found))
    return majority.sequence


def no_majority_message(
    course_id: str, n_runs: int, distinct: int, most: int, config: LabelConfig
) -> str:
    """The warning for a course whose runs share no sequence: what happened, what to try."""
    tries = []
    if config.rule is Rule.PAPER:
        tries.append(
            "--rule heading (or --course-rule COURSE=heading) for pulsed or tapped steering"
        )
    if config.calibrate is Calibration.LOG:
        tries.append("--calibrate auto for weak steering that never reaches full lock")
    if not config.align:
        tries.append("--align to repair short extra sections")
    tries.append(f"`drivelog plot course DATASET {course_id}` to see where the runs differ")
    tries.append(
        f"--course-sequence {course_id}=SEQ (e.g. {course_id}=S,R) to say which route the "
        "course is when its runs take several"
    )
    return (
        f"course {course_id}: no majority: its {n_runs} runs give {distinct} different "
        f"sequences (at most {most} the same, not more than half), so no run is ok and none is "
        "paired; try " + "; ".join(tries)
    )


def _refine_course(
    course_id: str,
    runs: list[_Run],
    config: LabelConfig,
    *,
    shifts: list[EndShift],
    warnings: list[str],
    task: Any,
) -> RefineSummary | None:
    from drivelog.io.drive_log import read_model_frames

    ok = [r for r in runs if r.status is RunStatus.OK]
    if len(ok) < 2:
        return None
    n_boundaries = len(ok[0].sections) - 1
    cameras = {r.meta.cameras for r in ok}
    if len(cameras) > 1:
        warnings.append(
            f"course {course_id}: runs have different cameras ({sorted(cameras)}); "
            "section ends were not refined"
        )
        task.advance(n_boundaries)  # its boundaries are counted in the bar's total
        return None
    stats: list[tuple[float, float, float, float]] = []
    ends = {r.meta.run_id: [s.stop for s in r.sections] for r in ok}
    originals = {k: list(v) for k, v in ends.items()}
    for j in range(n_boundaries):
        clips = []
        for run in ok:
            run_ends = ends[run.meta.run_id]
            start, stop = clip_range(
                run_ends[j],
                run.n_frames,
                end_frames=config.end_frames,
                window=config.refine_window_frames,
            )
            frames = read_model_frames(
                run.path,
                height=config.refine_height,
                width=config.refine_width,
                start=start,
                stop=stop,
            ).astype(np.float32)
            low = (run_ends[j - 1] if j > 0 else 0) + 1
            high = run_ends[j + 1] - 1
            clips.append(EndClip(frames, start, run_ends[j], low, high))
        refined = refine_boundary(
            clips, end_frames=config.end_frames, window=config.refine_window_frames
        )
        for run, new_end in zip(ok, refined.ends, strict=True):
            ends[run.meta.run_id][j] = new_end
        stats.append(
            (
                refined.offset_before,
                refined.offset_after,
                refined.distance_before,
                refined.distance_after,
            )
        )
        task.advance()
    moved = 0
    for run in ok:
        new, old = ends[run.meta.run_id], originals[run.meta.run_id]
        if new == old or run.hand_labelled:
            continue
        starts = [0, *new[:-1]]
        moved_sections = [
            Section(s.direction, a, b) for s, a, b in zip(run.sections, starts, new, strict=True)
        ]
        labels = labels_from_sections(moved_sections, run.n_frames)
        run.labels = labels
        for j, (a, b) in enumerate(zip(old, new, strict=True)):
            if a != b:
                shifts.append(EndShift(course_id, run.meta.run_id, j, a, b))
                moved += 1
        run.sections = sections_from_labels(labels)
    if n_boundaries == 0:
        return None
    mean = np.mean(np.array(stats), axis=0)
    return RefineSummary(
        course_id=course_id,
        boundaries=n_boundaries,
        runs=len(ok),
        offset_before_frames=float(mean[0]),
        offset_after_frames=float(mean[1]),
        distance_before=float(mean[2]),
        distance_after=float(mean[3]),
        shifted_ends=moved,
    )


def _relative(path: Path, root: Path) -> str:
    return Path(os.path.relpath(path.resolve(), root.resolve())).as_posix()


def _course_info(
    course_id: str,
    runs: list[_Run],
    sequences: dict[str, tuple[Direction, ...]],
    full_locks: dict[str, float],
    summaries: list[RefineSummary],
    *,
    throttle_refs: dict[str, float],
    no_majority: bool,
    end_offsets: dict[str, list[int]] | None,
) -> dict[str, Any]:
    refine = next((s.to_dict() for s in summaries if s.course_id == course_id), None)
    checked = {} if end_offsets is None else {"end_offsets": end_offsets}  # --check-ends
    return {
        "sequence": [str(d) for d in sequences.get(course_id, ())],
        "majority": not no_majority,
        "runs": [r.meta.run_id for r in runs],
        "ok_runs": [r.meta.run_id for r in runs if r.status is RunStatus.OK],
        "excluded_runs": [
            {"run_id": r.meta.run_id, "status": str(r.status), "reason": r.reason}
            for r in runs
            if r.status is not RunStatus.OK
        ],
        "full_lock_norm": full_locks.get(course_id),
        "throttle_reference": throttle_refs.get(course_id),
        "refine_ends": refine,
        **checked,
    }


def _tables(
    courses: dict[str, list[_Run]], out_dir: Path, config: LabelConfig
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    import pandas as pd

    drives = []
    sections = []
    frames = []
    for course_runs in courses.values():
        for run in course_runs:
            meta = run.meta
            drives.append(
                {
                    "course_id": meta.course_id,
                    "run_id": meta.run_id,
                    "path": _relative(run.path, out_dir),
                    "sha256": run.sha256,
                    "n_frames": run.n_frames,
                    "fps": float(meta.fps),
                    "cameras": ",".join(meta.cameras),
                    "status": str(run.status),
                    "reason": run.reason,
                    "sequence": " ".join(str(s.direction) for s in run.sections),
                }
            )
            if run.status is RunStatus.UNUSABLE or run.calibrated is None:
                continue
            label = np.empty(run.n_frames, dtype=object)
            section_index = np.empty(run.n_frames, dtype=np.int32)
            role = np.empty(run.n_frames, dtype=object)
            for k, s in enumerate(run.sections):
                end_start = s.end_start(config.end_frames)
                buffer_start = s.buffer_start(config.end_frames, config.buffer_frames)
                label[s.start : s.stop] = str(s.direction)
                section_index[s.start : s.stop] = k
                role[s.start : buffer_start] = str(Role.BODY)
                role[buffer_start:end_start] = str(Role.BUFFER)
                role[end_start : s.stop] = str(Role.END)
                sections.append(
                    {
                        "course_id": meta.course_id,
                        "run_id": meta.run_id,
                        "section_index": k,
                        "direction": str(s.direction),
                        "start_frame": s.start,
                        "stop_frame": s.stop,
                        "start_time_ns": int(run.log_time_ns[s.start]),
                        "end_time_ns": int(run.log_time_ns[s.stop - 1]),
                        "end_start_frame": end_start,
                        "buffer_start_frame": buffer_start,
                        "n_frames": s.n_frames,
                    }
                )
            frames.append(
                pd.DataFrame(
                    {
                        "course_id": meta.course_id,
                        "run_id": meta.run_id,
                        "frame_index": np.arange(run.n_frames, dtype=np.int32),
                        "log_time_ns": run.log_time_ns.astype(np.int64),
                        "steering_raw": run.steering_raw.astype(np.float64),
                        "steering_norm": run.calibrated.astype(np.float32),
                        "throttle": run.throttle.astype(np.float32),
                        "label": label,
                        "section_index": section_index,
                        "role": role,
                    }
                )
            )
    frames_table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    return pd.DataFrame(drives), pd.DataFrame(sections), frames_table


def _write(
    out_dir: Path,
    *,
    info: dict[str, Any],
    drives: pd.DataFrame,
    sections: pd.DataFrame,
    frames: pd.DataFrame,
    progress: Progress,
    overrides: bytes | None = None,
) -> None:
    from drivelog.io.dataset import write_dataset

    with progress.task("write dataset", total=None), atomic_path(out_dir) as tmp:
        try:
            write_dataset(tmp, info=info, drives=drives, sections=sections, frames=frames)
            if overrides is not None:  # the corrections stay with the dataset, byte for byte
                (tmp / OVERRIDES_PATH).write_bytes(overrides)
        except ValueError as err:  # an OSError (full disk ...) names its file: the CLI says it
            raise LabelError(f"{out_dir}: could not write the dataset ({err})") from err
