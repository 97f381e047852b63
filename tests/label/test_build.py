"""`label_drives` on real drive logs: the dataset, consistency, --align, --refine-ends, errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from mcap.reader import make_reader

from drivelog.contracts.dataset import INFO_PATH, Direction, RunStatus
from drivelog.errors import DriveLogFileError, FormatVersionError, LabelError
from drivelog.io import dataset as dataset_io
from drivelog.io.atomic import sha256_file
from drivelog.io.dataset import read_dataset
from drivelog.label import Calibration, LabelConfig, LabelResult, find_drive_logs, label_drives
from drivelog.label.build import labels_path
from drivelog.label.foxglove import LABELS_TOPIC, LOG_TOPIC, SECTIONS_TOPIC
from tests.factories import PWM, make_drive_log, steering_profile
from tests.label.conftest import COURSE, write_course, write_future_drive_log

if TYPE_CHECKING:
    from collections.abc import Callable

S, L, R = Direction.STRAIGHT, Direction.LEFT, Direction.RIGHT
EXPECTED = (S, L, S, R, S)


@pytest.fixture(scope="module")
def labelled(
    course_folder: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, LabelResult]:
    out = tmp_path_factory.mktemp("out") / "dataset"
    return out, label_drives([course_folder], out, LabelConfig())


def test_the_dataset_has_the_contract_layout_and_records_how_it_was_made(
    labelled: tuple[Path, LabelResult], course_folder: Path
) -> None:
    out, _ = labelled
    data = read_dataset(out)
    info = data.info
    assert info["format"] == "drivelog-dataset"
    assert info["format_version"] == 1
    assert info["fps"] == 30.0
    assert LabelConfig.from_dict(info["label"]) == LabelConfig()
    assert info["courses"]["c1"]["sequence"] == [
        "straight",
        "left",
        "straight",
        "right",
        "straight",
    ]
    assert info["courses"]["c1"]["ok_runs"] == ["r0", "r1", "r2"]
    [excluded] = info["courses"]["c1"]["excluded_runs"]
    assert (excluded["run_id"], excluded["status"]) == ("r3", "inconsistent")
    assert {d["run_id"]: d["sha256"] for d in info["drives"]}["r0"] == sha256_file(
        course_folder / "c1-r0.mcap"
    )
    # drive paths are relative to the dataset and resolve to the drive logs
    for row in data.drives.itertuples():
        assert not Path(str(row.path)).is_absolute()
        assert data.drive_path(str(row.course_id), str(row.run_id)).is_file()
    assert list(data.drives.status) == ["ok", "ok", "ok", "inconsistent"]
    assert data.drives.sequence.iloc[0] == "straight left straight right straight"


def test_frames_and_sections_tables_by_hand(labelled: tuple[Path, LabelResult]) -> None:
    data = read_dataset(labelled[0])
    r0 = data.sections[data.sections.run_id == "r0"]
    assert list(r0.direction) == [str(d) for d in EXPECTED]
    assert list(r0.start_frame) == [0, 60, 100, 150, 190]
    assert list(r0.stop_frame) == [60, 100, 150, 190, 250]
    assert list(r0.end_start_frame) == [45, 85, 135, 175, 235]
    assert list(r0.buffer_start_frame) == [35, 75, 125, 165, 225]
    frames = data.frames[data.frames.run_id == "r0"]
    assert len(frames) == 250
    first = frames[frames.section_index == 0]
    assert first.role.value_counts().to_dict() == {"body": 35, "end": 15, "buffer": 10}
    assert (frames.label.iloc[60:100] == "left").all()
    assert (np.diff(frames.log_time_ns.to_numpy()) > 0).all()
    np.testing.assert_allclose(PWM.normalise(frames.steering_raw), frames.steering_norm, atol=1e-4)
    first_section = r0.iloc[0]
    assert first_section.end_time_ns == frames.log_time_ns.iloc[59]


def test_a_run_that_disagrees_is_listed_left_out_and_warned(
    labelled: tuple[Path, LabelResult],
) -> None:
    _, result = labelled
    assert result.count(RunStatus.OK) == 3
    [bad] = result.inconsistencies
    assert (bad.course_id, bad.run_id) == ("c1", "r3")
    assert bad.expected == EXPECTED
    assert bad.found == (S, L, S, R, S, R, S)
    assert result.exit_code == 3
    assert any("run r3: sections S L S R S R S, expected S L S R S" in w for w in result.warnings)


def test_align_repairs_the_noisy_run_and_reports_it(course_folder: Path, tmp_path: Path) -> None:
    result = label_drives([course_folder], tmp_path / "ds", LabelConfig(align=True))
    assert result.count(RunStatus.OK) == 4
    assert result.exit_code == 0
    [repair] = result.repairs
    assert (repair.run_id, repair.section_index, repair.action) == ("r3", 4, "merged")
    assert result.option_changes["align"] == 1
    info = read_dataset(tmp_path / "ds").info
    assert info["repairs"][0]["run_id"] == "r3"


def test_align_refuses_to_drop_long_sections(course_folder: Path, tmp_path: Path) -> None:
    result = label_drives(
        [course_folder], tmp_path / "ds", LabelConfig(align=True, align_max_frames=5)
    )
    assert result.count(RunStatus.INCONSISTENT) == 1
    assert "--align found no repair" in result.runs[-1].reason


@pytest.mark.slow
def test_refine_ends_tightens_ends_that_the_steering_moved(tmp_path: Path) -> None:
    """Same place per frame in every run, steering shifted by 0, +4, -3 frames: the
    steering-defined ends spread over 7 frames; refined by images they agree."""
    write_course(tmp_path / "drives", shifts=(0, 4, -3))
    plain = label_drives([tmp_path / "drives"], tmp_path / "plain", LabelConfig())
    refined = label_drives(
        [tmp_path / "drives"], tmp_path / "refined", LabelConfig(refine_ends=True)
    )
    assert plain.exit_code == refined.exit_code == 0

    def spreads(root: Path) -> list[int]:
        sections = read_dataset(root).sections
        stops = sections[sections.section_index < 4].pivot(
            index="section_index", columns="run_id", values="stop_frame"
        )
        return [int(v) for v in (stops.max(axis=1) - stops.min(axis=1))]

    assert spreads(tmp_path / "plain") == [7, 7, 7, 7]
    assert spreads(tmp_path / "refined") == [0, 0, 0, 0]
    [summary] = refined.refine
    assert summary.offset_before_frames > 4
    assert summary.offset_after_frames == 0
    assert summary.distance_after < summary.distance_before
    assert {(s.run_id, s.shift_frames) for s in refined.shifts} == {("r1", -4), ("r2", 3)}
    assert read_dataset(tmp_path / "refined").info["end_shifts"][0]["run_id"] == "r1"


def test_a_car_short_of_full_lock_is_warned_and_auto_calibration_finds_the_turns(
    tmp_path: Path,
) -> None:
    write_course(tmp_path / "drives", shifts=(0, 1), peak=40.0)
    plain = label_drives([tmp_path / "drives"], tmp_path / "plain", LabelConfig())
    assert all(r.sequence == (S,) for r in plain.runs)
    assert any(
        "no frame reaches the peak |steering| 90 (it gets to 40.0)" in w and "--calibrate auto" in w
        for w in plain.warnings
    )
    auto = label_drives(
        [tmp_path / "drives"], tmp_path / "auto", LabelConfig(calibrate=Calibration.AUTO)
    )
    assert auto.exit_code == 0
    assert all(r.sequence == EXPECTED for r in auto.runs)
    assert auto.full_locks["c1"] == pytest.approx(40.0, abs=0.5)
    assert any("auto calibration: full lock = |steering_norm| 39.99" in n for n in auto.notes)
    info = read_dataset(tmp_path / "auto").info
    assert info["courses"]["c1"]["full_lock_norm"] == pytest.approx(40.0, abs=0.5)
    assert read_dataset(tmp_path / "auto").frames.steering_norm.max() == pytest.approx(100.0)


def test_runs_that_cannot_be_labelled_are_unusable_with_the_reason(
    drive: Callable[..., Path], tmp_path: Path
) -> None:
    good = steering_profile(COURSE)
    drive(good, run_id="ok")
    drive(np.zeros(10), run_id="short")
    nan = good.copy()
    nan[7] = np.nan
    drive(nan, run_id="nan")
    drive(np.full(40, 12.0), run_id="flat", course_id="other")
    result = label_drives([tmp_path / "drives"], tmp_path / "ds", LabelConfig())
    status = {r.run_id: (r.status, r.reason) for r in result.runs}
    assert status["ok"][0] is RunStatus.OK
    assert status["short"] == (
        RunStatus.UNUSABLE,
        "10 frames, shorter than one section end (15 frames)",
    )
    assert status["nan"][0] is RunStatus.UNUSABLE
    assert "NaN at frame 7" in status["nan"][1]
    assert any("steering is constant (12) over all 40 frames" in w for w in result.warnings)
    drives = read_dataset(tmp_path / "ds").drives
    assert set(drives[drives.status == "unusable"].run_id) == {"short", "nan"}
    frames = read_dataset(tmp_path / "ds").frames
    assert set(frames.run_id) == {"ok", "flat"}


def test_no_usable_run_is_an_error(drive: Callable[..., Path], tmp_path: Path) -> None:
    drive(np.zeros(5), run_id="short")
    with pytest.raises(LabelError, match=r"no run could be labelled: course c run short: 5 fr"):
        label_drives([tmp_path / "drives"], tmp_path / "ds", LabelConfig())
    assert not (tmp_path / "ds").exists()


def test_a_drive_log_of_an_unknown_format_version_is_refused(tmp_path: Path) -> None:
    path = write_future_drive_log(tmp_path / "future.mcap")
    with pytest.raises(FormatVersionError, match="drive log format version 99 is not supported"):
        label_drives([path], tmp_path / "ds", LabelConfig())


def test_the_dataset_version_is_checked_on_read(
    labelled: tuple[Path, LabelResult], tmp_path: Path
) -> None:
    import shutil

    copy = tmp_path / "old"
    shutil.copytree(labelled[0], copy)
    info = json.loads((copy / INFO_PATH).read_text())
    info["format_version"] = 99
    (copy / INFO_PATH).write_text(json.dumps(info))
    with pytest.raises(
        FormatVersionError, match=r"dataset format version 99 is not supported.*re-run `drivelog"
    ):
        read_dataset(copy)


def test_an_interrupted_label_leaves_nothing_that_looks_valid(
    course_folder: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ds"
    label_drives([course_folder], out, LabelConfig())
    before = (out / INFO_PATH).read_bytes()
    calls = []

    def interrupted(*args: object, **kwargs: object) -> None:
        calls.append(args)
        if len(calls) == 2:
            raise KeyboardInterrupt
        original(*args, **kwargs)  # type: ignore[arg-type]

    original = dataset_io.write_table
    monkeypatch.setattr(dataset_io, "write_table", interrupted)
    with pytest.raises(KeyboardInterrupt):
        label_drives([course_folder], out, LabelConfig(smooth_frames=3))
    assert (out / INFO_PATH).read_bytes() == before  # the old dataset is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no partial folder left
    monkeypatch.undo()
    new = tmp_path / "new"
    monkeypatch.setattr(dataset_io, "write_table", interrupted)
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        label_drives([course_folder], new, LabelConfig())
    assert not new.exists()


def test_label_refuses_to_replace_a_folder_that_is_not_a_dataset(
    course_folder: Path, tmp_path: Path
) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(LabelError, match="is not empty and is not a drivelog dataset"):
        label_drives([course_folder], tmp_path / "mine", LabelConfig())
    with pytest.raises(LabelError, match="would replace the drive log"):
        label_drives([course_folder], course_folder, LabelConfig())
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_two_drive_logs_of_one_run_are_an_error(drive: Callable[..., Path], tmp_path: Path) -> None:
    first = drive(np.zeros(20), run_id="r")
    second = tmp_path / "copy.mcap"
    second.write_bytes(first.read_bytes())
    with pytest.raises(LabelError, match="are both course c run r"):
        label_drives([first, second], tmp_path / "ds", LabelConfig())


def test_find_drive_logs_expands_folders_and_skips_label_files(tmp_path: Path) -> None:
    (tmp_path / "a" / "deep").mkdir(parents=True)
    (tmp_path / ".hidden").mkdir()
    for name in ("a/x.mcap", "a/deep/y.mcap", "a/x.labels.mcap", ".hidden/z.mcap", "a/n.txt"):
        (tmp_path / name).write_bytes(b"")
    assert find_drive_logs([tmp_path]) == [
        (tmp_path / "a/deep/y.mcap").resolve(),
        (tmp_path / "a/x.mcap").resolve(),
    ]
    with pytest.raises(LabelError, match="no such drive log file or folder"):
        find_drive_logs([tmp_path / "missing.mcap"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(LabelError, match=r"no drive logs \(\*.mcap\) in .*empty"):
        find_drive_logs([tmp_path / "empty"])


def test_a_file_that_is_not_a_drive_log_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"not an mcap")
    with pytest.raises(DriveLogFileError, match=r"junk.mcap: not a readable MCAP"):
        label_drives([path], tmp_path / "ds", LabelConfig())


def test_labelling_is_deterministic(course_folder: Path, tmp_path: Path) -> None:
    for name in ("a", "b"):
        label_drives([course_folder], tmp_path / name, LabelConfig(align=True))
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.*"))
    assert len(files) == 4
    for relative in files:
        assert (tmp_path / "a" / relative).read_bytes() == (tmp_path / "b" / relative).read_bytes()


def test_foxglove_writes_the_labels_beside_each_run(tmp_path: Path) -> None:
    paths = write_course(tmp_path / "drives", shifts=(0,))
    result = label_drives([tmp_path / "drives"], tmp_path / "ds", LabelConfig(), foxglove=True)
    target = labels_path(paths[0])
    assert result.foxglove_files == (target,)
    assert target.name == "c1-r0.labels.mcap"
    from mcap_protobuf.decoder import DecoderFactory

    seen: dict[str, list[Any]] = {}
    schemas = {}
    with target.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages(
            topics=[SECTIONS_TOPIC, LOG_TOPIC], log_time_order=True
        ):
            seen.setdefault(channel.topic, []).append(decoded)
            assert schema is not None
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
        for schema, channel, message in reader.iter_messages([LABELS_TOPIC], log_time_order=True):
            seen.setdefault(channel.topic, []).append(json.loads(message.data))
            assert schema is not None
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert schemas[LABELS_TOPIC] == ("drivelog.FrameLabel", "jsonschema", "json")
    # the section events and the log: Foxglove's packaged protobuf schemas
    assert schemas[SECTIONS_TOPIC] == ("foxglove.Event", "protobuf", "protobuf")
    assert schemas[LOG_TOPIC] == ("foxglove.Log", "protobuf", "protobuf")
    labels = seen[LABELS_TOPIC]
    assert len(labels) == 250
    assert labels[70] == {
        "frame_index": 70,
        "label": "left",
        "label_code": -1,
        "section_index": 1,
        "role": "body",
        "steering_norm": pytest.approx(labels[70]["steering_norm"]),
    }
    assert [f["role"] for f in labels[80:100:5]] == ["buffer", "end", "end", "end"]
    events = seen[SECTIONS_TOPIC]
    assert len(events) == 5
    meta = {kv.key: kv.value for kv in events[1].metadata}
    assert meta["direction"] == "left"
    assert meta["end_start_frame"] == "85"
    assert events[1].start_time.ToNanoseconds() < events[1].end_time.ToNanoseconds()
    logs = seen[LOG_TOPIC]
    assert len(logs) == 10
    assert logs[0].level == 2  # INFO
    assert logs[0].message.startswith("section 0 straight starts: frames 0-")
    assert json.loads(metadata["drivelog.label"]["label"]) == LabelConfig().to_dict()


def test_mixed_frame_rates_are_warned(drive: Callable[..., Path], tmp_path: Path) -> None:
    drive(steering_profile(COURSE), run_id="a", fps=30.0)
    drive(steering_profile(COURSE), run_id="b", course_id="d", fps=15.0)
    result = label_drives([tmp_path / "drives"], tmp_path / "ds", LabelConfig())
    assert any(
        "differ in frame rate (15 fps: 1 runs, 30 fps: 1 runs)" in w for w in result.warnings
    )


def test_every_progress_bar_fills_even_with_runs_left_out(tmp_path: Path) -> None:
    from tests.progress import CheckedProgress

    write_course(tmp_path / "drives", shifts=(0, 4))
    make_drive_log(path=tmp_path / "drives" / "c1-short.mcap", n_frames=8, run_id="short")
    make_drive_log(  # a course whose runs have other cameras: its ends are not refined
        path=tmp_path / "drives" / "c2-a.mcap", steering_norm=steering_profile(COURSE),
        course_id="c2", run_id="a", width=84, height=47,
    )  # fmt: skip
    make_drive_log(
        path=tmp_path / "drives" / "c2-b.mcap", steering_norm=steering_profile(COURSE),
        course_id="c2", run_id="b", width=84, height=47, cameras=("left",),
    )  # fmt: skip
    progress = CheckedProgress()
    config = LabelConfig(refine_ends=True)
    label_drives([tmp_path / "drives"], tmp_path / "ds", config, foxglove=True, progress=progress)
    assert "write Foxglove label files" in [b.description for b in progress.bars]
    assert progress.unfilled() == []
