"""The compiled closed-loop kernel of :mod:`seqpred_verify.control.fast` (imported only when numba is installed).

Classical RK4 on the half-step grid of :func:`seqpred_verify.integrate.solve_dde`, for ``lanes``
trajectories at a time, one per SIMD lane: while it is computed, every per-trajectory number is a
tuple of ``lanes`` floats, and the arrays that hold the state carry the lane as their last,
contiguous axis. Tuples live in registers, so LLVM's SLP vectoriser turns each lane-wise operation
into vector instructions. numba switches that vectoriser off by default (after miscompilations
reported in 2023, numba PR 8852); :func:`compiled` switches it on while, and only while, the
kernel compiles (and, on AVX-512 machines, lets it use 512-bit registers). A miscompilation would
show as a difference from the numpy path, against which ``tests/test_fast.py`` checks every
structure the kernel covers, in both widths.

One source, two widths: :func:`_build` compiles this module's functions over lane-wise helpers
generated for ``LANES`` lanes (batches of ``LANES`` trajectories or more; the last chunk is
padded) or for one lane (smaller batches, one trajectory at a time). In the Lur'e kernel the widths
differ in one place: sin is a vectorisable polynomial (:func:`_sin1`) in lanes, libm's in one lane,
so a trajectory run alone and in a batch agree to a few ulp of sin, not bit for bit (tested: 1e-12).
The traced kernels (:func:`_rhs_user`) evaluate a user's functions once per stage for every block and
lane together, in one loop over columns that LLVM's loop vectoriser compiles to vector instructions,
with the polynomial sine in lanes (libm's where an argument lies outside its range) and libm's in one
lane (faster there: scalar-cubic, one trajectory, 9.8 against 12.8 ms CPU; interleaved runs).
"""

from __future__ import annotations

import contextlib
import math
import os
import types
from collections.abc import Callable, Iterator
from typing import Any

import llvmlite.binding as llvm  # numba's own dependency
import numba
import numpy as np

from .kernel_args import KernelPlan, LureModel, work_rows

__all__ = ["LANES", "kernel", "run", "cache_state", "traced_functions"]

#: Trajectories integrated side by side, one per SIMD lane, in batches.
LANES = 16

#: pi/2 = _PIO2[0] + _PIO2[1] + _PIO2[2] to 1e-37 (Cody and Waite's split): the first two have 33
#: significant bits, so ``q * _PIO2[0]`` and ``q * _PIO2[1]`` are exact for integers ``|q| < 2^20``
#: (tests/test_fast.py re-derives them with mpmath).
_PIO2 = (float.fromhex("0x1.921fb544p+0"), float.fromhex("0x1.0b4611a6p-34"), float.fromhex("0x1.3198a2e037073p-69"))
_TWO_OVER_PI = 0.6366197723675814
#: |x| up to which :func:`_sin1` is used (its reduction is exact far beyond: up to 2^20 pi / 2).
_SIN_REDUCED = 1e5
#: Taylor coefficients of ``(sin r - r) / r^3`` and ``(cos r - 1 + r^2 / 2) / r^4`` in powers of ``r^2``
#: for ``|r| <= pi / 4``: the truncation errors are below 1e-19, far under half an ulp.
_S3, _S5, _S7, _S9, _S11, _S13, _S15, _S17 = ((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 9))
_C4, _C6, _C8, _C10, _C12, _C14, _C16 = ((-1.0) ** k / math.factorial(2 * k) for k in range(2, 9))


@contextlib.contextmanager
def _slp() -> Iterator[None]:
    """numba's SLP vectoriser on (``numba.config.SLP_VECTORIZE``) for what compiles inside the block.

    On hosts with AVX-512 the vectoriser may also use 512-bit registers (LLVM's ``slp-max-reg-size``;
    it otherwise stops at the 256 bits that LLVM prefers on these CPUs): measured 1.3x on the
    pendulum loops. That LLVM option is process-wide but read only by the SLP vectoriser, which
    numba leaves off everywhere else.
    """
    if "+avx512f" in llvm.get_host_cpu_features().flatten():
        llvm.set_option("", "-slp-max-reg-size=512")
    saved = numba.config.SLP_VECTORIZE  # type: ignore[attr-defined]
    numba.config.SLP_VECTORIZE = 1  # type: ignore[attr-defined]
    try:
        yield
    finally:
        numba.config.SLP_VECTORIZE = saved  # type: ignore[attr-defined]


