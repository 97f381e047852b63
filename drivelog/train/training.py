"""Train the MCN (or any variant of `MCNConfig`) on a dataset's pair shards (SPEC §5, §6).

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
    RUN_DIR/last.pt, best.pt      checkpoints (`drivelog.train.checkpoint`)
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

import csv
import dataclasses
import hashlib
import io
import json
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Protocol, TypeVar

import numpy as np

from drivelog.allocator import keep_freed_memory
from drivelog.errors import TrainError
from drivelog.io.atomic import (
    atomic_open,
    atomic_path,
    hold_folder,
    remove_stale_leftovers_of,
    write_json_atomic,
)
from drivelog.progress import NULL_PROGRESS, Progress, ProgressTask
from drivelog.timings import read_timings, write_timings
from drivelog.train.checkpoint import (
    check_same_model,
    load_checkpoint,
    save_checkpoint,
)
from drivelog.train.config import RESUMABLE_FIELDS, MCNConfig, TrainConfig
from drivelog.train.naive import best_threshold, class_name, collect_classes, section_end_rows
from drivelog.train.views import ViewConfig, two_views, view_rng

if TYPE_CHECKING:
    import torch

    from drivelog.io.shards import PairBatch
    from drivelog.train.distributed import World
    from drivelog.train.model import MCN
    from drivelog.train.oneshot_val import OneShotValidation
    from drivelog.train.sections import SectionsLike

CONFIG_NAME: Final = "config.json"
LAST_NAME: Final = "last.pt"
BEST_NAME: Final = "best.pt"
EPOCH_CHECKPOINT: Final = "checkpoints/epoch-{epoch:03d}.pt"
METRICS_JSONL: Final = "metrics.jsonl"
METRICS_CSV: Final = "metrics.csv"
CURVE_PNG: Final = "training-curve.png"
LOG_EVERY_STEPS: Final = 10
EMBEDDING_CACHE_FEATURES: Final = 1024  # validation keeps per-frame embeddings up to this width
CALIBRATION_BATCHES: Final = 32  # naive classifier: training batches its threshold is fit on

_R = TypeVar("_R", "EpochMetrics", "EpochTiming")


class PairSource(Protocol):
    """Anything that yields an epoch of `PairBatch`es for a seed (`PairReader` does)."""

    def batches(self, *, seed: int) -> Iterable[PairBatch]: ...


@dataclass(frozen=True, slots=True)
class EpochMetrics:
    """One validated epoch (or the part of one that a budget allowed); no wall-clock figures,
    so checkpoints and metrics logs are reproducible (those are `EpochTiming`)."""

    epoch: int  # 1-based
    step: int  # optimizer steps so far, all epochs
    train_loss: float
    train_examples: int
    val_loss: float | None
    val_accuracy: float | None
    val_auroc: float | None
    val_examples: int
    partial: bool  # a budget (max_steps / max_minutes) ended the epoch early
    threshold: float | None = None  # remDIF / naive classifier: the cosine threshold
    val_oneshot: float | None = None  # mean one-shot score on --val-pairs (None: not given)
    val_oneshot_passed: int | None = None  # of those pairs, how many passed

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, slots=True)
class EpochTiming:
    """The wall-clock figures of one validated epoch: printed, and kept in ``timings.json``."""

    epoch: int  # 1-based, as its `EpochMetrics`
    step: int
    train_seconds: float  # in training steps
    val_seconds: float
    examples_per_s: float  # training examples (pairs; frames for steering) per training second

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, slots=True)
class ValidationResult:
    loss: float
    accuracy: float
    auroc: float
    examples: int
    seconds: float


@dataclass(frozen=True, slots=True)
class TrainResult:
    """What a training run wrote and how it went."""

    run_dir: Path
    best_checkpoint: Path
    last_checkpoint: Path
    epochs: tuple[EpochMetrics, ...]  # every validated epoch of the run, resumed ones included
    steps: int
    stopped: str  # "epochs" | "max_steps" | "max_minutes"
    model_config: MCNConfig
    config: TrainConfig
    device: str
    precision: str  # "bf16" | "fp32": what the extractor ran in
    warnings: tuple[str, ...] = ()
    timings: tuple[EpochTiming, ...] = ()  # those known: timings.json may predate a resume

    def timing(self, metrics: EpochMetrics) -> EpochTiming | None:
        """The timing of an epoch of `epochs` (None when it was not kept)."""
        return epoch_timing(self.timings, metrics.epoch, metrics.step)


def epoch_timing(timings: Iterable[EpochTiming], epoch: int, step: int) -> EpochTiming | None:
    """The timing of the epoch validated at (``epoch``, ``step``), or None when it was not kept."""
    return next((t for t in timings if (t.epoch, t.step) == (epoch, step)), None)


# --- pure helpers ----------------------------------------------------------------------------


def auroc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney U, ties count half); NaN without both classes."""
    labels = np.asarray(labels).astype(bool).ravel()
    scores = np.asarray(scores, dtype=np.float64).ravel()
    positives = int(labels.sum())
    negatives = labels.size - positives
    if positives == 0 or negatives == 0:
        return math.nan
    _, inverse, counts = np.unique(scores, return_inverse=True, return_counts=True)
    # average 1-based rank of each distinct value
    ends = np.cumsum(counts)
    mean_rank = ends - (counts - 1) / 2.0
    rank_sum = float(mean_rank[inverse][labels].sum())
    return (rank_sum - positives * (positives + 1) / 2.0) / (positives * negatives)


