"""The compiled engine: the closed loops of :mod:`seqpred_verify.control.closedloop`, in one numba kernel.

It integrates the same closed loops -- state feedback (u)+(sq') and output feedback (uo)+(sqo') --
with the same method and the same schedule (:class:`~seqpred_verify.control.loop.LoopPlan`, read
plans of :class:`~seqpred_verify.integrate.ring.ReadPlan`, the RK4 tableau): classical RK4, every
delay an integer multiple of the step so that each delayed stage value is a lookup in a ring of
``2 K_max + 3`` half-step slots, the input schedule ``u(t - D) = 0`` for reads before ``t = 0`` from
inside the step (Section II), blow-up detection per trajectory at the end of every step, and, on
request, the stage-1 slopes (``save_derivative``). One stepper (:func:`seqpred_verify.integrate._lanes._chunk`)
takes one of two right-hand sides:

* ``engine="compiled"``: the user's own ``f``, ``alpha`` (and ``h``, ``F``), traced into a loop over
  columns (:mod:`seqpred_verify.integrate.trace`) and compiled into the kernel, where each function runs
  once per stage for every predictor block (and, in batches of 16 or more, 16 trajectories at a time on
  numba's threads: :func:`lanes_for`) in vector instructions.
* ``engine="lure"``, its specialisation for a :func:`~seqpred_verify.model.system.lure_system` plant
  with sin/tanh/sat channels, a linear controller and a Luenberger observer: the matrices are kernel
  arguments, so one compilation per width serves every Lur'e system, and batches of 16 or more run 16
  trajectories side by side in SIMD lanes (``benchmarks/RESULTS.md``, "Engines").

:func:`supports` says which applies, or exactly which construct of which function blocked the trace
(the numpy engine then runs). Kernels are compiled once per model and cached on disk by numba,
keyed by the traced source (and this package's kernel source); the first compilation prints one
line on stderr. Results agree with the numpy engine to rounding (tests/test_fast.py, tests/test_engines.py).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SeqpredError
from ..integrate.kernel_args import KernelPlan, LureModel, UserModel, work_rows
from ..integrate.result import DDEResult, Status
from ..integrate.ring import ReadPlan
from ..integrate.tableau import RK4
from ..integrate.trace import TraceBlocked, TracedFunction, trace
from ..model.history import ConcatHistory, History
from .closedloop import _lags
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .loop import LoopPlan
from .result import ClosedLoopResult, finish

__all__ = [
    "COMPILED_PHI",
    "supports",
    "classify",
    "lure_reason",
    "traced_model",
    "traced_kernel_cached",
    "lanes_for",
    "simulate_compiled",
    "TracedModel",
]

#: Nonlinearities with a compiled version, by name: name -> (kernel code, numpy reference).
COMPILED_PHI: dict[str, tuple[int, Callable[[np.ndarray], np.ndarray]]] = {
    "sin": (0, np.sin),
    "tanh": (1, np.tanh),
    "sat": (2, lambda v: np.clip(v, -1.0, 1.0)),
}

_PROBE = np.random.default_rng(12345).standard_normal((7, 5)) * 3.0
#: Relative agreement the traced code must reach against the user's function on random probes.
PROBE_RTOL = 1e-12


def lure_reason(design: object) -> str:
    """Empty when the Lur'e specialisation of the kernel integrates ``design``, else why it does not."""
    if not isinstance(design, StateFeedbackDesign | OutputFeedbackDesign):
        return f"{type(design).__name__} is not a StateFeedbackDesign or OutputFeedbackDesign"
    system = design.system
    s = system.structure
    if s is None:
        return f"system {system.name!r} has no LureStructure (build it with lure_system)"
    if system.f != s.f:
        return f"system {system.name!r} has a vector field f other than its LureStructure's"
    for phi in s.phi:
        if phi.name not in COMPILED_PHI:
            return f"nonlinearity {phi.name!r} has no compiled version (compiled: {', '.join(sorted(COMPILED_PHI))})"
        if not np.array_equal(np.asarray(phi.func(_PROBE), dtype=float), COMPILED_PHI[phi.name][1](_PROBE)):
            return f"nonlinearity {phi.name!r} does not compute the function of that name"
    ctrl = design.controller
    if ctrl.K is None:
        return f"controller {ctrl.name!r} is not linear (Controller.K is None)"
    probe = np.random.default_rng(12345).standard_normal((7, system.n))
    if np.asarray(ctrl.K).shape != (system.p, system.n) or not np.allclose(
        ctrl(probe), probe @ np.asarray(ctrl.K).T, rtol=1e-14, atol=1e-14
    ):
        return f"controller {ctrl.name!r} does not compute alpha(x) = K x with its K"
    if isinstance(design, OutputFeedbackDesign):
        if design.observer.L is None:
            return f"observer {design.observer.name!r} is not a Luenberger observer (Observer.L is None)"
        if s.H is None or system.h != s.h:
            return f"system {system.name!r} has no linear output y = H x in its LureStructure"
    return ""


