"""Theorem 1 (state feedback, gain ``k = L_f + 1``): the steps (e1), (dv1), (e1cs), (dv1'), (dvi), (eics), (dvi'),
(zm) and the condition (m).

The instances used throughout (and reused by :mod:`proofs.theorem2`, :mod:`proofs.theorem3`):

* the *derivative instance*: the scalar error ``e' = A e - k e(t - h)`` (``A = -L``: the error of
  ``f = -L x + b u``, ``|b| <= L``) with the constant history ``e = 1``. On ``[0, h]``,
  ``e(s) = k/A + (1 - k/A) e^{A s}``, so ``int_0^h |e'| = (L + k)(1 - e^{-L h}) / L``, which exceeds the
  printed ``h (L_f + 1) max|e| = h k`` for small ``h``: (e1cs) needs the factor ``L_f + k``.
* the *Halanay instance*: ``A = +L`` (``f = L x + b u``), history ``-1`` on ``[-h - delta, -eta]``,
  ramped to ``e_0`` at 0, with ``e_0`` chosen so that ``e(h) = 1`` is the window maximum. At ``t = h``,
  ``V' = 2 (L - k e_0)`` exceeds the printed right-hand side of (dv1') / (dvi').
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from seqpred_verify import (
    ConstantHistory,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    get_example,
    linear_controller,
    lure_system,
    simulate,
    state_feedback,
)
from seqpred_verify.certificates import spectral_abscissa
from seqpred_verify.control.theorems import state_bounds, state_stage_constants

from ._obligation import Finding, Obligation, obligation, refuted, unchecked, verified

__all__ = [
    "OBLIGATIONS",
    "DerivativeInstance",
    "HalanayInstance",
    "derivative_instance",
    "halanay_instance",
    "simulated_derivative_integral",
    "first_crossing",
    "sympy_chain",
    "random_chain",
]

SRC = "Theorem 1, proof"


# --------------------------------------------------------------------------------------------------
# Instances shared by the state- and output-feedback proofs
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DerivativeInstance:
    """``e' = -L e - k e(t - h)``, history 1: the integral of ``|e'|`` over ``[0, h]`` against its bounds."""

    L: float
    k: float
    h: float
    integral: float
    window_max: float
    printed_bound: float
    corrected_bound: float

    def to_json(self) -> dict[str, float]:
        """A JSON-serialisable dict."""
        return dict(self.__dict__)


def derivative_instance(L: float, k: float, h: float, printed_factor: float) -> DerivativeInstance:
    """Closed form of the derivative instance; ``printed_factor`` is the paper's factor (``L_f + 1`` or ``K``)."""
    integral = (L + k) * (-math.expm1(-L * h)) / L
    e_h = -k / L + (1 + k / L) * math.exp(-L * h)
    window_max = max(1.0, abs(e_h))  # e is monotone on [0, h] and the history is 1
    return DerivativeInstance(L, k, h, integral, window_max, h * printed_factor * window_max, h * (L + k) * window_max)


def simulated_derivative_integral(
    design: StateFeedbackDesign | OutputFeedbackDesign, z_history: object, block: int
) -> float:
    """``int_0^h |e'|`` with ``e(t) = Y_block(t) - Y_(block-1)(t + h)`` on a simulated scalar closed loop.

    ``Y`` are the blocks of the closed-loop state (``[x, z_1..z_m]`` or ``[x, zhat_0..zhat_m]``), ``h`` the
    design's spacing, ``x = 0`` initially. The integral is the trapezoidal rule on the saved right
    derivatives, an independent check of the closed form of :func:`derivative_instance`.
    """
    hp = design.spacing
    T = 3 * hp + design.tau  # output loops need T >= tau (closedloop builds y on [0, tau])
    res = simulate(design, ConstantHistory([0.0]), z_history, T=T, h=hp / 400, save_dt=hp / 400, save_derivative=True)
    dt = res.t[1] - res.t[0]
    shift = int(round(hp / dt))
    full = res.dy[0].reshape(res.dy.shape[1], -1)
    de = full[: shift + 1, block] - full[shift : 2 * shift + 1, block - 1]
    return float(np.trapezoid(np.abs(de), dx=dt))


