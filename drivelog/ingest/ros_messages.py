"""Fast readers for the two ROS image messages, in ROS 2 CDR and ROS 1 serialisation.

``sensor_msgs/CompressedImage`` and ``sensor_msgs/Image`` are read with ``struct`` straight from
the serialised bytes; the pixel payload comes back as a slice of them, never copied into a numpy
array as a general deserialiser does. Every other message goes through rosbags' typestore. The
layouts (tests check these readers against rosbags' serialisers):

- header: ``stamp.sec`` int32, ``stamp.nanosec`` uint32, ``frame_id`` string (ROS 1 adds a
  leading ``seq`` uint32)
- CompressedImage: header, ``format`` string, ``data`` uint8[]
- Image: header, ``height`` uint32, ``width`` uint32, ``encoding`` string, ``is_bigendian``
  uint8, ``step`` uint32, ``data`` uint8[]

CDR strings carry a trailing NUL in their length and every uint32 is aligned to 4 bytes from the
end of the 4-byte encapsulation header; ROS 1 has neither.
"""

from __future__ import annotations

import struct
from typing import Final, NamedTuple

from drivelog.ingest.source import RawPixels

_U32_LE: Final = struct.Struct("<I")
_U32_BE: Final = struct.Struct(">I")
_STAMP_LE: Final = struct.Struct("<iI")
_STAMP_BE: Final = struct.Struct(">iI")
_ROS1_HEADER: Final = struct.Struct("<III")
_CDR_LE_HEAD: Final = struct.Struct("<iII")  # stamp.sec, stamp.nanosec, frame_id length


class MessageLayoutError(ValueError):
    """The bytes are not the message they claim to be."""


class CompressedFrame(NamedTuple):
    stamp_ns: int
    format: str
    data: memoryview  # a view into the message bytes


class _Cdr:
    """A cursor over one CDR message (offsets relative to the encapsulation header's end)."""

    __slots__ = ("buf", "pos", "stamp", "u32")

    def __init__(self, raw: bytes | memoryview) -> None:
        if len(raw) < 4:
            raise MessageLayoutError("message shorter than its CDR header")
        kind = raw[1]
        if kind not in (0, 1):
            raise MessageLayoutError(f"unsupported CDR representation {raw[:2].hex()}")
        little = kind == 1
        self.buf = memoryview(raw)[4:]
        self.pos = 0
        self.u32 = _U32_LE if little else _U32_BE
        self.stamp = _STAMP_LE if little else _STAMP_BE

    def align4(self) -> None:
        self.pos = (self.pos + 3) & ~3

    def uint32(self) -> int:
        self.align4()
        (value,) = self.u32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(value)

    def uint8(self) -> int:
        value = self.buf[self.pos]
        self.pos += 1
        return int(value)

    def string(self) -> str:
        n = self.uint32()
        end = self.pos + n
        if end > len(self.buf):
            raise MessageLayoutError("string runs past the end of the message")
        text = bytes(self.buf[self.pos : end - 1 if n else end]).decode("utf-8", "replace")
        self.pos = end
        return text

    def octets(self) -> memoryview:
        n = self.uint32()
        end = self.pos + n
        if end > len(self.buf):
            raise MessageLayoutError(f"data of {n} bytes runs past the end of the message")
        view = self.buf[self.pos : end]
        self.pos = end
        return view

    def header_stamp_ns(self) -> int:
        sec, nanosec = self.stamp.unpack_from(self.buf, 0)
        self.pos = 8
        self.string()  # frame_id
        return int(sec) * 1_000_000_000 + int(nanosec)


class _Ros1:
    __slots__ = ("buf", "pos")

    def __init__(self, raw: bytes | memoryview) -> None:
        self.buf = memoryview(raw)
        self.pos = 0

    def uint32(self) -> int:
        (value,) = _U32_LE.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(value)

    def uint8(self) -> int:
        value = self.buf[self.pos]
        self.pos += 1
        return int(value)

    def octets(self) -> memoryview:
        n = self.uint32()
        end = self.pos + n
        if end > len(self.buf):
            raise MessageLayoutError(f"data of {n} bytes runs past the end of the message")
        view = self.buf[self.pos : end]
        self.pos = end
        return view

    def string(self) -> str:
        return bytes(self.octets()).decode("utf-8", "replace")

    def header_stamp_ns(self) -> int:
        _seq, sec, nsec = _ROS1_HEADER.unpack_from(self.buf, 0)
        self.pos = 12
        self.string()  # frame_id
        return int(sec) * 1_000_000_000 + int(nsec)


def _cursor(raw: bytes | memoryview, *, ros1: bool) -> _Cdr | _Ros1:
    return _Ros1(raw) if ros1 else _Cdr(raw)


def _cdr_le_compressed_image(raw: bytes | memoryview) -> CompressedFrame | None:
    """The common case (little-endian CDR) without the cursor's method calls; None when the
    layout does not check out (the general reader then says what is wrong)."""
    n = len(raw)
    if n < 24:
        return None
    sec, nanosec, id_length = _CDR_LE_HEAD.unpack_from(raw, 4)
    at = 16 + id_length  # the format's length, aligned to 4 from the body start (offset 4)
    at += -at & 3
    if at + 4 > n:
        return None
    (format_length,) = _U32_LE.unpack_from(raw, at)
    start = at + 4
    at = start + format_length
    at += -at & 3
    if at + 4 > n or not format_length:
        return None
    image_format = str(raw[start : start + format_length - 1], "utf-8", "replace")
    (size,) = _U32_LE.unpack_from(raw, at)
    if at + 4 + size > n:
        return None
    data = memoryview(raw)[at + 4 : at + 4 + size]
    return CompressedFrame(sec * 1_000_000_000 + nanosec, image_format, data)


def read_compressed_image(raw: bytes | memoryview, *, ros1: bool = False) -> CompressedFrame:
    """``sensor_msgs/CompressedImage``: (header stamp ns, format, data)."""
    if not ros1 and len(raw) > 1 and raw[1] == 1:
        fast = _cdr_le_compressed_image(raw)
        if fast is not None:
            return fast
    try:
        cur = _cursor(raw, ros1=ros1)
        stamp = cur.header_stamp_ns()
        image_format = cur.string()
        data = cur.octets()
    except (struct.error, IndexError, MessageLayoutError) as err:
        raise MessageLayoutError(f"not a sensor_msgs/CompressedImage ({err})") from err
    return CompressedFrame(stamp, image_format, data)


def read_raw_image(raw: bytes | memoryview, *, ros1: bool = False) -> tuple[int, RawPixels]:
    """``sensor_msgs/Image``: (header stamp ns, pixels)."""
    try:
        cur = _cursor(raw, ros1=ros1)
        stamp = cur.header_stamp_ns()
        height = cur.uint32()
        width = cur.uint32()
        encoding = cur.string()
        big_endian = bool(cur.uint8())
        step = cur.uint32()
        data = cur.octets()
    except (struct.error, IndexError, MessageLayoutError) as err:
        raise MessageLayoutError(f"not a sensor_msgs/Image ({err})") from err
    return stamp, RawPixels(width, height, encoding, step, data, big_endian)


COMPRESSED_IMAGE_TYPES: Final = frozenset(
    {"sensor_msgs/msg/CompressedImage", "sensor_msgs/CompressedImage"}
)
RAW_IMAGE_TYPES: Final = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/Image"})
CAMERA_INFO_TYPES: Final = frozenset({"sensor_msgs/msg/CameraInfo", "sensor_msgs/CameraInfo"})
