"""Whole-loop cascade certificates (seqpred_verify.certificates.cascade): one certificate of a Section VI design,
and the scan for the smallest certified m with its switching lower limit.

Goals (issue #14): one whole-loop certificate in under 1 s; the m scan in under 5 s. Each time is a fresh call
(nothing cached between calls), best of ``--repeat``; the certificate's time is split into its blocks (stage,
observer, plant: each a Krasovskii rate search with its exact frozen rates). The scan is timed without the
switching lower limit (the item the goal names) and the lower-limit search beside it.

Run:  OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_cascade.py [--quick]
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence

from _env import command_line, heading
from bench_integrator import markdown_table

from seqpred_verify import get_example
from seqpred_verify.certificates import cascade_certificate, scan_m, stage_block, switching_counterexample
from seqpred_verify.certificates.cascade import _with_m

CASES = (("pendulum-s1", None), ("pendulum-s2", None), ("pendulum-o1", 20))  # None: the certified minimal m


def _best(fn, repeat: int):  # type: ignore[no-untyped-def]
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run(quick: bool, repeat: int) -> str:
    """The markdown section."""
    repeat = 1 if quick else repeat
    cert_rows, scan_rows = [], []
    for name, m in CASES:
        design = get_example(name).design
        scan_s, scan = _best(lambda design=design: scan_m(design, lower_limit=False), repeat)
        m_cert = m if m is not None else scan.m_certified
        target = _with_m(design, m_cert)
        sec, cert = _best(lambda target=target: cascade_certificate(target), repeat)
        blocks = [b for b in (cert.stage, cert.observer, cert.plant) if b is not None and b.certificate is not None]
        split = ", ".join(f"{b.name} {b.certificate.seconds:.2f}" for b in blocks)
        cert_rows.append(
            (name, m_cert, cert.verdict, f"{cert.rate:.4g}", f"{cert.log10_C:.1f}", f"{sec:.2f}", split,
             "met" if sec < 1.0 else "not met")
        )  # fmt: skip
        low_s = float("nan")
        limit = scan.frozen_limit
        if scan.m_certified is not None and not quick:
            t0 = time.perf_counter()
            for mm in range(scan.m_certified - 1, scan.frozen_limit or 0, -1):
                block = stage_block(design.system, design.gain, (design.d + design.tau) / mm)
                if switching_counterexample(block).verdict == "violated":
                    limit = mm
                    break
            low_s = time.perf_counter() - t0
        scan_rows.append(
            (name, scan.m_certified, scan.obstruction_limit, limit, scan.frozen_limit, scan.stated_m,
             scan.corrected_m, len(scan.rows), f"{scan_s:.2f}", "met" if scan_s < 5.0 else "not met", f"{low_s:.2f}")
        )  # fmt: skip
    certs = markdown_table(
        ["design", "m", "verdict", "rate nu", "log10 C", "seconds", "blocks [s]", "< 1 s"], cert_rows
    )
    scans = markdown_table(
        ["design", "certified m", "no LMI certificate (small gain)", "lower limit", "frozen limit", "stated m",
         "corrected m", "m tried", "scan [s]", "< 5 s", "lower-limit search [s]"],
        scan_rows,
    )  # fmt: skip
    return (
        heading("Cascade certificates", "bench_cascade.py", quick)
        + f"- best of {repeat} fresh calls; default options (Krasovskii with delay_dependent=True for the stage "
        "block, delay-independent first for the plant and the observer)\n\n"
        f"One whole-loop certificate (S1 and S2 at their certified minimal m, O1 at the paper's m = 20):\n\n{certs}\n\n"
        f"The m scan (from m = 1; without the switching lower limit) and the lower-limit search below it:\n\n"
        f"{scans}\n\n(load average at the end {os.getloadavg()[0]:.2f})\n"
    )


def main(argv: Sequence[str] | None = None) -> None:
    command_line(__doc__, run, "one repeat, no lower-limit search", argv, repeat=(3, "runs per case, best kept"))


if __name__ == "__main__":
    main()
