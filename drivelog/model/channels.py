"""Channel counts of models and drives: one message when they do not match.

A model-size frame stacks 3 colour channels per camera (docs/spec.md §4): 6 for a stereo drive log,
3 for a mono one. A model trained on one kind cannot read the other; the size (height x width) can
be right while the channel count is wrong, and the error must say which it is::

    the model mcn (best.pt) takes 6 channels (stereo), the drive log b.mcap has 3 (mono,
    camera center): use a model trained on mono drives, or ingest the recording with both
    cameras (`drivelog ingest ... --cameras L,R`)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Final

CHANNELS_PER_CAMERA: Final = 3


def channels_kind(channels: int) -> str:
    """``mono`` (3), ``stereo`` (6), else ``K cameras`` (or the raw count)."""
    if channels == CHANNELS_PER_CAMERA:
        return "mono"
    if channels == 2 * CHANNELS_PER_CAMERA:
        return "stereo"
    if channels % CHANNELS_PER_CAMERA == 0:
        return f"{channels // CHANNELS_PER_CAMERA} cameras"
    return f"{channels} channels, not 3 per camera"


def describe_channels(channels: int, cameras: Sequence[str] = ()) -> str:
    """``6 (stereo, cameras left, right)``: a count, its kind and, when known, the cameras."""
    if not cameras:
        return f"{channels} ({channels_kind(channels)})"
    noun = "camera" if len(cameras) == 1 else "cameras"
    return f"{channels} ({channels_kind(channels)}, {noun} {', '.join(cameras)})"


def channel_fix(wanted: int, have: int) -> str:
    """What to do when a model takes ``wanted`` channels and the drive has ``have``."""
    cameras = wanted // CHANNELS_PER_CAMERA
    if cameras == 1:
        ingest = "ingest the recording as mono (`drivelog ingest ... --cameras NAME`)"
    elif cameras == 2:
        ingest = "ingest the recording with both cameras (`drivelog ingest ... --cameras L,R`)"
    else:
        ingest = f"ingest the recording with {cameras} cameras (`drivelog ingest ... --cameras`)"
    return f"use a model trained on {channels_kind(have)} drives, or {ingest}"


def channel_mismatch(
    subject: str,
    wanted: int,
    drive: str,
    have: int,
    cameras: Sequence[str] = (),
) -> str:
    """The one-line message: ``{subject} takes N channels (kind), {drive} has M (...): fix``."""
    return (
        f"{subject} takes {wanted} channels ({channels_kind(wanted)}), {drive} has "
        f"{describe_channels(have, cameras)}: {channel_fix(wanted, have)}"
    )


def teach_repeat_mismatch(
    teach: str,
    teach_frames: tuple[int, Sequence[str]],
    repeat: str,
    repeat_frames: tuple[int, Sequence[str]],
) -> str:
    """The one-line message when a memory's frames and a repeat run's differ in channels;
    ``*_frames`` = (channels, camera names)."""
    have = describe_channels(*teach_frames).replace(" (", " channels (", 1)
    return (
        f"the teach run {teach} (the memory) has {have} but the repeat run {repeat} has "
        f"{describe_channels(*repeat_frames)}: teach and repeat on drives of the same cameras "
        "(`drivelog ingest ... --cameras` chooses them)"
    )


def drive_channels(drive_log: Path) -> tuple[int, tuple[str, ...]]:
    """(channels, camera names) of a drive log's model-size frames, from its metadata only."""
    from drivelog.io.drive_log import DriveLogReader

    with DriveLogReader(Path(drive_log)) as reader:
        cameras = tuple(reader.meta.cameras)
    return CHANNELS_PER_CAMERA * len(cameras), cameras


def model_channels(detector: object) -> int | None:
    """The channel count a detector's model takes (its config's ``channels``), None when it
    takes any (SeqSLAM) or does not say."""
    for owner in (getattr(detector, "config", None), getattr(detector, "model", None)):
        channels = getattr(owner, "channels", None)
        if isinstance(channels, int) and not isinstance(channels, bool):
            return channels
    return None


def model_label(detector: object) -> str:
    """``the model CHECKPOINT`` where the detector knows its file, else ``the model NAME``."""
    source = getattr(detector, "source", None)
    if isinstance(source, Path):
        return f"the model {source}"
    return f"the model {getattr(detector, 'name', '?')}"
