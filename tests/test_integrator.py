"""Accuracy, order, batching, blow-up and input validation of the DDE integrator (issue 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from seqpred_verify.errors import InputError, NotCommensurateError
from seqpred_verify.integrate import Lag, aligned_step, solve_dde
from seqpred_verify.model.history import CallableHistory, ConstantHistory


def exact_minus_delay(t: np.ndarray) -> np.ndarray:
    """Exact solution of x'(t) = -x(t - 1), x = 1 on [-1, 0]: sum_j (-1)^j (t - j + 1)^j / j!."""
    out = np.zeros_like(t)
    for i, tt in enumerate(t):
        out[i] = sum(
            (-1) ** j * (tt - j + 1) ** j / math.factorial(j) for j in range(int(math.floor(tt)) + 2) if tt - j + 1 >= 0
        )
    return out


def _minus_delay(h: float):
    return solve_dde(lambda t, y, lag, st: -lag[0][:, 0, :], ConstantHistory([1.0]), 10.0, [Lag((1.0,))], h=h)


def test_order_and_accuracy_against_exact_piecewise_polynomial():
    hs = [1 / 128, 1 / 256, 1 / 512, 1 / 1024]
    errs = []
    for h in hs:
        r = _minus_delay(h)
        errs.append(np.abs(r.y[0, :, 0] - exact_minus_delay(r.t)).max())
    orders = np.log2(np.array(errs[:-2]) / np.array(errs[1:-1]))  # two halvings above the round-off floor
    first = np.log2(errs[0] / errs[1])
    assert first >= 3.9 and orders.min() >= 3.7, (errs, orders)
    # the third halving reaches the round-off floor: the error at h = 1/1024 is the bound
    assert errs[-1] <= 1e-10


def _jump_exact() -> sp.Piecewise:
    """y' = -y + w(t - 1) with w(s) = y(s) for s >= 0 and 0 for s < 0, y = 1 on [-1, 0].

    Method of steps, done symbolically: on [k, k+1], y' = -y + y_{k-1}(t - 1).
    """
    t = sp.symbols("t", real=True)
    pieces = [sp.exp(-t)]  # on [0, 1] the input is 0
    for k in range(1, 4):
        c = sp.symbols("c")
        rhs_prev = pieces[k - 1].subs(t, t - 1)
        yk = sp.exp(-t) * (c + sp.integrate(sp.exp(t) * rhs_prev, (t, k, t)))
        val = pieces[k - 1].subs(t, k)
        yk = yk.subs(c, sp.solve(sp.Eq(yk.subs(t, k), val), c)[0])
        pieces.append(sp.simplify(yk))
    return t, pieces


def _jump_rhs(t, y, lag, started):
    w = np.where(started[0][None, :, None], lag[0], 0.0)[:, 0, :]
    return -y + w


