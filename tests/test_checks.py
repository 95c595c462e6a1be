"""check_assumptions on the paper's examples and on user-defined systems.

References (issue 16: independent of the package's own output):

* pendulum (pen) with J = M l^2 = 10: ``f = (x2, 0.1 u + 0.98 sin x1 - 0.05 x2(t - delta))``. (Lf): the slope
  vertex s = 1 maximises ``|(a2, 0.98 s a1 - 0.05 b2)|`` over unit a, b: ``1.0025 - 0.0396 c^2 + 0.098 c`` with
  ``c = a1 = 1``, i.e. ``1.0609 = 1.03^2`` (the y/u blocks are smaller: ``||B|| = 0.1``).
* linearised closed loops: rightmost roots of the characteristic quasi-polynomials by mpmath.findroot (a method
  independent of the package's spectral abscissa): ``s^2 + 2.5 s + 0.05 s e^{-s} + 1.52`` (pendulum-s1, A0 + B K =
  [[0, 1], [-2.5, -2.5]] plus 0.98 x1) and ``(s + 1)(s + 0.05 e^{-2 s}) + 0.52`` (pendulum-o1 observer error,
  A0 - L H + E C = [[-1, 1], [-0.52, 0]]).
* (LF') of pendulum-o1: ``max(L_x, ||L||)`` with L_x maximised over the unit circle (a 200001-point grid refined by
  Brent's method) at the slope vertex s = -1: 2.74889166251767.
* scalar linear DDEs ``x' = -a x + b x(t - r)``: decay rate ``a - W(r b e^{a r}) / r`` (Lambert W).
* Certified LMI rates are regression values (the package's output when written; the certificate is re-checked in
  numpy), bounded above independently by the exact rate of the linearisation.
"""

from __future__ import annotations

import json
import re

import mpmath
import numpy as np
import pytest
from scipy.special import lambertw

from seqpred_verify.control.design import Controller, Observer, linear_controller, state_feedback
from seqpred_verify.control.examples import get_example
from seqpred_verify.errors import InputError
from seqpred_verify.model.system import RetardedSystem
from seqpred_verify.verify.checks import check_assumptions, checks_to_json, summarize


def by_id(checks):
    ids = [c.id for c in checks]
    assert len(ids) == len(set(ids))
    return {c.id: c for c in checks}


def quasi_root(p, guess: complex) -> float:
    """The real part of the root of the quasi-polynomial ``p`` near ``guess`` (mpmath, 30 digits)."""
    with mpmath.workdps(30):
        return float(mpmath.re(mpmath.findroot(p, guess)))


