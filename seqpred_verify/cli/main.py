"""The ``seqpred-verify`` command line.

Subcommands: ``examples``; ``check NAME|package.module:factory`` (every assumption and certificate of a
design); ``simulate NAME [--T seconds]``; ``report NAME [--out DIR]``; ``reproduce`` (the paper's reports
into ``reports/<name>/``); ``proofs`` (``proofs.run.main``); ``sweep NAME --m ...`` (the empirical minimal m
against the theorems' bounds, resumable: :mod:`seqpred_verify.verify.sweep`). ``--json`` prints one JSON document.

Exit codes: 0 success (every verdict holds, every simulation converged), 1 a check was violated or a
simulation failed, 2 bad usage or input, 3 inconclusive checks only (nothing violated). ``report`` and
``reproduce`` exit 0 when every report was written and the paper's data converged (their verdicts are
in the reports; ``check`` turns them into an exit code). ``sweep`` exits with ``SweepResult.exit_code``: 1 when
a point above a bound diverged for certain, else 3 when anything is left open, else 0.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.design import OutputFeedbackDesign, StateFeedbackDesign
from ..control.examples import EXAMPLES, Example, get_example
from ..errors import InputError, SeqpredError
from ..verdict import jsonable

__all__ = ["main"]


def _cmd_examples(args: argparse.Namespace) -> int:
    rows = []
    for name in EXAMPLES:
        ex = get_example(name)
        rows.append({"name": name, "title": ex.title, "reference": ex.reference, "T": ex.T})
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(f"{r['name']:<14} {r['title']}  [{r['reference']}]")
    return 0


def _simulate_record(name: str, T: float | None, h_max: float) -> dict[str, object]:
    from ..analysis.table import stage_table
    from ..control.simulate import simulate
    from ..report.build import stage_records
    from ..verify.gas import judge_gas

    ex = get_example(name)
    T = ex.T if T is None else T
    r = simulate(ex.design, ex.x_history, ex.z_history, T=T, h_max=h_max, save_derivative=True)
    norm = r.state_norm[0]
    ok = bool(r.success)
    # the rule of the reports: no blow-up, final/peak <= 1e-2 and a fitted decay (a power law allowed)
    gas = judge_gas(r, ex.x_history, ex.z_history, allow_power=True, final_ratio=1e-2)
    return {
        "example": name,
        "title": ex.title,
        "T": float(r.t[-1]),
        "h": r.raw.h,
        "status": "converged" if gas.passed else ("blew up" if not ok else "not converged"),
        "failures": list(gas.failures),
        "message": r.message,
        "final_state_norm": float(norm[-1]) if ok else float("nan"),
        "max_state_norm": float(np.nanmax(norm)),
        "final_prediction_error": float(np.linalg.norm(r.prediction_error[0, -1])) if ok else float("nan"),
        "stages": stage_records(stage_table(name, T=T, h_max=h_max)) if ok else [],
        "evidence": "simulation (supports, does not certify)",
    }


def _cmd_simulate(args: argparse.Namespace) -> int:
    rec = _simulate_record(args.name, args.T, args.h_max)
    if args.json:
        print(json.dumps(jsonable(rec), indent=2))
    else:
        for k, v in rec.items():
            if k != "stages":
                print(f"{k:>24}: {v}")
        for st in rec["stages"]:
            print(f"{st['name']:>24}: fitted rate {st['rate']:.4g} ({st['kind']}), exact {st['exact_rate']:.4g}")
    return 0 if rec["status"] == "converged" else 1


def load_design(spec: str) -> StateFeedbackDesign | OutputFeedbackDesign:
    """The design named by ``spec``: an example name, or ``package.module:factory`` (a callable returning a
    design or an :class:`~seqpred_verify.control.examples.Example`, called without arguments)."""
    if spec in EXAMPLES:
        return get_example(spec).design
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise InputError(
            "design",
            spec,
            f"must be an example name ({', '.join(sorted(EXAMPLES))}) or package.module:factory",
            "pass e.g. pendulum-s1 or mypkg.designs:make_design",
        )
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise InputError(
            "design",
            spec,
            f"could not be imported ({type(exc).__name__}: {exc})",
            "check the module path (it must be importable) and the factory name",
        ) from None
    made: Any = factory()
    made = made.design if isinstance(made, Example) else made
    if not isinstance(made, (StateFeedbackDesign, OutputFeedbackDesign)):
        raise InputError(
            "design",
            spec,
            f"factory returned {type(made).__name__}, not a design",
            "return state_feedback(...) or output_feedback(...) from the factory",
        )
    return made


def _cmd_check(args: argparse.Namespace) -> int:
    from ..report.build import check_record, design_checks, exit_code

    checks = design_checks(load_design(args.design), seed=args.seed)
    code = exit_code(checks)
    if args.json:
        print(
            json.dumps(
                {"design": args.design, "exit_code": code, "checks": [check_record(c) for c in checks]},
                indent=2,
                allow_nan=False,
            )
        )
    else:
        from ..verify.checks import summarize

        print(summarize(checks))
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


def _cmd_report(args: argparse.Namespace) -> int:
    import os

    from ..report.build import Progress, build_report

    out = args.out or os.path.join("reports", args.name)
    bar = Progress(5 + (0 if args.no_m_search else 2 * get_example(args.name).design.m), args.name)
    report, paths = build_report(args.name, out, progress=bar, **_report_options(args))
    bar.close()
    return _print_reports({args.name: report}, {args.name: paths}, args.json)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import os

    from ..report.build import PAPER_CASES, reproduce

    names = args.only or list(PAPER_CASES)
    reports = reproduce(args.out, names, **_report_options(args))
    paths = {
        name: {"html": os.path.join(args.out, name, "report.html"), "data": os.path.join(args.out, name, "data.json")}
        for name in names
    }
    return _print_reports(reports, paths, args.json)


def _cmd_proofs(args: argparse.Namespace) -> int:
    run = importlib.import_module("seqpred_verify._proofs.run")
    return int(run.main(args.args))


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..verify.sweep import SweepSpec, run_sweep

    spec = SweepSpec(
        args.name,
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
    result = run_sweep(
        spec,
        args.out or f"sweep-{args.name}.jsonl",
        executor=args.executor,
        workers=args.workers,
        dask_address=args.dask_address,
    )
    columns = result.minimal_m()
    ok = result.ok
    if args.figure:
        fig, _ = result.figure()
        fig.savefig(args.figure, dpi=120)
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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seqpred-verify", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("examples", help="list the built-in cases")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=_cmd_examples)
    s = sub.add_parser("simulate", help="simulate an example's closed loop from the paper's initial data")
    s.add_argument("name", choices=sorted(EXAMPLES))
    s.add_argument("--T", type=float, default=None, help="final time in seconds (default: the example's)")
    s.add_argument("--h-max", type=float, default=0.01, help="largest integration step (default 0.01)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_cmd_simulate)
    c = sub.add_parser("check", help="check every assumption and certificate of a design")
    c.add_argument("design", help="an example name or package.module:factory (returns a design)")
    c.add_argument("--seed", type=int, default=0, help="seed of the sampled bounds (default 0)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_cmd_check)
    for name, helptext, func in (
        ("report", "write a stability report for an example", _cmd_report),
        ("reproduce", "write the paper's reports into reports/<name>/", _cmd_reproduce),
    ):
        r = sub.add_parser(name, help=helptext)
        if name == "report":
            r.add_argument("name", choices=sorted(EXAMPLES))
            r.add_argument("--out", default=None, help="output folder (default reports/NAME)")
        else:
            r.add_argument("--out", default="reports", help="root folder (default reports)")
            r.add_argument("--only", nargs="+", choices=sorted(EXAMPLES), help="only these examples")
        r.add_argument("--T", type=float, default=None, help="horizon in seconds (default twice the example's)")
        r.add_argument("--random", type=int, default=12, help="random histories of the property runs (default 12)")
        r.add_argument("--no-m-search", action="store_true", help="skip the scan for the empirical minimum m")
        r.add_argument("--seed", type=int, default=0, help="seed of the random histories (default 0)")
        r.add_argument("--json", action="store_true")
        r.set_defaults(func=func)
    sw = sub.add_parser(
        "sweep",
        help="sweep d, delta, eps and m: the empirical minimal m against the bounds (resumable JSON-lines results)",
    )
    sw.add_argument("name", choices=sorted(EXAMPLES))
    sw.add_argument("--m", type=int, nargs="+", required=True, help="numbers of predictors")
    sw.add_argument("--d", type=float, nargs="+", default=None, help="input delays (default: the example's)")
    sw.add_argument("--delta", type=float, nargs="+", default=None, help="state delays (default: the system's)")
    coef = sw.add_mutually_exclusive_group()
    coef.add_argument("--eps", type=float, nargs="+", default=None, help="gain margins in (0, 1]")
    coef.add_argument("--gain", type=float, nargs="+", default=None, help="predictor gains")
    sw.add_argument("--N", type=int, default=8, help="random histories per point (default 8)")
    sw.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    sw.add_argument("--T", type=float, default=None, help="horizon (default 10 (d + tau + delta))")
    sw.add_argument("--h-max", type=float, default=0.01, help="largest integration step (default 0.01)")
    sw.add_argument("--out", default=None, help="results file (default sweep-NAME.jsonl; resumed when present)")
    sw.add_argument("--executor", choices=("process", "serial", "dask"), default="process")
    sw.add_argument("--workers", type=int, default=2, help="processes or Dask workers (default 2)")
    sw.add_argument("--dask-address", default=None, help="Dask scheduler address (default: a LocalCluster)")
    sw.add_argument("--figure", default=None, help="write the stability maps to this image file")
    sw.add_argument("--json", action="store_true")
    sw.set_defaults(func=_cmd_sweep)
    pr = sub.add_parser(
        "proofs",
        help="run the proof obligations (proofs.run.main; writes proofs/REPORT.md); "
        "further arguments go to proofs.run.main",
    )
    pr.set_defaults(func=_cmd_proofs)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    if extra and args.command != "proofs":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.args = extra
    try:
        return int(args.func(args))
    except SeqpredError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
