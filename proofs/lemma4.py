"""Lemma 4 (cascade of an ISS and a GAS retarded system) and its proof in the Appendix."""

from __future__ import annotations

import math

import numpy as np

from ._obligation import Finding, Obligation, obligation, refuted, unchecked, verified

__all__ = ["OBLIGATIONS", "appendix_beta"]

SRC = "Lemma 4 / Appendix"


@obligation(
    "lemma4.domains",
    "Lemma 4, statement",
    "g_1: C([-delta_2,0], R^n) x C([-delta_1,0], R^p) -> R^n and "
    "g_2: C([-delta_1,0], R^p) x C([-delta_2,0], R^n) -> R^p, with x_0 in C([-delta_1,0], R^n), "
    "e_0 in C([-delta_2,0], R^p)",
    "type check: the first argument of g_1 is x_t, of g_2 is e_t",
)
def domains() -> Finding:
    x_space, e_space = ("delta_1", "R^n"), ("delta_2", "R^p")
    printed_g1, printed_g2 = (("delta_2", "R^n"), ("delta_1", "R^p")), (("delta_1", "R^p"), ("delta_2", "R^n"))
    needed_g1, needed_g2 = (x_space, e_space), (e_space, x_space)
    if printed_g1 != needed_g1 or printed_g2 != needed_g2:
        return refuted(
            "the printed domains pair delta_2 with R^n and delta_1 with R^p, the opposite of the initial "
            "states x_0 in C([-delta_1,0], R^n), e_0 in C([-delta_2,0], R^p)",
            {"printed_g1": printed_g1, "needed_g1": needed_g1, "printed_g2": printed_g2, "needed_g2": needed_g2},
            "g_1: C([-delta_1,0], R^n) x C([-delta_2,0], R^p) -> R^n, "
            "g_2: C([-delta_2,0], R^p) x C([-delta_1,0], R^n) -> R^p (typo)",
        )
    return verified("the domains match", {}, certified=True)


@obligation(
    "lemma4.step3",
    "Appendix, (3)",
    "(3): |x_{t/2}|_c <= beta_1(|psi|_c, t/2) + gamma_1(sup |e_tau|_c), 'from (b1)'",
    "counterexample: x' = -x (no e), delta_1 = 1, psi = 1: (b1) holds with beta_1(r, t) = r e^{-t}, but "
    "|x_t|_c = e^{-(t - 1)} for t >= 1",
)
def step3() -> Finding:
    t = 2.0
    seg = math.exp(-(t / 2 - 1.0))  # sup of e^{-s} over s in [t/2 - 1, t/2]
    bound = math.exp(-t / 2)
    if seg > bound:
        return refuted(
            f"at t = {t:g}: |x_(t/2)|_c = {seg:.6g} > beta_1(1, t/2) = {bound:.6g}; (b1) bounds the point "
            "value |x(t)|, not the segment",
            {"system": "x' = -x, delta_1 = 1, psi = 1", "t": t, "segment_norm": seg, "beta_1": bound},
            "use (A') with beta-bar_1, gamma-bar_1 (Proposition 2 of [Ant23a]) in (3) and (6); the "
            "construction of beta and the conclusion of Lemma 4 are unchanged",
        )
    return unchecked("no counterexample", {})


def appendix_beta(r: float, t: np.ndarray) -> np.ndarray:
    """The Appendix's beta for x' = -x + e, e' = -e (no delays): beta_1 = beta_2 = r e^{-t}, gamma_1 = id."""
    return (r * np.exp(-t / 2) + r) * np.exp(-t / 2) + r * np.exp(-t / 2) + r * np.exp(-t)


@obligation(
    "lemma4.beta",
    "Appendix, (6)-(99)",
    "beta(r, t) = beta-bar_1(beta_1(r, t/2) + gamma_1(beta-bar_2(r, 0)), "
    "t/2) + gamma-bar_1(beta-bar_2(r, t/2)) + beta-bar_2(r, t) is of class KL and bounds |x(t)| + |e(t)|",
    "the instance x' = -x + e, e' = -e (exact solution x = e^{-t}(x_0 + e_0 t)) on 2000 random initial "
    "states and t in [0, 30]; monotonicity of beta on a grid",
)
def beta() -> Finding:
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 30.0, 3001)
    worst = -math.inf
    for x0, e0 in rng.uniform(-1.0, 1.0, (2000, 2)):
        r = max(abs(x0), abs(e0))
        if r == 0:
            continue
        sol = np.abs(np.exp(-t) * (x0 + e0 * t)) + np.abs(e0 * np.exp(-t))
        worst = max(worst, float(np.max(sol / appendix_beta(r, t))))
    grid = appendix_beta(1.0, t)
    decreasing = bool(np.all(np.diff(grid) <= 0)) and grid[-1] < 1e-6
    increasing = bool(np.all(np.diff(appendix_beta(np.linspace(0.01, 5, 50)[:, None], t[None, :5]), axis=0) > 0))
    ev = {"max_ratio": worst, "decreasing_in_t": decreasing, "increasing_in_r": increasing}
    if worst <= 1.0 and decreasing and increasing:
        return verified(
            f"the constructed beta bounds every sampled solution (max ratio {worst:.4f}) and is KL on the "
            "grid; in general the construction is KL by the monotonicity argument of the Appendix",
            ev,
            certified=False,
        )
    return unchecked("the Appendix's beta failed on the instance", ev)


OBLIGATIONS: tuple[Obligation, ...] = (domains, step3, beta)
