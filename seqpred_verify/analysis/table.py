"""The stage table: measured stage-error envelopes against the rates the proofs guarantee (issue 5).

For each stage of an example: the fitted envelope ``|e_i(t)| <= C exp(-r t)`` (:func:`fit_envelope`,
window ending where the error falls to ``significance`` times its estimated numerical error), the
rate Halanay's Lemma 1 guarantees from the proof's constants (``lambda / 2`` for the norm; printed and
corrected; "none" where ``a <= b``), the exact rate of the stage's linearised homogeneous dynamics
and of the cascade up to it (:func:`exact_stage_rates`), the number of samples violating the
proof's differential inequality (printed / corrected constants; ``+h`` counts violations of the
integrated Halanay bound of stage 1), and those violating the increment estimate (e1cs) / (eics) /
(ine1) / (ine2) that feeds it. ``late`` is the rate fitted on the second half of the window.

Command: ``python -m seqpred_verify.analysis.table [names...]`` (default: pendulum-s1, pendulum-s2,
pendulum-o1, scalar-cubic).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..control.examples import Example, get_example
from ..control.simulate import engine_for, simulate
from ..verdict import Check
from .envelope import EnvelopeFit, fit_envelope
from .stages import (
    EstimateCheck,
    ExactRates,
    InequalityCheck,
    StageErrors,
    check_increment_estimate,
    check_stage_inequality,
    exact_stage_rates,
    stage_errors,
)

__all__ = ["StageRow", "StageTable", "stage_table", "format_stage_table", "main", "DEFAULT_EXAMPLES"]

DEFAULT_EXAMPLES = ("pendulum-s1", "pendulum-s2", "pendulum-o1", "scalar-cubic")


@dataclass(frozen=True)
class StageRow:
    """One stage of the table (first batch member).

    Attributes
    ----------
    stage : int
    kind : str
        The envelope's kind (``"exponential"``, ``"power"``, ``"flat"``, ``"insufficient"``).
    C, rate, t_end : float
        Fitted envelope ``C exp(-rate t)`` on ``[defined_from, t_end]``.
    guaranteed_stated, guaranteed_corrected : float or None
        Halanay rate of ``|e_i|`` from the printed / corrected constants (None: ``a <= b``, or stage 0).
    exact, cascade : float
        Exact rate of the stage's linearised homogeneous dynamics, and the slowest over stages ``<= i``.
    violations_stated, violations_corrected : int or None
        Violating samples of the differential inequality (None for stage 0: no inequality).
    halanay_stated, halanay_corrected : int or None
        Violations of stage 1's integrated Halanay bound (None where it does not apply).
    increment_stated, increment_corrected : int or None
        Violating samples of the increment estimate (e1cs) / (eics) / (ine1) / (ine2).
    late_rate : float
        Envelope rate fitted on the second half of the window only (nearer the asymptotic rate).
    """

    stage: int
    kind: str
    C: float
    rate: float
    t_end: float
    guaranteed_stated: float | None
    guaranteed_corrected: float | None
    exact: float
    cascade: float
    violations_stated: int | None
    violations_corrected: int | None
    halanay_stated: int | None
    halanay_corrected: int | None
    increment_stated: int | None
    increment_corrected: int | None
    late_rate: float


@dataclass(frozen=True, eq=False)
class StageTable:
    """The stage table of one example.

    Attributes
    ----------
    example : str
    title : str
    rows : tuple of StageRow
    prediction : EnvelopeFit
        Envelope of ``|z_m(t) - x(t + d)|``.
    errors : StageErrors
    checks : tuple of InequalityCheck
        Stage-major, ``("stated", "corrected")`` per stage.
    estimates : tuple of EstimateCheck
        The increment estimates, in the same order.
    identity : Check
        (zm) / (zm2).
    T, h : float
        Horizon and step (the reference run used ``h / 2``).
    engine : str
        The engine of both runs (:func:`seqpred_verify.simulate`'s ``result.engine``).
    """

    example: str
    title: str
    rows: tuple[StageRow, ...]
    prediction: EnvelopeFit
    errors: StageErrors
    checks: tuple[InequalityCheck, ...]
    estimates: tuple[EstimateCheck, ...]
    identity: Check
    T: float
    h: float
    engine: str


def stage_table(
    example: str | Example,
    *,
    T: float | None = None,
    h_max: float = 0.01,
    significance: float = 10.0,
    engine: str | None = None,
) -> StageTable:
    """Simulate an example (and a half-step reference) and tabulate its stage errors.

    Parameters
    ----------
    example : str or Example
        A case, or a name known to :func:`seqpred_verify.control.examples.get_example`.
    T : float, optional
        Horizon (default: the example's).
    h_max : float
        Step bound of the main run; the reference run uses half its step.
    significance : float
        The envelope window ends where ``|e_i|`` falls to this many times its estimated numerical error.
    engine : str, optional
        The engine of both runs (:func:`seqpred_verify.simulate`); default: the design's
        :func:`~seqpred_verify.control.simulate.engine_for`, the same on every machine.

    Returns
    -------
    StageTable
    """
    ex = get_example(example) if isinstance(example, str) else example
    horizon = ex.T if T is None else T
    design = ex.design
    engine = engine_for(design, T=horizon, h_max=h_max) if engine is None else engine
    kw = dict(T=horizon, save_derivative=True, engine=engine)
    main = simulate(design, ex.x_history, ex.z_history, h_max=h_max, save_dt=h_max, **kw)  # type: ignore[arg-type]
    ref = simulate(design, ex.x_history, ex.z_history, h=main.raw.h / 2, save_dt=float(main.t[1]), **kw)  # type: ignore[arg-type]
    errors = stage_errors(main, ref)
    rates = exact_stage_rates(design)
    checks = tuple(
        check_stage_inequality(errors, design, i, kind)
        for i in range(1, design.m + 1)
        for kind in ("stated", "corrected")
    )
    estimates = tuple(
        check_increment_estimate(errors, design, i, kind)
        for i in range(1, design.m + 1)
        for kind in ("stated", "corrected")
    )
    by_stage = {(c.stage, c.kind): c for c in checks}
    increments = {(c.stage, c.kind): c.violations.count for c in estimates}
    rows = [_row(errors, i, significance, rates, by_stage, increments) for i in errors.stages]
    pred = np.linalg.norm(errors.prediction_error[0], axis=-1)
    prediction = fit_envelope(errors.prediction_t, pred, floor=significance * errors.prediction_error_estimate[0])
    return StageTable(
        ex.name, ex.title, tuple(rows), prediction, errors, checks, estimates, errors.identity, horizon, main.raw.h,
        main.engine,
    )  # fmt: skip


def _row(
    errors: StageErrors,
    i: int,
    significance: float,
    rates: ExactRates,
    by_stage: Mapping[tuple[int, Literal["stated", "corrected"]], InequalityCheck],
    increments: Mapping[tuple[int, Literal["stated", "corrected"]], int],
) -> StageRow:
    """Stage ``i``'s row: the fitted envelope (whole window and its later half) beside the guaranteed rates."""
    norm, floor = errors.norm(i)[0], significance * np.nan_to_num(errors.uncertainty(i)[0][0])
    fit = fit_envelope(errors.t, norm, floor=floor, t_min=errors.defined_from(i))
    late = (
        fit_envelope(errors.t, norm, floor=floor, t_min=0.5 * (float(fit.t_start) + float(fit.t_end)))
        if fit.valid
        else fit
    )
    stated, corrected = by_stage.get((i, "stated")), by_stage.get((i, "corrected"))
    return StageRow(
        stage=i,
        kind=str(fit.kind),
        C=float(fit.C),
        rate=float(fit.rate),
        t_end=float(fit.t_end),
        guaranteed_stated=stated.norm_rate if stated else None,
        guaranteed_corrected=corrected.norm_rate if corrected else None,
        exact=rates.rate(i),
        cascade=rates.cascade_rate(i),
        violations_stated=stated.violations.count if stated else None,
        violations_corrected=corrected.violations.count if corrected else None,
        halanay_stated=_count(stated),
        halanay_corrected=_count(corrected),
        increment_stated=increments.get((i, "stated")),
        increment_corrected=increments.get((i, "corrected")),
        late_rate=float(late.rate),
    )


def _count(check: InequalityCheck | None) -> int | None:
    if check is None or check.halanay_violations is None:
        return None
    return check.halanay_violations.count


def _rate(value: float | None) -> str:
    return "none" if value is None else f"{value:.4g}"


def _violations(plain: int | None, halanay: int | None) -> str:
    if plain is None:
        return "n/a"
    return f"{plain}" + ("" if halanay is None else f"+{halanay}h")


def format_stage_table(table: StageTable) -> str:
    """Render a :class:`StageTable` as fixed-width text."""
    head = (
        f"{'stage':>5} {'kind':>12} {'C':>10} {'fit rate':>9} {'late':>7} {'t_end':>6} {'guar.st':>8} "
        f"{'guar.co':>8} {'exact':>7} {'cascade':>7} {'viol.st':>8} {'viol.co':>8} {'incr.st':>7} {'incr.co':>7}"
    )
    lines = [
        f"== {table.example}: {table.title} (T = {table.T:g}, h = {table.h:g}, reference h/2, {table.engine} engine)",
        head,
    ]
    for r in table.rows:
        name = f"e~{r.stage}" if table.errors.kind == "output" else f"e{r.stage}"
        lines.append(
            f"{name:>5} {r.kind:>12} {r.C:>10.4g} {r.rate:>9.4g} {r.late_rate:>7.4g} {r.t_end:>6.4g} "
            f"{_rate(r.guaranteed_stated):>8} {_rate(r.guaranteed_corrected):>8} {r.exact:>7.4g} "
            f"{r.cascade:>7.4g} {_violations(r.violations_stated, r.halanay_stated):>8} "
            f"{_violations(r.violations_corrected, r.halanay_corrected):>8} "
            f"{_violations(r.increment_stated, None):>7} {_violations(r.increment_corrected, None):>7}"
        )
    p = table.prediction
    lines.append(
        f"{'pred':>5} {str(p.kind):>12} {float(p.C):>10.4g} {float(p.rate):>9.4g} {'':>7} "
        f"{float(p.t_end):>6.4g}   |z_m(t) - x(t + d)|"
    )
    lines.append(f"identity {table.identity.verdict}: {table.identity.message}")
    substituted = sorted({c.stage for c in table.checks if c.young != c.constants.young})
    if substituted:
        lines.append(
            f"stages {substituted[0]}..{substituted[-1]}: the proof's Young weight is <= 0 for at least one "
            "kind; the inequality was checked with eps/2 (see InequalityCheck.young)"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the stage table of each named example (default: :data:`DEFAULT_EXAMPLES`)."""
    names = (sys.argv[1:] if argv is None else argv) or list(DEFAULT_EXAMPLES)
    for name in names:
        print(format_stage_table(stage_table(name)))
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
