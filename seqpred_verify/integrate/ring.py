"""The history ring and its read plans: where each delayed read of a step lies, and its value.

The solution is stored on the half-step grid ``t = s h / 2`` in a ring of ``2 K_max + 3`` slots for a
deepest read ``K_max`` steps back: step ends exactly, midpoints by the tableau's dense output (a cubic
Hermite interpolant with one-sided slopes), history points by evaluating the history exactly. A
:class:`ReadPlan` says, for one :class:`~seqpred_verify.integrate.problem.Lag` and each stage node
``c`` in ``{0, 1/2, 1}``, in which step ``j`` (relative to the current one) and at which fraction
``theta`` of it every read lies. Delays that are multiples of ``h`` give ``theta`` in ``{0, 1/2}``: a
lookup. Others are read by cubic Hermite interpolation of their step (order 4 away from breaking
points; :mod:`.stepper` splits the steps that contain one, and the ring keeps those steps' pieces).

The compiled kernel (:mod:`._lanes`) reads the same ring through the same plans
(:meth:`ReadPlan.half_steps`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.history import History
from .grid import alignment
from .problem import Lag

__all__ = ["NODES", "ReadPlan", "Piece", "HistoryRing", "hermite"]

#: Stage nodes of the tableau, as fractions of a step.
NODES = (0.0, 0.5, 1.0)
#: Fractions of a step closer than this to a grid point count as on it.
GRID_TOL = 1e-9


@dataclass(frozen=True)
class ReadPlan:
    """Precomputed delayed reads of one lag at the nodes c = 0, 1/2, 1 of a step.

    Attributes
    ----------
    components : slice
        The state components read (resolved against ``N``).
    steps : ndarray, shape (G,)
        The delays in steps, ``tau / h``.
    j, theta : ndarray, shape (3, G)
        Per node: the step holding the read, relative to the current step, and the fraction of it.
    start : ndarray of int, shape (G,)
        The first step ``n`` from which a read lies at or after ``t = 0`` from inside the step
        (``started``): ``n + 0 >= tau / h``, one-sided.
    on_grid : bool
        Every ``theta`` is 0 or 1/2: each read is a ring lookup.
    back : int
        The deepest step read, in steps back from the current one.
    """

    components: slice
    steps: np.ndarray
    j: np.ndarray
    theta: np.ndarray
    start: np.ndarray
    on_grid: bool
    back: int

    @classmethod
    def build(cls, lag: Lag, h: float, n_state: int) -> ReadPlan:
        """The plan of ``lag`` for step ``h`` and a state of ``n_state`` components."""
        sl = slice(*(lag.components or slice(None)).indices(n_state))
        tau = np.asarray(lag.delays) / h
        K, aligned = alignment(lag.delays, h)
        steps = np.where(aligned, K, tau)
        x = np.array(NODES)[:, None] - steps[None, :]  # read time relative to t_n, in steps
        j = np.floor(x + 1e-12).astype(np.int64)
        theta = x - j
        theta[np.abs(theta) < 1e-12] = 0.0
        start = np.ceil(steps - GRID_TOL).astype(np.int64)
        on_grid = bool(np.all(np.isin(2 * theta, (0.0, 1.0))))
        return cls(sl, steps, j, theta, start, on_grid, int(-j.min()))

    @property
    def width(self) -> int:
        """Components read per delay."""
        return self.components.stop - self.components.start

    def half_steps(self, node: int) -> np.ndarray:
        """For a plan on the grid: how many half-step slots before the current step's start each read lies."""
        return -(2 * self.j[node] + (2 * self.theta[node]).astype(np.int64))


@dataclass(frozen=True)
class Piece:
    """One substep ``[a, b]`` (fractions of its step) of a step split at a breaking point, for Hermite reads."""

    a: float
    b: float
    y0: np.ndarray
    y1: np.ndarray
    k_start: np.ndarray
    k_end: np.ndarray


def hermite(theta: float, y0: np.ndarray, y1: np.ndarray, m0: np.ndarray, m1: np.ndarray) -> np.ndarray:
    """The cubic Hermite interpolant at ``theta`` in [0, 1] with end values and slopes scaled by the step."""
    t2, t3 = theta * theta, theta**3
    return (2 * t3 - 3 * t2 + 1) * y0 + (-2 * t3 + 3 * t2) * y1 + (t3 - 2 * t2 + theta) * m0 + (t3 - t2) * m1  # type: ignore[no-any-return]


