"""Damaged drive logs and recordings (issue 17 items 1-3, 6): bit flips and zeroed blocks are named
by every command that reads them, a salvaged drive log keeps its true steering, a folder's
unreadable files are reported, and files that are no drive log are named for what they are."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.drive_log import DriveLogMeta
from drivelog.ingest import IngestConfig, ingest_sources
from drivelog.io.drive_log import CameraImage, DriveLogReader, DriveLogWriter
from drivelog.io.images import encode_jpeg
from tests.factories import PWM, make_drive_log, synthetic_image
from tests.ingest import recordings as rec

runner = CliRunner()
PERIOD = round(1e9 / 30)
T0 = 1_700_000_000_000_000_000


def write_chunked(
    path: Path, *, n: int = 60, chunk_size: int = 16 * 1024, compression: str = "none"
) -> Path:
    """A stereo drive log of ``n`` frames in many small chunks, its calibration written with
    /control (as ingest and simulate write them)."""
    raw = 1500.0 + 450.0 * np.sin(np.arange(n) / 5.0)
    with DriveLogWriter(
        path,
        cameras=("left", "right"),
        chunk_size_bytes=chunk_size,
        compression=compression,
        steering_calibration=PWM,
    ) as writer:
        for i in range(n):
            t = T0 + i * PERIOD
            images = [
                CameraImage(t + k * 1000, encode_jpeg(synthetic_image(i, k, 84, 47), 85))
                for k in range(2)
            ]
            writer.add_frame(
                images,
                log_time_ns=t,
                steering_raw=float(raw[i]),
                steering_norm=float(PWM.normalise(raw[i])),
                throttle=round(0.1 + i / 1000, 4),
            )
        writer.finish(
            DriveLogMeta(
                course_id="c",
                run_id=path.stem,
                fps=30.0,
                cameras=("left", "right"),
                steering_calibration=PWM,
                source_file="test",
                source_format="test",
                image_width=84,
                image_height=47,
            )
        )
    return path


def flip(path: Path, count: int, *, seed: int = 0, zero: bool = False) -> None:
    """Damage the middle of a file: ``count`` bytes flipped at seeded places within 4 KiB of
    the middle, or (``zero``) 4 KiB zeroed there."""
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    if zero:
        data[middle - 2048 : middle + 2048] = bytes(4096)
    else:
        rng = np.random.default_rng(seed)
        for at in rng.choice(np.arange(middle - 2048, middle + 2048), size=count, replace=False):
            data[at] ^= 1 << int(rng.integers(8))
    path.write_bytes(bytes(data))


DAMAGE = [
    pytest.param({"count": 1}, id="1-byte"),
    pytest.param({"count": 16, "seed": 1}, id="16-bytes"),
    pytest.param({"count": 256, "seed": 2}, id="256-bytes"),
    pytest.param({"count": 0, "zero": True}, id="4KiB-zeroed"),
]


@pytest.mark.parametrize("damage", DAMAGE)
def test_doctor_and_info_name_the_damage(damage: dict[str, Any], tmp_path: Path) -> None:
    path = write_chunked(tmp_path / "r0.mcap")
    assert runner.invoke(app, ["doctor", str(path)]).exit_code == 0
    flip(path, **damage)
    result = runner.invoke(app, ["doctor", str(path)])
    assert result.exit_code == 1, result.output
    line = next(x for x in result.output.splitlines() if "damaged" in x)
    assert line.startswith(f"{path}: error: damaged: bytes ")
    assert "s into the recording" in line or "summary" in line
    info = runner.invoke(app, ["info", str(path)])
    assert info.exit_code == 1
    assert f"{path}: damaged: bytes " in " ".join(info.output.split())


def test_the_damage_names_the_chunk_and_its_time_span(tmp_path: Path) -> None:
    path = write_chunked(tmp_path / "r0.mcap")
    with DriveLogReader(path) as reader:
        chunks = sorted(reader._summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    chunk = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0x10
    path.write_bytes(bytes(data))
    start = chunk.chunk_start_offset
    end = start + chunk.chunk_length - 1
    a = (chunk.message_start_time - T0) / 1e9
    b = (chunk.message_end_time - T0) / 1e9
    expected = (
        f"damaged: bytes {start}..{end} (messages logged {a:.3f}..{b:.3f} s into the "
        "recording): the chunk fails its CRC"
    )
    result = runner.invoke(app, ["doctor", str(path)])
    assert f"{path}: error: {expected}" in result.output
    with DriveLogReader(path) as reader:
        assert len(reader.controls()) == 60  # the control table (its own CRC) is intact
        with pytest.raises(Exception, match="damaged: bytes"):
            list(reader.iter_frames())


def test_a_damaged_message_index_is_named_by_doctor(tmp_path: Path) -> None:
    path = write_chunked(tmp_path / "r0.mcap")
    with DriveLogReader(path) as reader:
        chunk = sorted(reader._summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[2]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length + 20] ^= 0x01  # an entry's log time
    path.write_bytes(bytes(data))
    result = runner.invoke(app, ["doctor", str(path)])
    assert result.exit_code == 1
    assert "the message indexes do not list the chunk's messages" in result.output


def test_a_damaged_summary_is_named(tmp_path: Path) -> None:
    path = write_chunked(tmp_path / "r0.mcap")
    data = bytearray(path.read_bytes())
    data[-60] ^= 0x01  # inside the summary offsets
    path.write_bytes(bytes(data))
    result = runner.invoke(app, ["doctor", str(path)])
    assert result.exit_code == 1
    assert "the summary section (the file's index) fails its CRC" in result.output
    with pytest.raises(Exception, match="fails its CRC"):
        DriveLogReader(path)


@pytest.mark.parametrize("damage", [DAMAGE[0], DAMAGE[-1]])
def test_pairs_build_refuses_a_damaged_drive_log_that_label_never_reads(
    damage: dict[str, Any], tmp_path: Path
) -> None:
    """Label reads only the control table (drive log format version 2), so damage among the
    images leaves its sections as they were; pairs build, which reads the images, names it."""
    from drivelog.io.dataset import read_dataset
    from tests.label.conftest import write_course

    drives = tmp_path / "drives"
    runs = write_course(drives, shifts=(0, 4))
    dataset = tmp_path / "ds"
    assert runner.invoke(app, ["label", str(drives), "-o", str(dataset), "-q"]).exit_code == 0
    flip(runs[1], **damage)
    result = runner.invoke(app, ["label", str(drives), "-o", str(tmp_path / "ds2"), "-q"])
    assert result.exit_code == 0, result.output
    assert read_dataset(tmp_path / "ds2").sections.equals(read_dataset(dataset).sections)
    result = runner.invoke(app, ["pairs", "build", str(dataset), "-q", "-j", "1"])
    assert result.exit_code not in (0, 3), result.output
    assert "damaged: bytes" in " ".join(result.output.split())


def test_reingesting_a_damaged_drive_log_skips_the_chunk_and_says_so(tmp_path: Path) -> None:
    path = write_chunked(tmp_path / "in" / "r0.mcap")
    with DriveLogReader(path) as reader:
        chunk = sorted(reader._summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[3]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + 200] ^= 0x40
    path.write_bytes(bytes(data))
    result = ingest_sources([path], tmp_path / "out", IngestConfig())
    assert result.exit_code == 3
    assert any(
        f"skipped a damaged part: bytes {chunk.chunk_start_offset}.." in w for w in result.warnings
    ), result.warnings
    (output,) = result.outputs
    assert 0 < output.frames < 60


def _frames(path: Path) -> list[tuple[Any, ...]]:
    """Every frame of a drive log as comparable values (images by their SHA-256)."""
    with DriveLogReader(path) as reader:
        return [
            (
                f.index,
                f.log_time_ns,
                tuple(hashlib.sha256(image).hexdigest() for image in f.images),
                f.image_times_ns,
                f.control.steering_raw,
                f.control.steering_norm,
                f.control.throttle,
                f.control.control_time_ns,
            )
            for f in reader.iter_frames()
        ]


Original = dict[str, tuple[bytes, list[tuple[Any, ...]]]]


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> Original:
    """The bytes and frames of a 90-frame drive log, per chunk compression."""
    out = {}
    for compression in ("none", "zstd"):
        folder = tmp_path_factory.mktemp(f"orig-{compression}")
        path = write_chunked(folder / "r0.mcap", n=90, compression=compression)
        out[compression] = (path.read_bytes(), _frames(path))
    return out


@settings(
    max_examples=16,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    fraction=st.floats(min_value=0.08, max_value=0.97),
    compression=st.sampled_from(["none", "zstd"]),
)
def test_a_salvaged_drive_log_keeps_every_frame_and_control(
    fraction: float, compression: str, original: Original, tmp_path_factory: Any
) -> None:
    data, frames = original[compression]
    root = tmp_path_factory.mktemp("cut")
    source = root / "in" / "r0.mcap"
    source.parent.mkdir()
    source.write_bytes(data[: int(len(data) * fraction)])
    result = ingest_sources([source], root / "out", IngestConfig())
    assert result.exit_code == 3, (result.failures, result.warnings)
    assert not any("calibration" in w for w in result.warnings), result.warnings
    (output,) = result.outputs
    salvaged = _frames(output.path)
    assert 0 < len(salvaged) < len(frames)
    assert salvaged == frames[: len(salvaged)]
    with DriveLogReader(output.path) as reader:
        assert reader.meta.steering_calibration == PWM


def test_a_folder_reports_its_unreadable_recordings(tmp_path: Path) -> None:
    folder = tmp_path / "recordings"
    folder.mkdir()
    rec.make_mcap_foxglove(folder / "good.mcap")
    (folder / "empty.bag").touch()
    (folder / "junk.mcap").write_bytes(b"\x00" * 300)
    (folder / "notes.txt").write_text("not a recording, not named as one")
    result = runner.invoke(
        app, ["ingest", str(folder), "-o", str(tmp_path / "out"), "-q", "--calibration=-1,0,1"]
    )
    assert result.exit_code == 1, result.output
    out = " ".join(result.output.split())
    assert "empty.bag: the file is empty" in out
    assert "junk.mcap: unknown format" in out
    assert "notes.txt" not in out
    assert (tmp_path / "out" / "recordings" / "good.mcap").is_file()


def test_files_that_are_no_drive_log_are_named(tmp_path: Path) -> None:
    bag = rec.make_rosbag1(tmp_path / "drive.bag")
    empty = tmp_path / "empty.mcap"
    empty.touch()
    lfs = tmp_path / "lfs.mcap"
    lfs.write_text(
        "version https://git-lfs.github.com/spec/v1\n"
        "oid sha256:4d7a214614ab2935c943f9e0ff69d22eadbb8f32b1258daaa5e2ca24d17e2393\n"
        "size 12345\n"
    )
    ros2 = tmp_path / "ros2bag"
    ros2.mkdir()
    (ros2 / "ros2bag_0.db3").write_bytes(b"SQLite format 3\x00" + bytes(100))
    expected = {
        bag: f"a ROS 1 bag, not a drive log; `drivelog ingest {bag} -o DIR` converts it",
        empty: "the file is empty (0 bytes), not a drive log",
        lfs: "this is a Git LFS pointer (",
        ros2: "a ROS 2 bag folder (it holds .db3 storage) without its metadata.yaml",
    }
    for path, message in expected.items():
        for command in ("doctor", "info"):
            result = runner.invoke(app, [command, str(path)])
            assert result.exit_code == 1
            (line,) = result.output.splitlines()
            assert line.startswith(f"{path}: error: " if command == "doctor" else "error: ")
            assert message in line, (command, result.output)
    assert "run `git lfs pull`" in runner.invoke(app, ["info", str(lfs)]).output
    result = runner.invoke(app, ["ingest", str(lfs), "-o", str(tmp_path / "o"), "-q"])
    assert "this is a Git LFS pointer" in result.output
    result = runner.invoke(app, ["ingest", str(ros2), "-o", str(tmp_path / "o"), "-q"])
    assert "without its metadata.yaml" in " ".join(result.output.split())


def test_doctor_and_info_recognise_label_files(tmp_path: Path) -> None:
    from tests.label.conftest import write_course

    drives = tmp_path / "drives"
    write_course(drives, shifts=(0, 4))
    result = runner.invoke(
        app, ["label", str(drives), "-o", str(tmp_path / "ds"), "-q", "--foxglove"]
    )
    assert result.exit_code == 0, result.output
    files = sorted(drives.glob("*.mcap"))
    assert any(p.name.endswith(".labels.mcap") for p in files)
    result = runner.invoke(app, ["doctor", *map(str, files)])
    assert result.exit_code == 0, result.output
    labels = next(p for p in files if p.name.endswith(".labels.mcap"))
    assert f"{labels}: ok: a label file written by `drivelog label --foxglove`" in result.output
    info = runner.invoke(app, ["info", str(labels), "--json"])
    assert info.exit_code == 0
    (described,) = json.loads(info.output)
    assert described["kind"] == "labels"
    assert described["labels"] == 250


def test_doctor_deep_decodes_every_image(tmp_path: Path) -> None:
    path = make_drive_log(path=tmp_path / "r.mcap", n_frames=12, width=84, height=47)
    result = runner.invoke(app, ["doctor", "--deep", str(path)])
    assert result.exit_code == 0, result.output
    assert result.output.strip() == f"{path}: ok"


def test_a_bag_without_cameras_lists_its_topics_in_one_short_line(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    bag = tmp_path / "nocam.bag"
    with Writer(bag) as writer:
        for topic, kind in [
            ("/imu", "sensor_msgs/msg/Imu"),
            ("/odom", "nav_msgs/msg/Odometry"),
            ("/rc/steering", "std_msgs/msg/Float64"),
        ]:
            connection = writer.add_connection(topic, kind, typestore=store)
            if kind.endswith("Float64"):
                writer.write(
                    connection, 1000, store.serialize_ros1(store.types[kind](data=0.1), kind)
                )
    result = runner.invoke(app, ["ingest", str(bag), "-o", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 1
    (line,) = result.output.splitlines()
    assert (
        "no camera images: none of its 3 topics is an image stream (/imu (sensor_msgs/Imu), "
        "/odom (nav_msgs/Odometry), /rc/steering (std_msgs/Float64))"
    ) in line
    assert len(line) - len(str(bag)) < 300


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9])
def test_a_truncated_ros1_bag_keeps_every_readable_frame(fraction: float, tmp_path: Path) -> None:
    from drivelog.contracts.drive_log import UNIT_CALIBRATION

    config = IngestConfig(calibration=UNIT_CALIBRATION)
    (tmp_path / "full").mkdir()
    full = rec.make_rosbag1(tmp_path / "full" / "drive.bag", n=60)
    whole = ingest_sources([full], tmp_path / "out-full", config)
    cut = tmp_path / "cut" / "drive.bag"
    cut.parent.mkdir()
    cut.write_bytes(full.read_bytes()[: int(full.stat().st_size * fraction)])
    result = ingest_sources([cut], tmp_path / "out-cut", config)
    assert result.exit_code == 3, result.failures
    assert any("truncated or corrupt ROS 1 bag" in w for w in result.warnings)
    expected = _frames(whole.outputs[0].path)
    salvaged = _frames(result.outputs[0].path)
    assert 0.2 * fraction * 60 < len(salvaged) < 60
    assert salvaged == expected[: len(salvaged)]


@pytest.mark.parametrize(("fraction", "overwrite"), [(0.3, False), (0.6, False), (0.9, True)])
def test_a_ros2_bag_with_a_damaged_tail_keeps_every_readable_frame(
    fraction: float, overwrite: bool, tmp_path: Path
) -> None:
    import shutil

    from drivelog.contracts.drive_log import UNIT_CALIBRATION

    config = IngestConfig(calibration=UNIT_CALIBRATION)
    (tmp_path / "full").mkdir()
    full = rec.make_rosbag2(tmp_path / "full" / "drive", n=60)
    whole = ingest_sources([full], tmp_path / "out-full", config)
    (tmp_path / "cut").mkdir()
    bag = Path(shutil.copytree(full, tmp_path / "cut" / "drive"))
    db = next(bag.glob("*.db3"))
    data = db.read_bytes()
    at = int(len(data) * fraction)
    # cut short, or its tail overwritten with noise (a bad block, a half-finished copy)
    tail = np.random.default_rng(3).bytes(len(data) - at) if overwrite else b""
    db.write_bytes(data[:at] + tail)
    result = ingest_sources([bag], tmp_path / "out-cut", config)
    assert result.exit_code == 3, result.failures
    assert any("the bag's SQLite storage is damaged" in w for w in result.warnings)
    expected = _frames(whole.outputs[0].path)
    salvaged = _frames(result.outputs[0].path)
    assert 0.5 * fraction * 60 < len(salvaged) < 60
    assert salvaged == expected[: len(salvaged)]


def test_label_names_a_bag_given_as_a_drive_log(tmp_path: Path) -> None:
    bag = rec.make_rosbag1(tmp_path / "drive.bag")
    result = runner.invoke(app, ["label", str(bag), "-o", str(tmp_path / "ds"), "-q"])
    assert result.exit_code != 0
    assert f"{bag}: a ROS 1 bag, not a drive log; `drivelog ingest {bag} -o DIR`" in " ".join(
        result.output.split()
    )


def test_a_flip_in_the_metadata_record_is_named_by_doctor(tmp_path: Path) -> None:
    from mcap.reader import SeekingReader

    path = write_chunked(tmp_path / "r0.mcap")
    with path.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
    assert summary is not None
    (index,) = summary.metadata_indexes
    data = bytearray(path.read_bytes())
    record = bytes(data[index.offset : index.offset + index.length])
    at = index.offset + record.index(b'"raw_right":2000.0') + len(b'"raw_right":2')
    data[at] = ord("5")  # the calibration's right end: 2000 -> 2500, still valid JSON
    path.write_bytes(bytes(data))
    result = runner.invoke(app, ["doctor", str(path)])
    assert result.exit_code == 1
    assert (
        "the data section fails its CRC, though every chunk passes its own: the damage lies in "
        "the metadata record, a message index or a chunk's header"
    ) in result.output
