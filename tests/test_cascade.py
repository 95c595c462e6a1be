"""The whole-loop cascade certificate (certificates/cascade.py): constants against the closed forms of its module
docstring, rates against exact (Lambert W / spectral) rates, refusals, and bounds against simulated loops."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from seqpred_verify import get_example, linear_controller, lure_system, simulate, state_feedback
from seqpred_verify.certificates import (
    LureDDE,
    closed_loop_dde,
    growth_bound,
    halanay_rate,
    krasovskii_certificate,
    scalar_roots_lambertw,
    sector_gain,
    spectral_abscissa,
    stage_block,
)
from seqpred_verify.certificates.cascade import _with_m, cascade_certificate, scan_m
from seqpred_verify.control.examples import PENDULUM_ALPHA, linear_scalar_system, pendulum
from seqpred_verify.control.theorems import state_stage_constants
from seqpred_verify.errors import InputError
from seqpred_verify.model.history import ConstantHistory
from seqpred_verify.verify.checks import checks_to_json


@pytest.fixture(scope="module")
def s1_m5():
    design = _with_m(get_example("pendulum-s1").design, 5)
    return design, cascade_certificate(design)


@pytest.fixture(scope="module")
def o1():
    design = get_example("pendulum-o1").design
    return design, cascade_certificate(design)


def test_s1_at_m5_is_certified_with_the_closed_form_constants(s1_m5):
    """Steps 3-5 recomputed here from the block constants: C_e, C_x, C and the rate nu = min(mu_s, mu_p) / 2."""
    design, cert = s1_m5
    assert cert.verdict == "holds"
    st, pl = cert.stage, cert.plant
    nu = 0.5 * min(st.rate, pl.rate)
    assert cert.rate == pytest.approx(nu, rel=1e-15)
    g = st.c * 1.3 / (st.rate - nu)
    p = pl.c * np.linalg.norm(design.system.structure.B @ design.controller.K, 2) / (pl.rate - nu)
    assert cert.chain_gain == pytest.approx(g, rel=1e-12) and cert.plant_gain == pytest.approx(p, rel=1e-12)
    h, m = 0.4, 5
    C_e = [sum(st.c * g ** (i - j) * (1 + p * math.exp(nu * i * h)) for i in range(j, m + 1)) for j in range(1, 6)]
    np.testing.assert_allclose(cert.C_e, C_e, rtol=1e-12)
    lam = 0.99 + 0.05  # mu_2([[0, 1], [0.98 s, 0]]) at s = 1 (the sector of sin(v)/v is [-0.217, 1]) + ||A_1||
    assert cert.growth == pytest.approx(lam, rel=1e-12)
    C_x = max(1.0, pl.c) * math.exp((lam + nu) * 2.0)
    assert cert.C_x == pytest.approx(C_x, rel=1e-12)
    assert cert.C == pytest.approx(max(C_x, max(C_e)), rel=1e-12)
    assert cert.log10_C == pytest.approx(math.log10(cert.C), rel=1e-12)
    assert cert.C_z == pytest.approx(cert.C * np.sum(np.exp(-nu * h * np.arange(6))), rel=1e-12)


def test_block_rates_never_exceed_the_exact_rates(s1_m5):
    """A certificate valid for every slope is below the exact rate of every frozen vertex (spectral abscissa)."""
    design, cert = s1_m5
    block = stage_block(design.system, 1.3, 0.4)
    for s in (-1.0, 1.0):
        exact = spectral_abscissa(block.A[0] + s * block.E @ block.C[0], [(1.0, block.A[1]), (0.4, block.A[2])])
        assert cert.stage.rate < exact.decay_rate
    plant = closed_loop_dde(design.system, design.controller)
    for s in (-0.2172336283, 1.0):
        exact = spectral_abscissa(plant.A[0] + s * plant.E @ plant.C[0], [(1.0, plant.A[1])])
        assert cert.plant.rate < exact.decay_rate


def test_o1_at_the_papers_m_is_certified_and_the_observer_sets_the_rate(o1):
    design, cert = o1
    assert cert.verdict == "holds" and cert.m == 20
    obs = cert.observer
    assert obs.verdict == "holds" and obs.start == 1.0  # (de0) holds for t >= tau
    assert cert.rate == pytest.approx(0.5 * min(obs.rate, cert.stage.rate, cert.plant.rate), rel=1e-15)
    assert cert.rate == pytest.approx(0.5 * obs.rate, rel=1e-15)
    H, nu = 0.1, cert.rate
    g1 = cert.stage.c * np.linalg.norm([[1.0, 0.0], [1.5, 0.0]], 2) * math.exp(-nu * H) / (cert.stage.rate - nu)
    assert cert.first_gain == pytest.approx(g1, rel=1e-12)
    assert cert.initial_windows["e~_0"] == (-1.0, 1.0)  # [min(0, tau - delta), tau]
    assert math.isfinite(cert.log10_C) and cert.C_e.shape == (21,)


def test_scalar_loop_rates_against_lambert_w():
    """linear-scalar: the stage block e' = e - 2 e(t - 0.2) and the plant x' = -x have exact rates 1.9597 and 1;
    the certified ones are positive and below them, nu = half the smaller."""
    design = get_example("linear-scalar").design
    cert = cascade_certificate(design)
    assert cert.verdict == "holds"
    exact = -float(np.max(scalar_roots_lambertw(1.0, -2.0, 0.2, branches=(-2, -1, 0, 1, 2)).real))
    assert 0 < cert.stage.rate < exact
    assert 0 < cert.plant.rate <= 1.0 * (1 + 1e-9)
    assert cert.rate == pytest.approx(0.5 * min(cert.stage.rate, cert.plant.rate))


def test_the_cascade_refuses_too_few_predictors():
    """S1 with m = 2: the linearised stage block is unstable (exact abscissa > 0): violated; m = 3: frozen-stable but
    uncertified: inconclusive."""
    base = get_example("pendulum-s1").design
    cert = cascade_certificate(_with_m(base, 2))
    assert cert.verdict == "violated" and not math.isfinite(cert.C)
    block = stage_block(base.system, 1.3, 1.0)
    exact = spectral_abscissa(block.A[0] + block.E @ block.C[0], [(1.0, block.A[1])])
    assert exact.abscissa > 0 and cert.stage.linearised_unstable
    gas, stage = cert.to_checks()
    assert gas.verdict == "violated" and stage.verdict == "violated" and not gas.certified
    cert3 = cascade_certificate(_with_m(base, 3))
    assert cert3.verdict == "inconclusive"
    assert cert3.stage.certificate.rates.ceiling > 0  # every frozen vertex is stable: the certificate fails
    with pytest.raises(InputError, match="must hold"):
        cert3.bound([0.0], 1.0, np.ones(3))


def test_the_cascade_refuses_a_gain_too_low():
    """x' = x + 0.5 u with gain 0.9 < 1: e' = e - 0.9 e(t - 0.2) has a positive real root (Lambert W): violated."""
    design = state_feedback(linear_scalar_system(), linear_controller([[-4.0]]), d=1.0, L_f=0.5, gain=0.9, m=5)
    cert = cascade_certificate(design)
    root = float(np.max(scalar_roots_lambertw(1.0, -0.9, 0.2, branches=(-2, -1, 0, 1, 2)).real))
    assert root > 0 and cert.verdict == "violated"
    assert cert.stage.certificate.rates.linearised == pytest.approx(-root, rel=1e-9)
    # the pendulum with gain 0.95 (a declared L_f = 0.9 below the true 1.03): below sqrt(g/l) = 0.99 the stage block
    # linearised at sin'(0) = 1 has a positive root (spectral abscissa of the hand-built DDE)
    weak = state_feedback(pendulum(1.0), linear_controller(PENDULUM_ALPHA), d=2.0, L_f=0.9, gain=0.95, m=5)
    J = 0.1 * 10.0**2
    A0 = np.array([[0.0, 1.0], [0.98, 0.0]])
    exact = spectral_abscissa(A0, [(1.0, [[0.0, 0.0], [0.0, -0.5 / J]]), (0.4, -0.95 * np.eye(2))])
    assert exact.abscissa > 0 and cascade_certificate(weak).verdict == "violated"


def _scalar_errors(design, dt: float):
    """|x(t)|, |e_i(t)| (t in [0, 20]) and the initial norms of e_i of linear-scalar simulated at step dt."""
    h = 0.2
    res = simulate(design, ConstantHistory([0.8]), ConstantHistory([-0.5]), T=20.0 + h, h=dt, save_dt=0.01)
    k = int(round(h / 0.01))
    Y = np.concatenate([res.x[0, :, None, 0], res.z[0, :, :, 0]], axis=1)  # x, z_1..z_5
    e = Y[:-k, 1:] - Y[k:, :-1]  # e_i(t) = z_i(t) - z_{i-1}(t + h)
    # initial segments on [-h, 0]: e_i(s) = z_i(s) - z_{i-1}(s + h) = -0.5 - z_{i-1}(s + h), s + h in [0, h]
    eps = np.max(np.abs(-0.5 - Y[: k + 1, :-1]), axis=0)
    return res.t[:-k], res.x[0, :-k, 0], e, eps


def test_composed_bound_holds_on_a_simulated_scalar_loop():
    """The composed bound and the first block's own bound along x' = x + 0.5 u(t - 1) (its e_1 from the run).

    A stage error is a difference of O(|x|) quantities: its discretisation error decays with |x| (rate 1), not
    with e_1 (rate 1.96), so twice the difference from a run at half the step is allowed for (as in
    seqpred_verify.analysis.stages)."""
    design = get_example("linear-scalar").design
    cert = cascade_certificate(design)
    t, x, e, eps = _scalar_errors(design, 0.01)
    _, x_ref, e_ref, _ = _scalar_errors(design, 0.005)
    err = 2 * np.abs(e - e_ref)
    lhs = np.abs(x) + np.abs(e).sum(axis=1)
    assert np.all(lhs <= cert.bound(t, 0.8, eps) + 2 * np.abs(x - x_ref) + err.sum(axis=1))
    stage_bound = cert.stage.c * np.exp(-cert.stage.rate * t) * eps[0]
    assert np.all(np.abs(e[:, 0]) <= stage_bound + err[:, 0])
    assert np.max(err[:, 0]) < 1e-8  # the allowance is at the rounding / step level, far below the bound's scale
    late = (t >= 10.0) & (t <= 14.0)  # above the numerical floor
    measured = -np.log(lhs[late][-1] / lhs[late][0]) / (t[late][-1] - t[late][0])
    assert measured > cert.rate


def test_growth_bound_is_the_logarithmic_norm():
    """A zero delayed term: lambda_0 = mu_2(A) = lambda_max((A + A^T)/2); a contracting A gives 0; the pendulum's
    open loop gives mu_2([[0, 1], [0.98, 0]]) + ||A_1|| = 0.99 + 0.05."""
    zero = linear_controller([[0.0, 0.0]])
    A = np.array([[0.3, 2.0], [0.0, -1.0]])
    dde = closed_loop_dde(lure_system(A, [[0.0], [1.0]], delayed=[(1.0, np.zeros((2, 2)))]), zero)
    assert growth_bound(dde) == pytest.approx(float(np.linalg.eigvalsh((A + A.T) / 2)[-1]), rel=1e-12)
    stable = closed_loop_dde(lure_system(-np.eye(2), [[0.0], [1.0]], delayed=[(1.0, np.zeros((2, 2)))]), zero)
    assert growth_bound(stable) == 0.0
    assert growth_bound(closed_loop_dde(pendulum(1.0), zero)) == pytest.approx(0.99 + 0.05, rel=1e-12)


def test_precomputed_certificates_are_reused_and_checked(s1_m5):
    design, cert = s1_m5
    again = cascade_certificate(design, plant=cert.plant.certificate, stage=cert.stage.certificate)
    assert again.verdict == "holds" and again.C == pytest.approx(cert.C, rel=1e-12)
    with pytest.raises(InputError, match="plant"):
        cascade_certificate(design, plant=cert.stage.certificate)
    with pytest.raises(InputError, match="fraction"):
        cascade_certificate(design, fraction=1.0)


def test_records_are_strict_json(s1_m5):
    _, cert = s1_m5
    gas, stage = cert.to_checks()
    assert (gas.id, stage.id) == ("gas.certificate", "stage.certificate")
    assert gas.verdict == "holds" and gas.certified and gas.margin == pytest.approx(cert.rate)
    data = json.loads(checks_to_json([gas, stage]))
    assert data[0]["evidence"]["C_e"][-1] == pytest.approx(cert.C_e[-1])
    assert "stage" in data[1]["evidence"]


def test_non_structured_systems_get_the_corrected_halanay_route():
    """scalar-cubic (no structured form): inconclusive; with a declared L_f the first stage gets Lemma 1's rate."""
    design = get_example("scalar-cubic").design  # L_f = 5, gain 6, d = 0.25, m = 10
    cert = cascade_certificate(design)
    assert cert.verdict == "inconclusive" and "declare" in cert.stage.message
    assert cert.to_checks()[0].verdict == "inconclusive"
    big = _with_m(design, 20)  # above the corrected bound k (L_f + k) d / eps = 6 * 11 * 0.25 / 1 = 16.5
    declared = cascade_certificate(big, lipschitz=5.0)
    c = state_stage_constants(5.0, 1.0, 0.25, 20, 0.0, 1, "corrected")
    assert declared.verdict == "inconclusive"  # the plant's ISS gain needs a certificate
    assert declared.stage.verdict == "holds" and declared.stage.certificate is None
    assert declared.stage.rate == pytest.approx(halanay_rate(c.a, c.b, c.window) / 2, rel=1e-12)
    stage = declared.to_checks()[1]
    assert stage.verdict == "holds" and not stage.certified  # it rests on the declared constant
    assert cascade_certificate(_with_m(design, 10), lipschitz=5.0).stage.verdict == "inconclusive"