def test_pendulum_s1():
    checks = by_id(check_assumptions(get_example("pendulum-s1").design))
    lf = checks["lipschitz.f"]
    assert lf.verdict == "violated" and lf.certified
    assert lf.evidence["claimed"] == 1.0
    assert lf.evidence["upper"] == pytest.approx(1.03, rel=1e-8)  # module docstring: sqrt(1.0609)
    assert 1.0 < lf.evidence["lower"] <= lf.evidence["upper"]
    pair = lf.evidence["counterexample"]
    assert pair["kind"] == "pair" and pair["ratio"] > 1.0
    a1 = checks["assumption1"]
    assert a1.verdict == "holds" and a1.certified
    exact = -quasi_root(lambda s: s**2 + 2.5 * s + 0.05 * s * mpmath.exp(-s) + 1.52, -0.87)
    assert exact == pytest.approx(0.8680395817408389, rel=1e-12)
    assert a1.evidence["exact_rate_linearised"] == pytest.approx(exact, rel=1e-8)
    assert 0 < a1.evidence["rate"] <= exact  # no certificate beats the linearisation
    assert a1.evidence["rate"] == pytest.approx(0.7773, abs=2e-3)  # regression value (Krasovskii, sin v / v sector)
    # the hypotheses: f and alpha are the structure's by construction, sin's slopes and sector analytic
    hyps = {h["id"]: (h["status"], h["method"]) for h in a1.evidence["hypotheses"]}
    assert hyps == {
        "structure.f": ("certified", "identity"),
        "structure.alpha": ("certified", "identity"),
        "phi[0].slopes": ("certified", "analytic"),
        "phi[0].sector": ("certified", "analytic"),
    }
    assert checks["assumption3"].verdict == "holds" and checks["assumption4"].verdict == "holds"
    for cid in ("zero.f", "zero.h", "zero.alpha", "lipschitz.alpha", "lipschitz.h"):
        assert checks[cid].verdict == "holds"
    assert checks["lipschitz.alpha"].evidence["upper"] == pytest.approx(25 * np.sqrt(2), rel=1e-10)  # ||(25, 25)||
    # gain 1.3 > 1.03; stated (m') 1.3^2 * 2 = 3.38 < 4; corrected k (L + k) d / eps >= 1.3 * 2.33 * 2 / 0.27
    assert checks["gain"].verdict == "holds" and checks["gain"].margin == pytest.approx(0.27, rel=1e-6)
    assert checks["bound.stated"].verdict == "holds" and checks["bound.stated"].evidence[
        "value_certified"
    ] == pytest.approx(3.38)
    corrected = checks["bound.corrected"]
    assert corrected.verdict == "violated"
    assert corrected.evidence["value_certified"] == pytest.approx(1.3 * 2.33 * 2 / 0.27, rel=1e-6)
    text = checks_to_json(tuple(checks.values()))
    assert json.loads(text)[0]["id"] == "zero.f"
    # the cascade (certificates/cascade.py, tests/test_cascade.py) certifies the paper's m = 4, the smallest: at
    # m = 3 a switching slope signal makes the stage block grow
    gas = checks["gas.certificate"]
    assert gas.verdict == "holds" and gas.certified and checks["stage.certificate"].verdict == "holds"
    assert 0 < gas.margin == gas.evidence["rate"] < checks["assumption1"].evidence["rate"]
    assert checks["m.certified"].evidence["m"] == 4 and checks["m.certified"].evidence["lower_limit"] == 3
    assert summarize(tuple(checks.values())).splitlines()[-1] == "14 holds, 2 violated, 0 inconclusive"


def test_pendulum_o1():
    checks = by_id(check_assumptions(get_example("pendulum-o1").design))
    lF = checks["lipschitz.F"]
    assert lF.verdict == "violated" and lF.evidence["claimed"] == 1.5
    assert lF.evidence["upper"] == pytest.approx(2.74889166251767, rel=1e-8)  # module docstring: grid + Brent
    a2 = checks["assumption2"]
    assert a2.verdict == "holds"
    exact = -quasi_root(lambda s: (s + 1) * (s + 0.05 * mpmath.exp(-2 * s)) + 0.52, -0.47 + 0.6j)
    assert a2.evidence["exact_rate_linearised"] == pytest.approx(exact, rel=1e-8)
    assert 0 < a2.evidence["rate"] <= exact
    assert a2.evidence["rate"] == pytest.approx(0.0282, abs=1e-3)  # regression value (slope sector [-1, 1])
    assert {h["id"] for h in a2.evidence["hypotheses"]} == {
        "structure.F",
        "structure.f",
        "structure.h",
        "phi[0].slopes",
    }
    assert all(h["status"] == "certified" for h in a2.evidence["hypotheses"])
    assert checks["assumption5"].verdict == "holds"
    # K = 3.1 is below L_F (1 + L_h) = 2 * 2.7489 even with the witnessed constants
    assert checks["gain"].verdict == "violated"
    assert checks["gain"].evidence["L_lower"] == pytest.approx(2 * 2.74889166251767, rel=1e-6)
    # the bound is then not applicable: violated, with the design's own (stated) figure 3.1^2 * 2 = 19.22 < 20
    stated = checks["bound.stated"]
    assert stated.verdict == "violated" and stated.evidence["value_design"] == pytest.approx(19.22)
    assert stated.evidence["design_claims_met"]
    # no theorem applies, yet the cascade certifies the loop at m = 20 (its rate is half the observer's)
    gas = checks["gas.certificate"]
    assert gas.verdict == "holds" and gas.certified
    observer_block = checks["stage.certificate"].evidence["observer"]
    assert gas.evidence["rate"] == pytest.approx(0.5 * observer_block["rate"], rel=1e-12)
    # the cascade's own observer search stops at rtol 1e-2: at most the assumption2 rate, and within 2 % of it
    assert (
        0.98 * checks["assumption2"].evidence["rate"]
        <= observer_block["rate"]
        <= checks["assumption2"].evidence["rate"]
    )


