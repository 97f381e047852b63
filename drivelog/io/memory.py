"""Write and read the one-shot memory queue (see `drivelog.contracts.memory` for the layout).

The file is an ``.npz`` that `numpy.load` opens (``allow_pickle=False``), written byte for byte the
same for the same memory: `numpy.savez` stamps each member with the current time, so the zip is
written here with fixed member timestamps, a fixed member order and no compression.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from drivelog.contracts.dataset import Direction
from drivelog.contracts.memory import MEMORY_FORMAT, MEMORY_FORMAT_VERSION, MEMORY_KEYS
from drivelog.errors import ContractError, FormatVersionError
from drivelog.io.atomic import atomic_open

_ZIP_EPOCH: Final = (1980, 1, 1, 0, 0, 0)
_MEMBER_MODE: Final = 0o644 << 16
_DIRECTION_DTYPE: Final = "<U8"
FIX_HINT: Final = "re-teach it with `drivelog teach RUN.mcap -o MEMORY.npz`"


@dataclass(frozen=True, eq=False)
class Memory:
    """The memory queue of one teach run: per section, in order, its direction and last frames."""

    frames: np.ndarray  # uint8 [S, 10, C, H, W]
    directions: tuple[Direction, ...]
    section_ranges: np.ndarray  # int64 [S, 2]: [start, stop) in the teach run's frames
    meta: dict[str, Any]  # JSON-able: format, versions, teach drive log, label config, size

    def __post_init__(self) -> None:
        s = len(self.directions)
        if self.frames.ndim != 5 or self.frames.shape[0] != s or self.frames.dtype != np.uint8:
            raise ContractError(
                f"memory frames must be uint8 [S={s}, window, C, H, W], "
                f"got {self.frames.dtype} {self.frames.shape}"
            )
        if self.section_ranges.shape != (s, 2):
            raise ContractError(
                f"memory section_ranges must be [S={s}, 2], got {self.section_ranges.shape}"
            )

    def __len__(self) -> int:
        return len(self.directions)

    @property
    def sequence(self) -> tuple[str, ...]:
        """The teach run's section directions, in order."""
        return tuple(str(d) for d in self.directions)

    @property
    def window(self) -> int:
        return int(self.frames.shape[1])

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(C, H, W) of every stored frame."""
        c, h, w = self.frames.shape[2:]
        return int(c), int(h), int(w)

    @property
    def source(self) -> str:
        """The teach drive log this memory came from (as recorded in its meta)."""
        return str(self.meta.get("teach_path", "?"))

    def arrays(self) -> dict[str, np.ndarray]:
        """The file's members, in `MEMORY_KEYS` order."""
        meta = {**self.meta, "format": MEMORY_FORMAT, "format_version": MEMORY_FORMAT_VERSION}
        return {
            "frames": np.ascontiguousarray(self.frames),
            "directions": np.array([str(d) for d in self.directions], dtype=_DIRECTION_DTYPE),
            "section_ranges": np.ascontiguousarray(self.section_ranges, dtype=np.int64),
            "meta": np.array(json.dumps(meta, sort_keys=True)),
        }


def write_memory(path: Path, memory: Memory) -> None:
    """Write ``memory`` to ``path`` atomically; the same memory gives the same bytes."""
    arrays = memory.arrays()
    with atomic_open(Path(path), "wb") as handle, zipfile.ZipFile(handle, "w") as archive:
        for key in MEMORY_KEYS:
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = _MEMBER_MODE
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, arrays[key], allow_pickle=False)


def read_memory(path: Path) -> Memory:
    """Read and check a memory file; errors name the file and say how to rebuild it."""
    path = Path(path)
    if not path.is_file():
        raise ContractError(f"{path}: no such memory file; {FIX_HINT}")
    if not zipfile.is_zipfile(path):  # np.load would take it for a pickle and say to trust it
        raise ContractError(
            f"{path}: not a readable .npz memory file (not a zip archive: another kind of file, "
            f"or cut short); {FIX_HINT}"
        )
    try:
        with np.load(path, allow_pickle=False) as archive:
            missing = [k for k in MEMORY_KEYS if k not in archive.files]
            if missing:
                raise ContractError(
                    f"{path}: not a drivelog memory (missing {', '.join(missing)}); {FIX_HINT}"
                )
            arrays = {k: archive[k] for k in MEMORY_KEYS}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ContractError(f"{path}: not a readable .npz memory file ({err}); {FIX_HINT}") from err
    try:
        meta = json.loads(str(arrays["meta"][()]))
    except ValueError as err:
        raise ContractError(f"{path}: the memory's meta is not JSON ({err}); {FIX_HINT}") from err
    if not isinstance(meta, dict) or meta.get("format") != MEMORY_FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise ContractError(f"{path}: format is {found!r}, not {MEMORY_FORMAT!r}; {FIX_HINT}")
    if meta.get("format_version") != MEMORY_FORMAT_VERSION:
        raise FormatVersionError(
            path, "memory", meta.get("format_version"), MEMORY_FORMAT_VERSION, FIX_HINT
        )
    try:
        directions = tuple(Direction(str(d)) for d in arrays["directions"])
    except ValueError as err:
        raise ContractError(f"{path}: unknown direction in the memory ({err}); {FIX_HINT}") from err
    try:
        return Memory(
            frames=arrays["frames"],
            directions=directions,
            section_ranges=arrays["section_ranges"].astype(np.int64, copy=False),
            meta=meta,
        )
    except ContractError as err:
        raise ContractError(f"{path}: {err}; {FIX_HINT}") from err
