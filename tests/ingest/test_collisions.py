"""Two recordings never share one drive log, and a changed recording is ingested again (issue 17
§0b): collisions within one call and across calls are errors naming both recordings and what to
do; names with no ASCII form keep a hash; receipts fingerprint their source."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.examine.info import describe_drive_log
from drivelog.ingest.naming import sanitise_id, source_ids
from drivelog.io.paths import NAME_PATTERN
from tests.ingest import recordings as rec

UNIT = "--calibration=-1,0,1"


def ingest(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, ["ingest", "-q", *args])
    return result.exit_code, result.output


def errors(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.startswith("error: ")]


def mcap(path: Path, n: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return rec.make_mcap_foxglove(path, n=n)


def visible(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


# -- names ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "expected"),
    [("Köln", "Koln"), ("Straße 2", "Strasse_2"), ("Ñandú", "Nandu"), ("lap \u2013 1", "lap_1")],
)
def test_accents_are_dropped_not_the_letters(name: str, expected: str) -> None:
    assert sanitise_id(name) == expected


def test_names_with_no_ascii_form_keep_a_hash_of_themselves() -> None:
    names = ["東京", "大阪", "🚗", "Fahrt 東京", "Fahrt 大阪", "x" * 300, "x" * 301, "\udcff"]
    ids = [sanitise_id(n) for n in names]
    assert len(set(ids)) == len(ids), ids  # none collapses to one "unnamed"
    assert "unnamed" not in ids
    assert ids[3].startswith("Fahrt-")
    assert all(NAME_PATTERN.fullmatch(i) and len(i) <= 100 for i in ids)
    assert sanitise_id("東京") == sanitise_id("東京")  # stable: the same name, the same id


def test_ids_from_flags_and_names_are_checked_names(tmp_path: Path) -> None:
    course, run = source_ids(tmp_path / ".." / "東京.mcap", course="../../victim", run="a/../b")
    assert (course, run) == ("victim", "a_.._b")  # one path component, nothing hidden
    assert NAME_PATTERN.fullmatch(source_ids(Path("/data/../.mcap"))[1])


# -- collisions within one call ---------------------------------------------------------------


def test_two_tubs_given_one_course_are_refused_naming_both(tmp_path: Path) -> None:
    day1 = rec.make_donkey_v1(tmp_path / "day1" / "tub", n=10)
    day2 = rec.make_donkey_v1(tmp_path / "day2" / "tub", n=12)
    out = tmp_path / "out"
    code, output = ingest(str(day1), str(day2), "-o", str(out), "--course", "track")
    assert code == 1
    lines = errors(output)
    assert len(lines) == 2, output
    for line in lines:
        assert str(day1) in line
        assert str(day2) in line
        assert "would be written to the same drive log track/tub.mcap" in line
        assert "neither was ingested" in line
        assert "leave out --course (each keeps its folder's name: day1, day2)" in line
    assert not (out / "track").exists()
    # what the message says to do works
    assert ingest(str(day1), str(day2), "-o", str(out))[0] == 0
    assert describe_drive_log(out / "day1" / "tub.mcap")["frames"] == 10
    assert describe_drive_log(out / "day2" / "tub.mcap")["frames"] == 12


def test_a_bag_beside_an_mcap_of_one_name_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "office"
    folder.mkdir()
    bag = rec.make_rosbag1(folder / "lap1.bag", n=10)
    mcap = rec.make_mcap_foxglove(folder / "lap1.mcap", n=12)
    good = rec.make_mcap_foxglove(folder / "lap2.mcap", n=8)
    out = tmp_path / "out"
    code, output = ingest(str(folder), "-o", str(out), UNIT)
    assert code == 1
    lines = errors(output)
    assert len(lines) == 2, output
    assert all(str(bag) in line and str(mcap) in line for line in lines)
    assert all("office/lap1.mcap" in line and "--run NAME" in line for line in lines)
    assert visible(out / "office") == ["lap2.mcap"]  # the others go on
    assert describe_drive_log(out / "office" / "lap2.mcap")["source"]["file"] == str(good)


def test_names_that_differ_only_in_what_ids_cannot_hold_are_refused(tmp_path: Path) -> None:
    a = rec.make_donkey_v1(tmp_path / "runs" / "tub x", n=10)
    b = rec.make_donkey_v1(tmp_path / "runs" / "tub_x", n=10)
    code, output = ingest(str(a), str(b), "-o", str(tmp_path / "out"))
    assert code == 1
    assert len(errors(output)) == 2
    assert "runs/tub_x.mcap" in errors(output)[0]
    assert not (tmp_path / "out").exists()


def test_names_with_no_ascii_form_are_all_ingested(tmp_path: Path) -> None:
    folder = tmp_path / "fahrten"
    folder.mkdir()
    for n, name in enumerate(("東京", "大阪", "Köln")):
        rec.make_mcap_foxglove(folder / f"{name}.mcap", n=6 + n)
    out = tmp_path / "out"
    assert ingest(str(folder), "-o", str(out), UNIT)[0] == 0
    names = visible(out / "fahrten")
    assert len(names) == 3
    assert "Koln.mcap" in names
    frames = sorted(describe_drive_log(out / "fahrten" / n)["frames"] for n in names)
    assert frames == [6, 7, 8]


def test_the_same_recording_named_twice_is_ingested_once(tmp_path: Path) -> None:
    source = mcap(tmp_path / "office" / "a.mcap", 6)
    again = tmp_path / "office" / ".." / "office" / "a.mcap"
    code, output = ingest(str(source), str(again), "-o", str(tmp_path / "out"), UNIT)
    assert code == 0, output
    assert "ingested before, skipped" in output


# -- collisions across calls ------------------------------------------------------------------


def test_a_second_recording_for_a_taken_id_is_refused_naming_the_first(tmp_path: Path) -> None:
    day1 = rec.make_donkey_v1(tmp_path / "day1" / "tub", n=10)
    day2 = rec.make_donkey_v1(tmp_path / "day2" / "tub", n=12)
    out = tmp_path / "out"
    assert ingest(str(day1), "-o", str(out), "--course", "track")[0] == 0
    code, output = ingest(str(day2), "-o", str(out), "--course", "track")
    assert code == 1
    (line,) = errors(output)
    assert f"{day2}: {out}/track/tub.mcap was ingested from another recording, {day1}" in line
    assert "--run NAME" in line
    assert "--overwrite" in line
    assert describe_drive_log(out / "track" / "tub.mcap")["frames"] == 10  # untouched
    code, output = ingest(str(day2), "-o", str(out), "--course", "track", "--run", "tub2")
    assert code == 0, output
    assert visible(out / "track") == ["tub.mcap", "tub2.mcap"]
    code, output = ingest(str(day2), "-o", str(out), "--course", "track", "--overwrite")
    assert code == 0, output  # asked for: the other is replaced, and the receipt says by whom
    assert describe_drive_log(out / "track" / "tub.mcap")["frames"] == 12
    assert json.loads((out / "track" / ".tub.ingest.json").read_text())["source"] == str(day2)
    code, output = ingest(str(day1), "-o", str(out), "--course", "track")
    assert code == 1
    assert f"was ingested from another recording, {day2}" in errors(output)[0]


def test_a_recording_named_like_a_split_part_of_another_is_refused(tmp_path: Path) -> None:
    tub = rec.make_donkey_v1(tmp_path / "office" / "tub", n=20, restart_at=10)
    out = tmp_path / "out"
    assert ingest(str(tub), "-o", str(out), "--split-gap", "30")[0] == 0
    assert visible(out / "office") == ["tub-01.mcap", "tub-02.mcap"]
    part = mcap(tmp_path / "office" / "tub-01.mcap", 6)
    for flags in ((), ("--overwrite",)):
        code, output = ingest(str(part), "-o", str(out), UNIT, *flags)
        assert code == 1
        (line,) = errors(output)
        assert f"was ingested from another recording, {tub}; give this one its own id" in line
        assert "--overwrite" not in line  # it would not help
    assert describe_drive_log(out / "office" / "tub-01.mcap")["frames"] == 10


# -- changed sources --------------------------------------------------------------------------


def test_a_changed_recording_is_ingested_again_and_said_so(tmp_path: Path) -> None:
    source = mcap(tmp_path / "office" / "a.mcap", 10)
    out = tmp_path / "out"
    assert ingest(str(source), "-o", str(out), UNIT)[0] == 0
    receipt = json.loads((out / "office" / ".a.ingest.json").read_text())
    assert receipt["fingerprint"]["size"] == source.stat().st_size
    assert receipt["fingerprint"]["kind"] == "file"
    assert len(receipt["fingerprint"]["sha256"]) == 64
    rec.make_mcap_foxglove(source, n=14)  # recorded again under the same name
    code, output = ingest(str(source), "-o", str(out), UNIT)
    assert code == 3, output
    assert f"{source}: changed since it was ingested (" in output
    assert "ingested again, replacing a.mcap" in output
    assert describe_drive_log(out / "office" / "a.mcap")["frames"] == 14
    code, output = ingest(str(source), "-o", str(out), UNIT)  # unchanged now
    assert code == 0
    assert "ingested before, skipped" in output


def test_a_touched_or_moved_recording_is_not_ingested_again(tmp_path: Path) -> None:
    source = mcap(tmp_path / "office" / "a.mcap", 10)
    out = tmp_path / "out"
    assert ingest(str(source), "-o", str(out), UNIT)[0] == 0
    drive = out / "office" / "a.mcap"
    written = drive.stat().st_mtime_ns
    os.utime(source, ns=(1, 1))
    code, output = ingest(str(source), "-o", str(out), UNIT)
    assert (code, "ingested before, skipped" in output) == (0, True)
    moved = tmp_path / "backup" / "office" / "a.mcap"
    moved.parent.mkdir(parents=True)
    shutil.copyfile(source, moved)
    source.unlink()
    code, output = ingest(str(moved), "-o", str(out), UNIT)
    assert (code, "ingested before, skipped" in output) == (0, True)
    assert drive.stat().st_mtime_ns == written


def test_a_tub_recorded_further_is_ingested_again(tmp_path: Path) -> None:
    tub = rec.make_donkey_v2(tmp_path / "office" / "tub", n=10)
    out = tmp_path / "out"
    assert ingest(str(tub), "-o", str(out))[0] == 0
    shutil.rmtree(tub)
    rec.make_donkey_v2(tub, n=16)
    code, output = ingest(str(tub), "-o", str(out))
    assert code == 3, output
    assert "changed since it was ingested" in output
    assert describe_drive_log(out / "office" / "tub.mcap")["frames"] == 16


def test_a_receipt_of_drivelog_before_fingerprints_is_still_honoured(tmp_path: Path) -> None:
    source = mcap(tmp_path / "office" / "a.mcap", 6)
    out = tmp_path / "out"
    assert ingest(str(source), "-o", str(out), UNIT)[0] == 0
    path = out / "office" / ".a.ingest.json"
    old = json.loads(path.read_text())
    for key in ("fingerprint", "complete"):
        del old[key]
    path.write_text(json.dumps({**old, "version": 1}))
    code, output = ingest(str(source), "-o", str(out), UNIT)
    assert (code, "ingested before, skipped" in output) == (0, True)
    other = mcap(tmp_path / "elsewhere" / "a.mcap", 6)
    code, output = ingest(str(other), "-o", str(out), UNIT, "--course", "office")
    assert code == 1
    assert "was ingested from another recording" in errors(output)[0]


def test_a_tub_with_a_broken_link_is_fingerprinted_and_ingested(tmp_path: Path) -> None:
    tub = rec.make_donkey_v1(tmp_path / "office" / "tub", n=10)
    image = tub / "3_cam-image_array_.jpg"
    image.unlink()
    image.symlink_to(tmp_path / "gone.jpg")
    code, output = ingest(str(tub), "-o", str(tmp_path / "out"))
    assert code == 3, output  # the frame is missing (a warning), the fingerprint copes
    receipt = json.loads((tmp_path / "out" / "office" / ".tub.ingest.json").read_text())
    assert receipt["fingerprint"]["kind"] == "folder"
    assert receipt["fingerprint"]["files"] == 21  # meta.json, 10 records, 10 images


def test_help_says_what_a_rerun_does_with_changed_and_colliding_sources() -> None:
    result = CliRunner().invoke(app, ["ingest", "--help"], terminal_width=200)
    assert result.exit_code == 0
    text = " ".join(result.output.replace("│", " ").split())
    assert "a source whose content changed since" in text
    assert "is ingested again" in text
    assert "sources that map to one course/run id" in text
    assert "are refused with an error naming both" in text
    assert "Fix it with --course (leave it out: each keeps its folder's name) or --run NAME" in text
