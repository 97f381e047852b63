"""The one trigger rule (docs/spec.md §7) that the closed-loop replay and the navigator share."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.evaluate import one_shot as evaluate
from drivelog.evaluate.trigger import TriggerCounter, first_trigger


def test_five_frames_above_one_half_trigger() -> None:
    counter = TriggerCounter()
    p = [None, 0.9, 0.9, 0.5, 0.9, 0.9, 0.9, 0.9, 0.9, math.nan, 0.51, 0.6, 0.7, 0.8, 0.9, 0.9]
    fired = [k for k, value in enumerate(p) if counter.update(value)]
    # 0.5 is not above 0.5; None and NaN (no window yet) break a run like a low frame
    assert fired == [8, 14, 15]  # the count carries on until the caller resets it
    counter.reset()
    assert counter.count == 0
    assert not counter.update(0.99)


def test_the_replay_uses_the_shared_rule() -> None:
    assert evaluate.first_trigger is first_trigger


@settings(deadline=None)  # timing-free: the machine is shared
@given(
    st.lists(st.booleans(), max_size=40),
    st.integers(min_value=1, max_value=7),
    st.integers(min_value=0, max_value=6),
)
def test_first_trigger_is_the_first_run_of_n(above: list[bool], n: int, count: int) -> None:
    position, final = first_trigger(np.array(above, dtype=bool), n, count)
    running = count
    expected = None
    for k, value in enumerate(above):
        running = running + 1 if value else 0
        if running >= n:
            expected = k
            break
    assert position == expected
    assert final == running
