"""``import seqpred_verify`` stays light: scipy, the solvers, numba and matplotlib load only where they are used.

Checked by ``sys.modules`` in a fresh interpreter (not by time; the import times are in the commit messages). The
packages' public names are lazy (PEP 562, :mod:`seqpred_verify._lazy`): the tests below hold every name of each
lazy package's ``__all__`` against the real imports of its ``TYPE_CHECKING`` block (what mypy and the documentation
see), read from the source with :mod:`ast`.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _loaded_after(code: str, modules: tuple[str, ...]) -> list[str]:
    probe = f"import sys\n{code}\nprint(' '.join(m for m in {modules!r} if m in sys.modules))"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


HEAVY = (
    "numba",
    "llvmlite",
    "matplotlib",
    "scipy",
    "scipy.optimize",
    "scipy.linalg",
    "scipy.stats",
    "cvxpy",
    "clarabel",
)
LAZY_PACKAGES = ("seqpred_verify", "seqpred_verify.certificates", "seqpred_verify.report", "seqpred_verify.analysis")


def test_import_does_not_load_heavy_modules():
    assert _loaded_after("import seqpred_verify", HEAVY) == []


def test_cli_help_does_not_load_scipy_or_solvers():
    code = "import seqpred_verify.cli.main"
    assert _loaded_after(code, HEAVY) == []


def test_star_import_resolves_every_name_without_importing_cvxpy():
    code = (
        "import seqpred_verify\n"
        "from seqpred_verify import *\n"
        "missing = [n for n in seqpred_verify.__all__ if n not in globals()]\n"
        "assert not missing, missing"
    )
    assert _loaded_after(code, ("cvxpy", "matplotlib", "numba")) == []


def _type_checking_imports(package: str) -> dict[str, str]:
    """``name -> absolute module`` of the ``from .x import name`` statements under ``if TYPE_CHECKING:``."""
    module = importlib.import_module(package)
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    found = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                assert isinstance(stmt, ast.ImportFrom) and stmt.level == 1, ast.dump(stmt)
                source = importlib.util.resolve_name("." + (stmt.module or ""), package)
                found.update((alias.name, source) for alias in stmt.names)
    return found


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_lazy_names_are_the_submodules_objects(package):
    module = importlib.import_module(package)
    real = _type_checking_imports(package)
    assert len(real) >= 10
    assert set(module.__all__) - {"__version__"} == set(real)
    for name, source in real.items():
        assert getattr(module, name) is getattr(importlib.import_module(source), name), name
    assert set(module.__all__) <= set(dir(module))


def test_submodules_are_attributes_and_unknown_names_raise():
    code = (
        "import seqpred_verify as sv\n"
        "assert sv.certificates.__name__ == 'seqpred_verify.certificates'\n"
        "assert 'control' in dir(sv) and 'simulate' in dir(sv)\n"
        "try:\n"
        "    sv.no_such_name\n"
        "except AttributeError as exc:\n"
        "    assert 'no_such_name' in str(exc)\n"
        "else:\n"
        "    raise AssertionError('no AttributeError')\n"
        "from seqpred_verify.certificates import lipschitz_sdp"
    )
    assert _loaded_after(code, ("matplotlib", "numba")) == []


def test_numpy_simulation_does_not_load_numba():
    code = (
        "import seqpred_verify as sv\n"
        "ex = sv.get_example('pendulum-s1')\n"
        "sv.simulate(ex.design, ex.x_history, ex.z_history, T=1.0, engine='numpy')\n"
        "assert sv.control.fast.supports(ex.design) == ('lure', '')"
    )
    assert _loaded_after(code, ("numba", "llvmlite")) == []