def _history_values(hist: History, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate a (concatenated) history at ``s`` without repeating what is shared by the batch.

    Returns ``shared`` (1, S, N_s) with the values of the parts of batch 1, each distinct part once,
    ``varying`` (B or 1, S, N_v) with those of batch B, and ``col`` (N,): the column of state component
    ``c`` in ``shared`` (``col[c] >= 0``) or in ``varying`` (at ``-1 - col[c]``).
    """
    leaves: list[History] = []
    stack: list[History] = [hist]
    while stack:
        part = stack.pop()
        if isinstance(part, ConcatHistory):
            stack.extend(reversed(part.parts))
        else:
            leaves.append(part)
    S = s.size
    blocks: dict[bool, list[np.ndarray]] = {True: [], False: []}
    width = {True: 0, False: 0}
    first: dict[int, tuple[bool, int]] = {}
    col: list[int] = []
    for leaf in leaves:
        if id(leaf) not in first:
            is_shared = leaf.batch == 1
            first[id(leaf)] = (is_shared, width[is_shared])
            blocks[is_shared].append(leaf(s))
            width[is_shared] += leaf.n
        is_shared, start = first[id(leaf)]
        col.extend(range(start, start + leaf.n) if is_shared else range(-1 - start, -1 - start - leaf.n, -1))
    shared = np.concatenate(blocks[True], axis=-1) if blocks[True] else np.zeros((1, S, 0))
    varying = np.concatenate(blocks[False], axis=-1) if blocks[False] else np.zeros((1, S, 0))
    return (
        np.array(shared, dtype=float, order="C"),
        np.array(varying, dtype=float, order="C"),
        np.array(col, dtype=np.int64),
    )


@dataclass(frozen=True)
class TracedModel:
    """A design's functions traced into kernel source (:func:`traced_model`); ``key`` names its compiled kernel."""

    source: str
    key: str


def _probes(traced: TracedFunction) -> tuple[np.ndarray, ...]:
    """Seeded random arguments of ``traced`` (five points, the batch axis first)."""
    rng = np.random.default_rng(2024)
    return tuple(rng.standard_normal((5, *s)) for s in traced.inputs)


def _agrees(func: Callable[..., Any], args: tuple[np.ndarray, ...], expected: np.ndarray) -> float:
    """0 when ``func(*args)`` equals ``expected`` to :data:`PROBE_RTOL`, else the largest difference (NaN counts)."""
    try:
        diff = np.abs(np.asarray(func(*args), dtype=float).reshape(expected.shape) - expected)
    except Exception:  # noqa: BLE001 (whatever it raises, it no longer computes what was traced)
        return float("inf")
    return 0.0 if np.all(diff <= PROBE_RTOL * np.maximum(1.0, np.abs(expected))) else float(np.nanmax(diff))


def _probe_check(name: str, func: Callable[..., Any], traced: TracedFunction) -> np.ndarray:
    """The traced code's values at :func:`_probes`; raise :class:`TraceBlocked` unless ``func`` gives the same."""
    args = _probes(traced)
    got = traced.evaluate(*args)
    worst = _agrees(func, args, got)
    if worst:
        raise TraceBlocked(
            f"a result that the trace does not reproduce on random inputs (max difference {worst:.3g}): "
            f"{name} depends on something besides its arguments (random numbers, global state, a branch)"
        )
    return got


#: Traced models by the fingerprints of the functions and the shapes they were traced at (the last 64): each
#: entry holds the model and per function the probe arguments with the traced code's values there.
_Probe = tuple[tuple[np.ndarray, ...], np.ndarray]
_TRACED: dict[tuple[Any, ...], tuple[TracedModel, list[_Probe]]] = {}
_TRACED_MAX = 64


class _Unknown(SeqpredError):
    """A value whose state :func:`_fingerprint` cannot capture (internal: it never leaves :func:`traced_model`)."""


def _freeze(value: Any, depth: int) -> Any:
    """A hashable copy of what a traced function can read from ``value`` (numbers, strings, arrays, tuples and
    lists of them, plain functions by :func:`_fingerprint`, modules and builtins by identity)."""
    if value is None or isinstance(value, bool | int | float | complex | str | bytes | np.number | np.bool_):
        return (type(value), repr(value))  # repr: -0.0 and 0.0 differ
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, tuple | list):
        return (type(value), tuple(_freeze(v, depth) for v in value))
    if isinstance(value, types.ModuleType | types.BuiltinFunctionType | np.ufunc | type):
        return (type(value), id(value))
    if isinstance(value, types.FunctionType) and depth < 4:
        return _fingerprint(value, depth + 1)
    raise _Unknown


