"""The one-shot memory queue that `drivelog teach` writes (docs/spec.md §7), format version 2.

One ``.npz`` file (numpy, ``allow_pickle=False``) with:

- ``frames``: uint8 ``[S, 10, C, H, W]``: for each section of the teach run, in order, its LAST 10
  frames at model size (the layout of `contracts.shards`),
- ``directions``: ``<U8`` ``[S]``: each section's direction (straight | left | right),
- ``section_ranges``: int64 ``[S, 2]``: each section's [start, stop) in the teach run's frames,
- ``track`` (version 2): float32 ``[F, D]``: the progress feature
  (`drivelog.evaluate.progress_gate`) of every teach frame from ``meta["track"]["start"]`` on, so
  the progress gate can tell where a live drive is along each taught section,
- ``meta``: a 0-d ``<U`` array holding JSON: format, format_version, drivelog_version, the teach
  drive log's path and sha256, course and run ids, the label config, channels, height, width;
  version 2 adds ``track`` (start, features) and ``gate`` (the progress gate's config, or null:
  no gate) and, taught with a model, ``distinctiveness`` (per section, see `drivelog teach`).

Version 1 is version 2 without ``track`` (no gate); it is still read (and written for a memory
without a track).
"""

from __future__ import annotations

from typing import Final

MEMORY_FORMAT: Final = "drivelog-memory"
MEMORY_FORMAT_VERSION: Final = 2
MEMORY_READABLE_VERSIONS: Final = (1, 2)
MEMORY_SUFFIX: Final = ".npz"
MEMORY_KEYS_V1: Final = ("frames", "directions", "section_ranges", "meta")
MEMORY_KEYS: Final = ("frames", "directions", "section_ranges", "track", "meta")
