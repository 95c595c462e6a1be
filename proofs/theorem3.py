"""Theorem 3 (output feedback, gain ``K = L_F + L_F L_h + 1``): (f1j), (DV1), (ine1), (E1), (DV12), (ine3),
(DVi1), (ine2), (DVi2), (zm2) and the condition (mo).

Write ``s = L_F + L_F L_h`` and ``H = (d + tau)/m``. The instances are those of :mod:`proofs.theorem1` with
``L -> A_eff`` and ``k -> K``, realised by scalar plants with observers:

* derivative instance: ``x' = -x + 0.5 u``, ``y = x(t - tau)``, ``F = -0.5 xhat - 0.5 y + 0.5 u`` (``L_F = 0.5``,
  ``L_h = 1``, ``s = 1``, the Luenberger observer with gain -0.5), ``zhat_0 = x(t - tau)`` exactly, so
  ``e~_1' = -e~_1 - 2 e~_1(t - H)``;
* Halanay instance: ``x' = 0.8 x + 0.1 u``, ``y = 9 x(t - tau)``, ``F = -0.1 xhat + 0.1 y + 0.1 u`` (``L_F = 0.1``,
  ``L_h = 9``, ``s = 1``, observer error ``-0.1 e``: GES), ``alpha = -10 x``; ``e~_1' = 0.8 e~_1 - 2 e~_1(t - H)``,
  ``H = 0.24`` (``m > 4 (d + tau)``).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from seqpred_verify import ConstantHistory, linear_controller, luenberger, lure_system, output_feedback
from seqpred_verify.control.theorems import output_bounds, output_stage_constants

from ._obligation import Finding, Obligation, obligation, refuted, unchecked, verified
from .theorem1 import (
    derivative_instance,
    first_crossing,
    halanay_instance,
    random_chain,
    simulated_derivative_integral,
)

__all__ = ["OBLIGATIONS"]

SRC = "Theorem 3, proof"
HAL = {"L_F": 0.1, "L_h": 9.0, "A": 0.8, "K": 2.0, "H": 0.24}


def _sampler(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Random data of the output-feedback steps: vectors, segment sup, constants, an F-difference obeying (f1j)."""
    e, eh, e0, ep = (rng.standard_normal((n, 3)) for _ in range(4))
    ne, ne0 = np.linalg.norm(e, axis=1), np.linalg.norm(e0, axis=1)
    seg = ne * (1 + rng.exponential(1.0, n))
    LF, Lh = rng.uniform(0.0, 3.0, n), rng.uniform(0.0, 3.0, n)
    K = LF + LF * Lh + rng.uniform(0.0, 1.0, n)
    young = rng.uniform(0.05, 2.0, n)
    g = rng.standard_normal((n, 3))
    g *= ((LF * seg + LF * Lh * ne + LF * Lh * ne0) * rng.uniform(0, 1, n) / np.linalg.norm(g, axis=1))[:, None]
    return {"e": e, "eh": eh, "e0": e0, "ep": ep, "seg": seg, "LF": LF, "Lh": Lh, "K": K, "young": young, "g": g}


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _nrm(a: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a, axis=-1)


def _chain_finding(label: str, lines: list, why: str, seed: int) -> Finding:
    slack = random_chain(lines, _sampler, seed=seed)
    if slack >= -1e-12:
        return verified(f"{label}: {why}", {"min_step_slack": slack, "samples": 4000}, certified=True)
    return unchecked(f"{label}: a step failed on a random instance", {"min_step_slack": slack})


@obligation(
    "f1j",
    SRC,
    "(f1j): |F(zhat^1_t, u, h(zhat_1)) - F(zhat^0_{t+H}, u, y(t+H))| <= L_F |e~^1_t|_c + "
    "L_F L_h |e~_1(t)| + L_F L_h |e~_0(t+H)| (and (fij) without the e~_0 term)",
    "(LF') with the common input, (Lh), and the triangle inequality |zhat_1 - x(t-tau+H)| <= |e~_1| + "
    "|e~_0(t+H)|, checked on 4000 random vector triples",
)
def f1j() -> Finding:
    lines = [
        lambda e, eh, ep, Lh, **_: Lh * _nrm(e - ep),  # |h(zhat_1) - h(x)| with zhat_1 = e, zhat_0(t+H) = eh, x = ep
        lambda e, eh, ep, Lh, **_: Lh * _nrm(e - eh) + Lh * _nrm(eh - ep),
    ]
    return _chain_finding("(f1j)", lines, "the only step is the triangle inequality (the inputs u coincide)", 2)


