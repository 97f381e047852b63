"""The docs/spec.md §5 pair builder as a pure function: counts, windows, near-negatives, batches,
splits."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.contracts.shards import Augmentation
from drivelog.errors import PairsError
from drivelog.pairs.augment import augment_sections
from drivelog.pairs.config import PairsConfig, SplitMode
from drivelog.pairs.index import (
    NEAR_NEGATIVE,
    NEGATIVE,
    POSITIVE,
    VAL,
    build_pair_index,
    expected_counts,
    group_pairs,
    negative_windows,
    plan_split,
    reference_windows,
    section_pairs,
)


def _section(start: int, n: int, end: int = 15, buffer: int = 10) -> tuple[int, int, int, int]:
    """(start, stop, end_start, buffer_start) of a section of ``n`` frames."""
    stop = start + n
    end_start = max(start, stop - end)
    return start, stop, end_start, max(start, end_start - buffer)


def _arrays(sections: list[tuple[int, int, int, int]]) -> dict[str, np.ndarray]:
    table = np.array(sections, dtype=np.int64).reshape(-1, 4)
    return {
        "start": table[:, 0],
        "stop": table[:, 1],
        "end_start": table[:, 2],
        "buffer_start": table[:, 3],
    }


def _pairs(sections: list[tuple[int, int, int, int]], seed: int = 0, **kw: object):
    return section_pairs(**_arrays(sections), rng=np.random.default_rng(seed), **kw)  # type: ignore[arg-type]


def test_a_15_frame_end_holds_6_reference_windows() -> None:
    run, start = reference_windows(np.array([100]), np.array([115]))
    assert run.tolist() == [0] * 6
    assert start.tolist() == [100, 101, 102, 103, 104, 105]


@pytest.mark.parametrize("runs", [1, 2, 3, 4])
def test_hand_computed_counts(runs: int) -> None:
    # a 60-frame section: end 45..60 (6 windows a run), buffer 35..45, body 0..35
    pairs = _pairs([_section(0, 60)] * runs)
    positives = int((pairs.kind == POSITIVE).sum())
    negatives = int((pairs.kind != POSITIVE).sum())
    assert positives == (6 * runs) ** 2
    assert negatives == 2 * (6 * runs) ** 2
    assert (positives, negatives) == expected_counts(
        **dict(_arrays([_section(0, 60)] * runs).items()),
        negatives_per_positive=2,
        reach_back=False,
    )


def test_three_runs_give_324_positives_and_648_negatives() -> None:
    pairs = _pairs([_section(0, 80), _section(10, 70), _section(5, 90)])
    assert int((pairs.kind == POSITIVE).sum()) == 324
    assert int((pairs.kind != POSITIVE).sum()) == 648


def test_positives_are_all_combinations_of_end_windows() -> None:
    sections = [_section(0, 40), _section(0, 50)]
    pairs = _pairs(sections)
    pos = pairs.kind == POSITIVE
    combos = set(
        zip(
            pairs.ref_row[pos].tolist(),
            pairs.ref_start[pos].tolist(),
            pairs.test_row[pos].tolist(),
            pairs.test_start[pos].tolist(),
            strict=True,
        )
    )
    windows = [(0, s) for s in range(25, 31)] + [(1, s) for s in range(35, 41)]
    assert combos == {(a, b, c, d) for a, b in windows for c, d in windows}


def test_positive_lead_adds_test_windows_that_enter_the_end() -> None:
    # two runs of a 60-frame section: end 45..60, references start 45..50; with a lead of 4 the
    # positives' test windows start 41..50 (at least 6 of their 10 frames in the end)
    sections = [_section(0, 60), _section(0, 60)]
    pairs = _pairs(sections, positive_lead=4)
    pos = pairs.kind == POSITIVE
    assert sorted(set(pairs.ref_start[pos].tolist())) == list(range(45, 51))
    assert sorted(set(pairs.test_start[pos].tolist())) == list(range(41, 51))
    assert int(pos.sum()) == (6 * 2) * (10 * 2)
    assert int((~pos).sum()) == 2 * int(pos.sum())
    assert (int(pos.sum()), int((~pos).sum())) == expected_counts(
        **_arrays(sections), negatives_per_positive=2, reach_back=False, positive_lead=4
    )
    # negatives still end before the training buffer (35), far from the early positives
    assert int((pairs.test_start[~pos] + 9).max()) < 35


def test_positive_lead_never_starts_a_window_before_the_section() -> None:
    pairs = _pairs([_section(100, 18)], positive_lead=9)  # end 103..118, section from 100
    pos = pairs.kind == POSITIVE
    assert int(pairs.test_start[pos].min()) == 100


def test_positive_lead_0_is_the_spec_pairing() -> None:
    sections = [_section(0, 80), _section(10, 70), _section(5, 90)]
    a, b = _pairs(sections), _pairs(sections, positive_lead=0)
    for name in ("ref_row", "ref_start", "test_row", "test_start", "kind"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


def test_positive_lead_must_leave_a_frame_in_the_end() -> None:
    with pytest.raises(PairsError, match=r"positive lead must be 0\.\.9"):
        PairsConfig(positive_lead=10)


def test_every_reference_window_gets_twice_its_positives_in_negatives() -> None:
    pairs = _pairs([_section(0, 60)] * 3)
    neg = pairs.kind != POSITIVE
    keys, counts = np.unique(
        np.stack([pairs.ref_row[neg], pairs.ref_start[neg]]), axis=1, return_counts=True
    )
    assert keys.shape[1] == 18
    assert set(counts.tolist()) == {36}


section_lengths = st.lists(st.integers(min_value=0, max_value=120), min_size=1, max_size=4)


@settings(max_examples=60, deadline=None)
@given(lengths=section_lengths, offset=st.integers(0, 50), reach_back=st.booleans())
def test_windows_stay_where_spec_5_puts_them(
    lengths: list[int], offset: int, reach_back: bool
) -> None:
    sections = [_section(offset, n) for n in lengths]
    arrays = _arrays(sections)
    pairs = _pairs(sections, reach_back=reach_back)
    pos = pairs.kind == POSITIVE
    for run_col, start_col in (("ref_row", "ref_start"), ("test_row", "test_start")):
        run = getattr(pairs, run_col)[pos]
        start = getattr(pairs, start_col)[pos]
        assert (start >= arrays["end_start"][run]).all()
        assert (start + 10 <= arrays["stop"][run]).all()
    # references of negatives are end windows too; test windows never touch buffer or end
    neg = ~pos
    run = pairs.test_row[neg]
    start = pairs.test_start[neg]
    assert (start + 10 <= arrays["buffer_start"][run]).all()
    first = np.maximum(arrays["start"][run] - 9, 0) if reach_back else arrays["start"][run]
    assert (start >= first).all()
    assert (start + 9 >= arrays["start"][run]).all()
    assert (pairs.ref_start[neg] >= arrays["end_start"][pairs.ref_row[neg]]).all()
    # near-negative <=> last frame within 15 before the buffer
    last = start + 9
    near = last >= arrays["buffer_start"][run] - 15
    assert np.array_equal(pairs.kind[neg] == NEAR_NEGATIVE, near)
    assert (len(pairs.kind[pos]), len(pairs.kind[neg])) == expected_counts(
        **arrays, negatives_per_positive=2, reach_back=reach_back
    )


@settings(max_examples=60, deadline=None)
@given(
    groups=st.lists(section_lengths, min_size=1, max_size=6),
    weight=st.sampled_from([1.0, 2.0, 1.7, 0.3]),
    seed=st.integers(0, 1000),
)
def test_many_groups_at_once_keep_every_pair_in_its_group(
    groups: list[list[int]], weight: float, seed: int
) -> None:
    rows = [(g, _section(5 * g, n)) for g, lengths in enumerate(groups) for n in lengths]
    group = np.array([g for g, _ in rows])
    arrays = _arrays([r for _, r in rows])
    pairs = group_pairs(group=group, rng=np.random.default_rng(seed), near_weight=weight, **arrays)
    assert np.array_equal(group[pairs.ref_row], pairs.group)
    assert np.array_equal(group[pairs.test_row], pairs.group)
    neg = pairs.kind != POSITIVE
    assert (pairs.test_start[neg] + 10 <= arrays["buffer_start"][pairs.test_row[neg]]).all()
    assert (pairs.test_start[neg] >= arrays["start"][pairs.test_row[neg]]).all()
    for g in range(len(groups)):
        mine = group == g
        expected = expected_counts(
            **{k: v[mine] for k, v in arrays.items()}, negatives_per_positive=2, reach_back=False
        )
        in_group = pairs.group == g
        assert (int((in_group & ~neg).sum()), int((in_group & neg).sum())) == expected


def test_short_bodies_give_no_negatives_unless_reaching_back() -> None:
    # 30 frames: end 15..30, buffer 5..15, body 0..5: no room for a 10-frame window
    sections = [_section(40, 30)] * 3
    assert int((_pairs(sections).kind != POSITIVE).sum()) == 0
    pairs = _pairs(sections, reach_back=True)
    neg = pairs.kind != POSITIVE
    assert int(neg.sum()) == 648
    starts = set(pairs.test_start[neg].tolist())
    assert starts <= set(range(31, 36))  # last frame in the body 40..45
    first_section = [_section(0, 30)]
    run, start, _ = negative_windows(
        np.array([first_section[0][0]]),
        np.array([first_section[0][3]]),
        near_frames=15,
        reach_back=True,
    )
    assert (start >= 0).all()
    del run


def test_near_negatives_are_drawn_twice_as_often() -> None:
    # body 0..100: windows starting 0..90; near = last frame in 85..99 -> starts 76..90 (15)
    sections = [_section(0, 125)] * 3
    counts_weighted = np.zeros(91)
    counts_plain = np.zeros(91)
    for seed in range(12):
        for weight, tally in ((2.0, counts_weighted), (1.0, counts_plain)):
            pairs = _pairs(sections, seed=seed, near_weight=weight)
            neg = pairs.kind != POSITIVE
            np.add(tally, np.bincount(pairs.test_start[neg], minlength=91), out=tally)
    near = np.arange(91) >= 76
    ratio = counts_weighted[near].mean() / counts_weighted[~near].mean()
    plain = counts_plain[near].mean() / counts_plain[~near].mean()
    assert 1.8 < ratio < 2.2
    assert 0.9 < plain < 1.1
    assert set(np.unique(_pairs(sections).kind).tolist()) == {POSITIVE, NEGATIVE, NEAR_NEGATIVE}


def _synthetic_sections(
    courses: int, runs: int, sections: int, *, seed: int = 0, frames: int = 60
) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    directions = ["straight", "left", "straight", "right"]
    for c in range(courses):
        for r in range(runs):
            start = 0
            for j in range(sections):
                n = frames + int(rng.integers(0, 20))
                stop = start + n
                rows.append(
                    {
                        "course_id": f"c{c:02d}",
                        "run_id": f"r{r}",
                        "section_index": j,
                        "direction": directions[j % 4],
                        "start_frame": start,
                        "stop_frame": stop,
                        "start_time_ns": start,
                        "end_time_ns": stop - 1,
                        "end_start_frame": stop - 15,
                        "buffer_start_frame": stop - 25,
                        "n_frames": n,
                    }
                )
                start = stop
    return pd.DataFrame(rows)


def _runs(sections: pd.DataFrame) -> dict[str, list[str]]:
    return {
        str(c): sorted(g["run_id"].unique()) for c, g in sections.groupby("course_id", sort=True)
    }


def _index(sections: pd.DataFrame, config: PairsConfig, variants=(Augmentation.NONE,)):
    plan = plan_split(
        _runs(sections), mode=config.split_mode, fraction=config.val_fraction, seed=config.seed
    )
    return build_pair_index(augment_sections(sections, variants), config=config, plan=plan), plan


def test_paper_scale_count_is_about_300_000() -> None:
    sections = _synthetic_sections(13, 3, 12)
    (index, summaries), _ = _index(
        sections, PairsConfig(val_fraction=0.0), (Augmentation.NONE, Augmentation.MIRROR)
    )
    assert len(index) == 13 * 2 * 12 * (324 + 648) == 303_264
    assert len(summaries) == 13 * 2 * 12
    assert index.n_batches == 13 * 2 * 12 * -(-972 // 8)  # one section per batch, 8 a batch
    assert len(index.course_ids) == 26


def test_batches_hold_up_to_8_pairs_of_one_section_of_one_course() -> None:
    sections = _synthetic_sections(3, 3, 4)
    (index, _), _ = _index(sections, PairsConfig(), (Augmentation.NONE, Augmentation.MIRROR))
    frame = pd.DataFrame(
        {
            "batch": index.batch_id,
            "course": index.course,
            "section": index.section_index,
            "split": index.split,
            "label": index.label,
        }
    )
    per_batch = frame.groupby("batch").agg(
        courses=("course", "nunique"),
        sections=("section", "nunique"),
        splits=("split", "nunique"),
        size=("label", "size"),
        positives=("label", "sum"),
    )
    assert (per_batch[["courses", "sections", "splits"]] == 1).all().all()
    assert per_batch["size"].max() == 8
    assert np.array_equal(per_batch.index.to_numpy(), np.arange(index.n_batches))
    assert np.all(np.diff(index.batch_id) >= 0)  # rows in batch order
    mixed = (per_batch["positives"] > 0) & (per_batch["positives"] < per_batch["size"])
    assert mixed.mean() > 0.5  # positives and negatives shuffled together


def test_same_seed_same_index_other_seed_other_negatives() -> None:
    sections = _synthetic_sections(2, 3, 3)
    (a, _), _ = _index(sections, PairsConfig(seed=1))
    (b, _), _ = _index(sections, PairsConfig(seed=1))
    (c, _), _ = _index(sections, PairsConfig(seed=2))
    for name in ("course", "kind", "ref_run", "ref_start", "test_run", "test_start", "batch_id"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.test_start, c.test_start)


def test_the_order_sections_arrive_in_does_not_matter() -> None:
    sections = _synthetic_sections(2, 3, 3)
    (a, _), _ = _index(sections, PairsConfig())
    (b, _), _ = _index(sections.sample(frac=1.0, random_state=3), PairsConfig())
    assert np.array_equal(a.test_start, b.test_start)
    assert np.array_equal(a.batch_id, b.batch_id)


def test_random_split_holds_out_15_percent_of_pairs() -> None:
    sections = _synthetic_sections(2, 3, 3)
    (index, _), plan = _index(sections, PairsConfig())
    assert plan.mode is SplitMode.RANDOM
    assert int((index.split == VAL).sum()) == round(0.15 * len(index))


def test_run_split_never_mixes_train_and_val_runs() -> None:
    sections = _synthetic_sections(3, 4, 3)
    config = PairsConfig(split="run")
    (index, _), plan = _index(sections, config, (Augmentation.NONE, Augmentation.MIRROR))
    val_runs = {(c, r) for c, runs in plan.val_runs.items() for r in runs}
    assert all(len(runs) == 1 for runs in plan.val_runs.values())  # 15 % of 4 -> 1
    course = np.array(index.course_ids)[index.course]
    source = np.array([c.split("+")[0] for c in course])
    ref = np.array(
        [(s, index.run_ids[r]) in val_runs for s, r in zip(source, index.ref_run, strict=False)]
    )
    test = np.array(
        [(s, index.run_ids[r]) in val_runs for s, r in zip(source, index.test_run, strict=False)]
    )
    is_val = index.split == VAL
    assert np.array_equal(ref, is_val)
    assert np.array_equal(test, is_val)
    # pairs are built within each group: (6 x 3)^2 train positives, (6 x 1)^2 val, per section
    pos = index.kind == POSITIVE
    per_section = 3 * 2 * 3  # courses x variants x sections
    assert int((pos & ~is_val).sum()) == per_section * 18**2
    assert int((pos & is_val).sum()) == per_section * 6**2


def test_course_split_holds_out_whole_courses_with_their_augmented_copies() -> None:
    sections = _synthetic_sections(7, 2, 2)
    config = PairsConfig(split="course")
    (index, _), plan = _index(sections, config, (Augmentation.NONE, Augmentation.MIRROR))
    assert len(plan.val_courses) == 1  # round(0.15 * 7)
    course = np.array(index.course_ids)[index.course]
    source = np.array([c.split("+")[0] for c in course])
    assert np.array_equal(np.isin(source, plan.val_courses), index.split == VAL)


def test_split_errors_say_what_to_do() -> None:
    one_course = _synthetic_sections(1, 3, 2)
    with pytest.raises(PairsError, match="--split course needs at least 2 courses"):
        plan_split(_runs(one_course), mode=SplitMode.COURSE, fraction=0.15, seed=0)
    one_run = _synthetic_sections(2, 1, 2)
    with pytest.raises(PairsError, match="--split run needs a course with at least 2 ok runs"):
        plan_split(_runs(one_run), mode=SplitMode.RUN, fraction=0.15, seed=0)
    plan = plan_split(_runs(one_run), mode=SplitMode.RUN, fraction=0.0, seed=0)
    assert not any(plan.val_runs.values())


def test_runs_with_different_section_counts_are_refused() -> None:
    sections = _synthetic_sections(1, 3, 3)
    sections = sections[~((sections["run_id"] == "r2") & (sections["section_index"] == 2))]
    with pytest.raises(PairsError, match=r"different numbers of sections \(r0: 3, r1: 3, r2: 2\)"):
        _index(sections, PairsConfig())


def test_runs_with_different_directions_are_refused() -> None:
    sections = _synthetic_sections(1, 2, 2)
    sections.loc[(sections["run_id"] == "r1") & (sections["section_index"] == 1), "direction"] = (
        "right"
    )
    with pytest.raises(PairsError, match="run 'r1' has the section sequence straight right"):
        _index(sections, PairsConfig())
