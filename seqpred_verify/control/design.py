"""Designs: the delay-free controller, the observer, and the sequential-predictor parameters.

A design records the gain, m, the spacing (``d/m`` or ``(d + tau)/m``) and, for its theorem, the bound
on m as printed and as corrected (:mod:`seqpred_verify.control.theorems`), with whether and by how much it is
met. Asking for a guarantee (``require="stated"`` or ``"corrected"``) raises
:class:`~seqpred_verify.errors.GuaranteeError` when m is below that bound.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from .._validate import as_array, nonnegative, positive, positive_int
from ..errors import GuaranteeError, InputError
from ..model.system import RetardedSystem
from .theorems import MBound, output_bounds, state_bounds

__all__ = [
    "Controller",
    "linear_controller",
    "Observer",
    "luenberger",
    "StateFeedbackDesign",
    "OutputFeedbackDesign",
    "state_feedback",
    "output_feedback",
    "Design",
]

Require = Literal["stated", "corrected"] | None


@dataclass(frozen=True, eq=False)
class Controller:
    """A delay-free feedback ``u = alpha(x)`` (Assumption 1), vectorised: ``(..., n) -> (..., p)``.

    ``K`` is the gain matrix when the law is linear (``alpha(x) = K x``).
    """

    alpha: Callable[[np.ndarray], np.ndarray]
    K: np.ndarray | None = None
    name: str = "alpha"

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.alpha(x)


def linear_controller(K: object, name: str = "u = K x") -> Controller:
    """The linear law ``u = K x``; ``K`` has shape ``(p, n)`` (a 1-D ``K`` is one input)."""
    Km = as_array("K", K)
    Km = Km[None, :] if Km.ndim == 1 else Km
    if Km.ndim != 2:
        raise InputError("K", K, "must have shape (p, n)", "pass a gain matrix")
    Km.setflags(write=False)
    return Controller(alpha=lambda x: x @ Km.T, K=Km, name=name)


@dataclass(frozen=True, eq=False)
class Observer:
    """An observer map ``F(x, xd, u, y)`` (Assumption 2, eq. (obs)), vectorised like ``f``.

    ``L`` is the gain of a Luenberger observer ``F = f(x, xd, u) + L (y - h(x))``; then the closed
    loop evaluates ``f`` once for the plant and all predictors together.
    """

    F: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    L: np.ndarray | None = None
    name: str = "F"


def luenberger(system: RetardedSystem, L: object) -> Observer:
    """The Luenberger observer ``F = f(xhat, xhat_d, u) + L (y - h(xhat))`` (error matrix ``A - L C``).

    The paper's (pob) prints ``- L (y - xhat_1)``, whose error dynamics are ``(A + L C) e + G_0``; for its
    ``L = [1, 1.5]^T`` that matrix is unstable. The sign here is the one that makes (err) read
    ``(A - L C) e + G_0`` as the paper's text states (proofs/ERRATA.md, entry "pob-sign").
    """
    if not isinstance(system, RetardedSystem):
        raise InputError(
            "system", system, "must be a RetardedSystem", "build it with RetardedSystem(...) or lure_system(...)"
        )
    if system.h is None:
        raise InputError(
            "system",
            system.name,
            "must have an output map h for an observer",
            "build the system with h (or H for a Lur'e system)",
        )
    Lm = as_array("L", L)
    Lm = Lm[:, None] if Lm.ndim == 1 else Lm
    if Lm.shape != (system.n, system.q):
        raise InputError("L", L, f"must have shape (n, q) = ({system.n}, {system.q})", "pass one column per output")
    Lm.setflags(write=False)
    f, h = system.f, system.h

    def F(x: np.ndarray, xd: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        return f(x, xd, u) + (y - h(x)) @ Lm.T

    return Observer(F=F, L=Lm, name=f"Luenberger L={Lm.ravel().tolist()}")


def _check_controller(system: RetardedSystem, controller: Controller) -> None:
    if not isinstance(system, RetardedSystem):
        raise InputError(
            "system", system, "must be a RetardedSystem", "build it with RetardedSystem(...) or lure_system(...)"
        )
    if not isinstance(controller, Controller):
        raise InputError(
            "controller",
            controller,
            "must be a Controller",
            "wrap alpha with Controller(alpha) or use linear_controller(K)",
        )
    probe = np.zeros((2, 3, system.n))
    try:
        out = np.asarray(controller(probe))
    except Exception as exc:  # the user's law failed on a (2, 3, n) batch: say so with the shapes
        raise InputError(
            "controller",
            controller.name,
            f"raised {type(exc).__name__}: {exc} on input of shape {probe.shape}",
            f"make alpha map (..., n={system.n}) to (..., p={system.p})",
        ) from exc
    if out.shape != (2, 3, system.p):
        raise InputError(
            "controller",
            controller.name,
            f"must map (..., n={system.n}) to (..., p={system.p}); returned shape {out.shape} for input {probe.shape}",
            "vectorise alpha over leading axes",
        )


def _check_observer(system: RetardedSystem, observer: Observer) -> None:
    """The observer map must be callable and map this system's shapes: (..., n), (..., k, n), (..., p), (..., q)."""
    if not callable(observer.F):
        raise InputError(
            "observer.F",
            observer.F,
            "must be callable as F(x, xd, u, y)",
            "pass a function or use luenberger(system, L)",
        )
    n, k, p, q = system.n, system.k, system.p, system.q
    args = (np.zeros((2, n)), np.zeros((2, k, n)), np.zeros((2, p)), np.zeros((2, q)))
    try:
        shape = np.shape(observer.F(*args))
    except Exception as exc:  # the user's map failed on this system's shapes: say so
        shape, why = None, f"raised {type(exc).__name__}: {exc}"
    else:
        why = f"returned shape {shape}"
    if shape != (2, n) or (observer.L is not None and np.shape(observer.L) != (n, q)):
        if shape == (2, n):
            why = f"has a gain L of shape {np.shape(np.asarray(observer.L))}"
        raise InputError(
            "observer",
            observer.name,
            f"must be an observer of system {system.name!r}: F(x (2, {n}), xd (2, {k}, {n}), u (2, {p}), y (2, {q})) "
            f"must return shape (2, {n}); it {why}",
            "build the observer for this system (luenberger(system, L) or Observer(F) with its shapes)",
        )


