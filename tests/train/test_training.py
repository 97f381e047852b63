"""The training loop on in-memory batches: it learns, it is deterministic, it stops and resumes."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelog.errors import TrainError
from drivelog.model.checkpoint import load_checkpoint
from drivelog.model.config import PRESETS
from drivelog.model.naive import best_threshold, collect_classes, section_end_rows
from drivelog.train.batches import group_batches, merge_batches
from drivelog.train.config import TrainConfig
from drivelog.train.core import BEST_NAME, CURVE_PNG, LAST_NAME, METRICS_CSV, METRICS_JSONL
from drivelog.train.step import train_step
from drivelog.train.training import train_on_batches
from drivelog.train.validation import auroc, bce_with_logits
from tests.train.mcn_batches import SyntheticPairs, tiny_config

torch.set_num_threads(1)

TRAIN = SyntheticPairs()
VAL = SyntheticPairs(seed=1, batches_per_section=2)


def _config(**overrides: object) -> TrainConfig:
    base: dict[str, object] = {
        "model": tiny_config(),
        "epochs": 2,
        "sections_per_step": 2,
        "learning_rate": 1e-2,
        "precision": "fp32",
        "threads": 1,
        "seed": 0,
        "keep_freed_memory": False,  # a process-wide malloc setting: not in the test process
    }
    base.update(overrides)
    return TrainConfig(**base)  # type: ignore[arg-type]


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path).model_state


def _same_weights(a: Path, b: Path) -> bool:
    wa, wb = _weights(a), _weights(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


# --- pure helpers ----------------------------------------------------------------------------


def test_auroc_by_hand() -> None:
    assert auroc(np.array([0, 0, 1, 1]), np.array([0.1, 0.2, 0.8, 0.9])) == 1.0
    assert auroc(np.array([0, 0, 1, 1]), np.array([0.9, 0.8, 0.2, 0.1])) == 0.0
    assert auroc(np.array([0, 1]), np.array([0.5, 0.5])) == 0.5  # ties count half
    assert auroc(np.array([0, 1, 0, 1]), np.array([0.1, 0.4, 0.5, 0.8])) == 0.75
    assert math.isnan(auroc(np.array([1, 1]), np.array([0.1, 0.2])))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.booleans(), st.integers(min_value=0, max_value=6)), min_size=2, max_size=30
    )
)
def test_auroc_equals_the_pairwise_definition(pairs: list[tuple[bool, int]]) -> None:
    labels = np.array([p[0] for p in pairs])
    scores = np.array([p[1] for p in pairs], dtype=float)
    pos, neg = scores[labels], scores[~labels]
    if not len(pos) or not len(neg):
        assert math.isnan(auroc(labels, scores))
        return
    wins = sum(float(p > n) + 0.5 * float(p == n) for p in pos for n in neg)
    assert auroc(labels, scores) == pytest.approx(wins / (len(pos) * len(neg)))


def test_bce_matches_torch() -> None:
    labels = np.array([0.0, 1.0, 1.0, 0.0])
    logits = np.array([-30.0, 2.0, -1.0, 40.0])
    expected = torch.nn.functional.binary_cross_entropy_with_logits(
        torch.tensor(logits), torch.tensor(labels)
    )
    assert bce_with_logits(labels, logits) == pytest.approx(float(expected))


def test_merged_batches_keep_each_batch_windows() -> None:
    batches = TRAIN.batches(seed=0)[:3]
    merged = merge_batches(batches)
    assert merged.frames.shape[0] == sum(b.frames.shape[0] for b in batches)
    dense_ref = np.concatenate([b.dense()[0] for b in batches])
    dense_test = np.concatenate([b.dense()[1] for b in batches])
    np.testing.assert_array_equal(merged.frames[merged.ref_index], dense_ref)
    np.testing.assert_array_equal(merged.frames[merged.test_index], dense_test)
    np.testing.assert_array_equal(merged.label, np.concatenate([b.label for b in batches]))
    assert [len(g) for g in group_batches(iter(range(7)), 3)] == [3, 3, 1]  # type: ignore[arg-type]


def test_positive_weight_scales_the_loss_of_positives() -> None:
    """positive_weight is BCE's pos_weight: the loss of a step is the weighted mean."""
    merged = merge_batches(TRAIN.batches(seed=0)[:1])
    assert 0 < merged.label.sum() < merged.label.size  # positives and negatives

    def step(weight: float) -> tuple[float, torch.Tensor]:
        from drivelog.model.mcn import build_model

        model = build_model(tiny_config(), seed=0)
        optimizer = torch.optim.SGD(model.parameters(), lr=0.0)
        loss = train_step(
            model, optimizer, merged, device="cpu", bf16=False, positive_weight=weight
        )
        with torch.no_grad():
            model.train()
            logits = model.forward_batch(
                torch.from_numpy(merged.frames),
                torch.from_numpy(merged.ref_index),
                torch.from_numpy(merged.test_index),
            )
        return loss, logits.float()

    plain, logits = step(1.0)
    weighted, _ = step(2.0)
    y = torch.from_numpy(merged.label).float()
    per_pair = torch.nn.functional.binary_cross_entropy_with_logits(logits, y, reduction="none")
    assert plain == pytest.approx(float(per_pair.mean()), rel=1e-4)
    assert weighted == pytest.approx(float((per_pair * (1 + y)).mean()), rel=1e-4)
    with pytest.raises(TrainError, match="positive_weight must be > 0"):
        _config(positive_weight=0.0)


