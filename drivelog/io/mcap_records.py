"""MCAP's record layer, written once: opcodes, record heads, chunk decompression, record walking.

Every reader of MCAP bytes in drivelog walks records through this module: the chunk reader
(`drivelog.io.mcap_stream.iter_chunked`, which reads an indexed file chunk by chunk), its index
checks (`drivelog doctor`), the salvage reader (`drivelog.ingest.sources.mcap_linear`, which
reads a damaged file front to back) and the control table's attachment
(`drivelog.io.drive_log`). The layout is the MCAP specification's (https://mcap.dev/spec):
a record is an opcode byte, a uint64 little-endian length and that many bytes; a chunk record's
body holds its time range, uncompressed size, CRC32, compression name and compressed records.

The functions work on bytes in memory (a chunk's records, or a record read whole) and raise
`RecordError` where the bytes end inside a record or a field: each caller says what that means
(damage to name, or where a salvage stops).
"""

from __future__ import annotations

import struct
import zlib
from typing import TYPE_CHECKING, Final, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Iterator

MAGIC: Final = b"\x89MCAP0\r\n"

OP_HEADER: Final = 0x01
OP_FOOTER: Final = 0x02
OP_SCHEMA: Final = 0x03
OP_CHANNEL: Final = 0x04
OP_MESSAGE: Final = 0x05
OP_CHUNK: Final = 0x06
OP_MESSAGE_INDEX: Final = 0x07
OP_ATTACHMENT: Final = 0x09
OP_DATA_END: Final = 0x0F

RECORD_HEAD: Final = struct.Struct("<BQ")  # opcode, length
MESSAGE_HEAD: Final = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
MESSAGE_HEAD_BYTES: Final = MESSAGE_HEAD.size  # 31
MESSAGE_FIXED: Final = MESSAGE_HEAD_BYTES - RECORD_HEAD.size  # 22: the fields before the data
CHUNK_HEAD: Final = struct.Struct("<BQQQQI")  # opcode, length, start, end, size, crc
CHUNK_FIXED: Final = struct.Struct("<QQQII")  # start, end, size, crc, compression name length
MESSAGE_INDEX_HEAD: Final = struct.Struct("<BQHI")  # opcode, length, channel, entries length
ATTACHMENT_HEAD: Final = struct.Struct("<BQQQ")  # opcode, length, log time, create time
DATA_END: Final = struct.Struct("<BQI")  # opcode, length, data section crc
FOOTER: Final = struct.Struct("<BQQQI")  # opcode, length, summary start, offsets start, crc


class RecordError(ValueError):
    """The bytes end inside a record or a field, or a record's fields contradict each other."""


class ChunkBody(NamedTuple):
    """A chunk record's fields; its compressed records are ``body[data_start:data_end]``."""

    start_ns: int
    end_ns: int
    uncompressed_size: int
    crc: int
    compression: str
    data_start: int
    data_end: int


def parse_chunk_body(body: bytes | memoryview, *, partial: bool = False) -> ChunkBody:
    """The fields of a chunk record's ``body`` (the bytes after its opcode and length).
    ``partial``: the body may be cut short inside its records (a salvage), and ``data_end``
    is where the bytes end; else the records must all be there. `RecordError` otherwise."""
    if len(body) < CHUNK_FIXED.size:
        raise RecordError("its header is cut short")
    start_ns, end_ns, size, crc, name_length = CHUNK_FIXED.unpack_from(body, 0)
    name_end = CHUNK_FIXED.size + name_length
    if name_end + 8 > len(body):
        raise RecordError("its compression name runs past its end")
    try:
        compression = str(body[CHUNK_FIXED.size : name_end], "utf-8")
    except UnicodeDecodeError as err:
        raise RecordError("its compression name is not UTF-8") from err
    (data_length,) = struct.unpack_from("<Q", body, name_end)
    data_start = name_end + 8
    data_end = data_start + data_length
    if data_end > len(body):
        if not partial:
            raise RecordError("its data runs past its end")
        data_end = len(body)
    return ChunkBody(start_ns, end_ns, size, crc, compression, data_start, data_end)


