"""The crash campaign's workspace: tiny real inputs, each stage's uninterrupted outputs, and the
real CLI in a subprocess (`python -m cli`), killed at numbered fault points.

Every stage writes through `drivelog.io.atomic.atomic_path`, which passes three numbered fault
points per output ("begin", "written" under its temporary name, "published"). An uninterrupted
run with ``DRIVELOG_FAULT_TRACE`` lists them; a run with ``DRIVELOG_FAULT_KILL_AT=N`` is killed
with SIGKILL at point N by the kernel, exactly there, whatever the machine's speed. The points
tried are a seeded sample of each stage's (``DRIVELOG_FAULT_SEED``; ``DRIVELOG_FAULT_POINTS``:
``all`` tries every one, ``train=all,run=10`` per stage; CI tries a few).
``DRIVELOG_FAULT_LOG=FILE`` appends one JSON line per kill (the point, what it left, what the
rerun needed) and per test (its CPU seconds, children included).

A stage's outputs are always written at the same path (the reference is moved aside), because
some outputs name their own folder.
"""

from __future__ import annotations

import json
import os
import random
import resource
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from drivelog.io.atomic import FAULT_KILL_AT_ENV, FAULT_TRACE_ENV, LEFTOVER
from tests.factories import course_runs
from tests.signals import default_sigint

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence

REPO = Path(__file__).resolve().parents[2]
SECTIONS = [("straight", 50), ("left", 40), ("straight", 45)]
TIMING_FILES = {"timings.json"}  # wall-clock figures: the documented exception
STATE_TIMEOUT_S = 300.0  # only a hung child reaches this; no test waits on a time


def _points_setting() -> str:
    return os.environ.get("DRIVELOG_FAULT_POINTS", "")


FAULT_SEED = int(os.environ.get("DRIVELOG_FAULT_SEED", "17"))

TRAIN_ARGS = [
    *("--filters", "8", "--embedding", "8", "--layers", "3", "--threads", "1"),
    *("--precision", "fp32", "--max-steps", "3", "--val-batches", "2", "--seed", "0"),
    *("--no-keep-freed-memory", "-q"),
]

PIPELINE_TOML = """
[pipeline]
out = "{out}"
jobs = 1

[simulate.train]
role = "train"
world = "office"
courses = 1
runs = 2
seed = 3
sections = [4, 4]
image_width = 84
image_height = 47

[simulate.test]
role = "test"
world = "lab"
courses = 1
runs = 2
seed = 4
sections = [4, 4]
image_width = 84
image_height = 47

[pairs]
augment = []

[train]
epochs = 1
max_steps = 2
val_batches = 2
threads = 1
precision = "fp32"
model_options = {{ filters = 8, embedding = 8, layers = 3 }}

[baselines]
seqslam = false
naive = false
"""


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


def cli_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DRIVELOG_FAULT_")}
    env.update({"PYTHONUNBUFFERED": "1", "PYTHONPATH": str(REPO), "COLUMNS": "200", **extra})
    return env


def run_cli(args: Sequence[str], *, cwd: Path, **env: str) -> Result:
    """``python -m cli ARGS`` in a subprocess, to its end."""
    done = subprocess.run(
        [sys.executable, "-m", "cli", *args],
        cwd=cwd,
        env=cli_env(**env),
        capture_output=True,
        text=True,
        check=False,
        timeout=STATE_TIMEOUT_S,
    )
    return Result(done.returncode, done.stdout, done.stderr)


def start_cli(args: Sequence[str], *, cwd: Path, **env: str) -> subprocess.Popen[str]:
    """``python -m cli ARGS`` started, with SIGINT at its default (a suite started in the
    background hands its children SIGINT ignored)."""
    return subprocess.Popen(
        [sys.executable, "-m", "cli", *args],
        cwd=cwd,
        env=cli_env(**env),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,  # noqa: PLW1509 (no threads start before the fork here)
    )


