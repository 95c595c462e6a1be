"""The seqpred-verify command line (:func:`main`).

Every command that takes a design takes the same DESIGN argument
(:func:`~seqpred_verify.control.examples.load_example`): a built-in example (``seqpred-verify examples``),
``package.module:factory`` or ``path/to/file.py:factory``, imported from the current directory without
``PYTHONPATH``; the factory is called without arguments and returns an
:class:`~seqpred_verify.control.examples.Example` (a design with its initial data) or a bare design.

Bad input (an unknown or failing design, an unwritable output, an unknown figure format, an unreadable results
file, a bad number) exits with 2 before any computation starts. Long commands show a progress bar on a terminal
and plain log lines on stderr otherwise. :data:`EXIT_CODES` lists the exit codes; ``sweep`` exits with
``SweepResult.exit_code``: 1 when a point above a bound diverged for certain, else 3 when anything is left open,
else 0.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import tempfile
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._progress import Progress, log_lines
from .._version import __version__
from ..control.examples import EXAMPLES, Example, get_example, load_example
from ..errors import InputError, SeqpredError
from ..verdict import jsonable

__all__ = ["main", "EXIT_CODES"]

EXIT_CODES = {
    0: "success: every verdict holds, every simulation converged, every report was written",
    1: "a verdict was violated, or a simulation did not converge or blew up",
    2: "bad usage or input (checked before any computation starts)",
    3: "check: inconclusive verdicts only (nothing violated)",
    4: "internal error: an unexpected exception (a bug; the traceback is printed)",
    130: "interrupted (Ctrl-C)",
}
"""The exit codes of every subcommand (``--help`` lists them with the per-command rules)."""

_EPILOG = "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES.items())
_DESIGN_HELP = (
    "a built-in example (see `seqpred-verify examples`), package.module:factory or path/to/file.py:factory "
    "(imported from the current directory; the factory returns an Example or a design)"
)
_JSON_HELP = "print one JSON document on stdout instead of text"
_RULES = {
    "examples": "exit 0.",
    "check": "exit 0 when every check holds, 1 when one is violated, 3 when some are inconclusive and none violated.",
    "simulate": "exit 0 when the closed loop shows GAS evidence from the case's initial data, 1 when it does not "
    "(not converged within T, or blew up).",
    "report": "exit 0 when the report was written and the case's data converged, else 1; the verdicts of the checks "
    "are in the report (`check` turns them into an exit code).",
    "reproduce": "exit 0 when every report was written and every paper's case converged, else 1 (verdicts are in "
    "the reports).",
    "sweep": "exit 0 when every point is decided and nothing is refuted or open; 1 when a bound is refuted (a grid "
    "point above it diverged for certain: a blow-up or an unstable root); else 3 when anything is left open (a "
    "point missing or undecided, a column without a converged m, an inconclusive bound check).",
    "warmup": "exit 0 when every kernel compiled (or loaded from the cache).",
    "proofs": "exit 0 when every obligation ran, whatever its verdict (a refuted step of the paper is a finding, "
    "not a failure); 1 when an obligation raised an error; 2 for an unknown obligation id.",
}


# ------------------------------------------------------------------------------------------------ argument types


def _number(kind: Callable[[str], Any], test: Callable[[Any], bool], what: str) -> Callable[[str], Any]:
    def convert(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not test(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        return value

    return convert


_POSITIVE = _number(float, lambda v: np.isfinite(v) and v > 0, "a finite number > 0")
_COUNT = _number(int, lambda v: v >= 1, "an integer >= 1")
_SEED = _number(int, lambda v: v >= 0, "an integer >= 0")
_EPS = _number(float, lambda v: 0 < v <= 1, "a number in (0, 1]")


# ------------------------------------------------------------------------------------------------ input checks


def _writable_dir(argument: str, path: str) -> str:
    """A folder that exists and is writable, or can be created: checked before anything is computed."""
    full = os.path.abspath(path)
    if os.path.exists(full) and not os.path.isdir(full):
        raise InputError(argument, path, "is a file, not a folder", "give a folder to write the report into")
    probe = full
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise InputError(argument, path, f"cannot be created: {probe} is a file", "give a folder path")
    _probe_write(argument, path, probe)
    return path


def _probe_write(argument: str, path: str, folder: str) -> None:
    """Create and remove a scratch folder in ``folder``: permissions alone do not tell (root, /proc, read-only)."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".seqpred-write-probe-", dir=folder))
    except OSError as exc:
        raise InputError(
            argument, path, f"is not writable ({folder}: {exc.strerror or exc})", "give a writable location"
        ) from None


