"""One entry point for every engine: :func:`simulate` lays out the closed loop once
(:func:`~seqpred_verify.control.loop.loop_plan`) and runs it on the numpy engine (:mod:`.closedloop`) or a
compiled one (:mod:`.fast`)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model.history import ConstantHistory
from . import fast
from .closedloop import simulate_numpy
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .loop import LoopPlan, loop_plan
from .result import ClosedLoopResult, initial_histories

__all__ = ["simulate", "simulate_fast", "warmup", "engine_for", "ENGINES"]

#: ``engine`` values: ``"auto"`` (a compiled engine when one applies, else numpy), ``"numpy"`` (the
#: reference), ``"compiled"`` (the user's traced functions), ``"lure"`` (the Lur'e specialisation) and
#: ``"fast"`` (whichever compiled engine applies; an error when none does).
ENGINES = ("auto", "numpy", "compiled", "lure", "fast")


def simulate(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    T: float,
    engine: str = "auto",
    h_max: float = 0.01,
    h: float | None = None,
    save_dt: float = 0.05,
    save_derivative: bool = False,
    blowup_threshold: float = 1e8,
    plant_d: float | None = None,
    plant_tau: float | None = None,
) -> ClosedLoopResult:
    """Simulate a state- or output-feedback design: (s1) under (u)+(sq'), or (s1)-(y) under (uo)+(sqo').

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
    x_history, z_history : History or array_like
        Plant and predictor (observer) histories, as in
        :func:`~seqpred_verify.control.closedloop.simulate_state_feedback`.
    T : float
        Final time.
    engine : {"auto", "numpy", "compiled", "lure", "fast"}
        ``"auto"`` runs a compiled engine when :func:`.fast.supports` finds one for the design, every delay
        is a multiple of the step and numba imports (the Lur'e kernel for a Lur'e design, else the traced
        kernel), else the numpy engine (``result.engine`` says which ran). An explicit compiled engine that
        does not apply raises :class:`InputError` with the reason.
    h_max, h, save_dt, save_derivative, blowup_threshold, plant_d, plant_tau
        As in :func:`~seqpred_verify.control.closedloop.simulate_output_feedback` (``plant_tau`` for output
        feedback only).

    Returns
    -------
    ClosedLoopResult
    """
    if engine not in ENGINES:
        raise InputError("engine", engine, f"must be one of {', '.join(ENGINES)}", "pick one (default 'auto')")
    _check_design(design)
    if plant_tau is not None and isinstance(design, StateFeedbackDesign):
        raise InputError("plant_tau", plant_tau, "applies to output feedback only", "drop plant_tau")
    hist = initial_histories(design.system, x_history, z_history, design.blocks)
    plan = loop_plan(
        design, T=T, h=h, h_max=h_max, save_dt=save_dt, batch=hist.batch, save_derivative=save_derivative,
        plant_d=plant_d, plant_tau=plant_tau,
    )  # fmt: skip
    kind, traced = ("numpy", None) if engine == "numpy" else _compiled_engine(design, plan, engine, hist.batch)
    if kind == "numpy":
        return simulate_numpy(
            design, plan, hist, x_history, save_derivative=save_derivative, blowup_threshold=blowup_threshold
        )
    try:
        return fast.simulate_compiled(
            design, plan, hist, x_history, engine=kind, save_derivative=save_derivative,
            blowup_threshold=blowup_threshold, traced=traced,
        )  # fmt: skip
    except Exception as exc:
        if engine != "auto" or not type(exc).__module__.startswith("numba"):
            raise
        # the trace was fine but numba could not compile it: "auto" promises a result, so the numpy engine runs
        return simulate_numpy(
            design, plan, hist, x_history, save_derivative=save_derivative, blowup_threshold=blowup_threshold
        )


def _check_design(design: object) -> None:
    if not isinstance(design, StateFeedbackDesign | OutputFeedbackDesign):
        raise InputError(
            "design",
            design,
            "must be a StateFeedbackDesign or OutputFeedbackDesign",
            "build it with state_feedback(...) or output_feedback(...)",
        )


def _compiled_engine(
    design: StateFeedbackDesign | OutputFeedbackDesign, plan: LoopPlan, engine: str, batch: int
) -> tuple[str, fast.TracedModel | None]:
    """The compiled engine that runs ``design`` ("lure" or "compiled"), "numpy" for "auto" when none applies, and
    the traced model when one was made (the design's functions are traced once per call).

    A Lur'e design runs on the Lur'e kernel unless ``engine="compiled"``: its two widths are compiled once for
    every Lur'e system (the matrices are arguments). A traced kernel is compiled per system (about a minute
    cold on 2 cores), more than most single simulations of a user's system take on the numpy engine, so
    ``"auto"`` runs it only once it is ready (compiled in this process, or in numba's on-disk cache from an
    earlier ``engine="compiled"`` run or ``seqpred-verify warmup DESIGN``); otherwise the numpy engine runs.
    """
    found, why, traced = _applicable(design, plan, engine)
    if found and not fast.numba_available():
        found, why = "", "numba cannot be imported"
    if found == "compiled" and engine == "auto" and not fast.traced_kernel_cached(design, traced, batch):
        return "numpy", None  # a traced kernel costs a compile of its own (about a minute cold): only on request
    if found:
        return found, traced
    if engine == "auto":
        return "numpy", None
    raise InputError(
        "engine",
        engine,
        f"must be an engine that applies to this design: {why}",
        "use engine='auto' (it falls back to the numpy engine) or engine='numpy'",
    )


def _applicable(
    design: StateFeedbackDesign | OutputFeedbackDesign, plan: LoopPlan, engine: str
) -> tuple[str, str, fast.TracedModel | None]:
    """The compiled engine ``engine`` asks for that integrates ``design`` on ``plan`` ("lure", "compiled"), or ``""``
    and why none does, with the traced model :func:`.fast.classify` made; whether numba imports is not asked."""
    found, why, traced = fast.classify(design)
    if found == "lure" and engine == "compiled":
        found = "compiled"
    if engine == "lure" and found == "compiled":
        found, why = "", f"the Lur'e kernel does not apply: {fast.lure_reason(design)}"
    if found and not fast.aligned(plan):
        found, why = "", "the delays are not all multiples of one step (the compiled kernels read a half-step grid)"
    return found, why, traced


def engine_for(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    *,
    T: float,
    h_max: float = 0.01,
    h: float | None = None,
    traced: bool = True,
) -> str:
    """The engine that ``engine="auto"`` runs for ``design`` at this step, decided by the design alone.

    ``"lure"`` for a Lur'e design, ``"compiled"`` for one whose functions trace (only when ``traced``), else
    ``"numpy"`` (also when the delays are not multiples of the step). Unlike ``"auto"`` it does not look at
    whether numba imports, so a caller that passes the answer to :func:`simulate` gets the same engine, hence
    the same bytes, on every machine (or an :class:`InputError` where numba is broken). The stability
    reports pick their engine with it (:mod:`seqpred_verify.report.build`).

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
    T, h_max, h : float
        As in :func:`simulate` (the step decides whether the delays fall on the compiled kernels' grid).
    traced : bool
        Whether a design that is not Lur'e may run on the traced kernel (compiled per system).

    Returns
    -------
    {"lure", "compiled", "numpy"}
    """
    _check_design(design)
    plan = loop_plan(design, T=T, h=h, h_max=h_max, save_dt=h_max, batch=1, save_derivative=False)
    found = _applicable(design, plan, "auto")[0]
    return found if found and (traced or found == "lure") else "numpy"


def simulate_fast(
    design: StateFeedbackDesign | OutputFeedbackDesign, x_history: object, z_history: object = 0.0, **kwargs: object
) -> ClosedLoopResult:
    """:func:`simulate` with ``engine="fast"``: a compiled engine, or an InputError saying why none applies."""
    return simulate(design, x_history, z_history, engine="fast", **kwargs)  # type: ignore[arg-type]


def warmup(names: list[str] | None = None) -> list[tuple[str, str, float]]:
    """Compile (or load from the on-disk cache) the kernels of the built-in examples or of users' designs.

    ``names``: built-in example names or ``module:factory`` / ``path.py:factory`` specs (:func:`load_example`),
    default every built-in example. For a Lur'e design the Lur'e kernel, for any other the traced kernel of its
    functions (which ``engine="auto"`` then runs), each in both widths (one trajectory, and 16 lanes for batches
    of 16 or more: :func:`.fast.lanes_for`). Returns ``(name, engine, seconds)`` per kernel.
    """
    import time

    from ..integrate._lanes import LANES
    from .examples import EXAMPLES, load_example

    out = []
    for name in names or list(EXAMPLES):
        ex = load_example(name)
        x0 = ex.x_history
        engine = "lure" if fast.supports(ex.design)[0] == "lure" else "compiled"
        for batch in (1, LANES):
            xs = ConstantHistory(np.broadcast_to(x0(np.zeros(1))[:1, 0], (batch, ex.design.system.n)).copy())
            start = time.perf_counter()
            simulate(ex.design, xs, ex.z_history, T=min(ex.T, 2 * ex.design.window), engine=engine)
            out.append((name, engine, time.perf_counter() - start))
    return out