def test_naive_classes_and_section_end_rows() -> None:
    batches = TRAIN.batches(seed=0)
    assert collect_classes(batches) == [f"course-0/{s}" for s in range(4)]
    batch = batches[0]
    rows = section_end_rows(batch)
    expected = set(batch.ref_index.ravel()) | set(batch.test_index[batch.label > 0].ravel())
    assert set(rows.tolist()) == expected
    index = {name: k for k, name in enumerate(collect_classes(batches))}
    merged = merge_batches(batches[:2], index)
    assert merged.class_rows.shape == merged.class_ids.shape
    assert set(merged.class_ids.tolist()) <= set(index.values())
    with pytest.raises(TrainError, match="not one of the naive classifier's 1 classes"):
        merge_batches(batches[:2], {"course-9/0": 0})


def test_best_threshold_separates_by_balanced_accuracy() -> None:
    labels = np.array([0, 0, 0, 0, 1, 1], dtype=bool)
    scores = np.array([0.1, 0.2, 0.3, 0.7, 0.6, 0.9])
    threshold = best_threshold(labels, scores)
    assert 0.3 < threshold < 0.6  # catches both positives, one negative wrong
    assert best_threshold(np.array([1, 1], dtype=bool), np.array([0.2, 0.4])) == pytest.approx(0.3)
    assert best_threshold(np.zeros(0, dtype=bool), np.zeros(0)) == 0.0


# --- the loop --------------------------------------------------------------------------------


def test_training_learns_a_learnable_task(tmp_path: Path) -> None:
    result = train_on_batches(TRAIN, VAL, tmp_path / "run", _config(epochs=8))
    first, last = result.epochs[0], result.epochs[-1]
    assert len(result.epochs) == 8
    assert result.stopped == "epochs"
    assert result.steps == 8 * 6  # 12 section batches, 2 a step
    assert last.train_loss < first.train_loss
    assert last.val_loss is not None
    assert first.val_loss is not None
    assert last.val_loss < first.val_loss
    assert last.val_auroc is not None
    assert last.val_auroc > 0.9
    assert last.val_accuracy is not None
    assert last.val_accuracy > 0.8
    assert result.best_checkpoint.is_file()
    assert result.last_checkpoint.is_file()
    best = load_checkpoint(result.best_checkpoint)
    assert best.best["loss"] == min(e.val_loss for e in result.epochs if e.val_loss is not None)