def lambert_rate(a: float, b: float, r: float) -> float:
    """Decay rate of ``x' = -a x + b x(t - r)`` (b > 0): the real root ``lam = a - b e^{lam r}``."""
    return a - float(lambertw(r * b * np.exp(a * r)).real) / r


def user_system(offset: float = 0.0) -> RetardedSystem:
    def f(x, xd, u):
        return -2.0 * x + 0.5 * np.tanh(xd[..., 0, :]) + u + offset

    return RetardedSystem(f=f, n=2, p=2, delays=(0.5,), h=lambda x: x[..., :1], q=1, name="user")


def test_user_system_sampling_only():
    """No structure: Lipschitz by sampling (lower only) and Assumptions 1 and 2 supported by simulation, never
    certified and never "holds"."""
    controller = Controller(lambda x: -np.tanh(x), name="alpha = -tanh x")
    system = user_system()

    def F(x, xd, u, y):  # a general observer map: f plus output injection into the first component only
        return system.f(x, xd, u) + np.concatenate([y - x[..., :1], np.zeros_like(y)], axis=-1)

    checks = by_id(check_assumptions(system, controller=controller, observer=Observer(F), n_samples=256, T=20.0))
    lf = checks["lipschitz.f"]
    # Delta f = -2 a + 0.5 s b + w: constant max(2 + 0.5, 1) = 2.5 (a, b opposite, |w| costs as much as it adds)
    assert lf.verdict == "inconclusive" and not lf.certified and np.isinf(lf.evidence["upper"])
    assert 2.4 <= lf.evidence["lower"] <= 2.5 + 1e-9
    a1 = checks["assumption1"]
    assert a1.verdict == "inconclusive" and not a1.certified and a1.evidence["simulation"] == "supported"
    assert "supported by simulation, not certified" in a1.message
    assert np.all(np.asarray(a1.evidence["final_over_initial"]) < 1e-3)
    # near 0 the loop is x' = -3 x + 0.5 x(t - 0.5): the measured rate is its exact rate (Lambert W)
    assert a1.margin == pytest.approx(lambert_rate(3.0, 0.5, 0.5), rel=1e-6)
    assert checks["assumption3"].verdict == "inconclusive"
    assert checks["assumption4"].verdict == "inconclusive"
    # e1' = -3 e1 + ..., e2' = -2 e2 + 0.5 (tanh - tanh)(t - 0.5): the slower one, x' = -2 x + 0.5 x(t - 0.5)
    a2 = checks["assumption2"]
    assert a2.verdict == "inconclusive" and not a2.certified and a2.evidence["simulation"] == "supported"
    assert a2.margin == pytest.approx(lambert_rate(2.0, 0.5, 0.5), rel=1e-6)
    assert checks["assumption5"].verdict == "inconclusive" and checks["lipschitz.F"].verdict == "inconclusive"
    json.dumps([c.to_json() for c in checks.values()])


def test_nonzero_equilibrium_is_violated():
    checks = by_id(check_assumptions(user_system(offset=0.5), n_samples=128))
    zero = checks["zero.f"]
    assert zero.verdict == "violated" and zero.evidence["value"].tolist() == [0.5, 0.5]
    assert checks["assumption4"].verdict == "inconclusive"


def test_linear_design_bounds_with_certified_constant():
    ex = get_example("linear-scalar")  # x' = x + 0.5 u, L_f = max(1, 0.5) = 1 exactly
    design = state_feedback(ex.design.system, linear_controller([[-4.0]]), d=1.0, L_f=1.0, eps=1.0, m=5)
    checks = by_id(check_assumptions(design, n_samples=128))
    assert checks["lipschitz.f"].verdict == "holds"
    assert checks["assumption1"].evidence["rate"] == pytest.approx(1.0, rel=2e-3)  # x' = x - 2 x = -x exactly
    assert checks["bound.stated"].verdict == "holds"  # (L + 1)^2 d = 4 < 5
    assert checks["bound.corrected"].verdict == "violated"  # 2 * 3 * 1 / 1 = 6 > 5


def test_bad_input():
    with pytest.raises(InputError):
        check_assumptions("pendulum")
    with pytest.raises(InputError):
        check_assumptions(user_system(), controller=lambda x: -x)