def decompress(
    compression: str, data: bytes | memoryview, size: int, *, partial: bool = False
) -> bytes | memoryview:
    """A chunk's records from its compressed ``data`` (``""``: stored as is, no copy; "zstd";
    "lz4"). Whole: exactly ``size`` bytes or `RecordError`. ``partial`` (``data`` cut short):
    as many bytes as the data that is there decompresses to. An unknown compression raises
    mcap's `UnsupportedCompressionError`."""
    if compression == "":
        out: bytes | memoryview = data
    elif compression == "zstd":
        import zstandard

        try:
            if partial:
                out = zstandard.ZstdDecompressor().decompressobj().decompress(bytes(data))
            else:
                out = zstandard.decompress(data, max_output_size=size)
        except zstandard.ZstdError as err:
            raise RecordError(f"zstd: {err}") from err
    elif compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        try:
            if partial:
                out = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data))
            else:
                out = lz4.frame.decompress(data)
        except RuntimeError as err:
            raise RecordError(f"lz4: {err}") from err
    else:
        from mcap.exceptions import UnsupportedCompressionError

        raise UnsupportedCompressionError(compression)
    if not partial and len(out) != size:
        raise RecordError(f"{len(out)} bytes decompressed, {size} expected")
    return out


def records_crc(records: bytes | memoryview) -> int:
    """The CRC32 a chunk record carries for its (uncompressed) records."""
    return zlib.crc32(records)


def walk(data: bytes | memoryview, start: int = 0) -> Iterator[tuple[int, int, int]]:
    """(opcode, offset, end) of every record in ``data`` from ``start``: the record spans
    ``data[offset:end]`` (its body ``data[offset + 9:end]``). `RecordError` where a record
    runs past the end of ``data`` (after yielding every whole record before it); a message
    record shorter than its fixed fields is one too."""
    unpack = RECORD_HEAD.unpack_from
    n = len(data)
    at = start
    while at < n:
        if at + RECORD_HEAD.size > n:
            raise RecordError("a record header runs past the end")
        opcode, length = unpack(data, at)
        end = at + RECORD_HEAD.size + length
        if end > n:
            raise RecordError("a record runs past the end")
        if opcode == OP_MESSAGE and length < MESSAGE_FIXED:
            raise RecordError("a message record is shorter than its header")
        yield opcode, at, end
        at = end


def message_head(data: bytes | memoryview, at: int) -> tuple[int, int, int, int]:
    """(channel id, sequence, log time, publish time) of the message record at ``at`` (found by
    `walk`); its data is ``data[at + MESSAGE_HEAD_BYTES:end]``."""
    _op, _length, channel_id, sequence, log_time, publish_time = MESSAGE_HEAD.unpack_from(data, at)
    return channel_id, sequence, log_time, publish_time


def message_index_entries(
    data: bytes | memoryview, at: int, end: int
) -> tuple[int, tuple[int, ...]]:
    """(channel id, [log time, offset, ...]) of the message index record ``data[at:end]``."""
    if end - at < MESSAGE_INDEX_HEAD.size:
        raise RecordError("a message index record is cut short")
    opcode, length, channel_id, entries_length = MESSAGE_INDEX_HEAD.unpack_from(data, at)
    if (
        opcode != OP_MESSAGE_INDEX
        or length != 6 + entries_length
        or entries_length % 16
        or at + MESSAGE_INDEX_HEAD.size + entries_length != end
    ):
        raise RecordError("a message index record is damaged")
    count = entries_length // 8
    return channel_id, struct.unpack_from(f"<{count}Q", data, at + MESSAGE_INDEX_HEAD.size)


class Attachment(NamedTuple):
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes


def parse_attachment(record: bytes) -> Attachment:
    """The attachment record ``record`` (opcode and length included), its CRC checked where
    written (0: none). `RecordError` when it is cut short, not an attachment, or fails its CRC
    (the message says which)."""
    try:
        opcode, length, log_time, create_time = ATTACHMENT_HEAD.unpack_from(record, 0)
        if opcode != OP_ATTACHMENT or length + RECORD_HEAD.size != len(record):
            raise RecordError("no attachment record there")
        at = ATTACHMENT_HEAD.size
        texts = []
        for _text in range(2):  # name, media type
            (n,) = struct.unpack_from("<I", record, at)
            texts.append(str(record[at + 4 : at + 4 + n], "utf-8"))
            at += 4 + n
        (size,) = struct.unpack_from("<Q", record, at)
        at += 8
        data = record[at : at + size]
        (crc,) = struct.unpack_from("<I", record, at + size)
    except (struct.error, UnicodeDecodeError) as err:
        raise RecordError(f"the attachment record is cut short or damaged ({err})") from err
    if len(data) != size or (crc != 0 and zlib.crc32(record[RECORD_HEAD.size : at + size]) != crc):
        raise RecordError("the attachment fails its CRC (its bytes changed since it was written)")
    return Attachment(log_time, create_time, texts[0], texts[1], data)
