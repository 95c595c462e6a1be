"""Issue #4's goal: Lipschitz SDP + stability certificate in under 1 s (n = 10, 2 delays, 4 nonlinearities), the
functionals of every order side by side, and LipSDP alone by both its solvers.

One *pipeline* is what a user runs to certify Assumption 1 of a Lur'e system: ``lipschitz_sdp`` (the certified
LipSDP bound on (Lf)), ``linearisation_rates`` (the exact rate of the linearisation, the search's ceiling) and
``krasovskii_certificate`` (the largest certified decay rate, to ``rtol = 1e-3`` of the ceiling). Timed in the same
run, best and median of ``--repeat``, interleaved:

* ``default``: the defaults: LipSDP by Clarabel, the certificate's LMIs by ``solver="auto"`` (the package's
  interior-point method of ``certificates/conic.py`` at n = 10; Clarabel for the pendulum's small LMIs), the
  interpolated search;
* ``clarabel``: the certificate's LMIs by Clarabel (two concurrent solves a round: Clarabel releases the GIL);
* ``bisection``: ``search="bisection"`` (one solve a round);
* ``barrier``: LipSDP by the package's log-det barrier method (``solver="BARRIER"``), the rest as ``default``.

Systems (fixed seeds):

* ``n10-<seed>``, seeds 1..10: ``seqpred_verify.control.examples.random_lure_system(seed)`` (n = 10, delays 0.5 and 1,
  4 tanh channels; its docstring gives the draws) with ``K = 0`` (the open loop is the closed loop (s2));
* ``pendulum-loop``: the pendulum (delta = 1) with ``alpha = -25 (x1 + x2)``;
* ``pendulum-observer``: its Luenberger observer error (Assumption 2, L = [1, 1.5]^T; LipSDP of (LF')).

Then the functionals of every order side by side (``orders_section``: delay-independent, Jensen, Wirtinger,
Bessel-Legendre 2 and 3 on the classical benchmark at h = 1 and 3, a scalar loop, the pendulum loop and n10-1: rate
/ ceiling, c, solves and seconds of the certificate, and one LMI solve by each solver), and LipSDP alone on a random
n = 10 system with 2 delays and 4 nonlinearities by Clarabel and by the log-det barrier method (``lipsdp_section``).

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
from seqpred_verify.certificates import (
    LipschitzBound,
    LureDDE,
    StabilityCertificate,
    closed_loop_dde,
    krasovskii_certificate,
    linear_dde,
    linearisation_rates,
    lipschitz_sdp,
    observer_error_dde,
)
from seqpred_verify.certificates.lmi import Functional, RateLmi
from seqpred_verify.control.design import luenberger
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum, random_lure_system

GOAL = 1.0  # seconds, issue #4


@dataclass(frozen=True)
class Case:
    """One benchmark system: the DDE of the certificate and the LipSDP call for its Lipschitz constant."""

    name: str
    dde: LureDDE
    lipschitz: Callable[[str], LipschitzBound]  # solver -> LipSDP bound


def n10_case(seed: int) -> Case:
    """The random n = 10 Lur'e system of the module docstring (:func:`~.examples.random_lure_system`)."""
    system = random_lure_system(seed)
    s = system.structure
    return Case(
        f"n10-{seed}",
        closed_loop_dde(system, linear_controller(np.zeros((2, system.n)))),
        lambda solver: lipschitz_sdp(s.A, s.C, s.E, s.B, s.slope_min, s.slope_max, solver=solver),
    )


def pendulum_cases() -> list[Case]:
    """The pendulum closed loop (delta = 1) and its observer error."""
    system = pendulum(1.0)
    s = system.structure
    observer = luenberger(system, [1.0, 1.5])
    A_err = s.A.copy()
    A_err[0] = A_err[0] - observer.L @ s.H
    return [
        Case(
            "pendulum-loop",
            closed_loop_dde(system, linear_controller(PENDULUM_ALPHA)),
            lambda solver: lipschitz_sdp(s.A, s.C, s.E, s.B, s.slope_min, s.slope_max, solver=solver),
        ),
        Case(
            "pendulum-observer",
            observer_error_dde(system, observer),
            lambda solver: lipschitz_sdp(
                A_err, s.C, s.E, observer.L, s.slope_min, s.slope_max, variant="observer", solver=solver
            ),
        ),
    ]


