"""The dedicated interior-point method for the rate LMIs (certificates/margin_ipm.py) against independent references:
the Schur complement and the adjoint against dense brute force, the maximised margin against Clarabel through cvxpy,
and the certified rates of the search against the same search with Clarabel."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from seqpred_verify.certificates.lyapunov import _Lmi, closed_loop_dde, krasovskii_certificate, linearisation_rates
from seqpred_verify.certificates.margin_ipm import MarginLmi, _Problem, solve_margin
from seqpred_verify.control.design import linear_controller
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum, random_lure_system


def random_problem(seed: int, n: int = 3, N: int = 7, V: int = 2, T: int = 2, r: int = 2) -> MarginLmi:
    rng = np.random.default_rng(seed)
    factors = rng.normal(size=(V, T, 2, n, N))
    factors[0, 1] = 0.0  # a padded term
    sigma = rng.normal(size=(r, N, N))
    return MarginLmi(np.arange(V) == 0, factors, sigma + sigma.transpose(0, 2, 1))


def spd(rng: np.random.Generator, k: int, batch: tuple[int, ...] = ()) -> np.ndarray:
    a = rng.normal(size=batch + (k, k))
    return a @ a.swapaxes(-1, -2) + k * np.eye(k)


def a_map(prob: _Problem, y: np.ndarray):
    """A(y), the blocks with S = -A(y)."""
    return tuple(-b for b in prob.slack(y))


def random_lure_dde(seed: int, n: int = 10):
    system = random_lure_system(seed, n=n, r=min(4, n))
    return closed_loop_dde(system, linear_controller(np.zeros((2, system.n))))


def test_adjoint_and_schur_complement_against_dense_brute_force():
    """<A^*(B), y> = sum_k tr(A_k(y) B_k), and M_ij = sum_k tr(A_{k,i} X_k A_{k,j} S_k^{-1}) built column by column
    from the map itself (no Kronecker algebra)."""
    rng = np.random.default_rng(1)
    prob = _Problem(random_problem(0))
    B = (spd(rng, prob.N), spd(rng, prob.n, (prob.V,)), rng.random(prob.r) + 1)
    y = rng.normal(size=prob.m)
    A = a_map(prob, y)
    assert prob.adjoint(*B) @ y == pytest.approx(
        sum(float(np.sum(a * b)) for a, b in zip(A, B, strict=True)), rel=1e-12
    )
    X = (spd(rng, prob.N), spd(rng, prob.n, (prob.V,)), rng.random(prob.r) + 1)
    S = (spd(rng, prob.N), spd(rng, prob.n, (prob.V,)), rng.random(prob.r) + 1)
    Si = (np.linalg.inv(S[0]), np.linalg.inv(S[1]), 1.0 / S[2])
    cols = [a_map(prob, e) for e in np.eye(prob.m)]
    dense = np.array(
        [
            [
                np.trace(ai[0] @ X[0] @ aj[0] @ Si[0])
                + np.einsum("vab,vbc,vcd,vda->", ai[1], X[1], aj[1], Si[1])
                + np.sum(ai[2] * X[2] * aj[2] * Si[2])
                for aj in cols
            ]
            for ai in cols
        ]
    )
    M = prob.schur(X, Si)
    np.testing.assert_allclose(M, (dense + dense.T) / 2, rtol=0, atol=1e-12 * np.abs(dense).max())


@pytest.mark.parametrize("method,delay_dependent", [("krasovskii", False), ("krasovskii", True), ("halanay", False)])
def test_congruence_terms_reproduce_theta(method, delay_dependent):
    """The MarginLmi of an _Lmi gives the same Theta as _Lmi.theta (the matrix the numpy re-check uses)."""
    rng = np.random.default_rng(2)
    lmi = _Lmi(random_lure_dde(3, n=4), method, "IPM", False, {}, delay_dependent)
    c, w = 0.7, np.array([0.4, 0.9])
    margin = lmi.margin_lmi(c, w)
    V = margin.factors.shape[0]
    X = spd(rng, lmi.n, (V,))
    t = rng.random(len(lmi.sigma))
    Q, R = list(X[1 : 1 + lmi.n_q]), list(X[1 + lmi.n_q :])
    np.testing.assert_allclose(margin.theta(X, t), lmi.theta(X[0], Q, R, t, c, w), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("seed,frac", [(1, 0.3), (1, 0.98), (6, 0.5), (6, 0.9), (7, 0.77)])
def test_margin_matches_clarabel_and_is_attained(seed, frac):
    """The maximised margin equals Clarabel's to the IPM's tolerance (3e-6) on the n = 10 Krasovskii LMI, on both
    sides of the root; the returned point attains it exactly (its slacks are positive semidefinite)."""
    dde = random_lure_dde(seed)
    mu = frac * linearisation_rates(dde).ceiling
    w = np.exp(-2 * mu * np.asarray(dde.delays))
    ipm = _Lmi(dde, "krasovskii", "IPM", False, {})
    sol = solve_margin(ipm.margin_lmi(2 * mu, w))
    status, found = _Lmi(dde, "krasovskii", "CLARABEL", False, {})._conic("CLARABEL", 2 * mu, w, {})
    assert sol.status == "optimal" and status == "CLARABEL: optimal"
    assert found[0] - 3e-6 <= sol.s <= found[0] + 1e-7
    theta = ipm.theta(sol.X[0], list(sol.X[1:]), [], sol.t, 2 * mu, w)
    scale = np.abs(theta).max()
    assert np.linalg.eigvalsh(theta)[-1] <= -sol.s + 1e-12 * scale
    assert np.linalg.eigvalsh(sol.X[0])[0] >= sol.s - 1e-12 and np.trace(sol.X[0]) == pytest.approx(1.0, abs=1e-12)
    assert all(np.linalg.eigvalsh(q)[0] >= -1e-12 for q in sol.X[1:]) and np.all(sol.t > 0)
    # the multiplier gives the same slope ds/dc as Clarabel's (envelope theorem)
    slope_ipm = ipm.sensitivity(sol.X[0], list(sol.X[1:]), [], sol.t, sol.Z)
    slope_cl = ipm.sensitivity(*found[1], found[2])
    np.testing.assert_allclose(slope_ipm, slope_cl, rtol=2e-2, atol=1e-4 * np.abs(slope_cl).max())


def test_iteration_limit_is_not_optimal():
    dde = random_lure_dde(1)
    lmi = _Lmi(dde, "krasovskii", "IPM", False, {"max_iter": 2})
    sol = solve_margin(lmi.margin_lmi(0.2, np.exp(-0.2 * np.asarray(dde.delays))), max_iter=2)
    assert sol.status == "iteration limit" and sol.s == -np.inf and sol.Z is None
    status, values, margin, gradient = lmi.solve(0.2, np.exp(-0.2 * np.asarray(dde.delays)))
    assert status == "IPM: iteration limit" and values is None and margin == -np.inf and np.all(np.isnan(gradient))


@pytest.mark.parametrize("seed", [2, 6])
def test_certified_rate_matches_the_clarabel_search(seed):
    """The default solver ("auto" -> IPM at n = 10) certifies the rate the Clarabel search does, to rtol * ceiling,
    with no fallback solve; the certificate re-checks."""
    dde = random_lure_dde(seed)
    rates = linearisation_rates(dde)
    ipm = krasovskii_certificate(dde, rates=rates)
    clarabel = krasovskii_certificate(dde, rates=rates, solver="CLARABEL")
    assert ipm.verdict == clarabel.verdict == "holds" and ipm.solver_status == "IPM: optimal"
    assert ipm.solves == 2 * ipm.rounds
    assert abs(ipm.rate - clarabel.rate) <= 1e-3 * rates.ceiling
    assert ipm.lambda_max_theta <= -ipm.margin < 0


def test_auto_keeps_clarabel_for_small_lmis():
    """Below size 18 Clarabel is as fast or faster per solve (benchmarks/RESULTS.md), so "auto" takes it."""
    cert = krasovskii_certificate(closed_loop_dde(pendulum(1.0), linear_controller(PENDULUM_ALPHA)))
    assert cert.solver_status.startswith("CLARABEL")


@pytest.mark.parametrize(
    "solver,dde",
    [
        ("IPM", lambda: random_lure_dde(1, n=4)),
        ("CLARABEL", lambda: closed_loop_dde(pendulum(1.0), linear_controller(PENDULUM_ALPHA))),
    ],
)
def test_bad_solver_option_is_inconclusive_not_an_exception(solver, dde):
    cert = krasovskii_certificate(dde(), solver=solver, solver_options={"no_such_option": 1}, fallback=False)
    assert cert.verdict == "inconclusive" and cert.P is None and "solver error" in cert.solver_status


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(4, 8),
    r=st.integers(1, 4),
    frac=st.floats(0.05, 1.2),
    delay_dependent=st.booleans(),
)
def test_margin_matches_clarabel_on_random_structured_lmis(seed, n, r, frac, delay_dependent):
    """Random Lur'e systems (sizes 13 to 28, with and without the delay-dependent R_j terms), rates below and
    above the ceiling: the IPM reaches an optimal status and Clarabel's margin to its tolerance."""
    system = random_lure_system(seed, n=n, r=min(r, n))
    dde = closed_loop_dde(system, linear_controller(np.zeros((2, n))))
    mu = frac * max(linearisation_rates(dde, vertices=False).linearised, 0.05)
    w = np.exp(-2 * mu * np.asarray(dde.delays))
    ipm = _Lmi(dde, "krasovskii", "IPM", False, {}, delay_dependent)
    sol = solve_margin(ipm.margin_lmi(2 * mu, w))
    with warnings.catch_warnings():  # an inaccurate Clarabel solve says so in its status
        warnings.simplefilter("ignore", UserWarning)
        status, found = _Lmi(dde, "krasovskii", "CLARABEL", False, {}, delay_dependent)._conic(
            "CLARABEL", 2 * mu, w, {}
        )
    assert sol.status == "optimal"
    if status == "CLARABEL: optimal":
        assert found[0] - 3e-6 <= sol.s <= found[0] + 1e-6
