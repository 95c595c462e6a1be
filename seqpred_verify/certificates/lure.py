"""The retarded Lur'e DDE behind Assumptions 1 and 2 (structured form), built from a system and its design.

Both assumptions reduce, for a Lur'e system with a linear gain, to one retarded Lur'e DDE

    x' = A[0] x + sum_j A[j] x(t - delta_j) + E w,   v = C[0] x + sum_j C[j] x(t - delta_j),

with each ``w_i`` in a sector ``[sector_min_i, sector_max_i]`` of ``v_i`` (:class:`LureDDE`):

* Assumption 1, (s2): the delay-free closed loop with ``alpha(x) = K x``: ``A[0] = A0 + B K`` and
  ``w = phi(v)`` (:func:`closed_loop_dde`). ``phi(0) = 0`` and the slope bounds put ``phi`` in the sector
  ``[slope_min, slope_max]``; the sector of ``phi(v) / v`` itself can be narrower and is used when known:
  ``sin v / v`` lies in ``[-0.21723363, 1]`` (:data:`KNOWN_SECTORS`), ``tanh`` and ``sat`` in ``[0, 1]``
  (their slope bounds), or as declared by the user (checked by sampling, like the slope bounds);
* Assumption 2, (obs) with the Luenberger map ``F = f + L (y - H x)``: the error ``e = x - xhat`` obeys
  ``A[0] = A0 - L H`` and ``w = phi(v) - phi(v - Delta v)``, which the slope bounds put in the sector of
  ``Delta v`` for every plant trajectory (``B u`` cancels) (:func:`observer_error_dde`).

A certificate of the DDE holds for every nonlinearity and every time-varying gain ``w_i = theta_i(t) v_i`` in
the sector box: it uses the sector inequality pointwise in time only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import as_array, positive
from ..control.design import Controller, Observer
from ..errors import InputError
from ..model.system import SAT, SIN, TANH, LureStructure, Nonlinearity, RetardedSystem

__all__ = ["KNOWN_SECTORS", "LureDDE", "closed_loop_dde", "observer_error_dde", "linear_dde"]

_SLOPE_STEP = 1e-6  # central-difference step for phi'(0)
# sin v / v >= cos(v*) at the root v* = 4.4934094579 of tan v = v, min sinc = -0.21723362821122...; rounded
# down. (|sin v / v| <= 1/|v| < 0.2172 for |v| > 4.61, and v* is the only critical point in (0, 4.61] below 0.)
KNOWN_SECTORS: tuple[tuple[Nonlinearity, tuple[float, float]], ...] = (
    (SIN, (-0.2172336283, 1.0)),
    (TANH, (0.0, 1.0)),
    (SAT, (0.0, 1.0)),
)


@dataclass(frozen=True, eq=False)
class LureDDE:
    """The retarded Lur'e DDE ``x' = A[0] x + sum_j A[j] x(t - delta_j) + E w`` with ``w`` in a sector.

    Attributes
    ----------
    A : ndarray, shape (k+1, n, n)
    E : ndarray, shape (n, r)
    C : ndarray, shape (k+1, r, n)
        ``v = C[0] x + sum_j C[j] x(t - delta_j)``; ``w_i`` lies in the sector ``[sector_min_i,
        sector_max_i]`` of ``v_i``: ``(w_i - sector_min_i v_i)(sector_max_i v_i - w_i) >= 0``.
    delays : tuple of float
    sector_min, sector_max : ndarray, shape (r,)
    slope0 : ndarray, shape (r,)
        ``phi_i'(0)`` (central difference), the slopes of the linearisation at 0.
    assumption : {"assumption1", "assumption2", "linear"}
    label : str
        What the DDE is, for messages.
    """

    A: np.ndarray
    E: np.ndarray
    C: np.ndarray
    delays: tuple[float, ...]
    sector_min: np.ndarray
    sector_max: np.ndarray
    slope0: np.ndarray
    assumption: str
    label: str

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[1]

    @property
    def k(self) -> int:
        """Number of delays."""
        return len(self.delays)

    @property
    def r(self) -> int:
        """Number of nonlinearities."""
        return self.E.shape[1]

    def frozen(self, s: np.ndarray) -> tuple[np.ndarray, list[tuple[float, np.ndarray]]]:
        """The linear DDE with ``w = diag(s) v``, as ``(A0, delayed)`` for :func:`spectral_abscissa`."""
        mats = self.A + np.einsum("ni,i,jim->jnm", self.E, np.asarray(s, dtype=float), self.C)
        return mats[0], [(dl, mats[j + 1]) for j, dl in enumerate(self.delays)]


def _structure(
    system: object,
    argument: str,
    fix: str = "build it with lure_system(...), or use simulation evidence (checks.check_assumptions)",
) -> LureStructure:
    """The structured form of ``system`` (an :class:`InputError` when it has none; ``fix`` says what to do)."""
    if not isinstance(system, RetardedSystem):
        raise InputError("system", system, "must be a RetardedSystem", "build it with lure_system(...)")
    if system.structure is None:
        raise InputError(
            "system",
            system.name,
            f"must have the structured (Lur'e) form for {argument}",
            fix,
        )
    return system.structure


def _slope0(structure: LureStructure) -> np.ndarray:
    h = _SLOPE_STEP
    vals = [float((np.asarray(p(np.array([h]))) - np.asarray(p(np.array([-h]))))[0]) / (2 * h) for p in structure.phi]
    return np.clip(np.array(vals, dtype=float), structure.slope_min, structure.slope_max)


def _dde(
    system: RetardedSystem,
    s: LureStructure,
    A0: np.ndarray,
    sector: tuple[np.ndarray, np.ndarray],
    assumption: str,
    label: str,
) -> LureDDE:
    A = np.concatenate([A0[None], s.A[1:]])
    lo, hi = sector
    return LureDDE(A, s.E, s.C, system.delays, lo, hi, _slope0(s), assumption, label)


def _sectors(structure: LureStructure, sector: Sequence[tuple[float, float]] | None) -> tuple[np.ndarray, np.ndarray]:
    """Sector bounds of ``phi_i(v) / v``: declared (sampled), known, or the slope bounds."""
    lo, hi = structure.slope_min.copy(), structure.slope_max.copy()
    if sector is None:
        for i, p in enumerate(structure.phi):
            known = next((b for q, b in KNOWN_SECTORS if q is p), None)
            if known is not None:
                lo[i], hi[i] = max(lo[i], known[0]), min(hi[i], known[1])
        return lo, hi
    bounds = np.asarray(sector, dtype=float)
    if (
        bounds.shape != (len(structure.phi), 2)
        or not np.all(np.isfinite(bounds))
        or np.any(bounds[:, 0] > bounds[:, 1])
    ):
        raise InputError(
            "sector",
            sector,
            f"must be {len(structure.phi)} finite pairs (lo, hi) with lo <= hi",
            "declare one sector per nonlinearity",
        )
    grid = np.concatenate([-np.geomspace(1e-6, 1e3, 4000), np.geomspace(1e-6, 1e3, 4000)])
    for i, p in enumerate(structure.phi):
        ratio = np.asarray(p(grid), dtype=float) / grid
        tol = 1e-9 * max(1.0, float(np.abs(bounds[i]).max()))
        if ratio.min() < bounds[i, 0] - tol or ratio.max() > bounds[i, 1] + tol:
            raise InputError(
                "sector",
                sector,
                f"is violated by {p.name}: sampled phi(v)/v spans [{ratio.min():.6g}, {ratio.max():.6g}]",
                "declare a sector that contains it",
            )
    return np.maximum(lo, bounds[:, 0]), np.minimum(hi, bounds[:, 1])


def closed_loop_dde(
    system: RetardedSystem, controller: Controller, *, sector: Sequence[tuple[float, float]] | None = None
) -> LureDDE:
    """The delay-free closed loop (s2) of Assumption 1 with ``alpha(x) = K x``: ``A[0] = A0 + B K``.

    Parameters
    ----------
    system : RetardedSystem
        With the structured form (:func:`~seqpred_verify.model.system.lure_system`).
    controller : Controller
        Linear (``controller.K``).
    sector : sequence of (lo, hi), optional
        Declared sectors ``lo_i <= phi_i(v) / v <= hi_i`` (checked by sampling on ``|v|`` in
        [1e-6, 1e3]); by default :data:`KNOWN_SECTORS` for the package's nonlinearities and the
        slope bounds otherwise. Each is intersected with the slope bounds.
    """
    s = _structure(system, "the Assumption 1 certificate")
    bounds = _sectors(s, sector)
    if not isinstance(controller, Controller) or controller.K is None:
        raise InputError(
            "controller",
            controller,
            "must be a linear Controller with gain K",
            "use linear_controller(K); a nonlinear alpha gets simulation evidence only",
        )
    K = np.asarray(controller.K, dtype=float)
    if K.shape != (system.p, system.n):
        raise InputError(
            "controller.K", K, f"must have shape (p, n) = ({system.p}, {system.n})", "pass one row per input"
        )
    label = f"closed loop (s2) of {system.name} with {controller.name}"
    return _dde(system, s, s.A[0] + s.B @ K, bounds, "assumption1", label)


def observer_error_dde(system: RetardedSystem, observer: Observer) -> LureDDE:
    """The error dynamics (err) of a Luenberger observer (Assumption 2): ``A[0] = A0 - L H``.

    The increments ``phi(v) - phi(v - Delta v)`` lie in the sector of the slope bounds (not a narrower
    sector of ``phi`` itself).
    """
    s = _structure(system, "the Assumption 2 certificate")
    if s.H is None:
        raise InputError("system", system.name, "must have a linear output y = H x", "pass H to lure_system")
    if not isinstance(observer, Observer) or observer.L is None:
        raise InputError(
            "observer",
            observer,
            "must be a Luenberger Observer with gain L",
            "use luenberger(system, L); a general F gets simulation evidence only",
        )
    return _dde(
        system,
        s,
        s.A[0] - np.asarray(observer.L, dtype=float) @ s.H,
        (s.slope_min, s.slope_max),
        "assumption2",
        f"observer error (err) of {system.name} with {observer.name}",
    )


def linear_dde(A0: object, delayed: Sequence[tuple[float, object]], *, label: str = "linear DDE") -> LureDDE:
    """The linear DDE ``x' = A0 x + sum_j A_j x(t - delta_j)`` as a :class:`LureDDE` without nonlinearities.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
    delayed : sequence of (delta_j, A_j)
        Positive delays and their ``n x n`` matrices.
    label : str
        What the DDE is, for messages.
    """
    a0 = as_array("A0", A0, ndim=2, fix="pass a square matrix A0")
    n = a0.shape[0]
    if a0.shape != (n, n) or n < 1:
        raise InputError("A0", a0.shape, "must be a non-empty square matrix", "pass an n x n matrix")
    delays, mats = [], [a0]
    for j, pair in enumerate(delayed):
        if not isinstance(pair, tuple | list) or len(pair) != 2:
            raise InputError(f"delayed[{j}]", pair, "must be a pair (delay, matrix)", "pass (delta_j, A_j)")
        delays.append(positive(f"delayed[{j}][0]", pair[0], "pass a positive delay"))
        mats.append(as_array(f"delayed[{j}][1]", pair[1], ndim=2, shape=(n, n), fix=f"pass an {n} x {n} matrix"))
    zero = np.zeros(0)
    return LureDDE(
        np.array(mats), np.zeros((n, 0)), np.zeros((len(mats), 0, n)), tuple(delays), zero, zero, zero, "linear", label
    )
