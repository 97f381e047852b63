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
    from collections.abc import Sequence

    from drivelog.evaluate.one_shot import RepeatRun
    from drivelog.evaluate.sections import SectionsLike
    from drivelog.evaluate.table import EvalPair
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
        from drivelog.evaluate.table import named_pairs, read_pairs_file

        try:
            pairs = named_pairs(read_pairs_file(Path(pairs_file)))
        except DrivelogError as err:
            raise TrainError(f"--val-pairs: {err}") from err
        return cls.from_pairs(
            pairs, sections=sections, model=model, what=f"--val-pairs {pairs_file}"
        )

    @classmethod
    def from_pairs(
        cls, pairs: Sequence[EvalPair], *, sections: SectionsLike, model: MCNConfig, what: str
    ) -> OneShotValidation:
        """`load` on pairs already read (``what`` names where they come from in errors)."""
        from drivelog.evaluate.one_shot import load_repeat_run
        from drivelog.evaluate.teach import build_memory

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
        source = what
        for pair in pairs:
            what = f"{source}, pair {pair.label}"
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


MAX_HELD_OUT_PAIRS = 12
"""Most pairs `held_out_run_pairs` takes (a validation point scores each: about a second a lap)."""


def held_out_run_pairs(dataset_root: Path, max_pairs: int = MAX_HELD_OUT_PAIRS) -> list[EvalPair]:
    """One-shot validation pairs of the runs the pair shards hold out (``drivelog pairs build
    --split run``): for each course, every ordered pair of its held-out runs, or where it holds
    out one run, its first training run taught and the held-out run repeated. Courses in name
    order, at most ``max_pairs`` pairs spread over them (round robin). Empty for any other split.
    """
    from drivelog.evaluate.table import EvalPair
    from drivelog.io.dataset import read_dataset
    from drivelog.io.shards import read_pairs_manifest

    split = read_pairs_manifest(Path(dataset_root)).data.get("split", {})
    if split.get("mode") != "run":
        return []
    dataset = read_dataset(Path(dataset_root))
    ok = dataset.drives[dataset.drives.status == "ok"]
    per_course: list[list[EvalPair]] = []
    for course, val_runs in sorted(split.get("val_runs", {}).items()):
        runs = sorted(str(r) for r in ok[ok.course_id == course].run_id)
        held = [r for r in sorted(val_runs) if r in runs]
        trained = [r for r in runs if r not in held]
        if len(held) >= 2:
            ordered = [(a, b) for a in held for b in held if a != b]
        elif held and trained:
            ordered = [(trained[0], held[0])]
        else:
            continue
        per_course.append(
            [
                EvalPair(
                    dataset.drive_path(course, a),
                    dataset.drive_path(course, b),
                    f"{course}:{a}->{b}",
                )
                for a, b in ordered
            ]
        )
    chosen: list[EvalPair] = []
    for k in range(max(map(len, per_course), default=0)):
        chosen += [pairs[k] for pairs in per_course if k < len(pairs)]
    return chosen[:max_pairs]
