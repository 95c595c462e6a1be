"""Closed loops of the paper's examples (issue 3): an independent integration, convergence at the rate of the
linearised closed loop, prediction, baselines, one call of f per stage, and design validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from seqpred_verify import (
    ConstantHistory,
    GuaranteeError,
    InputError,
    RetardedSystem,
    get_example,
    linear_controller,
    simulate,
    simulate_no_predictor,
    state_feedback,
)
from seqpred_verify.certificates.spectral import spectral_abscissa

ALPHA = np.array([-25.0, -25.0])


def pendulum_f(x, xd, u):
    """(pen) written out: x1' = x2, x2' = u/(M l^2) - zeta/(M l^2) x2(t - delta) + (g/l) sin x1."""
    return np.array([x[1], 0.1 * u - 0.05 * xd[1] + 0.98 * np.sin(x[0])])


def method_of_steps(
    case: str, T: float, d_plant: float | None = None, tau_plant: float | None = None
) -> tuple[np.ndarray, callable]:
    """Integrate the paper's closed loop (sq')/(sqf) or (psq) by the method of steps with DOP853.

    Every delay is a multiple of the prediction step, so on each interval of that length every delayed value
    comes from an earlier interval (dense output) or from the initial data: an ODE per interval. The input
    u(s) = alpha(z_m(s)) is 0 for s < 0; on an interval, s lies on one side of 0 (the one-sided value).
    """
    if case == "S1":
        d, delta, m, k, tau, out = 2.0, 1.0, 4, 1.3, 0.0, False
    else:
        d, delta, m, k, tau, out = 1.0, 2.0, 20, 3.1, 1.0, True
    step = (d + tau) / m
    d_plant = d if d_plant is None else d_plant
    tau_plant = tau if tau_plant is None else tau_plant
    nb = m + 2 if out else m + 1  # blocks: x, (zhat_0,) z_1..z_m
    init = np.concatenate([[1.0, 0.0]] + [[0.2, 0.1]] * (nb - 1))
    pieces: list = []

    def value(s: float) -> np.ndarray:
        if s <= 0:
            return init
        i = min(int(s / step), len(pieces) - 1)
        return pieces[i](s)

    def u_at(s: float, s_lo: float) -> float:
        return 0.0 if s_lo < -1e-9 else float(ALPHA @ value(s)[-2:])

    t0 = 0.0
    while t0 < T - 1e-12:
        lo = t0

        def rhs(t, X, lo=lo):
            B = X.reshape(nb, 2)
            D = value(t - delta).reshape(nb, 2)
            dX = np.empty_like(B)
            dX[0] = pendulum_f(B[0], D[0], u_at(t - d_plant, lo - d_plant))
            if not out:
                for i in range(1, m + 1):
                    lag = d - i * step
                    ui = u_at(t - lag, lo - lag) if lag > 1e-12 else float(ALPHA @ B[m])
                    prev = B[i - 1]
                    dX[i] = pendulum_f(B[i], D[i], ui) - k * (value(t - step).reshape(nb, 2)[i] - prev)
            else:
                y = value(t - tau_plant)[0]
                dX[1] = pendulum_f(B[1], D[1], u_at(t - d - tau, lo - d - tau))
                dX[1] += np.array([1.0, 1.5]) * (y - B[1, 0])
                for i in range(1, m + 1):
                    lag = d + tau - i * step
                    ui = u_at(t - lag, lo - lag) if lag > 1e-12 else float(ALPHA @ B[m + 1])
                    dX[i + 1] = pendulum_f(B[i + 1], D[i + 1], ui) - k * (value(t - step).reshape(nb, 2)[i + 1] - B[i])
            return dX.ravel()

        sol = solve_ivp(rhs, (t0, t0 + step), value(t0), method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
        pieces.append(sol.sol)
        t0 += step
    return init, value


@pytest.mark.parametrize(("case", "name", "T"), [("S1", "pendulum-s1", 12.0), ("O1", "pendulum-o1", 5.0)])
def test_agrees_with_independent_method_of_steps(case, name, T):
    ex = get_example(name)
    r = simulate(ex.design, ex.x_history, ex.z_history, T=T, h_max=0.0025, save_dt=0.1)
    _, value = method_of_steps(case, T)
    ref = np.array([value(t) for t in r.t[1:]])
    ours = np.concatenate([r.x[0, 1:, None, :], r.z[0, 1:]], axis=1).reshape(len(r.t) - 1, -1)
    err = np.abs(ours - ref).max()
    assert err <= 1e-8, err


@pytest.mark.parametrize(
    ("case", "name", "plant"),
    [("S1", "pendulum-s1", {"plant_d": 2.5}), ("O1", "pendulum-o1", {"plant_d": 1.2, "plant_tau": 1.5})],
)
def test_delay_mismatch_agrees_with_independent_method_of_steps(case, name, plant):
    """The plant's actual delays may differ from the design's (``plant_d``, ``plant_tau``)."""
    ex = get_example(name)
    r = simulate(ex.design, ex.x_history, ex.z_history, T=5.0, h_max=0.0025, save_dt=0.1, **plant)
    _, value = method_of_steps(case, 5.0, plant.get("plant_d"), plant.get("plant_tau"))
    ref = np.array([value(t) for t in r.t[1:]])
    ours = np.concatenate([r.x[0, 1:, None, :], r.z[0, 1:]], axis=1).reshape(len(r.t) - 1, -1)
    assert np.abs(ours - ref).max() <= 1e-8
    if case == "O1":  # y(t) = x_1(t - plant_tau)
        k = int(round(1.5 / (r.t[1] - r.t[0])))
        np.testing.assert_allclose(r.y[0, k:, 0], r.x[0, :-k, 0], rtol=0, atol=0)


def linearised_factors(ex) -> dict[str, float]:
    """Spectral abscissae of the closed loop linearised at 0 (sin'(0) = 1), factor by factor.

    In the coordinates (x, e_1..e_m) of (er) the linearised loop is block triangular: the delay-free loop
    x' = (A + BK) x + A_1 x(t - delta), m copies of the predictor error e' = A e + A_1 e(t - delta) - k e(t - d/m)
    (and, for output feedback, the observer error e' = (A - L H) e + A_1 e(t - delta)). Repeated factors give
    defective roots, which a discretisation of the whole loop resolves badly; each factor alone is well posed.
    """
    des, s = ex.design, ex.design.system.structure
    A, A1, dl = s.A[0] + s.E @ s.C[0], s.A[1], des.system.delays[0]
    out = {
        "loop": spectral_abscissa(A + s.B @ des.controller.K, [(dl, A1)]),
        "predictor": spectral_abscissa(A, [(dl, A1), (des.spacing, -des.gain * np.eye(2))]),
    }
    if des.observer is not None:
        out["observer"] = spectral_abscissa(A - des.observer.L @ s.H, [(dl, A1)])
    assert all(v.converged for v in out.values())
    return {k: v.abscissa for k, v in out.items()}


def tail_rate(t, norm, lo=1e-11, hi=1e-4):
    win = (norm < hi) & (norm > lo) & (t > t[np.argmax(norm)])
    assert win.sum() > 50, "window too short: extend T"
    return -np.polyfit(t[win], np.log(norm[win]), 1)[0]


@pytest.mark.parametrize(("name", "T"), [("pendulum-s1", 40.0), ("pendulum-s2", 90.0), ("pendulum-o1", 90.0)])
def test_paper_cases_converge_at_the_linearised_rate(name, T):
    """Thresholds from an independent figure, the exact rates of the linearised loop (spectral abscissae).

    The first stage's error (e_1 of (er), or the observer error e~_0 of (e0)) is governed by a simple root of
    its factor: its fitted tail rate must match that factor's rate to 10%. The plant state sums the cascade of
    stage errors, whose repeated roots add polynomial factors t^j, so its fitted rate lies below the exact
    asymptotic rate: it must lie in [0.6, 1.02] times it.
    """
    ex = get_example(name)
    des = ex.design
    r = simulate(des, ex.x_history, ex.z_history, T=T, h_max=0.01, save_dt=0.1)
    assert r.success
    lam = linearised_factors(ex)
    dt = r.t[1] - r.t[0]
    if r.kind == "state":
        sh = int(round(des.spacing / dt))
        first, t_first, rate_first = r.z[0, :-sh, 0] - r.x[0, sh:], r.t[:-sh], -lam["predictor"]
    else:
        sh = int(round(des.tau / dt))
        first, t_first, rate_first = r.z[0, sh:, 0] - r.x[0, :-sh], r.t[sh:], -lam["observer"]
    assert tail_rate(t_first, np.linalg.norm(first, axis=-1)) == pytest.approx(rate_first, rel=0.10)
    exact = -max(lam.values())
    nx = r.state_norm[0]
    assert 0.6 * exact <= tail_rate(r.t, nx) <= 1.02 * exact
    assert nx[-1] < 1e-6 * nx.max()


def test_prediction_error_tends_to_zero():
    ex = get_example("pendulum-s1")
    r = simulate(ex.design, ex.x_history, ex.z_history, T=40.0)
    err = np.linalg.norm(r.prediction_error[0], axis=-1)
    assert r.prediction_t[-1] == pytest.approx(38.0)
    assert err[-1] < 1e-7 * err.max()


def test_no_predictor_baseline_of_s1_does_not_converge():
    ex = get_example("pendulum-s1")
    d = ex.design
    r = simulate_no_predictor(d.system, d.controller, ex.x_history, d=d.d, T=30.0)
    assert r.blown_up[0] or r.state_norm[0, -1] > 10 * r.state_norm[0, 0]


def test_nonzero_predictor_histories_and_batches():
    ex = get_example("pendulum-o1")
    rng = np.random.default_rng(0)
    xh = ConstantHistory(rng.uniform(-1, 1, size=(4, 2)))
    zh = ConstantHistory(rng.uniform(-1, 1, size=(4, 21 * 2)))
    r = simulate(ex.design, xh, zh, T=4.0)
    assert r.z.shape == (4, r.t.size, 21, 2) and r.x.shape == (4, r.t.size, 2)
    np.testing.assert_allclose(r.z[:, 0].reshape(4, -1), zh.value)
    one = simulate(ex.design, ConstantHistory(xh.value[2]), ConstantHistory(zh.value[2]), T=4.0)
    assert np.abs(one.z[0] - r.z[2]).max() <= 1e-13


def test_one_call_of_f_per_stage_for_plant_and_all_predictors():
    ex = get_example("pendulum-s1")
    calls = []
    sysx = ex.design.system

    def f(x, xd, u):
        calls.append(x.shape)
        return sysx.f(x, xd, u)

    counted = RetardedSystem(f=f, n=2, p=1, delays=sysx.delays)
    des = state_feedback(counted, ex.design.controller, d=2.0, L_f=1.0, gain=1.3, m=4)
    calls.clear()
    r = simulate(des, ex.x_history, ex.z_history, T=1.0, engine="numpy")
    assert len(calls) == r.raw.nfev and set(calls) == {(1, 5, 2)}


def test_design_validation_and_guarantees():
    ex = get_example("pendulum-s1")
    sys_, ctl = ex.design.system, ex.design.controller
    with pytest.raises(GuaranteeError, match=r"m=4.*corrected bound \(m'\)"):
        state_feedback(sys_, ctl, d=2.0, L_f=1.03, gain=1.3, m=4, require="corrected")
    des = state_feedback(sys_, ctl, d=2.0, L_f=1.03, gain=1.3, m=4, require="stated")
    assert des.eps == pytest.approx(0.27) and des.bounds[0].met and not des.bounds[1].met
    assert state_feedback(sys_, ctl, d=2.0, L_f=1.03, gain=1.3, basis="corrected").m == des.bounds[1].m_min
    with pytest.raises(InputError, match=r"gain=.*must exceed L_f"):
        state_feedback(sys_, ctl, d=2.0, L_f=1.03, gain=1.0, m=4)
    with pytest.raises(InputError, match=r"^d="):
        state_feedback(sys_, ctl, d=-1.0, L_f=1.0, m=4)
    with pytest.raises(InputError, match="controller"):
        state_feedback(sys_, linear_controller([[1.0, 2.0, 3.0]]), d=1.0, L_f=1.0, m=4)
    with pytest.raises(InputError, match="x_history"):
        simulate(ex.design, ConstantHistory([1.0, 2.0, 3.0]), T=1.0)
