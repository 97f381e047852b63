"""Synchronisation of cameras and controls into frames (docs/spec.md §1), as pure code: no I/O.

The rules:

- **Stereo (and any further camera) by nearest timestamp.** The first camera (left, or the one
  camera of a mono recording) is the reference; its capture time is the frame time. An image of
  another camera belongs to a reference image when each is the other's nearest (ties go to the
  earlier) and they lie within the tolerance (default half a frame period). The pairing is
  one-to-one; a reference image without a partner in every other camera makes no frame.
- **Control by zero-order hold.** A frame takes the latest steering (and throttle) sample at or
  before its time. Frames before the first control sample are dropped and counted.
- **Dropped frames.** A gap between consecutive frames longer than 1.5 frame periods is a gap; it
  hides ``round(gap / period) - 1`` frames the recorder dropped.

`plan_frames` applies the rules to whole arrays (the reference for tests and small sources).
`Synchroniser` applies the same rules to a stream, holding only a window of a few seconds, so
memory does not grow with the recording: samples may arrive up to ``reorder_ns`` out of time order
(bags are ordered by receive time, images carry their capture time). It gives exactly the frames
`plan_frames` gives on the same samples (a property test checks this).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final, NamedTuple

import numpy as np

from drivelog.contracts.drive_log import GAP_OF_PERIOD

if TYPE_CHECKING:
    from collections.abc import Sequence

TOLERANCE_OF_PERIOD: Final = 0.5
DEFAULT_PERIOD_NS: Final = round(1e9 / 30)  # when a source has too few frames to measure one
WARMUP_FRAMES: Final = 16  # reference images used to estimate the frame period

UNMATCHED: Final = "unmatched"
CORRUPT: Final = "corrupt"
NO_CONTROL: Final = "no_control"
LATE: Final = "late"


def estimate_period_ns(times_ns: Sequence[int] | np.ndarray) -> int | None:
    """The median positive interval between sorted timestamps, or None with fewer than two."""
    times = np.sort(np.asarray(times_ns, dtype=np.int64))
    steps = np.diff(times)
    steps = steps[steps > 0]
    if steps.size == 0:
        return None
    return int(np.median(steps))


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each value of sorted ``a``, the index of the nearest value of sorted ``b`` (ties: the
    earlier)."""
    j = np.searchsorted(b, a, side="left")
    lo = np.clip(j - 1, 0, b.size - 1)
    hi = np.clip(j, 0, b.size - 1)
    return np.where(np.abs(b[hi] - a) < np.abs(a - b[lo]), hi, lo)


