"""Read, write, edit and apply a dataset's hand corrections (`drivelog.contracts.overrides`).

`label_drives` calls `read_overrides` on the dataset it is about to replace and `apply_overrides`
right after the rule split every run: a corrected run gets its ``sections`` from the file, an
excluded one leaves the course's majority and pairing. A correction that no longer fits (a run
no drive log holds, a drive log of another length) is not applied and becomes a warning, and the
file is kept in the new dataset unchanged, so nothing a user corrected is ever lost.

The edit functions (`move_boundary`, `merge_sections`, `split_section`, `set_direction`) are the
corrections `drivelog review` offers, as pure functions over section lists.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelog.contracts.dataset import Direction
from drivelog.contracts.overrides import (
    OVERRIDES_FIX,
    OVERRIDES_PATH,
    Overrides,
    OverridesError,
    SectionSpan,
)
from drivelog.contracts.sections import Section
from drivelog.io.atomic import atomic_open

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence


@dataclass(frozen=True, slots=True)
class OverridesFile:
    """An overrides file as read: its corrections, its exact bytes and their sha256."""

    path: Path
    overrides: Overrides
    data: bytes

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.data).hexdigest()


def overrides_path(dataset: Path) -> Path:
    return Path(dataset) / OVERRIDES_PATH


def parse_overrides(data: bytes, *, where: str) -> Overrides:
    """Parse the file's bytes; a malformed one is an `OverridesError` naming ``where``."""
    try:
        document = json.loads(data)
    except (ValueError, UnicodeDecodeError) as err:
        raise OverridesError(f"{where}: not readable JSON ({err}); {OVERRIDES_FIX}") from err
    return Overrides.from_dict(document, where=where)


def read_overrides(dataset: Path) -> OverridesFile | None:
    """``DATASET/meta/overrides.json``, or None where there is none."""
    path = overrides_path(dataset)
    if not path.is_file():
        return None
    data = path.read_bytes()
    return OverridesFile(path=path, overrides=parse_overrides(data, where=str(path)), data=data)


def overrides_bytes(overrides: Overrides) -> bytes:
    """The file's bytes: sorted keys, indented, trailing newline (byte-stable)."""
    return (json.dumps(overrides.to_dict(), indent=2, sort_keys=True) + "\n").encode()


def write_overrides(dataset: Path, overrides: Overrides) -> Path:
    """Write ``DATASET/meta/overrides.json`` atomically (a crash leaves the old file whole)."""
    path = overrides_path(dataset)
    with atomic_open(path, "wb") as handle:
        handle.write(overrides_bytes(overrides))
    return path


def spans_of(sections: Sequence[Section]) -> tuple[SectionSpan, ...]:
    return tuple(SectionSpan(s.direction, s.start, s.stop) for s in sections)


def sections_of(spans: Sequence[SectionSpan]) -> list[Section]:
    return [Section(s.direction, s.start_frame, s.stop_frame) for s in spans]


def _check_index(sections: Sequence[Section], index: int, what: str) -> None:
    if not 0 <= index < len(sections):
        raise OverridesError(
            f"{what}: no section {index}; the run has sections 0..{len(sections) - 1}"
        )


def move_boundary(sections: Sequence[Section], index: int, frame: int) -> list[Section]:
    """Move the boundary after section ``index`` (its stop, the next one's start) to ``frame``.

    Both sections keep at least one frame; a boundary outside that is an `OverridesError`.
    """
    _check_index(sections, index, "move boundary")
    if index == len(sections) - 1:
        raise OverridesError(
            f"move boundary: section {index} is the run's last; its end is the run's end"
        )
    low, high = sections[index].start + 1, sections[index + 1].stop - 1
    if not low <= frame <= high:
        raise OverridesError(
            f"move boundary: frame {frame} is outside {low}..{high}, where sections {index} and "
            f"{index + 1} both keep a frame"
        )
    out = list(sections)
    out[index] = Section(out[index].direction, out[index].start, frame)
    out[index + 1] = Section(out[index + 1].direction, frame, out[index + 1].stop)
    return out


def merge_sections(sections: Sequence[Section], index: int) -> list[Section]:
    """Merge section ``index`` with the next one; the merged section keeps ``index``'s direction."""
    _check_index(sections, index, "merge")
    if index == len(sections) - 1:
        raise OverridesError(f"merge: section {index} is the run's last; nothing follows it")
    out = list(sections)
    out[index : index + 2] = [Section(out[index].direction, out[index].start, out[index + 1].stop)]
    return out


def split_section(
    sections: Sequence[Section], index: int, frame: int, direction: Direction | None = None
) -> list[Section]:
    """Split section ``index`` at ``frame``; the second part gets ``direction`` (or the same)."""
    _check_index(sections, index, "split")
    s = sections[index]
    if not s.start < frame < s.stop:
        raise OverridesError(
            f"split: frame {frame} is not inside section {index} ({s.start + 1}..{s.stop - 1})"
        )
    out = list(sections)
    out[index : index + 1] = [
        Section(s.direction, s.start, frame),
        Section(direction or s.direction, frame, s.stop),
    ]
    return out


def set_direction(sections: Sequence[Section], index: int, direction: Direction) -> list[Section]:
    _check_index(sections, index, "set direction")
    out = list(sections)
    out[index] = Section(direction, out[index].start, out[index].stop)
    return out


@dataclass
class AppliedOverrides:
    """What `apply_overrides` did: per run key, the corrected sections and the exclusions."""

    sections: dict[tuple[str, str], list[Section]] = field(default_factory=dict)
    excluded: dict[tuple[str, str], str] = field(default_factory=dict)  # key -> reason
    warnings: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)  # the ``overrides`` key of info.json


def apply_overrides(
    file: OverridesFile, runs: Mapping[tuple[str, str], tuple[int, list[Section] | None]]
) -> AppliedOverrides:
    """Apply ``file`` to ``runs`` (key -> (frames, the rule's sections or None if unlabelled)).

    A correction for a run no drive log holds, or one made on a drive log of another length, is
    skipped with a warning naming the file and what to do.
    """
    out = AppliedOverrides()
    applied: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    for run in file.overrides.runs:
        problem = None
        if run.key not in runs:
            problem = "no drive log given holds this run"
        else:
            n_frames, rule_sections = runs[run.key]
            if n_frames != run.n_frames:
                problem = (
                    f"the corrections were made on {run.n_frames} frames, the drive log has "
                    f"{n_frames}"
                )
            elif run.sections is not None and rule_sections is None:
                problem = "the run could not be labelled, so its sections cannot be corrected"
        if problem is not None:
            out.warnings.append(
                f"{file.path}: {run.name}: {problem}; its corrections are kept in the file but "
                "not applied (correct the run again in `drivelog review`, or remove it there)"
            )
            skipped.append({"course_id": run.course_id, "run_id": run.run_id, "why": problem})
            continue
        if run.sections is not None:
            out.sections[run.key] = sections_of(run.sections)
        if run.excluded:
            out.excluded[run.key] = run.reason or "no reason given"
        applied.append(
            {
                "course_id": run.course_id,
                "run_id": run.run_id,
                "sections": run.sections is not None,
                "excluded": run.excluded,
                "edits": [e.to_dict() for e in run.edits],
            }
        )
    out.info = {
        "path": OVERRIDES_PATH,
        "sha256": file.sha256,
        "applied": applied,
        "skipped": skipped,
    }
    return out
