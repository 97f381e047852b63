"""`drivelog export lerobot`: a labelled dataset as a LeRobot v3.0 dataset.

The schema checks read the files with pyarrow/pandas against LeRobot's format as its source
defines it (lerobot 0.4.4: ``datasets/utils.py``, ``lerobot_dataset.py``, ``compute_stats.py``);
they always run. `test_opens_with_lerobot` opens the export with the real
``LeRobotDataset``; it runs where ``lerobot`` imports (it does not install beside this
project's torch pin: see the module's README section).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.errors import ContractError, DriveLogFileError, ExportError
from drivelog.export.lerobot import (
    CODEBASE_VERSION,
    DIRECTION_CODES,
    ROLE_CODES,
    LeRobotExportConfig,
    export_lerobot,
)
from drivelog.io.dataset import read_dataset
from drivelog.io.drive_log import DriveLogReader
from drivelog.label import LabelConfig, label_drives
from tests.factories import course_runs, make_drive_log, steering_profile

runner = CliRunner()
COURSE = [("straight", 30), ("left", 25), ("straight", 30), ("right", 25)]
STATS = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
DEFAULT_FEATURES = {"timestamp", "frame_index", "episode_index", "index", "task_index"}


@pytest.fixture(scope="module")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One course: 3 ok runs of `COURSE` (2 cameras, 96 x 64) and an inconsistent 4th run."""
    root = tmp_path_factory.mktemp("lerobot-dataset")
    course_runs(root / "drives", COURSE)
    odd = [("straight", 30), ("right", 25), ("straight", 30)]
    make_drive_log(
        path=root / "drives" / "run3.mcap", steering_norm=steering_profile(odd),
        course_id="course", run_id="run3", width=96, height=64, seed=3,
    )  # fmt: skip
    label_drives([root / "drives"], root / "dataset", LabelConfig())
    return root / "dataset"


