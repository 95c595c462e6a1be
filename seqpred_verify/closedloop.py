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

import math
from dataclasses import dataclass

import numpy as np

from ._validate import positive
from .design import Controller, OutputFeedbackDesign, StateFeedbackDesign, _check_controller
from .errors import InputError
from .history import History, as_history, concat_histories
from .integrate import DDEResult, Lag, solve_dde
from .integrate.grid import aligned_step
from .system import RetardedSystem

__all__ = ["ClosedLoopResult", "simulate", "simulate_state_feedback", "simulate_output_feedback",
           "simulate_no_predictor"]


@dataclass(frozen=True)
class ClosedLoopResult:
    """Simulated closed loop (batch axis first).

    Attributes
    ----------
    kind : {"state", "output"}
    t : ndarray (S,)
    x : ndarray (B, S, n)
        Plant state.
    z : ndarray (B, S, m, n) or (B, S, m+1, n)
        Predictor states ``z_1..z_m`` (state feedback) or ``zhat_0..zhat_m`` (output feedback).
    u : ndarray (B, S, p)
        ``u(t) = alpha(z_m(t))``.
    y : ndarray (B, S, q) or None
        ``y(t) = h(x(t - tau))`` (output feedback).
    prediction_t : ndarray (S_d,)
        Times ``t <= T - d`` at which the prediction can be compared.
    prediction : ndarray (B, S_d, n)
        ``z_m(t)``; ``x_ahead`` holds ``x(t + d)`` at the same times.
    x_ahead : ndarray (B, S_d, n)
    dy : ndarray (B, S, N) or None
        Right derivatives of the full state at the saved times (for stage-error derivatives).
    raw : DDEResult
        The integrator's result (status, message, blow-up per trajectory, counts).
    d, tau, spacing : float
    m : int
    """

    kind: str
    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    y: np.ndarray | None
    prediction_t: np.ndarray
    prediction: np.ndarray
    x_ahead: np.ndarray
    dy: np.ndarray | None
    raw: DDEResult
    d: float
    tau: float
    spacing: float
    m: int

    @property
    def status(self) -> int:
        """0 when every trajectory reached the end, 1 when one blew up."""
        return self.raw.status

    @property
    def message(self) -> str:
        """The integrator's message."""
        return self.raw.message

    @property
    def success(self) -> bool:
        """True when no trajectory blew up."""
        return self.raw.success

    @property
    def blown_up(self) -> np.ndarray:
        """Per-trajectory blow-up flags, shape (B,)."""
        return self.raw.blown_up

    @property
    def state_norm(self) -> np.ndarray:
        """``||x(t)||`` per trajectory, shape (B, S)."""
        return np.linalg.norm(self.x, axis=-1)

    @property
    def prediction_error(self) -> np.ndarray:
        """``z_m(t) - x(t + d)``, shape (B, S_d, n)."""
        return self.prediction - self.x_ahead


def _save_stride(h: float, save_dt: float, spans: list[float]) -> int:
    """The largest stride <= save_dt/h that divides every span (in steps), so shifts stay on the grid."""
    want = max(1, int(round(save_dt / h)))
    g = 0
    for s in spans:
        g = math.gcd(g, int(round(s / h)))
    return max(d for d in range(1, min(want, g) + 1) if g % d == 0) if g else want


def _histories(system: RetardedSystem, x_history: object, z_history: object, blocks: int) -> History:
    xh = as_history("x_history", x_history, system.n)
    if not blocks:
        return xh
    if isinstance(z_history, History) and z_history.n == blocks * system.n and blocks > 1:
        return concat_histories([xh, z_history])
    return concat_histories([xh] + [as_history("z_history", z_history, system.n)] * blocks)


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
    return _simulate_state(design.system, design.controller, design.d, design.m, design.gain, x_history,
                           z_history, T=T, h_max=h_max, h=h, save_dt=save_dt, save_derivative=save_derivative,
                           blowup_threshold=blowup_threshold,
                           plant_d=design.d if plant_d is None else positive("plant_d", plant_d))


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
    return _simulate_state(system, controller, d, 0, 0.0, x_history, None, T=T, h_max=h_max, h=None,
                           save_dt=save_dt, save_derivative=False, blowup_threshold=blowup_threshold, plant_d=d)


def _simulate_state(system: RetardedSystem, controller: Controller, d: float, m: int, gain: float,
                    x_history: object, z_history: object, *, T: float, h_max: float, h: float | None,
                    save_dt: float, save_derivative: bool, blowup_threshold: float,
                    plant_d: float) -> ClosedLoopResult:
    n, k = system.n, system.k
    T, save_dt = positive("T", T), positive("save_dt", save_dt)
    hp = d / m if m else d
    N = (m + 1) * n
    hist = _histories(system, x_history, z_history, m)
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
    res = solve_dde(rhs, hist, T, lags, h=step,
                    save_every=_save_stride(step, save_dt, [hp, d, plant_d]),
                    save_derivative=save_derivative, blowup_threshold=blowup_threshold)
    return finish("state", res, system, controller, x_history, d, 0.0, hp, m, save_derivative)


