"""Parameter sweeps: the empirical minimal number of predictors m against the theorems' bounds (issue 9).

A :class:`SweepSpec` names a design family -- a case (an :class:`~seqpred_verify.control.examples.Example`, a
built-in name or ``module:factory``, :func:`~seqpred_verify.control.examples.load_example`) or a factory
``(d, delta, eps, gain, m) -> design`` -- and grids over the input delay ``d``, the state
delay ``delta``, the gain margin ``eps`` (or the gain itself) and ``m``. :func:`run_sweep` simulates
every grid point once, for a seeded batch of ``N`` random initial histories (one
:func:`~seqpred_verify.control.simulate.simulate` call), and judges it with
:func:`~seqpred_verify.verify.gas.judge_gas`: a point *converges* when every member shows no blow-up
and a decaying fitted envelope (rate > 0) for the plant and every stage error of the proofs.

The empirical minimal m of each ``(d, delta, eps)`` is the smallest m of the grid at which the point
converges; it is set beside the theorems' bounds (:func:`~seqpred_verify.control.theorems.state_bounds` /
:func:`~seqpred_verify.control.theorems.output_bounds`, the printed bounds (m), (m'), (mo), (mo') and the
corrected ones). The bounds are sufficient conditions, so an empirical minimum far below them is
expected; a grid m above a bound that does not converge contradicts the bound (simulation evidence,
``certified=False``).

Resumability. Every finished point is appended to a JSON-lines file as one record (flushed and
fsynced), keyed by its rounded parameters (:attr:`SweepPoint.key`). On start the file is read, the
points already there are skipped, and a truncated last line (an interrupted write) is dropped. Each
record carries a fingerprint of the sweep's settings; a file written with other settings is refused.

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
from typing import Any, ClassVar, Literal, TextIO

import numpy as np

from .._dataset import DatasetIO, Layout
from .._progress import Progress
from .._validate import positive, positive_int
from ..control.design import (
    Observer,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    luenberger,
    output_feedback,
    state_feedback,
)
from ..control.examples import EXAMPLES, Example, load_example
from ..control.simulate import simulate
from ..errors import InputError
from ..model.history import concat_histories, random_histories
from ..model.system import RetardedSystem, lure_system
from ..verdict import Check
from .gas import SignalEvidence, judge_gas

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
]

Design = StateFeedbackDesign | OutputFeedbackDesign
DesignFactory = Callable[[float, float | None, float | None, float | None, int], Design]
"""``factory(d, delta, eps, gain, m)``: exactly one of ``eps`` / ``gain`` is the swept value (the other
``None``); ``delta`` is ``None`` when the grid keeps the system's own state delays."""
Executor = Literal["process", "serial", "dask"]
_Records = Generator["PointRecord", None, None]
_DIGITS = 12  # significant digits of the floats in a key
_DASK_FIX = "pip install seqpred-verify[dask] (or pip install 'dask[distributed]')"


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
        Horizon; default ``horizon * (d + tau + max state delay)``.
    horizon : float
        Multiple used for the default ``T``.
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
        if self.T is not None:
            set_(self, "T", positive("T", self.T))
        for name in ("horizon", "h_max", "amplitude", "final_ratio"):
            set_(self, name, positive(name, getattr(self, name)))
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

    def fingerprint(self) -> str:
        """A hash of every setting but the grids: records with another fingerprint belong to another sweep."""
        design = (
            (self.design.source or self.design.name)
            if isinstance(self.design, Example)
            else (
                f"{getattr(self.design, '__module__', '?')}.{getattr(self.design, '__qualname__', repr(self.design))}"
            )
        )
        settings = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("design", "m", "d", "delta", "eps", "gain")
        }
        text = json.dumps({"design": design, **settings}, sort_keys=True)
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
        Prediction step, horizon and integration step.
    n_histories : int
    converged : bool
        Every member passed :func:`~seqpred_verify.verify.gas.judge_gas` for the plant and every stage.
    verdict : {"holds", "violated", "inconclusive"}
        ``holds`` = converged (simulation evidence); ``violated`` = some member of some signal blew up,
        or its fitted envelope grows and it ends at least at half its peak; else ``inconclusive`` (e.g.
        a late transient peak: a longer horizon ``T`` may resolve it).
    members_converged, blown_up : int
        Members that passed for every signal; members that blew up.
    plant_rate, stage_rate : float or None
        Smallest fitted envelope rate of the plant, and of the stage errors, over the batch.
    failure : str
        The first failure (empty when converged).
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
    theorem: str
    label: str
    stated_bound: float
    corrected_bound: float
    seconds: float = field(default=0.0, compare=False)

    @property
    def point(self) -> SweepPoint:
        """The grid point."""
        return SweepPoint(self.d, self.delta, self.coef_name, self.coef, self.m)

    def to_json(self) -> str:
        """One JSON line (strict JSON: non-finite rates are stored as null)."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> PointRecord:
        """Parse a line written by :meth:`to_json`."""
        return cls(**json.loads(text))


def _seed(spec: SweepSpec, point: SweepPoint) -> int:
    digest = hashlib.sha256(f"{spec.seed}|{point.column}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _min_rate(rates: list[np.ndarray]) -> float | None:
    values = np.concatenate([np.ravel(r) for r in rates]) if rates else np.array([])
    values = values[np.isfinite(values)]
    return float(values.min()) if values.size else None


def _diverging(sig: SignalEvidence) -> np.ndarray:
    """Members that blew up, or whose fitted envelope grows and that end at least at half their peak.

    A norm with a late transient peak can have a growing fitted envelope and still end far below its
    peak: that is not evidence of divergence (the point is then inconclusive)."""
    with np.errstate(invalid="ignore"):
        return ~np.isfinite(sig.peak) | ((np.nan_to_num(sig.fit.rate, nan=0.0) < 0) & (sig.final >= 0.5 * sig.peak))


def evaluate_point(spec: SweepSpec, point: SweepPoint) -> PointRecord:
    """Simulate and judge one grid point (runs in a worker; deterministic for given ``spec`` and ``point``)."""
    start = time.perf_counter()
    design = spec.build(point)
    system = design.system
    T = spec.T if spec.T is not None else spec.horizon * (design.d + design.tau + system.max_delay)
    blocks, window = design.blocks, design.window
    rng = np.random.default_rng(_seed(spec, point))
    xs = random_histories(rng, spec.n_histories, system.n, window, spec.amplitude)
    zs = random_histories(rng, spec.n_histories, system.n, window, 0.5 * spec.amplitude)
    result = simulate(design, xs, concat_histories([zs] * blocks), T=T, h_max=spec.h_max, engine=spec.engine)
    ev = judge_gas(result, xs, zs, final_ratio=spec.final_ratio, allow_power=spec.allow_power)
    members = np.logical_and.reduce([s.passed for s in ev.signals])
    verdict = "holds" if ev.passed else ("violated" if any(_diverging(s).any() for s in ev.signals) else "inconclusive")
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
        h=float(result.raw.h),
        n_histories=spec.n_histories,
        converged=bool(ev.passed),
        verdict=verdict,
        members_converged=int(members.sum()),
        blown_up=int(np.sum(result.blown_up)),
        plant_rate=_min_rate([plant.fit.rate]),
        stage_rate=_min_rate([s.fit.rate for s in stages]),
        failure=ev.failures[0].splitlines()[0] if ev.failures else "",
        theorem=stated.theorem,
        label=stated.label,
        stated_bound=float(stated.value),
        corrected_bound=float(corrected.value),
        seconds=time.perf_counter() - start,
    )


def load_records(path: str | os.PathLike[str], spec: SweepSpec | None = None) -> dict[str, PointRecord]:
    """Read a results file: ``{key: record}``. A truncated last line (an interrupted write) is ignored.

    Raises
    ------
    InputError
        A line other than the last is not a record, or (with ``spec``) a record belongs to another
        sweep (another fingerprint).
    """
    records: dict[str, PointRecord] = {}
    if not os.path.exists(path):
        return records
    with open(path, encoding="utf-8") as fh:
        lines = fh.read().split("\n")
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = PointRecord.from_json(line)
        except (ValueError, TypeError) as exc:
            if i == len(lines) - 1:  # the last line has no newline: a write was interrupted
                break
            raise InputError(
                "results_path",
                os.fspath(path),
                f"line {i + 1} is not a sweep record ({exc})",
                "repair or remove the file",
            ) from None
        if spec is not None and rec.spec != spec.fingerprint():
            raise InputError(
                "results_path",
                os.fspath(path),
                f"holds records of another sweep (settings "
                f"fingerprint {rec.spec}, this spec's is {spec.fingerprint()})",
                "use a new results file, or the same settings (only the grids may change)",
            )
        records[rec.key] = rec
    return records


def _drop_partial_line(path: str | os.PathLike[str]) -> None:
    """Cut an unterminated last line, so that appended records start on a line of their own."""
    if not os.path.exists(path):
        return
    with open(path, "rb+") as fh:
        data = fh.read()
        if data and not data.endswith(b"\n"):
            fh.truncate(data.rfind(b"\n") + 1)


def _append(fh: TextIO, record: PointRecord) -> None:
    fh.write(record.to_json() + "\n")
    fh.flush()
    os.fsync(fh.fileno())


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
        """Does every grid m above the ``kind`` bound converge? (Simulation evidence, ``certified=False``.)"""
        value = self.stated_bound if kind == "stated" else self.corrected_bound
        above = [(m, v) for m, v in zip(self.m, self.verdicts, strict=True) if m > value]
        where = f"d = {self.d:g}, delta = {self.delta}, {self.coef_name} = {self.coef}"
        evidence = {
            "bound": value,
            "m": [m for m, _ in above],
            "verdicts": [v for _, v in above],
            "empirical_m_min": self.m_min,
        }
        cid = f"sweep.bound.{kind}"
        if not above:
            return Check(
                cid,
                "inconclusive",
                f"{self.label} {kind} bound m > {value:.4g} at {where}: no grid m above it was simulated",
                evidence=evidence,
            )
        bad = [m for m, v in above if v != "holds"]
        if not bad:
            return Check(
                cid,
                "holds",
                f"{self.label} {kind} bound m > {value:.4g} at {where}: every grid m above "
                f"it converged ({len(above)} m; simulation evidence)",
                margin=float(len(above)),
                evidence=evidence,
            )
        violated = [m for m, v in above if v == "violated"]
        return Check(
            cid,
            "violated" if violated else "inconclusive",
            f"{self.label} {kind} bound m > {value:.4g} at {where}: m = {bad} above it did not converge"
            f"{' (diverged)' if violated else ''}",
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
    """

    spec: SweepSpec
    path: str
    records: tuple[PointRecord, ...]
    computed: int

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
        """A markdown table: per column, the empirical minimal m and the bounds (stated, corrected)."""
        coef = self.records[0].coef_name if self.records else "eps"
        rows = [
            f"| d | delta | {coef} | N | m grid | converged at | empirical m_min | monotone | stated bound "
            "| corrected bound |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in self.minimal_m():
            conv = ", ".join(str(m) for m, v in zip(c.m, c.verdicts, strict=True) if v == "holds") or "none"
            rows.append(
                f"| {c.d:g} | {'own' if c.delta is None else f'{c.delta:g}'} | "
                f"{'-' if c.coef is None else f'{c.coef:g}'} | {self.spec.n_histories} | "
                f"{c.m[0]}..{c.m[-1]} ({len(c.m)}) | {conv} | {c.m_min if c.m_min else 'none'} | "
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
        JSON-lines file; created when missing. Points already in it are skipped (module docstring).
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
        Bad arguments, a results file of another sweep, or Dask requested but not installed. An error
        raised while a point is evaluated propagates; the points finished before it stay in the file.
    """
    if not isinstance(spec, SweepSpec):
        raise InputError("spec", spec, "must be a SweepSpec", "build one with SweepSpec(design, m=...)")
    if executor not in ("process", "serial", "dask"):
        raise InputError("executor", executor, "must be 'process', 'serial' or 'dask'", "pick one")
    workers = positive_int("workers", workers)
    if executor != "serial":
        try:  # the points go to other processes: a design that cannot be sent fails here, before any computing
            pickle.dumps(spec)
        except Exception as exc:
            raise InputError(
                "spec",
                spec.design,
                f"cannot be sent to worker processes ({type(exc).__name__}: {exc})",
                "define the design in a module and pass 'module:factory' (load_example), or use executor='serial'",
            ) from None
    path = os.fspath(results_path)
    points = spec.points()
    done = load_records(path, spec)
    pending = [p for p in points if p.key not in done]
    _drop_partial_line(path)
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
        with open(path, "a", encoding="utf-8") as fh:
            for rec in stream if pending else ():
                _append(fh, rec)
                done[rec.key] = rec
                computed += 1
                bar.step()
    finally:
        stream.close()
        bar.close()
    return SweepResult(spec, path, tuple(done[p.key] for p in points if p.key in done), computed)
