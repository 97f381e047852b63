"""One section table from label to metric: where teach, eval and repeat take a drive's sections.

A drive that a labelled dataset holds takes the sections the dataset holds for it
(``meta/sections.parquet``: after ``--align`` and ``--refine-ends``, the very sections its pairs
were built from). A dataset holds a drive when its ``meta/drives.parquet`` has the drive's course
and run id (from the drive log's metadata) for the same file (the stored path, relative to the
dataset, resolves to it, or its sha256 matches). Any other drive is cut by a label rule
(`drivelog.label.split_run`, with the drive log's fps and throttle): the dataset's rule for the
drive's course (``info["course_label"][course]``, else ``info["label"]``), else the rule given
(label options, or the rule a memory was taught with), else the paper's rule (docs/spec.md §2).

Every drive's sections say where they came from (`DriveSections.source`), in the words the
commands print and the outputs record::

    from dataset data (refined ends)
    label rule heading (dataset data's config for course lab-c00)
    label rule paper, min_section_frames=25 (label options)
    the paper's rule (default)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.dataset import DRIVES_COLUMNS, DRIVES_PATH, SECTIONS_COLUMNS, SECTIONS_PATH
from drivelog.contracts.sections import Section
from drivelog.errors import EvalError, LabelError
from drivelog.label.config import LabelConfig

if TYPE_CHECKING:
    import pandas as pd

LabelConfigLike = LabelConfig | Mapping[str, Any] | None


class RuleOrigin(StrEnum):
    """Why a label rule was chosen (printed with it)."""

    DEFAULT = "default"  # nothing was given: the paper's rule
    OPTIONS = "label options"  # the command's label flags
    MEMORY = "the memory's, as taught"  # the rule recorded in a memory file
    GIVEN = "given"  # a library caller's config


def resolve_label_config(label_config: LabelConfigLike) -> LabelConfig:
    """A `LabelConfig` from a config, its ``to_dict()`` (a dataset's info.json), or None (the
    docs/spec.md §2 defaults)."""
    if label_config is None:
        return LabelConfig()
    if isinstance(label_config, LabelConfig):
        return label_config
    try:
        return LabelConfig.from_dict(label_config)
    except LabelError as err:
        raise EvalError(f"label config: {err}") from err


def rule_name(config: LabelConfig) -> str:
    """The name of the config's labelling rule (``paper``, ``heading``)."""
    return str(config.rule)


# Options `split_run` does not apply (the rule's name, and the course options of `label_drives`)
_NOT_PER_RUN = frozenset(
    (
        "rule",
        "align",
        "align_max_frames",
        "sequence",
        "check_ends",
        "check_ends_frames",
        "refine_ends",
        "refine_window_frames",
        "refine_height",
        "refine_width",
    )
)


def rule_text(config: LabelConfig, origin: str) -> str:
    """``the paper's rule (default)`` or ``label rule NAME[, option=value ...] (origin)``, the
    options being those of the per-run rule that differ from the paper's."""
    if config == LabelConfig() and origin == RuleOrigin.DEFAULT:
        return "the paper's rule (default)"
    default = LabelConfig()
    changed = [
        f"{name}={_value(getattr(config, name))}"
        for name in config.to_dict()
        if name not in _NOT_PER_RUN and getattr(config, name) != getattr(default, name)
    ]
    options = f", {' '.join(changed)}" if changed else ""
    return f"label rule {rule_name(config)}{options} ({origin})"


def _value(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True, slots=True)
class DriveSections:
    """The sections of one drive and where they came from."""

    path: Path
    course_id: str
    run_id: str
    n_frames: int
    sections: tuple[Section, ...]
    config: LabelConfig  # the rule that defines them (a dataset's: the course's config)
    from_dataset: bool  # taken from a dataset's sections table
    source: str  # e.g. "from dataset D (refined ends)"; see the module docstring
    dataset: Path | None = None  # the dataset consulted (whether or not it held the drive)

    @property
    def sequence(self) -> tuple[str, ...]:
        return tuple(str(s.direction) for s in self.sections)

    def to_dict(self) -> dict[str, Any]:
        """What memory metadata and eval results record about the sections."""
        return {
            "source": self.source,
            "from_dataset": self.from_dataset,
            "dataset": None if self.dataset is None else str(self.dataset),
            "course_id": self.course_id,
            "run_id": self.run_id,
            "label_config": self.config.to_dict(),
            "ranges": [[s.start, s.stop] for s in self.sections],
        }