def bce_with_logits(labels: np.ndarray, logits: np.ndarray) -> float:
    """Mean binary cross-entropy of logits (numerically stable)."""
    y = np.asarray(labels, dtype=np.float64)
    z = np.asarray(logits, dtype=np.float64)
    if z.size == 0:
        return math.nan
    return float(np.mean(np.maximum(z, 0) - z * y + np.log1p(np.exp(-np.abs(z)))))


@dataclass(frozen=True, slots=True)
class MergedBatch:
    """Several section batches as one: frames concatenated, window indexes offset."""

    frames: np.ndarray
    ref_index: np.ndarray
    test_index: np.ndarray
    label: np.ndarray
    class_rows: np.ndarray  # naive classifier: rows of `frames` with a known section-end class
    class_ids: np.ndarray


def merge_batches(
    batches: Sequence[PairBatch], class_index: dict[str, int] | None = None
) -> MergedBatch:
    """Stack section batches into one step's input (each keeps its own frames)."""
    offsets = np.cumsum([0] + [b.frames.shape[0] for b in batches])
    rows: list[np.ndarray] = []
    ids: list[np.ndarray] = []
    if class_index is not None:
        for batch, offset in zip(batches, offsets, strict=False):
            key = class_name(batch.course_id, batch.section_index)
            if key not in class_index:
                raise TrainError(
                    f"batch {batch.batch_id}: section end {key!r} is not one of the naive "
                    f"classifier's {len(class_index)} classes; the pair shards changed since "
                    f"training started, start a new run"
                )
            end_rows = section_end_rows(batch) + offset
            rows.append(end_rows)
            ids.append(np.full(end_rows.shape, class_index[key], dtype=np.int64))
    frames = batches[0].frames if len(batches) == 1 else np.concatenate([b.frames for b in batches])
    return MergedBatch(
        frames=frames,
        ref_index=np.concatenate([b.ref_index + o for b, o in zip(batches, offsets, strict=False)]),
        test_index=np.concatenate(
            [b.test_index + o for b, o in zip(batches, offsets, strict=False)]
        ),
        label=np.concatenate([b.label for b in batches]).astype(np.float32),
        class_rows=np.concatenate(rows) if rows else np.zeros(0, np.int64),
        class_ids=np.concatenate(ids) if ids else np.zeros(0, np.int64),
    )


