"""Parameter sweeps: the empirical minimal number of predictors m against the theorems' bounds (issue 9).

A :class:`SweepSpec` names a design family -- a case (an :class:`~seqpred_verify.control.examples.Example`, a
built-in name or ``module:factory``, :func:`~seqpred_verify.control.examples.load_example`) or a factory
``(d, delta, eps, gain, m) -> design`` -- and grids over the input delay ``d``, the state
delay ``delta``, the gain margin ``eps`` (or the gain itself) and ``m``. :func:`run_sweep` simulates
every grid point for a seeded batch of ``N`` random initial histories (one
:func:`~seqpred_verify.control.simulate.simulate` call per horizon) and judges it.

Judging a point. The simulation is judged with :func:`~seqpred_verify.verify.gas.judge_gas` (plant and every
stage error of the proofs), beside the exact rates of the loop linearised at 0: the delay-free loop (s2)
(:func:`~seqpred_verify.analysis.exact_plant_rate`), the predictor stages (e1)/(ei) and the observer error
(:func:`~seqpred_verify.analysis.exact_stage_rates`; the linearised closed loop is a cascade of these blocks,
so its characteristic roots are theirs). A point is

* **converged** (verdict ``holds``): every member shows no blow-up and a decaying fitted envelope for every
  signal (simulation evidence);
* **diverged** (``violated``) only when divergence is certain: a member blew up after growing by a factor
  :data:`GROWTH` (its state passed that multiple of its initial size on the way to the blow-up threshold
  :data:`BLOWUP`), or a member grows while the linearisation has a root with real part above
  :data:`UNSTABLE` (a converged, Newton-refined spectral abscissa: the origin is unstable, so the growth is
  no transient);
* **undecided** (``inconclusive``) otherwise: a transient not settled by the horizon, a state that became
  non-finite without growing (a non-finite value of ``f`` or ``alpha``), growth that no unstable root
  confirms, or decay despite an unstable root.

Horizon. Without ``SweepSpec.T`` a point starts at ``T_0 = max(horizon (d + tau + max delay), d + tau +
settle max_j(k_j / r_j))`` over the linearisation's blocks ``j`` (rate ``r_j``, ``k_j`` copies in the
cascade: ``m`` predictor stages, one plant, one observer): a cascade of ``k`` blocks of rate ``r`` responds
like ``t^(k-1) e^(-r t)``, whose envelope fitted on ``[d + tau, T]`` decays once ``T`` is a few times ``k /
r`` (with ``settle = 4`` every point of ``linear-scalar``, ``d`` in 0.5..1.5, ``m`` <= 8, is judged at its
first horizon). A point still undecided is simulated again at twice the horizon, at most ``extensions``
times; no horizon exceeds ``max_T``. The record keeps the horizon it was judged at.

Bounds. The empirical minimal m of each ``(d, delta, eps)`` is the smallest m of the grid at which the point
converges; it is set beside the theorems' bounds (:func:`~seqpred_verify.control.theorems.state_bounds` /
:func:`~seqpred_verify.control.theorems.output_bounds`, the printed bounds (m), (m'), (mo), (mo') and the
corrected ones). The bounds are sufficient conditions, so an empirical minimum far below them is
expected. A grid m above a bound refutes the bound only when its point diverged; an undecided point above
it leaves the bound's check inconclusive (:meth:`MinimalM.bound_check`).

Exit rule (:attr:`SweepResult.exit_code`, the command line's code): 1 when a bound check is violated; else 3
when anything is left open (a grid point missing or undecided, a column without a converged m, a bound with
no grid m above it); else 0.

Resumability. Every finished point is appended to the results file as one record
(:mod:`seqpred_verify.verify.sweep_file`: a header with the settings' fingerprint, a checksum on every line,
each line written whole and fsynced), keyed by its rounded parameters (:attr:`SweepPoint.key`). On start the
file is read and checked, and the points already there are skipped; a file that is not a results file of
this sweep, a damaged or edited line and two different records of one point are refused with an
:class:`~seqpred_verify.errors.InputError`, and nothing is ever cut from the file.

Determinism. A point's histories depend only on ``SweepSpec.seed`` and the point's ``(d, delta, eps)``
key (so every m of a column sees the same histories), so the serial, process-pool and Dask executors
give identical records (up to the wall-clock ``seconds``).

This is simulation evidence, never a certificate.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pickle
import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

from .._dataset import DatasetIO, Layout
from .._progress import Progress
from .._validate import nonnegative, positive, positive_int
from ..analysis.stages import exact_plant_rate, exact_stage_rates
from ..certificates import SpectralResult
from ..control.design import (
    Observer,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    luenberger,
    output_feedback,
    state_feedback,
)
from ..control.examples import EXAMPLES, Example, load_example
from ..control.result import ClosedLoopResult
from ..control.simulate import simulate
from ..errors import InputError
from ..model.history import concat_histories, random_histories
from ..model.system import RetardedSystem, lure_system
from ..verdict import Check
from . import sweep_file
from .gas import GasEvidence, SignalEvidence, judge_gas

__all__ = [
    "Design",
    "DesignFactory",
    "SweepSpec",
    "SweepPoint",
    "PointRecord",
    "MinimalM",
    "SweepResult",
    "evaluate_point",
    "load_records",
    "run_sweep",
    "BLOWUP",
    "GROWTH",
    "UNSTABLE",
]

Design = StateFeedbackDesign | OutputFeedbackDesign
DesignFactory = Callable[[float, float | None, float | None, float | None, int], Design]
"""``factory(d, delta, eps, gain, m)``: exactly one of ``eps`` / ``gain`` is the swept value (the other
``None``); ``delta`` is ``None`` when the grid keeps the system's own state delays."""
Executor = Literal["process", "serial", "dask"]
_Records = Generator["PointRecord", None, None]
_DIGITS = 12  # significant digits of the floats in a key
_DASK_FIX = "pip install seqpred-verify[dask] (or pip install 'dask[distributed]')"
BLOWUP = 1e8
"""Max-norm at which a simulated trajectory counts as blown up (``simulate``'s ``blowup_threshold``)."""
GROWTH = 1e3
"""A blown-up member diverged for certain when its state grew to this multiple of its initial max-norm first;
one that turned non-finite from a smaller state met a non-finite value of ``f`` or ``alpha`` (undecided)."""
UNSTABLE = 1e-6
"""A converged spectral abscissa above this certifies an unstable root of the linearisation (the central
difference Jacobian is accurate to about 1e-10)."""
STATUS = {"holds": "converged", "violated": "diverged", "inconclusive": "undecided"}
"""A point's status for each verdict."""
VOLATILE = frozenset({"seconds"})
"""Record entries that differ between two runs of one point."""


