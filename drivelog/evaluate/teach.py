"""Teach (docs/spec.md §7): one drive of a new path -> the memory queue the navigator repeats it
with.

The teach run's sections come from `drivelog.evaluate.sections.SectionSource`: the sections a
labelled dataset holds for it (refined ends included), else the label rule (the dataset's rule for
its course, the label options, or the paper's); for each section, in order, its direction and its
LAST 10 frames at model size go into the queue. The memory records where its sections came from
(``meta["sections"]``). Nothing is trained.

Version 2 memories also keep the progress feature of every teach frame (``track``) and the
progress gate's config (``meta["gate"]``; ``gate=None``: none), so eval, repeat and the runtime
fire only near the taught end of each section (`drivelog.evaluate.progress_gate`). `distinctiveness`
says, per section, whether a detector could tell its end from the rest of the teach drive.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog import __version__
from drivelog.contracts.dataset import INFO_PATH
from drivelog.contracts.memory import MEMORY_FORMAT, MEMORY_FORMAT_VERSION
from drivelog.contracts.sections import Section
from drivelog.contracts.shards import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    FRAMES_DIR,
    MANIFEST_NAME,
    WINDOW_FRAMES,
)
from drivelog.errors import EvalError
from drivelog.evaluate.progress_gate import (
    PROGRESS_FEATURES,
    GateConfig,
    TeachGate,
    progress_features,
    resolve_gate,
)
from drivelog.evaluate.sections import (
    LabelConfigLike,
    SectionsLike,
    as_source,
    resolve_label_config,
    short_section_error,
)
from drivelog.io.atomic import sha256_file
from drivelog.io.drive_log import DriveLogReader, read_model_frames
from drivelog.io.memory import Memory, write_memory
from drivelog.label.config import LabelConfig
from drivelog.model.channels import channel_mismatch, drive_channels
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from drivelog.model.detector import WindowScorer

LABEL_CONFIG_KEYS: Final = ("label", "label_config")  # where a dataset's info.json keeps it

__all__ = [
    "LabelConfigLike",
    "SectionsLike",
    "build_memory",
    "dataset_channels",
    "dataset_frame_size",
    "dataset_label_config",
    "distinctiveness",
    "resolve_label_config",
    "split_drive_log",
    "teach_memory",
]


def dataset_label_config(dataset_root: Path) -> LabelConfig:
    """The label config a dataset was labelled with (``meta/info.json``), so teach and eval cut
    sections exactly as the training data was cut."""
    info = _read_json(Path(dataset_root) / INFO_PATH, "dataset info")
    for key in LABEL_CONFIG_KEYS:
        if key in info:
            return resolve_label_config(info[key])
    raise EvalError(
        f"{Path(dataset_root) / INFO_PATH}: no label config (keys {', '.join(LABEL_CONFIG_KEYS)}); "
        "rebuild the dataset with `drivelog label`"
    )


def dataset_frame_size(dataset_root: Path) -> tuple[int, int]:
    """(height, width) of the dataset's model-size frames (``frames/manifest.json``), else the
    docs/spec.md §4 default 47 x 84."""
    path = Path(dataset_root) / FRAMES_DIR / MANIFEST_NAME
    if not path.is_file():
        return DEFAULT_HEIGHT, DEFAULT_WIDTH
    manifest = _read_json(path, "frames manifest")
    for place in (manifest, manifest.get("config"), manifest.get("frame_config")):
        if isinstance(place, Mapping) and "height" in place and "width" in place:
            return int(place["height"]), int(place["width"])
    return DEFAULT_HEIGHT, DEFAULT_WIDTH


def dataset_channels(dataset_root: Path) -> int | None:
    """The channel count of the dataset's model-size frames (``frames/manifest.json``), None
    before `drivelog pairs build` wrote them."""
    path = Path(dataset_root) / FRAMES_DIR / MANIFEST_NAME
    if not path.is_file():
        return None
    channels = _read_json(path, "frames manifest").get("channels")
    return channels if isinstance(channels, int) else None


def _read_json(path: Path, what: str) -> dict[str, Any]:
    if not path.is_file():
        raise EvalError(f"{path}: no {what}; is {path.parent.parent} a drivelog dataset?")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise EvalError(f"{path}: the {what} is not readable JSON ({err})") from err
    if not isinstance(data, dict):
        raise EvalError(f"{path}: the {what} is not a JSON object")
    return data


def split_drive_log(drive_log: Path, label_config: SectionsLike) -> list[Section]:
    """The sections of one drive log: a dataset's (`SectionSource`), else by the label rule."""
    return list(as_source(label_config).sections_of(Path(drive_log)).sections)


