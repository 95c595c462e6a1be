"""Sphinx extension: the API reference, generated from the package so that it lists every public name.

A *public module* is a module or package of ``seqpred_verify`` none of whose path components starts with
``_`` (``__main__`` is never imported); its *public names* are its ``__all__``. Each public name is
documented once, at its *canonical* place: the module that defines it (for a class or function, its
``__module__``; for data, the module that assigns it), or, when that module is not public or does not list
it, the deepest public module that lists it. Every other place that lists the name (a package's
re-export, the package root) links to it, and references to those places (``seqpred_verify.History``)
resolve to it (the ``missing-reference`` handler).

At ``builder-inited`` the pages ``api/*.rst`` are written (one page per pipeline layer, plus the root);
at ``env-check-consistency`` every public name must be an object of the Python domain, else the build
warns (an error under ``-W``) naming what is missing. :func:`plan` is importable without Sphinx for the
test suite (tests/test_docs.py).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PACKAGE = "seqpred_verify"
LAYERS = (
    ("foundation", "Errors and verdicts, used by every layer"),
    ("model", "Systems and initial histories"),
    ("integrate", "The DDE integrator"),
    ("control", "Designs, the paper's bounds, closed loops, python-control interop"),
    ("certificates", "Certificates with explicit constants"),
    ("analysis", "Stage errors, envelopes and the proofs' inequalities"),
    ("verify", "Assumption checks, GAS evidence, strategies, the pytest plugin, sweeps, counterexamples"),
    ("report", "Stability reports"),
    ("cli", "The command line"),
)


@dataclass(frozen=True)
class Entry:
    """One public name at its canonical place."""

    name: str
    module: str  # canonical module
    directive: str  # autoclass, autoexception, autofunction, autodata
    aliases: tuple[str, ...]  # other public modules listing it

    @property
    def target(self) -> str:
        return f"{self.module}.{self.name}"


def public_modules() -> list[str]:
    """Every public module and package, the root first."""
    root = importlib.import_module(PACKAGE)
    names = [PACKAGE]
    for info in pkgutil.walk_packages(root.__path__, f"{PACKAGE}."):
        parts = info.name.split(".")[1:]
        if any(p.startswith("_") for p in parts):
            continue
        names.append(info.name)
    return names


def public_names() -> dict[str, tuple[str, ...]]:
    """``{module: __all__}`` of every public module that has an ``__all__``."""
    out = {}
    for mod in public_modules():
        module = importlib.import_module(mod)
        if hasattr(module, "__all__"):
            out[mod] = tuple(module.__all__)
    return out


def _assigned(module: str) -> set[str]:
    """Names assigned at the top level of a module's source (where data is defined)."""
    path = inspect.getsourcefile(importlib.import_module(module))
    if path is None:
        return set()
    tree = ast.parse(Path(path).read_text())
    found: set[str] = set()
    for node in tree.body:
        targets = (
            node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        )
        for t in targets:
            for sub in ast.walk(t):
                if isinstance(sub, ast.Name):
                    found.add(sub.id)
    return found


def _directive(obj: Any) -> str:
    if inspect.isclass(obj):
        return "autoexception" if issubclass(obj, BaseException) else "autoclass"
    if inspect.isfunction(obj) or inspect.isbuiltin(obj):
        return "autofunction"
    return "autodata"


def plan() -> dict[str, Entry]:
    """``{f"{module}.{name}": Entry}`` for every listed place of every public name (module docstring)."""
    listed = public_names()
    by_object: dict[tuple[str, int], list[str]] = {}
    objects: dict[tuple[str, int], Any] = {}
    for mod, names in listed.items():
        module = importlib.import_module(mod)
        for name in names:
            obj = getattr(module, name)
            if inspect.ismodule(obj):
                continue
            key = (name, id(obj))
            by_object.setdefault(key, []).append(mod)
            objects[key] = obj
    out: dict[str, Entry] = {}
    for (name, _), mods in by_object.items():
        obj = objects[(name, _)]
        defined = getattr(obj, "__module__", None) if _directive(obj) != "autodata" else None
        if defined not in mods:
            data_home = [m for m in mods if name in _assigned(m)]
            defined = (data_home or sorted(mods, key=lambda m: (-m.count("."), m)))[0]
        entry = Entry(name, defined, _directive(obj), tuple(m for m in mods if m != defined))
        for m in mods:
            out[f"{m}.{name}"] = entry
    return out


def _layer(module: str) -> str:
    """``root`` for the package, ``foundation`` for its top-level modules, else the pipeline folder."""
    parts = module.split(".")
    if len(parts) == 1:
        return "root"
    top = importlib.import_module(".".join(parts[:2]))
    return parts[1] if hasattr(top, "__path__") else "foundation"


def _summary(entry: Entry) -> str:
    """The first line of a class's or function's docstring (data: empty)."""
    if entry.directive == "autodata":
        return ""
    doc = inspect.getdoc(getattr(importlib.import_module(entry.module), entry.name)) or ""
    return doc.strip().split("\n")[0]


def _underline(text: str, char: str) -> str:
    return f"{text}\n{char * len(text)}\n"


def _inherits_package_methods(obj: Any) -> bool:
    """A class with methods from a package base (the results' save/load): document them on the class."""
    return inspect.isclass(obj) and any(
        b.__module__.startswith(PACKAGE) and b is not obj and not issubclass(b, BaseException) for b in obj.__mro__
    )


