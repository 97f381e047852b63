"""Navigate stage: the task networks and the frame-by-frame navigator (docs/spec.md §7, §9).

- `drivelog train steer` / `train_steer`: one steering regressor per task (left, right, straight),
  or one network conditioned on the task, trained on a dataset's frames (`steer_training`).
- `Navigator`: the memory queue of `drivelog teach` driven one camera frame at a time: the MCN
  switches tasks, the active task's network steers (`navigator`).
- `drivelog repeat` / `repeat_drive_log`: a drive log played through the navigator, written as an
  MCAP with the commands next to the recording, and scored against its true sections (`repeat`).

Importing this package loads no torch; the functions that need it import it.
"""

from drivelog.navigate.config import (
    TASKS,
    NavigatorConfig,
    SteerModelConfig,
    SteerTrainConfig,
    task_index,
)
from drivelog.navigate.navigator import Navigator, NavigatorRecord, NavigatorState

__all__ = [
    "TASKS",
    "Navigator",
    "NavigatorConfig",
    "NavigatorRecord",
    "NavigatorState",
    "SteerModelConfig",
    "SteerTrainConfig",
    "task_index",
]
