"""The pipeline's configuration: one TOML file, one table a stage.

```toml
[pipeline]
out = "runs/my-car"          # everything is written here (relative to this file)
jobs = 2

[ingest]                     # your recordings -> drive logs (or [simulate.NAME] tables)
sources = ["recordings/*.bag"]
course = "track"             # any other IngestConfig field

[label]                      # LabelConfig fields
[pairs]                      # PairsConfig fields
[train]                      # TrainConfig fields; `model` names a preset (lstm, transformer, ...);
                             # members = K trains an ensemble of K seeds
[baselines]                  # seqslam = true, naive = true, naive_train = {TrainConfig fields}
[eval]                       # which (teach, repeat) drive logs to score, see EvalPlan
```

Every table is checked strictly: an unknown key is an error that names the table, the key and the
keys that exist. See ``examples/run.toml`` for a commented example and `demo_config` for the
built-in demo.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivelog.config_dict import check_keys, field_names
from drivelog.errors import DrivelogError, PipelineError
from drivelog.io.paths import check_name

STAGES = ("drives", "label", "pairs", "train", "baselines", "eval", "report")
"""The stages in order; `drivelog run --from STAGE` forces a stage and every later one."""


def _check_keys(table: dict[str, Any], valid: tuple[str, ...], where: str) -> None:
    check_keys(table, valid, where, error=PipelineError)


def _build(cls: Any, table: dict[str, Any], where: str, *, extra: tuple[str, ...] = ()) -> Any:
    """``cls.from_dict(table)``: unknown keys refused, stage errors prefixed with ``where``.
    ``extra``: the table's own keys the caller took out before (listed among the valid ones)."""
    _check_keys(table, (*field_names(cls), *extra), where)
    try:
        return cls.from_dict(dict(table))
    except DrivelogError as err:
        raise PipelineError(f"{where}: {err}") from err
    except (TypeError, ValueError) as err:
        raise PipelineError(f"{where}: {err}") from err


@dataclass(frozen=True)
class IngestPlan:
    """Recordings to ingest: ``sources`` are globs relative to the config file."""

    sources: tuple[str, ...]
    config: Any  # IngestConfig
    test_sources: tuple[str, ...] = ()  # recordings kept out of training, used for eval


@dataclass(frozen=True)
class FleetPlan:
    """One simulated fleet: ``role`` is ``train`` (labelled and paired), ``test`` or a perturbed
    test set (teach and repeat runs only)."""

    name: str
    role: str
    config: Any  # SimConfig


@dataclass(frozen=True)
class BaselinesPlan:
    seqslam: bool = True
    naive: bool = True
    naive_train: Any = None  # TrainConfig of the naive classifier


@dataclass(frozen=True)
class EvalPlan:
    """Which (teach, repeat) pairs to score.

    ``pairs``: explicit ``{teach, repeat}`` drive logs (relative to the output folder's
    ``drives/``, or absolute). Otherwise, every course of each test fleet (simulate) or of the
    test sources (ingest): teach = its first run, repeat = each other run. With no test data at
    all, the training courses are used (teach = first run, repeat = last run), with a warning
    that they are not held out.
    """

    pairs: tuple[tuple[str, str], ...] = ()
    plots: bool = True


@dataclass(frozen=True)
class PipelineConfig:
    out_dir: Path
    jobs: int
    ingest: IngestPlan | None
    fleets: tuple[FleetPlan, ...]
    label: Any  # LabelConfig
    pairs: Any  # PairsConfig
    train: Any  # TrainConfig
    baselines: BaselinesPlan
    eval: EvalPlan
    source: str = ""  # the TOML file it came from
    train_members: int = 1  # [train] members: an ensemble of this many seeds (1 = one model)

    def stage_config(self, stage: str) -> Any:  # noqa: PLR0911 (one branch a stage)
        """The plain-data config of one stage (what its fingerprint hashes)."""
        if stage == "drives":
            if self.ingest is not None:
                return {
                    "ingest": self.ingest.config.to_dict(),
                    "sources": list(self.ingest.sources),
                    "test_sources": list(self.ingest.test_sources),
                }
            return {"simulate": [(f.name, f.role, f.config.to_dict()) for f in self.fleets]}
        if stage == "label":
            return self.label.to_dict()
        if stage == "pairs":
            return self.pairs.to_dict()
        if stage == "train":
            if self.train_members > 1:
                return {**self.train.to_dict(), "members": self.train_members}
            return self.train.to_dict()
        if stage == "baselines":
            naive = self.baselines.naive_train
            return {
                "seqslam": self.baselines.seqslam,
                "naive": self.baselines.naive,
                "naive_train": None if naive is None else naive.to_dict(),
            }
        if stage == "eval":
            return {"pairs": [list(p) for p in self.eval.pairs], "plots": self.eval.plots}
        return {}


