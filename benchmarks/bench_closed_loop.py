"""Closed loops at matched accuracy: our compiled engines against JiTCDDE.

Cases S1, S2 (state feedback, Figs. 1-4) and O1 (output feedback, Figs. 5-6) of Section VI on the Lur'e
kernel; the same pendulum loops written as plain numpy callables (S1-plain, O1-plain:
seqpred_verify.control.plain) on the traced kernel; Section V's scalar-cubic (CUBIC) and the 3-state
chain of seqpred_verify.control.plain.cubic_chain (CHAIN, neither Lur'e nor affine in u) on the traced
kernel. T = 30, the paper's (the examples') initial data. Accuracy = max absolute error over all
states at t = 0, 0.1, ..., 30 against a converged reference: our own RK4 at h = 1/2560
(checked against h = 1/1280: the table prints the
difference). For each method and each target (1e-6, 1e-8) the cheapest setting that reaches it is
found on a ladder: our step h = 0.1/j, JiTCDDE's rtol = 1e-4 .. 1e-12 (atol = rtol/100, its
``exact`` discontinuity handling: benchmarks/peers/JITCDDE_NOTES.md). Times:

* ours, single trajectory: the whole ``simulate`` call (history, kernel, packaging), best of 5;
* ours, B = 1000: one ``simulate`` call on 1000 random constant histories, divided by 1000 (one
  run: it lasts seconds; after a call on 16 trajectories, so that the 16-lane kernel's compile is not in it);
* JiTCDDE: the integration only (module loaded, past set, discontinuities, steps), best of 3. It
  integrates one trajectory per call, so its time per trajectory is the same for B = 1 and B = 1000.

Run:  OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_closed_loop.py [--quick] [--cases S1 ...]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence

import numpy as np
from bench_integrator import batch_histories, best_time, markdown_table

from seqpred_verify import ConstantHistory, InputError, get_example, linear_controller, simulate, state_feedback
from seqpred_verify.control.design import OutputFeedbackDesign
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum
from seqpred_verify.control.plain import cubic_chain, pendulum_plain
from seqpred_verify.control.simulate import simulate_fast

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))

T, GRID = 30.0, 0.1
#: case -> (our loop: an example name or a plain-numpy design, our engine, JiTCDDE's case of the same equations)
CASES = {
    "S1": ("pendulum-s1", "lure", "S1"),
    "S2": ("pendulum-s2", "lure", "S2"),
    "O1": ("pendulum-o1", "lure", "O1"),
    "S1-plain": ("s1", "compiled", "S1"),
    "O1-plain": ("o1", "compiled", "O1"),
    "CUBIC": ("scalar-cubic", "compiled", "CUBIC"),
    "CHAIN": ("chain", "compiled", "CHAIN"),
}
TARGETS = (1e-6, 1e-8)
H_LADDER = tuple(GRID / j for j in (1, 2, 4, 5, 8, 10, 16, 20, 25, 32, 40, 50, 64, 80, 100, 128))
RTOL_LADDER = tuple(10.0**-e for e in range(4, 13))
JITCDDE_DIR = os.path.join(tempfile.gettempdir(), "seqpred_verify_jitcdde_modules")


def loop(case: str):
    """(design, x history, z history, engine) of a case: the example's data, or the plain designs' (the same)."""
    name, engine, _ = CASES[case]
    if name in ("s1", "o1"):
        ex = get_example(f"pendulum-{name}")
        return pendulum_plain(name), ex.x_history, ex.z_history, engine
    if name == "chain":
        return cubic_chain(), ConstantHistory([0.5, 0.0, 0.0]), ConstantHistory([0.0, 0.0, 0.0]), engine
    ex = get_example(name)
    return ex.design, ex.x_history, ex.z_history, engine


def ours(case: str, h: float, xh=None):
    """Our simulation of ``case`` at step ``h`` on the comparison grid (``xh``: other plant histories)."""
    design, x0, z0, engine = loop(case)
    return simulate(design, x0 if xh is None else xh, z0, T=T, h=h, save_dt=GRID, engine=engine)


def states(res) -> np.ndarray:
    """All states of a single-trajectory result at the comparison grid's times, shape (S, N) (simulate saves at
    most every predictor spacing, finer than the grid for CUBIC's 0.025)."""
    on_grid = np.abs(res.t / GRID - np.rint(res.t / GRID)) < 1e-9
    return res.raw.y[0][on_grid]