def _writable_file(argument: str, path: str) -> str:
    """A file path whose folder exists and is writable, and that is not a folder."""
    full = os.path.abspath(path)
    if os.path.isdir(full):
        raise InputError(argument, path, "is a folder, not a file", "give a file name")
    folder = os.path.dirname(full)
    if not os.path.isdir(folder):
        raise InputError(argument, path, f"is in a folder that does not exist ({folder})", "create the folder first")
    _probe_write(argument, path, folder)
    if os.path.exists(full) and not os.access(full, os.W_OK):
        raise InputError(argument, path, "is a file that is not writable", "give a writable path")
    return path


def _figure_path(path: str) -> str:
    """``--figure``: a writable file whose extension is a format Matplotlib writes."""
    from matplotlib.figure import Figure

    formats = Figure().canvas.get_supported_filetypes()
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in formats:
        raise InputError(
            "--figure",
            path,
            f"has the extension {('.' + ext) if ext else '(none)'}, not a format Matplotlib writes",
            f"use one of {', '.join('.' + f for f in sorted(formats))}",
        )
    return _writable_file("--figure", path)


def _results_file(path: str, spec: Any) -> None:
    """``sweep --out``: a results file that exists must be a readable, well-formed results file of this sweep."""
    from ..verify.sweep import load_records

    _writable_file("--out", path)
    if not os.path.exists(path):
        return
    try:
        load_records(path, spec)
    except InputError:
        raise
    except (OSError, UnicodeDecodeError, RecursionError, ValueError, TypeError, KeyError) as exc:
        raise InputError(
            "--out",
            path,
            f"is not a readable sweep results file ({type(exc).__name__}: {str(exc)[:120]})",
            "give a new file name, or the results file of this sweep",
        ) from None


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name).strip("._") or "report"


# ------------------------------------------------------------------------------------------------ commands


def _cmd_examples(args: argparse.Namespace) -> int:
    rows = []
    for name in EXAMPLES:
        ex = get_example(name)
        rows.append({"name": name, "title": ex.title, "reference": ex.reference, "T": ex.T, "report_T": ex.report_T})
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(f"{r['name']:<14} {r['title']}  [{r['reference']}]")
    return 0


def _simulate_record(example: Example, T: float | None, h_max: float) -> dict[str, object]:
    from ..analysis.table import stage_table
    from ..control.simulate import simulate
    from ..report.build import stage_records
    from ..verify.gas import judge_gas

    T = example.T if T is None else T
    bar = Progress(2, f"simulate {example.name}")
    bar.step("closed loop")
    r = simulate(example.design, example.x_history, example.z_history, T=T, h_max=h_max, save_derivative=True)
    system = example.design.system
    norm = r.state_norm[0]
    ok = bool(r.success)
    # the rule of the reports: no blow-up, final/peak <= 1e-2 and a fitted decay (a power law allowed)
    gas = judge_gas(r, example.x_history, example.z_history, allow_power=True, final_ratio=1e-2)
    bar.step("stage errors (and a half-step reference run)")
    stages = stage_records(stage_table(example, T=T, h_max=h_max)) if ok else []
    bar.close()
    return {
        "example": example.name,
        "title": example.title,
        "T": float(r.t[-1]),
        "h": r.raw.h,
        "engine": r.engine,
        "status": "converged" if gas.passed else ("blew up" if not ok else "not converged"),
        "failures": list(gas.failures),
        "message": r.message,
        "final_state": [
            {"name": name, "unit": unit, "value": float(r.x[0, -1, j]) if ok else float("nan")}
            for j, (name, unit) in enumerate(zip(system.state_names, system.state_units, strict=True))
        ],
        "final_state_norm": float(norm[-1]) if ok else float("nan"),
        "max_state_norm": float(np.nanmax(norm)),
        "final_prediction_error": float(np.linalg.norm(r.prediction_error[0, -1])) if ok else float("nan"),
        "stages": stages,
        "evidence": "simulation (supports, does not certify)",
    }


