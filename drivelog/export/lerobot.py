"""`drivelog export lerobot`: a labelled dataset as a LeRobot dataset (codebase v3.0).

The layout and the schemas are LeRobot's as its source defines them (lerobot 0.4.4,
``lerobot/datasets/utils.py``, ``lerobot_dataset.py``, ``compute_stats.py``)::

    OUT/
      meta/info.json                      codebase_version "v3.0", fps, features, totals, paths
      meta/stats.json                     per feature: min max mean std count q01 q10 q50 q90 q99
      meta/tasks.parquet                  index: the task string; column task_index
      meta/episodes/chunk-000/file-000.parquet
                                          one row per episode: episode_index, tasks, length,
                                          data/chunk_index, data/file_index, dataset_from_index,
                                          dataset_to_index, meta/episodes/..., stats/<key>/<stat>,
                                          and drivelog's course_id, run_id, status
      data/chunk-000/file-000.parquet     one row per frame (the features below); a new file
                                          every ~`data_files_size_in_mb`

Episodes are runs (in course, run order); frames are the run's labelled frames. Features:

- ``observation.images.<camera>``: dtype ``image`` (LeRobot's image storage: the picture
  embedded in the Parquet row as the ``datasets`` Image struct ``{bytes, path}``). The bytes are
  the drive log's own JPEGs, unchanged (LeRobot writes PNGs; both decode with PIL the same way).
- ``action``: float32 ``[steering, throttle]``: the command recorded at the frame, steering as
  ``steering_norm / 100`` (-1 left .. +1 right, Donkey's angle), throttle as recorded.
- ``observation.state``: the same pair one frame earlier (the command in force when the picture
  was taken; the first frame of an episode repeats its own), so a policy is not given its target.
- ``section.index`` (int64), ``section.direction`` (int64: 0 straight, 1 left, 2 right),
  ``section.role`` (int64: 0 body, 1 buffer, 2 end), ``section.in_end`` (bool: role is end).
- ``drive.frame_index``, ``drive.log_time_ns`` (int64): where the frame is in its drive log.
- LeRobot's own ``timestamp`` (``frame_index / fps``), ``frame_index``, ``episode_index``,
  ``index``, ``task_index``; the task of a frame is its section's direction ("go straight",
  "turn left", "turn right").

Video storage is not written: see `IMAGE_STORAGE_REASON`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog import __version__
from drivelog.contracts.dataset import Direction, Role, RunStatus
from drivelog.errors import ExportError
from drivelog.io.atomic import atomic_path
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

    from drivelog.io.dataset import Dataset

CODEBASE_VERSION: Final = "v3.0"
CHUNKS_SIZE: Final = 1000  # LeRobot's DEFAULT_CHUNK_SIZE: files per chunk folder
DATA_FILES_SIZE_IN_MB: Final = 100  # LeRobot's DEFAULT_DATA_FILE_SIZE_IN_MB
VIDEO_FILES_SIZE_IN_MB: Final = 200  # LeRobot's DEFAULT_VIDEO_FILE_SIZE_IN_MB (no video here)
INFO_PATH: Final = "meta/info.json"
STATS_PATH: Final = "meta/stats.json"
TASKS_PATH: Final = "meta/tasks.parquet"
EPISODES_PATH_PATTERN: Final = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DATA_PATH_PATTERN: Final = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH_PATTERN: Final = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
QUANTILES: Final = (0.01, 0.10, 0.50, 0.90, 0.99)  # LeRobot's DEFAULT_QUANTILES
IMAGE_KEY_PREFIX: Final = "observation.images."
DIRECTION_CODES: Final = {str(d): k for k, d in enumerate(Direction)}
ROLE_CODES: Final = {str(r): k for k, r in enumerate(Role)}
TASKS: Final = {
    Direction.STRAIGHT: "go straight",
    Direction.LEFT: "turn left",
    Direction.RIGHT: "turn right",
}
IMAGE_STORAGE_REASON: Final = (
    "images, not videos: LeRobot's mp4s (AV1 or H.264) would re-encode the drive logs' JPEGs "
    "lossily, and an encoder's bytes vary with its build and threads; nor could LeRobotDataset "
    "(lerobot 0.4.4) decode them beside torch 2.13: it pins torchcodec below the builds for "
    "that torch, and torchvision 0.28 has no io.VideoReader for its pyav path. The image dtype "
    "keeps the recorded JPEGs byte for byte; LeRobotDataset decodes them with PIL"
)
RUN_CHOICES: Final = ("ok", "labelled")


@dataclass(frozen=True)
class LeRobotExportConfig:
    """What `export_lerobot` writes; stored in ``meta/info.json`` under ``drivelog``.

    ``runs``: "ok" (the runs pairing uses) or "labelled" (also the inconsistent ones).
    ``robot_type``: LeRobot's ``robot_type`` field. ``data_files_size_in_mb``: a data file is
    closed before an episode would take it past this size (an episode never spans two files).
    """

    runs: str = "ok"
    robot_type: str = "donkeycar"
    data_files_size_in_mb: float = DATA_FILES_SIZE_IN_MB

    def __post_init__(self) -> None:
        if self.runs not in RUN_CHOICES:
            raise ExportError(f"--runs {self.runs!r}: choose one of {', '.join(RUN_CHOICES)}")
        if not self.data_files_size_in_mb > 0:
            raise ExportError(
                f"data_files_size_in_mb {self.data_files_size_in_mb}: give a size above 0"
            )


@dataclass(frozen=True)
class LeRobotExportResult:
    out_dir: Path
    episodes: int
    frames: int
    data_files: int
    cameras: tuple[str, ...]


@dataclass
class _Episode:
    index: int
    course_id: str
    run_id: str
    status: str
    drive: Path
    fps: float
    cameras: str  # comma-separated, channel order
    sha256: str
    frames: pd.DataFrame  # the run's rows of the frame table, by frame_index
    from_index: int = 0


def _features(cameras: tuple[str, ...], height: int, width: int) -> dict[str, dict[str, Any]]:
    """LeRobot's ``info["features"]``, in the data files' column order."""
    image = {
        "dtype": "image",
        "shape": [height, width, 3],
        "names": ["height", "width", "channels"],
    }
    scalar: dict[str, Any] = {"shape": [1], "names": None}
    pair = {"dtype": "float32", "shape": [2], "names": ["steering", "throttle"]}
    return {
        **{f"{IMAGE_KEY_PREFIX}{c}": dict(image) for c in cameras},
        "observation.state": dict(pair),
        "action": dict(pair),
        "section.index": {"dtype": "int64", **scalar},
        "section.direction": {"dtype": "int64", **scalar},
        "section.role": {"dtype": "int64", **scalar},
        "section.in_end": {"dtype": "bool", **scalar},
        "drive.frame_index": {"dtype": "int64", **scalar},
        "drive.log_time_ns": {"dtype": "int64", **scalar},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _arrow_schema(features: dict[str, dict[str, Any]]) -> pa.Schema:
    """The schema `datasets` gives these features (``get_hf_features_from_features``), with the
    ``huggingface`` metadata it writes, so the files read as if LeRobot had written them."""
    import pyarrow as pa

    fields: list[pa.Field] = []
    hf: dict[str, dict[str, Any]] = {}
    for key, ft in features.items():
        if ft["dtype"] == "image":
            kind: pa.DataType = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
            hf[key] = {"_type": "Image"}
        elif ft["shape"] == [1]:
            kind = pa.from_numpy_dtype(np.dtype(ft["dtype"]))
            hf[key] = {"dtype": ft["dtype"], "_type": "Value"}
        else:
            kind = pa.list_(pa.from_numpy_dtype(np.dtype(ft["dtype"])), ft["shape"][0])
            value = {"dtype": ft["dtype"], "_type": "Value"}
            hf[key] = {"feature": value, "length": ft["shape"][0], "_type": "List"}
        fields.append(pa.field(key, kind))
    return pa.schema(fields, metadata={"huggingface": json.dumps({"info": {"features": hf}})})


def _stats(values: np.ndarray) -> dict[str, Any]:
    """LeRobot's per-feature statistics over axis 0 (exact quantiles, where LeRobot's running
    histogram approximates them)."""
    data = values.astype(np.float64)
    stats: dict[str, Any] = {
        "min": data.min(axis=0),
        "max": data.max(axis=0),
        "mean": data.mean(axis=0),
        "std": data.std(axis=0),
        "count": np.array([len(data)]),
    }
    for q, value in zip(QUANTILES, np.quantile(data, QUANTILES, axis=0), strict=True):
        stats[f"q{round(q * 100):02d}"] = value
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


def _aggregate(stats_list: list[dict[str, Any]]) -> dict[str, Any]:
    """LeRobot's ``aggregate_feature_stats``: episodes' statistics into the dataset's (mean
    weighted by count, pooled variance, min of mins, max of maxes, count-weighted quantiles);
    the pictures' statistics, whose samples are not all kept."""
    counts = np.array([s["count"][0] for s in stats_list], np.float64)
    total = counts.sum()
    arrays = {k: np.array([s[k] for s in stats_list], np.float64) for k in stats_list[0]}
    weights = counts.reshape(-1, *([1] * (arrays["mean"].ndim - 1)))
    mean = (arrays["mean"] * weights).sum(axis=0) / total
    variance = ((arrays["std"] ** 2 + (arrays["mean"] - mean) ** 2) * weights).sum(axis=0) / total
    out: dict[str, Any] = {
        "min": arrays["min"].min(axis=0),
        "max": arrays["max"].max(axis=0),
        "mean": mean,
        "std": np.sqrt(variance),
        "count": np.array([int(total)]),
    }
    for q in QUANTILES:
        key = f"q{round(q * 100):02d}"
        out[key] = (arrays[key] * weights).sum(axis=0) / total
    return {k: np.asarray(v).tolist() for k, v in out.items()}


