"""A real dataset for the review tests: simulated drives (small car, 3 runs) labelled by the CLI,
and a server over a fresh copy of it per test (saving corrections changes the dataset)."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.review.server import ReviewConfig, start_in_thread

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

runner = CliRunner()


def label(drives: Path, dataset: Path) -> None:
    result = runner.invoke(app, ["label", str(drives), "-o", str(dataset), "-q"])
    assert result.exit_code in {0, 3}, result.output


@pytest.fixture(scope="session")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``ROOT/drives`` (3 simulated runs of one course) and ``ROOT/ds`` (their dataset)."""
    root = tmp_path_factory.mktemp("review")
    common = ["--preset", "small-car", "--courses", "1", "--runs", "3", "--seed", "2"]
    result = runner.invoke(app, ["simulate", "-o", str(root / "drives"), *common, "-q", "-j", "1"])
    assert result.exit_code == 0, result.output
    label(root / "drives", root / "ds")
    return root


@pytest.fixture
def workspace(simulated: Path, tmp_path: Path) -> Path:
    """A copy of ``simulated`` this test may change (drive paths are relative: they follow)."""
    shutil.copytree(simulated, tmp_path / "w")
    return tmp_path / "w"


@pytest.fixture
def served(workspace: Path) -> Iterator[str]:
    """The server over ``workspace/ds`` on a free port; yields its base URL."""
    server, url = start_in_thread(workspace / "ds", ReviewConfig(port=0))
    try:
        yield url
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture(scope="session")
def paired(simulated: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of ``simulated`` whose dataset has its pairs built (mirror and near-negatives)."""
    root = tmp_path_factory.mktemp("paired") / "w"
    shutil.copytree(simulated, root)
    result = runner.invoke(app, ["pairs", "build", str(root / "ds"), "-q", "-j", "1"])
    assert result.exit_code in {0, 3}, result.output
    return root


@pytest.fixture
def paired_workspace(paired: Path, tmp_path: Path) -> Path:
    shutil.copytree(paired, tmp_path / "p")
    return tmp_path / "p"


@pytest.fixture
def paired_served(paired_workspace: Path) -> Iterator[str]:
    """The server over ``paired_workspace/ds``; yields its base URL."""
    server, url = start_in_thread(paired_workspace / "ds", ReviewConfig(port=0))
    try:
        yield url
    finally:
        server.shutdown()
        server.server_close()
