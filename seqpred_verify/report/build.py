"""Stability reports: collect the evidence for one design and write ``data.json``, figures, ``report.md``/``.html``.

A report gathers, for a case (an :class:`~seqpred_verify.control.examples.Example`: a design with its initial
data, built in or the user's own, :func:`~seqpred_verify.control.examples.load_example`):

* the closed loop from the case's initial data (transients and ``z_m(t)`` beside ``x(t + d)``; for the paper's
  cases these reproduce its Figs. 1-6), simulated with :func:`seqpred_verify.simulate`, drawn over the whole
  horizon with the system's state and input names and units;
* the stage errors (e1)/(ei) or (e0)/(ei') (:mod:`seqpred_verify.analysis.stages`), their fitted envelopes
  (:func:`~seqpred_verify.analysis.fit_envelope`), the exact rates of their linearisation (spectral
  abscissa) and the rates Halanay's inequality (Lemma 1) guarantees with the printed and the corrected
  constants (:mod:`seqpred_verify.control.theorems`), and the proofs' differential inequalities checked on the
  trajectory;
* every assumption's verdict (:func:`seqpred_verify.verify.checks.check_assumptions`), with the Lipschitz
  brackets and the stability certificates;
* the bounds on m as stated and corrected (``design.bounds``) and the empirical minimum m: the smallest
  m (scanned upwards from 1) for which the case's data and a few random histories show GAS evidence;
* property runs: a seeded batch of random histories, with nonzero predictor and observer histories.

Everything written to ``data.json`` is deterministic: fixed seeds, floats rounded to 12 significant
digits, sorted keys, no timestamps; its layout is the versioned schema ``schema.json`` (key
``schema_version``), checked by :func:`validate`. Simulations support, they do not certify: every
simulation-based verdict has ``certified=False``.
"""

from __future__ import annotations

import importlib.resources
import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from .._atomic import replace_folder
from .._progress import Progress
from .._validate import positive, positive_int
from .._version import __version__
from ..analysis import fit_envelope
from ..analysis.stages import exact_plant_rate, exact_stage_rates
from ..analysis.table import StageTable, stage_table
from ..control.design import OutputFeedbackDesign, StateFeedbackDesign, output_feedback, state_feedback
from ..control.examples import PAPER_CASES, Example, as_example, load_example
from ..errors import InputError
from ..model.history import ConstantHistory, History, concat_histories, random_histories, stack_histories
from ..model.system import RetardedSystem
from ..verdict import Check, VerdictValue, jsonable
from ..verify.gas import GasEvidence, describe_member, gas_evidence
from . import figures as fg
from .document import Report, ReportFigure
from .engines import REPORT_TRACED, report_engine
from .render import render_html, render_markdown

__all__ = [
    "SCHEMA_VERSION",
    "PAPER_CASES",
    "Progress",
    "ReportFigure",
    "Report",
    "collect",
    "write_report",
    "build_report",
    "design_checks",
    "linearisation_checks",
    "exponential",
    "CaseRuns",
    "case_runs",
    "finish",
    "check_record",
    "exit_code",
    "canonical_json",
    "load_schema",
    "validate",
    "with_m",
    "stage_records",
    "report_steps",
    "schema_errors",
    "canonical",
    "report_engine",
    "REPORT_TRACED",
]

SCHEMA_VERSION = "1.2.0"
"""1.1.0 added ``example.description``, ``source``, ``from_paper`` and ``signals`` (names and units); 1.2.0 the engine
of the simulations (``simulation.engine``: the case's run, the property runs and the stage table; ``engine`` of
each m tried by the scan). ``schema.json`` accepts 1.0.0 and 1.1.0 documents, which lack them."""
SIGNIFICANT = 12
DEFAULT_SEED = 0
"""The seed of :func:`collect` (random histories, sampled Lipschitz bounds) unless one is given."""
VOLATILE_KEYS = frozenset({"seconds"})
"""Evidence keys holding wall-clock times, left out of ``data.json`` (it must be byte-identical across runs)."""
FIGURE_KEYS = (
    "lower",
    "upper",
    "claimed",
    "rate",
    "exact_rate_linearised",
    "value_certified",
    "m_min_certified",
    "m",
    "lower_limit",
    "log10_C",
)
"""Evidence entries copied to the top level of a check record (:func:`check_record`)."""
_CRITICAL = 1e-8  # |rate| below this is 0 to the accuracy of the central-difference Jacobian (step 1e-6)
_FINAL_RATIO = {True: 1e-2, False: 1.0}  # GAS evidence: final/peak, exponential (True) or not (decay fit only)


# ------------------------------------------------------------------------------------------------ JSON


def _round(value: float) -> float | None:
    if not math.isfinite(value):
        return None
    return float(f"{value:.{SIGNIFICANT}g}") if value else 0.0


