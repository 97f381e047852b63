"""The Navigator: switching on known recordings (an oracle, then the real tiny MCN, against the
closed-loop replay of `drivelog eval`), steering by the active task, and every input error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from drivelog.errors import NavigateError, TrainError
from drivelog.evaluate.one_shot import RepeatRun, SwitchTiming, evaluate_loaded, load_repeat_run
from drivelog.io.drive_log import DriveLogReader
from drivelog.io.memory import Memory
from drivelog.model.mcn import build_model
from drivelog.model.mcn_scorer import load_scorer
from drivelog.navigate import Navigator, NavigatorConfig, NavigatorState
from drivelog.navigate.steer_checkpoint import load_steer_model
from drivelog.navigate.steer_model import build_steer_model
from tests.navigate.conftest import (
    HEIGHT,
    WIDTH,
    Course,
    OracleScorer,
    tiny_mcn_config,
    tiny_steer_config,
)

T0 = 1_700_000_000_000_000_000
PERIOD = 33_333_333


@pytest.fixture(scope="module")
def repeat_run(course: Course) -> RepeatRun:
    return load_repeat_run(course.repeat, height=HEIGHT, width=WIDTH)


def _camera(course: Course) -> list[tuple[list[bytes], int]]:
    with DriveLogReader(course.repeat) as reader:
        return [(list(f.images), f.log_time_ns) for f in reader.iter_frames()]


def test_an_oracle_switches_at_the_known_section_ends_as_the_replay_does(
    course: Course, repeat_run: RepeatRun
) -> None:
    oracle = OracleScorer(course.memory, repeat_run.frames, list(repeat_run.sections))
    steer = build_steer_model(tiny_steer_config(), seed=1)
    navigator = Navigator(course.memory, oracle, steer)
    records = [navigator.step(f, T0 + i * PERIOD) for i, f in enumerate(repeat_run.frames)]

    # E_0 = [35, 50), E_1 = [75, 90), E_2 = [120, 135): each trigger completes on its 5th frame
    switched = [r.frame_index for r in records if r.switched]
    assert switched == [39, 79, 124]
    replay = evaluate_loaded(oracle, course.memory, repeat_run).closed_loop
    assert [s.switch_frame for s in replay.switches] == switched  # one rule, one result
    assert [s.timing for s in replay.switches] == [SwitchTiming.ON_TIME] * 3

    assert all(r.probability is None for r in records[:9])
    assert records[9].probability == 0.0
    assert [r.task for r in records[:40]] == ["straight"] * 40
    assert records[39].next_task == "left"
    assert (records[40].task, records[40].entry) == ("left", 1)
    assert records[79].next_task == "straight"
    assert records[124].next_task is None
    assert records[124].state is NavigatorState.DRIVING
    for r in records[125:]:
        assert r.state is NavigatorState.DONE
        assert (r.stop, r.steering, r.task, r.entry, r.probability) == (True, 0.0, None, None, None)
    assert navigator.done

    # the command of a frame comes from the task network active when it arrived
    with torch.inference_mode():
        for i in (5, 45, 100):
            task = {"straight": 0, "left": 1}[records[i].task]  # type: ignore[index]
            expected = steer.steer_one(torch.from_numpy(repeat_run.frames[i]), task)
            assert records[i].steering == pytest.approx(expected, abs=1e-6)
            assert records[i].steering_norm == pytest.approx(100 * expected, abs=1e-4)
    assert records[45].to_dict()["task"] == "left"

    navigator.reset()
    assert (navigator.entry, navigator.task, navigator.frames_seen) == (0, "straight", 0)
    assert navigator.step(repeat_run.frames[0], T0).frame_index == 0


def test_the_real_mcn_switches_where_the_closed_loop_replay_does(
    course: Course, repeat_run: RepeatRun, centred_mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    navigator = Navigator.from_files(
        course.memory_path, centred_mcn_checkpoint, steer_checkpoint, threads=1
    )
    records = [navigator.step(images, t) for images, t in _camera(course)]  # JPEGs, decoded here
    switched = [r.frame_index for r in records if r.switched]
    replay = evaluate_loaded(load_scorer(centred_mcn_checkpoint), course.memory, repeat_run)
    expected = [s.switch_frame for s in replay.closed_loop.switches if s.switch_frame is not None]
    assert switched == expected
    assert len(switched) >= 1  # the centred model does switch
    assert all(-1.0 <= r.steering <= 1.0 for r in records)
    # the model's p where the progress gate is open (0 where it is shut, issue 18)
    probabilities = [r.probability for r in records if r.probability is not None and r.gate_open]
    assert 0.0 < min(probabilities) < 0.5 < max(probabilities) < 1.0
    assert {
        r.probability for r in records if r.gate_open is False and r.probability is not None
    } <= {0.0}


def test_an_ensemble_file_drives_the_navigator(
    course: Course, centred_mcn_checkpoint: Path, steer_checkpoint: Path, tmp_path: Path
) -> None:
    """`repeat --model ensemble.json`: two copies of one model switch where the model does."""
    import shutil

    from drivelog.model.ensemble import save_ensemble

    members = []
    for k in range(2):
        member = tmp_path / f"member-{k}" / "best.pt"
        member.parent.mkdir()
        shutil.copy(centred_mcn_checkpoint, member)
        members.append(member)
    save_ensemble(tmp_path / "ensemble.json", members)
    single = Navigator.from_files(course.memory_path, centred_mcn_checkpoint, steer_checkpoint)
    both = Navigator.from_files(course.memory_path, tmp_path / "ensemble.json", steer_checkpoint)
    a = [single.step(images, t) for images, t in _camera(course)]
    b = [both.step(images, t) for images, t in _camera(course)]
    assert [r.switched for r in b] == [r.switched for r in a]
    assert any(r.switched for r in b)
    for x, y in zip(a, b, strict=True):
        if x.probability is not None:
            assert y.probability == pytest.approx(x.probability, abs=1e-5)


def test_encoded_images_and_decoded_frames_give_the_same_records(
    course: Course, repeat_run: RepeatRun, mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    camera = _camera(course)[:20]
    by_jpeg = Navigator.from_files(course.memory, mcn_checkpoint, steer_checkpoint)
    by_array = Navigator.from_files(course.memory, mcn_checkpoint, steer_checkpoint)
    for (images, t), frame in zip(camera, repeat_run.frames, strict=False):
        a, b = by_jpeg.step(images, t), by_array.step(frame, t)
        assert a == b


@pytest.fixture
def navigator(course: Course, mcn_checkpoint: Path, steer_checkpoint: Path) -> Navigator:
    return Navigator.from_files(course.memory, mcn_checkpoint, steer_checkpoint)


def test_frames_out_of_order_are_refused(navigator: Navigator, repeat_run: RepeatRun) -> None:
    navigator.step(repeat_run.frames[0], T0 + PERIOD)
    with pytest.raises(NavigateError, match=r"frame 1 at \d+ ns is not after the previous frame"):
        navigator.step(repeat_run.frames[1], T0 + PERIOD)
    with pytest.raises(NavigateError, match="feed frames in capture order"):
        navigator.step(repeat_run.frames[1], T0)
    assert navigator.frames_seen == 1  # a refused frame changes nothing
    assert navigator.step(repeat_run.frames[1], T0 + 2 * PERIOD).frame_index == 1


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((6, 47, 84), np.uint8),  # the paper's size, not the model's
        np.zeros((3, HEIGHT, WIDTH), np.uint8),  # mono for a stereo model
        np.zeros((6, HEIGHT, WIDTH), np.float32),  # not pixels
        np.zeros((1, 6, HEIGHT, WIDTH), np.uint8),  # a batch
    ],
)
def test_a_frame_of_the_wrong_size_or_kind_is_refused(
    navigator: Navigator, frame: np.ndarray
) -> None:
    with pytest.raises(
        NavigateError, match=r"frame 0 is .* the navigator takes uint8 \(6, 16, 24\)"
    ):
        navigator.step(frame, T0)


def test_wrong_or_broken_camera_images_are_refused(navigator: Navigator, course: Course) -> None:
    images, t = _camera(course)[0]
    with pytest.raises(
        NavigateError, match=r"has 1 camera image\(s\) but the model takes 6 channels"
    ):
        navigator.step(images[0], t)
    with pytest.raises(NavigateError, match="not a decodable JPEG"):
        navigator.step([b"not a jpeg", b"nor this"], t)
    assert navigator.step(images, t).frame_index == 0


def test_an_empty_queue_is_refused(
    course: Course, mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    empty = Memory(
        frames=np.zeros((0, 10, 6, HEIGHT, WIDTH), np.uint8),
        directions=(),
        section_ranges=np.zeros((0, 2), np.int64),
        meta={"teach_path": "empty.mcap"},
    )
    with pytest.raises(
        NavigateError, match=r"memory empty.mcap: the queue is empty .*drivelog teach"
    ):
        Navigator.from_files(empty, mcn_checkpoint, steer_checkpoint)


def test_a_memory_of_another_frame_size_is_refused(course: Course, steer_checkpoint: Path) -> None:
    big = Memory(
        frames=np.zeros((2, 10, 6, 47, 84), np.uint8),
        directions=course.memory.directions[:2],
        section_ranges=course.memory.section_ranges[:2],
        meta={"teach_path": "big.mcap"},
    )
    mcn = build_model(tiny_mcn_config(), seed=0)
    with pytest.raises(
        NavigateError, match=r"frames are 6x47x84 \(CxHxW\) but the MCN takes 6x16x24"
    ):
        Navigator(big, mcn, load_steer_model(steer_checkpoint))
    other_steer = build_steer_model(tiny_steer_config(height=32, width=48))
    with pytest.raises(NavigateError, match="but the steering model takes 6x32x48"):
        Navigator(course.memory, mcn, other_steer)
    with pytest.raises(NavigateError, match="detector: StreamingDetector needs an MCN"):
        Navigator(course.memory, object(), other_steer)


def test_checkpoints_swapped_by_mistake_are_named(
    course: Course, mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    with pytest.raises(TrainError, match=r"is an MCN checkpoint .* pass it as --model"):
        Navigator.from_files(course.memory, mcn_checkpoint, mcn_checkpoint)
    with pytest.raises(TrainError, match="not a drivelog MCN checkpoint"):
        Navigator.from_files(course.memory, steer_checkpoint, steer_checkpoint)


def test_navigator_config_is_checked() -> None:
    with pytest.raises(NavigateError, match="trigger_frames must be >= 1"):
        NavigatorConfig(trigger_frames=0)
    with pytest.raises(NavigateError, match=r"threshold must lie in \(0, 1\)"):
        NavigatorConfig(threshold=1.0)
