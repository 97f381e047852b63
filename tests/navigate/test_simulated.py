"""A simulated course whose true section ends are known (the simulator's ground truth): the
navigator switches at them, and `drivelog repeat` writes and scores a simulated repeat run."""

from __future__ import annotations

from pathlib import Path

import pytest

from drivelog.evaluate.metric import MetricConfig
from drivelog.evaluate.one_shot import SwitchTiming, load_repeat_run, task_switches
from drivelog.evaluate.teach import build_memory
from drivelog.io.drive_log import DriveLogReader
from drivelog.navigate import Navigator
from drivelog.navigate.repeat import repeat_drive_log
from drivelog.navigate.steer_checkpoint import load_steer_model
from tests.navigate.conftest import HEIGHT, WIDTH, OracleScorer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two runs (teach r0, repeat r1) of one 3-section office course, 96 x 64 per eye."""
    from drivelog.simulate import SimConfig, simulate_fleet

    out = tmp_path_factory.mktemp("simulated")
    config = SimConfig(
        world="office",
        courses=1,
        runs=2,
        sections=(3, 3),
        straight_frames=(45, 60),
        image_width=4 * WIDTH,
        image_height=4 * HEIGHT,
    )
    simulate_fleet(out, config)
    teach, repeat = sorted(out.rglob("*.mcap"))
    return teach, repeat


def test_the_navigator_switches_at_the_simulators_section_ends(
    simulated: tuple[Path, Path], steer_checkpoint: Path
) -> None:
    teach, repeat = simulated
    with DriveLogReader(repeat) as reader:
        truth = [(g.direction, g.start, g.stop) for g in reader.meta.ground_truth]
        camera = [(list(f.images), f.log_time_ns) for f in reader.iter_frames()]
    run = load_repeat_run(repeat, height=HEIGHT, width=WIDTH)
    # the label rule cuts the run where the simulator drove its sections
    assert [(str(s.direction), s.start, s.stop) for s in run.sections] == truth
    memory = build_memory(teach, height=HEIGHT, width=WIDTH, gate=None)  # the paper's rule
    oracle = OracleScorer(memory, run.frames, list(run.sections))
    navigator = Navigator(memory, oracle, load_steer_model(steer_checkpoint))
    records = [navigator.step(images, t) for images, t in camera]
    switched = [r.frame_index for r in records if r.switched]
    # each trigger completes on the 5th frame of the section's last 15
    assert switched == [stop - 15 + 4 for _, _, stop in truth]
    loop = task_switches(switched, list(run.sections), MetricConfig())
    assert [s.timing for s in loop.switches] == [SwitchTiming.ON_TIME] * len(truth)
    # with the default progress gate (issue 18) the switches stay on time (the alignment of
    # the repeat with the teach run may open the gate a few frames into the end)
    gated_memory = build_memory(teach, height=HEIGHT, width=WIDTH)
    gated = Navigator(gated_memory, oracle, load_steer_model(steer_checkpoint))
    gated_switched = [r.frame_index for r in (gated.step(i, t) for i, t in camera) if r.switched]
    gated_loop = task_switches(gated_switched, list(run.sections), MetricConfig())
    assert [s.timing for s in gated_loop.switches] == [SwitchTiming.ON_TIME] * len(truth)
    assert records[-1].stop
    tasks = [r.task for r in records]
    for direction, start, stop in truth[1:]:
        assert tasks[start - 10] == direction  # the next task starts 10 frames early
        assert tasks[stop - 12] == direction


def test_repeat_writes_a_simulated_run(
    simulated: tuple[Path, Path], mcn_checkpoint: Path, steer_checkpoint: Path, tmp_path: Path
) -> None:
    teach, repeat = simulated
    memory = build_memory(teach, height=HEIGHT, width=WIDTH)
    result = repeat_drive_log(
        repeat, tmp_path / "out.mcap", memory=memory, model=mcn_checkpoint, steer=steer_checkpoint
    )
    with DriveLogReader(repeat) as reader:
        n = len(reader.controls())
        truth = [(g.direction, g.start, g.stop) for g in reader.meta.ground_truth]
    assert result.commands == result.n_frames == n
    assert [
        (s.switch.direction, s.switch.section_start, s.switch.section_stop) for s in result.sections
    ] == truth
    with DriveLogReader(tmp_path / "out.mcap") as reader:
        counts = reader.topic_counts()
    assert counts["/navigator/command"] == counts["/navigator/state"] == n
    assert counts["/camera/left/image/compressed"] == n
