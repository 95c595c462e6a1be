"""Remark 2 (strict-feedback GLC systems (lts)-(lto) satisfy Assumptions 1 and 2)."""

from __future__ import annotations

import itertools

import numpy as np
import sympy as sp

from seqpred_verify.certificates import spectral_abscissa
from seqpred_verify.control.examples import strict_feedback_chain

from ._obligation import Finding, Obligation, obligation, unchecked, verified

__all__ = ["OBLIGATIONS"]

SRC = "Remark 2"


@obligation(
    "rk2.assumptions",
    SRC,
    "backstepping gives a linear u = K x making (lts) with d = 0 GES, and gains l_i "
    "giving a GES observer: Assumptions 1-2 hold, so Theorems 1 and 3 apply",
    "a claim over the whole class (GLC phi_i with state delays): not decided by computation; on the chain-3 "
    "example the loops linearised at all 2^3 slope vertices (phi_i' in {-c, c}) are checked for stability",
)
def assumptions() -> Finding:
    system, K, Lg = strict_feedback_chain(3)
    s = system.structure
    A, E, Cd = s.A[0], s.E, s.C[1]
    ctrl, obs = [], []
    for slopes in itertools.product((-1.0, 1.0), repeat=3):
        G = E @ np.diag(slopes) @ Cd
        ctrl.append(spectral_abscissa(A + s.B @ K, [(0.5, G)]).abscissa)
        obs.append(spectral_abscissa(A - Lg @ s.H, [(0.5, G)]).abscissa)
    ev = {"max_abscissa_controller_vertices": max(ctrl), "max_abscissa_observer_vertices": max(obs)}
    return unchecked(
        "Remark 2 is a claim about the whole strict-feedback class (needs high-gain/LMI arguments not "
        "given); it also invokes Theorems 1 and 3, whose conditions (m), (mo) are not established by "
        "their proofs (use the corrected bounds). On chain-3 all vertex linearisations are stable "
        f"(controller {max(ctrl):.3g}, observer {max(obs):.3g}): necessary conditions only",
        ev,
    )


@obligation(
    "rk2.sign",
    SRC,
    "the observer xhat_i' = ... - l_i (y - xhat_1) is GES for suitable l_i",
    "sympy: with '- l (y - xhat_1)' the error matrix is A + l C_1; for n = 2 it is Hurwitz iff l_1 < 0 and "
    "l_2 < 0, i.e. the gains must be the negatives of the textbook ones (as in (pob))",
)
def sign() -> Finding:
    l1, l2, lam = sp.symbols("l1 l2 lambda", real=True)
    Aerr = sp.Matrix([[l1, 1], [l2, 0]])  # A + l C for the double integrator
    poly = sp.Poly((lam * sp.eye(2) - Aerr).det(), lam)
    coeffs = poly.all_coeffs()
    ok = coeffs == [1, -l1, -l2]
    if ok:
        return verified(
            "achievable (the l_i are free) but only with negative gains: the characteristic polynomial "
            "lambda^2 - l_1 lambda - l_2 is Hurwitz iff l_1, l_2 < 0; Section VI's positive L = [1, 1.5] "
            "with this sign is unstable (see pob)",
            {"char_poly": str(poly.as_expr())},
            certified=True,
        )
    return unchecked("unexpected characteristic polynomial", {"char_poly": str(poly.as_expr())})


OBLIGATIONS: tuple[Obligation, ...] = (assumptions, sign)
