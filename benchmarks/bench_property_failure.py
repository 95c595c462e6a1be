"""How long a failing GAS property of a user design takes to report, with its shrunk counterexample.

The property (:data:`PROPERTY`) is what a user would write: pendulum-s2's plant and controller with m = 1 predictor
instead of 8 (d = 4), asserted GAS from random plant and predictor histories with
:func:`seqpred_verify.verify.gas.assert_gas`. It fails. Pytest runs it in a fresh process under the plugin's fast
profile (5 examples, shrinking bounded to 15 s and 100 shrinks: seqpred_verify.verify.pytest_plugin), from start to
the printed report; before the bound, Hypothesis shrank such a failure for up to its 300 s default (5 min 26 s in
issue #17).

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_property_failure.py [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROPERTY = """
from hypothesis import given

from seqpred_verify import load_example, state_feedback
from seqpred_verify.verify.gas import assert_gas
from seqpred_verify.verify.strategies import design_window, histories, predictor_histories

BASE = load_example("pendulum-s2").design
DESIGN = state_feedback(BASE.system, BASE.controller, d=BASE.d, L_f=BASE.L_f, gain=BASE.gain, m=1)


@given(x=histories(n=2, r=design_window(DESIGN), batch=1, min_amplitude=0.1), z=predictor_histories(DESIGN, batch=1))
def test_user_design_is_gas(x, z):
    assert_gas(DESIGN, x, z, T=20.0, h_max=0.02)
"""
"""The user's property test (a module of its own)."""

CONFTEST = """
import importlib.metadata

_registered = any(
    ep.value == "seqpred_verify.verify.pytest_plugin" for ep in importlib.metadata.entry_points(group="pytest11")
)
pytest_plugins = [] if _registered else ["seqpred_verify.verify.pytest_plugin"]
"""
"""Loads the plugin when its entry point is not installed (as the repository's tests/conftest.py does)."""


def run_property(folder: str) -> tuple[float, int, str]:
    """Write :data:`PROPERTY` into ``folder`` and run pytest on it: ``(seconds, exit code, output)``."""
    for name, text in (("test_user_property.py", PROPERTY), ("conftest.py", CONFTEST)):
        with open(os.path.join(folder, name), "w", encoding="utf-8") as fh:
            fh.write(text)
    env = dict(os.environ, PYTHONPATH=ROOT, OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=1800)
    return time.perf_counter() - start, proc.returncode, proc.stdout + proc.stderr


def main(argv: Sequence[str] | None = None) -> None:
    """Print the time to the failure report of each run and the shrunk counterexample of the last."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="runs (default 1)")
    args = ap.parse_args(argv)
    times = []
    out = ""
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as folder:
            seconds, code, out = run_property(folder)
        if code != 1:
            raise SystemExit(f"the property did not fail as expected (exit {code}):\n{out[-2000:]}")
        times.append(seconds)
    example = re.search(r"(Falsifying example|Failing test case): .*?\n\s*\)", out, re.S)
    print(f"failing user property (pendulum-s2 with m = 1) reported in {', '.join(f'{t:.1f}' for t in times)} s")
    print(example.group(0) if example else out[-2000:])


if __name__ == "__main__":
    main()
