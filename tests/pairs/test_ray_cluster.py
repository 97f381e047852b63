"""`drivelog pairs build --engine ray` on a real local Ray cluster of two nodes (a head and a
worker, each its own `ray start` process tree) through RAY_ADDRESS: the process pool's shards,
byte for byte; a folder the workers cannot see is one line; no process is left behind.

The cluster is stopped by its own processes' ids (each `ray start --block` in a session of its
own, SIGTERM, then SIGKILL of what the session still holds), never by `ray stop`, which ends
every Ray process of the user on the machine, other test runs' included.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivelog.pairs import build_pairs
from drivelog.pairs.engines import in_flight_limit
from tests.pairs.conftest import TINY_SHARDS, copy_dataset

pytest.importorskip("ray")

BIN = Path(sys.executable).parent
STATE_WAIT_S = 300.0  # a bound only: the waits end on states


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _session_pids(sid: int) -> list[int]:
    """Processes of session ``sid`` (what a `ray start --block` started) still alive."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(entry.name))
    return pids


def _stop(node: subprocess.Popen[bytes]) -> None:
    """End one `ray start --block` and everything in its session, by their ids."""
    if node.poll() is None:
        node.send_signal(signal.SIGTERM)  # --block: ends the processes it started
        try:
            node.wait(timeout=STATE_WAIT_S)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
    deadline = time.monotonic() + 30
    while _session_pids(node.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in _session_pids(node.pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


TOKEN = secrets.token_hex(32)  # the cluster's token: every node and driver is given it


def _ray_env() -> dict[str, str]:
    """What every node and driver of the test cluster runs with: none of this shell's Ray
    settings, the cluster's token (Ray's token authentication is on by default)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    env["RAY_AUTH_TOKEN"] = TOKEN
    return env


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A head and one worker node (1 CPU each) on this machine; yields the head's address."""
    port = _free_port()
    address = f"127.0.0.1:{port}"
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # short: Ray's sockets live under it
    common = ["--num-cpus", "1", "--node-ip-address", "127.0.0.1", "--disable-usage-stats",
              "--block"]  # fmt: skip
    head_cmd = [str(BIN / "ray"), "start", "--head", "--port", str(port),
                "--include-dashboard", "false", "--temp-dir", temp, *common]  # fmt: skip
    nodes: list[subprocess.Popen[bytes]] = []
    try:
        nodes.append(_start_node(head_cmd))
        _wait_for_nodes(address, 1, nodes)
        worker_cmd = [str(BIN / "ray"), "start", "--address", address, *common]
        nodes.append(_start_node(worker_cmd))
        _wait_for_nodes(address, 2, nodes)
        yield address
    finally:
        for node in reversed(nodes):
            _stop(node)
        leftovers = [pid for node in nodes for pid in _session_pids(node.pid)]
        shutil.rmtree(temp, ignore_errors=True)
        assert not leftovers, f"Ray processes left behind: {leftovers}"


def _start_node(command: list[str]) -> subprocess.Popen[bytes]:
    """One `ray start --block` in a session of its own (what `_stop` ends)."""
    return subprocess.Popen(
        command,
        env=_ray_env(),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _wait_for_nodes(address: str, count: int, nodes: list[subprocess.Popen[bytes]]) -> None:
    """Until the cluster at ``address`` has ``count`` alive nodes (asked in a child process)."""
    probe = (
        "import ray, sys; ray.init(address=sys.argv[1], log_to_driver=False); "
        "print(sum(1 for n in ray.nodes() if n['Alive']))"
    )
    deadline = time.monotonic() + STATE_WAIT_S
    while time.monotonic() < deadline:
        for node in nodes:
            assert node.poll() is None, f"ray start exited with {node.returncode}"
        done = subprocess.run(
            [sys.executable, "-c", probe, address], env=_ray_env(), capture_output=True,
            text=True, timeout=STATE_WAIT_S, check=False,
        )  # fmt: skip
        if done.returncode == 0 and int(done.stdout.split()[-1]) >= count:
            return
    raise AssertionError(f"the Ray cluster at {address} never had {count} nodes")


def _build(dataset: Path, address: str) -> subprocess.CompletedProcess[str]:
    env = {**_ray_env(), "RAY_ADDRESS": address}
    return subprocess.run(
        [str(BIN / "drivelog"), "pairs", "build", str(dataset), "--engine", "ray", "--quiet",
         "--frame-shard-bytes", str(TINY_SHARDS)],
        env=env, capture_output=True, text=True, timeout=STATE_WAIT_S, check=False,
    )  # fmt: skip


def _shards(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for folder in ("frames", "pairs")
        for p in sorted((root / folder).rglob("*"))
        if p.is_file() and p.name != "timings.json"
    }


@pytest.mark.slow
def test_a_two_node_cluster_writes_the_process_pools_shards(
    cluster: str, small_dataset: Path, tmp_path: Path
) -> None:
    local = copy_dataset(small_dataset, tmp_path / "local")
    from drivelog.pairs import PairsConfig

    build_pairs(local, PairsConfig(frame_shard_bytes=TINY_SHARDS), jobs=2)
    remote = copy_dataset(small_dataset, tmp_path / "ray")
    done = _build(remote, cluster)
    assert done.returncode in {0, 3}, done.stdout + done.stderr  # 3: built, with warnings
    shards = _shards(remote)
    assert any(name.startswith("frames/chunk-") for name in shards)
    assert shards == _shards(local)


def _private_mount_command() -> list[str] | None:
    """``unshare`` options for a mount namespace of this user's own, or None where none can
    be made (no CAP_SYS_ADMIN and no user namespaces)."""
    probe = 'd=$(mktemp -d) && mount -t tmpfs tmpfs "$d"; rc=$?; rmdir "$d"; exit $rc'
    for options in (["--mount"], ["--mount", "--map-root-user"]):
        command = ["unshare", *options, "sh", "-c", probe]
        try:
            done = subprocess.run(command, capture_output=True, timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if done.returncode == 0:
            return ["unshare", *options]
    return None


@pytest.mark.slow
def test_a_dataset_the_workers_cannot_see_is_one_line(
    cluster: str, small_dataset: Path, tmp_path: Path
) -> None:
    # the command runs in a mount namespace of its own where a tmpfs holds the dataset: what
    # a dataset on one machine's local disk is to the other nodes of a real cluster
    unshare = _private_mount_command()
    if unshare is None:
        pytest.skip("no private mount namespace (unshare --mount) to hide a folder in")
    private = tmp_path / "private"
    private.mkdir()
    script = (
        'mount -t tmpfs tmpfs "$1" && cp -a "$2" "$1/dataset" && exec "$3" pairs build '
        '"$1/dataset" --engine ray --quiet'
    )
    done = subprocess.run(
        [*unshare, "sh", "-c", script, "sh", str(private), str(small_dataset),
         str(BIN / "drivelog")],
        env={**_ray_env(), "RAY_ADDRESS": cluster}, capture_output=True, text=True,
        timeout=STATE_WAIT_S, check=False,
    )  # fmt: skip
    assert done.returncode != 0
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, done.stderr  # (Ray's own lines say which cluster it joined)
    assert errors[0].startswith(f"error: {private}/dataset: Ray node ")
    assert "cannot see it" in errors[0]
    assert "Traceback" not in done.stderr
    assert not any(private.iterdir())  # nothing of it reached this side


def test_in_flight_tasks_are_bounded_by_the_cluster() -> None:
    assert in_flight_limit(1) == 2
    assert in_flight_limit(16) == 32
    assert in_flight_limit(0.5) == 2
