"""Which plain-numpy user functions numba.njit compiles as written, and which the tracer compiles.

The measurement behind the traced compiled engine (seqpred_verify.integrate.trace): njit of the
user's own function against tracing it into scalar code.

Run:  PYTHONPATH=. python benchmarks/peers/njit_vs_trace.py
"""

from __future__ import annotations

import numba
import numpy as np

from seqpred_verify.control import plain
from seqpred_verify.control.examples import pendulum, scalar_cubic_system
from seqpred_verify.integrate.trace import TraceBlocked, trace

CASES = {
    "scalar-cubic f": (scalar_cubic_system().f, 1, False),
    "plain pendulum f": (plain._pendulum_f, 2, False),
    "chain f": (plain._chain_f, 3, False),
    "chain alpha": (plain._chain_alpha, 3, True),
    "lure_system pendulum f": (pendulum(1.0).f, 2, False),
}


def main() -> None:
    rng = np.random.default_rng(0)
    for name, (f, n, is_alpha) in CASES.items():
        args = (rng.random((5, n)),) if is_alpha else (rng.random((5, n)), rng.random((5, 1, n)), rng.random((5, 1)))
        try:
            numba.njit(f)(*args)
            nj = "compiles"
        except Exception as exc:  # numba's typing errors, or a non-function
            nj = f"fails ({type(exc).__name__})"
        shapes = [(n,)] if is_alpha else [(n,), (1, n), (1,)]
        try:
            trace(f, "g", shapes, 1 if is_alpha else n)
            tr = "traces"
        except TraceBlocked as exc:
            tr = f"blocked ({exc})"
        print(f"{name:<24} njit: {nj:<22} tracer: {tr}")


if __name__ == "__main__":
    main()
