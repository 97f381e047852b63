"""docs/spec.md §1 synchronisation: nearest-timestamp stereo pairing, zero-order hold, gaps; the
streaming synchroniser gives exactly what the array version gives."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.ingest.sync import (
    LATE,
    NO_CONTROL,
    UNMATCHED,
    SyncedFrame,
    Synchroniser,
    SyncLoss,
    count_gaps,
    estimate_period_ns,
    hold_latest,
    match_nearest,
    plan_frames,
)

PERIOD = 33_333_333
TOL = PERIOD // 2

times = st.lists(st.integers(min_value=0, max_value=3_000_000_000), max_size=60).map(
    lambda xs: np.array(sorted(xs), dtype=np.int64)
)


def test_pairs_nearest_within_tolerance() -> None:
    left = np.array([0, 100, 200, 300])
    right = np.array([5, 160, 290, 700])
    # 100's nearest right image (160) is 60 away, over the tolerance, and nearer to 200
    assert match_nearest(left, right, 50).tolist() == [0, -1, 1, 2]


def test_pairing_is_one_to_one_ties_go_to_the_earlier() -> None:
    left = np.array([0, 10])
    right = np.array([5])
    assert match_nearest(left, right, 10).tolist() == [0, -1]
    assert match_nearest(np.array([5]), np.array([0, 10]), 10).tolist() == [0]


@given(left=times, right=times, tolerance=st.integers(0, 400_000_000))
def test_pairs_are_mutual_nearest_neighbours(
    left: np.ndarray, right: np.ndarray, tolerance: int
) -> None:
    pairs = match_nearest(left, right, tolerance)
    matched = pairs[pairs >= 0]
    assert len(set(matched.tolist())) == matched.size  # one-to-one
    for i, j in enumerate(pairs):
        if j < 0:
            continue
        gap = abs(int(right[j]) - int(left[i]))
        assert gap <= tolerance
        assert gap == np.abs(right - left[i]).min()  # j is i's nearest
        assert gap == np.abs(left - right[j]).min()  # and i is j's nearest


def test_zero_order_hold_takes_the_latest_sample_at_or_before() -> None:
    frames = np.array([5, 10, 15, 30])
    controls = np.array([10, 20])
    assert hold_latest(frames, controls).tolist() == [-1, 0, 0, 1]


def test_gaps_count_the_frames_they_hide() -> None:
    t = np.array([0, 1, 2, 5, 6, 10]) * PERIOD
    assert count_gaps(t, PERIOD) == (2, 2 + 3)
    assert count_gaps(np.array([0, PERIOD, 2 * PERIOD]), PERIOD) == (0, 0)
    assert estimate_period_ns(t) == PERIOD


def test_plan_counts_unmatched_and_frames_without_control() -> None:
    left = np.arange(6) * PERIOD
    right = np.delete(left, 2) + 1_000_000
    controls = np.array([PERIOD + 5])
    plan = plan_frames([left, right], controls, None, TOL)
    assert plan.reference_index.tolist() == [3, 4, 5]  # 0 and 1 lack control, 2 lacks a right
    assert plan.unmatched == (1, 0)
    assert plan.frames_without_control == 2


def _stream(
    left: np.ndarray, right: np.ndarray, controls: np.ndarray, jitter: np.ndarray, reorder: int
) -> list[SyncedFrame | SyncLoss]:
    samples = [(int(t), 0, i) for i, t in enumerate(left)]
    samples += [(int(t), 1, i) for i, t in enumerate(right)]
    samples += [(int(t), -1, i) for i, t in enumerate(controls)]
    order = sorted(range(len(samples)), key=lambda k: samples[k][0] + int(jitter[k % jitter.size]))
    sync = Synchroniser(
        2, period_ns=PERIOD, tolerance_ns=TOL, reorder_ns=reorder, throttle_required=False
    )
    events: list[SyncedFrame | SyncLoss] = []
    for k in order:
        t, camera, i = samples[k]
        if camera < 0:
            sync.add_control(t, float(i), None)
        else:
            sync.add_image(camera, t, (camera, i))
        events.extend(sync.drain())
    events.extend(sync.finish())
    return events


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 150),
    seed=st.integers(0, 2**32 - 1),
    drop=st.floats(0, 0.3),
    reorder_ms=st.integers(50, 500),
)
def test_streaming_gives_what_the_arrays_give(
    n: int, seed: int, drop: float, reorder_ms: int
) -> None:
    rng = np.random.default_rng(seed)
    left = np.cumsum(rng.integers(PERIOD - 8_000_000, PERIOD + 8_000_000, n)).astype(np.int64)
    keep = rng.random(n) >= drop
    right = np.sort(left[keep] + rng.integers(-20_000_000, 20_000_000, int(keep.sum())))
    controls = np.sort(rng.integers(0, max(n, 1) * PERIOD, int(rng.integers(0, 2 * n + 1))))
    reorder = reorder_ms * 1_000_000
    jitter = rng.integers(0, reorder // 2, max(3 * n, 1))  # out of order, but within the window
    events = _stream(left, right, controls, jitter, reorder)
    frames = [e for e in events if isinstance(e, SyncedFrame)]
    losses = [e for e in events if isinstance(e, SyncLoss)]
    plan = plan_frames([left, right], controls, None, TOL)
    assert [f.images[0][1] for f in frames] == plan.reference_index.tolist()
    assert [f.images[1][1] for f in frames] == plan.partner_index[0].tolist()
    assert [f.steering for f in frames] == [float(i) for i in plan.steering_index]
    unmatched = tuple(
        sum(1 for e in losses if e.kind == UNMATCHED and e.camera == c) for c in (0, 1)
    )
    assert unmatched == plan.unmatched
    assert sum(1 for e in losses if e.kind == NO_CONTROL) == plan.frames_without_control
    assert not [e for e in losses if e.kind == LATE]
    stamps = [e.time_ns for e in events]
    assert stamps == sorted(stamps)  # events come in time order
    assert sum(f.controls for f in frames) <= controls.size


def test_samples_later_than_the_window_are_counted_late() -> None:
    sync = Synchroniser(
        1, period_ns=PERIOD, tolerance_ns=TOL, reorder_ns=PERIOD, throttle_required=False
    )
    sync.add_control(0, 0.0, None)
    for i in range(40):
        sync.add_image(0, i * PERIOD, i)
        sync.drain()
    sync.add_image(0, 3 * PERIOD + 1, "late")
    events = sync.finish()
    assert [e.kind for e in events if isinstance(e, SyncLoss)] == [LATE]


def test_the_period_is_estimated_from_the_first_frames() -> None:
    sync = Synchroniser(
        2, period_ns=None, tolerance_ns=None, reorder_ns=10**9, throttle_required=True
    )
    events = []
    for i in range(20):
        sync.add_control(i * 50_000_000, 0.1, 0.2)
        sync.add_image(0, i * 50_000_000, i)
        sync.add_image(1, i * 50_000_000 + 3_000_000, i)
        events.extend(sync.drain())
    events.extend(sync.finish())
    assert sync.period_ns == 50_000_000
    assert sync.tolerance_ns == 25_000_000
    frames = [e for e in events if isinstance(e, SyncedFrame)]
    assert len(frames) == 20
    assert frames[0].throttle == 0.2
