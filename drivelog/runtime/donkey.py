"""A Donkey Car part: the taught path driven in Donkey's vehicle loop (``manage.py``).

The part is a `RuntimeNavigator` (numpy, onnxruntime, OpenCV; no torch) behind Donkey's part
interface (``run`` and ``shutdown``; donkeycar 5.x)::

    from drivelog.runtime.donkey import DrivelogPilot

    V.add(
        DrivelogPilot("path.npz", "export/", throttle=0.25),
        inputs=["cam/image_array"],
        outputs=["pilot/angle", "pilot/throttle", "pilot/task"],
        run_condition="run_pilot",
    )

In: the camera image Donkey's camera parts put in ``cam/image_array`` (H x W x 3 uint8 RGB at the
camera's size; one input per camera for a model of several). The part resizes it to the model size
with OpenCV's INTER_AREA (what drivelog does to recorded frames that are not 2, 4 or 8 times the
model size) and steps the navigator once. Out:

- ``pilot/angle``: the steering, -1 full left .. +1 full right (Donkey's scale and drivelog's);
- ``pilot/throttle``: the part's constant ``throttle`` while the path runs, 0.0 once it is done;
- ``pilot/task``: the task steering this frame (``straight``, ``left``, ``right``), None once done.

Before the camera's first image (``None``) the part returns 0.0, 0.0, None and steps nothing. It is
not a threaded part on purpose: the trigger counts consecutive frames (5 with p > 0.5), and a
threaded part would skip frames the camera delivered. The last record is `last_record`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drivelog.errors import NavigateError
from drivelog.io.memory import Memory
from drivelog.navigate.config import NavigatorConfig
from drivelog.navigate.navigator import NavigatorRecord, shape_text
from drivelog.runtime.navigator import RuntimeNavigator

PilotOutput = tuple[float, float, str | None]


class DrivelogPilot:
    """The Donkey part over a taught memory and an ONNX export (see the module docstring)."""

    def __init__(
        self,
        memory: Path | str | Memory,
        export_dir: Path | str,
        *,
        throttle: float = 0.2,
        config: NavigatorConfig | None = None,
        threads: int = 1,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not -1.0 <= throttle <= 1.0:
            raise NavigateError(
                f"throttle {throttle} is outside Donkey's -1 .. 1; give the cruise throttle "
                f"the car drives the path at (e.g. 0.2)"
            )
        source = memory if isinstance(memory, Memory) else Path(memory)
        self.navigator = RuntimeNavigator.from_files(
            source, Path(export_dir), config=config, threads=threads
        )
        self.throttle = float(throttle)
        self.last_record: NavigatorRecord | None = None
        self._clock = clock
        self._last_ns = -1
        c, h, w = self.navigator.frame_shape
        self._cameras = c // 3
        self._size = (w, h)
        self._frame = np.empty((c, h, w), dtype=np.uint8)

    def run(self, *images: np.ndarray | None) -> PilotOutput:
        """One vehicle-loop step: each camera's RGB image -> (angle, throttle, task)."""
        if any(image is None for image in images) or not images:
            return 0.0, 0.0, None
        frame = self._model_frame([i for i in images if i is not None])
        now = max(int(self._clock()), self._last_ns + 1)  # the navigator needs increasing times
        self._last_ns = now
        record = self.navigator.step(frame, now)
        self.last_record = record
        if record.stop:
            return 0.0, 0.0, None
        return float(record.steering), self.throttle, record.task

    def reset(self) -> None:
        """Drive the path again from its first section."""
        self.navigator.reset()
        self.last_record = None
        self._last_ns = -1

    def shutdown(self) -> None:
        """Donkey calls it when the vehicle stops; the part holds nothing to release."""
        self.last_record = None

    def _model_frame(self, images: list[np.ndarray]) -> np.ndarray:
        import cv2

        index = self.navigator.frames_seen
        if len(images) != self._cameras:
            raise NavigateError(
                f"frame {index}: {len(images)} camera image(s) but the model takes "
                f"{self._cameras}; add the part with one input per camera (cam/image_array)"
            )
        for k, image in enumerate(images):
            if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
                raise NavigateError(
                    f"frame {index}: camera {k} gave {image.dtype} {tuple(image.shape)}, the part "
                    f"takes Donkey's cam/image_array (H x W x 3 uint8 RGB); the model is "
                    f"{shape_text(self.navigator.frame_shape)} (CxHxW)"
                )
            sized = image
            if image.shape[1::-1] != self._size:
                sized = cv2.resize(image, self._size, interpolation=cv2.INTER_AREA)
            self._frame[3 * k : 3 * k + 3] = sized.transpose(2, 0, 1)
        return self._frame