def test_scan_finds_the_smallest_certified_m_and_a_lower_limit():
    """S1: frozen vertices unstable up to m = 2 (exact rates), a switching signal grows at m = 3; the scan's m is the
    first certified one and the one before it is not certified by the same functional."""
    design = get_example("pendulum-s1").design
    scan = scan_m(design, m_max=8)
    assert scan.frozen_limit == 2
    for row in scan.rows[:2]:
        assert row.ceiling < 0 and row.verdict == "violated"
    assert scan.lower_limit == 3 and scan.counterexample.verdict == "violated"
    assert scan.counterexample.spectral_radius > 1
    assert scan.m_certified is not None and scan.m_certified > scan.lower_limit
    assert scan.rows[-1].m == scan.m_certified and scan.rows[-1].verdict == "holds"
    assert all(r.verdict != "holds" for r in scan.rows[:-1])
    assert scan.cascade.verdict == "holds"
    before = krasovskii_certificate(stage_block(design.system, 1.3, 2.0 / (scan.m_certified - 1)), delay_dependent=True)
    assert before.verdict != "holds"
    assert (scan.stated_m, scan.corrected_m) == (4, 20)  # (m'') and the corrected bound with the paper's L_f = 1
    check = scan.to_check(design.m)
    assert check.id == "m.certified" and check.evidence["m"] == scan.m_certified
    assert check.evidence["lower_limit"] == 3
    # no LMI certificate at m = 3 either: the small-gain witness against G = 0.98 / (a b) written by hand (delta = 1)
    s, h = 1j * scan.obstruction.omega, 2.0 / 3
    by_hand = abs(0.98 / ((s + 1.3 * np.exp(-s * h)) * (s + 0.05 * np.exp(-s) + 1.3 * np.exp(-s * h))))
    assert scan.obstruction_limit == 3 and scan.obstruction.peak == pytest.approx(by_hand, rel=1e-12) and by_hand > 1.8