def check_drive_channels(drive_log: Path, channels: int | None, subject: str) -> None:
    """Refuse a drive whose frames have another channel count than ``subject`` takes."""
    if channels is None:
        return
    have, cameras = drive_channels(drive_log)
    if have != channels:
        raise EvalError(
            channel_mismatch(subject, channels, f"the drive log {drive_log}", have, cameras)
        )


def build_memory(
    drive_log: Path,
    *,
    label_config: SectionsLike = None,
    height: int = DEFAULT_HEIGHT,
    width: int = DEFAULT_WIDTH,
    window: int = WINDOW_FRAMES,
    channels: int | None = None,
    channels_of: str = "the model",
    gate: GateConfig | TeachGate | None = TeachGate(),  # noqa: B008 - frozen, one shared default
    scorer: WindowScorer | None = None,
    progress: Progress = NULL_PROGRESS,
) -> Memory:
    """The memory queue of one teach run, in memory (`teach_memory` also writes it).

    ``label_config``: a `SectionSource` (a dataset's sections, else a rule), a label config
    (or its dict), or None (the paper's rule). ``channels``: the channel count the model takes
    (``channels_of`` names it); a drive with another count is refused before any decoding.
    ``gate``: the progress gate's config stored in the memory (`TeachGate`, the default: one
    second of this drive; None: no gate; the track of progress features is stored either way).
    ``scorer``: a detector to judge, per section, whether its end is distinctive from the teach
    drive alone (`distinctiveness`, stored in ``meta["distinctiveness"]``).
    """
    drive_log = Path(drive_log)
    check_drive_channels(drive_log, channels, channels_of)
    drive = as_source(label_config).sections_of(drive_log)
    sections = drive.sections
    error = short_section_error(drive, needs=window)
    if error is not None:
        raise error
    with DriveLogReader(drive_log) as reader:
        meta = reader.meta
    gate = resolve_gate(gate, meta.fps)
    first, last = sections[0].start, sections[-1].stop
    with progress.task(f"teach {drive_log.name}", total=2) as task:
        taught = read_model_frames(drive_log, height=height, width=width, start=first, stop=last)
        task.advance()
        track = progress_features(taught)
        task.advance()
    frames = [taught[s.stop - window - first : s.stop - first] for s in sections]
    extra: dict[str, Any] = {}
    if scorer is not None:
        extra["distinctiveness"] = {
            "detector": scorer.name,
            "sections": distinctiveness(
                scorer,
                taught,
                [(s.start - first, s.stop - first) for s in sections],
                gate,
                offset=first,
            ),
        }
    return Memory(
        frames=np.stack(frames),
        directions=tuple(s.direction for s in sections),
        section_ranges=np.array([[s.start, s.stop] for s in sections], dtype=np.int64),
        meta={
            "format": MEMORY_FORMAT,
            "format_version": MEMORY_FORMAT_VERSION,
            "drivelog_version": __version__,
            "teach_path": str(drive_log),
            "teach_sha256": sha256_file(drive_log),
            "course_id": meta.course_id,
            "run_id": meta.run_id,
            "label_config": drive.config.to_dict(),
            "sections": drive.to_dict(),
            "cameras": list(meta.cameras),
            "channels": int(frames[0].shape[1]),
            "height": height,
            "width": width,
            "window": window,
            "track": {"start": first, "features": PROGRESS_FEATURES},
            "gate": None if gate is None else gate.to_dict(),
            **extra,
        },
        track=track,
    )


