"""Training validation by the one-shot score (docs/spec.md §8) on held-out (teach, repeat) pairs.

The pair split's validation (loss, accuracy, AUROC) holds windows of the same runs as training,
so it says nothing of a run the model never saw. `OneShotValidation` holds held-out pairs of drive
logs (the ``--pairs`` TOML file of `drivelog eval`), decoded once at the model's size with their
sections (the dataset's label rule for each run's course), and `score` runs the paper's
open-loop test on each with the model being trained: ``TrainConfig.val_pairs`` logs the mean in
``metrics.jsonl`` (``val_oneshot``) and chooses ``best.pt`` by it.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelog.errors import DrivelogError, TrainError

if TYPE_CHECKING:
    from drivelog.evaluate.one_shot import RepeatRun
    from drivelog.evaluate.sections import SectionsLike
    from drivelog.io.memory import Memory
    from drivelog.model.config import MCNConfig
    from drivelog.model.mcn import MCN


@dataclass(frozen=True, slots=True)
class OneShotScore:
    """The one-shot scores of one validation point."""

    mean: float
    median: float
    passed: int  # pairs whose every section passed (score >= 0.5)
    pairs: int
    scores: tuple[float, ...]  # per pair, in the file's order


@dataclass(frozen=True, eq=False)
class OneShotValidation:
    """Held-out (teach memory, repeat run) pairs, decoded once, scored with any model."""

    names: tuple[str, ...]
    memories: tuple[Memory, ...]
    repeats: tuple[RepeatRun, ...]

    @classmethod
    def load(
        cls, pairs_file: Path, *, sections: SectionsLike, model: MCNConfig
    ) -> OneShotValidation:
        """Decode every pair of ``pairs_file`` at ``model``'s frame size; ``sections``: where the
        runs' sections come from (a dataset's `SectionSource`, a label config, None = docs/spec.md
        §2)."""
        from drivelog.evaluate.one_shot import load_repeat_run
        from drivelog.evaluate.table import named_pairs, read_pairs_file
        from drivelog.evaluate.teach import build_memory

        try:
            pairs = named_pairs(read_pairs_file(Path(pairs_file)))
        except DrivelogError as err:
            raise TrainError(f"--val-pairs: {err}") from err
        names, memories, repeats = [], [], []
        # Teach and repeat runs are read alike: by the model's frame size, channels and window.
        frames: dict[str, Any] = {
            "label_config": sections,
            "channels": model.channels,
            "channels_of": "the model",
            "height": model.height,
            "width": model.width,
            "window": model.window,
        }
        for pair in pairs:
            what = f"--val-pairs {pairs_file}, pair {pair.label}"
            try:
                memories.append(build_memory(pair.teach, **frames))
                repeats.append(load_repeat_run(pair.repeat, **frames))
            except DrivelogError as err:
                raise TrainError(f"{what}: {err}") from err
            if memories[-1].directions != repeats[-1].sequence:
                raise TrainError(
                    f"{what}: the teach run's sections ({len(memories[-1].directions)}) and the "
                    f"repeat run's ({len(repeats[-1].sequence)}) differ in direction; pair runs "
                    "that label alike (`drivelog label` says which are ok)"
                )
            names.append(pair.label)
        return cls(tuple(names), tuple(memories), tuple(repeats))

    def score(self, model: MCN) -> OneShotScore:
        """Every pair's one-shot score with ``model`` (in eval mode; its mode is restored)."""
        from drivelog.evaluate.one_shot import evaluate_loaded
        from drivelog.model.mcn_scorer import MCNScorer

        was_training = model.training
        try:
            scorer = MCNScorer(model)
            reports = [
                evaluate_loaded(scorer, memory, repeat).report
                for memory, repeat in zip(self.memories, self.repeats, strict=True)
            ]
        finally:
            model.train(was_training)
        scores = tuple(float(r.score) for r in reports)
        return OneShotScore(
            mean=statistics.fmean(scores),
            median=statistics.median(scores),
            passed=sum(r.passed for r in reports),
            pairs=len(scores),
            scores=scores,
        )
