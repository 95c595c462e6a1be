"""The search for the largest certified rate: probes of a :class:`~.lmi.RateLmi` and the bracketing search.

A probe (:func:`krasovskii_probe`, :class:`HalanayProbe`) solves the LMI at one rate and returns its maximised margin
``s`` and the slope ``ds/drate`` (:meth:`~.lmi.RateLmi.sensitivity`); :func:`search_rate` brackets the rate where
``s`` crosses the level certification needs, by interpolation of two concurrent probes a round or by bisection.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .lmi import LmiSolution, RateLmi

__all__ = ["ProbeResult", "SearchResult", "krasovskii_probe", "HalanayProbe", "search_rate"]

_B_STEPS = 16  # at most this many solves per Halanay probe after the first, on log b in [1e-4, 10] ||[A E]||
_B_TOL = 5e-3  # ... or until the bracket on log b is this short (the golden section's 16 steps reached 5.3e-3)
# rate search: an interpolation round that shrinks the bracket less than _SHRINK times is followed by a
# trisection; a far tangent estimate is probed with a second rate _WIDEN * step beyond it (tuned on 11 systems)
_SHRINK = 2.0
_WIDEN = 0.25


class ProbeResult(NamedTuple):
    """One probe: the solvers' status, the certified solution (None if not), the margin ``s`` and ``ds/drate``."""

    status: str
    solution: LmiSolution | None
    s: float
    slope: float


