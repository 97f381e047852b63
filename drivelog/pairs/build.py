"""`build_pairs`: a labelled dataset -> frame shards, sections of every course, pair shards.

Order of work (each output atomic, each manifest written last, so a crash never leaves a build that
looks complete, and a rerun resumes):

1. read the dataset (``meta/info.json``, drives, sections); pair only runs with status ok;
2. remove both manifests; plan the frame shards; make the missing ones (engine: local / ray);
3. ``frames/manifest.json``;
4. ``pairs/sections.parquet`` (every course, augmented ones included), the pair index,
   ``pairs/chunk-*/file-*.parquet``, then ``pairs/manifest.json``.

The same dataset and config give the same files, byte for byte; the build's seconds are printed
and written to ``pairs/timings.json`` (`drivelog.timings`), the one file that differs.
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from drivelog import __version__
from drivelog.contracts.dataset import (
    DRIVES_COLUMNS,
    DRIVES_PATH,
    SECTIONS_COLUMNS,
    SECTIONS_PATH,
    RunStatus,
)
from drivelog.contracts.shards import (
    CACHE_DIR,
    FRAMES_DIR,
    FRAMES_FORMAT,
    MANIFEST_NAME,
    PAIRS_DIR,
    PAIRS_FORMAT,
    PAIRS_SECTIONS_COLUMNS,
    PAIRS_SECTIONS_PATH,
    PARQUET_META_KEY,
    SHARDS_FORMAT_VERSION,
)
from drivelog.errors import PairsError
from drivelog.io.atomic import (
    atomic_path,
    hold_folder,
    leftover_pid,
    remove_stale_leftovers_of,
    sha256_file,
    write_json_atomic,
)
from drivelog.io.dataset import read_info, read_table, write_table
from drivelog.pairs.augment import augment_sections, course_variants
from drivelog.pairs.engines import run_units
from drivelog.pairs.frames import plan_frames, shard_path
from drivelog.pairs.index import (
    KINDS,
    NEAR_NEGATIVE,
    POSITIVE,
    VAL,
    PairIndex,
    SectionSummary,
    SplitPlan,
    build_pair_index,
    plan_split,
)
from drivelog.progress import NULL_PROGRESS, Progress
from drivelog.timings import write_timings

if TYPE_CHECKING:
    import pandas as pd

    from drivelog.pairs.config import PairsConfig
    from drivelog.pairs.frames import FrameRun, ShardRecord

PAIR_ROWS_PER_SHARD: Final = 1_000_000


@dataclass(frozen=True)
class PairsResult:
    """What `build_pairs` wrote."""

    dataset_root: Path
    config: PairsConfig
    courses: tuple[str, ...]  # every course, augmented ones included
    runs: int  # source runs with status ok
    skipped_runs: tuple[tuple[str, str, str], ...]  # (course, run, status) not paired
    frames: int  # model-size frames in the shards, augmented courses included
    frame_shards_written: int
    frame_shards_reused: int
    pairs: int
    train_pairs: int
    val_pairs: int
    positives: int
    negatives: int  # near-negatives included
    near_negatives: int
    batches: int
    pair_shards: int
    sections: tuple[SectionSummary, ...] = field(repr=False)
    seconds: float = 0.0  # wall time of the build: printed, and in pairs/timings.json only

    @property
    def sections_without_negatives(self) -> tuple[SectionSummary, ...]:
        return tuple(s for s in self.sections if s.negatives == 0 and s.positives > 0)

    @property
    def sections_without_windows(self) -> tuple[SectionSummary, ...]:
        return tuple(s for s in self.sections if s.reference_windows == 0)

    def warnings(self) -> list[str]:
        """Lines for the user: what the build could not pair as docs/spec.md §5 asks."""
        lines = []
        if self.sections_without_negatives:
            lines.append(
                f"{len(self.sections_without_negatives)} section(s) have no negatives (body "
                "shorter than a window in every run; see `drivelog pairs stats`, or "
                "--negatives-reach-back): "
                + ", ".join(
                    f"{s.course_id}#{s.section_index}" for s in self.sections_without_negatives[:8]
                )
                + (" ..." if len(self.sections_without_negatives) > 8 else "")
            )
        if self.sections_without_windows:
            lines.append(
                f"{len(self.sections_without_windows)} section(s) are shorter than a 10-frame "
                "window and give no pairs"
            )
        if self.pairs == 0:
            lines.append("no pairs at all: every section is shorter than a 10-frame window")
        return lines


@dataclass(frozen=True)
class _Input:
    info: dict[str, Any]
    ok_drives: pd.DataFrame
    sections: pd.DataFrame
    skipped: tuple[tuple[str, str, str], ...]
    channels: int


def _read_input(root: Path) -> _Input:
    info = read_info(root)
    drives = read_table(root / DRIVES_PATH, DRIVES_COLUMNS)
    sections = read_table(root / SECTIONS_PATH, SECTIONS_COLUMNS)
    ok = drives[drives["status"] == RunStatus.OK.value].copy()
    skipped = tuple(
        (str(c), str(r), str(s))
        for c, r, s in zip(drives["course_id"], drives["run_id"], drives["status"], strict=True)
        if s != RunStatus.OK.value
    )
    if ok.empty:
        reasons = "; ".join(f"{c}/{r}: {s}" for c, r, s in skipped[:5]) or "the table is empty"
        raise PairsError(
            f"{root}: no runs with status ok to pair ({reasons}); record more runs of each "
            "course or fix the inconsistent ones, then re-run `drivelog label`"
        )
    cameras = {str(c) for c in ok["cameras"]}
    if len({len(c.split(",")) for c in cameras}) != 1:
        raise PairsError(
            f"{root}: the ok runs mix camera sets ({' | '.join(sorted(cameras))}); pair stereo "
            "and mono drives in separate datasets"
        )
    for row in ok.to_dict("records"):
        path = (root / str(row["path"])).resolve()
        if not path.is_file():
            raise PairsError(
                f"{root}: the drive log of course {row['course_id']!r} run {row['run_id']!r} is "
                f"missing ({path}); move it back or re-run `drivelog label`"
            )
        if int(row["n_frames"]) < 1:
            raise PairsError(f"{path}: the drive table says it has no frames; re-run label")
    keys = set(zip(ok["course_id"], ok["run_id"], strict=True))
    mask = [(c, r) in keys for c, r in zip(sections["course_id"], sections["run_id"], strict=True)]
    ok_sections = sections[mask].reset_index(drop=True)
    missing = keys - set(zip(ok_sections["course_id"], ok_sections["run_id"], strict=True))
    if missing:
        course, run = min(missing)
        raise PairsError(
            f"{root}: course {course!r} run {run!r} is ok but has no sections in "
            f"{SECTIONS_PATH}; re-run `drivelog label`"
        )
    channels = 3 * len(next(iter(cameras)).split(","))
    return _Input(info, ok, ok_sections, skipped, channels)


def _remove_unplanned(folder: Path, planned: set[str]) -> None:
    """Delete shard files in ``folder/chunk-*`` that are not planned. Temporary names are left
    alone: a dead writer's were removed when the build started (`remove_stale_leftovers_of`),
    and a live one's belong to another build writing the same shards right now."""
    for chunk in folder.glob("chunk-*"):
        for path in chunk.iterdir():
            relative = f"{chunk.name}/{path.name}"
            if relative not in planned and leftover_pid(path) is None and not path.is_dir():
                path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # not empty: another build's shard appeared
            if chunk.is_dir() and not any(chunk.iterdir()):
                chunk.rmdir()


