"""The package's own theorem: the cascade certificate of the whole loop (seqpred_verify.certificates.cascade).

Each step of the composition in the module docstring of :mod:`seqpred_verify.certificates.cascade` is an
obligation, checked like the paper's steps: symbolically (sympy) where it is algebra, on instances where it is
analysis:

* ``cascade.stage``, ``cascade.stage_output``: the stage-error DDEs (e1)/(ei) and (de0)/(de1')/(dei') of
  :mod:`seqpred_verify.certificates.stage_dde` (sympy, generic 2 x 2 matrices and an undefined ``phi``), and their
  residual along simulated pendulum loops with the slope bound of the increment;
* ``cascade.kernel``: Step 1, the block bound for the (ramped) fundamental solution under random slope signals;
* ``cascade.gain``: Step 2, the weighted-norm gain (sympy);
* ``cascade.chain``: Step 3, the chain recursion and its closed form (sympy), against the implementation;
* ``cascade.growth``: Step 4, the open-loop Gronwall bound with the logarithmic norm on simulated histories;
* ``cascade.compose``: Step 5, the composed bound, the block bounds and the predictor bound against simulated
  trajectories of S1 (m = 5) and O1 (m = 20) from random nonzero initial histories;
* ``cascade.S1``, ``cascade.S2``, ``cascade.O1``: the Section VI designs at the paper's m, the certified minimal m,
  the robust lower limit (:func:`seqpred_verify.certificates.scan_m`) and the largest m at which no certificate of
  the LMI class exists (the small-gain witness of :func:`seqpred_verify.certificates.sector_gain`, re-evaluated
  in 50-digit arithmetic by :func:`witness_mp`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mpmath
import numpy as np
import sympy as sp

from seqpred_verify import get_example, simulate
from seqpred_verify.certificates import (
    CascadeCertificate,
    MScan,
    cascade_certificate,
    open_loop_dde,
    scan_m,
    stage_block,
    stage_dynamics,
    switching_counterexample,
)
from seqpred_verify.certificates.cascade import _with_m
from seqpred_verify.certificates.lure import LureDDE
from seqpred_verify.control.design import OutputFeedbackDesign, StateFeedbackDesign
from seqpred_verify.integrate import Lag, solve_dde
from seqpred_verify.model.history import History, PiecewiseLinearHistory, random_histories

from ._obligation import Finding, Obligation, obligation, unchecked, verified

__all__ = ["OBLIGATIONS", "LoopErrors", "loop_errors", "certified_design", "section6_scan", "witness_mp"]

SRC = "Cascade certificate (seqpred_verify.certificates.cascade)"
_SEED = 14  # issue #14


# --------------------------------------------------------------------------------------------------
# Error signals of a simulated loop, with their initial segments
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopErrors:
    """``||x(t)||``, ``||e_b(t)||`` (``t >= 0``) and the initial norms of a simulated loop (batch first).

    Attributes
    ----------
    t : ndarray (S,)
    x : ndarray (B, S)
    e : ndarray (B, S, nb)
        The error blocks of :func:`seqpred_verify.certificates.stage_dynamics` (``e_1..e_m`` or ``e~_0..e~_m``).
    z : ndarray (B, S, blocks)
        ``||z_i(t)||`` (``||zhat_i(t)||``), NaN where the bound does not apply (output: ``t < tau``).
    x0 : ndarray (B,)
        ``sup ||x||`` over ``[-max delta_j, 0]``.
    eps : ndarray (B, nb)
        Each block's initial norm over its window (``CascadeCertificate.initial_windows``), on the save grid.
    """

    t: np.ndarray
    x: np.ndarray
    e: np.ndarray
    z: np.ndarray
    x0: np.ndarray
    eps: np.ndarray


def loop_errors(
    design: StateFeedbackDesign | OutputFeedbackDesign, x_history: History, z_history: History, T: float
) -> LoopErrors:
    """Simulate the loop and evaluate every error block on the save grid, its initial segment from the histories.

    ``e_b(t) = z_b(t) - z_{b-1}(t + spacing)`` ((er), (ei')) and ``e~_0(t) = zhat_0(t) - x(t - tau)`` ((e0)) at the
    grid times where both terms are known: negative times from the histories, the rest from the simulation.
    """
    hp = design.spacing
    dt = hp / max(1, round(hp / 0.02))
    res = simulate(design, x_history, z_history, T=T + 2 * hp + design.tau, h=dt, save_dt=dt)
    dt = float(res.t[1] - res.t[0])
    n = design.system.n
    output = isinstance(design, OutputFeedbackDesign)
    R = design.window + hp
    k_back = int(round(R / dt))
    past = -dt * np.arange(k_back, 0, -1)
    X = np.concatenate([np.broadcast_to(x_history(past), (res.x.shape[0], past.size, n)), res.x], axis=1)
    nz = res.z.shape[2]
    zh = z_history(past)
    zh = zh.reshape(zh.shape[0], past.size, -1, n) if zh.shape[-1] == nz * n else np.repeat(zh[:, :, None], nz, 2)
    Z = np.concatenate([np.broadcast_to(zh, (res.x.shape[0],) + zh.shape[1:]), res.z], axis=1)
    offset = k_back  # index of t = 0
    S = int(round(T / dt)) + 1
    kH, k_tau = int(round(hp / dt)), int(round(design.tau / dt))
    t_all = dt * (np.arange(X.shape[1]) - offset)
    prev = Z[:, :, :-1] if output else np.concatenate([X[:, :, None], Z[:, :, :-1]], axis=2)
    stages = Z[:, :, 1:] if output else Z
    E = stages[:, : X.shape[1] - kH] - prev[:, kH:]  # e_b(t) for t = t_all[: -kH]
    if output:
        e0 = np.full(Z.shape[:2] + (n,), np.nan)
        e0[:, k_tau:] = Z[:, k_tau:, 0] - X[:, : X.shape[1] - k_tau]
        E = np.concatenate([e0[:, : E.shape[1], None], E], axis=2)
    norms = np.linalg.norm(E, axis=-1)
    dyn = stage_dynamics(design)
    r_e = max(dyn.block.delays)
    window = (t_all[: E.shape[1]] >= -r_e - 1e-9) & (t_all[: E.shape[1]] <= 1e-9)
    eps = np.nanmax(np.where(window[None, :, None], norms, -np.inf), axis=1)
    if output:
        lo = min(0.0, design.tau - max(design.system.delays, default=0.0))
        w0 = (t_all[: E.shape[1]] >= lo - 1e-9) & (t_all[: E.shape[1]] <= design.tau + 1e-9)
        eps[:, 0] = np.nanmax(np.where(w0[None, :], norms[:, :, 0], -np.inf), axis=1)
    xw = (t_all >= -design.system.max_delay - 1e-9) & (t_all <= 1e-9)
    x0 = np.max(np.where(xw[None, :], np.linalg.norm(X, axis=-1), -np.inf), axis=1)
    zn = np.linalg.norm(Z[:, offset : offset + S], axis=-1)
    if output:
        zn[:, : k_tau + 1] = np.nan
    return LoopErrors(
        t_all[offset : offset + S],
        np.linalg.norm(X[:, offset : offset + S], axis=-1),
        norms[:, offset : offset + S],
        zn,
        x0,
        eps,
    )


@functools.cache
def certified_design(name: str, m: int) -> tuple[StateFeedbackDesign | OutputFeedbackDesign, CascadeCertificate]:
    """A Section VI design at ``m`` and its cascade certificate (cached: several obligations use them)."""
    design = _with_m(get_example(name).design, m)
    return design, cascade_certificate(design)


# --------------------------------------------------------------------------------------------------
# The stage-error DDEs
# --------------------------------------------------------------------------------------------------


def _mat(name: str, rows: int, cols: int) -> sp.Matrix:
    return sp.Matrix(rows, cols, lambda i, j: sp.Symbol(f"{name}{i}{j}"))


def _vec(name: str) -> sp.Matrix:
    return _mat(name, 2, 1)


def _lure_f(A0: sp.Matrix, A1: sp.Matrix, B: sp.Matrix, E: sp.Matrix, C0: sp.Matrix, C1: sp.Matrix, phi: sp.Function):
    def f(x: sp.Matrix, xd: sp.Matrix, u: sp.Expr) -> sp.Matrix:
        arg = (C0 * x + C1 * xd)[0]
        return A0 * x + A1 * xd + B * u + E * phi(arg)

    return f


@functools.cache
def _symbolic_stage() -> dict[str, bool]:
    """(e1), (ei), (de0), (de1'), (dei') by sympy: the difference of the claimed and the derived ``e'`` vanishes."""
    A0, A1, Lm, Hm = _mat("a", 2, 2), _mat("b", 2, 2), _mat("l", 2, 1), _mat("c", 1, 2)
    B, E, C0, C1 = _mat("B", 2, 1), _mat("E", 2, 1), _mat("p", 1, 2), _mat("q", 1, 2)
    u, k = sp.symbols("u k")
    phi = sp.Function("phi")
    f = _lure_f(A0, A1, B, E, C0, C1, phi)
    zi, zid, zih, zp, zph, zphd, zpp = (_vec(s) for s in ("zi", "zid", "zih", "zp", "zph", "zphd", "zpp"))

    def block(e: sp.Matrix, ed: sp.Matrix, a: sp.Expr, gain: sp.Expr, eh: sp.Matrix) -> sp.Matrix:
        dv = (C0 * e + C1 * ed)[0]
        return A0 * e + A1 * ed + E * (phi(a) - phi(a - dv)) - gain * eh

    a_i = (C0 * zi + C1 * zid)[0]
    e, ed, eh = zi - zph, zid - zphd, zih - zp
    out = {}
    # (ei), i >= 2: z_i' - z_{i-1}'(t + h), the same input u on both sides
    derived = (f(zi, zid, u) - k * (zih - zp)) - (f(zph, zphd, u) - k * (zp - zpp))
    out["(ei)"] = sp.expand(derived - (block(e, ed, a_i, k, eh) + k * (zp - zpp))) == sp.zeros(2, 1)
    # (e1): z_0 = x, x'(t + h) = f(x(t + h), x(t + h - delta), u)
    derived = (f(zi, zid, u) - k * (zih - zp)) - f(zph, zphd, u)
    out["(e1)"] = sp.expand(derived - block(e, ed, a_i, k, eh)) == sp.zeros(2, 1)

    def F(x: sp.Matrix, xd: sp.Matrix, uu: sp.Expr, y: sp.Expr) -> sp.Matrix:
        return f(x, xd, uu) + Lm * (y - (Hm * x)[0])

    # (de0): zhat_0' = F(zhat_0, ..., y), y = H x(t - tau); z_0' = x'(t - tau) = f(x(t - tau), ...)
    xt, xtd = _vec("xt"), _vec("xtd")
    derived = F(zp, zpp, u, (Hm * xt)[0]) - f(xt, xtd, u)
    e0, e0d = zp - xt, zpp - xtd
    claimed = (A0 - Lm * Hm) * e0 + A1 * e0d + E * (phi((C0 * zp + C1 * zpp)[0]) - phi((C0 * xt + C1 * xtd)[0]))
    out["(de0)"] = sp.expand(derived - claimed) == sp.zeros(2, 1)
    # (de1'): zhat_1' - zhat_0'(t + H), y(t + H) = H x(t + H - tau) = H (zhat_0(t + H) - e~_0(t + H))
    e0H = _vec("e0H")
    derived = (F(zi, zid, u, (Hm * zi)[0]) - k * (zih - zp)) - F(zph, zphd, u, (Hm * (zph - e0H))[0])
    out["(de1')"] = sp.expand(derived - (block(e, ed, a_i, k, eh) + Lm * Hm * e0H)) == sp.zeros(2, 1)
    # (dei'): the predictors i - 1 >= 1 see h(zhat_{i-1}) = H zhat_{i-1}: the correction cancels
    derived = (F(zi, zid, u, (Hm * zi)[0]) - k * (zih - zp)) - (F(zph, zphd, u, (Hm * zph)[0]) - k * (zp - zpp))
    out["(dei')"] = sp.expand(derived - (block(e, ed, a_i, k, eh) + k * (zp - zpp))) == sp.zeros(2, 1)
    return out


def _residual(name: str) -> dict[str, float]:
    """Residual of the stage DDE along a simulated Section VI loop (saved right derivatives) and the slope bound."""
    ex = get_example(name)
    design = ex.design
    dyn = stage_dynamics(design)
    s = design.system.structure
    assert s is not None
    hp = design.spacing
    dt = hp / max(1, round(hp / 0.02))
    res = simulate(design, ex.x_history, ex.z_history, T=12.0, h=dt / 2, save_dt=dt, save_derivative=True)
    dt = float(res.t[1] - res.t[0])
    B, S, n = res.x.shape
    Y = res.raw.y.reshape(B, S, -1, n)
    dY = res.dy.reshape(B, S, -1, n)
    kH, kd = int(round(hp / dt)), int(round(design.system.delays[0] / dt))
    first = 2 if dyn.kind == "output" else 1  # column of z_1 (zhat_1) in Y
    worst, slope = 0.0, 0.0
    for i in range(first, Y.shape[2]):
        lo = max(kd, kH)
        sl = slice(lo, S - kH)
        e = Y[0, sl, i] - Y[0, lo + kH : S, i - 1]
        de = dY[0, sl, i] - dY[0, lo + kH : S, i - 1]
        ed = Y[0, lo - kd : S - kH - kd, i] - Y[0, lo - kd + kH : S - kd, i - 1]
        eh = Y[0, lo - kH : S - 2 * kH, i] - Y[0, lo : S - kH, i - 1]
        a = Y[0, sl, i] @ s.C[0].T + Y[0, lo - kd : S - kH - kd, i] @ s.C[1].T
        dv = e @ s.C[0].T + ed @ s.C[1].T
        w = np.sin(a) - np.sin(a - dv)
        rhs = e @ s.A[0].T + ed @ s.A[1].T + w @ s.E.T - design.gain * eh
        if i > first:
            rhs = rhs + design.gain * (Y[0, sl, i - 1] - Y[0, lo + kH : S, i - 2])
        elif dyn.kind == "output":  # (de1'): + L H e~_0(t + H), e~_0 = zhat_0 - x(t - tau)
            k_tau = int(round(design.tau / dt))
            t0 = np.arange(lo, S - kH) + kH
            e0 = np.where(
                (t0 >= k_tau)[:, None], Y[0, np.minimum(t0, S - 1), 1] - Y[0, np.maximum(t0 - k_tau, 0), 0], np.nan
            )
            rhs = rhs + e0 @ dyn.first_coupling.T
            keep = np.isfinite(rhs).all(axis=1)
            de, rhs = de[keep], rhs[keep]
        scale = max(1.0, float(np.max(np.abs(Y[0]))))
        worst = max(worst, float(np.max(np.abs(de - rhs))) / scale)
        slope = max(slope, float(np.max(np.abs(w) - np.abs(dv))))
    return {"relative_residual": worst, "max_|w|-|dv|": slope}


@obligation(
    "cascade.stage",
    SRC + ", Step 0 (stage_dde)",
    "(e1)/(ei) for a Lur'e plant: e_i' = A_0 e_i + A_1 e_i(t - delta) + E [phi(a_i) - phi(a_i - Dv_i)] - k e_i(t - h) "
    "+ k e_{i-1}(t), e_0 = 0, Dv_i = C_0 e_i + C_1 e_i(t - delta): the input u cancels",
    "sympy with generic 2 x 2 matrices, an undefined phi and the predictor equations (sq'); the residual along the "
    "simulated pendulum-s1 loop (saved right derivatives) and |w| <= |Dv| (the slope bound of sin)",
)
def stage() -> Finding:
    sym = _symbolic_stage()
    num = _residual("pendulum-s1")
    ev = {"sympy": {k: sym[k] for k in ("(e1)", "(ei)")}, **num}
    if sym["(e1)"] and sym["(ei)"] and num["relative_residual"] < 1e-6 and num["max_|w|-|dv|"] <= 1e-12:
        return verified(
            "the stage-error DDE follows symbolically; along pendulum-s1 its residual is "
            f"{num['relative_residual']:.2g} (relative to max |z|) and the increment obeys the slope bound",
            ev,
            certified=True,
        )
    return unchecked("the stage-error DDE did not check", ev)


@obligation(
    "cascade.stage_output",
    SRC + ", Step 0 (stage_dde)",
    "(de0): e~_0' = (A_0 - L H) e~_0 + A_1 e~_0(t - delta) + E w_0; (de1'): e~_1' = [block] + L H e~_0(t + H); "
    "(dei'): e~_i' = [block] + K e~_{i-1}(t), for the Luenberger observer F = f + L (y - H x)",
    "sympy (generic matrices, undefined phi); the residual along the simulated pendulum-o1 loop",
)
def stage_output() -> Finding:
    sym = _symbolic_stage()
    num = _residual("pendulum-o1")
    ev = {"sympy": {k: sym[k] for k in ("(de0)", "(de1')", "(dei')")}, **num}
    if sym["(de0)"] and sym["(de1')"] and sym["(dei')"] and num["relative_residual"] < 1e-6:
        return verified(
            "(de0), (de1'), (dei') follow symbolically; along pendulum-o1 the residual is "
            f"{num['relative_residual']:.2g}",
            ev,
            certified=True,
        )
    return unchecked("the output-feedback error DDEs did not check", ev)


# --------------------------------------------------------------------------------------------------
# Steps 1-4
# --------------------------------------------------------------------------------------------------


def _random_slope_response(block, slopes: np.ndarray, hold: float, step: float, T: float, history: History):
    """The block under piecewise-constant slopes ``slopes[b, j]`` on ``[j hold, (j + 1) hold)`` (batch ``b``)."""
    A0T, C0T, ET = block.A[0].T, block.C[0].T, block.E.T
    ADT = np.concatenate(list(block.A[1:]), axis=1).T
    CDT = np.concatenate(list(block.C[1:]), axis=1).T

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        j = min(int(t / hold), slopes.shape[1] - 1)
        flat = lagged[0].reshape(y.shape[0], -1)
        v = y @ C0T + flat @ CDT
        return y @ A0T + flat @ ADT + (slopes[:, j : j + 1] * v) @ ET

    return solve_dde(rhs, history, T, [Lag(block.delays)], h=step)


@obligation(
    "cascade.kernel",
    SRC + ", Step 1",
    "a block certificate ||y(t)|| <= c e^{-mu t} ||y_0||_c (every slope signal in the box) bounds the fundamental "
    "solution X(t, 0) as well, so that variation of constants (Hale & Verduyn Lunel 1993, Sec. 6.2) gives the gain",
    "the certified S1 stage block (m = 5): 64 random piecewise-constant slope signals in [-1, 1] (hold 0.25), the "
    "history 0 ramped to a unit vector over one step at 0 (the continuous histories whose limit is X), T = 30",
)
def kernel() -> Finding:
    design, cert = certified_design("pendulum-s1", 5)
    stage_b = cert.stage
    assert stage_b is not None
    block = stage_dynamics(design).block
    rng = np.random.default_rng(_SEED)
    B, step, T, hold = 64, 0.01, 30.0, 0.25
    slopes = rng.uniform(-1.0, 1.0, (B, int(T / hold) + 1))
    slopes[: B // 4] = np.sign(slopes[: B // 4])  # bang-bang ones too
    v = rng.standard_normal((B, 2))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    r = max(block.delays)
    knots = np.array([-r, -step, 0.0])
    values = np.stack([np.zeros_like(v), np.zeros_like(v), v], axis=1)
    res = _random_slope_response(block, slopes, hold, step, T, PiecewiseLinearHistory(knots, values))
    ratio = np.linalg.norm(res.y, axis=-1) / (stage_b.c * np.exp(-stage_b.rate * res.t))[None, :]
    worst = float(np.max(ratio))
    ev = {"c": stage_b.c, "mu": stage_b.rate, "max_ratio": worst, "signals": B, "T": T}
    if worst <= 1.0:
        return verified(
            f"the ramped fundamental solutions stay below c e^(-mu t) (max ratio {worst:.3g}; c = {stage_b.c:.4g}, "
            f"mu = {stage_b.rate:.4g}) under every sampled slope signal; the variation-of-constants formula is the "
            "cited theorem",
            ev,
            certified=False,
        )
    return unchecked(f"a ramped fundamental solution exceeds the block bound (ratio {worst:.4g})", ev)


@obligation(
    "cascade.gain",
    SRC + ", Step 2",
    "int_0^t c ||G|| e^{-mu (t - s)} e^{-nu s} ds <= c ||G|| e^{-nu t} / (mu - nu) for 0 < nu < mu: the block is "
    "ISS w.r.t. its input in |.|_nu with gain c ||G|| / (mu - nu)",
    "sympy: the integral in closed form, and bound minus integral = c ||G|| e^{-mu t} / (mu - nu) >= 0",
)
def gain() -> Finding:
    t, s, c, G, nu, d = sp.symbols("t s c G nu delta", positive=True)
    mu = nu + d  # mu > nu
    integrand = c * G * sp.exp(-mu * (t - s)) * sp.exp(-nu * s)
    antiderivative = c * G * sp.exp(-mu * t + (mu - nu) * s) / (mu - nu)
    primitive = sp.simplify(sp.diff(antiderivative, s) - integrand) == 0
    integral = antiderivative.subs(s, t) - antiderivative.subs(s, 0)
    gap = c * G * sp.exp(-nu * t) / (mu - nu) - integral
    ok = primitive and sp.simplify(gap - c * G * sp.exp(-mu * t) / (mu - nu)) == 0
    if ok:
        return verified("the gap is c ||G|| e^(-mu t) / (mu - nu) >= 0 (sympy)", {"gap": str(gap)}, certified=True)
    return unchecked("the gain integral did not simplify as claimed", {"gap": str(gap)})


def _closed_form(cert: CascadeCertificate, design: StateFeedbackDesign) -> np.ndarray:
    """``C_e`` of a state-feedback certificate from the closed form of Step 3 (independent of the log-space code)."""
    assert cert.stage is not None and cert.plant is not None
    nu, c, g, m, h = cert.rate, cert.stage.c, cert.chain_gain, design.m, design.spacing
    out = np.zeros(m)
    for j in range(1, m + 1):
        out[j - 1] = sum(c * g ** (i - j) * (1 + cert.plant_gain * math.exp(nu * i * h)) for i in range(j, m + 1))
    return out


@obligation(
    "cascade.chain",
    SRC + ", Step 3",
    "E_1 <= c eps_1, E_i <= c eps_i + g E_{i-1} gives E_i <= c sum_{j <= i} g^{i-j} eps_j (state); with E_0 <= c_0' "
    "eps_0 and E_1 <= c eps_1 + g_1 E_0 (output) the e~_0 term is g^{i-1} g_1 c_0' eps_0",
    "sympy for m = 1..8; the implementation's C_e for S1 (m = 5) against the closed form with its own constants",
)
def chain() -> Finding:
    c, g, g1, c0 = sp.symbols("c g g1 c0", positive=True)
    ok = True
    for m in range(1, 9):
        eps = sp.symbols(f"eps0:{m + 1}", positive=True)
        state = [sp.Integer(0), c * eps[1]]  # E_0 = 0 (e_0 = 0)
        output = [c0 * eps[0], c * eps[1] + g1 * c0 * eps[0]]
        for i in range(2, m + 1):
            state.append(c * eps[i] + g * state[-1])
            output.append(c * eps[i] + g * output[-1])
        for i in range(1, m + 1):
            closed = c * sum(g ** (i - j) * eps[j] for j in range(1, i + 1))
            ok &= sp.expand(state[i] - closed) == 0
            ok &= sp.expand(output[i] - closed - g ** (i - 1) * g1 * c0 * eps[0]) == 0
    design, cert = certified_design("pendulum-s1", 5)
    assert isinstance(design, StateFeedbackDesign)
    closed = _closed_form(cert, design)
    rel = float(np.max(np.abs(cert.C_e - closed) / closed))
    ev = {"sympy_m_1_to_8": ok, "C_e": cert.C_e, "closed_form": closed, "max_relative_difference": rel}
    if ok and rel < 1e-9:
        return verified(
            f"the recursion solves to the closed form (sympy, m = 1..8); S1's C_e agrees with it to {rel:.1g}",
            ev,
            certified=True,
        )
    return unchecked("the chain recursion or the implementation disagrees with the closed form", ev)


@obligation(
    "cascade.growth",
    SRC + ", Step 4",
    "||x(t)|| <= e^{lambda_0 t} ||x_0||_c for the plant with u = 0, lambda_0 = max(0, max mu_2(A_0 + E Theta C_0) "
    "+ sum_j max ||A_j + E Theta C_j||) over the sector vertices (Gronwall with the logarithmic norm)",
    "the open-loop pendulum (delta = 1 and 2) from 64 random Fourier histories over [0, 4] (the longest d)",
)
def growth() -> Finding:
    from seqpred_verify.certificates import growth_bound

    rng = np.random.default_rng(_SEED)
    worst, lam = {}, {}
    for name in ("pendulum-s1", "pendulum-s2"):
        design = get_example(name).design
        dde = open_loop_dde(design.system)
        lam[name] = growth_bound(dde)
        f = design.system.f
        hist = random_histories(rng, 64, 2, design.system.max_delay, 1.0)

        def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple, f=f) -> np.ndarray:
            return f(y, lagged[0], np.zeros((y.shape[0], 1)))

        res = solve_dde(rhs, hist, 4.0, [Lag(design.system.delays)], h=0.005)
        past = -np.linspace(0.0, design.system.max_delay, 401)
        x0 = np.linalg.norm(hist(past), axis=-1).max(axis=1)
        ratio = np.linalg.norm(res.y, axis=-1) / (x0[:, None] * np.exp(lam[name] * res.t)[None, :])
        worst[name] = float(ratio.max())
    ev = {"lambda_0": lam, "max_ratio": worst}
    if max(worst.values()) <= 1.0:
        return verified(
            f"every sampled open-loop solution stays below e^(lambda_0 t) ||x_0||_c (lambda_0 = {lam}; max ratio "
            f"{max(worst.values()):.3g})",
            ev,
            certified=False,
        )
    return unchecked("an open-loop solution exceeds the Gronwall bound", ev)


# --------------------------------------------------------------------------------------------------
# Step 5 on simulated loops
# --------------------------------------------------------------------------------------------------


def _compose_check(name: str, m: int, T: float, batch: int) -> dict[str, float]:
    design, cert = certified_design(name, m)
    rng = np.random.default_rng(_SEED)
    R = design.window + design.spacing
    xh = random_histories(rng, batch, 2, R, 1.0)
    zh = random_histories(rng, batch, 2 * design.blocks, R, 0.5)
    data = loop_errors(design, xh, zh, T)
    lhs = data.x + data.e.sum(axis=-1)
    bound = np.stack([cert.bound(data.t, data.x0[b], data.eps[b]) for b in range(batch)])
    coarse = cert.C * np.exp(-cert.rate * data.t)[None, :] * (data.x0 + data.eps.sum(axis=1))[:, None]
    zb = cert.C_z * np.exp(-cert.rate * data.t)[None, :] * (data.x0 + data.eps.sum(axis=1))[:, None]
    stage_b = cert.stage
    assert stage_b is not None
    first = 1 if design.kind == "output" else 0  # the column of e_1
    stage_ratio = data.e[:, :, first] / (
        stage_b.c * np.exp(-stage_b.rate * data.t)[None, :] * data.eps[:, first : first + 1]
    )
    late = data.t >= T / 2
    rate = -np.log(lhs[:, -1] / lhs[:, late][:, 0]) / (data.t[-1] - data.t[late][0])
    out = {
        "max_ratio_bound": float(np.max(lhs / bound)),
        "max_ratio_C_bound": float(np.max(lhs / coarse)),
        "max_ratio_predictor_bound": float(np.nanmax(data.z / zb[:, :, None])),
        "max_ratio_stage1_bound": float(np.max(stage_ratio)) if design.kind == "state" else math.nan,
        "measured_rate_min": float(np.min(rate)),
        "certified_rate": cert.rate,
        "log10_C": cert.log10_C,
    }
    if design.kind == "output":  # e~_1 is driven by e~_0: its own bound is the observer's e~_0 one
        assert cert.observer is not None
        obs = cert.observer
        e0 = data.e[:, :, 0]
        tau = design.tau
        bound0 = max(1.0, obs.c) * np.exp(-obs.rate * np.maximum(data.t - tau, 0.0))[None, :] * data.eps[:, :1]
        out["max_ratio_observer_bound"] = float(np.nanmax(e0 / bound0))
    return out


@obligation(
    "cascade.compose",
    SRC + ", Step 5",
    "||x(t)|| + sum_b ||e_b(t)|| <= e^{-nu t} (C_x ||x_0||_c + sum_b C_e[b] eps_b) <= C e^{-nu t} (||x_0||_c + sum_b "
    "eps_b), and ||z_i(t)|| <= C_z e^{-nu t} (...) ((zm), (zm2))",
    "simulated S1 (m = 5, T = 40) and O1 (m = 20, T = 30) loops from 4 random nonzero Fourier histories each (plant "
    "and every predictor / the observer): every ratio to the bounds <= 1, the first block's own bound (c_s, mu_s; "
    "S1) and the observer's (O1) too, and the measured decay rate over [T/2, T] at least nu",
)
def compose() -> Finding:
    s1 = _compose_check("pendulum-s1", 5, 40.0, 4)
    o1 = _compose_check("pendulum-o1", 20, 30.0, 4)
    ev = {"S1_m5": s1, "O1_m20": o1}
    ratios = [
        s1["max_ratio_bound"], s1["max_ratio_C_bound"], s1["max_ratio_predictor_bound"], s1["max_ratio_stage1_bound"],
        o1["max_ratio_bound"], o1["max_ratio_C_bound"], o1["max_ratio_predictor_bound"], o1["max_ratio_observer_bound"],
    ]  # fmt: skip
    rates_ok = s1["measured_rate_min"] >= s1["certified_rate"] and o1["measured_rate_min"] >= o1["certified_rate"]
    if max(ratios) <= 1.0 and rates_ok:
        return verified(
            "the composed bound, the block bounds and the predictor bound hold on every simulated trajectory "
            f"(largest ratio {max(ratios):.3g}; the first-block bound on S1: {s1['max_ratio_stage1_bound']:.3g}); the "
            f"measured decay rates ({s1['measured_rate_min']:.3g}, {o1['measured_rate_min']:.3g}) exceed the "
            f"certified ({s1['certified_rate']:.3g}, {o1['certified_rate']:.3g})",
            ev,
            certified=False,
        )
    return unchecked("a simulated trajectory exceeds a composed bound (a contradiction to report)", ev)


# --------------------------------------------------------------------------------------------------
# Section VI
# --------------------------------------------------------------------------------------------------


@functools.cache
def section6_scan(name: str) -> MScan:
    """:func:`~seqpred_verify.certificates.scan_m` of a Section VI design (cached)."""
    command = f"python -m seqpred_verify.certificates switching {name} --m {{m}}"
    return scan_m(get_example(name).design, command=command)


def witness_mp(block: LureDDE, omega: float, digits: int = 50) -> float:
    """Spectral radius of the block's ``G(i omega)`` (:mod:`seqpred_verify.certificates.rates`) in ``digits``-digit
    arithmetic (mpmath), from the block's matrices: an evaluation independent of the numpy one."""
    with mpmath.workdps(digits):
        w = mpmath.mpf(omega)
        mid = [(mpmath.mpf(a) + mpmath.mpf(b)) / 2 for a, b in zip(block.sector_min, block.sector_max, strict=True)]
        rad = [(mpmath.mpf(b) - mpmath.mpf(a)) / 2 for a, b in zip(block.sector_min, block.sector_max, strict=True)]
        lags = [mpmath.exp(-1j * w * h) for h in (0.0, *block.delays)]
        E = mpmath.matrix(block.E.tolist())
        Cs = sum(
            (lag * mpmath.matrix(c.tolist()) for lag, c in zip(lags, block.C, strict=True)),
            mpmath.zeros(*block.C[0].shape),
        )
        Ms = sum((lag * mpmath.matrix(a.tolist()) for lag, a in zip(lags, block.A, strict=True)), mpmath.zeros(block.n))
        Ms += E * mpmath.diag(mid) * Cs
        G = mpmath.diag(rad) * Cs * mpmath.inverse(1j * w * mpmath.eye(block.n) - Ms) * E
        if G.rows == 1:  # mpmath's eig returns its vectors for a 1 x 1 matrix whatever the flags
            return float(abs(G[0, 0]))
        return float(max(abs(ev) for ev in mpmath.eig(G, left=False, right=False)))


def _timeless(value: object) -> object:
    """``value`` without its wall-clock entries (key ``seconds``): the report is deterministic."""
    if isinstance(value, dict):
        return {k: _timeless(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [_timeless(v) for v in value]
    return value


def _section6(name: str) -> Finding:
    design = get_example(name).design
    cert = cascade_certificate(design)
    scan = section6_scan(name)
    ev: dict[str, object] = {
        "m": design.m,
        "verdict_at_paper_m": cert.verdict,
        "rate": cert.rate,
        "log10_C": cert.log10_C,
        "m_certified": scan.m_certified,
        "lower_limit": scan.lower_limit,
        "frozen_limit": scan.frozen_limit,
        "stated_m": scan.stated_m,
        "corrected_m": scan.corrected_m,
        "scan": _timeless([r.to_json() for r in scan.rows]),
    }
    if scan.counterexample is not None:
        ev["counterexample"] = _timeless(scan.counterexample.to_json())
    ev["obstruction_limit"] = scan.obstruction_limit
    if scan.obstruction is not None and scan.obstruction_limit is not None:
        block = stage_block(design.system, design.gain, (design.d + design.tau) / scan.obstruction_limit)
        ev["obstruction"] = scan.obstruction.to_json()
        ev["obstruction_mp50"] = witness_mp(block, scan.obstruction.omega)
    at_paper = None
    if cert.verdict != "holds":
        block = stage_block(design.system, design.gain, design.spacing)
        at_paper = switching_counterexample(
            block, command=f"python -m seqpred_verify.certificates switching {name} --m {design.m}"
        )
        ev["switching_at_paper_m"] = _timeless(at_paper.to_json())
    gap = None if scan.m_certified is None or scan.lower_limit is None else scan.m_certified - scan.lower_limit
    ev["gap"] = gap
    tail = (
        f"the cascade certifies m >= {scan.m_certified} (scanned from 1); robust lower limit m = {scan.lower_limit} "
        f"({'switching signal' if scan.counterexample is not None else 'frozen vertex'}), gap {gap}"
    )
    if "obstruction_mp50" in ev:
        tail += (
            f"; no certificate of the LMI class exists at m = {scan.obstruction_limit} (|G(i omega)| = "
            f"{ev['obstruction_mp50']:.6g} at omega = {scan.obstruction.omega:.6g}, 50 digits)"  # type: ignore[union-attr]
        )
    if cert.verdict == "holds":
        return verified(
            f"{name} at the paper's m = {design.m}: GES certified, {cert.statement}; {tail}", ev, certified=False
        )
    assert at_paper is not None
    why = (
        "a switching signal makes the stage block grow: no certificate valid for all slopes exists at this m"
        if at_paper.verdict == "violated"
        else "no destabilising switching signal was found either: the m is open"
    )
    return unchecked(f"{name} at the paper's m = {design.m}: not certified ({cert.message}); {why}; {tail}", ev)


@obligation(
    "cascade.S1",
    "Section VI, Figs. 1-2",
    "pendulum-s1 (d = 2, delta = 1, gain 1.3, m = 4) is GAS",
    "cascade_certificate at m = 4; scan_m for the certified minimal m and the switching lower limit",
)
def s1() -> Finding:
    return _section6("pendulum-s1")


@obligation(
    "cascade.S2",
    "Section VI, Figs. 3-4",
    "pendulum-s2 (d = 4, delta = 2, gain 1.3, m = 8) is GAS",
    "cascade_certificate at m = 8; scan_m for the certified minimal m and the switching lower limit",
)
def s2() -> Finding:
    return _section6("pendulum-s2")


@obligation(
    "cascade.O1",
    "Section VI, Figs. 5-6",
    "pendulum-o1 (d = tau = 1, delta = 2, gain 3.1, L = [1, 1.5], m = 20) is GAS",
    "cascade_certificate at m = 20; scan_m for the certified minimal m and the switching lower limit",
)
def o1() -> Finding:
    return _section6("pendulum-o1")


OBLIGATIONS: tuple[Obligation, ...] = (stage, stage_output, kernel, gain, chain, growth, compose, s1, s2, o1)