def _resonant_block(rho: float, zeta: float):
    """x'' + 2 zeta x' + x = w, w = theta(t) x, theta in [-rho, rho] (no delay): G(s) = rho / (s^2 + 2 zeta s + 1)."""
    A = np.array([[[0.0, 1.0], [-1.0, -2 * zeta]]])
    E, C = np.array([[0.0], [1.0]]), np.array([[[1.0, 0.0]]])
    return LureDDE(A, E, C, (), np.array([-rho]), np.array([rho]), np.zeros(1), "linear", "resonant")


@pytest.mark.parametrize("peak,holds", [(0.95, True), (1.05, False)])
def test_sector_gain_against_the_resonance_peak_and_the_kyp_lemma(peak, holds):
    """The peak of |G(i omega)| against the closed form rho / (2 zeta sqrt(1 - zeta^2)) at omega = sqrt(1 - 2 zeta^2);
    without delays the LMI (V = x^T P x with the sector S-procedure) is feasible iff the peak is below 1 (KYP lemma, an
    independent criterion): a certificate just below, the witness and no certificate just above, although every
    frozen vertex (theta = +-rho < 1) is exponentially stable."""
    zeta = 0.3
    rho = peak * 2 * zeta * math.sqrt(1 - zeta**2)
    dde = _resonant_block(rho, zeta)
    gain = sector_gain(dde)
    assert gain.peak == pytest.approx(peak, rel=1e-9) and gain.omega == pytest.approx(math.sqrt(1 - 2 * zeta**2), 1e-5)
    assert gain.obstructed is not holds and gain.centre_rate == pytest.approx(zeta, rel=1e-9)
    cert = krasovskii_certificate(dde)
    assert cert.rates.ceiling > 0
    assert (cert.verdict == "holds") is holds
    with pytest.raises(InputError, match="dde"):
        sector_gain(dde.A)


