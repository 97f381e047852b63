"""The navigator: one camera frame in, one steering command out (docs/spec.md §7, §9).

``Navigator(memory, detector, steer)`` holds the memory queue of `drivelog teach` and drives it the
way the vehicle would, knowing only the frames fed so far::

    nav = Navigator.from_files("path.npz", "mcn/best.pt", "steer/best.pt", threads=1)
    for images, time_ns in camera:            # one JPEG per camera, or a [C, H, W] uint8 frame
        record = nav.step(images, time_ns)
        vehicle.steer(record.steering_norm)   # -100 full left .. +100 full right
        if record.stop:
            vehicle.stop()

It starts at queue entry 0 (the first section, "straight" by docs/spec.md §2) and, on every frame:

1. decodes the frame to model size when given encoded images (`drivelog.io.images`);
2. steers it with the ACTIVE task's network (`SteerNet.steer_one`): the command of the frame;
3. streams it into the MCN (`drivelog.evaluate.stream.StreamingDetector`: the frame is embedded
   once, the current entry's 10 reference embeddings once per entry, the last 10 live embeddings
   are kept), which gives p, the probability that the last 10 frames end the current section;
4. with a memory taught with the progress gate (format version 2,
   `drivelog.evaluate.progress_gate`), aligns the frame with the current entry's taught section
   (`ProgressTracker`, from the frame after the previous switch on); where the live drive is not yet
   within ``open_frames`` of the taught end, p counts as 0;
5. counts the trigger (`drivelog.evaluate.trigger.TriggerCounter`, the rule the closed-loop replay
   of `drivelog eval` uses: 5 consecutive frames with p > 0.5). A trigger loads the next entry: the
   next frame is compared with it and steered by its task. The live window is kept across the
   switch (the last 10 frames are still the last 10 frames); the count restarts.

When the last entry triggers, the queue is empty and the navigator is done: every later frame gets
state ``done``, steering 0 and ``stop``. The first 9 frames have no window yet (p is None).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.errors import NavigateError
from drivelog.evaluate.progress_gate import (
    GateConfig,
    ProgressTracker,
    memory_gate,
    progress_features,
)
from drivelog.evaluate.trigger import TriggerCounter
from drivelog.io.memory import Memory
from drivelog.model.channels import channel_mismatch
from drivelog.navigate.config import (
    STEERING_SCALE,
    NavigatorConfig,
    SteerModelConfig,
    task_index,
)

if TYPE_CHECKING:
    from drivelog.navigate.steer_model import SteerNet

FrameInput = np.ndarray | bytes | Sequence[bytes]


class NavigatorState(StrEnum):
    DRIVING = "driving"  # a task network steers the frame
    DONE = "done"  # the queue is empty: stop


@dataclass(frozen=True, slots=True)
class NavigatorRecord:
    """What the navigator made of one frame."""

    frame_index: int  # 0-based count of frames fed since the start (or `reset`)
    log_time_ns: int  # the frame's timestamp as given
    state: NavigatorState
    task: str | None  # the task that steered this frame (None when done)
    entry: int | None  # the queue entry this frame was compared with (None when done)
    probability: float | None  # MCN p against that entry, 0 where the progress gate is closed
    steering: float  # normalised command, -1 full left .. +1 full right (0 when done)
    switched: bool  # this frame completed a trigger: from the next frame on, `next_task`
    next_task: str | None  # the task from the next frame on (None: done)
    gate_open: bool | None = None  # the progress gate after this frame (None: no gate, or done)

    @property
    def steering_norm(self) -> float:
        """The command on the drive log's -100 .. +100 scale."""
        return self.steering * STEERING_SCALE

    @property
    def stop(self) -> bool:
        return self.state is NavigatorState.DONE

    def to_dict(self) -> dict[str, Any]:
        return {
            "frame_index": self.frame_index,
            "log_time_ns": self.log_time_ns,
            "state": str(self.state),
            "task": self.task,
            "entry": self.entry,
            "probability": self.probability,
            "steering": self.steering,
            "steering_norm": self.steering_norm,
            "stop": self.stop,
            "switched": self.switched,
            "next_task": self.next_task,
            "gate_open": self.gate_open,
        }