def _train_config(table: dict[str, Any], where: str, *, extra: tuple[str, ...] = ()) -> Any:
    from drivelog.model.config import MCNConfig, model_preset
    from drivelog.train.config import TrainConfig

    table = dict(table)
    model = table.pop("model", "lstm")
    overrides = table.pop("model_options", {})
    try:
        if isinstance(model, str):
            _check_keys(overrides, field_names(MCNConfig), f"{where}.model_options")
            table["model"] = model_preset(model, **overrides).to_dict()
        elif isinstance(model, dict):
            table["model"] = model
        else:
            raise PipelineError(f"{where}: model must be a preset name or a table")
    except DrivelogError as err:
        raise PipelineError(f"{where}: {err}") from err
    return _build(TrainConfig, table, where, extra=("model_options", *extra))


def parse_config(data: dict[str, Any], *, base: Path, source: str = "") -> PipelineConfig:
    """Build a `PipelineConfig` from parsed TOML; relative paths resolve against ``base``.
    A `PipelineError` names ``source`` (the TOML file) first, where given."""
    try:
        return _parse_config(data, base=base, source=source)
    except PipelineError as err:
        if not source:
            raise
        raise PipelineError(f"{source}: {err}") from err


def _parse_config(data: dict[str, Any], *, base: Path, source: str) -> PipelineConfig:
    from drivelog.ingest import IngestConfig
    from drivelog.label import LabelConfig
    from drivelog.pairs import PairsConfig
    from drivelog.simulate import SimConfig

    _check_keys(
        data,
        ("pipeline", "ingest", "simulate", "label", "pairs", "train", "baselines", "eval"),
        "top-level tables",
    )
    pipeline = dict(data.get("pipeline", {}))
    _check_keys(pipeline, ("out", "jobs"), "[pipeline]")
    out_dir = Path(_resolve(str(pipeline.get("out", "drivelog-run")), base))
    jobs = int(pipeline.get("jobs", 2))

    ingest = None
    fleets: list[FleetPlan] = []
    if "ingest" in data and "simulate" in data:
        raise PipelineError(
            "[ingest] and [simulate] cannot both be given: pick one source of drives"
        )
    if "ingest" in data:
        table = dict(data["ingest"])
        sources = tuple(str(s) for s in table.pop("sources", ()))
        test_sources = tuple(str(s) for s in table.pop("test_sources", ()))
        if not sources:
            raise PipelineError("[ingest]: give sources = [...] (paths or globs of recordings)")
        mapping_file = table.pop("mapping", None) if isinstance(table.get("mapping"), str) else None
        ingest_config = _build(IngestConfig, table, "[ingest]", extra=("sources", "test_sources"))
        if mapping_file is not None:
            from drivelog.ingest import load_mapping_file

            loaded = load_mapping_file(Path(_resolve(mapping_file, base)))
            ingest_config = dataclasses.replace(
                ingest_config,
                mapping=loaded.mapping.merged(ingest_config.mapping),
                calibration=ingest_config.calibration or loaded.calibration,
            )
        ingest = IngestPlan(
            sources=tuple(_resolve(s, base) for s in sources),
            test_sources=tuple(_resolve(s, base) for s in test_sources),
            config=ingest_config,
        )
    elif "simulate" in data:
        for name, fleet_table in data["simulate"].items():
            check_name(name, what=f"[simulate.{name}] in {source or 'the config'}")
            if not isinstance(fleet_table, dict):
                raise PipelineError(f"[simulate.{name}]: give a table of simulate options")
            table = dict(fleet_table)
            role = str(table.pop("role", "train" if name == "train" else "test"))
            if role not in ("train", "test"):
                raise PipelineError(f"[simulate.{name}]: role must be train or test, got {role!r}")
            fleets.append(
                FleetPlan(
                    name=name,
                    role=role,
                    config=_build(SimConfig, table, f"[simulate.{name}]", extra=("role",)),
                )
            )
        if not any(f.role == "train" for f in fleets):
            raise PipelineError("[simulate]: give at least one fleet with role = 'train'")
    else:
        raise PipelineError(
            "the config needs an [ingest] table (your recordings) or [simulate.NAME]"
        )

    baselines_table = dict(data.get("baselines", {}))
    _check_keys(baselines_table, ("seqslam", "naive", "naive_train"), "[baselines]")
    naive_train = _train_config(
        {"model": "naive", **dict(baselines_table.get("naive_train", {}))},
        "[baselines.naive_train]",
    )
    train_table = dict(data.get("train", {}))
    members = train_table.pop("members", 1)
    if not isinstance(members, int) or isinstance(members, bool) or not 1 <= members <= 16:
        raise PipelineError(f"[train]: members must be a whole number 1..16, got {members!r}")
    eval_table = dict(data.get("eval", {}))
    _check_keys(eval_table, ("pairs", "plots"), "[eval]")
    pairs: list[tuple[str, str]] = []
    for k, entry in enumerate(eval_table.get("pairs", [])):
        if not isinstance(entry, dict) or set(entry) != {"teach", "repeat"}:
            raise PipelineError(f"[eval].pairs[{k}]: give {{ teach = PATH, repeat = PATH }}")
        pairs.append((str(entry["teach"]), str(entry["repeat"])))
    return PipelineConfig(
        out_dir=out_dir,
        jobs=jobs,
        ingest=ingest,
        fleets=tuple(fleets),
        label=_build(LabelConfig, dict(data.get("label", {})), "[label]"),
        pairs=_build(PairsConfig, dict(data.get("pairs", {})), "[pairs]"),
        train=_train_config(train_table, "[train]", extra=("members",)),
        train_members=members,
        baselines=BaselinesPlan(
            seqslam=bool(baselines_table.get("seqslam", True)),
            naive=bool(baselines_table.get("naive", True)),
            naive_train=naive_train,
        ),
        eval=EvalPlan(pairs=tuple(pairs), plots=bool(eval_table.get("plots", True))),
        source=source,
    )


