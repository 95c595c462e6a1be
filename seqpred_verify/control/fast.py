"""The compiled engine: the closed loops of :mod:`seqpred_verify.control.closedloop`, in one numba kernel.

It integrates the same closed loops -- state feedback (u)+(sq') and output feedback (uo)+(sqo') --
with the same method and the same schedule (:class:`~seqpred_verify.control.loop.LoopPlan`, read
plans of :class:`~seqpred_verify.integrate.ring.ReadPlan`, the RK4 tableau): classical RK4, every
delay an integer multiple of the step so that each delayed stage value is a lookup in a ring of
``2 K_max + 3`` half-step slots, the input schedule ``u(t - D) = 0`` for reads before ``t = 0`` from
inside the step (Section II), blow-up detection per trajectory at the end of every step, and, on
request, the stage-1 slopes (``save_derivative``). One stepper (:func:`seqpred_verify.integrate._lanes._chunk`)
takes one of two right-hand sides:

* ``engine="compiled"``: the user's own ``f``, ``alpha`` (and ``h``, ``F``), traced into scalar code
  (:mod:`seqpred_verify.integrate.trace`) and compiled into the kernel; the batch runs one trajectory
  after another on one thread (threads cost a third more compile time and gained nothing measurable on
  the shared 2-core machine: :func:`seqpred_verify.integrate._lanes._build`).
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
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..integrate.kernel_args import KernelPlan, LureModel, UserModel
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


def _probe_check(name: str, func: Callable[..., Any], traced: TracedFunction) -> None:
    """Raise :class:`TraceBlocked` unless the traced code reproduces ``func`` on seeded random inputs."""
    rng = np.random.default_rng(2024)
    args = [rng.standard_normal((5, *s)) for s in traced.inputs]
    ref = np.asarray(func(*args), dtype=float)
    run = traced.python()
    got = np.empty((5, traced.n_out))
    for i in range(5):
        run(*(a[i] for a in args), got[i])
    diff = np.abs(got - ref)
    if not np.all(diff <= PROBE_RTOL * np.maximum(1.0, np.abs(ref))):
        raise TraceBlocked(
            f"a result that the trace does not reproduce on random inputs (max difference {np.nanmax(diff):.3g}): "
            f"{name} depends on something besides its arguments (random numbers, global state, a branch)"
        )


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

    Raises :class:`TraceBlocked` with ``"<function>: <construct> at <file>:<line>"`` when one cannot be traced.
    """
    system = design.system
    n, k, p, q = system.n, system.k, system.p, system.q
    parts: list[tuple[str, str, Callable[..., Any], list[tuple[int, ...]], int]] = [
        ("f", "_user_f", system.f, [(n,), (k, n), (p,)], n),
        ("alpha", "_user_alpha", design.controller.alpha, [(n,)], p),
    ]
    if isinstance(design, OutputFeedbackDesign):
        assert system.h is not None
        parts += [
            ("h", "_user_h", system.h, [(n,)], q),
            ("F", "_user_F", design.observer.F, [(n,), (k, n), (p,), (q,)], n),
        ]
    sources = []
    for label, name, func, shapes, n_out in parts:
        try:
            traced = trace(func, name, shapes, n_out)
            _probe_check(label, func, traced)
        except TraceBlocked as exc:
            raise TraceBlocked(f"{label}: {exc.construct}", exc.where) from None
        sources.append(traced.source)
    if not isinstance(design, OutputFeedbackDesign):
        sources += ["def _user_h(a0, out):\n    pass\n", "def _user_F(a0, a1, a2, a3, out):\n    pass\n"]
    source = "\n".join(sources)
    key = hashlib.sha256((source + _kernel_digest()).encode()).hexdigest()[:16]
    return TracedModel(source, key)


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
    return bool(kern.signatures) or _lanes.cache_state(kern)[0]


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
    if not kern.signatures:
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