def _cmd_simulate(args: argparse.Namespace) -> int:
    rec = _simulate_record(load_example(args.design), args.T, args.h_max)
    if args.json:
        print(json.dumps(jsonable(rec), indent=2))
    else:
        for k, v in rec.items():
            if k == "final_state":
                v = ", ".join(f"{s['name']} = {s['value']:.4g}{' ' + s['unit'] if s['unit'] else ''}" for s in v)  # type: ignore[attr-defined]
            if k != "stages":
                print(f"{k:>24}: {v}")
        for st in rec["stages"]:  # type: ignore[attr-defined]
            print(f"{st['name']:>24}: fitted rate {st['rate']:.4g} ({st['kind']}), exact {st['exact_rate']:.4g}")
    return 0 if rec["status"] == "converged" else 1


def load_design(spec: str) -> Any:
    """The design of the case named by ``spec`` (:func:`~seqpred_verify.control.examples.load_example`)."""
    return load_example(spec).design


def _structure_note(example: Example) -> dict[str, Any] | None:
    """For a system without the Lur'e form: what probing recovered (the certificates need the form)."""
    system = example.design.system
    if system.structure is not None:
        return None
    from ..model.infer import infer_lure

    found = infer_lure(system)
    return {"recovered": found.found, "summary": found.summary(), "code": found.code}


def _cmd_check(args: argparse.Namespace) -> int:
    from ..report.build import check_record, design_checks, exit_code

    example = load_example(args.design)
    checks = design_checks(example.design, seed=args.seed)
    code = exit_code(checks)
    note = _structure_note(example)
    if args.json:
        doc = {"design": args.design, "exit_code": code, "checks": [check_record(c) for c in checks]}
        if note is not None:
            doc["structure"] = note
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        from ..verify.checks import summarize

        print(summarize(checks))
        if note is not None:
            print(
                f"\nnote: {example.design.system.name} is a plain RetardedSystem: the certificates (LipSDP upper "
                "bounds, the Lyapunov-Krasovskii certificates of Assumptions 1, 2 and 4) need the structured form "
                f"x' = A0 x + sum_j A_j x(t - delta_j) + B u + E phi(C0 x + sum_j C_j x(t - delta_j)) (lure_system); "
                f"without it they are inconclusive.\n      Probing f: {note['summary']}"
            )
            if note["code"]:
                print(
                    "      Build the system with\n" + "\n".join("        " + line for line in note["code"].splitlines())
                )
    return code


def _report_options(args: argparse.Namespace) -> dict[str, Any]:
    return {"T": args.T, "n_random": args.random, "m_search": not args.no_m_search, "seed": args.seed}


def _print_reports(reports: dict[str, Any], paths: dict[str, dict[str, str]], as_json: bool) -> int:
    ok = all(r.ok for r in reports.values())
    if as_json:
        print(
            json.dumps(
                {
                    "ok": ok,
                    "reports": {
                        name: {
                            "status": r.data["simulation"]["status"],
                            "verdicts": r.data["verdicts"],
                            "files": paths[name],
                        }
                        for name, r in reports.items()
                    },
                },
                indent=2,
            )
        )
    else:
        for name, r in reports.items():
            v = r.data["verdicts"]
            print(
                f"{name:<14} {r.data['simulation']['status']:<14} {v['holds']} holds, {v['violated']} violated, "
                f"{v['inconclusive']} inconclusive -> {paths[name]['html']}"
            )
    return 0 if ok else 1


