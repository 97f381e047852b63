"""`build_pairs` on real datasets: what it writes, determinism, engines, resume, bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from drivelog.contracts.dataset import DRIVES_PATH, INFO_PATH
from drivelog.contracts.shards import (
    FRAMES_DIR,
    MANIFEST_NAME,
    PAIRS_DIR,
    PAIRS_SECTIONS_PATH,
)
from drivelog.errors import ContractError, FormatVersionError, PairsError
from drivelog.io.atomic import sha256_file
from drivelog.io.shards import read_frames_manifest, read_pairs_manifest
from drivelog.pairs import PairsConfig, build_pairs, pairs_stats
from drivelog.timings import TIMINGS_NAME
from tests.pairs.conftest import TINY_SHARDS, CourseSpec, build_dataset

if TYPE_CHECKING:
    from collections.abc import Callable

CONFIG = PairsConfig(frame_shard_bytes=TINY_SHARDS)


def _files(root: Path) -> dict[str, str]:
    """sha256 of every file the pairs stage wrote but its wall-clock figures (timings.json)."""
    paths = [
        p
        for d in (FRAMES_DIR, PAIRS_DIR)
        for p in (root / d).rglob("*")
        if p.is_file() and p.name != TIMINGS_NAME
    ]
    return {str(p.relative_to(root)): sha256_file(p) for p in sorted(paths)}


def test_counts_follow_spec_5(built_dataset: Path) -> None:
    stats = pairs_stats(built_dataset)
    assert stats.mismatches == ()
    by_course = {row["course_id"]: row for row in stats.by_course()}
    # alpha: 4 sections, section 1 has a 5-frame body: 3 x (324 + 648) + 324
    assert by_course["alpha"]["positives"] == 4 * 324
    assert by_course["alpha"]["negatives"] + by_course["alpha"]["near_negatives"] == 3 * 648
    assert by_course["alpha+mirror"]["expected"] == by_course["alpha"]["expected"] == 3240
    assert by_course["beta"]["expected"] == 3 * 972
    assert [(s.course_id, s.section_index) for s in stats.without_negatives] == [
        ("alpha", 1),
        ("alpha+mirror", 1),
    ]
    assert stats.total("train") + stats.total("val") == 2 * (3240 + 2916)


def test_sections_of_every_course_with_augmented_ones(built_dataset: Path) -> None:
    sections = pq.read_table(built_dataset / PAIRS_SECTIONS_PATH).to_pandas()
    assert sorted(sections["course_id"].unique()) == [
        "alpha",
        "alpha+mirror",
        "beta",
        "beta+mirror",
    ]
    alpha = sections[(sections["course_id"] == "alpha") & (sections["run_id"] == "run0")]
    mirror = sections[(sections["course_id"] == "alpha+mirror") & (sections["run_id"] == "run0")]
    assert alpha["direction"].tolist() == ["straight", "left", "straight", "right"]
    assert mirror["direction"].tolist() == ["straight", "right", "straight", "left"]
    assert set(mirror["source_course_id"]) == {"alpha"}
    meta = json.loads(
        pq.ParquetFile(built_dataset / PAIRS_SECTIONS_PATH).metadata.metadata[b"drivelog"]
    )
    assert PairsConfig.from_dict(meta["config"]) == CONFIG


def test_pair_shards_are_index_rows_with_config_metadata(built_dataset: Path) -> None:
    manifest = read_pairs_manifest(built_dataset)
    handle = pq.ParquetFile(manifest.folder / manifest.shards[0].path)
    meta = json.loads(handle.metadata.metadata[b"drivelog"])
    assert PairsConfig.from_dict(meta["config"]) == CONFIG
    assert meta["split"]["mode"] == "random"
    table = handle.read().to_pandas()
    assert table["pair_id"].tolist() == list(range(len(table)))
    assert set(table["kind"]) == {"positive", "negative", "near-negative"}
    assert set(table["augmentation"]) == {"none", "mirror"}
    assert (table["label"] == (table["kind"] == "positive")).all()
    assert manifest.data["counts"]["pairs"] == len(table)
    assert PairsConfig.from_dict(manifest.config) == CONFIG
    frames = read_frames_manifest(built_dataset)
    assert manifest.data["frames_manifest_sha256"] == frames.sha256
    assert frames.config == CONFIG.frame_config()
    assert len(frames.runs) == 12  # 2 courses x 3 runs x (itself + mirror)


def test_same_inputs_and_seed_give_byte_identical_files(
    small_dataset: Path, built_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    again = dataset_copy(small_dataset)
    build_pairs(again, CONFIG)
    assert _files(again) == _files(built_dataset)
    other = dataset_copy(small_dataset)
    build_pairs(other, PairsConfig(frame_shard_bytes=TINY_SHARDS, seed=1))
    a, b = _files(built_dataset), _files(other)
    assert all(a[k] == b[k] for k in a if k.startswith(FRAMES_DIR))  # seed does not touch pixels
    assert a["pairs/chunk-000/file-000.parquet"] != b["pairs/chunk-000/file-000.parquet"]


def test_a_process_pool_writes_the_same_bytes(
    small_dataset: Path, built_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    build_pairs(root, CONFIG, jobs=2)
    assert _files(root) == _files(built_dataset)


@pytest.mark.slow
def test_ray_writes_the_same_bytes(
    small_dataset: Path, built_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    ray = pytest.importorskip("ray")
    root = dataset_copy(small_dataset)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        result = build_pairs(root, CONFIG, engine="ray")
    finally:
        ray.shutdown()
    assert result.frame_shards_written == len(read_frames_manifest(root).shards)
    assert _files(root) == _files(built_dataset)


def test_rerun_keeps_good_shards_and_remakes_bad_ones(
    built_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(built_dataset)
    reference = _files(built_dataset)
    shards = read_frames_manifest(root).shards
    damaged = root / FRAMES_DIR / shards[3].path
    data = bytearray(damaged.read_bytes())
    data[len(data) // 2] ^= 0xFF  # a flipped byte inside a data page
    damaged.write_bytes(bytes(data))
    (root / FRAMES_DIR / shards[5].path).unlink()
    stray = root / FRAMES_DIR / "chunk-000" / ".file-009.parquet.partial-999"
    stray.write_bytes(b"half a shard")
    result = build_pairs(root, CONFIG)
    assert result.frame_shards_written == 2
    assert result.frame_shards_reused == len(shards) - 2
    assert not stray.exists()
    assert _files(root) == reference


def test_an_interrupted_build_leaves_no_manifest_and_resumes(
    small_dataset: Path, built_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    last = root / "drives" / "beta-run2.mcap"
    intact = last.read_bytes()
    last.write_bytes(intact[: len(intact) // 3])  # a drive log that breaks mid-build
    with pytest.raises(PairsError, match=r"beta-run2.mcap.*cannot preprocess its frames"):
        build_pairs(root, CONFIG)
    assert not (root / FRAMES_DIR / MANIFEST_NAME).exists()
    assert not (root / PAIRS_DIR / MANIFEST_NAME).exists()
    written = sorted((root / FRAMES_DIR).rglob("*.parquet"))
    assert written  # the runs before it were done
    assert not [p for p in (root / FRAMES_DIR).rglob("*") if ".partial-" in p.name]
    last.write_bytes(intact)
    result = build_pairs(root, CONFIG)
    assert result.frame_shards_reused == len(written)
    assert _files(root) == _files(built_dataset)


def test_runs_not_ok_are_left_out(tmp_path: Path) -> None:
    spec = CourseSpec("c", [("straight", 40)], runs=3, status={"run1": "inconsistent"})
    root = build_dataset(tmp_path / "dataset", [spec])
    result = build_pairs(root, PairsConfig(augment=()))
    assert result.skipped_runs == (("c", "run1", "inconsistent"),)
    assert result.positives == (6 * 2) ** 2
    assert {r.run_id for r in read_frames_manifest(root).runs} == {"run0", "run2"}


def test_negatives_reach_back_fills_short_sections(
    small_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    result = build_pairs(root, PairsConfig(negatives_reach_back=True, augment=()))
    assert result.sections_without_negatives == ()
    assert result.warnings() == []
    assert pairs_stats(root).mismatches == ()


def test_crop_and_mirror_make_four_courses(
    small_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    result = build_pairs(root, PairsConfig(augment=("mirror", "crop", "near-neg")))
    assert result.courses == (
        "alpha",
        "alpha+crop",
        "alpha+mirror",
        "alpha+mirror+crop",
        "beta",
        "beta+crop",
        "beta+mirror",
        "beta+mirror+crop",
    )
    assert pairs_stats(root).mismatches == ()


def test_not_a_dataset(tmp_path: Path) -> None:
    with pytest.raises(ContractError, match="not a drivelog dataset"):
        build_pairs(tmp_path, CONFIG)


def test_a_dataset_of_an_unknown_version(
    small_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    info = json.loads((root / INFO_PATH).read_text())
    info["format_version"] = 99
    (root / INFO_PATH).write_text(json.dumps(info))
    with pytest.raises(FormatVersionError, match="dataset format version 99 is not supported"):
        build_pairs(root, CONFIG)


def test_a_dataset_without_ok_runs(
    small_dataset: Path, dataset_copy: Callable[[Path], Path]
) -> None:
    root = dataset_copy(small_dataset)
    drives = pd.read_parquet(root / DRIVES_PATH)
    drives["status"] = "inconsistent"
    from drivelog.contracts.dataset import DRIVES_COLUMNS
    from drivelog.io.dataset import write_table

    write_table(root / DRIVES_PATH, drives, DRIVES_COLUMNS, {"format_version": 1})
    with pytest.raises(PairsError, match="no runs with status ok to pair"):
        build_pairs(root, CONFIG)


def test_a_missing_drive_log(small_dataset: Path, dataset_copy: Callable[[Path], Path]) -> None:
    root = dataset_copy(small_dataset)
    (root / "drives" / "alpha-run1.mcap").unlink()
    with pytest.raises(PairsError, match="course 'alpha' run 'run1' is missing"):
        build_pairs(root, CONFIG)


def test_unknown_engine(small_dataset: Path, dataset_copy: Callable[[Path], Path]) -> None:
    with pytest.raises(PairsError, match="unknown engine 'spark'"):
        build_pairs(dataset_copy(small_dataset), CONFIG, engine="spark")


def test_frames_match_a_direct_decode(built_dataset: Path) -> None:
    from drivelog.io.drive_log import read_model_frames
    from drivelog.io.shards import PairReader

    reader = PairReader(built_dataset)
    direct = read_model_frames(built_dataset / "drives/beta-run1.mcap", height=47, width=84)
    assert np.array_equal(reader.run_frames("beta", "run1"), direct)


def test_a_dataset_written_by_drivelog_label(tmp_path: Path) -> None:
    from drivelog.label.build import label_drives
    from drivelog.label.config import LabelConfig
    from tests.factories import make_drive_log, steering_profile

    profile = steering_profile([("straight", 45), ("left", 40), ("straight", 45)])
    for r in range(3):
        make_drive_log(
            path=tmp_path / "drives" / f"c-{r}.mcap",
            steering_norm=profile,
            course_id="c",
            run_id=f"r{r}",
            width=168,
            height=94,
        )
    label_drives([tmp_path / "drives"], tmp_path / "dataset", LabelConfig())
    result = build_pairs(tmp_path / "dataset", PairsConfig())
    assert result.pairs == 2 * 3 * (324 + 648)  # course + mirror, 3 sections, 3 runs
    assert pairs_stats(tmp_path / "dataset").mismatches == ()
