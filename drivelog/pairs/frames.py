"""Frames at model size (docs/spec.md §4) and the frame shards that hold them.

The work is planned up front, so shard names and contents never depend on which engine or worker
runs them. A *unit* is one frame range of one drive log (at most one shard's worth of frames): it is
decoded once, at model size (1/8 DCT decode where the source is 672x376), and written as one shard
per course variant (the course itself, ``+mirror``, ``+crop``, ...). Every shard is written under a
temporary name and renamed; its Parquet key-value metadata says exactly what it holds, so a rerun
keeps a shard whose metadata, row count and page checksums check out, and remakes the others.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog.contracts.shards import (
    FRAME_SHARD_COLUMNS,
    FRAMES_FORMAT,
    PARQUET_META_KEY,
    SHARD_PATH_PATTERN,
    SHARDS_FORMAT_VERSION,
    SHARDS_PER_CHUNK,
    Augmentation,
    augmented_course_id,
)
from drivelog.contracts.tables import arrow_schema
from drivelog.errors import DriveLogFileError, PairsError
from drivelog.io.atomic import atomic_path, sha256_file
from drivelog.pairs.augment import PixelTransform, apply_transform, pixel_transform

if TYPE_CHECKING:
    from collections.abc import Sequence

    import pyarrow as pa

    from drivelog.pairs.config import PairsConfig

FRAME_ROW_GROUP_ROWS: Final = 256  # ~6 MB of pixels: a contact sheet reads one, not a file


def shard_path(number: int) -> str:
    """The path, relative to its folder, of the ``number``-th shard (chunked folders)."""
    return SHARD_PATH_PATTERN.format(
        chunk=number // SHARDS_PER_CHUNK, file=number % SHARDS_PER_CHUNK
    )


@dataclass(frozen=True, slots=True)
class FrameShardSpec:
    """One planned frame shard: frames ``[start_frame, stop_frame)`` of one run of one course."""

    path: str  # relative to DATASET/frames
    course_id: str
    run_id: str
    source_course_id: str
    augmentation: Augmentation
    start_frame: int
    stop_frame: int
    transform: PixelTransform

    @property
    def rows(self) -> int:
        return self.stop_frame - self.start_frame


@dataclass(frozen=True, slots=True)
class FrameUnit:
    """One piece of work: decode a frame range once, write every variant's shard of it."""

    frames_dir: str
    drive_path: str
    drive_sha256: str
    source_course_id: str
    run_id: str
    start_frame: int
    stop_frame: int
    channels: int
    height: int
    width: int
    zstd_level: int
    frame_config_json: str
    shards: tuple[FrameShardSpec, ...]


@dataclass(frozen=True, slots=True)
class ShardRecord:
    """A shard as written (or found complete and kept)."""

    path: str
    rows: int
    bytes: int
    sha256: str
    reused: bool


@dataclass(frozen=True, slots=True)
class FrameRun:
    """One run of one course (augmented ones included) in the frame shards."""

    course_id: str
    run_id: str
    source_course_id: str
    augmentation: Augmentation
    n_frames: int
    transform: PixelTransform