def test_alpha_output_is_checked_at_every_call():
    """Issue #18: alpha's output reached the user's f unchecked in the simulation evidence. A list is converted
    (the same verdicts as the array), another shape is an InputError naming ``alpha`` and what it returned."""
    system = user_system()
    calls = [0]

    def alpha_list(x):
        return (-np.tanh(x)).tolist()

    def alpha_shape(x):  # right on the zero check (call 1), one column too many from the simulation on
        calls[0] += 1
        u = -np.tanh(x)
        return u if calls[0] == 1 else np.concatenate([u, u], axis=-1)

    def verdicts(alpha):
        return {c.id: c.verdict for c in check_assumptions(system, controller=Controller(alpha), n_samples=64, T=8.0)}

    assert verdicts(alpha_list) == verdicts(lambda x: -np.tanh(x))
    with pytest.raises(InputError) as info:
        check_assumptions(system, controller=Controller(alpha_shape), n_samples=64, T=8.0)
    message = str(info.value)  # the first call after the zero check: the Lipschitz sampling's batch of pairs
    assert info.value.argument == "alpha" and re.search(
        r"of shape \((\d+), 2\) .*returned ndarray with shape \(\1, 4\)", message
    )


def test_non_finite_simulation_is_not_evidence_of_growth():
    """Issue #18: trajectories of x' = -x that turn NaN (f is NaN beyond |x| = 5) do not contradict decay: the
    evidence says which and when (at the first step, from the constant histories beyond 5); x' = x that turns NaN
    beyond 1e5, after growing by more than 1e3 (sweep.GROWTH), contradicts it."""

    def decaying(x, xd, u):
        return np.where(np.abs(x) > 5.0, np.nan, -x + u)

    def growing(x, xd, u):
        return np.where(np.abs(x) > 1e5, np.nan, x + u)

    zero = Controller(lambda x: 0.0 * x)
    a1 = by_id(check_assumptions(RetardedSystem(f=decaying, n=1, p=1), controller=zero, n_samples=64))["assumption1"]
    starts = np.abs(np.asarray(a1.evidence["histories"])[:, 0])
    beyond = np.flatnonzero(starts > 5.0)
    assert beyond.size and beyond.size < len(starts)  # some histories start beyond 5, some inside
    assert a1.verdict == "inconclusive" and a1.evidence["simulation"] == "not supported" and not a1.certified
    assert [e["history"] for e in a1.evidence["non_finite"]] == beyond.tolist()
    assert all(e["t"] == pytest.approx(0.01) for e in a1.evidence["non_finite"])  # the first step (h = 0.01)
    assert "not evidence of growth" in a1.message
    inside = np.asarray(a1.evidence["final_over_initial"])[starts <= 5.0]
    assert inside == pytest.approx(np.exp(-30.0), rel=1e-6)  # the others decay like e^{-t} over T = 30
    a1 = by_id(check_assumptions(RetardedSystem(f=growing, n=1, p=1), controller=zero, n_samples=64))["assumption1"]
    assert a1.verdict == "violated" and a1.evidence["simulation"] == "contradicted" and not a1.certified
    assert a1.evidence["grew"].tolist() == list(range(8))


def test_non_finite_value_at_the_origin_is_inconclusive():
    """Issue #18: f(0, 0) = NaN shows nothing about the equilibrium (inconclusive, the value in the evidence); a
    finite nonzero component beside it still shows that the origin is not an equilibrium (violated)."""

    def nan_at_origin(x, xd, u):
        return np.where(np.all(x == 0, axis=-1, keepdims=True), np.nan, -x + u)

    def nan_and_offset(x, xd, u):  # (NaN, 0.5) at the origin, finite elsewhere
        first = np.where(np.all(x == 0, axis=-1, keepdims=True), np.nan, -x[..., :1])
        return np.concatenate([first, x[..., 1:] + 0.5], axis=-1)

    zero = by_id(check_assumptions(RetardedSystem(f=nan_at_origin, n=1, p=1), n_samples=64))["zero.f"]
    assert zero.verdict == "inconclusive" and not zero.certified and np.isnan(zero.evidence["value"]).all()
    assert "not a finite number" in zero.message
    zero = by_id(check_assumptions(RetardedSystem(f=nan_and_offset, n=2, p=1), n_samples=64))["zero.f"]
    assert zero.verdict == "violated" and zero.certified and zero.evidence["norm"] == 0.5
