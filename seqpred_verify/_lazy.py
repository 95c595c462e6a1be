"""Lazy package attributes (PEP 562): a package's public names import their module on first access.

``import seqpred_verify`` then costs numpy and a few ms instead of loading scipy.optimize, scipy.linalg and the
certificates' solvers (issue #15 item 4); ``from seqpred_verify import X`` and ``seqpred_verify.X`` work as before,
and each package keeps the real imports under ``TYPE_CHECKING`` for mypy and the documentation.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["attach"]


def attach(
    package: str, names: Mapping[str, str], submodules: Iterable[str] = ()
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : mapping of str to str
        Each public name to the module defining it, relative to ``package`` (``".control.design"``).
    submodules : iterable of str
        Subpackages and modules reachable as attributes (``seqpred_verify.control``) before anything imported them.

    Returns
    -------
    (__getattr__, __dir__)
        ``__getattr__`` imports the name's module, caches the value in the package's namespace (a second access
        does not come back here) and returns it; an unknown name raises AttributeError as for any module.
        ``__dir__`` lists what the package holds, the public names and the submodules.
    """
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

    return __getattr__, __dir__