def _frames_manifest(
    config: PairsConfig,
    channels: int,
    runs: list[FrameRun],
    units_records: list[tuple[Any, list[ShardRecord]]],
) -> dict[str, Any]:
    shards = []
    for unit, records in units_records:
        for spec, record in zip(unit.shards, records, strict=True):
            shards.append(
                {
                    "path": record.path,
                    "rows": record.rows,
                    "bytes": record.bytes,
                    "sha256": record.sha256,
                    "course_id": spec.course_id,
                    "run_id": spec.run_id,
                    "augmentation": spec.augmentation.value,
                    "start_frame": spec.start_frame,
                    "stop_frame": spec.stop_frame,
                }
            )
    return {
        "format": FRAMES_FORMAT,
        "format_version": SHARDS_FORMAT_VERSION,
        "drivelog_version": __version__,
        "config": config.frame_config(),
        "channels": channels,
        "height": config.height,
        "width": config.width,
        "runs": [
            {
                "course_id": r.course_id,
                "run_id": r.run_id,
                "source_course_id": r.source_course_id,
                "augmentation": r.augmentation.value,
                "n_frames": r.n_frames,
                "transform": r.transform.to_dict(),
            }
            for r in runs
        ],
        "shards": shards,
    }


def _write_pair_shards(
    folder: Path, index: PairIndex, meta: dict[str, Any]
) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    schema_meta = {PARQUET_META_KEY: json.dumps(meta, sort_keys=True)}
    entries = []
    n = len(index)
    for number, begin in enumerate(range(0, max(n, 1), PAIR_ROWS_PER_SHARD)):
        end = min(begin + PAIR_ROWS_PER_SHARD, n)
        table = index.to_arrow(begin, end).replace_schema_metadata(schema_meta)
        relative = shard_path(number)
        path = folder / relative
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp, compression="zstd", compression_level=3)
        entries.append(
            {
                "path": relative,
                "rows": end - begin,
                "bytes": path.stat().st_size,
                "sha256": sha256_file(path),
            }
        )
    return entries