def _sample_indices(n: int) -> list[int]:
    """LeRobot's ``sample_indices``: which of an episode's ``n`` pictures its image stats read."""
    count = max(min(100, n), min(int(n**0.75), 10_000))
    return [int(i) for i in np.round(np.linspace(0, n - 1, count)).astype(int)]


def _image_stats(pictures: np.ndarray, count: int) -> dict[str, Any]:
    """Per-channel statistics of uint8 ``[N, H, W, 3]`` pictures in 0..1, shape ``(3, 1, 1)``
    as LeRobot's ``compute_episode_stats`` gives; ``count`` is the episode's frames."""
    step = 1
    height, width = pictures.shape[1:3]
    if max(height, width) >= 300:  # LeRobot's auto_downsample_height_width
        step = int(max(height, width) / 150)
    pixels = pictures[:, ::step, ::step].reshape(-1, 3).astype(np.float64) / 255.0
    stats = _stats(pixels)
    stats = {k: [[[c]] for c in v] for k, v in stats.items() if k != "count"}
    stats["count"] = [count]
    return stats


def _decode(data: bytes, path: Path, index: int, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    picture = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if picture is None:
        raise ExportError(
            f"{path}: frame {index} has an undecodable image; re-ingest the recording"
        )
    if picture.shape[:2] != shape:
        raise ExportError(
            f"{path}: frame {index} is {picture.shape[1]}x{picture.shape[0]}, the drive log says "
            f"{shape[1]}x{shape[0]}; re-ingest the recording"
        )
    return np.ascontiguousarray(picture[:, :, ::-1])


def _episodes(dataset: Dataset, config: LeRobotExportConfig) -> list[_Episode]:
    keep = {str(RunStatus.OK)}
    if config.runs == "labelled":
        keep.add(str(RunStatus.INCONSISTENT))
    drives = dataset.drives[dataset.drives.status.isin(sorted(keep))]
    drives = drives.sort_values(["course_id", "run_id"], kind="stable")
    frames = dataset.frames
    out: list[_Episode] = []
    for row in drives.itertuples(index=False):
        rows = frames[(frames.course_id == row.course_id) & (frames.run_id == row.run_id)]
        rows = rows.sort_values("frame_index", kind="stable").reset_index(drop=True)
        if rows.empty:
            continue
        out.append(
            _Episode(
                index=len(out),
                course_id=str(row.course_id),
                run_id=str(row.run_id),
                status=str(row.status),
                drive=dataset.drive_path(str(row.course_id), str(row.run_id)),
                fps=float(row.fps),  # type: ignore[arg-type] # a float64 column
                cameras=str(row.cameras),
                sha256=str(row.sha256),
                frames=rows,
            )
        )
    if not out:
        which = "ok" if config.runs == "ok" else "ok or inconsistent"
        raise ExportError(
            f"{dataset.root}: no {which} run with labelled frames to export; see "
            f"`drivelog review {dataset.root}`"
            + (" or export the inconsistent runs too with --runs labelled" if which == "ok" else "")
        )
    return out


def _fps(dataset: Dataset, episodes: list[_Episode]) -> int:
    rates = {round(e.fps) for e in episodes}
    if len(rates) != 1 or min(rates) <= 0:
        raise ExportError(
            f"{dataset.root}: the runs have frame rates {sorted(rates)} fps; a LeRobot dataset "
            "has one: export the courses of each rate from their own dataset"
        )
    return rates.pop()


def _cameras(dataset: Dataset, episodes: list[_Episode]) -> tuple[str, ...]:
    found = {e.cameras for e in episodes}
    if len(found) != 1:
        raise ExportError(
            f"{dataset.root}: the runs have different cameras ({' | '.join(sorted(found))}); a "
            "LeRobot dataset has one set: export the runs of each set from their own dataset"
        )
    cameras = tuple(c for c in found.pop().split(",") if c)
    if not cameras:
        raise ExportError(f"{dataset.root}: the runs name no camera; re-ingest the recordings")
    return cameras


class _Episodes:
    """The columns of ``meta/episodes``: one value per episode."""

    def __init__(self) -> None:
        self.columns: dict[str, list[Any]] = {}

    def add(self, row: dict[str, Any]) -> None:
        for key, value in row.items():
            self.columns.setdefault(key, []).append(value)


def _episode_columns(episode: _Episode, fps: int) -> tuple[dict[str, np.ndarray], list[str]]:
    """The non-image columns of an episode's rows (but ``task_index``) and each row's task."""
    rows = episode.frames
    n = len(rows)
    steering = (rows.steering_norm.to_numpy(np.float64) / 100.0).astype(np.float32)
    throttle = rows.throttle.to_numpy(np.float32)
    action = np.stack([steering, throttle], axis=1)
    state = np.concatenate([action[:1], action[:-1]])
    role = rows.role.map(ROLE_CODES).to_numpy(np.int64)
    labels = [str(v) for v in rows.label]
    columns = {
        "observation.state": state,
        "action": action,
        "section.index": rows.section_index.to_numpy(np.int64),
        "section.direction": np.array([DIRECTION_CODES[v] for v in labels], np.int64),
        "section.role": role,
        "section.in_end": role == ROLE_CODES[str(Role.END)],
        "drive.frame_index": rows.frame_index.to_numpy(np.int64),
        "drive.log_time_ns": rows.log_time_ns.to_numpy(np.int64),
        "timestamp": (np.arange(n, dtype=np.float64) / fps).astype(np.float32),
        "frame_index": np.arange(n, dtype=np.int64),
        "episode_index": np.full(n, episode.index, np.int64),
        "index": np.arange(episode.from_index, episode.from_index + n, dtype=np.int64),
    }
    return columns, [TASKS[Direction(v)] for v in labels]


def _read_pictures(episode: _Episode, n_cameras: int, on_frame: Any) -> list[list[bytes]]:
    """Each camera's encoded pictures of the episode's frames, in frame order."""
    from drivelog.io.drive_log import DriveLogReader

    wanted = episode.frames.frame_index.to_numpy(np.int64)
    pictures: list[list[bytes]] = [[] for _ in range(n_cameras)]
    position = 0
    with DriveLogReader(episode.drive) as reader:
        if len(reader.meta.cameras) != n_cameras:
            raise ExportError(
                f"{episode.drive}: has {len(reader.meta.cameras)} cameras, the dataset says "
                f"{n_cameras}; re-label the drive logs with `drivelog label`"
            )
        for frame in reader.iter_frames(int(wanted[0]), int(wanted[-1]) + 1):
            if position < len(wanted) and frame.index == wanted[position]:
                for k, data in enumerate(frame.images):
                    pictures[k].append(bytes(data))
                position += 1
                on_frame()
    if position != len(wanted):
        raise ExportError(
            f"{episode.drive}: {len(wanted) - position} labelled frames are missing from the "
            "drive log; re-label it with `drivelog label`"
        )
    return pictures


def _image_size(episode: _Episode) -> tuple[int, int]:
    """(height, width) of the episode's pictures: the drive log's, else its first picture's."""
    from drivelog.io.drive_log import DriveLogReader

    with DriveLogReader(episode.drive) as reader:
        if reader.meta.image_width and reader.meta.image_height:
            return int(reader.meta.image_height), int(reader.meta.image_width)
        first = int(episode.frames.frame_index.iloc[0])
        for frame in reader.iter_frames(first, first + 1):
            import cv2

            picture = cv2.imdecode(np.frombuffer(frame.images[0], np.uint8), cv2.IMREAD_COLOR)
            if picture is not None:
                return int(picture.shape[0]), int(picture.shape[1])
    raise ExportError(f"{episode.drive}: cannot read a picture of it; re-ingest the recording")


def export_lerobot(
    dataset_dir: Path,
    out_dir: Path,
    *,
    config: LeRobotExportConfig | None = None,
    overwrite: bool = False,
    progress: Progress = NULL_PROGRESS,
) -> LeRobotExportResult:
    """Write the labelled dataset ``dataset_dir`` as a LeRobot v3.0 dataset at ``out_dir``.

    ``out_dir`` appears only when complete (written beside it under a temporary name); an
    existing one is refused unless ``overwrite``. Same dataset and config -> same bytes.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from drivelog.io.dataset import read_dataset

    config = config or LeRobotExportConfig()
    dataset_dir, out_dir = Path(dataset_dir), Path(out_dir)
    if out_dir.exists() and not overwrite:
        raise ExportError(
            f"{out_dir}: already exists; choose another -o folder or pass --overwrite to replace it"
        )
    if out_dir.exists() and not _replaceable(out_dir):
        raise ExportError(
            f"{out_dir}: exists and is no LeRobot dataset (no {INFO_PATH} with a "
            "codebase_version); --overwrite replaces only an earlier export: choose another -o"
        )
    if out_dir.resolve() == dataset_dir.resolve():
        raise ExportError(f"{out_dir}: is the dataset itself; choose another -o folder")
    dataset = read_dataset(dataset_dir)
    episodes = _episodes(dataset, config)
    fps = _fps(dataset, episodes)
    cameras = _cameras(dataset, episodes)
    height, width = _image_size(episodes[0])
    features = _features(cameras, height, width)
    schema = _arrow_schema(features)
    image_keys = [f"{IMAGE_KEY_PREFIX}{c}" for c in cameras]
    numeric_keys = [k for k in features if k not in image_keys]
    total = sum(len(e.frames) for e in episodes)

    labels = {str(v) for e in episodes for v in e.frames.label.unique()}
    unknown = labels - set(DIRECTION_CODES)
    if unknown:
        raise ExportError(
            f"{dataset_dir}: frame labels {sorted(unknown)} are no direction; re-label the drive "
            "logs with `drivelog label`"
        )
    # the tasks that occur, in direction order (straight, left, right): stable indexes
    task_index = {name: k for k, name in enumerate(n for d, n in TASKS.items() if d in labels)}
    meta_episodes = _Episodes()
    all_numeric: dict[str, list[np.ndarray]] = {k: [] for k in numeric_keys}
    episode_image_stats: dict[str, list[dict[str, Any]]] = {k: [] for k in image_keys}
    limit = config.data_files_size_in_mb * 1024 * 1024
    file_index = chunk_index = 0
    data_files = 0
    pending: list[pa.Table] = []
    pending_bytes = 0

    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)

        def flush() -> None:
            nonlocal pending, pending_bytes, data_files
            path = tmp / DATA_PATH_PATTERN.format(chunk_index=chunk_index, file_index=file_index)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.concat_tables(pending), path, compression="snappy")
            pending, pending_bytes = [], 0
            data_files += 1

        with progress.task("export lerobot: frames", total=total) as bar:
            from_index = 0
            for episode in episodes:
                episode.from_index = from_index
                n = len(episode.frames)

                def advance() -> None:
                    bar.advance(1)

                pictures = _read_pictures(episode, len(cameras), advance)
                size = sum(len(p) for camera in pictures for p in camera)
                if pending and pending_bytes + size > limit:
                    flush()
                    file_index += 1
                    if file_index == CHUNKS_SIZE:
                        chunk_index, file_index = chunk_index + 1, 0
                columns, names = _episode_columns(episode, fps)
                columns["task_index"] = np.array([task_index[t] for t in names], np.int64)
                arrays: dict[str, pa.Array] = {}
                for key, camera in zip(image_keys, pictures, strict=True):
                    arrays[key] = pa.array(
                        [{"bytes": p, "path": None} for p in camera], type=schema.field(key).type
                    )
                for key in numeric_keys:
                    values = columns[key]
                    kind = schema.field(key).type
                    if values.ndim == 2:
                        arrays[key] = pa.FixedSizeListArray.from_arrays(
                            pa.array(values.reshape(-1)), values.shape[1]
                        )
                    else:
                        arrays[key] = pa.array(values, type=kind)
                pending.append(pa.Table.from_pydict(arrays, schema=schema))
                pending_bytes += size

                stats: dict[str, Any] = {}
                for key, camera in zip(image_keys, pictures, strict=True):
                    sample = np.stack(
                        [
                            _decode(camera[i], episode.drive, i, (height, width))
                            for i in _sample_indices(n)
                        ]
                    )
                    stats[key] = _image_stats(sample, n)
                    episode_image_stats[key].append(stats[key])
                for key in numeric_keys:
                    stats[key] = _stats(columns[key].reshape(n, -1))
                    all_numeric[key].append(columns[key].reshape(n, -1))
                row: dict[str, Any] = {
                    "episode_index": episode.index,
                    "tasks": list(dict.fromkeys(names)),
                    "length": n,
                    "data/chunk_index": chunk_index,
                    "data/file_index": file_index,
                    "dataset_from_index": from_index,
                    "dataset_to_index": from_index + n,
                    "meta/episodes/chunk_index": 0,
                    "meta/episodes/file_index": 0,
                    "course_id": episode.course_id,
                    "run_id": episode.run_id,
                    "status": episode.status,
                }
                for key, feature_stats in stats.items():
                    for stat, value in feature_stats.items():
                        row[f"stats/{key}/{stat}"] = value
                meta_episodes.add(row)
                from_index += n
        flush()

        episodes_path = tmp / EPISODES_PATH_PATTERN.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True)
        pq.write_table(
            pa.Table.from_pydict(meta_episodes.columns), episodes_path, compression="snappy"
        )
        _write_tasks(tmp / TASKS_PATH, task_index)
        stats_all: dict[str, Any] = {}
        for key in image_keys:
            stats_all[key] = _aggregate(episode_image_stats[key])
        for key in numeric_keys:
            stats_all[key] = _stats(np.concatenate(all_numeric[key]))
        _write_json(tmp / STATS_PATH, stats_all)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": config.robot_type,
            "total_episodes": len(episodes),
            "total_frames": total,
            "total_tasks": len(task_index),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": config.data_files_size_in_mb,
            "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
            "fps": fps,
            "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH_PATTERN,
            "video_path": None,
            "features": features,
            "drivelog": {
                "created_by": "drivelog export lerobot",
                "drivelog_version": __version__,
                "config": asdict(config),
                "source": {
                    "format": dataset.info.get("format"),
                    "format_version": dataset.info.get("format_version"),
                    "drives": [
                        {"course_id": e.course_id, "run_id": e.run_id, "sha256": e.sha256}
                        for e in episodes
                    ],
                },
                "codes": {"section.direction": DIRECTION_CODES, "section.role": ROLE_CODES},
                "storage": IMAGE_STORAGE_REASON,
            },
        }
        _write_json(tmp / INFO_PATH, info)
    return LeRobotExportResult(
        out_dir=out_dir,
        episodes=len(episodes),
        frames=total,
        data_files=data_files,
        cameras=cameras,
    )


def _replaceable(path: Path) -> bool:
    """Whether --overwrite may replace ``path``: an empty folder or an earlier export."""
    if path.is_dir() and not any(path.iterdir()):
        return True
    try:
        info = json.loads((path / INFO_PATH).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(info, dict) and "codebase_version" in info


def _write_tasks(path: Path, task_index: dict[str, int]) -> None:
    """``meta/tasks.parquet`` as LeRobot's ``write_tasks`` writes it: a pandas frame indexed by
    the task string with one column ``task_index``."""
    import pandas as pd

    frame = pd.DataFrame({"task_index": list(task_index.values())}, index=list(task_index))
    frame.to_parquet(path)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """JSON as LeRobot writes it (indent 4), keys in the order given (the features' order is
    the data files' column order)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=4, ensure_ascii=False) + "\n")


__all__ = [
    "CODEBASE_VERSION",
    "LeRobotExportConfig",
    "LeRobotExportResult",
    "export_lerobot",
]