def _fingerprint(func: Any, depth: int = 0) -> tuple[Any, ...]:
    """What a plain function computes with besides its arguments: its code, defaults, closure cells and the
    globals its code names (recursively for the functions among them); :class:`_Unknown` for anything else."""
    if not isinstance(func, types.FunctionType):
        raise _Unknown
    code, names = func.__code__, func.__code__.co_names
    cells = tuple(_freeze(c.cell_contents, depth) for c in func.__closure__ or ())
    defaults = _freeze(func.__defaults__, depth), _freeze(sorted((func.__kwdefaults__ or {}).items()), depth)
    glob = tuple((name, _freeze(func.__globals__[name], depth)) for name in names if name in func.__globals__)
    return (code.co_code, code.co_consts, names, defaults, cells, glob)


def _kernel_source() -> str:
    from ..integrate import _lanes
    from ..integrate import trace as trace_module

    return inspect.getsource(_lanes) + inspect.getsource(trace_module)


@functools.cache
def _kernel_digest() -> str:
    """A digest of the kernel's own source (part of every model's cache key)."""
    return hashlib.sha256(_kernel_source().encode()).hexdigest()


def traced_model(design: StateFeedbackDesign | OutputFeedbackDesign) -> TracedModel:
    """Trace the design's ``f``, ``alpha`` (and ``h``, ``F``) into the kernel's ``_user_*`` functions.

    Plain functions are traced once per process (the last 64 sets): a later call with the same fingerprint (the
    code, defaults, closure cells and the globals the code names, recursively through the functions among them:
    a changed gain in a closure or a module constant is a new fingerprint) also re-checks each function against
    the traced code's values on the seeded probes; other callables (bound methods, callable objects, closures
    over objects) are traced on every call.

    Raises :class:`TraceBlocked` with ``"<function>: <construct> at <file>:<line>"`` when one cannot be traced.
    """
    system = design.system
    n, k, p, q = system.n, system.k, system.p, system.q
    rx, rxd, ru, ry, rz, ro, _ = work_rows(n, k, p, q)
    parts: list[tuple[str, str, Callable[..., Any], list[tuple[int, ...]], int, tuple[int, ...], int]] = [
        ("f", "_user_f", system.f, [(n,), (k, n), (p,)], n, (rx, rxd, ru), ro),
        ("alpha", "_user_alpha", design.controller.alpha, [(n,)], p, (rz,), ru),
    ]
    if isinstance(design, OutputFeedbackDesign):
        assert system.h is not None
        parts += [
            ("h", "_user_h", system.h, [(n,)], q, (rz,), ry),
            ("F", "_user_F", design.observer.F, [(n,), (k, n), (p,), (q,)], n, (rx, rxd, ru, ry), ro),
        ]
    funcs = tuple(part[2] for part in parts)
    try:
        cache_key: tuple[Any, ...] | None = (*map(_fingerprint, funcs), n, k, p, q)
    except _Unknown:  # a bound method, a callable object, a closure over an object: traced on every call
        cache_key = None
    hit = _TRACED.get(cache_key) if cache_key is not None else None
    if hit is not None:
        if not any(_agrees(func, args, values) for func, (args, values) in zip(funcs, hit[1], strict=True)):
            return hit[0]
    sources: list[str] = []
    checks: list[_Probe] = []
    for label, name, func, shapes, n_out, rows, out_row in parts:
        try:
            traced = trace(func, name, shapes, n_out, rows, out_row)
            checks.append((_probes(traced), _probe_check(label, func, traced)))
        except TraceBlocked as exc:
            raise TraceBlocked(f"{label}: {exc.construct}", exc.where) from None
        sources.append(traced.source)
    if not isinstance(design, OutputFeedbackDesign):
        sources += [f"def {name}(S, w0, w1):\n    return 0\n" for name in ("_user_h", "_user_F")]
    source = "\n".join(sources)
    key = hashlib.sha256((source + _kernel_digest()).encode()).hexdigest()[:16]
    model = TracedModel(source, key)
    if cache_key is not None:
        if len(_TRACED) >= _TRACED_MAX:
            del _TRACED[next(iter(_TRACED))]
        _TRACED[cache_key] = (model, checks)
    return model


