"""Closed loops with sequential predictors, built exactly as the paper's equations state.

State feedback, (u)+(sq) / (sq') / (sq3): the state is ``[x, z_1, ..., z_m]`` (``z_0 = x``)::

    x'   = f(x, x(t - delta), u(t - d))
    z_i' = f(z_i, z_i(t - delta), u(t - d + i d/m)) - k (z_i(t - d/m) - z_{i-1}(t)),   i = 1..m
    u(t) = alpha(z_m(t)) for t >= 0,  u(t) = 0 for t < 0.

Output feedback, (uo)+(sqo) / (sqo') / (sqo''): the state is ``[x, zhat_0, ..., zhat_m]``::

    x'      = f(x, x(t - delta), u(t - d)),          y(t) = h(x(t - tau))
    zhat_0' = F(zhat_0, zhat_0(t - delta), u(t - d - tau), y(t))
    zhat_i' = F(zhat_i, zhat_i(t - delta), u(t - d - tau + i H), h(zhat_i(t)))
              - K (zhat_i(t - H) - zhat_{i-1}(t)),    H = (d + tau)/m,  i = 1..m
    u(t) = alpha(zhat_m(t)) for t >= 0,  0 before.

Per integrator stage the right-hand side makes one vectorised call of ``alpha`` for the whole input
schedule and one call of the user's ``f`` for the plant and all predictors of all batch members
(for a Luenberger observer; a general observer map ``F`` gets one call of its own).

With ``m = 0`` the state-feedback loop is the no-predictor baseline ``u(t) = alpha(x(t))`` applied
through the delay.
"""

from __future__ import annotations

import numpy as np

from .._validate import positive
from ..errors import InputError
from ..integrate import Lag, solve_dde
from ..integrate.grid import aligned_step
from ..model.system import RetardedSystem
from .design import Controller, OutputFeedbackDesign, StateFeedbackDesign, _check_controller
from .result import ClosedLoopResult, finish, initial_histories, save_stride

__all__ = ["simulate_state_feedback", "simulate_output_feedback", "simulate_no_predictor"]


def _alpha(controller: Controller, z: np.ndarray, started: np.ndarray) -> np.ndarray:
    """alpha on a stack (B, G, n), zero where the read lies before t = 0 (the paper's u = 0 there)."""
    return np.where(started[None, :, None], controller(z), 0.0)


def simulate_state_feedback(
    design: StateFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    T: float,
    h_max: float = 0.01,
    h: float | None = None,
    save_dt: float = 0.05,
    save_derivative: bool = False,
    blowup_threshold: float = 1e8,
    plant_d: float | None = None,
) -> ClosedLoopResult:
    """Simulate (s1) under (u)+(sq') for a batch of initial histories.

    Parameters
    ----------
    design : StateFeedbackDesign
    x_history : History or array_like
        Plant histories on [-r, 0] (``n`` components; batch ``B`` or 1).
    z_history : History or array_like
        Predictor histories: ``n`` components (the same for every predictor) or ``m n`` components
        (block ``i`` for ``z_{i+1}``); batch ``B`` or 1. Nonzero values are allowed.
    T : float
        Final time.
    h_max, h : float
        Step bound, or an explicit step (see :func:`seqpred_verify.integrate.solve_dde`).
    save_dt : float
        Requested spacing of saved points (rounded so that ``d/m`` and ``d`` are multiples of it).
    save_derivative : bool
        Also save the right derivatives of the full state.
    blowup_threshold : float
        Max-norm beyond which a trajectory counts as blown up.
    plant_d : float, optional
        The plant's actual input delay, when it differs from the delay ``design.d`` the predictors
        compensate (robustness to a delay mismatch); default ``design.d``.
    """
    if not isinstance(design, StateFeedbackDesign):
        raise InputError("design", design, "must be a StateFeedbackDesign", "build it with state_feedback(...)")
    return _simulate_state(
        design.system,
        design.controller,
        design.d,
        design.m,
        design.gain,
        x_history,
        z_history,
        T=T,
        h_max=h_max,
        h=h,
        save_dt=save_dt,
        save_derivative=save_derivative,
        blowup_threshold=blowup_threshold,
        plant_d=design.d if plant_d is None else positive("plant_d", plant_d),
    )


def simulate_no_predictor(
    system: RetardedSystem,
    controller: Controller,
    x_history: object,
    *,
    d: float,
    T: float,
    h_max: float = 0.01,
    save_dt: float = 0.05,
    blowup_threshold: float = 1e8,
) -> ClosedLoopResult:
    """Baseline: ``u(t) = alpha(x(t))`` applied through the input delay, no predictors."""
    _check_controller(system, controller)
    d = positive("d", d)
    return _simulate_state(
        system,
        controller,
        d,
        0,
        0.0,
        x_history,
        None,
        T=T,
        h_max=h_max,
        h=None,
        save_dt=save_dt,
        save_derivative=False,
        blowup_threshold=blowup_threshold,
        plant_d=d,
    )


