"""Section V's Example (cex): x' = sin(x^5)/(1 + x^4) + u^3(t - d) with alpha(x) = -x (Theorem 5)."""

from __future__ import annotations

import functools
import math

import mpmath
import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from seqpred_verify import get_example, simulate

from ._obligation import Finding, Obligation, obligation, unchecked, verified

__all__ = ["OBLIGATIONS", "rho_infimum", "young_constant"]

SRC = "Section V, Example"


def _g_upper(lo: mpmath.mpf, hi: mpmath.mpf) -> float:
    """Rigorous upper bound of g(x) = sin(x^5) / (x^3 (1 + x^4)) on [lo, hi] (0 < lo), by interval arithmetic."""
    x = mpmath.iv.mpf([lo, hi])
    val = mpmath.iv.sin(x**5) / (x**3 * (1 + x**4))
    return float(val.b)


@functools.cache
def rho_infimum(tol: float = 1e-6) -> tuple[float, float, float]:
    """Bracket ``[c_lo, c_hi]`` of ``c = inf rho``, ``rho = 1 - g``, and the minimiser's location.

    ``rho`` is even. On ``|x| <= 1/2``: ``g <= x^2/(1+x^4) <= 1/4``; on ``|x| >= 2``: ``g <= 1/|x|^7 <= 1/128``.
    On ``[1/2, 2]`` an interval-arithmetic branch and bound (mpmath.iv) gives ``sup g`` to ``tol``.
    """
    mpmath.iv.dps = 20
    pts = np.linspace(0.5, 2.0, 151)
    vals = np.sin(pts**5) / (pts**3 * (1 + pts**4))
    best = float(vals.max())
    where = float(pts[vals.argmax()])
    boxes = [(mpmath.mpf(a), mpmath.mpf(b)) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    upper = 0.25
    while boxes:
        nxt = []
        for a, b in boxes:
            ub = _g_upper(a, b)
            if ub <= best + tol:
                upper = max(upper, ub)
                continue
            mid = (a + b) / 2
            gm = float(mpmath.sin(mid**5) / (mid**3 * (1 + mid**4)))
            if gm > best:
                best, where = gm, float(mid)
            nxt += [(a, mid), (mid, b)]
        boxes = nxt
    return 1.0 - max(upper, best), 1.0 - best, where


def young_constant(c: float) -> tuple[float, float]:
    """``b = sup_{r >= 0} -(c/2) r^4 + 3 r^3 + 3 r^2 + r`` (Young step, mu = 1 by homogeneity) and argmax."""
    r = sp.Symbol("r", nonnegative=True)
    cq = sp.Rational(c).limit_denominator(10**9)
    phi = -cq / 2 * r**4 + 3 * r**3 + 3 * r**2 + r
    crit = [float(z) for z in sp.Poly(sp.diff(phi, r), r).nroots() if abs(sp.im(z)) < 1e-12 and sp.re(z) > 0]
    best = max(crit, key=lambda z: float(phi.subs(r, z)))
    return float(phi.subs(r, best)), best


@obligation(
    "exv.glc",
    SRC,
    "sin(x^5)/(1+x^4) is GLC in x (Assumption 3); its constant is 5",
    "sympy: |d/dx| <= 5x^4/(1+x^4) + 4|x|^3/(1+x^4)^2 < 5 since 5 + 5x^4 - 4|x|^3 > 0 (minimum of the "
    "quartic), and the derivative at x_k = (2 pi k)^(1/5) tends to 5",
)
def glc() -> Finding:
    x = sp.Symbol("x", positive=True)
    quartic = 5 + 5 * x**4 - 4 * x**3
    crit = [z for z in sp.solve(sp.diff(quartic, x), x) if z.is_positive]
    qmin = min(float(quartic.subs(x, z)) for z in crit)
    fprime = sp.diff(sp.sin(x**5) / (1 + x**4), x)
    xk = (2 * sp.pi * 10**6) ** sp.Rational(1, 5)
    near = float(fprime.subs(x, xk))
    ev = {"quartic_minimum": qmin, "derivative_at_(2 pi 1e6)^(1/5)": near}
    if qmin > 0 and 0 < 5 - near < 1e-4:
        return verified(
            "the Lipschitz constant in x is exactly 5 (a supremum, approached as |x| -> inf); the system "
            "is not GLC in u (u^3), so only Assumption 3 can hold",
            ev,
            certified=True,
        )
    return unchecked("the GLC bound failed", ev)


@obligation(
    "exv.noges",
    SRC,
    "no smooth alpha with alpha(0) = 0 makes (ex0) GES (the linearisation is x' = 0)",
    "stronger, for locally Lipschitz alpha: |x'| <= C|x|^3 near 0, so |x(t)| >= x0/sqrt(1 + 2 C x0^2 t) "
    "(sympy solves the comparison equation); for alpha = -x, x(t) sqrt(2t) -> 1 (scipy, rtol 1e-10)",
)
def noges() -> Finding:
    t, C, x0 = sp.symbols("t C x0", positive=True)
    y = x0 / sp.sqrt(1 + 2 * C * x0**2 * t)
    comparison = sp.simplify(sp.diff(y, t) + C * y**3) == 0
    sol = solve_ivp(
        lambda s, v: [np.sin(v[0] ** 5) / (1 + v[0] ** 4) - v[0] ** 3],
        (0, 1e4),
        [0.5],
        rtol=1e-10,
        atol=1e-14,
        dense_output=True,
        method="LSODA",
    )
    ts = np.array([1e2, 1e3, 1e4])
    scaled = sol.sol(ts)[0] * np.sqrt(2 * ts)
    ev = {"comparison_solution": comparison, "x(t) sqrt(2t) at t = 1e2, 1e3, 1e4": scaled}
    if comparison and abs(scaled[-1] - 1) < 1e-3 and scaled[-1] > scaled[0] - 0.1:
        return verified(
            "true: |x'| <= C|x|^3 forces decay no faster than t^(-1/2), so no Lipschitz (a fortiori "
            "smooth) alpha gives exponential decay; the paper's linearisation argument needs a C^1 field "
            "with Lipschitz Jacobian, which this argument avoids",
            ev,
            certified=False,
        )
    return unchecked("the decay check failed", ev)


@obligation(
    "exv.c",
    SRC,
    "c := inf_x rho(x) > 0, rho(x) = 1 - sin(x^5)/(x^3 (1 + x^4))",
    "analytic c >= 1/2 (g <= x^2/(1+x^4) <= 1/2); interval-arithmetic branch and bound (mpmath.iv) for "
    "the bracket of c on [1/2, 2], tails |x| <= 1/2 and |x| >= 2 bounded analytically",
)
def c_value() -> Finding:
    x = sp.Symbol("x", positive=True)
    half = sp.simplify(sp.Rational(1, 2) - x**2 / (1 + x**4) - (1 - x**2) ** 2 / (2 * (1 + x**4))) == 0
    lo, hi, where = rho_infimum()
    ev = {"c_lower": lo, "c_upper": hi, "argmin_x": where, "c>=1/2_identity": half}
    if half and 0.5 <= lo <= hi and hi - lo < 1e-5:
        return verified(
            f"c lies in [{lo:.6f}, {hi:.6f}] (attained near x = {where:.4f}); c >= 1/2 analytically", ev, certified=True
        )
    return unchecked("the bracket of c failed", ev)


@obligation(
    "exv.young",
    SRC,
    "-c x^4 + 3|x|^3|mu| + 3x^2 mu^2 + |x||mu|^3 <= -(c/2) x^4 + b mu^4 for some b > 0; "
    "hence (ex1) is ISS with V = x^2/2",
    "sympy: (dVx) expands as printed; by homogeneity b = sup_r -(c/2) r^4 + 3r^3 + 3r^2 + r, computed "
    "from the roots of the derivative at the certified lower bound of c, checked on a grid",
)
def young() -> Finding:
    x, mu = sp.symbols("x mu", real=True)
    dvx = sp.expand(x * (sp.sin(x**5) / (1 + x**4) - (x + mu) ** 3))
    printed = x * sp.sin(x**5) / (1 + x**4) - x**4 - 3 * x**3 * mu - 3 * x**2 * mu**2 - x * mu**3
    expands = sp.simplify(dvx - printed) == 0
    lo, _, _ = rho_infimum()
    b, at = young_constant(lo)
    rng = np.random.default_rng(0)
    xs, ms = rng.standard_normal(20000) * 20, rng.standard_normal(20000)
    slack = float(
        np.min(
            -(lo / 2) * xs**4
            + b * ms**4
            - (-lo * xs**4 + 3 * np.abs(xs) ** 3 * np.abs(ms) + 3 * xs**2 * ms**2 + np.abs(xs) * np.abs(ms) ** 3)
        )
    )
    ev = {"dVx_expansion": expands, "c_used": lo, "b": b, "argmax_r": at, "min_slack_random": slack}
    if expands and b > 0 and slack >= -1e-9 * b:
        return verified(
            f"b = {b:.6g} works (with c = {lo:.6f}); V' <= -(c/2) x^4 + b mu^4 makes V an ISS-Lyapunov function",
            ev,
            certified=True,
        )
    return unchecked("the Young step failed", ev)


@obligation(
    "exv.th5",
    SRC,
    "Theorem 5 applies to (cex) with alpha = -x (Assumptions 3-4)",
    "simulation of the example 'scalar-cubic' (L_f = 5, gain 6, d = 0.25, m = 10: stated (m) met, corrected "
    "m > 16.5 not met)",
)
def th5_example() -> Finding:
    ex = get_example("scalar-cubic")
    res = simulate(ex.design, ex.x_history, ex.z_history, T=ex.T)
    stated, corrected = ex.design.bounds
    ev = {
        "stated_bound": stated.value,
        "corrected_bound": corrected.value,
        "m": ex.design.m,
        "final_|x|": float(res.state_norm[0, -1]),
        "x(T) sqrt(2T)": float(res.state_norm[0, -1] * math.sqrt(2 * ex.T)),
    }
    return unchecked(
        "Assumptions 3-4 hold (exv.glc, exv.young), but Theorem 5 inherits Theorem 1's broken steps; with "
        "the corrected bound (m > 16.5 here) the conclusion follows. The simulated loop at m = 10 "
        f"converges (|x(40)| = {ev['final_|x|']:.3g}, algebraically, as exv.noges predicts)",
        ev,
        corrected="m > k(L_f + k) d/eps = 16.5 for L_f = 5, eps = 1, d = 0.25",
    )


OBLIGATIONS: tuple[Obligation, ...] = (glc, noges, c_value, young, th5_example)