@dataclass(frozen=True)
class HalanayInstance:
    """``e' = A e - k e(t - h)`` at ``t = h``: ``V' = 2 e e'`` against ``-a V + b max V`` (``V = e^2``)."""

    A: float
    k: float
    h: float
    e0: float
    e_h: float
    window_max: float
    dV: float
    a: float
    b: float
    rhs: float

    @property
    def excess(self) -> float:
        """``V' - (-a V + b max V)``: positive when the inequality fails."""
        return self.dV - self.rhs

    def to_json(self) -> dict[str, float]:
        """A JSON-serialisable dict."""
        return {**self.__dict__, "excess": self.excess}


def halanay_instance(A: float, k: float, h: float, a: float, b: float, eta: float = 1e-3) -> HalanayInstance:
    """Solve the Halanay instance on ``[0, h]`` (scipy, rtol 1e-12) and evaluate the inequality at ``t = h``.

    History ``-1`` on ``[-h - delta, -eta]``, linear to ``e_0 = (1 + k/A) e^{-A h} - k/A`` at 0 (the value
    making ``e(h) = 1`` when ``eta -> 0``). The window maximum is taken over the history and a dense grid
    of the solution.
    """
    e0 = (1 + k / A) * math.exp(-A * h) - k / A

    def hist(s: float) -> float:
        return -1.0 if s <= -eta else -1.0 + (e0 + 1.0) * (s + eta) / eta

    sol = solve_ivp(
        lambda s, y: [A * y[0] - k * hist(s - h)],
        (0.0, h),
        [e0],
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
        max_step=eta / 4,
    )
    grid = np.linspace(0.0, h, 4001)
    values = sol.sol(grid)[0]
    e_h = float(values[-1])
    window_max = float(max(1.0, abs(e0), np.max(np.abs(values))))
    dV = 2.0 * e_h * (A * e_h - k * e0)  # e(t - h) = e(0) = e_0 at t = h
    return HalanayInstance(A, k, h, e0, e_h, window_max, dV, a, b, -a * e_h**2 + b * window_max**2)


def first_crossing(mu: complex, k: float) -> float:
    """Smallest ``h > 0`` at which ``e' = mu e - k e(t - h)`` (complex scalar) has a root on the imaginary axis.

    Roots ``s = i w`` satisfy ``|i w - mu| = k`` and ``e^{-i w h} = (mu - i w) / k``. For ``h`` below the
    returned value all roots lie in the left half-plane when ``Re mu < k`` (they are there at ``h = 0``
    and move continuously). Returns ``inf`` when no crossing exists.
    """
    best = math.inf
    disc = k * k - mu.real**2
    if disc < 0:
        return best
    for w in (mu.imag + math.sqrt(disc), mu.imag - math.sqrt(disc)):
        if abs(w) < 1e-15:
            continue
        phase = np.angle((mu - 1j * w) / k)  # -w h = phase (mod 2 pi)
        for j in range(-3, 4):
            h = -(phase + 2 * math.pi * j) / w
            if h > 1e-15:
                best = min(best, h)
    return best


def sympy_chain(identity: sp.Expr) -> bool:
    """True when ``identity`` simplifies to 0 (sympy)."""
    return sp.simplify(sp.expand(identity)) == 0


def random_chain(lines: list, sampler, n: int = 4000, seed: int = 0) -> float:
    """Smallest ``line[j+1] - line[j]`` over ``n`` random samples (>= 0 when every step of the chain holds)."""
    rng = np.random.default_rng(seed)
    sample = sampler(rng, n)
    vals = [line(**sample) for line in lines]
    return float(min(np.min(b - a) for a, b in zip(vals, vals[1:], strict=False)))


