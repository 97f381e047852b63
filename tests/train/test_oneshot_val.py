"""Training validation by the one-shot score on held-out runs (`TrainConfig.val_pairs`): a real
tiny dataset (drive logs -> label -> pairs), two runs of its course kept out of it, a real
training run that scores them at every validation point and chooses best.pt by it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from drivelog.errors import TrainError
from drivelog.evaluate.one_shot import evaluate_one_shot
from drivelog.evaluate.sections import SectionSource
from drivelog.label import LabelConfig, label_drives
from drivelog.model.checkpoint import load_checkpoint
from drivelog.model.config import model_preset
from drivelog.model.mcn_scorer import load_scorer
from drivelog.pairs import PairsConfig, build_pairs
from drivelog.train.config import TrainConfig
from drivelog.train.core import BEST_NAME, METRICS_JSONL
from drivelog.train.training import train_mcn
from tests.factories import course_runs

torch.set_num_threads(1)

HEIGHT, WIDTH = 16, 24
SECTIONS = [("straight", 50), ("left", 40), ("straight", 45)]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(dataset of runs 0-1, pairs file of held-out runs 2 <-> 3 of the same course)."""
    root = tmp_path_factory.mktemp("oneshot-val")
    drives, held = root / "drives", root / "held"
    course_runs(drives, SECTIONS, runs=4)
    held.mkdir()
    for run in ("run2", "run3"):
        shutil.move(drives / f"{run}.mcap", held / f"{run}.mcap")
    dataset = root / "dataset"
    label_drives([drives], dataset, LabelConfig())
    build_pairs(dataset, PairsConfig(height=HEIGHT, width=WIDTH, augment=()))
    pairs = root / "held.toml"
    pairs.write_text(
        '[[pair]]\nteach = "held/run2.mcap"\nrepeat = "held/run3.mcap"\n\n'
        '[[pair]]\nteach = "held/run3.mcap"\nrepeat = "held/run2.mcap"\n'
    )
    return dataset, pairs


def _config(**fields: object) -> TrainConfig:
    model = model_preset("lstm", height=HEIGHT, width=WIDTH, filters=8, embedding=8, layers=3)
    return TrainConfig(
        model=model,
        epochs=1,
        threads=1,
        precision="fp32",
        keep_freed_memory=False,
        **fields,  # type: ignore[arg-type]
    )


@pytest.mark.slow
def test_best_checkpoint_is_the_one_with_the_highest_one_shot_score(
    data: tuple[Path, Path], tmp_path: Path
) -> None:
    dataset, pairs = data
    config = _config(max_steps=6, val_every_steps=2, val_pairs=str(pairs))
    result = train_mcn(dataset, tmp_path / "run", config)
    records = [
        json.loads(line) for line in (tmp_path / "run" / METRICS_JSONL).read_text().splitlines()
    ]
    points = [r for r in records if r["kind"] == "epoch"]
    assert [p["step"] for p in points] == [2, 4, 6]  # every 2 steps, the last at the end
    for point in points:
        assert 0.0 <= point["val_oneshot"] <= 1.0
        assert point["val_oneshot_passed"] in (0, 1, 2)
    # best.pt: the highest one-shot score; among equals the first with the lowest val loss
    expected = points[0]
    for point in points[1:]:
        if point["val_oneshot"] > expected["val_oneshot"] or (
            point["val_oneshot"] == expected["val_oneshot"]
            and point["val_loss"] < expected["val_loss"]
        ):
            expected = point
    best = load_checkpoint(result.best_checkpoint)
    assert best.progress["step"] == expected["step"]
    # the logged score is what `drivelog eval` gives best.pt on the same pairs
    scorer = load_scorer(tmp_path / "run" / BEST_NAME)
    source = SectionSource.from_dataset(dataset)
    held = pairs.parent / "held"
    scores = [
        evaluate_one_shot(
            scorer, held / a, held / b, label_config=source, height=HEIGHT, width=WIDTH
        ).score
        for a, b in (("run2.mcap", "run3.mcap"), ("run3.mcap", "run2.mcap"))
    ]
    assert sum(scores) / 2 == pytest.approx(expected["val_oneshot"], abs=1e-6)


@pytest.mark.slow
def test_without_val_pairs_nothing_changes(data: tuple[Path, Path], tmp_path: Path) -> None:
    dataset, _ = data
    result = train_mcn(dataset, tmp_path / "run", _config(max_steps=2))
    assert [m.val_oneshot for m in result.epochs] == [None]
    assert [m.step for m in result.epochs] == [2]


def test_an_empty_pairs_file_is_a_one_line_error(data: tuple[Path, Path], tmp_path: Path) -> None:
    dataset, _ = data
    empty = tmp_path / "none.toml"
    empty.write_text("")
    with pytest.raises(TrainError, match=r"--val-pairs: .*none.toml: no \[\[pair\]\] tables"):
        train_mcn(dataset, tmp_path / "run", _config(max_steps=1, val_pairs=str(empty)))


@pytest.fixture(scope="module")
def run_split(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset of 4 runs of one course whose pairs hold out two whole runs (--split run)."""
    root = tmp_path_factory.mktemp("run-split")
    course_runs(root / "drives", SECTIONS, runs=4)
    dataset = root / "dataset"
    label_drives([root / "drives"], dataset, LabelConfig())
    config = PairsConfig(height=HEIGHT, width=WIDTH, augment=(), split="run", val_fraction=0.5)
    build_pairs(dataset, config)
    return dataset


def test_held_out_run_pairs_are_the_runs_the_split_holds_out(
    run_split: Path, data: tuple[Path, Path], tmp_path: Path
) -> None:
    from drivelog.io.shards import read_pairs_manifest
    from drivelog.train.oneshot_val import held_out_run_pairs

    [(course, held)] = read_pairs_manifest(run_split).data["split"]["val_runs"].items()
    assert len(held) == 2
    pairs = held_out_run_pairs(run_split)
    a, b = sorted(held)
    assert [p.name for p in pairs] == [f"{course}:{a}->{b}", f"{course}:{b}->{a}"]
    assert pairs[0].teach == (run_split.parent / "drives" / f"{a}.mcap").resolve()
    assert held_out_run_pairs(run_split, max_pairs=1) == pairs[:1]
    # a random split holds out no whole run: nothing to pair
    assert held_out_run_pairs(data[0]) == []
    # one held-out run: taught on the first training run, repeated on the held-out one
    one = tmp_path / "one"
    label_drives([run_split.parent / "drives"], one, LabelConfig())
    build_pairs(
        one, PairsConfig(height=HEIGHT, width=WIDTH, augment=(), split="run", val_fraction=0.25)
    )
    [(course, [held_one])] = read_pairs_manifest(one).data["split"]["val_runs"].items()
    first_trained = min({"run0", "run1", "run2", "run3"} - {held_one})
    assert [p.name for p in held_out_run_pairs(one)] == [f"{course}:{first_trained}->{held_one}"]


@pytest.mark.slow
def test_a_run_split_validates_by_one_shot_score_by_default(
    run_split: Path, tmp_path: Path
) -> None:
    result = train_mcn(run_split, tmp_path / "run", _config(max_steps=4, val_every_steps=2))
    scores = [m.val_oneshot for m in result.epochs]
    assert len(scores) == 2
    assert all(s is not None and 0.0 <= s <= 1.0 for s in scores)
    plain = train_mcn(run_split, tmp_path / "plain", _config(max_steps=2, val_held_out_runs=False))
    assert [m.val_oneshot for m in plain.epochs] == [None]
