"""Stability certificates with explicit rates (certificates/lyapunov.py, lmi.py, search.py) against exact rates."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from seqpred_verify.certificates import (
    closed_loop_dde,
    halanay_lmi_certificate,
    iss_certificate,
    krasovskii_certificate,
    linearisation_rates,
    observer_error_dde,
    scalar_roots_lambertw,
    stability_certificate,
)
from seqpred_verify.certificates.lmi import Functional, RateLmi
from seqpred_verify.certificates.search import HalanayProbe, krasovskii_probe
from seqpred_verify.control.design import linear_controller, luenberger
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum, random_lure_system
from seqpred_verify.errors import InputError
from seqpred_verify.integrate import Lag, solve_dde
from seqpred_verify.model.history import ConstantHistory
from seqpred_verify.model.system import Nonlinearity, lure_system

IDENTITY = Nonlinearity("identity", lambda v: v, 1.0, 1.0)  # a degenerate slope interval: folded into A


def scalar_dde(a: float, b: float, tau: float):
    """x' = -a x + b x(t - tau), as the closed loop of a Lur'e system with K = 0."""
    system = lure_system([[-a]], [[0.0]], delayed=[(tau, [[b]])], name="scalar")
    return closed_loop_dde(system, linear_controller([[0.0]]))


def exact_scalar_rate(a: float, b: float, tau: float) -> float:
    """-max Re of the roots of s = -a + b e^{-s tau}: principal Lambert W branch (b > 0) or the first few."""
    roots = scalar_roots_lambertw(-a, b, tau, branches=(-2, -1, 0, 1, 2))
    return float(-np.max(roots.real))


@pytest.mark.parametrize(("a", "b", "tau"), [(2.0, 1.0, 1.0), (1.0, 0.5, 2.0), (3.0, -1.0, 0.5)])
def test_scalar_dde_rates_below_lambert_w(a, b, tau):
    """Certified rates are below the Lambert-W rate; LK within 1 % for b > 0, Halanay within 1 % of its best.

    For V = p x^2 the Halanay LMI [[(a - 2 a_s) p, b_s p], [b_s p, -b p]] <= 0 means a <= 2 a_s - b_s^2 / b,
    so the best Halanay norm rate is max over b of half the root of lam + b e^{lam tau} = 2 a_s - b_s^2 / b
    (computed here by scalar optimisation); e.g. (2, 1, 1): 0.44245 vs the exact 0.44285.
    For b < 0 the functional, which has no delay-dependent (Jensen) term, reaches only 0.477 of the
    exact rate 2.4904: its LMI at rate mu is the delay-independent test of y' = (mu - a) y + b e^{mu tau}
    y(t - tau), feasible iff |b| e^{mu tau} < a - mu whatever the sign of b (root 1.18841 here; for b > 0
    that root is the exact rate). The LK rate is within 1 % of that root.
    """
    exact = exact_scalar_rate(a, b, tau)
    dde = scalar_dde(a, b, tau)
    rates = linearisation_rates(dde)
    assert rates.linearised == pytest.approx(exact, rel=1e-9)
    lk = krasovskii_certificate(dde, rates=rates)
    hal = halanay_lmi_certificate(dde, rates=rates)
    assert lk.verdict == "holds" and hal.verdict == "holds"
    assert lk.rate <= exact and hal.rate <= exact
    independent = _root(lambda mu: abs(b) * math.exp(mu * tau) - (a - mu))
    assert lk.rate <= independent * (1 + 1e-9) and lk.rate >= 0.99 * independent
    if b > 0:
        assert independent == pytest.approx(exact, rel=1e-9)

    def neg_rate(log_w: float) -> float:
        w = math.exp(log_w)
        return -0.5 * _root(lambda lam: lam + w * math.exp(lam * tau) - (2 * a - b * b / w))

    best = minimize_scalar(
        neg_rate, bounds=(math.log(b * b / (2 * a)) + 1e-9, math.log(2 * a)), method="bounded", options={"xatol": 1e-10}
    )
    halanay_best = -best.fun
    assert 0.99 * halanay_best <= hal.rate <= halanay_best * (1 + 1e-6)
    assert hal.halanay is not None and hal.halanay.residual + hal.halanay.residual_bound <= 0
    # the explicit bound of the LK certificate for the scalar case: c^2 = (p + q (1 - e^{-2 mu tau}) / 2 mu) / p
    p, q = lk.P[0, 0], lk.Q[0][0, 0]
    assert lk.c == pytest.approx(math.sqrt((p + q * -math.expm1(-2 * lk.rate * tau) / (2 * lk.rate)) / p), rel=1e-12)


def _root(g) -> float:
    lo, hi = 0.0, 10.0
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if g(mid) < 0 else (lo, mid)
    return lo


@pytest.mark.parametrize(
    ("a", "b", "tau", "order", "fraction"),
    [
        (3.0, -1.0, 0.5, 0, 0.93),
        (1.0, -0.5, 1.0, 0, 0.93),
        (3.0, -1.0, 0.5, 1, 0.997),
        (1.0, -0.5, 1.0, 1, 0.997),
        (2.0, 1.0, 1.0, 1, 0.998),
    ],
)
def test_delay_dependent_functional(a, b, tau, order, fraction):
    """The delay-dependent functional of the shifted system lifts the b < 0 rates from 0.477 / 0.286 of the exact
    (Lambert W) rate to 0.931 / 0.933 with Jensen's inequality (order 0) and 0.998 / 0.998 with Wirtinger's
    (order 1, the default of delay_dependent=True); measured. Still below the exact rate, and the bound is not
    contradicted by the exact solution (method of steps)."""
    exact = exact_scalar_rate(a, b, tau)
    cert = krasovskii_certificate(scalar_dde(a, b, tau), delay_dependent=True, order=order)
    assert cert.verdict == "holds" and len(cert.R) == 1 and cert.order == order
    assert fraction * exact <= cert.rate <= exact
    plain = krasovskii_certificate(scalar_dde(a, b, tau))
    assert cert.rate >= plain.rate * (1 - 2e-3)
    # x = 1 on [-tau, 0]: the solution (fine Euler steps on the method-of-steps grid) stays below the bound
    h = tau / 2000
    x = np.ones(2001 + int(10 / h))
    for i in range(2001, len(x)):
        x[i] = x[i - 1] + h * (-a * x[i - 1] + b * x[i - 1 - 2000])
    t = (np.arange(len(x)) - 2000) * h
    assert np.all(np.abs(x[t >= 0]) <= cert.c * np.exp(-cert.rate * t[t >= 0]))


def test_delay_dependent_default_order_and_overshoot():
    """delay_dependent=True means order 1 (Wirtinger); the overshoot constant is bounded (the former Jensen functional's
    was 4.9e3 at h = 1 and 7.1e8 at h = 4.4 on the classical benchmark) and its minimisation at the certified rate
    never makes it larger."""
    dde = scalar_dde(1.0, -0.5, 1.0)
    cert = krasovskii_certificate(dde, delay_dependent=True)
    assert cert.order == 1 and cert.functional.name.endswith("Wirtinger (order 1)")
    kept = krasovskii_certificate(dde, delay_dependent=True, minimise_c=False)
    assert cert.rate == kept.rate and cert.c <= kept.c < 50.0
    assert "c minimised" in cert.message or "did not improve" in cert.message


def test_linear_pendulum_lk_close_to_exact():
    """phi = identity (slopes [1, 1]): the linear closed loop; the LK rate is within 0.2 % of the exact rate."""
    s = pendulum(1.0).structure
    system = lure_system(s.A[0], s.B, delayed=[(1.0, s.A[1])], E=s.E, C0=s.C[0], phi=IDENTITY)
    cert = krasovskii_certificate(closed_loop_dde(system, linear_controller(PENDULUM_ALPHA)))
    assert cert.rates.vertex_rates.size == 0 or cert.rates.vertex_rates[0] == pytest.approx(cert.rates.linearised)
    assert cert.rates.linearised == pytest.approx(0.8680395817, rel=1e-8)
    assert cert.verdict == "holds" and 0.998 * cert.rates.linearised <= cert.rate <= cert.rates.linearised


@pytest.mark.parametrize("delta", [1.0, 2.0])
def test_pendulum_closed_loop_rates(delta):
    """Assumption 1 for the pendulum, alpha = -25 (x1 + x2): certified rates and exact linearised rates.

    Exact (spectral) rates of the linearisation (sin'(0) = 1): 0.868040 (delta = 1), 0.775358 (delta = 2).
    With the sector of sin v / v, [-0.21723, 1] (vertex rates 1.410592, 1.109535 at -0.21723): LK
    certified 0.7773, 0.7193 (ratios 0.896, 0.928); single quadratic V (Halanay) 0.7205, 0.6398
    (0.830, 0.825). With the slope bounds [-1, 1] as the sector (vertex rates 1.345929, 1.050763 at -1):
    LK 0.6892, 0.6474 (0.794, 0.835).
    """
    exact = {1.0: 0.8680395817, 2.0: 0.7753582556}[delta]
    system, controller = pendulum(delta), linear_controller(PENDULUM_ALPHA)
    dde = closed_loop_dde(system, controller)
    assert dde.sector_min[0] == pytest.approx(np.sin(4.493409457909064) / 4.493409457909064, abs=1e-9)
    rates = linearisation_rates(dde)
    assert rates.linearised == pytest.approx(exact, rel=1e-8)
    assert rates.ceiling == pytest.approx(exact, rel=1e-8)  # s = +1 is the worst vertex and the linearisation
    assert rates.vertex_rates[0] == pytest.approx({1.0: 1.410592, 2.0: 1.109535}[delta], abs=1e-6)
    lk = krasovskii_certificate(dde, rates=rates)
    hal = halanay_lmi_certificate(dde, rates=rates)
    expected = {1.0: (0.7773, 0.7205, 0.6892), 2.0: (0.7193, 0.6398, 0.6474)}[delta]
    assert lk.rate == pytest.approx(expected[0], abs=2e-3)
    assert hal.rate == pytest.approx(expected[1], abs=5e-3)
    assert hal.rate < lk.rate <= rates.ceiling
    assert lk.ratio == pytest.approx(lk.rate / exact)
    check = lk.to_check("assumption1")
    assert check.verdict == "holds" and check.certified and check.evidence["rate"] == lk.rate
    json.dumps(check.to_json())
    slopes = krasovskii_certificate(closed_loop_dde(system, controller, sector=[(-1.0, 1.0)]))
    assert slopes.rate == pytest.approx(expected[2], abs=2e-3) and slopes.rate < lk.rate
    assert slopes.rates.vertex_rates[0] == pytest.approx({1.0: 1.345929, 2.0: 1.050763}[delta], abs=1e-6)


def test_declared_sector_is_checked():
    system, controller = pendulum(1.0), linear_controller(PENDULUM_ALPHA)
    with pytest.raises(InputError, match="sampled phi"):
        closed_loop_dde(system, controller, sector=[(0.0, 1.0)])  # sin v / v < 0 for v in (pi, 2 pi)
    with pytest.raises(InputError):
        closed_loop_dde(system, controller, sector=[(1.0, 0.0)])
    dde = closed_loop_dde(system, controller, sector=[(-0.3, 2.0)])  # intersected with the slopes [-1, 1]
    assert dde.sector_min[0] == -0.3 and dde.sector_max[0] == 1.0


def test_pendulum_observer_rate():
    """Assumption 2, L = [1, 1.5]^T, delta = 2: exact linearised rate 0.470059, vertex s = -1: 0.437027.

    A certificate valid for every slope in [-1, 1] (time-varying increments of sin) reaches only 0.028.
    """
    system = pendulum(2.0)
    dde = observer_error_dde(system, luenberger(system, [1.0, 1.5]))
    cert = krasovskii_certificate(dde)
    assert cert.rates.linearised == pytest.approx(0.4700593458, rel=1e-8)
    assert cert.rates.ceiling == pytest.approx(0.4370271538, rel=1e-8)
    assert cert.verdict == "holds" and cert.rate == pytest.approx(0.0282, abs=1e-3)
    assert cert.rate <= cert.rates.ceiling


def test_forced_solver_failure_is_inconclusive():
    dde = closed_loop_dde(pendulum(1.0), linear_controller(PENDULUM_ALPHA))
    for method in ("krasovskii", "halanay"):
        cert = stability_certificate(dde, method, solver_options={"max_iter": 1}, fallback=False)
        assert cert.verdict == "inconclusive" and cert.rate == 0.0 and math.isinf(cert.c)
        assert "CLARABEL" in cert.solver_status and "optimal" != cert.solver_status.split(": ")[-1]
        check = cert.to_check("assumption1")
        assert check.verdict == "inconclusive" and not check.certified


@pytest.mark.parametrize("order", [None, 1])
def test_recheck_rejects_a_wrong_solution(order):
    """The numpy re-check refuses a solution used at a rate it does not certify."""
    dde = closed_loop_dde(pendulum(1.0), linear_controller(PENDULUM_ALPHA))
    cert = krasovskii_certificate(dde, order=order)
    lmi = RateLmi(dde, Functional("krasovskii", order), ("CLARABEL",), {})
    values = [cert.solution.positivity, *cert.Q, *cert.R]
    assert lmi.recheck(values, cert.t, lmi.params(cert.rate)) is not None
    assert lmi.recheck(values, cert.t, lmi.params(1.5 * cert.rate)) is None


def test_unstable_linearisation_is_violated():
    dde = scalar_dde(-0.5, 0.2, 1.0)  # x' = 0.5 x + 0.2 x(t - 1)
    cert = krasovskii_certificate(dde)
    assert cert.verdict == "inconclusive"
    check = cert.to_check("assumption1")
    assert check.verdict == "violated" and check.margin < 0


def test_bad_input():
    with pytest.raises(InputError):
        closed_loop_dde(pendulum(1.0), luenberger(pendulum(1.0), [1.0, 1.5]))
    with pytest.raises(InputError):
        stability_certificate(scalar_dde(1.0, 0.5, 1.0), "lasalle")
    with pytest.raises(InputError):
        krasovskii_certificate(scalar_dde(1.0, 0.5, 1.0), solver="MOSEK")
    for order in (-1, 9, 1.5, True):
        with pytest.raises(InputError, match="order"):
            krasovskii_certificate(scalar_dde(1.0, 0.5, 1.0), order=order)
    with pytest.raises(InputError, match="order"):
        stability_certificate(scalar_dde(1.0, 0.5, 1.0), "halanay", order=1)
    with pytest.raises(InputError, match="delay_dependent"):
        stability_certificate(scalar_dde(1.0, 0.5, 1.0), "halanay", delay_dependent=True)


def test_bounds_hold_on_simulated_trajectories():
    """The certified bounds ||x(t)|| <= c ||x_0||_c e^{-rate t} are not contradicted by simulations (a falsification
    test: the pendulum loop (s2) from constant histories, and the observer error with the plant driven by an input)."""
    delta = 2.0
    system = pendulum(delta)
    controller, observer = linear_controller(PENDULUM_ALPHA), luenberger(system, [1.0, 1.5])
    cert1 = krasovskii_certificate(closed_loop_dde(system, controller))
    cert2 = krasovskii_certificate(observer_error_dde(system, observer))
    starts = np.array([[1.0, 0.0], [-3.0, 2.0], [6.0, -1.0], [0.2, 5.0]])

    def loop(t, y, lagged, started):
        return system.f(y, lagged[0], controller(y))

    res = solve_dde(loop, ConstantHistory(starts), 20.0, [Lag((delta,))], h_max=0.01, save_every=5)
    bound = cert1.c * np.linalg.norm(starts, axis=1)[:, None] * np.exp(-cert1.rate * res.t)
    assert np.all(np.linalg.norm(res.y, axis=-1) <= bound)

    def plant_observer(t, y, lagged, started):  # [x, xhat]; u(t) = 3 sin(0.7 t) drives the plant (no feedback)
        x, xh, xd = y[:, :2], y[:, 2:], lagged[0]
        u = np.full((y.shape[0], 1), 3.0 * np.sin(0.7 * t))
        return np.concatenate([system.f(x, xd[:, :, :2], u), observer.F(xh, xd[:, :, 2:], u, system.h(x))], axis=1)

    both = np.concatenate([starts, -starts[::-1]], axis=1)
    res = solve_dde(plant_observer, ConstantHistory(both), 40.0, [Lag((delta,))], h_max=0.01, save_every=5)
    err0 = np.linalg.norm(both[:, :2] - both[:, 2:], axis=1)
    err = np.linalg.norm(res.y[:, :, :2] - res.y[:, :, 2:], axis=-1)
    assert np.all(err <= cert2.c * err0[:, None] * np.exp(-cert2.rate * res.t))
    assert np.all(err[:, -1] < 0.05 * err0)  # the error decays much faster than certified (0.028)


def test_iss_gain_of_a_positive_scalar_system_bounds_its_exact_gain():
    """x' = -2 x + x(t - 1) + e: a positive system, so its L-infinity gain from e to x is exactly its DC gain
    1 / (2 - 1) = 1; the certified gain can only be above it, and the bound holds on a simulated trajectory."""
    dde = scalar_dde(2.0, 1.0, 1.0)
    rate = krasovskii_certificate(dde).rate
    iss = iss_certificate(dde, [[1.0]], rate=rate / 2)
    assert iss.verdict == "holds" and iss.margin > 1e-3 and 1.0 <= iss.gain < 50.0

    def rhs(t, y, lagged, started):
        return -2.0 * y + lagged[0][:, 0] + 1.0  # e = 1: x -> 1 = DC gain

    res = solve_dde(rhs, ConstantHistory(np.array([[3.0]])), 30.0, [Lag((1.0,))], h_max=0.01, save_every=5)
    bound = iss.c * 3.0 * np.exp(-iss.rate * res.t) + iss.gain * 1.0
    assert np.all(np.abs(res.y[0, :, 0]) <= bound) and res.y[0, -1, 0] == pytest.approx(1.0, abs=1e-4)


def test_iss_bound_holds_on_the_pendulum_with_a_measurement_error():
    """Assumption 4 (s3) on the pendulum loop (delta = 1): alpha(x + e) with |e| <= 0.3, the certified ISS bound
    against simulated trajectories; the check carries the gain and a margin far above the solver's accuracy."""
    from seqpred_verify.verify.checks import check_assumptions

    system, controller = pendulum(1.0), linear_controller(PENDULUM_ALPHA)
    dde = closed_loop_dde(system, controller)
    cert = krasovskii_certificate(dde)
    iss = iss_certificate(dde, system.structure.B @ controller.K, rate=cert.rate / 2)
    assert iss.verdict == "holds" and np.isfinite(iss.gain) and iss.margin > 1e-4
    starts = np.array([[1.0, 0.0], [-3.0, 2.0], [0.2, 5.0]])

    def loop(t, y, lagged, started):
        e = 0.3 * np.array([np.sin(3.0 * t), np.cos(1.7 * t)]) / np.sqrt(2.0)
        return system.f(y, lagged[0], controller(y + e))

    res = solve_dde(loop, ConstantHistory(starts), 20.0, [Lag((1.0,))], h_max=0.01, save_every=5)
    bound = iss.c * np.linalg.norm(starts, axis=1)[:, None] * np.exp(-iss.rate * res.t) + iss.gain * 0.3
    assert np.all(np.linalg.norm(res.y, axis=-1) <= bound)
    check = {c.id: c for c in check_assumptions(system, controller=controller)}["assumption4"]
    assert check.verdict == "holds" and check.certified and check.margin == pytest.approx(iss.margin, rel=1e-9)
    assert check.evidence["gain"] == pytest.approx(iss.gain, rel=1e-9)
    with pytest.raises(InputError):
        iss_certificate(dde, np.ones((3, 1)), rate=0.1)
    with pytest.raises(InputError):
        iss_certificate(dde, system.structure.B @ controller.K, rate=0.0)


# --------------------------------------------------------------------------------------------------
# The rate search: interpolation (two concurrent probes a round) against bisection
# --------------------------------------------------------------------------------------------------


def random_lure_dde(seed: int):
    """The n = 10 Lur'e closed loop of benchmarks/bench_certificates.py: delays 0.5, 1, 4 tanh, K = 0."""
    return closed_loop_dde(random_lure_system(seed), linear_controller(np.zeros((2, 10))))


SEARCH_CASES = {
    "pendulum-loop": lambda: closed_loop_dde(pendulum(1.0), linear_controller(PENDULUM_ALPHA)),
    "pendulum-observer": lambda: observer_error_dde(pendulum(2.0), luenberger(pendulum(2.0), [1.0, 1.5])),
    "scalar": lambda: scalar_dde(2.0, 1.0, 1.0),
    "n10": lambda: random_lure_dde(1),
}


@pytest.mark.parametrize("name", list(SEARCH_CASES))
def test_interpolated_search_agrees_with_bisection(name):
    """Same guarantee, fewer rounds: the rates agree to rtol * ceiling and stay below the exact rate.

    Measured rounds (interpolation, 2 solves each): 4, 4, 2, 4; bisection 10 (1 solve each). For the scalar
    loop the exact rate is the Lambert-W root 0.442854 and the LK rate reaches it within the tolerance.
    """
    dde = SEARCH_CASES[name]()
    rates = linearisation_rates(dde)
    new = krasovskii_certificate(dde, rates=rates)
    old = krasovskii_certificate(dde, rates=rates, search="bisection")
    tol = 1e-3 * rates.ceiling
    assert new.verdict == old.verdict == "holds"
    assert abs(new.rate - old.rate) <= tol
    assert new.rate <= rates.linearised and new.rate <= rates.ceiling
    assert old.rounds == old.solves == 10 and new.rounds <= 5 and new.solves <= 2 * new.rounds + 2
    if name == "scalar":
        exact = exact_scalar_rate(2.0, 1.0, 1.0)
        assert rates.linearised == pytest.approx(exact, rel=1e-9)
        assert exact - tol <= new.rate <= exact
    assert new.to_check("a").evidence["rounds"] == new.rounds


def _recording_probes(dde, calls):
    """The two probes of the search on their own LMIs, recording (rate, certified, solution)."""

    def wrap(probe):
        def recorded(rate):
            out = probe(rate)
            calls.append((rate, out.solution is not None, out.solution))
            return out

        return recorded

    lmis = [RateLmi(dde, Functional("krasovskii"), ("CLARABEL", "IPM", "SCS"), {}) for _ in range(2)]
    return lmis, [wrap(krasovskii_probe(lmi)) for lmi in lmis]


@pytest.mark.parametrize("name", ["pendulum-loop", "pendulum-observer"])
def test_search_bracket_guarantee_and_determinism(name):
    """The returned rate is a certified probe whose solution re-checks, a failed probe lies within rtol * ceiling
    above it, and the probes do not depend on the pool (1 thread or 2) or on the run."""
    from concurrent.futures import ThreadPoolExecutor

    from seqpred_verify.certificates.search import search_rate

    dde = SEARCH_CASES[name]()
    ceiling = linearisation_rates(dde).ceiling
    runs = []
    for workers in (2, 1, 2):
        calls: list = []
        lmis, probes = _recording_probes(dde, calls)
        with ThreadPoolExecutor(workers) as pool:
            found = search_rate(probes, ceiling, 1e-3, pool)
        rate, sol = found.rate, found.solution
        runs.append((sorted((x, ok) for x, ok, _ in calls), rate, found.rounds))  # threads append in any order
        assert found.status.endswith("optimal") and sol is not None and 2 * found.rounds == len(calls)
        assert any(x == rate and ok for x, ok, _ in calls)
        failed = [x for x, ok, _ in calls if not ok and x > rate]
        assert min(failed, default=ceiling) - rate <= 1e-3 * ceiling
        assert all(x < rate for x, ok, _ in calls if ok and x != rate)  # rate is the largest certified probe
        assert lmis[0].recheck([sol.positivity, *sol.Q, *sol.R], sol.t, lmis[0].params(rate)) is not None
    assert runs[0] == runs[1] == runs[2]


def test_search_is_deterministic_on_the_n10_system():
    dde = random_lure_dde(1)
    rates = linearisation_rates(dde)
    a, b = krasovskii_certificate(dde, rates=rates), krasovskii_certificate(dde, rates=rates)
    assert (a.rate, a.rounds, a.solves, a.c) == (b.rate, b.rounds, b.solves, b.c)
    np.testing.assert_array_equal(a.P, b.P)


@pytest.mark.parametrize(("name", "order"), [("pendulum-loop", None), ("n10", None), ("pendulum-loop", 1)])
def test_margin_slope_matches_finite_differences(name, order):
    """The envelope-theorem slope ds/dmu of the probes (RateLmi.sensitivity, exact central differences of the
    quadratic Theta(p)) against central differences of s in mu, on both sides of the root (certified and not) of
    the pendulum loop and the n = 10 system, and for the Wirtinger functional."""
    dde = SEARCH_CASES[name]()
    ceiling = linearisation_rates(dde).ceiling
    probe = krasovskii_probe(RateLmi(dde, Functional("krasovskii", order), ("CLARABEL",), {}))
    for frac in (0.3, 0.7, 0.95) if order is None else (0.3, 0.6, 1.02):
        mu, h = frac * ceiling, 1e-4 * ceiling
        slope = probe(mu).slope
        fd = (probe(mu + h).s - probe(mu - h).s) / (2 * h)
        assert slope < 0 and slope == pytest.approx(fd, rel=1e-3)


def test_infeasible_everywhere_is_inconclusive():
    """x' = -x - 1.5 x(t - 0.5): exponentially stable (Lambert W), but the delay-independent functional needs
    1.5 e^{mu tau} < 1 - mu, impossible for every mu >= 0: no certificate, whichever search."""
    dde = scalar_dde(1.0, -1.5, 0.5)
    rates = linearisation_rates(dde)
    assert rates.linearised == pytest.approx(exact_scalar_rate(1.0, -1.5, 0.5), rel=1e-9) and rates.linearised > 0
    for search in ("interpolate", "bisection"):
        cert = krasovskii_certificate(dde, rates=rates, search=search)
        assert cert.verdict == "inconclusive" and cert.rate == 0.0 and cert.P is None
        assert cert.to_check("assumption1").verdict == "inconclusive"
    assert cert.rounds == cert.solves == 10
    with pytest.raises(InputError):
        krasovskii_certificate(dde, search="golden")


def test_halanay_probe_through_the_interpolated_search():
    """The Halanay method (a search on log b inside each probe) gives the bisection's rate to the tolerance."""
    dde = SEARCH_CASES["pendulum-loop"]()
    rates = linearisation_rates(dde)
    new = halanay_lmi_certificate(dde, rates=rates)
    old = halanay_lmi_certificate(dde, rates=rates, search="bisection")
    assert new.verdict == old.verdict == "holds" and new.rounds < old.rounds == 10
    assert abs(new.rate - old.rate) <= 2e-3 * rates.ceiling and new.rate <= rates.ceiling
    assert new.halanay is not None and new.halanay.residual + new.halanay.residual_bound <= 0


@pytest.mark.parametrize("name", ["pendulum-loop", "scalar"])
def test_halanay_probe_maximises_the_margin_over_b(name):
    """Above the certified rate a Halanay probe must maximise s over log b before it says "not certified": its s
    is at least the best of a dense grid of 120 values of log b (an independent, exhaustive reference)."""
    dde = SEARCH_CASES[name]()
    rho = 1.05 * halanay_lmi_certificate(dde).rate
    lmi = RateLmi(dde, Functional("halanay"), ("CLARABEL", "IPM", "SCS"), {})
    res = HalanayProbe(lmi)(rho)
    assert res.solution is None and np.isfinite(res.s)
    scale, lam = float(np.linalg.norm(lmi.acat, 2)), 2 * rho
    grid = []
    for log_b in np.linspace(math.log(1e-4 * scale), math.log(10 * scale), 120):
        b = math.exp(log_b)
        a = lam + dde.k * b * math.exp(lam * max(dde.delays))
        grid.append(lmi.solve(np.concatenate([[a / 2], np.full(dde.k, math.sqrt(b))])).s)  # p = (a / 2, sqrt(b))
    assert res.s >= max(grid) - 1e-7


def test_tangent_estimate_aims_at_the_level_a_failed_positive_probe_shows():
    """A probe that failed the numpy re-check with s > 0 shows the margin certification needs: the tangent
    root is taken at that level, not at s = 0 (n10-6 of the benchmark: 6 rounds without this, 5 with it)."""
    from seqpred_verify.certificates.search import _estimate

    certified = (0.1, 1e-4, -0.1, True)  # tangent root at s = 0: 0.101
    assert _estimate([certified, (0.2, -1e-3, -0.01, False)], 0.1, 0.2)[0] == pytest.approx(0.101, rel=1e-12)
    estimate, step, _ = _estimate([certified, (0.2, 5e-6, -0.1, False)], 0.1, 0.2)
    assert estimate == pytest.approx(0.1 + (1e-4 - 5e-6) / 0.1, rel=1e-12) and step == pytest.approx(9.5e-4)


def test_delay_dependent_bound_holds_for_a_switching_gain():
    """The S-procedure uses the sector inequality pointwise in time, so the certificate (here Wirtinger's, on the
    pendulum's observer error with increments in the slope box [-1, 1]) holds for a time-varying gain: the bound is
    not contradicted by the error driven by w = theta(t) v with theta(t) = sign(sin 3t) switching between the vertices
    (Euler steps on the grid of the delay; a falsification test)."""
    system = pendulum(2.0)
    dde = observer_error_dde(system, luenberger(system, [1.0, 1.5]))
    cert = krasovskii_certificate(dde, order=1)
    assert cert.verdict == "holds" and cert.rate > 0.03  # the delay-independent functional: 0.0284
    A, E, C = dde.A, dde.E, dde.C
    lag, dt = 400, dde.delays[0] / 400
    starts = np.array([[1.0, 0.0], [-3.0, 2.0], [0.2, 5.0], [2.0, -2.0]])
    x = np.repeat(starts[:, None], lag + 1 + int(30 / dt), axis=1)
    for i in range(lag + 1, x.shape[1]):
        now, past = x[:, i - 1], x[:, i - 1 - lag]
        v = now @ C[0].T + past @ C[1].T
        theta = np.sign(np.sin(3 * (i - 1 - lag) * dt))
        x[:, i] = now + dt * (now @ A[0].T + past @ A[1].T + theta * v @ E.T)
    t = (np.arange(x.shape[1]) - lag) * dt
    norm = np.linalg.norm(x[:, t >= 0], axis=-1)
    bound = cert.c * np.linalg.norm(starts, axis=1)[:, None] * np.exp(-cert.rate * t[t >= 0])
    assert np.all(norm <= bound)
