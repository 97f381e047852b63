"""`pairs_stats`: pair counts per course, section and kind, checked against docs/spec.md §5's
formula.

The expected counts are computed from ``pairs/sections.parquet`` and the recorded split alone
(`index.expected_counts`: positives = (reference windows over the runs)^2, negatives = 2 x), not
from the builder's output, so a mismatch means the pair shards do not say what docs/spec.md §5 asks.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from drivelog.contracts.shards import PAIRS_SECTIONS_COLUMNS, PAIRS_SECTIONS_PATH, PairKind, Split
from drivelog.io.dataset import read_table
from drivelog.io.shards import REBUILD_HINT, read_pairs_manifest
from drivelog.pairs.index import expected_counts


@dataclass(frozen=True, slots=True)
class SectionStats:
    """Counts of one section of one course."""

    course_id: str
    source_course_id: str
    augmentation: str
    section_index: int
    direction: str
    runs: int
    longest_body_frames: int  # section start to buffer start, longest run
    positives: int
    negatives: int  # far negatives only
    near_negatives: int
    train: int
    val: int
    expected_positives: int
    expected_negatives: int  # near-negatives included

    @property
    def all_negatives(self) -> int:
        return self.negatives + self.near_negatives

    @property
    def matches(self) -> bool:
        return (self.positives, self.all_negatives) == (
            self.expected_positives,
            self.expected_negatives,
        )

    @property
    def without_negatives(self) -> bool:
        return self.expected_positives > 0 and self.all_negatives == 0


@dataclass(frozen=True)
class PairsStats:
    """What `drivelog pairs stats` prints."""

    dataset_root: Path
    config: dict[str, Any]
    split: dict[str, Any]
    sections: tuple[SectionStats, ...]

    @property
    def mismatches(self) -> tuple[SectionStats, ...]:
        return tuple(s for s in self.sections if not s.matches)

    @property
    def without_negatives(self) -> tuple[SectionStats, ...]:
        return tuple(s for s in self.sections if s.without_negatives)

    def total(self, name: str) -> int:
        return int(sum(getattr(s, name) for s in self.sections))

    def by_course(self) -> list[dict[str, Any]]:
        """One row per course: sections and the counts summed."""
        rows: dict[str, dict[str, Any]] = {}
        for s in self.sections:
            row = rows.setdefault(
                s.course_id,
                {
                    "course_id": s.course_id,
                    "augmentation": s.augmentation,
                    "runs": s.runs,
                    "sections": 0,
                    "positives": 0,
                    "negatives": 0,
                    "near_negatives": 0,
                    "train": 0,
                    "val": 0,
                    "expected": 0,
                    "matches": True,
                },
            )
            row["sections"] += 1
            for key in ("positives", "negatives", "near_negatives", "train", "val"):
                row[key] += getattr(s, key)
            row["expected"] += s.expected_positives + s.expected_negatives
            row["matches"] = row["matches"] and s.matches
        return list(rows.values())

    def formula(self) -> str:
        """docs/spec.md §5's check in its own words: courses x sections x (positives +
        negatives)."""
        courses = len({s.course_id for s in self.sections})
        if not courses:
            return "no sections"
        per_course = len(self.sections) / courses
        runs = float(np.mean([s.runs for s in self.sections]))
        found = self.total("positives") + self.total("all_negatives")
        expected = self.total("expected_positives") + self.total("expected_negatives")
        ratio = self.config.get("negatives_per_positive", 2)
        return (
            f"{courses} courses x {per_course:.1f} sections x ((6 x {runs:.1f} runs)^2 "
            f"positives + {ratio}x negatives) -> expected {expected:,}, found {found:,}"
        )


def pairs_stats(dataset_root: Path) -> PairsStats:
    """Count the pairs of a built dataset and check them against docs/spec.md §5's formula."""
    import pyarrow.parquet as pq

    root = Path(dataset_root)
    manifest = read_pairs_manifest(root)
    config = manifest.config
    split = manifest.data.get("split", {})
    sections = read_table(root / PAIRS_SECTIONS_PATH, PAIRS_SECTIONS_COLUMNS, REBUILD_HINT)
    columns = ["course_id", "section_index", "kind", "split"]
    counts: dict[tuple[str, int], dict[str, int]] = {}
    for entry in manifest.shards:
        table = pq.read_table(manifest.folder / entry.path, columns=columns)
        frame = table.to_pandas()
        grouped = frame.groupby(["course_id", "section_index", "kind", "split"]).size()
        for key, n in grouped.items():
            course, section, kind, part = cast("tuple[str, int, str, str]", key)
            slot = counts.setdefault((str(course), int(section)), {})
            slot[str(kind)] = slot.get(str(kind), 0) + int(n)
            slot[str(part)] = slot.get(str(part), 0) + int(n)
    val_runs = {k: set(v) for k, v in split.get("val_runs", {}).items()}
    reach_back = bool(config.get("negatives_reach_back", False))
    lead = int(config.get("positive_lead", 0))
    ratio = int(config.get("negatives_per_positive", 2))
    out = []
    for key, rows in sections.groupby(["course_id", "section_index"], sort=True):
        course_id, j = cast("tuple[str, int]", key)
        source = str(rows["source_course_id"].iloc[0])
        groups = [rows]
        if split.get("mode") == "run":
            held = rows["run_id"].isin(val_runs.get(source, set()))
            groups = [g for g in (rows[~held], rows[held]) if len(g)]
        expected_pos = expected_neg = 0
        for group in groups:
            pos, neg = expected_counts(
                stop=group["stop_frame"].to_numpy(),
                end_start=group["end_start_frame"].to_numpy(),
                start=group["start_frame"].to_numpy(),
                buffer_start=group["buffer_start_frame"].to_numpy(),
                negatives_per_positive=ratio,
                reach_back=reach_back,
                positive_lead=lead,
            )
            expected_pos += pos
            expected_neg += neg
        found = counts.get((str(course_id), int(j)), {})
        body = rows["buffer_start_frame"].to_numpy() - rows["start_frame"].to_numpy()
        out.append(
            SectionStats(
                course_id=str(course_id),
                source_course_id=source,
                augmentation=str(rows["augmentation"].iloc[0]),
                section_index=int(j),
                direction=str(rows["direction"].iloc[0]),
                runs=len(rows),
                longest_body_frames=int(body.max()),
                positives=found.get(PairKind.POSITIVE.value, 0),
                negatives=found.get(PairKind.NEGATIVE.value, 0),
                near_negatives=found.get(PairKind.NEAR_NEGATIVE.value, 0),
                train=found.get(Split.TRAIN.value, 0),
                val=found.get(Split.VAL.value, 0),
                expected_positives=expected_pos,
                expected_negatives=expected_neg,
            )
        )
    return PairsStats(dataset_root=root, config=config, split=split, sections=tuple(out))
