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
from drivelog.contracts.memory import (
    MEMORY_FORMAT,
    MEMORY_FORMAT_VERSION,
    MEMORY_KEYS,
    MEMORY_KEYS_V1,
    MEMORY_READABLE_VERSIONS,
)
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
    track: np.ndarray | None = None  # float32 [F, D]: progress features from meta track.start

    def __post_init__(self) -> None:
        s = len(self.directions)
        if self.track is not None:
            start = self.track_start
            first, last = int(self.section_ranges[:, 0].min()), int(self.section_ranges[:, 1].max())
            if self.track.ndim != 2 or start > first or start + self.track.shape[0] < last:
                raise ContractError(
                    f"memory track {self.track.shape} from frame {start} does not cover the "
                    f"sections' frames {first}..{last - 1}"
                )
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

    @property
    def track_start(self) -> int:
        """The teach frame of the track's first row."""
        track = self.meta.get("track")
        return int(track.get("start", 0)) if isinstance(track, dict) else 0

    def section_track(self, entry: int) -> np.ndarray:
        """float32 ``[L, D]``: the progress features of entry ``entry``'s taught section."""
        if self.track is None:
            raise ContractError(f"memory {self.source} holds no track (format version 1)")
        start, stop = (int(v) - self.track_start for v in self.section_ranges[entry])
        return self.track[start:stop]

    @property
    def gate(self) -> dict[str, Any] | None:
        """The progress gate's config the memory was taught with; None: no gate (no track, or
        taught with ``--no-gate``)."""
        gate = self.meta.get("gate")
        return gate if self.track is not None and isinstance(gate, dict) else None

    @property
    def keys(self) -> tuple[str, ...]:
        """The file's members: version 2's, or version 1's for a memory without a track."""
        return MEMORY_KEYS if self.track is not None else MEMORY_KEYS_V1

    def arrays(self) -> dict[str, np.ndarray]:
        """The file's members, in `keys` order."""
        version = MEMORY_FORMAT_VERSION if self.track is not None else 1
        meta = {**self.meta, "format": MEMORY_FORMAT, "format_version": version}
        arrays = {
            "frames": np.ascontiguousarray(self.frames),
            "directions": np.array([str(d) for d in self.directions], dtype=_DIRECTION_DTYPE),
            "section_ranges": np.ascontiguousarray(self.section_ranges, dtype=np.int64),
        }
        if self.track is not None:
            arrays["track"] = np.ascontiguousarray(self.track, dtype=np.float32)
        arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
        return arrays


def write_memory(path: Path, memory: Memory) -> None:
    """Write ``memory`` to ``path`` atomically; the same memory gives the same bytes."""
    arrays = memory.arrays()
    with atomic_open(Path(path), "wb") as handle, zipfile.ZipFile(handle, "w") as archive:
        for key in memory.keys:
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
            missing = [k for k in MEMORY_KEYS_V1 if k not in archive.files]
            if missing:
                raise ContractError(
                    f"{path}: not a drivelog memory (missing {', '.join(missing)}); {FIX_HINT}"
                )
            arrays = {k: archive[k] for k in MEMORY_KEYS if k in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ContractError(f"{path}: not a readable .npz memory file ({err}); {FIX_HINT}") from err
    try:
        meta = json.loads(str(arrays["meta"][()]))
    except ValueError as err:
        raise ContractError(f"{path}: the memory's meta is not JSON ({err}); {FIX_HINT}") from err
    if not isinstance(meta, dict) or meta.get("format") != MEMORY_FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise ContractError(f"{path}: format is {found!r}, not {MEMORY_FORMAT!r}; {FIX_HINT}")
    version = meta.get("format_version")
    if version not in MEMORY_READABLE_VERSIONS:
        readable = " or ".join(str(v) for v in MEMORY_READABLE_VERSIONS)
        raise FormatVersionError(path, "memory", version, readable, FIX_HINT)
    if version == MEMORY_FORMAT_VERSION and "track" not in arrays:
        raise ContractError(f"{path}: a version {version} memory without its track; {FIX_HINT}")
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
            track=arrays["track"] if version == MEMORY_FORMAT_VERSION else None,
        )
    except ContractError as err:
        raise ContractError(f"{path}: {err}; {FIX_HINT}") from err
