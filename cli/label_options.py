"""The label flags (``--rule``, ``--turn-threshold``, ... ``--heading-throttle``), declared once
for every command that takes them (`drivelog label`, `plot sections`, `teach`, `eval`,
`repeat`), and the label rule they give.

Each flag is named after the `LabelConfig` field it sets. `drivelog label` and `plot sections`
list them in their own order and pass their ``locals()`` to `label_config`; `teach`, `eval` and
`repeat` take the rule's flags with `label_rule_flags`, which hands them the rule as ``label``.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from typing import Annotated, Any

import typer

from drivelog.label.config import Calibration, LabelConfig, Rule

_D = LabelConfig()
SPLIT_PANEL = "Splitting (docs/spec.md §2 defaults)"
OPTIONS_PANEL = "Options for real, noisy steering (all off by default)"
HEADING_PANEL = "Heading rule (--rule heading: pulsed and weak steering)"

RuleOption = Annotated[
    Rule,
    typer.Option(
        help=(
            "paper: docs/spec.md §2's frame thresholds. heading: turns from the heading the "
            "steering integrates to, for pulsed (tapped) or weak steering."
        ),
        case_sensitive=False,
        rich_help_panel=SPLIT_PANEL,
    ),
]
HeadingWindow = Annotated[
    float,
    typer.Option(
        help="Heading rate = the steering averaged over this many seconds.",
        rich_help_panel=HEADING_PANEL,
    ),
]
HeadingEdge = Annotated[
    float,
    typer.Option(
        help=(
            "A turn's heading change is summed where |heading rate| is beyond this around its "
            "core (|heading rate| beyond --turn-threshold)."
        ),
        rich_help_panel=HEADING_PANEL,
    ),
]
HeadingPeak = Annotated[
    float,
    typer.Option(
        help="A turn's |heading rate| must reach this (a lone 5-frame tap at 20 fps: 25).",
        rich_help_panel=HEADING_PANEL,
    ),
]
TurnHeading = Annotated[
    float,
    typer.Option(
        help="A turn's heading change, full-lock seconds (1 s at full lock = 1.0).",
        rich_help_panel=HEADING_PANEL,
    ),
]
HeadingGap = Annotated[
    float,
    typer.Option(
        help=(
            "Turn cores of one direction closer than this many seconds join; a tap this far "
            "from the rest of its turn is a correction."
        ),
        rich_help_panel=HEADING_PANEL,
    ),
]
HeadingWeakLock = Annotated[
    float,
    typer.Option(
        help="Rescale a course whose full lock stays below this to 100 (0 = never).",
        rich_help_panel=HEADING_PANEL,
    ),
]
HeadingThrottle = Annotated[
    bool,
    typer.Option(
        "--heading-throttle/--no-heading-throttle",
        help="Weight the steering by the throttle (a speed proxy) where the log has one.",
        rich_help_panel=HEADING_PANEL,
    ),
]

TurnThreshold = Annotated[
    float,
    typer.Option(
        help="|steering_norm| beyond this is turning (normalised -100..+100).",
        rich_help_panel=SPLIT_PANEL,
    ),
]
PeakThreshold = Annotated[
    float,
    typer.Option(
        help="A turn must reach this |steering_norm| somewhere, else it stays straight.",
        rich_help_panel=SPLIT_PANEL,
    ),
]
EndFrames = Annotated[
    int,
    typer.Option(help="Section end = its last N frames.", rich_help_panel=SPLIT_PANEL),
]
BufferFrames = Annotated[
    int,
    typer.Option(
        help="Training buffer = the N frames before the section end (never a negative).",
        rich_help_panel=SPLIT_PANEL,
    ),
]
CalibrateOption = Annotated[
    Calibration,
    typer.Option(
        help=(
            "log: the drive log's steering calibration. auto: full lock = the "
            "--full-lock-percentile of |steering| over the course's runs, for cars that never "
            "reach full lock."
        ),
        case_sensitive=False,
        rich_help_panel=SPLIT_PANEL,
    ),
]
FullLockPercentile = Annotated[
    float,
    typer.Option(
        help="Percentile of |steering| taken as full lock with --calibrate auto.",
        rich_help_panel=SPLIT_PANEL,
    ),
]
SmoothFrames = Annotated[
    int,
    typer.Option(
        help="Moving average over N frames before thresholding (0 = off).",
        rich_help_panel=OPTIONS_PANEL,
    ),
]
MergeGapFrames = Annotated[
    int,
    typer.Option(
        help="Merge two turns of one direction across a straight shorter than N frames (0 = off).",
        rich_help_panel=OPTIONS_PANEL,
    ),
]
MinSectionFrames = Annotated[
    int,
    typer.Option(
        help=(
            "Absorb sections shorter than N frames into their neighbours (0 = off); straights "
            "at the start or end of a run are kept."
        ),
        rich_help_panel=OPTIONS_PANEL,
    ),
]

# The flags of the label rule proper: how a run is cut into sections.
RULE_FLAGS: tuple[str, ...] = (
    "rule",
    "turn_threshold",
    "peak_threshold",
    "calibrate",
    "full_lock_percentile",
    "smooth_frames",
    "merge_gap_frames",
    "min_section_frames",
    "heading_window_s",
    "heading_edge",
    "heading_peak",
    "turn_heading_s",
    "heading_gap_s",
    "heading_weak_lock",
    "heading_throttle",
)
# The rule's flags and the end/buffer frames of a section (what `drivelog label` also takes).
SPLIT_FLAGS: tuple[str, ...] = (*RULE_FLAGS, "end_frames", "buffer_frames")


def label_config(flags: Mapping[str, object], names: tuple[str, ...] = SPLIT_FLAGS) -> LabelConfig:
    """The `LabelConfig` of the flags `names` in `flags` (a command's ``locals()``); the fields
    not named keep their defaults."""
    return LabelConfig(**{name: flags[name] for name in names})  # type: ignore[arg-type]


def label_options(flags: Mapping[str, object]) -> LabelConfig | None:
    """The label rule the rule flags in `flags` give, None when they give the default (nothing
    was asked)."""
    config = label_config(flags, RULE_FLAGS)
    return None if config == LabelConfig() else config


# The rule's flags as `label_rule_flags` adds them, in --help order.
_RULE_OPTIONS: dict[str, Any] = {
    "rule": RuleOption,
    "turn_threshold": TurnThreshold,
    "peak_threshold": PeakThreshold,
    "calibrate": CalibrateOption,
    "full_lock_percentile": FullLockPercentile,
    "smooth_frames": SmoothFrames,
    "merge_gap_frames": MergeGapFrames,
    "min_section_frames": MinSectionFrames,
    "heading_window_s": HeadingWindow,
    "heading_edge": HeadingEdge,
    "heading_peak": HeadingPeak,
    "turn_heading_s": TurnHeading,
    "heading_gap_s": HeadingGap,
    "heading_weak_lock": HeadingWeakLock,
    "heading_throttle": HeadingThrottle,
}


def label_rule_flags(command: Callable[..., None]) -> Callable[..., None]:
    """A typer command whose parameter ``label: LabelConfig | None`` becomes the rule's flags
    (`RULE_FLAGS`, where ``label`` stands in the signature); the command is called with
    ``label=label_options(those flags)``."""
    signature = inspect.signature(command, eval_str=True)
    parameters: list[inspect.Parameter] = []
    for parameter in signature.parameters.values():
        if parameter.name != "label":
            parameters.append(parameter)
            continue
        parameters += [
            inspect.Parameter(name, parameter.kind, default=getattr(_D, name), annotation=option)
            for name, option in _RULE_OPTIONS.items()
        ]

    @functools.wraps(command)
    def run(**flags: Any) -> None:
        rule = {name: flags.pop(name) for name in RULE_FLAGS}
        command(**flags, label=label_options(rule))

    run.__signature__ = signature.replace(parameters=parameters)  # type: ignore[attr-defined]
    return run
