"""The package layout: the pipeline as folders, imports only downward, no circles, every package installed."""

from __future__ import annotations

import ast
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "seqpred_verify"

#: The pipeline, bottom to top. A module may import its own layer and the layers listed before it.
LAYERS = ("foundation", "model", "integrate", "control", "certificates", "analysis", "verify", "report", "cli")
#: Top-level modules: the foundation every layer may use.
FOUNDATION = {"errors", "verdict", "_validate", "_progress", "_version", "_dataset", "_atomic", "_lazy"}


def _layer(module: str) -> str:
    """``seqpred_verify.control.design`` -> ``control``; top-level modules -> ``foundation`` (or the root)."""
    parts = module.split(".")
    if len(parts) == 1:
        return "root"
    if len(parts) == 2 and parts[1] in FOUNDATION:
        return "foundation"
    return parts[1]


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(module: str, path: Path) -> set[str]:
    """Every package module ``module`` imports, at module level or inside functions."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("seqpred_verify"):
                found.add(target)
                found.update(f"{target}.{a.name}" for a in node.names)  # "from . import fast" imports a module
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("seqpred_verify"))
    return found


MODULES = _modules()
GRAPH = {m: {t for t in _imports(m, p) if t in MODULES and t != m} for m, p in MODULES.items()}


def test_every_package_folder_is_installed() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    folders = {m for m, p in MODULES.items() if p.name == "__init__.py"}
    assert folders <= listed, f"add to [tool.setuptools] packages: {sorted(folders - listed)}"
    assert "proofs" not in listed  # installed as seqpred_verify._proofs, not as a bare top-level name


def test_top_level_is_the_foundation_and_the_pipeline_folders() -> None:
    top = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert top == FOUNDATION
    assert folders == set(LAYERS[1:])


def test_imports_point_down_the_pipeline() -> None:
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = []
    for module, targets in GRAPH.items():
        here = _layer(module)
        if here == "root":
            continue  # the package root re-exports the public names of every layer
        for target in targets:
            there = _layer(target)
            if there == "root" or rank[there] > rank[here]:
                upward.append(f"{module} -> {target}")
    assert not upward, "imports against the pipeline order:\n" + "\n".join(sorted(upward))


def test_no_import_circles() -> None:
    """Tarjan's strongly connected components of the module graph (package __init__ re-exports excluded)."""
    graph = {m: {t for t in ts if MODULES[t].name != "__init__.py"} for m, ts in GRAPH.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import circles: {cycles}"


@pytest.mark.parametrize("module", ["seqpred_verify.verify.checks", "seqpred_verify.report.build"])
def test_the_graph_sees_function_level_imports(module: str) -> None:
    """The checks above are not vacuous: the graph has edges, including imports written inside functions."""
    assert GRAPH[module]
    assert any(_layer(t) != "foundation" for t in GRAPH[module])