def test_the_run_folder_holds_checkpoints_metrics_and_a_curve(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train_on_batches(TRAIN, VAL, run, _config(epochs=2, sections_per_step=1))
    for name in (LAST_NAME, BEST_NAME, "checkpoints/epoch-001.pt", "checkpoints/epoch-002.pt"):
        assert (run / name).is_file(), name
    records = [json.loads(line) for line in (run / METRICS_JSONL).read_text().splitlines()]
    assert [r["step"] for r in records if r["kind"] == "step"] == [10, 20]
    assert [r["epoch"] for r in records if r["kind"] == "epoch"] == [1, 2]
    lines = (run / METRICS_CSV).read_text().splitlines()
    assert lines[0].startswith("epoch,step,train_loss")
    assert len(lines) == 3
    assert (run / CURVE_PNG).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    config = json.loads((run / "config.json").read_text())
    assert config["model_config"] == tiny_config().to_dict() | {"dense_units": [8]}
    assert config["precision"] == "fp32"


def test_the_same_seed_gives_the_same_weights(tmp_path: Path) -> None:
    a = train_on_batches(TRAIN, VAL, tmp_path / "a", _config(epochs=1))
    b = train_on_batches(TRAIN, VAL, tmp_path / "b", _config(epochs=1))
    c = train_on_batches(TRAIN, VAL, tmp_path / "c", _config(epochs=1, seed=1))
    assert _same_weights(a.last_checkpoint, b.last_checkpoint)
    assert not _same_weights(a.last_checkpoint, c.last_checkpoint)
    assert a.epochs[0].train_loss == b.epochs[0].train_loss


def test_a_stopped_run_resumes_to_the_uninterrupted_result(tmp_path: Path) -> None:
    straight = train_on_batches(TRAIN, VAL, tmp_path / "straight", _config(epochs=2))
    run = tmp_path / "stopped"
    stopped = train_on_batches(TRAIN, VAL, run, _config(epochs=2, max_steps=4))
    assert stopped.stopped == "max_steps"
    assert stopped.steps == 4
    assert stopped.epochs[-1].partial
    assert not (run / "checkpoints/epoch-001.pt").exists()  # the epoch is not complete
    resumed = train_on_batches(TRAIN, VAL, run, _config(epochs=2, resume=True))
    assert resumed.steps == straight.steps == 12
    assert _same_weights(resumed.last_checkpoint, straight.last_checkpoint)
    assert [e.epoch for e in resumed.epochs] == [1, 1, 2]  # the partial epoch stays in the log


def _files(run: Path) -> dict[str, bytes]:
    """Every file of a run folder but the wall-clock timings (the documented exception)."""
    return {
        str(p.relative_to(run)): p.read_bytes()
        for p in sorted(run.rglob("*"))
        if p.is_file() and p.name != "timings.json"
    }


class _Killed(BaseException):
    """Stands for a kill -9 between two files of a checkpoint save."""


@pytest.mark.parametrize(
    ("epoch", "dies_before"),
    [(1, BEST_NAME), (1, METRICS_JSONL), (1, LAST_NAME), (2, METRICS_JSONL), (2, LAST_NAME)],
)
def test_a_run_killed_while_saving_reruns_to_the_uninterrupted_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, epoch: int, dies_before: str
) -> None:
    import drivelog.train.run_state as run_state

    straight = tmp_path / "straight"
    train_on_batches(TRAIN, VAL, straight, _config(epochs=2))
    run = tmp_path / "run"
    real_save, real_metrics = run_state.save_checkpoint, run_state.write_metrics
    saves: list[str] = []

    def dying(name: str) -> None:
        # epoch `epoch`'s save dies before `dies_before`; an earlier epoch's completes
        if name == dies_before and saves.count(LAST_NAME) == epoch - 1:
            raise _Killed
        saves.append(name)

    def save(path: Path, **kwargs: object) -> Path:
        dying(Path(path).name)
        return real_save(path, **kwargs)  # type: ignore[arg-type]

    def metrics(out_dir: Path, log: list[dict[str, object]]) -> None:
        dying(METRICS_JSONL)
        real_metrics(out_dir, log)  # type: ignore[arg-type]

    monkeypatch.setattr(run_state, "save_checkpoint", save)
    monkeypatch.setattr(run_state, "write_metrics", metrics)
    with pytest.raises(_Killed):
        train_on_batches(TRAIN, VAL, run, _config(epochs=2))
    monkeypatch.undo()
    if epoch == 1:  # no epoch is complete: nothing to resume, the rerun starts again
        assert not (run / LAST_NAME).exists()
        train_on_batches(TRAIN, VAL, run, _config(epochs=2))
    else:
        assert load_checkpoint(run / LAST_NAME).progress["epoch"] == 1  # the complete epoch's
        with pytest.raises(TrainError, match="pass --resume"):
            train_on_batches(TRAIN, VAL, run, _config(epochs=2))
        resumed = train_on_batches(TRAIN, VAL, run, _config(epochs=2, resume=True))
        assert resumed.steps == 12
    assert _files(run) == _files(straight)