def _cmd_warmup(args: argparse.Namespace) -> int:
    from ..control.simulate import warmup

    rows = [{"example": n, "engine": e, "seconds": round(s, 3)} for n, e, s in warmup(args.only)]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(f"{r['example']:<14} {r['engine']:<9} {r['seconds']:.2f} s")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from ..report.build import build_report, report_steps

    if args.out is not None:
        _writable_dir("--out", args.out)
    example = load_example(args.design)
    out = args.out or _writable_dir("--out", os.path.join("reports", _slug(example.name)))
    bar = Progress(report_steps(example, not args.no_m_search), f"report {example.name}")
    report, paths = build_report(example, out, progress=bar, **_report_options(args))
    bar.close()
    return _print_reports({example.name: report}, {example.name: paths}, args.json)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from ..control.examples import PAPER_CASES
    from ..report.lanes import reproduce

    _writable_dir("--out", args.out)
    names = args.only or list(PAPER_CASES)
    reports = reproduce(args.out, names, jobs=args.jobs, **_report_options(args))
    paths = {
        name: {"html": os.path.join(args.out, name, "report.html"), "data": os.path.join(args.out, name, "data.json")}
        for name in names
    }
    return _print_reports(reports, paths, args.json)


def _cmd_proofs(args: argparse.Namespace) -> int:
    import importlib

    run = importlib.import_module("seqpred_verify._proofs.run")
    if any(a in ("-h", "--help") for a in args.args):
        print(
            "usage: seqpred-verify proofs [options of python -m proofs.run]\n\n"
            "Run the proof obligations (every step of the paper's proofs, checked) and write proofs/REPORT.md.\n"
            f"{_EPILOG}\n\nproofs: {_RULES['proofs']}\n\nThe options, as python -m proofs.run documents them:\n"
        )
        try:
            return int(run.main(["--help"]))
        except SystemExit as exc:
            return int(exc.code or 0)
    return int(run.main(args.args))


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..verify.sweep import SweepSpec, run_sweep

    figure = _figure_path(args.figure) if args.figure else None
    example = load_example(args.design)
    spec = SweepSpec(
        example,
        m=tuple(args.m),
        d=None if args.d is None else tuple(args.d),
        delta=(None,) if args.delta is None else tuple(args.delta),
        eps=None if args.eps is None else tuple(args.eps),
        gain=None if args.gain is None else tuple(args.gain),
        n_histories=args.N,
        seed=args.seed,
        T=args.T,
        h_max=args.h_max,
    )
    spec.points()  # every design of the grid is built lazily: check the grid's values before computing
    path = args.out or f"sweep-{_slug(example.name)}.jsonl"
    _results_file(path, spec)
    result = run_sweep(
        spec,
        path,
        executor=args.executor,
        workers=args.workers,
        dask_address=args.dask_address,
    )
    columns = result.minimal_m()
    ok = result.ok
    if figure:
        from ..report.figures import plot_sweep

        plot_sweep(result).figure.savefig(figure, dpi=120)
    if args.json:
        print(
            json.dumps(
                jsonable(
                    {
                        "ok": ok,
                        "results": result.path,
                        "computed": result.computed,
                        "notes": list(result.notes),
                        "columns": [c.__dict__ for c in columns],
                        "checks": [c.to_json() for c in result.checks()],
                    }
                ),
                indent=2,
            )
        )
    else:
        print(result.table())
        print(f"\n{result.computed} point(s) computed, {len(result.records) - result.computed} read from {result.path}")
        print(*(f"note: {n}" for n in result.notes), sep="\n", end="\n" if result.notes else "")
    return result.exit_code


# ------------------------------------------------------------------------------------------------ parser


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the epilog's line breaks (the exit codes) and shows defaults where an option has one."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default not in (None, False, argparse.SUPPRESS) and "default" not in text and action.option_strings:
            text += f" (default: {action.default})"
        return text


def _sub(
    sub: Any, name: str, helptext: str, description: str, func: Callable[[argparse.Namespace], int]
) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        name,
        help=helptext,
        description=description,
        epilog=f"{_EPILOG}\n\n{name}: {_RULES[name]}",
        formatter_class=_Formatter,
    )
    parser.set_defaults(func=func)
    return parser


def _add_examples(sub: Any) -> None:
    e = _sub(
        sub, "examples", "list the built-in cases", "List the built-in cases (their names are DESIGNs).", _cmd_examples
    )
    e.add_argument("--json", action="store_true", help=_JSON_HELP)


