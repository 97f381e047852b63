"""Stream an indexed MCAP file's messages chunk by chunk, holding one chunk in memory.

Why not ``SeekingReader.iter_messages``: with ``log_time_order=False`` it queues every chunk's
messages behind the remaining chunk indexes, so the whole file is in memory before the first
message is yielded (mcap 1.6); with ``log_time_order=True`` it streams but pays a heap comparison
per message. Files whose chunks follow each other in time (every recorder writes them so) are in
time order chunk by chunk already: `iter_chunked` reads them that way.

Integrity: every chunk read is checked against what the format lets a reader check: its CRC (the
writer's CRC32 of the chunk's records; CRC32 runs at GB/s, ``bench/integrity.py`` measures the cost
on a drive log), its record header against its chunk index (times, sizes, compression), and every
record length inside it. A chunk that fails raises `DamageError`, which names the byte range and
the log times the chunk held; a caller that can go on passes ``on_damage`` and the chunk is skipped.
`check_summary` verifies the summary section's CRC (the footer's); ``check_indexes`` also compares
each chunk's message index records with the messages the chunk holds (`drivelog doctor`).
"""

from __future__ import annotations

import zlib
from typing import IO, TYPE_CHECKING, Any

from mcap.exceptions import McapError

from drivelog.errors import DriveLogFileError
from drivelog.io.mcap_records import (
    CHUNK_HEAD,
    DATA_END,
    FOOTER,
    MAGIC,
    MESSAGE_HEAD,
    MESSAGE_HEAD_BYTES,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    RECORD_HEAD,
    RecordError,
    decompress,
    message_head,
    message_index_entries,
    parse_chunk_body,
    records_crc,
    walk,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Iterator


class DamageError(McapError, DriveLogFileError):
    """A part of an MCAP file that fails an integrity check: bytes ``[start, end)`` of the file,
    holding messages logged ``start_ns..end_ns`` (from the chunk index; None when unknown).

    An `McapError` (readers that recover catch those) and a `DriveLogFileError` (a caller that lets
    it through still gives a one-line error: the file, where, what)."""

    def __init__(
        self, start: int, end: int, what: str, start_ns: int | None, end_ns: int | None
    ) -> None:
        self.start = start
        self.end = end
        self.what = what
        self.start_ns = start_ns
        self.end_ns = end_ns
        self.path: str | None = None  # the file, where the stream knows its name
        super().__init__(self.describe())

    def __str__(self) -> str:
        where = f"{self.path}: " if self.path else ""
        return f"{where}damaged: {self.describe()}; `drivelog doctor` lists all the damage"

    def describe(self, origin_ns: int | None = None) -> str:
        """One line: the byte range, the log times it held (seconds after ``origin_ns`` when
        given, else absolute nanoseconds) and what is wrong."""
        where = f"bytes {self.start}..{self.end - 1}"
        if self.start_ns is not None and self.end_ns is not None:
            if origin_ns is not None:
                a = (self.start_ns - origin_ns) / 1e9
                b = (self.end_ns - origin_ns) / 1e9
                where += f" (messages logged {a:.3f}..{b:.3f} s into the recording)"
            else:
                where += f" (messages logged {self.start_ns}..{self.end_ns} ns)"
        return f"{where}: {self.what}"


def _damage(index: Any, what: str) -> DamageError:
    start = int(index.chunk_start_offset)
    return DamageError(
        start,
        start + int(index.chunk_length),
        what,
        int(index.message_start_time),
        int(index.message_end_time),
    )


def check_summary(stream: IO[bytes], size: int) -> DamageError | None:
    """Whether the summary section and footer pass the footer's CRC (None: they do, or the file
    carries no summary CRC). The footer is the 29-byte record before the closing magic."""
    footer_at = size - len(MAGIC) - FOOTER.size
    if footer_at < len(MAGIC):
        return DamageError(0, size, "the file is too short to hold an MCAP footer", None, None)
    stream.seek(footer_at)
    tail = stream.read(FOOTER.size + len(MAGIC))
    problem = None
    if len(tail) < FOOTER.size + len(MAGIC) or tail[FOOTER.size :] != MAGIC:
        problem = "the footer or the closing magic bytes are damaged"
    else:
        opcode, length, summary_start, _offsets, crc = FOOTER.unpack_from(tail, 0)
        start = summary_start or footer_at
        if opcode != OP_FOOTER or length != 20 or start > footer_at:
            problem = "the footer record is damaged"
        elif crc != 0:
            stream.seek(start)
            covered = stream.read(footer_at - start)
            if zlib.crc32(tail[: FOOTER.size - 4], zlib.crc32(covered)) != crc:
                return DamageError(
                    start, size, "the summary section (the file's index) fails its CRC", None, None
                )
    return None if problem is None else DamageError(footer_at, size, problem, None, None)


def chunks_in_time_order(summary: Any, slack_ns: int = 0) -> bool:
    """Whether reading chunks in file order gives messages in log-time order (within
    ``slack_ns``): each chunk starts no earlier than every message before it."""
    latest: int | None = None
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if latest is not None and index.message_start_time < latest - slack_ns:
            return False
        latest = index.message_end_time if latest is None else max(latest, index.message_end_time)
    return True


def check_data_section(stream: IO[bytes], size: int) -> DamageError | None:
    """Whether the data section passes the data end record's CRC (None: it does, or the file
    carries none: drivelog's writer, like the mcap library's, writes 0). The CRC covers every
    byte from the file's start to the data end record, so this reads the whole data section
    once, where the CRC is present. Call after `check_summary` passed."""
    footer_at = size - len(MAGIC) - FOOTER.size
    stream.seek(footer_at)
    _op, _length, summary_start, _offsets, _crc = FOOTER.unpack(stream.read(FOOTER.size))
    data_end = (summary_start or footer_at) - DATA_END.size
    if data_end < len(MAGIC):
        return DamageError(0, size, "the data end record is missing", None, None)
    stream.seek(data_end)
    opcode, length, crc = DATA_END.unpack(stream.read(DATA_END.size))
    if opcode != OP_DATA_END or length != 4:
        return DamageError(
            data_end, data_end + DATA_END.size, "the data end record is damaged", None, None
        )
    if crc == 0:
        return None
    stream.seek(0)
    value = 0
    left = data_end
    while left > 0:
        block = stream.read(min(left, 8 << 20))
        if not block:
            break
        value = zlib.crc32(block, value)
        left -= len(block)
    if value != crc:
        return DamageError(0, data_end, "the data section fails its CRC", None, None)
    return None


def iter_chunked(
    stream: IO[bytes],
    summary: Any,
    *,
    topics: Collection[str] | None = None,
    start_ns: int | None = None,
    stop_ns: int | None = None,
    validate_crcs: bool = True,
    views: bool = False,
    on_damage: Callable[[DamageError], None] | None = None,
    check_indexes: bool = False,
    verified: set[int] | None = None,
) -> Iterator[tuple[Any, Any]]:
    """(channel, message) for every message of ``topics`` (all when None) with log time in
    ``[start_ns, stop_ns)``, chunk by chunk in file order, messages of a chunk in the order they
    were written.

    Chunks holding none of the topics (by their message indexes) or none of the time range are
    not read. ``summary`` is the file's summary (``SeekingReader.get_summary()``). Messages are
    ``mcap.records.Message``; with ``views`` their ``data`` is a memoryview into the chunk (no
    copy; it keeps the chunk alive while held), else bytes.

    Each chunk is read with one call and its records are walked with ``struct`` in place (the
    mcap library reads every field of every record through a stream object, and copies each
    payload). A chunk that fails its CRC (``validate_crcs``), disagrees with its chunk index or
    does not parse raises `DamageError` before any of its messages is yielded (after some, for a
    record that runs past its chunk's end in a chunk without a CRC); with ``on_damage`` the chunk
    is reported to it and skipped instead. ``check_indexes`` also reads each chunk's message
    index records and checks that they list exactly the chunk's messages. ``verified``: start
    offsets of chunks whose CRC passed before (in this open file); their CRC is not computed
    again, and every chunk that passes is added.
    """
    from mcap.records import Message

    channels = summary.channels
    wanted = None if topics is None else {cid for cid, ch in channels.items() if ch.topic in topics}
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        offsets = index.message_index_offsets
        if wanted is not None and offsets and wanted.isdisjoint(offsets):
            continue
        if start_ns is not None and index.message_end_time < start_ns:
            continue
        if stop_ns is not None and index.message_start_time >= stop_ns:
            continue
        try:
            offset = int(index.chunk_start_offset)
            again = verified is not None and offset in verified
            data, crc = _read_chunk(stream, index, validate_crc=validate_crcs and not again)
            if verified is not None and validate_crcs and crc != 0:
                verified.add(offset)
            if check_indexes:
                check_message_indexes(stream, index, data)
            elif validate_crcs and crc == 0 and not again:
                _walk(data, index)  # no CRC to rely on: every record length before any message
        except DamageError as damage:
            name = getattr(stream, "name", None)
            damage.path = name if isinstance(name, str) else None
            if on_damage is None:
                raise
            on_damage(damage)
            continue
        view = memoryview(data)
        unpack = MESSAGE_HEAD.unpack_from
        try:
            for opcode, at, end in walk(data):
                if opcode != OP_MESSAGE:
                    continue
                _op, _n, channel_id, sequence, log_time, publish_time = unpack(data, at)
                if (
                    (wanted is None or channel_id in wanted)
                    and (start_ns is None or log_time >= start_ns)
                    and (stop_ns is None or log_time < stop_ns)
                ):
                    payload = view[at + MESSAGE_HEAD_BYTES : end]
                    yield (
                        channels[channel_id],
                        Message(
                            channel_id=channel_id,
                            log_time=log_time,
                            data=payload if views else bytes(payload),  # type: ignore[arg-type]
                            publish_time=publish_time,
                            sequence=sequence,
                        ),
                    )
        except RecordError as err:
            raise _chunk_error(index, f"{err} of the chunk") from err


def _chunk_error(index: Any, what: str) -> DamageError:
    return _damage(index, f"the chunk is corrupt: {what}")


def _walk(data: bytes | memoryview, index: Any) -> dict[int, list[int]]:
    """Every record of a chunk's data, by length: channel -> [log time, offset, ...] of its
    messages (a message index's entries). `DamageError` where a record runs past the end."""
    found: dict[int, list[int]] = {}
    try:
        for opcode, at, _end in walk(data):
            if opcode == OP_MESSAGE:
                channel_id, _seq, log_time, _pub = message_head(data, at)
                entries = found.setdefault(channel_id, [])
                entries.append(log_time)
                entries.append(at)
    except RecordError as err:
        raise _chunk_error(index, f"{err} of the chunk") from err
    return found


def check_message_indexes(stream: IO[bytes], index: Any, data: bytes | memoryview) -> None:
    """The message index records after a chunk list exactly its messages (log time and offset
    per channel, where the chunk index says they lie); `DamageError` naming them if not."""
    found = _walk(data, index)
    if not index.message_index_offsets and not index.message_index_length:
        return  # a file written without message indexes
    start = int(index.chunk_start_offset) + int(index.chunk_length)
    stream.seek(start)
    raw = stream.read(int(index.message_index_length))
    end = start + int(index.message_index_length)

    def bad(what: str) -> DamageError:
        return DamageError(
            start, end, what, int(index.message_start_time), int(index.message_end_time)
        )

    if len(raw) < index.message_index_length:
        raise bad("the file ends inside the chunk's message indexes")
    listed: dict[int, list[int]] = {}
    try:
        for _opcode, at, end_at in walk(raw):
            channel_id, entries = message_index_entries(raw, at, end_at)
            if index.message_index_offsets.get(channel_id) != start + at:
                raise bad(f"channel {channel_id}'s message index is not where the chunk index says")
            listed[channel_id] = list(entries)
    except RecordError as err:
        raise bad(str(err).replace("the end", "its end")) from err
    if listed != found:
        raise bad("the message indexes do not list the chunk's messages")


def read_chunk_records(
    stream: IO[bytes], index: Any, *, validate_crc: bool = True
) -> bytes | memoryview:
    """The records of the chunk that ``index`` (a ``ChunkIndex``) points at, decompressed: one
    read of the whole chunk record; no copy for an uncompressed chunk beyond that read.
    `DamageError` when the chunk disagrees with its index, does not decompress to its size or
    (``validate_crc``) fails its CRC."""
    return _read_chunk(stream, index, validate_crc=validate_crc)[0]


def _read_chunk(
    stream: IO[bytes], index: Any, *, validate_crc: bool
) -> tuple[bytes | memoryview, int]:
    """`read_chunk_records` and the chunk's CRC field (0: written without one)."""
    stream.seek(index.chunk_start_offset)
    record = stream.read(index.chunk_length)
    if len(record) < index.chunk_length:
        raise _damage(index, "the file ends inside this chunk (truncated)")
    if len(record) < CHUNK_HEAD.size + 4 or record[0] != OP_CHUNK:
        raise _chunk_error(index, "no chunk record at its index's offset")
    _op, length, start, end, size, crc = CHUNK_HEAD.unpack_from(record, 0)
    if (
        length + 9 != index.chunk_length
        or start != index.message_start_time
        or end != index.message_end_time
        or size != index.uncompressed_size
    ):
        raise _chunk_error(index, "its record header disagrees with its chunk index")
    body = memoryview(record)[RECORD_HEAD.size :]
    try:
        chunk = parse_chunk_body(body)
        data = decompress(chunk.compression, body[chunk.data_start : chunk.data_end], size)
    except RecordError as err:
        raise _chunk_error(index, str(err)) from err
    if validate_crc and crc != 0 and records_crc(data) != crc:
        raise _damage(index, "the chunk fails its CRC (its bytes changed since it was written)")
    return data, crc


class StockWriter:
    """The mcap library's ``Writer`` (its defaults: chunked, every index, schemas and channels
    repeated in the summary, statistics, summary offsets, CRCs) behind the interface drive logs
    are written through.

    ``data_crc``: also write the data section's CRC in the data end record (``enable_data_crcs``),
    which covers what no chunk CRC does (the metadata records, message indexes, chunk headers), so
    `drivelog doctor` verifies every byte. `add_message_parts` joins a message's parts (one copy
    more than writing them in place; ``bench/ingest.py`` measures what that costs end to end).
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        chunk_size: int,
        compression: str = "none",
        data_crc: bool = False,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        kinds = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4}
        kinds["zstd"] = CompressionType.ZSTD
        if compression not in kinds:
            raise ValueError(f"unknown chunk compression {compression!r}")
        self._writer = Writer(
            stream,
            chunk_size=chunk_size,
            compression=kinds[compression],
            enable_data_crcs=data_crc,
        )

    def start(self, *, profile: str = "", library: str = "") -> None:
        self._writer.start(profile=profile, library=library)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id: int = self._writer.register_schema(name, encoding, data)
        return schema_id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        channel_id: int = self._writer.register_channel(
            topic, message_encoding, schema_id, dict(metadata or {})
        )
        return channel_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0) -> None:
        """An attachment record (between chunks), listed in the summary's attachment index."""
        self._writer.add_attachment(0, log_time, name, media_type, data)

    def add_message(
        self,
        channel_id: int,
        log_time: int,
        data: bytes | bytearray | memoryview,
        publish_time: int,
        sequence: int = 0,
    ) -> None:
        self._writer.add_message(channel_id, log_time, bytes(data), publish_time, sequence)

    def add_message_parts(
        self,
        channel_id: int,
        log_time: int,
        publish_time: int,
        sequence: int,
        parts: tuple[bytes | bytearray | memoryview, ...],
    ) -> None:
        """One message whose data is the concatenation of ``parts``."""
        self._writer.add_message(channel_id, log_time, b"".join(parts), publish_time, sequence)

    def finish(self) -> None:
        """Write the last chunk, the data end and the summary (the stream stays open)."""
        self._writer.finish()  # type: ignore[no-untyped-call]