@obligation(
    "DV1",
    SRC,
    "(DV1): V~_1' <= 2L_F|e~_1||e~^1_t|_c + 2L_F L_h|e~_1|^2 + 2L_F L_h|e~_1||e~_0(t+H)| - "
    "2K e~_1^T e~_1(t-H) <= -2K|e~_1|^2 + 2K|e~_1||e~_1 - e~_1(t-H)| + 2(L_F + L_F L_h) max|e~_1|^2 + "
    "eps_1|e~_1|^2 + (L_F L_h)^2/eps_1 |e~_0(t+H)|^2",
    "each line >= the previous on 4000 random instances obeying (f1j)",
)
def dv1_out() -> Finding:
    lines = [
        lambda e, eh, e0, g, K, **_: 2 * _dot(e, g) - 2 * K * _dot(e, eh),
        lambda e, eh, e0, seg, LF, Lh, K, **_: (
            2 * LF * _nrm(e) * seg + 2 * LF * Lh * _nrm(e) ** 2 + 2 * LF * Lh * _nrm(e) * _nrm(e0) - 2 * K * _dot(e, eh)
        ),
        lambda e, eh, e0, seg, LF, Lh, K, young, **_: (
            -2 * K * _nrm(e) ** 2
            + 2 * K * _nrm(e) * _nrm(e - eh)
            + 2 * (LF + LF * Lh) * seg**2
            + young * _nrm(e) ** 2
            + (LF * Lh) ** 2 / young * _nrm(e0) ** 2
        ),
    ]
    return _chain_finding("(DV1)", lines, "Cauchy-Schwarz, |e~_1| <= |e~^1_t|_c and Young with eps_1 > 0", 3)


@obligation(
    "DVi1",
    SRC,
    "(DVi1): V~_i' <= ... <= -2K|e~_i|^2 + 2K|e~_i||e~_i - e~_i(t-H)| + 2(L_F + L_F L_h) "
    "max|e~_i|^2 + eps_1|e~_i|^2 + K^2/eps_1 |e~_{i-1}|^2",
    "each line >= the previous on 4000 random instances obeying (fij)",
)
def dvi1_out() -> Finding:
    lines = [
        lambda e, eh, ep, seg, LF, Lh, K, **_: (
            2 * LF * _nrm(e) * seg + 2 * LF * Lh * _nrm(e) ** 2 - 2 * K * _dot(e, eh) + 2 * K * _dot(e, ep)
        ),
        lambda e, eh, ep, seg, LF, Lh, K, young, **_: (
            -2 * K * _nrm(e) ** 2
            + 2 * K * _nrm(e) * _nrm(e - eh)
            + 2 * (LF + LF * Lh) * seg**2
            + young * _nrm(e) ** 2
            + K**2 / young * _nrm(ep) ** 2
        ),
    ]
    return _chain_finding("(DVi1)", lines, "Cauchy-Schwarz and Young with eps_1 > 0", 4)


