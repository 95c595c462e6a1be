"""Tests of the stage errors, the proofs' differential inequalities and the stage table on known answers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.special

from seqpred_verify import ConstantHistory, get_example, linear_controller, lure_system, simulate, state_feedback
from seqpred_verify.analysis.envelope import fit_envelope
from seqpred_verify.analysis.stages import (
    check_increment_estimate,
    check_stage_inequalities,
    check_stage_inequality,
    exact_stage_rates,
    jacobians_at_origin,
    stage_errors,
)
from seqpred_verify.analysis.table import format_stage_table, stage_table
from seqpred_verify.errors import InputError

# linear-scalar: x' = x + 0.5 u, alpha = -4 x, d = 1, m = 5, gain 2  =>  e_1' = e_1 - 2 e_1(t - 0.2)
H, GAIN = 0.2, 2.0
LAMBERT_RATE = -(1.0 + scipy.special.lambertw(-GAIN * H * np.exp(-H), 0).real / H)  # s = a + W(b tau e^{-a tau})/tau


def _run(design, x_hist, z_hist, T, h_max=0.01):
    kw = dict(T=T, save_dt=h_max, save_derivative=True)
    main = simulate(design, x_hist, z_hist, h_max=h_max, **kw)
    ref = simulate(design, x_hist, z_hist, h=main.raw.h / 2, **kw)
    return main, stage_errors(main, ref)


@pytest.fixture(scope="module")
def linear():
    ex = get_example("linear-scalar")
    return ex, *_run(ex.design, ex.x_history, ex.z_history, ex.T)


def test_lambert_reference_is_the_dominant_root():
    lam = -LAMBERT_RATE
    assert abs(lam - 1.0 + GAIN * np.exp(-lam * H)) < 1e-12
    assert 1.9 < LAMBERT_RATE < 2.0


def test_exact_rate_of_linear_scalar_matches_lambert_w(linear):
    ex = linear[0]
    rates = exact_stage_rates(ex.design)
    assert abs(rates.rate(1) - LAMBERT_RATE) < 1e-8
    assert abs(rates.jacobians[0, 0, 0] - 1.0) < 1e-9


def test_fitted_rate_of_e1_within_a_few_percent_of_lambert_w(linear):
    _, _, errors = linear
    fit = fit_envelope(errors.t, errors.norm(1)[0], floor=10.0 * errors.uncertainty(1)[0][0])
    assert fit.kind == "exponential"
    assert abs(fit.rate - LAMBERT_RATE) < 0.03 * LAMBERT_RATE
    assert fit.t_end > 8.0  # the window reaches well into the asymptotic regime


def test_derivatives_come_from_the_dynamics(linear):
    _, _, errors = linear
    e, de = errors.stage(1)
    k = int(round(H / errors.dt))
    exact = e[:, k:] - GAIN * e[:, :-k]  # e_1' = e_1 - 2 e_1(t - 0.2), t >= 0.2
    assert np.max(np.abs(de[:, k:] - exact)) < 1e-12


def test_zm_identity_on_linear_scalar(linear):
    _, _, errors = linear
    assert errors.identity.verdict == "holds" and float(errors.identity_residual.max()) <= 1e-10


def test_zm_identity_residual_on_pendulum_s1():
    ex = get_example("pendulum-s1")
    result = simulate(ex.design, ex.x_history, ex.z_history, T=12.0, save_dt=0.01, save_derivative=True)
    errors = stage_errors(result)
    assert errors.identity.verdict == "holds"
    assert float(errors.identity_residual.max()) <= 1e-10
    # the telescoping sum (zm) must also reproduce the stored prediction error
    np.testing.assert_allclose(errors.prediction_error, result.prediction - result.x_ahead, atol=0)


def test_output_feedback_stage_zero_and_zm2():
    ex = get_example("pendulum-o1")
    result = simulate(ex.design, ex.x_history, ex.z_history, T=6.0, save_dt=0.05, save_derivative=True)
    errors = stage_errors(result)
    assert list(errors.stages) == list(range(0, 21))
    e0 = errors.norm(0)[0]
    assert np.all(np.isnan(e0[errors.t < 1.0 - 1e-9])) and np.all(np.isfinite(e0[errors.t >= 1.0 - 1e-9]))
    # e~_0(tau) = zhat_0(tau) - x(0) = zhat_0(tau) - (1, 0)
    i = int(round(1.0 / errors.dt))
    np.testing.assert_allclose(errors.stage(0)[0][0, i], result.z[0, i, 0] - np.array([1.0, 0.0]), atol=0)
    assert errors.identity.verdict == "holds" and float(errors.identity_residual.max()) <= 1e-10


def test_corrected_inequalities_hold_on_linear_scalar(linear):
    ex, _, errors = linear
    checks = check_stage_inequalities(errors, ex.design, kinds=("corrected",))
    assert len(checks) == 5
    for c in checks:
        assert c.check.verdict == "holds", c.check.message
        assert c.violations.count == 0 and c.check.evidence["checked_samples"] > 1500
        assert not c.check.certified


def test_stated_stage1_halanay_rate_on_linear_scalar(linear):
    ex, _, errors = linear
    c = check_stage_inequality(errors, ex.design, 1, "stated")
    # printed (dv1'): a = 2k = 4, b = 2 (L_f + k^2 d/m) = 3.6, window 2 d/m = 0.4
    assert (c.constants.a, c.constants.b, c.constants.window) == pytest.approx((4.0, 3.6, 0.4))
    assert abs(c.halanay_rate + 3.6 * np.exp(c.halanay_rate * 0.4) - 4.0) < 1e-12
    assert c.halanay_violations is not None and c.halanay_violations.count == 0
    corrected = check_stage_inequality(errors, ex.design, 1, "corrected")
    assert corrected.norm_rate is None  # corrected b = 2 (1 + 2 * 3 * 0.2) = 4.4 >= a = 4: no guarantee


def test_wrong_lipschitz_constant_is_caught():
    """x' = 3 x + 0.5 u designed with L_f = 1: e_1' = 3 e_1 - 2 e_1(t - 0.1) grows, so (dv1') must fail."""
    plant = lure_system(A0=[[3.0]], B=[[0.5]], H=[[1.0]], name="x' = 3x + 0.5u")
    design = state_feedback(plant, linear_controller([[-8.0]]), d=1.0, L_f=1.0, eps=1.0, m=10)
    _, errors = _run(design, ConstantHistory([1.0]), ConstantHistory([0.0]), T=4.0)
    for kind in ("stated", "corrected"):
        c = check_stage_inequality(errors, design, 1, kind)
        assert c.check.verdict == "violated", c.check.message
        v = c.violations
        assert v.count > 100 and np.all(v.time >= c.constants.window - 1e-9)
        assert np.all(v.excess > 0) and np.all(v.member == 0)
        # asymptotically V' = (6 - 4 exp(-0.1 s)) V with s the growth rate, far above the bound's -0.8 V
        assert v.relative.max() > 0.1


def test_printed_e1cs_fails_on_scalar_cubic_but_corrected_holds():
    """(e1cs) prints int |e_1'| <= k (d/m) max |e_1|; (e1) gives (L_f + k). On (cex) the data need more than k."""
    ex = get_example("scalar-cubic")
    _, errors = _run(ex.design, ex.x_history, ex.z_history, T=6.0, h_max=ex.design.spacing / 3)
    stated = check_increment_estimate(errors, ex.design, 1, "stated")
    corrected = check_increment_estimate(errors, ex.design, 1, "corrected")
    assert stated.factor == pytest.approx(6.0) and corrected.factor == pytest.approx(11.0)
    assert stated.check.verdict == "violated", stated.check.message
    assert stated.violations.count > 50 and stated.violations.relative.max() > 0.1
    assert corrected.check.verdict == "holds", corrected.check.message
    need = stated.check.evidence["max_ratio"]
    assert 6.0 * 1.1 < need <= 11.0 * 1.01  # between the printed and the corrected factor
    # and the violating samples really exceed the printed bound: recompute one by hand
    j = int(np.argmax(stated.violations.relative))
    i = int(round(stated.violations.time[j] / errors.dt))
    k = int(round(errors.spacing / errors.dt))
    speed = np.linalg.norm(errors.stage(1)[1][0], axis=-1)
    integral = np.trapezoid(speed[i - k : i + 1], dx=errors.dt)
    assert integral == pytest.approx(stated.lhs[0, i], rel=1e-12)
    window = int(np.ceil(2 * errors.spacing / errors.dt - 1e-9))  # (e1cs): max over [t - delta - 2 d/m, t], delta = 0
    assert integral > 6.0 * errors.spacing * np.max(errors.norm(1)[0, i - window : i + 1])


def test_bad_arguments_raise(linear):
    ex, result, errors = linear
    with pytest.raises(InputError):
        check_stage_inequality(errors, ex.design, 0, "stated")
    with pytest.raises(InputError):
        check_stage_inequality(errors, ex.design, 1, "printed")
    with pytest.raises(InputError):
        stage_errors(simulate(ex.design, ex.x_history, ex.z_history, T=2.0))  # no derivatives saved
    other = get_example("pendulum-s1").design
    with pytest.raises(InputError):
        check_stage_inequality(errors, other, 1, "stated")


def test_stage_table_linear_scalar():
    table = stage_table("linear-scalar")
    assert [r.stage for r in table.rows] == [1, 2, 3, 4, 5]
    first = table.rows[0]
    assert abs(first.exact - LAMBERT_RATE) < 1e-8
    assert abs(first.rate - LAMBERT_RATE) < 0.03 * LAMBERT_RATE
    assert first.guaranteed_corrected is None and first.guaranteed_stated == pytest.approx(0.0804, abs=1e-3)
    assert all(r.violations_corrected == 0 and r.increment_corrected == 0 for r in table.rows)
    assert len(table.estimates) == len(table.checks) == 10
    text = format_stage_table(table)
    assert "linear-scalar" in text and "none" in text and text.count("\n") >= 7


def test_jacobians_at_origin_of_a_linear_field_and_a_wrong_shape():
    """The central differences of x' = A0 x + A1 x(t - 1) are A0 and A1 (to rounding); an output of another shape
    is an InputError naming the map, the shape it returned and the one expected (issue #18: it was reshaped)."""
    A0, A1 = np.array([[0.0, 1.0], [-2.0, -3.0]]), np.array([[0.5, 0.0], [0.25, -1.0]])

    def field(x, xd):
        return x @ A0.T + xd[:, 0] @ A1.T

    J = jacobians_at_origin(field, 2, 1)
    assert J == pytest.approx(np.stack([A0, A1]), abs=1e-9)
    with pytest.raises(InputError) as info:
        jacobians_at_origin(lambda x, xd: np.concatenate([field(x, xd), x], axis=-1), 2, 1, "g")
    assert info.value.argument == "g" and "shape (8, 2)" in str(info.value) and "shape (8, 4)" in str(info.value)
