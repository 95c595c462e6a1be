"""Elementwise nonlinearities ``phi`` with declared slope bounds, and the certification of those bounds.

A :class:`Nonlinearity` declares ``slope_min <= (phi(a) - phi(b)) / (a - b) <= slope_max`` for all real ``a != b``
and ``phi(0) = 0``. The structured certificates (LipSDP, slope vertices, Lyapunov-Krasovskii sectors) hold for the
whole class of functions with these bounds, so the declaration is a hypothesis of every one of them. It is handled
in three steps:

1. **Refutation at construction** (``__post_init__``): difference quotients of adjacent points of a grid that is
   fine on [-20, 20] and log-spaced on ``1e-6 <= |v| <= 1e9`` (both signs), and chords from 0, with the rounding of
   the two evaluations discounted. A quotient outside the declared bounds by more than a relative 1e-9 is a
   counterexample: :class:`~seqpred_verify.errors.InputError` naming the witness pair.
2. **Certification on the whole real line** (:attr:`Nonlinearity.certificate`, computed once, on first use):

   * the built-ins :data:`SIN`, :data:`TANH`, :data:`SAT` analytically (:data:`ANALYTIC`): ``|sin'| = |cos| <= 1``;
     ``tanh' = 1 - tanh**2`` in ``(0, 1]``; ``sat`` continuous, piecewise linear with slopes 0 and 1;
   * any other ``phi`` by interval arithmetic with derivative enclosures (:mod:`.intervals`) on a partition of
     the extended real line: cells ``[0, 2**-30]``, geometric cells up to ``2**40`` (eight per octave) and the
     tail ``[2**40, inf]``, mirrored. A cell is certified when its derivative enclosure lies in the declared
     bounds (to a relative 1e-12, far below the 1e-9 margins of the numpy re-checks of the certificates that use
     them); by Lebourg's mean value theorem every quotient of two points of the cell is then in the bounds, and a
     quotient across cells is a convex combination of per-cell quotients. Cells that are not certified are
     bisected (a tail ``[T, inf]`` is split into eight geometric cells up to ``256 T`` and ``[256 T, inf]``) for
     at most :data:`_ROUNDS` rounds and :data:`_MAX_CELLS` cells. A cell whose derivative enclosure lies entirely
     outside the bounds, or a sampled chord inside an uncertified cell, gives a witness. The tails are therefore
     covered by the same argument as the bounded range, with infinite endpoints; functions whose enclosure on
     the tails stays too wide (e.g. ``v / (1 + |v|)``, where ``v - |v|`` cannot cancel on ``[T, inf]``) are
     certified only on a bounded range, and their certificate says so.

3. **Declaration**: ``Nonlinearity(..., proven=True)`` states that the user has proved the bounds. A bound that
   is not certified is then ``declared`` rather than ``sampled``; a witness still refutes it.

:class:`SlopeCertificate` records the outcome with a status: ``certified``, ``declared``, ``sampled`` (not
certified, not refuted) or ``violated`` (refuted by a witness pair). ``phi(0) = 0`` is required at construction
(to 1e-14) and checked exactly in floating point by ``zero.f`` of :mod:`seqpred_verify.verify.checks`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..errors import InputError
from ..verdict import jsonable
from .intervals import evaluate

__all__ = ["Nonlinearity", "SlopeCertificate", "SlopeStatus", "certify_slopes", "SIN", "TANH", "SAT", "ANALYTIC"]

SlopeStatus = Literal["certified", "declared", "sampled", "violated"]

_WITNESS_RTOL = 1e-9  # a sampled quotient refutes a bound only beyond this relative margin
_CELL_RTOL = 1e-12  # a derivative enclosure certifies a bound to this relative margin
_ROUNDING = 8 * np.finfo(float).eps  # rounding of the difference of two evaluations of phi
_EDGES = 2.0 ** (np.arange(-240, 321) / 8.0)  # 2**-30 .. 2**40, eight cells per octave
_ROUNDS = 60
_MAX_CELLS = 100_000
_TAIL_FACTOR = 256.0
_TAIL_LIMIT = 2.0**900
_SAMPLES_PER_CELL = 16
_REPORTED_CELLS = 8


@dataclass(frozen=True)
class SlopeCertificate:
    """The outcome of certifying ``slope_min <= (phi(a) - phi(b)) / (a - b) <= slope_max`` on the real line.

    Attributes
    ----------
    status : {"certified", "declared", "sampled", "violated"}
        ``certified``: proved on the whole line (``method``); ``declared``: not certified, declared proven by the
        user (``proven=True``); ``sampled``: neither certified nor refuted (sampling found no counterexample);
        ``violated``: ``witness`` refutes it.
    method : str
        ``"analytic"`` (built-ins), ``"interval"`` (interval arithmetic on the whole line), ``"declaration"``
        (``proven=True``) or ``"sampling"``.
    slope_min, slope_max : float
        The declared bounds.
    enclosure : tuple of float or None
        An enclosure of the slopes over the certified cells (the interval method); the exact range for the
        analytic built-ins.
    uncertified : tuple of (float, float)
        Up to 8 cells on which the bounds could not be certified (empty when certified), with ``inf`` ends for
        tails.
    cells : int
        Cells evaluated in interval arithmetic.
    witness : Mapping or None
        ``{"a", "b", "quotient", "bound"}``: two points whose difference quotient (rounding discounted) is
        outside the declared bounds.
    detail : str
        A sentence: the argument, or why certification failed and what to do.
    """

    status: SlopeStatus
    method: str
    slope_min: float
    slope_max: float
    enclosure: tuple[float, float] | None
    uncertified: tuple[tuple[float, float], ...]
    cells: int
    witness: Mapping[str, float] | None
    detail: str

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (infinite cell ends as the strings ``"inf"``, ``"-inf"``)."""
        return {
            "status": self.status,
            "method": self.method,
            "slope_min": self.slope_min,
            "slope_max": self.slope_max,
            "enclosure": jsonable(self.enclosure),
            "uncertified": jsonable(self.uncertified),
            "cells": self.cells,
            "witness": jsonable(self.witness),
            "detail": self.detail,
        }


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(name, value, "must be a real number", "declare the slope bounds as floats")
    return float(value)