def canonical(value: Any) -> Any:
    """JSON-ready data with floats rounded to 12 significant digits and non-finite floats as None.

    Strings produced by :func:`~seqpred_verify.verdict.jsonable` for non-finite numbers (``"inf"``)
    are kept: they appear in check evidence (an uncertified upper bound is ``"inf"``). Wall-clock
    entries (keys in :data:`VOLATILE_KEYS`, e.g. a solver's ``seconds``) are dropped: they differ
    from run to run.
    """
    value = jsonable(value)
    if isinstance(value, dict):
        return {k: canonical(v) for k, v in value.items() if k not in VOLATILE_KEYS}
    if isinstance(value, list):
        return [canonical(v) for v in value]
    if isinstance(value, float):
        return _round(value)
    return value


def canonical_json(data: Any) -> str:
    """The canonical text of ``data``: rounded floats, sorted keys, two-space indent, final newline."""
    return json.dumps(canonical(data), indent=2, sort_keys=True, allow_nan=False, ensure_ascii=False) + "\n"


def load_schema() -> dict[str, Any]:
    """The JSON schema of ``data.json`` (package data ``seqpred_verify/report/schema.json``)."""
    text = importlib.resources.files("seqpred_verify.report").joinpath("schema.json").read_text(encoding="utf-8")
    return json.loads(text)


_TYPES: dict[str, Callable[[Any], bool]] = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
}


def schema_errors(
    value: Any, schema: Mapping[str, Any], path: str = "$", root: Mapping[str, Any] | None = None
) -> list[str]:
    """The built-in validator: errors of ``value`` against the subset of JSON Schema (2020-12) that
    ``schema.json`` uses: ``$ref`` to ``#/$defs``, ``type``, ``enum``, ``const``, ``minimum``, ``minLength``,
    ``pattern``, ``required``, ``properties``, ``additionalProperties`` and ``items``."""
    root = schema if root is None else root
    if "$ref" in schema:
        return schema_errors(value, root["$defs"][schema["$ref"].removeprefix("#/$defs/")], path, root)
    types = schema.get("type")
    if types is not None:
        allowed = [types] if isinstance(types, str) else list(types)
        if not any(_TYPES[t](value) for t in allowed):
            return [f"{path}: {type(value).__name__} is not of type {allowed}"]
    out = _scalar_errors(value, schema, path)
    if isinstance(value, dict):
        out += _object_errors(value, schema, path, root)
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            out += schema_errors(item, schema["items"], f"{path}[{i}]", root)
    return out


def _scalar_errors(value: Any, schema: Mapping[str, Any], path: str) -> list[str]:
    """``enum``, ``const``, ``minimum``, ``minLength`` and ``pattern`` of :func:`schema_errors`."""
    out: list[str] = []
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{path}: {value!r} is not one of {schema['enum']}")
    if "const" in schema and value != schema["const"]:
        out.append(f"{path}: {value!r} != {schema['const']!r}")
    if "minimum" in schema and _TYPES["number"](value) and value < schema["minimum"]:
        out.append(f"{path}: {value} < minimum {schema['minimum']}")
    if isinstance(value, str):
        if len(value) < schema.get("minLength", 0):
            out.append(f"{path}: shorter than {schema['minLength']}")
        if "pattern" in schema and re.search(schema["pattern"], value) is None:
            out.append(f"{path}: {value!r} does not match {schema['pattern']!r}")
    return out


def _object_errors(value: dict[str, Any], schema: Mapping[str, Any], path: str, root: Mapping[str, Any]) -> list[str]:
    """``required``, ``properties`` and ``additionalProperties`` of :func:`schema_errors`."""
    out = [f"{path}: missing required key {key!r}" for key in schema.get("required", ()) if key not in value]
    props = schema.get("properties", {})
    extra = schema.get("additionalProperties", True)
    for key, item in value.items():
        if key in props:
            out += schema_errors(item, props[key], f"{path}.{key}", root)
        elif extra is False:
            out.append(f"{path}: unexpected key {key!r}")
        elif isinstance(extra, dict):
            out += schema_errors(item, extra, f"{path}.{key}", root)
    return out


