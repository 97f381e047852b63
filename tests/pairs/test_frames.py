"""Frames at model size (docs/spec.md §4): the 1/8 DCT decode, INTER_AREA otherwise, mono,
--size."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from drivelog.contracts.shards import FRAMES_DIR, MANIFEST_NAME
from drivelog.errors import PairsError
from drivelog.io.drive_log import DriveLogReader
from drivelog.io.shards import PairReader, read_frames_manifest
from drivelog.pairs import PairsConfig, build_pairs
from drivelog.pairs.augment import mirror_frames
from tests.pairs.conftest import CourseSpec, build_dataset


def _decode(path: Path, flag: int, size: tuple[int, int] | None = None) -> np.ndarray:
    """The frames of a drive log decoded by bare OpenCV: [N, C, H, W] RGB, camera-major."""
    frames = []
    with DriveLogReader(path) as reader:
        for frame in reader.iter_frames():
            eyes = []
            for data in frame.images:
                image = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
                if size is not None:
                    image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
                eyes.append(image[:, :, ::-1].transpose(2, 0, 1))
            frames.append(np.concatenate(eyes))
    return np.stack(frames)


@pytest.fixture(scope="module")
def wide_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One stereo course at the camera's 672x376, two short runs."""
    spec = CourseSpec("wide", [("straight", 26)], runs=2, width=672, height=376)
    return build_dataset(tmp_path_factory.mktemp("wide") / "dataset", [spec])


def test_672x376_decodes_straight_to_1_8_in_the_dct(wide_dataset: Path, tmp_path: Path) -> None:
    build_pairs(wide_dataset, PairsConfig())
    reader = PairReader(wide_dataset, cache_dir=tmp_path / "cache")
    assert (reader.channels, reader.height, reader.width) == (6, 47, 84)
    expected = _decode(wide_dataset / "drives/wide-run1.mcap", cv2.IMREAD_REDUCED_COLOR_8)
    assert np.array_equal(reader.run_frames("wide", "run1"), expected)
    mirrored = reader.run_frames("wide+mirror", "run1")
    assert np.array_equal(mirrored, mirror_frames(expected))
    # the reduced decode is close to (not equal to) a full decode + INTER_AREA
    full = _decode(wide_dataset / "drives/wide-run1.mcap", cv2.IMREAD_COLOR, (84, 47))
    difference = np.abs(full.astype(int) - expected.astype(int)).mean()
    assert 0 < difference < 3


def test_size_94x168_decodes_at_1_4(wide_dataset: Path, tmp_path: Path) -> None:
    build_pairs(wide_dataset, PairsConfig(height=94, width=168, augment=()))
    reader = PairReader(wide_dataset, cache_dir=tmp_path / "cache")
    assert (reader.height, reader.width) == (94, 168)
    expected = _decode(wide_dataset / "drives/wide-run0.mcap", cv2.IMREAD_REDUCED_COLOR_4)
    assert np.array_equal(reader.run_frames("wide", "run0"), expected)
    batch = next(reader.batches(seed=0))
    assert batch.frames.shape[1:] == (6, 94, 168)


def test_other_sizes_resize_with_inter_area(tmp_path: Path) -> None:
    spec = CourseSpec("odd", [("straight", 26)], runs=2, width=160, height=90)
    root = build_dataset(tmp_path / "dataset", [spec])
    build_pairs(root, PairsConfig(augment=()))
    expected = _decode(root / "drives/odd-run0.mcap", cv2.IMREAD_COLOR, (84, 47))
    assert np.array_equal(PairReader(root).run_frames("odd", "run0"), expected)


def test_mono_frames_have_3_channels(tmp_path: Path) -> None:
    spec = CourseSpec("mono", [("straight", 26)], runs=2, cameras=("center",))
    root = build_dataset(tmp_path / "dataset", [spec])
    result = build_pairs(root, PairsConfig())
    assert result.pairs == 2 * (6 * 2) ** 2  # course + mirror, no room for negatives
    reader = PairReader(root)
    assert reader.channels == 3
    original = reader.run_frames("mono", "run0")
    assert original.shape == (26, 3, 47, 84)
    assert np.array_equal(reader.run_frames("mono+mirror", "run0"), original[:, :, :, ::-1])