class HistoryRing:
    """The past solution of a batch on the half-step grid, ``2 back + 3`` slots, plus slopes and split-step pieces.

    Parameters
    ----------
    history : History
        The initial history; slots at ``t <= 0`` hold its exact values.
    h : float
        The step.
    back : int
        The deepest read, in steps.
    slopes : bool
        Keep the stage-1 slope of every step (for reads between grid points).
    """

    def __init__(self, history: History, h: float, back: int, slopes: bool) -> None:
        self.history, self.h, self.back = history, h, back
        self.L = 2 * back + 3
        B, N = history.batch, history.n
        self.slots = np.empty((self.L, B, N))
        self.slots[np.arange(-2 * back, 1) % self.L] = np.swapaxes(history(np.arange(-2 * back, 1) * (h / 2)), 0, 1)
        self.slopes = np.empty((back + 1, B, N)) if slopes else None
        self.pieces: dict[int, list[Piece]] = {}

    def initial(self) -> np.ndarray:
        """The state at t = 0, a fresh array (B, N)."""
        return self.slots[0].copy()

    def lookup(self, plan: ReadPlan, n: int, node: int) -> np.ndarray:
        """The reads of ``plan`` at node ``node`` of step ``n``, shape (B, G, width)."""
        sl = plan.components
        if plan.on_grid:
            pos = (2 * n - plan.half_steps(node)) % self.L
            if pos.size == 1:
                return self.slots[pos[0], :, sl][:, None, :]
            return self.slots[pos, :, sl].transpose(1, 0, 2)
        out = np.empty((self.history.batch, plan.steps.size, plan.width))
        for g in range(plan.steps.size):
            out[:, g] = self.at_step(n + int(plan.j[node, g]), float(plan.theta[node, g]), sl)
        return out

    def at(self, s: float, sl: slice) -> np.ndarray:
        """The solution at time ``s <= t_n`` (any point), components ``sl``, shape (B, width)."""
        x = s / self.h
        j = int(np.floor(x + GRID_TOL))
        theta = x - j
        return self.at_step(j, 0.0 if abs(theta) < GRID_TOL else theta, sl)

    def at_step(self, jj: int, th: float, sl: slice) -> np.ndarray:
        """The solution at fraction ``th`` of step ``jj``: a slot, a split step's piece, or the Hermite interpolant."""
        if jj < 0:
            return self.history(np.array([(jj + th) * self.h]))[:, 0, sl]
        if jj in self.pieces:
            return self._piece(self.pieces[jj], th, sl)
        if 2 * th in (0.0, 1.0):
            return self.slots[(2 * jj + int(2 * th)) % self.L, :, sl]
        assert self.slopes is not None
        h00, h01 = 2 * th**3 - 3 * th**2 + 1, -2 * th**3 + 3 * th**2
        h10, h11 = th**3 - 2 * th**2 + th, th**3 - th**2
        L = self.L
        return (  # type: ignore[no-any-return]
            (h00 + 4 * h11) * self.slots[(2 * jj) % L, :, sl]
            + (h01 + 4 * h11) * self.slots[(2 * jj + 2) % L, :, sl]
            - 8 * h11 * self.slots[(2 * jj + 1) % L, :, sl]
            + self.h * (h10 + h11) * self.slopes[jj % (self.back + 1), :, sl]
        )

    def _piece(self, pieces: list[Piece], th: float, sl: slice) -> np.ndarray:
        piece = next((p for p in pieces if th <= p.b + GRID_TOL), pieces[-1])
        w = piece.b - piece.a
        local = min(max((th - piece.a) / w, 0.0), 1.0)
        hs = w * self.h
        return hermite(local, piece.y0[:, sl], piece.y1[:, sl], hs * piece.k_start[:, sl], hs * piece.k_end[:, sl])

    def store(self, n: int, mid: np.ndarray, end: np.ndarray, k1: np.ndarray, pieces: list[Piece] | None) -> None:
        """Record step ``n``: its midpoint, end and first slope (and its pieces when it was split)."""
        self.slots[(2 * n + 1) % self.L] = mid
        self.slots[(2 * n + 2) % self.L] = end
        if self.slopes is not None:
            self.slopes[n % (self.back + 1)] = k1
        self.pieces.pop(n - self.back - 1, None)
        if pieces:
            self.pieces[n] = pieces

    def zero(self, bad: np.ndarray) -> None:
        """Forget the trajectories ``bad`` (blown up): their past becomes 0 so it cannot spread NaN."""
        self.slots[:, bad] = 0.0
        if self.slopes is not None:
            self.slopes[:, bad] = 0.0
        keep = ~bad[:, None]
        for n, pieces in self.pieces.items():
            self.pieces[n] = [
                Piece(p.a, p.b, *(np.where(keep, arr, 0.0) for arr in (p.y0, p.y1, p.k_start, p.k_end))) for p in pieces
            ]
