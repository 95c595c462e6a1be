"""Tests of seqpred_verify.certificates.lipschitz: the constants of (Lf), (Lff), (LF') and (Lh).

Measured SDP gap (LipSDP upper bound against the exact vertex value, 300 random systems with n <= 4,
k <= 2, r <= 3, slopes in [-1, 1] or [0, 1]): below 1.3e-9 (solver tolerance and margin) whenever the
S-procedure has at most two quadratic constraints ((k + 1) blocks + r nonlinearities <= 2); up to
about 10 % otherwise (median 1e-9, largest for k + 1 = 3, r = 3). The 1 % target therefore holds
only in the lossless class; elsewhere the tests check soundness and a 25 % regression bound.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from seqpred_verify.certificates.lipschitz import (
    LipschitzBound,
    lipschitz_bounds,
    lipschitz_exact_linear,
    lipschitz_exact_structured,
    lipschitz_lower,
    lipschitz_sdp,
    structured_map,
)
from seqpred_verify.errors import InputError

# --------------------------------------------------------------------------------------------------
# The paper's pendulum, Section VI, eq. (pen): x1' = x2, x2' = 0.1 u(t - d) - 0.05 x2(t - delta)
# + 0.98 sin x1 (1/(M l^2) = 0.1, zeta/(M l^2) = 0.05, g/l = 0.98), in Lur'e form.
# --------------------------------------------------------------------------------------------------
PEN_A = np.array([[[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, -0.05]]])
PEN_C = np.array([[[1.0, 0.0]], [[0.0, 0.0]]])
PEN_E = np.array([[0.0], [0.98]])
PEN_B = np.array([[0.0], [0.1]])
SLOPE = (np.array([-1.0]), np.array([1.0]))
OBS_GAIN = np.array([1.0, 1.5])  # the paper's observer gain L = [1 1.5]^T


def pendulum(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.stack([x[..., 1], 0.1 * u[..., 0] - 0.05 * xd[..., 0, 1] + 0.98 * np.sin(x[..., 0])], axis=-1)


def pendulum_observer(x: np.ndarray, xd: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """F of eq. (pob): A x + B u + g0(x, x(t - delta)) - L (y - x1), as printed in the paper."""
    return pendulum(x, xd, u) - OBS_GAIN * (y[..., :1] - x[..., :1])


def _random_system(n: int, k: int, r: int, positive: bool, seed: int, p: int = 1):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((k + 1, n, n))
    C = rng.standard_normal((k + 1, r, n))
    E = rng.standard_normal((n, r))
    B = rng.standard_normal((n, p))
    alpha = np.zeros(r) if positive else -np.ones(r)
    return A, C, E, B, alpha, np.ones(r)


# --------------------------------------------------------------------------------------------------
# Random structured systems
# --------------------------------------------------------------------------------------------------


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(1, 4),
    k=st.integers(0, 2),
    r=st.integers(0, 3),
    positive=st.booleans(),
    variant=st.sampled_from(["full", "state"]),
    seed=st.integers(0, 2**31 - 1),
)
def test_lower_exact_upper_ordering(n, k, r, positive, variant, seed):
    A, C, E, B, alpha, beta = _random_system(n, k, r, positive, seed)
    sdp = lipschitz_sdp(A, C, E, B, alpha, beta, variant=variant)
    exact = lipschitz_exact_structured(A, C, E, B, alpha, beta, variant=variant)
    f = structured_map(A, C, E, B, alpha, beta, variant=variant)
    lower = lipschitz_lower(f, n=n, k=k, p=1, variant=variant, n_samples=512, n_starts=2, maxiter=100)
    assert sdp.certified and sdp.verdict == "holds"
    assert exact.certified
    tol = 1 + 1e-9
    # every lower bound is below every certified upper bound
    for lo in (lower.lower, sdp.lower, exact.lower):
        assert lo <= exact.upper * tol
        assert lo <= sdp.upper * tol
    assert lower.witness is not None and lower.witness["ratio"] == lower.lower
    c_rows = np.linalg.norm(C.transpose(1, 0, 2).reshape(r, (k + 1) * n), axis=1)
    constraints = (k + 1) + int(np.count_nonzero(np.linalg.norm(E, axis=0) * c_rows))
    if exact.exact:
        assert exact.upper <= exact.lower * tol
        if constraints <= 2:  # lossless S-procedure: LipSDP is exact up to the solver tolerance
            assert sdp.upper <= exact.lower * (1 + 1e-6)
        else:  # measured up to ~10 %; 25 % is a regression bound, not a theorem
            assert sdp.upper <= exact.lower * 1.25


@pytest.mark.parametrize("factor", [1e-4, 1e4])
def test_bounds_scale_with_f(factor):
    A, C, E, B, alpha, beta = _random_system(3, 2, 2, False, 7)
    base = lipschitz_sdp(A, C, E, B, alpha, beta)
    scaled = lipschitz_sdp(factor * A, C, factor * E, factor * B, alpha, beta)
    assert scaled.upper == pytest.approx(factor * base.upper, rel=1e-6)
    ex, ex_s = (
        lipschitz_exact_structured(A, C, E, B, alpha, beta),
        lipschitz_exact_structured(factor * A, C, factor * E, factor * B, alpha, beta),
    )
    assert ex_s.lower == pytest.approx(factor * ex.lower, rel=1e-6)
    assert ex_s.upper == pytest.approx(factor * ex.upper, rel=1e-6)
    f = structured_map(A, C, E, B, alpha, beta)
    lo = lipschitz_lower(f, n=3, k=2, p=1, variant="full", n_samples=512, n_starts=2)
    lo_s = lipschitz_lower(
        lambda x, xd, u: factor * f(x, xd, u), n=3, k=2, p=1, variant="full", n_samples=512, n_starts=2
    )
    assert lo_s.lower == pytest.approx(factor * lo.lower, rel=1e-6)


def test_scaled_nonlinearity_argument_is_invariant():
    """E phi(C x) with C scaled by c and slopes by 1/c is the same class: same bounds."""
    A, C, E, B, alpha, beta = _random_system(3, 1, 2, True, 3)
    base = lipschitz_sdp(A, C, E, B, alpha, beta)
    moved = lipschitz_sdp(A, 1e3 * C, E, B, alpha / 1e3, beta / 1e3)
    assert moved.upper == pytest.approx(base.upper, rel=1e-6)


@pytest.mark.parametrize(
    "solver,options", [("CLARABEL", {"max_iter": 1}), ("SCS", {"max_iters": 1}), ("BARRIER", {"max_iter": 1})]
)
def test_forced_solver_failure_is_inconclusive(solver, options):
    A, C, E, B, alpha, beta = _random_system(3, 1, 2, False, 11)
    res = lipschitz_sdp(A, C, E, B, alpha, beta, solver=solver, solver_options=options, fallback=False)
    assert res.verdict == "inconclusive" and not res.certified
    assert math.isinf(res.upper)
    assert solver in res.solver_status and "optimal" not in res.solver_status.split(": ")[-1].split()
    for claimed in (1e6, None):
        assert res.to_check("lipschitz.f", claimed).verdict == "inconclusive"


def test_bad_solver_option_is_inconclusive_not_an_exception():
    A, C, E, B, alpha, beta = _random_system(2, 0, 1, False, 1)
    res = lipschitz_sdp(A, C, E, B, alpha, beta, solver="BARRIER", solver_options={"no_such_option": 1}, fallback=False)
    assert res.verdict == "inconclusive" and "error" in res.solver_status


def test_fallback_recovers_a_certificate():
    A, C, E, B, alpha, beta = _random_system(3, 1, 2, False, 11)
    ref = lipschitz_sdp(A, C, E, B, alpha, beta)
    res = lipschitz_sdp(A, C, E, B, alpha, beta, solver_options={"max_iter": 1}, fallback=True)
    assert res.certified and "CLARABEL: " in res.solver_status and "SCS: optimal" in res.solver_status
    assert res.upper == pytest.approx(ref.upper, rel=1e-4)


def test_solvers_agree():
    A, C, E, B, alpha, beta = _random_system(4, 2, 3, False, 5)
    values = [lipschitz_sdp(A, C, E, B, alpha, beta, solver=s).upper for s in ("CLARABEL", "BARRIER")]
    assert values[0] == pytest.approx(values[1], rel=1e-7)


def test_linear_case_and_zero_map():
    rng = np.random.default_rng(2)
    A = rng.standard_normal((1, 3, 3))
    res = lipschitz_sdp(A, None, None, None, None, None, variant="state")
    assert res.certified and res.upper == pytest.approx(np.linalg.norm(A[0], 2), rel=1e-8)
    zero = lipschitz_sdp(np.zeros((2, 2, 2)), None, None, np.eye(2), None, None)
    assert zero.certified and zero.upper == pytest.approx(1.0) and zero.lower == 1.0


def test_exact_linear():
    rng = np.random.default_rng(4)
    M = rng.standard_normal((1, 3, 4))
    one = lipschitz_exact_linear(M)
    assert one.exact and one.lower == pytest.approx(np.linalg.norm(M[0], 2), rel=1e-12)
    two = lipschitz_exact_linear(rng.standard_normal((2, 3, 2)))
    assert two.exact  # two blocks: the S-procedure is lossless, the KKT certificate always closes
    # brute force over the unit circles
    th = np.linspace(0, 2 * np.pi, 721)
    circ = np.stack([np.cos(th), np.sin(th)], axis=1)
    m = np.asarray(two.witness["dx"]).shape
    assert m == (2, 2)
    M2 = rng.standard_normal((2, 3, 2))
    res = lipschitz_exact_linear(M2)
    brute = np.linalg.norm(circ @ M2[0].T[None] + (circ @ M2[1].T)[:, None], axis=-1).max()
    assert brute <= res.upper * (1 + 1e-12) and res.lower <= brute * (1 + 1e-4) and res.exact
    # an additive block that dominates
    big = lipschitz_exact_linear(M2, [10 * np.eye(3)])
    assert big.lower == pytest.approx(10.0) and big.witness["extra"] == 0


# --------------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change,argument",
    [
        ({"A": np.zeros((2, 2))}, "A"),
        ({"A": np.zeros((2, 2, 3))}, "A"),
        ({"C": np.zeros((1, 1, 2))}, "C"),
        ({"E": np.array([[0.0], [np.nan]])}, "E"),
        ({"B": np.zeros((3, 1))}, "B"),
        ({"alpha": np.array([2.0])}, "alpha"),
        ({"beta": np.array([1.0, 2.0])}, "beta"),
        ({"variant": "output"}, "variant"),
        ({"solver": "MOSEK"}, "solver"),
    ],
)
def test_bad_inputs_raise_input_error(change, argument):
    kwargs = dict(A=PEN_A, C=PEN_C, E=PEN_E, B=PEN_B, alpha=SLOPE[0], beta=SLOPE[1])
    kwargs.update(change)
    for fn in (lipschitz_sdp, lipschitz_exact_structured):
        with pytest.raises(InputError) as err:
            fn(**kwargs)
        assert err.value.argument == argument


def test_bad_inputs_of_lower_and_linear():
    with pytest.raises(InputError) as err:
        lipschitz_lower(3.0, n=2, k=1, variant="full")
    assert err.value.argument == "f"
    with pytest.raises(InputError) as err:
        lipschitz_lower(pendulum, n=2, k=1, p=1, variant="nope")
    assert err.value.argument == "variant"
    with pytest.raises(InputError) as err:
        lipschitz_lower(lambda x, xd, u: x[..., :1, None], n=2, k=1, p=1, variant="full")
    assert err.value.argument == "f"
    with pytest.raises(InputError) as err:
        lipschitz_exact_linear(np.full((1, 2, 2), np.nan))
    assert err.value.argument == "M_blocks"
    with pytest.raises(InputError) as err:
        lipschitz_exact_linear(np.eye(2)[None], [np.eye(3)])
    assert err.value.argument == "extra_blocks[0]"


# --------------------------------------------------------------------------------------------------
# The paper's example, Section VI
# --------------------------------------------------------------------------------------------------


def test_pendulum_lf_is_1_03_not_1():
    """L_f of the pendulum (pen) in the norm of (Lf) is 1.03, not the paper's L_f = 1.

    Derivation. With a = Delta x(t), b = Delta x(t - delta), w = Delta u(t - d) and
    s = (sin x1 - sin z1) / (x1 - z1) in [-1, 1] (mean value theorem; every s is approached by
    difference quotients of sin),

        Delta f = [a2, 0.98 s a1 - 0.05 b2 + 0.1 w],   denominator max(|a|, |b|) + |w|.

    The input part has norm 0.1 |w|, so L_f = max(L_x, 0.1) with L_x the sup over |a|, |b| <= 1.
    Choosing b2 = -sign(s a1) and |s| = 1, the second component is 0.98 |a1| + 0.05, and with
    a = (cos t, sin t), c = |cos t|:

        |Delta f|^2 = sin^2 t + (0.98 c + 0.05)^2 = 1.0025 + 0.098 c - 0.0396 c^2,

    increasing on [0, 1] (derivative 0.098 - 0.0792 c > 0), so the maximum is at c = 1:
    1.0025 + 0.098 - 0.0396 = 1.0609 = 1.03^2. Hence L_f = L_x = 0.98 + 0.05 = 1.03, attained in
    the limit a = (1, 0), b = (0, -1), x1 -> 0. The paper's L_f = 1 is violated by 3 %.
    """
    value = 0.98 + 0.05
    assert math.isclose(math.sqrt(1.0025 + 0.098 - 0.0396), value, rel_tol=1e-12)
    res = lipschitz_bounds(PEN_A, PEN_C, PEN_E, PEN_B, *SLOPE, variant="full")
    assert res.certified and res.verdict == "holds"
    assert res.lower <= value <= res.upper
    assert res.upper <= value * (1 + 1e-8) and res.lower >= value * (1 - 1e-8)
    assert res.exact
    sdp = lipschitz_sdp(PEN_A, PEN_C, PEN_E, PEN_B, *SLOPE)
    assert value <= sdp.upper <= value * (1 + 1e-8)

    # the sampled lower bound on the real sin-pendulum, with its witness pair
    lower = lipschitz_lower(pendulum, n=2, k=1, p=1, variant="full")
    assert 1.0 < lower.lower <= value
    assert lower.lower >= value * (1 - 1e-5)
    w = lower.witness
    first, second = w["first"], w["second"]
    num = np.linalg.norm(
        pendulum(second["x"], second["xd"], second["u"]) - pendulum(first["x"], first["xd"], first["u"])
    )
    den = max(np.linalg.norm(second["x"] - first["x"]), np.linalg.norm(second["xd"] - first["xd"])) + np.linalg.norm(
        second["u"] - first["u"]
    )
    assert num / den == pytest.approx(lower.lower, rel=1e-10) and num / den > 1.0

    check = lower.to_check("lipschitz.f", claimed=1.0)
    assert check.verdict == "violated" and check.margin < 0
    assert check.evidence["counterexample"]["kind"] == "pair"
    json.dumps(check.to_json())
    assert res.to_check("lipschitz.f", claimed=1.0).verdict == "violated"
    assert res.to_check("lipschitz.f", claimed=1.04).verdict == "holds"

    # (Lff): uniform in u, the same 1.03
    state = lipschitz_bounds(PEN_A, PEN_C, PEN_E, PEN_B, *SLOPE, variant="state", n_samples=512)
    assert state.lower <= value <= state.upper <= value * (1 + 1e-8)


def _observer_hand_value() -> float:
    """L_F of (pob) in the norm of (LF'), reduced by hand to a 1-D maximisation.

    F = [x2 + l1 x1 - l1 y, 0.98 sin x1 - 0.05 x2(t - delta) + l2 x1 - l2 y + 0.1 u] (u common).
    Delta F = M0(s) a + M1 b - L Delta y with M0(s) = [[l1, 1], [l2 + 0.98 s, 0]], M1 = diag(0, -0.05).
    The y part has norm |L| = sqrt(3.25) |Delta y|; for the state part take b2 = -sign(a1), s = 1
    (l2 + 0.98 s in [0.52, 2.48]): L_x^2 = max_t (cos t + sin t)^2 + (2.48 |cos t| + 0.05)^2.
    """

    def neg(t: float) -> float:
        return -((math.cos(t) + math.sin(t)) ** 2 + (2.48 * abs(math.cos(t)) + 0.05) ** 2)

    grid = np.linspace(-math.pi / 2, math.pi / 2, 20001)
    t0 = grid[np.argmin([neg(t) for t in grid])]
    res = minimize_scalar(neg, bounds=(t0 - 1e-3, t0 + 1e-3), method="bounded", options={"xatol": 1e-12})
    return max(math.sqrt(-res.fun), math.hypot(*OBS_GAIN))


def test_pendulum_observer_lf_prime():
    """The observer map F of (pob) with L = [1, 1.5]^T: L_F = 2.7489 in (LF'), not the paper's 1.5."""
    hand = _observer_hand_value()
    A = PEN_A.copy()
    A[0] = PEN_A[0] + np.outer(OBS_GAIN, [1.0, 0.0])  # - L (y - x1) adds L x1 ...
    res = lipschitz_bounds(A, PEN_C, PEN_E, -OBS_GAIN[:, None], *SLOPE, variant="observer")  # ... and -L y
    assert res.certified and res.lower <= hand * (1 + 1e-9) and hand <= res.upper * (1 + 1e-9)
    assert res.upper == pytest.approx(2.748891662, rel=1e-8)
    assert res.to_check("lipschitz.F", claimed=1.5).verdict == "violated"
    # the sampled bound on the literal map F(x, xd, u, y), with the common u
    lower = lipschitz_lower(pendulum_observer, n=2, k=1, p=1, q=1, variant="observer")
    assert 1.5 < lower.lower <= res.upper and lower.lower >= hand * (1 - 1e-5)
    first, second = lower.witness["first"], lower.witness["second"]
    assert np.array_equal(first["u"], second["u"])  # (LF') compares with the same input
    # the textbook sign + L (y - x1) gives the same constant (a2 -> -a2 symmetry)
    A_conv = PEN_A.copy()
    A_conv[0] = PEN_A[0] - np.outer(OBS_GAIN, [1.0, 0.0])
    conv = lipschitz_sdp(A_conv, PEN_C, PEN_E, OBS_GAIN[:, None], *SLOPE, variant="observer")
    assert conv.upper == pytest.approx(res.upper, rel=1e-8)


def test_output_map_lh():
    lower = lipschitz_lower(lambda x: x[..., :1], n=2, k=0, q=1, variant="output", n_samples=256)
    exact = lipschitz_exact_linear(np.array([[[1.0, 0.0]]]))
    assert exact.exact and exact.upper == pytest.approx(1.0, rel=1e-12)
    assert lower.lower == pytest.approx(1.0, rel=1e-8) and lower.lower <= exact.upper
    assert exact.to_check("lipschitz.h", claimed=1.0).verdict == "holds"


def test_lower_is_deterministic():
    a = lipschitz_lower(pendulum, n=2, k=1, p=1, variant="full", n_samples=256, n_starts=1, seed=3)
    b = lipschitz_lower(pendulum, n=2, k=1, p=1, variant="full", n_samples=256, n_starts=1, seed=3)
    assert a.lower == b.lower
    assert np.array_equal(a.witness["first"]["x"], b.witness["first"]["x"])


def test_result_is_frozen_and_check_logic():
    res = lipschitz_sdp(PEN_A, PEN_C, PEN_E, PEN_B, *SLOPE)
    assert isinstance(res, LipschitzBound)
    with pytest.raises(AttributeError):
        res.upper = 0.0  # type: ignore[misc]
    between = LipschitzBound(
        lower=1.0,
        upper=2.0,
        gap=1.0,
        witness=None,
        multipliers=None,
        solver_status="x",
        certified=True,
        verdict="holds",
        variant="full",
        message="",
    )
    assert between.to_check("c", 1.5).verdict == "inconclusive"
    assert between.to_check("c", 2.0).verdict == "holds"
    assert between.to_check("c", 0.5).verdict == "violated"
    assert between.to_check("c").verdict == "holds"


def test_inconclusive_wording_with_and_without_a_certified_upper_bound():
    """A claim at the lower bound with no certified upper bound says so (it once read "... lies between the lower bound
    1.1 and the no certified upper bound"); with one, the claim lies between the two figures."""
    common = dict(gap=math.inf, witness=None, multipliers=None, variant="full")
    none = LipschitzBound(
        lower=1.1,
        upper=math.inf,
        solver_status="CLARABEL: infeasible",
        certified=False,
        verdict="inconclusive",
        message="LipSDP not solved to optimality (CLARABEL: infeasible)",
        **common,
    )
    check = none.to_check("lipschitz.f", 1.1)
    assert check.verdict == "inconclusive" and check.margin is None
    assert check.message.startswith("(Lf): claimed L = 1.1 is not below the lower bound 1.1, but no upper bound was")
    assert "the no certified" not in check.message and "between" not in check.message
    some = LipschitzBound(
        lower=1.1, upper=2.0, solver_status="CLARABEL: optimal", certified=True, verdict="holds", message="", **common
    )
    check = some.to_check("lipschitz.f", 1.5)
    assert check.message == (
        "(Lf): claimed L = 1.5 lies between the lower bound 1.1 and the certified upper bound 2; tighten the bounds "
        "to decide."
    )


def test_solver_statuses_are_spelled_as_in_the_rate_lmis():
    """One "NAME: status" per attempt joined by "; ", and "solver error (...)" for a raising solver
    (certificates/sdp.py, shared with the stability certificates)."""
    A, C, E, B, alpha, beta = _random_system(3, 1, 2, False, 11)
    res = lipschitz_sdp(A, C, E, B, alpha, beta, solver="BARRIER", solver_options={"bad": 1}, fallback=True)
    assert res.certified and res.solver_status.startswith("BARRIER: solver error (TypeError: ")
    assert res.solver_status.endswith("; CLARABEL: optimal")