class MemoryDriver:
    """The frame loop both navigators share (this torch one and the ONNX
    `drivelog.runtime.RuntimeNavigator`): the queue entry, the frame checks, the trigger and the
    switch to the next entry. A subclass sets ``memory``, ``config``, ``frame_shape``, ``_tasks``
    (each entry's task index), ``_buffer`` and ``_counter``, then calls `reset`; it gives the
    detector back at entry 0 (`_restart`), the reference of an entry (`_set_reference`) and one
    frame's steering and MCN probability (`_drive`)."""

    memory: Memory
    config: NavigatorConfig
    frame_shape: tuple[int, int, int]
    _tasks: list[int]
    _buffer: np.ndarray
    _counter: TriggerCounter
    _gate: GateConfig | None
    _tracker: ProgressTracker | None
    _entry: int
    _frames: int
    _last_time_ns: int | None

    def __init__(self, memory: Memory, config: NavigatorConfig | None) -> None:
        """Check the queue; the subclass then loads its networks and calls `_start`."""
        self.config = config or NavigatorConfig()
        self.memory = memory
        if len(memory) == 0:
            raise NavigateError(
                f"memory {memory.source}: the queue is empty (no sections to drive); re-teach "
                f"it with `drivelog teach RUN.mcap -o MEMORY.npz`"
            )
        self.frame_shape = memory.frame_shape
        self._gate = memory_gate(memory)
        self._tracker = None

    def _start(self, tasks: list[int]) -> None:
        """Ready to drive: ``tasks`` = each entry's task index; entry 0, no frames seen."""
        self._tasks = tasks
        self._buffer = np.empty(self.frame_shape, dtype=np.uint8)
        self._counter = TriggerCounter(self.config.trigger_frames, self.config.threshold)
        self.reset()

    def _track(self, entry: int) -> None:
        """Start aligning the live drive with entry ``entry``'s taught section (if gated)."""
        if self._gate is not None and entry < len(self.memory):
            self._tracker = ProgressTracker(self.memory.section_track(entry), self._gate)

    # --- state ---------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start the path again: entry 0, no frames seen."""
        self._entry = 0
        self._frames = 0
        self._last_time_ns = None
        self._counter.reset()
        self._track(0)
        self._restart()

    @property
    def entry(self) -> int | None:
        """The current queue entry (None when done)."""
        return None if self.done else self._entry

    @property
    def task(self) -> str | None:
        """The active task (None when done)."""
        return None if self.done else self.memory.sequence[self._entry]

    @property
    def done(self) -> bool:
        return self._entry >= len(self.memory)

    @property
    def frames_seen(self) -> int:
        return self._frames

    # --- one frame -----------------------------------------------------------------------------
    def step(self, frame: FrameInput, log_time_ns: int) -> NavigatorRecord:
        """One camera frame (uint8 ``[C, H, W]`` at model size, or the encoded image of each
        camera in channel order) and its capture time (ns, increasing) -> the record."""
        index = self._frames
        log_time_ns = int(log_time_ns)
        if self._last_time_ns is not None and log_time_ns <= self._last_time_ns:
            raise NavigateError(
                f"frame {index} at {log_time_ns} ns is not after the previous frame "
                f"({self._last_time_ns} ns): feed frames in capture order, each with a later "
                f"timestamp (or reset() for a new drive)"
            )
        pixels = self._pixels(frame, index)
        self._last_time_ns = log_time_ns
        self._frames += 1
        if self.done:
            return NavigatorRecord(
                index, log_time_ns, NavigatorState.DONE, None, None, None, 0.0, False, None
            )
        entry, task = self._entry, self.memory.sequence[self._entry]
        steering, probability = self._drive(pixels, self._tasks[entry])
        gate_open: bool | None = None
        if self._tracker is not None:
            gate_open = self._tracker.update(progress_features(pixels[None])[0])
            if not gate_open and probability is not None and not math.isnan(probability):
                probability = 0.0
        switched = self._counter.update(probability)
        next_task: str | None = task
        if switched:
            self._entry += 1
            self._counter.reset()
            next_task = self.task
            self._track(self._entry)
            if not self.done:
                self._set_reference(self._entry)
        return NavigatorRecord(
            index,
            log_time_ns,
            NavigatorState.DRIVING,
            task,
            entry,
            probability,
            steering,
            switched,
            next_task,
            gate_open,
        )

    def _pixels(self, frame: FrameInput, index: int) -> np.ndarray:
        """The frame as a writable uint8 ``[C, H, W]`` array at model size (checked)."""
        return model_pixels(frame, self.frame_shape, self._buffer, index)

    def _restart(self) -> None:
        raise NotImplementedError

    def _set_reference(self, entry: int) -> None:
        raise NotImplementedError

    def _drive(self, pixels: np.ndarray, task: int) -> tuple[float, float | None]:
        raise NotImplementedError