def reference(case: str) -> tuple[np.ndarray, float]:
    """Our RK4 at h = 1/2560 on the comparison grid, and its difference to h = 1/1280."""
    fine, coarse = (states(ours(case, h)) for h in (GRID / 256, GRID / 128))
    return fine, float(np.abs(fine - coarse).max())


def ours_ladder(case: str, ref: np.ndarray) -> list[tuple[float, float]]:
    """(h, max error) down the h ladder (steps that align every delay) until the finest target is met."""
    out = []
    for h in H_LADDER:
        if h > loop(case)[0].spacing:
            continue
        try:
            err = float(np.abs(states(ours(case, h)) - ref).max())
        except InputError:  # h does not divide every delay of this loop
            continue
        out.append((h, err))
        if err <= min(TARGETS):
            break
    return out


def jitcdde_ladder(name: str, ref: np.ndarray, J, quick: bool) -> list[tuple[float, float, float]]:
    """(rtol, max error, wall) down the rtol ladder until the finest target is met."""
    out = []
    for rtol in RTOL_LADDER[2:-1] if quick else RTOL_LADDER:
        _, Y, wall = J.run(name, rtol=rtol, atol=rtol * 1e-2, T=T, dt_out=GRID, module_dir=JITCDDE_DIR)
        out.append((rtol, float(np.abs(Y - ref).max()), wall))
        if out[-1][1] <= min(TARGETS):
            break
    return out


def cheapest(ladder: Sequence[tuple], target: float) -> tuple | None:
    """The first (coarsest) ladder entry whose error (entry[1]) is <= target."""
    return next((row for row in ladder if row[1] <= target), None)


def time_ours(case: str, h: float, B: int, repeat: int) -> float:
    """Seconds per trajectory of our compiled engine at step h for a batch of B (random constant histories)."""
    design, x0, _, _ = loop(case)
    base = x0(np.zeros(1))[0, 0]
    xh = None if B == 1 else ConstantHistory(base + 0.2 * np.random.default_rng(1).standard_normal((B, base.size)))
    if B >= 16:  # compile (or load) the 16-lane kernel outside the timing: its first call would include it
        ours(case, h, ConstantHistory(np.tile(base, (16, 1))))
    return best_time(lambda: ours(case, h, xh), repeat, min_total=0.2) / B


def time_numpy(case: str, h: float) -> float:
    """Seconds of one numpy-engine trajectory at step h (one run: it is the slow reference)."""
    design, x0, z0, _ = loop(case)
    return best_time(lambda: simulate(design, x0, z0, T=T, h=h, save_dt=GRID, engine="numpy"), 1)


def jitcdde_crash(name: str) -> str:
    """Empty when JiTCDDE integrates case ``name`` (T = 1, rtol 1e-6) in a child process, else how it died.

    JiTCDDE's compiled module can segfault (it does on CHAIN): in this process that would end the whole
    benchmark run, so each case is first tried in a child.
    """
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import jitcdde_loops as J; "
        "J.run(sys.argv[2], rtol=1e-6, atol=1e-8, T=1.0, dt_out=0.1, module_dir=sys.argv[3])"
    )
    peers = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers")
    proc = subprocess.run(
        [sys.executable, "-c", code, peers, name, JITCDDE_DIR], capture_output=True, text=True, timeout=1800
    )
    if proc.returncode == 0:
        return ""
    if proc.returncode < 0:
        sig = signal.Signals(-proc.returncode).name
        return f"JiTCDDE crashes (signal {-proc.returncode}, {sig}) on its first steps"
    last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
    return f"JiTCDDE fails (exit {proc.returncode}: {last[:160]})"


