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

_MODULES = {
    ".control.closedloop": ("simulate_no_predictor", "simulate_output_feedback", "simulate_state_feedback"),
    ".control.design": (
        "Controller",
        "Observer",
        "OutputFeedbackDesign",
        "StateFeedbackDesign",
        "linear_controller",
        "luenberger",
        "output_feedback",
        "state_feedback",
    ),
    ".control.examples": ("EXAMPLES", "Example", "as_example", "get_example", "load_example"),
    ".control.result": ("ClosedLoopResult",),
    ".control.simulate": ("simulate",),
    ".control.theorems": ("MBound", "output_bounds", "state_bounds"),
    ".errors": ("GuaranteeError", "InputError", "NotCommensurateError", "SeqpredError"),
    ".integrate": ("DDEResult", "Lag", "solve_dde"),
    ".model.history": (
        "CallableHistory",
        "ConstantHistory",
        "FourierHistory",
        "History",
        "PiecewiseLinearHistory",
        "PolynomialHistory",
        "concat_histories",
        "stack_histories",
    ),
    ".model.infer": ("LureInference", "infer_lure"),
    ".model.system": ("SAT", "SIN", "TANH", "LureStructure", "Nonlinearity", "RetardedSystem", "lure_system"),
    ".verdict": ("Check",),
    ".verify.checks": ("check_assumptions", "checks_to_json", "summarize"),
    ".verify.sweep": ("SweepSpec", "run_sweep"),
}
"""Each public name's module: :func:`._lazy.attach` imports it on first access (issue #15 item 4)."""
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

__getattr__, __dir__ = attach(__name__, {name: mod for mod, names in _MODULES.items() for name in names}, _SUBMODULES)

__all__ = [
    "SweepSpec",
    "run_sweep",
    "__version__",
    "CallableHistory",
    "Check",
    "check_assumptions",
    "checks_to_json",
    "ClosedLoopResult",
    "concat_histories",
    "ConstantHistory",
    "Controller",
    "DDEResult",
    "EXAMPLES",
    "Example",
    "as_example",
    "load_example",
    "infer_lure",
    "LureInference",
    "FourierHistory",
    "get_example",
    "GuaranteeError",
    "History",
    "InputError",
    "Lag",
    "linear_controller",
    "luenberger",
    "lure_system",
    "LureStructure",
    "MBound",
    "Nonlinearity",
    "NotCommensurateError",
    "Observer",
    "output_bounds",
    "output_feedback",
    "OutputFeedbackDesign",
    "PiecewiseLinearHistory",
    "PolynomialHistory",
    "RetardedSystem",
    "SAT",
    "SeqpredError",
    "simulate",
    "simulate_no_predictor",
    "simulate_output_feedback",
    "simulate_state_feedback",
    "SIN",
    "solve_dde",
    "stack_histories",
    "state_bounds",
    "state_feedback",
    "StateFeedbackDesign",
    "summarize",
    "TANH",
]
