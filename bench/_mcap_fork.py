"""The MCAP writer drivelog carried until issue 14, kept here only so `bench/ingest.py` can show
what it bought over the mcap library's `Writer` (whose bytes it reproduces, with the data section's
CRC; a test in tests/io/test_mcap_stream.py checked the identity while it was the library's).

It builds records with the mcap library's private `RecordBuilder` and record classes, so it holds
only for the mcap version the bench runs with; drive logs are written by
`drivelog.io.mcap_stream.StockWriter`.
"""

from __future__ import annotations

import functools
import struct
import zlib
from typing import IO, TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from collections.abc import Sequence

_MESSAGE_HEAD: Final = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_MESSAGE_HEAD_BYTES: Final = _MESSAGE_HEAD.size  # 31
_CHUNK_HEAD: Final = struct.Struct("<BQQQQI")  # opcode, length, start, end, size, crc
_OP_MESSAGE: Final = 0x05
_OP_CHUNK: Final = 0x06
_OP_MESSAGE_INDEX: Final = 0x07
_COMPRESSION_NAMES: Final = {"none": "", "lz4": "lz4", "zstd": "zstd"}


def _gf2_times(matrix: Sequence[int], vector: int) -> int:
    out = 0
    k = 0
    while vector:
        if vector & 1:
            out ^= matrix[k]
        vector >>= 1
        k += 1
    return out


@functools.cache
def _zeros_operator(power: int) -> tuple[int, ...]:
    """The GF(2) matrix that advances a CRC32 over ``2**power`` zero bytes (zlib's method)."""
    if power == 0:
        one_bit = [0xEDB88320, *(1 << n for n in range(31))]  # one zero bit
        matrix = one_bit
        for _ in range(3):  # 8 bits: square three times
            matrix = [_gf2_times(matrix, row) for row in matrix]
        return tuple(matrix)
    half = _zeros_operator(power - 1)
    return tuple(_gf2_times(half, row) for row in half)


def crc32_combine(crc1: int, crc2: int, length2: int) -> int:
    """The CRC32 of A + B from the CRC32s of A and B and B's length (zlib's crc32_combine,
    which Python's zlib does not offer): about 30 small matrix products, whatever the length."""
    power = 0
    while length2:
        if length2 & 1:
            crc1 = _gf2_times(_zeros_operator(power), crc1)
        length2 >>= 1
        power += 1
    return crc1 ^ crc2


