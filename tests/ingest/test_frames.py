"""Image checks, raw encoding, and the byte readers for ROS and foxglove image messages."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from hypothesis import given
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from drivelog.ingest.frames import (
    FrameChecker,
    encode_raw,
    encoded_size,
    normalise_format,
    raw_to_bgr,
)
from drivelog.ingest.ros_messages import MessageLayoutError, read_raw_image
from drivelog.ingest.ros_messages import read_compressed_image as read_ros_compressed
from drivelog.ingest.source import ImageSample, RawPixels
from drivelog.io.protobuf_wire import WireFormatError, read_compressed_image
from tests.ingest.recordings import jpeg


def test_structure_check_accepts_a_jpeg_and_refuses_damage() -> None:
    data = jpeg(0, 0)
    assert encoded_size(data, "jpeg") == (84, 47)
    assert encoded_size(memoryview(data), "jpeg") == (84, 47)
    assert encoded_size(data[: len(data) // 2], "jpeg") is None  # truncated: no EOI
    assert encoded_size(b"\0" * len(data), "jpeg") is None
    assert encoded_size(data + b"\0\0\0", "jpeg") == (84, 47)  # padding after EOI is fine
    _ok, png = cv2.imencode(".png", np.zeros((5, 7, 3), np.uint8))
    assert encoded_size(bytes(png), "png") == (7, 5)
    assert encoded_size(bytes(png)[:-12], "png") is None


def test_checker_counts_reasons_and_holds_the_size() -> None:
    checker = FrameChecker("structure")
    good = ImageSample(0, 0, jpeg(0, 0), "jpeg")
    assert checker.ok(good)
    assert checker.ok(ImageSample(0, 1, jpeg(1, 0), "jpeg"))  # the fast path (same header)
    assert not checker.ok(ImageSample(0, 2, jpeg(2, 0)[:300], "jpeg"))
    assert not checker.ok(ImageSample(0, 3, jpeg(3, 0, 168, 94), "jpeg"))
    assert checker.size == (84, 47)
    assert checker.reasons == {
        "truncated or not a JPEG/PNG": 1,
        "not 84x47 like the first image": 1,
    }


def test_decode_check_decodes() -> None:
    checker = FrameChecker("decode")
    assert checker.ok(ImageSample(0, 0, jpeg(0, 0), "jpeg"))
    broken = bytearray(jpeg(1, 0))
    sof = broken.find(b"\xff\xc0")
    broken[sof + 9] = 9  # a frame header claiming 9 components: no decoder takes it
    assert not checker.ok(ImageSample(0, 1, bytes(broken), "jpeg"))


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8"])
def test_raw_pixels_become_bgr(encoding: str) -> None:
    bgr = np.random.default_rng(0).integers(0, 255, (4, 5, 3), dtype=np.uint8)
    channels = {"rgb8": bgr[:, :, ::-1], "bgr8": bgr, "mono8": bgr[:, :, :1]}.get(encoding)
    if channels is None:
        alpha = np.full((4, 5, 1), 255, np.uint8)
        base = bgr[:, :, ::-1] if encoding == "rgba8" else bgr
        channels = np.concatenate([base, alpha], axis=2)
    step = 5 * channels.shape[2] + 3  # padded rows
    rows = np.zeros((4, step), np.uint8)
    rows[:, : 5 * channels.shape[2]] = channels.reshape(4, -1)
    out = raw_to_bgr(RawPixels(5, 4, encoding, step, rows.tobytes()))
    expected = np.repeat(bgr[:, :, :1], 3, axis=2) if encoding == "mono8" else bgr
    np.testing.assert_array_equal(out, expected)


def test_raw_errors_name_the_problem() -> None:
    with pytest.raises(ValueError, match=r"encoding '16UC1' is not supported"):
        raw_to_bgr(RawPixels(2, 2, "16UC1", 4, b"\0" * 8))
    with pytest.raises(ValueError, match=r"holds 5 bytes, expected 12"):
        raw_to_bgr(RawPixels(2, 2, "rgb8", 6, b"\0" * 5))
    image = cv2.imdecode(
        np.frombuffer(encode_raw(RawPixels(8, 6, "bgr8", 24, bytes(144)), 90), np.uint8),
        cv2.IMREAD_COLOR,
    )
    assert image.shape == (6, 8, 3)


def test_format_names() -> None:
    assert normalise_format("bgr8; jpeg compressed bgr8") == "jpeg"
    assert normalise_format("JPG") == "jpeg"
    assert normalise_format("png") == "png"
    assert normalise_format("") == "jpeg"


@given(
    time_ns=st.integers(0, 2**62),
    frame_id=st.text(max_size=50),
    data=st.binary(max_size=300),
    image_format=st.sampled_from(["", "jpeg", "png"]),
)
def test_foxglove_wire_reader_agrees_with_protobuf(
    time_ns: int, frame_id: str, data: bytes, image_format: str
) -> None:
    message = CompressedImage(frame_id=frame_id, data=data, format=image_format)
    message.timestamp.seconds, message.timestamp.nanos = divmod(time_ns, 1_000_000_000)
    wire = read_compressed_image(message.SerializeToString())
    assert (wire.stamp_ns, wire.format, bytes(wire.data)) == (time_ns, image_format, data)


def test_foxglove_wire_reader_refuses_what_it_does_not_know() -> None:
    message = CompressedImage(data=b"abc", format="jpeg").SerializeToString()
    with pytest.raises(WireFormatError, match=r"runs past the end of the message"):
        read_compressed_image(message[:-2])
    with pytest.raises(WireFormatError, match=r"multi-byte field tag"):
        read_compressed_image(b"\x82\x01\x00")


@pytest.mark.parametrize("ros1", [False, True])
@pytest.mark.parametrize("frame_id", ["", "a", "camera_left"])
def test_ros_readers_agree_with_rosbags(ros1: bool, frame_id: str) -> None:
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = store.types
    kw = {"seq": 3} if ros1 else {}
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=1_700_000_000, nanosec=5),
        frame_id=frame_id,
        **kw,
    )
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    compressed = types["sensor_msgs/msg/CompressedImage"](
        header=header, format="jpeg", data=np.frombuffer(b"\xff\xd8xyz\xff\xd9", np.uint8)
    )
    raw = bytes(serialize(compressed, "sensor_msgs/msg/CompressedImage"))
    frame = read_ros_compressed(raw, ros1=ros1)
    assert (frame.stamp_ns, frame.format, bytes(frame.data)) == (
        1_700_000_000_000_000_005,
        "jpeg",
        b"\xff\xd8xyz\xff\xd9",
    )
    image = types["sensor_msgs/msg/Image"](
        header=header,
        height=2,
        width=3,
        encoding="bgr8",
        is_bigendian=0,
        step=9,
        data=np.arange(18, dtype=np.uint8),
    )
    stamp, pixels = read_raw_image(bytes(serialize(image, "sensor_msgs/msg/Image")), ros1=ros1)
    assert stamp == 1_700_000_000_000_000_005
    assert (pixels.width, pixels.height, pixels.encoding, pixels.step) == (3, 2, "bgr8", 9)
    assert bytes(pixels.data) == bytes(range(18))
    with pytest.raises(MessageLayoutError, match=r"not a sensor_msgs/CompressedImage"):
        read_ros_compressed(raw[:20], ros1=ros1)


@given(
    frame_id=st.text(max_size=20),
    image_format=st.text(min_size=0, max_size=12),
    data=st.binary(max_size=64),
    ros1=st.booleans(),
)
def test_ros_compressed_reader_agrees_for_any_lengths(
    frame_id: str, image_format: str, data: bytes, ros1: bool
) -> None:
    store = _STORES[ros1]
    types = store.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=7, nanosec=9),
        frame_id=frame_id,
        **({"seq": 1} if ros1 else {}),
    )
    message = types["sensor_msgs/msg/CompressedImage"](
        header=header, format=image_format, data=np.frombuffer(data, np.uint8)
    )
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    frame = read_ros_compressed(
        bytes(serialize(message, "sensor_msgs/msg/CompressedImage")), ros1=ros1
    )
    assert (frame.stamp_ns, frame.format, bytes(frame.data)) == (7_000_000_009, image_format, data)


_STORES = {False: get_typestore(Stores.ROS2_HUMBLE), True: get_typestore(Stores.ROS1_NOETIC)}
