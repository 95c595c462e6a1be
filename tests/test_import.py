"""``import seqpred_verify`` stays light: numba, matplotlib, scipy.stats and cvxpy load only where they are used.

Checked by ``sys.modules`` in a fresh interpreter (not by time). The cvxpy assertion holds once the
certificates modules import cvxpy lazily (the certificates change); numba loads with the first compiled
simulation, matplotlib with the first figure.
"""

from __future__ import annotations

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


@pytest.mark.parametrize("module", ["numba", "llvmlite", "matplotlib", "scipy.stats", "cvxpy"])
def test_import_does_not_load_heavy_modules(module):
    assert _loaded_after("import seqpred_verify", (module,)) == []


def test_numpy_simulation_does_not_load_numba():
    code = (
        "import seqpred_verify as sv\n"
        "ex = sv.get_example('pendulum-s1')\n"
        "sv.simulate(ex.design, ex.x_history, ex.z_history, T=1.0, engine='numpy')\n"
        "assert sv.control.fast.supports(ex.design) == ('lure', '')"
    )
    assert _loaded_after(code, ("numba", "llvmlite")) == []
