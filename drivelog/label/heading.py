"""The heading rule: turns from the heading the steering integrates to, not from single frames.

Keyboard and joystick-button drivers steer in taps of a few frames at full lock, and some cars
never get past a third of full lock. docs/spec.md §2's frame-by-frame thresholds then see every
correction tap as a turn and every tapped sweep as many. What a human sees is the car's heading,
which integrates the steering over time; this rule works from that:

1. Speed proxy (where the log has a throttle): the throttle averaged over the window (a car's
   speed follows its throttle with a lag; keyboard throttle comes in taps too), relative to the
   course's typical averaged throttle (its median where positive), clipped to 0..2. Without one
   the speed is taken as constant. ``w = steering_norm * speed``.
2. Heading rate: ``w`` averaged over a centred window of ``heading_window_s`` seconds (so the
   rule means the same at 20 and 30 fps; beyond the run's ends the steering counts as 0). It
   is in the units of the steering (-100..+100): the mean steering over the second around a
   frame, the heading change per second as a % of full lock. Cumulative heading =
   ``sum(w / 100) / fps``, in full-lock seconds (the heading change of one second at full
   lock at the course's typical speed).
3. Candidates: cores, maximal runs of frames with heading rate beyond ``turn_threshold`` (the
   taps' density crosses docs/spec.md §2's threshold there; right, or below its negative, left);
   cores of one direction less than ``heading_gap_s`` apart join (a sweep whose taps thin out for a
   moment). A candidate's stretch reaches on from its core while the rate stays beyond
   ``heading_edge``: its gentle entry and exit.
4. A candidate is a turn when its heading rate reaches ``heading_peak`` and its heading change
   (the sum of ``w`` over its stretch) reaches ``turn_heading_s`` full-lock seconds. A tapped
   sweep is one candidate; a lone correction tap (five frames at full lock at 20 fps: rate 25,
   heading 0.25 full-lock seconds) makes no turn, and a straight between two turns stays one
   however many correction taps it holds.
5. Boundaries: where the heading change starts and ends: the turn runs from the first to the
   last frame of its core whose own steering is beyond ``turn_threshold``, so analog steering
   keeps docs/spec.md §2's boundaries and tapped steering starts and ends at a tap; a lone tap at an
   edge (apart by ``heading_gap_s`` or more, with less than half of ``turn_heading_s``) is a
   correction and left out; a turn less than ``heading_gap_s`` from the run's first frame
   reaches it, and one less than ``heading_gap_s`` or one section end (``end_frames``) from its
   last frame: a trailing straight that short has no body before its end, and whether the
   recorder caught 3 or 12 frames of it must not change the run's sequence (a pass that stops
   a few frames after its last turn gives "S R" like the rest, not "S R S"). A leading straight
   keeps docs/spec.md §2's first task (straight) down to ``heading_gap_s``. The section keeps a body
   before its end and buffer.

Pure functions over arrays, symmetric under negating the steering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivelog.contracts.sections import LEFT_CODE, RIGHT_CODE, STRAIGHT_CODE, runs
from drivelog.errors import LabelError
from drivelog.label.options import smooth_steering

_FULL_LOCK = 100.0
_MAX_SPEED_RATIO = 2.0


@dataclass(frozen=True, slots=True)
class HeadingParams:
    """The heading rule's parameters (the ``heading_*`` fields of `LabelConfig`)."""

    window_s: float = 1.0
    edge_norm: float = 10.0
    peak_norm: float = 35.0
    turn_heading_s: float = 0.4
    gap_s: float = 0.5
    turn_threshold: float = 25.0
    use_throttle: bool = True
    end_frames: int = 15  # docs/spec.md §2's section end: a shorter trailing straight is no section


@dataclass(frozen=True, slots=True)
class HeadingCandidate:
    """A possible turn: a core (heading rate beyond ``turn_threshold``; cores of one direction
    closer than ``gap_s`` joined) within its stretch of heading rate beyond the edge, and
    whether it made a turn."""

    code: int  # -1 left, +1 right
    start: int  # the stretch beyond the edge, frames [start, stop): its heading change
    stop: int
    core: tuple[int, int]  # frames [start, stop) of heading rate beyond turn_threshold
    peak_norm: float  # the most its heading rate reached (in its direction)
    heading_s: float  # its heading change, full-lock seconds (in its direction)
    turn: tuple[int, int] | None  # the turn's frames [start, stop), None when no turn


