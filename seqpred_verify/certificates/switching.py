"""Destabilising slope signals: where no certificate valid for every slope in the box can exist.

A certificate of a :class:`~seqpred_verify.certificates.LureDDE` (Lyapunov-Krasovskii, Halanay) holds for every
*time-varying* slope ``w = Theta(t) v`` with ``Theta(t)`` in the box ``[sector_min, sector_max]``: the stage-error
blocks of :mod:`.stage_dde` need exactly that, because their slope is the mean-value slope between two
trajectories. The frozen vertices (``Theta`` constant) bound the certified rate from above
(:func:`~seqpred_verify.certificates.linearisation_rates`); a *switching* signal can do worse. This module searches
periodic bang-bang signals

    Theta(t) = first   for t mod T in [0, duty T),     Theta(t) = second   otherwise,

between two vertices of the box, and reports one under which the block has a growing solution: then no
certificate valid for all slope signals in the box exists (the block is not uniformly exponentially stable over
the box), whatever the functional. This is not a counterexample to the nonlinear loop itself (the mean-value slope
of the loop need not follow the signal).

Method
------
1. Search (:func:`switching_counterexample`): every candidate ``(pair, T, duty)`` on a grid (``T`` and ``duty T``
   multiples of the step) is integrated at once, as one batch of :func:`~seqpred_verify.integrate.solve_dde`, from
   a generic constant history; its growth rate is read from the window maxima of ``|x|`` at the middle and the end
   of the horizon (power iteration on the period map). In this pass a switch is seen one stage late (first order
   at the switches): it only ranks candidates. The best one is refined on a finer grid around it.
2. Confirmation: the monodromy operator ``U(T)`` (the period map of the state segment on ``[-r, 0]``) is
   discretised on the step grid (:func:`monodromy`): the columns are the solutions from the piecewise-linear hat
   histories of the grid nodes over ``P`` periods (``P T >= r``), read back at the nodes of the last segment; the
   switches are placed exactly on the grid (the integrator's ``started`` flags of a read lagged by each switching
   time: every stage of the step before a switch sees the old slope, every stage after it the new one). Its
   spectral radius is computed at the step and at half of it (the discretisation converges at second order): a
   radius above 1 at both is an exponentially growing Floquet mode, more than a simulation. Finally the switched
   block is simulated (:func:`simulate_switched`) from a generic history over several periods, an independent
   measurement of the growth factor per period.

Reproduce a reported signal with ``python -m seqpred_verify.certificates switching EXAMPLE --m M`` (the search;
:mod:`seqpred_verify.certificates.__main__`) or with ``--period T --duty D`` added (the confirmation of that signal
only).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import positive, positive_int
from ..errors import InputError
from ..integrate import Lag, aligned_step, solve_dde
from ..integrate.result import DDEResult
from ..model.history import ConstantHistory, History, PiecewiseLinearHistory
from ..verdict import VerdictValue
from .lure import LureDDE

__all__ = ["SwitchingSignal", "SwitchingResult", "monodromy", "simulate_switched", "switching_counterexample"]

_PERIODS = 20  # periods on the search grid (log-spaced in [4 steps, 4 r])
_DUTIES = np.linspace(0.1, 0.9, 9)
_SEARCH_STEPS = 20  # steps per largest delay in the search pass
_FINE_STEPS = 40  # ... in the refinement and the monodromy (and twice as many for the check)
_HORIZON = 20.0  # search horizon, in largest delays
_MAX_PAIRS = 16


@dataclass(frozen=True)
class SwitchingSignal:
    """Periodic bang-bang slopes: ``first`` on ``[0, duty * period)`` of each period, ``second`` on the rest.

    Attributes
    ----------
    first, second : ndarray, shape (r,)
        Vertices of the slope box.
    period : float
    duty : float
        In (0, 1).
    """

    first: np.ndarray
    second: np.ndarray
    period: float
    duty: float

    def switches(self, periods: int) -> tuple[float, ...]:
        """The switching times in ``(0, periods * period)``: ``duty T, T, T + duty T, ...`` (the last excluded)."""
        times = [(j + f) * self.period for j in range(periods) for f in (self.duty, 1.0)]
        return tuple(times[:-1])

    def to_json(self) -> dict[str, object]:
        """A JSON-serialisable dict."""
        return {
            "first": self.first.tolist(),
            "second": self.second.tolist(),
            "period": self.period,
            "duty": self.duty,
        }


@dataclass(frozen=True, eq=False)
class SwitchingResult:
    """The outcome of :func:`switching_counterexample`.

    Attributes
    ----------
    verdict : {"violated", "inconclusive"}
        ``violated``: the block grows under ``signal`` (monodromy radius above 1 at both steps and a growing
        simulation), so no certificate valid for every slope signal in the box exists; ``inconclusive``: the search
        found none (which proves nothing).
    dde : LureDDE
    signal : SwitchingSignal or None
        The best signal found (None without a candidate).
    spectral_radius, spectral_radius_coarse : float
        Spectral radius of the discretised monodromy operator over one period at ``step`` and at ``2 step``
        (second-order convergence: their difference estimates the error of the coarse one, a quarter of it that
        of ``spectral_radius``).
    growth_rate : float
        ``log(spectral_radius) / period``: the exponential growth rate of the switched block.
    growth_per_period : float
        The growth factor per period of a simulated solution from a generic history (after a transient).
    search_rate : float
        The growth rate the search pass estimated for the signal (first order at the switches).
    frozen_rate : float
        The best growth rate of a frozen vertex on the same search grid (``-`` the ceiling).
    step : float
        The step of the finer monodromy (the coarse one and the simulation take twice it).
    candidates : int
        Signals evaluated by the search.
    seconds : float
    command : str
        How to reproduce it.
    message : str
    """

    verdict: VerdictValue
    dde: LureDDE
    signal: SwitchingSignal | None
    spectral_radius: float
    spectral_radius_coarse: float
    growth_rate: float
    growth_per_period: float
    search_rate: float
    frozen_rate: float
    step: float
    candidates: int
    seconds: float
    command: str
    message: str

    def to_json(self) -> dict[str, object]:
        """The figures (not the DDE) as a JSON-serialisable dict."""
        return {
            "verdict": self.verdict,
            "block": self.dde.label,
            "signal": None if self.signal is None else self.signal.to_json(),
            "spectral_radius": self.spectral_radius,
            "spectral_radius_coarse": self.spectral_radius_coarse,
            "growth_rate": self.growth_rate,
            "growth_per_period": self.growth_per_period,
            "search_rate": self.search_rate,
            "frozen_rate": self.frozen_rate,
            "step": self.step,
            "candidates": self.candidates,
            "seconds": self.seconds,
            "command": self.command,
            "message": self.message,
        }


def _check_dde(dde: object) -> LureDDE:
    if not isinstance(dde, LureDDE):
        raise InputError("dde", dde, "must be a LureDDE", "build it with stage_block(...) or closed_loop_dde(...)")
    if not dde.k:
        raise InputError("dde", dde.label, "must have a delay (the segment space is [-r, 0], r > 0)", "add a delay")
    return dde


class _Field:
    """``A_0 y + sum_j A_j y_j + E diag(slopes) (C_0 y + sum_j C_j y_j)`` for a batch ``(B, n)``, ``(B, k, n)``."""

    def __init__(self, dde: LureDDE) -> None:
        self.A0T, self.C0T, self.ET = dde.A[0].T, dde.C[0].T, dde.E.T
        self.ADT = np.concatenate(list(dde.A[1:]), axis=1).T  # (k n, n): the delayed matrices side by side
        self.CDT = np.concatenate(list(dde.C[1:]), axis=1).T

    def __call__(self, y: np.ndarray, delayed: np.ndarray, slopes: np.ndarray) -> np.ndarray:
        flat = delayed.reshape(delayed.shape[0], -1)
        return y @ self.A0T + flat @ self.ADT + (slopes * (y @ self.C0T + flat @ self.CDT)) @ self.ET


def _state_lag(dde: LureDDE) -> Lag:
    return Lag(dde.delays, slice(0, dde.n))


def simulate_switched(
    dde: LureDDE, signal: SwitchingSignal, history: History, *, periods: int, step: float
) -> DDEResult:
    """Integrate the block under ``signal`` for ``periods`` periods with the switches on the step grid.

    ``step`` must divide the delays, the period and ``duty * period`` (as :func:`switching_counterexample` chooses
    it). Each switching time is a read lagged by that time: its ``started`` flag is False in every stage of the
    steps before it and True after (the integrator's convention for jumps), so the slope of a step is that of the
    interval the step lies in and the method keeps its order.
    """
    dde = _check_dde(dde)
    if not isinstance(signal, SwitchingSignal):
        raise InputError("signal", signal, "must be a SwitchingSignal", "take it from switching_counterexample(...)")
    periods, step = positive_int("periods", periods), positive("step", step)
    switches = signal.switches(periods)
    lags = [_state_lag(dde)] + ([Lag(switches, slice(0, 1))] if switches else [])
    first, second = np.asarray(signal.first, dtype=float), np.asarray(signal.second, dtype=float)
    field = _Field(dde)

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        passed = int(np.count_nonzero(started[1])) if switches else 0
        slopes = first if passed % 2 == 0 else second
        return field(y, lagged[0], slopes[None, :])

    return solve_dde(rhs, history, periods * signal.period, lags, h=step, blowup_threshold=1e300)


def monodromy(dde: LureDDE, signal: SwitchingSignal, *, step: float) -> tuple[float, np.ndarray]:
    """Spectral radius of the discretised period map of the switched block, and the map (module docstring).

    The segment on ``[-r, 0]`` is represented by its values at the nodes ``0, -step, ..., -r`` (piecewise-linear
    in between); the map over ``P = ceil(r / T)`` periods is computed column by column (one batch) and the radius
    of one period is its ``P``-th root.
    """
    dde = _check_dde(dde)
    r = max(dde.delays)
    N = int(round(r / step))
    periods = max(1, math.ceil(r / signal.period - 1e-9))
    nodes = -step * np.arange(N, -1, -1)  # increasing, ends at 0
    n = dde.n
    basis = np.zeros((n * (N + 1), N + 1, n))
    for j in range(N + 1):
        for c in range(n):
            basis[j * n + c, j, c] = 1.0
    res = simulate_switched(dde, signal, PiecewiseLinearHistory(nodes, basis), periods=periods, step=step)
    end = int(round(periods * signal.period / step))
    final = res.y[:, end - N : end + 1]  # (B, N + 1, n) at the nodes of the last segment
    M = final.reshape(n * (N + 1), n * (N + 1)).T
    radius = float(np.max(np.abs(np.linalg.eigvals(M))))
    return radius ** (1.0 / periods), M


def _pairs(dde: LureDDE) -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs of distinct vertices of the slope box (complementary ones first), at most ``_MAX_PAIRS``."""
    corners = [np.array(c, dtype=float) for c in itertools.product(*zip(dde.sector_min, dde.sector_max, strict=True))]
    unique = [c for i, c in enumerate(corners) if not any(np.array_equal(c, d) for d in corners[:i])]
    pairs = [(a, b) for i, a in enumerate(unique) for b in unique[i + 1 :]]
    pairs.sort(key=lambda p: -float(np.count_nonzero(p[0] != p[1])))
    return pairs[:_MAX_PAIRS]


def _grid_step(dde: LureDDE, per_delay: int) -> float:
    r = max(dde.delays)
    return aligned_step(dde.delays, r / per_delay)[0]


def _rates(
    dde: LureDDE, cands: Sequence[tuple[np.ndarray, np.ndarray, int, int]], step: float, horizon: float
) -> np.ndarray:
    """Growth rates of the candidates ``(first, second, period_steps, first_steps)`` by one batched integration.

    A stage at ``t`` belongs to the step ``floor(t / step - 1/4)``: a switch is seen one stage late (the search is
    first order at the switches; :func:`simulate_switched` is exact).
    """
    first = np.array([c[0] for c in cands])
    second = np.array([c[1] for c in cands])
    nT = np.array([c[2] for c in cands])
    nA = np.array([c[3] for c in cands])
    field = _Field(dde)

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        phase = np.mod(math.floor(t / step - 0.25 + 1e-9), nT)
        slopes = np.where((phase < nA)[:, None], first, second)
        return field(y, lagged[0], slopes)

    start = np.ones((len(cands), dde.n)) + 0.3 * np.arange(dde.n)
    res = solve_dde(rhs, ConstantHistory(start), horizon, [_state_lag(dde)], h=step, blowup_threshold=1e300)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        norms = np.log(np.linalg.norm(res.y, axis=-1))
    width = np.maximum(nT * step, max(dde.delays))
    t = res.t
    late = np.array([norms[b, t > horizon - width[b]].max() for b in range(len(cands))])
    mid = np.array([norms[b, (t > horizon / 2 - width[b]) & (t <= horizon / 2)].max() for b in range(len(cands))])
    rates = (late - mid) / (horizon / 2)
    return np.where(np.isfinite(rates), rates, -np.inf)


def _candidates(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]], periods: np.ndarray, duties: np.ndarray, step: float
) -> list[tuple[np.ndarray, np.ndarray, int, int]]:
    out = []
    for a, b in pairs:
        for T in periods:
            nT = max(2, int(round(T / step)))
            seen = set()
            for duty in duties:
                nA = min(max(1, int(round(duty * nT))), nT - 1)
                if nA not in seen:
                    seen.add(nA)
                    out.append((a, b, nT, nA))
    return out


