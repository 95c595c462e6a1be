"""Stability reports: data collection (:mod:`.build`), figures (:mod:`.figures`) and rendering (:mod:`.render`).

``seqpred-verify report NAME`` and ``seqpred-verify reproduce`` (:mod:`seqpred_verify.cli`) call
:func:`build_report` and :func:`reproduce`. A report folder holds ``data.json`` (schema ``schema.json``,
versioned by ``schema_version``), the figures as PNG, ``report.md`` and a self-contained ``report.html``.
"""

from .build import (
    PAPER_CASES,
    SCHEMA_VERSION,
    Progress,
    Report,
    ReportFigure,
    build_report,
    canonical_json,
    check_record,
    collect,
    design_checks,
    exit_code,
    load_schema,
    reproduce,
    validate,
    write_report,
)
from .render import render_html, render_markdown

__all__ = [
    "PAPER_CASES",
    "SCHEMA_VERSION",
    "Progress",
    "Report",
    "ReportFigure",
    "build_report",
    "canonical_json",
    "check_record",
    "collect",
    "design_checks",
    "exit_code",
    "load_schema",
    "render_html",
    "render_markdown",
    "reproduce",
    "validate",
    "write_report",
]