def _vec_sampler(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Random vectors e, e(t-h), e_{i-1}, the segment sup ``seg >= |e|`` and Lipschitz data (n = 3)."""
    e, eh, ep = (rng.standard_normal((n, 3)) for _ in range(3))
    seg = np.linalg.norm(e, axis=1) * (1 + rng.exponential(1.0, n))
    L = rng.uniform(0.0, 3.0, n)
    k = L + rng.uniform(0.0, 1.0, n)
    young = rng.uniform(0.05, 2.0, n)
    # the f-difference: any vector of norm <= L * seg
    g = rng.standard_normal((n, 3))
    g *= (L * seg * rng.uniform(0, 1, n) / np.linalg.norm(g, axis=1))[:, None]
    return {"e": e, "eh": eh, "ep": ep, "seg": seg, "L": L, "k": k, "young": young, "g": g}


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _nrm(a: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a, axis=-1)


# --------------------------------------------------------------------------------------------------
# Obligations
# --------------------------------------------------------------------------------------------------


@obligation(
    "e1",
    SRC,
    "(e1): e_1' = f(z^1_t, alpha(z_m(t-d+d/m))) - f(x_{t+d/m}, alpha(z_m(t-d+d/m))) "
    "- (L_f+1) e_1(t-d/m); (ei) likewise with + (L_f+1) e_{i-1}(t). Both f take the same input, so "
    "only the state Lipschitz constant enters the estimates (observation j).",
    "symbolic: the inputs of z_i' at t and of z_{i-1}' at t + d/m are u(t - d + i d/m) (sympy); "
    "numerically: the residual of (e1)/(ei) along the simulated pendulum loop pendulum-s1",
)
def e1() -> Finding:
    t, d, m, i = sp.symbols("t d m i", positive=True)
    same = sp.simplify((t - d + i * d / m) - ((t + d / m) - d + (i - 1) * d / m)) == 0
    ex = get_example("pendulum-s1")
    des = ex.design
    res = simulate(des, ex.x_history, ex.z_history, T=12.0, save_derivative=True)
    n, mm, k = des.system.n, des.m, des.gain
    dt = res.t[1] - res.t[0]
    sh, sd, dsh = (int(round(v / dt)) for v in (des.spacing, des.system.delays[0], des.d))
    Z = np.concatenate([res.x[:, :, None], res.z], axis=2)[0]  # (S, m+1, n)
    dZ = res.dy[0].reshape(-1, mm + 1, n)
    S = Z.shape[0]
    j = np.arange(sd + sh + 1, S - sh)  # times with all reads available (t - delta, t - h, t + h)
    worst = 0.0
    for st in range(1, mm + 1):
        de = dZ[j, st] - dZ[j + sh, st - 1]
        e_back = Z[j - sh, st] - Z[j, st - 1]
        e_prev = (Z[j, st - 1] - Z[j + sh, st - 2]) if st >= 2 else 0.0
        ui = j + st * sh - dsh  # index of t - d + i d/m, the input of z_i(t) and of z_(i-1)(t + d/m)
        U = np.where((ui >= 0)[:, None], res.u[0, np.maximum(ui, 0)], 0.0)
        fz = des.system.f(Z[j, st], Z[j - sd, st][:, None, :], U)
        fx = des.system.f(Z[j + sh, st - 1], Z[j + sh - sd, st - 1][:, None, :], U)
        resid = de - (fz - fx - k * e_back + k * e_prev)
        worst = max(worst, float(np.max(np.abs(resid))))
    scale = float(np.max(np.abs(dZ)))
    ok = same and worst <= 1e-9 * max(1.0, scale)
    ev = {"input_times_equal": same, "max_residual": worst, "derivative_scale": scale, "stages": mm}
    if not ok:
        return unchecked("the residual of (e1)/(ei) on the simulated loop is not at rounding level", ev)
    return verified(
        "the inputs cancel exactly (sympy) and (e1)/(ei) hold along pendulum-s1 to rounding", ev, certified=False
    )


@obligation(
    "dv1",
    SRC,
    "(dv1): V_1' <= 2L_f|e_1||e^1_t|_c - 2(L_f+1) e_1^T e_1(t-d/m) <= 2L_f|e^1_t|_c^2 "
    "- 2(L_f+1)|e_1|^2 + 2(L_f+1)|e_1||e_1 - e_1(t-d/m)| <= ... + 2(L_f+1)|e_1| int |e_1'| "
    "(the third line prints 2L for 2L_f)",
    "sympy identity -2k e.e_h = -2k|e|^2 + 2k e.(e - e_h); each line >= the previous on 4000 random "
    "instances (vectors in R^3, |f-diff| <= L_f |e_t|_c, |e| <= |e_t|_c)",
)
def dv1() -> Finding:
    e = sp.Matrix(sp.symbols("e1:4"))
    eh = sp.Matrix(sp.symbols("h1:4"))
    k = sp.Symbol("k")
    ident = sympy_chain(-2 * k * e.dot(eh) - (-2 * k * e.dot(e) + 2 * k * e.dot(e - eh)))
    lines = [
        lambda e, eh, g, seg, L, k, **_: 2 * _dot(e, g) - 2 * k * _dot(e, eh),
        lambda e, eh, g, seg, L, k, **_: 2 * L * _nrm(e) * seg - 2 * k * _dot(e, eh),
        lambda e, eh, g, seg, L, k, **_: 2 * L * seg**2 - 2 * k * _nrm(e) ** 2 + 2 * k * _nrm(e) * _nrm(e - eh),
    ]
    slack = random_chain(lines, _vec_sampler)
    ev = {"sympy_identity": ident, "min_step_slack": slack, "typo": "third line: 2L -> 2L_f"}
    if ident and slack >= -1e-12:
        return verified(
            "each line of (dv1) follows (Cauchy-Schwarz, |e_1(t)| <= |e^1_t|_c, the sympy identity); "
            "the last line is |e_1 - e_1(t-d/m)| <= int |e_1'| (for t >= d/m). Typo: '2L' is 2L_f",
            ev,
            certified=True,
        )
    return unchecked("a step of (dv1) failed the check", ev)


def _e1cs_like(label: str, factor_name: str, stage: int) -> Finding:
    """(e1cs) / (eics): the derivative instance at L_f = 1, k = L_f + 1 = 2, d/m = 0.1 (d = 1, m = 10)."""
    L, k, d, m = 1.0, 2.0, 1.0, 10
    inst = derivative_instance(L, k, d / m, k)
    design = state_feedback(
        lure_system(A0=[[-L]], B=[[L]], name="x' = -L x + L u"), linear_controller([[-1.0]]), d=d, L_f=L, gain=k, m=m
    )
    sim = simulated_derivative_integral(
        design, ConstantHistory([0.0 if j < stage else 1.0 for j in range(1, m + 1)]), stage
    )
    ce = {
        "f": "x' = -x + u(t - d) (L_f = 1), alpha = -x, gain L_f + 1 = 2, d = 1, m = 10 (> (L_f+1)^2 d = 4)",
        "history": f"e_{stage} = 1 on [-delta - 2d/m, 0]" + (", e_1 = 0" if stage == 2 else ""),
        "t": d / m,
        **inst.to_json(),
        "simulated_integral": sim,
    }
    separates = inst.printed_bound < inst.integral <= inst.corrected_bound
    if separates and abs(sim - inst.integral) <= 1e-6:
        return refuted(
            f"{label}: on [0, d/m], int |e_{stage}'| = (L+k)(1-e^(-L h))/L = {inst.integral:.6g} > "
            f"{factor_name} (d/m) max|e_{stage}| = {inst.printed_bound:.6g} (simulated loop: {sim:.6g}); "
            "(e1) gives |e'(s)| <= L_f |e_s|_c + k |e(s - d/m)| <= (L_f + k) max",
            ce,
            f"int_(t-d/m)^t |e_{stage}'| <= (d/m) (L_f + k) max_[-delta-2d/m, 0] |e_{stage}|"
            + (" + (d/m) k max_[-d/m, 0] |e_(i-1)|" if stage == 2 else "")
            + " with k the gain (k = L_f + 1: factor 2 L_f + 1)",
        )
    return unchecked(f"{label}: the instance did not separate the bounds", ce)


@obligation(
    "e1cs",
    SRC,
    "(e1cs): int_{t-d/m}^t |e_1'(s)| ds <= (d/m)(L_f+1) max_{[-delta-2d/m, 0]} |e_1(t+theta)|",
    "closed form on the scalar instance e_1' = -e_1 - 2 e_1(t - 0.1) (history 1), cross-checked on the "
    "simulated closed loop (seqpred_verify.simulate, trapezoidal rule on saved derivatives)",
)
def e1cs() -> Finding:
    return _e1cs_like("(e1cs)", "(L_f+1)", 1)


@obligation(
    "eics",
    SRC,
    "(eics): int |e_i'| <= (d/m)(L_f+1) max|e_i| + (d/m)(L_f+1) max_{[-d/m,0]} |e_{i-1}|",
    "as (e1cs) for stage 2 with e_1 = 0 (z_1 history equal to x(t + d/m)), closed form and simulation",
)
def eics() -> Finding:
    return _e1cs_like("(eics)", "(L_f+1)", 2)


def _dv_like(label: str, stage: int) -> Finding:
    """(dv1') / (dvi') as printed, on the Halanay instance L_f = 1, gain 2, d = 1, m = 5 (> (L_f+1)^2 d = 4)."""
    L, eps, d, m = 1.0, 1.0, 1.0, 5
    k, h = L + eps, d / m
    stated = state_stage_constants(L, eps, d, m, 0.0, stage, "stated")
    corrected = state_stage_constants(L, eps, d, m, 0.0, stage, "corrected")
    inst = halanay_instance(L, k, h, stated.a, stated.b)
    young_c = max(corrected.young, 0.0)
    corr = halanay_instance(L, k, h, 2 * (k - young_c), corrected.b)
    ce = {
        "f": "x' = x + u(t - d) (L_f = 1), alpha = -2x (GES), gain 2, d = 1, m = 5 > (L_f+1)^2 d = 4",
        "history": f"e_{stage} = -1 on [-delta-2d/m, -0.001], linear to e_0 at 0" + (", e_1 = 0" if stage == 2 else ""),
        "t": h,
        **inst.to_json(),
        "corrected_rhs": corr.rhs,
        "corrected_excess": corr.excess,
        "young_printed": stated.young,
    }
    if inst.excess > 0 and corr.excess <= 1e-9:
        return refuted(
            f"{label}: at t = d/m, V' = {inst.dV:.6g} > -a V + b max V = {inst.rhs:.6g} with the printed "
            f"a = {stated.a:.6g}, b = {stated.b:.6g}; with the corrected b = 2(L_f + k(L_f+k)d/m) = "
            f"{corrected.b:.6g} the inequality holds ({corr.rhs:.6g})",
            ce,
            "V_i' <= -2(k - eps_0) V_i + 2(L_f + k (L_f + k) d/m) max V_i (+ c_1 max|e_(i-1)|^2), "
            "eps_0 = 0 for i = 1, eps_0 = (eps - k(L_f+k) d/m)/2 for i >= 2, k = L_f + eps",
            certified=False,
        )
    return unchecked(f"{label}: the instance did not violate the printed inequality", ce)


@obligation(
    "dv1'",
    SRC,
    "(dv1'): V_1' <= -2(L_f+1) V_1 + 2[L_f + (L_f+1)^2 d/m] max_{[-delta-2d/m,0]} V_1",
    "Halanay instance e' = e - 2 e(t - 0.2) at t = 0.2 (scipy solve_ivp, rtol 1e-12); the corrected "
    "constants from seqpred_verify.control.theorems.state_stage_constants",
)
def dv1p() -> Finding:
    return _dv_like("(dv1')", 1)


@obligation(
    "dvi",
    SRC,
    "(dvi): V_i' <= 2L_f|e_i||e^i_t|_c - 2(L_f+1)e_i^T e_i(t-d/m) + 2(L_f+1)e_i^T e_{i-1} <= ... "
    "+ eps_0|e_i|^2 + (L_f+1)^2/eps_0 |e_{i-1}|^2 <= ... + 2(L_f+1)|e_i| int|e_i'|",
    "each line >= the previous on 4000 random instances (Young: 2k|a||b| <= eps_0|a|^2 + k^2|b|^2/eps_0)",
)
def dvi() -> Finding:
    lines = [
        lambda e, eh, ep, g, seg, L, k, young: 2 * _dot(e, g) - 2 * k * _dot(e, eh) + 2 * k * _dot(e, ep),
        lambda e, eh, ep, g, seg, L, k, young: 2 * L * _nrm(e) * seg - 2 * k * _dot(e, eh) + 2 * k * _dot(e, ep),
        lambda e, eh, ep, g, seg, L, k, young: (
            2 * L * seg**2
            - 2 * k * _nrm(e) ** 2
            + 2 * k * _nrm(e) * _nrm(e - eh)
            + young * _nrm(e) ** 2
            + k**2 / young * _nrm(ep) ** 2
        ),
    ]
    slack = random_chain(lines, _vec_sampler, seed=1)
    ev = {"min_step_slack": slack}
    if slack >= -1e-12:
        return verified("each line of (dvi) follows (Cauchy-Schwarz, Young with weight eps_0 > 0)", ev, certified=True)
    return unchecked("a step of (dvi) failed the check", ev)


@obligation(
    "dvi'",
    SRC,
    "(dvi'): V_i' <= -2(L_f+1-eps_0) V_i + 2(L_f + (L_f+1)^2 d/m) max V_i + c_1 max|e_{i-1}|^2, "
    "eps_0 = (1 - (L_f+1)^2 d/m)/2 (prints V_1(e_i) for V_i(e_i); the sentence after it drops the square)",
    "Halanay instance for stage 2 with e_1 = 0 (so the c_1 term vanishes) at t = d/m",
)
def dvip() -> Finding:
    found = _dv_like("(dvi')", 2)
    if found.counterexample is None:
        return found
    ce = {
        **found.counterexample,
        "typos": "V_1(e_i(t+theta)) -> V_i(e_i(t+theta)); the sentence after (dvi') "
        "prints (L_f+1) d/m for (L_f+1)^2 d/m",
    }
    return refuted(found.reason, ce, found.corrected, certified=False)


@obligation(
    "m",
    "Theorem 1",
    "(m): m > (L_f+1)^2 d makes the closed loop (s1), (u)-(sq) GAS",
    "sympy: with the printed constants a - b = 2(1 - (L_f+1)^2 d/m) (so (m) <=> a > b); the corrected "
    "constants need m > (L_f+1)(2L_f+1) d; exact stability limits of e' = mu e - k e(t-h) over normal "
    "linear error dynamics (|mu| = L_f) searched for a counterexample to (m)",
)
def m_condition() -> Finding:
    L, d, m = sp.symbols("L_f d m", positive=True)
    k = L + 1
    a, b = 2 * k, 2 * (L + k**2 * d / m)
    printed = sp.simplify((a - b) - 2 * (1 - k**2 * d / m)) == 0
    ratios = []
    for Lv in (0.1, 0.5, 1.0, 2.0, 5.0):
        kv = Lv + 1
        hs = [first_crossing(Lv * np.exp(1j * phi), kv) for phi in np.linspace(0, np.pi, 721)]
        ratios.append(kv * kv * min(hs))
    ev = {
        "printed_chain_gives_a_minus_b": "2(1 - (L_f+1)^2 d/m)",
        "printed_identity": printed,
        "min_k2_hstar_by_L": dict(zip(("0.1", "0.5", "1", "2", "5"), ratios, strict=True)),
        "corrected_bound": "(L_f+1)(2L_f+1) d",
    }
    return unchecked(
        "the printed proof establishes (m) only through the refuted (e1cs); the corrected proof needs "
        "m > (L_f+1)(2L_f+1)d. No counterexample to (m) exists among normal linear error dynamics: "
        f"k^2 h* >= {min(ratios):.4g} > 1 for every |mu| = L_f searched (h* the exact stability limit). "
        "Whether (m) suffices for all GLC f is open",
        ev,
    )


@obligation(
    "m.corrected",
    "Theorem 1 / 2 (corrected)",
    "Corrected: with b = 2(L_f + k(L_f+k) d/m) and eps_0 = (eps - k(L_f+k)d/m)/2, Halanay's a > b (and "
    "eps_0 > 0) for every stage <=> m > k(L_f+k) d/eps, k = L_f + eps; seqpred_verify.control.theorems agrees",
    "sympy: a - b = 2(eps - k(L_f+k)d/m) (stage 1), eps - k(L_f+k)d/m (stages >= 2); state_bounds and "
    "state_stage_constants compared with the sympy expressions on a grid of (L_f, eps, d, m)",
)
def m_corrected() -> Finding:
    L, eps, d, m = sp.symbols("L_f epsilon d m", positive=True)
    k, hp = L + eps, d / m
    g = k * (L + k)
    young = (eps - g * hp) / 2
    s1 = sp.simplify(2 * k - 2 * (L + g * hp) - 2 * (eps - g * hp)) == 0
    s2 = sp.simplify(2 * (k - young) - 2 * (L + g * hp) - (eps - g * hp)) == 0
    bound = sp.solve(sp.Eq(eps - g * d / m, 0), m)
    bound_ok = len(bound) == 1 and sp.simplify(bound[0] - g * d / eps) == 0
    worst = 0.0
    agree = True
    for Lv in (0.3, 1.0, 1.03, 2.5):
        for ev_ in (0.1, 0.27, 0.5, 1.0):
            for dv in (0.5, 2.0):
                for mv in (1, 3, 10, 40, 200):
                    bnd = {b.kind: b for b in state_bounds(Lv, ev_, dv, mv)}
                    expect = (Lv + ev_) * (2 * Lv + ev_) * dv / ev_
                    worst = max(worst, abs(bnd["corrected"].value - expect) / expect)
                    for st in (1, 2):
                        c = state_stage_constants(Lv, ev_, dv, mv, 1.0, st, "corrected")
                        agree &= c.valid == bnd["corrected"].met
                    st_ = state_stage_constants(Lv, ev_, dv, mv, 1.0, 1, "stated")
                    agree &= math.isclose(st_.b, 2 * (Lv + (Lv + ev_) ** 2 * dv / mv))
    ev = {
        "stage1_identity": s1,
        "stage_i_identity": s2,
        "bound_solves": bound_ok,
        "theorems_rel_error": worst,
        "valid_iff_met": agree,
    }
    if s1 and s2 and bound_ok and worst <= 1e-12 and agree:
        return verified(
            "the corrected chain gives a > b for every stage exactly when m > k(L_f+k)d/eps; "
            "seqpred_verify.control.theorems.state_bounds/state_stage_constants implement it",
            ev,
            certified=True,
        )
    return unchecked("the corrected constants or seqpred_verify.control.theorems disagree", ev)


@obligation(
    "zm",
    SRC,
    "(zm): z_m(t) = x(t+d) + sum_{j=0}^{m-1} e_{m-j}(t + j d/m), hence (dx1) with v(t) = sum_j e_{m-j}(t - (m-j) d/m)",
    "sympy telescoping with symbolic functions z_0..z_m for m = 1..8, and the shift t -> t - d",
)
def zm() -> Finding:
    t, d = sp.symbols("t d", positive=True)
    ok = True
    for m in range(1, 9):
        z = [sp.Function(f"z{i}") for i in range(m + 1)]
        h = d / m

        def e(i: int, s: sp.Expr, z: list = z, h: sp.Expr = h) -> sp.Expr:
            return z[i](s) - z[i - 1](s + h)

        total = z[0](t + d) + sum(e(m - j, t + j * h) for j in range(m))
        ok &= sp.simplify(sp.expand(total - z[m](t))) == 0
        v = sum(e(m - j, t - (m - j) * h) for j in range(m))
        ok &= sp.simplify(sp.expand(z[m](t - d) - z[0](t) - v)) == 0
    if ok:
        return verified(
            "(zm) telescopes and z_m(t - d) = x(t) + v(t) (sympy, m = 1..8)", {"m_checked": 8}, certified=True
        )
    return unchecked("(zm) failed", {})


@obligation(
    "th1.iss",
    "Theorem 1, proof",
    "(bet2): by Assumption 1 and Lemma 2 (Pepe 2008), (dx1) is ISS w.r.t. v; (bet), via Lemma 4, gives GAS",
    "cites Theorem 3.2 of Pepe (2008) for Lemma 2; supported by the exact spectral abscissa of a linear instance",
)
def th1_iss() -> Finding:
    J = np.array([[0.0, 1.0], [-1.0, 0.0]])
    r = spectral_abscissa(J + np.array([[0.0], [1.0]]) @ np.array([[0.0, -2.0]]))
    return unchecked(
        "Lemma 2 is a cited result (Pepe 2008, Thm 3.2): GLC + GES of the zero-input system => ISS; "
        "not re-proved here. The composition through Lemma 4 is checked in proofs.lemma4",
        {"example_abscissa_J_plus_BK": r.abscissa},
    )


OBLIGATIONS: tuple[Obligation, ...] = (e1, dv1, e1cs, dv1p, dvi, eics, dvip, m_condition, m_corrected, zm, th1_iss)
