"""Analysis of simulated closed loops: exponential envelopes, stage errors and the proofs' inequalities.

The stage table (issue 5) lives in :mod:`.table` (``python -m seqpred_verify.analysis.table``).
"""

from typing import TYPE_CHECKING

from .._lazy import attach

if TYPE_CHECKING:  # the real imports, for mypy and the documentation; at run time they load on first use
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

_MODULES = {
    ".envelope": ("EnvelopeFit", "fit_envelope"),
    ".stages": (
        "ExactRates",
        "InequalityCheck",
        "StageErrors",
        "Violations",
        "check_stage_inequalities",
        "check_stage_inequality",
        "exact_stage_rates",
        "stage_errors",
    ),
}
"""Each public name's module: :func:`seqpred_verify._lazy.attach` imports it on first access."""

__getattr__, __dir__ = attach(__name__, {name: mod for mod, names in _MODULES.items() for name in names})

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
