"""Assertion helpers for property-based tests: simulation evidence of global asymptotic stability.

:func:`gas_evidence` simulates a design (:func:`seqpred_verify.simulate`) from a batch of initial
histories and judges, for the plant and for every predictor stage, whether the simulated norm
decays: no blow-up, a final norm small against the peak, and a positive fitted decay rate
(:func:`seqpred_verify.analysis.fit_envelope`; a power law is accepted where the closed loop is GAS
but not exponentially stable, e.g. ``scalar-cubic``). :func:`assert_gas` raises an
:class:`AssertionError` that names what failed: the signal, the batch member, its histories, the
final norm and the fitted rate.

``predictor=False`` judges the loop without predictors, ``u(t) = alpha(x(t))`` applied through the input
delay (:func:`~seqpred_verify.control.closedloop.simulate_no_predictor`): the baseline that the predictors
are there to fix, so that a property test can state "without a predictor this design is not GAS".

This is **simulation evidence, not a certificate**: a finite horizon, a finite batch and a fixed-step
integrator can support GAS (Theorems 1-4 conclude it), never prove it. Every :class:`Check` made
here has ``certified=False``.

The stage errors are those of the proofs, on the saved grid (``spacing`` is an index shift):

* state feedback (sq'): ``e_i(t) = z_i(t) - z_{i-1}(t + d/m)``, ``i = 1..m``, ``z_0 = x`` (their sum along
  the shifts telescopes to the prediction error ``z_m(t) - x(t + d)``);
* output feedback (sqo'): the observer error ``e_0(t) = zhat_0(t) - x(t - tau)`` and
  ``e_i(t) = zhat_i(t) - zhat_{i-1}(t + (d + tau)/m)``, ``i = 1..m``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._validate import nonnegative, positive
from ..analysis import EnvelopeFit, fit_envelope
from ..control.closedloop import simulate_no_predictor
from ..control.design import OutputFeedbackDesign, StateFeedbackDesign
from ..control.result import ClosedLoopResult
from ..control.simulate import simulate
from ..errors import InputError
from ..model.history import CallableHistory, ConcatHistory, History, StackedHistory
from ..verdict import Check, VerdictValue

__all__ = [
    "SignalEvidence",
    "GasEvidence",
    "stage_errors",
    "gas_evidence",
    "judge_gas",
    "assert_gas",
    "describe_member",
]


@dataclass(frozen=True, eq=False)
class SignalEvidence:
    """Decay evidence for one signal (the plant, the observer error or a stage error) over the batch.

    Attributes
    ----------
    name : str
        ``"plant"``, ``"observer"`` or ``"stage i"``.
    t : ndarray (S,)
        Times of the signal.
    norm : ndarray (B, S)
        Euclidean norm per member (NaN after a blow-up).
    fit : EnvelopeFit
        Envelope fitted on ``t >= t_min`` (arrays of shape (B,)).
    initial, peak, final : ndarray (B,)
        First, largest and last norm.
    passed : ndarray of bool (B,)
    reasons : tuple of str
        One per member: empty when it passed, else what failed.
    """

    name: str
    t: np.ndarray
    norm: np.ndarray
    fit: EnvelopeFit
    initial: np.ndarray
    peak: np.ndarray
    final: np.ndarray
    passed: np.ndarray
    reasons: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class GasEvidence:
    """The outcome of :func:`gas_evidence`: per-signal evidence, checks and failure messages.

    Attributes
    ----------
    result : ClosedLoopResult
        The simulation.
    signals : tuple of SignalEvidence
        Plant first, then the observer (output feedback) and stages ``1..m``.
    checks : tuple of Check
        One per signal, ``id = "gas.<signal>"``, ``certified=False`` (simulation evidence).
    failures : tuple of str
        One message per failing (signal, member), naming the member's histories.
    """

    result: ClosedLoopResult
    signals: tuple[SignalEvidence, ...]
    checks: tuple[Check, ...]
    failures: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """True when every signal of every member passed."""
        return not self.failures

    def signal(self, name: str) -> SignalEvidence:
        """The evidence of the signal called ``name``."""
        for s in self.signals:
            if s.name == name:
                return s
        raise InputError("name", name, f"must be one of {[s.name for s in self.signals]}", "pick a listed signal")


def stage_errors(result: ClosedLoopResult) -> tuple[tuple[str, np.ndarray, np.ndarray], ...]:
    """The proofs' stage errors of a simulated closed loop (module docstring).

    Returns
    -------
    tuple of (name, t, e)
        ``e`` has shape ``(B, S_i, n)`` at the times ``t`` (``S_i,``): ``("observer", ...)`` first for
        output feedback, then ``("stage i", ...)`` for ``i = 1..m``.
    """
    if not isinstance(result, ClosedLoopResult):
        raise InputError("result", result, "must be a ClosedLoopResult", "pass the output of simulate(...)")
    t, x, z = result.t, result.x, result.z
    if result.m == 0 or t.size < 2:
        return ()
    dt = t[1] - t[0]
    shift = int(round(result.spacing / dt))
    S = t.size
    out = []
    if result.kind == "output":
        lag = int(round(result.tau / dt))
        out.append(("observer", t[lag:], z[:, lag:, 0] - x[:, : S - lag]))
        chain = z  # zhat_0 .. zhat_m
    else:
        chain = np.concatenate([x[:, :, None], z], axis=2)  # z_0 = x, z_1 .. z_m
    for i in range(1, chain.shape[2]):
        out.append((f"stage {i}", t[: S - shift], chain[:, : S - shift, i] - chain[:, shift:, i - 1]))
    return tuple(out)


def describe_member(history: object, b: int) -> str:
    """A compact description of batch member ``b`` of a history (or of a constant array-like)."""
    if history is None:
        return "(not given)"
    if not isinstance(history, History):
        return f"constant {np.array2string(np.asarray(history, dtype=float), precision=4)}"
    if isinstance(history, StackedHistory):
        for part in history.parts:
            if b < part.batch:
                return describe_member(part, b)
            b -= part.batch
    if isinstance(history, ConcatHistory):
        return "[" + " | ".join(describe_member(p, b if p.batch > 1 else 0) for p in history.parts) + "]"
    if isinstance(history, CallableHistory):
        return f"CallableHistory({history.func!r}; phi(0) = {np.array2string(history(np.zeros(1))[b, 0], precision=4)})"
    items = []
    for f in dataclasses.fields(history):  # type: ignore[arg-type]
        v = getattr(history, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[0] == history.batch:
            v = v[b if history.batch > 1 else 0]
        text = np.array2string(v, precision=4, separator=", ") if isinstance(v, np.ndarray) else repr(v)
        items.append(f"{f.name}={' '.join(text.split())}")
    return f"{type(history).__name__}({', '.join(items)})"


def _judge(
    name: str,
    t: np.ndarray,
    e: np.ndarray,
    *,
    t_min: float,
    final_ratio: float,
    min_rate: float,
    allow_power: bool,
    atol: float,
) -> SignalEvidence:
    """Evidence of decay of one signal ``e`` (B, S, n)."""
    norm = np.linalg.norm(e, axis=-1)
    fit = fit_envelope(t, norm, t_min=t_min)
    with np.errstate(invalid="ignore"):
        finite = np.all(np.isfinite(norm), axis=1)
        peak = np.where(finite, np.max(np.where(finite[:, None], norm, 0.0), axis=1), np.nan)
    initial, final = norm[:, 0], norm[:, -1]
    reasons = []
    for b in range(norm.shape[0]):
        fb = f"{fit.message[b]}"
        if not finite[b]:
            reasons.append(f"blew up or became non-finite (fit: {fb})")
        elif peak[b] <= atol:
            reasons.append("")
        elif final[b] > final_ratio * peak[b] + atol:
            reasons.append(
                f"final norm {final[b]:.4g} > {final_ratio:g} x peak {peak[b]:.4g} "
                f"(initial {initial[b]:.4g}); fit: {fb}"
            )
        elif fit.kind[b] in ("exponential", "power") and fit.rate[b] > min_rate:
            reasons.append("")  # the exponential envelope (an upper bound on the window) decays
        elif fit.kind[b] == "power" and allow_power and fit.power_exponent[b] > 0:
            reasons.append("")  # the power-law envelope decays
        else:
            want = f"an envelope rate > {min_rate:g}" + (" or a power-law decay" if allow_power else "")
            reasons.append(
                f"fitted decay is {fit.kind[b]} with rate {fit.rate[b]:.4g}, need {want} "
                f"(final {final[b]:.4g}, peak {peak[b]:.4g}); fit: {fb}"
            )
    passed = np.array([not r for r in reasons], dtype=bool)
    return SignalEvidence(name, t, norm, fit, initial, peak, final, passed, tuple(reasons))


def _check(sig: SignalEvidence, min_rate: float) -> Check:
    rates = np.where(np.isin(sig.fit.kind, ("exponential", "power")), sig.fit.rate, np.nan)
    growing = (~np.isfinite(sig.peak)) | (np.nan_to_num(rates, nan=0.0) < 0)
    verdict: VerdictValue = "holds" if sig.passed.all() else ("violated" if growing.any() else "inconclusive")
    margin = float(np.nanmin(rates) - min_rate) if np.isfinite(rates).any() else None
    bad = np.flatnonzero(~sig.passed)
    message = (
        f"{sig.name}: every member decays (simulation evidence, not a certificate)"
        if not bad.size
        else f"{sig.name}: {bad.size} of {sig.passed.size} member(s) fail; first, member {bad[0]}: "
        f"{sig.reasons[bad[0]]}"
    )
    return Check(
        f"gas.{sig.name.replace(' ', '_')}",
        verdict,
        message,
        certified=False,
        margin=margin,
        evidence={
            "rate": sig.fit.rate,
            "kind": sig.fit.kind.tolist(),
            "power_exponent": sig.fit.power_exponent,
            "initial": sig.initial,
            "peak": sig.peak,
            "final": sig.final,
            "failing_members": bad,
        },
    )


def gas_evidence(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    T: float,
    final_ratio: float = 1e-2,
    min_rate: float = 0.0,
    allow_power: bool = False,
    t_min: float | None = None,
    stages: bool = True,
    atol: float = 1e-12,
    predictor: bool = True,
    **simulate_kwargs: object,
) -> GasEvidence:
    """Simulate ``design`` from a batch of histories and gather GAS evidence (not a certificate).

    A member passes for a signal when it stays finite (no blow-up), its final norm is at most
    ``final_ratio`` times its peak (plus ``atol``), and the exponential upper envelope fitted on
    ``t >= t_min`` (:func:`~seqpred_verify.analysis.fit_envelope`, kind ``"exponential"`` or ``"power"``)
    decays at a rate ``> min_rate`` or, with ``allow_power``, the fit is a power law ``t^-p`` with
    ``p > 0``. A signal that never exceeds ``atol`` passes.

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
    x_history, z_history : History or array_like
        As for :func:`seqpred_verify.simulate` (batch axis first).
    T : float
        Horizon.
    final_ratio : float
        Largest accepted ``final / peak`` (in (0, 1]).
    min_rate : float
        Smallest accepted exponential rate (>= 0).
    allow_power : bool
        Accept a power-law decay (GAS without exponential stability).
    t_min : float, optional
        Start of the fit window; default ``d + tau`` (before it the input has not reached the plant).
    stages : bool
        Also judge the observer and stage errors (:func:`stage_errors`).
    atol : float
        Absolute tolerance on the norms.
    predictor : bool
        False: simulate the loop without predictors, ``u(t) = alpha(x(t))`` through the input delay ``d``
        (state feedback only; ``z_history`` is not used and only the plant is judged).
    **simulate_kwargs
        ``h_max``, ``h``, ``save_dt``, ``blowup_threshold`` for :func:`seqpred_verify.simulate` (for
        ``predictor=False``: ``h_max``, ``save_dt``, ``blowup_threshold``).
    """
    options = _options(final_ratio, min_rate, allow_power, t_min, atol)  # validated before the simulation
    if predictor:
        result = simulate(design, x_history, z_history, T=T, **simulate_kwargs)  # type: ignore[arg-type]
        return _evidence(result, x_history, z_history, stages, options)
    if not isinstance(design, StateFeedbackDesign):
        raise InputError(
            "predictor",
            predictor,
            "can be False only for a state-feedback design (u(t) = alpha(x(t)) through the delay)",
            "use predictor=True for output feedback",
        )
    unknown = sorted(set(simulate_kwargs) - {"h_max", "save_dt", "blowup_threshold"})
    if unknown:
        raise InputError(
            "simulate_kwargs", unknown, "are not options of the loop without predictor", "pass h_max or save_dt only"
        )
    result = simulate_no_predictor(design.system, design.controller, x_history, d=design.d, T=T, **simulate_kwargs)  # type: ignore[arg-type]
    return _evidence(result, x_history, None, False, options)


def judge_gas(
    result: ClosedLoopResult,
    x_history: object = None,
    z_history: object = None,
    *,
    final_ratio: float = 1e-2,
    min_rate: float = 0.0,
    allow_power: bool = False,
    t_min: float | None = None,
    stages: bool = True,
    atol: float = 1e-12,
) -> GasEvidence:
    """GAS evidence from an existing simulation (criteria as in :func:`gas_evidence`).

    ``x_history`` and ``z_history`` are only described in the failure messages.
    """
    if not isinstance(result, ClosedLoopResult):
        raise InputError("result", result, "must be a ClosedLoopResult", "pass the output of simulate(...)")
    return _evidence(result, x_history, z_history, stages, _options(final_ratio, min_rate, allow_power, t_min, atol))


def _options(
    final_ratio: float, min_rate: float, allow_power: bool, t_min: float | None, atol: float
) -> dict[str, object]:
    """Validated criteria of :func:`gas_evidence` (``t_min`` None: resolved per result)."""
    final_ratio = positive("final_ratio", final_ratio)
    if final_ratio > 1:
        raise InputError("final_ratio", final_ratio, "must lie in (0, 1]", "pass e.g. 0.01")
    return {
        "final_ratio": final_ratio,
        "min_rate": nonnegative("min_rate", min_rate),
        "allow_power": bool(allow_power),
        "t_min": None if t_min is None else nonnegative("t_min", t_min),
        "atol": nonnegative("atol", atol),
    }


def _evidence(
    result: ClosedLoopResult, x_history: object, z_history: object, stages: bool, options: dict[str, object]
) -> GasEvidence:
    """Judge every signal of ``result`` with validated ``options``."""
    shift = max(result.spacing, result.tau) if stages and result.m else 0.0
    if result.t.size < 2 or result.t[-1] <= shift:
        raise InputError(
            "T",
            float(result.t[-1]),
            f"must exceed the predictor spacing and tau ({shift:g}) so that the stage errors have samples",
            "simulate over a longer horizon",
        )
    opts = dict(options)
    if opts["t_min"] is None:
        opts["t_min"] = result.d + result.tau
    signals = [_judge("plant", result.t, result.x, **opts)]  # type: ignore[arg-type]
    if stages:
        signals += [_judge(name, t, e, **opts) for name, t, e in stage_errors(result)]  # type: ignore[arg-type]
    failures = []
    for sig in signals:
        for b in np.flatnonzero(~sig.passed):
            failures.append(
                f"{sig.name}, batch member {b}: {sig.reasons[b]}"
                f"\n    x history: {describe_member(x_history, int(b))}"
                f"\n    z history: {describe_member(z_history, int(b))}"
            )
    min_rate = float(opts["min_rate"])  # type: ignore[arg-type]
    return GasEvidence(result, tuple(signals), tuple(_check(s, min_rate) for s in signals), tuple(failures))


def assert_gas(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    x_history: object,
    z_history: object = 0.0,
    *,
    T: float,
    **options: object,
) -> GasEvidence:
    """Assert simulation evidence of GAS for every member of a batch (see :func:`gas_evidence`).

    Simulation evidence only, not a certificate. Returns the :class:`GasEvidence` on success. With
    ``predictor=False`` the loop without predictors is judged (:func:`gas_evidence`); to assert that it is
    *not* GAS, expect the ``AssertionError`` (``pytest.raises(AssertionError)``).

    Raises
    ------
    AssertionError
        Listing every failing signal and batch member with its histories, final norm and fitted rate.
    """
    evidence = gas_evidence(design, x_history, z_history, T=T, **options)  # type: ignore[arg-type]
    if not evidence.passed:
        loop = (
            f"no predictor: u(t) = alpha(x(t)) through d = {design.d:g}"
            if options.get("predictor", True) is False
            else f"m = {design.m}, d = {design.d:g}{f', tau = {design.tau:g}' if design.kind == 'output' else ''}"
        )
        head = f"no GAS evidence for {design.system.name} ({loop}, T = {T:g}): {len(evidence.failures)} failure(s)"
        raise AssertionError("\n".join([head, *evidence.failures]))
    return evidence
