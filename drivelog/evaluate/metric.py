"""The one-shot metric (docs/spec.md §8; the paper's §5.1 and its appendix "Performance Metric").

`score_one_shot` scores the open-loop simulation of a repeat run: one prediction ``p_i`` per frame
of the run (the probability that frames ``i-9 .. i`` are the end of the section frame ``i`` belongs
to) and the run's sections, in order. For section ``j`` with frames ``[start_j, stop_j)``:

- ``E_j``, the section end: its last 15 frames (``end_frames``);
- ``B_j``, the test buffer: the 15 frames before ``E_j`` (``buffer_frames``; the paper sets it to
  the end's length);
- the body: ``start_j .. n_j`` with ``n_j`` the last frame before ``B_j``. A section shorter than
  ``end_frames + buffer_frames`` has an empty body (and a shorter buffer, or none).

and

- body accuracy = ``sum_i (n_j - i) * 1[p_i < 0.5] / sum_i (n_j - i)`` over the body (early false
  positives weigh most); 1 when the denominator is 0 (an empty body, or a body of one frame);
- end accuracy = the fraction of ``E_j`` with ``p_i > 0.5``;
- failure: a stretch of more than 5 consecutive body frames with ``p_i >= 0.5``; a stretch that runs
  on without a break through ``B_j`` into ``E_j`` (an early trigger) fails only if more than 10 of
  its frames lie in the body. Buffer and end frames never count as false positives;
- trigger success: at least 5 consecutive frames with ``p_i > 0.5`` inside ``B_j`` and ``E_j``;
- section score = ``sqrt(body accuracy * end accuracy)``;

and the run's score = ``(prod_j section score_j) ** (1 / J) * 0.5 ** k`` with ``k`` the number of
sections that failed or did not trigger. A score above 0.5 means every section passed.

Frames without a prediction (NaN: the first 9 frames of a run have no 10-frame history) are left
out of every sum: out of the numerator and the denominator of the body accuracy (their weights
vanish, the other frames keep theirs), out of ``|E_j|`` in the end accuracy, and they never count as
a false positive or a trigger frame (a NaN ends a stretch). An end with no scored frame at all has
end accuracy 0: nothing in it was detected.

``first_trigger_frame`` is where the vehicle would first switch inside the section: the frame that
completes the first run of 5 consecutive ``p_i > 0.5`` inside ``[start_j, stop_j)``, wherever it
lies (a 5-frame false positive in the body is not a failure by the rule above, yet it shows here).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from drivelog.errors import EvalError

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    import numpy.typing as npt


class _HasRange(Protocol):
    @property
    def start(self) -> int: ...

    @property
    def stop(self) -> int: ...


@dataclass(frozen=True, slots=True)
class MetricConfig:
    """The metric's parameters; the defaults are the paper's."""

    end_frames: int = 15  # |E_j|: a section's last frames, where p should be > threshold
    buffer_frames: int = 15  # |B_j|: frames before E_j, neither rewarded nor punished
    threshold: float = 0.5  # p > threshold is "end"; p >= threshold in the body is a false positive
    failure_frames: int = 5  # a false-positive stretch longer than this is a failure ...
    early_trigger_frames: int = 10  # ... or, running on into E_j, longer than this in the body
    trigger_frames: int = 5  # a trigger: at least this many consecutive frames with p > threshold
    penalty: float = 0.5  # the score's factor per section that failed or did not trigger

    def __post_init__(self) -> None:
        counts = {
            "end_frames": self.end_frames,
            "buffer_frames": self.buffer_frames,
            "failure_frames": self.failure_frames,
            "early_trigger_frames": self.early_trigger_frames,
        }
        bad = {k: v for k, v in counts.items() if v < 0}
        if self.end_frames < 1:
            bad["end_frames"] = self.end_frames
        if self.trigger_frames < 1:
            bad["trigger_frames"] = self.trigger_frames
        if bad:
            raise EvalError(f"metric frame counts must be >= 0 (end, trigger >= 1), got {bad}")
        if not 0.0 < self.threshold < 1.0:
            raise EvalError(f"metric threshold must lie in (0, 1), got {self.threshold}")
        if not 0.0 <= self.penalty <= 1.0:
            raise EvalError(f"metric penalty must lie in [0, 1], got {self.penalty}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class SectionReport:
    """The metric's figures for one section of the repeat run (frame indexes of that run)."""

    index: int  # position of the section in the run
    start: int  # first frame of the section
    stop: int  # one past its last frame
    buffer_start: int  # first frame of B_j (= one past the body's last frame n_j)
    end_start: int  # first frame of E_j
    body_accuracy: float
    end_accuracy: float
    failure: bool
    trigger_success: bool
    first_trigger_frame: int | None
    section_score: float  # sqrt(body_accuracy * end_accuracy)

    @property
    def passed(self) -> bool:
        """No failure and a trigger in the buffer or end: the vehicle would pass this section."""
        return self.trigger_success and not self.failure

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "passed": self.passed}


@dataclass(frozen=True, slots=True)
class OneShotReport:
    """The score of one repeat run and the figures of each of its sections."""

    score: float
    sections: tuple[SectionReport, ...]
    n_frames: int
    config: MetricConfig = field(default_factory=MetricConfig)

    @property
    def n_penalised(self) -> int:
        """Sections that failed or did not trigger (each halves the score)."""
        return sum(not s.passed for s in self.sections)

    @property
    def passed(self) -> bool:
        return self.n_penalised == 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "score": self.score,
            "passed": self.passed,
            "n_penalised": self.n_penalised,
            "n_frames": self.n_frames,
            "config": self.config.to_dict(),
            "sections": [s.to_dict() for s in self.sections],
        }