def _simulate_state(
    system: RetardedSystem,
    controller: Controller,
    d: float,
    m: int,
    gain: float,
    x_history: object,
    z_history: object,
    *,
    T: float,
    h_max: float,
    h: float | None,
    save_dt: float,
    save_derivative: bool,
    blowup_threshold: float,
    plant_d: float,
) -> ClosedLoopResult:
    n, k = system.n, system.k
    T, save_dt = positive("T", T), positive("save_dt", save_dt)
    hp = d / m if m else d
    N = (m + 1) * n
    hist = initial_histories(system, x_history, z_history, m)
    # u schedule, read from z_m: u(t - plant_d) for the plant, u(t - d + i d/m) for predictor i = 1..m-1
    lags = [Lag((plant_d,) + tuple(d - i * hp for i in range(1, m)), slice(m * n, N))]
    if m:
        lags.append(Lag((hp,), slice(n, N)))  # z_i(t - d/m), i = 1..m
    if k:
        lags.append(Lag(system.delays, slice(0, N)))  # state delays, every block
    f, alpha_c = system.f, controller

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = y.shape[0]
        X = y.reshape(B, m + 1, n)
        zsched = np.concatenate([lagged[0], X[:, m:]], axis=1) if m else lagged[0]
        started_all = np.append(started[0], True) if m else started[0]
        U = _alpha(alpha_c, zsched, started_all)  # (B, m+1, p): u(t - d + i d/m), i = 0..m
        Xd = lagged[-1].reshape(B, k, m + 1, n).transpose(0, 2, 1, 3) if k else np.empty((B, m + 1, 0, n))
        out = f(X, Xd, U)
        if m:
            out = out.copy()
            out[:, 1:] -= gain * (lagged[1].reshape(B, m, n) - X[:, :-1])
        return out.reshape(B, N)

    step = h if h is not None else _auto_h(lags, h_max)  # chosen once, for the stride and the integrator
    res = solve_dde(
        rhs,
        hist,
        T,
        lags,
        h=step,
        save_every=save_stride(step, save_dt, [hp, d, plant_d]),
        save_derivative=save_derivative,
        blowup_threshold=blowup_threshold,
    )
    return finish("state", res, system, controller, x_history, d, 0.0, hp, m, save_derivative)


def _auto_h(lags: list[Lag], h_max: float) -> float:
    return aligned_step([dl for g in lags for dl in g.delays], positive("h_max", h_max))[0]


def simulate_output_feedback(
    design: OutputFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    T: float,
    h_max: float = 0.01,
    h: float | None = None,
    save_dt: float = 0.05,
    save_derivative: bool = False,
    blowup_threshold: float = 1e8,
    plant_d: float | None = None,
    plant_tau: float | None = None,
) -> ClosedLoopResult:
    """Simulate (s1)-(y) under (uo)+(sqo') for a batch of initial histories.

    ``z_history`` gives the histories of ``zhat_0..zhat_m`` (observer and predictors): ``n``
    components (the same for all) or ``(m + 1) n``. ``plant_d`` and ``plant_tau`` are the plant's actual
    input and output delays when they differ from the design's (default ``design.d``, ``design.tau``).
    Other parameters as in :func:`simulate_state_feedback`.
    """
    if not isinstance(design, OutputFeedbackDesign):
        raise InputError("design", design, "must be an OutputFeedbackDesign", "build it with output_feedback(...)")
    system, controller, obs = design.system, design.controller, design.observer
    n, k, m = system.n, system.k, design.m
    d, tau, H, K = design.d, design.tau, design.spacing, design.gain
    T, save_dt = positive("T", T), positive("save_dt", save_dt)
    pd = d if plant_d is None else positive("plant_d", plant_d)
    ptau = tau if plant_tau is None else positive("plant_tau", plant_tau)
    N = (m + 2) * n
    hist = initial_histories(system, x_history, z_history, m + 1)
    sched = (pd, d + tau) + tuple(d + tau - i * H for i in range(1, m))  # plant, zhat_0, zhat_1..zhat_{m-1}
    lags = [Lag(sched, slice((m + 1) * n, N)), Lag((H,), slice(2 * n, N)), Lag((ptau,), slice(0, n))]
    if k:
        lags.append(Lag(system.delays, slice(0, N)))
    f, hmap, F, Lgain = system.f, system.h, obs.F, obs.L
    assert hmap is not None

    def rhs(t: float, yv: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = yv.shape[0]
        X = yv.reshape(B, m + 2, n)
        U = _alpha(controller, np.concatenate([lagged[0], X[:, m + 1 :]], axis=1), np.append(started[0], True))
        Xd = lagged[3].reshape(B, k, m + 2, n).transpose(0, 2, 1, 3) if k else np.empty((B, m + 2, 0, n))
        Yall = hmap(np.concatenate([lagged[2], X[:, 1:]], axis=1))  # h(x(t - tau)), h(zhat_0..zhat_m)
        Yin = np.concatenate([Yall[:, :1], Yall[:, 2:]], axis=1)  # y(t) for zhat_0, h(zhat_i) for i >= 1
        if Lgain is not None:
            out = f(X, Xd, U).copy()
            out[:, 1:] += (Yin - Yall[:, 1:]) @ Lgain.T
        else:
            out = np.concatenate([f(X[:, :1], Xd[:, :1], U[:, :1]), F(X[:, 1:], Xd[:, 1:], U[:, 1:], Yin)], axis=1)
        out[:, 2:] -= K * (lagged[1].reshape(B, m, n) - X[:, 1:-1])
        return out.reshape(B, N)

    step = h if h is not None else _auto_h(lags, h_max)  # chosen once, for the stride and the integrator
    res = solve_dde(
        rhs,
        hist,
        T,
        lags,
        h=step,
        save_every=save_stride(step, save_dt, [H, d, tau, ptau]),
        save_derivative=save_derivative,
        blowup_threshold=blowup_threshold,
    )
    return finish("output", res, system, controller, x_history, d, tau, H, m, save_derivative, y_delay=ptau)
