"""`iter_chunked` reads what mcap reads; `StockWriter` is the mcap Writer; the fork that
`bench/ingest.py` compares it with writes the same bytes."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.writer import CompressionType, Writer

from bench._mcap_fork import ChunkedWriter
from drivelog.io.mcap_stream import StockWriter, iter_chunked

COMPRESSIONS = {
    "none": CompressionType.NONE,
    "lz4": CompressionType.LZ4,
    "zstd": CompressionType.ZSTD,
}

_messages = st.lists(
    st.tuples(
        st.integers(min_value=0, max_value=3),  # channel (index into the registered ones)
        st.integers(min_value=0, max_value=2**63 - 1),  # log time
        st.binary(max_size=300),
        st.integers(min_value=0, max_value=2**63 - 1),  # publish time
        st.integers(min_value=0, max_value=2**32 - 1),  # sequence
        st.booleans(),  # a metadata record before this message
    ),
    max_size=40,
)


def _write(writer: Any, channels: int, messages: list[Any], *, parts: bool = False) -> None:
    writer.start(profile="test", library="lib/1")
    schema = writer.register_schema("s", "jsonschema", b'{"type":"object"}')
    ids = [
        writer.register_channel(
            f"/t{k}", "json", schema if k % 2 else 0, {"k": str(k)} if k else {}
        )
        for k in range(channels)
    ]
    for k, (channel, log, data, publish, sequence, meta) in enumerate(messages):
        if meta:
            writer.add_metadata(f"m{k}", {"a": "b", "k": str(k)})
        cid = ids[channel % channels]
        if parts:
            writer.add_message_parts(cid, log, publish, sequence, (data[:7], memoryview(data[7:])))
        else:
            writer.add_message(cid, log, data, publish, sequence)
    writer.finish()


@settings(max_examples=60, deadline=None)
@given(
    compression=st.sampled_from(sorted(COMPRESSIONS)),
    chunk_size=st.sampled_from([0, 64, 1000, 1 << 20]),
    channels=st.integers(min_value=1, max_value=4),
    messages=_messages,
    parts=st.booleans(),
    crc=st.booleans(),
)
def test_the_bench_fork_writes_the_mcap_writers_bytes(
    compression: str, chunk_size: int, channels: int, messages: list[Any], parts: bool, crc: bool
) -> None:
    """So `bench/ingest.py` compares two writers of the same file."""
    theirs, ours = io.BytesIO(), io.BytesIO()
    _write(
        Writer(
            theirs,
            chunk_size=chunk_size,
            compression=COMPRESSIONS[compression],
            enable_data_crcs=crc,
        ),
        channels,
        messages,
    )
    _write(
        ChunkedWriter(ours, chunk_size=chunk_size, compression=compression, data_crc=crc),
        channels,
        messages,
        parts=parts,
    )
    assert ours.getvalue() == theirs.getvalue()


@settings(max_examples=60, deadline=None)
@given(
    compression=st.sampled_from(sorted(COMPRESSIONS)),
    chunk_size=st.sampled_from([0, 200, 1 << 20]),
    messages=_messages,
    topics=st.sampled_from([None, ["/t0"], ["/t1", "/t2"]]),
    window=st.tuples(
        st.none() | st.integers(min_value=0, max_value=2**63),
        st.none() | st.integers(min_value=0, max_value=2**63),
    ),
    views=st.booleans(),
)
def test_iter_chunked_reads_what_the_mcap_reader_reads(
    compression: str,
    chunk_size: int,
    messages: list[Any],
    topics: list[str] | None,
    window: tuple[int | None, int | None],
    views: bool,
) -> None:
    stream = io.BytesIO()
    _write(StockWriter(stream, chunk_size=chunk_size, compression=compression), 3, messages)
    stream.seek(0)
    reader = SeekingReader(stream)
    start, stop = window
    if start is not None and stop is not None and stop < start:
        start, stop = stop, start
    expected = [
        (c.topic, m.log_time, m.publish_time, m.sequence, m.data)
        for _s, c, m in reader.iter_messages(
            topics=topics, starting_at=start, ending_before=stop, log_time_order=False
        )
    ]
    got = [
        (c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
        for c, m in iter_chunked(
            stream, reader.get_summary(), topics=topics, start_ns=start, stop_ns=stop, views=views
        )
    ]
    assert got == expected


def test_a_corrupt_chunk_raises_an_mcap_error() -> None:
    stream = io.BytesIO()
    _write(StockWriter(stream, chunk_size=0), 1, [(0, 1, b"x" * 50, 1, 0, False)] * 3)
    stream.seek(0)
    summary = SeekingReader(stream).get_summary()
    assert summary is not None
    data = bytearray(stream.getvalue())
    at = summary.chunk_indexes[1].chunk_start_offset + 9 + 8 + 8 + 8 + 4
    data[at : at + 4] = b"\xff" * 4  # the compression name's length
    with pytest.raises(McapError, match="is corrupt: its compression name runs past its end"):
        list(iter_chunked(io.BytesIO(bytes(data)), summary))
    with pytest.raises(McapError, match="the file ends inside this chunk"):
        list(iter_chunked(io.BytesIO(stream.getvalue()[: at + 20]), summary))


def test_the_data_section_crc_is_checked_where_present() -> None:
    import struct
    import zlib

    from drivelog.io.mcap_stream import check_data_section, check_summary

    stream = io.BytesIO()
    _write(StockWriter(stream, chunk_size=64), 2, [(0, 5, b"abc" * 9, 5, 1, False)] * 6)
    data = bytearray(stream.getvalue())
    assert check_data_section(io.BytesIO(bytes(data)), len(data)) is None  # written as 0
    footer = len(data) - 8 - 29
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    data_end = summary_start - 13
    assert data[data_end] == 0x0F
    struct.pack_into("<I", data, data_end + 9, zlib.crc32(data[:data_end]))
    assert check_data_section(io.BytesIO(bytes(data)), len(data)) is None
    assert check_summary(io.BytesIO(bytes(data)), len(data)) is None  # (outside the summary)
    data[data_end // 2] ^= 0x04
    damage = check_data_section(io.BytesIO(bytes(data)), len(data))
    assert damage is not None
    assert damage.describe() == f"bytes 0..{data_end - 1}: the data section fails its CRC"


def test_chunk_damage_is_skipped_when_asked_and_named_otherwise() -> None:
    from drivelog.io.mcap_stream import DamageError

    stream = io.BytesIO()
    messages = [(0, 10 * k, b"payload-%d" % k, 10 * k, k, False) for k in range(9)]
    _write(StockWriter(stream, chunk_size=40), 1, messages)
    summary = SeekingReader(io.BytesIO(stream.getvalue())).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    bad = chunks[1]
    data = bytearray(stream.getvalue())
    data[bad.chunk_start_offset + bad.chunk_length - 3] ^= 0x20  # a payload byte
    with pytest.raises(DamageError, match="the chunk fails its CRC") as raised:
        list(iter_chunked(io.BytesIO(bytes(data)), summary))
    assert (raised.value.start, raised.value.end) == (
        bad.chunk_start_offset,
        bad.chunk_start_offset + bad.chunk_length,
    )
    skipped: list[DamageError] = []
    kept = [
        m.sequence
        for _c, m in iter_chunked(io.BytesIO(bytes(data)), summary, on_damage=skipped.append)
    ]
    assert [d.start for d in skipped] == [bad.chunk_start_offset]
    lost = {m.sequence for _c, m in iter_chunked(io.BytesIO(stream.getvalue()), summary)} - set(
        kept
    )
    assert lost
    assert all(bad.message_start_time <= 10 * k <= bad.message_end_time for k in lost)
    assert len(list(iter_chunked(io.BytesIO(bytes(data)), summary, validate_crcs=False))) == 9


@settings(max_examples=30, deadline=None)
@given(
    compression=st.sampled_from(sorted(COMPRESSIONS)),
    chunk_size=st.sampled_from([0, 64, 1000, 1 << 20]),
    messages=_messages,
)
def test_the_data_section_crc_written_is_what_a_reader_computes(
    compression: str, chunk_size: int, messages: list[Any]
) -> None:
    import struct
    import zlib

    from drivelog.io.mcap_stream import check_data_section

    plain, with_crc = io.BytesIO(), io.BytesIO()
    _write(StockWriter(plain, chunk_size=chunk_size, compression=compression), 2, messages)
    _write(
        StockWriter(with_crc, chunk_size=chunk_size, compression=compression, data_crc=True),
        2,
        messages,
    )
    data = with_crc.getvalue()
    footer = len(data) - 8 - 29
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    data_end = summary_start - 13
    (crc,) = struct.unpack_from("<I", data, data_end + 9)
    assert crc == zlib.crc32(data[:data_end])
    assert check_data_section(io.BytesIO(data), len(data)) is None
    # the same bytes as without, but the data end's CRC (and the summary CRC covering it)
    assert data[:data_end] == plain.getvalue()[:data_end]
    assert list(SeekingReader(io.BytesIO(data), validate_crcs=True).iter_messages()) is not None


def test_crc32_combine_equals_the_crc_of_the_concatenation() -> None:
    import zlib

    from bench._mcap_fork import crc32_combine

    rng = np.random.default_rng(0)
    for length in (0, 1, 3, 255, 4096, 1 << 20, 4_194_331):
        a = rng.bytes(int(rng.integers(0, 2000)))
        b = rng.bytes(length)
        assert crc32_combine(zlib.crc32(a), zlib.crc32(b), len(b)) == zlib.crc32(a + b)
