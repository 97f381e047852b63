"""The hand-built foxglove.CompressedImage bytes equal protobuf's own serialisation, and the
hand-formatted control JSON the contracts' encoder's."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from hypothesis import given
from hypothesis import strategies as st

from drivelog.contracts.drive_log import Control
from drivelog.io.drive_log import control_json_bytes
from drivelog.io.protobuf_wire import compressed_image_bytes


@given(
    time_ns=st.integers(min_value=0, max_value=2**62),
    frame_id=st.text(max_size=300),
    data=st.binary(max_size=400),
    image_format=st.sampled_from(["", "jpeg", "png", "jpeg compressed bgr8"]),
)
def test_bytes_equal_protobuf_serialisation(
    time_ns: int, frame_id: str, data: bytes, image_format: str
) -> None:
    message = CompressedImage(frame_id=frame_id, data=data, format=image_format)
    message.timestamp.seconds, message.timestamp.nanos = divmod(time_ns, 1_000_000_000)
    expected = message.SerializeToString()
    assert compressed_image_bytes(time_ns, frame_id, data, image_format) == expected
    assert compressed_image_bytes(time_ns, frame_id, memoryview(data), image_format) == expected
    assert CompressedImage.FromString(expected).data == data


@given(
    frame_index=st.integers(min_value=0, max_value=2**40),
    values=st.tuples(st.floats(), st.floats(), st.floats()),
    control_time_ns=st.integers(min_value=-(2**63), max_value=2**63 - 1),
)
def test_control_json_equals_the_contracts_encoder(
    frame_index: int, values: tuple[float, float, float], control_time_ns: int
) -> None:
    raw, norm, throttle = values
    expected = Control(frame_index, raw, norm, throttle, control_time_ns).to_json_bytes()
    assert control_json_bytes(frame_index, raw, norm, throttle, control_time_ns) == expected
    assert control_json_bytes(frame_index, *map(np.float64, values), control_time_ns) == expected
