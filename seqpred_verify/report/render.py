"""Render a collected report as Markdown (``report.md``) and as self-contained HTML (``report.html``).

Both come from one list of blocks (:func:`blocks`): headings, paragraphs, tables and figures. Markdown links
the PNG files beside it; HTML embeds them as base64 ``data:`` URIs, with inline CSS and no scripts or
external resources, so the file opens anywhere on its own.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .document import Report, ReportFigure

__all__ = ["Heading", "Paragraph", "Table", "FigureBlock", "blocks", "render_markdown", "render_html"]


@dataclass(frozen=True)
class Heading:
    """A section heading of ``level`` 1-3."""

    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of plain text."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table: header and rows of already formatted cells."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class FigureBlock:
    """A figure of the report."""

    figure: ReportFigure


Block = Heading | Paragraph | Table | FigureBlock


def _num(value: Any, fmt: str = ".4g") -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return format(value, fmt) if isinstance(value, float) else str(value)
    return str(value)


def _check_rows(records: Sequence[dict[str, Any]], figures: Sequence[str]) -> tuple[tuple[str, ...], ...]:
    return tuple(
        (r["id"], r["verdict"], _num(r["certified"]), *(_num(r.get(k)) for k in figures), r["message"]) for r in records
    )


def _engine_words(sim: dict[str, Any]) -> str:
    """``", lure engine"``: which engine ran the simulations (schema 1.2.0; empty for older documents)."""
    return f", {sim['engine']} engine" if "engine" in sim else ""


def _data_words(data: dict[str, Any]) -> str:
    """The paper's initial data for the paper's cases, else the case's own (worded from the design)."""
    return "the paper's initial data" if data["example"].get("from_paper") else "the case's initial data"


def _signal_rows(data: dict[str, Any]) -> list[tuple[str, str]]:
    signals = data["example"].get("signals")
    if signals is None:  # a schema 1.0.0 document
        return [("units", data["example"]["units"])]
    return [
        (kind, ", ".join(f"{s['name']} ({s['unit']})" if s["unit"] else s["name"] for s in signals[kind]))
        for kind in ("states", "inputs", "outputs")
        if signals[kind]
    ]


def _summary(data: dict[str, Any]) -> list[Block]:
    ex, sim, p = data["example"], data["simulation"], data["example"]["parameters"]
    v = data["verdicts"]
    consts = (
        [("L_f (design)", _num(p["L_f"]))]
        if p["kind"] == "state"
        else [
            ("tau", _num(p["tau"])),
            ("L_F (design)", _num(p["L_F"])),
            ("L_h (design)", _num(p["L_h"])),
            ("observer", p["observer"]),
        ]
    )
    rows = [
        ("system", p["system"]),
        ("feedback", p["kind"]),
        ("controller", p["controller"]),
        ("d", _num(p["d"])),
        ("state delays", ", ".join(_num(x) for x in p["delays"]) or "none"),
        ("m", _num(p["m"])),
        ("gain", _num(p["gain"])),
        ("eps", _num(p["eps"])),
        ("spacing", _num(p["spacing"])),
        *consts,
        ("initial x", ex["initial_data"]["x"]),
        ("initial predictors", ex["initial_data"]["z"]),
        *_signal_rows(data),
    ]
    return [
        Heading(f"Stability report: {ex['name']}", 1),
        Paragraph(
            f"{ex['title']} ({ex['reference']}). Schema {data['schema_version']}, seqpred-verify "
            f"{data['package_version']}."
        ),
        *([Paragraph(ex["description"])] if ex.get("description") else []),
        Paragraph(
            f"Simulation from {_data_words(data)}: {sim['status']} (T = {_num(sim['T'])} s, h = {_num(sim['h'])} s"
            f"{_engine_words(sim)}; "
            f"||x(T)|| = {_num(sim['final_state_norm'])}, max ||x|| = {_num(sim['max_state_norm'])}, "
            f"||z_m(T - d) - x(T)|| = {_num(sim['final_prediction_error'])}). Criterion: {sim['criterion']}. "
            f"A simulation supports, it does not certify."
        ),
        Paragraph(f"Checks: {v['holds']} hold, {v['violated']} violated, {v['inconclusive']} inconclusive."),
        Table(("parameter", "value"), tuple(rows)),
        *[Paragraph(f"Note: {note}") for note in ex["notes"]],
    ]


