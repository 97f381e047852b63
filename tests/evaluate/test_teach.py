"""Teach (docs/spec.md §7) on real factory drive logs: the memory queue, its file, and the label
rule."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from drivelog.errors import EvalError
from drivelog.evaluate.progress_gate import GateConfig, progress_features
from drivelog.evaluate.teach import (
    build_memory,
    dataset_frame_size,
    dataset_label_config,
    distinctiveness,
    resolve_label_config,
    teach_memory,
)
from drivelog.io.atomic import sha256_file
from drivelog.io.drive_log import read_model_frames
from drivelog.io.memory import read_memory
from drivelog.label.config import LabelConfig
from tests.factories import steering_profile

COURSE = [("straight", 30), ("left", 25), ("straight", 31), ("right", 20)]


@pytest.fixture
def teach_run(drive_log_factory: Callable[..., Path]) -> Path:
    return drive_log_factory(
        steering_norm=steering_profile(COURSE), width=84, height=47, course_id="c", run_id="a"
    )


def test_memory_holds_each_sections_last_ten_frames(teach_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "memory.npz"
    memory = teach_memory(teach_run, out)
    assert memory.sequence == ("straight", "left", "straight", "right")
    assert memory.section_ranges.tolist() == [[0, 30], [30, 55], [55, 86], [86, 106]]
    assert memory.frames.shape == (4, 10, 6, 47, 84)
    every_frame = read_model_frames(teach_run, height=47, width=84)
    for k, (_, stop) in enumerate(memory.section_ranges):
        np.testing.assert_array_equal(memory.frames[k], every_frame[stop - 10 : stop])
    meta = memory.meta
    assert meta["teach_sha256"] == sha256_file(teach_run)
    assert (meta["course_id"], meta["run_id"]) == ("c", "a")
    assert meta["label_config"] == LabelConfig().to_dict()
    assert (meta["channels"], meta["height"], meta["width"], meta["window"]) == (6, 47, 84, 10)
    back = read_memory(out)
    np.testing.assert_array_equal(back.frames, memory.frames)
    assert back.sequence == memory.sequence
    assert back.meta == {**meta}


def test_teach_is_byte_deterministic(teach_run: Path, tmp_path: Path) -> None:
    teach_memory(teach_run, tmp_path / "a.npz")
    teach_memory(teach_run, tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def test_the_label_config_decides_the_sections(teach_run: Path) -> None:
    # the factory's turns ramp 80 -> 100 -> 80 over the turn: the 25-frame left turn reaches
    # 100 exactly, the 20-frame right turn only 99.7; with a peak threshold of 100 (a dict, as
    # read from a dataset's info.json) the right turn stays straight and joins the straight.
    config = {**LabelConfig().to_dict(), "peak_threshold": 100.0}
    memory = build_memory(teach_run, label_config=config)
    assert memory.sequence == ("straight", "left", "straight")
    assert memory.section_ranges.tolist() == [[0, 30], [30, 55], [55, 106]]
    with pytest.raises(EvalError, match=r"label config: .*unknown key"):
        build_memory(teach_run, label_config={"no_such_option": 1})
    # a smaller model size is decoded at that size
    assert build_memory(teach_run, height=24, width=42).frame_shape == (6, 24, 42)


def test_a_dataset_gives_its_label_config_and_frame_size(tmp_path: Path) -> None:
    root = tmp_path / "dataset"
    (root / "meta").mkdir(parents=True)
    label = LabelConfig(turn_threshold=30.0, min_section_frames=12)
    (root / "meta/info.json").write_text(json.dumps({"label": label.to_dict()}))
    assert dataset_label_config(root) == label
    assert dataset_frame_size(root) == (47, 84)
    (root / "frames").mkdir()
    (root / "frames/manifest.json").write_text(json.dumps({"config": {"height": 94, "width": 168}}))
    assert dataset_frame_size(root) == (94, 168)
    (root / "meta/info.json").write_text(json.dumps({"format": "drivelog-dataset"}))
    with pytest.raises(EvalError, match=r"info.json: no label config"):
        dataset_label_config(root)
    with pytest.raises(EvalError, match="no dataset info"):
        dataset_label_config(tmp_path / "nowhere")
    assert resolve_label_config(None) == LabelConfig()
    assert resolve_label_config(label) is label


def test_a_section_shorter_than_a_window_is_refused(
    drive_log_factory: Callable[..., Path], tmp_path: Path
) -> None:
    path = drive_log_factory(
        steering_norm=steering_profile([("straight", 30), ("left", 6), ("straight", 30)]),
        width=84,
        height=47,
    )
    with pytest.raises(
        EvalError, match=r"section 1 \(left, frames 30..35\) has 6 frames, fewer than the 10"
    ):
        teach_memory(path, tmp_path / "m.npz")
    assert not (tmp_path / "m.npz").exists()
    # the label rule's minimum section length absorbs the short turn
    memory = build_memory(path, label_config=LabelConfig(min_section_frames=10))
    assert memory.sequence == ("straight",)


def test_the_memory_keeps_every_taught_frames_progress_feature(teach_run: Path) -> None:
    memory = build_memory(teach_run)
    assert memory.meta["format_version"] == 2
    assert memory.track is not None
    assert memory.track.shape == (106, 2 * 32 * 16)
    np.testing.assert_array_equal(
        memory.section_track(2),
        progress_features(read_model_frames(teach_run, height=47, width=84)[55:86]),
    )
    assert memory.gate == GateConfig().to_dict()
    assert build_memory(teach_run, gate=None).gate is None


class EndOf:
    """p = 1 for a window whose last frame's mean pixel equals the reference's last one."""

    name = "end-of"
    window = 10

    def embed(self, frames: np.ndarray) -> np.ndarray:
        return frames.reshape(frames.shape[0], -1).mean(axis=1, keepdims=True).astype(np.float32)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        return (np.abs(reference[:, -1, 0] - test[:, -1, 0]) < 1e-3).astype(np.float32)


def test_distinctiveness_flags_an_end_that_a_window_elsewhere_passes() -> None:
    frames = np.zeros((100, 3, 4, 4), dtype=np.uint8)
    frames[:, :, 0, 0] = np.arange(100, dtype=np.uint8)[:, None]  # every frame its own mean
    frames[10:16] = frames[59]  # 6 frames early in section 0 look like its end (frame 59)
    ranges = [(0, 60), (60, 100)]
    ungated = distinctiveness(EndOf(), frames, ranges, None, offset=5)
    assert ungated[0]["fires_elsewhere"]
    assert not ungated[0]["distinct"]
    assert ungated[0]["max_other"] == 1.0
    assert ungated[0]["max_other_frame"] == 15
    assert ungated[0]["first_false_trigger_frame"] == 19  # frames 10..14 + offset 5
    assert not ungated[1]["fires_elsewhere"]
    assert ungated[1]["distinct"]
    # the gate (30 frames, 15 more for the alignment's error) shuts until frame 14: 2 frames
    gated = distinctiveness(EndOf(), frames, ranges, GateConfig(open_frames=30))
    assert not gated[0]["fires_in_gate"]
    assert gated[0]["distinct"]
    # a look-alike at 20..25 is where a repeat's gate may already be open
    frames[10:16] = frames[9]
    frames[20:26] = frames[59]
    near = distinctiveness(EndOf(), frames, ranges, GateConfig(open_frames=30))
    assert near[0]["fires_in_gate"]
    assert not near[0]["distinct"]


def test_teach_with_a_detector_stores_the_report(teach_run: Path) -> None:
    memory = build_memory(teach_run, scorer=EndOf())
    report = memory.meta["distinctiveness"]
    assert report["detector"] == "end-of"
    assert len(report["sections"]) == len(memory)
    assert set(report["sections"][0]) >= {"max_other", "fires_elsewhere", "distinct"}


def test_the_default_gate_opens_one_second_of_the_teach_drive(
    drive_log_factory: Callable[..., Path],
) -> None:
    """30 frames at 30 fps (the paper's camera), 20 at a Donkey car's 20 fps: the gate is a time
    before the end, fixed in the memory when it is taught; an explicit one is kept."""
    steering = steering_profile([("straight", 60), ("left", 40)])
    for fps, frames in ((30.0, 30), (20.0, 20), (15.0, 15)):
        path = drive_log_factory(steering_norm=steering, width=84, height=47, fps=fps)
        assert build_memory(path).gate == {**GateConfig().to_dict(), "open_frames": frames}
    kept = build_memory(path, gate=GateConfig(open_frames=12))
    assert kept.gate is not None
    assert kept.gate["open_frames"] == 12
    assert build_memory(path, gate=None).gate is None
