"""A batched fixed-step Runge-Kutta integrator for DDEs with constant delays.

Solver contract
---------------
The problem is ``y'(t) = rhs(t, y(t), lagged(t), started(t))`` for ``t >= 0`` with ``y(s) = phi(s)`` for
``s <= 0``, where ``y`` has shape ``(B, N)`` (batch axis first) and each :class:`Lag` ``g`` asks for the
components ``g.components`` of ``y`` at the times ``t - tau`` for each ``tau`` in ``g.delays``:
``lagged[g]`` has shape ``(B, len(g.delays), n_g)``.

``started[g]`` (a bool array of shape ``(len(g.delays),)``) tells, for each delayed read, whether the
read lies at or after ``t = 0`` *from inside the current step*. A right-hand side uses it for signals
that are defined for ``s >= 0`` and take a given value before 0 (the paper's ``u(theta) = 0`` for
``theta < 0``, Section II): at a jump that lands on a grid point, the stages of the step before it see
the value before the jump and the stages of the step after it see the value after it, so the method
keeps its order.

Delays that are integer multiples of ``h`` put every delayed stage time on the half-step grid. The
solution is stored there: step ends exactly, midpoints by the tableau's dense output (a cubic Hermite
interpolant with one-sided slopes), history points by evaluating the history exactly. Every delayed
read is then a lookup. Memory is bounded by the largest delay: a ring of ``2 K_max + 3`` half-step
slots. Delays that are not multiples of a caller-given ``h`` are read by cubic Hermite interpolation
of the step that contains them (order 3 to 4 away from breaking points, lower at jumps inside a step).

Blow-up (a non-finite state or one beyond ``blowup_threshold`` in max norm) is detected per
trajectory at the end of every step: its time is recorded, its saved values after that are NaN and
its working state is set to zero so that it cannot spread NaN or overflow warnings.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import delays_tuple, positive, positive_int
from ..errors import InputError
from ..model.history import History
from .grid import aligned_step, alignment
from .result import STATUS_MESSAGES, DDEResult
from .tableau import RK4, Tableau

__all__ = ["Lag", "solve_dde", "RHS"]

RHS = Callable[[float, np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]], np.ndarray]

_NODES = (0.0, 0.5, 1.0)
#: Largest number of steps and of saved values (batch x saved points x states) one call may take.
MAX_STEPS = 10**8
MAX_SAVED = 2 * 10**8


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


class _Reader:
    """Precomputed delayed reads of one :class:`Lag` at the nodes c = 0, 1/2, 1 of a step."""

    def __init__(self, lag: Lag, h: float, n_state: int) -> None:
        self.sl = slice(*(lag.components or slice(None)).indices(n_state))
        tau = np.asarray(lag.delays) / h  # delays in steps
        K, aligned = alignment(lag.delays, h)
        self.G = tau.size
        self.aligned = bool(aligned.all())
        self.plans = []
        for c in _NODES:
            x = np.where(aligned, c - K, c - tau)  # read time relative to t_n, in steps
            j = np.floor(x + 1e-12).astype(np.int64)  # step containing the read
            theta = x - j
            theta[np.abs(theta) < 1e-12] = 0.0
            thr = K if self.aligned else np.ceil(tau - c - 1e-12).astype(np.int64)
            self.plans.append((j, theta, thr))
        self.back = int(-min(p[0].min() for p in self.plans))  # deepest step read, in steps
        self.trivial = all(np.all(np.isin(2 * p[1], (0.0, 1.0))) for p in self.plans)


def solve_dde(
    rhs: RHS,
    history: History,
    t_end: float,
    lags: Sequence[Lag] = (),
    *,
    h: float | None = None,
    h_max: float = 0.01,
    save_every: int = 1,
    save_derivative: bool = False,
    blowup_threshold: float = 1e10,
    tableau: Tableau = RK4,
) -> DDEResult:
    """Integrate a batch of constant-delay DDEs with a fixed-step explicit Runge-Kutta method.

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
    tableau : Tableau
        Explicit method with nodes in {0, 1/2, 1}; classical RK4 by default.

    Returns
    -------
    DDEResult
    """
    if not callable(rhs):
        raise InputError("rhs", rhs, "must be callable as rhs(t, y, lagged, started)", "pass a function")
    if not isinstance(tableau, Tableau):
        raise InputError("tableau", tableau, "must be a Tableau", "use seqpred_verify.integrate.RK4")
    if not isinstance(history, History):
        raise InputError(
            "history",
            history,
            "must be a seqpred_verify History",
            "build one with seqpred_verify.model.history (e.g. ConstantHistory)",
        )
    t_end = positive("t_end", t_end)
    save_every = positive_int("save_every", save_every)
    blowup_threshold = positive("blowup_threshold", blowup_threshold)
    lags = tuple(lags) if isinstance(lags, (list, tuple)) else (lags,)
    if not all(isinstance(g, Lag) for g in lags):
        raise InputError("lags", lags, "must be a sequence of Lag objects", "wrap delays as Lag((tau,), slice)")
    all_delays = [d for g in lags for d in g.delays]
    if h is None:
        h_max = positive("h_max", h_max)
        h = aligned_step(all_delays, h_max)[0] if all_delays else min(h_max, t_end)
    else:
        h = positive("h", h)
        if all_delays and min(all_delays) < h * (1 - 1e-12):
            raise InputError(
                "h",
                h,
                f"must not exceed the smallest delay {min(all_delays):g} (an explicit "
                "method cannot read the current step)",
                "pass a smaller h, or none",
            )
    B, N = history.batch, history.n
    if B < 1:
        raise InputError("history", history, "must have a batch of at least one member", "pass one history or more")
    if max((d / h for d in all_delays), default=0.0) * 2 * B * N > MAX_SAVED:
        raise InputError(
            "lags",
            tuple(all_delays),
            f"need a history ring of {2 * max(all_delays) / h:.3g} half-steps "
            f"x {B * N} values, beyond the limit of {MAX_SAVED:.0e} values",
            "use shorter delays, a larger h, or a smaller batch",
        )
    readers = [_Reader(g, h, N) for g in lags]
    aligned = all(r.trivial for r in readers)
    back = max((r.back for r in readers), default=0)
    L = 2 * back + 3
    nsteps = int(math.ceil(t_end / (h * save_every) - 1e-9)) * save_every
    if nsteps > MAX_STEPS or (nsteps // save_every + 1) * B * N > MAX_SAVED:
        saved = (nsteps // save_every + 1) * B * N
        raise InputError(
            "t_end",
            t_end,
            f"needs {nsteps:.3g} steps of h = {h:.3g} and {saved:.3g} saved values; "
            f"the limits are {MAX_STEPS:.0e} steps and {MAX_SAVED:.0e} values",
            "shorten the horizon, raise h (h_max) or save_every, or split the batch",
        )
    hist_s = np.arange(-2 * back, 1) * (h / 2)
    ring = np.empty((L, B, N))
    ring[np.arange(-2 * back, 1) % L] = np.swapaxes(history(hist_s), 0, 1)
    slopes = None if aligned else np.empty((back + 1, B, N))  # k1 per step, for interpolated reads
    y = ring[0].copy()

    def read(r: _Reader, n: int, node: int) -> tuple[np.ndarray, np.ndarray]:
        j, theta, thr = r.plans[node]
        started = n >= thr
        if r.trivial:
            pos = (2 * (n + j) + (2 * theta).astype(np.int64)) % L
            if r.G == 1:
                return ring[pos[0], :, r.sl][:, None, :], started
            return ring[pos, :, r.sl].transpose(1, 0, 2), started
        out = np.empty((B, r.G, r.sl.stop - r.sl.start))
        for g in range(r.G):
            jj, th = n + int(j[g]), float(theta[g])
            if jj < 0:  # the whole step lies in the history: evaluate it exactly
                out[:, g] = history(np.array([(jj + th) * h]))[:, 0, r.sl]
                continue
            h00, h01 = 2 * th**3 - 3 * th**2 + 1, -2 * th**3 + 3 * th**2
            h10, h11 = th**3 - 2 * th**2 + th, th**3 - th**2
            out[:, g] = (
                (h00 + 4 * h11) * ring[(2 * jj) % L, :, r.sl]
                + (h01 + 4 * h11) * ring[(2 * jj + 2) % L, :, r.sl]
                - 8 * h11 * ring[(2 * jj + 1) % L, :, r.sl]
                + h * (h10 + h11) * slopes[jj % (back + 1), :, r.sl]
            )  # type: ignore[index]
        return out, started

    def reads(n: int, node: int) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        pairs = [read(r, n, node) for r in readers]
        return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)

    n_save = nsteps // save_every + 1
    y_out = np.empty((B, n_save, N))
    dy_out = np.empty((B, n_save, N)) if save_derivative else None
    blown = np.zeros(B, dtype=bool)
    t_blow = np.full(B, np.nan)
    save_blow = np.full(B, n_save, dtype=np.int64)
    node_of = {c: _NODES.index(c) for c in tableau.c}
    a_rows = [[(j, a) for j, a in enumerate(row) if a != 0.0] for row in tableau.a]
    b_w = [(i, w) for i, w in enumerate(tableau.b) if w != 0.0]
    m_w = [(i, w) for i, w in enumerate(tableau.mid) if w != 0.0]
    nfev = 0
    with np.errstate(over="ignore", invalid="ignore"):
        for n in range(nsteps + 1):
            if n % save_every == 0:
                y_out[:, n // save_every] = y
            if n == nsteps and dy_out is None:
                break
            t = n * h
            cache: dict[int, tuple] = {}
            k: list[np.ndarray] = []
            for i, c in enumerate(tableau.c):
                node = node_of[c]
                if node not in cache:
                    cache[node] = reads(n, node)
                yi = y
                for j, a in a_rows[i]:
                    yi = yi + (h * a) * k[j]
                k.append(rhs(t + c * h, yi, *cache[node]))
                nfev += 1
                if nfev == 1:
                    _check_rhs_output(rhs, k[0], B, N)
                if i == 0:
                    if dy_out is not None and n % save_every == 0:
                        dy_out[:, n // save_every] = k[0]
                    if n == nsteps:
                        break
                    if slopes is not None:
                        slopes[n % (back + 1)] = k[0]
            if n == nsteps:
                break
            y_new = y + h * sum(w * k[i] for i, w in b_w)
            ring[(2 * n + 1) % L] = y + h * sum(w * k[i] for i, w in m_w)
            ring[(2 * n + 2) % L] = y_new
            y = y_new
            bad = ~(np.abs(y).max(axis=1) <= blowup_threshold) & ~blown
            if bad.any():
                blown |= bad
                t_blow[bad] = (n + 1) * h
                save_blow[bad] = (n + save_every) // save_every
                y[bad] = 0.0
                ring[:, bad] = 0.0
                if slopes is not None:
                    slopes[:, bad] = 0.0
    idx = np.arange(n_save)[None, :] >= save_blow[:, None]
    y_out[idx] = np.nan
    if dy_out is not None:
        dy_out[idx] = np.nan
    status = 1 if blown.any() else 0
    grid = "every delay is a multiple of h" if aligned else "delays interpolated (not multiples of h)"
    message = f"{STATUS_MESSAGES[status]} Step h = {h:.6g}; {grid}."
    if status:
        message += f" {int(blown.sum())} of {B} trajectories blew up (first at t = {np.nanmin(t_blow):.6g})."
    return DDEResult(
        t=np.arange(n_save) * (h * save_every),
        y=y_out,
        dy=dy_out,
        status=status,
        message=message,
        success=status == 0,
        blown_up=blown,
        t_blowup=t_blow,
        h=h,
        aligned=aligned,
        nfev=nfev,
        nsteps=nsteps,
        history_slots=L,
    )


def _check_rhs_output(rhs: RHS, dy: object, B: int, N: int) -> None:
    """Check the first right-hand-side output once: an ndarray of shape (B, N)."""
    if not isinstance(dy, np.ndarray) or dy.shape != (B, N):
        shape = getattr(dy, "shape", type(dy).__name__)
        raise InputError(
            "rhs",
            rhs,
            f"must return an ndarray of shape (B, N) = ({B}, {N}), returned {shape}",
            "return one derivative per state component and batch member",
        )
