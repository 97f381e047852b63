"""The current code reads every versioned format as an earlier commit wrote it.

The files under ``tests/fixtures/formats/<format>-v<N>/`` were written once, by the commit their
README names, and are never rewritten: a change that stops reading one of them breaks old users'
files. A format's version goes up with a layout change; its old fixture stays and is still read
(or refused with the documented `FormatVersionError`, where the format says so).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from drivelog.contracts.drive_log import STEREO_CAMERAS
from drivelog.io.dataset import read_dataset
from drivelog.io.drive_log import DriveLogReader, read_model_frames
from drivelog.io.memory import read_memory
from drivelog.io.shards import PairReader, read_frames_manifest, read_pairs_manifest
from drivelog.label.build import label_drives
from drivelog.label.config import LabelConfig
from drivelog.model.checkpoint import load_checkpoint, restore_model

FORMATS = Path(__file__).resolve().parents[1] / "fixtures" / "formats"
DRIVE_LOG_V1 = FORMATS / "drive-log-v1"
DATASET_V1 = FORMATS / "dataset-v1"
SHARDS_V1 = FORMATS / "shards-v1"
DRIVE_LOG_V2 = FORMATS / "drive-log-v2"


def test_drive_log_v1_reads() -> None:
    with DriveLogReader(DRIVE_LOG_V1 / "run0.mcap") as reader:
        assert reader.meta.format_version == 1
        assert reader.meta.cameras == STEREO_CAMERAS
        assert reader.meta.frame_count == 54
        controls = reader.controls()
        assert len(controls) == 54
        np.testing.assert_array_equal(controls.frame_index, np.arange(54))
        assert controls.steering_norm.min() < -90  # the left turn
        frames = list(reader.iter_frames(10, 14))
        assert [f.index for f in frames] == [10, 11, 12, 13]
        assert all(len(f.images) == 2 and f.images[0][:2] == b"\xff\xd8" for f in frames)
    pixels = read_model_frames(DRIVE_LOG_V1 / "run1.mcap", height=12, width=16, start=0, stop=5)
    assert pixels.shape == (5, 6, 12, 16)


def test_drive_log_v2_reads_its_control_table() -> None:
    """Version 2 keeps steering in its own table: controls() equals the /control messages."""
    from drivelog.contracts.drive_log import CONTROL_TOPIC

    with DriveLogReader(DRIVE_LOG_V2 / "run0.mcap") as reader:
        assert reader.meta.format_version == 2
        assert reader.meta.frame_count == 54
        controls = reader.controls()
        assert len(controls) == 54
        assert controls.steering_norm.min() < -90  # the left turn
        messages = [m for _c, m in reader.messages([CONTROL_TOPIC])]
        assert len(messages) == 54
        frames = list(reader.iter_frames(10, 14))
        assert [f.index for f in frames] == [10, 11, 12, 13]


def test_drive_logs_v1_and_v2_label_alike(tmp_path: Path) -> None:
    """The same runs written as version 1 and as version 2 give the same sections."""
    for version in ("v1", "v2"):
        shutil.copytree(FORMATS / f"drive-log-{version}", tmp_path / version / "course")
        label_drives([tmp_path / version / "course"], tmp_path / f"ds-{version}", LabelConfig())
    old, new = read_dataset(tmp_path / "ds-v1"), read_dataset(tmp_path / "ds-v2")
    pd.testing.assert_frame_equal(new.sections, old.sections)
    assert list(new.drives.status) == ["ok", "ok"]


def test_drive_log_v1_labels_as_it_did(tmp_path: Path) -> None:
    """Labelling today's fixture drive logs gives the sections the writing commit gave them."""
    drives = tmp_path / "drive-log-v1"
    shutil.copytree(DRIVE_LOG_V1, drives)
    label_drives([drives], tmp_path / "dataset", LabelConfig())
    new = read_dataset(tmp_path / "dataset")
    old = read_dataset(DATASET_V1)
    assert list(new.drives.status) == ["ok", "ok"]
    pd.testing.assert_frame_equal(new.sections, old.sections)
    pd.testing.assert_frame_equal(new.frames, old.frames)


def test_dataset_v1_reads() -> None:
    dataset = read_dataset(DATASET_V1)
    assert dataset.info["format_version"] == 1
    assert sorted(dataset.drives.run_id) == ["run0", "run1"]
    assert len(dataset.frames) == 54 + 60
    assert dataset.drive_path("course", "run0") == (DRIVE_LOG_V1 / "run0.mcap").resolve()
    assert dataset.drive_path("course", "run0").is_file()


def test_shards_v1_read(tmp_path: Path) -> None:
    frames = read_frames_manifest(SHARDS_V1)
    assert (frames.height, frames.width, frames.channels) == (16, 24, 6)
    assert read_pairs_manifest(SHARDS_V1).data["format_version"] == 1
    reader = PairReader(SHARDS_V1, split="train", cache_dir=tmp_path / "cache")
    assert reader.num_pairs > 0
    batch = next(iter(reader.batches(seed=0)))
    assert len(batch) > 0
    run = reader.run_frames("course", "run1")
    assert run.shape == (60, 6, 16, 24)
    assert run.dtype == np.uint8
    assert int(run.max()) > int(run.min())  # real pixels, not zeros


def test_memory_v1_reads() -> None:
    memory = read_memory(FORMATS / "memory-v1" / "run0.npz")
    assert memory.sequence == ("straight", "left", "straight")
    assert memory.window == 10
    assert memory.frame_shape == (6, 16, 24)
    assert len(memory) == 3
    assert memory.gate is None  # taught before the progress gate: detection as the paper's


def test_memory_v2_reads_its_gate() -> None:
    """Version 2 adds the teach drive's progress track and the gate's configuration."""
    memory = read_memory(FORMATS / "memory-v2" / "run0.npz")
    assert memory.sequence == ("straight", "left", "straight")
    assert memory.frame_shape == (6, 16, 24)
    assert memory.gate is not None
    assert memory.gate["open_frames"] == 40
    assert memory.track is not None
    assert memory.track.shape[0] == 54  # one feature row per frame of the teach drive


def test_checkpoint_v1_reads() -> None:
    import torch

    checkpoint = load_checkpoint(FORMATS / "checkpoint-v1" / "best.pt")
    config = checkpoint.model_config
    assert (config.height, config.width, config.channels, config.layers) == (16, 24, 6, 2)
    model = restore_model(checkpoint)
    assert sum(int(p.numel()) for p in model.parameters()) > 0
    assert all(bool(torch.isfinite(p).all()) for p in model.parameters())
