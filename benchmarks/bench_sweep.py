"""Sweep throughput: grid points and trajectories per second of ``seqpred_verify.verify.sweep.run_sweep``.

A small pendulum-s1 grid (d = 1, 2, 3; m = 2, 4, ..., 12; gain 1.3, delta = 1; N random histories per point,
T = 10 (d + delta), h = 0.01, the compiled engine) is swept from an empty results file: in this process
(``executor="serial"``), and on a process pool with 1 and 2 workers. Each time is the whole
``run_sweep`` call (pool start-up, simulation, judging, one fsynced record per point), best of ``--repeat``;
beside it the sum of the points' own wall times, which grows when the workers compete for a core (the
machine has 2 cores shared with other jobs: with one of them busy, 2 workers cannot beat 1).
The numba kernel is compiled (or loaded from its cache) before timing; forked workers inherit it.

Run:  OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_sweep.py [--quick]
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Sequence

from _env import command_line, heading
from bench_integrator import markdown_table

from seqpred_verify.verify.sweep import SweepSpec, evaluate_point, run_sweep


def spec(quick: bool, n_histories: int) -> SweepSpec:
    """The benchmark grid (``quick``: d = 1, 2 and m = 2, 4, 6, 8)."""
    ms = (2, 4, 6, 8) if quick else (2, 4, 6, 8, 10, 12)
    return SweepSpec(
        "pendulum-s1", m=ms, d=(1.0, 2.0) if quick else (1.0, 2.0, 3.0), n_histories=n_histories, engine="fast"
    )


def timed(s: SweepSpec, executor: str, workers: int, repeat: int) -> tuple[float, float]:
    """Best wall time of a full sweep from an empty results file, and the sum of its points' own wall times
    (equal to the serial sum when the workers do not compete for a core)."""
    best = (float("inf"), float("nan"))
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = run_sweep(
                s,
                os.path.join(tmp, "sweep.jsonl"),
                executor=executor,  # type: ignore[arg-type]
                workers=workers,
                progress=False,
            )
            best = min(best, (time.perf_counter() - t0, sum(r.seconds for r in result.records)))
        assert result.complete and result.computed == len(s.points())
    return best


def run(quick: bool, n_histories: int, repeat: int) -> str:
    """The markdown section."""
    s = spec(quick, n_histories)
    evaluate_point(s, s.points()[0])  # compile or load the kernel before timing
    points = len(s.points())
    rows = []
    for executor, workers in (("serial", 1), ("process", 1), ("process", 2)):
        sec, point_sec = timed(s, executor, workers, repeat)
        rows.append(
            (
                executor,
                workers,
                points,
                points * n_histories,
                f"{sec:.2f}",
                f"{point_sec:.2f}",
                f"{points / sec:.1f}",
                f"{points * n_histories / sec:.0f}",
            )
        )
    serial, two = float(rows[0][4]), float(rows[2][4])
    table = markdown_table(
        [
            "executor",
            "workers",
            "points",
            "trajectories",
            "seconds",
            "sum of point seconds",
            "points/s",
            "trajectories/s",
        ],
        rows,
    )
    return (
        heading("Sweep throughput", "bench_sweep.py", quick)
        + f"- grid: pendulum-s1, d in {s.d}, m in {s.m}, N = {n_histories} histories per point, "
        f"T = 10 (d + delta), h = 0.01, engine fast; best of {repeat}\n\n{table}\n\n"
        f"2 workers against serial: {serial / two:.2f}x (load average at the end {os.getloadavg()[0]:.2f})\n"
    )


def main(argv: Sequence[str] | None = None) -> None:
    command_line(
        __doc__,
        run,
        "8 points instead of 18",
        argv,
        N=(32, "histories per point"),
        repeat=(2, "runs per setting, best kept"),
    )


if __name__ == "__main__":
    main()
