"""The protobuf wire format of ``foxglove.CompressedImage``, both ways, without copying payloads.

Reading: protobuf's parser copies the image into the message and again out of it; at 60 kB a
frame that was most of ingest's cost per image. `read_compressed_image` walks the wire format
(fields ``timestamp`` = 1, ``data`` = 2, ``format`` = 3, ``frame_id`` = 4) and returns the
payload as a view into the message bytes. Anything it does not expect (a multi-byte tag, a group)
raises `WireFormatError`, and the caller falls back to protobuf.

Writing: `compressed_image_bytes` gives protobuf's ``SerializeToString`` bytes (a test checks it);
`compressed_image_head` and `image_trailer` are its two ends, so the drive log writer puts the
JPEG into the chunk between them with one copy.

Used by ingest (reading recordings), the drive log writer and pairs/lap cutting (reading drive
logs); it lives in ``io`` because all of them sit above it.
"""

from __future__ import annotations

import functools
from typing import NamedTuple


class WireFormatError(ValueError):
    """Bytes this reader does not handle (the caller uses protobuf instead)."""


class WireImage(NamedTuple):
    stamp_ns: int
    format: str
    data: memoryview


def _varint(buf: bytes | memoryview, i: int) -> tuple[int, int]:
    result = 0
    shift = 0
    while True:
        byte = buf[i]
        i += 1
        result |= (byte & 0x7F) << shift
        if byte < 0x80:
            return result, i
        shift += 7
        if shift > 63:
            raise WireFormatError("varint longer than 10 bytes")


def _stamp(buf: bytes | memoryview, i: int, end: int) -> int:
    seconds = nanos = 0
    while i < end:
        tag = buf[i]
        if tag & 0x07:  # every Timestamp field is a varint
            raise WireFormatError(f"unexpected timestamp tag {tag}")
        value, i = _varint(buf, i + 1)
        if tag == 0x08:
            seconds = value - (1 << 64) if value >= 1 << 63 else value
        elif tag == 0x10:
            nanos = value
    return seconds * 1_000_000_000 + nanos


def read_compressed_image(buf: bytes | memoryview) -> WireImage:
    """(timestamp ns, format, data view) of a serialised foxglove.CompressedImage."""
    view = memoryview(buf)
    n = len(buf)
    i = 0
    stamp_ns = 0
    image_format = ""
    data = view[0:0]
    try:
        while i < n:
            tag = buf[i]
            if tag & 0x80:
                raise WireFormatError("multi-byte field tag")
            i += 1
            wire_type = tag & 0x07
            if wire_type == 2:
                length = buf[i]  # the varint length, inline: most are 1-3 bytes
                i += 1
                if length >= 0x80:
                    length &= 0x7F
                    shift = 7
                    while True:
                        byte = buf[i]
                        i += 1
                        length |= (byte & 0x7F) << shift
                        if byte < 0x80:
                            break
                        shift += 7
                        if shift > 63:
                            raise WireFormatError("varint longer than 10 bytes")
                end = i + length
                if end > n:
                    raise WireFormatError("a field runs past the end of the message")
                field = tag >> 3
                if field == 2:
                    data = view[i:end]
                elif field == 1:
                    stamp_ns = _stamp(buf, i, end)
                elif field == 3:
                    image_format = str(view[i:end], "utf-8")
                i = end
            elif wire_type == 0:
                _value, i = _varint(buf, i)
            elif wire_type == 1:
                i += 8
            elif wire_type == 5:
                i += 4
            else:
                raise WireFormatError(f"wire type {wire_type}")
    except IndexError as err:
        raise WireFormatError("the message ends inside a field") from err
    except UnicodeDecodeError as err:
        raise WireFormatError("format is not UTF-8") from err
    if i != n:
        raise WireFormatError("the message ends inside a field")
    return WireImage(stamp_ns, image_format, data)


def encode_varint(value: int) -> bytes:
    """A protobuf base-128 varint of a non-negative ``value``."""
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


@functools.lru_cache(maxsize=64)
def image_trailer(image_format: str, frame_id: str) -> bytes:
    """A serialised ``foxglove.CompressedImage`` after its data: the format and frame_id."""
    fmt = image_format.encode()
    frame = frame_id.encode()
    return (b"\x1a" + encode_varint(len(fmt)) + fmt if fmt else b"") + (
        b"\x22" + encode_varint(len(frame)) + frame if frame else b""
    )


@functools.lru_cache(maxsize=4)
def _stamp_seconds(seconds: int) -> bytes:
    return b"\x08" + encode_varint(seconds) if seconds else b""


def compressed_image_head(time_ns: int, size: int) -> bytes:
    """A serialised ``foxglove.CompressedImage`` up to its data: the timestamp field and the
    data field's tag and length."""
    seconds, nanos = divmod(time_ns, 1_000_000_000)
    stamp = _stamp_seconds(seconds) + (b"\x10" + encode_varint(nanos) if nanos else b"")
    head = b"\x0a" + encode_varint(len(stamp)) + stamp
    return head + b"\x12" + encode_varint(size) if size else head


def compressed_image_bytes(
    time_ns: int, frame_id: str, data: bytes | memoryview, image_format: str
) -> bytes:
    """A serialised ``foxglove.CompressedImage``, byte for byte what protobuf's
    ``SerializeToString`` gives (fields in number order, proto3 defaults omitted; a test checks
    it). The drive log writer writes the same bytes in three parts (head, data, trailer), so the
    payload is copied once, straight into the chunk: a protobuf message copies it in and again
    out, which cost a third of ingest's time on 60 kB JPEGs."""
    return b"".join(
        (
            compressed_image_head(time_ns, len(data)),
            data,
            image_trailer(image_format, frame_id),
        )
    )
