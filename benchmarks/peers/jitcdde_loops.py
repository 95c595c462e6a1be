"""Peer benchmark: JiTCDDE on the three closed loops of Section VI of the paper.

Cases (pendulum plant f(x, xd, u) = [x2, 0.1 u - 0.05 xd2 + 0.98 sin x1],
alpha(z) = -25 (z1 + z2)):

* ``S1`` state feedback, d=2, delta=1, m=4,  k=1.3, hp=d/m
* ``S2`` state feedback, d=4, delta=2, m=8,  k=1.3, hp=d/m
* ``O1`` output feedback, d=tau=1, delta=2, m=20, K=3.1, L=[1, 1.5], H=(d+tau)/m

State order returned by :func:`run`:
``[x, z_1..z_m]`` (state feedback) or ``[x, zhat_0..zhat_m]`` (output
feedback), every block 2-D, i.e. ``N = 2(m+1)`` resp. ``N = 2(m+2)``.

Input discontinuity.  ``u(s) = 0`` for ``s < 0`` and ``u(s) = alpha(z_m(s))``
for ``s >= 0``.  Every delayed input ``u(t-D)`` (``D > 0``) is written as the
symengine conditional ``Piecewise((alpha(z_m(t-D)), t >= D - 1e-10), (0, True))``
which jitcdde translates into a C ternary (a *sharp*, right-continuous
Heaviside in explicit time; the 1e-10 only absorbs rounding of the
integrator's time when a step is made to land on ``D``).  The undelayed
input ``u(t)`` (in the ``z_m`` equation) needs no conditional for ``t >= 0``.

Discontinuity handling (``method=`` of :func:`run`):

* ``"exact"`` (default, best): ``adjust_diff`` at t=0 (tiny shift), then a
  driver built from jitcdde's own step primitives (``try_single_step`` /
  ``DDE.accept_step``, exactly what ``step_on_discontinuities`` uses) that
  clamps adaptive steps so that they land on every input-jump time D and on
  its first propagation through the state delays.  Immediately before each
  jump time a micro step of length ``eps`` (default 1e-7) is inserted, so that
  the single wrong (right-limit) derivative stored at the anchor at D only
  pollutes the Hermite interpolant of the past on ``[D-eps, D]``.
  Afterwards plain adaptive ``integrate``.
* ``"adjust_diff"``: ``adjust_diff`` at t=0, then plain adaptive ``integrate``
  (the adaptive controller has to discover the jumps by itself).
* ``"sod"``: jitcdde's ``step_on_discontinuities()`` then ``integrate``.
* ``"blind"``: ``integrate_blindly`` with a fixed step dividing all jump
  times over the jump window, then adaptive ``integrate``.
* ``"smooth"``: module built with jitcxde_common's tanh ``conditional`` (width
  ``smooth_width``, a *different* ODE right-hand side, error O(width)), then
  ``adjust_diff`` + ``integrate``.  Needs ``build(..., smooth=True)``.

Timing: :func:`build` compiles once (seconds) and saves the ``.so`` in
``module_dir``; later calls (also in new processes) only load it.
:func:`run` reports the wall time of the integration only (past set-up,
discontinuity handling and the integration loop; module loading excluded).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

try:
    import symengine
    from jitcdde import jitcdde, t, y
    from jitcxde_common import conditional
except ImportError as exc:  # pragma: no cover - environment dependent
    raise ImportError(
        "benchmarks/peers/jitcdde_loops.py needs JiTCDDE: "
        "`pip install jitcdde` (pulls symengine, chspy, jitcxde_common; "
        "a C compiler is required at build time)."
    ) from exc

__all__ = ["Case", "CASES", "build", "run", "discontinuity_times", "alpha_np"]

SHARP_EPS = 1e-10  # time-rounding slack of the sharp conditional


@dataclass(frozen=True)
class Case:
    name: str
    kind: str  # "state" or "output"
    d: float
    delta: float
    m: int
    gain: float  # k (state feedback) or K (output feedback)
    tau: float = 0.0
    L: tuple = (0.0, 0.0)
    x0: tuple = (1.0, 0.0)
    z0: tuple = (0.2, 0.1)
    plant: str = "pendulum"  # "pendulum", "cubic" (Section V's (cex)) or "chain" (seqpred_verify.control.plain)

    @property
    def n(self) -> int:
        """State dimension of one block."""
        return len(self.x0)

    @property
    def spacing(self) -> float:
        """hp = d/m (state) or H = (d+tau)/m (output)."""
        return (self.d + self.tau) / self.m

    @property
    def n_blocks(self) -> int:
        return self.m + 1 if self.kind == "state" else self.m + 2

    @property
    def N(self) -> int:
        return self.n * self.n_blocks

    @property
    def input_delays(self):
        """All delays D with which u(t-D) enters the equations (D = 0 incl.)."""
        if self.kind == "state":
            ds = [self.d] + [self.d - i * self.spacing for i in range(1, self.m + 1)]
        else:
            dt_ = self.d + self.tau
            ds = [self.d, dt_] + [dt_ - i * self.spacing for i in range(1, self.m + 1)]
        return sorted({_clean(v) for v in ds})

    @property
    def state_delays(self):
        ds = ([self.delta] if self.delta > 0 else []) + [self.spacing]
        if self.kind == "output":
            ds.append(self.tau)
        return sorted({_clean(v) for v in ds})

    @property
    def max_delay(self) -> float:
        return max(self.input_delays + self.state_delays)

    def initial_state(self) -> np.ndarray:
        return np.array(list(self.x0) + list(self.z0) * (self.n_blocks - 1), float)


def _clean(v: float) -> float:
    return float(round(v, 12))


CASES = {
    "S1": Case("S1", "state", d=2.0, delta=1.0, m=4, gain=1.3),
    "S2": Case("S2", "state", d=4.0, delta=2.0, m=8, gain=1.3),
    "O1": Case("O1", "output", d=1.0, delta=2.0, m=20, gain=3.1, tau=1.0, L=(1.0, 1.5)),
    # scalar-cubic: x' = sin(x^5)/(1 + x^4) + u^3, alpha = -x, d = 0.25, m = 10, gain 6 (get_example("scalar-cubic"))
    "CUBIC": Case("CUBIC", "state", d=0.25, delta=0.0, m=10, gain=6.0, x0=(1.0,), z0=(0.0,), plant="cubic"),
    # seqpred_verify.control.plain.cubic_chain(): d = 0.5, m = 10, gain 2, delta = 0.5
    "CHAIN": Case(
        "CHAIN", "state", d=0.5, delta=0.5, m=10, gain=2.0, x0=(0.5, 0.0, 0.0), z0=(0.0, 0.0, 0.0), plant="chain"
    ),
}
#: The chain's controller gain (seqpred_verify.control.plain.CHAIN_K).
CHAIN_K = (-1.0, -2.414213562373095, -2.414213562373095)


def alpha_np(z1, z2):
    return -25.0 * (z1 + z2)


# ---------------------------------------------------------------- symbolic


def _equations(case: Case, smooth: bool = False, smooth_width: float = 1e-5):
    """Right-hand side as a list of symengine expressions (jitcdde syntax)."""
    nb, n = case.n_blocks, case.n
    im = n * (nb - 1)  # index of z_m (resp. zhat_m), first component

    def alpha(z):
        """The controller on z_m (pendulum: -25 (z1 + z2); cubic: -z; chain: g^-1(K z - z1 z2), as in plain.py)."""
        if case.plant == "pendulum":
            return -25 * (z[0] + z[1])
        if case.plant == "cubic":
            return -z[0]
        v = sum(k * zi for k, zi in zip(CHAIN_K, z, strict=True)) - z[0] * z[1]
        a = v**3 / 27 + v / 2 + v * symengine.sqrt(symengine.Rational(1, 4) + v**2 / 27)
        c = symengine.sign(a) * symengine.Abs(a) ** symengine.Rational(1, 3)
        return v / 3 + c + v**2 / (9 * symengine.Piecewise((1, symengine.Eq(c, 0)), (c, True)))

    def u_delayed(D):
        D = _clean(D)
        if D == 0.0:
            return alpha([y(im + c) for c in range(n)])
        val = alpha([y(im + c, t - D) for c in range(n)])
        if smooth:
            # conditional(obs, thr, if_below, else): u = 0 for t-D < 0
            return conditional(t - D, 0, 0, val, width=smooth_width)
        return symengine.Piecewise((val, t >= D - SHARP_EPS), (0, True))

    def f(b, ud):
        """The plant's f for block b (states n b .. n b + n - 1) with state delay delta."""
        x = [y(n * b + c) for c in range(n)]
        if case.plant == "cubic":
            return [symengine.sin(x[0] ** 5) / (1 + x[0] ** 4) + ud**3]
        if case.plant == "chain":
            x1d = y(n * b, t - case.delta)
            return [x[1] + 0.1 * symengine.sin(x1d) * x[2], x[2], ud**3 / (1 + ud**2) + x[0] * x[1]]
        return [x[1], 0.1 * ud - 0.05 * y(2 * b + 1, t - case.delta) + 0.98 * symengine.sin(x[0])]

    eqs = []
    if case.kind == "state":
        hp = case.spacing
        eqs += f(0, u_delayed(case.d))
        for i in range(1, case.m + 1):
            fi = f(i, u_delayed(case.d - i * hp))
            for c in range(n):
                prev = n * (i - 1) + c
                fi[c] = fi[c] - case.gain * (y(n * i + c, t - hp) - y(prev))
            eqs += fi
    else:
        H = case.spacing
        dt_ = case.d + case.tau
        eqs += f(0, u_delayed(case.d))  # plant x
        yout = y(0, t - case.tau)  # y(t) = x1(t - tau)
        f0 = f(1, u_delayed(dt_))  # observer zhat_0 (block 1)
        f0 = [f0[0] + case.L[0] * (yout - y(2)), f0[1] + case.L[1] * (yout - y(2))]
        eqs += f0
        for i in range(1, case.m + 1):
            b = i + 1
            fi = f(b, u_delayed(dt_ - i * H))
            for c in range(2):
                fi[c] = fi[c] - case.gain * (y(2 * b + c, t - H) - y(2 * (b - 1) + c))
            eqs += fi
    assert len(eqs) == case.N
    return eqs