class ChunkedWriter:
    """An MCAP writer whose files equal the mcap ``Writer``'s byte for byte (its defaults: chunked,
    every index, schemas and channels repeated in the summary, statistics, summary offsets, CRCs;
    a test checks the identity), made for streams of large messages.

    The mcap ``Writer`` builds each message as a record object, writes it into a ``BytesIO``, then
    copies the chunk out of it, into a record and out again before the file sees it: four copies
    of every payload and half a dozen Python calls per message. This writer appends each message's
    31-byte record header and its payload (given in parts, so a caller never joins them) into one
    chunk buffer that it reuses, and hands that buffer to the stream as it is: one copy.
    Everything written once per file (header, schemas, channels, metadata, summary) goes through
    the mcap library's own record classes.

    ``data_crc``: also write the data section's CRC in the data end record (the mcap ``Writer``
    writes 0 there; with ``data_crc=False`` the bytes are the same as its). It covers what no
    chunk CRC does (the metadata records, message indexes, chunk headers), so `drivelog doctor`
    verifies every byte. An uncompressed chunk's data CRC is its chunk CRC, combined in at no
    cost (`crc32_combine`); a compressed chunk's is computed once more.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        chunk_size: int,
        compression: str = "none",
        data_crc: bool = False,
    ) -> None:
        if compression not in _COMPRESSION_NAMES:
            raise ValueError(f"unknown chunk compression {compression!r}")
        self._data_crc: int | None = 0 if data_crc else None  # CRC of all bytes written so far
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._buffer = bytearray(chunk_size + (1 << 20))
        self._used = 0  # bytes of the chunk in progress
        self._messages = 0  # messages in the chunk in progress
        self._index: dict[int, list[int]] = {}  # channel -> [log time, offset, ...] in the chunk
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._channel_counts: dict[int, int] = {}
        self._chunk_indexes: list[Any] = []
        self._metadata_indexes: list[Any] = []
        self._attachment_indexes: list[Any] = []
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._metadata_count = 0

    # -- records written once per file --------------------------------------------------------

    def _record(self, record: Any) -> bytes:
        from mcap.data_stream import RecordBuilder

        builder = RecordBuilder()
        record.write(builder)
        data: bytes = builder.end()  # type: ignore[no-untyped-call]
        return data

    def _append(self, data: bytes | bytearray | memoryview) -> int:
        """Append bytes to the chunk in progress; returns where they start."""
        at = self._used
        end = at + len(data)
        if end > len(self._buffer):
            self._buffer.extend(bytes(end - len(self._buffer) + (1 << 20)))
        self._buffer[at:end] = data
        self._used = end
        return at

    def _write(self, data: bytes | memoryview, crc: int | None = None) -> None:
        """Write to the stream, keeping the data section's CRC (``crc``: the CRC of ``data``,
        when known)."""
        self._stream.write(data)
        if self._data_crc is not None:
            if crc is None:
                self._data_crc = zlib.crc32(data, self._data_crc)
            else:
                self._data_crc = crc32_combine(self._data_crc, crc, len(data))

    def start(self, *, profile: str = "", library: str = "") -> None:
        from mcap.records import Header
        from mcap.writer import MCAP0_MAGIC

        self._write(MCAP0_MAGIC)
        self._write(self._record(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        from mcap.records import Schema

        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        self._append(self._record(schema))
        self._maybe_finish_chunk()
        return schema_id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        from mcap.records import Channel

        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels[channel_id] = channel
        self._append(self._record(channel))
        self._maybe_finish_chunk()
        return channel_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record, written at once (between chunks, as the mcap ``Writer`` does)."""
        from mcap.records import Metadata, MetadataIndex

        offset = self._stream.tell()
        record = self._record(Metadata(name=name, metadata=data))
        self._metadata_count += 1
        self._write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0) -> None:
        """An attachment record, written at once (between chunks, as the mcap ``Writer`` does)."""
        from mcap.records import Attachment, AttachmentIndex

        offset = self._stream.tell()
        attachment = Attachment(
            create_time=0, log_time=log_time, name=name, media_type=media_type, data=data
        )
        record = self._record(attachment)
        self._write(record)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=len(record),
                create_time=0,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    # -- messages -----------------------------------------------------------------------------

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        data: bytes | bytearray | memoryview,
        publish_time: int,
        sequence: int = 0,
    ) -> None:
        """One message (the mcap ``Writer.add_message`` signature)."""
        self.add_message_parts(channel_id, log_time, publish_time, sequence, (data,))

    def add_message_parts(
        self,
        channel_id: int,
        log_time: int,
        publish_time: int,
        sequence: int,
        parts: tuple[bytes | bytearray | memoryview, ...],
    ) -> None:
        """One message whose data is the concatenation of ``parts`` (copied once, never joined)."""
        size = 0
        for part in parts:
            size += len(part)
        at = self._used
        end = at + _MESSAGE_HEAD_BYTES + size
        buffer = self._buffer
        if end > len(buffer):
            buffer.extend(bytes(end - len(buffer) + (1 << 20)))
        _MESSAGE_HEAD.pack_into(
            buffer, at, _OP_MESSAGE, 22 + size, channel_id, sequence, log_time, publish_time
        )
        i = at + _MESSAGE_HEAD_BYTES
        for part in parts:
            j = i + len(part)
            buffer[i:j] = part
            i = j
        self._used = end
        entries = self._index.get(channel_id)
        if entries is None:
            self._index[channel_id] = [log_time, at]
        else:
            entries.append(log_time)
            entries.append(at)
        self._messages += 1
        if end > self._chunk_size:
            self._finish_chunk()

    def _maybe_finish_chunk(self) -> None:
        if self._used > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        """Write the chunk in progress, its message indexes, and remember its chunk index."""
        from mcap.records import ChunkIndex

        if self._messages == 0:  # (schemas and channels wait for the first message)
            return
        stream = self._stream
        index = self._index
        times = [t for entries in index.values() for t in entries[::2]]
        start, end = min(times), max(*times, 0)
        for channel_id, entries in index.items():
            self._channel_counts[channel_id] = (
                self._channel_counts.get(channel_id, 0) + len(entries) // 2
            )
        self._start_time = start if self._message_count == 0 else min(self._start_time, start)
        self._end_time = max(self._end_time, end)
        self._message_count += self._messages
        size = self._used
        compression = _COMPRESSION_NAMES[self._compression]
        with memoryview(self._buffer)[:size] as view:
            crc = zlib.crc32(view)
            data: bytes | memoryview = view
            if self._compression == "lz4":
                import lz4.frame

                data = lz4.frame.compress(view)
            elif self._compression == "zstd":
                import zstandard

                data = zstandard.compress(view)
            name = compression.encode()
            body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(data)
            offset = stream.tell()
            self._write(
                _CHUNK_HEAD.pack(_OP_CHUNK, body, start, end, size, crc)
                + struct.pack("<I", len(name))
                + name
                + struct.pack("<Q", len(data))
            )
            self._write(data, crc if data is view else None)
            compressed_size = len(data)
            del data
        index_start = stream.tell()
        offsets: dict[int, int] = {}
        records = []
        at = 0
        for channel_id, entries in index.items():
            offsets[channel_id] = index_start + at
            n = len(entries)
            record = struct.pack(
                f"<BQHI{n}Q", _OP_MESSAGE_INDEX, 6 + 8 * n, channel_id, 8 * n, *entries
            )
            records.append(record)
            at += len(record)
        self._write(b"".join(records))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=offset,
                chunk_length=9 + body,
                message_index_offsets=offsets,
                message_index_length=at,
                compression=compression,
                compressed_size=compressed_size,
                uncompressed_size=size,
            )
        )
        self._used = 0
        self._messages = 0
        self._index = {}

    # -- the end ------------------------------------------------------------------------------

    def finish(self) -> None:
        """Write the last chunk, the data end and the summary (the stream stays open)."""
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import DataEnd, Footer, Statistics, SummaryOffset
        from mcap.writer import MCAP0_MAGIC

        self._finish_chunk()
        stream = self._stream
        stream.write(self._record(DataEnd(self._data_crc or 0)))
        summary_start = stream.tell()
        builder = RecordBuilder()
        groups: list[Any] = []

        def group(opcode: int, records: Any) -> None:
            first = builder.count
            for record in records:
                record.write(builder)
            groups.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + first,
                    group_length=builder.count - first,
                )
            )

        statistics = Statistics(
            attachment_count=len(self._attachment_indexes),
            channel_count=len(self._channels),
            channel_message_counts=self._channel_counts,
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            metadata_count=self._metadata_count,
            message_start_time=self._start_time,
            message_end_time=self._end_time,
            schema_count=len(self._schemas),
        )
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + builder.count
        for offset in groups:
            offset.write(builder)
        summary = builder.end()  # type: ignore[no-untyped-call]
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start if summary else 0, offsets_start),
            crc,
        )
        stream.write(summary)
        footer = Footer(
            summary_start=summary_start if summary else 0,
            summary_offset_start=offsets_start,
            summary_crc=crc,
        )
        stream.write(self._record(footer))
        stream.write(MCAP0_MAGIC)