def two_views_batch(merged: MergedBatch, rng: np.random.Generator) -> MergedBatch:
    """``merged`` with its reference and test frames seen through two random cameras
    (`TrainConfig.views`, `drivelog.train.views`)."""
    frames, ref_index, test_index = two_views(
        merged.frames, merged.ref_index, merged.test_index, rng, ViewConfig()
    )
    return dataclasses.replace(merged, frames=frames, ref_index=ref_index, test_index=test_index)


def group_batches(batches: Iterable[PairBatch], size: int) -> Iterator[list[PairBatch]]:
    """Consecutive groups of ``size`` batches (the last one may be smaller)."""
    group: list[PairBatch] = []
    for batch in batches:
        group.append(batch)
        if len(group) == size:
            yield group
            group = []
    if group:
        yield group


def epoch_seed(seed: int, epoch: int) -> int:
    """The batch-order seed of epoch ``epoch`` (0-based) of a run seeded ``seed``."""
    return seed * 1_000_003 + epoch


# --- the machine -----------------------------------------------------------------------------


def resolve_device(name: str) -> str:
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: no CUDA device is visible to torch; use --device cpu")
    return name


def native_bf16(device: str) -> bool:
    """Whether ``device`` has native bf16 arithmetic (CPU: AVX512-BF16 or AMX; CUDA: Ampere+)."""
    import torch

    if device == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def resolve_precision(precision: str, device: str) -> str:
    if precision == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    return precision


# --- one step, one validation ----------------------------------------------------------------


def _tensor(array: np.ndarray, device: str) -> torch.Tensor:
    import torch

    array = np.ascontiguousarray(array)
    if not array.flags.writeable:  # a read-only memory map: torch wants its own copy
        array = array.copy()
    return torch.from_numpy(array).to(device)


def train_step(
    model: MCN,
    optimizer: torch.optim.Optimizer,
    merged: MergedBatch,
    *,
    device: str,
    bf16: bool,
    positive_weight: float = 1.0,
    wrapped: Any = None,
) -> float:
    """One optimizer step on a merged batch; returns the loss (positives weighted by
    ``positive_weight``). ``wrapped``: ``model``'s `StepLoss` in DistributedDataParallel, whose
    backward all-reduces the gradients (None: one process)."""
    import torch

    frames = _tensor(merged.frames, device)
    with torch.autocast(device, dtype=torch.bfloat16, enabled=bf16):
        if wrapped is not None:  # DistributedDataParallel over a `StepLoss` of ``model``
            loss = wrapped(frames, merged, device=device, positive_weight=positive_weight)
        else:
            loss = step_loss(model, frames, merged, device=device, positive_weight=positive_weight)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def step_loss(
    model: MCN, frames: torch.Tensor, merged: MergedBatch, *, device: str, positive_weight: float
) -> torch.Tensor:
    """The training loss of one merged batch (``frames``: its frames as a tensor)."""
    import torch
    import torch.nn.functional as nnf

    if model.classifier is not None:
        logits = model.classify(frames[_tensor(merged.class_rows, device)])
        return nnf.cross_entropy(logits.float(), _tensor(merged.class_ids, device))
    logits = model.forward_batch(
        frames, _tensor(merged.ref_index, device), _tensor(merged.test_index, device)
    )
    weight = None
    if positive_weight != 1.0:
        weight = torch.tensor(positive_weight, dtype=torch.float32, device=device)
    return nnf.binary_cross_entropy_with_logits(
        logits.float(), _tensor(merged.label, device), pos_weight=weight
    )


def step_module(model: MCN) -> torch.nn.Module:
    """``model``'s `step_loss` as a module's ``forward``: what DistributedDataParallel wraps
    (it syncs gradients of what runs through its ``forward``; the MCN trains through
    ``forward_batch`` / ``classify``)."""
    import torch

    class StepLoss(torch.nn.Module):
        def __init__(self, inner: MCN) -> None:
            super().__init__()
            self.model = inner

        def forward(
            self, frames: torch.Tensor, merged: MergedBatch, *, device: str, positive_weight: float
        ) -> torch.Tensor:
            return step_loss(
                self.model, frames, merged, device=device, positive_weight=positive_weight
            )

    return StepLoss(model)


