"""What every benchmark reports about the machine it ran on (shared by the bench_* modules and run_all)."""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
from collections.abc import Callable, Sequence
from importlib.metadata import PackageNotFoundError, version

import numba
import numpy as np


def machine() -> str:
    """CPU model and count, load, versions."""
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout.splitlines()
        info = {k.strip(): v.strip() for k, _, v in (line.partition(":") for line in lscpu)}
        cpu = f"{info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPU(s)"
    except (OSError, subprocess.CalledProcessError):
        cpu = platform.processor() or "?"
    try:
        jv = version("jitcdde")
    except PackageNotFoundError:
        jv = "not installed"
    return (
        f"- machine: {cpu}; load average at start {os.getloadavg()[0]:.2f} (shared machine: other jobs ran "
        f"at the same time, so times vary by up to about 2x)\n"
        f"- python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, jitcdde {jv}"
    )


def heading(title: str, script: str, quick: bool) -> str:
    """A RESULTS.md section heading naming the script that measured it, then :func:`machine`."""
    return f"## {title} (benchmarks/{script}{' --quick' if quick else ''})\n\n{machine()}\n"


def command_line(
    doc: str, run: Callable[..., str], quick_help: str, argv: Sequence[str] | None, **options: tuple[int, str]
) -> None:
    """A benchmark's ``main``: parse ``--quick`` and the integer ``options`` (name -> (default, help)), then
    print ``run(quick, *options)``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=quick_help)
    for name, (default, text) in options.items():
        ap.add_argument(f"--{name}", type=int, default=default, help=f"{text} (default {default})")
    args = ap.parse_args(argv)
    print(run(args.quick, *(getattr(args, name) for name in options)))
