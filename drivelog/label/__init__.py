"""Label stage: steering -> per-frame directions -> sections -> a labelled dataset.

- `split_run(steering_norm, config, *, fps=None, throttle=None)`: the per-run rule (docs/spec.md §2
  by default, or the heading rule for pulsed and weak steering), the one function teach, eval and
  the navigator call on a drive log, with `course_label_config(info, course_id)` of a dataset's
  ``meta/info.json`` (the course's own `LabelConfig`).
- `label_drives(drive_logs, out_dir, config)`: drive logs to a dataset (course consistency,
  ``align``, ``refine_ends``), returning a `LabelResult`.
- `drivelog.label.plots`: `plot_sections`, `plot_course`.
"""

from drivelog.contracts.sections import Section
from drivelog.label.build import LabelResult, RunLabel, find_drive_logs, label_drives
from drivelog.label.config import Calibration, LabelConfig, Rule, course_label_config
from drivelog.label.run_sections import RunSplit, split_run, split_run_report
from drivelog.label.threshold_rule import label_frames, split_sections

__all__ = [
    "Calibration",
    "LabelConfig",
    "LabelResult",
    "Rule",
    "RunLabel",
    "RunSplit",
    "Section",
    "course_label_config",
    "find_drive_logs",
    "label_drives",
    "label_frames",
    "split_run",
    "split_run_report",
    "split_sections",
]
