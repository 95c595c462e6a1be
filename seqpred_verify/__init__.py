"""seqpred_verify: verification of sequential-predictor controllers for nonlinear retarded systems.

The method is that of Yu & Lin, *Compensation of Input/Output Delays for Retarded Systems by
Sequential Predictors: a Lyapunov-Halanay Method*. The pipeline is

system (:mod:`.system`, :mod:`.history`) -> checks (:mod:`.certificates`) -> design (:mod:`.design`,
:mod:`.theorems`) -> closed loop (:mod:`.closedloop`) -> simulation (:mod:`.integrate`) -> analysis
-> report.

Every verdict is ``holds`` / ``violated`` / ``inconclusive`` with its evidence (:mod:`.verdict`).
"""

from .checks import check_assumptions, checks_to_json, summarize
from .closedloop import (
    ClosedLoopResult,
    simulate,
    simulate_no_predictor,
    simulate_output_feedback,
    simulate_state_feedback,
)
from .design import (
    Controller,
    Observer,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    linear_controller,
    luenberger,
    output_feedback,
    state_feedback,
)
from .errors import GuaranteeError, InputError, NotCommensurateError, SeqpredError
from .examples import EXAMPLES, get_example
from .history import (
    CallableHistory,
    ConstantHistory,
    FourierHistory,
    History,
    PiecewiseLinearHistory,
    PolynomialHistory,
    concat_histories,
    stack_histories,
)
from .integrate import DDEResult, Lag, solve_dde
from .sweep import SweepSpec, run_sweep
from .system import SAT, SIN, TANH, LureStructure, Nonlinearity, RetardedSystem, lure_system
from .theorems import MBound, output_bounds, state_bounds
from .verdict import Check

__version__ = "0.1.0"

__all__ = [
    "SweepSpec", "run_sweep",
    "__version__", "CallableHistory", "Check", "check_assumptions", "checks_to_json", "ClosedLoopResult",
    "concat_histories", "ConstantHistory", "Controller", "DDEResult", "EXAMPLES", "FourierHistory", "get_example",
    "GuaranteeError", "History", "InputError", "Lag", "linear_controller", "luenberger", "lure_system",
    "LureStructure", "MBound", "Nonlinearity", "NotCommensurateError", "Observer", "output_bounds",
    "output_feedback", "OutputFeedbackDesign", "PiecewiseLinearHistory", "PolynomialHistory", "RetardedSystem",
    "SAT", "SeqpredError", "simulate", "simulate_no_predictor", "simulate_output_feedback",
    "simulate_state_feedback", "SIN", "solve_dde", "stack_histories", "state_bounds", "state_feedback",
    "StateFeedbackDesign", "summarize", "TANH",
]
