"""`drivelog train` under torchrun on the CPU (gloo, real processes): two ranks train, a killed
rank's run resumes to the uninterrupted run's bytes, and one rank is the plain command's run."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import torch

from drivelog.errors import TrainError
from drivelog.io.shards import PairReader
from drivelog.label import LabelConfig, label_drives
from drivelog.pairs import PairsConfig, build_pairs
from drivelog.train.core import epoch_seed
from drivelog.train.distributed import World, check_agreement, session, share_from_main
from drivelog.train.pair_dataset import rank_batch_indices
from tests.factories import course_runs

BIN = Path(sys.executable).parent
TORCHRUN = str(BIN / "torchrun")
DRIVELOG = str(BIN / "drivelog")
MODEL = ["--layers", "3", "--filters", "8", "--embedding", "8", "--threads", "1"]
STEPS = 16
RUN = [*MODEL, "--max-steps", str(STEPS), "--val-every-steps", "2", "--val-batches", "4"]
STATE_WAIT_S = 600.0  # only a bound: every wait below ends on a state


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One course, 3 runs, 3 sections at 16x24 model frames, with pairs."""
    root = tmp_path_factory.mktemp("dist")
    course_runs(root / "drives", [("straight", 50), ("left", 40), ("straight", 45)])
    label_drives([root / "drives"], root / "dataset", LabelConfig())
    build_pairs(root / "dataset", PairsConfig(height=16, width=24, augment=()))
    return root / "dataset"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    for name in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(name, None)
    return env


def _torchrun(procs: int, *args: str) -> list[str]:
    return [TORCHRUN, "--nproc-per-node", str(procs), "--standalone", "--no-python", DRIVELOG,
            "train", *args, "--quiet"]  # fmt: skip


def _run(command: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        command, env=_env(), capture_output=True, text=True, timeout=STATE_WAIT_S, check=False
    )


def _files(run: Path) -> dict[str, bytes]:
    """Every file of a run folder but the wall-clock one."""
    return {
        str(p.relative_to(run)): p.read_bytes()
        for p in sorted(run.rglob("*"))
        if p.is_file() and p.name != "timings.json" and not p.name.startswith(".")
    }