def build_pairs(
    dataset_root: Path,
    config: PairsConfig,
    *,
    jobs: int = 1,
    engine: str = "local",
    progress: Progress = NULL_PROGRESS,
) -> PairsResult:
    """Build the frame shards and pair shards of a labelled dataset (see the module docstring).

    ``jobs`` worker processes preprocess the frames (``engine="local"``); ``engine="ray"`` runs
    the same work as Ray tasks. A rerun keeps the frame shards that check out. One build of a
    dataset at a time: a second waits for the first (`hold_folder`), then checks its shards.
    """
    started = time.perf_counter()
    root = Path(dataset_root)
    _read_input(root)  # a folder that is no dataset is refused before it is locked
    with hold_folder(root, on_wait=progress.log):
        return _build_pairs(
            root, config, jobs=jobs, engine=engine, progress=progress, started=started
        )


def _build_pairs(
    root: Path,
    config: PairsConfig,
    *,
    jobs: int,
    engine: str,
    progress: Progress,
    started: float,
) -> PairsResult:
    data = _read_input(root)
    variants = course_variants(config)
    frames_dir, pairs_dir = root / FRAMES_DIR, root / PAIRS_DIR
    for folder in (frames_dir, pairs_dir, root / CACHE_DIR):  # what a killed build left
        remove_stale_leftovers_of(folder)
    (frames_dir / MANIFEST_NAME).unlink(missing_ok=True)
    (pairs_dir / MANIFEST_NAME).unlink(missing_ok=True)

    drive_runs = [
        (
            str(r["course_id"]),
            str(r["run_id"]),
            (root / str(r["path"])).resolve(),
            str(r["sha256"]),
            int(r["n_frames"]),
        )
        for r in data.ok_drives.to_dict("records")
    ]
    units, frame_runs = plan_frames(
        drive_runs,
        frames_dir=frames_dir,
        channels=data.channels,
        config=config,
        variants=variants,
    )
    _remove_unplanned(frames_dir, {s.path for u in units for s in u.shards})
    total_frames = sum(u.stop_frame - u.start_frame for u in units)
    progress.log(
        f"frames: {len(drive_runs)} runs, {total_frames} frames x {len(variants)} "
        f"course variant(s) at {data.channels}x{config.height}x{config.width}"
    )
    with progress.task("frames", total=total_frames) as task:
        records = run_units(units, engine=engine, jobs=jobs, task=task)
    frames_seconds = time.perf_counter() - started
    write_json_atomic(
        frames_dir / MANIFEST_NAME,
        _frames_manifest(config, data.channels, frame_runs, list(zip(units, records, strict=True))),
    )
    frames_sha256 = sha256_file(frames_dir / MANIFEST_NAME)

    with progress.task("pairs", total=None):
        sections = augment_sections(data.sections, variants)
        runs_by_course: dict[str, list[str]] = {}
        for course, run in zip(data.ok_drives["course_id"], data.ok_drives["run_id"], strict=True):
            runs_by_course.setdefault(str(course), []).append(str(run))
        plan = plan_split(
            runs_by_course, mode=config.split_mode, fraction=config.val_fraction, seed=config.seed
        )
        index, summaries = build_pair_index(sections, config=config, plan=plan)
        meta = {
            "format": PAIRS_FORMAT,
            "format_version": SHARDS_FORMAT_VERSION,
            "config": config.to_dict(),
            "split": plan.to_dict(),
        }
        write_table(root / PAIRS_SECTIONS_PATH, sections, PAIRS_SECTIONS_COLUMNS, meta)
        shards = _write_pair_shards(pairs_dir, index, meta)
        _remove_unplanned(pairs_dir, {s["path"] for s in shards})
    result = _result(root, config, data, frame_runs, records, index, summaries, len(shards))
    write_json_atomic(
        pairs_dir / MANIFEST_NAME,
        _pairs_manifest(root, config, plan, frames_sha256, sections, index, shards, result),
    )
    seconds = time.perf_counter() - started
    write_timings(
        pairs_dir,
        {
            "seconds": seconds,
            "frames_seconds": frames_seconds,
            "pairs_seconds": seconds - frames_seconds,
            "frames_per_s": total_frames / frames_seconds if frames_seconds > 0 else 0.0,
        },
    )
    return replace(result, seconds=seconds)


