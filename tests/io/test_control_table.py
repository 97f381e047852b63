"""Steering reads only steering: a drive log's control table (format version 2) lets
`DriveLogReader.controls` read a few bytes a frame, where version 1 read every chunk."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from drivelog.contracts.drive_log import CONTROL_TABLE_ATTACHMENT, CONTROL_TOPIC
from drivelog.errors import DriveLogFileError
from drivelog.io.drive_log import CameraImage, DriveLogReader, DriveLogWriter
from tests.factories import PWM, make_drive_log, steering_profile

V1 = Path(__file__).resolve().parents[1] / "fixtures" / "formats" / "drive-log-v1" / "run0.mcap"


class CountingFile(io.RawIOBase):
    """A file whose reads are counted (bytes fetched from the file, buffering included)."""

    def __init__(self, path: Path) -> None:
        self._file = path.open("rb", buffering=0)
        self.bytes_read = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def readinto(self, buffer: bytearray | memoryview) -> int:  # type: ignore[override]
        n = self._file.readinto(buffer)
        self.bytes_read += n or 0
        return n or 0

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def close(self) -> None:
        self._file.close()
        super().close()


@pytest.fixture(scope="module")
def stereo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A stereo drive log of 80 672x376 frames, as today's writer writes it."""
    steering = steering_profile([("straight", 30), ("left", 25), ("straight", 25)])
    path = tmp_path_factory.mktemp("stereo") / "stereo.mcap"
    return make_drive_log(path=path, steering_norm=steering, n_frames=80)


def rewrite(
    source: Path, path: Path, *, format_version: int = 2, lie_at: int | None = None
) -> Path:
    """``source``'s frames written again at ``format_version``; ``lie_at``: that frame's row of
    the control table made up (its /control message kept), as a faulty writer would."""
    with DriveLogReader(source) as reader:
        frames = list(reader.iter_frames())
        meta = reader.meta
    with DriveLogWriter(path, cameras=meta.cameras, format_version=format_version) as writer:
        for frame in frames:
            images = zip(frame.image_times_ns, frame.images, strict=True)
            writer.add_frame(
                [CameraImage(t, image) for t, image in images],
                log_time_ns=frame.log_time_ns,
                steering_raw=frame.control.steering_raw,
                steering_norm=frame.control.steering_norm,
                throttle=frame.control.throttle,
            )
        if lie_at is not None:
            writer._control_rows[lie_at] = (lie_at, frames[lie_at].log_time_ns, 1.0, 2.0, 3.0, 0)
        writer.finish(meta)
    return path


def _controls_read(path: Path) -> tuple[int, object]:
    raw = CountingFile(path)
    with DriveLogReader(path, stream=io.BufferedReader(raw)) as reader:
        controls = reader.controls()
    return raw.bytes_read, controls


def test_controls_read_under_5_percent_of_a_stereo_drive_log(stereo: Path) -> None:
    path = stereo
    size = path.stat().st_size
    assert size > 2_000_000  # 80 stereo 672x376 JPEG frames
    read, _ = _controls_read(path)
    assert read < 0.05 * size, f"controls() read {read} of {size} bytes"


def test_the_table_holds_what_the_control_messages_hold(stereo: Path) -> None:
    path = stereo
    with DriveLogReader(path) as reader:
        table = reader.controls()
        assert reader.meta.format_version == 2
        messages = [m for _c, m in reader.messages([CONTROL_TOPIC])]
    assert len(table) == len(messages) == 80
    np.testing.assert_array_equal(table.log_time_ns, [m.log_time for m in messages])
    controls = [json.loads(m.data) for m in messages]
    for column in ("steering_norm", "steering_raw", "throttle"):
        np.testing.assert_array_equal(getattr(table, column), [c[column] for c in controls])


def test_a_version_1_drive_log_reads_its_controls_from_the_messages() -> None:
    read, controls = _controls_read(V1)
    assert len(controls) == 54  # type: ignore[arg-type]
    assert read > 0.5 * V1.stat().st_size  # no table: every chunk


def test_a_damaged_control_table_is_a_one_line_error(stereo: Path, tmp_path: Path) -> None:
    path = Path(shutil.copy(stereo, tmp_path / "damaged.mcap"))
    data = bytearray(path.read_bytes())
    at = data.index(CONTROL_TABLE_ATTACHMENT.encode()) + 200
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    with (
        DriveLogReader(path) as reader,
        pytest.raises(DriveLogFileError, match=r"drivelog\.controls.*fails its CRC"),
    ):
        reader.controls()


def test_a_control_table_that_disagrees_with_control_is_named_by_doctor(
    stereo: Path, tmp_path: Path
) -> None:
    """Doctor compares the table with the /control messages: a table whose values differ (here
    the steering of one frame, written under a valid CRC) is an error naming the first frame."""
    from drivelog.examine.doctor import ERROR, check_drive_log

    assert check_drive_log(stereo) == []
    path = rewrite(stereo, tmp_path / "lying.mcap", lie_at=7)
    problems = check_drive_log(path)
    assert [(p.severity, p.check) for p in problems] == [(ERROR, "controls")]
    assert "disagrees with /control at 1 frames (the first: frame 7)" in problems[0].message