def match_nearest(reference_ns: np.ndarray, other_ns: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """For each reference time, the index of the other time it pairs with, or -1.

    A pair is two mutual nearest neighbours no more than ``tolerance_ns`` apart. Both inputs are
    sorted ascending int64 nanoseconds.
    """
    ref = np.asarray(reference_ns, dtype=np.int64)
    other = np.asarray(other_ns, dtype=np.int64)
    out = np.full(ref.size, -1, dtype=np.int64)
    if ref.size == 0 or other.size == 0:
        return out
    nearest_other = _nearest(ref, other)
    nearest_ref = _nearest(other, ref)
    mutual = nearest_ref[nearest_other] == np.arange(ref.size)
    close = np.abs(other[nearest_other] - ref) <= tolerance_ns
    keep = mutual & close
    out[keep] = nearest_other[keep]
    return out


def hold_latest(frame_ns: np.ndarray, sample_ns: np.ndarray) -> np.ndarray:
    """For each frame time, the index of the latest sample at or before it, or -1 (zero-order
    hold). ``sample_ns`` is sorted ascending."""
    return np.searchsorted(np.asarray(sample_ns), np.asarray(frame_ns), side="right") - 1


def count_gaps(frame_ns: np.ndarray, period_ns: int) -> tuple[int, int]:
    """(gaps, dropped frames): intervals longer than 1.5 periods, and the frames they hide."""
    if period_ns <= 0 or len(frame_ns) < 2:
        return 0, 0
    steps = np.diff(np.asarray(frame_ns, dtype=np.int64))
    long = steps[steps > round(GAP_OF_PERIOD * period_ns)]
    dropped = np.maximum(np.rint(long / period_ns).astype(np.int64) - 1, 1)
    return int(long.size), int(dropped.sum())


@dataclass(frozen=True, slots=True)
class FramePlan:
    """`plan_frames`' answer: which samples make frames, and what was lost."""

    reference_index: np.ndarray  # index of each frame's reference image
    partner_index: tuple[np.ndarray, ...]  # per other camera, the image of each frame
    steering_index: np.ndarray  # per frame, the steering sample held
    throttle_index: np.ndarray | None  # per frame, the throttle sample held
    unmatched: tuple[int, ...]  # per camera, images in no complete stereo frame
    frames_without_control: int


def plan_frames(
    camera_ns: Sequence[np.ndarray],
    steering_ns: np.ndarray,
    throttle_ns: np.ndarray | None,
    tolerance_ns: int,
) -> FramePlan:
    """The frames that sorted per-camera image times and control times make (see module doc)."""
    ref = np.asarray(camera_ns[0], dtype=np.int64)
    partners = [
        match_nearest(ref, np.asarray(o, dtype=np.int64), tolerance_ns) for o in camera_ns[1:]
    ]
    complete = np.ones(ref.size, dtype=bool)
    for p in partners:
        complete &= p >= 0
    steering = hold_latest(ref, steering_ns)
    has_control = steering >= 0
    throttle = None
    if throttle_ns is not None:
        throttle = hold_latest(ref, throttle_ns)
        has_control &= throttle >= 0
    frames = complete & has_control
    unmatched = [int((~complete).sum())]
    unmatched.extend(len(o) - int(complete.sum()) for o in camera_ns[1:])
    return FramePlan(
        reference_index=np.flatnonzero(frames),
        partner_index=tuple(p[frames] for p in partners),
        steering_index=steering[frames],
        throttle_index=None if throttle is None else throttle[frames],
        unmatched=tuple(unmatched),
        frames_without_control=int((complete & ~has_control).sum()),
    )


class SyncedFrame(NamedTuple):
    """A frame the synchroniser made: one image per camera and the control held at its time."""

    time_ns: int
    images: tuple[Any, ...]  # the payload given with each image, camera order
    image_times_ns: tuple[int, ...]
    steering: float
    throttle: float
    control_time_ns: int  # time of the steering sample held
    controls: int  # steering samples since the previous frame (for per-run counts)


class SyncLoss(NamedTuple):
    """A sample that made no frame: ``kind`` is unmatched, corrupt, no_control or late."""

    time_ns: int
    kind: str
    camera: int  # -1 for a whole frame (no_control)


SyncEvent = SyncedFrame | SyncLoss
_NOTHING: Final[tuple[SyncEvent, ...]] = ()
_NEVER: Final = -(2**63)  # before any int64 nanosecond time


def _insert(times: list[int], values: list[Any], time_ns: int, value: Any) -> bool:
    """Keep ``times`` sorted; returns True when the sample arrived out of order."""
    if not times or time_ns >= times[-1]:
        times.append(time_ns)
        values.append(value)
        return False
    at = bisect.bisect_right(times, time_ns)
    times.insert(at, time_ns)
    values.insert(at, value)
    return True


class Synchroniser:
    """Streaming `plan_frames`: feed samples in (roughly) time order, collect frames and losses.

    Call `drain` after adding samples (cheap when nothing is due) and `finish` at the end; both
    return `SyncedFrame` and `SyncLoss` events in time order.
    """

    def __init__(
        self,
        n_cameras: int,
        *,
        period_ns: int | None,
        tolerance_ns: int | None,
        reorder_ns: int,
        throttle_required: bool,
        warmup_frames: int = WARMUP_FRAMES,
    ) -> None:
        self._n = n_cameras
        self.period_ns = period_ns
        self._tolerance_ns = tolerance_ns
        self.tolerance_ns = 0
        self._reorder_ns = max(int(reorder_ns), 1)
        self._step_ns = max(self._reorder_ns // 2, 1)
        self._throttle_required = throttle_required
        self._warmup = warmup_frames
        self._times: list[list[int]] = [[] for _ in range(n_cameras)]
        self._payloads: list[list[Any]] = [[] for _ in range(n_cameras)]
        self._steer_t: list[int] = []
        self._steer_v: list[float] = []
        self._steer_base = 0  # steering samples pruned from the front
        self._steer_counted = 0  # steering samples already attributed to a frame
        self._throttle_t: list[int] = []
        self._throttle_v: list[float] = []
        self._losses: list[SyncLoss] = []
        self._decided_before = _NEVER  # every sample before this time is decided
        self._max_seen = _NEVER
        self._last_round_at = _NEVER
        self._ready = False
        self.late_controls = 0

    # add_* run a few times per frame: kept flat (no helper calls) on purpose

    def add_image(self, camera: int, time_ns: int, payload: Any) -> None:
        if time_ns < self._decided_before:
            self._losses.append(SyncLoss(self._decided_before, LATE, camera))
            return
        times = self._times[camera]
        if not times or time_ns >= times[-1]:
            times.append(time_ns)
            self._payloads[camera].append(payload)
        else:
            _insert(times, self._payloads[camera], time_ns, payload)
        self._max_seen = max(self._max_seen, time_ns)

    def add_control(self, time_ns: int, steering: float | None, throttle: float | None) -> None:
        if time_ns < self._decided_before:
            self.late_controls += 1
        if steering is not None:  # a late sample still holds for the frames after it
            _insert(self._steer_t, self._steer_v, time_ns, steering)
        if throttle is not None:
            _insert(self._throttle_t, self._throttle_v, time_ns, throttle)
        self._max_seen = max(self._max_seen, time_ns)

    def add_loss(self, time_ns: int, kind: str, camera: int) -> None:
        """Record an image that never reached the synchroniser (corrupt, missing)."""
        self._losses.append(SyncLoss(max(time_ns, self._decided_before), kind, camera))
        self._max_seen = max(self._max_seen, time_ns)

    def _get_ready(self) -> None:
        if self.period_ns is None:
            self.period_ns = estimate_period_ns(self._times[0]) or DEFAULT_PERIOD_NS
        if self._tolerance_ns is None:
            self.tolerance_ns = round(self.period_ns * TOLERANCE_OF_PERIOD)
        else:
            self.tolerance_ns = self._tolerance_ns
        self._ready = True

    def drain(self) -> tuple[SyncEvent, ...] | list[SyncEvent]:
        """Frames and losses that no later sample can change any more."""
        if self._max_seen - self._last_round_at < self._step_ns:
            return _NOTHING
        if not self._ready:
            if len(self._times[0]) < self._warmup:
                return _NOTHING
            self._get_ready()
        self._last_round_at = self._max_seen
        return self._round(self._max_seen - self._reorder_ns - 2 * self.tolerance_ns)

    def finish(self) -> list[SyncEvent]:
        """Every remaining frame and loss (the stream has ended)."""
        if not self._ready:
            self._get_ready()
        return self._round(None)

    def _round(self, cutoff: int | None) -> list[SyncEvent]:
        start = self._decided_before
        if cutoff is not None and cutoff <= start:
            return []
        tol = self.tolerance_ns
        ref_times = self._times[0]
        ref = np.array(ref_times, dtype=np.int64)
        others = [np.array(t, dtype=np.int64) for t in self._times[1:]]
        partners = [match_nearest(ref, o, tol) for o in others]

        def span(times: list[int]) -> tuple[int, int]:
            a = bisect.bisect_left(times, start)
            b = len(times) if cutoff is None else bisect.bisect_left(times, cutoff)
            return a, b

        events: list[SyncEvent] = []
        losses: list[SyncLoss] = []
        a, b = span(ref_times)
        candidates: list[tuple[int, list[int]]] = []
        for i in range(a, b):
            mates = [int(p[i]) for p in partners]
            if all(m >= 0 for m in mates):
                candidates.append((i, mates))
            else:
                losses.append(SyncLoss(ref_times[i], UNMATCHED, 0))
                losses.extend(
                    SyncLoss(self._times[k + 1][m], UNMATCHED, k + 1)
                    for k, m in enumerate(mates)
                    if m >= 0
                )
        for k, p in enumerate(partners):
            # an image paired with any reference image was (or will be) counted with that one
            used = np.zeros(others[k].size, dtype=bool)
            used[p[p >= 0]] = True
            times_k = self._times[k + 1]
            ka, kb = span(times_k)
            losses.extend(
                SyncLoss(times_k[j], UNMATCHED, k + 1) for j in range(ka, kb) if not used[j]
            )
        events.extend(self._hold_controls(candidates))
        keep: list[SyncLoss] = []
        for loss in self._losses:
            (losses if cutoff is None or loss.time_ns < cutoff else keep).append(loss)
        self._losses = keep
        events.extend(losses)
        events.sort(key=_event_time)
        if cutoff is not None:
            self._prune(cutoff)
            self._decided_before = cutoff
        else:
            self._times = [[] for _ in range(self._n)]
            self._payloads = [[] for _ in range(self._n)]
        return events

    def _hold_controls(self, candidates: list[tuple[int, list[int]]]) -> list[SyncEvent]:
        out: list[SyncEvent] = []
        ref_times = self._times[0]
        ref_payloads = self._payloads[0]
        other_times = self._times[1:]
        other_payloads = self._payloads[1:]
        for i, mates in candidates:
            t = ref_times[i]
            s = bisect.bisect_right(self._steer_t, t) - 1
            throttle = 0.0
            has_control = s >= 0
            if has_control and self._throttle_required:
                h = bisect.bisect_right(self._throttle_t, t) - 1
                has_control = h >= 0
                if has_control:
                    throttle = self._throttle_v[h]
            if not has_control:
                out.append(SyncLoss(t, NO_CONTROL, -1))
                continue
            absolute = self._steer_base + s + 1
            controls = absolute - self._steer_counted
            if controls > 0:
                self._steer_counted = absolute
            else:
                controls = 0
            if len(mates) == 1:  # stereo, the common case, without generators
                m = mates[0]
                images: tuple[Any, ...] = (ref_payloads[i], other_payloads[0][m])
                times: tuple[int, ...] = (t, other_times[0][m])
            else:
                images = (
                    ref_payloads[i],
                    *(p[m] for p, m in zip(other_payloads, mates, strict=True)),
                )
                times = (t, *(o[m] for o, m in zip(other_times, mates, strict=True)))
            out.append(
                SyncedFrame(
                    t, images, times, self._steer_v[s], throttle, self._steer_t[s], controls
                )
            )
        return out

    def _prune(self, cutoff: int) -> None:
        """Drop samples no later decision can need: older than 2 tolerances before the cutoff."""
        horizon = cutoff - 2 * self.tolerance_ns - 1
        for k in range(self._n):
            cut = bisect.bisect_left(self._times[k], horizon)
            if cut:
                del self._times[k][:cut]
                del self._payloads[k][:cut]
        cut = max(bisect.bisect_right(self._steer_t, cutoff) - 1, 0)
        if cut:
            del self._steer_t[:cut]
            del self._steer_v[:cut]
            self._steer_base += cut
        cut = max(bisect.bisect_right(self._throttle_t, cutoff) - 1, 0)
        if cut:
            del self._throttle_t[:cut]
            del self._throttle_v[:cut]


def _event_time(event: SyncEvent) -> int:
    return event.time_ns
