"""`LabelConfig`: every parameter of `drivelog label`, with the paper's rule as the default.

The defaults are docs/spec.md §2 exactly: thresholds 25 / 90 (normalised steering, -100..+100),
section end = the last 15 frames, training buffer = the 10 frames before it, the drive log's own
steering calibration, and every option off. The config is written into the dataset's
``meta/info.json`` (key ``label``); teach, eval and the navigator read it back with
`LabelConfig.from_dict` and call `drivelog.label.split_run` with it, so a section means the same
thing everywhere.

The rule (``rule``, per course: ``drivelog label --rule`` / ``--course-rule COURSE=RULE``):

``paper`` (default)
    docs/spec.md §2 exactly: a turn is a run of frames beyond ``turn_threshold`` that peaks at
    ``peak_threshold``. Right for steering that behaves as the paper's (an RC transmitter's
    proportional stick).
``heading``
    Turns from the heading the steering integrates to (`drivelog.label.heading`), for pulsed
    steering (keyboard or button taps of 1-5 frames at full lock) and weak steering (a car that
    never passes 0.3-0.5 of full lock). Needs the drive log's frame rate; uses its throttle as a
    speed proxy. Its parameters, in seconds and normalised steering so that they mean the same
    at 20 and 30 fps:

    ``heading_window_s`` (1.0 s)
        The heading rate is the (speed-weighted) steering averaged over a centred window of
        this many seconds: the heading change per second, as a percentage of full lock.
    ``turn_threshold`` (25, as docs/spec.md §2)
        A candidate turn's core: heading rate beyond +-this (the taps' density crosses
        docs/spec.md's threshold); cores of one direction less than ``heading_gap_s`` (0.5 s) apart
        join.
    ``heading_edge`` (10, normalised steering)
        A candidate's heading change is summed over the stretch around its core with heading
        rate beyond +-this (its gentle entry and exit).
    ``heading_peak`` (35, normalised steering)
        A turn's heading rate must reach +-this (the heading rule's ``peak_threshold``). A lone
        5-frame tap at full lock reaches 25 at 20 fps (33 at 15 fps).
    ``turn_heading_s`` (0.4 full-lock seconds)
        A turn's heading change, the sum of its speed-weighted steering / 100 / fps: one second
        at full lock at the course's typical speed is 1.0. A lone 5-frame tap is 0.25 at 20 fps.
    ``heading_weak_lock`` (60, normalised steering)
        Self-calibration for weak steering: a course whose full lock (the
        ``full_lock_percentile`` of |steering| over its runs) stays below this is rescaled so
        that it reads 100, as ``calibrate=auto`` does (0 = never). With ``calibrate=auto`` the
        course is always rescaled.
    ``heading_throttle`` (on)
        Weight the steering by the throttle (averaged over the window, relative to the
        course's median throttle while moving, clipped to 0..2) where the log has one.

    A turn's section runs where its heading change starts and ends: from the first to the last
    frame beyond ``turn_threshold`` (the calibrated steering, not the average) inside the
    core, lone correction taps at its edges (``heading_gap_s`` or more from the rest) left out;
    a turn within ``heading_gap_s`` of a run's start reaches it, and one within
    ``heading_gap_s`` or ``end_frames`` of its end (a trailing straight shorter than a section
    end is no section of its own). Section end and buffer stay
    docs/spec.md's (the last ``end_frames``; the ``buffer_frames`` before). Measured against the
    simulator's ground truth (small car, 20 fps, keyboard taps: 27 runs of 9 courses, 32 laps
    of 1x-2x speed sessions): every run and lap gives the true turns and every course's runs
    and laps agree; turns start -1..+3 and end -1..+4 frames from the truth (all laps: within
    9, 90 % within 3). On the real Donkey Car fixture (tests/fixtures/real) all four passes
    give S R, the one right-hand sweep.

Per-run options (applied by `split_run`, in this order, with either rule):

``calibrate``
    ``"log"`` (default): the drive log's normalised steering as recorded. ``"auto"``: full lock =
    the ``full_lock_percentile`` percentile of |steering| over the course's runs (over the one
    array for `split_run`); steering is rescaled so that it reads 100 there, clipped to +-100.
    For cars that never reach full lock (one Donkey car steers at most +-0.4 of its range).
``smooth_frames``
    A centred moving average over this many frames before thresholding (0 or 1 = off). The stored
    steering stays unsmoothed.
``merge_gap_frames``
    Two turns of the same direction separated by a straight gap shorter than this many frames
    become one turn (0 = off).
``min_section_frames``
    Sections shorter than this are absorbed (0 = off): a short turn becomes straight; a short
    straight between two turns of one direction joins them; a short straight between opposite
    turns is split between them at its middle. Straights at the start or end of a run are kept
    (the first task is straight).

Course options (applied by `label_drives`, which sees all runs of a course):

``align``
    Repair runs whose section sequence disagrees with the course's majority by dropping or
    merging sections of at most ``align_max_frames`` frames (edit distance over directions).
``sequence`` (per course: ``drivelog label --course-sequence COURSE=SEQ``)
    The course's expected sequence of directions, as the user drove it (e.g. ``"S R"``), in
    place of its runs' majority (docs/spec.md §2). For a recording whose runs take more than
    one route, none of them more than half: runs that give another sequence are
    ``inconsistent``, as with a majority. Empty (default): the majority.
``check_ends``
    Leave out (``inconsistent``) a run whose section end lies elsewhere than the course's other
    runs': the median, over them, of where their frames best match its end window is more than
    ``check_ends_frames`` from their own ends (`drivelog.label.end_check`; a course of three ok
    runs or more). For a recording whose passes stop short or were aborted.
``refine_ends``
    Move each section end by at most ``refine_window_frames`` to where its frames best match the
    same end in the course's other runs (mean absolute pixel difference at
    ``refine_height x refine_width``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

from drivelog.config_dict import enum_choice, typed_fields
from drivelog.contracts.drive_log import STEERING_NORM_LIMIT
from drivelog.errors import LabelError
from drivelog.label.consistency import parse_sequence

if TYPE_CHECKING:
    from collections.abc import Mapping


class Rule(StrEnum):
    PAPER = "paper"  # docs/spec.md §2: frames beyond turn_threshold that peak at peak_threshold
    HEADING = "heading"  # the heading the steering integrates to (pulsed and weak steering)


class Calibration(StrEnum):
    LOG = "log"  # the drive log's steering calibration (docs/spec.md §2)
    AUTO = "auto"  # full lock = a high percentile of |steering| over the course's runs


@dataclass(frozen=True, slots=True)
class LabelConfig:
    """Parameters of the section labels. Frame counts are frames of the drive log."""

    rule: Rule = Rule.PAPER
    turn_threshold: float = 25.0  # |steering_norm| beyond this is turning
    peak_threshold: float = 90.0  # a turn must reach this |steering_norm| somewhere
    end_frames: int = 15  # section end = the last end_frames frames of a section
    buffer_frames: int = 10  # training buffer = the buffer_frames before the end
    calibrate: Calibration = Calibration.LOG
    full_lock_percentile: float = 99.0  # percentile of |steering| taken as full lock (auto)
    smooth_frames: int = 0  # centred moving average before thresholding (0/1 = off)
    merge_gap_frames: int = 0  # merge same-direction turns across straights shorter than this
    min_section_frames: int = 0  # absorb sections shorter than this (0 = off)
    align: bool = False  # repair runs that disagree with the course's majority sequence
    align_max_frames: int = 30  # longest section --align may drop or merge away, frames
    sequence: str = ""  # the course's expected sequence, e.g. "S R" ("" = its runs' majority)
    check_ends: bool = False  # leave out runs whose ends lie elsewhere than the others' (images)
    check_ends_frames: int = 20  # most a run's end may lie from the others' ends, frames
    refine_ends: bool = False  # move section ends to match the course's other runs (images)
    refine_window_frames: int = 10  # most a section end may move, frames
    refine_height: int = (
        47  # image size the ends are compared at (docs/spec.md §4 model size or less)
    )
    refine_width: int = 84
    heading_window_s: float = 1.0  # heading rate = steering averaged over this, seconds
    heading_edge: float = 10.0  # a candidate turn: |heading rate| beyond this (normalised)
    heading_peak: float = 35.0  # a turn's |heading rate| reaches this (normalised)
    turn_heading_s: float = 0.4  # a turn's heading change, full-lock seconds
    heading_gap_s: float = 0.5  # candidates of one direction closer than this join, seconds
    heading_weak_lock: float = 60.0  # rescale a course whose full lock is below this (0 = off)
    heading_throttle: bool = True  # weight the steering by the throttle (a speed proxy)

    def __post_init__(self) -> None:
        calibrate: object = self.calibrate
        if not isinstance(calibrate, Calibration):
            object.__setattr__(
                self,
                "calibrate",
                enum_choice(Calibration, "calibrate", calibrate, error=LabelError),
            )
        rule: object = self.rule
        if not isinstance(rule, Rule):
            object.__setattr__(self, "rule", enum_choice(Rule, "rule", rule, error=LabelError))
        problems = []
        if not (0 < self.heading_edge < self.heading_peak <= STEERING_NORM_LIMIT):
            problems.append(
                f"heading thresholds must satisfy 0 < heading_edge ({self.heading_edge}) < "
                f"heading_peak ({self.heading_peak}) <= {STEERING_NORM_LIMIT:g}"
            )
        if not self.heading_window_s > 0:
            problems.append(f"heading_window_s must be > 0 seconds, got {self.heading_window_s}")
        problems.extend(
            f"{name} must be >= 0, got {getattr(self, name)}"
            for name in ("turn_heading_s", "heading_gap_s")
            if getattr(self, name) < 0
        )
        if not 0 <= self.heading_weak_lock <= STEERING_NORM_LIMIT:
            problems.append(
                f"heading_weak_lock must lie in [0, {STEERING_NORM_LIMIT:g}], "
                f"got {self.heading_weak_lock}"
            )
        if not (0 < self.turn_threshold < self.peak_threshold <= STEERING_NORM_LIMIT):
            problems.append(
                f"thresholds must satisfy 0 < turn_threshold ({self.turn_threshold}) < "
                f"peak_threshold ({self.peak_threshold}) <= {STEERING_NORM_LIMIT:g}"
            )
        if self.end_frames < 1:
            problems.append(f"end_frames must be at least 1, got {self.end_frames}")
        counts = (
            "buffer_frames",
            "smooth_frames",
            "merge_gap_frames",
            "min_section_frames",
            "align_max_frames",
            "check_ends_frames",
            "refine_window_frames",
        )
        problems.extend(
            f"{name} must be >= 0, got {getattr(self, name)}"
            for name in counts
            if getattr(self, name) < 0
        )
        if not 50.0 <= self.full_lock_percentile <= 100.0:
            problems.append(
                f"full_lock_percentile must lie in [50, 100], got {self.full_lock_percentile}"
            )
        if not (1 <= self.refine_height <= 47 and 1 <= self.refine_width <= 84):
            problems.append(
                f"refine size {self.refine_height}x{self.refine_width} must be at most 47x84 "
                "(the model size of docs/spec.md §4)"
            )
        if self.sequence:
            try:
                parse_sequence(self.sequence)
            except ValueError as exc:
                problems.append(f"sequence {self.sequence!r}: {exc}")
        if problems:
            raise LabelError("label parameters: " + "; ".join(problems))

    @property
    def options_on(self) -> tuple[str, ...]:
        """Names of the options that differ from the paper's rule."""
        default = LabelConfig()
        names = (
            "rule",
            "calibrate",
            "smooth_frames",
            "merge_gap_frames",
            "min_section_frames",
            "align",
            "sequence",
            "check_ends",
            "refine_ends",
        )
        return tuple(n for n in names if getattr(self, n) != getattr(default, n))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (the ``label`` key of ``meta/info.json``)."""
        data = dataclasses.asdict(self)
        data["calibrate"] = str(self.calibrate)
        data["rule"] = str(self.rule)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LabelConfig:
        """Strict inverse of `to_dict`: unknown keys and wrongly typed values are errors.

        Keys that are missing take their defaults (a dataset written before an option existed).
        """
        values = typed_fields(
            cls, data, "label parameters", error=LabelError, item="label parameter"
        )
        return cls(**values)


def course_label_config(info: Mapping[str, Any], course_id: str) -> LabelConfig:
    """The `LabelConfig` a dataset labelled ``course_id`` with.

    ``info`` is the dataset's ``meta/info.json``: ``info["course_label"][course_id]`` where the
    dataset records one per course (``--rule``/``--course-rule``), else ``info["label"]`` (a
    dataset written before per-course rules, or a course it does not hold), else the defaults.
    """
    per_course = info.get("course_label") or {}
    data = per_course.get(course_id, info.get("label", {}))
    return LabelConfig.from_dict(data)
