"""Theorem 4 (output feedback, gain ``K = L_F + L_F L_h + eps``, condition (mo')): a counterexample.

The instance: ``x' = 0.5 x + 0.05 u(t - d)``, ``y = 10 x(t - tau)``, ``alpha = -20 x`` (delay-free loop
``x' = -0.5 x``), Luenberger observer ``F = 0.5 xhat + 0.05 u + 0.055 (y - 10 xhat)`` (error ``e' = -0.05 e``,
GES). ``F = -0.05 xhat + 0.05 u + 0.055 y`` has ``L_F = 0.055`` (certified), ``L_h = 10``, so
``K = 0.605 + eps``. The first predictor error obeys ``e~_1' = 0.5 e~_1 - K e~_1(t - H) + 0.55 e~_0(t + H)``:
with ``e~_0 -> 0`` its stability is that of ``e' = 0.5 e - K e(t - H)``, which is unstable for
eps = 0.01, d = tau = 2, m = 2 (H = 2) although m = 2 > K^2 (d + tau) = 1.513.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from seqpred_verify import ConstantHistory, linear_controller, luenberger, lure_system, output_feedback, simulate
from seqpred_verify.certificates import lipschitz_exact_linear, spectral_abscissa

from ._obligation import Finding, Obligation, obligation, refuted, unchecked
from .theorem2 import growth_rate

__all__ = ["OBLIGATIONS", "OutputCounterexample", "output_counterexample", "refute_output_claim"]

INSTANCE = {"a": 0.5, "b": 0.05, "c": 10.0, "l": 0.055, "k_c": -20.0, "eps": 0.01, "d": 2.0, "tau": 2.0, "m": 2}


@dataclass(frozen=True)
class OutputCounterexample:
    """The scalar output-feedback instance: hypotheses, bounds, error abscissa and the simulated growth."""

    L_F_certified: float
    observer_rate: float
    closed_loop_rate_no_delay: float
    gain: float
    stated_bound: float
    corrected_bound: float
    m: int
    error_abscissa: float
    simulated_growth_rate: float
    final_state_norm: float
    error_abscissa_at_corrected_m: float

    @property
    def refutes(self) -> bool:
        """Hypotheses hold, m meets (mo'), and the loop diverges at the predicted rate."""
        return (
            self.observer_rate < 0
            and self.closed_loop_rate_no_delay < 0
            and self.m > self.stated_bound
            and self.error_abscissa > 0
            and self.final_state_norm > 10.0
            and abs(self.simulated_growth_rate - self.error_abscissa) <= 0.15 * self.error_abscissa
        )

    def to_json(self) -> dict[str, object]:
        """A JSON-serialisable dict."""
        return {**self.__dict__, "refutes": self.refutes}


@functools.cache
def output_counterexample(T: float = 150.0) -> OutputCounterexample:
    """Evaluate :data:`INSTANCE` (module docstring)."""
    a, b, c, gain_obs, k_c = (INSTANCE[key] for key in ("a", "b", "c", "l", "k_c"))
    lip = lipschitz_exact_linear(np.array([[[a - gain_obs * c]]]), [np.array([[b]]), np.array([[gain_obs]])])
    system = lure_system(A0=[[a]], B=[[b]], H=[[c]], name="x' = 0.5 x + 0.05 u, y = 10 x(t - tau)")
    design = output_feedback(
        system,
        linear_controller([[k_c]]),
        luenberger(system, [gain_obs]),
        d=INSTANCE["d"],
        tau=INSTANCE["tau"],
        L_F=lip.upper,
        L_h=c,
        eps=INSTANCE["eps"],
        m=INSTANCE["m"],
    )
    stated, corrected = design.bounds
    K, H = design.gain, design.spacing
    spec = spectral_abscissa(a, [(H, -K)])
    res = simulate(design, ConstantHistory([1.0]), 0.0, T=T, h_max=0.05, blowup_threshold=1e200)
    dt = res.t[1] - res.t[0]
    sh = int(round(H / dt))
    e1 = np.abs(res.z[0, : res.t.size - sh, 1, 0] - res.z[0, sh:, 0, 0])
    t_e = res.t[: res.t.size - sh]
    late = t_e >= T / 2
    rate = growth_rate(t_e[late], e1[late], 2 * np.pi / float(np.max(np.abs(spec.rightmost.imag))))
    spec_c = spectral_abscissa(a, [((INSTANCE["d"] + INSTANCE["tau"]) / corrected.m_min, -K)])
    return OutputCounterexample(
        lip.upper,
        a - gain_obs * c,
        a + b * k_c,
        K,
        stated.value,
        corrected.value,
        design.m,
        spec.abscissa,
        rate,
        float(res.state_norm[0, -1]),
        spec_c.abscissa,
    )


@obligation(
    "th4.chain",
    "Theorem 4 (proof omitted)",
    "'a strong reminiscent of Theorem 3': with gain K = L_F + L_F L_h + eps the printed chain gives a > b under (mo')",
    "sympy: printed constants with eps_1 = (eps - K^2 H)/2 give a - b = eps - K^2 H",
)
def th4_chain() -> Finding:
    s, eps, H = sp.symbols("s epsilon H", positive=True)
    K = s + eps
    young = (eps - K**2 * H) / 2
    diff = sp.simplify(2 * (K - young) - 2 * (s + K**2 * H))
    ok = sp.simplify(diff - (eps - K**2 * H)) == 0
    point = {s: 1, eps: sp.Rational(1, 10), H: sp.Rational(4, 5)}
    if ok and diff.subs(point) < 0 and (1 + sp.Rational(1, 10)) ** 2 * sp.Rational(4, 5) < 1:
        return refuted(
            "the printed steps with gain s + eps need m > K^2 (d + tau)/eps; (mo') m > K^2 (d + tau) does "
            "not give a > b",
            {"s": 1, "eps": 0.1, "H": 0.8, "K^2 H": 0.968, "a - b": float(diff.subs(point))},
            "printed steps: m > K^2 (d+tau)/eps; correct steps: m > K(s + K)(d+tau)/eps",
            {"a_minus_b": str(diff)},
        )
    return unchecked("the symbolic check failed", {"a_minus_b": str(diff)})


def refute_output_claim(label: str, claim: str) -> Finding:
    """Refute a GAS claim under (mo') by :data:`INSTANCE`."""
    ce = output_counterexample()
    body = {
        "instance": "x' = 0.5 x + 0.05 u(t - d), y = 10 x(t - tau), alpha = -20 x, F = -0.05 xhat + 0.05 u + "
        "0.055 y (Luenberger gain 0.055)",
        **INSTANCE,
        **ce.to_json(),
    }
    if ce.refutes and ce.error_abscissa_at_corrected_m < 0:
        return refuted(
            f"{label}: m = {ce.m} > K^2 (d + tau) = {ce.stated_bound:.6g} (K = {ce.gain:.6g}) but "
            f"e~_1' = 0.5 e~_1 - K e~_1(t - 2) has spectral abscissa {ce.error_abscissa:.6g} > 0; the "
            f"simulated loop grows at {ce.simulated_growth_rate:.4g} (|x(150)| = {ce.final_state_norm:.4g})",
            body,
            f"{claim} holds with m > K(s + K)(d + tau)/eps = {ce.corrected_bound:.6g} here (error "
            f"abscissa {ce.error_abscissa_at_corrected_m:.4g} at that m)",
        )
    return unchecked(f"{label}: the instance did not refute the claim", body)


@obligation(
    "mo'",
    "Theorem 4",
    "(mo'): m > (L_F + L_F L_h + eps)^2 (d + tau), eps in (0, 1), makes (s1)-(y), (uo')-(sqo') GAS",
    "counterexample (module docstring): certified L_F (lipschitz_exact_linear), spectral abscissa of the "
    "e~_1 dynamics, simulated output-feedback loop diverging at that rate",
)
def mo_prime() -> Finding:
    return refute_output_claim("(mo')", "Theorem 4")


OBLIGATIONS: tuple[Obligation, ...] = (th4_chain, mo_prime)
