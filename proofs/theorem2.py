"""Theorem 2 (gain ``k = L_f + eps``, condition (m')): its omitted proof and a counterexample to its claim.

With gain ``k = L_f + eps`` the printed chain of Theorem 1 gives Halanay's ``a - b = 2(eps - k^2 d/m)``,
so even the printed steps need ``m > k^2 d / eps``, not (m') ``m > k^2 d``. The claim itself is false:
for ``f = J x + B u`` (``J`` the rotation generator, ``L_f = 1``) the error ``e_1`` obeys the autonomous
``e_1' = J e_1 - k e_1(t - d/m)``, unstable once ``d/m`` exceeds ``pi / (2 (1 + k))``; with eps = 0.1,
d = 1.6 and m = 2 > 1.21 * 1.6 = 1.936 it is unstable and the closed loop diverges.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from seqpred_verify import ConstantHistory, linear_controller, lure_system, simulate, state_feedback
from seqpred_verify.certificates import lipschitz_exact_linear, spectral_abscissa

from ._obligation import Finding, Obligation, obligation, refuted, unchecked

__all__ = [
    "OBLIGATIONS",
    "LinearCounterexample",
    "linear_state_counterexample",
    "growth_rate",
    "J",
    "J_INSTANCE",
    "state_instances",
    "refute_state_claim",
]

J = np.array([[0.0, 1.0], [-1.0, 0.0]])
J_INSTANCE = {
    "A0": J,
    "B": np.array([[0.0], [1.0]]),
    "K": np.array([[0.0, -2.0]]),
    "L_f": 1.0,
    "eps": 0.1,
    "d": 1.6,
    "m": 2,
}
SCALAR_INSTANCE = {
    "A0": np.array([[0.5]]),
    "B": np.array([[0.5]]),
    "K": np.array([[-2.0]]),
    "L_f": 0.5,
    "eps": 0.1,
    "d": 2.5,
    "m": 1,
}


def growth_rate(t: np.ndarray, norm: np.ndarray, window: float) -> float:
    """Least-squares slope of ``log max_window norm`` against the window centres (the envelope's growth rate)."""
    dt = t[1] - t[0]
    w = max(1, int(round(window / dt)))
    starts = np.arange(0, norm.size - w + 1, w)
    peaks = np.array([norm[s : s + w].max() for s in starts])
    centres = t[starts] + window / 2
    return float(np.polyfit(centres, np.log(peaks), 1)[0])


@dataclass(frozen=True)
class LinearCounterexample:
    """A linear plant ``x' = A0 x + B u(t - d)``, ``alpha = K x``, that meets a stated bound but is not GAS."""

    L_f_certified: float
    closed_loop_abscissa_no_delay: float
    gain: float
    stated_bound: float
    corrected_bound: float
    m: int
    error_abscissa: float
    error_abscissa_converged: bool
    simulated_growth_rate: float
    final_state_norm: float
    m_corrected: int
    error_abscissa_at_corrected_m: float
    final_state_norm_at_corrected_m: float

    @property
    def refutes(self) -> bool:
        """The hypotheses hold, m meets the stated bound, and the loop diverges at the predicted rate."""
        return (
            self.closed_loop_abscissa_no_delay < 0
            and self.m > self.stated_bound
            and self.error_abscissa > 0
            and self.error_abscissa_converged
            and abs(self.simulated_growth_rate - self.error_abscissa) <= 0.15 * self.error_abscissa
            and self.final_state_norm > 10.0
        )

    def to_json(self) -> dict[str, object]:
        """A JSON-serialisable dict."""
        return {**self.__dict__, "refutes": self.refutes}


def linear_state_counterexample(
    A0: np.ndarray,
    B: np.ndarray,
    K: np.ndarray,
    L_f: float,
    eps: float,
    d: float,
    m: int,
    T: float = 60.0,
    h_max: float = 0.01,
    simulate_corrected: bool = True,
) -> LinearCounterexample:
    """Check the instance: certified L_f, Assumption 1, the bounds, the spectral abscissa of
    ``e_1' = A0 e_1 - k e_1(t - d/m)``, the simulated divergence (x(s) = e_1, z = 0) and the corrected m.

    With ``simulate_corrected`` the loop at the corrected m is simulated too (else its final norm is nan).
    """
    n = A0.shape[0]
    lip = lipschitz_exact_linear(A0[None], [B])
    system = lure_system(A0=A0, B=B, name="linear counterexample")
    design = state_feedback(system, linear_controller(K), d=d, L_f=L_f, eps=eps, m=m)
    stated, corrected = design.bounds
    k, hp = design.gain, design.spacing
    spec = spectral_abscissa(A0, [(hp, -k * np.eye(n))])
    x0 = np.eye(n)[0]
    res = simulate(design, ConstantHistory(x0), 0.0, T=T, h_max=h_max, blowup_threshold=1e200)
    dt = res.t[1] - res.t[0]
    sh = int(round(hp / dt))
    e1 = np.linalg.norm(res.z[0, : res.t.size - sh, 0] - res.x[0, sh:], axis=-1)
    t_e = res.t[: res.t.size - sh]
    late = t_e >= T / 2
    window = 2 * np.pi / max(float(np.max(np.abs(spec.rightmost.imag))), 0.5)
    rate = growth_rate(t_e[late], e1[late], window)
    m_c = corrected.m_min
    design_c = state_feedback(system, linear_controller(K), d=d, L_f=L_f, eps=eps, m=m_c)
    spec_c = spectral_abscissa(A0, [(d / m_c, -k * np.eye(n))])
    final_c = (
        float(simulate(design_c, ConstantHistory(x0), 0.0, T=T, blowup_threshold=1e200).state_norm[0, -1])
        if simulate_corrected
        else float("nan")
    )
    return LinearCounterexample(
        lip.upper,
        spectral_abscissa(A0 + B @ K).abscissa,
        k,
        stated.value,
        corrected.value,
        m,
        spec.abscissa,
        spec.converged,
        rate,
        float(res.state_norm[0, -1]),
        m_c,
        spec_c.abscissa,
        final_c,
    )


@obligation(
    "th2.chain",
    "Theorem 2 (proof omitted)",
    "'The proof is almost identical to that of Theorem 1': the "
    "printed chain with gain L_f + eps gives Halanay's a > b under (m') m > (L_f+eps)^2 d",
    "sympy: the printed constants a = 2k, b = 2(L_f + k^2 d/m) give a - b = 2(eps - k^2 d/m); a parameter "
    "point meeting (m') with a < b",
)
def th2_chain() -> Finding:
    L, eps, d, m = sp.symbols("L_f epsilon d m", positive=True)
    k = L + eps
    diff = sp.simplify(2 * k - 2 * (L + k**2 * d / m))
    ok = sp.simplify(diff - 2 * (eps - k**2 * d / m)) == 0
    point = {L: 1, eps: sp.Rational(1, 10), d: sp.Rational(8, 5), m: 2}
    meets = bool(2 > (point[L] + point[eps]) ** 2 * point[d])
    value = diff.subs(point)
    if ok and meets and value < 0:
        return refuted(
            "with gain L_f + eps the printed steps give a - b = 2(eps - (L_f+eps)^2 d/m): they need "
            "m > (L_f+eps)^2 d/eps, and (m') does not imply a > b",
            {"L_f": 1, "eps": 0.1, "d": 1.6, "m": 2, "(L_f+eps)^2 d": 1.936, "a - b": float(value)},
            "printed steps: m > (L_f+eps)^2 d/eps; correct steps: m > (L_f+eps)(2L_f+eps) d/eps",
            {"a_minus_b": str(diff)},
        )
    return unchecked("the symbolic check of the printed chain failed", {"a_minus_b": str(diff)})


@functools.cache
def state_instances() -> tuple[LinearCounterexample, LinearCounterexample]:
    """The rotation instance and the scalar instance, evaluated once per process."""
    return (
        linear_state_counterexample(**J_INSTANCE),
        linear_state_counterexample(**SCALAR_INSTANCE, T=200.0, h_max=0.05, simulate_corrected=False),
    )


def refute_state_claim(label: str, claim: str) -> Finding:
    """Refute a GAS claim under (m') by the rotation instance (and, as evidence, a scalar instance)."""
    ce, scalar = state_instances()
    body = {
        "plant": "x' = J x + B u(t - d), J = [[0, 1], [-1, 0]], B = [0, 1]^T, alpha = -2 x_2 (J + BK has "
        "eigenvalue -1 twice), L_f = max(|J|, |B|) = 1",
        **{k: v for k, v in J_INSTANCE.items() if k in ("eps", "d", "m")},
        **ce.to_json(),
        "scalar_instance": {"plant": "x' = 0.5 x + 0.5 u(t - 2.5), alpha = -2x, eps = 0.1, m = 1", **scalar.to_json()},
    }
    if ce.refutes and scalar.refutes and ce.L_f_certified <= 1 + 1e-9 and ce.error_abscissa_at_corrected_m < 0:
        return refuted(
            f"{label}: m = 2 > {ce.stated_bound:.6g} but e_1' = J e_1 - 1.1 e_1(t - 0.8) has spectral "
            f"abscissa {ce.error_abscissa:.6g} > 0; the simulated loop grows at "
            f"{ce.simulated_growth_rate:.4g} (|x(60)| = {ce.final_state_norm:.4g}). With the corrected "
            f"m = {ce.m_corrected} the error "
            f"abscissa is {ce.error_abscissa_at_corrected_m:.4g} and |x(60)| = "
            f"{ce.final_state_norm_at_corrected_m:.3g}",
            body,
            f"{claim} holds with m > (L_f+eps)(2L_f+eps) d/eps (seqpred_verify.control.theorems, corrected)",
        )
    return unchecked(f"{label}: the instance did not refute the claim", body)


@obligation(
    "m'",
    "Theorem 2",
    "(m'): m > (L_f+eps)^2 d, eps in (0, 1), makes (s1), (u')-(sq') GAS",
    "counterexample: spectral abscissa of the autonomous e_1 dynamics (certificates.spectral) and the "
    "simulated closed loop (lure_system, state_feedback, simulate) diverging at that rate; Lipschitz "
    "constant certified by certificates.lipschitz",
)
def m_prime() -> Finding:
    return refute_state_claim("(m')", "Theorem 2")


OBLIGATIONS: tuple[Obligation, ...] = (th2_chain, m_prime)
