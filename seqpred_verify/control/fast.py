"""A numba-compiled fast path for structured closed loops (issues 2.7 and 3.7).

It integrates the same closed loops as :mod:`seqpred_verify.control.closedloop` -- state feedback (u)+(sq')
and output feedback (uo)+(sqo') -- with the same numerical method as
:func:`seqpred_verify.integrate.solve_dde`: classical RK4, every delay an integer multiple of the
step ``h`` so that each delayed stage value is a lookup on the half-step grid, a ring of
``2 K_max + 3`` half-step slots, midpoints by the tableau's dense-output weights, the input schedule
``u(t - D) = 0`` for reads that lie before ``t = 0`` from inside the step (Section II), and blow-up
detection per trajectory at the end of every step. Results agree with the numpy path to rounding:
in max norm over all saved states 5e-13 on S1 and 2e-12 on O1 of Section VI; S2 amplifies rounding
(one ulp in x(0) moves its solution by 9e-11 in the numpy path itself) and agrees to 6e-11.

What it covers (:func:`supports` says why a design is not covered):

* the plant is a :class:`~seqpred_verify.model.system.LureStructure` system built by
  :func:`~seqpred_verify.model.system.lure_system`,
  ``f = A_0 x + sum_j A_j x(t - delta_j) + B u + E phi(C_0 x + sum_j C_j x(t - delta_j))``, with every
  ``phi`` one of the elementwise nonlinearities in :data:`COMPILED_PHI` (sin, tanh, sat);
* the controller is linear, ``alpha(x) = K x`` (:func:`~seqpred_verify.control.design.linear_controller`);
* for output feedback, the observer is a Luenberger observer ``F = f + L (y - H xhat)``
  (:func:`~seqpred_verify.control.design.luenberger`) and the output is linear, ``y = H x(t - tau)``;
* the step aligns every delay (the automatic step always does).

Every closed loop is one compiled kernel (:mod:`seqpred_verify.integrate._lanes`) with the batch loop
inside: a batch of 8 or more trajectories is integrated 16 at a time, one per SIMD lane, the chunks
shared out over numba's threads; smaller batches one trajectory at a time. The two widths agree to
a few ulp of sin (the lanes use a vectorisable polynomial sin, within 2 ulp of the exact one). numba
is imported on first use; the kernel is compiled once per width and cached on disk
(``cache=True``): the first call in a fresh environment compiles for several seconds
(``benchmarks/RESULTS.md`` gives the measured time), later processes load the cached machine code.
"""

from __future__ import annotations

import functools
import importlib.util
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .._validate import positive
from ..errors import InputError
from ..integrate.grid import aligned_step, alignment
from ..integrate.result import STATUS_MESSAGES, DDEResult
from ..integrate.tableau import RK4
from ..model.history import ConcatHistory, History
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .result import ClosedLoopResult, finish, initial_histories, save_stride

__all__ = ["numba_available", "COMPILED_PHI", "supports", "simulate_fast"]

#: Nonlinearities with a compiled version, by name: name -> (kernel code, numpy reference).
COMPILED_PHI: dict[str, tuple[int, Callable[[np.ndarray], np.ndarray]]] = {
    "sin": (0, np.sin),
    "tanh": (1, np.tanh),
    "sat": (2, lambda v: np.clip(v, -1.0, 1.0)),
}

_PROBE = np.random.default_rng(12345).standard_normal((7, 5)) * 3.0