def predict_logits(
    model: MCN, batches: Iterable[PairBatch], *, device: str, max_batches: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(labels, logits) of every pair of some batches, in eval mode and fp32.

    In eval mode a frame's embedding does not depend on its batch, so each distinct frame of all
    the batches is embedded once (found by a hash of its pixels; batches of one section share
    most frames). Embeddings wider than `EMBEDDING_CACHE_FEATURES` (remFE, conv3d) are not kept.
    """
    import torch

    labels: list[np.ndarray] = []
    logits: list[np.ndarray] = []
    cache: dict[bytes, torch.Tensor] = {}
    use_cache = model.config.frame_features <= EMBEDDING_CACHE_FEATURES
    was_training = model.training
    model.eval()
    with torch.inference_mode():
        for k, batch in enumerate(batches):
            if max_batches is not None and k >= max_batches:
                break
            ref_index = _tensor(batch.ref_index, device)
            test_index = _tensor(batch.test_index, device)
            if use_cache:
                embeddings = _cached_embeddings(model, batch.frames, cache, device=device)
                out = model.score_embeddings(embeddings[ref_index], embeddings[test_index])
            else:
                out = model.forward_batch(_tensor(batch.frames, device), ref_index, test_index)
            labels.append(batch.label)
            logits.append(out.float().cpu().numpy())
    model.train(was_training)
    if not labels:
        return np.zeros(0, np.float32), np.zeros(0, np.float32)
    return np.concatenate(labels), np.concatenate(logits)


def _cached_embeddings(
    model: MCN, frames: np.ndarray, cache: dict[bytes, torch.Tensor], *, device: str
) -> torch.Tensor:
    """``[F, E]`` embeddings of a batch's frames, embedding only those not in ``cache``."""
    import torch

    frames = np.ascontiguousarray(frames)
    keys = [hashlib.blake2b(frame.data, digest_size=16).digest() for frame in frames]
    new = [i for i, key in enumerate(keys) if key not in cache]
    if new:
        for i, embedding in zip(new, model.embed(_tensor(frames[new], device)), strict=True):
            cache[keys[i]] = embedding
    return torch.stack([cache[key] for key in keys])


def _counted(batches: Iterable[PairBatch], bar: ProgressTask) -> Iterator[PairBatch]:
    for batch in batches:
        yield batch
        bar.advance()


def validate(
    model: MCN, batches: Iterable[PairBatch], *, device: str, max_batches: int | None = None
) -> ValidationResult:
    """Loss, accuracy (p > 0.5, i.e. logit > 0) and AUROC over validation batches."""
    started = time.perf_counter()
    labels, logits = predict_logits(model, batches, device=device, max_batches=max_batches)
    accuracy = float(np.mean((logits > 0) == (labels > 0.5))) if labels.size else math.nan
    return ValidationResult(
        loss=bce_with_logits(labels, logits),
        accuracy=accuracy,
        auroc=auroc(labels > 0.5, logits),
        examples=int(labels.size),
        seconds=time.perf_counter() - started,
    )


def calibrate_threshold(
    model: MCN, batches: Iterable[PairBatch], *, device: str, max_batches: int
) -> float | None:
    """Naive classifier: set the cosine threshold to the one that best separates some training
    pairs (balanced accuracy). Returns it, or None when there were no pairs."""
    import torch

    from drivelog.train.differentiator import ThresholdHead

    head = model.differentiator
    assert isinstance(head, ThresholdHead)
    labels, logits = predict_logits(model, batches, device=device, max_batches=max_batches)
    if labels.size == 0:
        return None
    cosine = logits / head.temperature + float(head.threshold.detach())
    threshold = best_threshold(labels > 0.5, cosine)
    with torch.no_grad():
        head.threshold.fill_(threshold)
    return threshold


# --- the run ---------------------------------------------------------------------------------


def train_mcn(
    dataset_root: Path, out_dir: Path, config: TrainConfig, *, progress: Progress = NULL_PROGRESS
) -> TrainResult:
    """Train ``config.model`` on ``DATASET``'s pair shards into ``out_dir`` (module docstring;
    under torchrun each rank its share, `drivelog.train.distributed`)."""
    from drivelog.io.shards import PairReader
    from drivelog.train.distributed import world_from_env
    from drivelog.train.pair_dataset import rank_steps
    from drivelog.train.sections import SectionSource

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
    return train_on_batches(
        train,
        val if val.num_batches else None,
        out_dir,
        config,
        progress=progress,
        classes=classes,
        steps_per_epoch=rank_steps(train.num_batches, config.sections_per_step, world.world_size),
        dataset=dataset_identity(Path(dataset_root)),
        sections=SectionSource.from_dataset(Path(dataset_root)) if config.val_pairs else None,
        world=world,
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
) -> TrainResult:
    """The training loop over any source of `PairBatch`es (see the module docstring).

    ``classes`` (naive classifier only) defaults to the section ends found in one pass over
    ``train``; ``steps_per_epoch`` sizes the progress bar; ``sections``: where the runs of
    ``config.val_pairs`` take their sections (None: SPEC §2's rule). One run writes into
    ``out_dir`` at a time: a second waits for the first (`hold_folder`), then finds its run there.

    ``world`` (torchrun's ranks, `drivelog.train.distributed.world_from_env`; None: one
    process): ``train`` must then read batches by index (`PairReader`,
    `drivelog.train.pair_dataset.PairBatches`); each rank trains on its share, rank 0 alone
    validates and writes ``out_dir``.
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
    with session(world, device):
        if not world.main:  # rank 0 alone writes out_dir: the others need not see it
            return _train_on_batches(
                train, val, Path(out_dir), config, progress=progress, classes=classes,
                steps_per_epoch=steps_per_epoch, dataset=dataset, sections=sections,
                world=world,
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
) -> TrainResult:
    import torch

    from drivelog.train import distributed as dist
    from drivelog.train.model import build_model

    started = time.perf_counter()
    out_dir = Path(out_dir)
    last_path, best_path = out_dir / LAST_NAME, out_dir / BEST_NAME
    warnings: list[str] = []
    if config.threads is not None:
        torch.set_num_threads(config.threads)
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
            "training options": {**_plain_train_config(config), "resume": config.resume},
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
    model = build_model(model_config, seed=config.seed).to(device)
    if config.channels_last:
        model.use_channels_last()
    optimizer = torch.optim.Adam(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    run = {"model": model, "optimizer": optimizer, "config": config, "classes": class_list}
    where = {"dataset": dataset, "device": device, "precision": precision}
    if world.distributed:
        state = _start_ranks(world, out_dir, **run, **where)  # type: ignore[arg-type]
    else:
        state = _start(out_dir, **run, **where)  # type: ignore[arg-type]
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
        if world.main and _finish_saved_run(out_dir, state):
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
                    _save(out_dir, model=model, optimizer=optimizer, config=config, state=state,
                          metrics=point, classes=class_list, complete=False)  # fmt: skip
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
        _save(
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


def _start(
    out_dir: Path,
    *,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    classes: list[str],
    dataset: dict[str, Any] | None,
    device: str,
    precision: str,
    world_size: int = 1,
) -> _RunState:
    """Clear what a killed run left, resume (or refuse to overwrite a run) and write
    ``config.json``; the state to train on from."""
    last_path = out_dir / LAST_NAME
    remove_stale_leftovers_of(out_dir)  # what a killed run left half-written
    state = _RunState(world_size=world_size)
    if config.resume:
        state = _resume(last_path, model, optimizer, config, classes, world_size=world_size)
    elif last_path.exists():
        raise TrainError(
            f"{out_dir}: already holds a training run ({LAST_NAME}); pass --resume to continue "
            f"it, or choose another output folder"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {
        "dataset": dataset or {},
        "model_config": config.model.to_dict(),
        "train_config": _plain_train_config(config),
        "classes": classes,
        "device": device,
        "precision": precision,
    }
    if world_size > 1:
        record["world_size"] = world_size
    write_json_atomic(out_dir / CONFIG_NAME, record)
    return state


def _start_ranks(
    world: World,
    out_dir: Path,
    *,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    classes: list[str],
    dataset: dict[str, Any] | None,
    device: str,
    precision: str,
) -> _RunState:
    """`_start` on rank 0; the others resume from the bytes of rank 0's ``last.pt``, sent
    through the process group (their own view of ``out_dir``, if any, is never read). An
    error of rank 0's is raised on every rank."""
    import tempfile

    from drivelog.errors import DrivelogError
    from drivelog.train.distributed import share_from_main

    state, error, data = None, None, None
    if world.main:
        try:
            state = _start(
                out_dir, model=model, optimizer=optimizer, config=config, classes=classes,
                dataset=dataset, device=device, precision=precision, world_size=world.world_size,
            )  # fmt: skip
            if config.resume:
                data = (out_dir / LAST_NAME).read_bytes()
        except DrivelogError as err:
            error = str(err)
            share_from_main(world, (error, None))
            raise
    error, data = share_from_main(world, (error, data))
    if world.main:
        assert state is not None
        return state
    if error is not None:
        raise TrainError(f"rank 0: {error}")
    if data is None:
        return _RunState(world_size=world.world_size)
    with tempfile.TemporaryDirectory(prefix="drivelog-rank-") as folder:
        path = Path(folder) / LAST_NAME
        path.write_bytes(data)
        return _resume(path, model, optimizer, config, classes, world_size=world.world_size)


def _known(cls: type[_R], record: dict[str, Any]) -> _R:
    """``cls`` from the keys of ``record`` that are its fields (a log may hold more)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in record.items() if k in names})


@dataclass
class _RunState:
    epoch: int = 0  # completed epochs
    epoch_step: int = 0  # optimizer steps done in the current epoch
    step: int = 0
    examples: int = 0
    log: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    best: dict[str, Any] = dataclasses.field(default_factory=dict)
    timings: list[dict[str, Any]] = dataclasses.field(default_factory=list)  # timings.json
    world_size: int = 1  # processes the run trains on (kept in checkpoints only when > 1)

    def progress(self) -> dict[str, Any]:
        done = {
            "epoch": self.epoch,
            "epoch_step": self.epoch_step,
            "step": self.step,
            "examples": self.examples,
        }
        if self.world_size > 1:
            done["world_size"] = self.world_size
        return done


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
    state: _RunState,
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
    from drivelog.train.differentiator import ThresholdHead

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


def _save(
    out_dir: Path,
    *,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    state: _RunState,
    metrics: EpochMetrics,
    classes: list[str],
    complete: bool,
) -> None:
    score = metrics.val_loss if metrics.val_loss is not None else metrics.train_loss
    improved = not state.best or (
        not math.isnan(score) and (math.isnan(state.best["loss"]) or score < state.best["loss"])
    )
    if metrics.val_oneshot is not None:  # --val-pairs: the highest one-shot score, then loss
        best = state.best.get("oneshot")
        improved = (
            best is None or metrics.val_oneshot > best or (metrics.val_oneshot == best and improved)
        )
    if improved:
        state.best = {"epoch": metrics.epoch, "step": metrics.step, "loss": score}
        if metrics.val_oneshot is not None:
            state.best["oneshot"] = metrics.val_oneshot
    payload: dict[str, Any] = {
        "model": model,
        "train_config": config,
        "optimizer_state": optimizer.state_dict(),
        "progress": state.progress(),
        "metrics": state.log,
        "best": state.best,
        "classes": classes,
    }
    # `last.pt` goes last: it is what a rerun resumes from, so a kill anywhere before it leaves
    # the previous `last.pt` (or none) and the rerun redoes this epoch, rewriting every file
    if complete:
        save_checkpoint(out_dir / EPOCH_CHECKPOINT.format(epoch=metrics.epoch), **payload)
    if improved:
        save_checkpoint(out_dir / BEST_NAME, **payload)
    write_metrics(out_dir, state.log)
    write_timings(out_dir, {"epochs": state.timings})
    save_checkpoint(out_dir / LAST_NAME, **payload)


def _finish_saved_run(out_dir: Path, state: _RunState) -> bool:
    """A finished run whose ``best.pt`` is missing (an older drivelog wrote ``last.pt`` first,
    and a kill between the two left it so): write ``best.pt`` from the checkpoint of
    the best epoch, ``last.pt`` or ``checkpoints/epoch-NNN.pt``, and the metrics again.
    Returns whether it had anything to complete."""
    from drivelog.train.checkpoint import load_payload, save_payload

    best_path = out_dir / BEST_NAME
    if best_path.is_file() or not state.best:
        return False
    candidates = [out_dir / LAST_NAME, out_dir / EPOCH_CHECKPOINT.format(epoch=state.best["epoch"])]
    for candidate in candidates:
        if not candidate.is_file():
            continue
        data = load_payload(candidate, missing="no such checkpoint")
        if dict(data.get("progress") or {}).get("step") == state.best.get("step"):
            save_payload(best_path, data)
            write_metrics(out_dir, state.log)
            write_timings(out_dir, {"epochs": state.timings})
            return True
    raise TrainError(
        f"{out_dir}: the run is finished but its {BEST_NAME} (epoch {state.best['epoch']}, "
        f"step {state.best['step']}) is missing and no checkpoint holds it; use {LAST_NAME}, "
        f"or train again into a new folder"
    )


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


def _plain_train_config(config: TrainConfig) -> dict[str, Any]:
    """The training options as stored: no model (stored beside), no ``resume`` (how this
    invocation started, not what the run trains: a resumed run stores what an uninterrupted one
    does)."""
    data = config.to_dict()
    data.pop("model", None)
    data.pop("resume", None)
    return data


def _resume(
    last_path: Path,
    model: MCN,
    optimizer: torch.optim.Optimizer,
    config: TrainConfig,
    classes: list[str],
    *,
    world_size: int = 1,
) -> _RunState:
    if not last_path.is_file():
        raise TrainError(
            f"{last_path.parent}: nothing to resume (no {LAST_NAME}); drop --resume to start a "
            f"new run there"
        )
    checkpoint = load_checkpoint(last_path)
    check_same_model(config.model, checkpoint.model_config, where=last_path)
    saved = dict(checkpoint.train_config)
    current = _plain_train_config(config)
    diffs = [
        f"{name}: now {current.get(name)!r}, the run has {saved.get(name)!r}"
        for name in sorted(set(current) | set(saved))
        if name not in RESUMABLE_FIELDS | {"resume"} and current.get(name) != saved.get(name)
    ]
    if diffs:
        raise TrainError(
            f"{last_path}: --resume with other training options ({'; '.join(diffs)}); use the "
            f"run's options (see {CONFIG_NAME}) or start a new run"
        )
    if checkpoint.classes != classes:
        raise TrainError(
            f"{last_path}: the run's section-end classes differ from the dataset's now; the pair "
            f"shards changed, start a new run"
        )
    p = checkpoint.progress
    trained_on = int(p.get("world_size", 1))
    if trained_on != world_size:
        raise TrainError(
            f"{last_path}: the run trains on {trained_on} process(es), this invocation has "
            f"{world_size}; resume it with torchrun --nproc-per-node (x --nnodes) giving "
            f"{trained_on} (1: plain drivelog train), or start a new run"
        )
    model.load_state_dict(checkpoint.model_state)
    optimizer.load_state_dict(checkpoint.optimizer_state)
    return _RunState(
        epoch=int(p.get("epoch", 0)),
        epoch_step=int(p.get("epoch_step", 0)),
        step=int(p.get("step", 0)),
        examples=int(p.get("examples", 0)),
        log=list(checkpoint.metrics),
        best=dict(checkpoint.best),
        timings=_earlier_timings(last_path.parent),
        world_size=world_size,
    )


def _earlier_timings(out_dir: Path) -> list[dict[str, Any]]:
    """The epoch timings an earlier invocation left in ``timings.json`` (none if it is lost)."""
    epochs = read_timings(out_dir).get("epochs")
    return [t for t in epochs if isinstance(t, dict)] if isinstance(epochs, list) else []


# --- the metrics log and the curve -----------------------------------------------------------


def write_metrics(out_dir: Path, log: list[dict[str, Any]]) -> None:
    """``metrics.jsonl`` (every record), ``metrics.csv`` (epochs) and ``training-curve.png``."""
    write_metrics_log(out_dir, log, [f.name for f in dataclasses.fields(EpochMetrics)])
    plot_training_curve(out_dir / CURVE_PNG, log)


def write_metrics_log(out_dir: Path, log: list[dict[str, Any]], columns: Sequence[str]) -> None:
    """``metrics.jsonl``: every record of ``log``; ``metrics.csv``: the epoch records'
    ``columns`` (the MCN's and the steering trainer's logs alike)."""
    with atomic_open(out_dir / METRICS_JSONL, "w") as handle:
        for record in log:
            handle.write(json.dumps(record, sort_keys=True) + "\n")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for record in log:
        if record["kind"] == "epoch":
            writer.writerow({k: record.get(k) for k in columns})
    with atomic_open(out_dir / METRICS_CSV, "w") as handle:
        handle.write(buffer.getvalue())


@contextmanager
def curve_figure(
    path: Path, log: list[dict[str, Any]], *, loss: str
) -> Iterator[tuple[Any, Any, list[dict[str, Any]]]]:
    """A two-panel training curve, written to ``path`` on exit (matplotlib Agg, PNG without a
    Software stamp: the same log gives the same bytes). The left panel already holds the
    training loss (each logged step and each epoch's mean; y label ``loss``); yields (left axes,
    right axes, the log's epoch records) for the caller to draw the rest; then every panel gets
    a grid and a legend."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # the backend stays the caller's
    from matplotlib.figure import Figure

    steps = [r for r in log if r["kind"] == "step"]
    epochs = [r for r in log if r["kind"] == "epoch"]
    figure = Figure(figsize=(10, 4), constrained_layout=True)
    FigureCanvasAgg(figure)
    left, right = figure.subplots(1, 2)
    try:
        if steps:
            left.plot([r["step"] for r in steps], [r["loss"] for r in steps], label="train (steps)")
        left.plot(
            [r["step"] for r in epochs],
            [r["train_loss"] for r in epochs],
            "o-",
            label="train (epoch)",
        )
        left.set(xlabel="optimizer step", ylabel=loss, title="loss")
        yield left, right, epochs
        for axes in (left, right):
            axes.grid(alpha=0.3)
            if axes.get_legend_handles_labels()[0]:
                axes.legend()
        with atomic_path(path) as tmp:
            figure.savefig(tmp, format="png", dpi=100, metadata={"Software": None})
    finally:
        figure.clear()


def plot_training_curve(path: Path, log: list[dict[str, Any]]) -> None:
    """Loss (training steps and validation) and validation accuracy / AUROC over the steps."""
    with curve_figure(path, log, loss="binary cross-entropy") as (left, right, epochs):
        val = [r for r in epochs if r.get("val_loss") is not None]
        if val:
            steps = [r["step"] for r in val]
            left.plot(steps, [r["val_loss"] for r in val], "s-", label="validation")
            right.plot(steps, [r["val_accuracy"] for r in val], "o-", label="val accuracy")
            auc = [r for r in val if r.get("val_auroc") is not None]
            right.plot(
                [r["step"] for r in auc], [r["val_auroc"] for r in auc], "s-", label="val AUROC"
            )
        right.set(xlabel="optimizer step", ylim=(0.0, 1.02), title="validation")
