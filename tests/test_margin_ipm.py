"""The dedicated interior-point method for the rate LMIs (certificates/conic.py) against independent references:
the Schur complement and the adjoint against dense brute force, the maximised margin against Clarabel through cvxpy
(the delay-independent, Jensen, Wirtinger and Bessel-Legendre LMIs of certificates/lmi.py), and the certified rates
and delay margins against the same searches with Clarabel."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from seqpred_verify.certificates import (
    certified_delay_margin,
    closed_loop_dde,
    krasovskii_certificate,
    linear_dde,
    linearisation_rates,
)
from seqpred_verify.certificates.conic import MarginLmi, _DenseProblem, _Problem, solve_margin
from seqpred_verify.certificates.lmi import Functional, RateLmi
from seqpred_verify.control.design import linear_controller
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum, random_lure_system

BENCH_A = np.array([[-2.0, 0.0], [0.0, -0.9]])  # the classical benchmark x' = A x + Ad x(t - h)
BENCH_AD = np.array([[-1.0, 0.0], [-1.0, -1.0]])


def random_problem(seed: int, sizes=(4, 2, 3), terms=(1, 2, 3), N: int = 7, r: int = 2) -> MarginLmi:
    """Variables of different sizes (an augmented P beside smaller Q_j, R_j) with different numbers of terms."""
    rng = np.random.default_rng(seed)
    factors = tuple(rng.normal(size=(t, 2, n, N)) for t, n in zip(terms, sizes, strict=True))
    sigma = rng.normal(size=(r, N, N))
    return MarginLmi(np.arange(len(sizes)) == 0, factors, sigma + sigma.transpose(0, 2, 1))


def spd(rng: np.random.Generator, k: int) -> np.ndarray:
    a = rng.normal(size=(k, k))
    return a @ a.T + k * np.eye(k)


def blocks(rng: np.random.Generator, prob: _Problem):
    """Random positive definite blocks (N x N, block-diagonal own blocks, multipliers)."""
    own = scipy.linalg.block_diag(*[spd(rng, n) for n in prob.sizes])
    return spd(rng, prob.N), own, rng.random(prob.r) + 1


def a_map(prob: _Problem, y: np.ndarray):
    """A(y), the blocks with S = -A(y)."""
    return tuple(-b for b in prob.slack(y))


def random_lure_dde(seed: int, n: int = 10):
    system = random_lure_system(seed, n=n, r=min(4, n))
    return closed_loop_dde(system, linear_controller(np.zeros((2, system.n))))


@pytest.mark.parametrize("kind", [_Problem, _DenseProblem])
def test_adjoint_and_schur_complement_against_dense_brute_force(kind):
    """<A^*(B), y> = sum_k tr(A_k(y) B_k), and M_ij = sum_k tr(A_{k,i} X_k A_{k,j} S_k^{-1}) built column by column
    from the map itself (no Kronecker algebra), for variables of sizes 4, 2, 3; the dense small-problem map has the
    slacks of the structured one."""
    rng = np.random.default_rng(1)
    prob = kind(random_problem(0))
    y0 = rng.normal(size=prob.m)
    for mine, ref in zip(prob.slack(y0), _Problem(random_problem(0)).slack(y0), strict=True):
        np.testing.assert_allclose(mine, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    B = blocks(rng, prob)
    y = rng.normal(size=prob.m)
    A = a_map(prob, y)
    assert prob.adjoint(*B) @ y == pytest.approx(
        sum(float(np.sum(a * b)) for a, b in zip(A, B, strict=True)), rel=1e-12
    )
    X, S = blocks(rng, prob), blocks(rng, prob)
    Si = (np.linalg.inv(S[0]), np.linalg.inv(S[1]), 1.0 / S[2])
    cols = [a_map(prob, e) for e in np.eye(prob.m)]
    dense = np.array(
        [
            [
                np.trace(ai[0] @ X[0] @ aj[0] @ Si[0])
                + np.trace(ai[1] @ X[1] @ aj[1] @ Si[1])
                + np.sum(ai[2] * X[2] * aj[2] * Si[2])
                for aj in cols
            ]
            for ai in cols
        ]
    )
    M = prob.schur(X, Si)
    np.testing.assert_allclose(M, (dense + dense.T) / 2, rtol=0, atol=1e-12 * np.abs(dense).max())


@pytest.mark.parametrize(
    "method,order", [("krasovskii", None), ("krasovskii", 0), ("krasovskii", 2), ("halanay", None)]
)
def test_theta_matches_the_cvxpy_expression(method, order):
    """Theta of the congruence terms at p (what the IPM and the numpy re-check use) equals the value of the
    parametrised cvxpy expression (built from the affine decomposition of the factors in p, with parameters p_i and
    p_i p_j), on a 2-delay Lur'e system with nonlinearities."""
    rng = np.random.default_rng(2)
    lmi = RateLmi(random_lure_dde(3, n=3), Functional(method, order), ("CLARABEL",), {})
    sizes = [v[0][0].shape[0] for v in lmi.terms(lmi.params(0.1))]
    X, t = [spd(rng, m) for m in sizes], rng.random(len(lmi.sigma))
    p = np.array([0.35, 0.6, 0.8])
    cvx = lmi._set(p)
    for var, val in zip(cvx.X, X, strict=True):
        var.value = val
    cvx.t.value = t
    np.testing.assert_allclose(lmi.theta(X, t, p), cvx.theta.value, rtol=1e-12, atol=1e-12)