class Navigator(MemoryDriver):
    """Drives a memory queue frame by frame (see the module docstring)."""

    def __init__(
        self,
        memory: Memory,
        detector: Any,
        steer: SteerNet,
        *,
        config: NavigatorConfig | None = None,
    ) -> None:
        """``detector``: an MCN, the scorer of a checkpoint
        (`drivelog.model.mcn_scorer.load_scorer`) or any `WindowScorer`; ``steer``: the task
        networks (`load_steer_model`)."""
        from drivelog.errors import TrainError
        from drivelog.evaluate.stream import StreamingDetector

        super().__init__(memory, config)
        where = f"memory {memory.source}"
        try:
            self._detector = StreamingDetector(detector, channels_last=self.config.channels_last)
        except TrainError as err:
            raise NavigateError(f"detector: {err}") from err
        if memory.window != self._detector.window:
            raise NavigateError(
                f"{where}: entries hold {memory.window} frames but the detector "
                f"{self._detector.name} compares {self._detector.window}; re-teach the memory"
            )
        model_config = getattr(getattr(detector, "model", detector), "config", None)
        if model_config is not None and hasattr(model_config, "channels"):
            mcn_shape = (model_config.channels, model_config.height, model_config.width)
            if mcn_shape[0] != self.frame_shape[0]:
                raise NavigateError(
                    channel_mismatch(
                        f"the MCN {self._detector.name}",
                        mcn_shape[0],
                        where,
                        self.frame_shape[0],
                        _memory_cameras(memory),
                    )
                    + " (and re-teach the path from such a drive)"
                )
            if mcn_shape != self.frame_shape:
                raise NavigateError(
                    f"{where}: frames are {shape_text(self.frame_shape)} (CxHxW) but the MCN takes "
                    f"{shape_text(mcn_shape)}; teach the path at the model's size (`drivelog teach "
                    f"--height {mcn_shape[1]} --width {mcn_shape[2]}`)"
                )
        if steer.config.frame_shape[0] != self.frame_shape[0]:
            raise NavigateError(
                channel_mismatch(
                    "the steering model",
                    steer.config.frame_shape[0],
                    where,
                    self.frame_shape[0],
                    _memory_cameras(memory),
                )
            )
        if steer.config.frame_shape != self.frame_shape:
            raise NavigateError(
                f"{where}: frames are {shape_text(self.frame_shape)} (CxHxW) but the steering "
                f"model takes {shape_text(steer.config.frame_shape)}; train both networks on one "
                "dataset"
            )
        self._steer = steer.eval().use_channels_last(self.config.channels_last)
        self._start([task_index(d) for d in memory.directions])

    @classmethod
    def from_files(
        cls,
        memory: Path | Memory,
        model: Path,
        steer: Path,
        *,
        config: NavigatorConfig | None = None,
        threads: int | None = None,
    ) -> Navigator:
        """A navigator from a memory file (`drivelog teach`), an MCN checkpoint (`drivelog
        train`: ``best.pt`` or ``ensemble.json``) and a steering checkpoint (`drivelog train
        steer`); ``threads`` sets torch's CPU threads for this process (the vehicle's budget:
        1)."""
        from drivelog.io.memory import read_memory
        from drivelog.model.ensemble import load_any_scorer
        from drivelog.navigate.steer_checkpoint import load_steer_model

        if not isinstance(memory, Memory):
            memory = read_memory(Path(memory))
        return cls(
            memory,
            load_any_scorer(Path(model), threads=threads),
            load_steer_model(Path(steer)),
            config=config,
        )

    @property
    def detector_name(self) -> str:
        return self._detector.name

    @property
    def steer_config(self) -> SteerModelConfig:
        return self._steer.config

    # --- the detector and the task networks (`MemoryDriver`'s hooks) ---------------------------
    def _restart(self) -> None:
        self._detector.reset()
        self._set_reference(0)

    def _set_reference(self, entry: int) -> None:
        self._detector.set_reference(self.memory.frames[entry])

    def _drive(self, pixels: np.ndarray, task: int) -> tuple[float, float | None]:
        import torch

        with torch.inference_mode():
            steering = self._steer.steer_one(torch.from_numpy(pixels), task)
            probability = self._detector.push(pixels)
        return steering, probability


def _memory_cameras(memory: Memory) -> tuple[str, ...]:
    cameras = memory.meta.get("cameras")
    return tuple(map(str, cameras)) if isinstance(cameras, list) else ()


def model_pixels(
    frame: FrameInput, frame_shape: tuple[int, int, int], out: np.ndarray, index: int
) -> np.ndarray:
    """Frame ``index`` as a writable uint8 ``[C, H, W]`` array of ``frame_shape`` (checked), in
    ``out``: a navigator's array as it is, else each camera's encoded image decoded at model size.
    The torch and the ONNX runtime navigator both take their frames through it."""
    from drivelog.io.images import ImageDecodeError, frame_to_model_size

    c, h, w = frame_shape
    if isinstance(frame, np.ndarray):
        if frame.dtype != np.uint8 or tuple(frame.shape) != frame_shape:
            raise NavigateError(
                f"frame {index} is {frame.dtype} {tuple(frame.shape)}, the navigator takes "
                f"uint8 {frame_shape} ({shape_text(frame_shape)}, CxHxW: the model "
                f"size of docs/spec.md §4), or the encoded image of each camera"
            )
        np.copyto(out, frame)
        return out
    images = [frame] if isinstance(frame, bytes) else list(frame)
    cameras = c // 3
    if len(images) != cameras or c % 3:
        raise NavigateError(
            f"frame {index} has {len(images)} camera image(s) but the model takes {c} "
            f"channels ({cameras} camera(s), 3 channels each)"
        )
    try:
        return frame_to_model_size(images, h, w, out=out)
    except ImageDecodeError as err:
        raise NavigateError(
            f"frame {index}: a camera image is not a decodable JPEG or PNG ({err})"
        ) from err


def shape_text(shape: Sequence[int]) -> str:
    """``C`` x ``H`` x ``W`` as ``6x47x84``."""
    return "x".join(str(s) for s in shape)
