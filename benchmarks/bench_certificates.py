"""Issue #4's goal: Lipschitz SDP + stability certificate in under 1 s (n = 10, 2 delays, 4 nonlinearities).

One *pipeline* is what a user runs to certify Assumption 1 of a Lur'e system: ``lipschitz_sdp`` (the certified
LipSDP bound on (Lf)), ``linearisation_rates`` (the exact rate of the linearisation, the search's ceiling) and
``krasovskii_certificate`` (the largest certified decay rate, to ``rtol = 1e-3`` of the ceiling). It is timed
with the rate searched by interpolation (two concurrent Clarabel solves a round, the default) and by the
former bisection (``search="bisection"``, one solve a round) in the same run, best and median of ``--repeat``.

Systems (fixed seeds):

* ``n10-<seed>``, seeds 1..10: ``seqpred_verify.examples.random_lure_system(seed)`` (n = 10, delays 0.5 and 1,
  4 tanh channels; its docstring gives the draws) with ``K = 0`` (the open loop is the closed loop (s2));
* ``pendulum-loop``: the pendulum (delta = 1) with ``alpha = -25 (x1 + x2)``;
* ``pendulum-observer``: its Luenberger observer error (Assumption 2, L = [1, 1.5]^T; LipSDP of (LF')).

The machine has 2 cores shared with other jobs (timings are noisy, up to ~2x): compare the columns of one run.

Run:  OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_certificates.py [--quick] [--repeat 3]
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from _env import command_line, heading
from bench_integrator import markdown_table

from seqpred_verify import linear_controller
from seqpred_verify.certificates.lipschitz import LipschitzBound, lipschitz_sdp
from seqpred_verify.certificates.lyapunov import (
    LureDDE,
    StabilityCertificate,
    closed_loop_dde,
    krasovskii_certificate,
    linearisation_rates,
    observer_error_dde,
)
from seqpred_verify.design import luenberger
from seqpred_verify.examples import PENDULUM_ALPHA, pendulum, random_lure_system

GOAL = 1.0  # seconds, issue #4


@dataclass(frozen=True)
class Case:
    """One benchmark system: the DDE of the certificate and the LipSDP call for its Lipschitz constant."""

    name: str
    dde: LureDDE
    lipschitz: Callable[[str], LipschitzBound]  # solver -> LipSDP bound


def n10_case(seed: int) -> Case:
    """The random n = 10 Lur'e system of the module docstring (:func:`seqpred_verify.examples.random_lure_system`)."""
    system = random_lure_system(seed)
    s = system.structure
    return Case(f"n10-{seed}", closed_loop_dde(system, linear_controller(np.zeros((2, system.n)))),
                lambda solver: lipschitz_sdp(s.A, s.C, s.E, s.B, s.slope_min, s.slope_max, solver=solver))


def pendulum_cases() -> list[Case]:
    """The pendulum closed loop (delta = 1) and its observer error."""
    system = pendulum(1.0)
    s = system.structure
    observer = luenberger(system, [1.0, 1.5])
    A_err = s.A.copy()
    A_err[0] = A_err[0] - observer.L @ s.H
    return [Case("pendulum-loop", closed_loop_dde(system, linear_controller(PENDULUM_ALPHA)),
                 lambda solver: lipschitz_sdp(s.A, s.C, s.E, s.B, s.slope_min, s.slope_max, solver=solver)),
            Case("pendulum-observer", observer_error_dde(system, observer),
                 lambda solver: lipschitz_sdp(A_err, s.C, s.E, observer.L, s.slope_min, s.slope_max,
                                              variant="observer", solver=solver))]


#: The runs timed per system: (name, rate search, LipSDP solver).
VARIANTS = (("interpolate", "interpolate", "CLARABEL"), ("bisection", "bisection", "CLARABEL"),
            ("barrier", "interpolate", "BARRIER"))


def pipeline(case: Case, search: str, solver: str = "CLARABEL"
             ) -> tuple[float, float, LipschitzBound, StabilityCertificate]:
    """Wall time of LipSDP + exact rates + Krasovskii certificate, the LipSDP's share, and the two results."""
    t0 = time.perf_counter()
    bound = case.lipschitz(solver)
    t1 = time.perf_counter()
    cert = krasovskii_certificate(case.dde, rates=linearisation_rates(case.dde), search=search)
    return time.perf_counter() - t0, t1 - t0, bound, cert


def measure(case: Case, repeat: int) -> dict[str, tuple[list[float], list[float], LipschitzBound,
                                                        StabilityCertificate]]:
    """``repeat`` interleaved runs of each of :data:`VARIANTS` (so all see the same load): times, LipSDP times,
    results."""
    runs: dict[str, tuple[list[float], list[float], LipschitzBound, StabilityCertificate]] = {}
    for _ in range(repeat):
        for name, search, solver in VARIANTS:
            sec, lip, bound, cert = pipeline(case, search, solver)
            times, lips = runs.get(name, ([], [], bound, cert))[:2]
            runs[name] = (times + [sec], lips + [lip], bound, cert)
    return runs


