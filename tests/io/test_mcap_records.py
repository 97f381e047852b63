"""One record walker (`drivelog.io.mcap_records`) under both readers: the chunk reader
(`iter_chunked`, with its index checks) and the salvage reader (`LinearReader`) give exactly the
messages the mcap library's reader gives, for files written by other writers (Go and C++ mcap,
tests/fixtures/mcap-conformance/) and by drivelog's own, and the salvage reader keeps the whole
messages in front of a cut."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import pytest

from drivelog.ingest.sources.mcap_linear import LinearReader
from drivelog.io import mcap_records
from drivelog.io.mcap_records import RecordError, decompress, parse_attachment, walk
from drivelog.io.mcap_stream import check_data_section, check_summary, iter_chunked
from tests.factories import make_drive_log

OTHERS = Path(__file__).resolve().parents[1] / "fixtures" / "mcap-conformance"
OTHER_FILES = sorted(OTHERS.glob("*.mcap"))

Row = tuple[str, int, int, int, bytes]  # topic, log time, publish time, sequence, data


def _library_messages(path: Path) -> list[Row]:
    """Every message as the mcap library's stream reader reads it, in file order (its
    seeking reader needs the channels repeated in the summary, which not every file has)."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    rows: list[Row] = []
    with path.open("rb") as stream:
        for record in StreamReader(stream, skip_magic=False).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                rows.append(
                    (
                        topics[record.channel_id],
                        record.log_time,
                        record.publish_time,
                        record.sequence,
                        bytes(record.data),
                    )
                )
    return rows