def supports(design: object) -> tuple[bool, str]:
    """Whether :func:`simulate_fast` can integrate ``design``, and why not.

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign

    Returns
    -------
    ok : bool
    reason : str
        Empty when ``ok``; otherwise what is missing and how to get it.
    """
    if not isinstance(design, StateFeedbackDesign | OutputFeedbackDesign):
        return False, f"{type(design).__name__} is not a StateFeedbackDesign or OutputFeedbackDesign"
    system = design.system
    s = system.structure
    if s is None:
        return False, f"system {system.name!r} has no LureStructure (build it with lure_system)"
    if system.f != s.f:
        return False, f"system {system.name!r} has a vector field f other than its LureStructure's"
    for phi in s.phi:
        if phi.name not in COMPILED_PHI:
            return False, (
                f"nonlinearity {phi.name!r} has no compiled version (compiled: {', '.join(sorted(COMPILED_PHI))})"
            )
        if not np.array_equal(np.asarray(phi.func(_PROBE), dtype=float), COMPILED_PHI[phi.name][1](_PROBE)):
            return False, f"nonlinearity {phi.name!r} does not compute the function of that name"
    ctrl = design.controller
    if ctrl.K is None:
        return False, f"controller {ctrl.name!r} is not linear (Controller.K is None)"
    probe = np.random.default_rng(12345).standard_normal((7, system.n))
    if np.asarray(ctrl.K).shape != (system.p, system.n) or not np.allclose(
        ctrl(probe), probe @ np.asarray(ctrl.K).T, rtol=1e-14, atol=1e-14
    ):
        return False, f"controller {ctrl.name!r} does not compute alpha(x) = K x with its K"
    if isinstance(design, OutputFeedbackDesign):
        if design.observer.L is None:
            return False, f"observer {design.observer.name!r} is not a Luenberger observer (Observer.L is None)"
        if s.H is None or system.h != s.h:
            return False, f"system {system.name!r} has no linear output y = H x in its LureStructure"
    return True, ""


def numba_available() -> bool:
    """True when numba can be imported (the fast path's optional dependency, ``seqpred-verify[fast]``)."""
    return importlib.util.find_spec("numba") is not None


@functools.cache
def _kernel() -> Callable[..., Any]:
    """The compiled closed-loop kernel (:func:`seqpred_verify.integrate._lanes.compiled`); numba imported here."""
    try:
        import numba  # noqa: F401
    except ImportError:
        raise InputError(
            "numba", None, "must be installed for the compiled fast path", "pip install seqpred-verify[fast]"
        ) from None
    from ..integrate import _lanes

    return _lanes.compiled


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


def _plan(design: StateFeedbackDesign | OutputFeedbackDesign) -> dict[str, Any]:
    """The kernel's description of the closed loop: block schedule and delays (not yet in steps)."""
    system, m = design.system, design.m
    if isinstance(design, StateFeedbackDesign):
        d, hp = design.d, design.spacing
        return dict(
            kind="state",
            nb=m + 1,
            pred_blocks=m,
            u_delays=[d - i * hp for i in range(m)] + [0.0],
            c0=1,
            spacing=hp,
            obs_blk=-1,
            tau=0.0,
            spans=[hp, d],
            d=d,
            delays=[d - i * hp for i in range(m)] + [hp] + list(system.delays),
        )
    d, tau, H = design.d, design.tau, design.spacing
    sched = [d, d + tau] + [d + tau - i * H for i in range(1, m)]
    return dict(
        kind="output",
        nb=m + 2,
        pred_blocks=m + 1,
        u_delays=sched + [0.0],
        c0=2,
        spacing=H,
        obs_blk=1,
        tau=tau,
        spans=[H, d, tau],
        d=d,
        delays=sched + [H, tau] + list(system.delays),
    )


