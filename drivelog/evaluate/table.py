"""Many detectors on many (teach, repeat) pairs: the results table of `drivelog eval`.

`evaluate_detectors` runs every detector on every pair with `drivelog.evaluate.one_shot`, decoding
each drive log once per frame size, and returns an `EvalTable`: one row per (detector, pair), a
summary with one row per detector and one column per pair (the layout of the paper's tables),
written as Markdown, CSV and JSON. `run_evaluation` is `drivelog eval`: it loads the checkpoints,
calibrates the baselines on the training dataset and calls `evaluate_detectors`.

The same detectors and drive logs give the same files, byte for byte: the seconds each test took
are printed and written to ``timings.json`` (`drivelog.timings`), never into the results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.contracts.shards import DEFAULT_HEIGHT, DEFAULT_WIDTH
from drivelog.errors import EvalError
from drivelog.evaluate.one_shot import (
    EvalConfig,
    EvalResult,
    RepeatRun,
    evaluate_loaded,
    load_repeat_run,
)
from drivelog.evaluate.sections import SectionsLike, SectionSource, as_source, section_source
from drivelog.evaluate.teach import build_memory
from drivelog.io.memory import Memory, read_memory
from drivelog.model.channels import model_channels, model_label
from drivelog.model.detector import WindowScorer
from drivelog.progress import NULL_PROGRESS, Progress
from drivelog.timings import write_timings

if TYPE_CHECKING:
    from drivelog.label.config import LabelConfig

# --- many detectors on many pairs ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class EvalPair:
    """A one-shot test: teach on one drive log, repeat on another of the same path.

    Unnamed pairs are named `pair_name` (``<course>:<teach run>-><repeat run>``) when evaluated.
    """

    teach: Path
    repeat: Path
    name: str = ""

    @property
    def label(self) -> str:
        return self.name or f"{self.teach.stem}->{self.repeat.stem}"

    def to_dict(self) -> dict[str, str]:
        return {"name": self.label, "teach": str(self.teach), "repeat": str(self.repeat)}


def run_ids(path: Path) -> tuple[str, str]:
    """(course id, run id) of a drive log, or of the teach run of a memory file (``.npz``)."""
    path = Path(path)
    if path.suffix == ".npz":
        meta = read_memory(path).meta
        return str(meta.get("course_id", path.parent.name)), str(meta.get("run_id", path.stem))
    from drivelog.io.drive_log import DriveLogReader

    with DriveLogReader(path) as reader:
        return reader.meta.course_id, reader.meta.run_id


def pair_name(teach: Path, repeat: Path) -> str:
    """``<course>:<teach run>-><repeat run>`` (e.g. ``lab-c00:r0->r1``) from the runs' own ids;
    a repeat run of another course keeps its course: ``c1:a->c2:b``."""
    course, teach_run = run_ids(teach)
    repeat_course, repeat_run = run_ids(repeat)
    other = repeat_run if repeat_course == course else f"{repeat_course}:{repeat_run}"
    return f"{course}:{teach_run}->{other}"


def named_pairs(pairs: Sequence[EvalPair]) -> list[EvalPair]:
    """``pairs`` each with its own name: the given one, else `pair_name`; repeats numbered."""
    names = unique_names([p.name or pair_name(p.teach, p.repeat) for p in pairs])
    return [EvalPair(p.teach, p.repeat, n) for p, n in zip(pairs, names, strict=True)]


def read_pairs_file(path: Path) -> list[EvalPair]:
    """(teach, repeat) pairs from a TOML file; relative paths are relative to the file::

    [[pair]]
    name = "course-1"          # optional
    teach = "drives/course-1-run-a.mcap"
    repeat = "drives/course-1-run-b.mcap"
    """
    import tomllib

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise EvalError(f"{path}: not a readable TOML pairs file ({err})") from err
    return pairs_from_toml(data.get("pair"), base=path.parent, where=str(path))


def pairs_from_toml(entries: object, *, base: Path, where: str) -> list[EvalPair]:
    """The ``[[pair]]`` tables of a pairs or grid file as `EvalPair`s."""
    if not isinstance(entries, list) or not entries:
        raise EvalError(
            f'{where}: no [[pair]] tables; each needs teach = "A.mcap" and repeat = "B.mcap"'
        )
    pairs = []
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict) or not {"teach", "repeat"} <= set(entry):
            raise EvalError(f"{where}: pair {k + 1} needs both teach and repeat")
        unknown = sorted(set(entry) - {"teach", "repeat", "name"})
        if unknown:
            raise EvalError(f"{where}: pair {k + 1} has unknown key(s) {', '.join(unknown)}")
        pairs.append(
            EvalPair(
                teach=base / str(entry["teach"]),
                repeat=base / str(entry["repeat"]),
                name=str(entry.get("name", "")),
            )
        )
    return pairs


def load_detector(spec: Path) -> WindowScorer:
    """A detector from a checkpoint: a SeqSLAM JSON checkpoint, a trained model (through
    `drivelog.model.mcn_scorer.load_scorer`) or an ensemble of them (``ensemble.json``)."""
    from drivelog.evaluate.seqslam import is_baseline_file, load_baseline

    spec = Path(spec)
    if not spec.exists():
        raise EvalError(f"{spec}: no such model checkpoint; train one with `drivelog train`")
    if is_baseline_file(spec):
        return load_baseline(spec)
    from drivelog.model.ensemble import load_any_scorer

    return load_any_scorer(spec)


def detector_frame_size(scorer: WindowScorer, default: tuple[int, int]) -> tuple[int, int]:
    """(height, width) a detector reads: its config's, where it has one, else ``default``."""
    for owner in (getattr(scorer, "config", None), scorer):
        height, width = getattr(owner, "height", None), getattr(owner, "width", None)
        if isinstance(height, int) and isinstance(width, int):
            return height, width
    return default