def supports(design: object) -> tuple[str, str]:
    """Which compiled engine integrates ``design`` (``"lure"`` or ``"compiled"``), or ``""`` and why none does.

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign

    Returns
    -------
    engine : {"lure", "compiled", ""}
    reason : str
        Empty when an engine applies; otherwise the construct that blocked the trace, e.g.
        ``"f: a Python dict lookup or set keyed by a state value at mymod.py:12"``.
    """
    found, why, _ = classify(design)
    return found, why


def classify(design: object) -> tuple[str, str, TracedModel | None]:
    """:func:`supports` and, for ``"compiled"``, the traced model it made (so that one call traces once)."""
    if not isinstance(design, StateFeedbackDesign | OutputFeedbackDesign):
        return "", f"{type(design).__name__} is not a StateFeedbackDesign or OutputFeedbackDesign", None
    if not lure_reason(design):
        return "lure", "", None
    try:
        traced = traced_model(design)
    except TraceBlocked as exc:
        return "", str(exc), None
    return "compiled", "", traced


def numba_available() -> bool:
    """True when numba can be imported (a core dependency; a broken install makes this False)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


@functools.lru_cache(maxsize=64)
def _read_plans(plan: LoopPlan) -> tuple[ReadPlan, ...]:
    return tuple(ReadPlan.build(g, plan.h, plan.N) for g in _lags(plan))


def aligned(plan: LoopPlan) -> bool:
    """True when every delay of the loop is a multiple of its step (the compiled engines' grid)."""
    return all(bool(np.all(r.steps == np.rint(r.steps))) for r in _read_plans(plan))


def kernel_plan(plan: LoopPlan, p: int, q: int, threshold: float) -> KernelPlan:
    """The kernel's schedule, from the same read plans as the numpy engine's (:func:`.closedloop._lags`)."""
    reads = _read_plans(plan)
    steps = [np.rint(r.steps).astype(np.int64) for r in reads]
    Kin = np.concatenate([steps[0], np.zeros(1, dtype=np.int64)]) if plan.blocks > 1 else steps[0]
    i = 1 + bool(plan.m)
    Ktau = int(steps[i][0]) if plan.kind == "output" else 0
    Kd = steps[-1] if plan.state_delays else np.zeros(0, dtype=np.int64)
    back = max((r.back for r in reads), default=0)
    return KernelPlan(
        nsteps=plan.nsteps, save_every=plan.save_every, h=float(plan.h), L=2 * back + 3, n=plan.n, p=p, q=q,
        Kin=Kin, Kd=np.ascontiguousarray(Kd), c0=plan.coupled, Ks=int(steps[1][0]) if plan.m else 0,
        gain=float(plan.gain), obs_blk=plan.observer, Ktau=Ktau, threshold=float(threshold),
        a=np.array([RK4.a[1][0], RK4.a[2][1], RK4.a[3][2]]), bw=np.array(RK4.b), mw=np.array(RK4.mid),
    )  # fmt: skip


def _lure_model(design: StateFeedbackDesign | OutputFeedbackDesign) -> LureModel:
    s, n = design.system.structure, design.system.n
    assert s is not None
    if isinstance(design, OutputFeedbackDesign):
        Hm, Lg = s.H, np.asarray(design.observer.L, dtype=float)
    else:
        Hm, Lg = np.zeros((0, n)), np.zeros((n, 0))
    f64 = functools.partial(np.array, dtype=float, order="C")  # a writable copy: one compiled signature
    phic = np.array([COMPILED_PHI[p.name][0] for p in s.phi], dtype=np.int64)
    A, C = np.asarray(s.A, dtype=float), np.asarray(s.C, dtype=float)
    A2, C2 = A.reshape(-1, A.shape[-1]), C.reshape(-1, C.shape[-1])  # rows j n + i, j r + ri: see LureModel
    return LureModel(f64(A2), f64(s.B), f64(s.E), f64(C2), phic, f64(design.controller.K), f64(Hm), f64(Lg))


def lanes_for(batch: int) -> int:
    """The kernel width that runs ``batch`` trajectories: ``LANES`` from ``LANES`` trajectories on, else 1.

    A smaller batch would gain under 2x from the lanes and pay their kernel's own cold compile (the reports'
    batches of 13 run on the one-lane kernel, compiled once for all of them: benchmarks/RESULTS.md, "The main
    job"). The Lur'e and the traced kernels both follow it.
    """
    from ..integrate._lanes import LANES

    return LANES if batch >= LANES else 1


def traced_kernel_cached(
    design: StateFeedbackDesign | OutputFeedbackDesign, traced: TracedModel | None = None, batch: int = 1
) -> bool:
    """Whether the traced kernel of ``design`` for ``batch`` trajectories (:func:`lanes_for`) is ready without
    compiling: compiled in this process or held by numba's on-disk cache (False when the design does not trace).
    ``traced``: its traced model, if made already."""
    from ..integrate import _lanes

    if traced is None:
        try:
            traced = traced_model(design)
        except TraceBlocked:
            return False
    kern = _lanes.kernel(lanes_for(batch), traced.source, traced.key)
    return bool(kern.overloads) or _lanes.cache_state(kern)[0]


def _announce(kern: Any, label: str) -> None:
    from ..integrate._lanes import cache_state

    cached, where = cache_state(kern)
    if not cached:
        print(f"compiling the closed-loop kernel for {label} ... once, cached in {where}", file=sys.stderr, flush=True)


def simulate_compiled(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    plan: LoopPlan,
    hist: History,
    x_history: object,
    *,
    engine: str,
    save_derivative: bool,
    blowup_threshold: float,
    traced: TracedModel | None = None,
) -> ClosedLoopResult:
    """Integrate the closed loop laid out by ``plan`` with the compiled kernel (``engine`` "lure" or "compiled");
    ``traced``: the design's traced model for "compiled", if :func:`classify` made it already."""
    from ..integrate import _lanes

    system = design.system
    kp = kernel_plan(plan, system.p, system.q, blowup_threshold)
    model: LureModel | UserModel
    lanes = lanes_for(hist.batch)
    if engine == "lure":
        kern, model, label = _lanes.kernel(lanes), _lure_model(design), f"Lur'e systems ({lanes} lanes)"
    else:
        traced = traced or traced_model(design)
        kern, model = _lanes.kernel(lanes, traced.source, traced.key), UserModel(0)
        label = f"{system.name!r} ({lanes} lanes)"
    if not kern.overloads:
        _announce(kern, label)
    back2 = kp.L - 3
    shared, varying, col = _history_values(hist, np.arange(-back2, 1) * (plan.h / 2))
    args = (shared, varying, col, hist.batch, save_derivative, kp, model)
    y, dy, blown, t_blow = _lanes.run(kern, *args, lanes=lanes > 1)
    status = Status.BLOWUP if blown.any() else Status.SUCCESS
    message = f"{status.message} Step h = {plan.h:.6g}; every delay is a multiple of h ({engine} engine)."
    if blown.any():
        message += f" {int(blown.sum())} of {hist.batch} trajectories blew up (first at t = {np.nanmin(t_blow):.6g})."
    res = DDEResult(
        t=np.arange(y.shape[1]) * (plan.h * plan.save_every),
        y=y,
        dy=dy if save_derivative else None,
        status=status,
        message=message,
        success=status >= 0,
        blown_up=blown,
        t_blowup=t_blow,
        h=plan.h,
        aligned=True,
        nfev=4 * plan.nsteps + (1 if save_derivative else 0),
        nsteps=plan.nsteps,
        history_slots=kp.L,
    )
    y_delay = plan.plant_tau if plan.kind == "output" else None
    return finish(
        plan.kind, res, system, design.controller, x_history, plan.d, plan.tau, plan.spacing, plan.m,
        save_derivative, y_delay=y_delay, engine=engine,
    )  # fmt: skip