def _sin1(x: float) -> float:
    """sin(x) for ``|x| <= 1e5`` in arithmetic that vectorises (no library call).

    Reduction ``x = q pi/2 + r`` (``|r| <= pi/4``) with the three-part split of pi/2, then the Taylor
    series of sin or cos of ``r`` by the quadrant ``q mod 4``; within 2 ulp of the exact sine (tested
    against mpmath: max 1.84, mean 0.31; libm's ``sin`` is within 0.51).
    """
    q = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - q * _PIO2[0]) - q * _PIO2[1]) - q * _PIO2[2]
    r2 = r * r
    sn = r + r * r2 * (_S3 + r2 * (_S5 + r2 * (_S7 + r2 * (_S9 + r2 * (_S11 + r2 * (_S13 + r2 * (_S15 + r2 * _S17)))))))
    hz = 0.5 * r2
    one_hz = 1.0 - hz  # and its rounding error, added back below
    cs = one_hz + (
        ((1.0 - one_hz) - hz)
        + r2 * r2 * (_C4 + r2 * (_C6 + r2 * (_C8 + r2 * (_C10 + r2 * (_C12 + r2 * (_C14 + r2 * _C16))))))
    )
    k = int(q) & 3
    res = cs if k & 1 else sn
    return -res if k & 2 else res


#: The lane-wise helpers: name -> (parameters, value in lane ``{w}``). :func:`_lanewise` makes each a
#: function returning the tuple of its values in lanes 0, 1, ..., e.g. ``_axpy(acc, a, arr, slot, row)
#: = acc + a * arr[slot, row, :]``, ``_combine(y, h, c, k1, .., k4) = y + h (c0 k1 + .. + c3 k4)``
#: (the RK4 update and its dense-output midpoint), ``_coupling(acc, gain, ahead, prev) = acc - gain
#: (ahead - prev)`` (the predictor coupling of (sq'), (sqo')), ``_within(x) = all |x| <= 1e5``.
_LANEWISE: dict[str, tuple[str, str]] = {
    "_zero": ("", "0.0"),
    "_load": ("arr, slot, row", "arr[slot, row, {w}]"),
    "_axpy": ("acc, a, arr, slot, row", "acc[{w}] + a * arr[slot, row, {w}]"),
    "_add": ("x, y", "x[{w}] + y[{w}]"),
    "_coupling": ("acc, gain, ahead, prev", "acc[{w}] - gain * (ahead[{w}] - prev[{w}])"),
    "_combine": (
        "y, h, c, k1, k2, k3, k4",
        "y[{w}] + h * (c[0] * k1[{w}] + c[1] * k2[{w}] + c[2] * k3[{w}] + c[3] * k4[{w}])",
    ),
    "_sin_poly": ("x", "_sin1(x[{w}])"),
    "_sin_libm": ("x", "math.sin(x[{w}])"),
    "_tanh": ("x", "math.tanh(x[{w}])"),
    "_sat": ("x", "min(max(x[{w}], -1.0), 1.0)"),
}


def _lanewise(lanes: int, space: dict[str, Any]) -> tuple[Callable[..., Any], ...]:
    """The helpers of :data:`_LANEWISE`, then ``_store`` and ``_within``, for ``lanes`` lanes (Python
    functions whose globals are ``space``)."""
    lines = []
    for name, (params, value) in _LANEWISE.items():
        lines += [f"def {name}({params}):", f"    return ({', '.join(value.format(w=w) for w in range(lanes))},)"]
    lines += ["def _store(arr, slot, row, x):"] + [f"    arr[slot, row, {w}] = x[{w}]" for w in range(lanes)]
    lines += ["def _within(x):", "    return " + " and ".join(f"abs(x[{w}]) <= {_SIN_REDUCED!r}" for w in range(lanes))]
    made: dict[str, Any] = {}
    exec(compile("\n".join(lines), f"<seqpred_verify.integrate._lanes helpers, {lanes} lanes>", "exec"), space, made)
    return tuple(made[name] for name in (*_LANEWISE, "_store", "_within"))


#: The helpers for ``LANES`` lanes as plain Python (what :func:`_build` compiles is made the same way).
(_zero, _load, _axpy, _add, _coupling, _combine, _sin_poly, _sin_libm, _tanh, _sat, _store, _within) = _lanewise(
    LANES, globals()
)


def _sin_libm1(x: float) -> float:
    """libm's sine (the traced functions' ``_sin`` when :func:`_far` counted an argument outside :func:`_sin1`'s)."""
    return math.sin(x)


def _no_far(x: float) -> int:
    """0: libm's sine covers every argument."""
    return 0


