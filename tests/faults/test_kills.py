"""kill -9 (and Ctrl-C) at seeded fault points of simulate, label, pairs build, train, eval and
run: what a killed run leaves never looks complete, and the rerun removes its leftovers and
writes, byte for byte, what an uninterrupted run writes (ingest's kills:
tests/ingest/test_ingest_faults.py)."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from drivelog.io.atomic import FAULT_TRACE_ENV
from tests.faults.conftest import (
    Result,
    Stage,
    Workspace,
    is_leftover,
    kill_at,
    leftovers,
    log_kill,
    pick_points,
    run_cli,
    start_cli,
    trace_points,
    wait_for,
)

pytestmark = pytest.mark.slow

# fault points tried per stage in CI (DRIVELOG_FAULT_POINTS=all tries every one)
POINTS = {"simulate": 1, "label": 2, "pairs": 2, "train": 1, "eval": 1, "run": 0}


def _named(trace: list[tuple[int, str, str]], event: str, name: str) -> list[int]:
    return [n for n, e, path in trace if e == event and Path(path).name == name]


def _must(stage: Stage) -> list[int]:
    """Points always tried: train's between its best and its last checkpoint (issue 17); run's
    right after its training's last checkpoint, before the stage's record (the rerun resumes
    a finished training: it must find nothing to do, not fail); simulate's with its second drive
    log complete under its temporary name (the rerun must not keep it, nor leave it behind)."""
    if stage.name == "train":
        return _named(stage.trace, "published", "best.pt")[:1]
    if stage.name == "run":
        return _named(stage.trace, "published", "last.pt")[:1]
    if stage.name == "simulate":  # a drive log complete under its temporary name
        return _named(stage.trace, "written", "r1.mcap")[:1]
    return []


def _check_nothing_partial_looks_complete(stage: Stage) -> None:
    """Every final-named file a killed run left is the complete run's, byte for byte."""
    for out, files in stage.current().items():
        reference = stage.reference.get(out, {})
        for relative, data in files.items():
            if any(is_leftover(Path(part)) for part in Path(relative).parts):
                continue
            assert relative in reference, f"{out}/{relative}: not a file the complete run has"
            assert data == reference[relative], f"{out}/{relative}: partial under its final name"


def _rerun(stage: Stage, cwd: Path) -> tuple[Result, list[str]]:
    """The same command again; where it asks for --resume, that too (what a user does)."""
    commands = [stage.args]
    rerun = run_cli(stage.args, cwd=cwd)
    if rerun.returncode == 1 and stage.resume_flag and stage.resume_flag in rerun.stderr:
        commands.append([*stage.args, stage.resume_flag])
        rerun = run_cli(commands[-1], cwd=cwd)
    assert "Traceback" not in rerun.stderr
    assert rerun.returncode in (0, 3), rerun.stderr
    return rerun, [" ".join(c[len(stage.args) :]) or "(same)" for c in commands]


def _check_rerun(stage: Stage, cwd: Path) -> list[str]:
    _, how = _rerun(stage, cwd)
    assert leftovers(*stage.watch) == []
    now = stage.current()
    assert sorted(now) == sorted(stage.reference)
    for out, files in now.items():
        reference = stage.reference[out]
        assert sorted(files) == sorted(reference), out
        different = [name for name in files if files[name] != reference[name]]
        assert different == [], f"{out}: {different}"
    return how


@pytest.mark.parametrize("name", list(POINTS))
def test_sigkill_at_fault_points_reruns_to_the_uninterrupted_outputs(
    workspace: Workspace, name: str
) -> None:
    stage = workspace.stage(name)
    assert stage.trace, "the stage passed no fault point"
    # every drive log simulate writes goes through atomic_path (its fault points)
    assert name != "simulate" or _must(stage), stage.trace
    points = pick_points(name, len(stage.trace), POINTS[name], must=_must(stage))
    for point in points:
        stage.reset()
        killed = kill_at(stage, point, workspace.root)
        assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
        left = leftovers(*stage.watch)
        _check_nothing_partial_looks_complete(stage)
        how = _check_rerun(stage, workspace.root)
        _, event, path = stage.trace[point - 1]
        log_kill(
            {
                "stage": name,
                "signal": "SIGKILL",
                "point": point,
                "of": len(stage.trace),
                "at": f"{event} {path}",
                "left": [str(Path(p).relative_to(workspace.root)) for p in left],
                "rerun": how,
            }
        )


@pytest.mark.parametrize("name", ["label", "pairs"])
def test_ctrl_c_at_a_fault_point_leaves_nothing_and_reruns_to_the_same_outputs(
    workspace: Workspace, name: str
) -> None:
    stage = workspace.stage(name)
    # not among the last points: a signal that lands while Python shuts down kills it (-2)
    (point,) = pick_points(f"sigint-{name}", len(stage.trace) - 3, 1)
    stage.reset()
    trace = workspace.root / f"sigint-{name}.txt"
    trace.unlink(missing_ok=True)
    process = start_cli(stage.args, cwd=workspace.root, **{FAULT_TRACE_ENV: str(trace)})
    wait_for(lambda: len(trace_points(trace)) >= point, process)  # a state, not a time
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate()
    # the run may end on its own between the state and the signal: then it is complete
    assert process.returncode in (130, -signal.SIGINT, 0, 3), stderr[-2000:]
    assert "Traceback" not in stderr
    left = leftovers(*stage.watch)
    if process.returncode == 130:
        assert "interrupted" in stderr
        assert left == []  # Ctrl-C cleans up after itself
    _check_nothing_partial_looks_complete(stage)
    how = _check_rerun(stage, workspace.root)
    log_kill(
        {
            "stage": name,
            "signal": "SIGINT",
            "point": f">= {point}",
            "of": len(stage.trace),
            "exit": process.returncode,
            "left": left,
            "rerun": how,
        }
    )
