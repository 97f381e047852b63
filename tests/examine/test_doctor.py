"""`drivelog info` and `drivelog doctor`: what they report on clean and on damaged drive logs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.drive_log import METADATA_NAME, DriveLogMeta
from drivelog.errors import DriveLogFileError
from drivelog.examine.doctor import ERROR, WARNING, check_drive_log, exit_code
from drivelog.examine.info import describe_drive_log
from drivelog.io.drive_log import CameraImage, DriveLogWriter
from drivelog.io.images import encode_jpeg
from tests.factories import PWM, make_drive_log, synthetic_image

PERIOD = round(1e9 / 30)
T0 = 1_700_000_000_000_000_000


def write_log(
    path: Path,
    *,
    n: int = 30,
    gap_after: int | None = None,
    right_offset_ns: int = 1000,
    raw: np.ndarray | None = None,
    fps: float = 30.0,
    tolerance_ns: int = PERIOD // 2,
) -> Path:
    from drivelog.contracts.drive_log import SyncStats

    images = [encode_jpeg(synthetic_image(i, 0, 84, 47), 85) for i in range(2)]
    raw = np.full(n, 1500.0) if raw is None else raw
    with DriveLogWriter(path, cameras=("left", "right")) as writer:
        for i in range(n):
            t = T0 + i * PERIOD + (PERIOD * 10 if gap_after is not None and i > gap_after else 0)
            writer.add_frame(
                [CameraImage(t, images[i % 2]), CameraImage(t + right_offset_ns, images[1])],
                log_time_ns=t,
                steering_raw=float(raw[i]),
                steering_norm=float(PWM.normalise(raw[i])),
                throttle=0.2,
            )
        writer.finish(
            DriveLogMeta(
                course_id="c",
                run_id="r",
                fps=fps,
                cameras=("left", "right"),
                steering_calibration=PWM,
                source_file="x",
                source_format="test",
                image_width=84,
                image_height=47,
                sync=SyncStats(tolerance_ns=tolerance_ns),
            )
        )
    return path


def rewrite(
    source: Path,
    target: Path,
    *,
    drop_topic: str = "",
    meta: dict[str, str] | None = None,
    shift_control: int | None = None,
    metadata: bool = True,
) -> Path:
    """Copy a drive log message by message, damaging it on the way."""
    with source.open("rb") as stream, target.open("wb") as out:
        reader = make_reader(stream)
        writer = Writer(out, compression=CompressionType.NONE)
        writer.start()
        ids: dict[int, int] = {}
        record: dict[str, str] = {}
        for m in reader.iter_metadata():
            record = dict(m.metadata)
        for schema, channel, message in reader.iter_messages():
            if channel.topic == drop_topic:
                continue
            if channel.id not in ids:
                assert schema is not None
                sid = writer.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid
                )
            log_time = message.log_time
            if channel.topic == "/control" and message.sequence == shift_control:
                log_time -= 5 * PERIOD
            writer.add_message(ids[channel.id], log_time, message.data, log_time, message.sequence)
        if metadata:
            writer.add_metadata(METADATA_NAME, {**record, **(meta or {})})
        writer.finish()
    return target


def problems_of(path: Path) -> list[tuple[str, str, str]]:
    return [(p.severity, p.check, p.message) for p in check_drive_log(path)]


def test_a_clean_drive_log_has_no_problems(drive_log_factory: Any) -> None:
    path = drive_log_factory(n_frames=20, width=84, height=47)
    assert check_drive_log(path) == []
    result = CliRunner().invoke(app, ["doctor", str(path)])
    assert result.exit_code == 0
    assert result.output == f"{path}: ok\n"


def test_info_reports_frames_rates_ranges_and_gaps(tmp_path: Path) -> None:
    raw = np.linspace(1000, 2000, 30)
    path = write_log(tmp_path / "a.mcap", gap_after=9, raw=raw, right_offset_ns=2_000_000)
    info = describe_drive_log(path)
    assert info["frames"] == 30
    assert info["cameras"] == ["left", "right"]
    assert info["topics"] == {
        "/camera/left/image/compressed": 30,
        "/camera/right/image/compressed": 30,
        "/control": 30,
    }
    assert info["fps"]["median"] == pytest.approx(30.0, rel=1e-6)
    assert info["fps"]["min"] == pytest.approx(30.0 / 11, rel=1e-6)
    assert info["gaps"] == {"count": 1, "dropped_frames": 10, "longest_s": pytest.approx(11 / 30)}
    assert info["steering_raw"]["min"] == 1000
    assert info["steering_norm"]["max"] == 100
    assert info["stereo_offset_ms"]["max"] == pytest.approx(2.0)
    assert info["duration_s"] == pytest.approx(39 / 30)
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 0
    assert "1 (about 10 dropped frames" in result.output


def test_warnings_leave_it_usable(tmp_path: Path) -> None:
    raw = np.full(30, 1500.0)
    raw[3] = 2300.0  # outside 1000..2000
    path = write_log(
        tmp_path / "w.mcap", gap_after=9, raw=raw, right_offset_ns=25_000_000, fps=15.0
    )
    found = problems_of(path)
    checks = {check for severity, check, _ in found if severity == WARNING}
    assert checks == {"stereo", "gaps", "steering", "fps"}
    assert not [f for f in found if f[0] == ERROR]
    messages = " | ".join(m for _s, _c, m in found)
    assert "30 frames have cameras more than 16.7 ms apart (worst 25.0 ms)" in messages
    assert "1 frames' raw steering lies outside the calibration [1000, 2000]" in messages
    assert "metadata says 15.00 fps, the frames run at 30.00 fps" in messages
    result = CliRunner().invoke(app, ["doctor", str(path)])
    assert result.exit_code == 3
    assert len(result.output.splitlines()) == 4
    assert all(line.startswith(f"{path}: warning: ") for line in result.output.splitlines())


def test_truncated_is_unusable(tmp_path: Path) -> None:
    path = make_drive_log(path=tmp_path / "t.mcap", n_frames=20, width=84, height=47)
    path.write_bytes(path.read_bytes()[:-300])
    (severity, check, message), *_ = problems_of(path)
    assert (severity, check) == (ERROR, "structure")
    assert "recover its readable part with `drivelog ingest" in message
    result = CliRunner().invoke(app, ["doctor", str(path), str(tmp_path / "none.mcap")])
    assert result.exit_code == 1
    assert "none.mcap: error: no such drive log file" in result.output
    info = CliRunner().invoke(app, ["info", str(path)])
    assert info.exit_code == 1
    assert info.output.startswith("error: ")


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (
            {"drop_topic": "/camera/right/image/compressed"},
            "required topics missing: /camera/right",
        ),
        ({"meta": {"frame_count": "99"}}, "metadata says 99 frames, /control has 20"),
        ({"meta": {"format_version": "7"}}, "drive log format version 7 is not supported"),
        ({"metadata": False}, "no 'drivelog' metadata record"),
        ({"shift_control": 12}, "frame times go back 1 times (first at frame 12)"),
    ],
)
def test_errors_make_it_unusable(
    damage: dict[str, Any], expected: str, drive_log_factory: Any, tmp_path: Path
) -> None:
    clean = drive_log_factory(n_frames=20, width=84, height=47)
    path = rewrite(clean, tmp_path / "damaged.mcap", **damage)
    found = problems_of(path)
    assert any(s == ERROR and expected in m for s, _c, m in found), found
    assert exit_code(check_drive_log(path)) == 1


def test_info_refuses_what_is_no_drive_log(tmp_path: Path) -> None:
    with pytest.raises(DriveLogFileError, match=r"no such drive log file"):
        describe_drive_log(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap")
    with pytest.raises(DriveLogFileError, match=r"junk.mcap: not a readable MCAP file"):
        describe_drive_log(junk)
    result = CliRunner().invoke(app, ["info", str(junk), "--json"])
    assert result.exit_code == 1
    assert json.loads(result.output.splitlines()[-1]) == [] or "error:" in result.output