def test_s2_at_m7_no_lmi_certificate_exists_and_no_switching_signal_grows():
    """S2 (d = 4, gain 1.3): at m = 7 the stage block's G(i omega) = 0.98 / (a b), a = s + k e^{-s h}, b = s + 0.05
    e^{-2 s} + k e^{-s h} (the block written out by hand), exceeds 1 at the witness frequency, so no certificate of
    the LMI class exists there; at m = 8 the peak is 0.8013 and the certificate holds. The switching search finds no
    growing signal at m = 7 (the lower limit stays 6), so m = 7 is open between the two routes."""
    design = get_example("pendulum-s2").design
    scan = scan_m(design, m_max=10)

    def by_hand(m: int, omega: float) -> float:
        s, h = 1j * omega, 4.0 / m
        return abs(0.98 / ((s + 1.3 * np.exp(-s * h)) * (s + 0.05 * np.exp(-2 * s) + 1.3 * np.exp(-s * h))))

    assert (scan.m_certified, scan.obstruction_limit, scan.lower_limit, scan.frozen_limit) == (8, 7, 6, 5)
    witness = scan.obstruction
    assert witness.obstructed and witness.centre_rate > 0
    assert by_hand(7, witness.omega) == pytest.approx(witness.peak, rel=1e-12) and witness.peak > 1.08
    row7, row8 = scan.rows[6], scan.rows[7]
    assert row7.m == 7 and row7.verdict == "inconclusive" and row7.gain_peak == pytest.approx(witness.peak, rel=1e-9)
    assert row8.verdict == "holds" and row8.gain_peak < 0.802
    grid = np.linspace(0.0, 10.0, 20001)
    assert row8.gain_peak == pytest.approx(max(by_hand(8, w) for w in grid), rel=1e-6)
    assert scan.counterexample is not None and scan.counterexample.spectral_radius > 1  # at m = 6
    check = scan.to_check(design.m)
    assert check.evidence["obstruction_limit"] == 7 and check.evidence["obstruction"]["peak"] == witness.peak
