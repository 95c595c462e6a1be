"""Lemma 1 (Halanay inequality): the rate equation ``lambda + b e^{lambda delta} = a`` and the decay bound."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import sympy as sp

from seqpred_verify.certificates import halanay_rate

from ._obligation import Finding, Obligation, obligation, unchecked, verified

__all__ = ["OBLIGATIONS", "max_delay_euler"]

SRC = "Lemma 1 (Halanay 1966)"


def max_delay_euler(
    a: float, b: float, delay: float, history: np.ndarray, T: float, dt: float, slack: np.ndarray
) -> np.ndarray:
    """Forward Euler for ``w' = -a w + b max_{[t-delay, t]} w - slack(t)`` (slack >= 0) on a uniform grid.

    ``history`` holds the values on ``[-delay, 0]`` (``delay/dt + 1`` points); returns ``w`` on ``[0, T]``.
    """
    lag = int(round(delay / dt))
    steps = int(round(T / dt))
    w = np.empty(lag + steps + 1)
    w[: lag + 1] = history
    for j in range(lag, lag + steps):
        w[j + 1] = w[j] + dt * (-a * w[j] + b * w[j - lag : j + 1].max() - slack[j - lag])
    return w[lag:]


@obligation(
    "lemma1.rate",
    SRC,
    "for a > b >= 0 there is a (unique) lambda > 0 with lambda + b e^{lambda delta} = a",
    "sympy: g(lambda) = lambda + b e^{lambda delta} - a has g(0) = b - a < 0, g' = 1 + b delta e^{lambda "
    "delta} > 0, g(a) = b e^{a delta} >= 0; halanay_rate compared with mpmath.findroot (50 digits)",
)
def lemma1_rate() -> Finding:
    lam, a, b, dl = sp.symbols("lambda a b delta", nonnegative=True)
    g = lam + b * sp.exp(lam * dl) - a
    mono = sp.simplify(sp.diff(g, lam) - (1 + b * dl * sp.exp(lam * dl))) == 0
    ends = sp.simplify(g.subs(lam, 0) - (b - a)) == 0 and sp.simplify(g.subs(lam, a) - b * sp.exp(a * dl)) == 0
    mpmath.mp.dps = 50
    worst = 0.0
    for av, bv, dv in ((2.0, 1.0, 1.0), (4.0, 3.6, 0.4), (1.0, 0.01, 10.0), (10.0, 9.99, 0.01)):
        ref = mpmath.findroot(lambda x, av=av, bv=bv, dv=dv: x + bv * mpmath.e ** (x * dv) - av, 0.5 * (av - bv))
        worst = max(worst, abs(halanay_rate(av, bv, dv) - float(ref)) / float(ref))
    ev = {"monotone": mono, "endpoints": ends, "halanay_rate_vs_mpmath_rel_error": worst}
    if mono and ends and worst < 1e-12:
        return verified("g is increasing from b - a < 0 to g(a) >= 0: one root in (0, a]", ev, certified=True)
    return unchecked("the rate equation check failed", ev)


@obligation(
    "lemma1.bound",
    SRC,
    "w' <= -a w + b max_{[t-delta, t]} w implies w(t) <= max_{[t0-delta, t0]} w e^{-lambda (t - t0)}",
    "sympy: w = M e^{-lambda t} solves the max-equation with equality (the rate cannot be improved); "
    "forward Euler (dt = 5e-4) of w' = -a w + b max w - r(t), r >= 0 random, 4 parameter sets x 3 histories",
)
def lemma1_bound() -> Finding:
    t, lam, a, b, dl, M = sp.symbols("t lambda a b delta M", positive=True)
    w = M * sp.exp(-lam * t)
    extremal = sp.simplify(sp.diff(w, t) - (-a * w + b * w.subs(t, t - dl)) - w * (a - lam - b * sp.exp(lam * dl)))
    rng = np.random.default_rng(0)
    worst = -math.inf
    dt, T = 5e-4, 4.0
    for av, bv, dv in ((2.0, 1.0, 1.0), (4.0, 3.6, 0.4), (1.0, 0.5, 2.0), (3.0, 0.3, 0.5)):
        rate = halanay_rate(av, bv, dv)
        grid = np.linspace(-dv, 0, int(round(dv / dt)) + 1)
        for hist in (np.ones_like(grid), 0.5 + 0.5 * np.cos(7 * grid), np.exp(rate * -grid) / math.exp(rate * dv)):
            slack = rng.exponential(0.05, int(round(T / dt)) + 1) * (rng.random(int(round(T / dt)) + 1) < 0.3)
            sol = max_delay_euler(av, bv, dv, hist, T, dt, slack)
            bound = hist.max() * np.exp(-rate * np.arange(sol.size) * dt)
            worst = max(worst, float(np.max(sol / bound)))
    ev = {"extremal_residual": str(extremal), "max_ratio_w_over_bound": worst}
    if extremal == 0 and worst <= 1 + 2e-3:
        return verified(
            "the exponential with the Halanay rate is the extremal solution, and every simulated "
            f"solution stays below the bound (max ratio {worst:.6f}, Euler error O(dt))",
            ev,
            certified=False,
        )
    return unchecked("a simulated solution exceeded the Halanay bound", ev)


OBLIGATIONS: tuple[Obligation, ...] = (lemma1_rate, lemma1_bound)
