"""The pair builder of docs/spec.md §5, vectorised in numpy: sections in, an index of pairs out.

For each course, each section j, over the course's runs (a *group*: all ok runs, or with
``--split run`` the train runs and the val runs separately):

- reference windows: every 10-frame window inside section j's end (15 frames -> 6 per run);
- positives: every (reference, test) combination of those windows, any run of the group
  (``(6 * runs)^2``: 324 with 3 runs); with ``positive_lead`` L > 0 the test window of a positive
  may also end up to L frames earlier (at least 10 - L of its frames in the end), as the live
  windows the vehicle sees while it enters the end do (``6 * runs * (6 + L) * runs`` positives);
- negatives: ``negatives_per_positive`` (2) per positive, each reference window paired with test
  windows drawn at random (with replacement) from the section's body: from the section start up to
  the training buffer, never inside it, any run of the group. A *near-negative* is one whose last
  frame lies within ``near_negative_frames`` (15) before the buffer; with the ``near-neg``
  augmenter those are drawn ``near_negative_weight`` (2) times as often as the others;
- with ``negatives_reach_back`` a negative window may start in the previous section as long as its
  last frame lies in this section's body (the windows seen just after a task switch).

Batches hold up to ``batch_size`` (8) pairs of ONE section of one course and one split,
positives and negatives shuffled together. Everything is seeded: the same sections and config give
the same index, whatever the order the courses are processed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog.contracts.shards import WINDOW_FRAMES, Augmentation, PairKind, Split
from drivelog.errors import PairsError
from drivelog.pairs.augment import stable_rng
from drivelog.pairs.config import Augmenter, PairsConfig, SplitMode

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    import pandas as pd
    import pyarrow as pa

KINDS: Final = (PairKind.POSITIVE, PairKind.NEGATIVE, PairKind.NEAR_NEGATIVE)
SPLITS: Final = (Split.TRAIN, Split.VAL)
AUGMENTATIONS: Final = tuple(Augmentation)
POSITIVE, NEGATIVE, NEAR_NEGATIVE = 0, 1, 2
TRAIN, VAL = 0, 1


def window_starts(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every window start ``s`` with ``first[r] <= s <= last[r]``, for each run ``r``.

    Returns (run position, start) as int64 arrays, runs in order, starts ascending.
    """
    first = np.asarray(first, dtype=np.int64)
    last = np.asarray(last, dtype=np.int64)
    counts = np.maximum(last - first + 1, 0)
    run = np.repeat(np.arange(first.shape[0], dtype=np.int64), counts)
    offsets = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(
        np.cumsum(counts) - counts, counts
    )
    return run, first[run] + offsets


def reference_windows(
    end_start: np.ndarray, stop: np.ndarray, window: int = WINDOW_FRAMES
) -> tuple[np.ndarray, np.ndarray]:
    """Windows ``[s, s + window)`` inside each run's section end ``[end_start, stop)``."""
    return window_starts(np.asarray(end_start), np.asarray(stop) - window)


def positive_test_windows(
    start: np.ndarray,
    end_start: np.ndarray,
    stop: np.ndarray,
    *,
    lead: int = 0,
    window: int = WINDOW_FRAMES,
) -> tuple[np.ndarray, np.ndarray]:
    """Test windows of positives: those inside the end, and with ``lead`` those ending up to
    ``lead`` frames before its last window does (never starting before the section's start)."""
    end_start = np.asarray(end_start, dtype=np.int64)
    first = np.maximum(end_start - lead, np.asarray(start, dtype=np.int64)) if lead else end_start
    return window_starts(first, np.asarray(stop) - window)


