"""One entry point for every engine: :func:`simulate` dispatches a design to the numpy path
(:mod:`.closedloop`) or the compiled path (:mod:`.fast`)."""

from __future__ import annotations

from ..errors import InputError
from . import fast
from .closedloop import simulate_output_feedback, simulate_state_feedback
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .result import ClosedLoopResult

__all__ = ["simulate"]


def simulate(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    engine: str = "numpy",
    **kwargs: object,
) -> ClosedLoopResult:
    """Simulate a state- or output-feedback design (dispatches on its type).

    ``engine="numpy"`` is the reference path; ``"fast"`` the compiled path of :mod:`seqpred_verify.control.fast`
    (structured systems with linear gains; needs numba); ``"auto"`` takes the fast path when it supports the
    design and numba is installed, else the reference. Other keywords go to :func:`simulate_state_feedback` /
    :func:`simulate_output_feedback`.
    """
    if engine not in ("numpy", "fast", "auto"):
        raise InputError("engine", engine, "must be 'numpy', 'fast' or 'auto'", "pick one")
    numpy_only = [k for k in ("save_derivative", "plant_d", "plant_tau") if kwargs.get(k)]
    if engine == "fast" and numpy_only:
        raise InputError(
            "engine",
            engine,
            f"the fast path does not support {', '.join(numpy_only)}",
            "use engine='numpy' (or 'auto', which falls back to it)",
        )
    if engine != "numpy" and not numpy_only:
        ok, _ = fast.supports(design)
        if engine == "fast" or (ok and fast.numba_available()):
            return fast.simulate_fast(design, x_history, z_history, **kwargs)  # type: ignore[arg-type]
    if isinstance(design, StateFeedbackDesign):
        return simulate_state_feedback(design, x_history, z_history, **kwargs)  # type: ignore[arg-type]
    if isinstance(design, OutputFeedbackDesign):
        return simulate_output_feedback(design, x_history, z_history, **kwargs)  # type: ignore[arg-type]
    raise InputError(
        "design",
        design,
        "must be a StateFeedbackDesign or OutputFeedbackDesign",
        "build it with state_feedback(...) or output_feedback(...)",
    )
