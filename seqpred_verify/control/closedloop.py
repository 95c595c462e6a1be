"""Closed loops with sequential predictors, built exactly as the paper's equations state (the numpy engine).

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
(for a Luenberger observer; a general observer map ``F`` gets one call of its own). Every call's
result is checked (shape, real numbers; integers and lists are converted) and the arrays handed to
the user's functions are read-only.

With ``m = 0`` the state-feedback loop is the no-predictor baseline ``u(t) = alpha(x(t))`` applied
through the delay.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._validate import positive, real_result
from ..errors import InputError
from ..integrate import Lag, solve_dde
from ..model.history import History
from ..model.system import RetardedSystem
from .design import Controller, OutputFeedbackDesign, StateFeedbackDesign, _check_controller
from .loop import LoopPlan, loop_plan
from .result import ClosedLoopResult, finish, initial_histories

__all__ = ["simulate_state_feedback", "simulate_output_feedback", "simulate_no_predictor", "simulate_numpy", "called"]


def called(name: str, func: Callable[..., object], shape: tuple[int, ...], *args: np.ndarray) -> np.ndarray:
    """``func(*args)`` with read-only arguments, its result checked: a real float64 array of ``shape``.

    Integer, bool and list results are converted; any other result raises :class:`InputError` naming ``name``.
    Non-finite values pass (the integrator's blow-up rule handles them).
    """
    for a in args:
        a.setflags(write=False)
    inputs = f"inputs of shape {[a.shape for a in args]}"
    fix = "return a real numpy array with the documented shape (batch axes first)"
    return real_result(name, func, func(*args), shape, inputs, fix)


def _lags(plan: LoopPlan) -> list[Lag]:
    """The delayed reads of the closed loop: input schedule, predictor spacing, output delay, state delays."""
    n, N, last = plan.n, plan.N, (plan.blocks - 1) * plan.n
    lags = [Lag(tuple(dl for dl in plan.u_delays if dl > 0), slice(last, N))]
    if plan.m:
        lags.append(Lag((plan.spacing,), slice(plan.coupled * n, N)))
    if plan.kind == "output":
        lags.append(Lag((plan.plant_tau,), slice(0, n)))
    if plan.state_delays:
        lags.append(Lag(plan.state_delays, slice(0, N)))
    return lags


def _inputs(plan: LoopPlan, controller: Controller, p: int, X: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
    """u(t - u_delays[b]) for every block (B, blocks, p): alpha of the last block's reads, 0 before t = 0."""
    if plan.blocks > 1:
        z, on = np.concatenate([lagged[0], X[:, -1:]], axis=1), np.append(started[0], True)
    else:
        z, on = lagged[0], started[0]
    U = called("alpha", controller.alpha, (*z.shape[:2], p), z)
    return np.where(on[None, :, None], U, 0.0)


def _rhs(plan: LoopPlan, system: RetardedSystem, controller: Controller, observer: object) -> Callable[..., np.ndarray]:
    """The closed loop's right-hand side for :func:`~seqpred_verify.integrate.solve_dde`."""
    n, k, nb, m = plan.n, len(plan.state_delays), plan.blocks, plan.m
    c0, out_kind = plan.coupled, plan.kind == "output"
    F = getattr(observer, "F", None)
    Lgain = getattr(observer, "L", None)

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = y.shape[0]
        X = y.reshape(B, nb, n)
        U = _inputs(plan, controller, system.p, X, lagged, started)
        Xd = lagged[-1].reshape(B, k, nb, n).transpose(0, 2, 1, 3) if k else np.empty((B, nb, 0, n))
        if out_kind:
            out = _output_part(system, F, Lgain, X, Xd, U, lagged[2])
        else:
            out = called("f", system.f, (B, nb, n), X, Xd, U)
        if m:
            out = out.copy()
            out[:, c0:] -= plan.gain * (lagged[1].reshape(B, m, n) - X[:, c0 - 1 : -1])
        return out.reshape(B, nb * n)

    return rhs


def _output_part(
    system: RetardedSystem, F: object, Lgain: object, X: np.ndarray, Xd: np.ndarray, U: np.ndarray, y_read: np.ndarray
) -> np.ndarray:
    """Plant and observer/predictor derivatives of (sqo'): f for the plant, F(., y) for zhat_0..zhat_m."""
    B, nb, n = X.shape
    hmap = system.h
    assert hmap is not None
    Yall = called("h", hmap, (B, nb, system.q), np.concatenate([y_read, X[:, 1:]], axis=1))
    Yin = np.concatenate([Yall[:, :1], Yall[:, 2:]], axis=1)  # y(t) for zhat_0, h(zhat_i) for i >= 1
    if Lgain is not None:
        out = called("f", system.f, (B, nb, n), X, Xd, U).copy()
        out[:, 1:] += (Yin - Yall[:, 1:]) @ np.asarray(Lgain).T
        return out
    plant = called("f", system.f, (B, 1, n), X[:, :1], Xd[:, :1], U[:, :1])
    obs = called("observer", F, (B, nb - 1, n), X[:, 1:], Xd[:, 1:], U[:, 1:], Yin)  # type: ignore[arg-type]
    return np.concatenate([plant, obs], axis=1)


def simulate_numpy(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    plan: LoopPlan,
    hist: History,
    x_history: object,
    *,
    save_derivative: bool,
    blowup_threshold: float,
) -> ClosedLoopResult:
    """Integrate the closed loop laid out by ``plan`` with :func:`~seqpred_verify.integrate.solve_dde`."""
    res = solve_dde(
        _rhs(plan, design.system, design.controller, design.observer),
        hist,
        plan.nsteps * plan.h,
        _lags(plan),
        h=plan.h,
        save_every=plan.save_every,
        save_derivative=save_derivative,
        blowup_threshold=blowup_threshold,
    )
    return finish(
        plan.kind,
        res,
        design.system,
        design.controller,
        x_history,
        plan.d,
        plan.tau,
        plan.spacing,
        plan.m,
        save_derivative,
        y_delay=plan.plant_tau if plan.kind == "output" else None,
        engine="numpy",
    )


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
    """Simulate (s1) under (u)+(sq') for a batch of initial histories with the numpy engine.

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
        Step bound, or an explicit step (see :func:`seqpred_verify.integrate.solve_dde`). The automatic
        step aligns every delay when it can, else the prediction spacing and input delay (the others are
        then read between grid points, still at order 4).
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
    hist = initial_histories(design.system, x_history, z_history, design.m)
    plan = loop_plan(
        design, T=T, h=h, h_max=h_max, save_dt=save_dt, batch=hist.batch, save_derivative=save_derivative,
        plant_d=plant_d,
    )  # fmt: skip
    return simulate_numpy(
        design, plan, hist, x_history, save_derivative=save_derivative, blowup_threshold=blowup_threshold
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
    design = StateFeedbackDesign(system, controller, d, 1, 0.0, 0.0, 0.0, ())
    hist = initial_histories(system, x_history, None, 0)
    plan = loop_plan(design, T=T, h=None, h_max=h_max, save_dt=save_dt, batch=hist.batch, m=0, d=d)
    return simulate_numpy(design, plan, hist, x_history, save_derivative=False, blowup_threshold=blowup_threshold)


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
    """Simulate (s1)-(y) under (uo)+(sqo') for a batch of initial histories with the numpy engine.

    ``z_history`` gives the histories of ``zhat_0..zhat_m`` (observer and predictors): ``n``
    components (the same for all) or ``(m + 1) n``. ``plant_d`` and ``plant_tau`` are the plant's actual
    input and output delays when they differ from the design's (default ``design.d``, ``design.tau``).
    Other parameters as in :func:`simulate_state_feedback`.
    """
    if not isinstance(design, OutputFeedbackDesign):
        raise InputError("design", design, "must be an OutputFeedbackDesign", "build it with output_feedback(...)")
    hist = initial_histories(design.system, x_history, z_history, design.m + 1)
    plan = loop_plan(
        design, T=T, h=h, h_max=h_max, save_dt=save_dt, batch=hist.batch, save_derivative=save_derivative,
        plant_d=plant_d, plant_tau=plant_tau,
    )  # fmt: skip
    return simulate_numpy(
        design, plan, hist, x_history, save_derivative=save_derivative, blowup_threshold=blowup_threshold
    )