def _phi(code: int, x: tuple[float, ...]) -> tuple[float, ...]:
    """The nonlinearity with kernel code ``code`` (``fast.COMPILED_PHI``: 0 sin, 1 tanh, 2 sat) lane-wise.

    sin is :func:`_sin1` in lanes (libm's when a lane has ``|x| > 1e5`` or is not finite) and libm's
    in one lane.
    """
    if code == 0:
        if LANES > 1 and _within(x):
            return _sin_poly(x)
        return _sin_libm(x)
    if code == 1:
        return _tanh(x)
    return _sat(x)


def _positions(now: int, step: int, kp: KernelPlan, pos: np.ndarray) -> None:
    """Ring slots of the delayed reads at a stage node of ``step`` whose own slot is ``now``.

    A read ``t - D`` (``D = K h``) at half-step slot ``now`` is slot ``now - 2 K`` (mod ``L``). ``pos``
    gets the input reads of the blocks (-1 where the read lies before t = 0 from inside the step:
    u = 0 there), then the state delays, the predictor spacing and the output delay.
    """
    Kin, Kd, L = kp.Kin, kp.Kd, kp.L
    nb, k = Kin.shape[0], Kd.shape[0]
    for b in range(nb):
        pos[b] = _back(now, Kin[b], L) if step >= Kin[b] else -1
    for j in range(k):
        pos[nb + j] = _back(now, Kd[j], L)
    pos[nb + k] = _back(now, kp.Ks, L)
    pos[nb + k + 1] = _back(now, kp.Ktau, L)


def _back(now: int, K: int, L: int) -> int:
    """The ring slot ``K`` steps (``2 K`` half steps) before slot ``now``, for ``0 <= 2 K < L`` (no division)."""
    s = now - 2 * K
    return s + L if s < 0 else s


def _ahead(now: int, half_steps: int, L: int) -> int:
    """The ring slot ``half_steps`` (0, 1 or 2) after slot ``now``."""
    s = now + half_steps
    return s - L if s >= L else s


def _rhs_lure(
    st: np.ndarray, slot: int, ring: np.ndarray, pos: np.ndarray, kp: KernelPlan, model: LureModel, scratch: Any
) -> None:
    """The closed-loop right-hand side at one stage for ``LANES`` trajectories, delayed reads at ring slots ``pos``.

    The stage value is ``st[1]`` and the slope goes to ``st[slot]`` (``st`` is (6, N, LANES): y, the
    stage value, k1 .. k4); ``ring`` is (L, N, LANES); ``scratch`` is ``(u, v, innov)`` (:func:`_scratch_lure`). Block
    ``b`` of the state (``n`` components) obeys, as in :mod:`seqpred_verify.control.closedloop`,
    ``X_b' = f(X_b, X_b(t - delta), u(t - D_b)) [+ L (H x(t - tau) - H X_b)]
    - gain (X_b(t - spacing) - X_{b-1}(t))`` with ``u = K z_m`` (``K zhat_m``); the bracket only for the
    observer block ``zhat_0`` ((sqo')), the last term only for the coupled blocks ``b >= c0``. Every
    sum is formed in the order of the numpy path (``LureStructure.f``) so that both agree to rounding;
    terms with a zero coefficient are skipped (they add exactly nothing to finite values; the
    pendulum's matrices are two-thirds zeros). The matrices are indexed in place (rows of the stacked
    ``A`` and ``C``, :class:`~.kernel_args.LureModel`): a row taken as an array view in the stage loop
    cost a reference count update per view and made the kernel 4.6x slower (S1, one lane).
    """
    A, Bm, E, C, phic, Kc, Hm, Lg = model
    u, v, innov = scratch
    Kin, n = kp.Kin, kp.n
    nb, k, r = Kin.shape[0], A.shape[0] // n - 1, E.shape[1]
    zs = (nb - 1) * n  # the input schedule reads the last block (z_m, resp. zhat_m)
    for b in range(nb):
        base = b * n
        for c in range(Kc.shape[0]):
            if Kin[b] == 0:
                _store(u, 0, c, _lure_row(_zero(), Kc, c, st, 1, zs))
            elif pos[b] >= 0:
                _store(u, 0, c, _lure_row(_zero(), Kc, c, ring, pos[b], zs))
            else:
                _store(u, 0, c, _zero())
        for ri in range(r):
            acc = _lure_row(_zero(), C, ri, st, 1, base)
            for j in range(k):
                acc = _lure_row(acc, C, (j + 1) * r + ri, ring, pos[nb + j], base)
            _store(v, 0, ri, _phi(phic[ri], acc))
        if b == kp.obs_blk:
            for qq in range(Hm.shape[0]):
                acc, acc2 = _zero(), _zero()
                for i in range(n):
                    if Hm[qq, i] != 0.0:
                        acc = _axpy(acc, Hm[qq, i], ring, pos[nb + k + 1], i)
                        acc2 = _axpy(acc2, -Hm[qq, i], st, 1, base + i)  # -(H X_b), summed exactly as H X_b
                _store(innov, 0, qq, _add(acc, acc2))
        for i in range(n):  # A_0 x + B u + sum_j A_j x_j + E phi [+ L innov] [- coupling]
            acc = _add(_lure_row(_zero(), A, i, st, 1, base), _lure_row(_zero(), Bm, i, u, 0, 0))
            for j in range(k):
                acc = _add(acc, _lure_row(_zero(), A, (j + 1) * n + i, ring, pos[nb + j], base))
            if r:
                acc = _add(acc, _lure_row(_zero(), E, i, v, 0, 0))
            if b == kp.obs_blk:
                acc = _add(acc, _lure_row(_zero(), Lg, i, innov, 0, 0))
            if b >= kp.c0:
                acc = _coupling(acc, kp.gain, _load(ring, pos[nb + k], base + i), _load(st, 1, base - n + i))
            _store(st, slot, base + i, acc)