def _search_grid(
    dde: LureDDE, periods: Sequence[float] | None, duties: Sequence[float] | None, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """The periods (default log-spaced from 4 steps to 4 times the largest delay) and duties of the search."""
    r = max(dde.delays)
    grid_T = (
        np.geomspace(4 * step, 4 * r, _PERIODS)
        if periods is None
        else np.array([positive("periods[i]", p) for p in periods])
    )
    grid_D = _DUTIES if duties is None else np.asarray(duties, dtype=float)
    if grid_D.ndim != 1 or grid_D.size == 0 or np.any((grid_D <= 0) | (grid_D >= 1)):
        raise InputError("duties", duties, "must be a non-empty sequence of fractions in (0, 1)", "pass e.g. (0.5,)")
    return grid_T, grid_D


def _refine(
    dde: LureDDE, best: tuple[np.ndarray, np.ndarray, int, int], step: float, fine: float, horizon: float
) -> tuple[list[tuple[np.ndarray, np.ndarray, int, int]], np.ndarray]:
    """The signals around the best coarse one (period x 0.8 .. 1.25, duty +- 0.1) on the finer grid, and their rates."""
    a, b, nT, nA = best
    T0, D0 = nT * step, nA / nT
    duties_local = np.clip(D0 + np.linspace(-0.1, 0.1, 5), 0.02, 0.98)
    local = _candidates([(a, b)], T0 * np.geomspace(0.8, 1.25, 7), duties_local, fine)
    return local, _rates(dde, local, fine, horizon)


def switching_counterexample(
    dde: LureDDE,
    *,
    periods: Sequence[float] | None = None,
    duties: Sequence[float] | None = None,
    command: str | None = None,
) -> SwitchingResult:
    """Search periodic bang-bang slope signals for one that makes ``dde`` grow (module docstring).

    Parameters
    ----------
    dde : LureDDE
        A block with at least one delay (e.g. :func:`~seqpred_verify.certificates.stage_block`).
    periods : sequence of float, optional
        Periods to try (default: 20 log-spaced from 4 steps to 4 times the largest delay; each is rounded to the
        step grid of the search).
    duties : sequence of float, optional
        Fractions of the period on the first vertex, in (0, 1) (default 0.1, 0.2, ..., 0.9).
    command : str, optional
        The command that reproduces this search (for the report); a Python call by default.

    Returns
    -------
    SwitchingResult
    """
    start = time.perf_counter()
    dde = _check_dde(dde)
    step = _grid_step(dde, _SEARCH_STEPS)
    grid_T, grid_D = _search_grid(dde, periods, duties, step)
    pairs = _pairs(dde)
    how = command or "switching_counterexample(dde)"
    if not pairs:
        return SwitchingResult(
            "inconclusive", dde, None, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, 0.0, 0,
            time.perf_counter() - start, how, "the slope box is a single point: there is nothing to switch",
        )  # fmt: skip
    cands = _candidates(pairs, grid_T, grid_D, step)
    vertices = [(a, a, 2, 1) for a, _ in pairs] + [(b, b, 2, 1) for _, b in pairs]
    horizon = _HORIZON * max(dde.delays)
    rates = _rates(dde, cands + vertices, step, horizon)
    frozen, rates = float(np.max(rates[len(cands) :])), rates[: len(cands)]
    a, b, nT, nA = cands[int(np.argmax(rates))]
    fine = _grid_step(dde, _FINE_STEPS)
    local, local_rates = _refine(dde, (a, b, nT, nA), step, fine, horizon)
    pick = int(np.argmax(local_rates))
    _, _, nT, nA = local[pick]
    signal = SwitchingSignal(a, b, nT * fine, nA / nT)
    coarse = monodromy(dde, signal, step=fine)[0]
    radius = monodromy(dde, signal, step=fine / 2)[0]
    check = _grid_check(dde, signal, fine)
    growth = math.log(radius) / signal.period if radius > 0 else -math.inf
    grows = radius > 1 and coarse > 1 and check > 1
    seconds = time.perf_counter() - start
    text = (
        f"bang-bang slopes {a.tolist()} for {signal.duty:.3g} of each period {signal.period:.4g}, then {b.tolist()}: "
        f"monodromy spectral radius {radius:.6g} (step {fine / 2:.4g}; {coarse:.6g} at step {fine:.4g}), growth "
        f"rate {growth:.4g}, simulated growth {check:.6g} per period"
    )
    if grows:
        message = f"{dde.label}: {text}; no certificate valid for every slope signal in the box exists ({how})."
    else:
        message = f"{dde.label}: no growing switched solution among {len(cands)} signals; best: {text} ({how})."
    return SwitchingResult(
        "violated" if grows else "inconclusive",
        dde,
        signal,
        radius,
        coarse,
        growth,
        check,
        float(local_rates[pick]),
        frozen,
        fine / 2,
        len(cands) + len(local),
        seconds,
        how,
        message,
    )


def _grid_check(dde: LureDDE, signal: SwitchingSignal, step: float) -> float:
    """Growth factor per period of a solution simulated at ``step`` from a generic constant history."""
    r = max(dde.delays)
    periods = max(4, math.ceil(4 * r / signal.period))
    history = ConstantHistory(np.ones(dde.n) + 0.3 * np.arange(dde.n))
    res = simulate_switched(dde, signal, history, periods=periods, step=step)
    per = int(round(signal.period / step))
    norms = np.linalg.norm(res.y[0], axis=-1)
    window = max(per, int(round(r / step)))
    last = norms[-window:].max()
    earlier = norms[-window - (periods // 2) * per : -(periods // 2) * per].max()
    return float((last / earlier) ** (1.0 / (periods // 2))) if earlier > 0 else math.nan


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m seqpred_verify.certificates switching EXAMPLE --m M [--period T --duty D]`` (module docstring)."""
    from ..control.examples import EXAMPLES, get_example
    from .stage_dde import stage_block

    parser = argparse.ArgumentParser(prog="python -m seqpred_verify.certificates switching", description=__doc__)
    parser.add_argument("example", choices=sorted(EXAMPLES))
    parser.add_argument("--m", type=int, required=True, help="number of predictors")
    parser.add_argument("--period", type=float, help="confirm this period only (with --duty)")
    parser.add_argument("--duty", type=float, help="fraction of the period on the lower vertex")
    args = parser.parse_args(argv)
    design = get_example(args.example).design
    block = stage_block(design.system, design.gain, (design.d + design.tau) / positive_int("m", args.m))
    command = f"python -m seqpred_verify.certificates switching {args.example} --m {args.m}"
    if args.period is None:
        print(switching_counterexample(block, command=command).message)
        return 0
    fine = _grid_step(block, _FINE_STEPS)
    nT = int(round(positive("period", args.period) / fine))
    duty = positive("duty", args.duty if args.duty is not None else 0.5)
    nA = min(max(1, int(round(duty * nT))), nT - 1)
    signal = SwitchingSignal(block.sector_min.copy(), block.sector_max.copy(), nT * fine, nA / nT)
    radius = monodromy(block, signal, step=fine / 2)[0]
    print(
        f"{block.label}: period {signal.period:.6g}, duty {signal.duty:.4g}: monodromy spectral radius {radius:.6g}, "
        f"simulated growth {_grid_check(block, signal, fine):.6g} per period"
    )
    return 0
