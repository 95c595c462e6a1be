"""seqpred_verify: verification of sequential-predictor controllers for nonlinear retarded systems.

The method is that of Yu & Lin, *Compensation of Input/Output Delays for Retarded Systems by
Sequential Predictors: a Lyapunov-Halanay Method*. The pipeline is

model (:mod:`.model`: systems and histories) -> integrate (:mod:`.integrate`: the DDE solver and its
compiled kernel) -> control (:mod:`.control`: designs, the paper's bounds, closed loops) -> certificates
(:mod:`.certificates`) -> analysis (:mod:`.analysis`: stage errors, envelopes) -> verify (:mod:`.verify`:
assumption checks, GAS evidence, Hypothesis strategies, the pytest plugin, sweeps, counterexamples) ->
report (:mod:`.report`) -> cli (:mod:`.cli`). Each layer imports only the layers before it.

Every verdict is ``holds`` / ``violated`` / ``inconclusive`` with its evidence (:mod:`.verdict`).
"""

from typing import TYPE_CHECKING

from ._lazy import attach
from ._version import __version__

if TYPE_CHECKING:  # the real imports, for mypy and the documentation; at run time they load on first use
    from .control.closedloop import simulate_no_predictor, simulate_output_feedback, simulate_state_feedback
    from .control.design import (
        Controller,
        Observer,
        OutputFeedbackDesign,
        StateFeedbackDesign,
        linear_controller,
        luenberger,
        output_feedback,
        state_feedback,
    )
    from .control.examples import EXAMPLES, Example, as_example, get_example, load_example
    from .control.result import ClosedLoopResult
    from .control.simulate import simulate
    from .control.theorems import MBound, output_bounds, state_bounds
    from .errors import GuaranteeError, InputError, NotCommensurateError, SeqpredError
    from .integrate import DDEResult, Lag, solve_dde
    from .model.history import (
        CallableHistory,
        ConstantHistory,
        FourierHistory,
        History,
        PiecewiseLinearHistory,
        PolynomialHistory,
        concat_histories,
        stack_histories,
    )
    from .model.infer import LureInference, infer_lure
    from .model.system import SAT, SIN, TANH, LureStructure, Nonlinearity, RetardedSystem, lure_system
    from .verdict import Check
    from .verify.checks import check_assumptions, checks_to_json, summarize
    from .verify.sweep import SweepSpec, run_sweep

_SUBMODULES = (
    "analysis",
    "certificates",
    "cli",
    "control",
    "errors",
    "integrate",
    "model",
    "report",
    "verdict",
    "verify",
)
"""The subpackages and modules reachable as ``seqpred_verify.<name>`` without importing them first."""

__getattr__, __dir__, __all__ = attach(__name__, __file__, _SUBMODULES, extra=["__version__"])
