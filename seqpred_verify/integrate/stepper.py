"""One Runge-Kutta step of a batch, on the grid or split at the breaking points that fall inside it.

A delay that is not a multiple of ``h`` moves the solution's breaking points off the grid: the
solution's derivative jumps at ``t = 0`` (and a signal read with ``started`` jumps where its read
crosses 0), so ``y''`` jumps at each delay, ``y'''`` at each sum of two delays, ``y''''`` at each sum of
three. A step that contains such a point in its interior loses the method's order there (a kink in
the integrand costs O(h^2) per step), so :class:`Stepper` integrates it as substeps that end on
the points (:func:`breaking_points`: sums of one to three delays, where the first derivative's jump
at 0 and the reads' jumps have reached the fourth derivative; beyond that one step costs O(h^5)).
The substeps read the past at their own stage times by Hermite interpolation, and the ring keeps their
pieces so that later reads of that step do not interpolate across the point. With every delay a
multiple of ``h`` every breaking point is a grid point and no step is split.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._validate import real_result
from ..errors import InputError
from .problem import RHS, DDEProblem
from .ring import GRID_TOL, NODES, HistoryRing, Piece, ReadPlan, hermite
from .tableau import RK4

__all__ = ["breaking_points", "Stepper", "checked_output"]

Reads = Callable[[int], tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]]

#: The method: classical RK4 (the only tableau; the compiled kernel uses the same one).
_A_ROWS = [[(j, a) for j, a in enumerate(row) if a != 0.0] for row in RK4.a]
_B_W = [(i, w) for i, w in enumerate(RK4.b) if w != 0.0]
_M_W = [(i, w) for i, w in enumerate(RK4.mid) if w != 0.0]
_NODE_OF = [NODES.index(c) for c in RK4.c]
#: Breaking points are tracked up to sums of this many delays (a jump in y^(LEVELS+1) inside a step costs O(h^5)).
LEVELS = 4
#: At most this many breaking points are tracked (sums of up to three delays below the horizon).
MAX_BREAKS = 10**6


def breaking_points(delays: tuple[float, ...], h: float, t_end: float) -> dict[int, list[float]]:
    """Off-grid breaking points in ``(0, t_end)``: sums of one to three delays, as ``{step: [fractions]}``."""
    d = np.unique(np.asarray(delays, dtype=float))
    level, found = d[d < t_end], [d[d < t_end]]
    for _ in range(LEVELS - 1):
        level = np.unique((level[:, None] + d[None, :]).ravel())
        level = level[level < t_end]
        if level.size > MAX_BREAKS:
            raise InputError(
                "lags",
                delays,
                f"give more than {MAX_BREAKS:.0e} breaking points below t_end = {t_end:g} (delays not multiples of h)",
                "use delays that are multiples of one step (h=None picks it), or fewer delays",
            )
        found.append(level)
    x = np.unique(np.concatenate(found)) / h
    j = np.floor(x).astype(np.int64)
    frac = x - j
    off = (frac > GRID_TOL) & (frac < 1 - GRID_TOL)
    out: dict[int, list[float]] = {}
    for jj, f in zip(j[off], frac[off], strict=True):
        out.setdefault(int(jj), []).append(float(f))
    return out


def checked_output(rhs: RHS, dy: object, B: int, N: int) -> np.ndarray:
    """``dy`` as a float64 ndarray of shape (B, N), or an InputError naming what ``rhs`` returned (every call).

    Integer and list outputs are converted; complex ones, other shapes and non-numbers are refused.
    Non-finite values pass: they are the integrator's blow-up rule.
    """
    fix = "return one real derivative per state component and batch member"
    return real_result("rhs", rhs, dy, (B, N), f"a state of shape (B, N) = ({B}, {N})", fix)


class Stepper:
    """Classical RK4 steps of a :class:`DDEProblem`, reading the past from a :class:`HistoryRing`.

    Parameters
    ----------
    problem : DDEProblem
    ring : HistoryRing
    plans : tuple of ReadPlan
        One per lag, in the problem's order.
    """

    def __init__(self, problem: DDEProblem, ring: HistoryRing, plans: tuple[ReadPlan, ...]) -> None:
        self.problem, self.ring, self.plans = problem, ring, plans
        self.h = problem.h
        self.nfev = 0
        on_grid = all(p.on_grid for p in plans)
        self.breaks = {} if on_grid else breaking_points(problem.delays, self.h, problem.nsteps * self.h)

    def _call(
        self, t: float, y: np.ndarray, reads: tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]
    ) -> np.ndarray:
        self.nfev += 1
        for arr in (y, *reads[0]):
            arr.setflags(write=False)  # the right-hand side sees the state and the past read-only
        return checked_output(self.problem.rhs, self.problem.rhs(t, y, *reads), *y.shape)

    def grid_reads(self, n: int) -> Reads:
        """The delayed reads at the nodes of step ``n`` (ring lookups or Hermite reads of whole steps)."""

        def reads(node: int) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
            return tuple(self.ring.lookup(p, n, node) for p in self.plans), tuple(n >= p.start for p in self.plans)

        return reads

    def sub_reads(self, n: int, a: float, b: float) -> Reads:
        """The delayed reads at the nodes of the substep ``[a, b]`` (fractions) of step ``n``."""
        h = self.h

        def reads(node: int) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
            t = (n + a + NODES[node] * (b - a)) * h
            lagged = tuple(
                np.stack([self.ring.at(t - tau * h, p.components) for tau in p.steps], axis=1) for p in self.plans
            )
            return lagged, tuple(n + a >= p.steps - GRID_TOL for p in self.plans)

        return reads

    def slopes(self, t: float, hs: float, y: np.ndarray, reads: Reads, stages: int = 4) -> list[np.ndarray]:
        """The first ``stages`` stage slopes of one step of size ``hs`` from ``(t, y)``."""
        cache: dict[int, tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]] = {}
        k: list[np.ndarray] = []
        for i in range(stages):
            node = _NODE_OF[i]
            if node not in cache:
                cache[node] = reads(node)
            yi = y
            for j, a in _A_ROWS[i]:
                yi = yi + (hs * a) * k[j]
            k.append(self._call(t + RK4.c[i] * hs, yi if yi is not y else y.copy(), cache[node]))
        return k

    def step(self, n: int, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``y`` over step ``n`` (split at its breaking points), record it in the ring; returns (y_new, k1)."""
        h = self.h
        if n not in self.breaks:
            k = self.slopes(n * h, h, y, self.grid_reads(n))
            y_new = y + h * sum(w * k[i] for i, w in _B_W)
            self.ring.store(n, y + h * sum(w * k[i] for i, w in _M_W), y_new, k[0], None)
            return y_new, k[0]
        cuts = [0.0, *self.breaks[n], 1.0]
        pieces, y0, k1 = [], y, None
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            hs = (b - a) * h
            k = self.slopes((n + a) * h, hs, y0, self.sub_reads(n, a, b))
            y1 = y0 + hs * sum(w * k[i] for i, w in _B_W)
            pieces.append(Piece(a, b, y0, y1, k[0], k[3]))
            k1 = k[0] if k1 is None else k1
            y0 = y1
        half = next(p for p in pieces if p.b >= 0.5)
        w = (half.b - half.a) * h
        mid = hermite((0.5 - half.a) / (half.b - half.a), half.y0, half.y1, w * half.k_start, w * half.k_end)
        assert k1 is not None
        self.ring.store(n, mid, y0, k1, pieces)
        return y0, k1
