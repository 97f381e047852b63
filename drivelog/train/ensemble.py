"""Training an ensemble: K MCNs from seeds ``seed + k`` into ``RUN/member-k``, then
``RUN/ensemble.json`` (`drivelog.model.ensemble`: the file and its scorer).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Final

from drivelog.errors import TrainError
from drivelog.model.ensemble import ENSEMBLE_NAME, save_ensemble
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from drivelog.train.config import TrainConfig
    from drivelog.train.epochs import TrainResult


MAX_MEMBERS: Final = 16


def member_dir(out_dir: Path, k: int) -> Path:
    return Path(out_dir) / f"member-{k}"


def train_ensemble(
    dataset_root: Path,
    out_dir: Path,
    config: TrainConfig,
    members: int,
    *,
    progress: Progress = NULL_PROGRESS,
) -> list[TrainResult]:
    """Train ``members`` runs into ``out_dir/member-k`` (seed ``config.seed + k``) and write
    ``out_dir/ensemble.json``; with ``config.resume`` each member continues its own run."""
    from drivelog.train.core import LAST_NAME
    from drivelog.train.training import train_mcn

    if not 1 <= members <= MAX_MEMBERS:
        raise TrainError(f"members must lie in 1..{MAX_MEMBERS}, got {members}")
    out_dir = Path(out_dir)
    results = []
    for k in range(members):
        member = dataclasses.replace(config, seed=config.seed + k)
        folder = member_dir(out_dir, k)
        if config.resume and not (folder / LAST_NAME).is_file():
            member = dataclasses.replace(member, resume=False)  # stopped before this one began
        progress.log(f"ensemble member {k + 1}/{members} (seed {member.seed}) -> {folder}")
        results.append(train_mcn(Path(dataset_root), folder, member, progress=progress))
    save_ensemble(out_dir / ENSEMBLE_NAME, [r.best_checkpoint for r in results])
    return results
