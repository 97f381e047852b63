"""The distribution: the CLI works under its installed name (`drivelog_cli`, never `cli`), every
imported package is declared, and ingest, label and pairs run without torch."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


def _python(script: str, *, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script)],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=False,
    )


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name.partition(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.partition(".")[0])
    return found


def test_the_cli_imports_itself_relatively() -> None:
    """Installed as drivelog_cli, an absolute ``import cli...`` would fail (or find another)."""
    absolute = [
        str(p.relative_to(REPO)) for p in (REPO / "cli").rglob("*.py") if "cli" in _imports(p)
    ]
    assert absolute == []
    assert PYPROJECT["project"]["scripts"] == {"drivelog": "drivelog_cli.app:main"}


def test_the_cli_runs_under_its_installed_name(tmp_path: Path) -> None:
    (tmp_path / "drivelog_cli").symlink_to(REPO / "cli")
    done = _python(
        f"""
        import sys
        sys.modules["cli"] = None  # no package named cli may be needed
        sys.path[:0] = [{str(tmp_path)!r}, {str(REPO)!r}]
        from drivelog_cli.app import main
        sys.argv = ["drivelog", "--help"]
        main()
        """,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "export" in done.stdout
    assert "label" in done.stdout


def _declared() -> set[str]:
    names = list(PYPROJECT["project"]["dependencies"])
    for extra in PYPROJECT["project"]["optional-dependencies"].values():
        names += extra
    return {re.split(r"[<>=\[;! ]", n, maxsplit=1)[0].lower().replace("_", "-") for n in names}


def test_every_imported_package_is_declared() -> None:
    distributions = importlib.metadata.packages_distributions()
    imported: set[str] = set()
    for folder in ("drivelog", "cli"):
        for path in (REPO / folder).rglob("*.py"):
            imported |= _imports(path)
    third_party = imported - set(sys.stdlib_module_names) - {"drivelog", "cli", "__future__"}
    missing = {}
    for name in sorted(third_party):
        dists = {d.lower().replace("_", "-") for d in distributions.get(name, [name])}
        if not dists & _declared():
            missing[name] = sorted(dists)
    assert missing == {}
    dev = {
        re.split(r"[<>=\[; ]", n, maxsplit=1)[0]
        for n in PYPROJECT["project"]["optional-dependencies"]["dev"]
    }
    for extra, names in PYPROJECT["project"]["optional-dependencies"].items():
        if extra != "dev":  # `make test` installs .[dev]: it must hold every extra
            core = {
                re.split(r"[<>=\[; ]", n, maxsplit=1)[0]
                for n in PYPROJECT["project"]["dependencies"]
            }
            assert {re.split(r"[<>=\[; ]", n, maxsplit=1)[0] for n in names} <= dev | core, extra
    assert "torch>=2.4" in PYPROJECT["project"]["optional-dependencies"]["train"]
    assert not any(n.startswith("torch") for n in PYPROJECT["project"]["dependencies"])


def test_ingest_label_and_pairs_run_without_torch(tmp_path: Path) -> None:
    """Neither torch nor matplotlib (the `train` and `plots` extras): ingest, label and pairs
    work; train is one line naming its extra."""
    done = _python(
        f"""
        import sys
        for name in ("torch", "onnx", "onnxruntime", "safetensors", "matplotlib"):
            sys.modules[name] = None  # not installed
        from pathlib import Path
        from typer.testing import CliRunner
        from cli.app import app
        from tests.factories import course_runs
        root = Path({str(tmp_path)!r})
        course_runs(root / "drives", [("straight", 50), ("left", 40), ("straight", 45)])
        runner = CliRunner()
        for args in (
            ["ingest", str(root / "drives"), "-o", str(root / "logs")],
            ["label", str(root / "logs"), "-o", str(root / "dataset"), "--foxglove", "-q"],
            ["pairs", "build", str(root / "dataset"), "--size", "16x24", "-q"],
            ["train", str(root / "dataset"), "-o", str(root / "run")],
        ):
            result = runner.invoke(app, args)
            print(args[0], result.exit_code, result.output.strip().splitlines()[-1:])
        print("torch" in sys.modules and sys.modules["torch"] is not None)
        """,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [line.split()[:2] for line in lines[:3]] == [
        ["ingest", "0"],
        ["label", "0"],
        ["pairs", "0"],
    ]
    assert lines[3].startswith("train 1")  # no traceback: a line naming the extra
    assert "pip install 'drivelog[train]'" in lines[3]
    assert lines[4] == "False"


def test_pictures_need_the_plots_extra(tmp_path: Path) -> None:
    """Without matplotlib `drivelog laps` cuts the laps and says it drew no picture (exit 0);
    `drivelog plot sections` is one line naming the `plots` extra."""
    tub = REPO / "tests" / "fixtures" / "real" / "donkey-room-4passes"
    done = _python(
        f"""
        import sys
        sys.modules["matplotlib"] = None  # not installed
        from pathlib import Path
        from typer.testing import CliRunner
        from cli.app import app
        root = Path({str(tmp_path)!r})
        runner = CliRunner()
        for args in (
            ["ingest", {str(tub)!r}, "-o", str(root / "logs"), "--course", "room", "--run", "s",
             "-q"],
            ["laps", str(root / "logs" / "room" / "s.mcap"), "-o", str(root / "laps"),
             "--start-frame", "0"],
            ["plot", "sections", str(root / "logs" / "room" / "s.mcap"), "-o", str(root / "p.png")],
        ):
            result = runner.invoke(app, args)
            print(args[0], result.exit_code, result.output.strip().splitlines()[-1:])
        print(sorted(p.suffix for p in (root / "laps").iterdir()))
        """,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].split()[:2] == ["ingest", "3"]  # the real tub's warning
    assert lines[1].startswith("laps 0"), lines[1]
    assert "no picture" in lines[1]
    assert "drivelog[plots]" in lines[1]
    assert lines[2].startswith("plot 1"), lines[2]
    assert "pip install 'drivelog[plots]'" in lines[2]
    assert ".png" not in lines[3]
    assert ".json" in lines[3]
    assert not (tmp_path / "p.png").exists()
