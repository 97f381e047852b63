"""Open-loop and closed-loop one-shot evaluation on real factory drive logs.

The course used throughout: sections straight 30, left 25, straight 31 (86 frames, 84x47, so the
model-size decode is exact). With E = last 15, B = the 15 before:
  s0 [0, 30):  E = [15, 30), B = [0, 15),  no body
  s1 [30, 55): E = [40, 55), B = [30, 40), no body
  s2 [55, 86): E = [71, 86), B = [56, 71), body = [55, 56) (one frame, weight 0)
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from drivelog.errors import EvalError
from drivelog.evaluate.one_shot import (
    EvalConfig,
    RepeatRun,
    SwitchTiming,
    evaluate_loaded,
    evaluate_one_shot,
    frame_windows,
    load_repeat_run,
    replay_queue,
)
from drivelog.evaluate.progress_gate import GateConfig
from drivelog.evaluate.teach import build_memory, teach_memory
from drivelog.io.memory import Memory
from tests.factories import steering_profile

COURSE = [("straight", 30), ("left", 25), ("straight", 31)]


class ConstantScorer:
    """Says the same probability for every window."""

    window = 10

    def __init__(self, p: float) -> None:
        self.p = p
        self.name = f"constant-{p}"
        self.embedded = 0

    def embed(self, frames: np.ndarray) -> np.ndarray:
        self.embedded += frames.shape[0]
        return np.zeros((frames.shape[0], 1), np.float32)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        assert reference.shape == test.shape
        return np.full(reference.shape[0], self.p, np.float32)


class OracleScorer:
    """Knows every frame: 1 exactly when the test window ends inside E of the reference's section.

    Embedding of a frame: (section index in its own run, 1 if in that section's end else 0).
    """

    name = "oracle"
    window = 10

    def __init__(self, memory: Memory, repeat: RepeatRun, end_frames: int = 15) -> None:
        self.codes: dict[bytes, tuple[float, float]] = {}
        for k in range(len(memory)):
            for frame in memory.frames[k]:
                self.codes[frame.tobytes()] = (k, 1.0)
        for k, s in enumerate(repeat.sections):
            for i in range(s.start, s.stop):
                in_end = float(i >= s.stop - end_frames)
                self.codes.setdefault(repeat.frames[i].tobytes(), (k, in_end))
        self.embedded = 0

    def embed(self, frames: np.ndarray) -> np.ndarray:
        self.embedded += frames.shape[0]
        return np.array([self.codes[f.tobytes()] for f in frames], np.float32)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        same = reference[:, -1, 0] == test[:, -1, 0]
        return (same & (test[:, -1, 1] == 1.0)).astype(np.float32)


@pytest.fixture
def course(drive_log_factory: Callable[..., Path]) -> tuple[Path, Path]:
    steering = steering_profile(COURSE)
    teach = drive_log_factory(steering_norm=steering, width=84, height=47, seed=1, run_id="a")
    repeat = drive_log_factory(steering_norm=steering, width=84, height=47, seed=2, run_id="b")
    return teach, repeat


def test_a_perfect_oracle_scores_one_and_switches_on_time(course: tuple[Path, Path]) -> None:
    teach, repeat = course
    memory = build_memory(teach)
    run = load_repeat_run(repeat)
    oracle = OracleScorer(memory, run)
    result = evaluate_loaded(oracle, memory, run)
    # every frame of B embedded once, plus the 3 x 10 memory frames
    assert oracle.embedded == 86 + 30
    assert np.isnan(result.predictions[:9]).all()
    assert not np.isnan(result.predictions[9:]).any()
    assert result.score == 1.0
    assert result.report.passed
    # triggers complete on the 5th frame of each E: 15+4, 40+4, 71+4
    assert [s.first_trigger_frame for s in result.report.sections] == [19, 44, 75]
    loop = result.closed_loop
    assert [s.switch_frame for s in loop.switches] == [19, 44, 75]
    assert [s.timing for s in loop.switches] == [SwitchTiming.ON_TIME] * 3
    # the next task starts at 20 where the next section starts at 30: 10 frames early
    assert [s.offset_frames for s in loop.switches] == [-10, -10, -10]
    assert loop.completed
    assert result.to_dict()["report"]["sections"][1]["direction"] == "left"


def test_constant_one_passes_open_loop_but_switches_early_in_the_loop(
    course: tuple[Path, Path],
) -> None:
    # Open loop, p = 1 on every scored frame (9..85):
    #  s0: no body -> body accuracy 1; E [15, 30) all > 0.5 -> 1; trigger 9..13 in B: pass
    #  s1: no body -> 1; end 1; trigger: pass
    #  s2: body = frame 55, weight n_j - i = 0 -> body accuracy 1 (0/0); the positive stretch
    #      runs on into B and E with 1 <= 10 body frames -> no failure; end 1; pass.
    #  score = (1 * 1 * 1) ** (1/3) * 0.5 ** 0 = 1: a course of short sections cannot tell a
    #  constant detector from a good one in the open loop.
    # Closed loop: entry 0 triggers at 13 (9..13), entry 1 at 18 (14..18), entry 2 at 23:
    #  s0's B starts at 0, so 13 is on time; s1's B starts at 30 and s2's at 56: early, early.
    teach, repeat = course
    result = evaluate_one_shot(ConstantScorer(1.0), teach, repeat)
    assert result.score == 1.0
    assert [s.switch_frame for s in result.closed_loop.switches] == [13, 18, 23]
    assert [s.timing for s in result.closed_loop.switches] == [
        SwitchTiming.ON_TIME,
        SwitchTiming.EARLY,
        SwitchTiming.EARLY,
    ]
    assert not result.closed_loop.completed


def test_constant_zero_scores_zero_and_never_switches(course: tuple[Path, Path]) -> None:
    # end accuracy 0 everywhere -> every section score 0 -> 0 * 0.5^3 = 0
    teach, repeat = course
    scorer = ConstantScorer(0.0)
    result = evaluate_one_shot(scorer, teach, repeat)
    assert result.score == 0.0
    assert result.report.n_penalised == 3
    assert [s.timing for s in result.closed_loop.switches] == [
        SwitchTiming.MISSED,
        SwitchTiming.NOT_REACHED,
        SwitchTiming.NOT_REACHED,
    ]
    assert scorer.embedded == 86 + 30


def test_long_course_constant_one_by_hand(drive_log_factory: Callable[..., Path]) -> None:
    # straight 60, right 40: s0 [0, 60) body [0, 30) scored 9..29 (weights 20..0, sum 210), all
    # positive -> body accuracy 0, the stretch 9..59 runs into E with 21 > 10 body frames -> fail.
    # s1 [60, 100): body [60, 70), weights 9..0 (45), all positive -> 0; 10 body frames running
    # into E -> no failure. score = (0 * 0) ** (1/2) * 0.5 = 0.
    steering = steering_profile([("straight", 60), ("right", 40)])
    path = drive_log_factory(steering_norm=steering, width=84, height=47)
    result = evaluate_one_shot(ConstantScorer(0.9), path, path, config=EvalConfig(gate="off"))
    s0, s1 = result.report.sections
    assert (s0.body_accuracy, s0.failure) == (0.0, True)
    assert (s1.body_accuracy, s1.failure, s1.trigger_success) == (0.0, False, True)
    assert result.score == 0.0
    assert result.gate is None
    assert result.ungated is None


def test_the_progress_gate_shuts_p_until_open_frames_before_the_end(
    drive_log_factory: Callable[..., Path],
) -> None:
    # the same course, taught and repeated on one drive: the alignment is exact, so the gate of
    # s0 [0, 60) opens at frame 60 - 1 - 40 = 19, of s1 [60, 100) at once (40 frames long).
    # s0: body frames 9..18 (weights 20..11, 155 of 210) now say "not yet"; 19..29 are still
    # positive and run into E: 11 > 10 body frames -> still a failure.
    steering = steering_profile([("straight", 60), ("right", 40)])
    path = drive_log_factory(steering_norm=steering, width=84, height=47)
    gate = GateConfig(open_frames=40)
    config = EvalConfig(gate="both", teach_gate=gate)
    result = evaluate_one_shot(ConstantScorer(0.9), path, path, config=config)
    p = result.predictions
    assert (p[9:19] == 0.0).all()
    assert p[19:] == pytest.approx(0.9)
    assert np.isnan(p[:9]).all()
    s0, _ = result.report.sections
    assert s0.body_accuracy == pytest.approx(155 / 210)
    assert s0.failure
    assert result.gate == gate.to_dict()
    # the replay switches where the gate lets 5 frames in a row through: frame 23 (gate open
    # from 19); entry 1's 40 taught frames are all within 40 of its end, so its gate is open
    # from the frame after that switch on: 24..28
    assert [s.switch_frame for s in result.closed_loop.switches] == [23, 28]
    assert result.ungated is not None
    assert result.ungated.detector == "constant-0.9 (no gate)"
    assert [s.switch_frame for s in result.ungated.closed_loop.switches] == [13, 18]
    off = evaluate_one_shot(ConstantScorer(0.9), path, path, config=EvalConfig(gate="off"))
    np.testing.assert_array_equal(result.ungated.predictions, off.predictions)
    # the default gate opens 30 taught frames before the end (the metric's end and buffer):
    # s0's body frames 9..28 all say "not yet", only frame 29 (weight 0) and E are positive
    default = evaluate_one_shot(ConstantScorer(0.9), path, path)
    assert (default.predictions[9:29] == 0.0).all()
    assert default.predictions[29] == pytest.approx(0.9)
    assert default.report.sections[0].body_accuracy == pytest.approx(1.0)


def test_teach_from_a_memory_file_gives_the_same_result(
    course: tuple[Path, Path], tmp_path: Path
) -> None:
    teach, repeat = course
    memory_path = tmp_path / "memory.npz"
    teach_memory(teach, memory_path)
    a = evaluate_one_shot(ConstantScorer(0.7), memory_path, repeat)
    b = evaluate_one_shot(ConstantScorer(0.7), teach, repeat)
    np.testing.assert_array_equal(a.predictions, b.predictions)
    assert a.report == b.report


def test_mismatched_sequences_name_both_runs(drive_log_factory: Callable[..., Path]) -> None:
    teach = drive_log_factory(steering_norm=steering_profile(COURSE), width=84, height=47)
    other = [("straight", 30), ("right", 25), ("straight", 31)]
    repeat = drive_log_factory(steering_norm=steering_profile(other), width=84, height=47)
    with pytest.raises(
        EvalError,
        match=rf"teach run {teach} has sections \(straight left straight\) but repeat run "
        rf"{repeat} has \(straight right straight\)",
    ):
        evaluate_one_shot(ConstantScorer(0.5), teach, repeat)


def test_memory_of_another_size_is_refused(course: tuple[Path, Path]) -> None:
    teach, repeat = course
    memory = build_memory(teach, height=24, width=42)
    run = load_repeat_run(repeat)
    with pytest.raises(
        EvalError, match=r"memory frames .* are \(6, 24, 42\) .* teach at the model"
    ):
        evaluate_loaded(ConstantScorer(0.5), memory, run)


def test_frame_windows_is_a_view_of_consecutive_frames() -> None:
    embeddings = np.arange(14 * 3, dtype=np.float32).reshape(14, 3)
    windows = frame_windows(embeddings, 10)
    assert windows.shape == (5, 10, 3)
    np.testing.assert_array_equal(windows[2], embeddings[2:12])
    assert np.shares_memory(windows, embeddings)
    with pytest.raises(EvalError, match="fewer than one 10-frame window"):
        frame_windows(embeddings[:9], 10)


def test_replay_counts_restart_at_each_switch_and_stop_when_the_queue_is_empty() -> None:
    # entry 0: p > 0.5 on frames 12..16 -> trigger at 16; entry 1 from 17: frames 17..20 are high
    # against entry 1 but 21 is low, then 25..29 high -> trigger at 29; no entry 2 -> stop.
    high = {0: set(range(12, 17)), 1: set(range(14, 21)) | set(range(25, 40))}

    def score(entry: int, frames: np.ndarray) -> np.ndarray:
        return np.array([0.9 if f in high.get(entry, set()) else 0.1 for f in frames])

    kwargs = {"n_frames": 40, "first_frame": 9, "batch": 3}
    assert replay_queue(score, n_entries=2, **kwargs) == [16, 29]
    assert replay_queue(score, n_entries=3, **kwargs) == [16, 29]  # entry 2 never fires


def test_pairs_are_named_course_teach_repeat(
    course: tuple[Path, Path], drive_log_factory: Callable[..., Path], tmp_path: Path
) -> None:
    from drivelog.evaluate.table import EvalPair, named_pairs, pair_name

    teach, repeat = course
    other = drive_log_factory(n_frames=20, course_id="lab-c01", run_id="r1")
    memory = tmp_path / "m.npz"
    teach_memory(teach, memory)
    assert pair_name(teach, repeat) == "course:a->b"
    assert pair_name(memory, repeat) == "course:a->b"  # the memory's teach run
    assert pair_name(teach, other) == "course:a->lab-c01:r1"
    pairs = [EvalPair(teach, repeat), EvalPair(memory, repeat), EvalPair(repeat, teach, "back")]
    assert [p.label for p in named_pairs(pairs)] == ["course:a->b", "course:a->b#2", "back"]


def test_config_errors() -> None:
    with pytest.raises(EvalError, match="batch sizes must be >= 1"):
        EvalConfig(score_batch=0)


def test_many_detectors_on_many_pairs_make_one_table(
    course: tuple[Path, Path], tmp_path: Path
) -> None:
    from drivelog.evaluate.table import EvalPair, evaluate_detectors

    teach, repeat = course
    memory_path = tmp_path / "taught.npz"
    teach_memory(teach, memory_path)
    pairs = [EvalPair(teach, repeat, "ab"), EvalPair(memory_path, repeat)]
    one, zero = ConstantScorer(1.0), ConstantScorer(0.0)
    zero.name = one.name  # two detectors of one name still get two rows
    table = evaluate_detectors([one, zero], pairs, out_dir=tmp_path / "out", plots=False)
    assert table.detectors == ("constant-1.0", "constant-1.0#2")
    # constant 1 scores 1 on this course of short sections (see above), constant 0 scores 0
    assert table.score("constant-1.0", "ab") == 1.0
    assert table.score("constant-1.0#2", "course:a->b") == 0.0  # named by the runs' ids
    summary = table.summary()
    assert summary[0]["mean"] == 1.0
    assert summary[1]["passed"] == "0/2"
    markdown = table.markdown().splitlines()
    assert markdown[0] == "| detector | ab | course:a->b | mean | passed |"
    assert markdown[2] == "| constant-1.0 | 1.000 | 1.000 | 1.000 | 2/2 |"
    assert table.csv().splitlines()[0].startswith("detector,pair,score,passed,sections")
    assert (tmp_path / "out/runs/constant-1.0_2/ab.json").is_file()
    assert not (tmp_path / "out/runs/constant-1.0_2/ab.png").exists()
    # the taught memory is read once, at its size; a detector of another size is refused
    small = ConstantScorer(0.5)
    small.config = type("C", (), {"height": 24, "width": 42})()
    with pytest.raises(EvalError, match=r"taught at 47x84 but constant-0\.5 reads 24x42"):
        evaluate_detectors([small], pairs[1:])
