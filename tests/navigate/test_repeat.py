"""`repeat_drive_log`: the MCAP it writes (read back with the mcap reader), its summary against
the true sections, and the pure scoring core."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from drivelog.contracts.drive_log import CONTROL_TOPIC, image_topic
from drivelog.contracts.sections import Section
from drivelog.errors import NavigateError
from drivelog.evaluate.one_shot import SwitchTiming, evaluate_loaded, load_repeat_run
from drivelog.io.drive_log import DriveLogReader
from drivelog.model.mcn_scorer import load_scorer
from drivelog.navigate.repeat import (
    COMMAND_TOPIC,
    REPEAT_METADATA_NAME,
    STATE_TOPIC,
    RepeatConfig,
    RepeatResult,
    repeat_drive_log,
    score_sections,
)
from tests.navigate.conftest import HEIGHT, TRUE_SECTIONS, WIDTH, Course


def _messages(path: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """topic -> [(log_time, sequence, data)] in file order, read with the mcap reader."""
    out: dict[str, list[tuple[int, int, bytes]]] = {}
    with path.open("rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.sequence, message.data)
            )
    return out


@pytest.fixture(scope="module")
def repeated(
    course: Course,
    centred_mcn_checkpoint: Path,
    steer_checkpoint: Path,
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, RepeatResult]:
    out = tmp_path_factory.mktemp("repeat") / "out.mcap"
    result = repeat_drive_log(
        course.repeat,
        out,
        memory=course.memory_path,
        model=centred_mcn_checkpoint,
        steer=steer_checkpoint,
    )
    return out, result


def test_the_mcap_holds_the_recording_and_one_command_per_frame(
    course: Course, repeated: tuple[Path, RepeatResult]
) -> None:
    out, _ = repeated
    written, source = _messages(out), _messages(course.repeat)
    n = 135
    for topic in (image_topic("left"), image_topic("right"), CONTROL_TOPIC):
        assert written[topic] == source[topic]  # byte for byte, same times and sequences
    commands, states = written[COMMAND_TOPIC], written[STATE_TOPIC]
    assert len(commands) == len(states) == n
    assert [seq for _, seq, _ in commands] == list(range(n))
    frame_times = [t for t, _, _ in source[CONTROL_TOPIC]]
    assert [t for t, _, _ in commands] == frame_times
    first = json.loads(commands[0][2])
    assert set(first) == {"frame_index", "steering_norm", "stop", "task"}
    assert first["task"] == "straight"
    assert -100.0 <= first["steering_norm"] <= 100.0
    state = [json.loads(d) for _, _, d in states]
    assert state[0]["probability"] is None
    assert state[9]["probability"] is not None
    assert [s["true_task"] for s in state[48:52]] == ["straight", "straight", "left", "left"]
    with out.open("rb") as stream:
        reader = make_reader(stream)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        schemas = {s.name for s in reader.get_summary().schemas.values()}  # type: ignore[union-attr]
    assert {"drivelog.NavigatorCommand", "drivelog.NavigatorState"} <= schemas
    meta = records[REPEAT_METADATA_NAME]
    assert meta["format"] == "drivelog-repeat"
    inputs = json.loads(meta["inputs"])
    assert set(inputs) == {"run", "memory", "model", "steer"}
    assert json.loads(meta["config"])["max_mae"] == 20.0
    assert "drivelog" in records  # the recording's own record: OUT still reads as the drive log
    with DriveLogReader(out) as reader:
        assert len(reader.controls()) == n


def test_the_summary_scores_the_true_sections(
    course: Course, repeated: tuple[Path, RepeatResult], centred_mcn_checkpoint: Path
) -> None:
    out, result = repeated
    summary = result.summary()
    assert result.commands == result.n_frames == 135
    sections = summary["sections"]
    assert [(s["direction"], s["section_start"], s["section_stop"]) for s in sections] == [
        tuple(t) for t in TRUE_SECTIONS
    ]
    # the same switches as eval's closed-loop replay with the same model
    replay = evaluate_loaded(
        load_scorer(centred_mcn_checkpoint),
        course.memory,
        load_repeat_run(course.repeat, height=HEIGHT, width=WIDTH),
    ).closed_loop
    assert [s["switch_frame"] for s in sections] == [s.switch_frame for s in replay.switches]
    assert [s["timing"] for s in sections] == [str(s.timing) for s in replay.switches]
    switches = [s.switch_frame for s in replay.switches]
    assert result.emptied_frame == (switches[-1] if None not in switches else None)
    for s in sections:
        assert s["passed"] == (s["timing"] == "on time" and s["mae"] <= 20.0)
    assert summary["passed"] == all(s["passed"] for s in sections)
    assert result.to_dict()["frames_per_s"] > 0
    with out.open("rb") as stream:
        meta = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert json.loads(meta[REPEAT_METADATA_NAME]["summary"]) == summary


def test_the_same_inputs_write_the_same_bytes(
    course: Course,
    repeated: tuple[Path, RepeatResult],
    centred_mcn_checkpoint: Path,
    steer_checkpoint: Path,
    tmp_path: Path,
) -> None:
    out, _ = repeated
    again = tmp_path / "again.mcap"
    repeat_drive_log(
        course.repeat,
        again,
        memory=course.memory_path,
        model=centred_mcn_checkpoint,
        steer=steer_checkpoint,
    )
    assert again.read_bytes() == out.read_bytes()


def test_repeat_refuses_to_overwrite_its_input(
    course: Course, mcn_checkpoint: Path, steer_checkpoint: Path
) -> None:
    with pytest.raises(NavigateError, match="is the input drive log"):
        repeat_drive_log(
            course.repeat,
            course.repeat,
            memory=course.memory_path,
            model=mcn_checkpoint,
            steer=steer_checkpoint,
        )


def _sections() -> list[Section]:
    from drivelog.contracts.dataset import Direction

    return [
        Section(Direction.STRAIGHT, 0, 50),
        Section(Direction.LEFT, 50, 90),
        Section(Direction.STRAIGHT, 90, 135),
    ]


def test_a_section_passes_with_an_on_time_switch_and_a_small_steering_error() -> None:
    sections = _sections()
    human = np.zeros(135)
    human[50:90] = -90.0
    command = human.copy()
    command[50:60] = -40.0  # 10 frames 50 off: MAE 12.5 over the left section
    active = np.array(["straight"] * 40 + ["left"] * 40 + ["straight"] * 55)
    results = score_sections(
        sections,
        [39, 79, 124],
        command_norm=command,
        human_norm=human,
        active_task=active,
        config=RepeatConfig(),
    )
    assert [r.switch.timing for r in results] == [SwitchTiming.ON_TIME] * 3
    assert [r.switch.offset_frames for r in results] == [-10, -10, -10]
    assert results[1].mae == pytest.approx(12.5)
    assert results[1].frames_on_task == 30  # frames 50..79 were steered by the left network
    assert [r.passed for r in results] == [True, True, True]
    strict = score_sections(
        sections,
        [39, 79, 124],
        command_norm=command,
        human_norm=human,
        active_task=active,
        config=RepeatConfig(max_mae=10.0),
    )
    assert [r.passed for r in strict] == [True, False, True]


def test_early_late_and_missed_switches_fail() -> None:
    sections = _sections()
    flat = np.zeros(135)
    active = np.array(["straight"] * 135)
    # out of s0 at 10 (early: B_0 starts at 20); out of s1 at 95 (late: it ended at 90); then
    # the run ends before s2's trigger (missed)
    results = score_sections(
        sections,
        [10, 95],
        command_norm=flat,
        human_norm=flat,
        active_task=active,
        config=RepeatConfig(),
    )
    assert [r.switch.timing for r in results] == [
        SwitchTiming.EARLY,
        SwitchTiming.LATE,
        SwitchTiming.MISSED,
    ]
    assert [r.passed for r in results] == [False, False, False]
    assert results[1].mae_on_task is None  # the left network never steered the left section


def test_repeat_config_is_checked() -> None:
    with pytest.raises(NavigateError, match="max_mae must be >= 0"):
        RepeatConfig(max_mae=-1.0)
    with pytest.raises(NavigateError, match="threads must be >= 1"):
        RepeatConfig(threads=0)
