"""The engine of a report's simulations (:func:`report_engine`), decided by the design alone.

Light on purpose (no Matplotlib, no solvers): :func:`~seqpred_verify.report.lanes.reproduce` decides which kernels
to compile ahead, and starts its workers on them, before it imports the rest of the report machinery.
"""

from __future__ import annotations

from ..control.design import OutputFeedbackDesign, StateFeedbackDesign
from ..control.simulate import engine_for

__all__ = ["REPORT_TRACED", "report_engine"]

REPORT_TRACED = True
"""Whether a report of a design that is not Lur'e but traces runs on the traced kernel (:func:`report_engine`).

On: scalar-cubic's report took 92 s cold on the traced kernel (82 s of it compiling, which
:func:`~seqpred_verify.report.lanes.reproduce` does in the background while the pendulum cases are built), 11 s warm,
and 106 s on the numpy engine (shared 2-core machine, load about 4)."""


def report_engine(design: StateFeedbackDesign | OutputFeedbackDesign, T: float, h_max: float) -> str:
    """The engine of a report's simulations of ``design``: decided by the design alone (never by the machine),
    so that a report's bytes are the same wherever it is built (``simulation.engine`` in ``data.json``).

    :func:`~seqpred_verify.control.simulate.engine_for`: the Lur'e kernel for a Lur'e design (compiled once
    for all of them), else the traced kernel when the design's functions trace and :data:`REPORT_TRACED`,
    else the numpy engine.
    """
    return engine_for(design, T=T, h_max=h_max, traced=REPORT_TRACED)
