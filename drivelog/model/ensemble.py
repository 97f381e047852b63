"""Ensembles: several MCNs trained from different seeds, their probabilities averaged.

A single MCN's mistakes on a building it never saw are its own: a false alarm in one straight,
a missed trigger in one turn, at places that change from seed to seed. Averaging the per-window
probabilities of K independently trained members keeps what they agree on and damps what one of
them imagines; on the demo's lab courses that is the difference between one course passing and
both.

On disk an ensemble is ``ensemble.json`` beside its members' run folders::

    RUN/ensemble.json          {"format": "drivelog-ensemble", "members": ["member-0/best.pt", ...]}
    RUN/member-0/best.pt ...   each member a complete `drivelog train` run (seed = seed + k)

Wherever a checkpoint is taken (`drivelog eval -m`, `teach`, `repeat`), ``ensemble.json`` is taken
too. `EnsembleScorer` is a `WindowScorer`: ``embed`` concatenates the members' embeddings,
``score`` splits them again and averages the members' probabilities.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog import __version__
from drivelog.errors import TrainError
from drivelog.io.atomic import write_json_atomic

if TYPE_CHECKING:
    from collections.abc import Sequence

    from drivelog.model.mcn_scorer import MCNScorer


ENSEMBLE_FORMAT: Final = "drivelog-ensemble"
ENSEMBLE_FORMAT_VERSION: Final = 1
ENSEMBLE_NAME: Final = "ensemble.json"


class EnsembleScorer:
    """The mean probability of several trained MCNs (one `WindowScorer`)."""

    def __init__(self, members: Sequence[MCNScorer], *, source: Path | None = None) -> None:
        if not members:
            raise TrainError("an ensemble needs at least one member")

        def reads(m: MCNScorer) -> tuple[int, int, int, int]:
            return (m.window, m.config.channels, m.config.height, m.config.width)

        first = members[0]
        for member in members[1:]:
            if reads(member) != reads(first):
                raise TrainError(
                    f"{source or 'ensemble'}: member {member.source} reads other frames or "
                    f"windows than {first.source}; an ensemble's members must share the frame "
                    "size and window (train them on one dataset)"
                )
        self.members = tuple(members)
        self.config = first.config  # frame size and window: what the eval reads frames at
        self.window = first.window
        self.source = source
        names = {m.name for m in members}
        inner = names.pop() if len(names) == 1 else "mixed"
        self.name = f"ensemble({len(members)}x {inner})"
        self._widths = [m.config.frame_features for m in members]

    def embed(self, frames: np.ndarray) -> np.ndarray:
        """uint8 ``[N, C, H, W]`` -> float32 ``[N, sum of the members' embedding sizes]``."""
        return np.concatenate([m.embed(frames) for m in self.members], axis=-1)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        """``[B, T, E]`` windows of concatenated embeddings -> ``[B]`` mean probabilities."""
        from drivelog.model.mcn_scorer import window_pair

        reference, test = window_pair(self.name, reference, test)
        if reference.shape[2] != sum(self._widths):
            raise TrainError(
                f"{self.name}: windows of {reference.shape[2]} features do not fit the "
                f"ensemble ({sum(self._widths)}: its members' embeddings side by side)"
            )
        total = np.zeros(reference.shape[0], dtype=np.float64)
        start = 0
        for member, width in zip(self.members, self._widths, strict=True):
            part = slice(start, start + width)
            total += member.score(reference[:, :, part], test[:, :, part])
            start += width
        mean: np.ndarray = (total / len(self.members)).astype(np.float32)
        return mean


def save_ensemble(path: Path, members: Sequence[Path]) -> None:
    """Write ``ensemble.json`` listing ``members`` (stored relative to its folder)."""
    path = Path(path)
    write_json_atomic(
        path,
        {
            "format": ENSEMBLE_FORMAT,
            "format_version": ENSEMBLE_FORMAT_VERSION,
            "drivelog_version": __version__,
            "members": [Path(m).relative_to(path.parent).as_posix() for m in members],
        },
    )


def is_ensemble_file(path: Path) -> bool:
    """Whether ``path`` is an ensemble JSON file (by its format key)."""
    path = Path(path)
    if path.suffix != ".json" or not path.is_file():
        return False
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == ENSEMBLE_FORMAT


def ensemble_members(path: Path) -> list[Path]:
    """The member checkpoints an ensemble file lists, checked to exist."""
    path = Path(path)
    fix = "train it again with `drivelog train DATASET -o RUN --members K`"
    try:
        data: Any = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise TrainError(f"{path}: not a readable ensemble file ({err}); {fix}") from err
    if not isinstance(data, dict) or data.get("format") != ENSEMBLE_FORMAT:
        raise TrainError(f"{path}: not a drivelog ensemble file; {fix}")
    if data.get("format_version") != ENSEMBLE_FORMAT_VERSION:
        raise TrainError(
            f"{path}: ensemble format version {data.get('format_version')!r}, this drivelog "
            f"reads {ENSEMBLE_FORMAT_VERSION}; {fix}"
        )
    members = data.get("members")
    if not isinstance(members, list) or not members or not all(isinstance(m, str) for m in members):
        raise TrainError(f"{path}: 'members' must be a non-empty list of checkpoint paths; {fix}")
    paths = [path.parent / m for m in members]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise TrainError(f"{path}: member checkpoint(s) missing: {', '.join(missing)}; {fix}")
    return paths


def load_ensemble(path: Path, *, threads: int | None = None, device: str = "cpu") -> EnsembleScorer:
    from drivelog.model.mcn_scorer import load_scorer

    members = [load_scorer(p, threads=threads, device=device) for p in ensemble_members(path)]
    return EnsembleScorer(members, source=Path(path))


def load_any_scorer(
    path: Path, *, threads: int | None = None, device: str = "cpu"
) -> MCNScorer | EnsembleScorer:
    """A trained checkpoint (``best.pt``) or an ensemble of them (``ensemble.json``)."""
    from drivelog.model.mcn_scorer import load_scorer

    if is_ensemble_file(Path(path)):
        return load_ensemble(Path(path), threads=threads, device=device)
    return load_scorer(Path(path), threads=threads, device=device)