def wait_for(condition: Callable[[], bool], process: subprocess.Popen[str] | None = None) -> None:
    """Wait for a state (``condition()``), not a time; fail if the process ends first."""
    deadline = time.monotonic() + STATE_TIMEOUT_S
    while not condition():
        if process is not None and process.poll() is not None:
            _, err = process.communicate()
            pytest.fail(f"the process ended (exit {process.returncode}) first: {err[-2000:]}")
        assert time.monotonic() < deadline, "a child hung"
        time.sleep(0.01)


def trace_points(trace: Path) -> list[tuple[int, str, str]]:
    if not trace.is_file():
        return []
    points = []
    for line in trace.read_text().splitlines():
        number, event, path = line.split(" ", 2)
        points.append((int(number), event, path))
    return points


def outputs(root: Path, ignore: Callable[[Path], bool] = lambda _: False) -> dict[str, bytes]:
    """Every file under ``root`` but the timing files and those ``ignore``d (given the path
    relative to ``root``), by relative path."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in TIMING_FILES and not ignore(p.relative_to(root))
    }


def _pipeline_state(relative: Path) -> bool:
    """The pipeline's own records (they hold seconds) and caches: not compared."""
    return relative.parts[0] == ".pipeline" or "cache" in relative.parts


def is_leftover(path: Path) -> bool:
    return LEFTOVER.fullmatch(path.name) is not None


def leftovers(*roots: Path) -> list[str]:
    """The temporary names (`.NAME.partial-PID`, `.old-`, `.staging-`) in and beside ``roots``."""
    found: set[str] = set()
    for root in roots:
        if root.parent.is_dir():
            for path in root.parent.iterdir():
                match = LEFTOVER.fullmatch(path.name)
                if match and match.group("name") == root.name:
                    found.add(str(path))
        if root.is_dir():
            found |= {str(p) for p in root.rglob("*") if is_leftover(p)}
    return sorted(found)


def pick_points(stage: str, total: int, default: int, must: Sequence[int] = ()) -> list[int]:
    """The fault points of ``stage`` to kill at: ``must`` plus a seeded sample of ``default``
    others, or what ``DRIVELOG_FAULT_POINTS`` says: ``all``, a count, or per stage
    (``train=all,run=10``; a stage not named keeps its default)."""
    setting = _points_setting()
    if "=" in setting:
        chosen = dict(part.split("=", 1) for part in setting.split(",") if "=" in part)
        setting = chosen.get(stage, "")
    if setting == "all":
        return list(range(1, total + 1))
    count = int(setting) if setting else default
    rng = random.Random(f"{FAULT_SEED}-{stage}")
    rest = [n for n in range(1, total + 1) if n not in must]
    return sorted({*must, *rng.sample(rest, min(count, len(rest)))})


def log_kill(record: dict[str, object]) -> None:
    path = os.environ.get("DRIVELOG_FAULT_LOG")
    if path:
        with Path(path).open("a", encoding="utf-8") as handle:
            handle.write(json.dumps(record, sort_keys=True) + "\n")


@dataclass
class Stage:
    """One stage's command, where it writes and how its inputs are laid out before a run."""

    name: str
    args: list[str]
    outputs: list[Path]  # compared byte for byte with the reference
    watch: list[Path]  # searched for leftovers (outputs and the folders it writes besides)
    prepare: Callable[[], None]
    reference: dict[str, dict[str, bytes]] = field(default_factory=dict)
    trace: list[tuple[int, str, str]] = field(default_factory=list)
    resume_flag: str | None = None  # a rerun that asks for this flag gets it
    ignore: Callable[[Path], bool] = lambda _: False  # files not compared (records of seconds)

    def clear(self) -> None:
        for path in self.outputs:
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()

    def reset(self) -> None:
        """No outputs, the inputs in place (an in-place stage's output holds its input)."""
        self.clear()
        self.prepare()

    def current(self) -> dict[str, dict[str, bytes]]:
        return {str(p): outputs(p, self.ignore) for p in self.outputs if p.exists()}