def _rounded(value: float | None) -> float | None:
    return None if value is None else float(f"{value:.{_DIGITS}g}")


def _delay(name: str, value: object) -> float:
    return _rounded(positive(name, value))  # type: ignore[return-value]


def _axis(
    name: str, values: object, convert: Callable[[str, object], Any] = _delay, optional: bool = False
) -> tuple[Any, ...]:
    """A grid axis: a non-empty sequence of distinct values, each checked by ``convert`` (``None`` kept when
    ``optional``)."""
    if isinstance(values, (int, float, np.number, str)) or values is None:
        raise InputError(name, values, "must be a non-empty sequence", f"pass e.g. {name}=(1, 2)")
    items: tuple[object, ...] = tuple(values)  # type: ignore[arg-type]
    if not items:
        raise InputError(name, values, "must not be empty", f"pass at least one {name}")
    out = tuple(None if (optional and v is None) else convert(name, v) for v in items)
    if len(set(out)) != len(out):
        raise InputError(name, values, "must not repeat a value", f"remove the duplicates from {name}")
    return out


@dataclass(frozen=True)
class SweepPoint:
    """One grid point ``(d, delta, eps or gain, m)``.

    Attributes
    ----------
    d, delta : float or None
        Input delay; state delay (``None``: the system's own).
    coef_name : {"eps", "gain"}
        Which of the two parametrisations of the predictor gain is swept.
    coef : float or None
        Its value (``None`` for a factory given neither).
    m : int
    """

    d: float
    delta: float | None
    coef_name: str
    coef: float | None
    m: int

    @property
    def column(self) -> str:
        """The key of ``(d, delta, coef)``: the point without m."""
        delta = "own" if self.delta is None else repr(self.delta)
        coef = "none" if self.coef is None else repr(self.coef)
        return f"d={self.d!r}|delta={delta}|{self.coef_name}={coef}"

    @property
    def key(self) -> str:
        """A stable key: the rounded parameters (``d=1.0|delta=own|eps=1.0|m=3``)."""
        return f"{self.column}|m={self.m}"


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Parameters
    ----------
    design : Example, str or DesignFactory
        A case: an :class:`~seqpred_verify.control.examples.Example` or its spec (a built-in name such as
        ``"pendulum-s1"``, or ``"module:factory"``): its system, controller, observer, Lipschitz constants and
        ``tau`` are kept; or a picklable factory ``(d, delta, eps, gain, m)``.
    m : sequence of int
        Numbers of predictors.
    d : sequence of float, optional
        Input delays (default: the example's; required with a factory).
    delta : sequence of float or None
        State delays; ``None`` keeps the system's own (default). With an example, a value needs a
        structured system (:func:`~seqpred_verify.model.system.lure_system`) with exactly one state delay.
    eps, gain : sequence of float, optional
        Gain margins ``eps`` in (0, 1] or gains ``L_f + eps``; give at most one (default: the
        example's eps).
    n_histories : int
        ``N``, random initial histories per point (Fourier histories with a nonzero mean, for the plant
        and, at half the amplitude, for every predictor / observer).
    seed : int
        Base seed; a point's seed is derived from it and the point's ``(d, delta, eps)``.
    T : float, optional
        First horizon; default from the linearised rates (module docstring).
    horizon : float
        Least first horizon, in units of ``d + tau + max state delay``.
    settle : float
        Time constants ``k_j / r_j`` of the slowest linearised block in the first horizon.
    extensions : int
        How many times an undecided point is simulated again at twice the horizon (0: never).
    max_T : float, optional
        Longest horizon; default ``100 (d + tau + max state delay)`` (at least ``T``).
    h_max, engine
        For :func:`~seqpred_verify.control.simulate.simulate`.
    allow_power, final_ratio
        For :func:`~seqpred_verify.verify.gas.judge_gas` (accept a power-law decay; largest final/peak).
    amplitude : float
        Scale of the plant histories.
    """

    design: Example | str | DesignFactory
    m: tuple[int, ...]
    d: tuple[float, ...] | None = None
    delta: tuple[float | None, ...] = (None,)
    eps: tuple[float, ...] | None = None
    gain: tuple[float, ...] | None = None
    n_histories: int = 8
    seed: int = 0
    T: float | None = None
    horizon: float = 10.0
    settle: float = 4.0
    extensions: int = 3
    max_T: float | None = None
    h_max: float = 0.01
    engine: str = "auto"
    allow_power: bool = False
    final_ratio: float = 1.0
    amplitude: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.design, str):
            object.__setattr__(self, "design", load_example(self.design))
        elif not isinstance(self.design, Example) and not callable(self.design):
            raise InputError(
                "design", self.design, "must be an Example, an example name or a callable", "pass e.g. 'pendulum-s1'"
            )
        if self.eps is not None and self.gain is not None:
            raise InputError("eps", self.eps, "cannot be swept together with gain", "give eps or gain, not both")
        if self.d is None and not isinstance(self.design, Example):
            raise InputError("d", None, "must be given with a design factory", "pass d=(...)")
        set_ = object.__setattr__
        set_(self, "m", _axis("m", self.m, positive_int))
        for name in ("d", "eps", "gain"):
            if getattr(self, name) is not None:
                set_(self, name, _axis(name, getattr(self, name)))
        set_(self, "delta", _axis("delta", self.delta, optional=True))
        set_(self, "n_histories", positive_int("n_histories", self.n_histories))
        for name in ("T", "max_T"):
            if getattr(self, name) is not None:
                set_(self, name, positive(name, getattr(self, name)))
        for name in ("horizon", "settle", "h_max", "amplitude", "final_ratio"):
            set_(self, name, positive(name, getattr(self, name)))
        if isinstance(self.extensions, bool) or not isinstance(self.extensions, (int, np.integer)):
            raise InputError("extensions", self.extensions, "must be an integer >= 0", "pass e.g. extensions=3")
        set_(self, "extensions", int(nonnegative("extensions", self.extensions)))
        if self.final_ratio > 1:
            raise InputError(
                "final_ratio",
                self.final_ratio,
                "must lie in (0, 1]",
                "pass e.g. 1.0 (judge by the fitted rate alone) or 0.01",
            )
        if self.engine not in ("numpy", "fast", "auto"):
            raise InputError("engine", self.engine, "must be 'numpy', 'fast' or 'auto'", "pick one")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError("seed", self.seed, "must be an integer >= 0", "pass e.g. seed=0")
        set_(self, "seed", int(self.seed))

    def points(self) -> tuple[SweepPoint, ...]:
        """Every grid point, ``d`` slowest and ``m`` fastest."""
        example = self.design.design if isinstance(self.design, Example) else None
        ds: tuple[float, ...] = self.d if self.d is not None else (_delay("d", example.d),)  # type: ignore[union-attr]
        coefs: tuple[float | None, ...]
        if self.gain is not None:
            name, coefs = "gain", self.gain
        elif self.eps is not None:
            name, coefs = "eps", self.eps
        else:
            name, coefs = "eps", (None if example is None else _delay("eps", example.eps),)
        return tuple(
            SweepPoint(d, delta, name, c, m) for d in ds for delta in self.delta for c in coefs for m in self.m
        )

    def settings(self) -> dict[str, Any]:
        """Every setting but the grids (the design by name: an example's, or the factory's qualified name)."""
        design = (
            (self.design.source or self.design.name)
            if isinstance(self.design, Example)
            else (
                f"{getattr(self.design, '__module__', '?')}.{getattr(self.design, '__qualname__', repr(self.design))}"
            )
        )
        grids = ("design", "m", "d", "delta", "eps", "gain")
        return {
            "design": design,
            **{f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in grids},
        }

    def fingerprint(self) -> str:
        """A hash of :meth:`settings`: records with another fingerprint belong to another sweep."""
        text = json.dumps(self.settings(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def build(self, point: SweepPoint) -> Design:
        """The design of ``point``."""
        eps, gain = (point.coef, None) if point.coef_name == "eps" else (None, point.coef)
        if not isinstance(self.design, Example):
            made = self.design(point.d, point.delta, eps, gain, point.m)  # type: ignore[operator]
            if not isinstance(made, StateFeedbackDesign | OutputFeedbackDesign):
                raise InputError(
                    "design",
                    self.design,
                    f"returned {type(made).__name__}, not a design",
                    "return state_feedback(...) or output_feedback(...)",
                )
            return made
        base = self.design.design
        system = base.system if point.delta is None else _with_delta(base.system, point.delta)
        if isinstance(base, StateFeedbackDesign):
            return state_feedback(system, base.controller, d=point.d, L_f=base.L_f, eps=eps, gain=gain, m=point.m)
        observer = base.observer if point.delta is None else _observer_for(base.observer, system)
        return output_feedback(
            system,
            base.controller,
            observer,
            d=point.d,
            tau=base.tau,
            L_F=base.L_F,
            L_h=base.L_h,
            eps=eps,
            gain=gain,
            m=point.m,
        )


def _with_delta(system: RetardedSystem, delta: float) -> RetardedSystem:
    """``system`` with its single state delay set to ``delta`` (a structured system only)."""
    s = system.structure
    if s is None or system.k != 1 or system.f != s.f:
        raise InputError(
            "delta",
            delta,
            f"can only be swept for a lure_system with one state delay; "
            f"{system.name!r} has {system.k} delay(s)"
            f"{'' if s is not None else ' and no LureStructure'}",
            "leave delta=(None,) or pass a design factory that builds the system",
        )
    return lure_system(
        s.A[0],
        s.B,
        delayed=[(delta, s.A[1])],
        E=s.E,
        C0=s.C[0],
        C_delayed=[s.C[1]],
        phi=s.phi,
        H=s.H,
        name=f"{system.name} [delta = {delta:g}]",
        **{f"{w}_{k}": getattr(system, f"{w}_{k}") for w in ("state", "input", "output") for k in ("names", "units")},
    )


def _observer_for(observer: Observer, system: RetardedSystem) -> Observer:
    if observer.L is None:
        raise InputError(
            "delta",
            system.delays,
            "cannot be swept for an observer that is not a Luenberger observer (Observer.L is None)",
            "pass a design factory that builds the observer",
        )
    return luenberger(system, observer.L)


@dataclass(frozen=True)
class PointRecord:
    """The outcome of one grid point (one line of the results file).

    Attributes
    ----------
    key, spec : str
        :attr:`SweepPoint.key`; :meth:`SweepSpec.fingerprint`.
    d, delta, coef_name, coef, m
        The point (:class:`SweepPoint`).
    spacing, T, h : float
        Prediction step, the horizon the point was judged at, and the integration step.
    n_histories : int
    converged : bool
        Every member passed :func:`~seqpred_verify.verify.gas.judge_gas` for the plant and every stage.
    verdict : {"holds", "violated", "inconclusive"}
        Converged, diverged for certain, or undecided (module docstring; :attr:`status` names them).
    members_converged, blown_up : int
        Members that passed for every signal; members that blew up (grown or turned non-finite).
    plant_rate, stage_rate : float or None
        Smallest fitted envelope rate of the plant, and of the stage errors, over the batch.
    failure : str
        Why the point is not converged (empty when it is): the first failing signal and member, and what
        made a divergence certain or left the point undecided.
    divergence : {"", "blow-up", "unstable root"}
        What made the divergence certain (``verdict == "violated"`` only).
    abscissa : float or None
        Spectral abscissa of the linearised loop (the largest real part over its blocks: plant loop,
        predictor stages, observer error); ``None`` when a spectral computation did not converge.
    extensions : int
        How many times the horizon was doubled before the point was judged.
    theorem, label : str
        The theorem whose bound on m applies, and its label ((m), (m'), (mo), (mo')).
    stated_bound, corrected_bound : float
        ``m > value`` as printed and as corrected (:mod:`seqpred_verify.control.theorems`).
    seconds : float
        Wall-clock time of the point (not compared).
    """

    key: str
    spec: str
    d: float
    delta: float | None
    coef_name: str
    coef: float | None
    m: int
    spacing: float
    T: float
    h: float
    n_histories: int
    converged: bool
    verdict: str
    members_converged: int
    blown_up: int
    plant_rate: float | None
    stage_rate: float | None
    failure: str
    divergence: str
    abscissa: float | None
    extensions: int
    theorem: str
    label: str
    stated_bound: float
    corrected_bound: float
    seconds: float = field(default=0.0, compare=False)

    @property
    def point(self) -> SweepPoint:
        """The grid point."""
        return SweepPoint(self.d, self.delta, self.coef_name, self.coef, self.m)

    @property
    def status(self) -> str:
        """``"converged"``, ``"diverged"`` or ``"undecided"`` (the verdict in the sweep's words)."""
        return STATUS[self.verdict]

    def to_json(self) -> str:
        """One JSON object (strict JSON: non-finite rates are stored as null)."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> PointRecord:
        """Parse an object written by :meth:`to_json`."""
        return cls(**json.loads(text))


def _seed(spec: SweepSpec, point: SweepPoint) -> int:
    digest = hashlib.sha256(f"{spec.seed}|{point.column}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _min_rate(rates: list[np.ndarray]) -> float | None:
    values = np.concatenate([np.ravel(r) for r in rates]) if rates else np.array([])
    values = values[np.isfinite(values)]
    return float(values.min()) if values.size else None


def _diverging(sig: SignalEvidence) -> np.ndarray:
    """Members whose fitted envelope grows and that end at least at half their peak.

    A norm with a late transient peak can have a growing fitted envelope and still end far below its
    peak: that is not growth."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(sig.peak) & (np.nan_to_num(sig.fit.rate, nan=0.0) < 0) & (sig.final >= 0.5 * sig.peak)


@dataclass(frozen=True)
class _Linearisation:
    """The loop linearised at 0: its blocks' exact rates (``None``: not converged) and what they certify."""

    blocks: tuple[tuple[str, int, SpectralResult], ...]  # (what, copies in the cascade, spectral result)

    @property
    def abscissa(self) -> float | None:
        """The largest real part of a root over the blocks (``None`` unless every block converged)."""
        if not all(res.converged for _, _, res in self.blocks):
            return None
        return max(res.abscissa for _, _, res in self.blocks)

    @property
    def unstable(self) -> str:
        """The certified unstable root (a converged block with abscissa > :data:`UNSTABLE`), or ``""``."""
        for what, _, res in self.blocks:
            if res.converged and res.abscissa > UNSTABLE:
                root = max(res.rightmost, key=lambda z: z.imag) if res.rightmost.size else complex(res.abscissa)
                return (
                    f"the linearisation of the {what} has the root {root.real:.6g}{root.imag:+.6g}j (spectral abscissa)"
                )
        return ""

    def settling(self) -> float | None:
        """``max_j k_j / r_j`` over the blocks (module docstring); ``None`` unless every block decays."""
        if self.abscissa is None or self.abscissa >= 0:
            return None
        return max(copies / res.decay_rate for _, copies, res in self.blocks)


def _linearisation(design: Design) -> _Linearisation:
    """The blocks of the linearised closed loop: plant loop (s2), ``m`` predictor stages, the observer error."""
    stages = exact_stage_rates(design)
    blocks = [("plant loop (s2)", 1, exact_plant_rate(design)), ("predictor stages", design.m, stages.predictor)]
    if stages.observer is not None:
        blocks.append(("observer error", 1, stages.observer))
    return _Linearisation(tuple(blocks))


def _horizons(spec: SweepSpec, design: Design, lin: _Linearisation) -> tuple[float, float]:
    """The first and the longest horizon of a point (module docstring)."""
    unit = design.d + design.tau + design.system.max_delay
    longest = spec.max_T if spec.max_T is not None else 100.0 * unit
    if spec.T is not None:
        return spec.T, max(longest, spec.T)
    first = spec.horizon * unit
    settling = lin.settling()
    if settling is not None:
        first = max(first, _round_up(design.d + design.tau + spec.settle * settling))
    return min(first, longest), longest


def _round_up(value: float) -> float:
    """``value`` rounded up to two significant digits (a readable horizon)."""
    unit = 10.0 ** (math.floor(math.log10(value)) - 1)
    return float(f"{math.ceil(value / unit - 1e-9) * unit:.12g}")


@dataclass(frozen=True, eq=False)
class _Judgement:
    """One simulation of a point and what it shows (``failure``: why it is not converged)."""

    result: ClosedLoopResult
    evidence: GasEvidence
    verdict: str
    divergence: str
    failure: str


def _judge(spec: SweepSpec, design: Design, xs: Any, zs: Any, T: float, lin: _Linearisation) -> _Judgement:
    """Simulate to ``T`` and judge (module docstring)."""
    result = simulate(
        design,
        xs,
        concat_histories([zs] * design.blocks),
        T=T,
        h_max=spec.h_max,
        engine=spec.engine,
        blowup_threshold=BLOWUP,
    )
    ev = judge_gas(result, xs, zs, final_ratio=spec.final_ratio, allow_power=spec.allow_power)
    first = ev.failures[0].splitlines()[0] if ev.failures else ""
    state = np.abs(result.raw.y)
    with np.errstate(invalid="ignore"):
        peak = np.max(np.where(np.isfinite(state), state, 0.0), axis=(1, 2))
    start = np.max(np.where(np.isfinite(state[:, 0]), state[:, 0], 0.0), axis=1)
    blown = np.asarray(result.blown_up, dtype=bool)
    grew = blown & (peak >= GROWTH * np.maximum(start, np.finfo(float).tiny))
    if grew.any():
        b = int(np.flatnonzero(grew)[0])
        return _Judgement(
            result,
            ev,
            "violated",
            "blow-up",
            f"member {b} blew up at t = {result.raw.t_blowup[b]:.6g} after growing from {start[b]:.4g} to "
            f"{peak[b]:.4g} (max-norm of the state)",
        )
    unstable = lin.unstable
    if ev.passed:
        if not unstable:
            return _Judgement(result, ev, "holds", "", "")
        return _Judgement(
            result,
            ev,
            "inconclusive",
            "",
            f"every member decayed by T = {T:g}, yet {unstable}: a slow unstable mode, or f is not "
            "differentiable at 0 (the Jacobian is a central difference)",
        )
    if blown.any():
        b = int(np.flatnonzero(blown)[0])
        return _Judgement(
            result,
            ev,
            "inconclusive",
            "",
            f"member {b} turned non-finite at t = {result.raw.t_blowup[b]:.6g} from a state of max-norm "
            f"{peak[b]:.4g} (started at {start[b]:.4g}): a non-finite value of f or alpha, not evidence of growth",
        )
    growing = [sig.name for sig in ev.signals if _diverging(sig).any()]
    if growing and unstable:
        return _Judgement(result, ev, "violated", "unstable root", f"{first}; it grows, and {unstable}")
    why = "; it grows, but no unstable root of the linearisation confirms it" if growing else ""
    return _Judgement(result, ev, "inconclusive", "", f"undecided at T = {T:g}: {first}{why}")


def evaluate_point(spec: SweepSpec, point: SweepPoint) -> PointRecord:
    """Simulate and judge one grid point (runs in a worker; deterministic for given ``spec`` and ``point``)."""
    start = time.perf_counter()
    design = spec.build(point)
    system = design.system
    lin = _linearisation(design)
    rng = np.random.default_rng(_seed(spec, point))
    xs = random_histories(rng, spec.n_histories, system.n, design.window, spec.amplitude)
    zs = random_histories(rng, spec.n_histories, system.n, design.window, 0.5 * spec.amplitude)
    T, longest = _horizons(spec, design, lin)
    extensions = 0
    while True:
        judged = _judge(spec, design, xs, zs, T, lin)
        if judged.verdict != "inconclusive" or extensions >= spec.extensions or T >= longest:
            break
        T, extensions = min(2.0 * T, longest), extensions + 1
    ev = judged.evidence
    members = np.logical_and.reduce([s.passed for s in ev.signals])
    stated = next(b for b in design.bounds if b.kind == "stated")
    corrected = next(b for b in design.bounds if b.kind == "corrected")
    plant, stages = ev.signals[0], ev.signals[1:]
    return PointRecord(
        key=point.key,
        spec=spec.fingerprint(),
        d=point.d,
        delta=point.delta,
        coef_name=point.coef_name,
        coef=point.coef,
        m=point.m,
        spacing=float(design.spacing),
        T=float(T),
        h=float(judged.result.raw.h),
        n_histories=spec.n_histories,
        converged=judged.verdict == "holds",
        verdict=judged.verdict,
        members_converged=int(members.sum()),
        blown_up=int(np.sum(judged.result.blown_up)),
        plant_rate=_min_rate([plant.fit.rate]),
        stage_rate=_min_rate([s.fit.rate for s in stages]),
        failure=judged.failure,
        divergence=judged.divergence,
        abscissa=lin.abscissa,
        extensions=extensions,
        theorem=stated.theorem,
        label=stated.label,
        stated_bound=float(stated.value),
        corrected_bound=float(corrected.value),
        seconds=time.perf_counter() - start,
    )


def _header(spec: SweepSpec) -> dict[str, Any]:
    """The first line of a results file of ``spec``."""
    return {"format": sweep_file.FORMAT, "version": sweep_file.VERSION, "spec": spec.fingerprint(), **spec.settings()}


def _record(path: str, line: int, entries: dict[str, Any], fingerprint: str) -> PointRecord:
    """A record read from line ``line``, checked against its key and the sweep's fingerprint."""
    try:
        rec = PointRecord(**entries)
    except TypeError as exc:
        raise InputError(
            "results_path",
            path,
            f"line {line} is not a sweep record of this layout ({exc})",
            "remove or repair that line",
        ) from None
    if (
        rec.spec != fingerprint
        or rec.key != rec.point.key
        or rec.verdict not in STATUS
        or rec.converged != (rec.verdict == "holds")
    ):
        raise InputError(
            "results_path",
            path,
            f"line {line} contradicts itself or its header (key {rec.key!r}, fingerprint {rec.spec!r}, verdict "
            f"{rec.verdict!r}, converged {rec.converged!r})",
            "remove that line (its point is then computed again)",
        )
    return rec


def _read(path: str, spec: SweepSpec | None) -> tuple[sweep_file.Contents, dict[str, PointRecord]]:
    contents = sweep_file.read(path, None if spec is None else spec.fingerprint(), VOLATILE)
    fingerprint = contents.header.get("spec", "") if spec is None else spec.fingerprint()
    records = {
        key: _record(path, contents.lines[key], entries, fingerprint) for key, entries in contents.records.items()
    }
    return contents, records


def load_records(path: str | os.PathLike[str], spec: SweepSpec | None = None) -> dict[str, PointRecord]:
    """Read and check a results file: ``{key: record}`` (:mod:`seqpred_verify.verify.sweep_file`).

    Raises
    ------
    InputError
        The file is not a results file (of ``spec``'s sweep, when given), or a line is damaged, edited, or
        a second, different record of a point.
    """
    return _read(os.fspath(path), spec)[1]


def _check_picklable(spec: SweepSpec, executor: str) -> None:
    """The spec travels to other processes: refuse one that does not pickle before any work starts."""
    try:
        pickle.dumps(spec)
    except Exception as exc:  # noqa: BLE001  (pickling fails with PicklingError, AttributeError, TypeError, ...)
        raise InputError(
            "design",
            spec.design,
            f"must pickle to be sent to worker processes (executor={executor!r}; {type(exc).__name__}: {exc})",
            "define the design in a module and pass 'module:factory' (load_example), define a factory at the top "
            "level of an importable module (not a lambda or a local function), or pass executor='serial'",
        ) from None


def _serial(spec: SweepSpec, points: Sequence[SweepPoint]) -> _Records:

    for p in points:
        yield evaluate_point(spec, p)


def _one_numba_thread() -> None:
    """Process-pool initializer: the pool parallelises over points, so each worker's kernel uses one thread."""
    try:
        import numba
    except ImportError:
        return
    numba.set_num_threads(1)


def _process(spec: SweepSpec, points: Sequence[SweepPoint], workers: int) -> _Records:
    """Points on a local process pool of fresh (forkserver or spawn) processes, one numba thread each.

    Fresh processes, not forks of this one: a process that has run a parallel numba kernel under GNU
    OpenMP aborts when it forks.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_one_numba_thread)
    try:
        futures = [pool.submit(evaluate_point, spec, p) for p in points]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask(spec: SweepSpec, points: Sequence[SweepPoint], workers: int, address: object) -> _Records:
    try:
        import distributed
    except ImportError:
        raise InputError(
            "executor", "dask", "needs the optional dependency dask.distributed, which is not installed", _DASK_FIX
        ) from None
    if isinstance(address, distributed.Client):
        client, own = address, False
    elif address is None:
        client, own = (
            distributed.Client(
                distributed.LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=None)
            ),
            True,
        )
    else:
        client, own = distributed.Client(address), True
    futures = client.map(evaluate_point, [spec] * len(points), list(points), pure=False)
    try:
        for fut in distributed.as_completed(futures):
            yield fut.result()
    finally:
        client.cancel(futures)
        if own:
            cluster = client.cluster
            client.close()
            if cluster is not None:
                cluster.close()


@dataclass(frozen=True)
class MinimalM:
    """The empirical minimal m of one ``(d, delta, eps)`` beside the theorems' bounds.

    Attributes
    ----------
    d, delta, coef_name, coef
        The column (:class:`SweepPoint` without m).
    m, verdicts : tuple
        The grid's m (increasing) and each point's verdict.
    failures : tuple of str
        Each point's :attr:`PointRecord.failure` (why it diverged or is undecided; empty when converged).
    m_min : int or None
        Smallest grid m that converged (``None``: none did).
    monotone : bool
        Every grid m above ``m_min`` converged too (``True`` when none converged).
    theorem, label : str
    stated_bound, corrected_bound : float
        ``m > value`` at this ``(d, delta, eps)`` (independent of m).
    """

    d: float
    delta: float | None
    coef_name: str
    coef: float | None
    m: tuple[int, ...]
    verdicts: tuple[str, ...]
    failures: tuple[str, ...]
    m_min: int | None
    monotone: bool
    theorem: str
    label: str
    stated_bound: float
    corrected_bound: float

    @property
    def stated_m_min(self) -> int:
        """Smallest integer m meeting the stated bound."""
        return math.floor(self.stated_bound) + 1

    @property
    def corrected_m_min(self) -> int:
        """Smallest integer m meeting the corrected bound."""
        return math.floor(self.corrected_bound) + 1

    def bound_check(self, kind: Literal["stated", "corrected"]) -> Check:
        """Does every grid m above the ``kind`` bound converge? (Simulation evidence, ``certified=False``.)

        ``violated`` only when a point above the bound diverged for certain; undecided points leave it
        ``inconclusive``, as does a bound with no grid m above it.
        """
        value = self.stated_bound if kind == "stated" else self.corrected_bound
        above = [i for i, m in enumerate(self.m) if m > value]
        where = f"d = {self.d:g}, delta = {self.delta}, {self.coef_name} = {self.coef}"
        evidence = {
            "bound": value,
            "m": [self.m[i] for i in above],
            "verdicts": [self.verdicts[i] for i in above],
            "status": [STATUS[self.verdicts[i]] for i in above],
            "empirical_m_min": self.m_min,
        }
        cid, head = f"sweep.bound.{kind}", f"{self.label} {kind} bound m > {value:.4g} at {where}"
        if not above:
            return Check(cid, "inconclusive", f"{head}: no grid m above it was simulated", evidence=evidence)
        diverged = [i for i in above if self.verdicts[i] == "violated"]
        undecided = [i for i in above if self.verdicts[i] == "inconclusive"]
        if diverged:
            i = diverged[0]
            return Check(
                cid,
                "violated",
                f"{head}: m = {[self.m[j] for j in diverged]} above it diverged (m = {self.m[i]}: "
                f"{self.failures[i]}; simulation evidence)",
                evidence=evidence,
            )
        if undecided:
            i = undecided[0]
            return Check(
                cid,
                "inconclusive",
                f"{head}: m = {[self.m[j] for j in undecided]} above it undecided, neither converged nor "
                f"diverged (m = {self.m[i]}: {self.failures[i]})",
                evidence=evidence,
            )
        return Check(
            cid,
            "holds",
            f"{head}: every grid m above it converged ({len(above)} m; simulation evidence)",
            margin=float(len(above)),
            evidence=evidence,
        )


@dataclass(frozen=True, eq=False)
class SweepResult(DatasetIO):
    """The records of a sweep and what follows from them.

    :meth:`save` writes the spec and the records (one variable per record field on the dimension
    ``records``) to a NetCDF file that :meth:`load` reads back (a sweep over a design factory:
    ``load(path, design=factory)``, checked to be the factory the file names); :meth:`to_pandas` gives one
    row per record.

    Attributes
    ----------
    spec : SweepSpec
    path : str
        The results file.
    records : tuple of PointRecord
        One per grid point present in the file, in the order of :meth:`SweepSpec.points`.
    computed : int
        Points computed by this call (the rest were read from the file).
    notes : tuple of str
        What reading the results file found that changes no result (records repeated with equal contents).
    """

    spec: SweepSpec
    path: str
    records: tuple[PointRecord, ...]
    computed: int
    notes: tuple[str, ...] = ()

    _layout: ClassVar[Layout] = Layout(
        dims={},
        index=("records",),
        external=("spec.design",),  # an Example or a factory: described in the file, never imported from it
        given={"design": "spec.design"},
        rebuild={"spec.design": lambda d: d["source"] if d.get("source") in EXAMPLES else None},
    )

    @property
    def complete(self) -> bool:
        """Every grid point has a record."""
        return len(self.records) == len(self.spec.points())

    @property
    def exit_code(self) -> int:
        """The command line's code: 1 a bound check is violated; else 3 when anything is left open (a grid
        point missing or undecided, a column without a converged m, a bound check inconclusive); else 0."""
        checks = self.checks()
        if any(c.verdict == "violated" for c in checks):
            return 1
        settled = (
            self.complete
            and all(r.verdict != "inconclusive" for r in self.records)
            and all(c.m_min is not None for c in self.minimal_m())
            and all(c.verdict == "holds" for c in checks)
        )
        return 0 if settled else 3

    @property
    def ok(self) -> bool:
        """``exit_code == 0``: every point decided, every column with an empirical m_min, every bound upheld."""
        return self.exit_code == 0

    def minimal_m(self) -> tuple[MinimalM, ...]:
        """The empirical minimal m of every ``(d, delta, eps)`` column that has records."""
        columns: dict[str, list[PointRecord]] = {}
        for r in self.records:
            columns.setdefault(r.point.column, []).append(r)
        out = []
        for recs in columns.values():
            recs = sorted(recs, key=lambda r: r.m)
            ok = [r.converged for r in recs]
            first = ok.index(True) if any(ok) else None
            r0 = recs[0]
            out.append(
                MinimalM(
                    r0.d,
                    r0.delta,
                    r0.coef_name,
                    r0.coef,
                    tuple(r.m for r in recs),
                    tuple(r.verdict for r in recs),
                    tuple(r.failure for r in recs),
                    None if first is None else recs[first].m,
                    first is None or all(ok[first:]),
                    r0.theorem,
                    r0.label,
                    r0.stated_bound,
                    r0.corrected_bound,
                )
            )
        return tuple(out)

    def checks(self) -> tuple[Check, ...]:
        """:meth:`MinimalM.bound_check` of every column, stated then corrected."""
        return tuple(c.bound_check(kind) for c in self.minimal_m() for kind in ("stated", "corrected"))

    def table(self) -> str:
        """A markdown table: per column, the m that converged, diverged and are undecided, the empirical minimal m
        and the bounds (stated, corrected)."""
        coef = self.records[0].coef_name if self.records else "eps"
        rows = [
            f"| d | delta | {coef} | N | m grid | converged at | diverged at | undecided | empirical m_min | monotone "
            "| stated bound | corrected bound |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in self.minimal_m():
            at = {
                v: ", ".join(str(m) for m, w in zip(c.m, c.verdicts, strict=True) if w == v)
                for v in ("holds", "violated", "inconclusive")
            }
            rows.append(
                f"| {c.d:g} | {'own' if c.delta is None else f'{c.delta:g}'} | "
                f"{'-' if c.coef is None else f'{c.coef:g}'} | {self.spec.n_histories} | "
                f"{c.m[0]}..{c.m[-1]} ({len(c.m)}) | {at['holds'] or 'none'} | {at['violated'] or '-'} | "
                f"{at['inconclusive'] or '-'} | {c.m_min if c.m_min else 'none'} | "
                f"{'yes' if c.monotone else '**no**'} | {c.label} m > {c.stated_bound:.4g} "
                f"(m >= {c.stated_m_min}) | m > {c.corrected_bound:.4g} (m >= {c.corrected_m_min}) |"
            )
        return "\n".join(rows)


def run_sweep(
    spec: SweepSpec,
    results_path: str | os.PathLike[str],
    *,
    executor: Executor = "process",
    workers: int = 2,
    dask_address: object = None,
    progress: bool = True,
) -> SweepResult:
    """Run (or resume) a sweep, appending one record per finished point to ``results_path``.

    Parameters
    ----------
    spec : SweepSpec
    results_path : path
        Results file (:mod:`seqpred_verify.verify.sweep_file`); created when missing or empty. Points already
        in it are skipped (module docstring).
    executor : {"process", "serial", "dask"}
        A local :class:`concurrent.futures.ProcessPoolExecutor` (default), this process, or Dask
        distributed (optional: ``pip install seqpred-verify[dask]``).
    workers : int
        Processes of the pool, or workers of the Dask ``LocalCluster``.
    dask_address : str or distributed.Client, optional
        A scheduler address or an existing client; default a new ``LocalCluster``.
    progress : bool
        Show a progress bar with ETA on stderr when it is a terminal.

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        Bad arguments; a results file that is not one of this sweep, or holds a damaged, edited or
        conflicting line (:func:`load_records`); a factory that does not pickle for the process or Dask
        executor; Dask requested but not installed. An error raised while a point is evaluated (in a
        worker too) propagates as itself; the points finished before it stay in the file.
    """
    if not isinstance(spec, SweepSpec):
        raise InputError("spec", spec, "must be a SweepSpec", "build one with SweepSpec(design, m=...)")
    if executor not in ("process", "serial", "dask"):
        raise InputError("executor", executor, "must be 'process', 'serial' or 'dask'", "pick one")
    workers = positive_int("workers", workers)
    path = os.fspath(results_path)
    points = spec.points()
    contents, done = _read(path, spec)
    pending = [p for p in points if p.key not in done]
    if pending and executor != "serial":
        _check_picklable(spec, executor)
    label = f"sweep {spec.design.name if isinstance(spec.design, Example) else 'factory'}"
    bar = Progress(len(pending), label, enabled=None if progress else False)
    stream: _Records
    if executor == "serial":
        stream = _serial(spec, pending)
    elif executor == "process":
        stream = _process(spec, pending, workers)
    else:
        stream = _dask(spec, pending, workers, dask_address)
    computed = 0
    try:
        with sweep_file.appender(path, _header(spec), contents) as add:
            for rec in stream if pending else ():
                add(dataclasses.asdict(rec))
                done[rec.key] = rec
                computed += 1
                bar.step()
    finally:
        stream.close()
        bar.close()
    return SweepResult(spec, path, tuple(done[p.key] for p in points if p.key in done), computed, contents.notes)