@dataclass(frozen=True, slots=True)
class EvalRow:
    """One line of the results table (no wall-clock figure: those are `EvalTable.timings`)."""

    detector: str
    pair: str
    score: float
    passed: bool
    sections: int
    sections_passed: int
    switches_on_time: int
    completed: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "detector": self.detector,
            "pair": self.pair,
            "score": self.score,
            "passed": self.passed,
            "sections": self.sections,
            "sections_passed": self.sections_passed,
            "switches_on_time": self.switches_on_time,
            "completed": self.completed,
        }


def result_row(pair: EvalPair, result: EvalResult) -> EvalRow:
    report = result.report
    return EvalRow(
        detector=result.detector,
        pair=pair.label,
        score=report.score,
        passed=report.passed,
        sections=len(report.sections),
        sections_passed=sum(s.passed for s in report.sections),
        switches_on_time=result.closed_loop.n_on_time,
        completed=result.closed_loop.completed,
    )


@dataclass(frozen=True, eq=False)
class EvalTable:
    """Every detector on every pair: rows, the full results, and the tables a paper would show."""

    rows: tuple[EvalRow, ...]
    results: tuple[EvalResult, ...]
    detectors: tuple[str, ...]
    pairs: tuple[EvalPair, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def score(self, detector: str, pair: str) -> float:
        for row in self.rows:
            if row.detector == detector and row.pair == pair:
                return row.score
        raise EvalError(f"no result for detector {detector!r} on pair {pair!r}")

    def seconds(self, row: EvalRow) -> float:
        """The wall time of the test behind ``row`` (a row of `rows`)."""
        return self.results[self.rows.index(row)].seconds

    def timings(self) -> dict[str, Any]:
        """The wall-clock figures of the tests, for ``timings.json``: seconds per row."""
        rows = [
            {"detector": r.detector, "pair": r.pair, "seconds": result.seconds}
            for r, result in zip(self.rows, self.results, strict=True)
        ]
        return {"seconds": sum(r["seconds"] for r in rows), "rows": rows}

    def summary(self) -> list[dict[str, Any]]:
        """One row per detector: its score on each pair, the mean, and pairs passed."""
        out = []
        for detector in self.detectors:
            rows = [r for r in self.rows if r.detector == detector]
            out.append(
                {
                    "detector": detector,
                    **{r.pair: r.score for r in rows},
                    "mean": float(np.mean([r.score for r in rows])) if rows else math.nan,
                    "passed": f"{sum(r.passed for r in rows)}/{len(rows)}",
                }
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.meta,
            "pairs": [p.to_dict() for p in self.pairs],
            "detectors": list(self.detectors),
            "summary": self.summary(),
            "rows": [r.to_dict() for r in self.rows],
        }

    def markdown(self) -> str:
        """The summary (detectors x pairs, like the paper's tables) and the detailed rows."""
        names = [p.label for p in self.pairs]
        lines = [
            "| detector | " + " | ".join(names) + " | mean | passed |",
            "| --- | " + " | ".join("---:" for _ in names) + " | ---: | ---: |",
        ]
        for row in self.summary():
            cells = [_cell(row.get(n)) for n in names]
            lines.append(
                f"| {row['detector']} | " + " | ".join(cells) + f" | {_cell(row['mean'])} | "
                f"{row['passed']} |"
            )
        lines += [
            "",
            "| detector | pair | score | passed | sections passed | switches on time |",
            "| --- | --- | ---: | :---: | ---: | ---: |",
        ]
        lines += [
            f"| {r.detector} | {r.pair} | {r.score:.3f} | {'yes' if r.passed else 'no'} | "
            f"{r.sections_passed}/{r.sections} | {r.switches_on_time}/{r.sections} |"
            for r in self.rows
        ]
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        import csv
        import io

        buffer = io.StringIO()
        fields = list(EvalRow.__dataclass_fields__)
        writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        for row in self.rows:
            writer.writerow(row.to_dict())
        return buffer.getvalue()

    def write(self, out_dir: Path, *, stem: str = "results") -> list[Path]:
        """``stem``.md, .csv and .json in ``out_dir`` (atomically), and the seconds in
        ``timings.json``; returns the paths of the results."""
        from drivelog.io.atomic import atomic_open, write_json_atomic

        out_dir = Path(out_dir)
        paths = []
        for suffix, text in ((".md", self.markdown()), (".csv", self.csv())):
            path = out_dir / f"{stem}{suffix}"
            with atomic_open(path, "w") as handle:
                handle.write(text)
            paths.append(path)
        write_json_atomic(out_dir / f"{stem}.json", self.to_dict())
        paths.append(out_dir / f"{stem}.json")
        write_timings(out_dir, self.timings())
        return paths


def _cell(value: object) -> str:
    return f"{value:.3f}" if isinstance(value, float) and not math.isnan(value) else "-"


def _file_name(text: str) -> str:
    text = text.replace("->", "_to_")
    safe = "".join(c if c.isalnum() or c in "._+-" else "_" for c in text)
    return safe.strip("._") or "x"


def unique_names(names: Sequence[str]) -> list[str]:
    """``names`` with repeats numbered (``mcn-lstm``, ``mcn-lstm#2``) so table rows stay apart."""
    seen: dict[str, int] = {}
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    return out


class _Renamed:
    """A detector under another display name (same embed / score)."""

    def __init__(self, scorer: WindowScorer, name: str) -> None:
        self._scorer = scorer
        self.name = name
        self.window = scorer.window
        self.config = getattr(scorer, "config", None)

    def embed(self, frames: np.ndarray) -> np.ndarray:
        return self._scorer.embed(frames)

    def score(self, reference: np.ndarray, test: np.ndarray) -> np.ndarray:
        return self._scorer.score(reference, test)


def renamed(scorer: WindowScorer, name: str) -> WindowScorer:
    """``scorer`` shown as ``name`` in results (a study names each row by its configuration)."""
    return scorer if scorer.name == name else _Renamed(scorer, name)


def evaluate_detectors(
    detectors: Sequence[WindowScorer],
    pairs: Sequence[EvalPair],
    *,
    label_config: SectionsLike = None,
    frame_size: tuple[int, int] = (DEFAULT_HEIGHT, DEFAULT_WIDTH),
    config: EvalConfig | None = None,
    out_dir: Path | None = None,
    plots: bool = True,
    meta: dict[str, Any] | None = None,
    progress: Progress = NULL_PROGRESS,
) -> EvalTable:
    """Every detector on every (teach, repeat) pair; each drive log decoded once per frame size.

    ``label_config``: where the runs' sections come from (a `SectionSource`: a dataset's
    sections, else a rule; or a label config); None: a taught memory's own source, else the
    paper's rule. With ``out_dir``: ``results.{md,csv,json}``, ``timings.json`` and, per
    detector and pair, ``runs/<detector>/<pair>.json`` (predictions, report, replay, where the
    sections came from) and ``.png`` (`plot_one_shot`).
    """
    from drivelog.evaluate.plots import plot_one_shot
    from drivelog.io.atomic import write_json_atomic

    if not detectors:
        raise EvalError("no detector to evaluate; give --model CKPT and/or --baseline seqslam")
    if not pairs:
        raise EvalError("no (teach, repeat) pair; give --teach A.mcap --repeat B.mcap or --pairs")
    config = config or EvalConfig()
    source = as_source(label_config)
    names = unique_names([d.name for d in detectors])
    detectors = [renamed(d, n) for d, n in zip(detectors, names, strict=True)]
    pairs = named_pairs(pairs)
    rows, results = [], []
    shown: list[str] = []  # detector names in row order (with gate "both", also ungated ones)
    sources: dict[str, dict[str, str]] = {}
    with progress.task("one-shot tests", total=len(pairs) * len(detectors)) as task:
        for pair in pairs:
            memories: dict[tuple[int, int], Memory] = {}
            repeats: dict[tuple[int, int], RepeatRun] = {}
            pair_source = source
            taught = read_memory(pair.teach) if pair.teach.suffix == ".npz" else None
            if taught is not None:
                memories[taught.frame_shape[1:]] = taught
                if label_config is None:
                    pair_source = SectionSource.from_memory_meta(taught.meta)
            for detector in detectors:
                channels, channels_of = model_channels(detector), model_label(detector)
                size = detector_frame_size(detector, frame_size)
                if taught is not None and size not in memories:
                    raise EvalError(
                        f"{pair.teach}: taught at {taught.frame_shape[1]}x{taught.frame_shape[2]} "
                        f"but {detector.name} reads {size[0]}x{size[1]} frames; re-teach with "
                        "`drivelog teach RUN -o MEMORY --dataset DATASET` or pass the drive log"
                    )
                # Teach and repeat runs are read alike, at the detector's frame size.
                frames: dict[str, Any] = {
                    "label_config": pair_source,
                    "height": size[0],
                    "width": size[1],
                    "window": int(detector.window),
                    "channels": channels,
                    "channels_of": channels_of,
                }
                if size not in memories:
                    memories[size] = build_memory(pair.teach, **frames, gate=config.teach_gate)
                if size not in repeats:
                    repeats[size] = load_repeat_run(pair.repeat, **frames)
                result = evaluate_loaded(detector, memories[size], repeats[size], config=config)
                both = [result] if result.ungated is None else [result, result.ungated]
                for one in both:
                    row = result_row(pair, one)
                    rows.append(row)
                    results.append(one)
                    sources[pair.label] = dict(one.sections_source)
                    if row.detector not in shown:
                        shown.append(row.detector)
                    progress.log(
                        f"{row.detector} on {row.pair}: score {row.score:.3f}, "
                        f"{row.sections_passed}/{row.sections} sections passed, "
                        f"{row.switches_on_time}/{row.sections} switches on time "
                        f"({one.seconds:.1f} s)"
                    )
                    if out_dir is not None:
                        stem = (
                            Path(out_dir) / "runs" / _file_name(row.detector) / _file_name(row.pair)
                        )
                        write_json_atomic(stem.with_suffix(".json"), one.to_dict())
                        if plots:
                            plot_one_shot(one, stem.with_suffix(".png"))
                task.advance()
    table = EvalTable(
        rows=tuple(rows),
        results=tuple(results),
        detectors=tuple(shown),
        pairs=tuple(pairs),
        meta={
            **(meta or {}),
            "config": config.to_dict(),
            "label_config": _global_rule(source).to_dict(),
            "sections": {"source": source.to_dict(), "pairs": sources},
        },
    )
    if out_dir is not None:
        table.write(Path(out_dir))
    return table


def _global_rule(source: SectionSource) -> LabelConfig:
    return source.rule if source.dataset is None else source.dataset.label_config


@dataclass(frozen=True, slots=True)
class EvalRequest:
    """Everything `drivelog eval` was asked for (its flags, one to one)."""

    pairs: tuple[EvalPair, ...]
    models: tuple[Path, ...] = ()  # checkpoints: trained models or seqslam .json baselines
    baselines: tuple[str, ...] = ()  # "seqslam": calibrated here on `dataset`
    dataset: Path | None = None  # training dataset: sections, label rule, frame size, seqslam
    out_dir: Path | None = None
    plots: bool = True
    config: EvalConfig = field(default_factory=EvalConfig)
    label: LabelConfig | None = None  # the label options (without a dataset); None: not given

    def section_source(self) -> SectionSource | None:
        """Where the runs' sections come from: the dataset, the label options, or None (a
        memory's own source, else the paper's rule)."""
        return section_source(self.dataset, self.label)

    def to_dict(self) -> dict[str, Any]:
        """The request as results.json records it: not ``out_dir`` (the folder the file is in),
        so two runs into two folders write the same bytes."""
        return {
            "pairs": [p.to_dict() for p in self.pairs],
            "models": [str(m) for m in self.models],
            "baselines": list(self.baselines),
            "dataset": None if self.dataset is None else str(self.dataset),
            "label": None if self.label is None else self.label.to_dict(),
            "plots": self.plots,
            "config": self.config.to_dict(),
        }


BASELINES = ("seqslam",)


def run_evaluation(request: EvalRequest, *, progress: Progress = NULL_PROGRESS) -> EvalTable:
    """`drivelog eval`: load the models, calibrate the baselines, run every pair, write tables."""
    from drivelog.evaluate.seqslam import calibrate_seqslam, save_baseline
    from drivelog.evaluate.teach import dataset_frame_size

    unknown = sorted(set(request.baselines) - set(BASELINES))
    if unknown:
        raise EvalError(
            f"unknown baseline(s) {', '.join(unknown)}; choose from {', '.join(BASELINES)}"
        )
    source = request.section_source()
    detectors: list[WindowScorer] = [load_detector(m) for m in request.models]
    frame_size = (DEFAULT_HEIGHT, DEFAULT_WIDTH)
    if request.dataset is not None:
        frame_size = dataset_frame_size(request.dataset)
    if "seqslam" in request.baselines:
        if request.dataset is None:
            raise EvalError(
                "--baseline seqslam calibrates its threshold on training courses: give "
                "--dataset DATASET, or pass a calibrated seqslam.json with --model"
            )
        calibration = calibrate_seqslam(
            request.dataset, metric=request.config.metric, progress=progress
        )
        progress.log(
            f"seqslam: threshold {calibration.threshold:.4f} calibrated on "
            f"{len(calibration.pairs)} training pairs (mean score {calibration.mean_score:.3f})"
        )
        if request.out_dir is not None:
            save_baseline(Path(request.out_dir) / "seqslam.json", calibration)
        detectors.append(calibration.scorer())
    table = evaluate_detectors(
        detectors,
        request.pairs,
        label_config=source,
        frame_size=frame_size,
        config=request.config,
        out_dir=request.out_dir,
        plots=request.plots,
        meta={"request": request.to_dict()},
        progress=progress,
    )
    return table