#: The runs timed per system: (name, rate search, LipSDP solver, certificate solver).
VARIANTS = (
    ("default", "interpolate", "CLARABEL", "auto"),
    ("clarabel", "interpolate", "CLARABEL", "CLARABEL"),
    ("bisection", "bisection", "CLARABEL", "auto"),
    ("barrier", "interpolate", "BARRIER", "auto"),
)


def pipeline(
    case: Case, search: str, solver: str = "CLARABEL", cert_solver: str = "auto"
) -> tuple[float, float, LipschitzBound, StabilityCertificate]:
    """Wall time of LipSDP + exact rates + Krasovskii certificate, the LipSDP's share, and the two results."""
    t0 = time.perf_counter()
    bound = case.lipschitz(solver)
    t1 = time.perf_counter()
    cert = krasovskii_certificate(case.dde, rates=linearisation_rates(case.dde), search=search, solver=cert_solver)
    return time.perf_counter() - t0, t1 - t0, bound, cert


def measure(
    case: Case, repeat: int
) -> dict[str, tuple[list[float], list[float], LipschitzBound, StabilityCertificate]]:
    """``repeat`` interleaved runs of each of :data:`VARIANTS` (so all see the same load): times, LipSDP times,
    results."""
    runs: dict[str, tuple[list[float], list[float], LipschitzBound, StabilityCertificate]] = {}
    for _ in range(repeat):
        for name, search, solver, cert_solver in VARIANTS:
            sec, lip, bound, cert = pipeline(case, search, solver, cert_solver)
            times, lips = runs.get(name, ([], [], bound, cert))[:2]
            runs[name] = (times + [sec], lips + [lip], bound, cert)
    return runs


def per_solve(dde: LureDDE, repeat: int = 5, order: int | None = None) -> dict[str, float]:
    """Median seconds of one Krasovskii LMI solve at half the ceiling, by the IPM and by Clarabel (cvxpy), for the
    functional of ``order`` (None: delay-independent)."""
    rate = 0.5 * linearisation_rates(dde).ceiling
    out = {}
    for solver in ("IPM", "CLARABEL"):
        lmi = RateLmi(dde, Functional("krasovskii", order), (solver,), {})
        p = lmi.params(rate)
        lmi.solve(p)  # cvxpy builds its problem on the first solve
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            lmi.solve(p)
            times.append(time.perf_counter() - t0)
        out[solver] = statistics.median(times)
    return out


PIPELINE_HEADER = (
    "system",
    "LipSDP upper",
    "certified rate",
    "ceiling",
    "rate / ceiling",
    "LMI solver",
    "rounds / solves",
    "default: seconds best / median",
    "of which LipSDP",
    "clarabel: median",
    "|default - clarabel| / tol",
    "bisection: median",
    "|default - bisection| / tol",
    "barrier: median",
    "BARRIER vs Clarabel LipSDP (rel.)",
)


def pipeline_row(
    name: str, runs: dict[str, tuple[list[float], list[float], LipschitzBound, StabilityCertificate]], med: dict
) -> tuple[str, ...]:
    """One row of the pipeline table (:data:`PIPELINE_HEADER`) from :func:`measure`'s runs and their medians."""
    times, lip_t, bound, new = runs["default"]
    tol = 1e-3 * new.rates.ceiling
    return (
        name,
        f"{bound.upper:.4f}",
        f"{new.rate:.5f}",
        f"{new.rates.ceiling:.5f}",
        f"{new.rate / new.rates.ceiling:.3f}",
        new.solver_status.split(":")[0],
        f"{new.rounds} / {new.solves}",
        f"{min(times):.3f} / {med['default']:.3f}",
        f"{statistics.median(lip_t):.3f}",
        f"{med['clarabel']:.3f}",
        f"{abs(new.rate - runs['clarabel'][3].rate) / tol:.2f}",
        f"{med['bisection']:.3f}",
        f"{abs(new.rate - runs['bisection'][3].rate) / tol:.2f}",
        f"{med['barrier']:.3f}",
        f"{abs(runs['barrier'][2].upper - bound.upper) / bound.upper:.0e}",
    )


def crossover_table() -> tuple[str, dict[str, float]]:
    """solver="auto"'s crossover: per-solve times against the LMI's size n (k + 1) + r, and the n = 10 times."""
    sizes, timed = [], {}
    for n in (2, 3, 4, 6, 8, 10):
        dde = closed_loop_dde(random_lure_system(1, n=n, r=min(4, n)), linear_controller(np.zeros((2, n))))
        t = timed[n] = per_solve(dde)
        sizes.append(
            (
                str(n),
                str(dde.n * (dde.k + 1) + dde.r),
                f"{1e3 * t['IPM']:.1f}",
                f"{1e3 * t['CLARABEL']:.1f}",
                f"{t['CLARABEL'] / t['IPM']:.2f}x",
            )
        )
    header = ["n (random_lure_system(1, n))", "LMI size", "IPM ms", "Clarabel ms", "Clarabel / IPM"]
    return markdown_table(header, sizes), timed[10]


