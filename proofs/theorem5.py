"""Theorem 5 (Assumptions 3-4: state Lipschitz, ISS stabilisability): (diff1), (diff2) and the claim."""

from __future__ import annotations

import sympy as sp

from ._obligation import Finding, Obligation, obligation, unchecked, verified
from .theorem2 import refute_state_claim

__all__ = ["OBLIGATIONS"]

SRC = "Theorem 5, proof"


@obligation(
    "diff1",
    SRC,
    "(diff1), (diff2): |f(z^i_t, alpha(z_m(t-d+i d/m))) - "
    "f(z^{i-1}_{t+d/m}, alpha(z_m(t-d+i d/m)))| <= L_f |e^i_t|_c by Assumption 3",
    "sympy: both f take u at the same time t - d + i d/m (so (Lff), uniform in u, applies); the numerical "
    "residual of (e1)/(ei) is checked in proofs.theorem1 (obligation e1)",
)
def diff1() -> Finding:
    t, d, m, i = sp.symbols("t d m i", positive=True)
    same = sp.simplify((t - d + i * d / m) - ((t + d / m) - d + (i - 1) * d / m)) == 0
    if same:
        return verified(
            "the inputs coincide, so only the state Lipschitz constant of (Lff) enters", {"same": same}, certified=True
        )
    return unchecked("the input times differ", {})


@obligation(
    "th5",
    "Theorem 5",
    "with (sq')-(m') the controller renders (s1) GAS under Assumptions 3-4",
    "the Theorem 2 counterexample satisfies Assumptions 3 (L_f = 1) and 4 (a linear GES loop is ISS)",
)
def th5() -> Finding:
    return refute_state_claim("Theorem 5 with (sq')-(m')", "Theorem 5")


@obligation(
    "th5.m",
    "Theorem 5",
    "with (sq)-(m) the controller renders (s1) GAS under Assumptions 3-4",
    "the proof reuses (v1)-(dx1) of Theorem 1 unchanged",
)
def th5_m() -> Finding:
    return unchecked(
        "inherits Theorem 1: the reused steps (e1cs)/(dv1') are refuted and (m) is not established; the "
        "corrected condition m > (L_f+1)(2L_f+1)d (with (diff1)) gives the conclusion",
        corrected="m > k(L_f+k)d/eps, k = L_f + eps",
    )


OBLIGATIONS: tuple[Obligation, ...] = (diff1, th5, th5_m)