def _add_check(sub: Any) -> None:
    c = _sub(
        sub,
        "check",
        "check every assumption and certificate of a design",
        "Check every assumption and certificate of a design: holds / violated / inconclusive, each with its evidence.",
        _cmd_check,
    )
    c.add_argument("design", metavar="DESIGN", help=_DESIGN_HELP)
    c.add_argument("--seed", type=_SEED, default=0, help="seed of the sampled Lipschitz lower bounds")
    c.add_argument("--json", action="store_true", help=_JSON_HELP)


def _add_simulate(sub: Any) -> None:
    s = _sub(
        sub,
        "simulate",
        "simulate a design's closed loop from its initial data and judge the GAS evidence",
        "Simulate a design's closed loop from its case's initial data; report the GAS evidence (simulation "
        "supports, it does not certify) and the fitted decay rate of every predictor stage.",
        _cmd_simulate,
    )
    s.add_argument("design", metavar="DESIGN", help=_DESIGN_HELP)
    s.add_argument("--T", type=_POSITIVE, default=None, help="final time in seconds (default: the case's T)")
    s.add_argument("--h-max", type=_POSITIVE, default=0.01, help="largest integration step in seconds")
    s.add_argument("--json", action="store_true", help=_JSON_HELP)


def _report_arguments(r: argparse.ArgumentParser) -> None:
    """The options ``report`` and ``reproduce`` share, after their own."""
    r.add_argument("--T", type=_POSITIVE, default=None, help="horizon in seconds (default: the case's report_T)")
    r.add_argument("--random", type=_COUNT, default=12, help="random histories of the property runs")
    r.add_argument("--no-m-search", action="store_true", help="skip the scan for the empirical minimal m")
    r.add_argument("--seed", type=_SEED, default=0, help="seed of the random histories")
    r.add_argument("--json", action="store_true", help=_JSON_HELP)


def _add_report(sub: Any) -> None:
    r = _sub(
        sub,
        "report",
        "write a stability report of a design",
        "Write a stability report of a design: data.json, figures (PNG), report.md and a self-contained report.html.",
        _cmd_report,
    )
    r.add_argument("design", metavar="DESIGN", help=_DESIGN_HELP)
    r.add_argument("--out", default=None, help="output folder (default reports/NAME, NAME the case's name)")
    _report_arguments(r)


def _add_reproduce(sub: Any) -> None:
    r = _sub(
        sub,
        "reproduce",
        "write the paper's reports into OUT/<name>/",
        "Write the paper's stability reports (pendulum S1, S2, O1 of Section VI and Section V's scalar example).",
        _cmd_reproduce,
    )
    r.add_argument("--out", default="reports", help="root folder of the reports")
    r.add_argument("--only", nargs="+", choices=sorted(EXAMPLES), metavar="NAME", help="only these examples")
    r.add_argument(
        "--jobs",
        type=_COUNT,
        default=None,
        help="lanes building cases side by side: this process and JOBS - 1 spawned workers (default: the CPUs this "
        "process may use; 1: one after another in this process; the reports are the same bytes either way)",
    )
    _report_arguments(r)