def validate(data: Any, schema: Mapping[str, Any] | None = None) -> list[str]:
    """Validate ``data`` against ``schema.json``; returns the error messages (empty when valid).

    Uses the ``jsonschema`` package when it is installed, else the small validator above (the subset of
    JSON Schema that ``schema.json`` uses).
    """
    schema = load_schema() if schema is None else schema
    try:
        import jsonschema
    except ImportError:
        return schema_errors(data, schema, "$", schema)
    validator = jsonschema.Draft202012Validator(schema)
    return [f"$.{'.'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(data)]


# ------------------------------------------------------------------------------------------------ checks


def check_record(check: Check) -> dict[str, Any]:
    """A flat record of a check: ``id``, ``verdict``, ``certified``, ``margin``, ``message`` and its figures
    (the evidence entries named in :data:`FIGURE_KEYS`: Lipschitz ``lower``/``upper``, certificate ``rate``)."""
    record: dict[str, Any] = {
        "id": check.id,
        "verdict": check.verdict,
        "certified": check.certified,
        "margin": jsonable(check.margin),
        "message": check.message,
    }
    for key in FIGURE_KEYS:
        if key in check.evidence:
            record[key] = jsonable(check.evidence[key])
    return record


def exit_code(checks: Sequence[Check]) -> int:
    """The command line's code for a set of verdicts: 1 if one is violated, 3 if some are inconclusive, else 0."""
    verdicts = {c.verdict for c in checks}
    return 1 if "violated" in verdicts else (3 if "inconclusive" in verdicts else 0)


def linearisation_checks(design: StateFeedbackDesign | OutputFeedbackDesign) -> tuple[Check, ...]:
    """Exact decay of the linearised dynamics: the delay-free loop, the observer error and the predictor stages
    (:func:`~seqpred_verify.analysis.stages.exact_stage_rates`)."""
    rates = exact_stage_rates(design)
    parts = [
        ("linearisation.plant", "delay-free closed loop (s2)", exact_plant_rate(design)),
        ("linearisation.predictor", "predictor stages (e1)/(ei)", rates.predictor),
    ]
    if rates.observer is not None:
        parts.insert(1, ("linearisation.observer", "observer error (de0)", rates.observer))
    out = []
    for cid, what, res in parts:
        rate = res.decay_rate
        verdict: VerdictValue
        if not res.converged:
            verdict, msg = "inconclusive", f"{what}: the spectral abscissa did not converge ({res.message})"
        elif rate > _CRITICAL:
            verdict, msg = "holds", f"{what}: the linearisation at 0 decays at the exact rate {rate:.6g}"
        elif rate < -_CRITICAL:
            verdict, msg = "violated", f"{what}: the linearisation at 0 grows at rate {-rate:.6g} (unstable)"
        else:
            verdict, msg = (
                "inconclusive",
                (
                    f"{what}: the linearisation is critical (|rate| = {abs(rate):.2g} <= "
                    f"{_CRITICAL:g}, below the accuracy of the difference Jacobian); it "
                    "decides nothing"
                ),
            )
        out.append(
            Check(
                cid,
                verdict,
                msg + " (spectral abscissa; numerical, not a certificate).",
                certified=False,
                margin=rate,
                evidence={
                    "rate": rate,
                    "rightmost": [[z.real, z.imag] for z in res.rightmost],
                    "converged": res.converged,
                },
            )
        )
    return tuple(out)


def design_checks(design: StateFeedbackDesign | OutputFeedbackDesign, *, seed: int = 0) -> tuple[Check, ...]:
    """Every static check of a design: the assumptions (:func:`~seqpred_verify.verify.checks.check_assumptions`)
    and the exact rates of the linearised stage dynamics."""
    if not isinstance(design, (StateFeedbackDesign, OutputFeedbackDesign)):
        raise InputError(
            "design",
            design,
            "must be a StateFeedbackDesign or OutputFeedbackDesign",
            "build it with state_feedback(...) or output_feedback(...)",
        )
    from ..verify.checks import check_assumptions  # here: a report's runs do without it (and scipy.optimize: 0.27 s)

    return tuple(check_assumptions(design, seed=seed)) + linearisation_checks(design)


# ------------------------------------------------------------------------------------------------ histories


def with_m(design: StateFeedbackDesign | OutputFeedbackDesign, m: int) -> StateFeedbackDesign | OutputFeedbackDesign:
    """The same design with ``m`` predictors (same gain, constants and delays; bounds re-evaluated)."""
    m = positive_int("m", m)
    if isinstance(design, StateFeedbackDesign):  # (the type, not design.kind: mypy needs it for L_f)
        return state_feedback(design.system, design.controller, d=design.d, L_f=design.L_f, eps=design.eps, m=m)
    return output_feedback(
        design.system,
        design.controller,
        design.observer,
        d=design.d,
        tau=design.tau,
        L_F=design.L_F,
        L_h=design.L_h,
        eps=design.eps,
        m=m,
    )


def _z_blocks(z_history: History, design: StateFeedbackDesign | OutputFeedbackDesign) -> History:
    """The example's predictor history as ``blocks * n`` components (one copy per block)."""
    n = design.system.n
    if z_history.n == n:
        return concat_histories([z_history] * design.blocks)
    return z_history


# ------------------------------------------------------------------------------------------------ collection


def _parameters(design: StateFeedbackDesign | OutputFeedbackDesign) -> dict[str, Any]:
    system = design.system
    common = {
        "kind": design.kind,
        "d": design.d,
        "delays": list(system.delays),
        "m": design.m,
        "gain": design.gain,
        "eps": design.eps,
        "spacing": design.spacing,
        "n": system.n,
        "p": system.p,
        "system": system.name,
        "controller": design.controller.name,
    }
    if isinstance(design, StateFeedbackDesign):
        return common | {"tau": 0.0, "L_f": design.L_f}
    return common | {"tau": design.tau, "L_F": design.L_F, "L_h": design.L_h, "observer": design.observer.name}


def _signals(system: RetardedSystem) -> dict[str, list[dict[str, str]]]:
    """The names and units of the states, inputs and outputs (``data.json``'s ``example.signals``)."""
    return {
        kind: [{"name": name, "unit": unit} for name, unit in zip(names, units, strict=True)]
        for kind, names, units in (
            ("states", system.state_names, system.state_units),
            ("inputs", system.input_names, system.input_units),
            ("outputs", system.output_names, system.output_units),
        )
    }


def _describe(history: History) -> str:
    """``(1, 0)`` for a constant history (the paper's data), else :func:`~seqpred_verify.verify.gas.describe_member`."""
    if isinstance(history, ConstantHistory) and history.batch == 1:
        return "(" + ", ".join(f"{v:g}" for v in np.asarray(history.value, dtype=float).ravel()) + ")"
    return describe_member(history, 0)


def _data_words(example: Example) -> str:
    """How the report names the initial data: the paper's for the paper's cases, else the case's own."""
    return "the paper's initial data" if example.from_paper else "the case's initial data"


def _caption(example: Example, T: float, h: float) -> str:
    p = _parameters(example.design)
    delta = ", ".join(f"{v:g}" for v in p["delays"]) or "none"
    consts = (
        f"L_f = {p['L_f']:g}" if p["kind"] == "state" else f"L_F = {p['L_F']:g}, L_h = {p['L_h']:g}, tau = {p['tau']:g}"
    )
    return (
        f"d = {p['d']:g}, delta = {delta}, m = {p['m']}, gain {p['gain']:g}, {consts}; "
        f"x(s) = {_describe(example.x_history)}, predictors {_describe(example.z_history)} on [-r, 0]; "
        f"RK4, h = {h:g} s, T = {T:g} s ({example.reference})."
    )


def _envelope_record(t: np.ndarray, norm: np.ndarray, t_min: float) -> dict[str, Any]:
    fit = fit_envelope(t, norm, t_min=t_min)
    return {
        "rate": float(fit.rate),
        "C": float(fit.C),
        "kind": str(fit.kind),
        "power_exponent": float(fit.power_exponent),
        "t_start": float(fit.t_start),
        "t_end": float(fit.t_end),
        "tightness": float(fit.tightness),
        "message": str(fit.message),
    }


def stage_records(table: StageTable) -> list[dict[str, Any]]:
    """One record per row of :func:`~seqpred_verify.analysis.table.stage_table` (``index`` 0 is the observer).

    ``rate`` is the fitted envelope's (simulation), ``exact_rate`` the cascade's exact linearised rate (the
    slowest homogeneous rate of stages ``<= i``), ``guaranteed_*`` Halanay's rate of the stage's inequality
    with the printed / corrected constants (None where ``a <= b``), ``violations_*`` the violating samples
    of that inequality on the trajectory.
    """
    return [
        {
            "index": r.stage,
            "name": "observer" if r.stage == 0 else f"stage {r.stage}",
            "kind": r.kind,
            "C": r.C,
            "rate": r.rate,
            "t_end": r.t_end,
            "exact_rate": r.cascade,
            "exact_homogeneous_rate": r.exact,
            "guaranteed_printed": r.guaranteed_stated,
            "guaranteed_corrected": r.guaranteed_corrected,
            "violations_printed": r.violations_stated,
            "violations_corrected": r.violations_corrected,
        }
        for r in table.rows
    ]


def _inequalities(table: StageTable) -> list[dict[str, Any]]:
    """The proofs' differential inequalities held against the trajectory, and the identity (zm) / (zm2)."""
    inequalities = [
        {
            "stage": q.stage,
            "kind": q.kind,
            "label": q.constants.label,
            "a": q.constants.a,
            "b": q.constants.b,
            "window": q.constants.window,
            "valid": q.constants.valid,
            "guaranteed_rate": q.norm_rate,
            "violations": q.violations.count,
            **check_record(q.check),
        }
        for q in table.checks
    ]
    inequalities.append({"stage": None, "kind": "identity", **check_record(table.identity)})
    return inequalities


def _gas(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    x_history: History,
    z_history: History,
    T: float,
    exponential: bool,
    h_max: float,
) -> GasEvidence:
    return gas_evidence(
        design,
        x_history,
        z_history,
        T=T,
        allow_power=not exponential,
        final_ratio=_FINAL_RATIO[exponential],
        h_max=h_max,
        save_derivative=True,
        engine=report_engine(design, T, h_max),
    )


def _worst(signal_rates: np.ndarray, kinds: np.ndarray) -> float | None:
    rates = np.where(kinds == "exponential", signal_rates, np.nan)
    return float(np.nanmin(rates)) if np.isfinite(rates).any() else None


def _empirical_m(
    example: Example,
    T: float,
    exponential: bool,
    h_max: float,
    seed: int,
    n_random: int,
    m_max: int,
    progress: Progress,
) -> dict[str, Any]:
    """Scan m = 1, 2, ... for the first m whose loop shows GAS evidence from the case's data and random data."""
    design, n = example.design, example.design.system.n
    rng = np.random.default_rng(seed + 1)
    window = design.window
    xs = stack_histories([example.x_history, random_histories(rng, n_random, n, window, 1.0)])
    zs = random_histories(rng, n_random, n, window, 0.5)
    tried = []
    found = None
    for m in range(1, m_max + 1):
        progress.step(f"m-scan m = {m}")
        candidate = with_m(design, m)
        paper_z = _z_blocks(example.z_history, candidate)
        z = stack_histories([paper_z, concat_histories([zs] * candidate.blocks)])
        ev = _gas(candidate, xs, z, T, exponential, h_max)
        plant = ev.signal("plant")
        tried.append(
            {
                "m": m,
                "engine": ev.result.engine,
                "converged": bool(ev.passed),
                "plant_converged": int(plant.passed.sum()),
                "members": int(plant.passed.size),
                "worst_plant_rate": _worst(plant.fit.rate, plant.fit.kind),
            }
        )
        if ev.passed:
            found = m
            if m < m_max:  # the rest of the scan is not needed: the display completes here
                progress.step(f"m-scan done: m_min = {m}", advance=m_max - m)
            break
    return {
        "m_min": found,
        "m_max_tried": tried[-1]["m"] if tried else 0,
        "tried": tried,
        "random_histories": n_random,
        "seed": seed + 1,
        "criterion": f"smallest m (scanned from 1) for which {_data_words(example)} and the random histories show "
        "GAS evidence for the plant and every stage (seqpred_verify.verify.gas.gas_evidence)",
    }


def _certified_rates(checks: Sequence[Check], table: StageTable) -> list[float | None]:
    """Per stage of ``table``, the rate the cascade certifies for it: the smallest certified block rate of the stages
    up to it (``stage.certificate``; stage 0 is the observer block), as the exact column is the cascade's."""
    ev = next((c.evidence for c in checks if c.id == "stage.certificate"), {})
    rate = {name: b["rate"] if isinstance(b, dict) and b.get("verdict") == "holds" else None for name, b in ev.items()}
    out: list[float | None] = []
    for r in table.rows:
        vals = [rate.get("observer" if r.stage == 0 else "stage")]
        vals += [rate.get("observer")] if r.stage > 0 and "observer" in rate else []
        known = [v for v in vals if v is not None]
        out.append(min(known) if len(known) == len(vals) else None)
    return out


def _figure(fid: str, title: str, caption: str, number: int | None, plot: fg.Plot) -> ReportFigure:
    return ReportFigure(fid, f"fig_{fid}.png", title, caption, number, fg.png_bytes(plot.figure))


def _prefix(number: int | None) -> str:
    return f"Fig. {number} (paper): " if number else ""


def _case_figures(example: Example, ev: GasEvidence, *, T: float, seed: int) -> tuple[ReportFigure, ...]:
    """The transient, prediction and property figures (member 0 of ``ev.result`` is the case's data, members 1..
    the property runs): the report's figures that do not need its checks."""
    result = ev.result
    fig_a, fig_b = example.paper_figures or (None, None)
    caption = _caption(example, T, result.raw.h)
    count = result.x.shape[0] - 1
    d = example.design.d
    return (
        _figure(
            "transient",
            "Transient response x(t), u(t)",
            caption,
            fig_a,
            fg.plot_transient(result, title=f"{_prefix(fig_a)}transient response, {example.name}"),
        ),
        _figure(
            "prediction",
            f"Prediction z_m(t) beside x(t + {d:g})",
            caption,
            fig_b,
            fg.plot_prediction(result, title=f"{_prefix(fig_b)}prediction z_m(t) and x(t + {d:g}), {example.name}"),
        ),
        _figure(
            "property",
            "Random initial histories",
            f"{count} random histories (seed {seed}), T = {T:g} s; {example.reference}.",
            None,
            fg.plot_property_runs(ev, members=range(1, count + 1), title=f"Property runs, {example.name}"),
        ),
    )


def _stage_figure(runs: CaseRuns, checks: Sequence[Check]) -> ReportFigure:
    """The stage figure: the stage errors with the rates the checks' cascade certificate certifies."""
    ex, table = runs.example, runs.table
    return _figure(
        "stages",
        "Stage errors (log scale) and decay rates",
        _caption(ex, runs.T, runs.evidence.result.raw.h),
        None,
        fg.plot_stage_envelopes(
            table, title=f"Stage errors and rates, {ex.name}", certified=_certified_rates(checks, table)
        ),
    )


def _property_runs(
    ev: GasEvidence, xs: History, zs: History, *, seed: int, T: float
) -> tuple[dict[str, Any], np.ndarray]:
    """Summary of the random members (1..) of a GAS-evidence batch, and their pass flags."""
    signals = ev.signals
    passed = np.all([s.passed[1:] for s in signals], axis=0)
    failures = [
        f"{s.name}, random history {b}: {s.reasons[b]}; x history {describe_member(xs, int(b))}; "
        f"z history {describe_member(zs, int(b))}"
        for s in signals
        for b in np.flatnonzero(~s.passed[1:]) + 1
    ]
    plant = signals[0]
    stages = signals[1:]
    record = {
        "count": int(passed.size),
        "seed": seed,
        "T": T,
        "passed": int(passed.sum()),
        "failed": int((~passed).sum()),
        "worst_plant_rate": _worst(plant.fit.rate[1:], plant.fit.kind[1:]),
        "worst_stage_rate": _worst(
            np.concatenate([s.fit.rate[1:] for s in stages]), np.concatenate([s.fit.kind[1:] for s in stages])
        )
        if stages
        else None,
        "failures": failures[:5],
        "failure_count": len(failures),
        "histories": "x: random Fourier histories (mean of magnitude 0.1..1, two harmonics up to 0.3); every "
        "predictor and observer block: independent ones of half that size (all nonzero)",
        "checks": [check_record(c) for c in ev.checks],
    }
    return record, passed


def report_steps(example: Example, m_search: bool = True) -> int:
    """Steps of a report's progress display: checks, simulation, stages, figures, data, and the m-scan."""
    return 5 + (2 * example.design.m if m_search else 0)


def _case_and_random_histories(example: Example, n_random: int, seed: int) -> tuple[History, History]:
    """The plant and predictor (observer) histories of a report's runs: the case's data first, then ``n_random``
    random ones (x, every predictor and the observer nonzero), seeded by ``seed``."""
    design, n = example.design, example.design.system.n
    rng = np.random.default_rng(seed)
    xs = stack_histories([example.x_history, random_histories(rng, n_random, n, design.window, 1.0)])
    blocks = [random_histories(rng, n_random, n, design.window, 0.5) for _ in range(design.blocks)]
    zs = stack_histories([_z_blocks(example.z_history, design), concat_histories(blocks)])
    return xs, zs


def _simulation_record(ev: GasEvidence, exponential: bool, t_min: float) -> dict[str, Any]:
    """The ``simulation`` entry of ``data.json``: the case's run (batch member 0) and its GAS judgement."""
    result = ev.result
    norm = result.state_norm[0]
    case_ok = bool(all(sig.passed[0] for sig in ev.signals))
    return {
        "T": float(result.t[-1]),
        "h": result.raw.h,
        "samples": int(result.t.size),
        "message": result.message,
        "engine": result.engine,
        "status": "converged" if case_ok else ("blew up" if result.blown_up[0] else "not converged"),
        "final_state_norm": float(norm[-1]),
        "max_state_norm": float(np.nanmax(norm)),
        "final_prediction_error": float(np.linalg.norm(result.prediction_error[0, -1])),
        "plant_envelope": _envelope_record(result.t, norm, t_min),
        "criterion": f"GAS evidence (seqpred_verify.verify.gas.gas_evidence): no blow-up, final/peak <= "
        f"{_FINAL_RATIO[exponential]:g}, a fitted decay "
        f"({'exponential' if exponential else 'exponential or power-law'}) of the plant and every stage",
        "evidence": "simulation (supports, does not certify)",
    }


def _example_record(example: Example) -> dict[str, Any]:
    """The ``example`` entry of ``data.json``: what the case is, where it comes from, its data and signals."""
    design, system = example.design, example.design.system
    return {
        "name": example.name,
        "title": example.title,
        "description": example.description,
        "reference": example.reference,
        "source": example.source,
        "from_paper": example.from_paper,
        "notes": list(example.notes),
        "parameters": _parameters(design),
        "initial_data": {"x": _describe(example.x_history), "z": _describe(example.z_history)},
        "units": system.units_summary,
        "signals": _signals(system),
    }


def _is_certificate(check_id: str) -> bool:
    """Whether a check id is one the report lists with the certificates."""
    prefixes = ("assumption1", "assumption2", "assumption4", "linearisation.")
    return check_id.startswith(prefixes) or check_id in ("gas.certificate", "stage.certificate", "m.certified")


def collect(
    example: str | Example | StateFeedbackDesign | OutputFeedbackDesign,
    *,
    T: float | None = None,
    n_random: int = 12,
    seed: int = DEFAULT_SEED,
    m_search: bool = True,
    m_search_random: int = 3,
    h_max: float = 0.01,
    progress: Progress | None = None,
    checks: Sequence[Check] | None = None,
) -> Report:
    """Collect a report for a case (module docstring for the contents).

    Parameters
    ----------
    example : Example, str or design
        The case: an :class:`~seqpred_verify.control.examples.Example` (a design with its initial data and
        the words the report uses), a spec for :func:`~seqpred_verify.control.examples.load_example` (a built-in
        name or ``module:factory``), or a bare design (default initial data, noted in the report).
    T : float, optional
        Horizon in seconds; default the case's ``report_T`` (twice its ``T`` unless it says otherwise).
    n_random : int
        Random histories of the property runs (x, predictors and observer all nonzero), seed ``seed``.
    seed : int
        Seed of the random histories (and of the sampled Lipschitz bounds).
    m_search : bool
        Scan for the empirical minimum m (up to twice the design's m).
    m_search_random : int
        Random histories in each step of the scan (besides the case's data).
    h_max : float
        Largest integration step.
    progress : Progress, optional
        Progress display with :func:`report_steps` steps (default: silent).
    checks : sequence of Check, optional
        The design's checks when they were computed already (:func:`design_checks` of the case's design with
        ``seed``; :func:`~seqpred_verify.report.lanes.reproduce` computes them in another process); default: computed
        here.

    Returns
    -------
    Report
    """
    example = load_example(example) if isinstance(example, str) else as_example(example)
    T, n_random = _sizes(example, T, n_random)  # bad input fails before the checks are computed
    progress = progress or Progress(report_steps(example, m_search), example.name, enabled=False)
    progress.step("checks")
    checks = design_checks(example.design, seed=seed) if checks is None else tuple(checks)
    runs = case_runs(
        example, exponential=exponential(checks), progress=progress, T=T, n_random=n_random, seed=seed,
        m_search=m_search, m_search_random=m_search_random, h_max=h_max,
    )  # fmt: skip
    return finish(runs, checks, progress)


def _sizes(example: Example, T: float | None, n_random: int) -> tuple[float, int]:
    """The horizon (default the case's ``report_T``) and the number of random histories of a report, checked."""
    return (example.report_T if T is None else positive("T", T)), positive_int("n_random", n_random)


def exponential(checks: Sequence[Check]) -> bool:
    """Whether the linearisation checks (:func:`linearisation_checks`) among ``checks`` all hold: the reports' GAS
    evidence then asks for an exponential decay, else a power law is allowed."""
    return all(c.verdict == "holds" for c in checks if c.id.startswith("linearisation."))


@dataclass(frozen=True, eq=False)
class CaseRuns:
    """The first half of a report (:func:`case_runs`): what it computes before its checks are needed.

    Attributes
    ----------
    example : Example
    T : float
        The horizon of the runs.
    seed : int
    evidence : GasEvidence
        The case's data (member 0) and the property runs.
    table : StageTable
    records : dict
        ``data.json``'s ``simulation``, ``stages``, ``inequalities``, ``property_runs`` and ``empirical`` entries.
    figures : tuple of ReportFigure
        The transient, prediction and property figures.
    """

    example: Example
    T: float
    seed: int
    evidence: GasEvidence
    table: StageTable
    records: dict[str, Any]
    figures: tuple[ReportFigure, ...]


def case_runs(
    example: Example,
    *,
    exponential: bool,
    progress: Progress,
    T: float | None = None,
    n_random: int = 12,
    seed: int = DEFAULT_SEED,
    m_search: bool = True,
    m_search_random: int = 3,
    h_max: float = 0.01,
) -> CaseRuns:
    """The first half of :func:`collect` (the arguments as there): the simulations of the case's data and of the
    property runs, the stage table, the m-scan and the figures that do not need the checks.

    ``exponential`` is :func:`exponential` of the case's checks; its linearisation checks decide it
    (:func:`linearisation_checks`), so that :func:`~seqpred_verify.report.lanes.reproduce` runs this half while
    another process computes the rest of the checks.
    """
    T, n_random = _sizes(example, T, n_random)
    design = example.design
    progress.step("simulate the case's data and the property runs")
    xs, zs = _case_and_random_histories(example, n_random, seed)
    ev = _gas(design, xs, zs, T, exponential, h_max)

    progress.step("stage errors and rates")
    table = stage_table(example, T=T, h_max=h_max, engine=report_engine(design, T, h_max))
    records: dict[str, Any] = {
        "simulation": _simulation_record(ev, exponential, design.d + design.tau),
        "stages": stage_records(table),
        "inequalities": _inequalities(table),
        "property_runs": _property_runs(ev, xs, zs, seed=seed, T=T)[0],
    }
    arguments = (example, T, exponential, h_max, seed, m_search_random, 2 * design.m, progress)
    records["empirical"] = _empirical_m(*arguments) if m_search else None

    progress.step("figures")
    return CaseRuns(example, T, seed, ev, table, records, _case_figures(example, ev, T=T, seed=seed))


def finish(runs: CaseRuns, checks: Sequence[Check], progress: Progress) -> Report:
    """The second half of :func:`collect`: the stage figure (it draws the certified rates) and ``data.json``'s
    document from the case's ``runs`` and its ``checks`` (:func:`design_checks`)."""
    example, design, records = runs.example, runs.example.design, runs.records
    transient, prediction, prop = runs.figures
    figs = (transient, prediction, _stage_figure(runs, checks), prop)
    progress.step("data")
    data = {
        "schema_version": SCHEMA_VERSION,
        "package_version": __version__,
        "example": _example_record(example),
        "simulation": records["simulation"],
        "stages": records["stages"],
        "inequalities": records["inequalities"],
        "checks": [c.to_json() for c in checks],
        "lipschitz": [check_record(c) for c in checks if c.id.startswith("lipschitz.")],
        "certificates": [check_record(c) for c in checks if _is_certificate(c.id)],
        "verdicts": {v: sum(c.verdict == v for c in checks) for v in ("holds", "violated", "inconclusive")},
        "bounds": {"design": [b.to_json() for b in design.bounds], "empirical": records["empirical"]},
        "property_runs": records["property_runs"],
        "figures": [{k: getattr(f, k) for k in ("id", "file", "title", "caption", "paper_figure")} for f in figs],
    }
    return Report(example.name, _validated(data), figs)


def _validated(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` in canonical form, checked against ``schema.json`` (a mismatch is a bug here, not bad input) by the
    built-in validator (:func:`schema_errors`: 7 ms for pendulum-o1's document; the ``jsonschema`` package, which
    tests/test_report.py holds against it, takes 0.22 s on its first call in a process and 0.05 s after)."""
    data = canonical(data)
    problems = schema_errors(data, load_schema())
    if problems:
        raise RuntimeError(f"data.json does not match schema {SCHEMA_VERSION}: {problems[:5]}")
    return data


# ------------------------------------------------------------------------------------------------ writing


def _report_file(name: str) -> bool:
    """A file name of a report (``data.json``, ``report.md``, ``report.html``, ``fig_*.png``)."""
    return name in ("data.json", "report.md", "report.html") or (name.startswith("fig_") and name.endswith(".png"))


def write_report(report: Report, out_dir: str | os.PathLike[str]) -> dict[str, str]:
    """Write ``data.json``, the PNGs, ``report.md`` and ``report.html`` into ``out_dir``; returns their paths.

    Atomic (:func:`seqpred_verify._atomic.replace_folder`): the files are written into a temporary folder
    beside ``out_dir``, which then replaces ``out_dir`` in one step, so an interrupt or a full disk leaves
    either the complete old report or the complete new one. An existing ``out_dir`` may hold only report
    files (an :class:`~seqpred_verify.errors.InputError` names any other entry: replacing it would delete it).
    """
    files = {"data.json": canonical_json(report.data).encode()}
    files.update((f.file, f.png) for f in report.figures)
    files["report.md"] = render_markdown(report).encode()
    files["report.html"] = render_html(report).encode()
    replace_folder(out_dir, files, lambda name: name in files or _report_file(name), "out_dir")
    paths = {
        "data": "data.json",
        **{f.id: f.file for f in report.figures},
        "markdown": "report.md",
        "html": "report.html",
    }
    return {key: os.path.join(out_dir, name) for key, name in paths.items()}


def build_report(
    example: str | Example | StateFeedbackDesign | OutputFeedbackDesign,
    out_dir: str | os.PathLike[str],
    **options: Any,
) -> tuple[Report, dict[str, str]]:
    """:func:`collect` then :func:`write_report`: a report of ``example`` (an Example, a spec or a design) in
    ``out_dir``; ``options`` go to :func:`collect`.

    BLAS runs on one thread meanwhile: a report's linear algebra is on matrices of a few dozen entries, where
    OpenBLAS's threads cost more than they give (L-BFGS-B's BLAS calls in the sampled Lipschitz bounds:
    ``lipschitz_lower`` of the pendulum 0.17 s on one thread, 0.78 s on two, at load 3 on 2 cores; the same
    bytes either way).
    """
    with threadpool_limits(limits=1, user_api="blas"):
        report = collect(example, **options)
    return report, write_report(report, out_dir)
