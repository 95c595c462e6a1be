"""The matrix inequalities of the Lyapunov certificates and their solver back-ends.

For the Lur'e DDE of :mod:`.lure`, ``x' = A_0 x + sum_j A_j x(t - h_j) + E w``, a rate ``mu`` is certified when
the shifted system of ``z = e^{mu t} x``,

    z' = (A_0 + mu I) z + sum_j e^{mu h_j} A_j z(t - h_j) + E w_z,    w_z = e^{mu t} w,

is certified stable: ``w_z`` lies in the same sector of ``v_z = e^{mu t} v`` (the sector inequality is
homogeneous), so the S-procedure below, which uses it pointwise in time only, stays valid for time-varying gains.
The functionals (:class:`Functional`), with ``Omega_k^j = (1/h_j) int_{-h_j}^0 l_k(theta) z(t + theta) dtheta``
the moments of ``z`` on the Legendre polynomials ``l_k`` of ``[-h_j, 0]`` (``l_k(0) = 1``, ``l_k(-h) = (-1)^k``),
``xi = (z, Omega_0^1, ..., Omega_{N-1}^1, ..., Omega_{N-1}^K)``:

* ``order=None`` (delay-independent): ``V = z^T P z + sum_j int_{t-h_j}^t z^T Q_j z``;
* ``order=N >= 0`` (Seuret & Gouaisbaut, "Hierarchy of LMI conditions for the stability analysis of time-delay
  systems", Systems & Control Letters 81, 2015; ``N = 1`` is the Wirtinger-based functional of Seuret &
  Gouaisbaut, Automatica 49, 2013; ``N = 0`` Jensen's):
  ``V = xi^T P xi + sum_j int_{t-h_j}^t z^T Q_j z + sum_j h_j int_{-h_j}^0 int_{t+theta}^t z'^T R_j z'``,
  whose derivative is bounded by the Bessel-Legendre inequality
  ``h int_{-h}^0 z'^T R z' >= sum_{k=0}^N (2k+1) Y_k^T R Y_k``, ``Y_k = z - (-1)^k z(t-h) - sum_{i<k, k-i odd}
  2 (2i+1) Omega_i`` (and ``h d/dt Omega_k = Y_k``). ``V >= xi^T Ptilde xi`` with
  ``Ptilde = P + diag(0, h_j (2k+1) Q_j)`` (the same inequality on ``int z^T Q z``), so ``Ptilde > 0``, not ``P``,
  is required: the LMI is written in ``Ptilde`` (``P = Ptilde - diag(...)``).
* Halanay (the paper's Lemma 1): ``V = x^T P x`` with ``V' <= -a V + b sum_j V(x(t - h_j))``.

The inequality ``Theta < 0`` on ``zeta = (x, x(t - h_1), ..., x(t - h_K), Omega, w)`` is written in the
coordinates of ``x`` (``e^{-mu t} z``, with ``z(t - h_j) = e^{mu (t - h_j)} x(t - h_j)``): ``A_j`` keeps its value
and ``e^{-mu h_j} = g_j`` multiplies the delayed coordinates instead, so that without moments and ``R_j`` it is the
exponentially weighted Krasovskii LMI ``V' + 2 mu V <= 0`` of ``V = x^T P x + sum_j int e^{2 mu (s-t)} x^T Q_j x``.
Its terms are congruences ``L^T X R + R^T X L`` of the variables ``X = (Ptilde, Q_j, R_j)`` (or ``P`` for Halanay)
with factors affine in the parameters ``p = (mu, g_1, ..., g_K)`` (Halanay: ``a = 2 mu``, ``b_j = g_j^2``), so
``Theta`` is quadratic in ``p``; sector multipliers ``t_i >= 0`` on ``(w_i - a_i v_i)(b_i v_i - w_i) >= 0``
(nonlinearities with ``sector_min = sector_max`` are folded into the matrices).

:class:`RateLmi` maximises the margin ``s``: ``Theta <= -s I``, ``Ptilde >= s I``, ``tr Ptilde = 1``, by the
package's interior-point method (:func:`~.conic.solve_margin`, ``"IPM"``) or one cvxpy problem re-solved with
parameters (``"CLARABEL"``, ``"SCS"``), each falling back on the others (:func:`~.sdp.first_optimal`); a solution
counts only when the solver reports ``optimal`` AND the inequality re-checks in numpy (:meth:`RateLmi.recheck`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.sparse

from ..errors import InputError
from .conic import MarginLmi, solve_margin
from .lure import LureDDE
from .sdp import first_optimal

__all__ = ["Functional", "LmiSolution", "LmiResult", "RateLmi", "SOLVERS", "MAX_ORDER"]

Method = Literal["krasovskii", "halanay"]
SOLVERS = ("IPM", "CLARABEL", "SCS")  # IPM: the dedicated interior-point method of conic.py (numpy)
# the highest order shipped: on the classical benchmark (tests/test_bessel_legendre.py) order 3 certifies the delay
# 6.17234 of the exact 6.17258 and order 7 6.17249; the rates reach 0.9995 of the exact ones from order 2 on
MAX_ORDER = 6
_DENSE_PIECES = 2_000_000  # entries of a dense kron block up to which RateLmi.pieces builds them with numpy
_MARGIN = 1e-9  # required -lambda_max of the LMI (and lambda_min of Ptilde), relative to the size of its terms

Pair = tuple[np.ndarray, np.ndarray]  # (L, R) of a congruence term L^T X R + R^T X L


@dataclass(frozen=True)
class Functional:
    """Which Lyapunov function(al) a certificate uses (module docstring).

    Attributes
    ----------
    method : {"krasovskii", "halanay"}
    order : int or None
        Krasovskii only: None for the delay-independent functional, ``N >= 0`` for the delay-dependent one with
        the Bessel-Legendre inequality of order ``N`` (0 Jensen, 1 Wirtinger).
    """

    method: Method
    order: int | None = None

    def __post_init__(self) -> None:
        if self.method not in ("krasovskii", "halanay"):
            raise InputError("method", self.method, "must be 'krasovskii' or 'halanay'", "pick one")
        order = self.order
        if order is not None and (isinstance(order, bool) or not isinstance(order, int | np.integer)):
            raise InputError("order", order, "must be an integer or None", "pass 0 (Jensen), 1 (Wirtinger), 2, ...")
        if order is not None and not 0 <= order <= MAX_ORDER:
            raise InputError("order", order, f"must be between 0 and {MAX_ORDER}", "pass a smaller order")
        if order is not None and self.method == "halanay":
            raise InputError(
                "order", order, "applies to the Krasovskii functional only", "use method='krasovskii' or order=None"
            )

    @property
    def moments(self) -> int:
        """Legendre moments per delay in the augmented state (``N``; 0 for Jensen and delay-independent)."""
        return self.order or 0

    @property
    def name(self) -> str:
        """For messages."""
        if self.method == "halanay":
            return "Halanay (V = x^T P x)"
        if self.order is None:
            return "delay-independent Krasovskii"
        kind = {0: "Jensen", 1: "Wirtinger"}.get(self.order, "Bessel-Legendre")
        return f"delay-dependent Krasovskii, {kind} (order {self.order})"


@dataclass(frozen=True, eq=False)
class LmiSolution:
    """A solution of the LMI that passed the numpy re-check.

    Attributes
    ----------
    params : ndarray, shape (k + 1,)
        ``p = (mu, g_1, ..., g_k)`` it was certified at (module docstring).
    P : ndarray
        The functional's matrix of ``xi^T P xi`` (``n x n`` without moments).
    positivity : ndarray
        ``Ptilde = P + diag(0, h_j (2k+1) Q_j)``, the matrix with ``V >= xi^T Ptilde xi`` (``P`` without moments).
    Q, R : tuple of ndarray
        ``Q_j`` (empty for Halanay) and ``R_j`` (empty unless delay-dependent), projected onto the PSD cone.
    t : ndarray
        Sector multipliers (clipped to ``>= 0``).
    lambda_max_theta, lambda_min_P, margin : float
        The re-check: ``lambda_max(Theta) <= -margin`` and ``lambda_min(Ptilde) = lambda_min_P > 0``.
    moments : int
        Legendre moments per delay in ``xi`` (:attr:`Functional.moments`).
    """

    params: np.ndarray
    P: np.ndarray
    positivity: np.ndarray
    Q: tuple[np.ndarray, ...]
    R: tuple[np.ndarray, ...]
    t: np.ndarray
    lambda_max_theta: float
    lambda_min_P: float
    margin: float
    moments: int


@dataclass(frozen=True, eq=False)
class LmiResult:
    """One solve of :class:`RateLmi` at its parameters.

    Attributes
    ----------
    status : str
        The solvers' statuses (:func:`~.sdp.first_optimal`).
    solution : LmiSolution or None
        The re-checked solution (None if not certified).
    s : float
        The maximised margin (``-inf`` when no solver reached ``optimal``).
    gradient : ndarray, shape (k + 1,)
        ``ds/dp`` (:meth:`RateLmi.sensitivity`; nan when not solved).
    """

    status: str
    solution: LmiSolution | None
    s: float
    gradient: np.ndarray


@dataclass(frozen=True, eq=False)
class _Found:
    """What a solver returned: the margin, the variables and the multiplier of ``Theta <= -s I``."""

    s: float
    X: tuple[np.ndarray, ...]
    t: np.ndarray
    Z: np.ndarray | None


@dataclass(frozen=True, eq=False)
class _Cvxpy:
    """The parametrised cvxpy problem of a :class:`RateLmi` (built once, on its first cvxpy solve)."""

    X: tuple[Any, ...]
    t: Any
    s: Any
    theta: Any
    linear: tuple[Any, ...]  # parameters p_i
    quadratic: tuple[tuple[int, int, Any], ...]  # parameters p_i p_j (i <= j) of the terms that need them
    problem: Any


class RateLmi:
    """The LMI of a :class:`Functional` for a :class:`~.lure.LureDDE` at parameters ``p`` (module docstring).

    Parameters
    ----------
    dde : LureDDE
    functional : Functional
    solvers : sequence of str
        The solvers in order (the first gets ``options``; :data:`SOLVERS`).
    options : mapping
        Keyword options of the first solver.
    """

    def __init__(
        self, dde: LureDDE, functional: Functional, solvers: Sequence[str], options: Mapping[str, Any]
    ) -> None:
        n, k = dde.n, dde.k
        fold = dde.sector_max <= dde.sector_min
        A = dde.A + np.einsum("ni,i,jim->jnm", dde.E[:, fold], dde.sector_min[fold], dde.C[:, fold])
        E, C = dde.E[:, ~fold], dde.C[:, ~fold]
        lo, hi = dde.sector_min[~fold], dde.sector_max[~fold]
        self.dde, self.functional, self.n, self.k = dde, functional, n, k
        self.moments = functional.moments
        r = E.shape[1]
        self.size = n * (1 + k + k * self.moments) + r
        eye = np.eye(self.size)
        self.sel = [eye[j * n : (j + 1) * n] for j in range(k + 1)]  # x, x(t - h_1), ...
        base = n * (1 + k)
        self.omega = [[eye[base + n * (j * self.moments + i) :][:n] for i in range(self.moments)] for j in range(k)]
        wsel = eye[self.size - r :]
        self.acat = sum((a @ s for a, s in zip(A, self.sel, strict=True)), start=E @ wsel)
        ccat = sum((c @ s for c, s in zip(C, self.sel, strict=True)), start=np.zeros((r, self.size)))
        sigma = [np.outer(wsel[i] - lo[i] * ccat[i], hi[i] * ccat[i] - wsel[i]) for i in range(r)]
        self.sigma = np.array([m + m.T for m in sigma]).reshape(r, self.size, self.size)
        self.solvers = tuple(solvers)
        self.options = dict(options)
        self.solves = 0
        self._cvxpy: _Cvxpy | None = None

    # -- the inequality ----------------------------------------------------------------------------------------
    def params(self, mu: float) -> np.ndarray:
        """``p = (mu, e^{-mu h_1}, ..., e^{-mu h_k})``: the Krasovskii LMI at rate ``mu``."""
        return np.concatenate([[mu], np.exp(-mu * np.asarray(self.dde.delays, dtype=float))])

    def _y(self, j: int, m: int, g: float) -> np.ndarray:
        """``Y_m`` of delay ``j`` (module docstring) as a row block on ``zeta``."""
        out = self.sel[0] - (-1) ** m * g * self.sel[j + 1]
        for i in range(m - 1, -1, -2):  # m - i odd
            out = out - 2 * (2 * i + 1) * self.omega[j][i]
        return out

    def terms(self, p: np.ndarray) -> list[list[Pair]]:
        """The congruence terms ``(L, R)`` of each variable at ``p`` (affine in ``p``)."""
        mu, g, s0 = p[0], p[1:], self.sel[0]
        deriv = self.acat + mu * s0  # z' in the coordinates of x
        if self.functional.method == "halanay":
            return [[(s0, deriv)] + [(g[j] * self.sel[j + 1], -g[j] / 2 * self.sel[j + 1]) for j in range(self.k)]]
        xi = np.vstack([s0] + [m for row in self.omega for m in row])
        delays = self.dde.delays
        ydot = [self._y(j, i, g[j]) / delays[j] for j in range(self.k) for i in range(self.moments)]
        out = [[(xi, np.vstack([deriv] + ydot))]]  # 2 xi^T Ptilde xi', with h_j Omega_m' = Y_m
        for j in range(
            self.k
        ):  # z^T Q_j z - z_h^T Q_j z_h - 2 sum_{m < N} (2m + 1) Omega_m^T Q_j Y_m (P = Ptilde - ...)
            sj = self.sel[j + 1]
            q = [(s0, s0 / 2), (g[j] * sj, -g[j] / 2 * sj)]
            q += [(self.omega[j][i], -(2 * i + 1) * self._y(j, i, g[j])) for i in range(self.moments)]
            out.append(q)
        if self.functional.order is not None:  # h_j^2 z'^T R_j z' - sum_{m <= N} (2m + 1) Y_m^T R_j Y_m
            for j in range(self.k):
                ys = [self._y(j, m, g[j]) for m in range(self.moments + 1)]
                out.append(
                    [(delays[j] * deriv, delays[j] / 2 * deriv)] + [(y, -(2 * m + 1) / 2 * y) for m, y in enumerate(ys)]
                )
        return out

    def margin_lmi(self, p: np.ndarray) -> MarginLmi:
        """``Theta`` at ``p`` as congruence terms per variable for :func:`~.conic.solve_margin`."""
        terms = self.terms(p)
        factors = tuple(np.array([np.array(pair) for pair in v]) for v in terms)
        return MarginLmi(np.arange(len(terms)) == 0, factors, self.sigma)

    def theta(self, X: Sequence[np.ndarray], t: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``Theta`` at the variables ``X = (Ptilde, Q_1, ..., R_1, ...)``, multipliers ``t`` and parameters ``p``."""
        return self.margin_lmi(p).theta(X, t)

    def moment_weights(self, Q: Sequence[np.ndarray]) -> np.ndarray:
        """``Ptilde - P = diag(0, h_j (2k+1) Q_j)`` on ``xi``."""
        blocks = [self.dde.delays[j] * (2 * i + 1) * Q[j] for j in range(self.k) for i in range(self.moments)]
        return scipy.linalg.block_diag(np.zeros((self.n, self.n)), *blocks)

    # -- solving -----------------------------------------------------------------------------------------------
    def solve(self, p: np.ndarray) -> LmiResult:
        """Maximise the margin at ``p`` with each of :attr:`solvers` in turn until one reports ``optimal``."""
        p = np.asarray(p, dtype=float)

        def attempt(name: str, options: Mapping[str, Any]) -> tuple[str, _Found | None]:
            self.solves += 1
            return self._ipm(p, options) if name == "IPM" else self._conic(name, p, options)

        outcome = first_optimal(self.solvers, attempt, self.options)
        found = outcome.value
        if found is None:
            return LmiResult(outcome.status, None, -math.inf, np.full(self.k + 1, math.nan))
        gradient = self.sensitivity(found.X, found.t, found.Z, p)
        solution = self.recheck(found.X, found.t, p) if found.s > 0 else None
        return LmiResult(outcome.status, solution, found.s, gradient)

    def _ipm(self, p: np.ndarray, options: Mapping[str, Any]) -> tuple[str, _Found | None]:
        sol = solve_margin(self.margin_lmi(p), **options)
        if sol.status != "optimal":
            return sol.status, None
        return "optimal", _Found(sol.s, sol.X, sol.t, sol.Z)

    def _conic(self, name: str, p: np.ndarray, options: Mapping[str, Any]) -> tuple[str, _Found | None]:
        cvx = self._set(p)
        cvx.problem.solve(solver=name, **options)
        status = str(cvx.problem.status)
        if status != "optimal" or cvx.s.value is None:
            return status, None
        t = np.asarray(cvx.t.value, dtype=float) if cvx.t is not None else np.zeros(0)
        X = tuple(np.asarray(x.value, dtype=float) for x in cvx.X)
        return status, _Found(float(cvx.s.value), X, t, cvx.problem.constraints[0].dual_value)

    def pieces(self) -> dict[tuple[int, ...], scipy.sparse.csr_matrix]:
        """``vec(Theta - sum_i t_i Sigma_i) = sum_m m(p) K_m x`` over the monomials ``m = 1, p_i, p_i p_j`` (keys
        ``()``, ``(i,)``, ``(i, j)`` with ``i <= j``), ``x`` the column-major ``vec`` of the variables, stacked.

        The factors are affine in ``p``: ``L(p) = L_0 + sum_i p_i L_i`` (``L_i = L(e_i) - L(0)``), and
        ``vec(L^T X R + R^T X L) = (R^T kron L^T + L^T kron R^T) vec(X)`` is bilinear in ``(L, R)``.
        """
        k1 = self.k + 1
        base, steps = self.terms(np.zeros(k1)), [self.terms(e) for e in np.eye(k1)]
        widest = max(terms[0][0].shape[0] for terms in base) ** 2
        if self.size**2 * widest <= _DENSE_PIECES:  # numpy's kron: the sparse one costs more in Python than it saves

            def kron(a: np.ndarray, b: np.ndarray) -> Any:
                return np.kron(a, b)
        else:

            def kron(a: np.ndarray, b: np.ndarray) -> Any:
                return scipy.sparse.kron(scipy.sparse.csr_matrix(a), scipy.sparse.csr_matrix(b))

        per_variable = []
        for v, terms in enumerate(base):
            blocks: dict[tuple[int, ...], Any] = {}
            for a, (L0, R0) in enumerate(terms):
                dL = [steps[i][v][a][0] - L0 for i in range(k1)]
                dR = [steps[i][v][a][1] - R0 for i in range(k1)]
                pairs: list[tuple[tuple[int, ...], np.ndarray, np.ndarray]] = [((), L0, R0)]
                pairs += [((i,), dL[i], R0) for i in range(k1)] + [((i,), L0, dR[i]) for i in range(k1)]
                pairs += [(tuple(sorted((i, j))), dL[i], dR[j]) for i in range(k1) for j in range(k1)]
                for key, L, R in pairs:
                    if np.any(L) and np.any(R):
                        blocks[key] = blocks.get(key, 0) + kron(R.T, L.T) + kron(L.T, R.T)
            per_variable.append((terms[0][0].shape[0] ** 2, blocks))
        keys = sorted({key for _, blocks in per_variable for key in blocks}, key=lambda key: (len(key), key))
        rows = self.size**2
        return {
            key: scipy.sparse.hstack(
                [scipy.sparse.csr_matrix(blocks.get(key, (rows, width))) for width, blocks in per_variable]
            ).tocsr()
            for key in keys
        }

    def cvxpy_problem(self) -> _Cvxpy:
        """The parametrised cvxpy problem (built once; cvxpy is imported here): ``vec(Theta)`` of :meth:`pieces`,
        whose coefficients ``p_i`` and ``p_i p_j`` are parameters (a disciplined parametrised program, compiled
        once; a few constant sparse maps, which cvxpy canonicalises fast)."""
        if self._cvxpy is not None:
            return self._cvxpy
        import cvxpy as cp

        sizes = [v[0][0].shape[0] for v in self.terms(np.zeros(self.k + 1))]
        X = tuple(cp.Variable((m, m), symmetric=True) for m in sizes)
        x = cp.hstack([cp.vec(v, order="F") for v in X])
        linear = tuple(cp.Parameter() for _ in range(self.k + 1))
        quadratic = []
        vec: Any = 0
        for key, K in self.pieces().items():
            if len(key) == 2:
                quadratic.append((key[0], key[1], cp.Parameter()))
            coefficient = 1.0 if not key else linear[key[0]] if len(key) == 1 else quadratic[-1][2]
            vec = vec + coefficient * (K @ x)
        r, N = len(self.sigma), self.size
        t = cp.Variable(r, nonneg=True) if r else None  # cvxpy has no empty variables
        if t is not None:
            vec = vec + self.sigma.reshape(r, N * N).T @ t
        theta = cp.reshape(vec, (N, N), order="F")
        s = cp.Variable()
        cons = [theta << -s * np.eye(N), X[0] >> s * np.eye(sizes[0]), cp.trace(X[0]) == 1, s <= 1]
        cons += [v >> 0 for v in X[1:]]
        self._cvxpy = _Cvxpy(X, t, s, theta, linear, tuple(quadratic), cp.Problem(cp.Maximize(s), cons))
        return self._cvxpy

    def _set(self, p: np.ndarray) -> _Cvxpy:
        """The cvxpy problem with its parameters at ``p``."""
        cvx = self.cvxpy_problem()
        for i, par in enumerate(cvx.linear):
            par.value = p[i]
        for i, j, par in cvx.quadratic:
            par.value = p[i] * p[j]
        return cvx

    def minimise_bound(
        self, p: np.ndarray, eps: float, weights: tuple[float, np.ndarray, np.ndarray]
    ) -> tuple[str, LmiSolution | None]:
        """Minimise ``w_P tau + w_Q @ q + w_R @ rho`` subject to ``Theta(p) <= -eps I``, ``Ptilde >= diag(I, 0)``,
        ``Ptilde <= tau diag(1, 2k+1)`` (on the moments), ``Q_j <= q_j I`` and ``R_j <= rho_j I`` (Krasovskii).

        With the weights of the overshoot bound (:func:`~.lyapunov.overshoot`) this minimises the bound on
        ``kappa / lambda_low`` among the certificates at ``p``. Solved by Clarabel through cvxpy (SCS, tried as a
        fallback, took a minute to an inaccurate solution on the observer error of the pendulum at order 3);
        ``(status, re-checked solution or None)``.
        """
        import cvxpy as cp

        cvx, n, k = self._set(np.asarray(p, dtype=float)), self.n, self.k
        size = cvx.X[0].shape[0]
        floor = np.zeros((size, size))
        floor[:n, :n] = np.eye(n)
        scale = np.concatenate([np.ones(n)] + [np.full(n, 2 * i + 1.0) for _ in range(k) for i in range(self.moments)])
        tau, q, rho = cp.Variable(), cp.Variable(k), cp.Variable(len(cvx.X) - 1 - k)
        cons = [cvx.theta << -eps * np.eye(self.size), cvx.X[0] >> floor, cvx.X[0] << tau * np.diag(scale)]
        bounds = [q[j] for j in range(k)] + [rho[j] for j in range(len(cvx.X) - 1 - k)]
        cons += [x << b * np.eye(n) for x, b in zip(cvx.X[1:], bounds, strict=True)] + [x >> 0 for x in cvx.X[1:]]
        w_p, w_q, w_r = weights
        problem = cp.Problem(cp.Minimize(float(w_p) * tau + w_q @ q + (w_r @ rho if len(w_r) else 0)), cons)

        def attempt(name: str, options: Mapping[str, Any]) -> tuple[str, _Found | None]:
            self.solves += 1
            problem.solve(solver=name, **options)
            if problem.status != "optimal" or cvx.X[0].value is None:
                return str(problem.status), None
            t = np.asarray(cvx.t.value, dtype=float) if cvx.t is not None else np.zeros(0)
            return "optimal", _Found(math.nan, tuple(np.asarray(x.value, dtype=float) for x in cvx.X), t, None)

        outcome = first_optimal(("CLARABEL",), attempt, {})  # SCS took a minute where Clarabel failed
        found = outcome.value
        return outcome.status, None if found is None else self.recheck(found.X, found.t, p)

    # -- checking and sensitivity ------------------------------------------------------------------------------
    def sensitivity(self, X: Sequence[np.ndarray], t: np.ndarray, Z: np.ndarray | None, p: np.ndarray) -> np.ndarray:
        """``ds/dp`` of the optimal margin at the solution just found.

        By the envelope theorem ``ds/dp_i = -<Z, dTheta/dp_i>`` with ``Z`` the multiplier of ``Theta <= -s I``
        (exact where the solution is unique; nan without ``Z``); ``Theta`` is quadratic in ``p``, so its
        derivative is the central difference ``(Theta(p + e_i) - Theta(p - e_i)) / 2`` exactly.
        """
        if Z is None:
            return np.full(self.k + 1, math.nan)
        unit = np.eye(self.k + 1)
        return np.array([-np.sum(Z * (self.theta(X, t, p + e) - self.theta(X, t, p - e))) / 2 for e in unit])

    def recheck(self, X: Sequence[np.ndarray], t: np.ndarray, p: np.ndarray) -> LmiSolution | None:
        """Re-check the inequality in numpy on the matrices actually used; None when it fails.

        ``Ptilde`` is symmetrised, ``t`` clipped to ``>= 0`` and each ``Q_j``, ``R_j`` projected onto the PSD cone;
        then ``lambda_max(Theta) <= -margin`` and ``lambda_min(Ptilde) >= 1e-9 ||Ptilde||`` are required with
        ``margin = 1e-9`` times the size of the terms of ``Theta`` (``sum 2 ||L|| ||X|| ||R||`` over the congruences
        plus ``sum t_i ||Sigma_i||``).
        """
        p = np.asarray(p, dtype=float)
        Xc = [(X[0] + X[0].T) / 2] + [_psd(x) for x in X[1:]]
        t = np.maximum(np.asarray(t, dtype=float).reshape(-1), 0.0)
        lmi = self.margin_lmi(p)
        theta = lmi.theta(Xc, t)
        scale = sum(
            2 * np.linalg.norm(f[a, 0], 2) * np.linalg.norm(f[a, 1], 2) * np.linalg.norm(x, 2)
            for f, x in zip(lmi.factors, Xc, strict=True)
            for a in range(f.shape[0])
        ) + sum(ti * np.linalg.norm(sig, 2) for ti, sig in zip(t, self.sigma, strict=True))
        margin = _MARGIN * max(float(scale), 1e-300)
        top = float(np.linalg.eigvalsh(theta)[-1])
        low = float(np.linalg.eigvalsh(Xc[0])[0])
        if not (top <= -margin and low >= _MARGIN * np.linalg.norm(Xc[0], 2)):
            return None
        n_q = self.k if self.functional.method == "krasovskii" else 0
        Q, R = tuple(Xc[1 : 1 + n_q]), tuple(Xc[1 + n_q :])
        P = Xc[0] - self.moment_weights(Q) if self.moments else Xc[0]
        return LmiSolution(p, P, Xc[0], Q, R, t, top, low, margin, self.moments)


def _congruence(L: np.ndarray, X: Any, R: np.ndarray) -> Any:
    """``L^T X R`` (0 when a factor is zero), for cvxpy expressions."""
    return L.T @ X @ R if np.any(L) and np.any(R) else 0


def _psd(m: np.ndarray) -> np.ndarray:
    """The projection of the symmetric part of ``m`` onto the PSD cone."""
    ev, vec = np.linalg.eigh((m + m.T) / 2)
    return (vec * np.maximum(ev, 0.0)) @ vec.T
