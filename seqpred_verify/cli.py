"""The ``seqpred-verify`` command line.

Exit codes: 0 success (every verdict holds, every simulation converged), 1 a check was violated or a
simulation failed, 2 bad usage or input, 3 inconclusive checks only (nothing violated).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from .errors import SeqpredError
from .examples import EXAMPLES, get_example
from .verdict import jsonable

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
    from .closedloop import simulate

    ex = get_example(name)
    T = ex.T if T is None else T
    r = simulate(ex.design, ex.x_history, ex.z_history, T=T, h_max=h_max)
    norm = r.state_norm[0]
    ok = bool(r.success)
    return {
        "example": name,
        "title": ex.title,
        "T": float(r.t[-1]),
        "h": r.raw.h,
        "status": "converged" if ok and norm[-1] < 1e-3 * max(norm.max(), 1e-300) else
                  ("blew up" if not ok else "not converged"),
        "message": r.message,
        "final_state_norm": float(norm[-1]) if ok else float("nan"),
        "max_state_norm": float(np.nanmax(norm)),
        "final_prediction_error": float(np.linalg.norm(r.prediction_error[0, -1])) if ok else float("nan"),
        "evidence": "simulation (supports, does not certify)",
    }


def _cmd_simulate(args: argparse.Namespace) -> int:
    rec = _simulate_record(args.name, args.T, args.h_max)
    if args.json:
        print(json.dumps(jsonable(rec), indent=2))
    else:
        for k, v in rec.items():
            print(f"{k:>24}: {v}")
    return 0 if rec["status"] == "converged" else 1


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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except SeqpredError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
