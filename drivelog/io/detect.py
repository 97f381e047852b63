"""Which format a recording is, from its magic bytes or its folder layout; and which recordings a
folder of recordings holds.

Files: MCAP (``\\x89MCAP0\\r\\n``), ROS 1 bag (``#ROSBAG V2.0``), HDF5 (``\\x89HDF\\r\\n\\x1a\\n``).
Folders: a ROS 2 bag (``metadata.yaml``), a Donkey tub v2 (``manifest.json`` + ``catalog_*``), a
Donkey tub v1 (``record_*.json``), a Udacity log (``driving_log.csv``). A folder that is none of
these but holds recordings one level down stands for those recordings; a file in it whose name
says it is a recording (``.mcap``, ``.bag``, ``.db3``, ``.h5``, ``.hdf5``) but which is none (empty,
damaged, a Git LFS pointer) is listed with them, so that ingest reports it instead of passing over
it in silence. drivelog's own label files in it (``RUN.labels.mcap``, written by
``drivelog label --foxglove``) are no recordings: they are passed over with a note.

Files that are no recording are named for what they are: an empty file, a Git LFS pointer (the
file was never fetched), a ROS 2 bag's SQLite storage file, a ROS 2 bag folder whose
``metadata.yaml`` is missing.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Final

from drivelog.errors import IngestError

_MAGIC: Final = (
    (b"\x89MCAP0\r\n", "mcap"),
    (b"#ROSBAG V2.0", "rosbag1"),
    (b"\x89HDF\r\n\x1a\n", "hdf5"),
)
LFS_POINTER: Final = b"version https://git-lfs.github.com/spec/"
SQLITE: Final = b"SQLite format 3\x00"
RECORDING_SUFFIXES: Final = (".mcap", ".bag", ".db3", ".h5", ".hdf5")
LABELS_SUFFIX: Final = ".labels.mcap"  # `drivelog.label.build.LABELS_SUFFIX`
LABEL_METADATA_NAME: Final = "drivelog.label"  # `drivelog.label.foxglove.METADATA_NAME`
EXPECTED: Final = (
    "an MCAP file, a ROS 1 .bag, an HDF5 file, or a folder holding a ROS 2 bag (metadata.yaml), "
    "a Donkey tub (manifest.json + catalog_*.catalog, or record_*.json) or a Udacity log "
    "(driving_log.csv + IMG/)"
)


def _folder_format(path: Path) -> str | None:
    try:
        names = {p.name for p in path.iterdir()}
    except PermissionError as err:
        raise IngestError(f"{path}: cannot read the folder (permission denied)") from err
    except OSError as err:
        raise IngestError(f"{path}: cannot read the folder ({err.strerror})") from err
    if "metadata.yaml" in names:
        return "rosbag2"
    if "manifest.json" in names and any(n.startswith("catalog_") for n in names):
        return "donkey-v2"
    if any(n.startswith("record_") and n.endswith(".json") for n in names):
        return "donkey-v1"
    if "driving_log.csv" in names:
        return "udacity"
    return None


def sniff(path: Path) -> str:
    """What a file's first bytes say it is: a format name of ``_MAGIC``, ``"empty"``,
    ``"lfs-pointer"``, ``"sqlite"`` or ``"unknown"``. `IngestError` when it cannot be read."""
    try:
        with path.open("rb") as handle:
            head = handle.read(len(LFS_POINTER))
    except PermissionError as err:
        raise IngestError(f"{path}: cannot read the file (permission denied)") from err
    except OSError as err:
        raise IngestError(f"{path}: cannot read the file ({err.strerror})") from err
    if not head:
        return "empty"
    for magic, name in _MAGIC:
        if head.startswith(magic):
            return name
    if head.startswith(LFS_POINTER):
        return "lfs-pointer"
    if head.startswith(SQLITE):
        return "sqlite"
    return "unknown"


def not_a_recording(path: Path, kind: str) -> str:
    """Why a file of ``kind`` (from `sniff`, not a recording format) cannot be read, and what to
    do: one line, naming the path."""
    if kind == "empty":
        return f"{path}: the file is empty; expected {EXPECTED}"
    if kind == "lfs-pointer":
        return (
            f"{path}: this is a Git LFS pointer ({path.stat().st_size} bytes), not the file "
            "itself; run `git lfs pull` in its repository to fetch it"
        )
    if kind == "sqlite":
        where = path.parent
        if not (where / "metadata.yaml").is_file():
            return missing_metadata_yaml(where)
        return (
            f"{path}: a ROS 2 bag's SQLite storage file; ingest the bag folder {where} "
            "(it holds metadata.yaml)"
        )
    with path.open("rb") as handle:
        head = handle.read(8)
    return f"{path}: unknown format (its first bytes are {head!r}); expected {EXPECTED}"


def missing_metadata_yaml(folder: Path) -> str:
    """The error for a ROS 2 bag folder whose metadata.yaml is missing."""
    return (
        f"{folder}: a ROS 2 bag folder (it holds .db3 storage) without its metadata.yaml; "
        f"rosbag2 needs that file: copy it too, or rebuild it with `ros2 bag reindex {folder}`"
    )


def _file_format(path: Path) -> str:
    kind = sniff(path)
    if kind in {name for _magic, name in _MAGIC}:
        return kind
    raise IngestError(not_a_recording(path, kind))


def detect_format(path: Path) -> str:
    """The format of one recording; an `IngestError` naming the path if it is none we read."""
    path = Path(path)
    if not path.exists():
        raise IngestError(f"{path}: no such file or folder")
    if path.is_dir():
        found = _folder_format(path)
        if found is None:
            if any(path.glob("*.db3")):
                raise IngestError(missing_metadata_yaml(path))
            raise IngestError(f"{path}: not a recording folder; expected {EXPECTED}")
        return found
    return _file_format(path)


def is_label_file(path: Path) -> bool:
    """A label file of ``drivelog label --foxglove``: named ``RUN.labels.mcap``, an MCAP file
    holding a ``drivelog.label`` metadata record."""
    if not path.name.endswith(LABELS_SUFFIX) or not path.is_file():
        return False
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        if sniff(path) != "mcap":
            return False
        with path.open("rb") as stream:
            return any(m.name == LABEL_METADATA_NAME for m in make_reader(stream).iter_metadata())
    except (IngestError, McapError, struct.error, ValueError, EOFError, OSError, zlib.error):
        return False


def label_file_note(path: Path) -> str:
    """The note for a label file found among recordings."""
    return (
        f"{path}: skipped, a label file written by `drivelog label --foxglove`, not a recording "
        f"(its drive log is {path.name.removesuffix(LABELS_SUFFIX)}.mcap)"
    )


def _is_recording(path: Path) -> bool:
    try:
        detect_format(path)
    except IngestError:
        return False
    return True


def _looks_like_recording(path: Path) -> bool:
    """A file named as a recording, or a folder of ROS 2 storage files (ingest then says what
    is wrong with it)."""
    if path.is_dir():
        return any(path.glob("*.db3"))
    return path.is_file() and path.name.lower().endswith(RECORDING_SUFFIXES)


def discover_sources(paths: list[Path], *, notes: list[str] | None = None) -> list[Path]:
    """The recordings named by ``paths``: each recording itself, and for a folder that is not a
    recording, the recordings directly inside it (sorted). Errors name what is wrong. A label
    file inside a folder is left out, with a line in ``notes`` (`label_file_note`)."""
    found: list[Path] = []
    for given in paths:
        path = Path(given)
        if path.is_dir() and _folder_format(path) is None:
            try:
                children = sorted(path.iterdir())
            except OSError as err:
                raise IngestError(f"{path}: cannot read the folder ({err.strerror})") from err
            visible = [c for c in children if not c.name.startswith(".")]
            labels = [c for c in visible if is_label_file(c)]
            if notes is not None:
                notes.extend(label_file_note(c) for c in labels)
            visible = [c for c in visible if c not in labels]
            if not any(c.name.endswith(".db3") for c in visible) or any(
                _is_recording(c) for c in visible
            ):
                inner = [c for c in visible if _is_recording(c) or _looks_like_recording(c)]
            else:  # storage files without their metadata.yaml
                raise IngestError(missing_metadata_yaml(path))
            if not inner:
                also = f" (only {len(labels)} label files of drivelog label)" if labels else ""
                raise IngestError(
                    f"{path}: holds no recording{also}; expected {EXPECTED} (or a folder of them)"
                )
            found.extend(inner)
        else:
            if is_label_file(path):
                raise IngestError(
                    f"{path}: a label file written by `drivelog label --foxglove`, not a "
                    f"recording; ingest the recording its drive log came from"
                )
            detect_format(path)
            found.append(path)
    return found


def not_an_mcap(path: Path) -> str | None:  # noqa: PLR0911 - one return a kind
    """Why ``path`` is no drive log, not even an MCAP file, naming what it is (a bag, an
    empty file, a Git LFS pointer, a folder...) and what reads it; None: it starts as an MCAP.
    For `drivelog info`, `doctor` and every reader of drive logs."""
    ingest = f"not a drive log; `drivelog ingest {path} -o DIR` converts it into drive logs"
    if path.is_dir():
        try:
            fmt = detect_format(path)
        except IngestError:
            if any(path.glob("*.db3")):
                return missing_metadata_yaml(path)
            return f"{path}: a folder, not a drive log file; name the .mcap files in it"
        names = {"rosbag2": "a ROS 2 bag folder", "udacity": "a Udacity simulator log"}
        return f"{path}: {names.get(fmt, f'a {fmt} recording')}, {ingest}"
    if not path.exists():
        return f"{path}: no such drive log file"
    try:
        kind = sniff(path)
    except IngestError as err:
        return str(err)
    named = {
        "rosbag1": f"{path}: a ROS 1 bag, {ingest}",
        "hdf5": f"{path}: an HDF5 recording, {ingest}",
        "empty": f"{path}: the file is empty (0 bytes), not a drive log; copy it again",
    }
    if kind == "mcap":
        return None
    if kind == "unknown":
        with path.open("rb") as handle:
            head = handle.read(8)
        return (
            f"{path}: not a readable MCAP file (its first bytes are {head!r}, not the MCAP "
            "magic); drive logs are the .mcap files that drivelog ingest and simulate write"
        )
    return named.get(kind) or not_a_recording(path, kind)