def run(quick: bool, repeat: int = 3) -> str:
    """The markdown section (``quick``: seeds 1, 2 only)."""
    cases = [n10_case(seed) for seed in ((1, 2) if quick else range(1, 11))] + pendulum_cases()
    for _, search, solver in VARIANTS:
        pipeline(cases[-1], search, solver)  # import and first-solve costs out of the timings
    rows, speedups, rounds = [], [], []
    late: dict[str, list[float]] = {"interpolate": [], "barrier": []}  # n = 10: median - goal
    for case in cases:
        runs = measure(case, repeat)
        new_t, lip_t, bound, new = runs["interpolate"]
        old_t, _, _, old = runs["bisection"]
        bar_t, bar_lip, bar_bound, _ = runs["barrier"]
        speedups.append(statistics.median(old_t) / statistics.median(new_t))
        rounds.append(new.rounds)
        if case.name.startswith("n10"):
            for name in late:
                late[name].append(statistics.median(runs[name][0]) - GOAL)
        rows.append((case.name, f"{bound.upper:.4f}", f"{new.rate:.5f}", f"{new.rates.ceiling:.5f}",
                     f"{new.rate / new.rates.ceiling:.3f}", f"{new.rounds} / {new.solves}",
                     f"{min(new_t):.3f} / {statistics.median(new_t):.3f}", f"{statistics.median(lip_t):.3f}",
                     f"{old.solves}", f"{min(old_t):.3f} / {statistics.median(old_t):.3f}", f"{speedups[-1]:.2f}x",
                     f"{abs(new.rate - old.rate) / (1e-3 * new.rates.ceiling):.2f}",
                     f"{min(bar_t):.3f} / {statistics.median(bar_t):.3f}", f"{statistics.median(bar_lip):.3f}",
                     f"{abs(bar_bound.upper - bound.upper) / bound.upper:.0e}"))
    table = markdown_table(["system", "LipSDP upper", "certified rate", "ceiling", "rate / ceiling",
                            "rounds / solves", "seconds best / median", "of which LipSDP", "bisection solves",
                            "bisection seconds best / median", "speed-up (medians)", "|new - old| / tol",
                            "LipSDP by BARRIER: seconds best / median", "of which LipSDP",
                            "BARRIER vs Clarabel bound (rel.)"], rows)

    def verdict(name: str, label: str) -> str:
        missed = [x for x in late[name] if x >= 0]
        if not missed:
            return f"{label}: goal met on all {len(late[name])} n = 10 systems (median < {GOAL:g} s)."
        return (f"{label}: goal NOT met on {len(missed)} of {len(late[name])} n = 10 systems, by up to "
                f"{max(missed):.3f} s (median over {GOAL:g} s).")

    return (heading("Certificates: LipSDP + Krasovskii rate", "bench_certificates.py", quick)
            + "- pipeline: lipschitz_sdp + linearisation_rates + krasovskii_certificate (rtol = 1e-3); best and "
            f"median of {repeat}, interleaved: the interpolated search (2 concurrent solves a round, the default) "
            "with LipSDP by Clarabel (the default), the bisection (1 solve a round), and the interpolated search "
            "with LipSDP by the package's log-det barrier method (`solver=\"BARRIER\"`, same SDP, same numpy "
            "re-check)\n"
            "- n10-<seed>: random Lur'e systems, n = 10, delays 0.5 and 1, 4 tanh, K = 0 "
            "(`seqpred_verify.examples.random_lure_system`)\n\n"
            f"{table}\n\n{verdict('interpolate', 'Defaults (Clarabel)')} "
            f"{verdict('barrier', 'LipSDP by BARRIER')} Where the time goes: the LipSDP solve (Clarabel factors "
            "the dense scaling of its 34 x 34 PSD cone at every iteration; the barrier method needs only a "
            f"7 x 7 Newton system for its 7 multipliers) and {min(rounds)}-{max(rounds)} search rounds of two "
            "concurrent Krasovskii LMI solves (34 x 34 PSD cone, ~0.14 s each on an idle core; when the other "
            "core is busy the two solves share one and a round costs twice that). Speed-up of the default "
            f"pipeline over the bisection: {min(speedups):.2f}x to {max(speedups):.2f}x (load average at the end "
            f"{os.getloadavg()[0]:.2f}).\n")


def main(argv: Sequence[str] | None = None) -> None:
    command_line(__doc__, run, "n = 10 seeds 1, 2 instead of 1..10", argv, repeat=(3, "runs per search and system"))


if __name__ == "__main__":
    main()