def _auto_h(lags: list[Lag], h_max: float) -> float:
    return aligned_step([dl for g in lags for dl in g.delays], positive("h_max", h_max))[0]


def finish(kind: str, res: DDEResult, system: RetardedSystem, controller: Controller, x_history: object, d: float,
           tau: float, spacing: float, m: int, keep_dy: bool, y_delay: float | None = None) -> ClosedLoopResult:
    """Build the :class:`ClosedLoopResult` from the integrated state ``[x, z...]`` (used by every backend).

    Splits the state into blocks, derives ``u = alpha(z_m)`` and, for output feedback, ``y = h(x(t - tau))``
    (from the plant history for ``t < tau``; ``y_delay`` is the plant's output delay, default ``tau``), and
    pairs ``z_m(t)`` with ``x(t + d)``.
    """
    B, S = res.y.shape[:2]
    n = system.n
    Y = res.y.reshape(B, S, -1, n)
    x, z, zm = Y[:, :, 0], Y[:, :, 1:], Y[:, :, -1]
    u = np.where(np.isfinite(zm).all(-1, keepdims=True), controller(np.nan_to_num(zm)), np.nan)
    dt = res.t[1] - res.t[0] if S > 1 else res.h
    y = None
    if kind == "output":
        assert system.h is not None
        yd = tau if y_delay is None else y_delay
        st = min(int(round(yd / dt)), S)
        past = np.broadcast_to(as_history("x_history", x_history, n)(res.t[:st] - yd), (B, st, n))
        y = system.h(np.concatenate([past, x[:, :S - st]], axis=1))
    shift = int(round(d / dt))
    S_d = max(S - shift, 0)
    for arr in (x, z, u) + ((y,) if y is not None else ()):
        arr.setflags(write=False)
    return ClosedLoopResult(
        kind=kind, t=res.t, x=x, z=z, u=u, y=y, prediction_t=res.t[:S_d], prediction=zm[:, :S_d],
        x_ahead=x[:, shift:shift + S_d], dy=res.dy if keep_dy else None, raw=res, d=d, tau=tau,
        spacing=spacing, m=m,
    )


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
    hist = _histories(system, x_history, z_history, m + 1)
    sched = (pd, d + tau) + tuple(d + tau - i * H for i in range(1, m))  # plant, zhat_0, zhat_1..zhat_{m-1}
    lags = [Lag(sched, slice((m + 1) * n, N)), Lag((H,), slice(2 * n, N)), Lag((ptau,), slice(0, n))]
    if k:
        lags.append(Lag(system.delays, slice(0, N)))
    f, hmap, F, Lgain = system.f, system.h, obs.F, obs.L
    assert hmap is not None

    def rhs(t: float, yv: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = yv.shape[0]
        X = yv.reshape(B, m + 2, n)
        U = _alpha(controller, np.concatenate([lagged[0], X[:, m + 1:]], axis=1), np.append(started[0], True))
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
    res = solve_dde(rhs, hist, T, lags, h=step,
                    save_every=_save_stride(step, save_dt, [H, d, tau, ptau]),
                    save_derivative=save_derivative, blowup_threshold=blowup_threshold)
    return finish("output", res, system, controller, x_history, d, tau, H, m, save_derivative, y_delay=ptau)


def simulate(design: StateFeedbackDesign | OutputFeedbackDesign, x_history: object, z_history: object = 0.0, *,
             engine: str = "numpy", **kwargs: object) -> ClosedLoopResult:
    """Simulate a state- or output-feedback design (dispatches on its type).

    ``engine="numpy"`` is the reference path; ``"fast"`` the compiled path of :mod:`seqpred_verify.fast`
    (structured systems with linear gains; needs numba); ``"auto"`` takes the fast path when it supports the
    design and numba is installed, else the reference. Other keywords go to :func:`simulate_state_feedback` /
    :func:`simulate_output_feedback`.
    """
    if engine not in ("numpy", "fast", "auto"):
        raise InputError("engine", engine, "must be 'numpy', 'fast' or 'auto'", "pick one")
    numpy_only = [k for k in ("save_derivative", "plant_d", "plant_tau") if kwargs.get(k)]
    if engine == "fast" and numpy_only:
        raise InputError("engine", engine, f"the fast path does not support {', '.join(numpy_only)}",
                         "use engine='numpy' (or 'auto', which falls back to it)")
    if engine != "numpy" and not numpy_only:
        from . import fast

        ok, _ = fast.supports(design)
        if engine == "fast" or (ok and fast.numba_available()):
            return fast.simulate_fast(design, x_history, z_history, **kwargs)  # type: ignore[arg-type]
    if isinstance(design, StateFeedbackDesign):
        return simulate_state_feedback(design, x_history, z_history, **kwargs)  # type: ignore[arg-type]
    if isinstance(design, OutputFeedbackDesign):
        return simulate_output_feedback(design, x_history, z_history, **kwargs)  # type: ignore[arg-type]
    raise InputError("design", design, "must be a StateFeedbackDesign or OutputFeedbackDesign",
                     "build it with state_feedback(...) or output_feedback(...)")