def _basis(basis: object) -> None:
    if basis not in ("stated", "corrected"):
        raise InputError("basis", basis, "must be 'stated' or 'corrected'", "pick the bound that sets the default m")


def _require(bounds: tuple[MBound, ...], require: Require, m: int) -> None:
    if require is None:
        return
    if require not in ("stated", "corrected"):
        raise InputError("require", require, "must be None, 'stated' or 'corrected'", "pick one")
    b = next(b for b in bounds if b.kind == require)
    if not b.met:
        raise GuaranteeError(
            "m",
            m,
            f"must satisfy the {require} bound {b.label} of {b.theorem}: m > {b.formula} = {b.value:.6g}",
            f"use m >= {b.m_min} (the bound also depends on eps), or require=None for no guarantee",
        )


@dataclass(frozen=True, eq=False)
class StateFeedbackDesign:
    """State feedback with sequential predictors, eq. (sq) / (sq') / (sq3).

    ``u(t) = alpha(z_m(t))``; predictor ``i`` runs ``f(z_i, z_i(t - delta), u(t - d + i d/m))
    - gain (z_i(t - d/m) - z_{i-1}(t))``, with ``z_0 = x``.
    """

    system: RetardedSystem
    controller: Controller
    d: float
    m: int
    gain: float
    L_f: float
    eps: float
    bounds: tuple[MBound, ...]

    kind: ClassVar[Literal["state", "output"]] = "state"

    @property
    def spacing(self) -> float:
        """The prediction step ``d / m``."""
        return self.d / self.m

    @property
    def tau(self) -> float:
        """The output delay: none for state feedback."""
        return 0.0

    @property
    def observer(self) -> None:
        """No observer for state feedback."""
        return None

    @property
    def blocks(self) -> int:
        """Predictor-state blocks of the closed loop: ``z_1..z_m``."""
        return self.m

    @property
    def window(self) -> float:
        """The longest look-back of the closed loop, ``max(delta_j, d)``: every initial history covers it."""
        return max(self.system.max_delay, self.d)

    @property
    def gain_base(self) -> float:
        """The Lipschitz part of the predictor gain, ``L_f`` in ``k = L_f + eps`` (sq')."""
        return self.L_f


@dataclass(frozen=True, eq=False)
class OutputFeedbackDesign:
    """Output feedback with sequential predictors, eq. (sqo) / (sqo') / (sqo'').

    ``u(t) = alpha(zhat_m(t))``; ``zhat_0`` is the observer driven by ``u(t - d - tau)`` and
    ``y(t) = h(x(t - tau))``; predictor ``i`` runs ``F(zhat_i, zhat_i(t - delta), u(t - d - tau + i H),
    h(zhat_i)) - gain (zhat_i(t - H) - zhat_{i-1}(t))`` with ``H = (d + tau)/m``.
    """

    system: RetardedSystem
    controller: Controller
    observer: Observer
    d: float
    tau: float
    m: int
    gain: float
    L_F: float
    L_h: float
    eps: float
    bounds: tuple[MBound, ...]

    kind: ClassVar[Literal["state", "output"]] = "output"

    @property
    def spacing(self) -> float:
        """The prediction step ``(d + tau) / m``."""
        return (self.d + self.tau) / self.m

    @property
    def blocks(self) -> int:
        """Observer and predictor-state blocks of the closed loop: ``zhat_0..zhat_m``."""
        return self.m + 1

    @property
    def window(self) -> float:
        """The longest look-back of the closed loop, ``max(delta_j, d + tau)``: every initial history covers it."""
        return max(self.system.max_delay, self.d + self.tau)

    @property
    def gain_base(self) -> float:
        """The Lipschitz part of the predictor gain, ``L_F + L_F L_h`` in ``K = L_F + L_F L_h + eps`` (sqo')."""
        return self.L_F + self.L_F * self.L_h