def test_stereo_and_mono_runs_are_not_mixed(tmp_path: Path) -> None:
    root = build_dataset(
        tmp_path / "dataset",
        [
            CourseSpec("a", [("straight", 26)], runs=1),
            CourseSpec("b", [("straight", 26)], runs=1, cameras=("center",)),
        ],
    )
    with pytest.raises(PairsError, match="the ok runs mix camera sets"):
        build_pairs(root, PairsConfig())


def test_frame_shards_are_chunked_parquet_of_the_contract(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    spec = CourseSpec("c", [("straight", 30)], runs=1)
    root = build_dataset(tmp_path / "dataset", [spec])
    frame_bytes = 6 * 47 * 84
    build_pairs(root, PairsConfig(frame_shard_bytes=12 * frame_bytes))
    manifest = read_frames_manifest(root)
    # 30 frames, 12 a shard -> 3 shards a course variant, in chunk-000
    assert [s.rows for s in manifest.shards] == [12, 12, 12, 12, 6, 6]
    assert all(s.path.startswith("chunk-000/file-") for s in manifest.shards)
    assert (root / FRAMES_DIR / MANIFEST_NAME).is_file()
    handle = pq.ParquetFile(root / FRAMES_DIR / manifest.shards[1].path)
    assert handle.schema_arrow.names == [
        "course_id",
        "run_id",
        "frame_index",
        "augmentation",
        "pixels",
    ]
    table = handle.read()
    assert table.column("course_id").to_pylist() == ["c+mirror"] * 12
    assert table.column("augmentation").to_pylist() == ["mirror"] * 12
    assert table.column("frame_index").to_pylist() == list(range(12))
    assert b"drivelog" in handle.metadata.metadata
    assert handle.metadata.row_group(0).column(4).compression == "ZSTD"


def test_units_that_cover_part_of_a_run_seek_to_their_frames(tmp_path: Path) -> None:
    from drivelog.io.drive_log import read_model_frames

    spec = CourseSpec("c", [("straight", 30), ("left", 27)], runs=1)
    root = build_dataset(tmp_path / "dataset", [spec])
    build_pairs(root, PairsConfig(augment=(), frame_shard_bytes=7 * 6 * 47 * 84))
    assert len(read_frames_manifest(root).shards) == 9  # 57 frames, 7 a shard
    direct = read_model_frames(root / "drives/c-run0.mcap", height=47, width=84)
    assert np.array_equal(PairReader(root).run_frames("c", "run0"), direct)


def test_an_undecodable_image_is_named(tmp_path: Path) -> None:
    from drivelog.contracts.drive_log import DriveLogMeta
    from drivelog.io.drive_log import CameraImage, DriveLogWriter
    from tests.factories import PWM

    spec = CourseSpec("c", [("straight", 30)], runs=1)
    root = build_dataset(tmp_path / "dataset", [spec])
    path = root / "drives/c-run0.mcap"
    good = []
    with DriveLogReader(path) as reader:
        good = [f.images for f in reader.iter_frames()]
    path.unlink()
    with DriveLogWriter(path, cameras=("left", "right")) as writer:
        for i, images in enumerate(good):
            left = b"not a jpeg" if i == 17 else images[0]
            t = 1_700_000_000_000_000_000 + i * 33_333_333
            writer.add_frame(
                [CameraImage(t, left), CameraImage(t, images[1])],
                log_time_ns=t,
                steering_raw=1500.0,
                steering_norm=0.0,
                throttle=0.3,
            )
        writer.finish(
            DriveLogMeta(
                course_id="c",
                run_id="run0",
                fps=30.0,
                cameras=("left", "right"),
                steering_calibration=PWM,
                source_file=str(path),
                source_format="test-factory",
                image_width=168,
                image_height=94,
            )
        )
    with pytest.raises(PairsError, match=r"c-run0.mcap: frame 17 of camera 'left' is not a deco"):
        build_pairs(root, PairsConfig())
