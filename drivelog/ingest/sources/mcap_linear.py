"""Read a damaged MCAP front to back, keeping every record up to the first unreadable byte.

The mcap library's `StreamReader` loses a whole chunk when the file ends inside it (it reads the
chunk's padding before yielding it), and a recorder that dies mid-write always leaves its last
chunk unfinished: with 4 MB chunks that is a second of driving. This reader parses the records
itself and salvages the complete messages at the front of a cut chunk (uncompressed, zstd or
lz4; decompressing what is there). It yields Schema, Channel and Message records and sets
`LinearReader.error` to why it stopped (None at a clean end). A complete chunk that fails its
CRC is skipped (listed in `LinearReader.skipped`) and the read goes on with the next record.

The records are walked, and chunks decompressed, by `drivelog.io.mcap_records`, the same code
the chunk reader (`drivelog.io.mcap_stream`) uses on an intact file.
"""

from __future__ import annotations

from io import BytesIO
from typing import IO, TYPE_CHECKING, Any

from drivelog.io.mcap_records import (
    MAGIC,
    MESSAGE_HEAD_BYTES,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_SCHEMA,
    RECORD_HEAD,
    RecordError,
    decompress,
    message_head,
    parse_chunk_body,
    records_crc,
    walk,
)

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = ["MAGIC", "LinearReader"]


def _read_errors() -> tuple[type[BaseException], ...]:
    import struct

    from mcap.exceptions import McapError

    errors: list[type[BaseException]] = [ValueError, struct.error, EOFError, RuntimeError]
    errors.append(McapError)
    return tuple(errors)


class LinearReader:
    """Records of an MCAP stream in file order, as far as they can be read."""

    def __init__(self, stream: IO[bytes], size_bytes: int) -> None:
        self._stream = stream
        self._size = size_bytes
        self.error: str | None = None
        self.skipped: list[Any] = []  # `DamageError` of each complete chunk failing its CRC
        self._at = 0  # where the record being read starts

    def _record(self, opcode: int, data: bytes | memoryview, at: int, end: int) -> Any:
        """The Schema, Channel or Message record ``data[at:end]`` (found by `walk`)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Message, Schema

        if opcode == OP_MESSAGE:
            channel_id, sequence, log_time, publish_time = message_head(data, at)
            return Message(
                channel_id=channel_id,
                log_time=log_time,
                data=bytes(data[at + MESSAGE_HEAD_BYTES : end]),
                publish_time=publish_time,
                sequence=sequence,
            )
        stream = ReadDataStream(BytesIO(bytes(data[at + RECORD_HEAD.size : end])))
        return Channel.read(stream) if opcode == OP_CHANNEL else Schema.read(stream)

    def _records_in(self, data: bytes | memoryview) -> Iterator[Any]:
        """Records inside a chunk's (maybe partial) data; stops at the first incomplete one."""
        try:
            for opcode, at, end in walk(data):
                if opcode in (OP_MESSAGE, OP_CHANNEL, OP_SCHEMA):
                    yield self._record(opcode, data, at, end)
        except RecordError:
            self.error = self.error or "the file ends inside a chunk"

    def _chunk(self, body: bytes, complete: bool) -> Iterator[Any]:
        try:
            chunk = parse_chunk_body(body, partial=True)  # a damaged data length: what is there
        except RecordError:
            self.error = "the file ends inside a chunk header"
            return
        if not complete:
            self.error = "the file ends inside a chunk"
        data = body[chunk.data_start : chunk.data_end]
        size = chunk.uncompressed_size
        try:
            records = decompress(chunk.compression, data, size, partial=not complete)
        except RecordError:
            if not complete or chunk.crc == 0:
                raise
            records = b""  # a complete chunk that does not decompress fails its CRC below
        if (
            complete
            and chunk.crc != 0
            and (len(records) != size or records_crc(records) != chunk.crc)
        ):
            from drivelog.io.mcap_stream import DamageError

            self.skipped.append(
                DamageError(
                    self._at,
                    self._at + RECORD_HEAD.size + len(body),
                    "the chunk fails its CRC (its bytes changed since it was written)",
                    chunk.start_ns,
                    chunk.end_ns,
                )
            )
            return
        yield from self._records_in(records)

    def records(self) -> Iterator[Any]:
        """Schema, Channel and Message records, in file order."""
        read = self._stream.read
        self._stream.seek(0)
        if read(len(MAGIC)) != MAGIC:
            self.error = "not an MCAP file (no magic bytes)"
            return
        while True:
            self._at = self._stream.tell()
            head = read(RECORD_HEAD.size)
            if len(head) < RECORD_HEAD.size:
                self.error = "the file ends mid-record" if head else "the file has no footer"
                return
            opcode, length = RECORD_HEAD.unpack(head)
            # a damaged length must not ask for more than the file holds
            body = read(min(length, max(self._size - self._stream.tell(), 0)))
            complete = len(body) == length
            try:
                if opcode == OP_CHUNK:
                    yield from self._chunk(body, complete)
                elif not complete:
                    self.error = "the file ends mid-record"
                elif opcode in (OP_MESSAGE, OP_CHANNEL, OP_SCHEMA):
                    yield self._record(opcode, head + body, 0, len(head) + len(body))
                elif opcode in (OP_FOOTER, OP_DATA_END):
                    return  # the summary follows: a reader with a summary was used already
            except _read_errors() as err:
                self.error = f"an unreadable record ({type(err).__name__}: {err})"[:200]
                return
            if self.error is not None:
                return