def _stage_section(data: dict[str, Any], figures: dict[str, ReportFigure]) -> list[Block]:
    plant = data["simulation"]["plant_envelope"]
    rows = tuple(
        (
            s["name"],
            _num(s["rate"]),
            s["kind"],
            _num(s["exact_homogeneous_rate"]),
            _num(s["exact_rate"]),
            _num(s["guaranteed_printed"]),
            _num(s["guaranteed_corrected"]),
            f"{_num(s['violations_printed'])} / {_num(s['violations_corrected'])}",
        )
        for s in data["stages"]
    )
    return [
        Heading("Stage errors and decay rates"),
        Paragraph(
            (
                "Stage errors of the proofs (state feedback): e_i(t) = z_i(t) - z_{i-1}(t + d/m) (z_0 = x). "
                if data["example"]["parameters"]["kind"] == "state"
                else "Stage errors of the proofs (output feedback): the observer error e_0(t) = zhat_0(t) - "
                "x(t - tau) and e_i(t) = zhat_i(t) - zhat_{i-1}(t + (d + tau)/m). "
            )
            + "Fitted: tightest envelope C exp(-r t) on t >= d + tau (simulation). Exact: spectral abscissa of "
            "the linearised homogeneous stage dynamics, and of the cascade (the slowest of stages <= i). "
            "Guaranteed: Halanay's rate (Lemma 1, half of lambda for the norm) of the stage's inequality "
            "(dv1')/(dvi') or (DV12)/(DVi2) with the design's constants as printed and as corrected; n/a "
            "where a > b fails, i.e. the proof gives no rate. Violations: samples of the trajectory where the "
            "inequality fails (seqpred_verify.analysis.table)."
        ),
        FigureBlock(figures["stages"]),
        Table(
            (
                "stage",
                "fitted rate (1/s)",
                "fit kind",
                "exact rate (stage)",
                "exact rate (cascade)",
                "guaranteed (printed)",
                "guaranteed (corrected)",
                "inequality violations (printed / corrected)",
            ),
            rows,
        ),
        Paragraph(f"Plant ||x(t)||: {plant['message']}."),
        Heading("The proofs' differential inequalities on the trajectory", 3),
        Table(
            ("id", "verdict", "certified", "a", "b", "violations", "message"),
            tuple(
                (
                    r["id"],
                    r["verdict"],
                    _num(r["certified"]),
                    _num(r.get("a")),
                    _num(r.get("b")),
                    _num(r.get("violations")),
                    r["message"],
                )
                for r in data["inequalities"]
            ),
        ),
    ]


def _bounds_section(data: dict[str, Any]) -> list[Block]:
    emp = data["bounds"]["empirical"]
    rows = [
        (b["kind"], f"{b['theorem']} {b['label']}", b["formula"], _num(b["value"]), _num(b["m_min"]), _num(b["met"]))
        for b in data["bounds"]["design"]
    ]
    out: list[Block] = [Heading("Bounds on the number of predictors m")]
    if emp is None:
        out.append(Paragraph("Empirical minimum m: not searched (m_search=False)."))
    else:
        m_min = _num(emp["m_min"]) if emp["m_min"] is not None else f"none up to {emp['m_max_tried']}"
        rows.append(("empirical", "simulation", emp["criterion"], "", m_min, ""))
        out.append(
            Paragraph(
                f"Design m = {data['example']['parameters']['m']}. The empirical minimum scans m upwards "
                f"with {_data_words(data)} and {emp['random_histories']} random histories (seed "
                f"{emp['seed']}); tried: "
                + ", ".join(f"m = {t['m']}: {'converged' if t['converged'] else 'no'}" for t in emp["tried"])
                + "."
            )
        )
    cert = next((c for c in data["checks"] if c["id"] == "m.certified"), None)
    if cert is not None:
        ev, m = cert["evidence"], data["example"]["parameters"]["m"]
        brackets = [
            f"{what} at m = {ev[key]}"
            for key, what in (
                ("lower_limit", "robust lower limit (a slope signal makes a stage block grow)"),
                ("obstruction_limit", "no certificate of the LMI class (a small-gain witness)"),
            )
            if ev.get(key) is not None
        ]
        condition = "the cascade certifies it" + (f" ({'; '.join(brackets)})" if brackets else "")
        met = _num(m >= ev["m"]) if ev.get("m") is not None else "n/a"
        rows.append(("certified", "whole-loop cascade certificate", condition, "", _num(ev.get("m")), met))
        out.append(Paragraph(f"Certified minimal m: {cert['message']}"))
    out.insert(1, Table(("bound", "theorem", "condition", "value", "smallest m", "met by the design"), tuple(rows)))
    return out


