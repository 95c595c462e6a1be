"""The immutable result of an integration (scipy.integrate-like fields and status convention)."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["DDEResult", "Status"]


class Status(enum.IntEnum):
    """How an integration ended, in scipy's ``OdeResult`` convention: failures negative, ``success = status >= 0``.

    ``SUCCESS`` (0): every trajectory reached the end. ``BLOWUP`` (-1): at least one trajectory blew up
    (non-finite or beyond the threshold); see ``blown_up`` and ``t_blowup``.
    """

    SUCCESS = 0
    BLOWUP = -1

    @property
    def message(self) -> str:
        """The sentence that opens a result's message."""
        if self is Status.SUCCESS:
            return "The integration reached t_end for every trajectory."
        return "At least one trajectory blew up (non-finite or beyond the threshold); see blown_up and t_blowup."


@dataclass(frozen=True)
class DDEResult:
    """Output of :func:`seqpred_verify.integrate.solve_dde` (and of the compiled kernel).

    Attributes
    ----------
    t : ndarray, shape (S,)
        Saved times.
    y : ndarray, shape (B, S, N)
        Saved states, batch axis first. Entries of a blown-up trajectory after its blow-up are NaN.
    dy : ndarray, shape (B, S, N) or None
        Right derivatives ``y'(t+)`` at the saved times (the stage-1 slope), when requested.
    status : Status
        ``Status.SUCCESS`` (0) if every trajectory reached the end, ``Status.BLOWUP`` (-1) if at least one blew up.
    message : str
        Human-readable description of ``status`` and of the step used.
    success : bool
        ``status >= 0``.
    blown_up : ndarray of bool, shape (B,)
        Which trajectories blew up.
    t_blowup : ndarray, shape (B,)
        Time of the first step whose end state was non-finite or beyond the threshold (NaN if none).
    h : float
        The step used.
    aligned : bool
        True when every delay was an integer multiple of ``h`` (every read a ring lookup).
    nfev : int
        Number of right-hand-side calls (each evaluates the whole batch).
    nsteps : int
        Number of steps taken.
    history_slots : int
        Half-step slots of past solution held in memory (``2 K_max + 3`` for a largest delay of
        ``K_max`` steps): bounded by the delay, independent of the horizon.
    """

    t: np.ndarray
    y: np.ndarray
    dy: np.ndarray | None
    status: Status
    message: str
    success: bool
    blown_up: np.ndarray
    t_blowup: np.ndarray
    h: float
    aligned: bool
    nfev: int
    nsteps: int
    history_slots: int

    def __post_init__(self) -> None:
        for arr in (self.t, self.y, self.dy, self.blown_up, self.t_blowup):
            if arr is not None:
                arr.setflags(write=False)