def time_jitcdde(name: str, rtol: float, J, repeat: int) -> float:
    """Best integration wall time of JiTCDDE at rtol."""
    return min(
        J.run(name, rtol=rtol, atol=rtol * 1e-2, T=T, dt_out=GRID, module_dir=JITCDDE_DIR)[2] for _ in range(repeat)
    )


def sin_cost_ns() -> float:
    """Nanoseconds of one compiled libm ``math.sin`` (numba, no SVML), on 10^6 arguments of size about 1."""
    import math

    import numba

    @numba.njit
    def sines(x: np.ndarray, out: np.ndarray) -> None:
        for i in range(x.size):
            out[i] = math.sin(x[i])

    x = np.random.default_rng(0).standard_normal(1_000_000)
    out = np.empty_like(x)
    return best_time(lambda: sines(x, out), 5) / x.size * 1e9


#: Floating-point operations of the kernel's polynomial sin (_lanes._sin1), counted from its source.
SIN_FLOPS = 45


def flops_per_trajectory(name: str, h: float) -> float:
    """Floating-point operations the compiled kernel performs for one trajectory of ``name`` at step ``h``.

    Counted from the structure as the kernel evaluates it (terms with a zero coefficient skipped): per
    block and stage, ``u = K z`` (2 per nonzero of K), ``phi`` arguments (2 per nonzero of C_j) and
    sin (:data:`SIN_FLOPS`), each state component's row of A_j, B, E (2 per nonzero, 1 per partial sum)
    and the predictor coupling (3); the observer's innovation and L term; per stage value 2 N and per
    step the update and midpoint (2 x 9 N).
    """
    design = get_example(name).design
    s, n = design.system.structure, design.system.n
    nz = np.count_nonzero
    output = isinstance(design, OutputFeedbackDesign)
    nb = design.m + (2 if output else 1)  # x, (zhat_0,) and the m predictors
    per_block = (
        2 * nz(design.controller.K)
        + 2 * nz(s.C)
        + SIN_FLOPS * s.E.shape[1]
        + 2 * (nz(s.A) + nz(s.B) + nz(s.E))
        + n * (s.A.shape[0] + 1)
    )
    per_stage = nb * per_block + 3 * n * design.m
    if output:
        per_stage += 4 * nz(s.H) + 2 * nz(np.asarray(design.observer.L)) + n
    N = nb * n
    per_step = 4 * per_stage + 3 * 2 * N + 2 * 9 * N
    return per_step * round(T / h)


def peak_gflops() -> tuple[float, str]:
    """Double-precision peak of this machine and how it is assumed: cores x 2 FMA units x SIMD width x 2 x clock."""
    import os

    width = 8 if "avx512f" in open("/proc/cpuinfo").read() else 4
    mhz = max(float(line.split(":")[1]) for line in open("/proc/cpuinfo") if line.startswith("cpu MHz"))
    cores = os.cpu_count() or 1
    return (
        cores * 2 * width * 2 * mhz * 1e-3,
        f"{cores} cores x 2 FMA units x {width} doubles x 2 flops x {mhz / 1e3:.2f} GHz (/proc/cpuinfo)",
    )


def arithmetic_limit(name: str, h: float, t_batch: float) -> str:
    """How far the batched kernel is from this machine's floating-point peak on ``name`` at step ``h``."""
    flops = flops_per_trajectory(name, h)
    peak, how = peak_gflops()
    rate = flops / t_batch * 1e-9
    return (
        f"Arithmetic limit ({name}, h = {h:g}, {round(T / h)} steps): the kernel performs about "
        f"{flops / 1e6:.1f} Mflop per trajectory (counted from the structure: `flops_per_trajectory` in "
        f"benchmarks/bench_closed_loop.py). At the measured {t_batch * 1e3:.2f} ms per trajectory (batch) that "
        f"is {rate:.1f} GFlop/s, {rate / peak:.0%} of the machine's peak of {peak:.0f} GFlop/s ({how}); the "
        "kernel does not fuse multiply-adds (to keep the numpy path's rounding), so half that peak, "
        f"{peak / 2:.0f} GFlop/s ({2 * rate / peak:.0%} reached), is its ceiling, where a trajectory would take "
        f"{2 * flops / peak * 1e-6:.2f} ms. Why the rest is not reached (an assessment, not a profile): the "
        "pendulum's blocks are tiny (n = 2, one sin), so every block-stage runs a handful of short loops "
        "whose control and the index arithmetic of the delayed reads cost about as much as the arithmetic; "
        "the batch kernel amortises them over 16 lanes, a single trajectory cannot."
    )