def simulate_fast(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    T: float,
    h_max: float = 0.01,
    h: float | None = None,
    save_dt: float = 0.05,
    blowup_threshold: float = 1e8,
) -> ClosedLoopResult:
    """Simulate a state- or output-feedback design with the compiled kernel.

    Same closed loops, arguments and result as :func:`seqpred_verify.control.simulate.simulate` (without
    ``save_derivative``): (s1) under (u)+(sq') or (s1)-(y) under (uo)+(sqo').

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
        Must satisfy :func:`supports`.
    x_history, z_history : History or array_like
        Plant and predictor (observer) histories, as in :func:`~seqpred_verify.control.simulate.simulate`.
    T : float
        Final time.
    h_max, h : float
        Step bound, or an explicit step; an explicit step must make every delay a multiple of it.
    save_dt : float
        Requested spacing of saved points (rounded as in the numpy path).
    blowup_threshold : float
        Max-norm beyond which a trajectory counts as blown up.

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    InputError
        For an unsupported design, a step that does not align the delays, or when numba is missing
        (fix: ``pip install seqpred-verify[fast]``).
    """
    ok, why = supports(design)
    if not ok:
        raise InputError(
            "design",
            design,
            f"must be supported by the compiled path: {why}",
            "use seqpred_verify.simulate (the numpy path), which takes any design",
        )
    kernel = _kernel()
    T, save_dt = positive("T", T), positive("save_dt", save_dt)
    threshold = positive("blowup_threshold", blowup_threshold)
    plan = _plan(design)
    delays = plan["delays"]
    if h is None:
        h = aligned_step(delays, positive("h_max", h_max))[0]
    else:
        h = positive("h", h)
        if not alignment(delays, h)[1].all() or min(delays) < h * (1 - 1e-12):
            raise InputError(
                "h",
                h,
                f"must divide every delay of the loop ({min(delays):g} is the smallest) for the compiled path",
                "pass h=None (automatic step) or use seqpred_verify.simulate",
            )
    system = design.system
    s, n = system.structure, system.n
    assert s is not None
    save_every = save_stride(h, save_dt, plan["spans"])
    nsteps = int(math.ceil(T / (h * save_every) - 1e-9)) * save_every
    Kin = np.rint(np.asarray(plan["u_delays"]) / h).astype(np.int64)
    Kd = alignment(system.delays, h)[0] if system.k else np.zeros(0, dtype=np.int64)
    Ks = int(round(plan["spacing"] / h))
    Ktau = int(round(plan["tau"] / h))
    back = int(max(Kin.max(), Ks, Ktau, Kd.max(initial=0)))
    L = 2 * back + 3
    hist = initial_histories(system, x_history, z_history, plan["pred_blocks"])
    shared, varying, col = _history_values(hist, np.arange(-2 * back, 1) * (h / 2))
    if isinstance(design, OutputFeedbackDesign):
        Hm, Lg, gain = s.H, np.asarray(design.observer.L, dtype=float), design.gain
    else:
        Hm, Lg, gain = np.zeros((0, n)), np.zeros((n, 0)), design.gain
    f64 = functools.partial(np.array, dtype=float, order="C")  # a writable copy: one compiled signature
    a = np.array([RK4.a[1][0], RK4.a[2][1], RK4.a[3][2]])
    phic = np.array([COMPILED_PHI[p.name][0] for p in s.phi], dtype=np.int64)
    y, blown, t_blow = kernel(
        shared,
        varying,
        col,
        hist.batch,
        nsteps,
        save_every,
        float(h),
        L,
        n,
        f64(s.A),
        f64(s.B),
        f64(s.E),
        f64(s.C),
        phic,
        f64(design.controller.K),
        f64(Hm),
        f64(Lg),
        Kin,
        np.ascontiguousarray(Kd, dtype=np.int64),
        plan["c0"],
        Ks,
        float(gain),
        plan["obs_blk"],
        Ktau,
        threshold,
        a,
        np.array(RK4.b),
        np.array(RK4.mid),
    )
    status = 1 if blown.any() else 0
    message = f"{STATUS_MESSAGES[status]} Step h = {h:.6g}; every delay is a multiple of h (compiled path)."
    if status:
        message += f" {int(blown.sum())} of {hist.batch} trajectories blew up (first at t = {np.nanmin(t_blow):.6g})."
    res = DDEResult(
        t=np.arange(y.shape[1]) * (h * save_every),
        y=y,
        dy=None,
        status=status,
        message=message,
        success=status == 0,
        blown_up=blown,
        t_blowup=t_blow,
        h=h,
        aligned=True,
        nfev=4 * nsteps,
        nsteps=nsteps,
        history_slots=L,
    )
    return finish(
        plan["kind"],
        res,
        design.system,
        design.controller,
        x_history,
        plan["d"],
        plan["tau"],
        design.spacing,
        design.m,
        False,
    )