@dataclass(frozen=True, slots=True)
class HeadingTrace:
    """What the heading rule saw: per-frame traces and every candidate."""

    rate_norm: np.ndarray  # heading rate (mean speed-weighted steering over the window)
    heading_s: np.ndarray  # cumulative heading, full-lock seconds
    speed: np.ndarray | None  # speed proxy per frame (1 = typical), None without throttle
    window_frames: int
    candidates: tuple[HeadingCandidate, ...]


def window_frames(window_s: float, fps: float) -> int:
    """Frames in a window of ``window_s`` seconds at ``fps`` (at least 1)."""
    return max(1, round(window_s * fps))


def window_sum(values: np.ndarray, frames: int) -> np.ndarray:
    """The sum of ``values`` over a centred window of ``frames`` frames (as `smooth_steering`
    places it: an even window reaches one frame further forward); frames beyond the run count
    as 0, so near its ends a lone tap reads no more than anywhere else."""
    n = int(values.shape[0])
    back = (frames - 1) // 2
    index = np.arange(n)
    lo = np.clip(index - back, 0, n)
    hi = np.clip(index - back + frames, 0, n)
    total = np.concatenate(([0.0], np.cumsum(values)))
    summed: np.ndarray = total[hi] - total[lo]
    return summed


def _averaged_throttle(throttle: np.ndarray, frames: int) -> np.ndarray:
    return smooth_steering(np.clip(np.asarray(throttle, dtype=np.float64), 0.0, None), frames)


def typical_throttle(throttles: list[np.ndarray], *, frames: int) -> float:
    """The median of the throttle averaged over ``frames``, where positive, over runs (0.0 when
    there is none; runs with a NaN throttle are left out)."""
    parts = [_averaged_throttle(t, frames) for t in throttles if np.isfinite(np.asarray(t)).all()]
    values = np.concatenate(parts) if parts else np.zeros(0)
    values = values[values > 0]
    return float(np.median(values)) if values.size else 0.0


def speed_proxy(
    throttle: np.ndarray | None, *, frames: int, reference: float | None = None
) -> np.ndarray | None:
    """Throttle averaged over ``frames`` relative to ``reference`` (default: this run's typical
    averaged throttle), clipped to 0..2; None when there is no usable throttle (none, NaN,
    never > 0)."""
    if throttle is None:
        return None
    values = np.asarray(throttle, dtype=np.float64)
    if values.size == 0 or not np.isfinite(values).all():
        return None
    ref = typical_throttle([values], frames=frames) if reference is None else reference
    if ref <= 0:
        return None
    speed: np.ndarray = np.clip(_averaged_throttle(values, frames) / ref, 0.0, _MAX_SPEED_RATIO)
    return speed


def heading_labels(
    steering_norm: np.ndarray,
    params: HeadingParams,
    *,
    fps: float | None,
    throttle: np.ndarray | None = None,
    throttle_reference: float | None = None,
) -> tuple[np.ndarray, HeadingTrace]:
    """Per-frame direction codes (int8) by the heading rule, and the trace it used.

    ``steering_norm`` is calibrated steering (-100..+100, + right); ``throttle`` is per frame or
    None; ``throttle_reference`` is the course's typical throttle (default: this run's).
    """
    if fps is None:
        raise LabelError(
            "the heading rule needs the drive log's frame rate: pass fps= (the drive log's "
            "DriveLogMeta.fps) to split_run, or label with the paper's rule (rule=paper)"
        )
    if not (np.isfinite(fps) and fps > 0):
        raise LabelError(f"the heading rule needs a positive frame rate, got fps={fps}")
    steering = np.asarray(steering_norm, dtype=np.float64)
    n = int(steering.shape[0])
    if throttle is not None and np.asarray(throttle).shape != steering.shape:
        raise LabelError(
            f"throttle has shape {np.asarray(throttle).shape}, steering {steering.shape}; "
            "pass one throttle value per frame (or none)"
        )
    frames = window_frames(params.window_s, fps)
    speed = (
        speed_proxy(throttle, frames=frames, reference=throttle_reference)
        if params.use_throttle
        else None
    )
    weighted = steering if speed is None else steering * speed
    rate = window_sum(weighted, frames) / frames
    heading = np.cumsum(weighted / _FULL_LOCK) / fps
    gap = max(1, round(params.gap_s * fps))
    core_side = _sides(rate, params.turn_threshold, inclusive=True)
    cores = _join(
        [(int(core_side[a]), a, b) for a, b in runs(core_side) if core_side[a] != STRAIGHT_CODE],
        gap_frames=gap,
    )
    edge_side = _sides(rate, params.edge_norm, inclusive=False)
    edge_runs = runs(edge_side)
    run_of = np.repeat(np.arange(len(edge_runs)), [b - a for a, b in edge_runs])
    labels = np.zeros(n, dtype=np.int8)
    candidates = []
    for code, core_start, core_stop in cores:
        start, stop = core_start, core_stop
        if edge_side[core_start] == code:  # the core lies in a stretch beyond the edge
            start = edge_runs[int(run_of[core_start])][0]
        if edge_side[core_stop - 1] == code:
            stop = edge_runs[int(run_of[core_stop - 1])][1]
        peak = float((code * rate[core_start:core_stop]).max())
        change = float(code * weighted[start:stop].sum() / _FULL_LOCK / fps)
        turn = None
        if peak >= params.peak_norm and change >= params.turn_heading_s:
            turn = _turn_frames(
                code, steering, weighted, (core_start, core_stop), params=params, gap=gap, fps=fps
            )
            if turn is not None:
                labels[turn[0] : turn[1]] = code
        candidates.append(
            HeadingCandidate(code, start, stop, (core_start, core_stop), peak, change, turn)
        )
    trace = HeadingTrace(
        rate_norm=rate,
        heading_s=heading,
        speed=speed,
        window_frames=frames,
        candidates=tuple(candidates),
    )
    return labels, trace