def scaling(quick: bool) -> str:
    """Cost in m: the S1 loop with m predictors, h = 0.01, T = 30 (fast path) / T = 10 (numpy path)."""
    rows = []
    for m in (4, 10, 25, 50, 100, 200):
        design = state_feedback(pendulum(1.0), linear_controller(PENDULUM_ALPHA), d=2.0, L_f=1.0, gain=1.3, m=m)
        xh = ConstantHistory([1.0, 0.0])
        f1 = best_time(lambda d=design, x=xh: simulate_fast(d, x, [0.2, 0.1], T=T, h=0.01), 3, 0.2)
        Bb = 32
        xb = batch_histories(Bb)
        fb = best_time(lambda d=design, x=xb: simulate_fast(d, x, [0.2, 0.1], T=T, h=0.01), 1) / Bb
        npy = best_time(lambda d=design, x=xh: simulate(d, x, [0.2, 0.1], T=10.0, h=0.01, engine="numpy"), 1) * 3
        stages = 4 * 3000 * (m + 1)
        rows.append(
            (
                m,
                2 * (m + 1),
                f"{f1 * 1e3:.2f}",
                f"{fb * 1e3:.2f}",
                f"{fb / stages * 1e9:.1f}",
                f"{npy * 1e3:.0f}",
                f"{npy / stages * 1e9:.0f}",
            )
        )
        print(
            f"  m={m}: fast {f1 * 1e3:.2f} ms (B=1), {fb * 1e3:.2f} ms/traj (B={Bb}); numpy {npy * 1e3:.0f} ms",
            flush=True,
        )
    return (
        "Scaling in m (S1 loop: d = 2, delta = 1, gain 1.3; h = 0.01, 3000 steps of T = 30; numpy path timed on "
        f"T = 10 and scaled by 3; batch B = {Bb}). 'per block-stage' = time per trajectory / (4 stages x "
        "3000 steps x (m + 1) blocks): constant means cost linear in m. For scale: one compiled libm math.sin "
        f"costs {sin_cost_ns():.1f} ns here, and each block-stage of the pendulum evaluates one (the batch "
        "kernel evaluates a vectorised polynomial sin instead, 16 lanes at a time).\n\n"
        + markdown_table(
            [
                "m",
                "N",
                "fast B=1 [ms]",
                f"fast B={Bb} [ms/traj]",
                "fast per block-stage [ns]",
                "numpy B=1 [ms]",
                "numpy per block-stage [ns]",
            ],
            rows,
        )
    )


