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

__getattr__, __dir__, __all__ = attach(__name__, __file__)
