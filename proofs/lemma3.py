"""Lemma 3 (a Halanay-type ISS criterion) and its proof."""

from __future__ import annotations

import sympy as sp

from ._obligation import Finding, Obligation, obligation, refuted, unchecked, verified

__all__ = ["OBLIGATIONS"]

SRC = "Lemma 3, proof"


@obligation(
    "lemma3.decay",
    SRC,
    "V >= max{2b/(a+b) max V, 4 gamma/(a-b)} and (dotv) give V' <= -(a-b)/4 V; 2b/(a+b) < 1",
    "sympy: -a V + b (a+b)/(2b) V + (a-b)/4 V = -(a-b)/4 V; 1 - 2b/(a+b) = (a-b)/(a+b) > 0",
)
def decay() -> Finding:
    a, b, V = sp.symbols("a b V", positive=True)
    ident = sp.simplify(-a * V + b * (a + b) / (2 * b) * V + (a - b) / 4 * V + (a - b) / 4 * V) == 0
    ratio = sp.simplify(1 - 2 * b / (a + b) - (a - b) / (a + b)) == 0
    if ident and ratio:
        return verified(
            "the Razumikhin-type decay step holds exactly (a > b > 0)",
            {"identity": ident, "ratio": ratio},
            certified=True,
        )
    return unchecked("the decay step failed", {})


@obligation(
    "lemma3.alpha3",
    SRC,
    "-(a-b)/4 V(x) <= -alpha_3(|x|) with alpha_3 = (a-b)/4 alpha_2",
    "counterexample: V = x^2, alpha_1(r) = r^2/2, alpha_2(r) = 2 r^2 (alpha_1 <= V <= alpha_2), a = 2, b = 1",
)
def alpha3() -> Finding:
    a, b, x = 2.0, 1.0, 1.0
    lhs, rhs = -(a - b) / 4 * x**2, -(a - b) / 4 * 2 * x**2
    if lhs > rhs:
        return refuted(
            f"-(a-b)/4 V = {lhs:g} > -(a-b)/4 alpha_2(|x|) = {rhs:g}: V <= alpha_2 gives the wrong direction",
            {
                "V": "x^2",
                "alpha_1": "r^2/2",
                "alpha_2": "2 r^2",
                "a": a,
                "b": b,
                "x": x,
                "-(a-b)/4 V": lhs,
                "-alpha_3": rhs,
            },
            "alpha_3 = (a-b)/4 alpha_1 (from V >= alpha_1(|x|)); the conclusion of Lemma 3 is unaffected",
        )
    return unchecked("no counterexample", {})


@obligation(
    "lemma3.teel",
    SRC,
    "by Theorem 1 of Teel (1998) the system (gvt) is ISS",
    "cited result (Razumikhin-type ISS theorem); its hypotheses were checked in lemma3.decay",
)
def teel() -> Finding:
    return unchecked(
        "a cited theorem (Teel 1998, Thm 1); its hypotheses (the decay with a Razumikhin factor "
        "2b/(a+b) < 1 and the K_infinity bounds with the corrected alpha_3) are verified in lemma3.decay "
        "and lemma3.alpha3"
    )


OBLIGATIONS: tuple[Obligation, ...] = (decay, alpha3, teel)