def plan_frames(
    runs: Sequence[tuple[str, str, Path, str, int]],
    *,
    frames_dir: Path,
    channels: int,
    config: PairsConfig,
    variants: Sequence[Augmentation],
) -> tuple[list[FrameUnit], list[FrameRun]]:
    """Units and runs for ``runs`` = (source course, run, drive path, drive sha256, n_frames).

    Shards are numbered in (source course, run, frame range, variant) order; each holds at most
    ``frame_shard_bytes`` of pixels (at least one frame).
    """
    frame_bytes = channels * config.height * config.width
    rows_per_shard = max(1, config.frame_shard_bytes // frame_bytes)
    frame_config_json = json.dumps(config.frame_config(), sort_keys=True)
    units: list[FrameUnit] = []
    frame_runs: list[FrameRun] = []
    number = 0
    for source, run_id, path, sha256, n_frames in sorted(runs):
        transforms = {v: pixel_transform(config, source, run_id, v) for v in variants}
        frame_runs.extend(
            FrameRun(augmented_course_id(source, v), run_id, source, v, n_frames, transforms[v])
            for v in variants
        )
        for begin in range(0, n_frames, rows_per_shard):
            end = min(begin + rows_per_shard, n_frames)
            specs = []
            for variant in variants:
                specs.append(
                    FrameShardSpec(
                        path=shard_path(number),
                        course_id=augmented_course_id(source, variant),
                        run_id=run_id,
                        source_course_id=source,
                        augmentation=variant,
                        start_frame=begin,
                        stop_frame=end,
                        transform=transforms[variant],
                    )
                )
                number += 1
            units.append(
                FrameUnit(
                    frames_dir=str(frames_dir),
                    drive_path=str(path),
                    drive_sha256=sha256,
                    source_course_id=source,
                    run_id=run_id,
                    start_frame=begin,
                    stop_frame=end,
                    channels=channels,
                    height=config.height,
                    width=config.width,
                    zstd_level=config.frame_zstd_level,
                    frame_config_json=frame_config_json,
                    shards=tuple(specs),
                )
            )
    return units, frame_runs


def shard_metadata(unit: FrameUnit, spec: FrameShardSpec) -> str:
    """The JSON stored under the ``drivelog`` key of a frame shard (byte-stable)."""
    data: dict[str, Any] = {
        "format": FRAMES_FORMAT,
        "format_version": SHARDS_FORMAT_VERSION,
        "frame_config": json.loads(unit.frame_config_json),
        "shard": {
            "course_id": spec.course_id,
            "run_id": spec.run_id,
            "source_course_id": spec.source_course_id,
            "source_sha256": unit.drive_sha256,
            "augmentation": spec.augmentation.value,
            "start_frame": spec.start_frame,
            "stop_frame": spec.stop_frame,
            "transform": spec.transform.to_dict(),
        },
    }
    return json.dumps(data, sort_keys=True)


def frame_table(spec: FrameShardSpec, pixels: np.ndarray, metadata: str) -> pa.Table:
    """The Arrow table of one frame shard; pixels go in without a copy per row."""
    import pyarrow as pa

    n = pixels.shape[0]
    frame_bytes = int(np.prod(pixels.shape[1:]))
    data = np.ascontiguousarray(pixels).reshape(-1)
    offsets = np.arange(0, (n + 1) * frame_bytes, frame_bytes, dtype=np.int32)
    pixel_array = pa.Array.from_buffers(
        pa.binary(), n, [None, pa.py_buffer(offsets), pa.py_buffer(data)]
    )
    schema = arrow_schema(FRAME_SHARD_COLUMNS, {PARQUET_META_KEY: metadata})

    def repeated(value: str) -> pa.Array:
        return pa.DictionaryArray.from_arrays(
            pa.array(np.zeros(n, dtype=np.int32)), pa.array([value])
        ).cast(pa.string())

    columns = [
        repeated(spec.course_id),
        repeated(spec.run_id),
        pa.array(np.arange(spec.start_frame, spec.stop_frame, dtype=np.int32)),
        repeated(spec.augmentation.value),
        pixel_array,
    ]
    return pa.Table.from_arrays(columns, schema=schema)


def write_frame_shard(path: Path, table: pa.Table, zstd_level: int) -> None:
    """Write one shard atomically: low zstd (or none), small row groups, page checksums."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(
            table,
            tmp,
            compression="zstd" if zstd_level != 0 else "none",
            compression_level=zstd_level if zstd_level != 0 else None,
            row_group_size=FRAME_ROW_GROUP_ROWS,
            use_dictionary=["course_id", "run_id", "augmentation"],
            write_statistics=["frame_index"],
            write_page_checksum=True,
        )


def shard_is_complete(path: Path, metadata: str, rows: int) -> bool:
    """A shard at ``path`` holds exactly what ``metadata`` says, all ``rows``, checksums intact."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not path.is_file():
        return False
    try:
        handle = pq.ParquetFile(path, page_checksum_verification=True)
        stored = (handle.metadata.metadata or {}).get(PARQUET_META_KEY.encode())
        if stored != metadata.encode() or handle.metadata.num_rows != rows:
            return False
        for group in range(handle.num_row_groups):
            handle.read_row_group(group)
    except (OSError, ValueError, pa.ArrowException):
        return False
    return True


def _record(root: Path, spec: FrameShardSpec, *, reused: bool) -> ShardRecord:
    path = root / spec.path
    return ShardRecord(spec.path, spec.rows, path.stat().st_size, sha256_file(path), reused)


def _decode_flag(source: tuple[int, int] | None, height: int, width: int) -> int | None:
    """OpenCV's reduced-decode flag when the source is 2, 4 or 8 x the model size, else None."""
    import cv2

    if source is None:
        return None
    for factor in (2, 4, 8):
        if source == (width * factor, height * factor):
            flag: int = getattr(cv2, f"IMREAD_REDUCED_COLOR_{factor}")
            return flag
    return None


def read_unit_frames(unit: FrameUnit) -> np.ndarray:
    """The unit's frames at model size, ``[N, C, H, W]`` uint8 RGB, camera-major (docs/spec.md §4).

    One pass over the image topics, frames picked by their MCAP sequence number (= frame index);
    the control topic is read only when the unit is a part of its run (to seek by time). Where the
    source is 2, 4 or 8 times the model size, JPEGs decode straight to it in the DCT; other sizes
    decode fully and resize with INTER_AREA.
    """
    import cv2
    from mcap.exceptions import McapError

    from drivelog.contracts.drive_log import image_topic
    from drivelog.io.drive_log import DriveLogReader
    from drivelog.io.protobuf_wire import WireFormatError, read_compressed_image

    path = Path(unit.drive_path)
    start, stop = unit.start_frame, unit.stop_frame
    height, width = unit.height, unit.width
    try:
        reader = DriveLogReader(path)
    except DriveLogFileError as err:
        raise PairsError(f"{err}; cannot preprocess its frames") from err
    with reader:
        meta = reader.meta
        start_time: int | None = None
        end_time: int | None = None
        cameras = {image_topic(c): k for k, c in enumerate(meta.cameras)}
        if 3 * len(cameras) != unit.channels:
            raise PairsError(
                f"{path}: has {len(cameras)} camera(s), the dataset's drive table says "
                f"{unit.channels // 3}; re-run `drivelog label` on this drive log"
            )
        source = (meta.image_width, meta.image_height) if meta.image_width else None
        flag = _decode_flag(source, height, width)
        out = np.empty((stop - start, unit.channels, height, width), dtype=np.uint8)
        seen = np.zeros((stop - start, len(cameras)), dtype=bool)
        try:
            if start > 0 or stop < reader.topic_counts().get(image_topic(meta.cameras[0]), 0):
                times = reader.controls().log_time_ns
                period = round(1e9 / meta.fps) if meta.fps > 0 else 0
                start_time = max(int(times[start]) - period, 0)
                if stop < len(times):
                    end_time = int(times[stop]) + period
            # views: each JPEG is decoded straight from its chunk, without a protobuf copy
            messages = reader.messages(
                list(cameras), start_ns=start_time, stop_ns=end_time, views=True
            )
            for channel, message in messages:
                row = int(message.sequence) - start
                if not 0 <= row < stop - start:
                    continue
                k = cameras[channel.topic]
                data = np.frombuffer(read_compressed_image(message.data).data, np.uint8)
                image = cv2.imdecode(data, flag if flag is not None else cv2.IMREAD_COLOR)
                if image is not None and image.shape[:2] != (height, width):
                    full = cv2.imdecode(data, cv2.IMREAD_COLOR)
                    image = (
                        None
                        if full is None
                        else cv2.resize(full, (width, height), interpolation=cv2.INTER_AREA)
                    )
                if image is None:
                    raise PairsError(
                        f"{path}: frame {row + start} of camera {meta.cameras[k]!r} is not a "
                        "decodable image; re-ingest the recording (ingest skips corrupt frames)"
                    )
                out[row, 3 * k : 3 * k + 3] = image[:, :, ::-1].transpose(2, 0, 1)
                seen[row, k] = True
        except (
            DriveLogFileError,
            McapError,
            WireFormatError,
            OSError,
            ValueError,
            EOFError,
        ) as err:
            raise PairsError(
                f"{path}: unreadable while preprocessing frames {start}..{stop} ({err}); check it "
                f"with `drivelog doctor {path}`; cannot preprocess its frames"
            ) from err
    if not seen.all():
        row = int(np.flatnonzero(~seen.all(axis=1))[0])
        raise PairsError(
            f"{path}: frame {row + start} is incomplete (a camera image is missing) or the "
            f"drive has fewer frames than the dataset's drive table says ({stop}); check it "
            f"with `drivelog doctor {path}`"
        )
    return out


def process_frame_unit(unit: FrameUnit) -> list[ShardRecord]:
    """Make the unit's shards that are missing or stale; keep the ones that check out.

    Runs in a worker process or a Ray task: a module-level function of picklable arguments.
    """
    root = Path(unit.frames_dir)
    todo = [
        spec
        for spec in unit.shards
        if not shard_is_complete(root / spec.path, shard_metadata(unit, spec), spec.rows)
    ]
    if todo:
        base = read_unit_frames(unit)
        for spec in todo:
            pixels = base if spec.transform.is_identity else apply_transform(base, spec.transform)
            table = frame_table(spec, pixels, shard_metadata(unit, spec))
            write_frame_shard(root / spec.path, table, unit.zstd_level)
            del table, pixels
    done = {spec.path for spec in todo}
    return [_record(root, spec, reused=spec.path not in done) for spec in unit.shards]