@pytest.fixture(scope="module")
def exported(labelled: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("lerobot-out") / "lerobot"
    result = runner.invoke(app, ["export", "lerobot", str(labelled), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert "3 episodes" in result.output
    return out


def _data(out: Path) -> pd.DataFrame:
    files = sorted((out / "data").glob("chunk-*/file-*.parquet"))
    return pd.concat([pq.read_table(f).to_pandas() for f in files], ignore_index=True)


def _episodes(out: Path) -> pd.DataFrame:
    return pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pandas()


def test_info_has_lerobot_keys_and_features(exported: Path, labelled: Path) -> None:
    info = json.loads((exported / "meta/info.json").read_text())
    dataset = read_dataset(labelled)
    ok = dataset.frames[dataset.frames.run_id.isin(["run0", "run1", "run2"])]
    assert info["codebase_version"] == CODEBASE_VERSION == "v3.0"
    assert info["total_episodes"] == 3
    assert (
        info["total_frames"] == len(ok) == sum(sum(n for _, n in COURSE) + 8 * r for r in range(3))
    )
    assert info["total_tasks"] == 3
    assert info["fps"] == 30
    assert info["splits"] == {"train": "0:3"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] is None
    features = info["features"]
    assert set(features) >= DEFAULT_FEATURES
    for camera in ("left", "right"):
        image = features[f"observation.images.{camera}"]
        assert image == {
            "dtype": "image", "shape": [64, 96, 3], "names": ["height", "width", "channels"],
        }  # fmt: skip
    assert features["action"] == {
        "dtype": "float32", "shape": [2], "names": ["steering", "throttle"],
    }  # fmt: skip
    assert features["observation.state"] == features["action"]
    for key in ("section.index", "section.direction", "section.role"):
        assert features[key]["dtype"] == "int64"
    assert features["section.in_end"]["dtype"] == "bool"
    assert all("/" not in key for key in features)  # LeRobot refuses '/' in feature names
    # the data files' columns are the features, in their order
    schema = pq.read_schema(next((exported / "data").glob("chunk-*/file-*.parquet")))
    assert schema.names == list(features)


def test_data_schema_is_the_one_datasets_reads(exported: Path) -> None:
    """The arrow types `datasets.Features` gives LeRobot's features (image struct, fixed-size
    lists) and the ``huggingface`` metadata it writes."""
    schema = pq.read_schema(exported / "data/chunk-000/file-000.parquet")
    image = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    assert schema.field("observation.images.left").type == image
    assert schema.field("action").type == pa.list_(pa.float32(), 2)
    assert schema.field("timestamp").type == pa.float32()
    assert schema.field("index").type == pa.int64()
    assert schema.field("section.in_end").type == pa.bool_()
    hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["observation.images.left"] == {"_type": "Image"}
    assert hf["action"] == {"feature": {"dtype": "float32", "_type": "Value"}, "length": 2,
                            "_type": "List"}  # fmt: skip
    assert hf["index"] == {"dtype": "int64", "_type": "Value"}


def test_frames_carry_the_drive_logs_pictures_commands_and_labels(
    exported: Path, labelled: Path
) -> None:
    data = _data(exported)
    dataset = read_dataset(labelled)
    assert list(data["index"]) == list(range(len(data)))
    run1 = data[data.episode_index == 1].reset_index(drop=True)
    want = dataset.frames[dataset.frames.run_id == "run1"].sort_values("frame_index")
    want = want.reset_index(drop=True)
    assert list(run1.frame_index) == list(range(len(want)))
    assert list(run1["drive.frame_index"]) == list(want.frame_index)
    assert list(run1["drive.log_time_ns"]) == list(want.log_time_ns)
    np.testing.assert_allclose(run1.timestamp, np.arange(len(want)) / 30, atol=1e-6)
    action = np.stack(run1.action.to_numpy())
    np.testing.assert_array_equal(action[:, 0], (want.steering_norm / 100).astype(np.float32))
    np.testing.assert_array_equal(action[:, 1], want.throttle.astype(np.float32))
    assert action[:, 0].min() < -0.5 < 0.5 < action[:, 0].max()  # a left and a right turn
    state = np.stack(run1["observation.state"].to_numpy())
    np.testing.assert_array_equal(state[1:], action[:-1])
    np.testing.assert_array_equal(state[0], action[0])
    assert list(run1["section.index"]) == list(want.section_index)
    assert list(run1["section.direction"]) == [DIRECTION_CODES[v] for v in want.label]
    assert list(run1["section.role"]) == [ROLE_CODES[v] for v in want.role]
    assert list(run1["section.in_end"]) == list(want.role == "end")
    assert run1["section.in_end"].sum() == 4 * 15  # every section's last 15 frames
    with DriveLogReader(dataset.drive_path("course", "run1")) as reader:
        frames = list(reader.iter_frames(40, 43))
    for frame in frames:
        row = run1[run1["drive.frame_index"] == frame.index].iloc[0]
        assert row["observation.images.left"]["bytes"] == bytes(frame.images[0])
        assert row["observation.images.right"]["bytes"] == bytes(frame.images[1])


def test_episodes_tasks_and_stats(exported: Path) -> None:
    episodes = _episodes(exported)
    assert list(episodes.episode_index) == [0, 1, 2]
    assert list(episodes.run_id) == ["run0", "run1", "run2"]
    assert list(episodes.length) == [110, 118, 126]
    assert list(episodes.dataset_from_index) == [0, 110, 228]
    assert list(episodes.dataset_to_index) == [110, 228, 354]
    assert list(episodes["data/chunk_index"]) == [0, 0, 0]
    assert list(episodes["data/file_index"]) == [0, 0, 0]
    assert [list(t) for t in episodes.tasks] == [["go straight", "turn left", "turn right"]] * 3
    tasks = pd.read_parquet(exported / "meta/tasks.parquet")
    assert list(tasks.index) == ["go straight", "turn left", "turn right"]
    assert list(tasks.task_index) == [0, 1, 2]
    data = _data(exported)
    names = [tasks.index[k] for k in data.task_index]
    directions = {0: "go straight", 1: "turn left", 2: "turn right"}
    assert names == [directions[d] for d in data["section.direction"]]

    stats = json.loads((exported / "meta/stats.json").read_text())
    info = json.loads((exported / "meta/info.json").read_text())
    assert set(stats) == set(info["features"])
    assert all(set(s) == STATS for s in stats.values())
    image = np.array(stats["observation.images.left"]["mean"])
    assert image.shape == (3, 1, 1)  # per channel, 0..1, as LeRobot's compute_episode_stats
    assert 0 < image.min() <= image.max() < 1
    assert stats["observation.images.left"]["count"] == [354]
    table = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet")
    means = np.array(table.column("stats/observation.images.left/mean").to_pylist())
    assert means.shape == (3, 3, 1, 1)
    weighted = (means * np.array([110, 118, 126])[:, None, None, None]).sum(0) / 354
    np.testing.assert_allclose(image, weighted, rtol=1e-12)  # LeRobot's aggregate_stats
    action = np.stack(data.action.to_numpy())
    np.testing.assert_allclose(
        stats["action"]["mean"], action.astype(np.float64).mean(0), atol=1e-9
    )
    np.testing.assert_allclose(stats["action"]["min"], action.min(0))
    assert stats["index"]["count"] == [354]
    assert episodes["stats/action/max"].iloc[0] is not None


def test_same_dataset_same_bytes(exported: Path, labelled: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    export_lerobot(labelled, again)
    files = sorted(p.relative_to(exported) for p in exported.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for name in files:
        assert (exported / name).read_bytes() == (again / name).read_bytes(), name


def test_labelled_runs_and_split_data_files(labelled: Path, tmp_path: Path) -> None:
    out = tmp_path / "all"
    config = LeRobotExportConfig(runs="labelled", data_files_size_in_mb=0.3)
    result = export_lerobot(labelled, out, config=config)
    episodes = _episodes(out)
    assert result.episodes == 4
    assert list(episodes.run_id) == ["run0", "run1", "run2", "run3"]
    assert list(episodes.status) == ["ok", "ok", "ok", "inconsistent"]
    assert result.data_files == len(list((out / "data").glob("chunk-000/file-*.parquet"))) > 1
    data = _data(out)
    assert list(data["index"]) == list(range(len(data)))
    for row in episodes.to_dict("records"):  # an episode lies whole in the file it names
        chunk, file = row["data/chunk_index"], row["data/file_index"]
        path = out / f"data/chunk-{chunk:03d}/file-{file:03d}.parquet"
        rows = pq.read_table(path, columns=["episode_index", "index"]).to_pandas()
        mine = rows[rows.episode_index == row["episode_index"]]
        assert len(mine) == row["length"]
        assert mine["index"].iloc[0] == row["dataset_from_index"]


def test_errors_are_one_line_and_leave_nothing(labelled: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = runner.invoke(app, ["export", "lerobot", str(tmp_path), "-o", str(out)])
    assert result.exit_code != 0
    assert "not a drivelog dataset" in result.output
    assert not out.exists()

    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = runner.invoke(app, ["export", "lerobot", str(labelled), "-o", str(out)])
    assert result.exit_code != 0
    assert "already exists" in result.output
    assert "--overwrite" in result.output
    args = ["export", "lerobot", str(labelled), "-o", str(out), "--overwrite", "-q"]
    result = runner.invoke(app, args)
    assert result.exit_code != 0
    assert "no LeRobot dataset" in result.output
    assert (out / "keep.txt").read_text() == "mine"

    with pytest.raises(ExportError, match="--runs 'some'"):
        LeRobotExportConfig(runs="some")


def test_overwrite_replaces_an_earlier_export(labelled: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    export_lerobot(labelled, out)
    (out / "stale.txt").write_text("old")
    export_lerobot(labelled, out, config=LeRobotExportConfig(runs="labelled"), overwrite=True)
    assert not (out / "stale.txt").exists()
    assert json.loads((out / "meta/info.json").read_text())["total_episodes"] == 4


def test_a_missing_drive_log_fails_whole(labelled: Path, tmp_path: Path) -> None:
    """A run that cannot be read fails the export after others were written: no OUT, no
    temporary folder left."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(labelled.parent, copy)
    (copy / "drives" / "run2.mcap").unlink()
    out = tmp_path / "out"
    with pytest.raises((DriveLogFileError, ContractError, ExportError), match="run2"):
        export_lerobot(copy / "dataset", out)
    assert list(tmp_path.iterdir()) == [copy]


def test_opens_with_lerobot(
    exported: Path, labelled: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The real `LeRobotDataset` opens the export from disk (no hub): episodes, frames, values."""
    from PIL import Image  # LeRobot decodes with PIL (a dependency of lerobot)

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf" / "datasets"))
    lerobot = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    dataset = lerobot.LeRobotDataset("drivelog/test", root=exported)
    assert dataset.num_episodes == 3
    assert dataset.num_frames == len(dataset) == 354
    assert dataset.fps == 30
    assert dataset.meta.camera_keys == ["observation.images.left", "observation.images.right"]
    item = dataset[120]  # episode 1, its frame 10
    assert int(item["episode_index"]) == 1
    assert int(item["frame_index"]) == 10
    assert item["task"] == "go straight"
    data = _data(exported)
    row = data.iloc[120]
    np.testing.assert_array_equal(item["action"].numpy(), row.action)
    np.testing.assert_array_equal(item["observation.state"].numpy(), row["observation.state"])
    picture = item["observation.images.left"]
    assert tuple(picture.shape) == (3, 64, 96)
    want = np.asarray(Image.open(io.BytesIO(row["observation.images.left"]["bytes"])))
    np.testing.assert_allclose(picture.numpy().transpose(1, 2, 0), want / 255.0, atol=1e-6)
    windows = lerobot.LeRobotDataset(
        "drivelog/test", root=exported, delta_timestamps={"action": [0.0, 1 / 30, 2 / 30]}
    )
    last = windows[109]  # the last frame of episode 0: the next two are padding
    assert last["action_is_pad"].tolist() == [False, True, True]
    assert dataset.meta.stats["observation.images.left"]["mean"].shape == (3, 1, 1)
