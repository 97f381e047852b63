"""A study: train a grid of model configurations, one-shot test each, and tabulate them like the
paper's tables (one row per configuration, one column per held-out (teach, repeat) pair).

The grid is a TOML file (see ``examples/study.toml``)::

    baselines = ["seqslam"]          # optional: rows beside the trained models

    [base]                           # what every configuration starts from
    train = { epochs = 2, max_minutes = 5.0 }
    model = { }

    [[config]]
    name = "cnn-lstm"                # the row's name (and its run folder)
    preset = "lstm"                  # optional: a `model_preset` (lstm, transformer, remMEM, ...)
    model = { embedding = 50 }       # optional: `MCNConfig` fields
    train = { seed = 1 }             # optional: `TrainConfig` fields

    [[pair]]                         # held-out one-shot tests (paths relative to this file)
    name = "test-1"
    teach = "drives/test-1-a.mcap"
    repeat = "drives/test-1-b.mcap"

``run_study`` writes::

    OUT/models/<name>/          each configuration's training run (`drivelog train` layout)
    OUT/eval/                   `drivelog eval`'s outputs for all of them (tables, JSON, PNGs)
    OUT/study.md, .csv, .json   the study table
    OUT/timings.json            the minutes each configuration trained (`drivelog.timings`)

The same dataset, grid and seeds give the same files, byte for byte, ``timings.json`` files aside;
checkpoints are named relative to ``OUT``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from drivelog.errors import DrivelogError, EvalError
from drivelog.evaluate.one_shot import EvalConfig
from drivelog.evaluate.table import (
    BASELINES,
    EvalPair,
    EvalTable,
    evaluate_detectors,
    pairs_from_toml,
    renamed,
)
from drivelog.io.paths import NAME_PATTERN
from drivelog.model.detector import WindowScorer
from drivelog.progress import NULL_PROGRESS, Progress
from drivelog.timings import write_timings

_CONFIG_KEYS: Final = {"name", "preset", "model", "train"}
_TOP_KEYS: Final = {"base", "config", "pair", "baselines"}


@dataclass(frozen=True)
class StudyEntry:
    """One configuration of the grid: its row name and the training run it stands for."""

    name: str
    train: Any  # TrainConfig (imported lazily: it is the model helper's)
    overrides: dict[str, Any] = field(default_factory=dict)  # as written in the grid


@dataclass(frozen=True)
class StudyGrid:
    entries: tuple[StudyEntry, ...]
    pairs: tuple[EvalPair, ...]
    baselines: tuple[str, ...] = ()
    source: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "baselines": list(self.baselines),
            "pairs": [p.to_dict() for p in self.pairs],
            "configs": [
                {"name": e.name, "overrides": e.overrides, "train": e.train.to_dict()}
                for e in self.entries
            ],
        }


def _table(value: object, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise EvalError(f"{where} must be a table (key = value pairs)")
    return value


def build_entry(
    name: str, base: dict[str, Any], entry: dict[str, Any], *, where: str
) -> StudyEntry:
    """One `StudyEntry` from the grid's ``[base]`` and one ``[[config]]`` table."""
    from drivelog.model.config import MCNConfig, model_preset
    from drivelog.train.config import TrainConfig

    base_model = _table(base.get("model"), f"{where}: [base] model")
    base_train = _table(base.get("train"), f"{where}: [base] train")
    model = {**base_model, **_table(entry.get("model"), f"{where}: config {name} model")}
    train = {**base_train, **_table(entry.get("train"), f"{where}: config {name} train")}
    preset = entry.get("preset", base.get("preset"))
    if "model" in train:
        raise EvalError(f"{where}: config {name}: put model fields under model, not train")
    try:
        if preset is not None:
            model_config = model_preset(str(preset), **model)
        else:
            model_config = MCNConfig.from_dict(model)
        train_config = TrainConfig.from_dict({**train, "model": model_config})
    except (DrivelogError, TypeError) as err:
        raise EvalError(f"{where}: config {name}: {err}") from err
    overrides = {"preset": preset, "model": model, "train": train}
    return StudyEntry(name=name, train=train_config, overrides=overrides)