def _ine_like(label: str, stage: int) -> Finding:
    """(ine1) / (ine2) on the derivative instance (s = 1, K = 2, H = 0.1, d = tau = 0.5, m = 10)."""
    LF, Lh, K, d, tau, m = 0.5, 1.0, 2.0, 0.5, 0.5, 10
    s = LF + LF * Lh
    inst = derivative_instance(s, K, (d + tau) / m, K)
    system = lure_system(A0=[[-s]], B=[[LF]], H=[[Lh]], name="x' = -x + 0.5 u, y = x(t - tau)")
    design = output_feedback(
        system, linear_controller([[-1.0]]), luenberger(system, [-LF]), d=d, tau=tau, L_F=LF, L_h=Lh, gain=K, m=m
    )
    zh = ConstantHistory([0.0 if j <= stage - 1 else 1.0 for j in range(m + 1)])  # zhat_0..zhat_m
    sim = simulated_derivative_integral(design, zh, stage + 1)
    ce = {
        "plant": "x' = -x + 0.5 u(t - d), y = x(t - tau), F = -0.5 xhat - 0.5 y + 0.5 u (L_F = 0.5, L_h = 1), "
        "alpha = -x, K = L_F + L_F L_h + 1 = 2, d = tau = 0.5, m = 10 (> K^2 (d + tau) = 4)",
        "history": "zhat_0 = x(t - tau) (e~_0 = 0), "
        + (f"e~_1 = 0, e~_{stage}" if stage == 2 else "e~_1")
        + " = 1 on [-H, 0]",
        "t": inst.h,
        **inst.to_json(),
        "simulated_integral": sim,
    }
    if inst.integral > inst.printed_bound and abs(sim - inst.integral) <= 1e-6:
        return refuted(
            f"{label}: int_0^H |e~_{stage}'| = {inst.integral:.6g} > (L_F + L_F L_h + 1) H max = "
            f"{inst.printed_bound:.6g} (simulated loop {sim:.6g}); by (f1j)/(fij) |e~'| <= "
            "(L_F + L_F L_h + K) max|e~| + ..., not K max",
            ce,
            f"int |e~_{stage}'| <= H (L_F + L_F L_h + K) max|e~_{stage}| + "
            + ("H L_F L_h max|e~_0(t + H + .)|" if stage == 1 else "H K max|e~_(i-1)|"),
        )
    return unchecked(f"{label}: the instance did not separate the bounds", ce)


@obligation(
    "ine1",
    SRC,
    "(ine1): |e~_1(t) - e~_1(t-H)| <= K H max_{[-delta-2H,0]}|e~_1| + L_F L_h H "
    "max_{[-H,0]}|e~_0(t+H+.)|, K = L_F + L_F L_h + 1",
    "closed form on the scalar instance e~_1' = -e~_1 - 2 e~_1(t - 0.1), cross-checked on the simulated "
    "output-feedback loop (luenberger, output_feedback, simulate)",
)
def ine1() -> Finding:
    return _ine_like("(ine1)", 1)


@obligation(
    "ine2",
    SRC,
    "(ine2): |e~_i(t) - e~_i(t-H)| <= K H max|e~_i| + K H max_{[-H,0]}|e~_{i-1}|",
    "as (ine1) for stage 2 with e~_1 = 0",
)
def ine2() -> Finding:
    return _ine_like("(ine2)", 2)


def _hal(stage: int) -> tuple[dict[str, float], object, object, object]:
    LF, Lh, H = HAL["L_F"], HAL["L_h"], HAL["H"]
    stated = output_stage_constants(LF, Lh, 1.0, H * 5, H * 5, 10, 0.0, stage, "stated")  # d = tau = 1.2, m = 10
    corrected = output_stage_constants(LF, Lh, 1.0, H * 5, H * 5, 10, 0.0, stage, "corrected")
    inst = halanay_instance(HAL["A"], HAL["K"], H, stated.a, stated.b)
    ce = {
        "plant": "x' = 0.8 x + 0.1 u(t - d), y = 9 x(t - tau), F = -0.1 xhat + 0.1 y + 0.1 u (L_F = 0.1, L_h = 9, "
        "observer error e' = -0.1 e), alpha = -10 x (GES), K = 2, d = tau = 1.2, m = 10 (> K^2 (d + tau) = 9.6)",
        "history": f"e~_{stage} = -1 on [-delta-2H, -0.001], linear to e_0 at 0; e~_0 = 0"
        + (", e~_1 = 0" if stage == 2 else ""),
        "t": H,
        **inst.to_json(),
        "eps_1": stated.young,
    }
    return ce, stated, corrected, inst


def _dv12_like(label: str, stage: int) -> Finding:
    ce, stated, corrected, inst = _hal(stage)
    corr = halanay_instance(HAL["A"], HAL["K"], HAL["H"], 2 * (HAL["K"] - max(corrected.young, 0.0)), corrected.b)
    ce = {**ce, "corrected_rhs": corr.rhs, "corrected_excess": corr.excess}
    if inst.excess > 0 and corr.excess <= 1e-9:
        return refuted(
            f"{label}: at t = H, V~' = {inst.dV:.6g} > -a V~ + b max V~ = {inst.rhs:.6g} with the printed "
            f"a = {stated.a:.6g}, b = {stated.b:.6g} (the e~_0 / e~_(i-1) terms vanish); with b = "
            f"{corrected.b:.6g} it holds",
            ce,
            "V~_i' <= -2(K - eps_1) V~_i + 2(s + K(s + K)H) max V~_i + c max|input|^2, s = L_F + L_F L_h, "
            "eps_1 = (eps - K(s + K)H)/2",
            certified=False,
        )
    return unchecked(f"{label}: the instance did not violate the printed inequality", ce)