def _sides(rate: np.ndarray, level: float, *, inclusive: bool) -> np.ndarray:
    """Per frame: +1 where ``rate`` is beyond ``level``, -1 below its negative, else 0."""
    side = np.zeros(rate.shape[0], dtype=np.int8)
    if inclusive:
        side[rate >= level] = RIGHT_CODE
        side[rate <= -level] = LEFT_CODE
    else:
        side[rate > level] = RIGHT_CODE
        side[rate < -level] = LEFT_CODE
    return side


def _turn_frames(
    code: int,
    steering: np.ndarray,
    weighted: np.ndarray,
    core: tuple[int, int],
    *,
    params: HeadingParams,
    gap: int,
    fps: float,
) -> tuple[int, int] | None:
    """Where a turn's heading change starts and ends: its turning frames inside its core.

    The turn runs from the first to the last frame of the core whose own steering is beyond
    ``turn_threshold``, so analog steering keeps docs/spec.md §2's boundaries and tapped steering
    starts and ends at a tap. Turning frames closer than ``gap`` frames form islands; a lone tap
    at an edge (an island ``gap`` or more from the rest, with less than half of
    ``turn_heading_s``) is a correction, not the turn. A turn less than ``gap`` frames from the
    run's first frame, or less than ``gap`` or ``params.end_frames`` from its last, reaches it
    (the run starts or ends in the turn: no one can tell those few frames from a pause between
    taps, and a trailing straight shorter than a section end has no body).
    """
    first, stop = core
    n = int(steering.shape[0])
    turning = np.flatnonzero(code * steering[first:stop] > params.turn_threshold) + first
    if turning.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(turning) >= gap)
    islands = [
        (int(turning[a]), int(turning[b - 1]) + 1)
        for a, b in zip(np.r_[0, breaks + 1], np.r_[breaks + 1, turning.size], strict=True)
    ]
    lone = params.turn_heading_s / 2

    def mass(island: tuple[int, int]) -> float:
        return float(code * weighted[island[0] : island[1]].sum() / _FULL_LOCK / fps)

    while len(islands) > 1:
        if mass(islands[0]) < lone:
            islands.pop(0)
        elif mass(islands[-1]) < lone:
            islands.pop()
        else:
            break
    begin, end = islands[0][0], islands[-1][1]
    reach = max(gap, params.end_frames)  # at the end only: docs/spec.md's first task is a straight
    return (0 if begin < gap else begin), (n if n - end < reach else end)


def _join(spans: list[tuple[int, int, int]], *, gap_frames: int) -> list[tuple[int, int, int]]:
    """Join consecutive candidates of one direction less than ``gap_frames`` apart."""
    joined: list[tuple[int, int, int]] = []
    for code, start, stop in spans:
        if joined and joined[-1][0] == code and start - joined[-1][2] < gap_frames:
            joined[-1] = (code, joined[-1][1], stop)
        else:
            joined.append((code, start, stop))
    return joined