def test_a_finished_run_without_its_best_checkpoint_is_completed_on_resume(
    tmp_path: Path,
) -> None:
    # what an older drivelog left when killed between `last.pt` and `best.pt`
    run = tmp_path / "run"
    train_on_batches(TRAIN, VAL, run, _config(epochs=1, max_steps=3))
    best = (run / BEST_NAME).read_bytes()
    (run / BEST_NAME).unlink()
    with pytest.raises(TrainError, match="already holds a training run"):
        train_on_batches(TRAIN, VAL, run, _config(epochs=1, max_steps=3))
    result = train_on_batches(TRAIN, VAL, run, _config(epochs=1, max_steps=3, resume=True))
    assert result.warnings == ("completed the run's missing best.pt from last.pt",)
    assert result.stopped == "max_steps"
    assert _same_weights(run / BEST_NAME, run / LAST_NAME)
    assert (run / BEST_NAME).read_bytes() == best
    before = _files(run)
    again = train_on_batches(TRAIN, VAL, run, _config(epochs=1, max_steps=3, resume=True))
    assert (again.steps, again.warnings, again.stopped) == (3, (), "max_steps")  # now whole
    assert _files(run) == before


def test_a_resumed_run_stores_what_an_uninterrupted_one_does(tmp_path: Path) -> None:
    train_on_batches(TRAIN, VAL, tmp_path / "a", _config(epochs=1, max_steps=2))
    train_on_batches(TRAIN, VAL, tmp_path / "a", _config(epochs=1, resume=True))
    train_on_batches(TRAIN, VAL, tmp_path / "b", _config(epochs=1))
    for name in ("config.json", LAST_NAME):
        a, b = (tmp_path / "a" / name).read_bytes(), (tmp_path / "b" / name).read_bytes()
        assert a == b or name == LAST_NAME, name
    assert "resume" not in load_checkpoint(tmp_path / "a" / LAST_NAME).train_config
    assert "resume" not in json.loads((tmp_path / "a" / "config.json").read_text())["train_config"]


def test_a_wall_clock_budget_stops_and_validates(tmp_path: Path) -> None:
    result = train_on_batches(TRAIN, VAL, tmp_path / "run", _config(max_minutes=1e-6))
    assert result.stopped == "max_minutes"
    assert result.steps == 1
    assert result.epochs[0].val_loss is not None


def test_without_validation_pairs_the_best_is_by_training_loss(tmp_path: Path) -> None:
    result = train_on_batches(TRAIN, None, tmp_path / "run", _config(epochs=1))
    assert result.epochs[0].val_loss is None
    assert result.best_checkpoint.is_file()
    assert result.warnings == (
        "no validation pairs: the best checkpoint is chosen by training loss",
    )


@pytest.mark.parametrize("preset", ["naive", "remDIF", "transformer", "remMEM"])
def test_every_kind_of_variant_trains(tmp_path: Path, preset: str) -> None:
    model = tiny_config(**PRESETS[preset])
    result = train_on_batches(TRAIN, VAL, tmp_path / "run", _config(model=model, epochs=1))
    metrics = result.epochs[0]
    assert math.isfinite(metrics.train_loss)
    assert metrics.val_loss is not None
    if preset in ("naive", "remDIF"):
        assert metrics.threshold is not None
        assert -1.0 <= metrics.threshold <= 1.0
    checkpoint = load_checkpoint(result.last_checkpoint)
    if preset == "naive":
        assert checkpoint.classes == [f"course-0/{s}" for s in range(4)]
        assert checkpoint.model_config.classes == 4
        threshold = checkpoint.model_state["differentiator.threshold"]
        assert float(threshold) == pytest.approx(metrics.threshold)


def test_keep_freed_memory_is_refused_for_stacked_sections(tmp_path: Path) -> None:
    config = _config(max_steps=1, keep_freed_memory=True, sections_per_step=2)
    result = train_on_batches(TRAIN, VAL, tmp_path / "run", config)
    assert any("not applied with sections_per_step > 1" in w for w in result.warnings)


def test_bf16_training_runs_on_the_cpu(tmp_path: Path) -> None:
    result = train_on_batches(
        TRAIN, VAL, tmp_path / "run", _config(epochs=1, precision="bf16", max_steps=2)
    )
    assert result.precision == "bf16"
    assert math.isfinite(result.epochs[0].train_loss)


# --- errors ----------------------------------------------------------------------------------