@dataclass(frozen=True, eq=False)
class DatasetSections:
    """The tables of a labelled dataset that say which drives it holds and their sections (the
    frame table is not read)."""

    root: Path
    info: dict[str, Any]
    drives: pd.DataFrame
    sections: pd.DataFrame

    @classmethod
    def read(cls, root: Path) -> DatasetSections:
        from drivelog.io.dataset import read_info, read_table

        root = Path(root)
        info = read_info(root)
        return cls(
            root=root,
            info=info,
            drives=read_table(root / DRIVES_PATH, DRIVES_COLUMNS),
            sections=read_table(root / SECTIONS_PATH, SECTIONS_COLUMNS),
        )

    @property
    def label_config(self) -> LabelConfig:
        """The dataset's global rule (``info["label"]``)."""
        return self._config(self.info.get("label", self.info.get("label_config")), "label")

    def course_config(self, course_id: str) -> LabelConfig:
        """The rule the dataset labels ``course_id`` with: its ``course_label`` entry, else the
        global ``label`` (`drivelog.label.config.course_label_config`)."""
        from drivelog.label.config import course_label_config

        try:
            return course_label_config(self.info, course_id)
        except LabelError as err:
            raise EvalError(f"{self.root}/meta/info.json (course {course_id}): {err}") from err

    def _config(self, data: object, key: str) -> LabelConfig:
        if not isinstance(data, Mapping):
            raise EvalError(
                f"{self.root}/meta/info.json: no label config under {key!r}; rebuild the "
                "dataset with `drivelog label`"
            )
        try:
            return LabelConfig.from_dict(data)
        except LabelError as err:
            raise EvalError(f"{self.root}/meta/info.json ({key}): {err}") from err

    @property
    def adjusted(self) -> str:
        """`` (aligned, refined ends)``: what the dataset's course options did to its sections."""
        config = self.label_config
        done = [
            name
            for name, on in (("aligned", config.align), ("refined ends", config.refine_ends))
            if on
        ]
        return f" ({', '.join(done)})" if done else ""

    def lookup(
        self, drive_log: Path, course_id: str, run_id: str
    ) -> tuple[list[Section] | None, str]:
        """(the dataset's sections of the drive, or None; why not, when None and it matters)."""
        from drivelog.io.atomic import sha256_file

        rows = self.drives[(self.drives.course_id == course_id) & (self.drives.run_id == run_id)]
        if rows.empty:
            return None, ""
        row = rows.iloc[0]
        stored = (self.root / str(row.path)).resolve()
        if stored != Path(drive_log).resolve() and sha256_file(drive_log) != str(row.sha256):
            return None, f"its run {course_id}/{run_id} is another file, {stored}"
        table = self.sections[
            (self.sections.course_id == course_id) & (self.sections.run_id == run_id)
        ].sort_values("section_index")
        if table.empty:
            return None, f"it left run {course_id}/{run_id} out: {row.reason or row.status}"
        from drivelog.contracts.dataset import Direction

        sections = [
            Section(Direction(str(d)), int(a), int(b))
            for d, a, b in zip(table.direction, table.start_frame, table.stop_frame, strict=True)
        ]
        return sections, ""


