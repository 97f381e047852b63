"""Source adapters, one module per recording format, all behind `drivelog.ingest.source.Source`."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Final

from drivelog.errors import IngestError

if TYPE_CHECKING:
    from pathlib import Path

    from drivelog.ingest.config import IngestConfig
    from drivelog.ingest.source import Source

# format -> (module, opener); imported on demand, so ingesting Donkey tubs never loads rosbags
ADAPTERS: Final = {
    "mcap": ("drivelog.ingest.sources.mcap", "open_mcap"),
    "rosbag1": ("drivelog.ingest.sources.rosbag", "open_rosbag1"),
    "rosbag2": ("drivelog.ingest.sources.rosbag", "open_rosbag2"),
    "donkey-v1": ("drivelog.ingest.sources.donkey", "open_donkey_v1"),
    "donkey-v2": ("drivelog.ingest.sources.donkey", "open_donkey_v2"),
    "udacity": ("drivelog.ingest.sources.udacity", "open_udacity"),
    "hdf5": ("drivelog.ingest.sources.hdf5", "open_hdf5"),
}


def open_source(path: Path, fmt: str, config: IngestConfig) -> Source:
    """Open ``path`` as a ``fmt`` recording (see `drivelog.io.detect` for the names)."""
    if fmt not in ADAPTERS:
        raise IngestError(
            f"{path}: unknown source format {fmt!r}; use one of {', '.join(ADAPTERS)}"
        )
    module, name = ADAPTERS[fmt]
    opener = getattr(importlib.import_module(module), name)
    source: Source = opener(path, config)
    return source