# ---------------------------------------------------------------- build

_CACHE: dict = {}
BUILD_INFO: dict = {}  # (name, smooth) -> {"compile_s": ..., "load_s": ...}


def _module_path(case: Case, module_dir: str, smooth: bool, width: float = 1e-5) -> str:
    tag = f"smooth{-int(round(math.log10(width)))}" if smooth else "sharp"
    return os.path.join(module_dir, f"jitcdde_peer_{case.name}_{tag}.so")


def build(case, module_dir, *, smooth: bool = False, smooth_width: float = 1e-5, force: bool = False):
    """Return a ready jitcdde instance for ``case`` (name or :class:`Case`).

    First call: builds the model symbolically, compiles it once and saves the
    module to ``module_dir`` (``save_compiled``).  Later calls reuse the
    in-process instance or load the saved module via ``module_location``.
    Timings are stored in ``BUILD_INFO[(name, smooth)]``.
    """
    case = CASES[case] if isinstance(case, str) else case
    key = (case.name, smooth, smooth_width if smooth else None, os.path.abspath(module_dir))
    if key in _CACHE and not force:
        return _CACHE[key]
    os.makedirs(module_dir, exist_ok=True)
    path = _module_path(case, module_dir, smooth, smooth_width)
    info = BUILD_INFO.setdefault((case.name, smooth), {})
    if force or not os.path.exists(path):
        t0 = time.perf_counter()
        path = os.path.abspath(path)
        # jitcxde builds through setuptools, which reads pyproject.toml of the
        # current directory; compile from module_dir so the repo's is ignored.
        cwd = os.getcwd()
        os.chdir(module_dir)
        try:
            dde = jitcdde(_equations(case, smooth, smooth_width), verbose=False, max_delay=case.max_delay)
            dde.compile_C(simplify=False, chunk_size=0)
            path = dde.save_compiled(destination=path, overwrite=True)
        finally:
            os.chdir(cwd)
        info["compile_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    delays = [0.0] + case.input_delays + case.state_delays
    dde = jitcdde(n=case.N, module_location=path, delays=sorted(set(delays)), max_delay=case.max_delay, verbose=False)
    dde.case = case
    info["load_s"] = time.perf_counter() - t0
    info["path"] = path
    _CACHE[key] = dde
    return dde


# ---------------------------------------------------------------- run


def discontinuity_times(case: Case, T: float):
    """(jump_times, all_times): input-jump times D>0 (derivative jumps) and
    their union with one propagation through every delay (2nd-derivative
    jumps), restricted to (0, T]."""
    jumps = [D for D in case.input_delays if 0.0 < D <= T]
    base = [0.0] + jumps
    pts = set(base)
    for b in base:
        for dl in case.state_delays + case.input_delays:
            if dl > 0:
                pts.add(_clean(b + dl))
    pts = sorted(p for p in pts if 0.0 < p <= T)
    merged = []
    for p in pts:  # merge coincident points
        if not merged or p - merged[-1] > 1e-9:
            merged.append(p)
    return jumps, merged


def _set_past(dde, case: Case):
    dde.purge_past()
    c = case.initial_state()
    z = np.zeros_like(c)
    dde.add_past_points([(-case.max_delay, c, z), (0.0, c, z)])


def _emit(dde, tout, k, out, t_lo, t_hi):
    """store outputs with t_lo < tout[k] <= t_hi from the last step."""
    while k < len(tout) and tout[k] <= t_hi + 1e-12:
        out[k] = dde.DDE.get_recent_state(tout[k]) if tout[k] > t_lo else dde.DDE.get_current_state()
        k += 1
    return k


def run(
    case,
    *,
    rtol,
    atol,
    T=30.0,
    dt_out=0.01,
    module_dir,
    method="exact",
    eps=1e-7,
    shift_ratio=1e-10,
    blind_step=None,
    first_step=None,
    max_step=None,
    smooth_width=1e-5,
):
    """Integrate ``case`` on [0, T]; return ``(t, Y, wall)``.

    ``Y[k]`` is the state at ``t[k]`` (order documented in the module doc);
    ``wall`` is the wall time of the integration only (seconds).
    """
    case = CASES[case] if isinstance(case, str) else case
    dde = build(case, module_dir, smooth=(method == "smooth"), smooth_width=smooth_width)
    nout = int(round(T / dt_out))
    tout = np.linspace(0.0, nout * dt_out, nout + 1)
    out = np.empty((len(tout), case.N))
    jumps, allpts = discontinuity_times(case, T)
    fs = first_step if first_step is not None else min(case.spacing, 0.1) * 0.1
    ms = max_step if max_step is not None else case.spacing

    w0 = time.perf_counter()
    _set_past(dde, case)
    dde.set_integration_parameters(rtol=rtol, atol=atol, first_step=fs, max_step=ms, min_step=1e-14)
    dde._initiate()
    out[0] = case.initial_state()
    k = 1
    if method in ("exact", "adjust_diff", "smooth"):
        dde.adjust_diff(shift_ratio=shift_ratio)
    if method == "exact":
        targets = []
        jset = set(jumps)
        for p in allpts:
            if p in jset:
                targets.append(p - eps)
            targets.append(p)
        for tgt in targets:
            while True:
                tc = dde.DDE.get_t()
                if tc >= tgt - 1e-13:
                    break
                if dde.try_single_step(min(dde.dt, tgt - tc)):
                    dde.DDE.accept_step()
                    k = _emit(dde, tout, k, out, tc, dde.DDE.get_t())
            dde.DDE.forget(dde.max_delay)
    elif method == "sod":
        # jitcdde's driver returns only the final state; record the outputs
        # inside its window by wrapping try_single_step (after a successful
        # trial step the last two anchors are [current, new]).
        orig = dde.try_single_step
        state = {"k": k}

        def wrapped(length):
            ok = orig(length)
            if ok:
                t_lo = dde.DDE.get_t()
                kk = state["k"]
                while kk < len(tout) and tout[kk] <= t_lo + length + 1e-12:
                    out[kk] = dde.DDE.get_recent_state(tout[kk])
                    kk += 1
                state["k"] = kk
            return ok

        dde.try_single_step = wrapped
        try:
            dde.step_on_discontinuities()
        finally:
            del dde.try_single_step
        k = state["k"]
        tcur = dde.DDE.get_t()
        dde.sod_end = tcur
    elif method == "blind":
        h = blind_step if blind_step is not None else case.spacing / 16
        tb = max(jumps) + case.spacing
        n = int(round(tb / h))
        for _ in range(n):
            tc = dde.DDE.get_t()
            dde.DDE.get_next_step(h)
            dde.DDE.accept_step()
            k = _emit(dde, tout, k, out, tc, dde.DDE.get_t())
        dde.DDE.forget(dde.max_delay)
        dde.initial_discontinuities_handled = True
    for j in range(k, len(tout)):
        out[j] = dde.integrate(tout[j])
    wall = time.perf_counter() - w0
    return tout, out, wall