def run(quick: bool = False, cases: Sequence[str] = tuple(CASES)) -> tuple[str, list[tuple[str, float, float, float]]]:
    """All tables as markdown, and per (case, target) the speed-ups (JiTCDDE / ours) for B = 1 and the batch."""
    import jitcdde_loops as J

    warnings.filterwarnings("ignore", message="The target time is smaller than the current time")

    B = 200 if quick else 1000
    sections, summary, details, goals = [], [], [], []
    limit = ""
    for case in cases:
        name, jcase = CASES[case][0], CASES[case][2]
        for batch in (1, B):  # compile / load the kernels (the Lur'e one has two widths)
            time_ours(case, GRID, batch, 1) if GRID <= loop(case)[0].spacing else None
        t0 = time.perf_counter()
        ref, conv = reference(case)
        t_ref = time.perf_counter() - t0
        t0 = time.perf_counter()
        crash = jitcdde_crash(jcase)
        if crash:
            build, jit = crash, []
        else:
            J.build(jcase, JITCDDE_DIR)
            info = J.BUILD_INFO[(jcase, False)]
            build = (
                f"compiled in {info['compile_s']:.1f} s" if "compile_s" in info else f"loaded from {JITCDDE_DIR}"
            ) + f" ({time.perf_counter() - t0:.1f} s)"
            jit = jitcdde_ladder(jcase, ref, J, quick)
        mine = ours_ladder(case, ref)
        print(
            f"{case}: reference diff {conv:.2e}; ours {[(f'{h:.4g}', f'{e:.1e}') for h, e in mine]}; "
            f"jitcdde {[(f'{r:.0e}', f'{e:.1e}') for r, e, _ in jit]}",
            flush=True,
        )
        details.append(
            f"**{case}** ({name}): reference h = 1/2560 vs 1/1280 differ by {conv:.2e} (so the reference "
            f"is within about {conv / 15:.1e}); {t_ref:.1f} s. JiTCDDE module: {build}.\n\n"
            + markdown_table(["our h", "max error"], [(f"{h:.5g}", f"{e:.2e}") for h, e in mine])
            + "\n\n"
            + markdown_table(
                ["JiTCDDE rtol", "max error", "time [ms]"],
                [(f"{r:.0e}", f"{e:.2e}", f"{w * 1e3:.1f}") for r, e, w in jit],
            )
        )
        for target in TARGETS:
            o, j = cheapest(mine, target), cheapest(jit, target)
            if o is None:
                summary.append((case, f"{target:.0e}", "not reached", "", "", "", "", "", "", "", "", ""))
                continue
            h = o[0]
            t1 = time_ours(case, h, 1, 5)
            tb = time_ours(case, h, B, 1)
            tn = time_numpy(case, h)
            if crash:
                jt, jcol = float("nan"), ("crashes", crash, "")
            elif j is None:
                jt, jcol = float("nan"), ("not reached", f"best {min(e for _, e, _ in jit):.1e}", "")
            else:
                jt = time_jitcdde(jcase, j[0], J, 1 if quick or j[2] > 1.0 else 3)
                jcol = (f"{j[0]:.0e}", f"{j[1]:.1e}", f"{jt * 1e3:.1f}")
            goals.append((case, target, jt / t1, jt / tb))
            if case == "O1" and target == TARGETS[0]:
                limit = arithmetic_limit(name, h, tb)
            summary.append(
                (
                    case,
                    f"{target:.0e}",
                    f"{h:.4g} ({round(T / h)} steps)",
                    f"{o[1]:.1e}",
                    f"{t1 * 1e3:.2f}",
                    f"{tb * 1e6:.0f}",
                    f"{tn * 1e3:.0f}",
                    *jcol,
                    f"{jt / t1:.0f}x" if np.isfinite(jt) else "-",
                    f"{jt / tb:.0f}x" if np.isfinite(jt) else "-",
                )
            )
            print(
                f"  target {target:.0e}: ours h={h:.4g} {t1 * 1e3:.2f} ms single, {tb * 1e6:.0f} us/traj B={B}; "
                f"jitcdde {jcol}",
                flush=True,
            )
    sections.append(
        f"Matched accuracy, T = 30, per-trajectory times; B = {B} for the batch column. Speed-up = JiTCDDE time / "
        "our time (ratio ours/JiTCDDE = 1/speed-up).\n\n"
        + markdown_table(
            [
                "case",
                "target",
                "our h",
                "our error",
                "ours B=1 [ms]",
                f"ours B={B} [us/traj]",
                "numpy path B=1 [ms]",
                "JiTCDDE rtol",
                "JiTCDDE error",
                "JiTCDDE [ms/traj]",
                "speed-up B=1",
                f"speed-up B={B}",
            ],
            summary,
        )
    )
    sections.append(
        "Ladders (error against the reference, max over all states at t = 0, 0.1, ..., 30):\n\n" + "\n\n".join(details)
    )
    if limit:
        sections.append(limit)
    if "S1" in cases:
        sections.append(scaling(quick))
    return "\n\n".join(sections), goals


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter rtol ladder, B = 200, fewer repetitions")
    ap.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES), help="cases to run (default all)")
    args = ap.parse_args(argv)
    print(run(args.quick, args.cases)[0])


if __name__ == "__main__":
    main()
