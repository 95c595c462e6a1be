"""A numba-compiled fast path for structured closed loops (issues 2.7 and 3.7).

It integrates the same closed loops as :mod:`seqpred_verify.closedloop` -- state feedback (u)+(sq')
and output feedback (uo)+(sqo') -- with the same numerical method as
:func:`seqpred_verify.integrate.solve_dde`: classical RK4, every delay an integer multiple of the
step ``h`` so that each delayed stage value is a lookup on the half-step grid, a ring of
``2 K_max + 3`` half-step slots, midpoints by the tableau's dense-output weights, the input schedule
``u(t - D) = 0`` for reads that lie before ``t = 0`` from inside the step (Section II), and blow-up
detection per trajectory at the end of every step. Results agree with the numpy path to rounding:
in max norm over all saved states 5e-13 on S1 and 2e-12 on O1 of Section VI; S2 amplifies rounding
(one ulp in x(0) moves its solution by 9e-11 in the numpy path itself) and agrees to 6e-11.

What it covers (:func:`supports` says why a design is not covered):

* the plant is a :class:`~seqpred_verify.system.LureStructure` system built by
  :func:`~seqpred_verify.system.lure_system`,
  ``f = A_0 x + sum_j A_j x(t - delta_j) + B u + E phi(C_0 x + sum_j C_j x(t - delta_j))``, with every
  ``phi`` one of the elementwise nonlinearities in :data:`COMPILED_PHI` (sin, tanh, sat);
* the controller is linear, ``alpha(x) = K x`` (:func:`~seqpred_verify.design.linear_controller`);
* for output feedback, the observer is a Luenberger observer ``F = f + L (y - H xhat)``
  (:func:`~seqpred_verify.design.luenberger`) and the output is linear, ``y = H x(t - tau)``;
* the step aligns every delay (the automatic step always does).

Every closed loop is one compiled kernel with the batch loop inside (one trajectory at a time, so
the working set is one ring of ``(2 K_max + 3) N`` numbers). numba is imported on first use; the
kernel is compiled once and cached on disk (``cache=True``): the first call in a fresh environment
compiles for several seconds (``benchmarks/RESULTS.md`` gives the measured time), later processes
load the cached machine code.
"""

from __future__ import annotations

import functools
import importlib.util
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ._validate import positive
from .closedloop import ClosedLoopResult, _histories, _save_stride, finish
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .errors import InputError
from .history import ConcatHistory, History
from .integrate.grid import aligned_step, alignment
from .integrate.result import STATUS_MESSAGES, DDEResult
from .integrate.tableau import RK4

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
            return False, (f"nonlinearity {phi.name!r} has no compiled version (compiled: "
                           f"{', '.join(sorted(COMPILED_PHI))})")
        if not np.array_equal(np.asarray(phi.func(_PROBE), dtype=float), COMPILED_PHI[phi.name][1](_PROBE)):
            return False, f"nonlinearity {phi.name!r} does not compute the function of that name"
    ctrl = design.controller
    if ctrl.K is None:
        return False, f"controller {ctrl.name!r} is not linear (Controller.K is None)"
    probe = np.random.default_rng(12345).standard_normal((7, system.n))
    if np.asarray(ctrl.K).shape != (system.p, system.n) or not np.allclose(
            ctrl(probe), probe @ np.asarray(ctrl.K).T, rtol=1e-14, atol=1e-14):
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
    """Compile (or load from numba's cache) the closed-loop kernel."""
    try:
        import numba
    except ImportError:
        raise InputError("numba", None, "must be installed for the compiled fast path",
                         "pip install seqpred-verify[fast]") from None
    global _positions_compiled, _rhs_compiled
    _positions_compiled = numba.njit(cache=True)(_positions)
    _rhs_compiled = numba.njit(cache=True)(_rhs)
    return numba.njit(cache=True)(_integrate)


def _positions(node: int, step: int, L: int, Kin: np.ndarray, Kd: np.ndarray, Ks: int, Ktau: int,
               pos: np.ndarray) -> None:
    """Ring slots of the delayed reads at stage node ``node`` (0, 1, 2 for c = 0, 1/2, 1) of ``step``.

    A read ``t - D`` (``D = K h``) is half-step slot ``2 step + node - 2 K``. ``pos`` gets the input
    reads of the blocks (-1 where the read lies before t = 0 from inside the step: u = 0 there), then
    the state delays, the predictor spacing and the output delay.
    """
    nb, k = Kin.shape[0], Kd.shape[0]
    for b in range(nb):
        pos[b] = (2 * step + node - 2 * Kin[b]) % L if step >= Kin[b] else -1
    for j in range(k):
        pos[nb + j] = (2 * step + node - 2 * Kd[j]) % L
    pos[nb + k] = (2 * step + node - 2 * Ks) % L
    pos[nb + k + 1] = (2 * step + node - 2 * Ktau) % L


