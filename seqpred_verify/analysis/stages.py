"""Stage errors of the sequential predictors and the proofs' differential inequalities, on a trajectory.

State feedback (proof of Theorem 1): ``z_0 = x`` and the stage errors are (er)

.. math:: e_i(t) = z_i(t) - z_{i-1}(t + d/m), \\qquad i = 1..m,

which telescope to (zm): :math:`z_m(t) = x(t+d) + \\sum_{j=0}^{m-1} e_{m-j}(t + j d/m)`.
Output feedback (proof of Theorem 3): (e0) :math:`\\tilde e_0(t) = \\hat z_0(t) - x(t-\\tau)`, (ei')
:math:`\\tilde e_i(t) = \\hat z_i(t) - \\hat z_{i-1}(t + H)`, ``H = (d + tau)/m``, and (zm2)
:math:`\\hat z_m(t) = x(t+d) + \\sum_{j=0}^{m} \\tilde e_{m-j}(t + jH)`.

Derivatives come from the dynamics: the right derivatives ``dy`` that the integrator evaluates at
the saved points (``simulate(..., save_derivative=True)``), never from finite differences.

With ``V_i = |e_i|^2`` and ``V_i' = 2 e_i . e_i'`` the proofs claim, for ``t`` where the window lies
in the data (``t >= window``),

* (dv1'), state stage 1: ``V_1' <= -a V_1 + b max_{[t - w, t]} V_1``;
* (dvi'), state stage ``i >= 2``: the same plus ``c_1 max_{[t - d/m, t]} V_{i-1}`` with
  ``c_1 = (k^2 + k^4 (d/m)^2) / eps_0``;
* (DV12), output stage 1: plus ``c_3 max_{[t, t + H]} V~_0``, ``c_3 = (L_F L_h)^2 (1 + K^2 H^2) / eps_1``;
* (DVi2), output stage ``i >= 2``: plus ``c_4 max_{[t - H, t]} V~_{i-1}``, ``c_4 = (K^2 + K^4 H^2) / eps_1``;

with ``(a, b, w, eps_0 | eps_1)`` from :func:`seqpred_verify.control.theorems.state_stage_constants` /
:func:`~seqpred_verify.control.theorems.output_stage_constants`, as printed (``"stated"``) or as (e1) supports
(``"corrected"``). The input coefficients are the same in both: the correction concerns the
``e_i`` factor of (e1cs)/(eics)/(ine1)/(ine2) only. For state stage 1 the integrated conclusion
(Lemma 1, Halanay) is checked too: ``V_1(t) <= max_{[t_0 - w, t_0]} V_1 exp(-lambda (t - t_0))`` for
every grid time ``t_0 >= w`` and ``t >= t_0``, ``lambda = halanay_rate(a, b, w)`` where ``a > b``.

Where the proof's Young weight ``eps_0`` / ``eps_1`` is <= 0 (its inequality is then undefined, and
this is so for the paper's own pendulum designs) the weight ``eps / 2`` is used instead: the Young
step holds for any positive weight, so the inequality remains a consequence of the proof's estimates.

The increment estimates that feed these inequalities, (e1cs) / (eics) / (ine1) / (ine2),
``int_{t-H}^t |e_i'| <= g H max |e_i| (+ input term)``, are checked by
:func:`check_increment_estimate` (``g`` = the gain as printed, gain + Lipschitz constant corrected).

Window maxima are those of the cubic Hermite interpolant of ``(V, V')`` on each sample interval (a
sampled maximum would under-estimate the right-hand side and report spurious violations); a
window that is not a whole number of samples is widened to one (which can only hide, not invent, a
violation). A stage error is a difference of ``O(|x|)`` quantities, so its numerical error follows
``|x|``, not ``|e_i|``: with a reference run at half the step (``stage_errors(result, reference)``)
that error is estimated and propagated. A violation is an excess ``lhs - rhs > rtol * (|lhs| + |rhs
terms|) + propagated numerical error``: a simulation finding, never a certificate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._dataset import DatasetIO, Layout
from ..certificates import SpectralResult, halanay_rate, spectral_abscissa
from ..control.closedloop import called
from ..control.design import OutputFeedbackDesign, StateFeedbackDesign
from ..control.result import ClosedLoopResult
from ..control.theorems import BoundKind, StageConstants, output_stage_constants, state_stage_constants
from ..errors import InputError
from ..verdict import Check

__all__ = [
    "StageErrors",
    "Violations",
    "InequalityCheck",
    "EstimateCheck",
    "ExactRates",
    "exact_plant_rate",
    "jacobians_at_origin",
    "stage_errors",
    "check_increment_estimate",
    "check_stage_inequality",
    "check_stage_inequalities",
    "exact_stage_rates",
    "RTOL",
]

RTOL = 1e-6
"""Default relative tolerance of a violation, on top of the estimated numerical error."""
SAFETY = 2.0
"""Factor on the difference from the reference simulation (the RK4 error of the coarse run is ~16/15 of it)."""
_JACOBIAN_STEP = 1e-6  # central differences at the origin: error O(step^2) for smooth f


@dataclass(frozen=True, eq=False)
class StageErrors(DatasetIO):
    """Stage errors of one simulated closed loop (batch axis first).

    :meth:`save` writes them to a NetCDF file that :meth:`load` reads back; :meth:`to_xarray` and
    :meth:`to_pandas` (rows ``(member, t)``, columns ``e_<stage>_<component>``, ...) convert them.

    Attributes
    ----------
    kind : {"state", "output"}
    t : ndarray (S_e,)
        Times at which every stage error is defined (``t <= T - spacing``).
    e, de : ndarray (B, S_e, n_stages, n)
        Stage errors and their right derivatives: ``e_1..e_m`` (state) or ``e~_0..e~_m`` (output). ``e~_0``
        is NaN for ``t < tau`` (``x(t - tau)`` lies in the history, which the result does not store).
    first : int
        Stage number of ``e[:, :, 0]``: 1 (state) or 0 (output).
    spacing, d, tau, dt : float
        ``d/m`` or ``(d + tau)/m``, the delays and the save interval.
    m : int
    prediction_t : ndarray (S_d,)
    prediction_error : ndarray (B, S_d, n)
        ``z_m(t) - x(t + d)``.
    prediction_error_estimate : ndarray (B, S_d)
        Estimated numerical error of its norm (as ``error_estimate``).
    error_estimate, derivative_error_estimate : ndarray (B, S_e, n_stages)
        Estimated numerical error of ``|e_i|`` and ``|e_i'|``: ``SAFETY`` times the difference from a
        reference simulation with a smaller step (zeros without a reference: then only rounding is
        allowed for). A stage error is a difference of ``O(|x|)`` quantities, so its numerical error
        follows ``|x|``, not ``|e_i|``: without it, a decayed error's discretisation floor would be
        read as data.
    identity_residual : ndarray (B,)
        ``max_t |z_m(t) - x(t + d) - sum of shifted stage errors|`` ((zm) or (zm2)); NaN for a
        blown-up member.
    identity : Check
        Verdict on (zm) / (zm2).
    """

    kind: str
    t: np.ndarray
    e: np.ndarray
    de: np.ndarray
    first: int
    spacing: float
    d: float
    tau: float
    dt: float
    m: int
    prediction_t: np.ndarray
    prediction_error: np.ndarray
    prediction_error_estimate: np.ndarray
    error_estimate: np.ndarray
    derivative_error_estimate: np.ndarray
    identity_residual: np.ndarray
    identity: Check

    _layout: ClassVar[Layout] = Layout(
        dims={
            "t": ("t",),
            "e": ("member", "t", "stage", "state"),
            "de": ("member", "t", "stage", "state"),
            "prediction_t": ("prediction_t",),
            "prediction_error": ("member", "prediction_t", "state"),
            "prediction_error_estimate": ("member", "prediction_t"),
            "error_estimate": ("member", "t", "stage"),
            "derivative_error_estimate": ("member", "t", "stage"),
            "identity_residual": ("member",),
        },
        coords=lambda r: {
            "member": np.arange(r.e.shape[0]),
            "stage": np.arange(r.first, r.first + r.e.shape[2]),
            "state": np.arange(1, r.e.shape[3] + 1),
        },
        index=("member", "t"),
    )

    @property
    def stages(self) -> range:
        """The stage numbers held: ``1..m`` or ``0..m``."""
        return range(self.first, self.m + 1)

    def stage(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(e_i, e_i')``, each of shape (B, S_e, n)."""
        if i not in self.stages:
            raise InputError("stage", i, f"must lie in {self.first}..{self.m}", "pass a stage number of this loop")
        return self.e[:, :, i - self.first], self.de[:, :, i - self.first]

    def norm(self, i: int) -> np.ndarray:
        """``|e_i(t)|``, shape (B, S_e)."""
        return np.linalg.norm(self.stage(i)[0], axis=-1)

    def uncertainty(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Estimated numerical errors of ``e_i`` and ``e_i'`` (norms), each (B, S_e)."""
        self.stage(i)
        return self.error_estimate[:, :, i - self.first], self.derivative_error_estimate[:, :, i - self.first]

    def defined_from(self, i: int) -> float:
        """First time at which stage ``i`` is defined (``tau`` for ``e~_0``, else 0)."""
        return self.tau if (self.kind == "output" and i == 0) else float(self.t[0])


@dataclass(frozen=True, eq=False)
class Violations:
    """Violations as records (one entry per violating sample).

    Attributes
    ----------
    member : ndarray of int
        Batch index.
    time : ndarray
    excess : ndarray
        ``lhs - rhs`` (> 0).
    relative : ndarray
        ``excess / scale`` with ``scale`` the sum of the magnitudes of the terms.
    """

    member: np.ndarray
    time: np.ndarray
    excess: np.ndarray
    relative: np.ndarray

    @property
    def count(self) -> int:
        """Number of violating samples."""
        return int(self.time.size)

    def summary(self) -> str:
        """One line: count, first time, largest relative excess."""
        if not self.count:
            return "no violation"
        worst = int(np.argmax(self.relative))
        return (
            f"{self.count} violating sample(s), first at t = {self.time.min():.4g}, worst relative excess "
            f"{self.relative[worst]:.3g} at t = {self.time[worst]:.4g} (member {self.member[worst]})"
        )


@dataclass(frozen=True, eq=False)
class InequalityCheck:
    """The proof's differential inequality for one stage, held against a trajectory.

    Attributes
    ----------
    stage : int
    kind : {"stated", "corrected"}
    constants : StageConstants
        ``(a, b, window, young)`` and the label (dv1'), (dvi'), (DV12) or (DVi2).
    young, a : float
        The Young weight and decay coefficient used (the proof's, or ``eps / 2`` where the proof's weight
        is <= 0; see :func:`_young_and_input`).
    input_coefficient : float
        ``c_1``, ``c_3`` or ``c_4`` (0 for state stage 1).
    t : ndarray (S_c,)
        Checked times.
    lhs, rhs : ndarray (B, S_c)
        ``V_i'`` and the right-hand side (NaN where not checkable).
    violations : Violations
    halanay_rate : float or None
        ``lambda`` of Lemma 1 for ``V`` (the norm decays at ``lambda / 2``), state stage 1 with ``a > b``.
    halanay_violations : Violations or None
        Samples with ``V(t) > max_{[t_0 - w, t_0]} V exp(-lambda (t - t_0))`` (state stage 1 only).
    check : Check
    """

    stage: int
    kind: BoundKind
    constants: StageConstants
    young: float
    a: float
    input_coefficient: float
    t: np.ndarray
    lhs: np.ndarray
    rhs: np.ndarray
    violations: Violations
    halanay_rate: float | None
    halanay_violations: Violations | None
    check: Check

    @property
    def norm_rate(self) -> float | None:
        """The guaranteed decay rate of ``|e_i|``: ``lambda / 2`` where Halanay applies, else None."""
        if not self.constants.valid:
            return None
        return 0.5 * float(halanay_rate(self.constants.a, self.constants.b, self.constants.window))


@dataclass(frozen=True, eq=False)
class ExactRates:
    """Exact decay rates of the stage errors' dynamics linearised at the origin.

    Attributes
    ----------
    predictor : SpectralResult
        ``e' = J_0 e + sum_j J_j e(t - delta_j) - k e(t - spacing)``: the homogeneous part of every stage
        ``i >= 1`` (for output feedback ``J`` is the Jacobian of ``x -> F(x, xd, 0, h(x))``; for a
        Luenberger observer its ``L C`` terms cancel and ``J`` is that of ``f``).
    observer : SpectralResult or None
        ``e~_0' = J^F_0 e~_0 + sum_j J^F_j e~_0(t - delta_j)``, ``J^F`` the Jacobian of ``F`` in its state at
        fixed ``y`` (output feedback only).
    jacobians : ndarray (k + 1, n, n)
        ``J_0, J_1..J_k`` of the predictor dynamics (central differences at the origin).
    """

    predictor: SpectralResult
    observer: SpectralResult | None
    jacobians: np.ndarray

    def rate(self, stage: int) -> float:
        """Exact rate of the homogeneous part of ``stage`` (the observer's for stage 0)."""
        if stage == 0:
            if self.observer is None:
                raise InputError("stage", stage, "must be >= 1 for state feedback", "pass a predictor stage")
            return self.observer.decay_rate
        return self.predictor.decay_rate

    def cascade_rate(self, stage: int) -> float:
        """The rate the cascade allows at ``stage``: the slowest homogeneous rate of stages ``<= stage``."""
        rates = [self.predictor.decay_rate] if stage >= 1 else []
        if self.observer is not None:
            rates.append(self.observer.decay_rate)
        return min(rates)


def _shift_index(span: float, dt: float, name: str) -> int:
    k = int(round(span / dt))
    if abs(k * dt - span) > 1e-9 * max(1.0, span):
        raise InputError(
            name,
            span,
            f"must be a multiple of the save interval {dt:.6g}",
            "simulate with the default save_dt rounding (closedloop aligns it)",
        )
    return k


def _raw_errors(result: ClosedLoopResult) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """``(e, de, first, kH, kd)`` of (er) or (e0)-(ei'), see :func:`stage_errors`."""
    if not isinstance(result, ClosedLoopResult):
        raise InputError("result", result, "must be a ClosedLoopResult", "pass the output of simulate(...)")
    if result.dy is None:
        raise InputError("result.dy", None, "must hold the right derivatives", "simulate with save_derivative=True")
    if result.m < 1 or result.t.size < 2:
        raise InputError(
            "result.m",
            result.m,
            "must be >= 1 with at least 2 saved times",
            "simulate a loop with predictors over a horizon longer than the save interval",
        )
    t = result.t
    B, S, n = result.x.shape
    dt = float(t[1] - t[0])
    kH = _shift_index(result.spacing, dt, "spacing")
    kd = _shift_index(result.d, dt, "d")
    S_e = S - kH
    if S_e < 1:
        raise InputError("T", float(t[-1]), f"must exceed the spacing {result.spacing:.6g}", "simulate longer")
    blocks = result.dy.reshape(B, S, -1, n)
    dx, dz = blocks[:, :, 0], blocks[:, :, 1:]
    if result.kind == "state":
        prev, dprev = np.concatenate([result.x[:, :, None], result.z[:, :, :-1]], axis=2), blocks[:, :, :-1]
        e = result.z[:, :S_e] - prev[:, kH:]
        de = dz[:, :S_e] - dprev[:, kH:]
        first = 1
    else:
        k_tau = _shift_index(result.tau, dt, "tau")
        e0, de0 = np.full((B, S, n), np.nan), np.full((B, S, n), np.nan)
        e0[:, k_tau:] = result.z[:, k_tau:, 0] - result.x[:, : S - k_tau]
        de0[:, k_tau:] = dz[:, k_tau:, 0] - dx[:, : S - k_tau]
        e = np.concatenate([e0[:, :S_e, None], result.z[:, :S_e, 1:] - result.z[:, kH:, :-1]], axis=2)
        de = np.concatenate([de0[:, :S_e, None], dz[:, :S_e, 1:] - dz[:, kH:, :-1]], axis=2)
        first = 0
    return e, de, first, kH, kd


def _error_estimates(
    result: ClosedLoopResult, reference: ClosedLoopResult | None, e: np.ndarray, de: np.ndarray, pred: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Estimates of the discretisation error of the stage errors, their derivatives and the prediction errors: the
    difference from ``reference`` (times :data:`SAFETY`), zero without one."""
    if reference is None:
        return np.zeros(e.shape[:3]), np.zeros(e.shape[:3]), np.zeros(pred.shape[:2])
    t = result.t
    if (
        not isinstance(reference, ClosedLoopResult)
        or reference.t.shape != t.shape
        or not np.allclose(reference.t, t, rtol=0.0, atol=1e-9)
        or reference.x.shape != result.x.shape
        or reference.kind != result.kind
        or reference.m != result.m
    ):
        raise InputError(
            "reference",
            reference,
            "must be the same loop and batch saved on the same grid",
            "simulate the same design and histories with a smaller h and the same save_dt",
        )
    e_ref, de_ref = _raw_errors(reference)[:2]
    S_d = result.prediction_t.size
    est = SAFETY * np.linalg.norm(e - e_ref, axis=-1)
    dest = SAFETY * np.linalg.norm(de - de_ref, axis=-1)
    pest = SAFETY * np.linalg.norm(pred - (reference.prediction - reference.x_ahead[:, :S_d]), axis=-1)
    return est, dest, pest


def _identity_check(result: ClosedLoopResult, e: np.ndarray, first: int, kH: int, kd: int) -> tuple[np.ndarray, Check]:
    """The identity (zm) / (zm2), ``z_m(t) = x(t + d) + sum of the shifted stage errors``, on every member: the
    residuals and the check."""
    t, m, B = result.t, result.m, result.x.shape[0]
    S_e = e.shape[1]
    terms = m + 1 - first  # (zm): e_m..e_1; (zm2): e~_m..e~_0
    S_id = S_e - (terms - 1) * kH
    residual = np.full(B, np.nan)
    if S_id > 0:
        shifted = sum(e[:, j * kH : j * kH + S_id, m - j - first] for j in range(terms))
        residual = np.max(np.abs(result.z[:, :S_id, -1] - result.x[:, kd : kd + S_id] - shifted), axis=(1, 2))
    scale = max(1.0, float(np.nanmax(np.abs(result.z)))) if np.any(np.isfinite(result.z)) else 1.0
    tol = 8.0 * (terms + 2) * np.finfo(float).eps * scale
    label = "(zm)" if first else "(zm2)"
    if S_id < 1 or not np.all(np.isfinite(residual)):
        identity = Check(
            f"stages.identity{label}",
            "inconclusive",
            f"{label} could not be checked on every member (horizon too short or blown-up data)",
            evidence={"residual": residual, "tolerance": tol},
        )
    else:
        worst = float(residual.max())
        identity = Check(
            f"stages.identity{label}",
            "holds" if worst <= tol else "violated",
            f"{label}: max |z_m(t) - x(t + d) - sum of shifted stage errors| = {worst:.3g} over "
            f"t in [0, {t[S_id - 1]:.6g}] (tolerance {tol:.3g})",
            margin=tol - worst,
            evidence={"residual": residual, "tolerance": tol, "t_end": t[S_id - 1]},
        )
    return residual, identity


def stage_errors(result: ClosedLoopResult, reference: ClosedLoopResult | None = None) -> StageErrors:
    """Compute the stage errors (er) / (e0)-(ei'), their derivatives and the identity (zm) / (zm2).

    Parameters
    ----------
    result : ClosedLoopResult
        From :func:`seqpred_verify.control.simulate.simulate` with ``save_derivative=True`` and ``m >= 1``.
    reference : ClosedLoopResult, optional
        The same loop simulated with a smaller step (e.g. ``h / 2``) on the same save grid; its
        difference gives :attr:`StageErrors.error_estimate`.

    Returns
    -------
    StageErrors
    """
    e, de, first, kH, kd = _raw_errors(result)
    t, m = result.t, result.m
    S_d = result.prediction_t.size
    pred = result.prediction - result.x_ahead[:, :S_d]
    est, dest, pest = _error_estimates(result, reference, e, de, pred)
    S_e = e.shape[1]
    residual, identity = _identity_check(result, e, first, kH, kd)
    return StageErrors(
        result.kind,
        t[:S_e],
        e,
        de,
        first,
        result.spacing,
        result.d,
        result.tau,
        float(t[1] - t[0]),
        m,
        result.prediction_t,
        pred,
        pest,
        est,
        dest,
        residual,
        identity,
    )


def _segment_max(V: np.ndarray, dV: np.ndarray, dt: float) -> np.ndarray:
    """Max of the cubic Hermite interpolant of ``(V, V')`` on each interval: (B, S) -> (B, S - 1)."""
    v0, v1, m0, m1 = V[:, :-1], V[:, 1:], dt * dV[:, :-1], dt * dV[:, 1:]
    a3 = 2.0 * v0 + m0 - 2.0 * v1 + m1
    a2 = -3.0 * v0 - 2.0 * m0 + 3.0 * v1 - m1
    best = np.maximum(v0, v1)
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = np.sqrt(np.maximum(a2 * a2 - 3.0 * a3 * m0, 0.0))
        linear = np.abs(a3) <= 1e-14 * (np.abs(a2) + np.abs(m0))
        candidates = [
            np.where(linear, -m0 / (2.0 * a2), (-a2 + disc) / (3.0 * a3)),
            np.where(linear, np.nan, (-a2 - disc) / (3.0 * a3)),
        ]
    for s in candidates:
        inside = (s > 0) & (s < 1)
        s = np.where(inside, s, 0.0)
        value = ((a3 * s + a2) * s + m0) * s + v0
        best = np.where(inside, np.maximum(best, value), best)
    return best


def _window_max(V: np.ndarray, dV: np.ndarray, dt: float, back: float, ahead: float) -> np.ndarray:
    """``max_{[t - back, t + ahead]}`` of the Hermite interpolant at each sample; NaN off the data."""
    kb, ka = math.ceil(back / dt - 1e-9), math.ceil(ahead / dt - 1e-9)
    B, S = V.shape
    out = np.full((B, S), np.nan)
    width = kb + ka
    if S - width < 1:
        return out
    seg = _segment_max(V, dV, dt)
    windows = np.lib.stride_tricks.sliding_window_view(V, width + 1, axis=1).max(axis=-1)
    if width:
        windows = np.maximum(windows, np.lib.stride_tricks.sliding_window_view(seg, width, axis=1).max(axis=-1))
    out[:, kb : S - ka] = windows
    return out


def _records(mask: np.ndarray, t: np.ndarray, excess: np.ndarray, scale: np.ndarray) -> Violations:
    member, index = np.nonzero(mask)
    return Violations(member, t[index], excess[member, index], excess[member, index] / scale[member, index])


def _young_and_input(
    kind: str, stage: int, c: StageConstants, gain: float, spacing: float, lh_gain: float, eps: float
) -> tuple[float, float, float]:
    """``(young, a, coefficient)`` used: ``c_1`` of (dvi'), ``c_3`` of (DV12), ``c_4`` of (DVi2) (0 for (dv1')).

    Where the proof's Young weight is <= 0 (its inequality is then undefined) the weight ``eps / 2``
    is used instead: the Young step holds for any positive weight, so the inequality stays a claim of
    the proof's estimates, checkable on the trajectory (its Halanay conclusion is lost anyway).
    """
    if kind == "state" and stage == 1:
        return 0.0, c.a, 0.0
    young = c.young if c.young > 0 else 0.5 * eps
    a = c.a + 2.0 * (c.young - young)
    if kind == "output" and stage == 1:
        return young, a, lh_gain**2 * (1.0 + gain**2 * spacing**2) / young
    return young, a, (gain**2 + gain**4 * spacing**2) / young


def _energy(e: np.ndarray, de: np.ndarray, err: np.ndarray, derr: np.ndarray) -> tuple[np.ndarray, ...]:
    """``V = |e|^2``, ``V' = 2 e.e'`` and bounds on their numerical errors from those of ``|e|``, ``|e'|``."""
    ne, nde = np.linalg.norm(e, axis=-1), np.linalg.norm(de, axis=-1)
    V, dV = np.sum(e * e, axis=-1), 2.0 * np.sum(e * de, axis=-1)
    return V, dV, (2.0 * ne + err) * err, 2.0 * (nde * err + ne * derr + err * derr)


def _stage_setup(
    errors: StageErrors, design: StateFeedbackDesign | OutputFeedbackDesign, stage: int, kind: BoundKind
) -> tuple[bool, StageConstants, float]:
    """Validate a stage check's arguments; return ``(is_state, constants, L_F L_h)``."""
    state = isinstance(design, StateFeedbackDesign)
    if not state and not isinstance(design, OutputFeedbackDesign):
        raise InputError(
            "design",
            design,
            "must be a StateFeedbackDesign or OutputFeedbackDesign",
            "pass the design that was simulated",
        )
    if (errors.kind == "state") != state or errors.m != design.m or abs(errors.spacing - design.spacing) > 1e-12:
        raise InputError(
            "design",
            design,
            f"must be the design simulated (kind {errors.kind}, m = {errors.m}, spacing {errors.spacing:.6g})",
            "pass the design whose simulation gave errors",
        )
    if not 1 <= stage <= design.m or isinstance(stage, bool):
        raise InputError("stage", stage, f"must be an integer in 1..{design.m}", "pass a predictor stage")
    if kind not in ("stated", "corrected"):
        raise InputError("kind", kind, "must be 'stated' or 'corrected'", "pick one")
    delta = design.system.max_delay
    if isinstance(design, StateFeedbackDesign):
        return True, state_stage_constants(design.L_f, design.eps, design.d, design.m, delta, stage, kind), 0.0
    c = output_stage_constants(design.L_F, design.L_h, design.eps, design.d, design.tau, design.m, delta, stage, kind)
    return False, c, design.L_F * design.L_h


def _halanay_violations(
    V: np.ndarray,
    dV_err: np.ndarray,
    own: np.ndarray,
    c: StageConstants,
    rate: float,
    t: np.ndarray,
    dt: float,
    checkable: np.ndarray,
    rtol: float,
) -> Violations:
    """Samples where ``V`` (less its error) exceeds the Halanay bound ``min_s (max_window V)(s) e^{-rate (t - s)}``."""
    own_hi = own + _window_max(dV_err, np.zeros_like(V), dt, c.window, 0.0)
    with np.errstate(divide="ignore"):
        shifted = np.where(checkable & (own_hi > 0), np.log(np.where(own_hi > 0, own_hi, 1.0)), np.inf)
    log_bound = np.minimum.accumulate(shifted + rate * t, axis=1) - rate * t
    bound = np.exp(log_bound)
    over = checkable & np.isfinite(bound) & (V - dV_err > bound * (1.0 + rtol))
    return _records(over, t, V - bound, np.where(bound > 0, bound, 1.0))


def _inequality_verdict(
    verdict_id: str,
    name: str,
    checked: int,
    violations: Violations,
    rate: float | None,
    hviol: Violations | None,
    evidence: dict[str, object],
) -> Check:
    """The verdict of a stage inequality: inconclusive without a checked sample, violated on a violation of the
    inequality or of the Halanay bound, else holds (simulation evidence)."""
    if not checked:
        return Check(
            verdict_id, "inconclusive", f"{name}: no sample where the window lies in finite data", evidence=evidence
        )
    if violations.count or (hviol is not None and hviol.count):
        parts = [f"differential inequality: {violations.summary()}"]
        if hviol is not None:
            parts.append(f"Halanay bound (lambda = {rate:.6g}): {hviol.summary()}")
        return Check(verdict_id, "violated", f"{name} fails on the trajectory: " + "; ".join(parts), evidence=evidence)
    extra = "" if hviol is None else f" and the Halanay bound with lambda = {rate:.6g}"
    return Check(
        verdict_id,
        "holds",
        f"{name} holds{extra} at all {checked} checked samples (simulation evidence)",
        evidence=evidence,
    )


def check_stage_inequality(
    errors: StageErrors,
    design: StateFeedbackDesign | OutputFeedbackDesign,
    stage: int,
    kind: BoundKind,
    *,
    rtol: float = RTOL,
) -> InequalityCheck:
    """Check the proof's inequality (dv1') / (dvi') / (DV12) / (DVi2) for ``stage`` on the trajectory.

    Parameters
    ----------
    errors : StageErrors
        From :func:`stage_errors` of a simulation of ``design``.
    design : StateFeedbackDesign or OutputFeedbackDesign
        Supplies ``L_f`` (or ``L_F``, ``L_h``), ``eps``, ``d``, ``tau``, ``m`` and the state delay.
    stage : int
        ``1..m``.
    kind : {"stated", "corrected"}
        Printed constants or corrected ones.
    rtol : float
        Relative tolerance of a violation.

    Returns
    -------
    InequalityCheck
    """
    state, c, lh_gain = _stage_setup(errors, design, stage, kind)
    young, a, coef = _young_and_input(errors.kind, stage, c, design.gain, design.spacing, lh_gain, design.eps)
    V, dV, dV_err, dV_der = _energy(*errors.stage(stage), *errors.uncertainty(stage))
    dt, H = errors.dt, errors.spacing
    own = _window_max(V, dV, dt, c.window, 0.0)
    noise = dV_der + a * dV_err + c.b * _window_max(dV_err, np.zeros_like(V), dt, c.window, 0.0)
    if coef:
        Vp, dVp, Vp_err, _ = _energy(*errors.stage(stage - 1), *errors.uncertainty(stage - 1))
        back, ahead = (0.0, H) if (not state and stage == 1) else (H, 0.0)
        inp = coef * _window_max(Vp, dVp, dt, back, ahead)
        noise = noise + coef * _window_max(Vp_err, np.zeros_like(V), dt, back, ahead)
    else:
        inp = np.zeros_like(V)
    rhs = -a * V + c.b * own + inp
    scale = np.abs(dV) + a * V + c.b * own + np.abs(inp)
    excess = dV - rhs
    checkable = np.isfinite(excess) & np.isfinite(noise)
    flagged = checkable & (excess > rtol * scale + noise)
    violations = _records(flagged, errors.t, excess, np.where(scale > 0, scale, 1.0))
    rate, hviol = None, None
    if state and stage == 1 and c.valid:
        rate = float(halanay_rate(c.a, c.b, c.window))
        hviol = _halanay_violations(V, dV_err, own, c, rate, errors.t, dt, checkable, rtol)
    verdict_id = f"stages.{c.label}.stage{stage}.{kind}"
    evidence: dict[str, object] = {
        "a": c.a,
        "b": c.b,
        "window": c.window,
        "young": c.young,
        "young_used": young,
        "a_used": a,
        "input_coefficient": coef,
        "checked_samples": int(checkable.sum()),
        "violations": violations.count,
        "rtol": rtol,
        "error_estimate": bool(np.any(errors.error_estimate > 0)),
    }
    if hviol is not None:
        evidence |= {"halanay_rate_V": rate, "halanay_violations": hviol.count}
    substituted = (
        ""
        if young == c.young
        else (f" (the proof's Young weight {c.young:.4g} <= 0; checked with {young:.4g} instead)")
    )
    name = f"{c.label} stage {stage} ({kind}){substituted}"
    check = _inequality_verdict(verdict_id, name, int(checkable.sum()), violations, rate, hviol, evidence)
    return InequalityCheck(
        stage, kind, c, young, a, coef, errors.t, dV, np.where(checkable, rhs, np.nan), violations, rate, hviol, check
    )


def check_stage_inequalities(
    errors: StageErrors,
    design: StateFeedbackDesign | OutputFeedbackDesign,
    *,
    kinds: tuple[BoundKind, ...] = ("stated", "corrected"),
    rtol: float = RTOL,
) -> tuple[InequalityCheck, ...]:
    """:func:`check_stage_inequality` for every predictor stage ``1..m`` and every kind (stage-major)."""
    return tuple(
        check_stage_inequality(errors, design, i, kind, rtol=rtol) for i in range(1, design.m + 1) for kind in kinds
    )


@dataclass(frozen=True, eq=False)
class EstimateCheck:
    """The proof's increment estimate (e1cs) / (eics) / (ine1) / (ine2) for one stage, on a trajectory.

    ``int_{t-H}^t |e_i'(s)| ds <= g H max_{[t - w, t]} |e_i| + c H max_{input window} |e_{i-1}|``.

    Attributes
    ----------
    stage : int
    kind : {"stated", "corrected"}
    label : str
    factor : float
        ``g``: the gain ``k`` / ``K`` as printed, ``L_f + k`` / ``L_F + L_F L_h + K`` corrected.
    input_factor : float
        ``c``: 0 for state stage 1, ``L_F L_h`` for output stage 1, the gain for stages ``>= 2``.
    t : ndarray (S_c,)
    lhs, rhs : ndarray (B, S_c)
        The integral (trapezoid rule on the saved ``|e_i'|``) and the bound (NaN where not checkable).
    ratio : ndarray (B, S_c)
        ``lhs / (H max |e_i|)``: the factor the data need (the input term not subtracted); the
        evidence's ``max_ratio`` is its maximum over samples whose numerical error is below ``rtol``.
    violations : Violations
    check : Check
    """

    stage: int
    kind: BoundKind
    label: str
    factor: float
    input_factor: float
    t: np.ndarray
    lhs: np.ndarray
    rhs: np.ndarray
    ratio: np.ndarray
    violations: Violations
    check: Check


QUADRATURE_RTOL = 1e-2
"""Relative tolerance of :func:`check_increment_estimate` (the trapezoid rule on ``|e'|``, which has kinks)."""


def _window_integral(speed: np.ndarray, dt: float, k: int) -> np.ndarray:
    """``int_{t - k dt}^t speed`` by the trapezoidal rule at each sample (NaN for the first ``k``)."""
    integral = np.full(speed.shape, np.nan)
    cumulative = np.concatenate(
        [np.zeros((speed.shape[0], 1)), np.cumsum(0.5 * (speed[:, 1:] + speed[:, :-1]) * dt, axis=1)], axis=1
    )
    integral[:, k:] = cumulative[:, k:] - cumulative[:, :-k]
    return integral


def _estimate_verdict(
    verdict_id: str, name: str, checked: int, violations: Violations, need: float, evidence: dict[str, object]
) -> Check:
    """The verdict of an increment estimate: inconclusive without a checkable sample, violated on a violation, else
    holds (simulation evidence)."""
    if not checked:
        return Check(verdict_id, "inconclusive", f"{name}: no checkable sample", evidence=evidence)
    if violations.count:
        return Check(
            verdict_id,
            "violated",
            f"{name} fails on the trajectory: {violations.summary()}; the data "
            f"need int |e'| / (H max |e|) up to {need:.4g}",
            evidence=evidence,
        )
    return Check(
        verdict_id,
        "holds",
        f"{name} holds at all {checked} checked samples "
        f"(largest int |e'| / (H max |e|) = {need:.4g}; simulation evidence)",
        evidence=evidence,
    )


def check_increment_estimate(
    errors: StageErrors,
    design: StateFeedbackDesign | OutputFeedbackDesign,
    stage: int,
    kind: BoundKind,
    *,
    rtol: float = QUADRATURE_RTOL,
) -> EstimateCheck:
    """Check the increment estimate of ``stage`` that feeds its inequality: (e1cs), (eics), (ine1) or (ine2).

    The printed estimates bound ``|e_i'|`` by the gain times the window maximum of ``|e_i|``; (e1) and
    (de1') give the gain plus the Lipschitz constant (``kind="corrected"``). Arguments as in
    :func:`check_stage_inequality`; a violation is ``lhs > (1 + rtol) rhs + H max |de_i error|``.
    """
    state, c, lh_gain = _stage_setup(errors, design, stage, kind)
    factor = design.gain if kind == "stated" else design.gain_base + design.gain
    input_factor = 0.0 if (state and stage == 1) else (lh_gain if stage == 1 else design.gain)
    label = ("(e1cs)" if stage == 1 else "(eics)") if state else ("(ine1)" if stage == 1 else "(ine2)")
    dt, H = errors.dt, errors.spacing
    e, de = errors.stage(stage)
    V, dV, _, _ = _energy(e, de, *errors.uncertainty(stage))
    integral = _window_integral(np.linalg.norm(de, axis=-1), dt, int(round(H / dt)))
    own = np.sqrt(_window_max(V, dV, dt, c.window, 0.0))
    rhs = factor * H * own
    if input_factor:
        Vp, dVp, _, _ = _energy(*errors.stage(stage - 1), *errors.uncertainty(stage - 1))
        back, ahead = (0.0, H) if (not state and stage == 1) else (H, 0.0)
        rhs = rhs + input_factor * H * np.sqrt(_window_max(Vp, dVp, dt, back, ahead))
    noise = H * _window_max(errors.uncertainty(stage)[1], np.zeros_like(V), dt, H, 0.0)
    checkable = np.isfinite(integral) & np.isfinite(rhs) & np.isfinite(noise)
    excess = integral - rhs
    flagged = checkable & (excess > rtol * rhs + noise)
    violations = _records(flagged, errors.t, excess, np.where(rhs > 0, rhs, 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(checkable, integral / (H * own), np.nan)
    verdict_id = f"stages.{label}.stage{stage}.{kind}"
    significant = checkable & (noise <= rtol * rhs)  # samples whose ratio is not numerical noise
    need = float(np.max(ratio[significant])) if significant.any() else math.nan
    evidence: dict[str, object] = {
        "factor": factor,
        "input_factor": input_factor,
        "max_ratio": need,
        "rtol": rtol,
        "checked_samples": int(checkable.sum()),
        "violations": violations.count,
    }
    name = f"{label} stage {stage} ({kind}, factor {factor:.4g})"
    check = _estimate_verdict(verdict_id, name, int(checkable.sum()), violations, need, evidence)
    return EstimateCheck(
        stage,
        kind,
        label,
        factor,
        input_factor,
        errors.t,
        integral,
        np.where(checkable, rhs, np.nan),
        ratio,
        violations,
        check,
    )


def jacobians_at_origin(
    func: Callable[[np.ndarray, np.ndarray], np.ndarray], n: int, k: int, name: str = "func"
) -> np.ndarray:
    """``d func / d(x, xd_1..xd_k)`` at the origin by central differences, shape ``(k + 1, n, n)``.

    ``func(x, xd)`` is vectorised like a vector field without input (``x``: (..., n), ``xd``: (..., k, n)); an
    output of another shape or not real raises :class:`~seqpred_verify.errors.InputError` naming ``name``.
    """
    step = _JACOBIAN_STEP
    probes = np.einsum("ab,cd->acbd", np.eye(k + 1), np.eye(n)).reshape((k + 1) * n, k + 1, n) * step
    both = np.concatenate([probes, -probes])
    out = called(name, func, (len(both), n), both[:, 0], both[:, 1:]).reshape(2, k + 1, n, n)  # [sign, slot, col, row]
    return np.swapaxes((out[0] - out[1]) / (2.0 * step), 1, 2)


def exact_plant_rate(design: StateFeedbackDesign | OutputFeedbackDesign) -> SpectralResult:
    """Exact rate of the delay-free closed loop ``x' = f(x, xd, alpha(x))`` (Assumption 1, (s2)) linearised at 0."""
    system, alpha = design.system, design.controller.alpha

    def loop(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        return called("f", system.f, (len(x), system.n), x, xd, called("alpha", alpha, (len(x), system.p), x))

    J = jacobians_at_origin(loop, system.n, system.k, "f(x, xd, alpha(x))")
    return spectral_abscissa(J[0], [(dl, J[j + 1]) for j, dl in enumerate(system.delays)])


def exact_stage_rates(design: StateFeedbackDesign | OutputFeedbackDesign) -> ExactRates:
    """Exact decay rates of the stage-error dynamics linearised at the origin (spectral abscissa).

    Stage ``i >= 1``: (e1)/(ei) or (de1')/(dei') with the previous stage's error set to zero,
    ``e' = J_0 e + sum_j J_j e(t - delta_j) - k e(t - spacing)``. Stage 0 (output feedback): (de0),
    ``e~_0' = J^F_0 e~_0 + sum_j J^F_j e~_0(t - delta_j)``.
    """
    system = design.system
    n, k, p = system.n, system.k, system.p
    delays = system.delays
    if isinstance(design, StateFeedbackDesign):

        def pred(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return called("f", system.f, (len(x), n), x, xd, np.zeros((len(x), p)))

        obs_map = None
    else:
        F, h = design.observer.F, system.h
        assert h is not None

        def pred(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            y = called("h", h, (len(x), system.q), x)
            return called("observer", F, (len(x), n), x, xd, np.zeros((len(x), p)), y)

        def obs_map(x: np.ndarray, xd: np.ndarray) -> np.ndarray:
            return called("observer", F, (len(x), n), x, xd, np.zeros((len(x), p)), np.zeros((len(x), system.q)))

    J = jacobians_at_origin(pred, n, k, "the predictor map")
    predictor = spectral_abscissa(
        J[0], [(dl, J[j + 1]) for j, dl in enumerate(delays)] + [(design.spacing, -design.gain * np.eye(n))]
    )
    observer = None
    if obs_map is not None:
        JF = jacobians_at_origin(obs_map, n, k, "the observer map")
        observer = spectral_abscissa(JF[0], [(dl, JF[j + 1]) for j, dl in enumerate(delays)])
    return ExactRates(predictor, observer, J)