@dataclass(frozen=True, eq=False)
class SectionSource:
    """Where a command takes every drive's sections from (see the module docstring)."""

    rule: LabelConfig = field(default_factory=LabelConfig)
    origin: str = RuleOrigin.DEFAULT
    dataset: DatasetSections | None = None

    @classmethod
    def from_dataset(cls, root: Path) -> SectionSource:
        """The dataset's sections for its drives, its per-course rule for the others."""
        return cls(dataset=DatasetSections.read(Path(root)))

    @classmethod
    def from_rule(cls, config: LabelConfigLike, origin: str = RuleOrigin.GIVEN) -> SectionSource:
        if config is None:
            return cls()
        return cls(rule=resolve_label_config(config), origin=origin)

    @classmethod
    def from_memory_meta(cls, meta: Mapping[str, Any]) -> SectionSource:
        """The source a memory was taught with: its dataset when it was taught from one and the
        folder is still there, else the rule it recorded."""
        recorded = meta.get("sections")
        dataset = recorded.get("dataset") if isinstance(recorded, Mapping) else None
        if isinstance(dataset, str) and (Path(dataset) / "meta/info.json").is_file():
            return cls.from_dataset(Path(dataset))
        config = meta.get("label_config")
        if not config:
            return cls()
        origin = str(RuleOrigin.MEMORY)
        if isinstance(dataset, str):
            origin += f"; its dataset {dataset} is not here"
        return cls.from_rule(config, origin)

    def describe(self) -> str:
        """The source in one phrase (for a command's summary before any drive is read)."""
        if self.dataset is None:
            return rule_text(self.rule, self.origin)
        return (
            f"from dataset {self.dataset.root}{self.dataset.adjusted} for the runs it holds, "
            "else its label rule for the run's course"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "dataset": None if self.dataset is None else str(self.dataset.root),
            "rule": None if self.dataset is not None else self.rule.to_dict(),
            "describe": self.describe(),
        }

    def sections_of(self, drive_log: Path) -> DriveSections:
        """The sections of one drive log, and where they came from."""
        from drivelog.io.drive_log import DriveLogReader
        from drivelog.label.run_sections import split_run

        drive_log = Path(drive_log)
        with DriveLogReader(drive_log) as reader:
            meta = reader.meta
            controls = reader.controls()
        n_frames = len(controls)
        if n_frames == 0:
            raise EvalError(f"{drive_log}: the drive log has no frames")
        config, origin, note = self.rule, str(self.origin), ""
        if self.dataset is not None:
            held, note = self.dataset.lookup(drive_log, meta.course_id, meta.run_id)
            config = self.dataset.course_config(meta.course_id)
            if held is not None:
                _check_cover(drive_log, held, n_frames, self.dataset.root)
                return DriveSections(
                    drive_log,
                    meta.course_id,
                    meta.run_id,
                    n_frames,
                    tuple(held),
                    config,
                    from_dataset=True,
                    source=f"from dataset {self.dataset.root}{self.dataset.adjusted}",
                    dataset=self.dataset.root,
                )
            origin = f"dataset {self.dataset.root}'s config for course {meta.course_id}"
            if note:
                origin += f"; {note}"
        throttle = controls.throttle
        try:
            sections = split_run(
                controls.steering_norm,
                config,
                fps=float(meta.fps) if meta.fps else None,
                throttle=None if np.isnan(throttle).all() else throttle,
            )
        except LabelError as err:
            raise EvalError(f"{drive_log}: {err}") from err
        return DriveSections(
            drive_log,
            meta.course_id,
            meta.run_id,
            n_frames,
            tuple(sections),
            config,
            from_dataset=False,
            source=rule_text(config, origin),
            dataset=None if self.dataset is None else self.dataset.root,
        )


SectionsLike = SectionSource | LabelConfigLike


def section_source(dataset: Path | None, label: LabelConfig | None) -> SectionSource | None:
    """A command's source: ``--dataset`` (its sections, else its rule per course), the label
    options, or None (a memory's own source, else the paper's rule). Both at once is an error:
    the dataset decides."""
    if dataset is not None:
        if label is not None:
            raise EvalError(
                f"--dataset {dataset} decides the sections (its sections table, else its label "
                "rule for the run's course); drop the label options, or drop --dataset"
            )
        return SectionSource.from_dataset(dataset)
    if label is not None:
        return SectionSource.from_rule(label, RuleOrigin.OPTIONS)
    return None


def as_source(sections: SectionsLike) -> SectionSource:
    """A `SectionSource` from one, a label config (or its dict), or None (the paper's rule)."""
    if isinstance(sections, SectionSource):
        return sections
    return SectionSource.from_rule(sections)


def _check_cover(drive_log: Path, sections: list[Section], n_frames: int, root: Path) -> None:
    stop = 0
    for section in sections:
        if section.start != stop or section.stop <= section.start:
            break
        stop = section.stop
    if stop != n_frames:
        raise EvalError(
            f"{root}: its sections of {drive_log} do not cover the drive's {n_frames} frames "
            f"in order (they reach frame {stop}); re-label the dataset with `drivelog label`"
        )


def short_section_error(
    drive: DriveSections,
    *,
    needs: int,
    end_frames: int = 15,
    what: str = "a memory entry",
) -> EvalError | None:
    """The one-line error for the first section shorter than ``needs`` frames, with its fix."""
    short = [(k, s) for k, s in enumerate(drive.sections) if s.n_frames < needs]
    if not short:
        return None
    k, s = short[0]
    enough = end_frames + needs
    options = []
    if str(drive.config.rule) != "heading":
        options.append("--rule heading for pulsed or weak steering")
    if drive.config.min_section_frames < enough:
        options.append(f"--min-section-frames {enough}")
    rule = ", ".join(options) or "other thresholds"
    if drive.from_dataset:
        fix = (
            f"re-label the dataset so that sections hold at least {enough} frames (end "
            f"{end_frames} + window {needs}): `drivelog label ...` with {rule}"
        )
    else:
        fix = (
            f"give a label rule that makes sections of at least {enough} frames (end "
            f"{end_frames} + window {needs}): {rule}, or --dataset DATASET (its sections and "
            "rule); or record a longer drive"
        )
    return EvalError(
        f"{drive.path}: section {k} ({s.direction}, frames {s.start}..{s.stop - 1}) has "
        f"{s.n_frames} frames, fewer than the {needs} {what} needs ({len(short)} of "
        f"{len(drive.sections)} sections are this short; sections: {drive.source}); {fix}"
    )