def true_runs(mask: np.ndarray, offset: int = 0) -> list[tuple[int, int]]:
    """Maximal runs of True in ``mask`` as ``[start, stop)`` (shifted by ``offset``)."""
    if mask.size == 0:
        return []
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [
        (int(a) + offset, int(b) + offset) for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def _as_ranges(
    sections: Iterable[_HasRange | tuple[int, int]], n_frames: int
) -> list[tuple[int, int]]:
    ranges: list[tuple[int, int]] = []
    for k, section in enumerate(sections):
        if isinstance(section, tuple | list):
            start, stop = (int(v) for v in section)
        else:
            start, stop = int(section.start), int(section.stop)
        if not 0 <= start < stop <= n_frames:
            raise EvalError(
                f"section {k} [{start}, {stop}) is empty or outside the {n_frames} predicted "
                "frames; give one prediction per frame of the repeat run"
            )
        if ranges and start < ranges[-1][1]:
            raise EvalError(
                f"section {k} [{start}, {stop}) overlaps or precedes section {k - 1} "
                f"{list(ranges[-1])}; give the sections in order"
            )
        ranges.append((start, stop))
    if not ranges:
        raise EvalError("no sections to score; a repeat run has at least one section")
    return ranges


def _check_predictions(predictions: npt.ArrayLike) -> np.ndarray:
    p = np.asarray(predictions, dtype=np.float64)
    if p.ndim != 1:
        raise EvalError(f"predictions must be one value per frame, got shape {p.shape}")
    outside = np.flatnonzero(~np.isnan(p) & ((p < 0.0) | (p > 1.0)))
    if outside.size:
        i = int(outside[0])
        raise EvalError(
            f"prediction {float(p[i])} at frame {i} is not a probability in [0, 1] "
            f"({outside.size} such frames); pass sigmoid outputs, not logits"
        )
    return p


def score_section(
    p: np.ndarray, index: int, start: int, stop: int, config: MetricConfig
) -> SectionReport:
    """The figures of one section ``[start, stop)`` of predictions ``p`` (see the module doc)."""
    end_start = max(start, stop - config.end_frames)
    buffer_start = max(start, end_start - config.buffer_frames)
    thr = config.threshold
    scored = ~np.isnan(p)
    # NaN compares False: a frame without prediction is neither positive nor a false positive.
    with np.errstate(invalid="ignore"):
        positive = p >= thr  # a false positive where it lies in the body
        above = p > thr  # an end detection / trigger frame

    # body accuracy: weights n_j - i over the scored body frames
    n_j = buffer_start - 1
    body = np.arange(start, buffer_start)
    weights = (n_j - body).astype(np.float64) * scored[start:buffer_start]
    denominator = float(weights.sum())
    if denominator == 0.0:
        body_accuracy = 1.0
    else:
        correct = ~positive[start:buffer_start] & scored[start:buffer_start]
        body_accuracy = float((weights * correct).sum()) / denominator

    scored_end = int(scored[end_start:stop].sum())
    end_accuracy = int(above[end_start:stop].sum()) / scored_end if scored_end else 0.0

    failure = False
    for a, z in true_runs(positive[start:buffer_start], start):
        runs_into_end = (
            z == buffer_start
            and bool(positive[buffer_start:end_start].all())
            and bool(positive[end_start])
        )
        limit = config.early_trigger_frames if runs_into_end else config.failure_frames
        if z - a > limit:
            failure = True
            break

    trigger_success = any(
        z - a >= config.trigger_frames for a, z in true_runs(above[buffer_start:stop], buffer_start)
    )
    first_trigger_frame = next(
        (
            a + config.trigger_frames - 1
            for a, z in true_runs(above[start:stop], start)
            if z - a >= config.trigger_frames
        ),
        None,
    )
    return SectionReport(
        index=index,
        start=start,
        stop=stop,
        buffer_start=buffer_start,
        end_start=end_start,
        body_accuracy=body_accuracy,
        end_accuracy=end_accuracy,
        failure=failure,
        trigger_success=trigger_success,
        first_trigger_frame=first_trigger_frame,
        section_score=math.sqrt(body_accuracy * end_accuracy),
    )


def score_one_shot(
    predictions: npt.ArrayLike,
    sections: Sequence[_HasRange | tuple[int, int]],
    *,
    config: MetricConfig | None = None,
) -> OneShotReport:
    """Score a repeat run's open-loop predictions by docs/spec.md §8 (the paper's one-shot metric).

    ``predictions``: one probability per frame of the repeat run, NaN where a frame has no
    prediction (the first 9 frames: no 10-frame history); NaN frames are left out of every sum
    (see the module doc). ``sections``: the run's sections in order, as `Section` objects (anything
    with ``start`` and ``stop``) or ``(start, stop)`` pairs of frame indexes, ``stop`` exclusive.

    >>> import numpy as np
    >>> p = np.zeros(40); p[25:] = 1.0  # 0 in the body and buffer, 1 in the last 15 frames
    >>> score_one_shot(p, [(0, 40)]).score
    1.0
    """
    config = config or MetricConfig()
    p = _check_predictions(predictions)
    ranges = _as_ranges(sections, int(p.shape[0]))
    reports = tuple(
        score_section(p, k, start, stop, config) for k, (start, stop) in enumerate(ranges)
    )
    geometric_mean = math.prod(r.section_score for r in reports) ** (1.0 / len(reports))
    n_penalised = sum(not r.passed for r in reports)
    return OneShotReport(
        score=geometric_mean * config.penalty**n_penalised,
        sections=reports,
        n_frames=int(p.shape[0]),
        config=config,
    )