def _resolve(pattern: str, base: Path) -> str:
    """``pattern`` (a path or a glob) relative to ``base``, with ``..`` folded away: the same
    recordings spelled two ways are the same inputs (a stage's fingerprint holds the paths)."""
    path = Path(pattern).expanduser()
    return os.path.normpath(path if path.is_absolute() else base / path)


def load_config(path: Path, *, out_dir: Path | None = None) -> PipelineConfig:
    """Read a pipeline TOML file; ``out_dir`` overrides ``[pipeline] out``."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as err:
        raise PipelineError(f"{path}: no such config file; start from examples/run.toml") from err
    except (OSError, UnicodeDecodeError) as err:
        raise PipelineError(f"{path}: cannot read it ({err})") from err
    except tomllib.TOMLDecodeError as err:
        raise PipelineError(f"{path}: not valid TOML ({err}); fix the line it names") from err
    config = parse_config(data, base=path.resolve().parent, source=str(path))
    if out_dir is not None:
        config = dataclasses.replace(config, out_dir=Path(out_dir))
    return config


@dataclass(frozen=True)
class DemoSize:
    """How big the built-in demo is (the README's main command)."""

    train_courses: int = 24
    # the training courses are spread over 8 buildings of the office kind (domain
    # randomisation): trained on one building, the detector learned its walls and scored ~0 on
    # the lab courses; over several it learns places
    train_buildings: int = 8
    train_runs: int = 3
    test_courses: int = 2
    test_runs: int = 2
    # an ensemble of 3 seeds, each a smaller extractor (32 filters, 25-d embedding) on
    # standardised frames trained 500 steps of 8 pairs: one model's false alarms and missed
    # triggers on an unseen building are its own, the mean damps them (single members of the
    # same recipe passed 4, 1 and 3 of the 4 lab pairs; 2,000 steps did not pass more); 500 is
    # what fits the demo's 10 minutes in fp32 on a 2-core AVX2 CPU (~4 minutes of training);
    # positives whose test window enters the end 6 frames early
    train_members: int = 3
    train_steps: int = 500
    model_options: tuple[tuple[str, Any], ...] = (
        ("filters", 32),
        ("embedding", 25),
        ("input_norm", "frame"),
    )
    positive_lead: int = 6
    naive_steps: int = 300
    val_batches: int = 50
    sections: tuple[int, int] = (8, 12)
    # the simulated stereo camera at half the ZED's 672x376 per eye: the model sees 84x47
    # frames either way (decoded at 1/4 in the DCT instead of 1/8), the simulator renders and
    # encodes a quarter of the pixels and the drive logs take a quarter of the disk
    image_size: tuple[int, int] = (336, 188)
    # frame shards at zstd level 3: model-size frames of the simulator compress to ~0.6 of
    # their bytes there (level 1: ~0.75) for ~20 s more CPU over the demo's frames
    frame_zstd_level: int = 3
    # the same arithmetic on every machine: fp32 (auto picks bf16 where the CPU has it) and two
    # torch threads whatever the core count, so the figures do not depend on the machine
    precision: str = "fp32"
    threads: int = 2
    extra: dict[str, Any] = field(default_factory=dict)


def demo_data(size: DemoSize, *, out: str) -> dict[str, Any]:
    """The demo's pipeline as TOML-shaped data: office world for training, the lab world (never
    seen in training) for one-shot testing, clean and perturbed (dim light, camera turned 4 deg)."""
    sections = list(size.sections)
    camera = {"image_width": size.image_size[0], "image_height": size.image_size[1]}
    test = {
        "role": "test",
        "world": "lab",
        "courses": size.test_courses,
        "runs": size.test_runs,
        "seed": 1,
        "sections": sections,
        **camera,
    }
    return {
        "pipeline": {"out": out, "jobs": 2},
        "simulate": {
            "train": {
                "role": "train",
                "world": "office",
                "courses": size.train_courses,
                "buildings": size.train_buildings,
                "runs": size.train_runs,
                "seed": 0,
                "sections": sections,
                **camera,
            },
            "test": test,
            # the same runs, the repeats perturbed (the teach run r0 stays clean)
            "perturbed": {
                **test,
                "perturb": {"lighting": "dim", "yaw_offset_deg": 4.0, "from_run": 1},
            },
        },
        # reach-back: the short turn sections get negatives too (the windows just after a task
        # switch), which cut the false alarms at section starts on the lab courses; the
        # positive lead teaches the detector to fire as the vehicle enters the end (the metric
        # scores all 15 end frames; docs/spec.md §5's positives cover only the windows inside it)
        "pairs": {
            "augment": ["mirror", "near-neg"],
            "negatives_reach_back": True,
            "positive_lead": size.positive_lead,
            "frame_zstd_level": size.frame_zstd_level,
        },
        "train": {
            "members": size.train_members,
            "epochs": 50,
            "max_steps": size.train_steps,
            "val_batches": size.val_batches,
            "precision": size.precision,
            "threads": size.threads,
            "model_options": dict(size.model_options),
        },
        "baselines": {
            "naive_train": {
                "epochs": 50,
                "max_steps": size.naive_steps,
                "val_batches": size.val_batches,
                "precision": size.precision,
                "threads": size.threads,
            }
        },
        **size.extra,
    }
