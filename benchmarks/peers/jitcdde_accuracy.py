"""Accuracy / time ladder of JiTCDDE on the three closed loops (S1, S2, O1).

Run:  python benchmarks/peers/jitcdde_accuracy.py [--quick] [--methods exact,sod,...]

Reference: plain fixed-step classical RK4 (below), h = 1/1280 and 1/2560
(all delays are integer multiples of h); delayed half-step values from the
cubic Hermite interpolant of the looked-up step using its k1 (left end) and
k4 (right end):  y_mid = y_n + h (5/24 k1 + 1/6 k2 + 1/6 k3 - 1/24 k4).
Delayed input at a stage landing on s = 0 takes the value from inside the
looked-up step (u = 0 if that step lies before 0, alpha(z_m) otherwise).
The finer run is the reference; the coarse/fine difference is printed as a
convergence check.

Columns: max err = max over all output samples (t = 0, 0.025, ..., 30) and
all states of |jitcdde - reference|; err t<=5 = same restricted to the
window containing the input jumps; off-jump = excluding samples within 1e-3
of an input-jump time (matters only for the tanh-smoothed model, whose
solution differs from the sharp one by O(width) *inside* the transition);
time/traj = best wall time of the integration with the compiled module
reused (module loading excluded).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jitcdde_loops as J  # noqa: E402

T = 30.0
DT_OUT = 0.025  # multiple of both reference steps
MODULE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_jitcdde_modules")


# ------------------------------------------------------------- RK4 reference


def rk4_reference(case: J.Case, h: float, T: float = T):
    nb, N = case.n_blocks, case.N
    im = 2 * (nb - 1)
    n_steps = int(round(T / h))

    def jint(D):
        j = D / h
        assert abs(j - round(j)) < 1e-9, (D, h)
        return int(round(j))

    R = jint(case.max_delay) + 2
    hist = case.initial_state()
    # padded storage: Yp[R + n] = y(n h), Mp[R + m] = y((m + 1/2) h)
    Yp = np.empty((R + n_steps + 2, N))
    Mp = np.empty((R + n_steps + 2, N))
    Yp[: R + 1] = hist
    Mp[:R] = hist

    # per-block delays
    if case.kind == "state":
        Din = [case.d - i * case.spacing for i in range(nb)]
    else:
        dt_ = case.d + case.tau
        Din = [case.d] + [dt_ - i * case.spacing for i in range(nb - 1)]
    jin = np.array([jint(max(D, 0.0)) if abs(D) > 1e-12 else 0 for D in Din])
    j_del, j_sp = jint(case.delta), jint(case.spacing)
    j_tau = jint(case.tau) if case.kind == "output" else 0
    gain, L = case.gain, case.L
    first_coupled = 1 if case.kind == "state" else 2
    delayed_blocks = np.nonzero(jin > 0)[0]
    zero_blocks = np.nonzero(jin == 0)[0]

    def look(n, j, c):
        """full state at (n - j + c) h, j >= 1, c in {0, .5, 1}."""
        if c == 0.5:
            return Mp[R + n - j]
        return Yp[R + n - j + int(c)]

    def look_u(n, jarr, c):
        m = n - jarr  # index of the looked-up step
        if c == 0.5:
            v = Mp[R + m]
        else:
            v = Yp[R + m + int(c)]
        u = -25.0 * (v[:, im] + v[:, im + 1])
        return np.where(m < 0, 0.0, u)

    jin_del = jin[delayed_blocks]

    def rhs(n, c, Y):
        Z = Y.reshape(nb, 2)
        Zd = look(n, j_del, c).reshape(nb, 2)
        Zs = look(n, j_sp, c).reshape(nb, 2)
        u = np.empty(nb)
        u[delayed_blocks] = look_u(n, jin_del, c)
        u[zero_blocks] = -25.0 * (Y[im] + Y[im + 1])
        F = np.empty((nb, 2))
        F[:, 0] = Z[:, 1]
        F[:, 1] = 0.1 * u - 0.05 * Zd[:, 1] + 0.98 * np.sin(Z[:, 0])
        F[first_coupled:] -= gain * (Zs[first_coupled:] - Z[first_coupled - 1 : -1])
        if case.kind == "output":
            yv = look(n, j_tau, c)[0]
            F[1, 0] += L[0] * (yv - Z[1, 0])
            F[1, 1] += L[1] * (yv - Z[1, 0])
        return F.reshape(N)

    y = hist.copy()
    for n in range(n_steps):
        k1 = rhs(n, 0, y)
        k2 = rhs(n, 0.5, y + 0.5 * h * k1)
        k3 = rhs(n, 0.5, y + 0.5 * h * k2)
        k4 = rhs(n, 1, y + h * k3)
        Mp[R + n] = y + h * (5 / 24 * k1 + 1 / 6 * k2 + 1 / 6 * k3 - 1 / 24 * k4)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        Yp[R + n + 1] = y
    stride = int(round(DT_OUT / h))
    return Yp[R : R + n_steps + 1 : stride].copy()


# ------------------------------------------------------------------ ladder


def timed_run(name, rtol, method, min_total=0.5, max_rep=5, **kw):
    tt, Y, w = J.run(name, rtol=rtol, atol=rtol * 1e-2, T=T, dt_out=DT_OUT, module_dir=MODULE_DIR, method=method, **kw)
    walls = [w]
    while sum(walls) < min_total and len(walls) < max_rep:
        walls.append(
            J.run(name, rtol=rtol, atol=rtol * 1e-2, T=T, dt_out=DT_OUT, module_dir=MODULE_DIR, method=method, **kw)[2]
        )
    return tt, Y, min(walls)


def blind_step_for(case, rtol):
    # fixed step dividing every jump time, ~ the adaptive step for rtol
    target = 0.3 * rtol ** (1 / 3)
    k = max(3, int(np.ceil(np.log2(case.spacing / target))))
    return case.spacing / 2**k


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer rtols")
    ap.add_argument("--methods", default="exact,adjust_diff,sod,blind,smooth")
    ap.add_argument("--cases", default="S1,S2,O1")
    args = ap.parse_args(argv)
    methods = args.methods.split(",")
    rtols = [1e-4, 1e-6, 1e-8, 1e-10] if args.quick else [10.0**-e for e in range(4, 13)]

    import jitcdde

    jv = getattr(jitcdde, "__version__", "?")
    print(f"python {platform.python_version()}, jitcdde {jv}")

    rows = []
    for name in args.cases.split(","):
        case = J.CASES[name]
        t0 = time.perf_counter()
        ref_c = rk4_reference(case, 1 / 1280)
        ref = rk4_reference(case, 1 / 2560)
        t_ref = time.perf_counter() - t0
        conv = np.max(np.abs(ref_c - ref))
        print(
            f"\n{name}: RK4 reference h=1/1280 vs 1/2560 max diff {conv:.2e} "
            f"(est. error of fine ref ~{conv / 15:.1e}), {t_ref:.1f}s"
        )
        for sm in sorted({m == "smooth" for m in methods}):
            J.build(name, MODULE_DIR, smooth=sm)
            bi = J.BUILD_INFO[(name, sm)]
            print(
                f"  module {'smooth' if sm else 'sharp'}: compile {bi.get('compile_s', float('nan')):.2f}s "
                f"(nan = reused from disk), load {bi['load_s'] * 1e3:.1f} ms"
            )
        jumps, _ = J.discontinuity_times(case, T)
        print(f"  {'method':12s} {'rtol':>8s} {'max err':>10s} {'err t<=5':>10s} {'off-jump':>10s} {'time/traj':>10s}")
        for method in methods:
            for rtol in rtols:
                kw = {}
                if method == "blind":
                    kw["blind_step"] = blind_step_for(case, rtol)
                if method == "smooth":
                    kw["smooth_width"] = 1e-5
                try:
                    tt, Y, w = timed_run(name, rtol, method, **kw)
                    err = np.abs(Y - ref)
                    emax = float(np.nanmax(err))
                    e5 = float(np.nanmax(err[tt <= 5.0]))
                    away = np.min(np.abs(tt[:, None] - np.array(jumps)[None, :]), axis=1) > 1e-3
                    eoff = float(np.nanmax(err[away]))
                except Exception as exc:  # noqa: BLE001
                    print(f"  {method:12s} {rtol:8.0e}  failed: {type(exc).__name__}: {str(exc).splitlines()[0]}")
                    rows.append((name, method, rtol, np.nan, np.nan, np.nan, np.nan))
                    continue
                rows.append((name, method, rtol, emax, e5, w, eoff))
                print(f"  {method:12s} {rtol:8.0e} {emax:10.2e} {e5:10.2e} {eoff:10.2e} {w * 1e3:8.2f}ms", flush=True)

    print("\nSummary: fastest time per trajectory reaching max error <= tol")
    for name in args.cases.split(","):
        for method in methods:
            sel = [r for r in rows if r[0] == name and r[1] == method and np.isfinite(r[3])]
            parts = []
            for tol in (1e-6, 1e-8):
                ok = [r for r in sel if r[3] <= tol]
                if ok:
                    r = min(ok, key=lambda r: r[5])
                    parts.append(f"<= {tol:.0e}: {r[5] * 1e3:.2f} ms (rtol {r[2]:.0e})")
                else:
                    best = min(sel, key=lambda r: r[3]) if sel else None
                    parts.append(f"<= {tol:.0e}: not reached (best {best[3]:.1e})" if best else "n/a")
            print(f"  {name} {method:12s} " + "; ".join(parts))
    return rows


if __name__ == "__main__":
    import warnings

    warnings.filterwarnings("ignore", module="jitcdde")
    main()