def negative_windows(
    start: np.ndarray,
    buffer_start: np.ndarray,
    *,
    near_frames: int,
    reach_back: bool = False,
    window: int = WINDOW_FRAMES,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate negative windows of each run: (run position, start, is near-negative).

    A window lies wholly before the buffer (its last frame < ``buffer_start``) and starts at the
    section start, or with ``reach_back`` up to ``window - 1`` frames before it (frame >= 0).
    """
    start = np.asarray(start, dtype=np.int64)
    buffer_start = np.asarray(buffer_start, dtype=np.int64)
    first = np.maximum(start - (window - 1), 0) if reach_back else start
    run, s = window_starts(first, buffer_start - window)
    last_frame = s + window - 1
    near = last_frame >= buffer_start[run] - near_frames
    return run, s, near


@dataclass(frozen=True, slots=True)
class GroupPairs:
    """Pairs of many groups (one group = one section of one course over one set of runs).

    ``ref_row`` / ``test_row`` index the input rows (one row = one run of one group).
    """

    group: np.ndarray  # int64: the group of each pair
    ref_row: np.ndarray
    ref_start: np.ndarray
    test_row: np.ndarray
    test_start: np.ndarray
    kind: np.ndarray  # int8 codes into KINDS

    def __len__(self) -> int:
        return int(self.kind.shape[0])


def _ranks(counts: np.ndarray) -> np.ndarray:
    """``[0..counts[0]), [0..counts[1]), ...`` concatenated."""
    total = int(counts.sum())
    ranks: np.ndarray = np.arange(total, dtype=np.int64) - np.repeat(
        np.cumsum(counts) - counts, counts
    )
    return ranks


def group_pairs(
    *,
    group: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    end_start: np.ndarray,
    buffer_start: np.ndarray,
    rng: np.random.Generator,
    negatives_per_positive: int = 2,
    near_frames: int = 15,
    near_weight: float = 1.0,
    reach_back: bool = False,
    positive_lead: int = 0,
    window: int = WINDOW_FRAMES,
) -> GroupPairs:
    """docs/spec.md §5 for every group at once: all positives, then ``negatives_per_positive`` x as
    many negatives, each reference window getting the same number of them.

    Rows are (group, run) with ``group`` ascending, dense from 0. Test windows of negatives are
    drawn with replacement from the group's candidates, near-negatives with ``near_weight``: one
    uniform draw per negative, located in the cumulative weights of all candidates (groups are
    contiguous there, so a draw inside a group's weight range lands on one of its candidates).
    """
    group = np.asarray(group, dtype=np.int64)
    n_groups = int(group[-1]) + 1 if group.size else 0
    ref_row, ref_start = reference_windows(end_start, stop, window)
    ref_group = group[ref_row]
    # positives: every (reference, test) combination inside the group
    if positive_lead:
        test_row, test_start = positive_test_windows(
            start, end_start, stop, lead=positive_lead, window=window
        )
    else:  # docs/spec.md's pairing: the test windows are the reference windows
        test_row, test_start = ref_row, ref_start
    tests_per_group = np.bincount(group[test_row], minlength=n_groups)
    first_test = np.cumsum(tests_per_group) - tests_per_group
    repeats = tests_per_group[ref_group]
    pos_ref = np.repeat(np.arange(ref_row.shape[0]), repeats)
    pos_test = first_test[ref_group[pos_ref]] + _ranks(repeats)
    # negatives: candidates of each group, drawn by weight
    cand_row, cand_start, cand_near = negative_windows(
        start, buffer_start, near_frames=near_frames, reach_back=reach_back, window=window
    )
    cand_group = group[cand_row]
    weights = np.where(cand_near, near_weight, 1.0)
    cumulative = np.cumsum(weights)
    group_weight = np.bincount(cand_group, weights=weights, minlength=n_groups)
    group_base = np.cumsum(group_weight) - group_weight
    cand_count = np.bincount(cand_group, minlength=n_groups)
    cand_first = np.cumsum(cand_count) - cand_count
    draws = np.where(cand_count[ref_group] > 0, negatives_per_positive * repeats, 0)
    neg_ref = np.repeat(np.arange(ref_row.shape[0]), draws)
    g = ref_group[neg_ref]
    u = group_base[g] + rng.random(neg_ref.shape[0]) * group_weight[g]
    pick = np.searchsorted(cumulative, u, side="right")
    pick = np.clip(pick, cand_first[g], cand_first[g] + cand_count[g] - 1)
    kind = np.concatenate(
        [
            np.full(pos_ref.shape[0], POSITIVE, dtype=np.int8),
            np.where(cand_near[pick], NEAR_NEGATIVE, NEGATIVE).astype(np.int8),
        ]
    )
    return GroupPairs(
        group=np.concatenate([ref_group[pos_ref], g]),
        ref_row=np.concatenate([ref_row[pos_ref], ref_row[neg_ref]]),
        ref_start=np.concatenate([ref_start[pos_ref], ref_start[neg_ref]]),
        test_row=np.concatenate([test_row[pos_test], cand_row[pick]]),
        test_start=np.concatenate([test_start[pos_test], cand_start[pick]]),
        kind=kind,
    )


def section_pairs(
    *,
    start: np.ndarray,
    stop: np.ndarray,
    end_start: np.ndarray,
    buffer_start: np.ndarray,
    rng: np.random.Generator,
    **options: Any,
) -> GroupPairs:
    """`group_pairs` for one section: arrays hold one value per run (rows = run positions)."""
    n = np.asarray(start).shape[0]
    return group_pairs(
        group=np.zeros(n, dtype=np.int64),
        start=start,
        stop=stop,
        end_start=end_start,
        buffer_start=buffer_start,
        rng=rng,
        **options,
    )


@dataclass(frozen=True)
class PairIndex:
    """All pairs of a dataset, in batch order; strings as codes into the tuples."""

    course_ids: tuple[str, ...]
    run_ids: tuple[str, ...]
    course: np.ndarray  # int32 code into course_ids
    augmentation: np.ndarray  # int8 code into AUGMENTATIONS
    section_index: np.ndarray  # int32
    kind: np.ndarray  # int8 code into KINDS
    ref_run: np.ndarray  # int32 code into run_ids
    ref_start: np.ndarray  # int32
    test_run: np.ndarray  # int32
    test_start: np.ndarray  # int32
    split: np.ndarray  # int8 code into SPLITS
    batch_id: np.ndarray  # int64

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    @property
    def label(self) -> np.ndarray:
        label: np.ndarray = (self.kind == POSITIVE).astype(np.int8)
        return label

    @property
    def n_batches(self) -> int:
        return int(self.batch_id[-1]) + 1 if len(self) else 0

    def to_arrow(self, begin: int = 0, end: int | None = None) -> pa.Table:
        """Rows ``[begin, end)`` as a table with ``PAIR_SHARD_COLUMNS`` (no metadata)."""
        import pyarrow as pa

        from drivelog.contracts.shards import PAIR_SHARD_COLUMNS
        from drivelog.contracts.tables import arrow_schema

        stop = len(self) if end is None else end
        window = slice(begin, stop)

        def strings(codes: np.ndarray, values: Sequence[str]) -> pa.Array:
            dictionary = pa.DictionaryArray.from_arrays(
                pa.array(codes[window].astype(np.int32)), pa.array(list(values), pa.string())
            )
            return dictionary.cast(pa.string())

        columns: dict[str, Any] = {
            "pair_id": pa.array(np.arange(begin, stop, dtype=np.int64)),
            "batch_id": pa.array(self.batch_id[window].astype(np.int64)),
            "split": strings(self.split, [s.value for s in SPLITS]),
            "course_id": strings(self.course, self.course_ids),
            "section_index": pa.array(self.section_index[window].astype(np.int32)),
            "label": pa.array(self.label[window]),
            "kind": strings(self.kind, [k.value for k in KINDS]),
            "augmentation": strings(self.augmentation, [a.value for a in AUGMENTATIONS]),
            "ref_run": strings(self.ref_run, self.run_ids),
            "ref_start": pa.array(self.ref_start[window].astype(np.int32)),
            "test_run": strings(self.test_run, self.run_ids),
            "test_start": pa.array(self.test_start[window].astype(np.int32)),
        }
        schema = arrow_schema(PAIR_SHARD_COLUMNS)
        return pa.Table.from_arrays([columns[f.name] for f in schema], schema=schema)


@dataclass(frozen=True, slots=True)
class SplitPlan:
    """Which runs or courses are held out (recorded in the pairs manifest)."""

    mode: SplitMode
    val_fraction: float
    val_runs: Mapping[str, tuple[str, ...]]  # source course -> its val runs (mode run)
    val_courses: tuple[str, ...]  # source courses held out (mode course)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode.value,
            "val_fraction": self.val_fraction,
            "val_runs": {k: list(v) for k, v in sorted(self.val_runs.items())},
            "val_courses": list(self.val_courses),
        }


def _held_out_count(n: int, fraction: float) -> int:
    """How many of ``n`` to hold out: at least one, never all, none when fraction is 0."""
    if fraction <= 0 or n < 2:
        return 0
    return min(n - 1, max(1, round(fraction * n)))


def plan_split(
    runs_by_course: Mapping[str, Sequence[str]], *, mode: SplitMode, fraction: float, seed: int
) -> SplitPlan:
    """Choose the held-out runs (per source course) or courses, seeded."""
    val_runs: dict[str, tuple[str, ...]] = {}
    val_courses: tuple[str, ...] = ()
    if mode is SplitMode.RUN:
        for course in sorted(runs_by_course):
            runs = sorted(runs_by_course[course])
            k = _held_out_count(len(runs), fraction)
            order = stable_rng(seed, "split-run", course).permutation(len(runs))
            val_runs[course] = tuple(sorted(runs[i] for i in order[:k]))
        if fraction > 0 and not any(val_runs.values()):
            raise PairsError(
                "--split run needs a course with at least 2 ok runs to hold one out; "
                "use --split random, or record more runs"
            )
    elif mode is SplitMode.COURSE:
        courses = sorted(runs_by_course)
        k = _held_out_count(len(courses), fraction)
        if fraction > 0 and k == 0:
            raise PairsError(
                f"--split course needs at least 2 courses, the dataset has {len(courses)}; "
                "use --split run or --split random"
            )
        order = stable_rng(seed, "split-course").permutation(len(courses))
        val_courses = tuple(sorted(courses[i] for i in order[:k]))
    return SplitPlan(mode, fraction, val_runs, val_courses)


@dataclass(frozen=True, slots=True)
class SectionSummary:
    """What the builder made of one section of one course and group (for stats and reports)."""

    course_id: str
    section_index: int
    direction: str
    group: str  # "all", or train / val with --split run
    runs: int
    reference_windows: int
    positives: int
    negatives: int
    near_negatives: int
    longest_body_frames: int  # frames from section start to buffer start, longest run


def _check_course(
    course_id: str, runs: np.ndarray, sections: np.ndarray, directions: np.ndarray
) -> None:
    """Every run of a course (group) has the same sections, in the same directions."""
    names, counts = np.unique(runs, return_counts=True)
    if len(set(counts.tolist())) != 1:
        detail = ", ".join(f"{r}: {n}" for r, n in zip(names, counts, strict=True))
        raise PairsError(
            f"course {course_id!r}: its ok runs have different numbers of sections ({detail}); "
            "re-run `drivelog label`, which marks such runs inconsistent"
        )
    n = int(counts[0])
    table = directions.reshape(len(names), n)
    if not np.array_equal(sections.reshape(len(names), n), np.tile(np.arange(n), (len(names), 1))):
        raise PairsError(f"course {course_id!r}: section indexes are not 0..{n - 1} in every run")
    for k in range(1, len(names)):
        if not np.array_equal(table[k], table[0]):
            raise PairsError(
                f"course {course_id!r}: run {names[k]!r} has the section sequence "
                f"{' '.join(table[k])}, run {names[0]!r} has {' '.join(table[0])}; "
                "re-run `drivelog label`, which marks such runs inconsistent"
            )


def build_pair_index(
    sections: pd.DataFrame, *, config: PairsConfig, plan: SplitPlan
) -> tuple[PairIndex, list[SectionSummary]]:
    """Pairs of every course (augmented ones included) from its sections (``PAIRS_SECTIONS``).

    ``sections`` holds the sections of the runs to pair (status ok) of every course.
    """
    if sections.empty:
        raise PairsError("no sections to pair (no run has status ok); re-run `drivelog label`")
    near_weight = config.near_negative_weight if config.uses(Augmenter.NEAR_NEG) else 1.0
    course_ids = tuple(sorted(sections["course_id"].unique()))
    run_ids = tuple(sorted(sections["run_id"].unique()))
    course_code = {c: k for k, c in enumerate(course_ids)}
    run_code = {r: k for k, r in enumerate(run_ids)}
    course = sections["course_id"].map(course_code).to_numpy(dtype=np.int64)
    run = sections["run_id"].map(run_code).to_numpy(dtype=np.int64)
    source = sections["source_course_id"].to_numpy(dtype=object)
    section = sections["section_index"].to_numpy(dtype=np.int64)
    # group of runs: 1 = the val runs with --split run, else 0 (all runs together)
    held = np.zeros(len(sections), dtype=np.int64)
    if plan.mode is SplitMode.RUN:
        val = {(c, r) for c, runs in plan.val_runs.items() for r in runs}
        names = sections["run_id"].to_numpy(dtype=object)
        held = np.array([(s, r) in val for s, r in zip(source, names, strict=True)], np.int64)
    order = np.lexsort((section, run, held, course))
    course, run, held, section = course[order], run[order], held[order], section[order]
    columns = {
        name: sections[name].to_numpy(dtype=np.int64)[order]
        for name in ("start_frame", "stop_frame", "end_start_frame", "buffer_start_frame")
    }
    directions = sections["direction"].to_numpy(dtype=object)[order]
    source = source[order]
    augmentation = sections["augmentation"].to_numpy(dtype=object)[order]
    block = course * 2 + held
    bounds = np.flatnonzero(np.diff(block)) + 1
    run_names = np.array(run_ids, dtype=object)
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(block)], strict=True):
        _check_course(
            course_ids[course[lo]], run_names[run[lo:hi]], section[lo:hi], directions[lo:hi]
        )
    # rows ordered by (course, run group, section, run): one pairing group per section
    order = np.lexsort((run, section, held, course))
    course, run, held, section = course[order], run[order], held[order], section[order]
    columns = {name: values[order] for name, values in columns.items()}
    directions, source, augmentation = directions[order], source[order], augmentation[order]
    key = (course * 2 + held) * (int(section.max(initial=0)) + 1) + section
    new_group = np.r_[True, key[1:] != key[:-1]] if key.size else np.zeros(0, bool)
    group = np.cumsum(new_group) - 1
    pairs = group_pairs(
        group=group,
        start=columns["start_frame"],
        stop=columns["stop_frame"],
        end_start=columns["end_start_frame"],
        buffer_start=columns["buffer_start_frame"],
        rng=stable_rng(config.seed, "pairs"),
        negatives_per_positive=config.negatives_per_positive,
        near_frames=config.near_negative_frames,
        near_weight=near_weight,
        reach_back=config.negatives_reach_back,
        positive_lead=config.positive_lead,
    )
    first_row = np.flatnonzero(new_group)
    aug_code = {a.value: k for k, a in enumerate(AUGMENTATIONS)}
    group_aug = np.array([aug_code[a] for a in augmentation[first_row]], dtype=np.int8)
    group_split = np.where(held[first_row] == 1, VAL, TRAIN).astype(np.int8)
    if plan.mode is SplitMode.COURSE:
        held_courses = np.isin(source[first_row], list(plan.val_courses))
        group_split[held_courses] = VAL
    g = pairs.group
    table = {
        "course": course[first_row][g].astype(np.int32),
        "augmentation": group_aug[g],
        "section_index": section[first_row][g].astype(np.int32),
        "kind": pairs.kind,
        "ref_run": run[pairs.ref_row].astype(np.int32),
        "ref_start": pairs.ref_start.astype(np.int32),
        "test_run": run[pairs.test_row].astype(np.int32),
        "test_start": pairs.test_start.astype(np.int32),
        "split": group_split[g],
    }
    if plan.mode is SplitMode.RANDOM:
        table["split"] = _random_split(len(pairs), plan.val_fraction, config.seed)
    batch_id, batch_order = _batches(table, batch_size=config.batch_size, seed=config.seed)
    index = PairIndex(
        course_ids=course_ids,
        run_ids=run_ids,
        batch_id=batch_id,
        **{name: values[batch_order] for name, values in table.items()},
    )
    return index, _summaries(
        pairs, group, first_row, course_ids, course, held, section, directions, columns
    )


def _summaries(  # noqa: PLR0917 - private: the arrays of build_pair_index
    pairs: GroupPairs,
    group: np.ndarray,
    first_row: np.ndarray,
    course_ids: tuple[str, ...],
    course: np.ndarray,
    held: np.ndarray,
    section: np.ndarray,
    directions: np.ndarray,
    columns: dict[str, np.ndarray],
) -> list[SectionSummary]:
    n = first_row.shape[0]
    kinds = [np.bincount(pairs.group[pairs.kind == k], minlength=n) for k in range(len(KINDS))]
    ends = columns["stop_frame"] - columns["end_start_frame"]
    refs = np.bincount(group, weights=np.maximum(ends - WINDOW_FRAMES + 1, 0), minlength=n)
    body = columns["buffer_start_frame"] - columns["start_frame"]
    longest = np.full(n, np.iinfo(np.int64).min)
    np.maximum.at(longest, group, body)
    runs = np.bincount(group, minlength=n)
    out = []
    for k, row in enumerate(first_row.tolist()):
        if held[row]:
            name = Split.VAL.value
        else:
            name = Split.TRAIN.value if held[course == course[row]].any() else "all"
        out.append(
            SectionSummary(
                course_id=course_ids[course[row]],
                section_index=int(section[row]),
                direction=str(directions[row]),
                group=name,
                runs=int(runs[k]),
                reference_windows=int(refs[k]),
                positives=int(kinds[POSITIVE][k]),
                negatives=int(kinds[NEGATIVE][k] + kinds[NEAR_NEGATIVE][k]),
                near_negatives=int(kinds[NEAR_NEGATIVE][k]),
                longest_body_frames=int(longest[k]),
            )
        )
    return out


def _random_split(n: int, fraction: float, seed: int) -> np.ndarray:
    """``round(fraction * n)`` pairs chosen at random for validation (the paper's split)."""
    split = np.full(n, TRAIN, dtype=np.int8)
    held = round(fraction * n)
    split[stable_rng(seed, "split-random").permutation(n)[:held]] = VAL
    return split


def _batches(
    columns: Mapping[str, np.ndarray], *, batch_size: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """(batch ids in the new order, the order): pairs grouped by course, section and split,
    shuffled within the group, cut into batches of ``batch_size``."""
    n = int(columns["kind"].shape[0])
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # one int64 key: (course, section, split) group, then a random rank inside it
    group = (
        columns["course"].astype(np.int64) * (int(columns["section_index"].max()) + 1)
        + columns["section_index"]
    ) * 2 + columns["split"]
    key = group * n + stable_rng(seed, "batches").permutation(n)
    order = np.argsort(key)
    course = columns["course"][order]
    section = columns["section_index"][order]
    split = columns["split"][order]
    new_group = np.ones(n, dtype=bool)
    new_group[1:] = (
        (course[1:] != course[:-1]) | (section[1:] != section[:-1]) | (split[1:] != split[:-1])
    )
    group_start = np.maximum.accumulate(np.where(new_group, np.arange(n), 0))
    rank = np.arange(n) - group_start
    new_batch = new_group | (rank % batch_size == 0)
    batch_id = np.cumsum(new_batch, dtype=np.int64) - 1
    return batch_id, order


def expected_counts(
    *,
    stop: np.ndarray,
    end_start: np.ndarray,
    start: np.ndarray,
    buffer_start: np.ndarray,
    negatives_per_positive: int,
    reach_back: bool,
    positive_lead: int = 0,
    window: int = WINDOW_FRAMES,
) -> tuple[int, int]:
    """docs/spec.md §5's formula for one section over one group of runs: (positives, negatives).

    positives = (sum of reference windows over the runs) x (sum of positive test windows), e.g.
    (6 * 3)^2 = 324 (with ``positive_lead`` L: 6 * 3 * (6 + L) * 3);
    negatives = ``negatives_per_positive`` x positives, or 0 when no run has room for a negative.
    """
    refs = int(np.maximum(np.asarray(stop) - np.asarray(end_start) - window + 1, 0).sum())
    first = np.asarray(start) - (window - 1) if reach_back else np.asarray(start)
    first = np.maximum(first, 0)
    room = bool((np.asarray(buffer_start) - window - first >= 0).any())
    tests = refs
    if positive_lead:
        first_test = np.maximum(np.asarray(end_start) - positive_lead, np.asarray(start))
        tests = int(np.maximum(np.asarray(stop) - window - first_test + 1, 0).sum())
    positives = refs * tests
    return positives, negatives_per_positive * positives if room else 0
