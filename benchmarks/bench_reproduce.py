"""The main job: ``seqpred-verify reproduce`` (the README's first command's job) timed cold and warm.

Cold: a fresh process with an empty numba cache (``NUMBA_CACHE_DIR`` pointed at a new folder), so the run
compiles the closed-loop kernel it needs, as a new user's first run after the install does. Warm: two more fresh
processes with that cache (the kernel is loaded), each timed (on a shared machine one run can take twice as long as
the next). Each run writes the four paper reports into a temporary folder; the runs' ``data.json`` files are
compared byte for byte (the reports do not depend on the cache). The
machine's ``nproc`` and load average (``/proc/loadavg``) are recorded before and after: the machine may be
shared, and a load above ``nproc`` stretches every time.

Run:  PYTHONPATH=. python benchmarks/bench_reproduce.py [--quick]   (``--quick``: pendulum-s1 only)
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

from _env import command_line, heading
from bench_integrator import markdown_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BEFORE = "206-220 s"
"""``reproduce`` before the reports used the compiled engine (issue #15: 220 s timed on a quiet 2-core machine with
the README's install, 206 s in a later run; the reports' simulations all ran on the numpy engine)."""
WARM_RUNS = 2


def load() -> str:
    """``nproc`` and the three load averages of ``/proc/loadavg``."""
    with open("/proc/loadavg", encoding="ascii") as fh:
        avg = " ".join(fh.read().split()[:3])
    return f"nproc {os.cpu_count()}, load {avg}"


def reproduce_seconds(cache_dir: str, out_dir: str, only: Sequence[str]) -> tuple[float, float, str]:
    """Wall-clock and CPU seconds (user + system, the process and its children: the background compile) of
    ``python -m seqpred_verify.cli reproduce`` in a fresh process, and its stderr."""
    env = dict(os.environ, PYTHONPATH=ROOT, NUMBA_CACHE_DIR=cache_dir)
    cmd = [sys.executable, "-m", "seqpred_verify.cli", "reproduce", "--out", out_dir]
    cmd += ["--only", *only] if only else []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:
        raise RuntimeError(f"reproduce exited {done.returncode}: {done.stderr[-2000:]}")
    return seconds, cpu, done.stderr


def _data(out_dir: str) -> dict[str, bytes]:
    found = {}
    for name in sorted(os.listdir(out_dir)):
        path = os.path.join(out_dir, name, "data.json")
        with open(path, "rb") as fh:
            found[name] = fh.read()
    return found


def run(quick: bool) -> str:
    """The markdown section "The main job"."""
    only = ["pendulum-s1"] if quick else []
    start = load()
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "numba-cache")
        os.mkdir(cache)
        cold_s, cold_cpu, cold_err = reproduce_seconds(cache, os.path.join(tmp, "cold"), only)
        warm = []
        for i in range(WARM_RUNS):
            before = load()
            warm.append((*reproduce_seconds(cache, os.path.join(tmp, f"warm{i}"), only), before))
        data = _data(os.path.join(tmp, "cold"))
        same = all(_data(os.path.join(tmp, f"warm{i}")) == data for i in range(WARM_RUNS))
    compiled = [line for line in cold_err.splitlines() if line.startswith("compiling")]
    compiled = [line.split(" ... ")[0].removeprefix("compiling the closed-loop kernel for ") for line in compiled]
    rows = [
        ("before (numpy engine, issue #15; quiet machine)", BEFORE, "", "", ""),
        ("cold (empty numba cache)", f"{cold_s:.1f} s", f"{cold_cpu:.1f} s", start,
         "; ".join(compiled) or "nothing (traced kernels: in the background)"),
    ]  # fmt: skip
    rows += [
        (f"warm {i + 1} (the cache of the cold run)", f"{seconds:.1f} s", f"{cpu:.1f} s", before,
         "nothing" if "compiling" not in err else "compiled again")
        for i, (seconds, cpu, err, before) in enumerate(warm)
    ]  # fmt: skip
    table = markdown_table(["run", "wall", "CPU (all processes)", "machine before the run", "compiled"], rows)
    what = "`seqpred-verify reproduce --only pendulum-s1`" if quick else "`seqpred-verify reproduce` (the four cases)"
    return (
        heading("The main job", "bench_reproduce.py", quick)
        + f"\n{what}, each run a fresh process (`python -m seqpred_verify.cli reproduce --out <tmp>`):\n\n{table}\n\n"
        f"data.json of the cold and the warm runs byte-identical: {'yes' if same else 'NO'}. "
        f"Load at the end: {load()}.\n"
    )


def main(argv: Sequence[str] | None = None) -> None:
    command_line(__doc__, run, "pendulum-s1 only", argv)


if __name__ == "__main__":
    main()