def run(quick: bool, repeat: int = 3) -> str:
    """The markdown section (``quick``: seeds 1, 2 only)."""
    cases = [n10_case(seed) for seed in ((1, 2) if quick else range(1, 11))] + pendulum_cases()
    for _, search, solver, cert_solver in VARIANTS:
        pipeline(cases[0], search, solver, cert_solver)  # import and first-solve costs out of the timings
    rows, rounds = [], []
    crossover, one = crossover_table()  # one: the n = 10 row; random_lure_system(1) is n10-1, cases[0]
    late: dict[str, list[float]] = {name: [] for name, *_ in VARIANTS}  # n = 10: median - goal
    speedup: dict[str, list[float]] = {"clarabel": [], "bisection": []}  # n = 10: their median / default's
    for case in cases:
        runs = measure(case, repeat)
        med = {name: statistics.median(runs[name][0]) for name in runs}
        rounds.append(runs["default"][3].rounds)
        if case.name.startswith("n10"):
            for name in late:
                late[name].append(med[name] - GOAL)
            for name in speedup:
                speedup[name].append(med[name] / med["default"])
        rows.append(pipeline_row(case.name, runs, med))
    table = markdown_table(PIPELINE_HEADER, rows)

    def verdict(name: str) -> str:
        missed = [x for x in late[name] if x >= 0]
        if not missed:
            return f"`{name}`: goal met on all {len(late[name])} n = 10 systems (median < {GOAL:g} s)."
        return (
            f"`{name}`: goal NOT met on {len(missed)} of {len(late[name])} n = 10 systems, by up to "
            f"{max(missed):.3f} s (median over {GOAL:g} s)."
        )

    def worst(name: str) -> str:
        return f"{max(x + GOAL for x in late[name]):.3f} s"

    return (
        heading("Certificates: LipSDP + Krasovskii rate", "bench_certificates.py", quick)
        + "- pipeline: lipschitz_sdp + linearisation_rates + krasovskii_certificate (rtol = 1e-3); best and "
        f"median of {repeat}, interleaved, of the variants of the module docstring: `default` (LipSDP by "
        'Clarabel; certificate LMIs by `solver="auto"`, the package\'s interior-point method at n = 10), '
        "`clarabel` (certificate LMIs by Clarabel, 2 concurrent solves a round), `bisection` (1 solve a "
        "round), `barrier` (LipSDP by the package's log-det barrier method); tol = 1e-3 x ceiling\n"
        "- n10-<seed>: random Lur'e systems, n = 10, delays 0.5 and 1, 4 tanh, K = 0 "
        "(`seqpred_verify.control.examples.random_lure_system`)\n\n"
        f"{table}\n\n"
        + " ".join(verdict(name) for name in late)
        + f" Slowest n = 10 median: default {worst('default')}, clarabel {worst('clarabel')}, barrier "
        f"{worst('barrier')}. Default against `clarabel`: {min(speedup['clarabel']):.2f}x to "
        f"{max(speedup['clarabel']):.2f}x faster; against `bisection`: {min(speedup['bisection']):.2f}x to "
        f"{max(speedup['bisection']):.2f}x. Where the time goes: the LipSDP solve by Clarabel (it factors the "
        "dense scaling of its 34 x 34 PSD cone at every iteration; the barrier method needs only a 7 x 7 "
        f"Newton system) and {min(rounds)}-{max(rounds)} search rounds of two Krasovskii LMI solves (34 x 34 "
        f"on {cases[0].name} at half the ceiling, median of 5: Clarabel {one['CLARABEL']:.3f} s, the "
        f"interior-point method {one['IPM']:.3f} s, {one['CLARABEL'] / one['IPM']:.1f}x; its two probes run "
        f"one after the other because it holds the GIL). Load average at the end {os.getloadavg()[0]:.2f}.\n\n"
        'One Krasovskii LMI solve at half the ceiling (median of 5) by size, the basis of `solver="auto"` '
        "(the IPM from size 18 on):\n\n" + crossover + "\n" + orders_section(quick) + lipsdp_section()
    )