def _quotients(func: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper estimates of ``(phi(b) - phi(a)) / (b - a)`` with the rounding of the evaluations removed
    (nan where phi is not finite)."""
    with np.errstate(all="ignore"):
        fa, fb = np.asarray(func(a), dtype=float), np.asarray(func(b), dtype=float)
        num, err, den = fb - fa, _ROUNDING * (np.abs(fa) + np.abs(fb)), b - a
        ok = np.isfinite(num) & np.isfinite(err) & (den > 0)
        lo = np.where(ok, (num - err) / np.where(ok, den, 1.0), np.nan)
        hi = np.where(ok, (num + err) / np.where(ok, den, 1.0), np.nan)
    return lo, hi


def _refute(
    func: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray, slope_min: float, slope_max: float
) -> dict[str, float] | None:
    """The pair ``(a_i, b_i)`` whose quotient is furthest outside the bounds (beyond rounding and a relative 1e-9),
    or None."""
    lo, hi = _quotients(func, a, b)
    above = np.nan_to_num(lo - slope_max - _WITNESS_RTOL * max(1.0, abs(slope_max)), nan=-np.inf)
    below = np.nan_to_num(slope_min - _WITNESS_RTOL * max(1.0, abs(slope_min)) - hi, nan=-np.inf)
    excess = np.maximum(above, below)
    if excess.size == 0 or not np.max(excess) > 0:
        return None
    i = int(np.argmax(excess))
    upper = bool(above[i] >= below[i])
    return {
        "a": float(a[i]),
        "b": float(b[i]),
        "quotient": float(lo[i] if upper else hi[i]),
        "bound": slope_max if upper else slope_min,
    }


def _grid() -> np.ndarray:
    """The refutation grid: fine on [-20, 20], log-spaced on 1e-6 <= |v| <= 1e9."""
    logs = np.geomspace(1e-6, 1e9, 1501)
    return np.unique(np.concatenate([np.linspace(-20.0, 20.0, 4001), logs, -logs, [0.0]]))


def _witness_text(w: Mapping[str, float]) -> str:
    return (
        f"(phi({w['b']:.9g}) - phi({w['a']:.9g})) / ({w['b']:.9g} - {w['a']:.9g}) = {w['quotient']:.9g} is "
        f"{'above' if w['quotient'] > w['bound'] else 'below'} {w['bound']:.9g}"
    )


# ------------------------------------------------------------------------------------------------ certification


def _split(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Children of the cells ``[lo, hi]`` and the cells that cannot be split further.

    A finite cell is halved (unless it is a few ulp wide); a tail ``[T, inf]`` becomes eight geometric cells on
    ``[T, 256 T]`` and ``[256 T, inf]`` (unless ``256 T > 2**900``); ``[-inf, -T]`` likewise.
    """
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = 0.5 * (lo + hi)
    halve = finite & (mid > lo) & (mid < hi) & (hi - lo > 1e-15 * np.maximum(np.abs(lo), np.abs(hi)))
    t = np.where(finite, np.inf, np.where(np.isinf(hi), np.abs(lo), np.abs(hi)))
    grow = ~finite & (t * _TAIL_FACTOR <= _TAIL_LIMIT)
    new_lo, new_hi = [lo[halve], mid[halve]], [mid[halve], hi[halve]]
    for sign in (1.0, -1.0):
        start = t[grow & (np.isinf(hi) if sign > 0 else np.isinf(lo))]
        edges = start[:, None] * np.geomspace(1.0, _TAIL_FACTOR, 9)[None, :]
        inner_lo, inner_hi = edges[:, :-1].ravel(), edges[:, 1:].ravel()
        far = start * _TAIL_FACTOR
        if sign > 0:
            new_lo += [inner_lo, far]
            new_hi += [inner_hi, np.full(far.size, np.inf)]
        else:
            new_lo += [-inner_hi, np.full(far.size, -np.inf)]
            new_hi += [-inner_lo, -far]
    stuck = ~(halve | grow)
    return np.concatenate(new_lo), np.concatenate(new_hi), lo[stuck], hi[stuck]


def _initial_cells() -> tuple[np.ndarray, np.ndarray]:
    e = _EDGES
    pos_lo = np.concatenate([[0.0], e])
    pos_hi = np.concatenate([e, [np.inf]])
    return np.concatenate([-pos_hi, pos_lo]), np.concatenate([-pos_lo, pos_hi])


def _consistent(func: Callable[[np.ndarray], np.ndarray], points: np.ndarray) -> str:
    """Compare the interval evaluation at the points (degenerate cells) with ``func``'s floating-point values: an
    empty string when they agree, else where they differ (a function that behaves differently on intervals)."""
    jet = evaluate(func, points, points)
    with np.errstate(all="ignore"):
        values = np.asarray(func(points), dtype=float)
    tol = 1e-9 * (1.0 + np.abs(values) + np.abs(points))
    ok = ~np.isfinite(values) | ((values >= jet.lo - tol) & (values <= jet.hi + tol))
    if np.all(ok):
        return ""
    i = int(np.flatnonzero(~ok)[0])
    return (
        f"its interval evaluation [{jet.lo[i]:.9g}, {jet.hi[i]:.9g}] at v = {points[i]:.9g} does not contain "
        f"phi(v) = {values[i]:.9g}"
    )


def _sample_pairs(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Adjacent point pairs inside the finite cells (for a witness)."""
    finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    t = np.linspace(0.0, 1.0, _SAMPLES_PER_CELL + 1)
    pts = lo[finite, None] + (hi[finite] - lo[finite])[:, None] * t[None, :]
    return pts[:, :-1].ravel(), pts[:, 1:].ravel()


@dataclass
class _Search:
    """State of the cell refinement of :func:`certify_slopes`."""

    slope_min: float
    slope_max: float
    cells: int = 0
    enclosure: tuple[float, float] = (math.inf, -math.inf)
    stuck: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def round(self, func: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray) -> Any:
        """Evaluate the cells; return a witness (dict), or the cells to refine as ``(lo, hi)``."""
        smin, smax = self.slope_min, self.slope_max
        jet = evaluate(func, lo, hi)
        self.cells += lo.size
        dlo, dhi = jet.dlo, jet.dhi
        ok = (dlo >= smin - _CELL_RTOL * max(1.0, abs(smin))) & (dhi <= smax + _CELL_RTOL * max(1.0, abs(smax)))
        if np.any(ok):
            self.enclosure = (
                min(self.enclosure[0], float(dlo[ok].min())),
                max(self.enclosure[1], float(dhi[ok].max())),
            )
        lo, hi, dlo, dhi = lo[~ok], hi[~ok], dlo[~ok], dhi[~ok]
        a, b = _sample_pairs(lo, hi)
        witness = _refute(func, a, b, smin, smax) if a.size else None
        if witness is not None:
            return witness
        # a finite derivative enclosure entirely outside the bounds proves a violation on that cell (mean value
        # theorem), even where rounding hides it from the sampled quotients
        proof = np.isfinite(lo) & np.isfinite(hi) & np.isfinite(dlo) & np.isfinite(dhi) & ((dlo > smax) | (dhi < smin))
        if np.any(proof):
            i = int(np.flatnonzero(proof)[0])
            q_lo, q_hi = _quotients(func, lo[i : i + 1], hi[i : i + 1])
            return {
                "a": float(lo[i]),
                "b": float(hi[i]),
                "quotient": float(q_lo[0] if dlo[i] > smax else q_hi[0]),
                "bound": smax if dlo[i] > smax else smin,
                "derivative_lo": float(dlo[i]),
                "derivative_hi": float(dhi[i]),
            }
        return lo, hi


def certify_slopes(
    func: Callable[[np.ndarray], np.ndarray], slope_min: float, slope_max: float, *, proven: bool = False
) -> SlopeCertificate:
    """Certify ``slope_min <= (phi(a) - phi(b)) / (a - b) <= slope_max`` for all real ``a != b`` by interval
    arithmetic on the whole real line (module docstring, step 2).

    Parameters
    ----------
    func : callable
        ``phi``, elementwise, written with the numpy operations of :mod:`.intervals`.
    slope_min, slope_max : float
        The declared bounds.
    proven : bool
        Whether the user declares the bounds proven: an uncertified, unrefuted bound is then ``declared``.

    Returns
    -------
    SlopeCertificate
    """
    smin, smax = float(slope_min), float(slope_max)
    search = _Search(smin, smax)
    failure, witness = _run_search(func, search)
    if witness is not None:
        message = f"refuted: {_witness_text(witness)} (in a cell that interval arithmetic could not certify)"
        return SlopeCertificate("violated", "interval", smin, smax, None, (), search.cells, witness, message)
    left_lo = np.concatenate([c[0] for c in search.stuck])
    left_hi = np.concatenate([c[1] for c in search.stuck])
    enclosure = search.enclosure if search.enclosure[0] <= search.enclosure[1] else None
    if not failure and left_lo.size == 0 and enclosure is not None:
        return SlopeCertificate(
            "certified",
            "interval",
            smin,
            smax,
            enclosure,
            (),
            search.cells,
            None,
            f"certified on the whole real line (tails [2**40, inf] included) by interval arithmetic on "
            f"{search.cells} cells; the derivative enclosures span [{enclosure[0]:.9g}, {enclosure[1]:.9g}]",
        )
    uncertified, failure = _left_cells(left_lo, left_hi, failure)
    verdict: SlopeStatus
    if proven:
        verdict, method = "declared", "declaration"
        message = f"declared proven by the user (proven=True); not certified here: {failure}"
    else:
        verdict, method = "sampled", "sampling"
        message = (
            f"not certified: {failure}; sampling found no violation. Write phi with the numpy functions of "
            "seqpred_verify.model.intervals (continuous ones: np.clip, np.maximum, np.abs rather than np.where) for "
            "a certificate, or declare Nonlinearity(..., proven=True) if you have a proof"
        )
    return SlopeCertificate(verdict, method, smin, smax, enclosure, uncertified, search.cells, None, message)


def _run_search(func: Callable[[np.ndarray], np.ndarray], search: _Search) -> tuple[str, dict[str, float] | None]:
    """The rounds of cell refinement (module docstring, step 2): ``(failure, witness)``.

    ``failure`` is empty unless the interval evaluation disagrees with ``func`` or raises; ``witness`` refutes the
    bounds (None when none was found). The cells left uncertified are in ``search.stuck``.
    """
    lo, hi = _initial_cells()
    try:
        edges = np.concatenate([_EDGES, 1.37 * _EDGES])
        failure = _consistent(func, np.concatenate([-edges, [0.0], edges]))
        for _ in range(_ROUNDS):
            if failure or not lo.size or search.cells + lo.size > _MAX_CELLS:
                break
            found = search.round(func, lo, hi)
            if isinstance(found, dict):
                return failure, found
            lo, hi, s_lo, s_hi = _split(*found)
            search.stuck.append((s_lo, s_hi))
    except Exception as exc:  # any failure of the user's function on intervals: intervals certify nothing
        failure = f"interval evaluation failed ({type(exc).__name__}: {exc})"
    search.stuck.append((lo, hi))
    return failure, None


def _left_cells(left_lo: np.ndarray, left_hi: np.ndarray, failure: str) -> tuple[tuple[tuple[float, float], ...], str]:
    """The uncertified cells closest to 0 (the whole line after a failure), and why the search did not certify."""
    if failure:
        return ((-math.inf, math.inf),), failure
    near = np.minimum(np.abs(left_lo), np.abs(left_hi))
    order = np.argsort(near, kind="stable")[:_REPORTED_CELLS]
    uncertified = tuple((float(left_lo[i]), float(left_hi[i])) for i in order)
    return uncertified, (
        f"interval arithmetic left {left_lo.size} cell(s) uncertified, the closest to 0 at |v| = "
        f"{float(near.min()):.6g}: " + ", ".join(f"[{a:.6g}, {b:.6g}]" for a, b in uncertified[:3])
    )


# ------------------------------------------------------------------------------------------------ the class


@dataclass(frozen=True, eq=False)
class Nonlinearity:
    """An elementwise nonlinearity ``phi`` with declared slope bounds.

    ``slope_min <= (phi(a) - phi(b)) / (a - b) <= slope_max`` for all ``a != b``, and ``phi(0) = 0``. The bounds
    are what the certificates use: they are refuted by sampling when the nonlinearity is built
    (:class:`~seqpred_verify.errors.InputError` with the witness) and certified on the whole real line by
    :attr:`certificate` (module docstring). Nonlinearities compare by identity: two of the same name and bounds
    may compute different functions.

    Parameters
    ----------
    name : str
    func : callable
        ``phi``, vectorised over arrays.
    slope_min, slope_max : float
        The declared slope bounds.
    proven : bool
        Declare the bounds proven (by you): a bound the package cannot certify is then reported as ``declared``
        and the verdicts resting on it may hold, with the evidence saying so.
    """

    name: str
    func: Callable[[np.ndarray], np.ndarray] = field(compare=False)
    slope_min: float
    slope_max: float
    proven: bool = False

    def __post_init__(self) -> None:
        if not callable(self.func):
            raise InputError("func", self.func, "must be callable (an elementwise phi)", "pass e.g. np.tanh")
        lo, hi = _real("slope_min", self.slope_min), _real("slope_max", self.slope_max)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise InputError(
                "slope bounds",
                (self.slope_min, self.slope_max),
                "must be finite with slope_min <= slope_max",
                "declare the sector of phi' ",
            )
        if not isinstance(self.proven, (bool, np.bool_)):
            raise InputError("proven", self.proven, "must be True or False", "pass proven=True only with a proof")
        grid = _grid()
        core = np.abs(grid) <= 20.0
        with np.errstate(all="ignore"):
            vals = np.asarray(self.func(grid), dtype=float)
        if vals.shape != grid.shape or not np.all(np.isfinite(vals[core])):
            raise InputError(
                "func", self.func, "must be elementwise and finite (on [-20, 20])", "vectorise phi over arrays"
            )
        if abs(float(np.asarray(self.func(np.zeros(1)))[0])) > 1e-14:
            raise InputError("func", self.func, "must satisfy phi(0) = 0", "shift phi so that phi(0) = 0")
        keep = np.isfinite(vals)
        pts = grid[keep]
        a, b = np.concatenate([pts[:-1], np.zeros(int((pts != 0).sum()))]), np.concatenate([pts[1:], pts[pts != 0]])
        a, b = np.minimum(a, b), np.maximum(a, b)
        witness = _refute(self.func, a, b, lo, hi)
        if witness is not None:
            raise InputError(
                "slope bounds",
                (self.slope_min, self.slope_max),
                f"are violated by {self.name}: {_witness_text(witness)}",
                "declare bounds that contain every slope of phi on the real line",
            )

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return self.func(v)

    @functools.cached_property
    def certificate(self) -> SlopeCertificate:
        """The certification of the declared slope bounds on the whole real line (computed once)."""
        for builtin, enclosure, argument in ANALYTIC:
            if self is builtin:
                return SlopeCertificate(
                    "certified", "analytic", self.slope_min, self.slope_max, enclosure, (), 0, None, argument
                )
        return certify_slopes(self.func, self.slope_min, self.slope_max, proven=bool(self.proven))


SIN = Nonlinearity("sin", np.sin, -1.0, 1.0)
TANH = Nonlinearity("tanh", np.tanh, 0.0, 1.0)
SAT = Nonlinearity("sat", lambda v: np.clip(v, -1.0, 1.0), 0.0, 1.0)

#: The built-ins (matched by identity), their exact slope ranges and the analytic arguments that certify them.
ANALYTIC: tuple[tuple[Nonlinearity, tuple[float, float], str], ...] = (
    (SIN, (-1.0, 1.0), "analytic: sin' = cos takes exactly the values [-1, 1]"),
    (TANH, (0.0, 1.0), "analytic: tanh' = 1 - tanh**2 lies in (0, 1] (1 at v = 0, tending to 0 as |v| grows)"),
    (SAT, (0.0, 1.0), "analytic: sat = clip(v, -1, 1) is continuous and piecewise linear with slopes 0 and 1"),
)
