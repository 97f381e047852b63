"""One-shot evaluation (docs/spec.md §7, §8): the open-loop simulation, the metric and the queue
replay.

Open loop (the paper's simulated one-shot test): the memory comes from run A (teach), run B
(repeat) is streamed; for every frame ``i`` of B with 10 frames behind it, ``p_i`` is the
detector's probability that frames ``i-9 .. i`` are the end of the section frame ``i`` belongs to
IN RUN B, against that section's memory entry. Every frame of B is embedded once
(`WindowScorer.embed`), windows are strided views of the embeddings, and scoring runs in batches.
The predictions are scored by `drivelog.evaluate.metric.score_one_shot`.

Closed loop (what the vehicle would do): start at queue entry 0; score the live window against the
CURRENT entry only; a trigger (5 consecutive frames with p > 0.5, docs/spec.md §7) loads the next
entry; stop when the queue is empty. Each task switch is compared with the true end of its section.

The progress gate (`drivelog.evaluate.progress_gate`, issue 18): a memory taught with one (format
version 2, the default) lets a frame count only where the live drive is aligned within
``open_frames`` of its section's taught end; p is 0 elsewhere. The open loop aligns each section of
B from its true start, the replay from the frame after the previous switch (entry 0 from frame 0),
as the navigators do. ``EvalConfig.gate``: "memory" (the memory's gate), "off", or "both" (also the
ungated result, `EvalResult.ungated`, shown as "<detector> (no gate)").

Runs are evaluated by any `WindowScorer`; `drivelog.evaluate.table` runs many detectors on many
(teach, repeat) pairs, reading each drive log once per frame size.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, Final, Literal, get_args

import numpy as np

from drivelog.contracts.sections import Section
from drivelog.contracts.shards import DEFAULT_HEIGHT, DEFAULT_WIDTH
from drivelog.errors import EvalError
from drivelog.evaluate.metric import MetricConfig, OneShotReport, score_one_shot
from drivelog.evaluate.progress_gate import (
    GateConfig,
    ProgressTracker,
    TeachGate,
    distances,
    gate_for,
    gate_probabilities,
    memory_gate,
    progress_features,
)
from drivelog.evaluate.sections import SectionsLike, SectionSource, as_source
from drivelog.evaluate.teach import build_memory, check_drive_channels
from drivelog.evaluate.trigger import first_trigger  # the one trigger rule (docs/spec.md §7)
from drivelog.io.drive_log import DriveLogReader, read_model_frames
from drivelog.io.memory import Memory, read_memory
from drivelog.model.channels import (
    channel_mismatch,
    model_channels,
    model_label,
    teach_repeat_mismatch,
)
from drivelog.model.detector import WindowScorer
from drivelog.progress import NULL_PROGRESS, Progress

ScoreFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
GateMode = Literal["memory", "off", "both"]
GATE_MODES: Final = get_args(GateMode)
UNGATED_SUFFIX: Final = " (no gate)"  # the name of a detector's ungated rows with gate "both"


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """How runs are scored. The metric's defaults are the paper's; the batch sizes bound memory."""

    metric: MetricConfig = field(default_factory=MetricConfig)
    embed_batch: int = 256  # frames per `WindowScorer.embed` call
    score_batch: int = 512  # windows per `WindowScorer.score` call
    gate: GateMode = "memory"  # the memory's progress gate, "off", or "both" (also ungated)
    teach_gate: GateConfig | TeachGate | None = field(default_factory=TeachGate)
    """The gate of a memory taught here from a drive log (None: none; a memory file keeps its
    own)."""

    def __post_init__(self) -> None:
        if self.embed_batch < 1 or self.score_batch < 1:
            raise EvalError(
                f"batch sizes must be >= 1, got embed {self.embed_batch}, score {self.score_batch}"
            )
        if self.gate not in GATE_MODES:
            raise EvalError(f"gate must be one of {', '.join(GATE_MODES)}, got {self.gate!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "metric": self.metric.to_dict(),
            "embed_batch": self.embed_batch,
            "score_batch": self.score_batch,
            "gate": self.gate,
            "teach_gate": None if self.teach_gate is None else self.teach_gate.to_dict(),
        }


# --- the pure core ----------------------------------------------------------------------------


def embed_frames(scorer: WindowScorer, frames: np.ndarray, *, batch: int = 256) -> np.ndarray:
    """float32 ``[N, E]``: every frame embedded exactly once, ``batch`` frames a call."""
    if frames.shape[0] == 0:
        raise EvalError("no frames to embed")
    parts = [
        np.asarray(scorer.embed(frames[k : k + batch]), dtype=np.float32)
        for k in range(0, frames.shape[0], batch)
    ]
    return np.concatenate(parts)


def frame_windows(embeddings: np.ndarray, window: int) -> np.ndarray:
    """A read-only strided view ``[N - window + 1, window, E]``: row ``k`` is frames k..k+window-1.

    Row ``i - window + 1`` is the window that ends at frame ``i``. No copy is made.
    """
    if embeddings.shape[0] < window:
        raise EvalError(f"{embeddings.shape[0]} frames are fewer than one {window}-frame window")
    view = np.lib.stride_tricks.sliding_window_view(embeddings, window, axis=0)
    return np.moveaxis(view, -1, 1)  # [N-w+1, E, w] -> [N-w+1, w, E]


def section_of_frames(sections: Sequence[Section], n_frames: int) -> np.ndarray:
    """int64 ``[n_frames]``: the index of the section each frame belongs to (-1 for none)."""
    index = np.full(n_frames, -1, dtype=np.int64)
    for k, section in enumerate(sections):
        index[section.start : section.stop] = k
    return index


def predict_open_loop(
    score: ScoreFn,
    references: np.ndarray,
    windows: np.ndarray,
    section_index: np.ndarray,
    *,
    batch: int = 512,
) -> np.ndarray:
    """float64 ``[N]``: ``p_i`` = score(reference of frame i's section, window ending at i).

    ``references``: ``[S, T, E]`` embeddings of the memory entries; ``windows``: `frame_windows`
    of the repeat run (``N - T + 1`` rows); ``section_index``: `section_of_frames`. Frames without a
    full window behind them (the first ``T - 1``) or without a section get NaN.
    """
    n_frames = int(section_index.shape[0])
    window = int(references.shape[1])
    predictions = np.full(n_frames, np.nan)
    frames = np.arange(window - 1, n_frames)
    frames = frames[section_index[frames] >= 0]
    for k in range(0, frames.shape[0], batch):
        chunk = frames[k : k + batch]
        test = np.ascontiguousarray(windows[chunk - window + 1])
        ref = references[section_index[chunk]]
        predictions[chunk] = np.asarray(score(ref, test), dtype=np.float64).reshape(-1)
    return predictions


def replay_queue(
    score_entry: Callable[[int, np.ndarray], np.ndarray],
    *,
    n_frames: int,
    n_entries: int,
    first_frame: int,
    trigger_frames: int = 5,
    threshold: float = 0.5,
    batch: int = 512,
) -> list[int | None]:
    """The closed loop: for each queue entry in turn, the frame whose trigger loaded the next one.

    ``score_entry(entry, frames)`` returns ``p`` for the windows ending at ``frames`` against that
    entry. The count of consecutive ``p > threshold`` restarts at every switch. The list holds
    one frame per entry that triggered; it is shorter than ``n_entries`` when the run ended first.
    """
    switches: list[int | None] = []
    frame = first_frame
    for entry in range(n_entries):
        count = 0
        found: int | None = None
        for begin in range(frame, n_frames, batch):
            frames = np.arange(begin, min(begin + batch, n_frames))
            above = np.asarray(score_entry(entry, frames)) > threshold
            position, count = first_trigger(above, trigger_frames, count)
            if position is not None:
                found = int(frames[position])
                break
        if found is None:
            break
        switches.append(found)
        frame = found + 1
    return switches


# --- results ----------------------------------------------------------------------------------


class SwitchTiming(StrEnum):
    EARLY = "early"  # switched before the section's buffer B_j: the vehicle turns too soon
    ON_TIME = "on time"  # switched inside B_j or E_j
    LATE = "late"  # switched after the section ended
    MISSED = "missed"  # never switched before the run ended
    NOT_REACHED = "not reached"  # an earlier entry never switched


@dataclass(frozen=True, slots=True)
class TaskSwitch:
    """One queue entry of the closed-loop replay against the true section of the repeat run."""

    entry: int
    direction: str
    switch_frame: int | None  # the frame whose trigger loaded the next entry
    section_start: int
    section_stop: int
    buffer_start: int  # first frame of B_j (a switch from here to section_stop - 1 is on time)
    timing: SwitchTiming

    @property
    def offset_frames(self) -> int | None:
        """Frame the next task starts at minus the frame the next section starts at (< 0: early)."""
        return None if self.switch_frame is None else self.switch_frame + 1 - self.section_stop

    def to_dict(self) -> dict[str, Any]:
        return {
            "entry": self.entry,
            "direction": self.direction,
            "switch_frame": self.switch_frame,
            "section_start": self.section_start,
            "section_stop": self.section_stop,
            "buffer_start": self.buffer_start,
            "offset_frames": self.offset_frames,
            "timing": str(self.timing),
        }


@dataclass(frozen=True, slots=True)
class ClosedLoop:
    switches: tuple[TaskSwitch, ...]

    @property
    def completed(self) -> bool:
        """Every entry switched on time: the vehicle would have driven the whole path."""
        return all(s.timing is SwitchTiming.ON_TIME for s in self.switches)

    @property
    def n_on_time(self) -> int:
        return sum(s.timing is SwitchTiming.ON_TIME for s in self.switches)

    def to_dict(self) -> dict[str, Any]:
        return {
            "completed": self.completed,
            "n_on_time": self.n_on_time,
            "switches": [s.to_dict() for s in self.switches],
        }


def task_switches(
    switch_frames: Sequence[int | None],
    sections: Sequence[Section],
    config: MetricConfig,
) -> ClosedLoop:
    """Compare the replay's switch frames with the repeat run's true sections."""
    switches = []
    for k, section in enumerate(sections):
        buffer_start = section.buffer_start(config.end_frames, config.buffer_frames)
        frame = switch_frames[k] if k < len(switch_frames) else None
        if frame is None:
            reached = k == len(switch_frames)
            timing = SwitchTiming.MISSED if reached else SwitchTiming.NOT_REACHED
        elif frame < buffer_start:
            timing = SwitchTiming.EARLY
        elif frame < section.stop:
            timing = SwitchTiming.ON_TIME
        else:
            timing = SwitchTiming.LATE
        switches.append(
            TaskSwitch(
                entry=k,
                direction=str(section.direction),
                switch_frame=frame,
                section_start=section.start,
                section_stop=section.stop,
                buffer_start=buffer_start,
                timing=timing,
            )
        )
    return ClosedLoop(tuple(switches))


@dataclass(frozen=True, slots=True)
class RepeatRun:
    """A repeat run ready to stream: its frames at model size and its true sections."""

    path: Path
    frames: np.ndarray  # uint8 [N, C, H, W]
    sections: tuple[Section, ...]
    course_id: str
    run_id: str
    source: str = ""  # where the sections came from (`DriveSections.source`)
    cameras: tuple[str, ...] = ()

    @property
    def sequence(self) -> tuple[str, ...]:
        return tuple(str(s.direction) for s in self.sections)


def load_repeat_run(
    path: Path,
    *,
    label_config: SectionsLike = None,
    height: int = DEFAULT_HEIGHT,
    width: int = DEFAULT_WIDTH,
    window: int = 10,
    channels: int | None = None,
    channels_of: str = "the model",
) -> RepeatRun:
    """Decode a repeat run at model size with its sections: the dataset's when ``label_config``
    is a `SectionSource` whose dataset holds the run, else cut by the label rule.

    ``channels``: the count the model takes (``channels_of`` names it), checked before decoding.
    """
    path = Path(path)
    check_drive_channels(path, channels, channels_of)
    drive = as_source(label_config).sections_of(path)
    if drive.n_frames < window:
        raise EvalError(
            f"{path}: {drive.n_frames} frames are fewer than one {window}-frame window, so no "
            f"frame can be scored; repeat on a longer drive (at least {window} frames, and "
            "every section end needs its own frames)"
        )
    with DriveLogReader(path) as reader:
        cameras = tuple(reader.meta.cameras)
    frames = read_model_frames(path, height=height, width=width)
    return RepeatRun(
        path, frames, drive.sections, drive.course_id, drive.run_id, drive.source, cameras
    )


@dataclass(frozen=True, eq=False)
class EvalResult:
    """One detector on one (teach, repeat) pair: predictions, metric report and the replay."""

    detector: str
    teach: str
    repeat: str
    sequence: tuple[str, ...]
    sections: tuple[Section, ...]
    predictions: np.ndarray  # float64 [N]: p_i, NaN for the first window - 1 frames
    report: OneShotReport
    closed_loop: ClosedLoop
    seconds: float  # wall time of embedding + scoring + replay (printed; not in `to_dict`)
    sections_source: dict[str, str] = field(default_factory=dict)  # teach / repeat: from where
    gate: dict[str, Any] | None = None  # the progress gate's config (None: no gate)
    ungated: EvalResult | None = None  # with gate "both": the same detector without the gate

    @property
    def score(self) -> float:
        return self.report.score

    def to_dict(self, *, predictions: bool = True) -> dict[str, Any]:
        data: dict[str, Any] = {
            "detector": self.detector,
            "teach": self.teach,
            "repeat": self.repeat,
            "sequence": list(self.sequence),
            "sections_source": dict(self.sections_source),
            "gate": self.gate,
            "score": self.score,
            "passed": self.report.passed,
            "report": self.report.to_dict(),
            "closed_loop": self.closed_loop.to_dict(),
        }
        for report, section in zip(data["report"]["sections"], self.sections, strict=True):
            report["direction"] = str(section.direction)
        if predictions:
            data["predictions"] = [None if math.isnan(p) else float(p) for p in self.predictions]
        return data


def check_sequences(memory: Memory, repeat: RepeatRun) -> None:
    """Teach and repeat runs must have the same direction sequence (docs/spec.md §2)."""
    if memory.sequence != repeat.sequence:
        raise EvalError(
            f"teach run {memory.source} has sections ({' '.join(memory.sequence)}) but repeat run "
            f"{repeat.path} has ({' '.join(repeat.sequence)}); a one-shot test needs two drives "
            "of the same path: check the label rule (--rule, thresholds, --min-section-frames; "
            f"sections: teach {memory_source(memory)}, repeat {repeat.source or 'given'}) or "
            "re-drive"
        )


def memory_source(memory: Memory) -> str:
    """Where a memory's sections came from, as it recorded (older memories: their rule)."""
    recorded = memory.meta.get("sections")
    if isinstance(recorded, dict) and recorded.get("source"):
        return str(recorded["source"])
    return SectionSource.from_memory_meta(memory.meta).describe()


def check_memory_channels(scorer: WindowScorer, memory: Memory) -> None:
    """The model must take the memory's channel count (docs/spec.md §4: 3 a camera)."""
    c = memory.frame_shape[0]
    wanted = model_channels(scorer)
    if wanted is not None and wanted != c:
        raise EvalError(
            channel_mismatch(
                model_label(scorer), wanted, f"the memory of {memory.source}", c, _cameras(memory)
            )
        )


def check_channels(scorer: WindowScorer, memory: Memory, repeat: RepeatRun) -> None:
    """The model, the memory and the repeat run must agree on the channel count (docs/spec.md
    §4)."""
    check_memory_channels(scorer, memory)
    c = memory.frame_shape[0]
    have = int(repeat.frames.shape[1])
    if have != c:
        raise EvalError(
            teach_repeat_mismatch(
                memory.source, (c, _cameras(memory)), str(repeat.path), (have, repeat.cameras)
            )
        )


def _cameras(memory: Memory) -> tuple[str, ...]:
    cameras = memory.meta.get("cameras")
    return tuple(map(str, cameras)) if isinstance(cameras, list) else ()


def evaluate_loaded(
    scorer: WindowScorer,
    memory: Memory,
    repeat: RepeatRun,
    *,
    config: EvalConfig | None = None,
    progress: Progress = NULL_PROGRESS,
) -> EvalResult:
    """`evaluate_one_shot` on a memory and a repeat run already in memory."""
    config = config or EvalConfig()
    check_channels(scorer, memory, repeat)
    check_sequences(memory, repeat)
    window = int(scorer.window)
    if memory.window != window:
        raise EvalError(
            f"{scorer.name} compares {window}-frame windows but the memory of {memory.source} "
            f"holds {memory.window} frames an entry; re-teach it"
        )
    if memory.frame_shape != repeat.frames.shape[1:]:
        raise EvalError(
            f"memory frames of {memory.source} are {memory.frame_shape} but repeat run "
            f"{repeat.path} decodes to {tuple(repeat.frames.shape[1:])}; teach at the model's size"
        )
    n_frames = int(repeat.frames.shape[0])
    if n_frames < window:
        raise EvalError(
            f"{repeat.path}: {n_frames} frames are fewer than one {window}-frame window"
        )
    started = time.perf_counter()
    s, t = memory.frames.shape[:2]
    gate = memory_gate(memory) if config.gate != "off" else None
    with progress.task(f"{scorer.name}: {repeat.path.name}", total=n_frames) as task:
        references = embed_frames(
            scorer, memory.frames.reshape(s * t, *memory.frame_shape), batch=config.embed_batch
        )
        references = references.reshape(s, t, -1)
        windows = frame_windows(
            embed_frames(scorer, repeat.frames, batch=config.embed_batch), window
        )
        task.advance(n_frames / 2)
        section_index = section_of_frames(repeat.sections, n_frames)
        raw = predict_open_loop(
            scorer.score, references, windows, section_index, batch=config.score_batch
        )

        def score_entry(entry: int, frames: np.ndarray) -> np.ndarray:
            p: np.ndarray = raw[frames].copy()
            other = section_index[frames] != entry  # the open loop scored these elsewhere
            if other.any():
                test = np.ascontiguousarray(windows[frames[other] - window + 1])
                ref = np.repeat(references[entry][None], test.shape[0], axis=0)
                p[other] = np.asarray(scorer.score(ref, test), dtype=np.float64).reshape(-1)
            return p

        def closed_loop(gated: GateConfig | None) -> ClosedLoop:
            entry_p: Callable[[int, np.ndarray], np.ndarray] = score_entry
            if gated is not None:
                entry_p = ClosedLoopGate(memory, live, gated).wrap(score_entry)
            switch_frames = replay_queue(
                entry_p,
                n_frames=n_frames,
                n_entries=len(memory),
                first_frame=window - 1,
                trigger_frames=config.metric.trigger_frames,
                threshold=config.metric.threshold,
                batch=config.score_batch,
            )
            return task_switches(switch_frames, repeat.sections, config.metric)

        predictions = raw
        if gate is not None:
            live = progress_features(repeat.frames)
            predictions = gate_probabilities(raw, open_loop_gate(memory, repeat, live, gate))
        loop = closed_loop(gate)
        ungated_loop = closed_loop(None) if gate is not None and config.gate == "both" else None
        task.advance(n_frames - n_frames / 2)
    seconds = time.perf_counter() - started

    def result(p: np.ndarray, replay: ClosedLoop, gated: bool) -> EvalResult:
        return EvalResult(
            detector=scorer.name if gated or gate is None else scorer.name + UNGATED_SUFFIX,
            teach=memory.source,
            repeat=str(repeat.path),
            sequence=repeat.sequence,
            sections=repeat.sections,
            predictions=p,
            report=score_one_shot(p, repeat.sections, config=config.metric),
            closed_loop=replay,
            seconds=seconds,
            sections_source={
                "teach": memory_source(memory),
                "repeat": repeat.source or "given with the run",
            },
            gate=gate.to_dict() if gated and gate is not None else None,
            ungated=None if ungated_loop is None or not gated else result(raw, ungated_loop, False),
        )

    return result(predictions, loop, True)


def open_loop_gate(
    memory: Memory, repeat: RepeatRun, live: np.ndarray, gate: GateConfig
) -> np.ndarray:
    """bool ``[N]``: the gate of every frame of the repeat run, each section of it aligned from
    its true start with its memory entry's taught section."""
    opened = np.zeros(repeat.frames.shape[0], dtype=bool)
    for entry, section in enumerate(repeat.sections):
        taught = memory.section_track(entry)
        opened[section.start : section.stop] = gate_for(
            live[section.start : section.stop], taught, gate
        )[0]
    return opened


class ClosedLoopGate:
    """The gate of the closed-loop replay: entry ``e``'s alignment starts at the frame after
    the previous switch (entry 0 at frame 0), as in the navigators, and follows the frames the
    replay asks for (in order)."""

    def __init__(self, memory: Memory, live: np.ndarray, config: GateConfig) -> None:
        self._memory = memory
        self._live = live
        self._config = config
        self._trackers: dict[int, tuple[ProgressTracker, list[int], np.ndarray]] = {}

    def opened(self, entry: int, frames: np.ndarray) -> np.ndarray:
        """bool per frame of ``frames`` (consecutive, from where the entry's last call ended)."""
        if entry not in self._trackers:
            first = 0 if entry == 0 else int(frames[0])
            tracker = ProgressTracker(self._memory.section_track(entry), self._config)
            self._trackers[entry] = (tracker, [first], np.zeros(self._live.shape[0], dtype=bool))
        tracker, cursor, opened = self._trackers[entry]
        stop = int(frames[-1]) + 1
        if stop > cursor[0]:
            d = distances(self._live[cursor[0] : stop], tracker.taught)
            for k in range(d.shape[0]):
                opened[cursor[0] + k] = tracker.step_distances(d[k])
            cursor[0] = stop
        out: np.ndarray = opened[frames]
        return out

    def wrap(
        self, score_entry: Callable[[int, np.ndarray], np.ndarray]
    ) -> Callable[[int, np.ndarray], np.ndarray]:
        """``score_entry`` with p set to 0 where the entry's gate is closed."""

        def gated(entry: int, frames: np.ndarray) -> np.ndarray:
            return gate_probabilities(score_entry(entry, frames), self.opened(entry, frames))

        return gated


def evaluate_one_shot(
    scorer: WindowScorer,
    teach: Path | Memory,
    repeat: Path,
    *,
    label_config: SectionsLike = None,
    height: int = DEFAULT_HEIGHT,
    width: int = DEFAULT_WIDTH,
    config: EvalConfig | None = None,
    progress: Progress = NULL_PROGRESS,
) -> EvalResult:
    """The simulated one-shot test of docs/spec.md §8 for one detector and one (teach, repeat) pair.

    ``teach``: the teach drive log (its memory is built here at ``height`` x ``width``), a
    memory file (``.npz`` from `drivelog teach`), or a `Memory`. ``repeat``: the repeat drive log,
    decoded at the memory's size. ``label_config`` says where both runs' sections come from (a
    `SectionSource`: a dataset's sections, else a rule; or a label config); default: the
    memory's own source, else docs/spec.md §2's rule. Both runs must give the same direction
    sequence.
    """
    if isinstance(teach, str | Path):
        teach = Path(teach)
        if teach.suffix == ".npz":
            teach = read_memory(teach)
    channels = model_channels(scorer)
    if isinstance(teach, Memory):
        memory = teach
        check_memory_channels(scorer, memory)
        if label_config is None:
            label_config = SectionSource.from_memory_meta(memory.meta)
        _, height, width = memory.frame_shape
    else:
        memory = build_memory(
            Path(teach),
            label_config=label_config,
            height=height,
            width=width,
            window=int(scorer.window),
            channels=channels,
            channels_of=model_label(scorer),
            gate=(config or EvalConfig()).teach_gate,
            progress=progress,
        )
    repeat_run = load_repeat_run(
        Path(repeat),
        label_config=label_config,
        height=height,
        width=width,
        window=int(scorer.window),
        channels=channels,
        channels_of=model_label(scorer),
    )
    return evaluate_loaded(scorer, memory, repeat_run, config=config, progress=progress)