def _chunked_messages(path: Path) -> list[Row]:
    from mcap.reader import SeekingReader

    with path.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
        assert summary is not None
        return [
            (c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
            for c, m in iter_chunked(stream, summary, check_indexes=True)
        ]


def _salvaged_messages(data: bytes) -> tuple[list[Row], LinearReader]:
    from mcap.records import Channel, Message

    reader = LinearReader(io.BytesIO(data), len(data))
    topics: dict[int, str] = {}
    rows: list[Row] = []
    for record in reader.records():
        if isinstance(record, Channel):
            topics[record.id] = record.topic
        elif isinstance(record, Message):
            rows.append(
                (
                    topics[record.channel_id],
                    record.log_time,
                    record.publish_time,
                    record.sequence,
                    bytes(record.data),
                )
            )
    return rows, reader


@pytest.fixture(scope="module")
def own(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A drive log written by drivelog (many small chunks would need a custom chunk size; the
    factory's 30 frames of 84x47 stereo fit one chunk: the walker sees every record kind)."""
    path = tmp_path_factory.mktemp("own") / "own.mcap"
    return make_drive_log(path=path, n_frames=30, width=84, height=47)


def test_the_fixtures_come_from_other_writers() -> None:
    """Go and C++ mcap (rosbag2's files); the foxglove/mcap conformance files, whose bytes are
    pinned by the SHA-256 of their Git LFS pointers (the README lists them)."""
    import hashlib

    from mcap.reader import make_reader

    libraries = set()
    for path in OTHER_FILES:
        with path.open("rb") as stream:
            libraries.add(make_reader(stream).get_header().library)
    assert {"mcap go #(devel)", "libmcap 0.8.0", "libmcap 1.1.0"} <= libraries
    readme = (OTHERS / "README.md").read_text()
    conformance = [p for p in OTHER_FILES if "-" in p.stem]
    assert len(conformance) == 5
    for path in conformance:
        assert hashlib.sha256(path.read_bytes()).hexdigest() in readme, path.name


@pytest.mark.parametrize("path", OTHER_FILES, ids=[p.name for p in OTHER_FILES])
def test_both_readers_read_other_writers_files_as_the_library_does(path: Path) -> None:
    from mcap.reader import SeekingReader

    expected = _library_messages(path)
    with path.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
    assert summary is not None
    if summary.chunk_indexes and summary.channels:
        # the chunk reader reads indexed chunks of files that list their channels in the summary
        # (as drive logs do); the others are read by the salvage reader only
        assert _chunked_messages(path) == expected
    salvaged, reader = _salvaged_messages(path.read_bytes())
    assert salvaged == expected
    assert reader.error is None
    assert reader.skipped == []
    with path.open("rb") as stream:
        size = path.stat().st_size
        assert check_summary(stream, size) is None
        assert check_data_section(stream, size) is None


def test_an_attachment_another_writer_wrote_parses() -> None:
    from mcap.reader import make_reader

    path = OTHERS / "OneAttachment-ax-st-sum.mcap"
    data = path.read_bytes()
    with path.open("rb") as stream:
        reader = make_reader(stream)
        (expected,) = list(reader.iter_attachments())
        summary = reader.get_summary()
    assert summary is not None
    (index,) = summary.attachment_indexes
    got = parse_attachment(data[index.offset : index.offset + index.length])
    assert got == (
        expected.log_time,
        expected.create_time,
        expected.name,
        expected.media_type,
        bytes(expected.data),
    )


def test_both_readers_read_drivelogs_own_file_as_the_library_does(own: Path) -> None:
    expected = _library_messages(own)
    assert len(expected) == 30 * 3  # two images and a control per frame
    assert _chunked_messages(own) == expected
    salvaged, reader = _salvaged_messages(own.read_bytes())
    assert salvaged == expected
    assert reader.error is None


@pytest.mark.parametrize("path", [*OTHER_FILES, None], ids=[*(p.name for p in OTHER_FILES), "own"])
def test_a_cut_file_salvages_the_whole_messages_before_the_cut(
    path: Path | None, own: Path
) -> None:
    """Cut anywhere, the salvage reader gives a prefix of the messages and says why it stopped;
    for an uncompressed chunk, the messages come back one by one as the cut moves on."""
    path = own if path is None else path
    data = path.read_bytes()
    expected = _library_messages(path)
    if not expected:
        pytest.skip("no messages to salvage")
    compressed = path.name == "talker.mcap"
    step = max(len(data) // 40, 1)
    lengths = set()
    for cut in range(8, len(data) - 1, step):
        salvaged, reader = _salvaged_messages(data[:cut])
        assert salvaged == expected[: len(salvaged)], cut
        # a cut inside the summary leaves the data section whole: nothing lost, nothing to say
        assert reader.error is not None or salvaged == expected, cut
        lengths.add(len(salvaged))
    if not compressed:
        assert len(lengths) > 3  # the messages come back one by one as the cut moves on


def test_a_flipped_chunk_is_skipped_by_the_salvage_reader_and_named_by_the_chunk_reader(
    tmp_path: Path,
) -> None:
    from mcap.reader import SeekingReader

    from drivelog.io.mcap_stream import DamageError

    source = OTHERS / "talker.mcap"  # a zstd chunk with a CRC
    with source.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
    assert summary is not None
    (chunk,) = summary.chunk_indexes
    data = bytearray(source.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 20] ^= 0x01
    salvaged, reader = _salvaged_messages(bytes(data))
    assert salvaged == []
    assert len(reader.skipped) == 1
    assert reader.skipped[0].start == chunk.chunk_start_offset
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    with broken.open("rb") as stream, pytest.raises(DamageError, match="chunk"):
        list(iter_chunked(stream, summary))


def test_walk_yields_whole_records_then_names_the_cut() -> None:
    record = mcap_records.MESSAGE_HEAD.pack(mcap_records.OP_MESSAGE, 22 + 3, 1, 0, 5, 5) + b"abc"
    other = mcap_records.RECORD_HEAD.pack(0x30, 2) + b"xy"  # an opcode the walker passes over
    data = record + other + record
    assert [op for op, _a, _e in walk(data)] == [mcap_records.OP_MESSAGE, 0x30, 5]
    walker = walk(data[:-1])
    assert [next(walker)[0], next(walker)[0]] == [mcap_records.OP_MESSAGE, 0x30]
    with pytest.raises(RecordError, match="runs past the end"):
        next(walker)
    short = mcap_records.RECORD_HEAD.pack(mcap_records.OP_MESSAGE, 4) + b"abcd"
    with pytest.raises(RecordError, match="shorter than its header"):
        list(walk(short))


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_decompress_whole_and_partial(compression: str) -> None:
    import lz4.frame  # type: ignore[import-untyped]
    import zstandard

    records = bytes(range(256)) * 64
    packed: Any = (
        zstandard.compress(records) if compression == "zstd" else lz4.frame.compress(records)
    )
    assert bytes(decompress(compression, packed, len(records))) == records
    with pytest.raises(RecordError, match="expected"):
        decompress(compression, packed, len(records) + 1)
    front = decompress(compression, packed[: len(packed) // 2], len(records), partial=True)
    assert records.startswith(bytes(front))


def test_an_attachment_round_trips_and_a_flip_fails_its_crc() -> None:
    from mcap.writer import Writer

    out = io.BytesIO()
    writer = Writer(out)
    writer.start()
    writer.add_attachment(7, 9, "table.npy", "application/x-npy", b"\x93NUMPY-ish")
    writer.finish()  # type: ignore[no-untyped-call]
    from mcap.reader import SeekingReader

    out.seek(0)
    summary = SeekingReader(out).get_summary()
    assert summary is not None
    (index,) = summary.attachment_indexes
    data = out.getvalue()
    record = data[index.offset : index.offset + index.length]
    attachment = parse_attachment(record)
    assert attachment == (9, 7, "table.npy", "application/x-npy", b"\x93NUMPY-ish")
    flipped = bytearray(record)
    flipped[-6] ^= 0x01
    with pytest.raises(RecordError, match="fails its CRC"):
        parse_attachment(bytes(flipped))
    with pytest.raises(RecordError, match="cut short"):
        parse_attachment(record[:20])
