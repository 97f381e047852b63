"""Validation of the pair split after each epoch: loss, accuracy at p > 0.5 and AUROC in fp32 (the
arithmetic the scorer uses), and the naive classifier's cosine threshold.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np

from drivelog.model.naive import best_threshold
from drivelog.train.step import device_tensor

if TYPE_CHECKING:
    import torch

    from drivelog.io.shards import PairBatch
    from drivelog.model.mcn import MCN


EMBEDDING_CACHE_FEATURES: Final = 1024  # validation keeps per-frame embeddings up to this width


@dataclass(frozen=True, slots=True)
class ValidationResult:
    loss: float
    accuracy: float
    auroc: float
    examples: int
    seconds: float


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
            ref_index = device_tensor(batch.ref_index, device)
            test_index = device_tensor(batch.test_index, device)
            if use_cache:
                embeddings = _cached_embeddings(model, batch.frames, cache, device=device)
                out = model.score_embeddings(embeddings[ref_index], embeddings[test_index])
            else:
                out = model.forward_batch(
                    device_tensor(batch.frames, device), ref_index, test_index
                )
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
        for i, embedding in zip(new, model.embed(device_tensor(frames[new], device)), strict=True):
            cache[keys[i]] = embedding
    return torch.stack([cache[key] for key in keys])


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

    from drivelog.model.differentiator import ThresholdHead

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
