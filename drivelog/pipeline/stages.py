"""The pipeline's stages: each calls one stage's library entry point and says what it wrote.

A stage function takes the `StageContext` and returns ``(outputs, summary)``: the paths it wrote
(relative to the output folder; the runner checks they still exist before skipping the stage) and
a JSON-able summary for the report. Folders a stage writes are removed first when the stage runs,
so a stage interrupted half-way is redone from scratch and gives the same result.
"""

from __future__ import annotations

import glob
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelog.errors import PipelineError
from drivelog.io.paths import remove_tree
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from collections.abc import Callable

    from drivelog.evaluate.table import EvalPair
    from drivelog.pipeline.config import PipelineConfig

DRIVES_DIR = "drives"
DATASET_DIR = "dataset"
MODELS_DIR = "models"
EVAL_DIR = "eval"
MCN_DIR = f"{MODELS_DIR}/mcn"
NAIVE_DIR = f"{MODELS_DIR}/naive"
SEQSLAM_PATH = f"{MODELS_DIR}/seqslam.json"
TRAIN_FLEET = "train"  # the drives folder of ingested training recordings
TEST_FLEET = "test"  # ... and of ingested test recordings


@dataclass
class StageContext:
    config: PipelineConfig
    progress: Progress = NULL_PROGRESS
    records: dict[str, dict[str, Any]] = field(default_factory=dict)  # earlier stages' summaries
    warnings: list[str] = field(default_factory=list)
    resume: bool = False  # the stage began before with the same fingerprint and was interrupted

    @property
    def out(self) -> Path:
        return self.config.out_dir

    def fresh_dir(self, relative: str) -> Path:
        """An empty folder for a stage that is (re)running."""
        path = self.out / relative
        if path.exists() or path.is_symlink():
            remove_tree(path, root=self.out)
        path.mkdir(parents=True)
        return path

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        self.progress.log(f"warning: {message}")


def expand_sources(patterns: tuple[str, ...]) -> list[Path]:
    """Sources from paths and globs, in a stable order; a pattern matching nothing is an error."""
    found: list[Path] = []
    for pattern in patterns:
        matches = sorted(glob.glob(pattern))  # noqa: PTH207 (absolute patterns)
        if not matches:
            raise PipelineError(f"{pattern}: no recording matches this source; check the path")
        found.extend(Path(m) for m in matches)
    return found


def source_inputs(config: PipelineConfig) -> list[str]:
    """What the drives stage reads from outside: ingest sources by name, size and mtime."""
    if config.ingest is None:
        return []
    entries = []
    for path in expand_sources(config.ingest.sources + config.ingest.test_sources):
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for f in files:
            stat = f.stat()
            entries.append(f"{f}:{stat.st_size}:{stat.st_mtime_ns}")
    return entries


# --- drives ------------------------------------------------------------------------------------


