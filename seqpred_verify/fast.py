"""A numba-compiled fast path for structured closed loops (issues 2.7 and 3.7).

It integrates the same closed loops as :mod:`seqpred_verify.closedloop` -- state feedback (u)+(sq')
and output feedback (uo)+(sqo') -- with the same numerical method as
:func:`seqpred_verify.integrate.solve_dde`: classical RK4, every delay an integer multiple of the
step ``h`` so that each delayed stage value is a lookup on the half-step grid, a ring of
``2 K_max + 3`` half-step slots, midpoints by the tableau's dense-output weights, the input schedule
``u(t - D) = 0`` for reads that lie before ``t = 0`` from inside the step (Section II), and blow-up
detection per trajectory at the end of every step. Results agree with the numpy path to rounding
(about 1e-13 in max norm on the paper's examples).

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
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ._validate import positive
from .closedloop import ClosedLoopResult, _histories, _package, _save_stride
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .errors import InputError
from .history import as_history
from .integrate.grid import aligned_step, alignment
from .integrate.result import STATUS_MESSAGES, DDEResult
from .integrate.tableau import RK4

__all__ = ["COMPILED_PHI", "supports", "simulate_fast"]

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
    probe = _PROBE[:, :1].repeat(system.n, axis=1) * np.linspace(1.0, 2.0, system.n)
    if np.asarray(ctrl.K).shape != (system.p, system.n) or not np.allclose(
            ctrl(probe), probe @ np.asarray(ctrl.K).T, rtol=1e-14, atol=1e-14):
        return False, f"controller {ctrl.name!r} does not compute alpha(x) = K x with its K"
    if isinstance(design, OutputFeedbackDesign):
        if design.observer.L is None:
            return False, f"observer {design.observer.name!r} is not a Luenberger observer (Observer.L is None)"
        if s.H is None or system.h != s.h:
            return False, f"system {system.name!r} has no linear output y = H x in its LureStructure"
    return True, ""


@functools.cache
def _kernel() -> Callable[..., Any]:
    """Compile (or load from numba's cache) the closed-loop kernel."""
    try:
        import numba
    except ImportError:
        raise InputError("numba", None, "must be installed for the compiled fast path",
                         "pip install seqpred-verify[fast]") from None
    return numba.njit(cache=True)(_integrate)


def _rhs(node: int, step: int, yi: np.ndarray, ring: np.ndarray, out: np.ndarray, n: int, nb: int,
         A: np.ndarray, Bm: np.ndarray, E: np.ndarray, C: np.ndarray, phic: np.ndarray, Kc: np.ndarray,
         Hm: np.ndarray, Lg: np.ndarray, Kin: np.ndarray, Kd: np.ndarray, c0: int, Ks: int, gain: float,
         obs_blk: int, Ktau: int, u: np.ndarray, v: np.ndarray, innov: np.ndarray) -> None:
    """The closed-loop right-hand side at stage node ``node`` (0, 1, 2 for c = 0, 1/2, 1) of ``step``.

    Block ``b`` of the state (``n`` components) obeys, as in :mod:`seqpred_verify.closedloop`,
    ``X_b' = f(X_b, X_b(t - delta), u(t - D_b)) [+ L (H x(t - tau) - H X_b)]
    - gain (X_b(t - spacing) - X_{b-1}(t))``; the last two terms only for the observer block and for
    the coupled blocks ``b >= c0``. A read ``t - D`` at this stage is half-step slot
    ``2 step + node - 2 D/h`` of the ring.
    """
    L = ring.shape[0]
    k = Kd.shape[0]
    p, r, q = Bm.shape[1], E.shape[1], Hm.shape[0]
    zs = (nb - 1) * n  # the input schedule reads the last block (z_m, resp. zhat_m)
    for b in range(nb):
        base = b * n
        if Kin[b] == 0:
            for l in range(p):
                acc = 0.0
                for i in range(n):
                    acc += Kc[l, i] * yi[zs + i]
                u[l] = acc
        elif step >= Kin[b]:
            pos = (2 * step + node - 2 * Kin[b]) % L
            for l in range(p):
                acc = 0.0
                for i in range(n):
                    acc += Kc[l, i] * ring[pos, zs + i]
                u[l] = acc
        else:
            u[:] = 0.0
        for ri in range(r):
            acc = 0.0
            for i in range(n):
                acc += C[0, ri, i] * yi[base + i]
            for j in range(k):
                pos = (2 * step + node - 2 * Kd[j]) % L
                for i in range(n):
                    acc += C[j + 1, ri, i] * ring[pos, base + i]
            if phic[ri] == 0:
                v[ri] = math.sin(acc)
            elif phic[ri] == 1:
                v[ri] = math.tanh(acc)
            else:
                v[ri] = min(max(acc, -1.0), 1.0)
        if b == obs_blk:
            pos = (2 * step + node - 2 * Ktau) % L
            for qq in range(q):
                acc, acc2 = 0.0, 0.0
                for i in range(n):
                    acc += Hm[qq, i] * ring[pos, i]
                    acc2 += Hm[qq, i] * yi[base + i]
                innov[qq] = acc - acc2
        for i in range(n):
            acc = 0.0
            for l in range(n):
                acc += A[0, i, l] * yi[base + l]
            acc2 = 0.0
            for l in range(p):
                acc2 += Bm[i, l] * u[l]
            acc += acc2
            for j in range(k):
                pos = (2 * step + node - 2 * Kd[j]) % L
                acc2 = 0.0
                for l in range(n):
                    acc2 += A[j + 1, i, l] * ring[pos, base + l]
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
                pos = (2 * step + node - 2 * Ks) % L
                acc -= gain * (ring[pos, base + i] - yi[base - n + i])
            out[base + i] = acc


def _integrate(hist: np.ndarray, B: int, nsteps: int, save_every: int, h: float, L: int, n: int, nb: int,
               A: np.ndarray, Bm: np.ndarray, E: np.ndarray, C: np.ndarray, phic: np.ndarray, Kc: np.ndarray,
               Hm: np.ndarray, Lg: np.ndarray, Kin: np.ndarray, Kd: np.ndarray, c0: int, Ks: int, gain: float,
               obs_blk: int, Ktau: int, threshold: float, a: np.ndarray, bw: np.ndarray,
               mw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RK4 over ``nsteps`` steps for each of ``B`` trajectories (batch loop inside; compiled by numba).

    ``hist`` (1 or B, 2 K_max + 1, N) holds the history at the half-step times ``-K_max h .. 0``.
    ``a`` are the tableau's sub-diagonal coefficients (a21, a32, a43), ``bw`` its weights, ``mw`` its
    dense-output weights at the midpoint. Returns the saved states (B, S, N) (NaN after a blow-up),
    the blow-up flags and times.
    """
    N = nb * n
    back2 = hist.shape[1] - 1
    n_save = nsteps // save_every + 1
    y_out = np.empty((B, n_save, N))
    blown = np.zeros(B, dtype=np.bool_)
    t_blow = np.full(B, np.nan)
    ring = np.empty((L, N))
    y = np.empty(N)
    yi = np.empty(N)
    k1, k2, k3, k4 = np.empty(N), np.empty(N), np.empty(N), np.empty(N)
    u = np.empty(Bm.shape[1])
    v = np.empty(E.shape[1])
    innov = np.empty(Hm.shape[0])
    ha1, ha2, ha3 = h * a[0], h * a[1], h * a[2]
    for b in range(B):
        hb = b if hist.shape[0] > 1 else 0
        for s in range(back2 + 1):
            ring[(s - back2) % L, :] = hist[hb, s, :]
        y[:] = hist[hb, back2, :]
        for step in range(nsteps + 1):
            if step % save_every == 0:
                y_out[b, step // save_every, :] = y
            if step == nsteps:
                break
            _rhs(0, step, y, ring, k1, n, nb, A, Bm, E, C, phic, Kc, Hm, Lg, Kin, Kd, c0, Ks, gain, obs_blk, Ktau,
                 u, v, innov)
            for i in range(N):
                yi[i] = y[i] + ha1 * k1[i]
            _rhs(1, step, yi, ring, k2, n, nb, A, Bm, E, C, phic, Kc, Hm, Lg, Kin, Kd, c0, Ks, gain, obs_blk, Ktau,
                 u, v, innov)
            for i in range(N):
                yi[i] = y[i] + ha2 * k2[i]
            _rhs(1, step, yi, ring, k3, n, nb, A, Bm, E, C, phic, Kc, Hm, Lg, Kin, Kd, c0, Ks, gain, obs_blk, Ktau,
                 u, v, innov)
            for i in range(N):
                yi[i] = y[i] + ha3 * k3[i]
            _rhs(2, step, yi, ring, k4, n, nb, A, Bm, E, C, phic, Kc, Hm, Lg, Kin, Kd, c0, Ks, gain, obs_blk, Ktau,
                 u, v, innov)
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
    system, m = design.system, design.m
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
    hvals = hist(np.arange(-2 * back, 1) * (h / 2))
    if hvals.strides[0] == 0:  # one history for the whole batch: pass it once
        hvals = hvals[:1]
    if isinstance(design, OutputFeedbackDesign):
        Hm, Lg, gain = s.H, np.asarray(design.observer.L, dtype=float), design.gain
    else:
        Hm, Lg, gain = np.zeros((0, n)), np.zeros((n, 0)), design.gain
    f64 = functools.partial(np.ascontiguousarray, dtype=float)
    a = np.array([RK4.a[1][0], RK4.a[2][1], RK4.a[3][2]])
    y, blown, t_blow = kernel(
        f64(hvals), hist.batch, nsteps, save_every, float(h), L, n, plan["nb"], f64(s.A), f64(s.B), f64(s.E),
        f64(s.C), np.array([COMPILED_PHI[p.name][0] for p in s.phi], dtype=np.int64), f64(design.controller.K),
        f64(Hm), f64(Lg), Kin, np.ascontiguousarray(Kd, dtype=np.int64), plan["c0"], Ks, float(gain),
        plan["obs_blk"], Ktau, threshold, a, np.array(RK4.b), np.array(RK4.mid))
    status = 1 if blown.any() else 0
    message = f"{STATUS_MESSAGES[status]} Step h = {h:.6g}; every delay is a multiple of h (compiled path)."
    if status:
        message += (f" {int(blown.sum())} of {hist.batch} trajectories blew up (first at t = "
                    f"{np.nanmin(t_blow):.6g}).")
    res = DDEResult(t=np.arange(y.shape[1]) * (h * save_every), y=y, dy=None, status=status, message=message,
                    success=status == 0, blown_up=blown, t_blowup=t_blow, h=h, aligned=True, nfev=4 * nsteps,
                    nsteps=nsteps, history_slots=L)
    return _finish(design, plan, res, x_history)


def _finish(design: StateFeedbackDesign | OutputFeedbackDesign, plan: dict[str, Any], res: DDEResult,
            x_history: object) -> ClosedLoopResult:
    """Split the state into blocks and derive u (and y) as :mod:`seqpred_verify.closedloop` does."""
    system, controller, nb = design.system, design.controller, plan["nb"]
    B, S = res.y.shape[:2]
    Y = res.y.reshape(B, S, nb, system.n)
    x, z, zm = Y[:, :, 0], Y[:, :, 1:], Y[:, :, nb - 1]
    u = np.where(np.isfinite(zm).all(-1, keepdims=True), controller(np.nan_to_num(zm)), np.nan)
    y = None
    if plan["kind"] == "output":
        assert system.h is not None
        dt = res.t[1] - res.t[0] if S > 1 else res.h
        st = int(round(plan["tau"] / dt))
        past = np.broadcast_to(as_history("x_history", x_history, system.n)(res.t[:st] - plan["tau"]),
                               (B, st, system.n))
        y = system.h(np.concatenate([past, x[:, :S - st]], axis=1))
    return _package(plan["kind"], res, x, z, zm, u, y, plan["d"], plan["tau"], design.spacing, design.m, False)
