"""Integrator throughput: state-steps per second, numpy path vs compiled fast path.

The loop is the pendulum state-feedback closed loop of Section VI (Figs. 1-2: d = 2, delta = 1,
gain 1.3) with m = 4, 20, 100 predictors (N = 2 (m + 1) states), h = 0.01, for batches of
B = 1, 100, 1000 random constant histories. Throughput = B N steps / wall time of the whole
``simulate`` / ``simulate_fast`` call (history evaluation and packaging included). Each cell runs
for about ``--seconds`` (the horizon is set from a short pilot run), best of ``--repeat``.

Run:  OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_integrator.py [--quick]
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable, Sequence

import numpy as np

from seqpred_verify import ConstantHistory, linear_controller, simulate, state_feedback
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum
from seqpred_verify.control.simulate import simulate_fast

H = 0.01


def best_time(fn: Callable[[], object], repeat: int, min_total: float = 0.0) -> float:
    """Smallest wall time of ``repeat`` calls (more calls, up to 20, until ``min_total`` seconds are spent)."""
    times: list[float] = []
    while len(times) < repeat or (sum(times) < min_total and len(times) < 20):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def batch_histories(B: int, seed: int = 0) -> ConstantHistory:
    """B constant plant histories around the paper's x(s) = (1, 0)."""
    rng = np.random.default_rng(seed)
    return ConstantHistory(np.array([1.0, 0.0]) + 0.2 * rng.standard_normal((B, 2)))


def design_for(m: int):
    """The S1 loop (d = 2, delta = 1, gain 1.3) with m predictors."""
    return state_feedback(pendulum(1.0), linear_controller(PENDULUM_ALPHA), d=2.0, L_f=1.0, gain=1.3, m=m)


def throughput(path: str, m: int, B: int, seconds: float, repeat: int) -> tuple[float, int]:
    """State-steps per second of ``path`` ("numpy" or "fast") and the number of steps timed."""
    sim = functools.partial(simulate, engine="numpy") if path == "numpy" else simulate_fast  # "auto" would compile
    design, xh = design_for(m), batch_histories(B)
    N = 2 * (m + 1)
    pilot = 20
    dt = best_time(lambda: sim(design, xh, [0.2, 0.1], T=pilot * H, h=H), 1)
    steps = int(np.clip(seconds / dt * pilot, 20, 3000))
    wall = best_time(lambda: sim(design, xh, [0.2, 0.1], T=steps * H, h=H), repeat)
    return B * N * steps / wall, steps


def run(quick: bool = False) -> str:
    """Measure the table; return it as markdown."""
    seconds, repeat = (0.3, 1) if quick else (1.0, 2)
    simulate_fast(design_for(4), [1.0, 0.0], [0.2, 0.1], T=0.1)  # compile / load the kernel
    rows = []
    for m in (4, 20, 100):
        for B in (1, 100, 1000):
            tn, sn = throughput("numpy", m, B, seconds, repeat)
            tf, sf = throughput("fast", m, B, seconds, repeat)
            rows.append((m, 2 * (m + 1), B, f"{tn:.3g}", sn, f"{tf:.3g}", sf, f"{tf / tn:.1f}"))
            print(f"  m={m:3d} B={B:4d}: numpy {tn:.3g}/s, fast {tf:.3g}/s", flush=True)
    return (
        "State-steps per second (B N steps / wall time), h = 0.01, pendulum S1 loop with m predictors.\n\n"
        + markdown_table(
            [
                "m",
                "N",
                "B",
                "numpy [state-steps/s]",
                "numpy steps",
                "fast [state-steps/s]",
                "fast steps",
                "fast / numpy",
            ],
            rows,
        )
    )


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter cells, one repetition")
    print(run(ap.parse_args(argv).quick))


if __name__ == "__main__":
    main()