def _add_sweep(sub: Any) -> None:
    sw = _sub(
        sub,
        "sweep",
        "sweep d, delta, eps and m: the empirical minimal m against the bounds (resumable)",
        "Sweep the input delay d, the state delay delta, the gain margin eps (or the gain) and m for a design; "
        "every point is appended to a JSON-lines results file, so an interrupted sweep resumes.",
        _cmd_sweep,
    )
    sw.add_argument("design", metavar="DESIGN", help=_DESIGN_HELP)
    sw.add_argument("--m", type=_COUNT, nargs="+", required=True, help="numbers of predictors (required)")
    sw.add_argument("--d", type=_POSITIVE, nargs="+", default=None, help="input delays (default: the design's)")
    sw.add_argument("--delta", type=_POSITIVE, nargs="+", default=None, help="state delays (default: the system's own)")
    coef = sw.add_mutually_exclusive_group()
    coef.add_argument(
        "--eps", type=_EPS, nargs="+", default=None, help="gain margins in (0, 1] (default: the design's)"
    )
    coef.add_argument("--gain", type=_POSITIVE, nargs="+", default=None, help="predictor gains (instead of --eps)")
    sw.add_argument("--N", type=_COUNT, default=8, help="random initial histories per point")
    sw.add_argument("--seed", type=_SEED, default=0, help="base seed of the histories")
    sw.add_argument("--T", type=_POSITIVE, default=None, help="horizon in seconds (default: 10 (d + tau + delta))")
    sw.add_argument("--h-max", type=_POSITIVE, default=0.01, help="largest integration step in seconds")
    sw.add_argument("--out", default=None, help="results file, resumed when it exists (default sweep-NAME.jsonl)")
    sw.add_argument(
        "--executor",
        choices=("process", "serial", "dask"),
        default="process",
        help="where points run: a local process pool, this process, or Dask",
    )
    sw.add_argument("--workers", type=_COUNT, default=2, help="processes or Dask workers")
    sw.add_argument("--dask-address", default=None, help="Dask scheduler address (default: a local cluster)")
    sw.add_argument(
        "--figure", default=None, help="write the stability maps to this image (any format Matplotlib writes)"
    )
    sw.add_argument("--json", action="store_true", help=_JSON_HELP)


def _add_warmup(sub: Any) -> None:
    w = _sub(
        sub,
        "warmup",
        "compile closed-loop kernels into the on-disk cache",
        "Compile the closed-loop kernels of the built-in examples (or of the designs given with --only, e.g. "
        "mymod:factory) into numba's on-disk cache (once per machine; a CI cache of that folder makes later runs "
        "start warm; a user design's traced kernel is then what simulate's engine 'auto' runs).",
        _cmd_warmup,
    )
    w.add_argument(
        "--only", nargs="+", metavar="DESIGN", help="only these: built-in names or module:factory / file.py:factory"
    )
    w.add_argument("--json", action="store_true", help=_JSON_HELP)


def _add_proofs(sub: Any) -> None:
    pr = _sub(
        sub,
        "proofs",
        "run the proof obligations (writes proofs/REPORT.md); options: see proofs --help",
        "Run the proof obligations; the options are those of python -m proofs.run.",
        _cmd_proofs,
    )
    pr.add_argument("args", nargs=argparse.REMAINDER, help="options of python -m proofs.run (--only, --list, ...)")


#: The sub-commands in the order ``--help`` lists them.
_COMMANDS = (
    _add_examples,
    _add_check,
    _add_simulate,
    _add_report,
    _add_reproduce,
    _add_sweep,
    _add_warmup,
    _add_proofs,
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="seqpred-verify",
        description="Verify delay-compensating controllers (chains of sequential predictors) for nonlinear retarded "
        "systems, after Yu & Lin: check a design's assumptions and certificates, simulate it, write stability "
        "reports, sweep parameters, run the paper's proof obligations.",
        epilog=_EPILOG + "\n\nper command: seqpred-verify COMMAND --help",
        formatter_class=_Formatter,
    )
    p.add_argument("--version", action="version", version=f"seqpred-verify {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (:data:`EXIT_CODES`).

    Called as the program (``argv`` None: ``seqpred-verify``, ``python -m seqpred_verify.cli``), it leaves every
    object out of the garbage collector's passes once the command is done (:func:`gc.freeze`): the process exits
    next, and its last collection would traverse every imported module's objects (0.8 s after a ``reproduce``,
    0.3 s frozen). Called with ``argv`` (tests, other programs), it does not.
    """
    as_program = argv is None
    try:
        return _run(argv)
    finally:
        if as_program:
            gc.freeze()


def _run(argv: Sequence[str] | None) -> int:
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) > 1 and argv[0] == "proofs":  # everything after `proofs` is proofs.run's, --help included
        args = argparse.Namespace(func=_cmd_proofs, args=argv[1:])
    else:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version (0) or a usage error (2)
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    try:
        with log_lines():
            return int(args.func(args))
    except SeqpredError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception:  # a bug, not the user's input: its own exit code, with the traceback to report it
        print(
            "internal error (a bug in seqpred-verify: please report it with the command line and this traceback):",
            file=sys.stderr,
        )
        traceback.print_exc()
        return 4