@obligation(
    "E1",
    SRC,
    "(E1): 2K|e~_1||e~_1 - e~_1(t-H)| <= 2K^2 H max|e~_1|^2 + c_2 max|e~_0(t+H+.)|^2 + eps_1|e~_1|^2",
    "Halanay instance e~_1' = 0.8 e~_1 - 2 e~_1(t - 0.24), e~_0 = 0, at t = H (scipy solve_ivp)",
)
def e1_out() -> Finding:
    ce, stated, _, inst = _hal(1)
    K, H = HAL["K"], HAL["H"]
    lhs = 2 * K * abs(inst.e_h) * abs(inst.e_h - inst.e0)
    rhs = 2 * K**2 * H * inst.window_max**2 + stated.young * inst.e_h**2
    ce = {**ce, "E1_lhs": lhs, "E1_rhs": rhs}
    if lhs > rhs:
        return refuted(
            f"(E1): 2K|e~_1||e~_1 - e~_1(t-H)| = {lhs:.6g} > {rhs:.6g}; the factor K^2 H comes from the refuted (ine1)",
            ce,
            "2K|e~_1||e~_1 - e~_1(t-H)| <= 2K(s + K)H max|e~_1|^2 + c_2 max|e~_0|^2 "
            "+ eps_1|e~_1|^2, c_2 = K^2 (L_F L_h)^2 H^2 / eps_1",
            certified=False,
        )
    return unchecked("(E1): the instance did not violate it", ce)


@obligation(
    "DV12",
    SRC,
    "(DV12): V~_1' <= -2(K - eps_1) V~_1 + 2[L_F + L_F L_h + K^2 H] max V~_1 + c_3 "
    "max|e~_0(t+H+.)|^2, eps_1 = (1 - K^2 H)/2",
    "Halanay instance (module docstring) at t = H; the corrected constants from "
    "seqpred_verify.control.theorems.output_stage_constants",
)
def dv12() -> Finding:
    return _dv12_like("(DV12)", 1)


@obligation(
    "DVi2",
    SRC,
    "(DVi2): V~_i' <= -2(K - eps_1) V~_i + 2(L_F + L_F L_h + K^2 H) max V~_i + c_4 max|e~_{i-1}|^2",
    "Halanay instance for stage 2 with e~_1 = 0",
)
def dvi2() -> Finding:
    return _dv12_like("(DVi2)", 2)


@obligation(
    "ine3",
    SRC,
    "(ine3): (mo) and eps_1 = (1 - K^2 (d+tau)/m)/2 give 2(K - eps_1) > 2(L_F + L_F L_h + K^2 (d+tau)/m)",
    "sympy: with the printed constants a - b = 1 - K^2 H, positive exactly under (mo)",
)
def ine3() -> Finding:
    s, H = sp.symbols("s H", positive=True)
    K = s + 1
    young = (1 - K**2 * H) / 2
    diff = sp.simplify(2 * (K - young) - 2 * (s + K**2 * H))
    ok = sp.simplify(diff - (1 - K**2 * H)) == 0
    if ok:
        return verified(
            "the implication (mo) => (ine3) holds for the printed constants (a - b = 1 - K^2 H); the "
            "constants themselves rest on the refuted (ine1)/(ine2)",
            {"a_minus_b": str(diff)},
            certified=True,
        )
    return unchecked("(ine3) did not simplify", {"a_minus_b": str(diff)})


@obligation(
    "mo",
    "Theorem 3",
    "(mo): m > (L_F + L_F L_h + 1)^2 (d + tau) makes the closed loop GAS",
    "the printed chain needs it ((ine3)); the corrected chain needs m > K(s + K)(d + tau); exact stability "
    "limits of e' = mu e - K e(t - H), |mu| <= s, searched for a counterexample",
)
def mo() -> Finding:
    ratios = []
    for s in (0.1, 0.5, 1.0, 2.0, 5.0):
        K = s + 1
        ratios.append(K * K * min(first_crossing(s * np.exp(1j * phi), K) for phi in np.linspace(0, np.pi, 721)))
    return unchecked(
        "the printed proof reaches (mo) only through the refuted (ine1)/(ine2); the corrected proof needs "
        "m > K(L_F + L_F L_h + K)(d + tau). No counterexample among normal linear error dynamics with "
        f"|mu| = s (K^2 H* >= {min(ratios):.4g} > 1); whether (mo) suffices in general is open",
        {"min_K2_Hstar_by_s": dict(zip(("0.1", "0.5", "1", "2", "5"), ratios, strict=True))},
    )