def run_drives(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    config = ctx.config
    fleets: list[dict[str, Any]] = []
    if config.ingest is not None:
        from drivelog.ingest import ingest_sources

        plan = config.ingest
        for name, patterns in ((TRAIN_FLEET, plan.sources), (TEST_FLEET, plan.test_sources)):
            if not patterns:
                continue
            # resumed: keep what an interrupted run finished (ingest skips those sources)
            relative = f"{DRIVES_DIR}/{name}"
            out = ctx.out / relative if ctx.resume else ctx.fresh_dir(relative)
            result = ingest_sources(
                expand_sources(patterns),
                out,
                plan.config,
                jobs=config.jobs,
                progress=ctx.progress,
                overwrite=not ctx.resume,
            )
            result.raise_on_failure()
            for warning in result.warnings:
                ctx.warn(warning)
            fleets.append(
                {
                    "name": name,
                    "role": name,
                    "runs": [
                        {"path": str(o.path.relative_to(config.out_dir)), "frames": o.frames}
                        for o in result.outputs
                    ],
                }
            )
    else:
        from drivelog.simulate import simulate_fleet

        for fleet in config.fleets:
            out = ctx.fresh_dir(f"{DRIVES_DIR}/{fleet.name}")
            sim = simulate_fleet(out, fleet.config, jobs=config.jobs, progress=ctx.progress)
            fleets.append(
                {
                    "name": fleet.name,
                    "role": fleet.role,
                    "world": fleet.config.world,
                    "runs": [
                        {
                            "course": r.course_id,
                            "run": r.run_id,
                            "path": str(r.path.relative_to(config.out_dir)),
                            "frames": r.frames,
                            "sections": len(r.directions),
                        }
                        for r in sim.runs
                    ],
                }
            )
    outputs = [f"{DRIVES_DIR}/{f['name']}" for f in fleets]
    return outputs, {"fleets": fleets}


def _fleets(ctx: StageContext, role: str) -> list[dict[str, Any]]:
    return [f for f in ctx.records["drives"]["fleets"] if f["role"] == role]


# --- label and pairs ---------------------------------------------------------------------------


def run_label(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    from drivelog.label import label_drives

    drives = [ctx.out / DRIVES_DIR / f["name"] for f in _fleets(ctx, "train")]
    result = label_drives(drives, ctx.out / DATASET_DIR, ctx.config.label, progress=ctx.progress)
    for warning in result.warnings:
        ctx.warn(warning)
    runs = [{"course": r.course_id, "run": r.run_id, "status": str(r.status)} for r in result.runs]
    ok = sum(1 for r in runs if r["status"] == "ok")
    if ok == 0:
        raise PipelineError(
            f"{ctx.out / DATASET_DIR}: no run was labelled ok; see the warnings above, or try "
            "[label] calibrate = 'auto' / align = true"
        )
    summary = {
        "runs": runs,
        "sections": result.n_sections,
        "frames": result.n_frames,
        "sequences": {k: [str(d) for d in v] for k, v in result.course_sequences.items()},
    }
    return [f"{DATASET_DIR}/meta/info.json"], summary


def run_pairs(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    from drivelog.pairs import build_pairs

    result = build_pairs(
        ctx.out / DATASET_DIR, ctx.config.pairs, jobs=ctx.config.jobs, progress=ctx.progress
    )
    summary = {
        "courses": list(result.courses),
        "runs": result.runs,
        "frames": result.frames,
        "pairs": result.pairs,
        "train_pairs": result.train_pairs,
        "val_pairs": result.val_pairs,
        "positives": result.positives,
        "negatives": result.negatives,
        "near_negatives": result.near_negatives,
        "batches": result.batches,
    }
    return [f"{DATASET_DIR}/frames/manifest.json", f"{DATASET_DIR}/pairs/manifest.json"], summary


# --- models ------------------------------------------------------------------------------------


def _training_dir(
    ctx: StageContext, relative: str, config: Any, *, resumable: bool, how: str
) -> tuple[Path, Any]:
    """(folder, config) of a training stage: resumed where ``resumable`` (an interrupted run of
    the same stage: `train_mcn` reproduces the uninterrupted weights), else a fresh folder."""
    import dataclasses

    if ctx.resume and resumable:
        ctx.progress.log(f"resuming {relative}{how}")
        return ctx.out / relative, dataclasses.replace(config, resume=True)
    return ctx.fresh_dir(relative), config


def _run_summary(ctx: StageContext, result: Any, curve: str) -> dict[str, Any]:
    """What the stage record keeps of one training run; its warnings go to the stage."""
    for warning in result.warnings:
        ctx.warn(warning)
    last = result.epochs[-1] if result.epochs else None
    return {
        "checkpoint": str(result.best_checkpoint.relative_to(ctx.out)),
        "steps": result.steps,
        "stopped": result.stopped,
        "precision": result.precision,
        "epochs": [e.to_dict() for e in result.epochs],
        "val_auroc": None if last is None else last.val_auroc,
        "curve": curve,
    }


def _train(ctx: StageContext, relative: str, config: Any) -> dict[str, Any]:
    """Train into ``relative``, resuming an interrupted run from its last checkpoint."""
    from drivelog.train.core import LAST_NAME
    from drivelog.train.training import train_mcn

    resumable = (ctx.out / relative / LAST_NAME).is_file()
    out, config = _training_dir(
        ctx, relative, config, resumable=resumable, how=f" from {LAST_NAME}"
    )
    result = train_mcn(ctx.out / DATASET_DIR, out, config, progress=ctx.progress)
    return {
        "name": result.model_config.label or "mcn",
        **_run_summary(ctx, result, f"{relative}/training-curve.png"),
    }


def _train_ensemble(ctx: StageContext, relative: str, config: Any, members: int) -> dict[str, Any]:
    """`_train` for ``members`` seeds: ``relative/member-k`` and ``relative/ensemble.json``
    (resumed, each member with a last checkpoint continues and the others start)."""
    from drivelog.model.ensemble import ENSEMBLE_NAME
    from drivelog.train.ensemble import train_ensemble

    out, config = _training_dir(
        ctx,
        relative,
        config,
        resumable=(ctx.out / relative).is_dir(),
        how=": members with a last checkpoint continue",
    )
    results = train_ensemble(ctx.out / DATASET_DIR, out, config, members, progress=ctx.progress)
    runs = [
        _run_summary(ctx, r, f"{relative}/member-{k}/training-curve.png")
        for k, r in enumerate(results)
    ]
    return {
        "name": f"ensemble of {members}",
        **runs[0],
        "checkpoint": f"{relative}/{ENSEMBLE_NAME}",
        "steps": sum(r.steps for r in results),
        "members": [
            {
                "checkpoint": run["checkpoint"],
                "seed": config.seed + k,
                "steps": run["steps"],
                "val_auroc": run["val_auroc"],
            }
            for k, run in enumerate(runs)
        ],
    }


def run_train(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    members = ctx.config.train_members
    if members > 1:
        summary = _train_ensemble(ctx, MCN_DIR, ctx.config.train, members)
    else:
        summary = _train(ctx, MCN_DIR, ctx.config.train)
    return [summary["checkpoint"]], summary


def run_baselines(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    outputs: list[str] = []
    summary: dict[str, Any] = {}
    if ctx.config.baselines.seqslam:
        from drivelog.evaluate.seqslam import calibrate_seqslam, save_baseline

        calibration = calibrate_seqslam(ctx.out / DATASET_DIR, progress=ctx.progress)
        save_baseline(ctx.out / SEQSLAM_PATH, calibration)
        outputs.append(SEQSLAM_PATH)
        summary["seqslam"] = {"checkpoint": SEQSLAM_PATH, "threshold": calibration.threshold}
    if ctx.config.baselines.naive:
        naive = _train(ctx, NAIVE_DIR, ctx.config.baselines.naive_train)
        outputs.append(naive["checkpoint"])
        summary["naive"] = naive
    return outputs, summary


def detector_checkpoints(ctx: StageContext) -> list[Path]:
    paths = [ctx.out / ctx.records["train"]["checkpoint"]]
    baselines = ctx.records.get("baselines", {})
    if "naive" in baselines:
        paths.append(ctx.out / baselines["naive"]["checkpoint"])
    if "seqslam" in baselines:
        paths.append(ctx.out / baselines["seqslam"]["checkpoint"])
    return paths


# --- eval --------------------------------------------------------------------------------------


def _course_pairs(runs: list[dict[str, Any]], out: Path, *, last_only: bool) -> list[EvalPair]:
    """teach = each course's first run; repeat = every other run (or the last one)."""
    from drivelog.evaluate.table import EvalPair

    by_course: dict[str, list[Path]] = {}
    for run in runs:
        path = out / run["path"]
        course = run.get("course") or path.parent.name
        by_course.setdefault(course, []).append(path)
    pairs: list[EvalPair] = []
    for course, course_paths in sorted(by_course.items()):
        ordered = sorted(course_paths)
        repeats = ordered[-1:] if last_only else ordered[1:]
        pairs.extend(
            EvalPair(teach=ordered[0], repeat=r, name=f"{course}:{ordered[0].stem}->{r.stem}")
            for r in repeats
            if r != ordered[0]
        )
    return pairs


def eval_sets(ctx: StageContext) -> dict[str, list[Any]]:
    """The named sets of (teach, repeat) pairs to score."""
    from drivelog.evaluate.table import EvalPair

    plan = ctx.config.eval
    if plan.pairs:
        base = ctx.out / DRIVES_DIR

        def resolve(text: str) -> Path:
            path = Path(text)
            return path if path.is_absolute() else base / path

        return {"pairs": [EvalPair(teach=resolve(t), repeat=resolve(r)) for t, r in plan.pairs]}
    sets = {
        f["name"]: _course_pairs(f["runs"], ctx.out, last_only=False) for f in _fleets(ctx, "test")
    }
    sets = {name: pairs for name, pairs in sets.items() if pairs}
    if not sets:
        ctx.warn(
            "no test drives: scoring the training courses (teach = first run, repeat = last run); "
            "these runs were trained on, so the score is optimistic. Add test_sources to [ingest]."
        )
        runs = [r for f in _fleets(ctx, "train") for r in f["runs"]]
        sets = {"training-courses": _course_pairs(runs, ctx.out, last_only=True)}
    if not any(sets.values()):
        raise PipelineError(
            "nothing to evaluate: every course has a single run; record a second run of a course "
            "(teach + repeat) or give [eval] pairs"
        )
    return sets


def drop_frame_cache(ctx: StageContext) -> None:
    """Remove the dataset's frame cache once the models are trained: a raw copy of every frame
    shard (as large as all of them), read only by training, which rebuilds it when it runs."""
    from drivelog.contracts.shards import CACHE_DIR

    cache = ctx.out / DATASET_DIR / CACHE_DIR
    if cache.is_dir() and not cache.is_symlink():
        remove_tree(cache, root=ctx.out)


def run_eval(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    from drivelog.evaluate.table import EvalRequest, run_evaluation

    drop_frame_cache(ctx)
    ctx.fresh_dir(EVAL_DIR)
    models = tuple(detector_checkpoints(ctx))
    summary: dict[str, Any] = {"sets": {}}
    outputs = []
    for name, pairs in eval_sets(ctx).items():
        out = ctx.out / EVAL_DIR / name
        table = run_evaluation(
            EvalRequest(
                pairs=tuple(pairs),
                models=models,
                dataset=ctx.out / DATASET_DIR,
                out_dir=out,
                plots=ctx.config.eval.plots,
            ),
            progress=ctx.progress,
        )
        summary["sets"][name] = {
            "dir": f"{EVAL_DIR}/{name}",
            "detectors": list(table.detectors),
            "pairs": [p.label for p in table.pairs],
            "summary": table.summary(),
            "rows": [r.to_dict() for r in table.rows],
            # where each pair's sections came from: the dataset's (a training run) or its rule
            "sections": table.meta.get("sections", {}).get("pairs", {}),
        }
        outputs.append(f"{EVAL_DIR}/{name}/results.json")
    return outputs, summary


def run_report(ctx: StageContext) -> tuple[list[str], dict[str, Any]]:
    from drivelog.pipeline.report import write_report

    paths = write_report(ctx)
    return [str(p.relative_to(ctx.out)) for p in paths], {}


STAGE_FUNCTIONS: dict[str, Callable[[StageContext], tuple[list[str], dict[str, Any]]]] = {
    "drives": run_drives,
    "label": run_label,
    "pairs": run_pairs,
    "train": run_train,
    "baselines": run_baselines,
    "eval": run_eval,
    "report": run_report,
}
