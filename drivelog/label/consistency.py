"""Course consistency (docs/spec.md §2): every run of a course must give the same sequence of
directions.

`majority_sequence` finds the most common sequence of a course's runs (the expected one only when
it is `Majority.strict`: more than half the runs give it); `align_sections` repairs a run
that disagrees by dropping or merging its short sections (the ``--align`` option), the smallest
repair in frames that turns its sequence into the majority's.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivelog.contracts.dataset import Direction
from drivelog.contracts.sections import DIRECTION_CODE, Section, labels_from_sections

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

Sequence_ = tuple[Direction, ...]

_LETTER = {Direction.STRAIGHT: "S", Direction.LEFT: "L", Direction.RIGHT: "R"}


def sequence_of(sections: Sequence[Section]) -> Sequence_:
    """The directions of ``sections``, in order."""
    return tuple(s.direction for s in sections)


def format_sequence(sequence: Sequence[Direction]) -> str:
    """A short form for messages: ``S L S R S``."""
    return " ".join(_LETTER[d] for d in sequence) or "(none)"


def parse_sequence(text: str) -> Sequence_:
    """A sequence written by a user: letters or words, e.g. ``"S R"``, ``"S,R"``, ``"SR"``,
    ``"straight,right"``. Raises ValueError naming what it cannot read."""
    words = {d.value: d for d in Direction}
    letters = {letter: d for d, letter in _LETTER.items()}
    out: list[Direction] = []
    for token in text.replace(",", " ").split():
        key = token.strip().lower()
        if key in words:
            out.append(words[key])
        elif all(c.upper() in letters for c in key):
            out.extend(letters[c.upper()] for c in key)
        else:
            raise ValueError(f"{token!r} is no direction: write S, L, R or straight, left, right")
    if not out:
        raise ValueError("the sequence is empty")
    return tuple(out)


def edit_distance(a: Sequence[Direction], b: Sequence[Direction]) -> int:
    """Levenshtein distance between two direction sequences."""
    previous = list(range(len(b) + 1))
    for i, x in enumerate(a, start=1):
        current = [i]
        for j, y in enumerate(b, start=1):
            current.append(min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (x != y)))
        previous = current
    return previous[-1]


@dataclass(frozen=True, slots=True)
class Majority:
    """The sequence a course is expected to have and how many runs give it."""

    sequence: Sequence_
    runs: int
    tie: bool  # another sequence has as many runs
    total: int = 0  # runs counted

    @property
    def strict(self) -> bool:
        """More than half of the runs give the sequence (so no other sequence ties it)."""
        return 2 * self.runs > self.total


def majority_sequence(sequences: Mapping[str, Sequence_]) -> Majority | None:
    """The most common sequence over the runs (by run id order in ``sequences``).

    Ties go to the sequence with fewer sections (``--align`` can only drop or merge), then to the
    one of the earliest run. None when there is no run.
    """
    if not sequences:
        return None
    counts = Counter(sequences.values())
    first_seen: dict[Sequence_, int] = {}
    for k, seq in enumerate(sequences.values()):
        first_seen.setdefault(seq, k)
    best = min(counts, key=lambda s: (-counts[s], len(s), first_seen[s]))
    tie = sum(1 for s in counts if counts[s] == counts[best]) > 1
    return Majority(sequence=best, runs=counts[best], tie=tie, total=len(sequences))


@dataclass(frozen=True, slots=True)
class Repair:
    """One section that ``--align`` dropped, merged or split to match the course's sequence."""

    course_id: str
    run_id: str
    section_index: int  # in the run's sections before the repair
    direction: Direction  # its direction before the repair
    start: int
    stop: int
    action: str  # "dropped" | "merged" | "split"
    becomes: str  # what its frames became, e.g. "straight", "left", "left|right"

    @property
    def n_frames(self) -> int:
        return self.stop - self.start

    def describe(self) -> str:
        what = {
            "dropped": f"dropped (now {self.becomes})",
            "merged": f"merged into the {self.becomes} turn around it",
            "split": "split between its neighbours (" + self.becomes.replace("|", " | ") + ")",
        }[self.action]
        return (
            f"course {self.course_id} run {self.run_id}: section {self.section_index} "
            f"({self.direction}, frames {self.start}-{self.stop - 1}, {self.n_frames} frames) "
            f"{what}"
        )

    def to_dict(self) -> dict[str, object]:
        return {
            "course_id": self.course_id,
            "run_id": self.run_id,
            "section_index": self.section_index,
            "direction": str(self.direction),
            "start_frame": self.start,
            "stop_frame": self.stop,
            "action": self.action,
            "becomes": self.becomes,
        }


