"""Analysis of simulated closed loops: exponential envelopes, stage errors and the proofs' inequalities.

The stage table (issue 5) lives in :mod:`.table` (``python -m seqpred_verify.analysis.table``).
"""

from .envelope import EnvelopeFit, fit_envelope
from .stages import (
    ExactRates,
    InequalityCheck,
    StageErrors,
    Violations,
    check_stage_inequalities,
    check_stage_inequality,
    exact_stage_rates,
    stage_errors,
)

__all__ = [
    "EnvelopeFit",
    "ExactRates",
    "InequalityCheck",
    "StageErrors",
    "Violations",
    "check_stage_inequalities",
    "check_stage_inequality",
    "exact_stage_rates",
    "fit_envelope",
    "stage_errors",
]
