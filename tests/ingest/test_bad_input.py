"""Bad input, each with its message and exit code (issue 2 §5), plus splitting, re-runs, the
process pool and determinism."""

from __future__ import annotations

import json
import os
import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.drive_log import UNIT_CALIBRATION
from drivelog.examine.info import describe_drive_log
from drivelog.ingest import IngestConfig, ingest_sources
from tests.ingest import recordings as rec

UNIT = "--calibration=-1,0,1"


def ingest(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, ["ingest", "-q", *args])
    return result.exit_code, result.output


def one_line_error(output: str) -> str:
    lines = [line for line in output.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, output
    return lines[0]


def with_summary_crc(data: bytes) -> bytes:
    """An MCAP file's bytes with its footer's summary CRC recomputed."""
    import struct
    import zlib

    footer = len(data) - 8 - 29
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    crc = zlib.crc32(data[summary_start : footer + 25])
    return data[: footer + 25] + struct.pack("<I", crc) + data[footer + 29 :]


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    path = tmp_path / "recordings"
    path.mkdir()
    return path


def test_truncated_mcap_keeps_the_readable_prefix(folder: Path, tmp_path: Path) -> None:
    source = rec.make_mcap_foxglove(folder / "cut.mcap", n=60, chunk_size=16 * 1024)
    data = source.read_bytes()
    source.write_bytes(data[: int(len(data) * 0.6)])
    code, output = ingest(str(source), "-o", str(tmp_path / "out"), UNIT)
    assert code == 3, output
    assert "truncated or corrupt MCAP" in output
    recovered = int(output.split("kept the readable part: ")[1].split(" messages")[0])
    assert 0 < recovered < 3 * 60
    frames = describe_drive_log(tmp_path / "out" / "recordings" / "cut.mcap")["frames"]
    assert 10 < frames < 60


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_an_mcap_cut_inside_its_only_chunk_keeps_the_complete_messages(
    compression: str, folder: Path, tmp_path: Path
) -> None:
    source = rec.make_mcap_foxglove(  # zstd decodes whole 128 kB blocks: several are needed
        folder / "cut.mcap", n=150, chunk_size=64 * 1024 * 1024, compression=compression
    )
    data = source.read_bytes()
    source.write_bytes(data[: int(len(data) * 0.7)])
    result = ingest_sources([source], tmp_path / "out", IngestConfig(calibration=UNIT_CALIBRATION))
    assert result.exit_code == 3, result.failures
    (output,) = result.outputs
    assert 20 < output.frames < 150
    assert any("the file ends inside a chunk" in w for w in result.warnings)


def test_corrupt_bytes_inside_an_mcap_keep_what_reads(folder: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    source = rec.make_mcap_foxglove(folder / "bad.mcap", n=60, chunk_size=16 * 1024)
    with source.open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes  # type: ignore[union-attr]
    data = bytearray(source.read_bytes())
    # the middle chunk's compression name: its length becomes 4 GiB of non-UTF-8 bytes
    at = chunks[len(chunks) // 2].chunk_start_offset + 1 + 8 + 28
    data[at : at + 4] = b"\xff" * 4
    source.write_bytes(bytes(data))
    result = ingest_sources([source], tmp_path / "out", IngestConfig(calibration=UNIT_CALIBRATION))
    assert not result.failures
    assert result.exit_code == 3
    (output,) = result.outputs
    assert 0 < output.frames < 60
    assert any("corrupt" in w for w in result.warnings)


def test_corrupt_jpeg_frames_are_skipped_and_counted(folder: Path, tmp_path: Path) -> None:
    source = rec.make_mcap_foxglove(folder / "drive.mcap", corrupt=frozenset({5, 9}))
    code, output = ingest(str(source), "-o", str(tmp_path / "out"), UNIT)
    assert code == 3, output
    assert "2 corrupt or missing images were skipped" in output
    assert "images skipped: 2 truncated or not a JPEG/PNG" in output
    info = describe_drive_log(tmp_path / "out" / "recordings" / "drive.mcap")
    assert info["frames"] == 38
    assert info["sync"]["corrupt_images"] == 2
    assert info["sync"]["unmatched"] == {"left": 0, "right": 2}  # their partners made no frame


def test_the_progress_bar_closes_at_the_frames_written(folder: Path, tmp_path: Path) -> None:
    from tests.progress import CheckedProgress

    source = rec.make_mcap_foxglove(folder / "drive.mcap", corrupt=frozenset({5, 9}))
    progress = CheckedProgress()
    config = IngestConfig(calibration=UNIT_CALIBRATION)
    ingest_sources([source], tmp_path / "out", config, progress=progress)
    assert [(b.total, b.done) for b in progress.bars] == [(38, 38)]  # the source said 40


def test_missing_topic_or_field_is_one_line_and_writes_nothing(
    folder: Path, tmp_path: Path
) -> None:
    source = rec.make_mcap_foxglove(folder / "drive.mcap")
    out = tmp_path / "out"
    code, output = ingest(str(source), "-o", str(out), "--left", "/nope", "--right", "/nada")
    assert code == 1
    line = one_line_error(output)
    assert "drive.mcap: no image stream left=/nope, right=/nada; image streams found: " in line
    assert not out.exists()
    code, output = ingest(
        str(source), "-o", str(out), "--steering", "/rc/control", "--steering-field", "angle"
    )
    assert code == 1
    assert "/rc/control has no number 'angle'; its numbers: steering, throttle" in one_line_error(
        output
    )
    tub = rec.make_donkey_v2(folder / "tub")
    code, output = ingest(str(tub), "-o", str(out), "--steering", "pilot/angle")
    assert code == 1
    assert "the tub has no key 'pilot/angle' for the steering; its keys: cam/image_array" in (
        one_line_error(output)
    )
    assert not out.exists()


def test_unknown_format_empty_file_and_a_folder_of_nothing(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    notes = folder / "notes.txt"
    notes.write_text("hello")
    code, output = ingest(str(notes), "-o", str(out))
    assert code == 1
    assert "notes.txt: unknown format (its first bytes are b'hello'); expected an MCAP file" in (
        one_line_error(output)
    )
    empty = folder / "empty.mcap"
    empty.touch()
    code, output = ingest(str(empty), "-o", str(out))
    assert code == 1
    assert "empty.mcap: the file is empty; expected an MCAP file" in one_line_error(output)
    nothing = folder / "nothing"
    nothing.mkdir()
    (nothing / "readme.md").write_text("x")
    code, output = ingest(str(nothing), "-o", str(out))
    assert code == 1
    assert "nothing: holds no recording; expected an MCAP file" in one_line_error(output)
    code, output = ingest(str(folder / "missing.bag"), "-o", str(out))
    assert "missing.bag: no such file or folder" in one_line_error(output)
    assert not out.exists()


def test_a_failure_is_one_line_with_the_progress_bars_on_too(folder: Path, tmp_path: Path) -> None:
    # without -q the failure was logged as it happened (wrapped) and again in the summary
    notes = folder / "notes.txt"
    notes.write_text("hello")
    good = rec.make_rosbag1(folder / "lap1.bag", 6)
    for sources in ([notes], [good, notes]):
        result = CliRunner().invoke(app, ["ingest", *map(str, sources), "-o", str(tmp_path / "o")])
        assert result.exit_code == 1
        assert "notes.txt: unknown format" in one_line_error(result.output)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads folders whatever their permissions")
def test_unreadable_folder(folder: Path, tmp_path: Path) -> None:
    locked = folder / "locked"
    locked.mkdir(mode=0)
    try:
        code, output = ingest(str(locked), "-o", str(tmp_path / "out"))
    finally:
        locked.chmod(0o755)
    assert code == 1
    assert "locked: cannot read the folder (permission denied)" in one_line_error(output)


def test_a_bag_that_reads_short_of_its_metadata_warns(folder: Path, tmp_path: Path) -> None:
    bag = rec.make_rosbag2(folder / "bag")
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as connection:
        (topic_id,) = connection.execute(
            "SELECT id FROM topics WHERE name = ?", (rec.RIGHT_TOPIC,)
        ).fetchone()
        connection.execute(
            "DELETE FROM messages WHERE id IN "
            "(SELECT id FROM messages WHERE topic_id = ? ORDER BY timestamp LIMIT 20 OFFSET 20)",
            (topic_id,),
        )
    code, output = ingest(str(bag), "-o", str(tmp_path / "out"), UNIT)
    assert code == 3, output
    assert (
        f"{rec.RIGHT_TOPIC} (right) should hold 40 messages by the source's own count, 20 were "
        "read" in output
    )


def test_a_bag_that_reads_empty_is_an_error_not_an_empty_drive_log(
    folder: Path, tmp_path: Path
) -> None:
    bag = rec.make_rosbag2(folder / "bag")
    rec.drop_topic_messages(bag, rec.LEFT_TOPIC)
    rec.drop_topic_messages(bag, rec.RIGHT_TOPIC)
    out = tmp_path / "out"
    code, output = ingest(str(bag), "-o", str(out), UNIT)
    assert code == 1
    assert "read no images from left=" in one_line_error(output)
    assert "although the source declares left 40, right 40; nothing was written" in output
    assert not out.exists()


def test_no_partner_camera_is_an_error_saying_why(folder: Path, tmp_path: Path) -> None:
    # the right camera's clock runs 5 s behind: no image has a partner
    source = rec.make_mcap_foxglove(folder / "drive.mcap", right_offset_ns=5_000_000_000)
    code, output = ingest(str(source), "-o", str(tmp_path / "out"), UNIT)
    assert code == 1
    assert "no image of left had a partner in every other camera within the stereo tolerance" in (
        one_line_error(output)
    )
    assert not (tmp_path / "out").exists()


def test_split_gap_makes_one_run_per_session(folder: Path, tmp_path: Path) -> None:
    tub = rec.make_donkey_v2(folder / "tub", gap_after=19, gap_s=10.0)
    out = tmp_path / "out"
    code, output = ingest(str(tub), "-o", str(out), "--split-gap", "2")
    assert code == 0, output
    runs = sorted(p.name for p in (out / "recordings").glob("*.mcap"))
    assert runs == ["tub-01.mcap", "tub-02.mcap"]
    first = describe_drive_log(out / "recordings" / "tub-01.mcap")
    assert (first["frames"], first["run_id"], first["gaps"]["count"]) == (20, "tub-01", 0)
    code, output = ingest(str(tub), "-o", str(tmp_path / "whole"))
    assert code == 3  # one run: the gap hides ~200 frames, more than 5 %
    whole = describe_drive_log(tmp_path / "whole" / "recordings" / "tub.mcap")
    assert whole["frames"] == 40
    assert whole["gaps"]["count"] == 1


def test_donkey_v1_session_restart_stays_in_time_order(folder: Path, tmp_path: Path) -> None:
    tub = rec.make_donkey_v1(folder / "tub", restart_at=25)
    code, output = ingest(str(tub), "-o", str(tmp_path / "out"), "--split-gap", "30")
    assert code == 0, output
    names = sorted(p.name for p in (tmp_path / "out" / "recordings").glob("*.mcap"))
    assert names == ["tub-01.mcap", "tub-02.mcap"]


def test_rerun_skips_and_overwrite_redoes(folder: Path, tmp_path: Path) -> None:
    source = rec.make_mcap_foxglove(folder / "drive.mcap")
    out = tmp_path / "out"
    assert ingest(str(source), "-o", str(out), UNIT)[0] == 0
    drive = out / "recordings" / "drive.mcap"
    stamp = drive.stat().st_mtime_ns
    code, output = ingest(str(source), "-o", str(out), UNIT)
    assert code == 0
    assert "drive.mcap: ingested before, skipped (--overwrite redoes it)" in output
    assert drive.stat().st_mtime_ns == stamp
    code, output = ingest(str(source), "-o", str(out), UNIT, "--jpeg-quality", "80")
    assert code == 1
    assert "already ingested into" in one_line_error(output)
    assert "with other settings; pass --overwrite" in output
    assert ingest(str(source), "-o", str(out), UNIT, "--jpeg-quality", "80", "--overwrite")[0] == 0
    receipt = json.loads((out / "recordings" / ".drive.ingest.json").read_text())
    assert receipt["config"]["jpeg_quality"] == 80


def test_a_file_in_the_way_is_not_replaced_without_overwrite(folder: Path, tmp_path: Path) -> None:
    source = rec.make_mcap_foxglove(folder / "drive.mcap")
    (tmp_path / "out" / "recordings").mkdir(parents=True)
    (tmp_path / "out" / "recordings" / "drive.mcap").write_text("mine")
    code, output = ingest(str(source), "-o", str(tmp_path / "out"), UNIT)
    assert code == 1
    assert "drive.mcap exists and was not written by this ingest; pass --overwrite" in output
    assert (tmp_path / "out" / "recordings" / "drive.mcap").read_text() == "mine"


@pytest.mark.slow
def test_many_sources_in_a_process_pool(folder: Path, tmp_path: Path) -> None:
    a = rec.make_mcap_foxglove(folder / "a.mcap")
    b = rec.make_donkey_v2(folder / "b")
    bad = folder / "c.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 64)
    code, output = ingest(str(folder), "-o", str(tmp_path / "out"), "-j", "2")
    assert code == 1  # c fails, a and b are written
    assert "c.mcap: not a readable MCAP file" in one_line_error(output)
    assert {p.name for p in (tmp_path / "out" / "recordings").glob("*.mcap")} == {
        a.name,
        b.name + ".mcap",
    }


def test_one_run_id_for_many_sources_is_refused(folder: Path, tmp_path: Path) -> None:
    rec.make_mcap_foxglove(folder / "a.mcap")
    rec.make_mcap_foxglove(folder / "b.mcap")
    code, output = ingest(str(folder), "-o", str(tmp_path / "out"), "--run", "x")
    assert code == 1
    assert "--run names one run, but 2 sources were given" in one_line_error(output)


def test_same_input_gives_byte_identical_drive_logs(folder: Path, tmp_path: Path) -> None:
    source = rec.make_rosbag2(folder / "bag")
    for out in ("one", "two"):
        assert ingest(str(source), "-o", str(tmp_path / out), UNIT)[0] == 0
    one = (tmp_path / "one" / "recordings" / "bag.mcap").read_bytes()
    assert one == (tmp_path / "two" / "recordings" / "bag.mcap").read_bytes()


def test_assumed_calibration_and_missing_throttle_are_warned(folder: Path, tmp_path: Path) -> None:
    bag = rec.make_rosbag1(folder / "drive.bag")
    code, output = ingest(str(bag), "-o", str(tmp_path / "out"))
    assert code == 3
    assert "no steering calibration given for this rosbag1 recording; assumed raw -1" in output
    assert "no throttle stream found; throttle written as 0" in output


def test_an_mcap_reading_short_of_its_summary_warns(folder: Path, tmp_path: Path) -> None:
    import struct

    source = rec.make_mcap_foxglove(folder / "drive.mcap")
    data = source.read_bytes()
    # the summary's statistics: channel 1 (left) holds 40 messages; make it claim 55
    stat = struct.pack("<HQ", 1, 40)
    assert data.count(stat) == 1
    data = data.replace(stat, struct.pack("<HQ", 1, 55))
    source.write_bytes(with_summary_crc(data))  # a writer that counted wrong, not damage
    code, output = ingest(str(source), "-o", str(tmp_path / "out"), UNIT)
    assert code == 3, output
    assert (
        f"{rec.LEFT_TOPIC} (left) should hold 55 messages by the source's own count, 40 were read"
        in output
    )


def test_missing_image_files_are_counted_not_fatal(folder: Path, tmp_path: Path) -> None:
    tub = rec.make_donkey_v2(folder / "tub")
    (tub / "images" / "5_cam_image_array_.jpg").unlink()
    log = rec.make_udacity(folder / "sim")
    next((log / "IMG").glob("left_*")).unlink()
    code, output = ingest(str(tub), str(log), "-o", str(tmp_path / "out"))
    assert code == 3, output
    assert f"{tub}: images skipped: 1 image files missing or unreadable" in output
    assert f"{log}: images skipped: 1 image files missing or unreadable" in output
    assert describe_drive_log(tmp_path / "out" / "recordings" / "tub.mcap")["frames"] == 39
    assert describe_drive_log(tmp_path / "out" / "recordings" / "sim.mcap")["frames"] == 39


def test_a_truncated_ros1_bag_keeps_its_readable_messages(folder: Path, tmp_path: Path) -> None:
    bag = rec.make_rosbag1(folder / "drive.bag")
    bag.write_bytes(bag.read_bytes()[:-200])  # its index lives at the end
    code, output = ingest(str(bag), "-o", str(tmp_path / "out"), UNIT)
    assert code == 3, output
    assert "the bag's index is missing or damaged" in output
    assert describe_drive_log(tmp_path / "out" / "recordings" / "drive.mcap")["frames"] == 40
    junk = folder / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + b"\xff" * 64)
    code, output = ingest(str(junk), "-o", str(tmp_path / "out2"), UNIT)
    assert code == 1
    assert "junk.bag: not a readable ROS 1 bag" in one_line_error(output)
    assert not (tmp_path / "out2").exists()


@pytest.mark.parametrize("escape", ["../../secret/x.jpg", "ABSOLUTE", "images/../../secret/x.jpg"])
def test_a_tub_naming_an_image_outside_itself_never_reads_it(
    escape: str, folder: Path, tmp_path: Path
) -> None:
    secret = tmp_path / "secret" / "x.jpg"
    secret.parent.mkdir()
    secret.write_bytes(rec.jpeg(999, 0))
    tub = rec.make_donkey_v2(folder / "tub", n=30)
    name = str(secret) if escape == "ABSOLUTE" else escape
    catalog = tub / "catalog_0.catalog"
    lines = catalog.read_text().splitlines()
    record = json.loads(lines[5])
    record["cam/image_array"] = name
    lines[5] = json.dumps(record, sort_keys=True)
    catalog.write_text("\r\n".join(lines) + "\r\n")
    out = tmp_path / "out"
    code, output = ingest(str(tub), "-o", str(out), "--course", "track")
    assert code == 3, output
    assert "image names leading outside the tub (refused)" in output
    drive = next(out.rglob("*.mcap"))
    assert secret.read_bytes() not in drive.read_bytes()
    assert describe_drive_log(drive)["frames"] == 29


def test_a_tub_image_symlinked_outside_itself_is_refused(folder: Path, tmp_path: Path) -> None:
    secret = tmp_path / "secret.jpg"
    secret.write_bytes(rec.jpeg(999, 0))
    tub = rec.make_donkey_v2(folder / "tub", n=30)
    image = tub / "images" / "3_cam_image_array_.jpg"
    image.unlink()
    image.symlink_to(secret)
    out = tmp_path / "out"
    code, output = ingest(str(tub), "-o", str(out), "--course", "track")
    assert code == 3, output
    assert "outside the tub (refused)" in output
    assert secret.read_bytes() not in next(out.rglob("*.mcap")).read_bytes()


def test_a_tub_manifest_naming_a_catalog_outside_itself_is_an_error(
    folder: Path, tmp_path: Path
) -> None:
    tub = rec.make_donkey_v2(folder / "tub", n=30)
    manifest = tub / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"catalog_0.catalog"', '"../../x.catalog"'))
    code, output = ingest(str(tub), "-o", str(tmp_path / "out"), "--course", "track")
    assert code == 1
    assert "leads outside" in one_line_error(output)


def test_label_files_in_a_folder_are_skipped_with_a_note(tmp_path: Path) -> None:
    from tests.label.conftest import write_course

    drives = tmp_path / "drives"
    write_course(drives, shifts=(0,))
    labelled = CliRunner().invoke(
        app, ["label", str(drives), "-o", str(tmp_path / "ds"), "-q", "--foxglove"]
    )
    assert labelled.exit_code == 0, labelled.output
    (labels,) = drives.glob("*.labels.mcap")
    result = CliRunner().invoke(app, ["ingest", str(drives), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    output = " ".join(result.output.split())
    assert f"note: {labels}: skipped, a label file written by `drivelog label --foxglove`" in output
    assert "error" not in output
    assert len(list((tmp_path / "out").glob("*/*.mcap"))) == 1  # the drive log alone
    code, output = ingest(str(labels), "-o", str(tmp_path / "out"))
    assert code == 1
    assert "a label file written by `drivelog label --foxglove`, not a recording" in (
        one_line_error(" ".join(output.split()))
    )


@pytest.mark.parametrize("where", ["out", "out/drives"])
def test_an_output_folder_in_a_files_place_is_one_line(
    folder: Path, tmp_path: Path, where: str
) -> None:
    source = rec.make_mcap_foxglove(folder / "drive.mcap", n=6)
    (tmp_path / "out").write_text("not a folder")
    code, output = ingest(str(source), "-o", str(tmp_path / where), UNIT)
    assert code == 1
    line = one_line_error(output)
    assert f"{tmp_path / 'out'}" in line
    assert "a part of this path is a file, not a folder; move that file out of the way" in line
    assert "Traceback" not in output
    assert (tmp_path / "out").read_text() == "not a folder"
