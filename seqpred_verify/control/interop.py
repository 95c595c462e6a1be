"""python-control interop: plants from a ``control.StateSpace``, gains from ``lqr``, ``lqe`` and ``place``.

Needs python-control (``pip install 'seqpred-verify[control]'``); it is imported on first use.

* :func:`from_statespace` builds the Lur'e plant
  ``x' = A x + sum_j A_j x(t - delta_j) + B u + E phi(C0 x + sum_j C_j x(t - delta_j))``, ``y = C x``
  from a continuous-time ``StateSpace(A, B, C, D = 0)`` and the nonlinearity's input matrix ``E`` and
  output (argument) matrix ``C0`` (:func:`~seqpred_verify.model.system.lure_system` keeps the matrices
  for the certificates and the compiled engine).
* :func:`to_statespace` is the other direction: the plant linearised at the origin, with the state
  delays set to zero (the delay-free model a gain is usually designed on) or dropped.
* :func:`lqr_controller` / :func:`place_controller` return the package's
  :func:`~seqpred_verify.control.design.linear_controller`, and :func:`lqe_observer` /
  :func:`place_observer` its :func:`~seqpred_verify.control.design.luenberger` observer.

Sign conventions: python-control's ``lqr`` and ``place`` return ``K`` for ``u = -K x``; the package's
laws are ``u = K x``, so the controller holds ``-K``. python-control's ``lqe`` returns ``L`` for
``xhat' = A xhat + B u + L (y - C xhat)``, the sign of :func:`~seqpred_verify.control.design.luenberger`
(error matrix ``A - L C``; proofs/ERRATA.md, entry "pob-sign", on the paper's opposite sign).

A gain designed on the linear, delay-free model is a candidate: whether it meets Assumption 1 (and an
observer Assumption 2) for the nonlinear plant with its state delays is for
:func:`~seqpred_verify.verify.checks.check_assumptions` to decide.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from .._validate import as_array
from ..errors import InputError
from ..model.system import Nonlinearity, RetardedSystem, lure_system
from .design import Controller, Observer, linear_controller, luenberger

__all__ = [
    "from_statespace",
    "to_statespace",
    "lqr_controller",
    "place_controller",
    "lqe_observer",
    "place_observer",
]

_SLOPE_STEP = 1e-6  # central difference of phi at 0: error O(step^2) for smooth phi


def _control() -> Any:
    try:
        return importlib.import_module("control")
    except ImportError:
        raise ImportError(
            "python-control is needed for seqpred_verify.control.interop and is not installed. "
            "Fix: pip install 'seqpred-verify[control]'"
        ) from None


def _statespace(name: str, plant: object, systems: bool = True) -> Any:
    """``plant`` as a continuous-time ``control.StateSpace`` (a structured RetardedSystem, when ``systems``,
    linearised by :func:`to_statespace`)."""
    if systems and isinstance(plant, RetardedSystem):
        return to_statespace(plant)
    ct = _control()
    if not isinstance(plant, ct.StateSpace):
        raise InputError(
            name,
            plant,
            "must be a control.StateSpace" + (" or a lure_system" if systems else ""),
            "build it with control.ss(A, B, C, D)" + (" or seqpred_verify.lure_system(...)" if systems else ""),
        )
    if plant.dt not in (0, None):
        raise InputError(
            name, plant, f"must be continuous-time (dt = {plant.dt})", "pass the continuous-time model (dt = 0)"
        )
    return plant


def from_statespace(
    plant: Any,
    *,
    delayed: Sequence[tuple[float, object]] = (),
    E: object | None = None,
    C0: object | None = None,
    C_delayed: Sequence[object] | None = None,
    phi: Nonlinearity | Sequence[Nonlinearity] = (),
    output: bool = True,
    name: str | None = None,
) -> RetardedSystem:
    """A Lur'e retarded plant from a continuous-time ``control.StateSpace`` and a nonlinearity.

    ``x' = A x + sum_j A_j x(t - delta_j) + B u + E phi(C0 x + sum_j C_j x(t - delta_j))``, ``y = C x``.

    Parameters
    ----------
    plant : control.StateSpace
        ``(A, B, C, D)`` with ``D = 0`` (the paper's output ``y = h(x(t - tau))`` has no feedthrough).
    delayed : sequence of (delta_j, A_j)
        State delays and their matrices, as in :func:`~seqpred_verify.model.system.lure_system`.
    E : array_like, shape (n, r), optional
        How the nonlinearity enters the state (its input matrix).
    C0 : array_like, shape (r, n), optional
        The nonlinearity's argument (its output matrix); ``C_delayed`` the delayed terms of it.
    phi : Nonlinearity or sequence of r Nonlinearity
        ``SIN``, ``TANH``, ``SAT`` or your own :class:`~seqpred_verify.model.system.Nonlinearity`.
    output : bool
        Keep ``C`` as the output matrix ``H`` (for output feedback); ``False`` for a state-feedback plant.
    name : str, optional
        Default: the StateSpace's name.

    Returns
    -------
    RetardedSystem
        With its :class:`~seqpred_verify.model.system.LureStructure`.
    """
    ss = _statespace("plant", plant, systems=False)
    D = np.asarray(ss.D, dtype=float)
    if D.size and np.any(D != 0):
        raise InputError(
            "plant.D",
            D,
            "must be zero: the paper's output y = h(x(t - tau)) has no feedthrough",
            "drop the direct term (control.ss(A, B, C, 0))",
        )
    return lure_system(
        np.asarray(ss.A, dtype=float),
        np.asarray(ss.B, dtype=float),
        delayed=delayed,
        E=E,
        C0=C0,
        C_delayed=C_delayed,
        phi=phi,
        H=np.asarray(ss.C, dtype=float) if output else None,
        name=name if name is not None else str(getattr(ss, "name", "") or "statespace plant"),
    )


def to_statespace(system: RetardedSystem, *, delays: Literal["zero", "drop"] = "zero") -> Any:
    """The plant's linearisation at the origin as a ``control.StateSpace`` (for designing gains).

    ``A = sum_j (A_j + E G C_j)`` with every state delay set to zero (``delays="zero"``), or
    ``A_0 + E G C_0`` (``"drop"``: the undelayed terms only); ``G = diag(phi_i'(0))`` by central
    differences. ``C`` is the output matrix ``H`` (the identity when the plant has no output), ``D = 0``.

    Raises
    ------
    InputError
        ``system`` is not a structured (:func:`~seqpred_verify.model.system.lure_system`) plant.
    """
    if not isinstance(system, RetardedSystem) or system.structure is None:
        raise InputError(
            "system",
            system,
            "must be a structured plant (a RetardedSystem built by lure_system or from_statespace)",
            "build it with lure_system(...) to keep its matrices",
        )
    if delays not in ("zero", "drop"):
        raise InputError("delays", delays, "must be 'zero' or 'drop'", "pick one")
    s = system.structure
    h = np.array([_SLOPE_STEP, -_SLOPE_STEP])
    G = np.diag([(p(h)[0] - p(h)[1]) / (2 * _SLOPE_STEP) for p in s.phi]) if s.phi else np.zeros((0, 0))
    terms = range(s.A.shape[0]) if delays == "zero" else range(1)
    A = sum(s.A[j] + s.E @ G @ s.C[j] for j in terms)
    C = s.H if s.H is not None else np.eye(system.n)
    ct = _control()
    return ct.ss(A, s.B, C, np.zeros((C.shape[0], system.p)), name=system.name)


def lqr_controller(plant: Any, Q: object, R: object, *, name: str = "LQR u = K x") -> Controller:
    """``u = K x`` with ``K = -K_lqr`` from ``control.lqr(A, B, Q, R)`` (cost ``int x'Qx + u'Ru``).

    Parameters
    ----------
    plant : control.StateSpace or RetardedSystem
        A structured RetardedSystem is linearised by :func:`to_statespace` (delays set to zero).
    Q, R : array_like
        State and input weights, shapes ``(n, n)`` and ``(p, p)``.
    """
    ss = _statespace("plant", plant)
    n, p = ss.A.shape[0], ss.B.shape[1]
    K, _, _ = _control().lqr(ss.A, ss.B, _weight("Q", Q, n), _weight("R", R, p))
    return linear_controller(-np.asarray(K, dtype=float), name=name)


def place_controller(plant: Any, poles: object, *, name: str = "placed u = K x") -> Controller:
    """``u = K x`` with the eigenvalues of ``A + B K`` at ``poles`` (``K = -control.place(A, B, poles)``)."""
    ss = _statespace("plant", plant)
    K = _control().place(ss.A, ss.B, _poles(poles, ss.A.shape[0]))
    return linear_controller(-np.asarray(K, dtype=float), name=name)


def _observer_model(system: RetardedSystem, plant: Any) -> Any:
    if not isinstance(system, RetardedSystem) or system.h is None:
        raise InputError(
            "system", system, "must be a RetardedSystem with an output", "build it with an output matrix H"
        )
    ss = _statespace("plant", system if plant is None else plant)
    if ss.A.shape != (system.n, system.n) or ss.C.shape != (system.q, system.n):
        raise InputError(
            "plant",
            plant,
            f"must have n = {system.n} states and q = {system.q} outputs like the system",
            "pass the linear model of this system",
        )
    return ss


def lqe_observer(
    system: RetardedSystem, QN: object, RN: object, *, G: object | None = None, plant: Any = None
) -> Observer:
    """The Luenberger observer of ``system`` with the Kalman gain ``L`` of ``control.lqe(A, G, C, QN, RN)``.

    Parameters
    ----------
    system : RetardedSystem
        The plant the observer runs on (with an output ``h``).
    QN, RN : array_like
        Process and measurement noise covariances, ``(g, g)`` and ``(q, q)``.
    G : array_like, shape (n, g), optional
        Process noise input matrix; default the identity.
    plant : control.StateSpace, optional
        The linear model ``(A, C)`` the gain is computed on; default :func:`to_statespace` of ``system``.
    """
    ss = _observer_model(system, plant)
    n, q = system.n, system.q
    Gm = np.eye(n) if G is None else as_array("G", G, ndim=2)
    if Gm.shape[0] != n:
        raise InputError("G", G, f"must have shape ({n}, g)", "pass one row per state")
    L, _, _ = _control().lqe(ss.A, Gm, ss.C, _weight("QN", QN, Gm.shape[1]), _weight("RN", RN, q))
    return luenberger(system, np.asarray(L, dtype=float))


def place_observer(system: RetardedSystem, poles: object, *, plant: Any = None) -> Observer:
    """The Luenberger observer of ``system`` with the eigenvalues of ``A - L C`` at ``poles`` (by duality)."""
    ss = _observer_model(system, plant)
    L = np.asarray(_control().place(ss.A.T, ss.C.T, _poles(poles, system.n)), dtype=float).T
    return luenberger(system, L)


def _weight(name: str, value: object, k: int) -> np.ndarray:
    """A ``(k, k)`` weight or covariance matrix (a number for ``k = 1``)."""
    arr = as_array(name, value)
    return as_array(name, arr.reshape(1, 1) if arr.ndim == 0 else arr, shape=(k, k))


def _poles(poles: object, n: int) -> np.ndarray:
    arr = np.asarray(poles)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputError("poles", poles, f"must be {n} finite eigenvalues", "pass one (complex) value per state")
    return arr