def test_input_jump_keeps_fourth_order():
    t, pieces = _jump_exact()
    fs = [sp.lambdify(t, p, "numpy") for p in pieces]

    def exact(tt):
        k = np.minimum(np.floor(tt + 1e-12).astype(int), 3)
        return np.array([fs[i](v) for i, v in zip(k, tt, strict=True)], dtype=float)

    errs = []
    for h in [1 / 32, 1 / 64, 1 / 128, 1 / 256]:
        r = solve_dde(_jump_rhs, ConstantHistory([1.0]), 4.0, [Lag((1.0,))], h=h)
        errs.append(np.abs(r.y[0, :, 0] - exact(r.t)).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert orders.min() >= 3.7, (errs, orders)


def test_pointwise_jump_handling_would_lose_the_order():
    """Reading the jump pointwise (ignoring `started`, using s >= 0) degrades the order: the one-sided rule matters."""

    def naive(t, y, lag, started):
        return -y + (lag[0][:, 0, :] if t - 1.0 >= -1e-12 else 0.0)

    errs = []
    for h in [1 / 32, 1 / 64, 1 / 128]:
        ref = solve_dde(_jump_rhs, ConstantHistory([1.0]), 2.0, [Lag((1.0,))], h=h)
        r = solve_dde(naive, ConstantHistory([1.0]), 2.0, [Lag((1.0,))], h=h)
        errs.append(np.abs(r.y - ref.y).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert orders.max() < 2.5, orders


def test_zero_delay_limit_equals_solve_ivp():
    def f(t, y):
        return np.array([y[1], -np.sin(y[0]) - 0.1 * y[1] + np.cos(t)])

    h = 1e-3
    r = solve_dde(lambda t, y, lag, st: f(t, y[0])[None], ConstantHistory([1.0, 0.0]), 5.0, [], h=h)
    ref = solve_ivp(f, (0.0, 5.0), [1.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True)
    err = np.abs(r.y[0] - ref.sol(r.t).T).max()
    assert err < 1e-11, err


def test_batch_equals_separate_runs():
    rng = np.random.default_rng(3)
    vals = rng.normal(size=(6, 2))

    def rhs(t, y, lag, st):
        xd = lag[0][:, 0, :]
        return np.stack([y[:, 1], -np.sin(y[:, 0]) - 0.5 * xd[:, 1] + 0.3 * np.tanh(xd[:, 0])], axis=1)

    batch = solve_dde(rhs, ConstantHistory(vals), 8.0, [Lag((0.7,))], h_max=0.01)
    for b in range(vals.shape[0]):
        one = solve_dde(rhs, ConstantHistory(vals[b]), 8.0, [Lag((0.7,))], h_max=0.01)
        assert np.abs(one.y[0] - batch.y[b]).max() <= 1e-13


def test_step_choice_aligns_every_delay():
    h, K = aligned_step([2.0, 1.0, 0.5], 0.03)
    assert h == pytest.approx(0.5 / 17) and list(K) == [68, 34, 17]
    h, K = aligned_step([1.0, 0.1], 0.01)
    assert h == pytest.approx(0.01) and list(K) == [100, 10]
    with pytest.raises(NotCommensurateError, match="pass h explicitly"):
        aligned_step([1.0, math.sqrt(2.0)], 0.01)
    with pytest.raises(InputError, match="span too many steps") as info:  # 1 / 1e-9 steps: no int64 overflow
        aligned_step([1e-9, 1.0], 0.01)
    assert info.value.argument == "delays" and "1e+09" in str(info.value)


def exact_minus_irrational_delay(t: np.ndarray) -> np.ndarray:
    """Exact solution of x' = -x(t - 1/sqrt 2), x = 1 on [-1/sqrt 2, 0] (method of steps in closed form, mpmath).

    On [k tau, (k+1) tau] it is sum_{j <= k+1} (-1)^j (t - (j-1) tau)^j / j!, evaluated at 40 digits.
    """
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 40
    tau = 1 / mpmath.sqrt(2)
    out = []
    for tt in t:
        s = mpmath.mpf(float(tt))
        out.append(sum((-1) ** j * (s - (j - 1) * tau) ** j / mpmath.factorial(j) for j in range(int(s / tau) + 2)))
    return np.array([float(v) for v in out])


def test_irrational_delay_keeps_fourth_order():
    """A delay that no step divides: the steps holding a breaking point (sums of up to three delays) are split,
    so the measured order stays 4 (without the split it is 2: a kink of x'' inside a step costs O(h^2)).

    The order is the least-squares slope of log(max error) over five halvings (the pointwise maximum moves
    with the breaking points' places in the grid: single halvings measured 4.0, 4.3, 4.8, 2.8, 4.3)."""
    tau = 1 / math.sqrt(2)
    hs = [1 / 10, 1 / 20, 1 / 40, 1 / 80, 1 / 160]
    errs = []
    for h in hs:
        r = solve_dde(lambda t, y, lag, st: -lag[0][:, 0, :], ConstantHistory([1.0]), 5.0, [Lag((tau,))], h=h)
        assert not r.aligned and "split at breaking points" in r.message
        errs.append(np.abs(r.y[0, :, 0] - exact_minus_irrational_delay(r.t)).max())
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert order >= 3.7 and errs[-1] < 1e-11, (errs, order)


def test_irrational_delay_with_started_jump_keeps_fourth_order():
    """y' = -y + w(t - 1/sqrt 2), w = y after 0 and 0 before: the jump of the read lands inside a step and is
    taken one-sided there (the substeps before and after it); against the same problem at h / 128 on the
    grid of h = 0.2, order by least squares over four halvings."""
    tau = 1 / math.sqrt(2)

    def run(i):
        return solve_dde(_jump_rhs, ConstantHistory([1.0]), 3.0, [Lag((tau,))], h=0.2 / 2**i, save_every=2**i).y[
            0, :, 0
        ]

    ref = run(9)
    hs = 0.2 / 2 ** np.arange(5)
    errs = [np.abs(run(i) - ref).max() for i in range(5)]
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert order >= 3.7, (errs, order)


def test_blow_up_is_reported_per_trajectory():
    r = solve_dde(
        lambda t, y, lag, st: y**2 + 0.0 * lag[0][:, 0, :],
        ConstantHistory([[1.0], [-1.0]]),
        2.0,
        [Lag((0.5,))],
        h=1e-3,
        blowup_threshold=1e8,
    )
    assert r.status == -1 and not r.success
    assert list(r.blown_up) == [True, False]
    assert 0.99 < r.t_blowup[0] < 1.01 and np.isnan(r.t_blowup[1])
    assert np.isnan(r.y[0, -1]).all() and np.isfinite(r.y[1]).all()
    assert r.y[1, -1, 0] == pytest.approx(-1.0 / 3.0, abs=1e-6)  # the other member is untouched: -1/(1+t)
    assert "blew up" in r.message


def test_history_memory_is_bounded_by_the_delay():
    """The ring of past values holds 2 K + 3 half-step slots for a delay of K steps, whatever the horizon."""
    slots = [
        solve_dde(
            lambda t, y, lag, st: -lag[0][:, 0, :],
            ConstantHistory(np.ones((3, 2))),
            T,
            [Lag((0.5,))],
            h=0.01,
            save_every=10,
        ).history_slots
        for T in (1.0, 50.0)
    ]
    assert slots == [2 * 50 + 3] * 2


def test_callable_history_is_evaluated_exactly_on_the_half_grid():
    hist = CallableHistory(lambda s: np.sin(3 * s)[None, :, None], batch=1, n=1)
    r = solve_dde(lambda t, y, lag, st: lag[0][:, 0, :], hist, 0.5, [Lag((1.0,))], h=0.01)
    # x(t) = x(0) + int_0^t sin(3 (s - 1)) ds = (cos(-3) - cos(3 (t - 1))) / 3
    exact = (np.cos(-3.0) - np.cos(3 * (r.t - 1))) / 3
    assert np.abs(r.y[0, :, 0] - exact).max() < 1e-10


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"t_end": -1.0}, "t_end"),
        ({"t_end": float("nan")}, "t_end"),
        ({"h": 0.0}, "h"),
        ({"h": 2.0}, "h"),
        ({"save_every": 0}, "save_every"),
        ({"blowup_threshold": -1.0}, "blowup_threshold"),
        ({"history": np.ones(3)}, "history"),
    ],
)
def test_bad_inputs_name_the_argument(kwargs, argument):
    args = {
        "rhs": lambda t, y, lag, st: -lag[0][:, 0, :],
        "history": ConstantHistory([1.0]),
        "t_end": 1.0,
        "lags": [Lag((1.0,))],
    }
    args.update(kwargs)
    with pytest.raises(InputError) as info:
        solve_dde(**args)
    msg = str(info.value)
    assert msg.startswith(argument) and "Fix:" in msg


def test_bad_lag_and_rhs_outputs():
    with pytest.raises(InputError, match=r"Lag.delays.*> 0"):
        Lag((1.0, -0.5))
    with pytest.raises(InputError, match=r"rhs.*shape \(B, N\) = \(1, 1\)"):
        solve_dde(lambda t, y, lag, st: np.zeros(3), ConstantHistory([1.0]), 1.0, [Lag((1.0,))])