def test_doctor_notes_a_version_1_drive_log_has_no_table() -> None:
    from drivelog.examine.doctor import NOTE, check_drive_log, exit_code

    problems = check_drive_log(V1)
    assert [(p.severity, p.check) for p in problems] == [(NOTE, "controls")]
    assert exit_code(problems) == 0


def test_the_mcap_library_reads_a_drive_log_with_its_table(stereo: Path) -> None:
    """Another MCAP reader (the mcap library's, as Foxglove's readers do) sees the table as an
    ordinary attachment beside the messages, and its bytes are the table."""
    from mcap.reader import make_reader

    with stereo.open("rb") as stream:
        reader = make_reader(stream)
        attachments = list(reader.iter_attachments())
        count = sum(1 for _ in reader.iter_messages(topics=[CONTROL_TOPIC]))
    assert [(a.name, a.media_type) for a in attachments] == [
        (CONTROL_TABLE_ATTACHMENT, "application/x-npy")
    ]
    table = np.lib.format.read_array(io.BytesIO(attachments[0].data), allow_pickle=False)
    assert len(table) == count == 80


def _cut_before_table(path: Path, tmp_path: Path, after: bool) -> Path:
    """A copy of ``path`` cut just before the control table (``after``: just after it, the
    summary lost): what a recorder killed during `finish` leaves."""
    with DriveLogReader(path) as reader:
        index = reader._control_table
    assert index is not None
    data = path.read_bytes()
    end = index.offset + (index.length if after else 0)
    cut = tmp_path / "in" / path.name
    cut.parent.mkdir(exist_ok=True)
    cut.write_bytes(data[:end])
    return cut


@pytest.mark.parametrize("after", [False, True], ids=["before-table", "after-table"])
def test_a_drive_log_cut_short_is_salvaged_from_control_and_gets_a_table(
    stereo: Path, tmp_path: Path, after: bool
) -> None:
    """A drive log cut short has no summary, so no table to find: re-ingesting it reads the
    /control messages (the salvage reader skips the attachment record) and writes a table that
    holds what ingest of the whole file gives for the frames kept. The mcap writer keeps the
    open chunk until `finish`, so the table lies before the last chunk: a cut there loses that
    chunk's frames, as any cut does."""
    from drivelog.ingest import IngestConfig, ingest_sources

    cut = _cut_before_table(stereo, tmp_path, after)
    with pytest.raises(DriveLogFileError, match="truncated"):
        DriveLogReader(cut)
    config = IngestConfig(calibration=PWM)
    (cut_output,) = ingest_sources([cut], tmp_path / "out-cut", config).outputs
    (full_output,) = ingest_sources([stereo], tmp_path / "out-full", config).outputs
    with DriveLogReader(full_output.path) as reader:
        expected = reader.controls()
    with DriveLogReader(cut_output.path) as reader:
        assert reader._control_table is not None
        salvaged = reader.controls()
    assert 0 < len(salvaged) == cut_output.frames < len(expected)
    for column in ("log_time_ns", "steering_raw", "steering_norm", "throttle"):
        np.testing.assert_array_equal(
            getattr(salvaged, column), getattr(expected, column)[: len(salvaged)]
        )


def test_reingesting_a_version_1_drive_log_writes_a_table(tmp_path: Path) -> None:
    from drivelog.ingest import IngestConfig, ingest_sources

    source = tmp_path / "in" / "run0.mcap"
    source.parent.mkdir()
    shutil.copy(V1, source)
    result = ingest_sources([source], tmp_path / "out", IngestConfig())
    (output,) = result.outputs
    with DriveLogReader(V1) as old, DriveLogReader(output.path) as new:
        assert (old.meta.format_version, new.meta.format_version) == (1, 2)
        assert new._control_table is not None
        a, b = old.controls(), new.controls()
    np.testing.assert_array_equal(a.steering_raw, b.steering_raw)
    np.testing.assert_allclose(a.steering_norm, b.steering_norm, rtol=0, atol=1e-9)  # renormalised
    np.testing.assert_array_equal(a.log_time_ns, b.log_time_ns)


def test_the_writer_writes_version_1_on_request(stereo: Path, tmp_path: Path) -> None:
    """`DriveLogWriter(format_version=1)`: the old layout (no table), as the label bench's
    "before" drive logs; reading its controls reads every chunk and gives the same values."""
    with DriveLogReader(stereo) as reader:
        table = reader.controls()
    path = rewrite(stereo, tmp_path / "v1.mcap", format_version=1)
    read, controls = _controls_read(path)
    assert read > 0.9 * path.stat().st_size
    with DriveLogReader(path) as reader:
        assert reader.meta.format_version == 1
        assert reader._control_table is None
    np.testing.assert_array_equal(controls.steering_norm, table.steering_norm)  # type: ignore[attr-defined]
    with pytest.raises(DriveLogFileError, match="not 3"):
        DriveLogWriter(tmp_path / "v3.mcap", cameras=("c",), format_version=3)