def parse_grid(data: dict[str, Any], *, base_dir: Path, where: str) -> StudyGrid:
    """A `StudyGrid` from the parsed TOML of a grid file (errors name the file and the entry)."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise EvalError(
            f"{where}: unknown key(s) {', '.join(unknown)}; "
            f"a grid has {', '.join(sorted(_TOP_KEYS))}"
        )
    base = _table(data.get("base"), f"{where}: [base]")
    configs = data.get("config")
    if not isinstance(configs, list) or not configs:
        raise EvalError(f"{where}: no [[config]] tables; each names one configuration to train")
    entries = []
    for k, raw in enumerate(configs):
        entry = _table(raw, f"{where}: config {k + 1}")
        name = str(entry.get("name", ""))
        if not NAME_PATTERN.fullmatch(name):
            raise EvalError(
                f"{where}: config {k + 1} needs a name of letters, digits and ._+- "
                f"(it names the run folder), got {name!r}"
            )
        bad = sorted(set(entry) - _CONFIG_KEYS)
        if bad:
            raise EvalError(f"{where}: config {name} has unknown key(s) {', '.join(bad)}")
        entries.append(build_entry(name, base, entry, where=where))
    names = [e.name for e in entries]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise EvalError(f"{where}: configuration name(s) used twice: {', '.join(repeated)}")
    baselines = data.get("baselines", [])
    if not isinstance(baselines, list) or not set(map(str, baselines)) <= set(BASELINES):
        raise EvalError(f"{where}: baselines must be a list drawn from {list(BASELINES)}")
    pairs = pairs_from_toml(data.get("pair"), base=base_dir, where=where)
    return StudyGrid(tuple(entries), tuple(pairs), tuple(map(str, baselines)), where)


def read_grid(path: Path) -> StudyGrid:
    """Read a grid TOML file (see the module doc)."""
    import tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise EvalError(f"{path}: not a readable TOML grid ({err})") from err
    return parse_grid(data, base_dir=path.parent, where=str(path))


@dataclass(frozen=True, slots=True)
class StudyRow:
    """One configuration (or baseline): its one-shot scores and how its training went (its
    minutes are `StudyResult.train_minutes`: they are no result)."""

    name: str
    scores: dict[str, float]  # pair -> score
    passed: int  # pairs with every section passed
    val_loss: float | None
    val_auroc: float | None
    steps: int | None
    checkpoint: str | None  # relative to the study folder

    @property
    def mean(self) -> float:
        return float(sum(self.scores.values()) / len(self.scores)) if self.scores else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "mean": self.mean}


@dataclass(frozen=True, eq=False)
class StudyResult:
    rows: tuple[StudyRow, ...]
    pairs: tuple[str, ...]
    eval_table: EvalTable
    grid: StudyGrid
    train_minutes: dict[str, float] = field(default_factory=dict)  # configuration -> wall time

    def to_dict(self) -> dict[str, Any]:
        return {
            "grid": self.grid.to_dict(),
            "pairs": list(self.pairs),
            "rows": [r.to_dict() for r in self.rows],
        }

    def markdown(self) -> str:
        head = ["configuration", *self.pairs, "mean", "passed", "val loss", "val AUROC"]
        lines = ["| " + " | ".join(head) + " |", "| --- |" + " ---: |" * (len(head) - 1)]
        for r in self.rows:
            cells = [
                r.name,
                *(_number(r.scores.get(p)) for p in self.pairs),
                _number(r.mean),
                f"{r.passed}/{len(self.pairs)}",
                _number(r.val_loss),
                _number(r.val_auroc),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        import csv
        import io

        buffer = io.StringIO()
        head = ["configuration", *self.pairs, "mean", "passed", "val_loss", "val_auroc"]
        head += ["steps", "checkpoint"]
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(head)
        for r in self.rows:
            writer.writerow(
                [
                    r.name,
                    *(r.scores.get(p, "") for p in self.pairs),
                    r.mean,
                    r.passed,
                    "" if r.val_loss is None else r.val_loss,
                    "" if r.val_auroc is None else r.val_auroc,
                    "" if r.steps is None else r.steps,
                    r.checkpoint or "",
                ]
            )
        return buffer.getvalue()

    def write(self, out_dir: Path) -> list[Path]:
        from drivelog.io.atomic import atomic_open, write_json_atomic

        paths = []
        for suffix, text in ((".md", self.markdown()), (".csv", self.csv())):
            path = Path(out_dir) / f"study{suffix}"
            with atomic_open(path, "w") as handle:
                handle.write(text)
            paths.append(path)
        write_json_atomic(Path(out_dir) / "study.json", self.to_dict())
        write_timings(Path(out_dir), {"train_minutes": self.train_minutes})
        return [*paths, Path(out_dir) / "study.json"]


def _number(value: float | None, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}"


def run_study(
    dataset_root: Path,
    grid: StudyGrid | Path,
    out_dir: Path,
    *,
    resume: bool = False,
    eval_config: EvalConfig | None = None,
    progress: Progress = NULL_PROGRESS,
) -> StudyResult:
    """Train every configuration of ``grid`` on ``dataset_root``, one-shot test each (and the
    grid's baselines) on the grid's pairs, and write the study table into ``out_dir``.

    ``resume``: continue configurations whose run folder already holds a run (`TrainConfig.resume`);
    without it, such a folder is an error from training, so nothing is overwritten.
    """
    from drivelog.evaluate.sections import SectionSource
    from drivelog.evaluate.seqslam import calibrate_seqslam, save_baseline
    from drivelog.evaluate.teach import dataset_frame_size
    from drivelog.model.mcn_scorer import load_scorer
    from drivelog.train.training import train_mcn

    if not isinstance(grid, StudyGrid):
        grid = read_grid(Path(grid))
    dataset_root, out_dir = Path(dataset_root), Path(out_dir)
    missing = [str(p) for pair in grid.pairs for p in (pair.teach, pair.repeat) if not p.is_file()]
    if missing:
        raise EvalError(
            f"{grid.source}: {len(missing)} drive log(s) of the [[pair]] tables do not exist "
            f"(first: {missing[0]}); fix the paths (relative to the grid file) before training"
        )
    sections = SectionSource.from_dataset(dataset_root)  # its own runs' sections, else its rule
    frame_size = dataset_frame_size(dataset_root)
    detectors: list[WindowScorer] = []
    trained: dict[str, dict[str, Any]] = {}
    minutes: dict[str, float] = {}
    for k, entry in enumerate(grid.entries):
        run_dir = out_dir / "models" / entry.name
        progress.log(f"study: training {entry.name} ({k + 1}/{len(grid.entries)}) -> {run_dir}")
        config = entry.train
        if resume and (run_dir / "last.pt").is_file():
            config = dataclasses.replace(config, resume=True)
        started = time.perf_counter()
        result = train_mcn(dataset_root, run_dir, config, progress=progress)
        validated = [e for e in result.epochs if e.val_loss is not None]
        best = min(validated, key=lambda e: e.val_loss or math.inf) if validated else None
        trained[entry.name] = {
            "val_loss": None if best is None else best.val_loss,
            "val_auroc": None if best is None else best.val_auroc,
            "steps": result.steps,
            "checkpoint": _relative(result.best_checkpoint, out_dir),
        }
        minutes[entry.name] = (time.perf_counter() - started) / 60.0
        detectors.append(renamed(load_scorer(result.best_checkpoint), entry.name))
    if "seqslam" in grid.baselines:
        calibration = calibrate_seqslam(dataset_root, progress=progress)
        save_baseline(out_dir / "seqslam.json", calibration)
        detectors.append(calibration.scorer())
    table = evaluate_detectors(
        detectors,
        grid.pairs,
        label_config=sections,
        frame_size=frame_size,
        config=eval_config,
        out_dir=out_dir / "eval",
        meta={"study": grid.to_dict(), "dataset": str(dataset_root)},
        progress=progress,
    )
    pair_names = tuple(p.label for p in table.pairs)
    rows = []
    for name in table.detectors:
        mine = [r for r in table.rows if r.detector == name]
        info = trained.get(name, {})
        rows.append(
            StudyRow(
                name=name,
                scores={r.pair: r.score for r in mine},
                passed=sum(r.passed for r in mine),
                val_loss=info.get("val_loss"),
                val_auroc=info.get("val_auroc"),
                steps=info.get("steps"),
                checkpoint=info.get("checkpoint"),
            )
        )
    study = StudyResult(tuple(rows), pair_names, table, grid, train_minutes=minutes)
    study.write(out_dir)
    return study


def _relative(path: Path, root: Path) -> str:
    """``path`` relative to ``root`` where it lies inside it (POSIX separators), else as given."""
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return str(path)
