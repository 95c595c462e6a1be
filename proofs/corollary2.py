"""Corollary 2 (pointwise state delay, output feedback (sqo''), condition (mo''))."""

from __future__ import annotations

from ._obligation import Finding, Obligation, obligation, verified
from .theorem4 import refute_output_claim

__all__ = ["OBLIGATIONS"]


@obligation(
    "mo''",
    "Corollary 2",
    "(mo''): m > (L_F + L_F L_h + eps)^2 (d + tau), 0 < eps <= 1, makes (s5)-(y') with (sqo'') GAS",
    "the Theorem 4 counterexample is of the form (s5)-(y')",
)
def mo_second() -> Finding:
    return refute_output_claim("(mo'')", "Corollary 2")


@obligation(
    "cor2.eps",
    "Corollary 2",
    "eps in (0, 1] (Theorem 4 states (0, 1); Corollary 1 states (0, 1))",
    "eps = 1 is Theorem 3's gain and condition (mo); (0, 1] is the union of Theorems 3 and 4",
)
def eps_range() -> Finding:
    return verified(
        "not an inconsistency: eps = 1 gives the gain L_F + L_F L_h + 1 and (mo) of Theorem 3, so "
        "Corollary 2 covers Theorems 3 and 4 together (Corollary 1 could likewise allow eps = 1)",
        {"eps=1": "Theorem 3", "eps in (0,1)": "Theorem 4"},
        certified=True,
    )


OBLIGATIONS: tuple[Obligation, ...] = (mo_second, eps_range)
