"""The documentation site: the generated API reference lists every public name; hand-written pages name only
names that exist; the README's build command is the one CI runs. (The build itself, with the gallery
executed and warnings as errors, runs in .ci/run.)"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
import sys
from pathlib import Path

import pytest

import seqpred_verify

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
apiref = importlib.import_module("apiref")


def _public_places() -> set[str]:
    """Every ``module.name`` of a public module's ``__all__``, found without the extension's code."""
    places = {f"seqpred_verify.{n}" for n in seqpred_verify.__all__}
    for info in pkgutil.walk_packages(seqpred_verify.__path__, "seqpred_verify."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", ()):
            if not inspect.ismodule(getattr(module, name)):
                places.add(f"{info.name}.{name}")
    return places


def test_the_reference_plans_every_public_name() -> None:
    plan = apiref.plan()
    assert _public_places() <= set(plan), sorted(_public_places() - set(plan))
    for place, entry in plan.items():
        module, _, name = place.rpartition(".")
        assert getattr(importlib.import_module(module), name) is getattr(importlib.import_module(entry.module), name)


def test_every_name_is_documented_once_on_the_written_pages(tmp_path: Path) -> None:
    apiref.write_pages(tmp_path)
    text = "\n".join(p.read_text() for p in tmp_path.glob("*.rst"))
    directives = re.findall(r"^\.\. auto(?:class|exception|function|data):: (\S+)$", text, flags=re.M)
    assert len(directives) == len(set(directives)), "a name documented twice"
    assert {e.target for e in apiref.plan().values()} == set(directives)
    assert "seqpred_verify.ClosedLoopResult" not in directives  # a re-export links to its definition
    assert "seqpred_verify.control.result.ClosedLoopResult" in directives


def _resolves(target: str) -> bool:
    """``seqpred_verify.a.b.C.meth`` names an object: import the longest module prefix, then getattr."""
    parts = target.lstrip("~").split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


HAND_WRITTEN = sorted([*DOCS.glob("*.rst"), *DOCS.glob("tutorial/*.py"), *DOCS.glob("examples/*.py")])


def _imports(page: Path) -> list[str]:
    """``module.name`` of every ``from seqpred_verify... import name`` (the code of a script, a page's blocks)."""
    text = page.read_text()
    if page.suffix == ".py":
        nodes = [n for n in ast.walk(ast.parse(text)) if isinstance(n, ast.ImportFrom)]
        return [f"{n.module}.{a.name}" for n in nodes if (n.module or "").startswith("seqpred_verify") for a in n.names]
    lines = re.findall(r"^\s*from (seqpred_verify[\w.]*) import ([\w, ]+)$", text, flags=re.M)
    return [f"{module}.{n.strip()}" for module, names in lines for n in names.split(",") if n.strip()]


@pytest.mark.parametrize("page", HAND_WRITTEN, ids=lambda p: str(p.relative_to(DOCS)))
def test_hand_written_pages_name_existing_objects(page: Path) -> None:
    """Every ``:func:`seqpred_verify...``` role and every ``from seqpred_verify... import`` in a page exists."""
    roles = re.findall(
        r":(?:py:)?(?:func|class|meth|mod|obj|data|exc|attr):`~?(seqpred_verify[\w.]*)`", page.read_text()
    )
    missing = [t for t in roles + _imports(page) if not _resolves(t)]
    assert not missing, f"{page.name} names objects that do not exist: {missing}"


def test_readme_and_ci_build_the_site_the_same_way() -> None:
    command = ".venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html"
    assert command in (ROOT / "README.md").read_text()
    assert command in (ROOT / ".ci" / "run").read_text()
    assert '".[docs]"' in (ROOT / ".ci" / "run").read_text()