def _rhs(yi: np.ndarray, ring: np.ndarray, pos: np.ndarray, out: np.ndarray, n: int, Kin: np.ndarray,
         A: np.ndarray, Bm: np.ndarray, E: np.ndarray, C: np.ndarray, phic: np.ndarray, Kc: np.ndarray,
         Hm: np.ndarray, Lg: np.ndarray, c0: int, gain: float, obs_blk: int, u: np.ndarray, v: np.ndarray,
         innov: np.ndarray) -> None:
    """The closed-loop right-hand side at one stage, the delayed reads at the ring slots ``pos``.

    Block ``b`` of the state (``n`` components) obeys, as in :mod:`seqpred_verify.closedloop`,
    ``X_b' = f(X_b, X_b(t - delta), u(t - D_b)) [+ L (H x(t - tau) - H X_b)]
    - gain (X_b(t - spacing) - X_{b-1}(t))`` with ``u = K z_m`` (``K zhat_m``); the bracket only for the
    observer block ``zhat_0`` ((sqo')), the last term only for the coupled blocks ``b >= c0``. The sums
    are formed in the order of the numpy path (``LureStructure.f``) so that both agree to rounding.
    """
    nb, k = Kin.shape[0], A.shape[0] - 1
    p, r, q = Bm.shape[1], E.shape[1], Hm.shape[0]
    zs = (nb - 1) * n  # the input schedule reads the last block (z_m, resp. zhat_m)
    ps, pt = pos[nb + k], pos[nb + k + 1]
    for b in range(nb):
        base = b * n
        pu = pos[b]
        for c in range(p):
            acc = 0.0
            if Kin[b] == 0:
                for i in range(n):
                    acc += Kc[c, i] * yi[zs + i]
            elif pu >= 0:
                for i in range(n):
                    acc += Kc[c, i] * ring[pu, zs + i]
            u[c] = acc
        for ri in range(r):
            acc = 0.0
            for i in range(n):
                acc += C[0, ri, i] * yi[base + i]
            for j in range(k):
                for i in range(n):
                    acc += C[j + 1, ri, i] * ring[pos[nb + j], base + i]
            if phic[ri] == 0:
                v[ri] = math.sin(acc)
            elif phic[ri] == 1:
                v[ri] = math.tanh(acc)
            else:
                v[ri] = min(max(acc, -1.0), 1.0)
        if b == obs_blk:
            for qq in range(q):
                acc, acc2 = 0.0, 0.0
                for i in range(n):
                    acc += Hm[qq, i] * ring[pt, i]
                    acc2 += Hm[qq, i] * yi[base + i]
                innov[qq] = acc - acc2
        for i in range(n):
            acc = 0.0
            for c in range(n):
                acc += A[0, i, c] * yi[base + c]
            acc2 = 0.0
            for c in range(p):
                acc2 += Bm[i, c] * u[c]
            acc += acc2
            for j in range(k):
                acc2 = 0.0
                for c in range(n):
                    acc2 += A[j + 1, i, c] * ring[pos[nb + j], base + c]
                acc += acc2
            if r:
                acc2 = 0.0
                for ri in range(r):
                    acc2 += E[i, ri] * v[ri]
                acc += acc2
            if b == obs_blk:
                acc2 = 0.0
                for qq in range(q):
                    acc2 += Lg[i, qq] * innov[qq]
                acc += acc2
            if b >= c0:
                acc -= gain * (ring[ps, base + i] - yi[base - n + i])
            out[base + i] = acc


#: The helpers as _integrate calls them: the Python functions, replaced by compiled versions in _kernel().
_positions_compiled: Callable[..., None] = _positions
_rhs_compiled: Callable[..., None] = _rhs


