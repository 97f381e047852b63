"""``--refine-ends``: move section ends to where the images of a course's runs agree.

Where a section ends is decided by the driver's hands: on real laps of one track the
steering-defined end moves by 5-10 frames from lap to lap while the place is the same. For one
boundary (the stop of section j) in every run of a course:

1. For each pair of runs (r, s), the offset o_rs in ``[-2W, 2W]`` frames at which r's end window
   (its last ``end_frames`` frames) best matches s's end window: the least mean absolute pixel
   difference at model size.
2. The shifts d that best explain all pairwise offsets (least squares of d_r - d_s = o_rs, with
   the mean shift 0 so the course's ends stay where the steering put them on average):
   d_r = mean over s of o_rs.
3. Round, clip to ``[-W, W]`` and to the neighbouring boundaries (every section keeps a frame).

Pure over arrays: a clip of model-size frames around the boundary per run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence


@dataclass(frozen=True, slots=True)
class EndClip:
    """Model-size frames ``[origin, origin + len(frames))`` of one run around one boundary."""

    frames: np.ndarray  # float32 [N, C, H, W]
    origin: int
    end: int  # the boundary: one past the last frame of the section end
    low: int  # the smallest allowed new boundary
    high: int  # the largest allowed new boundary


def clip_range(end: int, n_frames: int, *, end_frames: int, window: int) -> tuple[int, int]:
    """Frames ``[start, stop)`` a clip needs for a search of ``2 * window`` around ``end``."""
    return max(0, end - end_frames - 2 * window), min(n_frames, end + 2 * window)


def window_distance(a: EndClip, a_end: int, b: EndClip, b_end: int, end_frames: int) -> float:
    """Mean absolute difference of the ``end_frames`` frames before ``a_end`` and ``b_end``.

    ``inf`` when a window does not lie inside its clip.
    """
    ia, ib = a_end - end_frames - a.origin, b_end - end_frames - b.origin
    if min(ia, ib) < 0 or ia + end_frames > len(a.frames) or ib + end_frames > len(b.frames):
        return float("inf")
    diff = a.frames[ia : ia + end_frames] - b.frames[ib : ib + end_frames]
    return float(np.abs(diff).mean())


def best_match(
    a: EndClip, b: EndClip, *, end_frames: int, search: int, low: int | None = None
) -> tuple[int, float] | None:
    """The shift of ``a``'s end (within ``+-search``, the end not before ``low``) whose window
    best matches ``b``'s end, and the mean absolute difference there.

    Ties go to the smallest shift; None when no shifted window fits in ``a``'s clip.
    """
    best: tuple[int, float] | None = None
    for shift in sorted(range(-search, search + 1), key=abs):
        if low is not None and a.end + shift < low:
            continue
        distance = window_distance(a, a.end + shift, b, b.end, end_frames)
        if distance < (float("inf") if best is None else best[1]):
            best = (shift, distance)
    return best


def best_offset(a: EndClip, b: EndClip, *, end_frames: int, search: int) -> int:
    """`best_match`'s shift (0 when no shifted window fits in ``a``'s clip)."""
    match = best_match(a, b, end_frames=end_frames, search=search)
    return 0 if match is None else match[0]


@dataclass(frozen=True, slots=True)
class BoundaryRefinement:
    """New boundaries of one section end over a course's runs, and how much closer they agree.

    ``offset_before``/``offset_after``: mean over run pairs of the misalignment between their
    ends as the images measure it, |o_rs| before and |o_rs - (d_r - d_s)| after, in frames.
    ``distance_before``/``distance_after``: mean end-window image distance over run pairs.
    """

    ends: list[int]
    offset_before: float
    offset_after: float
    distance_before: float
    distance_after: float


def refine_boundary(
    clips: Sequence[EndClip], *, end_frames: int, window: int
) -> BoundaryRefinement:
    """Refine one boundary over the runs of a course (see the module docstring)."""
    n = len(clips)
    ends = [c.end for c in clips]
    if n < 2:
        return BoundaryRefinement(ends, 0.0, 0.0, 0.0, 0.0)
    offsets = np.zeros((n, n))
    for r in range(n):
        for s in range(r + 1, n):
            offsets[r, s] = best_offset(
                clips[r], clips[s], end_frames=end_frames, search=2 * window
            )
            offsets[s, r] = -offsets[r, s]
    raw = offsets.mean(axis=1)
    shifts = []
    for clip, d in zip(clips, raw, strict=True):
        shift = int(np.clip(np.rint(d), -window, window))
        shift = min(max(clip.end + shift, clip.low), clip.high) - clip.end
        shifts.append(shift)
    new_ends = [c.end + d for c, d in zip(clips, shifts, strict=True)]
    pairs = [(r, s) for r in range(n) for s in range(r + 1, n)]
    before = [abs(offsets[r, s]) for r, s in pairs]
    after = [abs(offsets[r, s] - (shifts[r] - shifts[s])) for r, s in pairs]
    dist_before = [
        window_distance(clips[r], ends[r], clips[s], ends[s], end_frames) for r, s in pairs
    ]
    dist_after = [
        window_distance(clips[r], new_ends[r], clips[s], new_ends[s], end_frames) for r, s in pairs
    ]
    return BoundaryRefinement(
        ends=new_ends,
        offset_before=float(np.mean(before)),
        offset_after=float(np.mean(after)),
        distance_before=_finite_mean(dist_before),
        distance_after=_finite_mean(dist_after),
    )


def _finite_mean(values: list[float]) -> float:
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else 0.0


@dataclass(frozen=True, slots=True)
class EndShift:
    """One section end that ``--refine-ends`` moved."""

    course_id: str
    run_id: str
    section_index: int  # the section whose end (stop) moved; section_index + 1 starts there
    from_frame: int  # old stop frame
    to_frame: int  # new stop frame

    @property
    def shift_frames(self) -> int:
        return self.to_frame - self.from_frame

    def describe(self) -> str:
        return (
            f"course {self.course_id} run {self.run_id}: end of section {self.section_index} "
            f"moved {self.shift_frames:+d} frames ({self.from_frame} -> {self.to_frame})"
        )

    def to_dict(self) -> dict[str, object]:
        return {
            "course_id": self.course_id,
            "run_id": self.run_id,
            "section_index": self.section_index,
            "from_frame": self.from_frame,
            "to_frame": self.to_frame,
        }
