"""Read a serialised ``foxglove.CompressedImage`` without copying its payload.

Protobuf's parser copies the image into the message and again out of it; at 60 kB a frame that
was most of ingest's cost per image. This reader walks the wire format (fields ``timestamp`` = 1,
``data`` = 2, ``format`` = 3, ``frame_id`` = 4) and returns the payload as a view into the
message bytes. Anything it does not expect (a multi-byte tag, a group) raises
`WireFormatError`, and the caller falls back to protobuf.
"""

from __future__ import annotations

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
