"""Lazy package attributes (PEP 562): a package's public names import their module on first access.

``import seqpred_verify`` then costs numpy and a few ms instead of loading scipy.optimize, scipy.linalg and the
certificates' solvers (issue #15 item 4); ``from seqpred_verify import X`` and ``seqpred_verify.X`` work as before.
Each package lists its public names once, as the real imports of an ``if TYPE_CHECKING:`` block (what mypy and the
documentation read); :func:`attach` reads that block from the package's source and serves the names from it.
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["attach"]


def _typed_imports(path: str) -> dict[str, str]:
    """``name -> relative module`` of the ``from .x import name`` statements under ``if TYPE_CHECKING:`` in ``path``."""
    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read(), path)
    names: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                if not (isinstance(stmt, ast.ImportFrom) and stmt.level >= 1):
                    raise ImportError(f"{path}: only relative 'from .x import name' belongs under TYPE_CHECKING")
                names.update({a.name: "." * stmt.level + (stmt.module or "") for a in stmt.names})
    return names


def attach(
    package: str, path: str, submodules: Iterable[str] = (), extra: Iterable[str] = ()
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """The module-level ``__getattr__``, ``__dir__`` and ``__all__`` of ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    path : str
        The package's ``__file__``: its ``if TYPE_CHECKING:`` block of relative imports names each public name's
        module.
    submodules : iterable of str
        Subpackages and modules reachable as attributes (``seqpred_verify.control``) before anything imported them.
    extra : iterable of str
        Public names the package defines itself (listed in ``__all__`` too).

    Returns
    -------
    (__getattr__, __dir__, __all__)
        ``__getattr__`` imports the name's module, caches the value in the package's namespace (a second access
        does not come back here) and returns it; an unknown name raises AttributeError as for any module.
        ``__dir__`` lists what the package holds, the public names and the submodules; ``__all__`` the public
        names, sorted.
    """
    names = _typed_imports(path)
    subs = frozenset(submodules)

    def __getattr__(name: str) -> Any:
        if name in names:
            value = getattr(importlib.import_module(names[name], package), name)
        elif name in subs:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        vars(sys.modules[package])[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names) | subs)

    return __getattr__, __dir__, sorted({*names, *extra})