Design = StateFeedbackDesign | OutputFeedbackDesign
"""Either design; both expose ``kind``, ``m``, ``d``, ``tau``, ``spacing``, ``gain``, ``blocks``, ``window``,
``observer`` (None for state feedback), ``gain_base``, ``eps``, ``system``, ``controller`` and ``bounds``."""


def state_feedback(
    system: RetardedSystem,
    controller: Controller,
    *,
    d: float,
    L_f: float,
    m: int | None = None,
    eps: float | None = None,
    gain: float | None = None,
    require: Require = None,
    basis: Literal["stated", "corrected"] = "stated",
) -> StateFeedbackDesign:
    """Design state feedback with sequential predictors (Theorems 1, 2, 5; Corollary 1).

    Parameters
    ----------
    system, controller
        The plant and the delay-free law of Assumption 1.
    d : float
        Input delay (> 0).
    L_f : float
        The Lipschitz constant used in the gain (a certified upper bound should be used for a
        guarantee; see :mod:`seqpred_verify.certificates.lipschitz`).
    m : int, optional
        Number of predictors; by default the smallest m meeting the ``basis`` bound.
    eps, gain : float, optional
        The gain is ``L_f + eps``; give one of them (default ``eps = 1``, Theorem 1). ``eps`` must lie
        in (0, 1].
    require : {"stated", "corrected"}, optional
        Raise :class:`GuaranteeError` unless m meets that bound.
    basis : {"stated", "corrected"}
        Which bound sets the default m.
    """
    _check_controller(system, controller)
    _basis(basis)
    d, L_f = positive("d", d), nonnegative("L_f", L_f)
    eps = _resolve_eps(eps, gain, L_f, "L_f")
    m_probe = 1 if m is None else positive_int("m", m)
    if m is None:
        m_probe = next(b for b in state_bounds(L_f, eps, d, 1) if b.kind == basis).m_min
    bounds = state_bounds(L_f, eps, d, m_probe)
    _require(bounds, require, m_probe)
    return StateFeedbackDesign(system, controller, d, m_probe, L_f + eps, L_f, eps, bounds)


def output_feedback(
    system: RetardedSystem,
    controller: Controller,
    observer: Observer,
    *,
    d: float,
    tau: float,
    L_F: float,
    L_h: float,
    m: int | None = None,
    eps: float | None = None,
    gain: float | None = None,
    require: Require = None,
    basis: Literal["stated", "corrected"] = "stated",
) -> OutputFeedbackDesign:
    """Design output feedback with sequential predictors (Theorems 3, 4, 6; Corollary 2).

    The gain is ``K = L_F + L_F L_h + eps``; other parameters as in :func:`state_feedback`.
    """
    _check_controller(system, controller)
    _basis(basis)
    if system.h is None:
        raise InputError(
            "system", system.name, "must have an output map h for output feedback", "build the system with an output"
        )
    if not isinstance(observer, Observer):
        raise InputError("observer", observer, "must be an Observer", "use luenberger(system, L) or Observer(F)")
    _check_observer(system, observer)
    d, tau = positive("d", d), positive("tau", tau)
    L_F, L_h = nonnegative("L_F", L_F), nonnegative("L_h", L_h)
    eps = _resolve_eps(eps, gain, L_F + L_F * L_h, "L_F + L_F L_h")
    m_val = 1 if m is None else positive_int("m", m)
    if m is None:
        m_val = next(b for b in output_bounds(L_F, L_h, eps, d, tau, 1) if b.kind == basis).m_min
    bounds = output_bounds(L_F, L_h, eps, d, tau, m_val)
    _require(bounds, require, m_val)
    return OutputFeedbackDesign(
        system, controller, observer, d, tau, m_val, L_F + L_F * L_h + eps, L_F, L_h, eps, bounds
    )


def _resolve_eps(eps: float | None, gain: float | None, base: float, base_name: str) -> float:
    if eps is not None and gain is not None:
        raise InputError("eps", eps, "cannot be given together with gain", "give eps or gain, not both")
    if gain is not None:
        gain = positive("gain", gain)
        eps = gain - base
        if not 0 < eps <= 1:
            raise InputError(
                "gain",
                gain,
                f"must exceed {base_name} = {base:.6g} by eps in (0, 1] (eps = {eps:.6g})",
                f"use a gain in ({base:.6g}, {base + 1:.6g}]",
            )
        return eps
    return 1.0 if eps is None else eps