def test_an_existing_run_is_not_overwritten(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train_on_batches(TRAIN, VAL, run, _config(epochs=1, max_steps=1))
    with pytest.raises(TrainError, match=r"already holds a training run.*--resume"):
        train_on_batches(TRAIN, VAL, run, _config(epochs=1))


def test_resume_errors_name_the_mismatch(tmp_path: Path) -> None:
    with pytest.raises(TrainError, match="nothing to resume"):
        train_on_batches(TRAIN, VAL, tmp_path / "empty", _config(resume=True))
    run = tmp_path / "run"
    train_on_batches(TRAIN, VAL, run, _config(epochs=1))
    other_model = _config(epochs=2, resume=True, model=tiny_config(embedding=4))
    with pytest.raises(TrainError, match="embedding: expected 4, checkpoint has 8"):
        train_on_batches(TRAIN, VAL, run, other_model)
    with pytest.raises(TrainError, match=r"learning_rate: now 0\.5, the run has 0\.01"):
        train_on_batches(TRAIN, VAL, run, _config(epochs=2, resume=True, learning_rate=0.5))
    progress = _Recorder()  # resumed where it ends (killed before it exited): nothing to do
    done = train_on_batches(TRAIN, VAL, run, _config(epochs=1, resume=True), progress=progress)
    assert (done.steps, done.stopped, [e.epoch for e in done.epochs]) == (6, "epochs", [1])
    expected = f"{run}: the run is already complete at 1 epoch(s); nothing to train (pass a "
    assert progress.lines == [f"{expected}larger --epochs to train on)"]
    resumed = train_on_batches(TRAIN, VAL, run, _config(epochs=2, resume=True, threads=1))
    assert resumed.steps == 12


def test_cuda_is_refused_when_absent(tmp_path: Path) -> None:
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    with pytest.raises(TrainError, match="no CUDA device"):
        train_on_batches(TRAIN, VAL, tmp_path / "run", _config(device="cuda"))
    assert dataclasses.replace(_config(), device="cpu").device == "cpu"


def test_validation_embeds_each_distinct_frame_once() -> None:
    from drivelog.model.mcn import build_model
    from drivelog.train.validation import predict_logits

    model = build_model(tiny_config(), seed=0).eval()
    batches = VAL.batches(seed=0)
    seen: list[int] = []
    model.extractor.register_forward_hook(lambda _m, args, _o: seen.append(args[0].shape[0]))
    labels, logits = predict_logits(model, batches, device="cpu")
    distinct = {frame.tobytes() for batch in batches for frame in batch.frames}
    assert sum(seen) == len(distinct) < sum(len(b.frames) for b in batches)
    with torch.no_grad():
        direct = np.concatenate(
            [
                model.forward_batch(
                    torch.from_numpy(b.frames),
                    torch.from_numpy(b.ref_index),
                    torch.from_numpy(b.test_index),
                ).numpy()
                for b in batches
            ]
        )
    np.testing.assert_allclose(logits, direct, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(labels, np.concatenate([b.label for b in batches]))


def test_machine_settings() -> None:
    import sys

    from drivelog.allocator import keep_freed_memory
    from drivelog.train.core import native_bf16, resolve_precision

    assert keep_freed_memory() is sys.platform.startswith("linux")
    assert resolve_precision("fp32", "cpu") == "fp32"
    assert resolve_precision("bf16", "cpu") == "bf16"
    assert resolve_precision("auto", "cpu") == ("bf16" if native_bf16("cpu") else "fp32")


class _Recorder:
    """A `Progress` that remembers its bars and lines."""

    def __init__(self) -> None:
        self.bars: dict[str, float] = {}
        self.lines: list[str] = []

    def task(self, description: str, total: float | None = None):  # type: ignore[no-untyped-def]
        import contextlib

        recorder = self

        class _Task:
            def advance(self, n: float = 1) -> None:
                recorder.bars[description] = recorder.bars.get(description, 0) + n

            def update(self, *, total: float | None = None, description: str | None = None) -> None:
                pass

        recorder.bars.setdefault(description, 0)
        return contextlib.nullcontext(_Task())

    def log(self, message: str) -> None:
        self.lines.append(message)


def test_progress_shows_steps_validation_and_a_line_per_epoch(tmp_path: Path) -> None:
    progress = _Recorder()
    train_on_batches(TRAIN, VAL, tmp_path / "run", _config(epochs=1), progress=progress)
    assert progress.bars == {"train epoch 1/1": 6, "validate epoch 1": 8}
    assert len(progress.lines) == 1
    assert progress.lines[0].startswith("epoch 1: step 6, train loss")


def test_a_step_budget_sizes_the_epoch_bar(tmp_path: Path) -> None:
    """max_steps ends the epoch early: its bar's total is the steps it will run, and it fills."""
    from tests.progress import CheckedProgress

    progress = CheckedProgress()
    config = _config(epochs=1, max_steps=2)
    train_on_batches(TRAIN, VAL, tmp_path / "run", config, progress=progress, steps_per_epoch=6)
    assert progress.unfilled() == []
    assert any(b.description == "train epoch 1/1" for b in progress.bars)
