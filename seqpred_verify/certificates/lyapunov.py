"""Exponential-stability certificates with explicit rates for Assumptions 1 and 2 (structured form).

Both assumptions reduce, for a Lur'e system with a linear gain, to one retarded Lur'e DDE

    x' = A[0] x + sum_j A[j] x(t - delta_j) + E w,   v = C[0] x + sum_j C[j] x(t - delta_j),

with each ``w_i`` in a sector ``[sector_min_i, sector_max_i]`` of ``v_i`` (:class:`LureDDE`):

* Assumption 1, (s2): the delay-free closed loop with ``alpha(x) = K x``: ``A[0] = A0 + B K`` and
  ``w = phi(v)``. ``phi(0) = 0`` and the slope bounds put ``phi`` in the sector ``[slope_min,
  slope_max]``; the sector of ``phi(v) / v`` itself can be narrower and is used when known:
  ``sin v / v`` lies in ``[-0.21723363, 1]`` (:data:`KNOWN_SECTORS`), ``tanh`` and ``sat`` in ``[0, 1]``
  (their slope bounds), or as declared by the user (checked by sampling, like the slope bounds);
* Assumption 2, (obs) with the Luenberger map ``F = f + L (y - H x)``: the error ``e = x - xhat`` obeys
  ``A[0] = A0 - L H`` and ``w = phi(v) - phi(v - Delta v)``, which the slope bounds put in the sector of
  ``Delta v`` for every plant trajectory (``B u`` cancels).

Two certificates, each an LMI feasibility problem searched over its rate (solved by the package's dedicated
interior-point method :mod:`.margin_ipm` for LMIs of size 18 and more, by Clarabel through cvxpy below, each
falling back on the others and on SCS); a solution counts only when the solver reports ``optimal`` AND the
matrix inequality re-checks in numpy (eigenvalues with a margin), otherwise the verdict is ``inconclusive``
with the status:

* :func:`halanay_lmi_certificate`, the paper's method (Lemma 1): ``V = x^T P x`` with
  ``V' <= -a V + b sum_j V(x(t - delta_j))``, hence ``V' <= -a V + k b max_{[t - r, t]} V``
  (``r = max delta_j``, ``k`` delays), and ``||x(t)|| <= sqrt(cond P) ||x_0||_c e^{-lambda t / 2}``
  with ``lambda + k b e^{lambda r} = a``;
* :func:`krasovskii_certificate`, a Lyapunov-Krasovskii functional with exponential weight
  ``V = x^T P x + sum_j int_{t - delta_j}^t e^{2 mu (s - t)} x(s)^T Q_j x(s) ds`` and
  ``V' + 2 mu V <= 0``, hence ``||x(t)|| <= c ||x_0||_c e^{-mu t}`` with
  ``c^2 = (lambda_max(P) + sum_j lambda_max(Q_j) (1 - e^{-2 mu delta_j}) / (2 mu)) / lambda_min(P)``;
  optionally delay-dependent, with Jensen-bounded double integrals of ``x'^T R_j x'`` (``c`` then grows,
  see :func:`_overshoot`).

Slopes enter by S-procedure multipliers ``t_i >= 0`` on ``(w_i - a_i v_i)(b_i v_i - w_i) >= 0``;
nonlinearities with ``sector_min = sector_max`` are folded into the matrices. A certificate holds for
every nonlinearity (and every time-varying gain) in the sector, so its rate can be at most the exact
decay rate of each frozen linear system ``w = s v`` with ``s`` in the sector box: the rates of the
linearisation (``s = phi'(0)``) and of the sector vertices are computed exactly
(:func:`~seqpred_verify.certificates.spectral.spectral_abscissa`) and reported beside the certified
rate (:class:`LinearisationRates`); their minimum is the ceiling of the search.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

import cvxpy as cp
import numpy as np

from .._validate import positive
from ..control.design import Controller, Observer
from ..errors import InputError
from ..model.system import SAT, SIN, TANH, Nonlinearity, RetardedSystem
from ..verdict import Check, VerdictValue
from .halanay import HalanayCertificate, halanay_certificate
from .margin_ipm import MarginLmi, solve_margin
from .spectral import spectral_abscissa

__all__ = [
    "KNOWN_SECTORS",
    "LureDDE",
    "LinearisationRates",
    "StabilityCertificate",
    "closed_loop_dde",
    "observer_error_dde",
    "linearisation_rates",
    "halanay_lmi_certificate",
    "krasovskii_certificate",
    "stability_certificate",
    "IssCertificate",
    "iss_certificate",
]

Method = Literal["krasovskii", "halanay"]
Search = Literal["interpolate", "bisection"]
_SOLVERS = ("IPM", "CLARABEL", "SCS")  # IPM: the dedicated interior-point method of margin_ipm (numpy)
# solver="auto": IPM for LMIs of this size and larger, Clarabel below (per solve; benchmarks/RESULTS.md's table from
# bench_certificates.py: size 16 about even (0.8-1.1x between runs), 22 IPM 2.3x faster, 34 (n = 10) 4.2x)
_AUTO_IPM_SIZE = 18
_THREADED = ("CLARABEL", "SCS")  # solvers that release the GIL: the search's two probes run in two threads
_MARGIN = 1e-9  # required -lambda_max of the LMI (and lambda_min of P), relative to the size of its terms
_SLOPE_STEP = 1e-6  # central-difference step for phi'(0)
_MAX_VERTICES = 10  # at most 2**10 frozen vertex systems
_AUTO_VERTICES = 8  # by default the vertices are computed up to this many
# sin v / v >= cos(v*) at the root v* = 4.4934094579 of tan v = v, min sinc = -0.21723362821122...; rounded
# down. (|sin v / v| <= 1/|v| < 0.2172 for |v| > 4.61, and v* is the only critical point in (0, 4.61] below 0.)
KNOWN_SECTORS: tuple[tuple[Nonlinearity, tuple[float, float]], ...] = (
    (SIN, (-0.2172336283, 1.0)),
    (TANH, (0.0, 1.0)),
    (SAT, (0.0, 1.0)),
)
_B_STEPS = 16  # at most this many solves per Halanay probe after the first, on log b in [1e-4, 10] ||[A E]||
_B_TOL = 5e-3  # ... or until the bracket on log b is this short (the golden section's 16 steps reached 5.3e-3)
# rate search (_search): an interpolation round that shrinks the bracket less than _SHRINK times is followed by a
# trisection; a far tangent estimate is probed with a second rate _WIDEN * step beyond it (tuned on 11 systems)
_SHRINK = 2.0
_WIDEN = 0.25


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
    assumption : {"assumption1", "assumption2"}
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


def _structure(system: RetardedSystem, argument: str) -> Any:
    if not isinstance(system, RetardedSystem):
        raise InputError("system", system, "must be a RetardedSystem", "build it with lure_system(...)")
    if system.structure is None:
        raise InputError(
            "system",
            system.name,
            f"must have the structured (Lur'e) form for {argument}",
            "build it with lure_system(...), or use simulation evidence (checks.check_assumptions)",
        )
    return system.structure


def _slope0(structure: Any) -> np.ndarray:
    h = _SLOPE_STEP
    vals = [float((np.asarray(p(np.array([h]))) - np.asarray(p(np.array([-h]))))[0]) / (2 * h) for p in structure.phi]
    return np.clip(np.array(vals, dtype=float), structure.slope_min, structure.slope_max)


def _dde(
    system: RetardedSystem, A0: np.ndarray, lo: np.ndarray, hi: np.ndarray, assumption: str, label: str
) -> LureDDE:
    s = system.structure
    A = np.concatenate([A0[None], s.A[1:]])
    return LureDDE(A, s.E, s.C, system.delays, lo, hi, _slope0(s), assumption, label)


def _sectors(structure: Any, sector: Sequence[tuple[float, float]] | None) -> tuple[np.ndarray, np.ndarray]:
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
    lo, hi = _sectors(s, sector)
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
    return _dde(
        system, s.A[0] + s.B @ K, lo, hi, "assumption1", f"closed loop (s2) of {system.name} with {controller.name}"
    )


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
        s.A[0] - np.asarray(observer.L, dtype=float) @ s.H,
        s.slope_min,
        s.slope_max,
        "assumption2",
        f"observer error (err) of {system.name} with {observer.name}",
    )


# --------------------------------------------------------------------------------------------------
# Exact rates of the frozen linear systems
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearisationRates:
    """Exact decay rates of the frozen linear systems ``w = diag(s) v``.

    Attributes
    ----------
    linearised : float
        ``-abscissa`` at ``s = phi'(0)`` (the linearisation at 0).
    converged : bool
        Whether every spectral computation converged.
    vertex_slopes : ndarray, shape (V, r)
        The slope vertices (empty when not computed: see :func:`linearisation_rates`).
    vertex_rates : ndarray, shape (V,)
        Exact rate at each vertex.
    ceiling : float
        ``min(linearised, vertex_rates)``: no certificate valid for the whole slope class can exceed it.
    """

    linearised: float
    converged: bool
    vertex_slopes: np.ndarray
    vertex_rates: np.ndarray
    ceiling: float


def linearisation_rates(dde: LureDDE, *, vertices: bool | None = None) -> LinearisationRates:
    """Exact rates of the linearisation at 0 and of the slope vertices (:func:`spectral_abscissa`).

    Parameters
    ----------
    dde : LureDDE
    vertices : bool, optional
        Compute the ``2**r`` vertex rates (``r`` counting non-degenerate slope intervals, at most 10);
        by default only when there are at most 8 vertices.
    """
    lin = spectral_abscissa(*dde.frozen(dde.slope0))
    keep = dde.sector_max > dde.sector_min
    active = int(keep.sum())
    if vertices is None:
        vertices = 2**active <= _AUTO_VERTICES
    if dde.r and vertices and active <= _MAX_VERTICES:
        corners = itertools.product(
            *[(lo, hi) if kp else (lo,) for lo, hi, kp in zip(dde.sector_min, dde.sector_max, keep, strict=True)]
        )
        slopes = np.array(list(corners), dtype=float).reshape(-1, dde.r)
    else:
        slopes = np.zeros((0, dde.r))
    results = [spectral_abscissa(*dde.frozen(s)) for s in slopes]
    rates = np.array([res.decay_rate for res in results])
    ceiling = float(min(lin.decay_rate, rates.min(initial=math.inf)))
    return LinearisationRates(
        lin.decay_rate, bool(lin.converged and all(res.converged for res in results)), slopes, rates, ceiling
    )


# --------------------------------------------------------------------------------------------------
# The LMI
# --------------------------------------------------------------------------------------------------


class _Lmi:
    """``Theta(P, Q, t) <= -s I``, ``P >= s I``, ``tr P = 1``, maximising ``s``: by the dedicated interior-point
    method (:mod:`.margin_ipm`, ``"IPM"``) or one cvxpy problem re-solved with parameters (``"CLARABEL"``, ``"SCS"``).

    ``Theta = sym(S0^T P Acat) + c S0^T P S0 + sum_j (S0^T X_j S0 - S_j^T Y_j S_j) + sum_i t_i Sigma_i``
    on ``xi = (x, x(t - delta_1), ..., w)``, with ``X_j = Q_j, Y_j = e^{-2 mu delta_j} Q_j, c = 2 mu``
    (Krasovskii) or ``X_j = 0, Y_j = b P, c = a`` (Halanay); ``Sigma_i`` is the sector form. The
    delay-dependent Krasovskii functional adds ``delta_j^2 Acat^T R_j Acat - e^{-2 mu delta_j} D_j^T R_j D_j``
    with ``D_j = S0 - S_j`` (Jensen's inequality on its double integral).
    """

    def __init__(
        self,
        dde: LureDDE,
        method: Method,
        solver: str,
        fallback: bool,
        solver_options: Mapping[str, Any],
        delay_dependent: bool = False,
    ) -> None:
        n, k = dde.n, dde.k
        fold = dde.sector_max <= dde.sector_min
        A = dde.A + np.einsum("ni,i,jim->jnm", dde.E[:, fold], dde.sector_min[fold], dde.C[:, fold])
        E, C = dde.E[:, ~fold], dde.C[:, ~fold]
        lo, hi = dde.sector_min[~fold], dde.sector_max[~fold]
        r = E.shape[1]
        self.dde, self.method, self.k, self.n = dde, method, k, n
        size = self.size = n * (k + 1) + r
        self.acat = np.hstack(list(A) + [E])
        eye = np.eye(size)
        self.sel = [eye[j * n : (j + 1) * n] for j in range(k + 1)]
        ccat = np.hstack(list(C) + [np.zeros((r, r))])
        wsel = eye[n * (k + 1) :]
        self.sigma = [np.outer(wsel[i] - lo[i] * ccat[i], hi[i] * ccat[i] - wsel[i]) for i in range(r)]
        self.sigma = [m + m.T for m in self.sigma]
        self.n_q = k if method == "krasovskii" else 0
        self.n_r = k if delay_dependent else 0
        self.solvers = (solver,) + tuple(o for o in _SOLVERS if o != solver and fallback)
        self.options = dict(solver_options)
        self.solves = 0
        self._cvxpy: dict[str, Any] | None = None  # built on the first cvxpy solve

    def cvxpy_problem(self) -> dict[str, Any]:
        """The parametrised cvxpy problem (built once): its variables, parameters and ``problem``."""
        if self._cvxpy is None:
            n, k, r = self.n, self.k, len(self.sigma)
            P = cp.Variable((n, n), symmetric=True)
            Q = [cp.Variable((n, n), symmetric=True) for _ in range(self.n_q)]
            R = [cp.Variable((n, n), symmetric=True) for _ in range(self.n_r)]
            t = cp.Variable(r, nonneg=True) if r else None  # cvxpy has no empty variables
            s, c = cp.Variable(), cp.Parameter(nonneg=True)
            w = cp.Parameter(k, nonneg=True)  # e^{-2 mu delta_j} (Krasovskii) or b (Halanay)
            size = self.acat.shape[1]
            cons = [self.theta(P, Q, R, t, c, w) << -s * np.eye(size), P >> s * np.eye(n), cp.trace(P) == 1, s <= 1]
            cons += [q >> 0 for q in Q + R]
            self._cvxpy = {
                "P": P,
                "Q": Q,
                "R": R,
                "t": t,
                "s": s,
                "c": c,
                "w": w,
                "problem": cp.Problem(cp.Maximize(s), cons),
            }
        return self._cvxpy

    def margin_lmi(self, c: float, w: np.ndarray) -> MarginLmi:
        """``Theta`` at ``(c, w)`` as congruence terms per variable (``P``, ``Q_j``, ``R_j``) for :mod:`.margin_ipm`."""
        s0, zero = self.sel[0], np.zeros_like(self.sel[0])
        if self.method == "krasovskii":
            terms = [[(s0, self.acat + c / 2 * s0)]]
            terms += [[(s0, s0 / 2), (self.sel[j + 1], -w[j] / 2 * self.sel[j + 1])] for j in range(self.n_q)]
            terms += [
                [
                    (self.acat, self.dde.delays[j] ** 2 / 2 * self.acat),
                    (s0 - self.sel[j + 1], -w[j] / 2 * (s0 - self.sel[j + 1])),
                ]
                for j in range(self.n_r)
            ]
        else:
            terms = [
                [(s0, self.acat + c / 2 * s0)] + [(self.sel[j + 1], -w[j] / 2 * self.sel[j + 1]) for j in range(self.k)]
            ]
        most = max(len(v) for v in terms)
        factors = np.array([[np.array(term) for term in v] + [np.array((zero, zero))] * (most - len(v)) for v in terms])
        margin = np.arange(len(terms)) == 0
        return MarginLmi(margin, factors, np.array(self.sigma).reshape(-1, self.size, self.size))

    def theta(self, P: Any, Q: list[Any], R: list[Any], t: Any, c: Any, w: Any) -> Any:
        """The matrix ``Theta`` for cvxpy expressions or numpy values (same code for both)."""
        s0 = self.sel[0]
        out = s0.T @ P @ self.acat
        out = out + out.T + c * (s0.T @ P @ s0)
        for j in range(self.k):
            sj = self.sel[j + 1]
            if self.method == "krasovskii":
                out = out + s0.T @ Q[j] @ s0 - w[j] * (sj.T @ Q[j] @ sj)
                if R:
                    dj = s0 - sj
                    out = out + self.dde.delays[j] ** 2 * (self.acat.T @ R[j] @ self.acat) - w[j] * (dj.T @ R[j] @ dj)
            else:
                out = out - w[j] * (sj.T @ P @ sj)
        for i, sig in enumerate(self.sigma):
            out = out + t[i] * sig
        return out

    def solve(self, c: float, w: np.ndarray) -> tuple[str, dict[str, Any] | None, float, np.ndarray]:
        """Solve at the parameters, with each of :attr:`solvers` in turn until one reports ``optimal``.

        Returns
        -------
        status : str
        values : dict or None
            The re-checked values (None if not certified).
        s : float
            The maximised margin (``-inf`` when no solver reached ``optimal``).
        gradient : ndarray, shape (k + 1,)
            ``(ds/dc, ds/dw_1, ..., ds/dw_k)`` (:meth:`sensitivity`; nan when not solved).
        """
        w = np.asarray(w, dtype=float)
        status = "not run"
        for name in self.solvers:
            self.solves += 1
            options = self.options if name == self.solvers[0] else {}
            try:  # solver warnings are silenced by the caller (_certificate): catch_warnings is not thread-safe
                status, found = self._ipm(c, w, options) if name == "IPM" else self._conic(name, c, w, options)
            except Exception as exc:  # a failing solver (or a bad option) gives "inconclusive", never an exception
                status = f"{name}: solver error ({type(exc).__name__}: {exc})"
                continue
            if found is not None:
                margin, values, Z = found
                gradient = self.sensitivity(*values, Z)
                if margin <= 0:
                    return status, None, margin, gradient
                return status, self.recheck(*values, c, w), margin, gradient
        return status, None, -math.inf, np.full(self.k + 1, math.nan)

    def _ipm(self, c: float, w: np.ndarray, options: Mapping[str, Any]) -> tuple[str, Any]:
        """``(status, (s, (P, Q, R, t), Z) or None)`` by :func:`~.margin_ipm.solve_margin`."""
        sol = solve_margin(self.margin_lmi(c, w), **options)
        if sol.status != "optimal":
            return f"IPM: {sol.status}", None
        X = list(sol.X)
        values = (X[0], X[1 : 1 + self.n_q], X[1 + self.n_q :], sol.t)
        return "IPM: optimal", (sol.s, values, sol.Z)

    def _conic(self, name: str, c: float, w: np.ndarray, options: Mapping[str, Any]) -> tuple[str, Any]:
        """``(status, (s, (P, Q, R, t), Z) or None)`` by cvxpy with solver ``name``."""
        cvx = self.cvxpy_problem()
        cvx["c"].value, cvx["w"].value = c, w
        problem = cvx["problem"]
        problem.solve(solver=name, **options)
        status = f"{name}: {problem.status}"
        if problem.status != "optimal" or cvx["s"].value is None:
            return status, None
        t = cvx["t"].value if cvx["t"] is not None else np.zeros(0)
        values = (cvx["P"].value, [q.value for q in cvx["Q"]], [q.value for q in cvx["R"]], t)
        return status, (float(cvx["s"].value), values, problem.constraints[0].dual_value)

    def sensitivity(
        self, P: np.ndarray, Q: list[np.ndarray], R: list[np.ndarray], t: np.ndarray, Z: np.ndarray | None
    ) -> np.ndarray:
        """``(ds/dc, ds/dw_1, ..., ds/dw_k)`` of the optimal margin at the solution just found.

        ``Theta`` is affine in ``c`` and in each ``w_j``, so by the envelope theorem ``ds/dp = -<Z, dTheta/dp>``
        with ``Z`` the multiplier of ``Theta <= -s I`` (exact where the solution is unique; nan without ``Z``).
        """
        if Z is None:
            return np.full(self.k + 1, math.nan)
        unit = np.eye(self.k + 1)
        base = self.theta(P, Q, R, t, 0.0, unit[0, 1:])
        return np.array([-np.sum(Z * (self.theta(P, Q, R, t, e[0], e[1:]) - base)) for e in unit])

    def recheck(
        self, P: np.ndarray, Q: list[np.ndarray], R: list[np.ndarray], t: np.ndarray, c: float, w: np.ndarray
    ) -> dict[str, Any] | None:
        """Re-check the inequality in numpy on the matrices actually used; None when it fails.

        ``P`` is symmetrised, ``t`` clipped to ``>= 0`` and each ``Q_j``, ``R_j`` projected onto the PSD cone;
        then ``lambda_max(Theta) <= -margin`` and ``lambda_min(P) >= margin`` are required with
        ``margin = 1e-9`` times the size of the terms of ``Theta``.
        """
        P = (P + P.T) / 2
        t = np.maximum(np.asarray(t, dtype=float).reshape(-1), 0.0)
        Qp, Rp = [_psd(q) for q in Q], [_psd(q) for q in R]
        theta = self.theta(P, Qp, Rp, t, c, w)
        acat = np.linalg.norm(self.acat, 2)
        scale = (
            np.linalg.norm(P, 2) * (2 * acat + abs(c) + float(np.sum(w)))
            + sum(np.linalg.norm(q, 2) * (1 + wj) for q, wj in zip(Qp, w, strict=False))
            + sum(
                np.linalg.norm(q, 2) * (dl**2 * acat**2 + 4 * wj)
                for q, dl, wj in zip(Rp, self.dde.delays, w, strict=False)
            )
            + sum(ti * np.linalg.norm(sig, 2) for ti, sig in zip(t, self.sigma, strict=True))
        )
        margin = _MARGIN * max(scale, 1e-300)
        top = float(np.linalg.eigvalsh(theta)[-1])
        low = float(np.linalg.eigvalsh(P)[0])
        if not (top <= -margin and low >= _MARGIN * np.linalg.norm(P, 2)):
            return None
        return {"P": P, "Q": Qp, "R": Rp, "t": t, "lambda_max_theta": top, "lambda_min_P": low, "margin": margin}


def _psd(m: np.ndarray) -> np.ndarray:
    """The projection of the symmetric part of ``m`` onto the PSD cone."""
    ev, vec = np.linalg.eigh((m + m.T) / 2)
    return (vec * np.maximum(ev, 0.0)) @ vec.T


# --------------------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class StabilityCertificate:
    """An exponential-stability certificate ``||x(t)|| <= c ||x_0||_c e^{-rate t}`` for a :class:`LureDDE`.

    Attributes
    ----------
    dde : LureDDE
    method : {"krasovskii", "halanay"}
    verdict : {"holds", "inconclusive"}
        ``holds`` only with a solver-optimal, numpy-re-checked solution.
    rate : float
        Certified decay rate of ``||x||`` (0 when none).
    c : float
        The overshoot constant (``inf`` when none).
    mu : float
        Krasovskii: the weight's rate (= ``rate``); Halanay: 0.
    halanay : HalanayCertificate or None
        Halanay: Lemma 1 with ``(a, k b, max delta)`` for ``V``; ``rate = halanay.norm_rate``.
    P : ndarray or None
    Q : tuple of ndarray
        Krasovskii weights ``Q_j`` (empty for Halanay).
    R : tuple of ndarray
        Weights ``R_j`` of the delay-dependent (double-integral) terms (empty unless used).
    t : ndarray or None
        Sector multipliers (for the nonlinearities with ``sector_min < sector_max``).
    lambda_max_theta, lambda_min_P, margin : float
        The numpy re-check: ``lambda_max(Theta) <= -margin``, ``lambda_min(P) > 0``.
    solver_status : str
        Status of the last solve that was accepted (or of the last attempt).
    rates : LinearisationRates
        Exact rates of the linearisation and the slope vertices.
    ratio : float
        ``rate / rates.linearised``.
    solves : int
        Number of SDP solves.
    rounds : int
        Rounds of the rate search (:func:`_search`): one solve each by bisection, two concurrent ones by
        interpolation (Halanay: more per probe, see :func:`_probe`).
    seconds : float
        Wall time.
    message : str
    """

    dde: LureDDE
    method: str
    verdict: VerdictValue
    rate: float
    c: float
    mu: float
    halanay: HalanayCertificate | None
    P: np.ndarray | None
    Q: tuple[np.ndarray, ...]
    R: tuple[np.ndarray, ...]
    t: np.ndarray | None
    lambda_max_theta: float
    lambda_min_P: float
    margin: float
    solver_status: str
    rates: LinearisationRates
    ratio: float
    solves: int
    rounds: int
    seconds: float
    message: str

    @property
    def statement(self) -> str:
        """The certified bound with the numbers filled in."""
        if self.verdict != "holds":
            return "no certified bound"
        text = f"||x(t)|| <= {self.c:.6g} ||x_0||_c exp(-{self.rate:.6g} t) for every nonlinearity in the sector"
        if self.halanay is not None:
            text += f" (Lemma 1 for V = x^T P x: {self.halanay.statement})"
        return text

    def to_check(self, id: str) -> Check:
        """The verdict on "the DDE is globally exponentially stable" (Assumption 1 or 2) as a Check."""
        r = self.rates
        evidence: dict[str, Any] = {
            "method": self.method,
            "delay_dependent": bool(self.R),
            "rate": self.rate,
            "c": self.c,
            "mu": self.mu,
            "exact_rate_linearised": r.linearised,
            "slope0": self.dde.slope0,
            "ratio": self.ratio,
            "vertex_slopes": r.vertex_slopes,
            "vertex_rates": r.vertex_rates,
            "ceiling": r.ceiling,
            "spectral_converged": r.converged,
            "solver_status": self.solver_status,
            "solves": self.solves,
            "rounds": self.rounds,
            "seconds": self.seconds,
            "lambda_max_theta": self.lambda_max_theta,
            "lambda_min_P": self.lambda_min_P,
            "recheck_margin": self.margin,
            "P": self.P,
            "Q": list(self.Q),
            "R": list(self.R),
            "t": self.t,
            "statement": self.statement,
        }
        if self.halanay is not None:
            evidence["halanay"] = {
                "a": self.halanay.a,
                "b": self.halanay.b,
                "window": self.halanay.delay,
                "V_rate": self.halanay.rate,
            }
        if self.verdict == "holds":
            return Check(
                id,
                "holds",
                f"{self.dde.label}: GES certified, {self.statement}; the linearisation decays "
                f"at exactly {r.linearised:.6g} (certified/exact = {self.ratio:.3f}).",
                certified=True,
                margin=self.rate,
                evidence=evidence,
            )
        if r.linearised <= 0 and r.converged:
            return Check(
                id,
                "violated",
                f"{self.dde.label}: the linearisation at 0 (slopes {self.dde.slope0}) has "
                f"spectral abscissa {-r.linearised:.6g} >= 0, so the system is not exponentially stable "
                "(phi'(0) estimated by finite differences); change the gain.",
                certified=False,
                margin=r.linearised,
                evidence=evidence,
            )
        return Check(
            id,
            "inconclusive",
            f"{self.dde.label}: no certificate ({self.message}); exact rate of the "
            f"linearisation {r.linearised:.6g}, best possible for the slope class {r.ceiling:.6g}.",
            evidence=evidence,
        )


def _options(solver: str, solver_options: Mapping[str, Any] | None, dde: LureDDE) -> tuple[str, dict[str, Any]]:
    """The solver (``"auto"`` resolved by the LMI's size, :data:`_AUTO_IPM_SIZE`) and its options, validated."""
    choices = ("auto",) + _SOLVERS
    if not isinstance(solver, str) or solver not in choices:
        raise InputError("solver", solver, f"must be one of {choices}", f"pass one of {choices}")
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise InputError("solver_options", solver_options, "must be a mapping", "pass e.g. {'max_iter': 100}")
    if solver == "auto":
        solver = "IPM" if dde.n * (dde.k + 1) + dde.r >= _AUTO_IPM_SIZE else "CLARABEL"
    return solver, dict(solver_options or {})


Probe = Callable[[float], tuple[str, Any, float, float]]
Point = tuple[float, float, float, bool]  # (rate, s, ds/drate, certified)


def _estimate(points: Sequence[Point], lo: float, hi: float) -> tuple[float, float, int] | None:
    """Where the margin ``s`` of the LMI crosses the level certification needs: ``(estimate, step, side)``, or None.

    The level is 0, or the largest ``s > 0`` of a probe that failed the numpy re-check (the solver's
    accuracy shows there).

    ``s`` is smooth on each side of its root (certified rates below, uncertified above) with a slope that
    jumps at it, so each side is extrapolated on its own: the tangent at the probe nearest to the bracket
    ``(lo, hi)`` on each side (value and slope, :meth:`_Lmi.sensitivity`); of the tangent roots in the
    bracket the one with the shorter ``step`` from its probe is taken. ``side`` is where the root likely is
    relative to it: ``+1`` (above) when ``s`` is convex on that side (the slopes of its two nearest probes
    increase, or with one probe there, the slopes of the nearest probes of both sides), ``-1`` when
    concave, 0 when unknown.
    """
    # certification needs s above the solver's accuracy: a probe that failed the numpy re-check with s > 0
    # shows that level, and the root sought is where s reaches it
    level = max((s for _, s, _, ok in points if not ok and 0 < s < math.inf), default=0.0)
    below = sorted(
        ((x, s - level, g) for x, s, g, ok in points if ok and x <= lo and level < s < math.inf and g < 0), reverse=True
    )
    above = sorted(
        (x, s - level, g) for x, s, g, ok in points if not ok and x >= hi and -math.inf < s < level and g < 0
    )
    best = None
    for near, other in ((below, above), (above, below)):
        if near and lo < near[0][0] - near[0][1] / near[0][2] < hi:
            (x, s, g), step = near[0], abs(near[0][1] / near[0][2])
            second = near[1] if len(near) > 1 else other[0] if other else (x, s, g)
            side = int(np.sign((second[2] - g) * (second[0] - x)))
            if best is None or step < best[1]:
                best = (x - s / g, step, side)
    return best


def _search(
    probes: Sequence[Probe], ceiling: float, rtol: float, pool: ThreadPoolExecutor
) -> tuple[float, Any, str, int]:
    """Largest certified rate in ``(0, ceiling)``, to a bracket of ``rtol * ceiling``; ``(0, None, status, rounds)``
    if none.

    ``probe(rate) -> (status, solution or None, s, ds/drate)`` with ``s`` the maximised margin of the LMI (finite
    also where it is infeasible, ``-inf`` on a solver failure) and its slope (:meth:`_Lmi.sensitivity`). The
    LMI only gets harder as the rate grows, so the certified rates form an interval ``(0, rate*)``; the search
    keeps ``lo`` = the largest certified probe (with its solution; 0 before any) and ``hi`` = the smallest
    uncertified probe above it (``ceiling`` before any, where no certificate can hold) and stops when
    ``hi - lo <= rtol * ceiling``: the returned rate is certified and within ``rtol * ceiling`` of a rate that
    failed, the guarantee of a bisection.

    One probe: bisection, one solve per round, ``ceil(log2(1 / rtol))`` rounds (10 for ``rtol = 1e-3``).
    Two probes (each with its own LMI instance, run concurrently on ``pool``; each probe always gets the
    same slot, so the probes and the result do not depend on timing or on the number of cores): a round
    places two rates in the bracket, by

    * trisection in the first round, when :func:`_estimate` has no root in the bracket, after an
      interpolation round that shrank the bracket less than ``_SHRINK`` times, and once
      ``hi - lo <= 3 rtol ceiling`` (where it closes the bracket);
    * otherwise interpolation around the tangent estimate ``e`` of the root (:func:`_estimate`): ``e`` and
      ``e -+ spread`` on the side where the root likely is (a pair centred on ``e`` when unknown), clipped
      inside the bracket, with ``spread = _WIDEN * step`` (the tangent's error was 5-20 % of its step) or
      ``0.99 rtol ceiling`` when that is below ``3 rtol ceiling``: such a pair closes the bracket when ``e``
      is within ``0.99 rtol ceiling`` of the root (centred: ``0.495``).

    A trisection round shrinks the bracket 3 times, an interpolation round either ``_SHRINK = 2`` times or
    is followed by a trisection, so the bracket shrinks at least ``sqrt(3)`` times a round on average and at
    most ``1 + ceil(2 log3(1 / rtol))`` rounds are run (14 for ``rtol = 1e-3``; bisection: 10 serial solves).
    Measured (Krasovskii, ``rtol = 1e-3``): 2-5 rounds (mostly 3-4) on the random n = 10 Lur'e systems
    ``random_lure_system(1..14)`` (``benchmarks/bench_certificates.py`` times seeds 1-10), 2-4 on the
    pendulum, observer and scalar systems of ``tests/test_lyapunov.py``.
    """
    tol = rtol * ceiling
    half = 0.495 * tol  # a pair 0.99 tol apart: within tol in floating point
    lo, hi, best, best_status, status = 0.0, ceiling, None, "", "not run"
    points: list[Point] = []
    rounds, trust = 0, False
    while hi - lo > tol:
        width = hi - lo
        estimate = _estimate(points, lo, hi) if len(probes) > 1 and trust and width > 3 * tol else None
        if len(probes) == 1:
            rates = [lo + width / 2]
        elif estimate is None:
            rates = [lo + width / 3, lo + 2 * width / 3]
        else:
            e, step, side = estimate
            spread = _WIDEN * step if _WIDEN * step > 3 * tol else 2 * half
            first = min(max(e - spread * (1 - side) / 2, lo + half), hi - 3 * half)
            rates = [first, min(max(first + spread, first + 2 * half), hi - half)]
        results = list(pool.map(lambda probe, rate: probe(rate), probes, rates))
        rounds += 1
        for rate, (status_i, sol, margin, slope) in zip(rates, results, strict=True):
            points.append((rate, margin, slope, sol is not None))
            status = status_i
            if sol is not None and rate > lo:
                lo, best, best_status = rate, sol, status_i
        hi = min([x for x, _, _, ok in points if not ok and x > lo], default=ceiling)
        trust = estimate is None or hi - lo <= width / _SHRINK
    return lo, best, best_status if best is not None else status, rounds


def _probe(lmi: _Lmi, method: Method) -> Probe:
    """The search's probe on one LMI instance: ``rate -> (status, solution or None, s, ds/drate)``.

    Krasovskii: one solve at ``mu = rate`` (``c = 2 mu``, ``w_j = e^{-2 mu delta_j}``). Halanay (norm rate
    ``rho``, ``lambda = 2 rho``, ``a = lambda + k b e^{lambda r}``): the ``b`` of this probe's last success
    first, then ``s`` maximised over ``log b`` in ``[1e-4, 10] ||[A E]||`` until a solution is certified: bisection
    on the sign of ``ds/dlog b`` (the LMI's dual, :meth:`_Lmi.sensitivity`), regula falsi once the maximum is
    bracketed, to a bracket of ``_B_TOL`` (:func:`halanay_lmi_certificate`; a golden section needs 16 steps to
    that bracket); the slope returned is taken at fixed ``b``.
    """
    dde = lmi.dde
    delays = np.asarray(dde.delays, dtype=float)
    window = float(delays.max(initial=0.0))
    scale = float(np.linalg.norm(lmi.acat, 2))
    last = {"log_b": math.log(scale)}

    def lk(mu: float) -> tuple[str, Any, float, float]:
        w = np.exp(-2 * mu * delays)
        status, sol, margin, grad = lmi.solve(2 * mu, w)
        return status, sol, margin, float(2 * grad[0] - grad[1:] @ (2 * delays * w))

    def halanay(rho: float) -> tuple[str, Any, float, float]:
        lam = 2 * rho  # V decays at twice the norm rate

        def attempt(log_b: float) -> tuple[str, Any, float, float, float]:
            """``(status, solution, s, ds/drho at fixed b, ds/dlog b)``."""
            b = math.exp(log_b) if dde.k else 0.0
            grow = dde.k * b * math.exp(lam * window)
            status, sol, margin, grad = lmi.solve(lam + grow, np.full(dde.k, b))
            if sol is not None:
                sol["b"], last["log_b"] = b, log_b
            return (
                status,
                sol,
                margin,
                float(grad[0] * 2 * (1 + window * grow)),
                float(grad[0] * grow + b * np.sum(grad[1:])),
            )

        x = last["log_b"]  # the b of the last success first
        best = result = attempt(x)
        if best[1] is not None or not dde.k:
            return best[:4]
        # maximise s over log b in [1e-4, 10] ||[A E]||: bisection on the sign of ds/dlog b, and the secant
        # (regula falsi) once bracketed, unless the last step shrank the bracket less than twice
        lo, hi, g_lo, g_hi = math.log(1e-4 * scale), math.log(10.0 * scale), math.nan, math.nan
        width = hi - lo
        for _ in range(_B_STEPS):
            g = result[4]
            if not math.isfinite(g):
                break
            if g > 0:
                lo, g_lo = x, g
            else:
                hi, g_hi = x, g
            if hi - lo <= _B_TOL or abs(g) * (hi - lo) <= 1e-9:
                break
            secant = not (math.isnan(g_lo) or math.isnan(g_hi)) and hi - lo <= width / 2
            width = hi - lo
            x = lo + g_lo / (g_lo - g_hi) * (hi - lo) if secant else (lo + hi) / 2
            x = min(max(x, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))
            result = attempt(x)
            best = max(best, result, key=lambda r: (r[1] is not None, r[2]))
            if result[1] is not None:
                break
        return best[:4]

    return lk if method == "krasovskii" else halanay


def _overshoot(dde: LureDDE, sol: Mapping[str, Any], mu: float) -> float:
    """``c`` of ``||x(t)|| <= c ||x_0||_c e^{-mu t}`` for the Krasovskii functional (module docstring).

    With ``R_j`` terms ``V(0)`` needs ``||x'||`` on the initial segment, so the bound starts at ``t = r``
    (``r = max delta_j``): ``||x'|| <= L ||x_t||_c`` with ``L = sum_j (||A_j|| + ||E|| max|sector| ||C_j||)``,
    ``||x_t||_c <= e^{L t} ||x_0||_c`` (Gronwall), hence ``c = e^{(L + mu) r} max(1, sqrt(kappa / lambda_min(P)))``,
    ``kappa = lambda_max(P) + sum_j lambda_max(Q_j) (1 - e^{-2 mu delta_j}) / (2 mu)
    + sum_j lambda_max(R_j) delta_j^3 L^2 / 2``.
    """
    ev = np.linalg.eigvalsh(sol["P"])
    kappa = ev[-1] + sum(
        float(np.linalg.eigvalsh(q)[-1]) * -math.expm1(-2 * mu * dl) / (2 * mu)
        for q, dl in zip(sol["Q"], dde.delays, strict=True)
    )
    if not sol["R"]:
        return math.sqrt(kappa / ev[0])
    smax = float(np.max(np.maximum(np.abs(dde.sector_min), np.abs(dde.sector_max)), initial=0.0))
    growth = sum(
        np.linalg.norm(a, 2) + np.linalg.norm(dde.E, 2) * smax * np.linalg.norm(c, 2)
        for a, c in zip(dde.A, dde.C, strict=True)
    )
    kappa += sum(
        float(np.linalg.eigvalsh(q)[-1]) * dl**3 * growth**2 / 2 for q, dl in zip(sol["R"], dde.delays, strict=True)
    )
    return math.exp((growth + mu) * max(dde.delays)) * max(1.0, math.sqrt(kappa / ev[0]))


def _certificate(
    dde: LureDDE,
    method: Method,
    rates: LinearisationRates | None,
    rtol: float,
    solver: str,
    fallback: bool,
    solver_options: Mapping[str, Any] | None,
    delay_dependent: bool,
    search: Search,
) -> StabilityCertificate:
    if not isinstance(dde, LureDDE):
        raise InputError("dde", dde, "must be a LureDDE", "build it with closed_loop_dde or observer_error_dde")
    rtol = positive("rtol", rtol)
    solver, opts = _options(solver, solver_options, dde)
    if search not in ("interpolate", "bisection"):
        raise InputError("search", search, "must be 'interpolate' or 'bisection'", "pick one")
    start = time.perf_counter()
    rates = linearisation_rates(dde) if rates is None else rates
    probes = 1 if search == "bisection" else 2
    lmis = [_Lmi(dde, method, solver, fallback, opts, bool(delay_dependent) and dde.k > 0) for _ in range(probes)]
    if rates.ceiling <= 0:
        rate, sol, status, rounds = 0.0, None, "not run", 0
        why = f"the frozen slope class contains a system that is not exponentially stable (rate {rates.ceiling:.6g})"
    else:
        # the IPM holds the GIL most of the time: its two probes run one after the other (same results)
        with warnings.catch_warnings(), ThreadPoolExecutor(probes if solver in _THREADED else 1) as pool:
            warnings.simplefilter("ignore")  # the statuses say what the solvers' warnings would
            rate, sol, status, rounds = _search([_probe(lmi, method) for lmi in lmis], rates.ceiling, rtol, pool)
        why = f"no solver-optimal solution passed the numpy re-check ({status})"
    seconds = time.perf_counter() - start
    solves = sum(lmi.solves for lmi in lmis)
    if sol is None:
        return StabilityCertificate(
            dde,
            method,
            "inconclusive",
            0.0,
            math.inf,
            0.0,
            None,
            None,
            (),
            (),
            None,
            math.nan,
            math.nan,
            math.nan,
            status,
            rates,
            0.0,
            solves,
            rounds,
            seconds,
            why,
        )
    hcert = None
    if method == "krasovskii":
        c, mu = _overshoot(dde, sol, rate), rate
    else:
        lam, window = 2 * rate, max(dde.delays, default=0.0)
        hcert = halanay_certificate(lam + dde.k * sol["b"] * math.exp(lam * window), dde.k * sol["b"], window)
        ev = np.linalg.eigvalsh(sol["P"])
        rate, c, mu = hcert.norm_rate, math.sqrt(ev[-1] / ev[0]), 0.0
    ratio = rate / rates.linearised if rates.linearised > 0 else math.nan
    return StabilityCertificate(
        dde,
        method,
        "holds",
        rate,
        c,
        mu,
        hcert,
        sol["P"],
        tuple(sol["Q"]),
        tuple(sol["R"]),
        sol["t"],
        sol["lambda_max_theta"],
        sol["lambda_min_P"],
        sol["margin"],
        status,
        rates,
        ratio,
        solves,
        rounds,
        seconds,
        f"{method} certificate re-checked in numpy",
    )


def krasovskii_certificate(
    dde: LureDDE,
    *,
    rates: LinearisationRates | None = None,
    rtol: float = 1e-3,
    solver: str = "auto",
    fallback: bool = True,
    solver_options: Mapping[str, Any] | None = None,
    delay_dependent: bool = False,
    search: Search = "interpolate",
) -> StabilityCertificate:
    """Largest certified ``mu`` of the exponentially weighted Lyapunov-Krasovskii functional (module docstring).

    The LMI ``Theta <= 0`` with ``c = 2 mu``, ``Y_j = e^{-2 mu delta_j} Q_j`` gives ``V' + 2 mu V <= 0``;
    the largest certified ``mu`` in ``(0, rates.ceiling)`` is searched to a bracket of ``rtol * rates.ceiling``
    (:func:`_search`).

    Parameters
    ----------
    dde : LureDDE
        From :func:`closed_loop_dde` (Assumption 1) or :func:`observer_error_dde` (Assumption 2).
    rates : LinearisationRates, optional
        Precomputed :func:`linearisation_rates`.
    rtol : float
        Relative tolerance of the search: ``rate`` is certified and ``rate + rtol * rates.ceiling`` is not
        (or is the ceiling).
    solver : {"auto", "IPM", "CLARABEL", "SCS"}
        Primary solver: ``"IPM"`` the dedicated interior-point method (:mod:`.margin_ipm`), ``"CLARABEL"`` and
        ``"SCS"`` through cvxpy; ``"auto"`` takes the IPM for LMIs of size 18 and more (``n (k + 1) + r``) and
        Clarabel for smaller ones, where it is faster. ``fallback`` retries with the others, in the order of
        ``("IPM", "CLARABEL", "SCS")``, when the status is not ``optimal``.
    solver_options : mapping, optional
        Keyword options for the primary solver.
    delay_dependent : bool
        Add ``sum_j delta_j int_{-delta_j}^0 int_{t+theta}^t e^{2 mu (s - t)} x'(s)^T R_j x'(s) ds dtheta``
        to ``V`` (Jensen's inequality bounds its derivative). This helps where the delayed terms
        stabilise (e.g. ``x' = -a x + b x(t - tau)`` with ``b < 0``); ``c`` then carries the growth factor
        of :func:`_overshoot` because ``V(0)`` involves ``x'`` on the initial segment.
    search : {"interpolate", "bisection"}
        How the rate is searched (:func:`_search`): two concurrent solves a round placed by interpolation of
        the LMI's margin (4-5 rounds measured), or one solve a round by bisection (10 rounds for
        ``rtol = 1e-3``). Same guarantee; the rates agree to ``rtol * rates.ceiling``.
    """
    return _certificate(dde, "krasovskii", rates, rtol, solver, fallback, solver_options, delay_dependent, search)


def halanay_lmi_certificate(
    dde: LureDDE,
    *,
    rates: LinearisationRates | None = None,
    rtol: float = 1e-3,
    solver: str = "auto",
    fallback: bool = True,
    solver_options: Mapping[str, Any] | None = None,
    search: Search = "interpolate",
) -> StabilityCertificate:
    """Largest certified Halanay rate of a single quadratic ``V = x^T P x`` (Lemma 1, module docstring).

    For a target norm rate ``rho`` (searched by :func:`_search`) the LMI is tried with ``a = 2 rho + k b e^{2 rho r}``,
    ``b`` first that of the probe's last success, then maximising the margin ``s`` over ``log b`` (:func:`_probe`),
    so that the root of ``lambda + k b e^{lambda r} = a`` is
    ``lambda = 2 rho``; the reported rate is :func:`halanay_certificate`'s (never above the root).
    Arguments as in :func:`krasovskii_certificate`.
    """
    return _certificate(dde, "halanay", rates, rtol, solver, fallback, solver_options, False, search)


def stability_certificate(
    dde: LureDDE,
    method: Method = "krasovskii",
    *,
    rates: LinearisationRates | None = None,
    rtol: float = 1e-3,
    solver: str = "auto",
    fallback: bool = True,
    solver_options: Mapping[str, Any] | None = None,
    delay_dependent: bool = False,
    search: Search = "interpolate",
) -> StabilityCertificate:
    """Dispatch to :func:`krasovskii_certificate` or :func:`halanay_lmi_certificate` by ``method``."""
    if method not in ("krasovskii", "halanay"):
        raise InputError("method", method, "must be 'krasovskii' or 'halanay'", "pick one")
    if delay_dependent and method != "krasovskii":
        raise InputError(
            "delay_dependent",
            delay_dependent,
            "applies to the Krasovskii functional only",
            "use method='krasovskii' or delay_dependent=False",
        )
    return _certificate(dde, method, rates, rtol, solver, fallback, solver_options, delay_dependent, search)


@dataclass(frozen=True, eq=False)
class IssCertificate:
    """An ISS bound ``||x(t)|| <= c ||x_0||_c e^{-rate t} + gain sup_{[0, t]} |e|`` for the DDE driven by ``G e``.

    For Assumption 4, (s3), ``G = B K``: ``alpha(x + e) = K x + K e`` adds ``B K e`` to the closed loop (s2).

    Attributes
    ----------
    verdict : {"holds", "inconclusive"}
    rate, gain, c : float
        The bound's constants (``gain = inf``, ``c = inf`` when inconclusive).
    margin : float
        ``m = -lambda_max(Theta)`` of the re-checked Krasovskii LMI at ``rate``.
    lambda_min_P, norm_PG : float
        ``lambda_min(P)`` and ``||P G||_2`` of that certificate.
    solver_status, message : str
    """

    verdict: VerdictValue
    rate: float
    gain: float
    c: float
    margin: float
    lambda_min_P: float
    norm_PG: float
    solver_status: str
    message: str


def iss_certificate(dde: LureDDE, input_matrix: object, *, rate: float, solver: str = "auto") -> IssCertificate:
    """Certify ISS of ``dde`` with respect to an input ``e`` entering as ``x' = ... + G e``, with an explicit gain.

    One Krasovskii LMI at ``mu = rate`` with its margin ``s`` maximised (:class:`_Lmi`), re-checked in numpy:
    ``xi^T Theta xi <= -m |xi|^2``. Along ``x' = ... + G e``, ``V' + 2 mu V <= -m |x|^2 + 2 x^T P G e
    <= ||P G||^2 |e|^2 / m`` (Young), so ``V(t) <= e^{-2 mu t} V(0) + ||P G||^2 sup|e|^2 / (2 mu m)`` and, with
    ``lambda_min(P) |x|^2 <= V``, ``||x(t)|| <= c ||x_0||_c e^{-mu t} + gain sup|e|`` where
    ``gain = ||P G|| / sqrt(2 mu m lambda_min(P))`` and ``c`` is :func:`_overshoot`'s. A rate below the largest
    certified one (e.g. half of it) leaves a margin ``m`` that makes the gain usable; at the largest, ``m`` is
    the solver's accuracy and the gain huge.

    Parameters
    ----------
    dde : LureDDE
    input_matrix : array_like, shape (n, p)
        ``G``.
    rate : float
        ``mu > 0``.
    solver : str
        As in :func:`krasovskii_certificate`.
    """
    if not isinstance(dde, LureDDE):
        raise InputError("dde", dde, "must be a LureDDE", "build it with closed_loop_dde")
    rate = positive("rate", rate)
    G = np.asarray(input_matrix, dtype=float)
    if G.ndim != 2 or G.shape[0] != dde.n or not np.all(np.isfinite(G)):
        raise InputError("input_matrix", G.shape, f"must be a finite ({dde.n}, p) matrix", "pass B @ K")
    name, opts = _options(solver, None, dde)
    lmi = _Lmi(dde, "krasovskii", name, True, opts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the status says what the solvers' warnings would
        status, sol, _, _ = lmi.solve(2 * rate, np.exp(-2 * rate * np.asarray(dde.delays, dtype=float)))
    if sol is None:
        return IssCertificate(
            "inconclusive",
            rate,
            math.inf,
            math.inf,
            math.nan,
            math.nan,
            math.nan,
            status,
            f"no Krasovskii certificate at rate {rate:.6g} passed the numpy re-check ({status})",
        )
    m, low = -sol["lambda_max_theta"], sol["lambda_min_P"]
    norm = float(np.linalg.norm(sol["P"] @ G, 2))
    gain, c = norm / math.sqrt(2 * rate * m * low), _overshoot(dde, sol, rate)
    return IssCertificate(
        "holds",
        rate,
        gain,
        c,
        m,
        low,
        norm,
        status,
        f"||x(t)|| <= {c:.4g} ||x_0||_c e^(-{rate:.4g} t) + {gain:.4g} sup|e| (Krasovskii LMI re-checked in numpy)",
    )