#: The systems of the order comparison (the benchmark x' = A x + A_d x(t - h) of tests/test_bessel_legendre.py)
ORDER_SYSTEMS = (
    ("benchmark h=1", lambda: linear_dde([[-2.0, 0.0], [0.0, -0.9]], [(1.0, [[-1.0, 0.0], [-1.0, -1.0]])])),
    ("benchmark h=3", lambda: linear_dde([[-2.0, 0.0], [0.0, -0.9]], [(3.0, [[-1.0, 0.0], [-1.0, -1.0]])])),
    ("x' = -x - 0.5 x(t-1)", lambda: linear_dde([[-1.0]], [(1.0, [[-0.5]])])),
    ("pendulum-loop", lambda: closed_loop_dde(pendulum(1.0), linear_controller(PENDULUM_ALPHA))),
    ("n10-1", lambda: closed_loop_dde(random_lure_system(1), linear_controller(np.zeros((2, 10))))),
)
ORDERS = (None, 0, 1, 2, 3)


def orders_section(quick: bool) -> str:
    """The functionals side by side: rate / ceiling, c, solves and seconds of the whole certificate, and one solve
    at half the ceiling by the IPM and Clarabel (n10-1: orders up to 1 only, or 2 without --quick)."""
    rows = []
    for name, build in ORDER_SYSTEMS if not quick else ORDER_SYSTEMS[::2]:
        dde = build()
        rates = linearisation_rates(dde)
        for order in ORDERS:
            if dde.n == 10 and order is not None and order > (1 if quick else 2):
                continue
            cert = krasovskii_certificate(dde, rates=rates, order=order)
            one = per_solve(dde, 3, order)
            size = dde.n * (1 + dde.k + dde.k * (order or 0)) + dde.r
            rows.append(
                (
                    name,
                    "delay-independent" if order is None else str(order),
                    str(size),
                    f"{cert.rate / rates.ceiling:.4f}",
                    f"{cert.c:.3g}",
                    f"{cert.solves}",
                    f"{cert.seconds:.2f}",
                    f"{1e3 * one['IPM']:.1f}",
                    f"{1e3 * one['CLARABEL']:.1f}",
                )
            )
    header = ["system", "order", "LMI size", "rate / ceiling", "c", "solves", "certificate s", "IPM ms", "Clarabel ms"]
    return (
        "\nThe functionals (`krasovskii_certificate(dde, order=N)`; 0 Jensen, 1 Wirtinger, >= 2 Bessel-Legendre, "
        '`solver="auto"`, c minimised at the certified rate for the delay-dependent LMIs smaller than 18), and one '
        "LMI solve at half the ceiling (median of 3):\n\n" + markdown_table(header, rows) + "\n"
    )


def lipsdp_section(repeat: int = 5) -> str:
    """LipSDP of a random n = 10 system with 2 delays and 4 nonlinearities by Clarabel and by the log-det barrier
    method (formerly a wall-time assertion in tests/test_lipschitz.py: under 2 s and 1 s)."""
    rng = np.random.default_rng(0)  # tests/test_lipschitz.py's _random_system(10, 2, 4, False, 0)
    A, C, E = rng.standard_normal((3, 10, 10)), rng.standard_normal((3, 4, 10)), rng.standard_normal((10, 4))
    B, alpha, beta = rng.standard_normal((10, 1)), -np.ones(4), np.ones(4)
    rows = []
    for solver, limit in (("CLARABEL", 2.0), ("BARRIER", 1.0)):
        lipschitz_sdp(A, C, E, B, alpha, beta, solver=solver)  # imports and first compile out of the timings
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = lipschitz_sdp(A, C, E, B, alpha, beta, solver=solver)
            times.append(time.perf_counter() - t0)
        rows.append(
            (
                solver,
                f"{res.upper:.6g}",
                res.solver_status,
                f"{min(times):.3f}",
                f"{statistics.median(times):.3f}",
                f"{limit:g}",
            )
        )
    header = ["LipSDP solver", "upper", "status", "best s", "median s", "former test limit s"]
    return (
        f"\nLipSDP, n = 10, 2 delays, 4 nonlinearities (best and median of {repeat}):\n\n"
        + markdown_table(header, rows)
        + "\n"
    )


def main(argv: Sequence[str] | None = None) -> None:
    command_line(__doc__, run, "n = 10 seeds 1, 2 instead of 1..10", argv, repeat=(3, "runs per search and system"))


if __name__ == "__main__":
    main()