class Workspace:
    """The campaign's folder: inputs once, each stage's reference built on first use."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.drives = root / "drives"
        self.dataset = root / "dataset"
        self.run = root / "run"
        self.eval = root / "eval"
        self.store = root / "store"  # references and stage inputs, kept aside
        self.pipeline = root / "pipeline"
        self._stages: dict[str, Stage] = {}
        course_runs(self.drives, SECTIONS)
        self.store.mkdir()
        self.pipeline.mkdir()
        (self.pipeline / "tiny.toml").write_text(
            PIPELINE_TOML.format(out=(self.pipeline / "out").as_posix())
        )

    def place(self, name: str, target: Path) -> None:
        """Put the stored copy ``name`` at ``target`` (replacing what is there)."""
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(self.store / name, target)

    def stage(self, name: str) -> Stage:
        if name not in self._stages:
            self._stages[name] = self._build(name)
        return self._stages[name]

    def _build(self, name: str) -> Stage:
        if name == "label":
            stage = Stage(
                "label",
                ["label", "drives", "-o", "dataset", "-q"],
                [self.dataset],
                [self.dataset],
                lambda: None,
            )
        elif name == "pairs":
            self.stage("label")
            stage = Stage(
                "pairs",
                ["pairs", "build", "dataset", "--size", "16x24", "-j", "1", "-q"],
                [self.dataset],
                [self.dataset],
                lambda: self.place("label", self.dataset),
            )
        elif name == "train":
            self.stage("pairs")
            stage = Stage(
                "train",
                ["train", "dataset", "-o", "run", *TRAIN_ARGS],
                [self.run],
                [self.run, self.dataset],
                lambda: self.place("pairs", self.dataset),
                resume_flag="--resume",
            )
        elif name == "eval":
            self.stage("train")
            stage = Stage(
                "eval",
                [
                    *("eval", "--model", "run/best.pt", "--teach", "drives/run0.mcap"),
                    *("--repeat", "drives/run1.mcap", "-o", "eval", "-q"),
                ],
                [self.eval],
                [self.eval],
                lambda: self.place("train", self.run),
            )
        elif name == "simulate":
            sim = self.root / "sim"
            stage = Stage(
                "simulate",
                [
                    *("simulate", "-o", "sim", "--courses", "1", "--runs", "2", "--seed", "3"),
                    *("--sections", "4", "--image-size", "84x47", "-q"),
                ],
                [sim],
                [sim],
                lambda: None,
            )
        elif name == "run":
            out = self.pipeline / "out"
            stage = Stage(
                "run",
                ["run", "pipeline/tiny.toml", "-q"],
                [out],
                [out],
                lambda: None,
                ignore=_pipeline_state,
            )
        else:
            raise KeyError(name)
        stage.reset()
        trace = self.root / f"trace-{name}.txt"
        done = run_cli(stage.args, cwd=self.root, **{FAULT_TRACE_ENV: str(trace)})
        assert done.returncode in (0, 3), done.stderr
        stage.trace = trace_points(trace)
        stage.reference = stage.current()
        shutil.copytree(stage.outputs[0], self.store / name)
        return stage


@pytest.fixture(autouse=True)
def _log_cpu_seconds(request: pytest.FixtureRequest) -> Iterator[None]:
    """With ``DRIVELOG_FAULT_LOG``, each test's CPU seconds (its children's included)."""
    who = (resource.RUSAGE_CHILDREN, resource.RUSAGE_SELF)
    before = [resource.getrusage(w) for w in who]
    yield
    after = [resource.getrusage(w) for w in who]
    seconds = sum(
        a.ru_utime + a.ru_stime - b.ru_utime - b.ru_stime
        for a, b in zip(after, before, strict=True)
    )
    log_kill({"test": request.node.name, "cpu_s": round(seconds, 1)})


@pytest.fixture(scope="session")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Workspace:
    return Workspace(tmp_path_factory.mktemp("faults"))


def kill_at(stage: Stage, point: int, cwd: Path, *, extra: Sequence[str] = ()) -> Result:
    """The stage's command killed (SIGKILL) at fault point ``point``."""
    return run_cli([*stage.args, *extra], cwd=cwd, **{FAULT_KILL_AT_ENV: str(point)})