def _property_section(data: dict[str, Any], figures: dict[str, ReportFigure]) -> list[Block]:
    pr = data["property_runs"]
    text = (
        f"{pr['count']} random initial histories (seed {pr['seed']}, T = {_num(pr['T'])} s; {pr['histories']}): "
        f"{pr['passed']} show GAS evidence, {pr['failed']} do not. Worst fitted plant rate "
        f"{_num(pr['worst_plant_rate'])}, worst fitted stage rate {_num(pr['worst_stage_rate'])} (exponential "
        f"fits only)."
    )
    out: list[Block] = [Heading("Property runs"), Paragraph(text), FigureBlock(figures["property"])]
    out += [Paragraph(f"Failure: {f}") for f in pr["failures"]]
    if pr["failure_count"] > len(pr["failures"]):
        out.append(Paragraph(f"... {pr['failure_count'] - len(pr['failures'])} more failure(s) in data.json."))
    return out


def blocks(report: Report) -> list[Block]:
    """The report as a list of blocks, in reading order."""
    data = report.data
    figures = {f.id: f for f in report.figures}
    loop = [f for f in report.figures if f.id in ("transient", "prediction")]
    out = _summary(data)
    numbers = [f.paper_figure for f in loop if f.paper_figure]
    heading = (
        f"The paper's figures reproduced (Figs. {', '.join(map(str, numbers))})"
        if numbers
        else "Transient response and prediction"
    )
    out += [Heading(heading), *[FigureBlock(f) for f in loop]]
    out += _stage_section(data, figures)
    out += [
        Heading("Lipschitz bounds"),
        Table(
            ("id", "verdict", "certified", "claimed", "lower", "upper", "message"),
            _check_rows(data["lipschitz"], ("claimed", "lower", "upper")),
        ),
    ]
    out += [
        Heading("Stability certificates"),
        Table(
            ("id", "verdict", "certified", "rate", "exact rate (linearised)", "message"),
            _check_rows(data["certificates"], ("rate", "exact_rate_linearised")),
        ),
    ]
    out += [
        Heading("Every assumption's verdict"),
        Table(
            ("id", "verdict", "certified", "margin", "message"),
            tuple(
                (c["id"], c["verdict"], _num(c["certified"]), _num(c["margin"]), c["message"]) for c in data["checks"]
            ),
        ),
    ]
    out += _bounds_section(data)
    out += _property_section(data, figures)
    return out


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(report: Report) -> str:
    """``report.md``: Markdown with the figures linked as the PNG files beside it."""
    lines: list[str] = []
    for b in blocks(report):
        if isinstance(b, Heading):
            lines += [f"{'#' * b.level} {b.text}", ""]
        elif isinstance(b, Paragraph):
            lines += [b.text, ""]
        elif isinstance(b, Table):
            lines.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            lines.append("|" + "---|" * len(b.header))
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            lines.append("")
        else:
            f = b.figure
            label = f"Fig. {f.paper_figure} (paper): " if f.paper_figure else ""
            lines += [f"![{f.title}]({f.file})", "", f"*{label}{f.title}. {f.caption}*", ""]
    return "\n".join(lines).rstrip() + "\n"


_CSS = """body{font-family:system-ui,sans-serif;max-width:70rem;margin:2rem auto;padding:0 1rem;color:#222}
table{border-collapse:collapse;margin:0.5rem 0 1rem;font-size:0.85rem}
th,td{border:1px solid #bbb;padding:0.2rem 0.45rem;text-align:left;vertical-align:top}
th{background:#eee}figure{margin:1rem 0}img{max-width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:0.85rem;color:#444}.holds{color:#1a7f37}.violated{color:#b42318;font-weight:600}
.inconclusive{color:#9a6700}"""


def _html_cell(text: str) -> str:
    cls = f' class="{text}"' if text in ("holds", "violated", "inconclusive") else ""
    return f"<td{cls}>{html.escape(text)}</td>"


def render_html(report: Report) -> str:
    """``report.html``: one self-contained file, figures embedded as base64 PNG, no scripts."""
    body: list[str] = []
    for b in blocks(report):
        if isinstance(b, Heading):
            body.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            body.append(f"<p>{html.escape(b.text)}</p>")
        elif isinstance(b, Table):
            head = "".join(f"<th>{html.escape(h)}</th>" for h in b.header)
            rows = "".join("<tr>" + "".join(_html_cell(c) for c in row) + "</tr>" for row in b.rows)
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        else:
            f = b.figure
            label = f"Fig. {f.paper_figure} (paper): " if f.paper_figure else ""
            src = "data:image/png;base64," + base64.b64encode(f.png).decode("ascii")
            body.append(
                f'<figure id="{f.id}"><img src="{src}" alt="{html.escape(f.title)}">'
                f"<figcaption>{html.escape(label + f.title)}. {html.escape(f.caption)}</figcaption></figure>"
            )
    title = html.escape(f"Stability report: {report.name}")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{title}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n" + "\n".join(body) + "\n</body>\n</html>\n"
    )