def _payload(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = torch.load(path, weights_only=True)
    return data


def _progress(path: Path) -> dict[str, int]:
    return dict(_payload(path)["progress"])


def _same_tensors(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _epochs(run: Path) -> list[dict[str, Any]]:
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return [r for r in records if r["kind"] == "epoch"]


@pytest.fixture(scope="module")
def two_rank_run(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("two") / "run"
    done = _run(_torchrun(2, str(dataset), "-o", str(run), *RUN))
    assert done.returncode == 0, done.stdout + done.stderr
    return run


@pytest.mark.slow
def test_two_gloo_ranks_train_on_their_shares(dataset: Path, two_rank_run: Path) -> None:
    progress = _progress(two_rank_run / "last.pt")
    assert progress["step"] == STEPS
    assert progress["world_size"] == 2
    assert json.loads((two_rank_run / "config.json").read_text())["world_size"] == 2
    epochs = _epochs(two_rank_run)
    assert [e["step"] for e in epochs] == list(range(2, STEPS + 1, 2))
    # every step took one section batch on each rank: the pairs of both ranks' first STEPS
    reader = PairReader(dataset, split="train")
    shares = [
        rank_batch_indices(reader.num_batches, seed=epoch_seed(0, 0), world_size=2, rank=r)
        for r in (0, 1)
    ]
    pairs = sum(len(reader.batch(int(i))) for share in shares for i in share[:STEPS])
    assert epochs[-1]["train_examples"] == pairs
    assert all(e["val_loss"] is not None and e["val_loss"] == e["val_loss"] for e in epochs)


def _rank_pid(parent: int, rank: int) -> int | None:
    """The pid of the child of ``parent`` whose environment says RANK=``rank``."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            environ = (entry / "environ").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and f"RANK={rank}".encode() in environ:
            return int(entry.name)
    return None


@pytest.mark.slow
def test_a_killed_rank_resumes_to_the_uninterrupted_run(
    dataset: Path, two_rank_run: Path, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    command = _torchrun(2, str(dataset), "-o", str(run), *RUN)
    launcher = subprocess.Popen(
        command,
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    ranks: dict[int, int] = {}
    try:
        deadline = time.monotonic() + STATE_WAIT_S
        while len(ranks) < 2 and launcher.poll() is None and time.monotonic() < deadline:
            for rank in (0, 1):  # both ranks' ids first, so the kill below is at once
                pid = ranks.get(rank) or _rank_pid(launcher.pid, rank)
                if pid is not None:
                    ranks[rank] = pid
            time.sleep(0.01)
        assert len(ranks) == 2, "torchrun never started its two ranks"
        while not (run / "last.pt").is_file():  # rank 0's first checkpoint: step 2 of 16
            assert launcher.poll() is None, "the run ended before its first checkpoint"
            assert time.monotonic() < deadline, "no checkpoint was written"
            time.sleep(0.002)
        os.kill(ranks[1], signal.SIGKILL)
        assert launcher.wait(timeout=STATE_WAIT_S) != 0  # torchrun stops rank 0 too and fails
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.wait()
    assert not Path(f"/proc/{ranks[0]}").exists()  # rank 0 did not outlive the launcher
    stopped_at = _progress(run / "last.pt")["step"]
    assert 2 <= stopped_at < STEPS
    resumed = _run([*command, "--resume"])
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert _progress(run / "last.pt")["step"] == STEPS
    # the weights of the uninterrupted run; the log differs only where the resumed epoch's
    # train loss and pairs count the steps since the resume, as on one process (a checkpoint's
    # "examples" holds the pairs of its complete epochs and of the steps since the resume)
    for name in ("last.pt", "best.pt"):
        mine, theirs = _payload(run / name), _payload(two_rank_run / name)
        assert _same_tensors(mine["model"], theirs["model"]), name
        adam, theirs_adam = mine["optimizer"]["state"], theirs["optimizer"]["state"]
        assert adam.keys() == theirs_adam.keys()
        assert all(_same_tensors(adam[k], theirs_adam[k]) for k in adam), name
        since = {"examples"}
        assert {k: v for k, v in mine["progress"].items() if k not in since} == {
            k: v for k, v in theirs["progress"].items() if k not in since
        }
    since = {"train_loss", "train_examples"}
    validated = [{k: v for k, v in e.items() if k not in since} for e in _epochs(run)]
    assert validated == [
        {k: v for k, v in e.items() if k not in since} for e in _epochs(two_rank_run)
    ]


@pytest.mark.slow
def test_one_rank_is_the_plain_command_byte_for_byte(dataset: Path, tmp_path: Path) -> None:
    args = [*MODEL, "--max-steps", "6", "--val-every-steps", "3", "--views"]
    plain = _run([DRIVELOG, "train", str(dataset), "-o", str(tmp_path / "plain"), *args])
    assert plain.returncode == 0, plain.stdout + plain.stderr
    one = _run(_torchrun(1, str(dataset), "-o", str(tmp_path / "one"), *args))
    assert one.returncode == 0, one.stdout + one.stderr
    files = _files(tmp_path / "plain")
    assert {"best.pt", "last.pt", "metrics.jsonl", "metrics.csv", "config.json"} <= set(files)
    assert _files(tmp_path / "one") == files
    assert "world_size" not in _progress(tmp_path / "one" / "last.pt")
    # the run of one process is not resumed on two: one line, every rank, no traceback
    two = _run(_torchrun(2, str(dataset), "-o", str(tmp_path / "one"), *args, "--resume"))
    assert two.returncode != 0
    assert "trains on 1 process(es), this invocation has 2" in two.stderr


def _agree(rank: int, port: int, cases: list[list[dict[str, Any]]], queue: Any) -> None:
    """One of two gloo ranks: for each case, check that the ranks agree on ``case[rank]``."""
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    world = World(rank=rank, world_size=2)
    with session(world, "cpu"):
        for case in cases:
            try:
                check_agreement(world, {"training options": case[rank], "dataset": {"id": 1}})
                queue.put((rank, "agree", share_from_main(world, f"from rank {rank}")))
            except TrainError as err:
                queue.put((rank, "error", str(err)))


@pytest.mark.slow
def test_ranks_that_differ_stop_with_the_same_line() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = int(probe.getsockname()[1])
    cases = [[{"lr": 1e-3}, {"lr": 1e-3}], [{"lr": 1e-3}, {"lr": 1e-4}]]
    context = multiprocessing.get_context("spawn")  # two real processes, one gloo group
    queue = context.Queue()
    ranks = [context.Process(target=_agree, args=(r, port, cases, queue)) for r in (0, 1)]
    for rank in ranks:
        rank.start()
    answers = [queue.get(timeout=STATE_WAIT_S) for _ in range(2 * len(cases))]
    for rank in ranks:
        rank.join(timeout=STATE_WAIT_S)
        assert rank.exitcode == 0
    same = [(r, kind, text) for r, kind, text in answers if kind == "agree"]
    assert sorted(same) == [(0, "agree", "from rank 0"), (1, "agree", "from rank 0")]
    differ = {text for _, kind, text in answers if kind == "error"}
    assert len(differ) == 1  # every rank raises the same line
    assert len(answers) == 4
    (text,) = differ
    assert text.startswith("rank 1 on ")
    assert "in training options; start every rank with the same command" in text
