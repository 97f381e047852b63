"""The drive log round-trips through drivelog's writer and reader and the bare mcap reader."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from mcap.reader import make_reader

from drivelog.contracts.drive_log import (
    CONTROL_TOPIC,
    METADATA_NAME,
    DriveLogMeta,
    image_topic,
)
from drivelog.errors import ContractError, DriveLogFileError
from drivelog.io.drive_log import CameraImage, DriveLogReader, DriveLogWriter
from tests.factories import PWM, make_drive_log


def test_round_trip_frames_controls_and_metadata(tmp_path: Path) -> None:
    steering = np.linspace(-100, 100, 40)
    path = make_drive_log(path=tmp_path / "a.mcap", steering_norm=steering, width=168, height=94)
    with DriveLogReader(path) as reader:
        assert reader.meta.frame_count == 40
        assert reader.meta.cameras == ("left", "right")
        controls = reader.controls()
        np.testing.assert_allclose(controls.steering_norm, steering)
        np.testing.assert_allclose(PWM.normalise(controls.steering_raw), steering, atol=1e-9)
        frames = list(reader.iter_frames())
        assert [f.index for f in frames] == list(range(40))
        image = cv2.imdecode(np.frombuffer(frames[3].images[1], np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (94, 168, 3)
        assert [f.index for f in reader.iter_frames(10, 13)] == [10, 11, 12]
        counts = reader.topic_counts()
        assert (
            counts[image_topic("left")]
            == counts[image_topic("right")]
            == counts[CONTROL_TOPIC]
            == 40
        )


def test_bare_mcap_reader_sees_foxglove_images_and_json_control(tmp_path: Path) -> None:
    path = make_drive_log(path=tmp_path / "a.mcap", n_frames=3, width=84, height=47)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        seen = {}
        for schema, channel, message in reader.iter_messages():
            seen.setdefault(channel.topic, (schema.name, schema.encoding, channel.message_encoding))
            if channel.topic == CONTROL_TOPIC:
                assert set(json.loads(message.data)) >= {
                    "steering_raw",
                    "steering_norm",
                    "throttle",
                }
            else:
                assert CompressedImage.FromString(message.data).format == "jpeg"
        assert seen[image_topic("left")] == ("foxglove.CompressedImage", "protobuf", "protobuf")
        assert seen[CONTROL_TOPIC] == ("drivelog.Control", "jsonschema", "json")
        record = next(m for m in reader.iter_metadata() if m.name == METADATA_NAME).metadata
        meta = DriveLogMeta.from_record(record, path=path)
        assert meta.frame_count == 3
        assert meta.steering_calibration == PWM


def test_same_inputs_give_identical_bytes(tmp_path: Path) -> None:
    # the metadata names its own path as source (and the CRCs cover it): write one path twice
    path = make_drive_log(path=tmp_path / "a.mcap", n_frames=5, width=84, height=47)
    first = path.read_bytes()
    path.unlink()
    make_drive_log(path=path, n_frames=5, width=84, height=47)
    assert path.read_bytes() == first


def test_jpeg_bytes_pass_through_unchanged(tmp_path: Path) -> None:
    payload = cv2.imencode(".jpg", np.full((47, 84, 3), 77, np.uint8))[1].tobytes()
    path = tmp_path / "p.mcap"
    with DriveLogWriter(path, cameras=["center"]) as writer:
        writer.add_frame(
            [CameraImage(5, payload)], log_time_ns=5, steering_raw=0, steering_norm=0, throttle=0
        )
        writer.finish(
            DriveLogMeta(
                course_id="c",
                run_id="r",
                fps=30,
                cameras=("center",),
                steering_calibration=PWM,
                source_file="x",
                source_format="t",
            )
        )
    with DriveLogReader(path) as reader:
        assert next(reader.iter_frames()).images == (payload,)
        assert not reader.meta.is_stereo


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "broken.mcap"

    def crash() -> None:
        with DriveLogWriter(path, cameras=["left"]) as writer:
            writer.add_frame(
                [CameraImage(1, b"x")], log_time_ns=1, steering_raw=0, steering_norm=0, throttle=0
            )
            raise RuntimeError("crash mid-write")

    with pytest.raises(RuntimeError):
        crash()
    assert list(tmp_path.iterdir()) == []


def test_reader_errors_name_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mcap"
    with pytest.raises(DriveLogFileError, match=r"nope\.mcap: no such drive log"):
        DriveLogReader(missing)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    with pytest.raises(DriveLogFileError, match=r"junk\.mcap: not a readable MCAP"):
        DriveLogReader(junk)
    good = make_drive_log(path=tmp_path / "good.mcap", n_frames=4, width=84, height=47)
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(DriveLogFileError, match=r"truncated\.mcap: .*drivelog ingest"):
        DriveLogReader(truncated)


@pytest.mark.parametrize("content", [b"hello\n", b"\x89MC", b"x"])
def test_file_shorter_than_the_mcap_magic_is_a_drive_log_error(
    tmp_path: Path, content: bytes
) -> None:
    # the mcap reader unpacks the 8 magic bytes raw: a shorter file raised struct.error, which
    # every command reading a drive log (label, plot, teach, eval, repeat) showed as a traceback
    short = tmp_path / "short.mcap"
    short.write_bytes(content)
    with pytest.raises(DriveLogFileError, match=r"short\.mcap: not a readable MCAP"):
        DriveLogReader(short)


def test_plain_mcap_without_metadata_is_not_a_drive_log(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "plain.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema)
        writer.add_message(channel, 1, b"{}", 1)
        writer.finish()
    with pytest.raises(
        ContractError, match=r"plain\.mcap: no 'drivelog' metadata.*drivelog ingest"
    ):
        DriveLogReader(path)
