"""A validated DDE problem: the right-hand side, history, delayed reads, step and the size limits of one call.

Every engine (the numpy stepper of :mod:`.solver` and the compiled kernel of :mod:`._lanes`) checks its
sizes with :func:`check_sizes` before it allocates anything, so that a step of 1e-12, a horizon of 1e9 or
a batch of a million fails at once with an :class:`~seqpred_verify.errors.InputError` that gives the
estimate, instead of looping, running out of memory or failing deep inside a kernel.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import delays_tuple, positive, positive_int
from ..errors import InputError
from ..model.history import History
from .grid import aligned_step

__all__ = ["Lag", "RHS", "DDEProblem", "make_problem", "check_sizes", "check_step", "MAX_STEPS", "MAX_VALUES"]

RHS = Callable[[float, np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]], np.ndarray]

#: Largest number of steps one call may take (about 10 minutes of the cheapest right-hand side).
MAX_STEPS = 10**8
#: Largest number of float64 values one call may hold (saved states, derivatives and the history ring): 1.6 GB.
MAX_VALUES = 2 * 10**8


@dataclass(frozen=True)
class Lag:
    """A group of delayed reads of one contiguous slice of the state.

    Parameters
    ----------
    delays : tuple of float
        Positive delays; the reads come back stacked in this order.
    components : slice, optional
        Which components of the state are read (default: all).
    """

    delays: tuple[float, ...]
    components: slice | None = None

    def __post_init__(self) -> None:
        d = delays_tuple("Lag.delays", self.delays, "pass a non-empty 1-D sequence of finite delays > 0")
        if not d:
            raise InputError("Lag.delays", self.delays, "must contain at least one delay", "pass e.g. Lag((1.0,))")
        if self.components is None:
            object.__setattr__(self, "components", slice(None))
        if not isinstance(self.components, slice):
            raise InputError("Lag.components", self.components, "must be a slice of the state", "pass e.g. slice(0, 2)")
        object.__setattr__(self, "delays", d)


@dataclass(frozen=True)
class DDEProblem:
    """``y' = rhs(t, y, lagged, started)`` on ``[0, nsteps h]`` from ``history``, validated (see :func:`make_problem`).

    Attributes
    ----------
    rhs, history, lags
        As given to :func:`~seqpred_verify.integrate.solve_dde`.
    h : float
        The step.
    nsteps, save_every : int
        Steps taken and the save stride (``nsteps`` is a multiple of ``save_every``).
    save_derivative : bool
    blowup_threshold : float
    """

    rhs: RHS
    history: History
    lags: tuple[Lag, ...]
    h: float
    nsteps: int
    save_every: int
    save_derivative: bool
    blowup_threshold: float

    @property
    def batch(self) -> int:
        """Trajectories integrated together (``B``)."""
        return self.history.batch

    @property
    def n(self) -> int:
        """State components (``N``)."""
        return self.history.n

    @property
    def n_save(self) -> int:
        """Saved points, the first included."""
        return self.nsteps // self.save_every + 1

    @property
    def delays(self) -> tuple[float, ...]:
        """Every delay of every lag, in order."""
        return tuple(d for g in self.lags for d in g.delays)


def check_step(h: object, delays: Sequence[float], t_end: float) -> float:
    """``h`` as a float: finite, > 0, not above the smallest delay, and at most :data:`MAX_STEPS` steps to ``t_end``."""
    step = positive("h", h)
    if delays and min(delays) < step * (1 - 1e-12):
        raise InputError(
            "h",
            h,
            f"must not exceed the smallest delay {min(delays):g} (an explicit method cannot read the current step)",
            "pass a smaller h, or none",
        )
    if t_end / step > MAX_STEPS:
        raise InputError(
            "h",
            h,
            f"needs {t_end / step:.3g} steps to reach t = {t_end:g}, beyond the limit of {MAX_STEPS:.0e}",
            "pass a larger h (or h=None for the automatic step) or a shorter horizon",
        )
    return step


def check_sizes(batch: int, n: int, nsteps: int, save_every: int, ring_slots: int, save_derivative: bool) -> None:
    """Raise :class:`InputError` before allocating when one call would exceed :data:`MAX_STEPS` or :data:`MAX_VALUES`.

    The estimate counts the saved states (and derivatives), ``batch x (nsteps / save_every + 1) x n``, and
    the history ring, ``ring_slots x batch x n`` values.
    """
    saved = (nsteps // save_every + 1) * batch * n * (2 if save_derivative else 1)
    ring = ring_slots * batch * n
    if nsteps > MAX_STEPS or saved + ring > MAX_VALUES:
        raise InputError(
            "t_end" if saved >= ring else "lags",
            (batch, nsteps, n),
            f"(batch, steps, states) needs {nsteps:.3g} steps and {saved + ring:.3g} float64 values "
            f"({(saved + ring) * 8 / 2**30:.3g} GiB: {saved:.3g} saved, {ring:.3g} in the history ring); "
            f"the limits are {MAX_STEPS:.0e} steps and {MAX_VALUES:.0e} values",
            "shorten the horizon, raise h (h_max) or the save spacing, use shorter delays, or split the batch",
        )


def make_problem(
    rhs: RHS,
    history: History,
    t_end: float,
    lags: Sequence[Lag] | Lag,
    *,
    h: float | None,
    h_max: float,
    save_every: int,
    save_derivative: bool,
    blowup_threshold: float,
) -> DDEProblem:
    """Validate the arguments of :func:`~seqpred_verify.integrate.solve_dde` into a :class:`DDEProblem`."""
    if not callable(rhs):
        raise InputError("rhs", rhs, "must be callable as rhs(t, y, lagged, started)", "pass a function")
    if not isinstance(history, History):
        raise InputError(
            "history",
            history,
            "must be a seqpred_verify History",
            "build one with seqpred_verify.model.history (e.g. ConstantHistory)",
        )
    if history.batch < 1:
        raise InputError("history", history, "must have a batch of at least one member", "pass one history or more")
    t_end = positive("t_end", t_end)
    save_every = positive_int("save_every", save_every)
    threshold = positive("blowup_threshold", blowup_threshold)
    group = tuple(lags) if isinstance(lags, (list, tuple)) else (lags,)
    if not all(isinstance(g, Lag) for g in group):
        raise InputError("lags", lags, "must be a sequence of Lag objects", "wrap delays as Lag((tau,), slice)")
    delays = [d for g in group for d in g.delays]
    if h is None:
        h_max = positive("h_max", h_max)
        step = aligned_step(delays, h_max)[0] if delays else min(h_max, t_end)
    else:
        step = check_step(h, delays, t_end)
    nsteps = int(math.ceil(t_end / (step * save_every) - 1e-9)) * save_every
    back = max((d / step for d in delays), default=0.0)
    check_sizes(history.batch, history.n, nsteps, save_every, int(2 * back) + 5, save_derivative)
    return DDEProblem(rhs, history, group, step, nsteps, save_every, bool(save_derivative), threshold)
