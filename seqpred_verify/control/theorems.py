"""The paper's conditions on the number of predictors m, as printed and as a correct proof supports.

Each bound is a function of the theorem (and its constants), so corrected bounds found by
``proofs/`` sit beside the stated ones. A bound ``m > value`` is strict, as in the paper.

Stated (as printed):

* Theorem 1, (m): ``m > (L_f + 1)^2 d`` with predictor gain ``L_f + 1``.
* Theorem 2 / Corollary 1 / Theorem 5, (m'), (m''): ``m > (L_f + eps)^2 d`` with gain ``L_f + eps``.
* Theorem 3, (mo): ``m > (L_F + L_F L_h + 1)^2 (d + tau)``.
* Theorem 4 / Corollary 2 / Theorem 6, (mo'), (mo''): ``m > (L_F + L_F L_h + eps)^2 (d + tau)``.

Corrected (``proofs/theorem1.py``, ``proofs/theorem3.py``): the estimate (e1cs) bounds ``||e_1'(s)||`` by
``(L_f + 1) max ||e_1||``, but (e1) gives ``||e_1'|| <= L_f ||e_t^1||_c + k ||e_1(s - d/m)||``, i.e.
``(L_f + k)`` times the max, with ``k`` the gain. With that factor, Halanay's condition ``a > b`` of
(dv1') reads ``k - L_f > k (L_f + k) d / m``, so

* state feedback, gain ``k = L_f + eps`` (``eps = 1`` for Theorem 1): ``m > k (L_f + k) d / eps``;
* output feedback, gain ``K = L_F + L_F L_h + eps``: ``m > K (L_F + L_F L_h + K) (d + tau) / eps``
  (the same correction in (ine1) and (ine2)).

The stated bound of Theorem 2 does not follow even from the printed (e1cs): with gain ``L_f + eps``
the printed steps give ``m > (L_f + eps)^2 d / eps``, not ``(L_f + eps)^2 d``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .._validate import nonnegative, positive, positive_int
from ..errors import InputError

__all__ = [
    "BoundKind",
    "MBound",
    "StageConstants",
    "output_bounds",
    "output_stage_constants",
    "state_bounds",
    "state_stage_constants",
]

BoundKind = Literal["stated", "corrected"]


@dataclass(frozen=True)
class MBound:
    """A lower bound ``m > value`` on the number of predictors, and whether a design meets it.

    Attributes
    ----------
    theorem : str
        Which result the bound belongs to (e.g. ``"Theorem 2 / Corollary 1"``).
    label : str
        The paper's equation label, e.g. ``"(m')"``.
    kind : {"stated", "corrected"}
        As printed, or as a correct proof supports.
    formula : str
        The bound as a formula.
    value : float
        The right-hand side; the condition is ``m > value``.
    m_min : int
        The smallest integer that satisfies it.
    m : int
        The design's m.
    met : bool
        ``m > value``.
    margin : float
        ``m - value`` (positive when met).
    """

    theorem: str
    label: str
    kind: BoundKind
    formula: str
    value: float
    m_min: int
    m: int
    met: bool
    margin: float

    def to_json(self) -> dict[str, object]:
        """A JSON-serialisable dict."""
        return dict(self.__dict__)


def _bound(theorem: str, label: str, kind: BoundKind, formula: str, value: float, m: int) -> MBound:
    if not math.isfinite(value) or value > 1e15:
        raise InputError(
            "constants",
            value,
            f"give a bound {label} of {value:.3g}, beyond any usable m (> 1e15)",
            "check the Lipschitz constants and delays (they overflow the bound)",
        )
    return MBound(theorem, label, kind, formula, value, math.floor(value) + 1, m, m > value, m - value)


def _eps(eps: float) -> float:
    """eps = 1 is Theorem 1 / 3; eps in (0, 1) Theorem 2 / 4 (Corollary 2 allows (0, 1])."""
    eps = positive("eps", eps)
    if eps > 1:
        raise InputError(
            "eps", eps, "must lie in (0, 1]", "use eps = 1 for Theorems 1 and 3, a value in (0, 1) for Theorems 2 and 4"
        )
    return eps


def state_bounds(L_f: float, eps: float, d: float, m: int) -> tuple[MBound, ...]:
    """Bounds on m for state feedback with predictor gain ``L_f + eps``.

    ``eps = 1`` is Theorem 1 ((m)); ``eps`` in (0, 1) is Theorem 2 / Corollary 1 ((m'), (m'')), which
    Theorem 5 reuses. Returns the stated bound and the corrected one.
    """
    L_f, d, m = nonnegative("L_f", L_f), positive("d", d), positive_int("m", m)
    eps = _eps(eps)
    k = L_f + eps
    if eps == 1.0:
        thm, label, stated = "Theorem 1", "(m)", "(L_f + 1)^2 d"
    else:
        thm, label, stated = "Theorem 2 / Corollary 1", "(m')", "(L_f + eps)^2 d"
    return (
        _bound(thm, label, "stated", stated, k * k * d, m),
        _bound(thm, label, "corrected", "(L_f + eps) (2 L_f + eps) d / eps", k * (L_f + k) * d / eps, m),
    )


def output_bounds(L_F: float, L_h: float, eps: float, d: float, tau: float, m: int) -> tuple[MBound, ...]:
    """Bounds on m for output feedback with predictor gain ``K = L_F + L_F L_h + eps``.

    ``eps = 1`` is Theorem 3 ((mo)); ``eps`` in (0, 1] is Theorem 4 / Corollary 2 ((mo'), (mo'')),
    which Theorem 6 reuses. Returns the stated bound and the corrected one.
    """
    L_F, L_h = nonnegative("L_F", L_F), nonnegative("L_h", L_h)
    d, tau, m = positive("d", d), positive("tau", tau), positive_int("m", m)
    eps = _eps(eps)
    s = L_F + L_F * L_h
    K = s + eps
    if eps == 1.0:
        thm, label, stated = "Theorem 3", "(mo)", "(L_F + L_F L_h + 1)^2 (d + tau)"
    else:
        thm, label, stated = "Theorem 4 / Corollary 2", "(mo')", "(L_F + L_F L_h + eps)^2 (d + tau)"
    return (
        _bound(thm, label, "stated", stated, K * K * (d + tau), m),
        _bound(
            thm,
            label,
            "corrected",
            "(L_F + L_F L_h + eps) (2 (L_F + L_F L_h) + eps) (d + tau) / eps",
            K * (s + K) * (d + tau) / eps,
            m,
        ),
    )


@dataclass(frozen=True)
class StageConstants:
    """Halanay constants of one predictor stage: ``V' <= -a V + b max_{[-window, 0]} V (+ input terms)``.

    ``V = |e_i|^2``, so where ``a > b`` the norm ``|e_i|`` decays (for stage 1 of state feedback, or
    with the previous stage's error at zero) at ``halanay_rate(a, b, window) / 2``.

    Attributes
    ----------
    stage : int
        ``i`` (1..m).
    kind : {"stated", "corrected"}
    label : str
        The paper's inequality: (dv1'), (dvi'), (DV12) or (DVi2).
    a, b, window : float
    young : float
        The Young's-inequality weight (eps_0 or eps_1) used, 0 where none enters.
    valid : bool
        ``a > b`` (Halanay's condition; Lemma 1 / Lemma 3).
    """

    stage: int
    kind: BoundKind
    label: str
    a: float
    b: float
    window: float
    young: float
    valid: bool


def state_stage_constants(
    L_f: float, eps: float, d: float, m: int, delta: float, stage: int, kind: BoundKind
) -> StageConstants:
    """Constants of (dv1') (stage 1) and (dvi') (stages >= 2) for gain ``k = L_f + eps``.

    Printed: ``int ||e_i'|| <= k (d/m) max||e_i||`` (e1cs)/(eics), hence ``b = 2 (L_f + k^2 d/m)``; the
    correct factor is ``(L_f + k)``: ``b = 2 (L_f + k (L_f + k) d/m)``. ``a = 2 k`` for stage 1 and
    ``2 (k - eps_0)`` after the Young step of (dvi'), with ``eps_0`` half the slack of ``a > b``
    (the paper's ``eps_0 = (1 - (L_f + 1)^2 d/m) / 2`` for Theorem 1). The window is ``delta + 2 d/m``.
    """
    eps = _eps(eps)
    k, hp = L_f + eps, d / m
    growth = k * k if kind == "stated" else k * (L_f + k)
    b = 2.0 * (L_f + growth * hp)
    young = 0.0 if stage == 1 else 0.5 * (eps - growth * hp)
    a = 2.0 * (k - young)
    return StageConstants(
        stage, kind, "(dv1')" if stage == 1 else "(dvi')", a, b, delta + 2 * hp, young, a > b and young >= 0
    )


def output_stage_constants(
    L_F: float, L_h: float, eps: float, d: float, tau: float, m: int, delta: float, stage: int, kind: BoundKind
) -> StageConstants:
    """Constants of (DV12) (stage 1) and (DVi2) (stages >= 2) for gain ``K = L_F + L_F L_h + eps``.

    ``a = 2 (K - eps_1)``, ``b = 2 (L_F + L_F L_h + g H)`` with ``H = (d + tau)/m``, ``g = K^2`` as printed
    and ``g = K (L_F + L_F L_h + K)`` corrected, ``eps_1`` half the slack (the paper's
    ``eps_1 = (1 - K^2 (d + tau)/m) / 2`` for Theorem 3). The window is ``delta + 2 H``.
    """
    eps = _eps(eps)
    s = L_F + L_F * L_h
    K, H = s + eps, (d + tau) / m
    growth = K * K if kind == "stated" else K * (s + K)
    young = 0.5 * (eps - growth * H)
    a, b = 2.0 * (K - young), 2.0 * (s + growth * H)
    return StageConstants(
        stage, kind, "(DV12)" if stage == 1 else "(DVi2)", a, b, delta + 2 * H, young, a > b and young >= 0
    )
