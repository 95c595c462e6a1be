"""Section VI (the pendulum): the paper's constants, the observer sign, and which theorem each design meets.

Constants certified with :mod:`seqpred_verify.certificates.lipschitz` on the Lur'e structure of
:func:`seqpred_verify.control.examples.pendulum`. Observer sign: (pob) prints ``- L (y - xhat_1)``, whose error is
``(A + L C) e + G_0``; the text's (err) has ``A - L C`` (the package's :func:`~seqpred_verify.luenberger`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from fractions import Fraction as Fr
from typing import Any

import numpy as np

from seqpred_verify import get_example, simulate
from seqpred_verify.certificates import LipschitzBound, lipschitz_bounds, lipschitz_exact_linear, spectral_abscissa
from seqpred_verify.control.design import Observer, output_feedback
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum
from seqpred_verify.control.theorems import output_bounds, state_bounds

from ._obligation import Finding, Obligation, obligation, refuted, unchecked, verified

__all__ = ["OBLIGATIONS", "certified_constants"]

SRC = "Section VI"
L_OBS = np.array([1.0, 1.5])
CY = np.array([[1.0, 0.0]])


@functools.cache
def certified_constants() -> tuple[LipschitzBound, LipschitzBound]:
    """(L_f in (Lf), L_F in (LF') for F = f + L (y - x_1)) of the pendulum with delta = 1, certified brackets."""
    s = pendulum(1.0).structure
    lf = lipschitz_bounds(s.A, s.C, s.E, s.B, s.slope_min, s.slope_max, variant="full", n_samples=512, n_starts=2)
    A_obs = np.array(s.A, copy=True)
    A_obs[0] = s.A[0] - np.outer(L_OBS, CY[0])
    lF = lipschitz_bounds(
        A_obs, s.C, s.E, L_OBS[:, None], s.slope_min, s.slope_max, variant="observer", n_samples=512, n_starts=2
    )
    return lf, lF


def _lip_finding(label: str, bound: LipschitzBound, claimed: float, corrected: str) -> Finding:
    check = bound.to_check(label, claimed=claimed)
    ev: Mapping[str, Any] = {
        "lower": bound.lower,
        "upper": bound.upper,
        "certified": bound.certified,
        "exact": bound.exact,
        "claimed": claimed,
    }
    if check.verdict == "violated":
        return refuted(
            f"{label}: the claimed {claimed:g} is below the witnessed ratio {bound.lower:.6g} "
            f"(certified bracket [{bound.lower:.6g}, {bound.upper:.6g}])",
            {**ev, "witness": bound.witness},
            corrected,
        )
    return unchecked(f"{label}: {check.message}", ev)


@obligation(
    "s6.Lf",
    SRC,
    "'the pendulum system (pen) is GLC with a Lipschitz constant L_f = 1'",
    "certificates.lipschitz.lipschitz_bounds (sampling, LipSDP, vertex enumeration) in the norm of (Lf)",
)
def lf() -> Finding:
    return _lip_finding("L_f", certified_constants()[0], 1.0, "L_f = g/l + zeta/(M l^2) = 0.98 + 0.05 = 1.03")


@obligation(
    "s6.LF",
    SRC,
    "'F in (pob) is GLC with a Lipschitz constant L_F = 1.5' (L = [1, 1.5]^T)",
    "lipschitz_bounds in the norm of (LF') for F = f + L (y - x_1) (either sign of L gives the same constant)",
)
def lF() -> Finding:
    return _lip_finding("L_F", certified_constants()[1], 1.5, "L_F = 2.7489 (certified), so L_F + L_F L_h = 5.4978")


@obligation("s6.Lh", SRC, "'h is GLC with L_h = 1' (y = x_1(t - tau))", "lipschitz_exact_linear of C = [1, 0]")
def lh() -> Finding:
    b = lipschitz_exact_linear(CY[None])
    if b.exact and abs(b.upper - 1.0) < 1e-9:
        return verified("L_h = 1 exactly", {"upper": b.upper}, certified=True)
    return unchecked("L_h not certified", {"upper": b.upper})


def _vertex_abscissae(A0: np.ndarray) -> list[float]:
    """Spectral abscissae of e' = (A0 + E s C0) e + A_1 e(t - 2) at the slope vertices s = -1, 1."""
    s = pendulum(2.0).structure
    return [spectral_abscissa(A0 + slope * s.E @ s.C[0], [(2.0, s.A[1])]).abscissa for slope in (-1.0, 1.0)]


def _paper_sign_observer() -> Observer:
    f = pendulum(2.0).f

    def F(x: np.ndarray, xd: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        return f(x, xd, u) - (y - x[..., :1]) * L_OBS

    return Observer(F=F, name="(pob) as printed: - L (y - xhat_1)")


@obligation(
    "pob",
    SRC,
    "(pob): F = A xhat + B u + g_0 - L (y - xhat_1), with error dynamics (err) "
    "e' = (A - L C) e + G_0 exponentially stable for L = [1, 1.5]^T",
    "e = x - xhat gives e' = (A + L C) e + G_0 for the printed F; spectral abscissae of the error "
    "linearised at the slope vertices s = +-1 of sin, both signs; the O1 loop simulated with the printed sign",
)
def pob() -> Finding:
    s = pendulum(2.0).structure
    LC = np.outer(L_OBS, CY[0])
    printed, text = _vertex_abscissae(s.A[0] + LC), _vertex_abscissae(s.A[0] - LC)
    ex = get_example("pendulum-o1")
    des = ex.design
    design = output_feedback(
        des.system,
        des.controller,
        _paper_sign_observer(),
        d=des.d,
        tau=des.tau,
        L_F=des.L_F,
        L_h=des.L_h,
        gain=des.gain,
        m=des.m,
    )
    res = simulate(design, ex.x_history, ex.z_history, T=20.0, save_dt=0.5)
    grew = bool(res.blown_up[0]) or float(res.state_norm[0, -1]) > 1e3
    ce = {
        "A + LC": (s.A[0] + LC).tolist(),
        "abscissa_printed_sign_at_s=-1,1": printed,
        "abscissa_A-LC_at_s=-1,1": text,
        "O1_printed_sign_blown_up": bool(res.blown_up[0]),
        "O1_printed_sign_max_|x|": float(np.nanmax(res.state_norm[0])),
    }
    if min(printed) > 0 and max(text) < 0 and grew:
        return refuted(
            f"with the printed '- L (y - xhat_1)' the error matrix is A + L C: abscissa "
            f"{min(printed):.4g} > 0 at both slope vertices (O1 diverges); with + L (y - xhat_1) it is "
            f"{max(text):.4g} < 0",
            ce,
            "F = A xhat + B u + g_0 + L (y - xhat_1) (seqpred_verify.luenberger), giving (err)",
        )
    return unchecked("the observer-sign check did not separate", ce)


@obligation(
    "s6.arith",
    SRC,
    "m = 4 > 1.3^2 x 2; m = 8 for d = 4; 3.1 = L_F + L_F L_h + 0.1 with L_F = 1.5, L_h = 1; m = 20 > 3.1^2 x 2",
    "exact rational arithmetic",
)
def arith() -> Finding:
    checks = {
        "4 > 1.3^2*2": 4 > Fr(13, 10) ** 2 * 2,
        "8 > 1.3^2*4": 8 > Fr(13, 10) ** 2 * 4,
        "3.1 = 1.5+1.5*1+0.1": Fr(31, 10) == Fr(3, 2) + Fr(3, 2) + Fr(1, 10),
        "20 > 3.1^2*2": 20 > Fr(31, 10) ** 2 * 2,
        "1.3 = 1 + 0.3": Fr(13, 10) == 1 + Fr(3, 10),
    }
    if all(checks.values()):
        return verified("the printed arithmetic is right (with the paper's constants)", checks, certified=True)
    return unchecked("an arithmetic claim is false", checks)


@obligation(
    "s6.A1",
    SRC,
    "u = -25(x_1 + x_2) renders (pen) without input delay GES (Assumption 1)",
    "necessary condition: the loop linearised at the slope vertices of sin has negative spectral abscissa; "
    "global GES needs a Lyapunov-Krasovskii certificate, not computed here",
)
def a1() -> Finding:
    s = pendulum(1.0).structure
    values = {
        f"delta={dl:g}": [
            spectral_abscissa(s.A[0] + s.B @ PENDULUM_ALPHA + sl * s.E @ s.C[0], [(dl, s.A[1])]).abscissa
            for sl in (-1.0, 1.0)
        ]
        for dl in (1.0, 2.0)
    }
    return unchecked(
        "global exponential stability of the nonlinear retarded loop is not decided by a finite "
        "computation here; the linearisations at both slope vertices are stable (abscissae "
        f"{values})",
        values,
    )


@obligation(
    "s6.err",
    SRC,
    "with L = [1, 1.5]^T (and the sign of (err)) the observer error is exponentially stable",
    "necessary condition: spectral abscissae of the error at the slope vertices (delta = 2)",
)
def err() -> Finding:
    s = pendulum(2.0).structure
    vals = _vertex_abscissae(s.A[0] - np.outer(L_OBS, CY[0]))
    return unchecked(
        f"the error linearised at both slope vertices is stable (abscissae {vals}); a global certificate "
        "(LK functional/LMI) is not computed here",
        {"abscissae": vals},
    )


def _state_design(name: str) -> Finding:
    ex = get_example(name)
    des = ex.design
    lf_up = certified_constants()[0].upper
    paper = {b.kind: b for b in state_bounds(1.0, 0.3, des.d, des.m)}
    cert = {b.kind: b for b in state_bounds(lf_up, des.gain - lf_up, des.d, des.m)}
    res = simulate(des, ex.x_history, ex.z_history, T=ex.T)
    ev = {
        "gain": des.gain,
        "m": des.m,
        "d": des.d,
        "stated_bound_Lf=1": paper["stated"].value,
        "corrected_bound_Lf=1": paper["corrected"].value,
        "L_f_certified": lf_up,
        "eps_certified": des.gain - lf_up,
        "stated_bound_certified": cert["stated"].value,
        "corrected_bound_certified": cert["corrected"].value,
        "final_|x|": float(res.state_norm[0, -1]),
    }
    return unchecked(
        f"{name}: gain 1.3 is Corollary 1's with eps = 0.3 (L_f = 1) or eps = {des.gain - lf_up:.4g} "
        f"(certified L_f); m = {des.m} meets the stated (m'') (> {cert['stated'].value:.4g}), which is "
        f"refuted, and not the corrected bound (> {cert['corrected'].value:.4g}): no theorem guarantees "
        f"GAS. The simulation converges (|x({ex.T:g})| = {ev['final_|x|']:.3g}): supported, not certified",
        ev,
    )


@obligation(
    "s6.S1",
    SRC,
    "Figs. 1-2: d = 2, delta = 1, m = 4, gain 1.3: GAS by Corollary 1",
    "bounds with the stated and the certified L_f (seqpred_verify.control.theorems), simulation of pendulum-s1",
)
def s1() -> Finding:
    return _state_design("pendulum-s1")


@obligation(
    "s6.S2",
    SRC,
    "Figs. 3-4: d = 4, delta = 2, m = 8, gain 1.3: GAS by Corollary 1",
    "bounds with the stated and the certified L_f, simulation of pendulum-s2",
)
def s2() -> Finding:
    return _state_design("pendulum-s2")


@obligation(
    "s6.O1",
    SRC,
    "Figs. 5-6: d = tau = 1, delta = 2, m = 20, gain 3.1: GAS by Corollary 2",
    "bounds with the stated and the certified L_F; simulation of pendulum-o1 (observer sign of (err))",
)
def o1() -> Finding:
    ex = get_example("pendulum-o1")
    des = ex.design
    lF_up = certified_constants()[1].upper
    stated = {b.kind: b for b in output_bounds(1.5, 1.0, 0.1, des.d, des.tau, des.m)}
    res = simulate(des, ex.x_history, ex.z_history, T=60.0, save_dt=0.5)
    ev = {
        "stated_bound": stated["stated"].value,
        "corrected_bound_stated_constants": stated["corrected"].value,
        "L_F_certified": lF_up,
        "L_F+L_F*L_h_certified": 2 * lF_up,
        "gain": des.gain,
        "final_|x|": float(res.state_norm[0, -1]),
        "max_|x|": float(res.state_norm[0].max()),
    }
    return unchecked(
        f"with the paper's L_F = 1.5, m = 20 meets the refuted (mo'') but not the corrected bound "
        f"({stated['corrected'].value:.4g}); with the certified L_F = {lF_up:.5g}, L_F + L_F L_h = "
        f"{2 * lF_up:.5g} > 3.1 = gain, so eps < 0 and no theorem applies. The simulation (sign of (err)) "
        f"converges slowly (max |x| = {ev['max_|x|']:.3g}, |x(60)| = {ev['final_|x|']:.2g})",
        ev,
    )


OBLIGATIONS: tuple[Obligation, ...] = (lf, lF, lh, pob, arith, a1, err, s1, s2, o1)
