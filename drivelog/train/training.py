"""Train the MCN (or any variant of `MCNConfig`) on a dataset's pair shards (docs/spec.md §5, §6).

``train_mcn(DATASET, RUN_DIR, TrainConfig(...))`` reads the train and val splits with
`drivelog.io.shards.PairReader` and trains with Adam and binary cross-entropy on the paper's
batches: 8 pairs from ONE section of one course (``sections_per_step`` > 1 stacks several into one
optimizer step, each still from one section). The extractor runs once per distinct frame
(`MCN.forward_batch`), in bf16 where the CPU has native bf16, channels-last.

Each epoch ends with a validation pass (loss, accuracy at p > 0.5, AUROC) in fp32, the same
arithmetic the scorer uses, and checkpoints: ``checkpoints/epoch-NNN.pt``, ``last.pt`` and
``best.pt`` (lowest validation loss). ``max_steps`` and ``max_minutes`` stop a run early; it then
validates and writes ``last.pt``, and ``resume=True`` continues where it stopped, on the same batch
order (a seed fixes the initial weights and every epoch's order: same seed, data and thread count
=> the same weights on the CPU). ``last.pt`` is written after every other file of an epoch, so a
run killed at any point resumes from a ``last.pt`` whose epoch is complete on disk.

Run folder::

    RUN_DIR/config.json           train + model config, the dataset's identity, classes
    RUN_DIR/last.pt, best.pt      checkpoints (`drivelog.model.checkpoint`)
    RUN_DIR/checkpoints/epoch-001.pt ...
    RUN_DIR/metrics.jsonl         one record per logged step ("kind": "step") and epoch ("epoch")
    RUN_DIR/metrics.csv           one row per epoch
    RUN_DIR/training-curve.png    losses, accuracy and AUROC over the run
    RUN_DIR/timings.json          seconds and pairs/s per epoch (`drivelog.timings`): the one file
                                  that differs between two runs of the same data and seed

Every other file is the same, byte for byte, for the same data, seed and thread count; a
``max_minutes`` budget stops where the clock says, so such a run is not repeatable.

`train_on_batches` is the same loop over any source of `PairBatch`es (tests, studies).

Under ``torchrun`` (`drivelog.train.distributed`) every rank trains its share of each step's
batches in DistributedDataParallel and only rank 0 validates and writes the run folder; at
world size 1 nothing of that runs and the files are the single process's, byte for byte.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, TypeVar

import numpy as np

from drivelog.allocator import keep_freed_memory
from drivelog.errors import TrainError
from drivelog.io.atomic import hold_folder
from drivelog.model.naive import class_name, collect_classes
from drivelog.progress import NULL_PROGRESS, Progress, ProgressTask
from drivelog.train.batches import PairSource, group_batches, merge_batches, two_views_batch
from drivelog.train.config import TrainConfig
from drivelog.train.core import (
    BEST_NAME,
    LAST_NAME,
    LOG_EVERY_STEPS,
    EpochTiming,
    epoch_seed,
    resolve_device,
    resolve_precision,
    torch_threads,
)
from drivelog.train.epochs import EpochMetrics, TrainResult
from drivelog.train.run_state import (
    RunState,
    finish_saved_run,
    plain_train_config,
    save_epoch,
    start_ranks,
    start_run,
)
from drivelog.train.step import step_module, train_step
from drivelog.train.validation import calibrate_threshold, validate
from drivelog.train.views import view_rng

if TYPE_CHECKING:
    from drivelog.evaluate.sections import SectionsLike
    from drivelog.evaluate.table import EvalPair
    from drivelog.io.shards import PairBatch
    from drivelog.model.mcn import MCN
    from drivelog.train.distributed import World
    from drivelog.train.oneshot_val import OneShotValidation


CALIBRATION_BATCHES: Final = 32  # naive classifier: training batches its threshold is fit on

_R = TypeVar("_R", "EpochMetrics", "EpochTiming")


def _counted(batches: Iterable[PairBatch], bar: ProgressTask) -> Iterator[PairBatch]:
    for batch in batches:
        yield batch
        bar.advance()


# --- the run ---------------------------------------------------------------------------------


def train_mcn(
    dataset_root: Path, out_dir: Path, config: TrainConfig, *, progress: Progress = NULL_PROGRESS
) -> TrainResult:
    """Train ``config.model`` on ``DATASET``'s pair shards into ``out_dir`` (module docstring;
    under torchrun each rank its share, `drivelog.train.distributed`)."""
    from drivelog.evaluate.sections import SectionSource
    from drivelog.io.shards import PairReader
    from drivelog.train.distributed import world_from_env
    from drivelog.train.pair_dataset import rank_steps

    train = PairReader(Path(dataset_root), split="train")
    val = PairReader(Path(dataset_root), split="val")
    if train.num_batches == 0:
        raise TrainError(
            f"{dataset_root}: the pair shards hold no training pairs; check `drivelog pairs "
            f"stats` (sections too short?) and rebuild with `drivelog pairs build`"
        )
    model_config = config.model
    shape = (train.channels, train.height, train.width)
    wanted = (model_config.channels, model_config.height, model_config.width)
    if shape != wanted:
        raise TrainError(
            f"{dataset_root}: frames are {shape[0]}x{shape[1]}x{shape[2]} (CxHxW) but the model "
            f"expects {wanted[0]}x{wanted[1]}x{wanted[2]}; set the model's channels/height/width "
            f"to the dataset's, or rebuild the pairs at the model's size"
        )
    if model_config.window != train.window:
        raise TrainError(
            f"{dataset_root}: windows are {train.window} frames, the model expects "
            f"{model_config.window}"
        )
    classes = None
    if model_config.head == "classifier":
        classes = _dataset_classes(Path(dataset_root))
    world = world_from_env()
    held_out: list[EvalPair] = []  # rank 0 alone validates
    if config.val_pairs is None and config.val_held_out_runs and world.main:
        from drivelog.train.oneshot_val import held_out_run_pairs

        held_out = held_out_run_pairs(Path(dataset_root))
    return train_on_batches(
        train,
        val if val.num_batches else None,
        out_dir,
        config,
        progress=progress,
        classes=classes,
        steps_per_epoch=rank_steps(train.num_batches, config.sections_per_step, world.world_size),
        dataset=dataset_identity(Path(dataset_root)),
        sections=SectionSource.from_dataset(Path(dataset_root))
        if config.val_pairs or held_out
        else None,
        world=world,
        held_out=held_out,
    )


def dataset_identity(dataset_root: Path) -> dict[str, str | None]:
    """What ``config.json`` records of the dataset a run trained on: the checksums of its
    ``meta/info.json`` and pair manifest (None where missing), not its path, so the same
    training on a copy of the dataset, wherever it lies, writes the same bytes."""
    from drivelog.contracts.dataset import INFO_PATH
    from drivelog.contracts.shards import MANIFEST_NAME, PAIRS_DIR
    from drivelog.io.atomic import sha256_file

    files = {
        "info_sha256": dataset_root / INFO_PATH,
        "pairs_manifest_sha256": dataset_root / PAIRS_DIR / MANIFEST_NAME,
    }
    return {key: sha256_file(path) if path.is_file() else None for key, path in files.items()}


def _dataset_classes(dataset_root: Path) -> list[str]:
    """Naive classifier classes: every (course, section) of ``pairs/sections.parquet``."""
    from drivelog.contracts.shards import PAIRS_SECTIONS_COLUMNS, PAIRS_SECTIONS_PATH
    from drivelog.io.dataset import read_table

    table = read_table(
        dataset_root / PAIRS_SECTIONS_PATH,
        PAIRS_SECTIONS_COLUMNS,
        "rebuild the shards with `drivelog pairs build DATASET`",
    )
    keys = {
        class_name(str(c), int(s))
        for c, s in zip(table.course_id, table.section_index, strict=True)
    }
    return sorted(keys)


def train_on_batches(
    train: PairSource,
    val: PairSource | None,
    out_dir: Path,
    config: TrainConfig,
    *,
    progress: Progress = NULL_PROGRESS,
    classes: Sequence[str] | None = None,
    steps_per_epoch: int | None = None,
    dataset: dict[str, Any] | None = None,
    sections: SectionsLike = None,
    world: World | None = None,
    held_out: Sequence[EvalPair] = (),
) -> TrainResult:
    """The training loop over any source of `PairBatch`es (see the module docstring).

    ``classes`` (naive classifier only) defaults to the section ends found in one pass over
    ``train``; ``steps_per_epoch`` sizes the progress bar; ``sections``: where the runs of
    ``config.val_pairs`` take their sections (None: docs/spec.md §2's rule). One run writes into
    ``out_dir`` at a time: a second waits for the first (`hold_folder`), then finds its run there.

    ``world`` (torchrun's ranks, `drivelog.train.distributed.world_from_env`; None: one
    process): ``train`` must then read batches by index (`PairReader`,
    `drivelog.train.pair_dataset.PairBatches`); each rank trains on its share, rank 0 alone
    validates and writes ``out_dir``.

    ``held_out``: one-shot validation pairs to use where ``config.val_pairs`` is None (`train_mcn`
    gives those of the runs a ``--split run`` dataset holds out).
    """
    from drivelog.train.distributed import SINGLE, session

    world = SINGLE if world is None else world
    if world.distributed and not hasattr(train, "batch"):
        raise TrainError(
            f"{type(train).__name__}: training on {world.world_size} processes deals batches "
            f"by index; pass a PairReader or drivelog.train.pair_dataset.PairBatches"
        )
    device = resolve_device(config.device)
    if not world.main:
        progress = NULL_PROGRESS
    with session(world, device), torch_threads(config.threads):
        if not world.main:  # rank 0 alone writes out_dir: the others need not see it
            return _train_on_batches(
                train, val, Path(out_dir), config, progress=progress, classes=classes,
                steps_per_epoch=steps_per_epoch, dataset=dataset, sections=sections,
                world=world, held_out=held_out,
            )  # fmt: skip
        with hold_folder(Path(out_dir), on_wait=progress.log):
            return _train_on_batches(
                train,
                val,
                Path(out_dir),
                config,
                progress=progress,
                classes=classes,
                steps_per_epoch=steps_per_epoch,
                dataset=dataset,
                sections=sections,
                world=world,
                held_out=held_out,
            )


def _train_on_batches(
    train: PairSource,
    val: PairSource | None,
    out_dir: Path,
    config: TrainConfig,
    *,
    progress: Progress,
    classes: Sequence[str] | None,
    steps_per_epoch: int | None,
    dataset: dict[str, Any] | None,
    sections: SectionsLike,
    world: World,
    held_out: Sequence[EvalPair],
) -> TrainResult:
    import torch

    from drivelog.model.mcn import build_model
    from drivelog.train import distributed as dist

    started = time.perf_counter()
    out_dir = Path(out_dir)
    last_path, best_path = out_dir / LAST_NAME, out_dir / BEST_NAME
    warnings: list[str] = []
    if config.keep_freed_memory and config.sections_per_step == 1:
        keep_freed_memory()
    elif config.keep_freed_memory:
        warnings.append(
            "keep_freed_memory is not applied with sections_per_step > 1 (the heap would "
            "fragment and grow); glibc's default malloc is used"
        )
    device = resolve_device(config.device)
    precision = resolve_precision(config.precision, device)

    model_config = config.model
    class_list: list[str] = []
    if model_config.head == "classifier":
        class_list = (
            list(classes) if classes is not None else collect_classes(train.batches(seed=0))
        )
        if not class_list:
            raise TrainError("the naive classifier found no section ends to learn")
        model_config = dataclasses.replace(model_config, classes=len(class_list))
        config = dataclasses.replace(config, model=model_config)
    class_index = {name: k for k, name in enumerate(class_list)} if class_list else None

    dist.check_agreement(
        world,
        {
            "training options": {**plain_train_config(config), "resume": config.resume},
            "dataset": dataset or {},
            "section-end classes": class_list,
            "batches": getattr(train, "num_batches", None),
        },
    )
    share: PairSource = train
    if world.distributed:
        from drivelog.train.pair_dataset import RankShare

        share = RankShare(train, world, config.sections_per_step)  # type: ignore[arg-type]
    oneshot = None
    if config.val_pairs and world.main:
        from drivelog.train.oneshot_val import OneShotValidation

        oneshot = OneShotValidation.load(
            Path(config.val_pairs), sections=sections, model=model_config
        )
    elif held_out and world.main:
        from drivelog.train.oneshot_val import OneShotValidation

        oneshot = OneShotValidation.from_pairs(
            held_out, sections=sections, model=model_config, what="held-out runs"
        )
        progress.log(
            f"one-shot validation on {len(held_out)} pair(s) of the runs the pair split holds "
            f"out: {', '.join(p.label for p in held_out)}; best.pt by its mean"
        )
    model = build_model(model_config, seed=config.seed).to(device)
    if config.channels_last:
        model.use_channels_last()
    optimizer = torch.optim.Adam(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    run = {"model": model, "optimizer": optimizer, "config": config, "classes": class_list}
    where = {"dataset": dataset, "device": device, "precision": precision}
    if world.distributed:
        state = start_ranks(world, out_dir, **run, **where)  # type: ignore[arg-type]
    else:
        state = start_run(out_dir, **run, **where)  # type: ignore[arg-type]
    wrapped = None
    if world.distributed:
        unused = model.classifier is not None
        wrapped = dist.wrap_model(step_module(model), world, device, unused=unused)
    if val is None:
        warnings.append("no validation pairs: the best checkpoint is chosen by training loss")
    stopped = "epochs"
    at_max_steps = config.max_steps is not None and state.step >= config.max_steps
    if state.epoch >= config.epochs or at_max_steps:
        # resumed where it already ends (a run killed after its last checkpoint, before it
        # exited): nothing to train; complete what an older drivelog may have left out
        stopped = "epochs" if state.epoch >= config.epochs else "max_steps"
        done, more = (
            (f"{state.epoch} epoch(s)", "--epochs")
            if stopped == "epochs"
            else (f"step {state.step}", "--max-steps")
        )
        if world.main and finish_saved_run(out_dir, state):
            warnings.append(f"completed the run's missing {BEST_NAME} from {LAST_NAME}")
        progress.log(
            f"{out_dir}: the run is already complete at {done}; nothing to train (pass a "
            f"larger {more} to train on)"
        )

    bf16 = precision == "bf16"
    deadline = None if config.max_minutes is None else started + config.max_minutes * 60.0
    for epoch in range(state.epoch, config.epochs if stopped == "epochs" else state.epoch):
        torch.manual_seed(epoch_seed(config.seed, epoch) + world.rank * dist.RANK_SEED_STRIDE)
        model.train()
        losses: list[float] = []
        examples, seconds = 0, 0.0
        groups = group_batches(
            share.batches(seed=epoch_seed(config.seed, epoch)), config.sections_per_step
        )
        complete = True
        description = f"train epoch {epoch + 1}/{config.epochs}"
        total = steps_per_epoch
        if total is not None and config.max_steps is not None:  # the budget ends it sooner
            total = min(total, state.epoch_step + config.max_steps - state.step)
        due = False  # a --val-every-steps point fell on the last step and the epoch goes on
        with progress.task(description, total=total) as bar:
            if state.epoch_step:
                bar.advance(state.epoch_step)
            for k, group in enumerate(groups):
                if k < state.epoch_step:
                    continue
                if due and world.main:
                    point, timing = _end_epoch(
                        model, train, val, config, state, epoch=epoch, losses=losses,
                        examples=examples, seconds=seconds, partial=True, device=device,
                        progress=progress, oneshot=oneshot,
                    )  # fmt: skip
                    save_epoch(out_dir, model=model, optimizer=optimizer, config=config,
                               state=state, metrics=point, classes=class_list,
                               complete=False)  # fmt: skip
                    progress.log(_epoch_line(point, timing))
                    model.train()
                merged = merge_batches(group, class_index)
                if config.views and model.classifier is None:
                    at = state.step * world.world_size + world.rank  # state.step at one process
                    merged = two_views_batch(merged, view_rng(config.seed, at))
                tick = time.perf_counter()
                loss = train_step(
                    model,
                    optimizer,
                    merged,
                    device=device,
                    bf16=bf16,
                    positive_weight=config.positive_weight,
                    wrapped=wrapped,
                )
                count = int(merged.label.shape[0])
                late = False
                if world.distributed:  # every rank's loss and pairs; stop when any is late
                    late = deadline is not None and time.perf_counter() >= deadline
                    loss, count, late = dist.all_step_figures(
                        world, loss, count, late, device=device
                    )
                losses.append(loss)
                seconds += time.perf_counter() - tick
                examples += count
                state.step += 1
                state.epoch_step = k + 1
                bar.advance()
                if state.step % LOG_EVERY_STEPS == 0:
                    recent = float(np.mean(losses[-LOG_EVERY_STEPS:]))
                    state.log.append(
                        {"kind": "step", "epoch": epoch + 1, "step": state.step, "loss": recent}
                    )
                    bar.update(description=f"{description} loss {recent:.3f}")
                every = config.val_every_steps
                due = every is not None and state.step % every == 0
                reason = _budget_spent(
                    config, state.step, None if world.distributed else deadline
                ) or ("max_minutes" if late else "")
                if reason:
                    stopped = reason
                    complete = next(groups, None) is None
                    break
        state.examples += examples
        if complete:
            state.epoch, state.epoch_step = epoch + 1, 0
        if not world.main:  # rank 0 validates and writes; the others go on to the next epoch
            if stopped != "epochs":
                break
            continue
        metrics, timing = _end_epoch(
            model,
            train,
            val,
            config,
            state,
            epoch=epoch,
            losses=losses,
            examples=examples,
            seconds=seconds,
            partial=not complete,
            device=device,
            progress=progress,
            oneshot=oneshot,
        )
        save_epoch(
            out_dir,
            model=model,
            optimizer=optimizer,
            config=config,
            state=state,
            metrics=metrics,
            classes=class_list,
            complete=complete,
        )
        progress.log(_epoch_line(metrics, timing))
        if stopped != "epochs":
            break

    epochs = tuple(_known(EpochMetrics, r) for r in state.log if r["kind"] == "epoch")
    names = {f.name for f in dataclasses.fields(EpochTiming)}
    timings = tuple(_known(EpochTiming, t) for t in state.timings if names <= set(t))
    return TrainResult(
        run_dir=out_dir,
        best_checkpoint=best_path,
        last_checkpoint=last_path,
        epochs=epochs,
        steps=state.step,
        stopped=stopped,
        model_config=model_config,
        config=config,
        device=device,
        precision=precision,
        warnings=tuple(warnings),
        timings=timings,
    )


def _known(cls: type[_R], record: dict[str, Any]) -> _R:
    """``cls`` from the keys of ``record`` that are its fields (a log may hold more)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in record.items() if k in names})