@dataclass(frozen=True, slots=True)
class Alignment:
    """A run's labels after ``--align`` and the repairs that got it there."""

    labels: np.ndarray  # int8 per frame
    repairs: list[Repair]


def align_sections(
    sections: Sequence[Section],
    target: Sequence[Direction],
    *,
    max_frames: int,
    course_id: str = "",
    run_id: str = "",
) -> Alignment | None:
    """Drop or merge sections of at most ``max_frames`` frames so the run's sequence is ``target``.

    Keeps a subsequence of the sections whose merged directions equal ``target`` and removes the
    others at the least total frames: a removed block between two kept sections of one target
    section takes their direction (a dropped turn, or a straight merged into the turn around it);
    between two target sections it is split at its middle; before the first or after the last
    kept section it joins that section. None when no such repair exists.
    """
    m, k = len(sections), len(target)
    if m == 0 or k == 0:
        return None
    lengths = [s.n_frames for s in sections]
    frames_before = np.concatenate(([0], np.cumsum(lengths)))
    blocked = np.concatenate(([0], np.cumsum([n > max_frames for n in lengths])))

    def removable(a: int, b: int) -> bool:  # sections a..b-1 may all be removed
        return bool(blocked[b] - blocked[a] == 0)

    def cost(a: int, b: int) -> tuple[int, int]:
        return int(frames_before[b] - frames_before[a]), b - a

    best: dict[tuple[int, int], tuple[tuple[int, int], tuple[int, int] | None]] = {}
    for i, section in enumerate(sections):
        for j in range(k):
            if section.direction != target[j]:
                continue
            options: list[tuple[tuple[int, int], tuple[int, int] | None]] = []
            if j == 0 and removable(0, i):
                options.append((cost(0, i), None))
            for p in range(i):
                if not removable(p + 1, i):
                    continue
                for q in (j, j - 1):
                    if q < 0 or (p, q) not in best:
                        continue
                    if q == j and sections[p].direction != section.direction:
                        continue
                    previous = best[(p, q)][0]
                    gap = cost(p + 1, i)
                    options.append(((previous[0] + gap[0], previous[1] + gap[1]), (p, q)))
            if options:
                best[(i, j)] = min(options, key=lambda o: (o[0], o[1] or (-1, -1)))
    finals = []
    for i in range(m):
        if (i, k - 1) in best and removable(i + 1, m):
            total, tail = best[(i, k - 1)][0], cost(i + 1, m)
            finals.append(((total[0] + tail[0], total[1] + tail[1]), i))
    if not finals:
        return None
    _total, last = min(finals)
    kept: list[tuple[int, int]] = []
    state: tuple[int, int] | None = (last, k - 1)
    while state is not None:
        kept.append(state)
        state = best[state][1]
    kept.reverse()
    return _apply(sections, kept, course_id=course_id, run_id=run_id)


def _apply(
    sections: Sequence[Section], kept: list[tuple[int, int]], *, course_id: str, run_id: str
) -> Alignment:
    labels = labels_from_sections(list(sections), sections[-1].stop)
    repairs: list[Repair] = []

    def fill(a: int, b: int, direction: Direction, action: str | None = None) -> None:
        for idx in range(a, b):
            s = sections[idx]
            labels[s.start : s.stop] = DIRECTION_CODE[direction]
            act = action or ("merged" if s.direction == Direction.STRAIGHT else "dropped")
            repairs.append(
                Repair(course_id, run_id, idx, s.direction, s.start, s.stop, act, direction)
            )

    first, _ = kept[0]
    fill(0, first, sections[first].direction)
    for (p, q), (i, j) in itertools.pairwise(kept):
        if i == p + 1:
            continue
        if q == j:
            fill(p + 1, i, sections[i].direction)
            continue
        start, stop = sections[p + 1].start, sections[i - 1].stop
        middle = start + (stop - start) // 2
        labels[start:middle] = DIRECTION_CODE[sections[p].direction]
        labels[middle:stop] = DIRECTION_CODE[sections[i].direction]
        becomes = f"{sections[p].direction}|{sections[i].direction}"
        for idx in range(p + 1, i):
            s = sections[idx]
            repairs.append(
                Repair(course_id, run_id, idx, s.direction, s.start, s.stop, "split", becomes)
            )
    last, _ = kept[-1]
    fill(last + 1, len(sections), sections[last].direction)
    return Alignment(labels=labels, repairs=repairs)