def _lure_row(
    acc: tuple[float, ...], M: np.ndarray, row: int, arr: np.ndarray, slot: int, base: int
) -> tuple[float, ...]:
    """``acc + M[row] . arr[slot, base:base + M.shape[1]]`` lane-wise, skipping zero coefficients, numpy's order."""
    for c in range(M.shape[1]):
        if M[row, c] != 0.0:
            acc = _axpy(acc, M[row, c], arr, slot, base + c)
    return acc


def _scratch_lure(kp: KernelPlan, model: LureModel) -> Any:
    """Work arrays of :func:`_rhs_lure`: the inputs, the nonlinearities' values and the innovation, lane-wise."""
    return (
        np.empty((1, model.Bm.shape[1], LANES)),
        np.empty((1, model.E.shape[1], LANES)),
        np.empty((1, model.Hm.shape[0], LANES)),
    )


def _chunk(
    first: int,
    y_out: np.ndarray,
    dy_out: np.ndarray,
    blown: np.ndarray,
    t_blow: np.ndarray,
    shared: np.ndarray,
    varying: np.ndarray,
    col: np.ndarray,
    kp: KernelPlan,
    model: Any,
    work: Any,
) -> None:
    """RK4 over ``kp.nsteps`` steps for trajectories ``first .. first + LANES - 1`` (those below ``B``).

    Lanes beyond the batch (the last chunk's padding) integrate a copy of trajectory ``B - 1`` and
    are discarded. The history at the half-step times ``-K_max h .. 0`` is ``shared[0, :, col[c]]``
    for state component ``c`` when ``col[c] >= 0`` (the same for every trajectory), else
    ``varying[b, :, -1 - col[c]]``. The right-hand side is ``_rhs`` (the model's: :func:`_rhs_lure` or
    the generated one of a user's functions). ``dy_out`` (empty when not asked for) gets the stage-1
    slopes at the saved steps. A lane that blows up gets NaN from its first save after the blow-up, and
    is zeroed and carried on, ignored. ``work`` holds the chunk's arrays (:func:`_work`).

    Compiled without numba's reference counting (``_nrt=False``): every array variable that the stepper's
    inlined parts bind costs an atomic reference count update at each stage otherwise, which made the
    one-lane S1 loop 1.5x slower than the same loop without them (17.6 against 11.5 ms, interleaved runs).
    So nothing in here allocates: the arrays come from :func:`_integrate`.
    """
    ring, st, pos, live, scratch = work
    B = y_out.shape[0]
    nsteps, save_every = kp.nsteps, kp.save_every
    save_dy = dy_out.shape[0] > 0
    for w in range(LANES):
        live[w] = first + w < B
    _fill_ring(ring, st, first, B, shared, varying, col)
    cur = 0  # the ring slot of t = step h: 2 step mod L
    for step in range(nsteps + 1):
        saving = step % save_every == 0
        if saving:
            _save(y_out, step // save_every, st, 0, first, live)
        if step == nsteps:
            if save_dy:  # the slope at the last saved point: one more stage
                _positions(cur, step, kp, pos)
                _rhs(st, 2, ring, pos, kp, model, scratch)  # type: ignore[name-defined]  # noqa: F821
                _save(dy_out, step // save_every, st, 2, first, live)
            break
        _stages(st, ring, pos, cur, step, kp, model, scratch)
        if save_dy and saving:
            _save(dy_out, step // save_every, st, 2, first, live)
        cur = _advance(st, ring, cur, kp)
        _blowups(st, ring, live, step, first, y_out, dy_out, blown, t_blow, kp)
        if not live.any():
            break


def _work(kp: KernelPlan, model: Any) -> Any:
    """A chunk's arrays: the ring (L, N, LANES), the stage arrays (6, N, LANES: y, the stage value, k1 .. k4),
    the read slots, the live lanes and the right-hand side's scratch (``_scratch``, the model's)."""
    N = kp.Kin.shape[0] * kp.n
    ring, st = np.empty((kp.L, N, LANES)), np.empty((6, N, LANES))
    pos = np.empty(kp.Kin.shape[0] + kp.Kd.shape[0] + 2, dtype=np.int64)
    scratch = _scratch(kp, model)  # type: ignore[name-defined]  # noqa: F821 (the model's, set by _build)
    return ring, st, pos, np.zeros(LANES, dtype=np.bool_), scratch


def _fill_ring(
    ring: np.ndarray, st: np.ndarray, first: int, B: int, shared: np.ndarray, varying: np.ndarray, col: np.ndarray
) -> None:
    """The history at the half-step times ``-K_max h .. 0`` into the ring, and ``y(0)`` into ``st[0]``, ``st[1]``."""
    L, N = ring.shape[0], ring.shape[1]
    back2 = shared.shape[1] - 1
    for w in range(LANES):
        hb = min(first + w, B - 1) if varying.shape[0] > 1 else 0
        for s in range(back2 + 1):
            for c in range(N):
                ring[(s - back2) % L, c, w] = shared[0, s, col[c]] if col[c] >= 0 else varying[hb, s, -1 - col[c]]
    for c in range(N):
        for w in range(LANES):
            st[0, c, w] = st[1, c, w] = ring[0, c, w]


def _save(out: np.ndarray, row: int, st: np.ndarray, slot: int, first: int, live: np.ndarray) -> None:
    """``st[slot]`` of the live lanes into ``out[first + w, row]``."""
    for w in range(LANES):
        if live[w]:
            for c in range(st.shape[1]):
                out[first + w, row, c] = st[slot, c, w]


def _stages(
    st: np.ndarray, ring: np.ndarray, pos: np.ndarray, cur: int, step: int, kp: KernelPlan, model: Any, scratch: Any
) -> None:
    """The four RK4 stages of ``step`` (nodes c = 0, 1/2, 1/2, 1: ring slots ``cur``, ``cur + 1``, ``cur + 2``)."""
    h = kp.h
    for stage in range(4):
        if stage != 2:
            _positions(_ahead(cur, (stage + 1) // 2, kp.L), step, kp, pos)
        _rhs(st, 2 + stage, ring, pos, kp, model, scratch)  # type: ignore[name-defined]  # noqa: F821
        if stage < 3:
            hs = h * kp.a[stage]
            for i in range(st.shape[1]):
                _store(st, 1, i, _axpy(_load(st, 0, i), hs, st, 2 + stage, i))


def _advance(st: np.ndarray, ring: np.ndarray, cur: int, kp: KernelPlan) -> int:
    """The step's end (weights ``bw``) into ``st[0]``, ``st[1]`` and the ring, its midpoint (``mw``) into the ring;
    returns the ring slot of the new step start."""
    L, h = kp.L, kp.h
    pm, pe = _ahead(cur, 1, L), _ahead(cur, 2, L)
    for i in range(st.shape[1]):
        y0, s1, s2, s3, s4 = _load(st, 0, i), _load(st, 2, i), _load(st, 3, i), _load(st, 4, i), _load(st, 5, i)
        _store(ring, pm, i, _combine(y0, h, kp.mw, s1, s2, s3, s4))
        y1 = _combine(y0, h, kp.bw, s1, s2, s3, s4)
        _store(st, 0, i, y1)
        _store(st, 1, i, y1)
        _store(ring, pe, i, y1)
    return pe


def _blowups(
    st: np.ndarray,
    ring: np.ndarray,
    live: np.ndarray,
    step: int,
    first: int,
    y_out: np.ndarray,
    dy_out: np.ndarray,
    blown: np.ndarray,
    t_blow: np.ndarray,
    kp: KernelPlan,
) -> None:
    """Lanes whose new state is non-finite or beyond the threshold: flagged, NaN from their next save, zeroed."""
    every = kp.save_every
    for w in range(LANES):
        if live[w]:
            bad = False
            for i in range(st.shape[1]):
                bad = bad or not abs(st[0, i, w]) <= kp.threshold  # as ~(max|y| <= threshold): NaN counts as bad
            if bad:
                live[w], blown[first + w], t_blow[first + w] = False, True, (step + 1) * kp.h
                y_out[first + w, (step + every) // every :, :] = np.nan
                if dy_out.shape[0] > 0:
                    dy_out[first + w, (step + every) // every :, :] = np.nan
                ring[:, :, w] = 0.0
                st[:, :, w] = 0.0


def _integrate(
    shared: np.ndarray, varying: np.ndarray, col: np.ndarray, B: int, save_dy: bool, kp: KernelPlan, model: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RK4 over ``kp.nsteps`` steps for ``B`` trajectories, ``LANES`` at a time (:func:`_chunk`).

    The chunks are shared out over numba's threads (``numba.prange``; ``NUMBA_NUM_THREADS``, by
    default one per core; the one-lane kernels run them in order). Lanes and chunks do not
    interact, so the results do not depend on the number of threads. Returns the saved states
    (B, S, N) (NaN from the first save after a blow-up), the saved slopes (B, S, N) when ``save_dy``
    (else an empty array), the blow-up flags and times.
    """
    S, N = kp.nsteps // kp.save_every + 1, kp.Kin.shape[0] * kp.n
    y_out = np.empty((B, S, N))
    dy_out = np.empty((B, S, N)) if save_dy else np.empty((0, S, N))
    blown = np.zeros(B, dtype=np.bool_)
    t_blow = np.full(B, np.nan)
    for chunk in numba.prange((B + LANES - 1) // LANES):
        first = np.int64(chunk) * LANES
        work = _work(kp, model)
        _chunk(first, y_out, dy_out, blown, t_blow, shared, varying, col, kp, model, work)  # type: ignore[arg-type]
    return y_out, dy_out, blown, t_blow


def _scratch_user(kp: KernelPlan, model: Any) -> Any:
    """The work matrix of :func:`_rhs_user`: the rows of :func:`~.kernel_args.work_rows`, one column per block and
    lane (``b * LANES + w``)."""
    return np.empty((work_rows(kp.n, kp.Kd.shape[0], kp.p, kp.q)[-1], kp.Kin.shape[0] * LANES))


def _far(x: float) -> int:
    """1 when :func:`_sin1` does not cover ``x`` (``|x| > 1e5`` or not finite), else 0."""
    return 0 if abs(x) <= _SIN_REDUCED else 1


def _rhs_user(
    st: np.ndarray, slot: int, ring: np.ndarray, pos: np.ndarray, kp: KernelPlan, model: Any, S: np.ndarray
) -> None:
    """The closed loop of a user's compiled ``f``, ``alpha`` (and ``h``, ``F``) at one stage: one call of each
    function for every block and lane together.

    As in :mod:`seqpred_verify.control.closedloop`: block ``b`` gets ``u = alpha(z(t - D_b))`` of the
    last block (0 for a read before t = 0), ``f`` for the plant and every state-feedback predictor, ``F``
    with ``y = h(x(t - tau))`` for the observer and ``y = h(X_b)`` for the output-feedback predictors,
    then the coupling ``- gain (X_b(t - spacing) - X_{b-1}(t))`` from block ``c0`` on. The blocks' values
    are gathered into the work matrix ``S`` (:func:`_scratch_user`), so that each traced function
    (:mod:`.trace`: ``_user_f``, ``_user_alpha``, ``_user_h``, ``_user_F``, set by :func:`_build`) runs
    one vectorised loop over all of them. Their sine is :func:`_sin1` in lanes, where a call that meets an
    argument outside its range (its return value) is run again with libm's (``_user_f_libm``, ...), and
    libm's in one lane. The column
    bounds are unsigned: numba then indexes without a wraparound test, and LLVM's loads stay contiguous.
    """
    Kin, n = kp.Kin, kp.n
    nb, k = Kin.shape[0], kp.Kd.shape[0]
    rx, rxd, ru, _, rz, ro, _ = work_rows(n, k, kp.p, kp.q)
    zs, W = (nb - 1) * n, nb * LANES
    ps, pt = pos[nb + k], pos[nb + k + 1]
    zero, Wu = np.uint64(0), np.uint64(W)
    for b in range(nb):
        base, c, pu = b * n, b * LANES, pos[b]
        for i in range(n):
            for w in range(LANES):
                S[rx + i, c + w] = st[1, base + i, w]
            if Kin[b] == 0:
                for w in range(LANES):
                    S[rz + i, c + w] = st[1, zs + i, w]
            elif pu >= 0:
                for w in range(LANES):
                    S[rz + i, c + w] = ring[pu, zs + i, w]
            else:
                for w in range(LANES):
                    S[rz + i, c + w] = 0.0
            for j in range(k):
                for w in range(LANES):
                    S[rxd + j * n + i, c + w] = ring[pos[nb + j], base + i, w]
    if _user_alpha(S, zero, Wu):  # type: ignore[name-defined]  # noqa: F821 (traced, set by _build)
        _user_alpha_libm(S, zero, Wu)  # type: ignore[name-defined]  # noqa: F821
    for b in range(nb):
        if Kin[b] != 0 and pos[b] < 0:  # u = 0 before t = 0
            for ci in range(kp.p):
                for w in range(LANES):
                    S[ru + ci, b * LANES + w] = 0.0
    plant = Wu if kp.obs_blk < 0 else np.uint64(LANES)  # the columns of f: every block, or the plant's
    if _user_f(S, zero, plant):  # type: ignore[name-defined]  # noqa: F821
        _user_f_libm(S, zero, plant)  # type: ignore[name-defined]  # noqa: F821
    if plant < Wu:  # output feedback: h of x(t - tau) for the observer, of X_b for the predictors, then F
        for b in range(1, nb):
            for i in range(n):
                for w in range(LANES):
                    S[rz + i, b * LANES + w] = ring[pt, i, w] if b == kp.obs_blk else S[rx + i, b * LANES + w]
        if _user_h(S, plant, Wu):  # type: ignore[name-defined]  # noqa: F821
            _user_h_libm(S, plant, Wu)  # type: ignore[name-defined]  # noqa: F821
        if _user_F(S, plant, Wu):  # type: ignore[name-defined]  # noqa: F821
            _user_F_libm(S, plant, Wu)  # type: ignore[name-defined]  # noqa: F821
    for b in range(nb):
        base, c = b * n, b * LANES
        for i in range(n):
            if b >= kp.c0:
                for w in range(LANES):
                    coupling = kp.gain * (ring[ps, base + i, w] - st[1, base - n + i, w])
                    st[slot, base + i, w] = S[ro + i, c + w] - coupling
            else:
                for w in range(LANES):
                    st[slot, base + i, w] = S[ro + i, c + w]


def traced_functions(source: str, lanes: int, space: dict[str, Any], tag: str) -> dict[str, Any]:
    """The traced functions of ``source`` (:mod:`.trace`) compiled for a kernel of ``lanes`` lanes: each under its
    own name over the polynomial sine :func:`_sin1` (in lanes; libm's in one lane) and as ``<name>_libm`` over
    libm's (which :func:`_rhs_user` runs when the first counts an argument outside the polynomial's range).
    ``space``: the globals they see besides the sine (``np``, ``math``, ...); ``tag`` names the compiled code."""
    libm = dict(space, _sin=numba.njit(inline="always")(_sin_libm1), _far=numba.njit(inline="always")(_no_far))
    poly = libm
    if lanes > 1:
        poly = dict(space, _sin=numba.njit(inline="always")(_sin1), _far=numba.njit(inline="always")(_far))
    out: dict[str, Any] = {}
    for variant, suffix in ((poly, ""), (libm, "_libm")):
        made: dict[str, Any] = {}
        exec(compile(source, f"<seqpred_verify traced model {tag}{suffix}>", "exec"), variant, made)
        for name, func in made.items():
            clone = types.FunctionType(func.__code__, variant, f"{name}{suffix}_{tag}")
            out[f"{name}{suffix}"] = numba.njit(error_model="numpy")(clone)
    return out


def _build(lanes: int, user: str, key: str) -> Any:
    """The kernel (:func:`_integrate`) for ``lanes`` lanes and a model: this module's functions compiled over
    that width's helpers and that model's right-hand side.

    ``user`` is empty for the Lur'e model (:func:`_rhs_lure`) or the source of the traced
    ``_user_f``, ``_user_alpha``, ``_user_h``, ``_user_F`` (:func:`_rhs_user`); ``key`` (a digest of
    that source and of this module) names the compiled functions, so that numba's on-disk cache
    (``cache=True``) keeps one entry per model and never serves one model's code for another. Each
    function is re-created over a copy of the module's globals in which ``LANES``, the helpers and
    ``_rhs`` are those of the width and model, under its own name (``_rhs_lure_16``, ``_chunk_1_<key>``,
    ...). The generated helpers are not cached themselves: they are compiled into their callers, which are.
    The stepper's parts that run at every stage (``_stages``, ``_rhs``, the Lur'e rows, the ring arithmetic)
    are inlined into ``_chunk`` in numba's IR (``inline="always"``), which is compiled without reference
    counting (:func:`_chunk`). The 16-lane kernels (Lur'e or traced, for batches of 16 or more) run their chunks on
    numba's threads (``prange``); the one-lane kernels run one trajectory after another, which keeps their
    compiles smaller (threads cost a third more). The traced functions are compiled twice, over the polynomial
    sine and over libm's (:func:`_rhs_user`), and called, not inlined: inlined into the stage loop they measured
    no faster at B = 1 and 9% slower at B = 64 (S1-plain, interleaved runs). Times: benchmarks/RESULTS.md.
    """
    space = dict(globals(), LANES=lanes)
    suffix = f"{lanes}_{key}" if user else f"{lanes}"
    options: dict[str, Any] = {"error_model": "numpy"} if user else {}

    def jit(name: str, alias: str | None = None, **extra: Any) -> Any:
        func = space[name]
        clone = types.FunctionType(func.__code__, space, f"{name}_{suffix}", func.__defaults__)
        clone.__qualname__, clone.__doc__ = f"{name}_{suffix}", func.__doc__
        space[alias or name] = numba.njit(**options, **extra)(clone)
        return space[alias or name]

    jit("_sin1")
    for name, func in zip((*_LANEWISE, "_store", "_within"), _lanewise(lanes, space), strict=True):
        space[name] = numba.njit(func)
    if user:
        space.update(traced_functions(user, lanes, space, f"{key}_{suffix}"))
    space["work_rows"] = numba.njit(inline="always")(work_rows)
    names = ("_phi", "_back", "_ahead", "_positions", "_advance", "_lure_row")
    for name in names:
        jit(name, inline="always")
    jit("_fill_ring")
    jit("_save")
    model = "_user" if user else "_lure"
    jit(f"_scratch{model}", "_scratch")
    jit(f"_rhs{model}", "_rhs", inline="always")
    jit("_stages", inline="always")
    jit("_blowups")
    jit("_work")
    jit("_chunk", cache=True, _nrt=False)
    return jit("_integrate", cache=True, parallel=lanes > 1)


def cache_state(kernel: Any) -> tuple[bool, str]:
    """Whether numba's on-disk cache holds ``kernel`` (best effort: its index file exists), and the cache folder."""
    try:
        cache = kernel._cache
        return os.path.exists(cache._cache_file._index_path), str(cache._cache_path)
    except AttributeError:
        return False, "numba's cache"


def _fork_safe_threads() -> None:
    """Ask numba for a fork-safe threading layer (TBB, else its own workqueue), unless one was chosen or started.

    numba's default prefers GNU OpenMP where it is installed, and a process that forks after using it
    aborts ("fork() called from a process already using GNU OpenMP"): a multiprocessing pool started
    after a batch simulation would kill the program. The kernel holds the GIL, so the workqueue
    layer's lack of thread safety (concurrent launches from two Python threads) does not arise from it.
    """
    from numba.np.ufunc import parallel

    layer = numba.config.THREADING_LAYER  # type: ignore[attr-defined]
    if not getattr(parallel, "_is_initialized", False) and layer == "default":
        numba.config.THREADING_LAYER = "forksafe"  # type: ignore[attr-defined]


#: Kernels by (lanes, model key), built on first use.
_KERNELS: dict[tuple[int, str], Any] = {}


def kernel(lanes: int, user: str = "", key: str = "") -> Any:
    """The kernel for ``lanes`` lanes and a model (see :func:`_build`), built once per process."""
    if (lanes, key) not in _KERNELS:
        _fork_safe_threads()
        _KERNELS[lanes, key] = _build(lanes, user, key)
    return _KERNELS[lanes, key]


def run(kern: Any, *args: Any, lanes: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Call a kernel on :func:`_integrate`'s arguments; a first call compiles it (or loads it from numba's
    cache), for a lane kernel (``lanes``) with the SLP vectoriser on."""
    if kern.overloads or not lanes:
        return kern(*args)  # type: ignore[no-any-return]
    with _slp():
        return kern(*args)  # type: ignore[no-any-return]