Probe = Callable[[float], ProbeResult]
Point = tuple[float, float, float, bool]  # (rate, s, ds/drate, certified)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """What :func:`search_rate` found.

    Attributes
    ----------
    rate : float
        The largest certified probe (0 when none).
    solution : LmiSolution or None
        Its re-checked solution.
    status : str
        The solvers' status of that probe (of the last probe when none was certified).
    rounds : int
        Rounds of the search.
    """

    rate: float
    solution: LmiSolution | None
    status: str
    rounds: int


def krasovskii_probe(lmi: RateLmi) -> Probe:
    """One solve at ``p = (mu, e^{-mu h_j})``; ``ds/dmu = ds/dp_0 - sum_j h_j e^{-mu h_j} ds/dp_j``."""
    delays = np.asarray(lmi.dde.delays, dtype=float)

    def probe(mu: float) -> ProbeResult:
        p = lmi.params(mu)
        res = lmi.solve(p)
        return ProbeResult(
            res.status, res.solution, res.s, float(res.gradient[0] - res.gradient[1:] @ (delays * p[1:]))
        )

    return probe


class HalanayProbe:
    """The probe of the Halanay LMI at a norm rate ``rho``: ``lambda = 2 rho`` and ``a = lambda + k b e^{lambda r}``.

    The LMI is ``Theta(a, b) <= -s I`` at ``p = (a / 2, sqrt(b), ...)``, so that the root of
    ``lambda + k b e^{lambda r} = a`` is ``lambda``. The ``b`` of this probe's last success is tried first, then ``s``
    is maximised over ``log b`` in ``[1e-4, 10] ||[A E]||`` until a solution is certified: bisection on the sign of
    ``ds/dlog b`` (the LMI's dual, :meth:`~.lmi.RateLmi.sensitivity`), regula falsi once the maximum is bracketed, to a
    bracket of ``_B_TOL`` (a golden section needs 16 steps to that bracket); the slope returned is taken at fixed
    ``b``. The certified ``b`` is ``solution.params[1] ** 2``.
    """

    def __init__(self, lmi: RateLmi) -> None:
        self.lmi = lmi
        self.window = float(max(lmi.dde.delays, default=0.0))
        self.scale = float(np.linalg.norm(lmi.acat, 2))
        self.log_b = math.log(self.scale)

    def attempt(self, lam: float, log_b: float) -> tuple[ProbeResult, float]:
        """The probe at ``b = e^{log_b}`` and ``ds/dlog b``."""
        k = self.lmi.k
        b = math.exp(log_b) if k else 0.0
        grow = k * b * math.exp(lam * self.window)
        res = self.lmi.solve(np.concatenate([[(lam + grow) / 2], np.full(k, math.sqrt(b))]))
        if res.solution is not None:
            self.log_b = log_b
        ds_da = res.gradient[0] / 2  # p_0 = a / 2
        ds_db = np.sum(res.gradient[1:]) / (2 * math.sqrt(b)) if k else 0.0  # p_j = sqrt(b)
        slope = float(ds_da * 2 * (1 + self.window * grow))
        return ProbeResult(res.status, res.solution, res.s, slope), float(ds_da * grow + b * ds_db)

    def __call__(self, rho: float) -> ProbeResult:
        lam = 2 * rho  # V decays at twice the norm rate
        x = self.log_b  # the b of the last success first
        result, g = self.attempt(lam, x)
        best = result
        if best.solution is not None or not self.lmi.k:
            return best
        # maximise s over log b in [1e-4, 10] ||[A E]||: bisection on the sign of ds/dlog b, and the secant
        # (regula falsi) once bracketed, unless the last step shrank the bracket less than twice
        lo, hi, g_lo, g_hi = math.log(1e-4 * self.scale), math.log(10.0 * self.scale), math.nan, math.nan
        width = hi - lo
        for _ in range(_B_STEPS):
            if not math.isfinite(g):
                break
            if g > 0:
                lo, g_lo = x, g
            else:
                hi, g_hi = x, g
            if hi - lo <= _B_TOL or abs(g) * (hi - lo) <= 1e-9:
                break
            secant = not (math.isnan(g_lo) or math.isnan(g_hi)) and hi - lo <= width / 2
            width = hi - lo
            x = lo + g_lo / (g_lo - g_hi) * (hi - lo) if secant else (lo + hi) / 2
            x = min(max(x, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))
            result, g = self.attempt(lam, x)
            best = max(best, result, key=lambda r: (r.solution is not None, r.s))
            if result.solution is not None:
                break
        return best


def _estimate(points: Sequence[Point], lo: float, hi: float) -> tuple[float, float, int] | None:
    """Where the margin ``s`` of the LMI crosses the level certification needs: ``(estimate, step, side)``, or None.

    The level is 0, or the largest ``s > 0`` of a probe that failed the numpy re-check (the solver's
    accuracy shows there).

    ``s`` is smooth on each side of its root (certified rates below, uncertified above) with a slope that
    jumps at it, so each side is extrapolated on its own: the tangent at the probe nearest to the bracket
    ``(lo, hi)`` on each side (value and slope); of the tangent roots in the bracket the one with the shorter
    ``step`` from its probe is taken. ``side`` is where the root likely is relative to it: ``+1`` (above) when
    ``s`` is convex on that side (the slopes of its two nearest probes increase, or with one probe there, the
    slopes of the nearest probes of both sides), ``-1`` when concave, 0 when unknown.
    """
    # certification needs s above the solver's accuracy: a probe that failed the numpy re-check with s > 0
    # shows that level, and the root sought is where s reaches it
    level = max((s for _, s, _, ok in points if not ok and 0 < s < math.inf), default=0.0)
    below = sorted(
        ((x, s - level, g) for x, s, g, ok in points if ok and x <= lo and level < s < math.inf), reverse=True
    )
    above = sorted((x, s - level, g) for x, s, g, ok in points if not ok and x >= hi and -math.inf < s < level)
    below, above = [p for p in below if p[2] < 0], [p for p in above if p[2] < 0]
    tangents = [_tangent(near, other, lo, hi) for near, other in ((below, above), (above, below))]
    found = [t for t in tangents if t is not None]
    return min(found, key=lambda t: t[1]) if found else None


def _tangent(
    near: Sequence[tuple[float, float, float]], other: Sequence[tuple[float, float, float]], lo: float, hi: float
) -> tuple[float, float, int] | None:
    """The tangent root of the side ``near`` (nearest probe first) in ``(lo, hi)``: ``(root, step, side)`` as in
    :func:`_estimate`, or None."""
    if not near:
        return None
    x, s, g = near[0]
    if not lo < x - s / g < hi:
        return None
    second = near[1] if len(near) > 1 else other[0] if other else (x, s, g)
    return x - s / g, abs(s / g), int(np.sign((second[2] - g) * (second[0] - x)))


def _next_rates(
    points: Sequence[Point], lo: float, hi: float, tol: float, probes: int, trust: bool
) -> tuple[list[float], bool]:
    """The rates of the next round (:func:`search_rate`) and whether they came from a tangent estimate."""
    width, half = hi - lo, 0.495 * tol  # a pair 0.99 tol apart: within tol in floating point
    estimate = _estimate(points, lo, hi) if probes > 1 and trust and width > 3 * tol else None
    if probes == 1:
        return [lo + width / 2], False
    if estimate is None:
        return [lo + width / 3, lo + 2 * width / 3], False
    e, step, side = estimate
    spread = _WIDEN * step if _WIDEN * step > 3 * tol else 2 * half
    first = min(max(e - spread * (1 - side) / 2, lo + half), hi - 3 * half)
    return [first, min(max(first + spread, first + 2 * half), hi - half)], True


def search_rate(probes: Sequence[Probe], ceiling: float, rtol: float, pool: ThreadPoolExecutor) -> SearchResult:
    """Largest certified rate in ``(0, ceiling)``, to a bracket of ``rtol * ceiling`` (rate 0 and no solution if none).

    ``probe(rate) -> ProbeResult`` with ``s`` the maximised margin of the LMI (finite also where it is infeasible,
    ``-inf`` on a solver failure) and its slope. The LMI only gets harder as the rate grows, so the certified rates
    form an interval ``(0, rate*)``; the search keeps ``lo`` = the largest certified probe (with its solution; 0
    before any) and ``hi`` = the smallest uncertified probe above it (``ceiling`` before any, where no certificate
    can hold) and stops when ``hi - lo <= rtol * ceiling``: the returned rate is certified and within
    ``rtol * ceiling`` of a rate that failed, the guarantee of a bisection.

    One probe: bisection, one solve per round, ``ceil(log2(1 / rtol))`` rounds (10 for ``rtol = 1e-3``).
    Two probes (each with its own LMI instance, run concurrently on ``pool``; each probe always gets the
    same slot, so the probes and the result do not depend on timing or on the number of cores): a round
    places two rates in the bracket, by

    * trisection in the first round, when :func:`_estimate` has no root in the bracket, after an
      interpolation round that shrank the bracket less than ``_SHRINK`` times, and once
      ``hi - lo <= 3 rtol ceiling`` (where it closes the bracket);
    * otherwise interpolation around the tangent estimate ``e`` of the root (:func:`_estimate`): ``e`` and
      ``e -+ spread`` on the side where the root likely is (a pair centred on ``e`` when unknown), clipped
      inside the bracket, with ``spread = _WIDEN * step`` (the tangent's error was 5-20 % of its step) or
      ``0.99 rtol ceiling`` when that is below ``3 rtol ceiling``: such a pair closes the bracket when ``e``
      is within ``0.99 rtol ceiling`` of the root (centred: ``0.495``).

    A trisection round shrinks the bracket 3 times, an interpolation round either ``_SHRINK = 2`` times or
    is followed by a trisection, so the bracket shrinks at least ``sqrt(3)`` times a round on average and at
    most ``1 + ceil(2 log3(1 / rtol))`` rounds are run (14 for ``rtol = 1e-3``; bisection: 10 serial solves).
    Measured (Krasovskii, ``rtol = 1e-3``): 2-5 rounds (mostly 3-4) on the random n = 10 Lur'e systems
    ``random_lure_system(1..14)`` (``benchmarks/bench_certificates.py`` times seeds 1-10), 2-4 on the
    pendulum, observer and scalar systems of ``tests/test_lyapunov.py``.
    """
    tol = rtol * ceiling
    lo, hi, best, best_status, status = 0.0, ceiling, None, "", "not run"
    points: list[Point] = []
    rounds, trust = 0, False
    while hi - lo > tol:
        width = hi - lo
        rates, estimated = _next_rates(points, lo, hi, tol, len(probes), trust)
        results = list(pool.map(lambda probe, rate: probe(rate), probes, rates))
        rounds += 1
        for rate, res in zip(rates, results, strict=True):
            points.append((rate, res.s, res.slope, res.solution is not None))
            status = res.status
            if res.solution is not None and rate > lo:
                lo, best, best_status = rate, res.solution, res.status
        hi = min([x for x, _, _, ok in points if not ok and x > lo], default=ceiling)
        trust = not estimated or hi - lo <= width / _SHRINK
    return SearchResult(lo, best, best_status if best is not None else status, rounds)