def _integrate(shared: np.ndarray, varying: np.ndarray, col: np.ndarray, B: int, nsteps: int, save_every: int,
               h: float, L: int, n: int, A: np.ndarray, Bm: np.ndarray, E: np.ndarray, C: np.ndarray,
               phic: np.ndarray, Kc: np.ndarray, Hm: np.ndarray, Lg: np.ndarray, Kin: np.ndarray, Kd: np.ndarray,
               c0: int, Ks: int, gain: float, obs_blk: int, Ktau: int, threshold: float, a: np.ndarray,
               bw: np.ndarray, mw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RK4 over ``nsteps`` steps for each of ``B`` trajectories (batch loop inside; compiled by numba).

    One trajectory at a time: its working set is one ring of ``L N`` numbers. The history at the
    half-step times ``-K_max h .. 0`` is ``shared[0, :, col[c]]`` for state component ``c`` when
    ``col[c] >= 0`` (the same for every trajectory), else ``varying[b, :, -1 - col[c]]``. ``a`` are the
    tableau's sub-diagonal coefficients (a21, a32, a43), ``bw`` its weights, ``mw`` its dense-output
    weights at the midpoint. Returns the saved states (B, S, N) (NaN from the first save after a
    blow-up, whose trajectory then stops), the blow-up flags and times.
    """
    N = Kin.shape[0] * n
    back2 = shared.shape[1] - 1
    n_save = nsteps // save_every + 1
    y_out = np.empty((B, n_save, N))
    blown = np.zeros(B, dtype=np.bool_)
    t_blow = np.full(B, np.nan)
    ring = np.empty((L, N))
    y, yi = np.empty(N), np.empty(N)
    k1, k2, k3, k4 = np.empty(N), np.empty(N), np.empty(N), np.empty(N)
    u, v, innov = np.empty(Bm.shape[1]), np.empty(E.shape[1]), np.empty(Hm.shape[0])
    pos = np.empty(Kin.shape[0] + Kd.shape[0] + 2, dtype=np.int64)
    ha1, ha2, ha3 = h * a[0], h * a[1], h * a[2]
    for b in range(B):
        hb = b if varying.shape[0] > 1 else 0
        for s in range(back2 + 1):
            for c in range(N):
                ring[(s - back2) % L, c] = shared[0, s, col[c]] if col[c] >= 0 else varying[hb, s, -1 - col[c]]
        for c in range(N):
            y[c] = ring[0, c]
        for step in range(nsteps + 1):
            if step % save_every == 0:
                for c in range(N):
                    y_out[b, step // save_every, c] = y[c]
            if step == nsteps:
                break
            _positions_compiled(0, step, L, Kin, Kd, Ks, Ktau, pos)
            _rhs_compiled(y, ring, pos, k1, n, Kin, A, Bm, E, C, phic, Kc, Hm, Lg, c0, gain, obs_blk, u, v, innov)
            for i in range(N):
                yi[i] = y[i] + ha1 * k1[i]
            _positions_compiled(1, step, L, Kin, Kd, Ks, Ktau, pos)
            _rhs_compiled(yi, ring, pos, k2, n, Kin, A, Bm, E, C, phic, Kc, Hm, Lg, c0, gain, obs_blk, u, v, innov)
            for i in range(N):
                yi[i] = y[i] + ha2 * k2[i]
            _rhs_compiled(yi, ring, pos, k3, n, Kin, A, Bm, E, C, phic, Kc, Hm, Lg, c0, gain, obs_blk, u, v, innov)
            for i in range(N):
                yi[i] = y[i] + ha3 * k3[i]
            _positions_compiled(2, step, L, Kin, Kd, Ks, Ktau, pos)
            _rhs_compiled(yi, ring, pos, k4, n, Kin, A, Bm, E, C, phic, Kc, Hm, Lg, c0, gain, obs_blk, u, v, innov)
            pm, pe = (2 * step + 1) % L, (2 * step + 2) % L
            bad = False
            for i in range(N):
                ring[pm, i] = y[i] + h * (mw[0] * k1[i] + mw[1] * k2[i] + mw[2] * k3[i] + mw[3] * k4[i])
                y[i] = y[i] + h * (bw[0] * k1[i] + bw[1] * k2[i] + bw[2] * k3[i] + bw[3] * k4[i])
                ring[pe, i] = y[i]
                bad = bad or not abs(y[i]) <= threshold  # as ~(max|y| <= threshold): NaN counts as bad
            if bad:
                blown[b] = True
                t_blow[b] = (step + 1) * h
                y_out[b, (step + save_every) // save_every:, :] = np.nan
                break
    return y_out, blown, t_blow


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
    return (np.array(shared, dtype=float, order="C"), np.array(varying, dtype=float, order="C"),
            np.array(col, dtype=np.int64))


def _plan(design: StateFeedbackDesign | OutputFeedbackDesign) -> dict[str, Any]:
    """The kernel's description of the closed loop: block schedule and delays (not yet in steps)."""
    system, m = design.system, design.m
    if isinstance(design, StateFeedbackDesign):
        d, hp = design.d, design.spacing
        return dict(kind="state", nb=m + 1, pred_blocks=m, u_delays=[d - i * hp for i in range(m)] + [0.0],
                    c0=1, spacing=hp, obs_blk=-1, tau=0.0, spans=[hp, d], d=d,
                    delays=[d - i * hp for i in range(m)] + [hp] + list(system.delays))
    d, tau, H = design.d, design.tau, design.spacing
    sched = [d, d + tau] + [d + tau - i * H for i in range(1, m)]
    return dict(kind="output", nb=m + 2, pred_blocks=m + 1, u_delays=sched + [0.0], c0=2, spacing=H, obs_blk=1,
                tau=tau, spans=[H, d, tau], d=d, delays=sched + [H, tau] + list(system.delays))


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

    Same closed loops, arguments and result as :func:`seqpred_verify.closedloop.simulate` (without
    ``save_derivative``): (s1) under (u)+(sq') or (s1)-(y) under (uo)+(sqo').

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
        Must satisfy :func:`supports`.
    x_history, z_history : History or array_like
        Plant and predictor (observer) histories, as in :func:`~seqpred_verify.closedloop.simulate`.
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
        raise InputError("design", design, f"must be supported by the compiled path: {why}",
                         "use seqpred_verify.simulate (the numpy path), which takes any design")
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
            raise InputError("h", h, f"must divide every delay of the loop ({min(delays):g} is the smallest) "
                             "for the compiled path", "pass h=None (automatic step) or use seqpred_verify.simulate")
    system = design.system
    s, n = system.structure, system.n
    assert s is not None
    save_every = _save_stride(h, save_dt, plan["spans"])
    nsteps = int(math.ceil(T / (h * save_every) - 1e-9)) * save_every
    Kin = np.rint(np.asarray(plan["u_delays"]) / h).astype(np.int64)
    Kd = alignment(system.delays, h)[0] if system.k else np.zeros(0, dtype=np.int64)
    Ks = int(round(plan["spacing"] / h))
    Ktau = int(round(plan["tau"] / h))
    back = int(max(Kin.max(), Ks, Ktau, Kd.max(initial=0)))
    L = 2 * back + 3
    hist = _histories(system, x_history, z_history, plan["pred_blocks"])
    shared, varying, col = _history_values(hist, np.arange(-2 * back, 1) * (h / 2))
    if isinstance(design, OutputFeedbackDesign):
        Hm, Lg, gain = s.H, np.asarray(design.observer.L, dtype=float), design.gain
    else:
        Hm, Lg, gain = np.zeros((0, n)), np.zeros((n, 0)), design.gain
    f64 = functools.partial(np.array, dtype=float, order="C")  # a writable copy: one compiled signature
    a = np.array([RK4.a[1][0], RK4.a[2][1], RK4.a[3][2]])
    phic = np.array([COMPILED_PHI[p.name][0] for p in s.phi], dtype=np.int64)
    y, blown, t_blow = kernel(
        shared, varying, col, hist.batch, nsteps, save_every, float(h), L, n, f64(s.A), f64(s.B), f64(s.E), f64(s.C),
        phic, f64(design.controller.K), f64(Hm), f64(Lg), Kin, np.ascontiguousarray(Kd, dtype=np.int64), plan["c0"],
        Ks, float(gain), plan["obs_blk"], Ktau, threshold, a, np.array(RK4.b), np.array(RK4.mid))
    status = 1 if blown.any() else 0
    message = f"{STATUS_MESSAGES[status]} Step h = {h:.6g}; every delay is a multiple of h (compiled path)."
    if status:
        message += (f" {int(blown.sum())} of {hist.batch} trajectories blew up (first at t = "
                    f"{np.nanmin(t_blow):.6g}).")
    res = DDEResult(t=np.arange(y.shape[1]) * (h * save_every), y=y, dy=None, status=status, message=message,
                    success=status == 0, blown_up=blown, t_blowup=t_blow, h=h, aligned=True, nfev=4 * nsteps,
                    nsteps=nsteps, history_slots=L)
    return finish(plan["kind"], res, design.system, design.controller, x_history, plan["d"], plan["tau"],
                  design.spacing, design.m, False)