def _directives(entries: list[Entry], order: dict[str, int]) -> list[str]:
    """The autodoc directives of the names documented on one module's section."""
    out = []
    for e in sorted(entries, key=lambda e: order.get(e.name, 0)):
        obj = getattr(importlib.import_module(e.module), e.name)
        options = ""
        if e.directive == "autoclass":
            options = "   :members:\n"
            if _inherits_package_methods(obj):
                options += "   :inherited-members:\n"
        elif e.directive == "autodata" and (len(repr(obj)) > 70 or " at 0x" in repr(obj)):
            options = "   :no-value:\n"
        out.append(f".. {e.directive}:: {e.target}\n{options}")
    return out


def _root_page(entries: dict[str, Entry], canonical: dict[str, Entry], names: tuple[str, ...]) -> str:
    """The package root: its docstring, a table of the root names, and the names documented here."""
    lines = [
        _underline(PACKAGE, "="),
        f".. automodule:: {PACKAGE}\n   :no-members:\n",
        "Names importable from the package root (``from seqpred_verify import ...``), each documented where it is",
        "defined:\n",
        ".. list-table::",
        "   :header-rows: 1",
        "   :widths: 25 50 25\n",
        "   * - name\n     - what\n     - defined in",
    ]
    for name in sorted(names, key=str.lower):
        e = entries.get(f"{PACKAGE}.{name}")
        if e is not None:
            lines.append(f"   * - :py:obj:`~{e.target}`\n     - {_summary(e)}\n     - ``{e.module}``")
    lines.append(f"\nVersion: ``{importlib.import_module(PACKAGE).__version__}``.\n")
    lines += _directives([e for e in canonical.values() if e.module == PACKAGE], {})
    return "\n".join(lines)


def _layer_page(layer: str, title: str, entries: dict[str, Entry], canonical: dict[str, Entry]) -> str:
    """One pipeline layer: per module its docstring, the names it defines, links to those it re-exports."""
    listed = public_names()
    heading = f"{PACKAGE}.{layer}: {title}" if layer != "foundation" else f"Foundation: {title}"
    text = [_underline(heading, "="), ""]
    for mod in (m for m in public_modules() if _layer(m) == layer):
        text += ["", _underline(mod, "-"), f".. automodule:: {mod}\n   :no-members:\n"]
        here = [e for e in canonical.values() if e.module == mod]
        text += _directives(here, {n: i for i, n in enumerate(listed.get(mod, ()))})
        elsewhere = [entries[f"{mod}.{n}"] for n in listed.get(mod, ()) if f"{mod}.{n}" in entries]
        links = ", ".join(f":py:obj:`~{e.target}`" for e in elsewhere if e.module != mod)
        if links:
            text.append(f"Also importable from ``{mod}``: {links}.\n")
    return "\n".join(text)


def write_pages(folder: Path) -> list[str]:
    """Write ``folder/index.rst`` and one page per layer; returns the page names."""
    entries = plan()
    canonical = {e.target: e for e in entries.values()}
    pages = {"root": _root_page(entries, canonical, public_names()[PACKAGE])}
    pages.update({layer: _layer_page(layer, title, entries, canonical) for layer, title in LAYERS})
    index = "\n".join(
        [
            _underline("API reference", "="),
            "Generated from the package when the site builds: every name in the ``__all__`` of every public module",
            "(the build fails when one is missing).\n",
            ".. toctree::\n   :maxdepth: 2\n",
            *(f"   {name}" for name in pages),
            "",
        ]
    )
    folder.mkdir(parents=True, exist_ok=True)
    for name, body in {"index": index, **pages}.items():
        path = folder / f"{name}.rst"
        if not path.exists() or path.read_text() != body:  # unchanged pages keep their mtime: no rebuild
            path.write_text(body)
    return list(pages)


def setup(app: Any) -> dict[str, Any]:
    from sphinx.util import logging

    logger = logging.getLogger(__name__)
    aliases: dict[str, str] = {}

    def generate(app: Any) -> None:
        write_pages(Path(app.srcdir) / "api")
        aliases.update({place: e.target for place, e in plan().items()})

    def check(app: Any, env: Any) -> None:
        documented = set(env.get_domain("py").objects)
        missing = sorted({e.target for e in plan().values()} - documented)
        if missing:
            logger.warning("apiref: public names missing from the API reference: %s", ", ".join(missing))

    def resolve(app: Any, env: Any, node: Any, contnode: Any) -> Any:
        if node.get("refdomain") != "py":
            return None
        target = aliases.get(node.get("reftarget", ""))
        if target is None:
            return None
        domain = env.get_domain("py")
        builder = app.builder
        for role in ("obj", "class", "func", "data", "exc"):
            found = domain.resolve_xref(env, node["refdoc"], builder, role, target, node, contnode)
            if found is not None:
                return found
        return None

    def no_type_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
        """Data without a doc comment would show its type's docstring (an ndarray's, a dict's): drop it."""
        if what != "data":
            return
        from sphinx.pycode import ModuleAnalyzer

        module, _, attr = name.rpartition(".")
        try:
            documented = ("", attr) in ModuleAnalyzer.for_module(module).find_attr_docs()
        except Exception:  # no source to analyse: keep what autodoc found
            return
        if not documented:
            lines.clear()

    app.connect("builder-inited", generate)
    app.connect("autodoc-process-docstring", no_type_docstring, priority=100)  # before numpydoc rewrites it
    app.connect("env-check-consistency", check)
    app.connect("missing-reference", resolve)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