@obligation(
    "mo.corrected",
    "Theorem 3 / 4 (corrected)",
    "Corrected: b = 2(s + K(s+K)H), eps_1 = (eps - K(s+K)H)/2 give a > b and eps_1 > 0 <=> "
    "m > K(s+K)(d+tau)/eps, K = s + eps; seqpred_verify.control.theorems agrees",
    "sympy identity a - b = eps - K(s+K)H, and output_bounds / output_stage_constants on a grid",
)
def mo_corrected() -> Finding:
    s, eps, H = sp.symbols("s epsilon H", positive=True)
    K = s + eps
    g = K * (s + K)
    young = (eps - g * H) / 2
    ident = sp.simplify(2 * (K - young) - 2 * (s + g * H) - (eps - g * H)) == 0
    worst, agree = 0.0, True
    for LF in (0.1, 0.5, 1.5, 2.7489):
        for Lh in (0.5, 1.0, 9.0):
            for e in (0.05, 0.5, 1.0):
                for m in (1, 5, 20, 100, 1000):
                    sv = LF + LF * Lh
                    bnd = {b.kind: b for b in output_bounds(LF, Lh, e, 1.0, 1.0, m)}
                    expect = (sv + e) * (2 * sv + e) * 2.0 / e
                    worst = max(worst, abs(bnd["corrected"].value - expect) / expect)
                    for st in (1, 2):
                        agree &= (
                            output_stage_constants(LF, Lh, e, 1.0, 1.0, m, 2.0, st, "corrected").valid
                            == bnd["corrected"].met
                        )
    ev = {"identity": ident, "theorems_rel_error": worst, "valid_iff_met": agree}
    if ident and worst <= 1e-12 and agree:
        return verified(
            "the corrected output chain gives a > b exactly when m > K(s+K)(d+tau)/eps; "
            "seqpred_verify.control.theorems.output_bounds/output_stage_constants implement it",
            ev,
            certified=True,
        )
    return unchecked("the corrected output constants or seqpred_verify.control.theorems disagree", ev)


@obligation(
    "zm2",
    SRC,
    "(zm2): zhat_m(t) = x(t + d) + sum_{j=0}^{m} e~_{m-j}(t + j H), so u = alpha(x(t) + v~(t)) "
    "with v~(t) = sum_j e~_{m-j}(t - d + j H)",
    "sympy telescoping with symbolic functions for m = 1..8 (zhat_0 = e~_0 + x(t - tau), H = (d + tau)/m)",
)
def zm2() -> Finding:
    t, d, tau = sp.symbols("t d tau", positive=True)
    ok = True
    x = sp.Function("x")
    for m in range(1, 9):
        z = [sp.Function(f"zh{i}") for i in range(m + 1)]
        H = (d + tau) / m

        def e(i: int, s: sp.Expr, z: list = z, H: sp.Expr = H) -> sp.Expr:
            return z[0](s) - x(s - tau) if i == 0 else z[i](s) - z[i - 1](s + H)

        ok &= sp.simplify(sp.expand(x(t + d) + sum(e(m - j, t + j * H) for j in range(m + 1)) - z[m](t))) == 0
        ok &= sp.simplify(sp.expand(z[m](t - d) - x(t) - sum(e(m - j, t - d + j * H) for j in range(m + 1)))) == 0
    if ok:
        return verified("(zm2) telescopes (sympy, m = 1..8)", {"m_checked": 8}, certified=True)
    return unchecked("(zm2) failed", {})


OBLIGATIONS: tuple[Obligation, ...] = (
    f1j,
    dv1_out,
    ine1,
    e1_out,
    dv12,
    ine3,
    dvi1_out,
    ine2,
    dvi2,
    mo,
    mo_corrected,
    zm2,
)

assert math.isclose(HAL["L_F"] * (1 + HAL["L_h"]), 1.0) and math.isclose(HAL["L_F"] * (HAL["L_h"] - 1), HAL["A"])
