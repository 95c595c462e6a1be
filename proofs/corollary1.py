"""Corollary 1 (pointwise state delay, (sq3), condition (m''))."""

from __future__ import annotations

from ._obligation import Finding, Obligation, obligation
from .theorem2 import refute_state_claim

__all__ = ["OBLIGATIONS"]


@obligation(
    "m''",
    "Corollary 1",
    "(m''): m > (L_f+eps)^2 d, eps in (0, 1), makes (s4) with (sq3) GAS",
    "the Theorem 2 counterexample is of the form (s4) (its delayed argument enters with coefficient 0)",
)
def m_second() -> Finding:
    return refute_state_claim("(m'')", "Corollary 1")


OBLIGATIONS: tuple[Obligation, ...] = (m_second,)
