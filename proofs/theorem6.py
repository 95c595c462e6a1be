"""Theorem 6 (Assumptions 3-5: asymptotic observer with (LF')): the estimates under (LF') and the claim."""

from __future__ import annotations

from ._obligation import Finding, Obligation, obligation, unchecked
from .theorem3 import f1j
from .theorem4 import refute_output_claim

__all__ = ["OBLIGATIONS"]


@obligation(
    "LF'",
    "Theorem 6, proof",
    "under (LF') the estimates (f1j) and (fij) remain true",
    "(LF') bounds F uniformly in a common u, and both F in (de1')/(dei') take the same input; (f1j) as in "
    "proofs.theorem3",
)
def lf_prime() -> Finding:
    return f1j.check()


@obligation(
    "th6",
    "Theorem 6",
    "with (sqo')-(mo') the controller renders (s1)-(y) GAS under Assumptions 3-5",
    "the Theorem 4 counterexample satisfies Assumptions 3, 4 (linear GES loop) and 5 (a GES observer is GAS)",
)
def th6() -> Finding:
    return refute_output_claim("Theorem 6 with (sqo')-(mo')", "Theorem 6")


@obligation(
    "th6.mo",
    "Theorem 6",
    "with (sqo)-(mo) the controller renders (s1)-(y) GAS under Assumptions 3-5",
    "the proof reuses (de1')-(dx) of Theorem 3",
)
def th6_mo() -> Finding:
    return unchecked(
        "inherits Theorem 3: (ine1)/(ine2) are refuted and (mo) is not established; the corrected "
        "condition m > K(s+K)(d+tau)/eps gives the conclusion",
        corrected="m > K(s+K)(d+tau)/eps",
    )


OBLIGATIONS: tuple[Obligation, ...] = (lf_prime, th6, th6_mo)
