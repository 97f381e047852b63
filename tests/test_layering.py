"""The package's layering, read from the source (no import runs): every stage imports only the
shared layers and the stages before it, no module imports another module's private name, and
the library never imports the CLI.

The order is that of the code's needs, which is the data path's except in one place: evaluation
needs a trained model (`drivelog.model`), never the training loop, while training validates by
the one-shot test (`drivelog.train.oneshot_val`) and a study trains and then evaluates
(`drivelog.train.study`); so `evaluate` comes before `train`.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# each entry: the packages (or top-level modules) of drivelog that form one layer, lowest first
LAYERS: tuple[tuple[str, ...], ...] = (
    ("", "errors"),  # drivelog/__init__.py (the version) and the error classes
    ("config_dict", "contracts", "allocator", "progress", "process_pool"),
    ("io", "timings"),
    ("simulate",),
    ("ingest",),
    ("examine",),
    ("label",),
    ("pairs",),
    ("model",),
    ("evaluate",),
    ("train",),
    ("navigate",),
    ("runtime",),
    ("export",),
    ("review",),
    ("pipeline",),
)
RANK = {name: k for k, layer in enumerate(LAYERS) for name in layer}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, absolute module, imported names) of every import statement, nested ones too."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")
                up = up[: len(up) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            found.append((node.lineno, base, [a.name for a in node.names]))
    return found


def _files(*tops: str) -> list[Path]:
    return sorted(p for top in tops for p in (REPO / top).rglob("*.py"))


def _layer_of(module: str) -> str | None:
    """The layer name of a drivelog module (None outside drivelog)."""
    parts = module.split(".")
    if parts[0] != "drivelog":
        return None
    if len(parts) == 1:
        return ""
    return parts[1]


def test_every_part_of_drivelog_has_a_layer() -> None:
    root = REPO / "drivelog"
    parts = {p.name for p in root.iterdir() if (p / "__init__.py").is_file()}
    parts |= {p.stem for p in root.glob("*.py") if p.stem != "__init__"}
    assert sorted(parts - set(RANK)) == [], "give every package and module of drivelog a layer"


def test_no_stage_imports_a_later_one() -> None:
    wrong = []
    for path in _files("drivelog"):
        own = _layer_of(_module_name(path))
        assert own is not None
        for line, module, names in _imports(path):
            targets = [module]
            if module == "drivelog":  # from drivelog import __version__, or a submodule
                targets = [f"drivelog.{n}" if n in RANK else module for n in names]
            for target in targets:
                layer = _layer_of(target)
                if layer is None or layer == own:
                    continue
                if RANK.get(layer, -1) > RANK[own]:
                    wrong.append(f"{path.relative_to(REPO)}:{line}: {own} imports {target}")
    assert wrong == []


def test_the_library_never_imports_the_cli() -> None:
    wrong = [
        f"{path.relative_to(REPO)}:{line}: {module}"
        for path in _files("drivelog")
        for line, module, _ in _imports(path)
        if module.split(".")[0] in {"cli", "drivelog_cli"}
    ]
    assert wrong == []


def test_no_module_imports_another_modules_private_name() -> None:
    """A name with a leading underscore is its module's own: another module (in another package
    or the same one) that needs it gets it made public."""
    wrong = []
    for path in _files("drivelog", "cli"):
        own = _module_name(path)
        for line, module, names in _imports(path):
            for name in names:
                private = name.startswith("_") and not name.startswith("__")
                if private and module != own:
                    wrong.append(f"{path.relative_to(REPO)}:{line}: {name} from {module}")
    assert wrong == []