def _budget_spent(config: TrainConfig, step: int, deadline: float | None) -> str:
    if config.max_steps is not None and step >= config.max_steps:
        return "max_steps"
    if deadline is not None and time.perf_counter() >= deadline:
        return "max_minutes"
    return ""


def _end_epoch(
    model: MCN,
    train: PairSource,
    val: PairSource | None,
    config: TrainConfig,
    state: RunState,
    *,
    epoch: int,
    losses: list[float],
    examples: int,
    seconds: float,
    partial: bool,
    device: str,
    progress: Progress,
    oneshot: OneShotValidation | None = None,
) -> tuple[EpochMetrics, EpochTiming]:
    from drivelog.model.differentiator import ThresholdHead

    threshold = None
    if model.classifier is not None and config.calibrate_threshold:
        threshold = calibrate_threshold(
            model,
            train.batches(seed=2**31 - 1 - epoch),
            device=device,
            max_batches=CALIBRATION_BATCHES,
        )
    elif isinstance(model.differentiator, ThresholdHead):
        threshold = float(model.differentiator.threshold.detach())
    result = None
    if val is not None:
        available = getattr(val, "num_batches", None)
        total = (
            config.val_batches
            if available is None
            else min(int(available), config.val_batches or int(available))
        )
        with progress.task(f"validate epoch {epoch + 1}", total=total) as bar:
            result = validate(
                model,
                _counted(val.batches(seed=0), bar),
                device=device,
                max_batches=config.val_batches,
            )
    started = time.perf_counter()
    one = None if oneshot is None else oneshot.score(model)
    oneshot_seconds = time.perf_counter() - started
    metrics = EpochMetrics(
        epoch=epoch + 1,
        step=state.step,
        train_loss=float(np.mean(losses)) if losses else math.nan,
        train_examples=examples,
        val_loss=None if result is None else result.loss,
        val_accuracy=None if result is None else result.accuracy,
        val_auroc=None if result is None or math.isnan(result.auroc) else result.auroc,
        val_examples=0 if result is None else result.examples,
        partial=partial,
        threshold=threshold,
        val_oneshot=None if one is None else one.mean,
        val_oneshot_passed=None if one is None else one.passed,
    )
    timing = EpochTiming(
        epoch=epoch + 1,
        step=state.step,
        train_seconds=seconds,
        val_seconds=(0.0 if result is None else result.seconds) + oneshot_seconds,
        examples_per_s=examples / seconds if seconds > 0 else 0.0,
    )
    state.log.append({"kind": "epoch", **metrics.to_dict()})
    state.timings.append(timing.to_dict())
    return metrics, timing


def _epoch_line(m: EpochMetrics, timing: EpochTiming) -> str:
    val = (
        f"val loss {m.val_loss:.4f} acc {m.val_accuracy:.3f} auroc "
        f"{'n/a' if m.val_auroc is None else f'{m.val_auroc:.3f}'}"
        if m.val_loss is not None
        else "no validation pairs"
    )
    if m.val_oneshot is not None:
        val += f", one-shot {m.val_oneshot:.3f} ({m.val_oneshot_passed} passed)"
    part = " (stopped early)" if m.partial else ""
    return (
        f"epoch {m.epoch}{part}: step {m.step}, train loss {m.train_loss:.4f}, {val}, "
        f"{timing.examples_per_s:.1f} pairs/s"
    )
