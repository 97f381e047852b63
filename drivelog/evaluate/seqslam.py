"""A training-free SeqSLAM-style section-end detector: the baseline beside the MCN.

After Milford & Wyeth's SeqSLAM, cut down to the one-shot question "is the live window the end of
this section?":

- `embed`: each camera's image to grey, downsampled (32 x 16 by default), patch-normalised (every
  8 x 8 patch to zero mean and unit spread), the cameras' vectors concatenated;
- `score`: the difference matrix ``D[t, s]`` = mean absolute difference between live frame ``t`` and
  reference frame ``s`` of the two 10-frame windows; a line search over speed ratios (0.7 .. 1.4)
  and over where the newest live frame falls in the reference (its second half) for the straight
  path through ``D`` with the lowest mean difference; that cost becomes a probability
  ``p = sigmoid((threshold - cost) / temperature)``, so ``p > 0.5`` exactly when the cost is
  below ``threshold``.

``threshold`` is the baseline's one fitted number: `calibrate_seqslam` picks it on training
courses only (the middle of the widest range of thresholds that passes the most sections of their
(teach, repeat) pairs),
and `save_baseline` stores it with the config in a small JSON "checkpoint" that `load_baseline`
(and ``drivelog eval --model``) reads back.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from drivelog import __version__
from drivelog.errors import EvalError
from drivelog.evaluate.metric import MetricConfig, OneShotReport, score_one_shot, true_runs
from drivelog.io.atomic import write_json_atomic
from drivelog.progress import NULL_PROGRESS, Progress

SEQSLAM_FORMAT: Final = "drivelog-seqslam"
SEQSLAM_FORMAT_VERSION: Final = 1
_GREY: Final = np.array([0.299, 0.587, 0.114], dtype=np.float32)  # ITU-R BT.601 luma of RGB


@dataclass(frozen=True, slots=True)
class SeqSLAMConfig:
    """The matcher's fixed parameters (only the threshold is calibrated)."""

    grey_width: int = 32  # pixels per camera after downsampling
    grey_height: int = 16
    patch: int = 8  # side of the normalisation patches, pixels (divides both sides)
    speed_min: float = 0.7  # slowest repeat / teach speed ratio of the line search
    speed_max: float = 1.4  # fastest
    speed_steps: int = 8  # ratios searched, evenly spaced
    min_overlap: int = 5  # live frames a path must align with reference frames
    temperature: float = 0.05  # cost units per logit: how soft the step at the threshold is
    window: int = 10  # frames per window

    def __post_init__(self) -> None:
        problems = []
        if self.grey_width % self.patch or self.grey_height % self.patch or self.patch < 2:
            problems.append(
                f"patch {self.patch} must be >= 2 and divide {self.grey_width}x{self.grey_height}"
            )
        if not 0 < self.speed_min <= self.speed_max or self.speed_steps < 1:
            problems.append(
                f"speeds {self.speed_min}..{self.speed_max} in {self.speed_steps} steps"
            )
        if not 1 <= self.min_overlap <= self.window:
            problems.append(f"min_overlap {self.min_overlap} must lie in 1..{self.window}")
        if self.temperature <= 0:
            problems.append(f"temperature {self.temperature} must be > 0")
        if problems:
            raise EvalError("seqslam config: " + "; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def alignment_masks(config: SeqSLAMConfig) -> np.ndarray:
    """float32 ``[A, T, T]`` path weights over ``D[t, s]``, each path's weights summing to 1.

    A path puts the newest live frame (t = T-1) at reference frame ``e`` (``min_overlap - 1 ..
    T - 1``) and walks back at speed ratio ``v``: live frame ``t`` meets reference frame
    ``round(e - v * (T - 1 - t))`` while that lies inside the reference.
    """
    t_frames = config.window
    speeds = np.linspace(config.speed_min, config.speed_max, config.speed_steps)
    masks: dict[bytes, np.ndarray] = {}
    for speed, end in itertools.product(speeds, range(config.min_overlap - 1, t_frames)):
        mask = np.zeros((t_frames, t_frames), dtype=np.float32)
        for t in range(t_frames - 1, -1, -1):
            s = round(end - speed * (t_frames - 1 - t))
            if s < 0:
                break
            mask[t, s] = 1.0
        cells = int(mask.sum())
        if cells >= config.min_overlap:
            mask /= cells
            masks.setdefault(mask.tobytes(), mask)
    return np.stack(list(masks.values()))


class SeqSLAMScorer:
    """The SeqSLAM-style baseline as a `WindowScorer`."""

    def __init__(
        self, config: SeqSLAMConfig | None = None, *, threshold: float = 0.5, name: str = "seqslam"
    ) -> None:
        self.config = config or SeqSLAMConfig()
        self.threshold = float(threshold)
        self.name = name
        self.window = self.config.window
        self._masks = alignment_masks(self.config)

    def embed(self, frames: np.ndarray) -> np.ndarray:
        """uint8 ``[N, C, H, W]`` (C = 3 per camera) -> float32 ``[N, cameras * h * w]``."""
        import cv2

        n, channels, _, _ = frames.shape
        if channels % 3:
            raise EvalError(f"seqslam needs RGB cameras stacked on channels, got C = {channels}")
        c = self.config
        grey = np.einsum(
            "nkchw,c->nkhw", frames.reshape(n, channels // 3, 3, *frames.shape[2:]), _GREY
        )
        small = np.empty((n, channels // 3, c.grey_height, c.grey_width), dtype=np.float32)
        for i, k in itertools.product(range(n), range(channels // 3)):
            small[i, k] = cv2.resize(
                grey[i, k], (c.grey_width, c.grey_height), interpolation=cv2.INTER_AREA
            )
        p = c.patch
        patches = small.reshape(n, -1, c.grey_height // p, p, c.grey_width // p, p)
        mean = patches.mean(axis=(3, 5), keepdims=True)
        spread = patches.std(axis=(3, 5), keepdims=True)
        normalised: np.ndarray = (patches - mean) / (spread + 1.0)  # +1 grey: flat stays flat
        return normalised.reshape(n, -1).astype(np.float32)

    def difference_matrix(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        """float32 ``[B, T, T]``: ``D[b, t, s]`` = mean |test[b, t] - reference[b, s]|."""
        t_frames = reference.shape[1]
        d = np.empty((reference.shape[0], t_frames, t_frames), dtype=np.float32)
        for s in range(t_frames):
            d[:, :, s] = np.abs(test - reference[:, s : s + 1, :]).mean(axis=-1)
        return d

    def cost(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        """float64 ``[B]``: the lowest mean difference along any searched path."""
        if reference.shape != test.shape or reference.ndim != 3:
            raise EvalError(
                f"seqslam compares [B, T, E] windows of one shape, got {reference.shape} "
                f"and {test.shape}"
            )
        out = np.empty(reference.shape[0], dtype=np.float64)
        for k in range(0, reference.shape[0], 128):
            d = self.difference_matrix(reference[k : k + 128], test[k : k + 128])
            out[k : k + 128] = np.einsum("bts,ats->ba", d, self._masks).min(axis=1)
        return out

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        """float32 ``[B]`` probabilities: 0.5 exactly at ``cost == threshold``."""
        z = (self.threshold - self.cost(reference, test)) / self.config.temperature
        return (0.5 * (1.0 + np.tanh(0.5 * z))).astype(np.float32)


# --- calibration and the JSON "checkpoint" ----------------------------------------------------


@dataclass(frozen=True, slots=True)
class SeqSLAMCalibration:
    """The calibrated threshold and what it was fitted on."""

    threshold: float
    mean_score: float  # mean one-shot score over the calibration pairs at that threshold
    pairs: tuple[tuple[str, str], ...]  # (teach, repeat) drive logs of the training courses
    scores: tuple[float, ...]  # one-shot score of each pair at that threshold
    config: SeqSLAMConfig = field(default_factory=SeqSLAMConfig)

    def scorer(self) -> SeqSLAMScorer:
        return SeqSLAMScorer(self.config, threshold=self.threshold)

    def to_dict(self) -> dict[str, Any]:
        return {
            "threshold": self.threshold,
            "mean_score": self.mean_score,
            "pairs": [list(p) for p in self.pairs],
            "scores": list(self.scores),
        }


def pick_threshold(
    costs: Sequence[np.ndarray],
    sections: Sequence[Sequence[Any]],
    *,
    metric: MetricConfig | None = None,
    candidates: int = 128,
) -> tuple[float, list[float]]:
    """The threshold on per-frame ``costs`` (NaN where a frame has no window) that passes the most
    sections of the calibration runs, taken in the MIDDLE of the widest range of thresholds that
    does so: the metric alone would push the threshold to the brink of the first false positive
    (a higher threshold only adds end frames until then), which does not carry over to new courses.
    Returns the threshold and each run's one-shot score there."""
    finite = np.concatenate([c[np.isfinite(c)] for c in costs])
    if finite.size == 0:
        raise EvalError("seqslam calibration: no scored frames in the calibration runs")
    levels = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, candidates)))
    grid = np.unique(np.concatenate((levels, (levels[1:] + levels[:-1]) / 2)))

    def reports(threshold: float) -> list[OneShotReport]:
        return [
            score_one_shot(
                np.where(np.isnan(c), np.nan, (c < threshold).astype(np.float64)), s, config=metric
            )
            for c, s in zip(costs, sections, strict=True)
        ]

    passed = np.array(
        [sum(sum(x.passed for x in r.sections) for r in reports(t)) for t in grid], dtype=np.int64
    )
    best = passed == passed.max()
    runs = true_runs(best)
    a, b = max(runs, key=lambda run: (grid[run[1] - 1] - grid[run[0]], -run[0]))
    threshold = float((grid[a] + grid[b - 1]) / 2)
    return threshold, [r.score for r in reports(threshold)]


def calibrate_seqslam(
    source: Path | Sequence[tuple[Path, Path]],
    *,
    config: SeqSLAMConfig | None = None,
    label_config: Any = None,
    metric: MetricConfig | None = None,
    height: int | None = None,
    width: int | None = None,
    max_pairs: int = 24,
    progress: Progress = NULL_PROGRESS,
) -> SeqSLAMCalibration:
    """Fit the baseline's one threshold on TRAINING courses only.

    ``source``: a labelled dataset (its ok runs, paired teach -> repeat within each course, with
    the dataset's label config and frame size) or explicit ``(teach, repeat)`` drive logs. At most
    ``max_pairs`` pairs are used, taken in a fixed order.
    """
    from drivelog.evaluate.one_shot import (
        embed_frames,
        frame_windows,
        load_repeat_run,
        predict_open_loop,
        section_of_frames,
    )
    from drivelog.evaluate.sections import as_source
    from drivelog.evaluate.teach import build_memory

    config = config or SeqSLAMConfig()
    if isinstance(source, Path):
        pairs, dataset_sections, size = training_pairs(source)
        label_config = dataset_sections if label_config is None else label_config
        height, width = height or size[0], width or size[1]
    else:
        pairs = [(Path(a), Path(b)) for a, b in source]
    height, width = height or 47, width or 84
    pairs = pairs[:max_pairs]
    if not pairs:
        raise EvalError(
            f"seqslam calibration: no (teach, repeat) pairs in {source}; it needs a course with "
            "at least two runs that agree on their sections"
        )
    label = as_source(label_config)  # a dataset's own sections, or a rule for other drives
    scorer = SeqSLAMScorer(config)
    costs, sections = [], []
    with progress.task("calibrate seqslam", total=len(pairs)) as task:
        for teach, repeat in pairs:
            memory = build_memory(teach, label_config=label, height=height, width=width)
            run = load_repeat_run(repeat, label_config=label, height=height, width=width)
            if memory.sequence != run.sequence:
                progress.log(f"seqslam calibration: skipped {teach} -> {repeat}: sections differ")
                task.advance()
                continue
            references = embed_frames(scorer, memory.frames.reshape(-1, *memory.frame_shape))
            references = references.reshape(len(memory), memory.window, -1)
            windows = frame_windows(embed_frames(scorer, run.frames), scorer.window)
            index = section_of_frames(run.sections, run.frames.shape[0])
            costs.append(predict_open_loop(scorer.cost, references, windows, index))
            sections.append(run.sections)
            task.advance()
    if not costs:
        raise EvalError(f"seqslam calibration: no usable pair in {source} (sections differ)")
    threshold, scores = pick_threshold(costs, sections, metric=metric)
    return SeqSLAMCalibration(
        threshold=threshold,
        mean_score=float(np.mean(scores)),
        pairs=tuple((str(a), str(b)) for a, b in pairs),
        scores=tuple(scores),
        config=config,
    )


def training_pairs(
    dataset_root: Path,
) -> tuple[list[tuple[Path, Path]], Any, tuple[int, int]]:
    """(teach, repeat) drive logs of a dataset's courses (every ordered pair of two different ok
    runs of a course), the dataset's sections for them (refined ends included) and its frame
    size."""
    from drivelog.contracts.dataset import RunStatus
    from drivelog.evaluate.sections import SectionSource
    from drivelog.evaluate.teach import dataset_frame_size
    from drivelog.io.dataset import read_dataset

    dataset = read_dataset(Path(dataset_root))
    drives = dataset.drives[dataset.drives.status == RunStatus.OK.value]
    pairs: list[tuple[Path, Path]] = []
    for course_id in sorted(set(drives.course_id)):
        runs = sorted(drives[drives.course_id == course_id].run_id)
        paths = [dataset.drive_path(course_id, r) for r in runs]
        pairs.extend((a, b) for a, b in itertools.permutations(paths, 2))
    return pairs, SectionSource.from_dataset(dataset_root), dataset_frame_size(dataset_root)


def save_baseline(path: Path, calibration: SeqSLAMCalibration) -> None:
    """Write the calibrated baseline as a JSON checkpoint (atomically; byte-stable)."""
    write_json_atomic(
        Path(path),
        {
            "format": SEQSLAM_FORMAT,
            "format_version": SEQSLAM_FORMAT_VERSION,
            "drivelog_version": __version__,
            "name": "seqslam",
            "config": calibration.config.to_dict(),
            "calibration": calibration.to_dict(),
        },
    )


def is_baseline_file(path: Path) -> bool:
    """Whether ``path`` is a SeqSLAM JSON checkpoint (by its format key)."""
    if Path(path).suffix != ".json" or not Path(path).is_file():
        return False
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == SEQSLAM_FORMAT


def load_baseline(path: Path) -> SeqSLAMScorer:
    """The calibrated SeqSLAM baseline from its JSON checkpoint."""
    path = Path(path)
    fix = "calibrate it again with `drivelog eval --baseline seqslam --dataset DATASET -o DIR`"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise EvalError(f"{path}: not a readable seqslam checkpoint ({err}); {fix}") from err
    if not isinstance(data, dict) or data.get("format") != SEQSLAM_FORMAT:
        raise EvalError(f"{path}: not a seqslam checkpoint (format {SEQSLAM_FORMAT!r}); {fix}")
    if data.get("format_version") != SEQSLAM_FORMAT_VERSION:
        raise EvalError(
            f"{path}: seqslam checkpoint version {data.get('format_version')} is not "
            f"{SEQSLAM_FORMAT_VERSION}; {fix}"
        )
    try:
        config = SeqSLAMConfig(**data["config"])
        threshold = float(data["calibration"]["threshold"])
    except (KeyError, TypeError, ValueError) as err:
        raise EvalError(f"{path}: incomplete seqslam checkpoint ({err}); {fix}") from err
    return SeqSLAMScorer(config, threshold=threshold, name=str(data.get("name", "seqslam")))