def _result(  # noqa: PLR0917 - private assembly of the result
    root: Path,
    config: PairsConfig,
    data: _Input,
    frame_runs: list[FrameRun],
    records: list[list[ShardRecord]],
    index: PairIndex,
    summaries: list[SectionSummary],
    pair_shards: int,
) -> PairsResult:
    flat = [r for rs in records for r in rs]
    val = int((index.split == VAL).sum())
    positives = int((index.kind == POSITIVE).sum())
    return PairsResult(
        dataset_root=root,
        config=config,
        courses=index.course_ids or tuple(sorted({r.course_id for r in frame_runs})),
        runs=len(data.ok_drives),
        skipped_runs=data.skipped,
        frames=sum(r.n_frames for r in frame_runs),
        frame_shards_written=sum(not r.reused for r in flat),
        frame_shards_reused=sum(r.reused for r in flat),
        pairs=len(index),
        train_pairs=len(index) - val,
        val_pairs=val,
        positives=positives,
        negatives=len(index) - positives,
        near_negatives=int((index.kind == NEAR_NEGATIVE).sum()),
        batches=index.n_batches,
        pair_shards=pair_shards,
        sections=tuple(summaries),
    )


def _pairs_manifest(  # noqa: PLR0917 - private assembly of the manifest
    root: Path,
    config: PairsConfig,
    plan: SplitPlan,
    frames_sha256: str,
    sections: pd.DataFrame,
    index: PairIndex,
    shards: list[dict[str, Any]],
    result: PairsResult,
) -> dict[str, Any]:
    sections_path = root / PAIRS_SECTIONS_PATH
    val_batches = len(set(index.batch_id[index.split == VAL].tolist()))
    courses = []
    for course_id, rows in sections.groupby("course_id", sort=True):
        courses.append(
            {
                "course_id": str(course_id),
                "source_course_id": str(rows["source_course_id"].iloc[0]),
                "augmentation": str(rows["augmentation"].iloc[0]),
                "runs": sorted(str(r) for r in rows["run_id"].unique()),
            }
        )
    return {
        "format": PAIRS_FORMAT,
        "format_version": SHARDS_FORMAT_VERSION,
        "drivelog_version": __version__,
        "config": config.to_dict(),
        "split": plan.to_dict(),
        "frames_manifest_sha256": frames_sha256,
        "kinds": [k.value for k in KINDS],
        "counts": {
            "pairs": result.pairs,
            "train": result.train_pairs,
            "val": result.val_pairs,
            "positives": result.positives,
            "negatives": result.negatives,
            "near_negatives": result.near_negatives,
            "batches": result.batches,
            "val_batches": val_batches,
            "train_batches": result.batches - val_batches,
        },
        "courses": courses,
        "skipped_runs": [list(s) for s in result.skipped_runs],
        "sections": {
            "path": Path(PAIRS_SECTIONS_PATH).name,
            "rows": len(sections),
            "bytes": sections_path.stat().st_size,
            "sha256": sha256_file(sections_path),
        },
        "sections_without_negatives": [
            {"course_id": s.course_id, "section_index": s.section_index, "group": s.group}
            for s in result.sections_without_negatives
        ],
        "shards": shards,
    }
