"""The naive classifier baseline (docs/spec.md §6): one class per section end, cosine at test time.

Training sees the same `PairBatch`es as the MCN. Every frame of a reference window, and of the test
window of a positive pair, lies in the section end of the batch's (course, section): that is its
class. The classifier (the MCN's Conv-4 extractor and 50-d embedding, then a dense layer over the
classes) learns those classes with cross-entropy. At test time the class layer is dropped and a test
window is compared with the reference images by cosine similarity (`ThresholdHead`), whose
threshold is calibrated on training pairs (`best_threshold`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable

    from drivelog.io.shards import PairBatch


def class_name(course_id: str, section_index: int) -> str:
    """The section-end class of a batch: ``"course/section"``."""
    return f"{course_id}/{section_index}"


def collect_classes(batches: Iterable[PairBatch]) -> list[str]:
    """The sorted section-end classes of some batches (one class per course and section)."""
    return sorted({class_name(b.course_id, b.section_index) for b in batches})


def section_end_rows(batch: PairBatch) -> np.ndarray:
    """Rows of ``batch.frames`` known to lie in the section end: every reference window's frames
    and the test frames of positive pairs. Sorted, distinct, int64."""
    positives = batch.label > 0.5
    rows = np.concatenate([batch.ref_index.ravel(), batch.test_index[positives].ravel()])
    return np.unique(rows).astype(np.int64)


def best_threshold(labels: np.ndarray, scores: np.ndarray) -> float:
    """The score threshold with the best balanced accuracy (mean of the true positive and true
    negative rates) for "score >= threshold means positive"; midpoints between distinct scores.

    With only one class present, the midpoint of the score range (0.0 when empty).
    """
    labels = np.asarray(labels, dtype=bool)
    scores = np.asarray(scores, dtype=np.float64)
    if scores.size == 0:
        return 0.0
    positives, negatives = int(labels.sum()), int((~labels).sum())
    if positives == 0 or negatives == 0:
        return float((scores.min() + scores.max()) / 2)
    values = np.unique(scores)
    candidates = np.concatenate([[values[0] - 1e-6], (values[:-1] + values[1:]) / 2])
    order = np.sort(scores[labels])
    neg_order = np.sort(scores[~labels])
    tpr = 1.0 - np.searchsorted(order, candidates, side="left") / positives
    tnr = np.searchsorted(neg_order, candidates, side="left") / negatives
    balanced = (tpr + tnr) / 2
    return float(candidates[int(np.argmax(balanced))])