def distinctiveness(
    scorer: WindowScorer,
    frames: np.ndarray,
    ranges: list[tuple[int, int]],
    gate: GateConfig | None,
    *,
    end_frames: int = 30,
    alignment_slack: int = 15,
    offset: int = 0,
) -> list[dict[str, Any]]:
    """Per section: could ``scorer`` tell its end from the rest of the teach drive?

    The section's memory entry (its last ``window`` frames) is scored against every window of
    the teach drive (``frames``, sections ``ranges`` in its frame indexes) whose last frame is
    NOT in the section's last ``end_frames`` (the metric's end and buffer); frames are reported
    as teach frames (``offset`` + index in ``frames``). ``max_other`` is the
    highest such p and ``max_other_frame`` where; ``fires_elsewhere`` (and its first frame) says
    whether 5 consecutive such windows pass (p > 0.5): the end has a look-alike a trigger would
    take. With the gate, only windows of the section itself where the gate could be open count
    (``fires_in_gate``): from ``open_frames`` + ``alignment_slack`` frames before its end (the
    alignment of a repeat drive can lead by about an end's length: 15 frames on the simulator)
    to the end's buffer; ``distinct`` is the verdict under the memory's switching rule.
    """
    from drivelog.evaluate.metric import true_runs
    from drivelog.evaluate.one_shot import embed_frames, frame_windows
    from drivelog.evaluate.trigger import TRIGGER_FRAMES, TRIGGER_THRESHOLD

    window = int(scorer.window)
    embeddings = embed_frames(scorer, frames)
    windows = frame_windows(embeddings, window)  # row k ends at frame k + window - 1
    last = np.arange(window - 1, frames.shape[0])
    out = []
    for start, stop in ranges:
        reference = np.ascontiguousarray(windows[stop - window : stop - window + 1])
        p = np.empty(windows.shape[0], dtype=np.float64)
        for k in range(0, windows.shape[0], 512):
            test = np.ascontiguousarray(windows[k : k + 512])
            ref = np.repeat(reference, test.shape[0], axis=0)
            p[k : k + test.shape[0]] = np.asarray(scorer.score(ref, test)).reshape(-1)
        other = (last < stop - end_frames) | (last >= stop)
        above = (p > TRIGGER_THRESHOLD) & other
        fires = [a for a, z in true_runs(above) if z - a >= TRIGGER_FRAMES]
        in_gate = np.zeros_like(other)
        if gate is not None:
            opens = max(start, stop - 1 - gate.open_frames - alignment_slack)
            in_gate = other & (last >= opens) & (last < stop)
        fires_gated = [a for a, z in true_runs(above & in_gate) if z - a >= TRIGGER_FRAMES]
        masked = np.where(other, p, -np.inf)
        best = int(np.argmax(masked))
        out.append(
            {
                "max_other": float(masked[best]) if np.isfinite(masked[best]) else None,
                "max_other_frame": int(last[best]) + offset if np.isfinite(masked[best]) else None,
                "fires_elsewhere": bool(fires),
                "first_false_trigger_frame": int(last[fires[0]]) + TRIGGER_FRAMES - 1 + offset
                if fires
                else None,
                "fires_in_gate": bool(fires_gated),
                "distinct": not (fires_gated if gate is not None else fires),
            }
        )
    return out


def teach_memory(
    drive_log: Path,
    out: Path,
    *,
    label_config: SectionsLike = None,
    height: int = DEFAULT_HEIGHT,
    width: int = DEFAULT_WIDTH,
    channels: int | None = None,
    channels_of: str = "the model",
    gate: GateConfig | TeachGate | None = TeachGate(),  # noqa: B008 - frozen, one shared default
    scorer: WindowScorer | None = None,
    progress: Progress = NULL_PROGRESS,
) -> Memory:
    """Teach a path from one drive: write its memory queue to ``out`` (an ``.npz``) and return it.

    ``label_config``: where the sections come from; give the training dataset
    (`SectionSource.from_dataset`) so a section is the one the training data holds (refined ends
    included) or, for a drive it does not hold, is cut by the dataset's rule. ``height`` x
    ``width``: the model's input size. Same drive log and options => byte-identical file.
    """
    memory = build_memory(
        drive_log,
        label_config=label_config,
        height=height,
        width=width,
        channels=channels,
        channels_of=channels_of,
        gate=gate,
        scorer=scorer,
        progress=progress,
    )
    write_memory(Path(out), memory)
    return memory
