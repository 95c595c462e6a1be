"""The result of a simulated closed loop, built the same way by every engine (numpy and compiled).

:func:`finish` turns the integrated state ``[x, z_1..z_m]`` (or ``[x, zhat_0..zhat_m]``) into a
:class:`ClosedLoopResult`; :func:`save_stride` and :func:`initial_histories` are the choices both engines share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._dataset import DatasetIO, Layout
from .._validate import real_result
from ..integrate import DDEResult, Status
from ..model.history import History, as_history, concat_histories
from ..model.system import RetardedSystem
from .design import Controller

__all__ = ["ClosedLoopResult", "finish", "initial_histories", "save_stride"]


@dataclass(frozen=True)
class ClosedLoopResult(DatasetIO):
    """Simulated closed loop (batch axis first).

    :meth:`save` writes it to a NetCDF file (MATLAB ``ncread``, xarray) that :meth:`load` reads back;
    :meth:`to_xarray` and :meth:`to_pandas` (rows ``(member, t)``) convert it for analysis.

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
    system : RetardedSystem or None
        The simulated plant (its names and units label figures and tables).
    engine : {"numpy", "compiled", "lure"}
        Which engine integrated the loop: the numpy reference path, the compiled kernel of the user's
        functions, or its Lur'e specialisation (:mod:`seqpred_verify.control.fast`).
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
    system: RetardedSystem | None = None
    engine: str = "numpy"

    _layout: ClassVar[Layout] = Layout(
        dims={
            "t": ("t",),
            "x": ("member", "t", "state"),
            "z": ("member", "t", "block", "state"),
            "u": ("member", "t", "input"),
            "y": ("member", "t", "output"),
            "prediction_t": ("prediction_t",),
            "prediction": ("member", "prediction_t", "state"),
            "x_ahead": ("member", "prediction_t", "state"),
            "dy": ("member", "t", "component"),
            "raw.t": ("t",),
            "raw.y": ("member", "t", "component"),
            "raw.dy": ("member", "t", "component"),
            "raw.blown_up": ("member",),
            "raw.t_blowup": ("member",),
        },
        derived={  # the integrator's arrays are the result's: stored once
            "raw.t": lambda v: v["t"],
            "raw.y": lambda v: np.concatenate([v["x"][:, :, None], v["z"]], axis=2).reshape(*v["x"].shape[:2], -1),
            "raw.dy": lambda v: v["dy"],
        },
        coords=lambda r: {
            "member": np.arange(r.x.shape[0]),
            "state": np.arange(1, r.x.shape[2] + 1),
            "block": np.arange(r.z.shape[2]) + (1 if r.kind == "state" else 0),
            "input": np.arange(1, r.u.shape[2] + 1),
            **({} if r.y is None else {"output": np.arange(1, r.y.shape[2] + 1)}),
        },
        index=("member", "t"),
        external=("system",),  # its functions stay out of the file: load(path, system=plant) puts it back
        given={"system": "system"},
    )

    @property
    def status(self) -> Status:
        """``Status.SUCCESS`` (0) when every trajectory reached the end, ``Status.BLOWUP`` (-1) when one blew up."""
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


def save_stride(h: float, save_dt: float, spans: list[float]) -> int:
    """The largest stride <= save_dt/h that divides every span (in steps), so shifts stay on the grid."""
    want = max(1, int(round(save_dt / h)))
    g = 0
    for s in spans:
        g = math.gcd(g, int(round(s / h)))
    if not g:
        return want
    divisors = {q for i in range(1, math.isqrt(g) + 1) if g % i == 0 for q in (i, g // i)}
    return max(q for q in divisors if q <= want)


def initial_histories(system: RetardedSystem, x_history: object, z_history: object, blocks: int) -> History:
    xh = as_history("x_history", x_history, system.n)
    if not blocks:
        return xh
    if isinstance(z_history, History) and z_history.n == blocks * system.n and blocks > 1:
        return concat_histories([xh, z_history])
    return concat_histories([xh] + [as_history("z_history", z_history, system.n)] * blocks)


def finish(
    kind: str,
    res: DDEResult,
    system: RetardedSystem,
    controller: Controller,
    x_history: object,
    d: float,
    tau: float,
    spacing: float,
    m: int,
    keep_dy: bool,
    y_delay: float | None = None,
    engine: str = "numpy",
) -> ClosedLoopResult:
    """Build the :class:`ClosedLoopResult` from the integrated state ``[x, z...]`` (used by every backend).

    Splits the state into blocks, derives ``u = alpha(z_m)`` and, for output feedback, ``y = h(x(t - tau))``
    (from the plant history for ``t < tau``; ``y_delay`` is the plant's output delay, default ``tau``), and
    pairs ``z_m(t)`` with ``x(t + d)``.
    """
    B, S = res.y.shape[:2]
    n = system.n
    Y = res.y.reshape(B, S, -1, n)
    x, z, zm = Y[:, :, 0], Y[:, :, 1:], Y[:, :, -1]
    fix = "return a real numpy array with the documented shape (batch axes first)"
    zc = np.nan_to_num(zm)
    uc = real_result("alpha", controller.alpha, controller(zc), (B, S, system.p), f"inputs of shape {zc.shape}", fix)
    u = np.where(np.isfinite(zm).all(-1, keepdims=True), uc, np.nan)
    dt = res.t[1] - res.t[0] if S > 1 else res.h
    y = None
    if kind == "output":
        assert system.h is not None
        yd = tau if y_delay is None else y_delay
        st = min(int(round(yd / dt)), S)
        past = np.broadcast_to(as_history("x_history", x_history, n)(res.t[:st] - yd), (B, st, n))
        xs = np.concatenate([past, x[:, : S - st]], axis=1)
        y = real_result("h", system.h, system.h(xs), (B, S, system.q), f"inputs of shape {xs.shape}", fix)
    shift = int(round(d / dt))
    S_d = max(S - shift, 0)
    for arr in (x, z, u) + ((y,) if y is not None else ()):
        arr.setflags(write=False)
    return ClosedLoopResult(
        kind=kind,
        t=res.t,
        x=x,
        z=z,
        u=u,
        y=y,
        prediction_t=res.t[:S_d],
        prediction=zm[:, :S_d],
        x_ahead=x[:, shift : shift + S_d],
        dy=res.dy if keep_dy else None,
        raw=res,
        d=d,
        tau=tau,
        spacing=spacing,
        m=m,
        system=system,
        engine=engine,
    )