def test_wirtinger_theta_against_the_paper_formula():
    """The Wirtinger (order 1) LMI of x' = a x + b x(t - h) at rate 0, written out from Seuret & Gouaisbaut (2013):
    xi = (x, Omega_0), xi' = (a x + b x_h, (x - x_h) / h), V' = 2 xi^T P xi' + q (x^2 - x_h^2) + h^2 r x'^2
    - r (x - x_h)^2 - 3 r (x + x_h - 2 Omega_0)^2 with P = Ptilde - diag(0, h q), on zeta = (x, x_h, Omega_0)."""
    a, b, h = -0.5, -1.2, 0.8
    lmi = RateLmi(linear_dde([[a]], [(h, [[b]])]), Functional("krasovskii", 1), ("CLARABEL",), {})
    Pt, q, r = np.array([[2.0, 0.3], [0.3, 1.5]]), 0.7, 0.4
    P = Pt - np.diag([0.0, h * q])
    xi, dxi = np.array([[1.0, 0, 0], [0, 0, 1.0]]), np.array([[a, b, 0], [1 / h, -1 / h, 0]])
    e0, e1, der = np.array([1.0, -1.0, 0.0]), np.array([1.0, 1.0, -2.0]), np.array([a, b, 0.0])
    paper = xi.T @ P @ dxi + dxi.T @ P @ xi + q * np.diag([1.0, -1.0, 0.0])
    paper += h**2 * r * np.outer(der, der) - r * np.outer(e0, e0) - 3 * r * np.outer(e1, e1)
    theta = lmi.theta([Pt, np.array([[q]]), np.array([[r]])], np.zeros(0), lmi.params(0.0))
    np.testing.assert_allclose(theta, paper, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("seed,frac", [(1, 0.3), (1, 0.98), (6, 0.5), (6, 0.9), (7, 0.77)])
def test_margin_matches_clarabel_and_is_attained(seed, frac):
    """The maximised margin equals Clarabel's to the IPM's tolerance (3e-6) on the n = 10 Krasovskii LMI, on both
    sides of the root; the returned point attains it exactly (its slacks are positive semidefinite)."""
    dde = random_lure_dde(seed)
    mu = frac * linearisation_rates(dde).ceiling
    ipm = RateLmi(dde, Functional("krasovskii"), ("IPM",), {})
    p = ipm.params(mu)
    sol = solve_margin(ipm.margin_lmi(p))
    status, found = RateLmi(dde, Functional("krasovskii"), ("CLARABEL",), {})._conic("CLARABEL", p, {})
    assert sol.status == "optimal" and status == "optimal"
    assert found.s - 3e-6 <= sol.s <= found.s + 1e-7
    theta = ipm.theta(sol.X, sol.t, p)
    scale = np.abs(theta).max()
    assert np.linalg.eigvalsh(theta)[-1] <= -sol.s + 1e-12 * scale
    assert np.linalg.eigvalsh(sol.X[0])[0] >= sol.s - 1e-12 and np.trace(sol.X[0]) == pytest.approx(1.0, abs=1e-12)
    assert all(np.linalg.eigvalsh(q)[0] >= -1e-12 for q in sol.X[1:]) and np.all(sol.t > 0)
    # the multiplier gives the same slope ds/dp as Clarabel's (envelope theorem)
    slope_ipm = ipm.sensitivity(sol.X, sol.t, sol.Z, p)
    slope_cl = ipm.sensitivity(found.X, found.t, found.Z, p)
    np.testing.assert_allclose(slope_ipm, slope_cl, rtol=2e-2, atol=1e-4 * np.abs(slope_cl).max())


@pytest.mark.parametrize(("h", "order"), [(1.0, 1), (3.0, 2), (3.0, 3)])
def test_bessel_legendre_margins_match_clarabel_on_both_sides_of_the_root(h, order):
    """The augmented LMIs (P of size 2 (1 + N) beside the 2 x 2 Q, R): the IPM's margin equals Clarabel's to 3e-6 at
    rates below and above the certified one (the classical benchmark at delay h), and both certify below, neither
    above."""
    dde = linear_dde(BENCH_A, [(h, BENCH_AD)])
    rate = krasovskii_certificate(dde, order=order, solver="CLARABEL").rate
    ipm = RateLmi(dde, Functional("krasovskii", order), ("IPM",), {})
    clarabel = RateLmi(dde, Functional("krasovskii", order), ("CLARABEL",), {})
    for frac in (0.5, 0.9, 1.1, 1.5):
        p = ipm.params(frac * rate)
        a, b = ipm.solve(p), clarabel.solve(p)
        assert a.status == "IPM: optimal" and b.status == "CLARABEL: optimal"
        assert b.s - 3e-6 <= a.s <= b.s + 1e-7
        assert (a.solution is not None) == (b.solution is not None) == (frac < 1)


def test_delay_margins_of_the_ipm_and_clarabel_agree():
    """At rate 0 the margins near the largest certified delay are about 1e-8: with its refinement (solve_margin's
    refine) the IPM's bisection finds Clarabel's delay margin (Wirtinger, the classical benchmark, 6.0592) to the
    bisection's tolerance."""
    ipm = certified_delay_margin(BENCH_A, BENCH_AD, order=1, solver="IPM")
    clarabel = certified_delay_margin(BENCH_A, BENCH_AD, order=1, solver="CLARABEL")
    assert ipm.status == "IPM: optimal" and clarabel.status == "CLARABEL: optimal"
    assert ipm.lower == pytest.approx(clarabel.lower, rel=3e-5) and ipm.lower >= 6.059


def test_refinement_reaches_margins_below_the_tolerance():
    """At h = 6.059 (order 1) Clarabel's margin is 1.3e-8: the IPM at its tolerance 3e-6 stops at a negative s (not
    certified); refined, it certifies (s > 0) and stays below Clarabel's."""
    dde = linear_dde(BENCH_A, [(6.059, BENCH_AD)])
    lmi = RateLmi(dde, Functional("krasovskii", 1), ("IPM",), {})
    reference = RateLmi(dde, Functional("krasovskii", 1), ("CLARABEL",), {}).solve(lmi.params(0.0))
    plain = solve_margin(lmi.margin_lmi(lmi.params(0.0)))
    refined = solve_margin(lmi.margin_lmi(lmi.params(0.0)), refine=1e-8)
    assert 0 < reference.s < 1e-7 and plain.status == refined.status == "optimal"
    assert plain.s < 0 < refined.s <= reference.s + 1e-9
    assert lmi.recheck(refined.X, refined.t, lmi.params(0.0)) is not None


def test_iteration_limit_is_not_optimal():
    dde = random_lure_dde(1)
    lmi = RateLmi(dde, Functional("krasovskii"), ("IPM",), {"max_iter": 2})
    sol = solve_margin(lmi.margin_lmi(lmi.params(0.1)), max_iter=2)
    assert sol.status == "iteration limit" and sol.s == -np.inf and sol.Z is None
    res = lmi.solve(lmi.params(0.1))
    assert res.status == "IPM: iteration limit" and res.solution is None and res.s == -np.inf
    assert np.all(np.isnan(res.gradient))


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
    order=st.sampled_from([None, None, 0, 1]),
)
def test_margin_matches_clarabel_on_random_structured_lmis(seed, n, r, frac, order):
    """Random Lur'e systems (delay-independent LMIs of sizes 13 to 28, delay-dependent ones of orders 0 and 1 with
    n <= 6, sizes 13 to 34), rates below and above the ceiling: the IPM reaches an optimal status and Clarabel's
    margin to its tolerance."""
    n = n if order is None else min(n, 6)
    system = random_lure_system(seed, n=n, r=min(r, n))
    dde = closed_loop_dde(system, linear_controller(np.zeros((2, n))))
    mu = frac * max(linearisation_rates(dde, vertices=False).linearised, 0.05)
    ipm = RateLmi(dde, Functional("krasovskii", order), ("IPM",), {})
    sol = solve_margin(ipm.margin_lmi(ipm.params(mu)))
    with warnings.catch_warnings():  # an inaccurate Clarabel solve says so in its status
        warnings.simplefilter("ignore", UserWarning)
        status, found = RateLmi(dde, Functional("krasovskii", order), ("CLARABEL",), {})._conic(
            "CLARABEL", ipm.params(mu), {}
        )
    assert sol.status == "optimal"
    if status == "optimal":
        assert found.s - 3e-6 <= sol.s <= found.s + 1e-6
