"""Stability reports: data collection (:mod:`.build`), figures (:mod:`.figures`) and rendering (:mod:`.render`).

``seqpred-verify report NAME|module:factory`` and ``seqpred-verify reproduce`` (:mod:`seqpred_verify.cli`) call
:func:`build_report` and :func:`reproduce`; :func:`build_report` takes an
:class:`~seqpred_verify.control.examples.Example` (a design with its initial data), a spec or a design. A report
folder holds ``data.json`` (schema ``schema.json``, versioned by ``schema_version``), the figures as PNG (drawn by
the plot functions of :mod:`.figures`), ``report.md`` and a self-contained ``report.html``.
"""

from typing import TYPE_CHECKING

from .._lazy import attach

if TYPE_CHECKING:  # the real imports, for mypy and the documentation; at run time they load on first use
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
        report_steps,
        validate,
        write_report,
    )
    from .figures import Plot, plot_prediction, plot_property_runs, plot_stage_envelopes, plot_sweep, plot_transient
    from .lanes import reproduce
    from .render import render_html, render_markdown

__getattr__, __dir__, __all__ = attach(__name__, __file__)
