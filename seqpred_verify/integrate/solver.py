"""A batched fixed-step Runge-Kutta integrator for DDEs with constant delays.

Solver contract
---------------
The problem is ``y'(t) = rhs(t, y(t), lagged(t), started(t))`` for ``t >= 0`` with ``y(s) = phi(s)`` for
``s <= 0``, where ``y`` has shape ``(B, N)`` (batch axis first) and each :class:`Lag` ``g`` asks for the
components ``g.components`` of ``y`` at the times ``t - tau`` for each ``tau`` in ``g.delays``:
``lagged[g]`` has shape ``(B, len(g.delays), n_g)``. ``y`` and ``lagged`` are read-only; ``rhs`` returns a
real array of shape ``(B, N)`` (checked on every call; integers are converted).

``started[g]`` (a bool array of shape ``(len(g.delays),)``) tells, for each delayed read, whether the
read lies at or after ``t = 0`` *from inside the current step*. A right-hand side uses it for signals
that are defined for ``s >= 0`` and take a given value before 0 (the paper's ``u(theta) = 0`` for
``theta < 0``, Section II): at a jump, the stages of the step before it see the value before the jump
and the stages of the step after it see the value after it, so the method keeps its order.

The method is classical RK4 in three parts: a validated :class:`~.problem.DDEProblem`, the
:class:`~.ring.HistoryRing` of past values with one :class:`~.ring.ReadPlan` per lag, and the
:class:`~.stepper.Stepper`. Delays that are multiples of ``h`` make every delayed read a ring lookup
(order 4). Others are read by cubic Hermite interpolation, and the steps that contain a breaking point
(sums of up to three delays) are split there, which keeps order 4 (measured 4.0 on
``x' = -x(t - 1/sqrt 2)``, tests/test_integrator.py). Memory is bounded by the largest delay.

Blow-up (a non-finite state or one beyond ``blowup_threshold`` in max norm) is detected per
trajectory at the end of every step: its time is recorded, its saved values after that are NaN and
its working state is set to zero so that it cannot spread NaN or overflow warnings.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .problem import RHS, DDEProblem, Lag, make_problem
from .result import DDEResult, Status
from .ring import HistoryRing, ReadPlan
from .stepper import Stepper

__all__ = ["Lag", "solve_dde", "RHS"]


def solve_dde(
    rhs: RHS,
    history: object,
    t_end: float,
    lags: Sequence[Lag] | Lag = (),
    *,
    h: float | None = None,
    h_max: float = 0.01,
    save_every: int = 1,
    save_derivative: bool = False,
    blowup_threshold: float = 1e10,
) -> DDEResult:
    """Integrate a batch of constant-delay DDEs with classical RK4 at a fixed step.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, y, lagged, started) -> dy`` with ``y`` and ``dy`` of shape ``(B, N)``; see the
        module docstring for ``lagged`` and ``started``. Called once per stage for the whole batch.
    history : History
        Initial history, ``batch = B`` functions [-r, 0] -> R^N.
    t_end : float
        Final time (> 0). The integration stops at the first multiple of ``h * save_every`` at or
        after ``t_end``.
    lags : sequence of Lag
        The delayed reads the right-hand side needs.
    h : float, optional
        The step. By default the largest ``h <= h_max`` for which every delay is a multiple of ``h``.
    h_max : float
        Upper bound for the automatic step.
    save_every : int
        Save every ``save_every``-th step (and the first).
    save_derivative : bool
        Also save ``y'(t+)`` at the saved times.
    blowup_threshold : float
        A trajectory whose max-norm exceeds this (or is non-finite) is marked as blown up.

    Returns
    -------
    DDEResult
    """
    problem = make_problem(
        rhs,
        history,  # type: ignore[arg-type]
        t_end,
        lags,
        h=h,
        h_max=h_max,
        save_every=save_every,
        save_derivative=save_derivative,
        blowup_threshold=blowup_threshold,
    )
    plans = tuple(ReadPlan.build(g, problem.h, problem.n) for g in problem.lags)
    on_grid = all(p.on_grid for p in plans)
    ring = HistoryRing(problem.history, problem.h, max((p.back for p in plans), default=0), slopes=not on_grid)
    stepper = Stepper(problem, ring, plans)
    y_out, dy_out, t_blow = _run(problem, stepper)
    return _result(problem, y_out, dy_out, t_blow, on_grid, stepper.nfev, ring.L, stepper.breaks)


def _run(problem: DDEProblem, stepper: Stepper) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Step from 0 to ``nsteps h``, saving every ``save_every`` steps; NaN from the first save after a blow-up."""
    B, N, every = problem.batch, problem.n, problem.save_every
    y_out = np.empty((B, problem.n_save, N))
    dy_out = np.empty((B, problem.n_save, N)) if problem.save_derivative else None
    t_blow = np.full(B, np.nan)
    save_blow = np.full(B, problem.n_save, dtype=np.int64)
    y = stepper.ring.initial()
    with np.errstate(over="ignore", invalid="ignore"):
        for n in range(problem.nsteps):
            if n % every == 0:
                y_out[:, n // every] = y
            y, k1 = stepper.step(n, y)
            if dy_out is not None and n % every == 0:
                dy_out[:, n // every] = k1
            bad = ~(np.abs(y).max(axis=1) <= problem.blowup_threshold) & (save_blow == problem.n_save)
            if bad.any():
                t_blow[bad] = (n + 1) * problem.h
                save_blow[bad] = (n + every) // every
                y[bad] = 0.0
                stepper.ring.zero(bad)
        y_out[:, -1] = y
        if dy_out is not None:
            dy_out[:, -1] = stepper.slopes(
                problem.nsteps * problem.h, problem.h, y, stepper.grid_reads(problem.nsteps), 1
            )[0]
    after = np.arange(problem.n_save)[None, :] >= save_blow[:, None]
    y_out[after] = np.nan
    if dy_out is not None:
        dy_out[after] = np.nan
    return y_out, dy_out, t_blow


def _result(
    problem: DDEProblem,
    y_out: np.ndarray,
    dy_out: np.ndarray | None,
    t_blow: np.ndarray,
    on_grid: bool,
    nfev: int,
    slots: int,
    breaks: dict[int, list[float]],
) -> DDEResult:
    blown = ~np.isnan(t_blow)
    status = Status.BLOWUP if blown.any() else Status.SUCCESS
    if on_grid:
        grid = "every delay is a multiple of h"
    else:
        grid = f"delays interpolated (not multiples of h), {len(breaks)} steps split at breaking points"
    message = f"{status.message} Step h = {problem.h:.6g}; {grid}."
    if blown.any():
        message += (
            f" {int(blown.sum())} of {problem.batch} trajectories blew up (first at t = {np.nanmin(t_blow):.6g})."
        )
    return DDEResult(
        t=np.arange(problem.n_save) * (problem.h * problem.save_every),
        y=y_out,
        dy=dy_out,
        status=status,
        message=message,
        success=status >= 0,
        blown_up=blown,
        t_blowup=t_blow,
        h=problem.h,
        aligned=on_grid,
        nfev=nfev,
        nsteps=problem.nsteps,
        history_slots=slots,
    )
