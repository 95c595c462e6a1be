"""A dedicated primal-dual interior-point method for the rate LMIs of :mod:`.lyapunov` (``solver="IPM"``).

The margin problem that :class:`~seqpred_verify.certificates.lyapunov._Lmi` solves at each probed rate is the
dual-form SDP

    maximise s  subject to  S_0 = -Theta(X, t) - s I >= 0,   S_v = X_v - e_v s I >= 0  (v = 0, ..., V - 1),
                            t >= 0,  tr X_0 = 1,

with symmetric ``n x n`` matrix variables ``X_v`` (``P``, ``Q_j``, ``R_j``), multipliers ``t`` and
``Theta = sum_a (L_a^T X_{v_a} R_a + R_a^T X_{v_a} L_a) + sum_i t_i Sigma_i``: every matrix variable enters by
congruence (:class:`MarginLmi`). It is strictly feasible (take ``s`` low enough) and bounded
(``s <= lambda_min(X_0) <= 1 / n``).

Method: Mehrotra's predictor-corrector with the HKM direction (Helmberg, Rendl, Vanderbei, Wolkowicz 1996;
Kojima, Shindoh, Hara 1997; Monteiro 1997), started dual-feasible (the dual iterates stay feasible: the
slacks are affine in ``y``) and primal-infeasible (``X = I`` on every block); steps go a fraction
``0.9 + 0.09 min(predictor steps)`` of the way to the boundary (SDPT3's rule; 0.98 throughout stalled on
near-degenerate probes). It stops when the weak-duality bound on ``s* - s`` (duality gap plus the primal
residual's share, :func:`solve_margin`) is below ``tol = 3e-6``; the primal block ``Z = X_0`` is then the
multiplier of ``Theta <= -s I`` (the dual of the cvxpy constraint). Measured: 10-16 iterations on the n = 10
Krasovskii LMIs of ``random_lure_system(1..20)`` at rates across the ceiling (``tests/test_margin_ipm.py``
compares the margin with Clarabel's), about 0.03 s a solve against Clarabel's 0.13 s
(``benchmarks/bench_certificates.py``). ``tol`` is looser than Clarabel's 1e-8 because the primal residual
cannot be driven much lower in double precision (it carries the rounding of the Schur complement, whose
condition grows like ``1 / mu^2``); the margins it misses lie below the search's bracket (``rtol * ceiling`` in
rate, about 1e-4 in ``s``).

Why it is fast: a general conic solver (Clarabel) factors the dense ``N(N+1)/2``-square scaling of the ``N x N``
cone at every iteration (595 x 595 for ``N = 34``). Here the Schur complement ``M_ij = tr(A_i X A_j S^{-1})`` in
the matrix variables is assembled from Kronecker products of ``n x n`` blocks of ``U S^{-1} U^T`` and ``U X U^T``
(``U`` the stacked ``L_a, R_a``): for ``A = sym(L_a^T dX R_a)`` and ``B = sym(L_b^T dY R_b)``,

    tr(A X B S^{-1}) = sum_{p, q in {L, R}} tr(dX [U_{a,p} S^{-1} U_{b,q}^T] dY [U_{b,q'} X U_{a,p'}^T])

(``p'`` the other side of the pair), so an iteration costs a few products of ``(2 T n) x N`` matrices and one
Cholesky factorisation of ``M``, of size ``V n (n + 1) / 2 + r + 1`` (170 for the n = 10, 2-delay Krasovskii LMI).

The result is a candidate only: :meth:`~seqpred_verify.certificates.lyapunov._Lmi.recheck` re-checks the
inequality in numpy, as it does for the conic solvers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["MarginLmi", "MarginSolution", "solve_margin"]

_STEP = 0.9  # least fraction of the step to the boundary of the cone


@dataclass(frozen=True, eq=False)
class MarginLmi:
    """The data of the margin problem (module docstring).

    Attributes
    ----------
    margin : ndarray of bool, shape (V,)
        ``e_v``: ``X_v - s I >= 0`` where True, ``X_v >= 0`` where False.
    factors : ndarray, shape (V, T, 2, n, N)
        ``(L, R)`` of up to ``T`` congruence terms ``L^T X_v R + R^T X_v L`` of ``Theta`` for each variable
        (zero factors pad the variables with fewer terms).
    sigma : ndarray, shape (r, N, N)
        The symmetric matrices of the multipliers ``t``.
    """

    margin: np.ndarray
    factors: np.ndarray
    sigma: np.ndarray

    def theta(self, X: np.ndarray, t: np.ndarray) -> np.ndarray:
        """``Theta`` at ``X`` (V, n, n) and ``t`` (r,)."""
        V, T, _, n, N = self.factors.shape
        xr = np.einsum("vij,vtjN->vtiN", X, self.factors[:, :, 1])
        half = self.factors[:, :, 0].reshape(-1, N).T @ xr.reshape(-1, N)
        return half + half.T + np.tensordot(t, self.sigma, 1)


@dataclass(frozen=True, eq=False)
class MarginSolution:
    """What :func:`solve_margin` found.

    Attributes
    ----------
    status : str
        ``"optimal"`` (gap and primal residual below ``tol``), ``"iteration limit"`` or ``"numerical failure"``.
    X : ndarray, shape (V, n, n)
        The matrix variables (empty unless optimal).
    t : ndarray, shape (r,)
    s : float
        The margin (``-inf`` unless optimal).
    Z : ndarray or None
        The multiplier of ``Theta <= -s I``.
    iterations : int
        Predictor-corrector iterations taken.
    """

    status: str
    X: np.ndarray
    t: np.ndarray
    s: float
    Z: np.ndarray | None
    iterations: int


class _Problem:
    """The linear map ``y -> A(y)`` of the dual form ``S = -A(y)`` (no constant term), its adjoint and the Schur
    complement; ``y = (x_0, ..., x_{V-1}, t, s)`` with ``x_v`` the upper triangle of ``X_v``."""

    def __init__(self, lmi: MarginLmi) -> None:
        self.lmi = lmi
        V, T, _, n, N = lmi.factors.shape
        self.V, self.T, self.n, self.N, self.r = V, T, n, N, lmi.sigma.shape[0]
        self.iu = np.triu_indices(n)
        i, j = self.iu
        self.mx = len(i)
        self.m = V * self.mx + self.r + 1  # (x_v, t, s)
        self.flat = (i * n + j, j * n + i)  # vec positions of x_ij in X = sum x_ij (e_i e_j^T + e_j e_i^T)
        self.off = (i != j).astype(float)
        # the four (i j | k l) symmetrisations of the Schur block, as positions in its (jk, li) layout
        ii, jj, kk, ll = i[:, None], j[:, None], i[None], j[None]
        self.pos = [(b * n + c) * n * n + d * n + a for a, b in ((ii, jj), (jj, ii)) for c, d in ((kk, ll), (ll, kk))]
        self.wts = [self.off[:, None] ** p * self.off[None] ** q for p in (0, 1) for q in (0, 1)]
        self.U = lmi.factors.reshape(-1, N)
        self.D = np.concatenate([lmi.sigma, np.eye(N)[None]])  # the big block's A for t_i and for s
        self.a = np.zeros(self.m)
        self.a[np.flatnonzero(i == j)] = 1.0  # tr X_0 = a @ y
        self.e = lmi.margin.astype(float)
        self.nu = N + V * n + self.r

    # -- coordinates -----------------------------------------------------------------------------------------
    def unpack(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(X (V, n, n), t, s)``."""
        X = np.zeros((self.V, self.n, self.n))
        x = y[: self.V * self.mx].reshape(self.V, self.mx)
        X[:, self.iu[0], self.iu[1]] = x
        X[:, self.iu[1], self.iu[0]] = x
        return X, y[self.V * self.mx : -1], float(y[-1])

    def gather(self, mats: np.ndarray) -> np.ndarray:
        """``<E_ij, M>``-type coefficients: ``M_ij + M_ji`` (``M_ii`` on the diagonal) for each (..., n, n)."""
        flat = mats.reshape(*mats.shape[:-2], -1)
        return flat[..., self.flat[0]] + self.off * flat[..., self.flat[1]]

    def terms(self, B: np.ndarray, C: np.ndarray | None = None) -> np.ndarray:
        """``sum_a (R_a B C^T L_a^T + L_a B C^T R_a^T)`` per variable, (..., V, n, n), for ``B`` (..., N, N) and
        ``C`` (N, N) or the identity."""
        L, R = self.lmi.factors[:, :, 0], self.lmi.factors[:, :, 1]  # (V, T, n, N)
        Bx = B[..., None, None, :, :]
        CL = L if C is None else L @ C
        CR = R if C is None else R @ C
        out = (R @ Bx) @ CL.swapaxes(-1, -2) + (L @ Bx) @ CR.swapaxes(-1, -2)
        return out.sum(axis=-3)

    # -- the map and its adjoint -----------------------------------------------------------------------------
    def slack(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``S = -A(y)``: ``(S_0, S_v (V, n, n), t)`` (the problem has no constant term)."""
        X, t, s = self.unpack(y)
        S0 = -self.lmi.theta(X, t) - s * np.eye(self.N)
        return S0, X - (s * self.e)[:, None, None] * np.eye(self.n), t.copy()

    def adjoint(self, B0: np.ndarray, Bv: np.ndarray, bt: np.ndarray) -> np.ndarray:
        """``A^*(B)_i = sum_k tr(A_{k,i} B_k)`` for the (symmetric) blocks of ``B``."""
        mat = self.gather(self.terms(B0) - Bv).reshape(-1)
        mult = np.einsum("iab,ab->i", self.lmi.sigma, B0) - bt
        s = float(np.trace(B0)) + float(self.e @ np.trace(Bv, axis1=1, axis2=2))
        return np.concatenate([mat, mult, [s]])

    def schur(self, X: Blocks, Si: Blocks) -> np.ndarray:
        """``M_ij = sum_k tr(A_{k,i} X_k A_{k,j} S_k^{-1})`` (module docstring), symmetric positive definite."""
        V, T, n, m, mx = self.V, self.T, self.n, self.m, self.mx
        (X0, Xv, xt), (S0i, Svi, sti) = X, Si
        GS = (self.U @ S0i @ self.U.T).reshape(V, T, 2, n, V, T, 2, n)
        GX = (self.U @ X0 @ self.U.T).reshape(V, T, 2, n, V, T, 2, n)
        # K[v, w, (j k), (l i)] = sum_{s, t, p, q} GS[v, s, p, j, w, t, q, k] GX[w, t, 1 - q, l, v, s, 1 - p, i]
        A1 = GS.transpose(0, 4, 3, 7, 1, 5, 2, 6).reshape(V, V, n * n, 4 * T * T)
        A2 = GX[:, :, ::-1, :, :, :, ::-1].transpose(4, 0, 5, 1, 6, 2, 3, 7).reshape(V, V, 4 * T * T, n * n)
        K = A1 @ A2
        K[np.arange(V), np.arange(V)] += np.einsum("vjk,vli->vjkli", Xv, Svi).reshape(V, n * n, n * n)
        K = K.reshape(V, V, -1)
        hxx = sum(w * K[..., p] for p, w in zip(self.pos, self.wts, strict=True))  # (V, V, mx, mx)
        M = np.empty((m, m))
        vm = V * mx
        M[:vm, :vm] = hxx.transpose(0, 2, 1, 3).reshape(vm, vm)
        # matrix x scalar: tr(A_a X0 D_i S0^{-1}); own block of s: tr((-dX) X_v (e_v I) S_v^{-1})
        XD = X0 @ self.D
        cross = self.terms(XD, S0i)  # (r + 1, V, n, n)
        cross[-1] -= self.e[:, None, None] * (Xv @ Svi)
        M[:vm, vm:] = self.gather(cross).transpose(1, 2, 0).reshape(vm, -1)
        M[vm:, :vm] = M[:vm, vm:].T
        ss = np.einsum("jab,iba->ij", XD, S0i @ self.D)
        ss[:-1, :-1] += np.diag(xt * sti)
        ss[-1, -1] += float(self.e @ np.einsum("vab,vba->v", Xv, Svi))
        M[vm:, vm:] = ss
        return (M + M.T) / 2

    def start(self) -> np.ndarray:
        """A strictly dual-feasible point: ``X_v = I / n``, ``t = 1 / n``, ``s`` below the slacks' eigenvalues."""
        y = np.zeros(self.m)
        y[: self.V * self.mx] = np.tile(np.eye(self.n)[self.iu] / self.n, self.V)
        y[self.V * self.mx : -1] = 1.0 / self.n
        S0, Sv, _ = self.slack(y)
        low = min(float(np.linalg.eigvalsh(S0)[0]), float(np.linalg.eigvalsh(Sv).min()))
        y[-1] = min(low, 0.0) - 1.0 - abs(low)
        return y


Blocks = tuple[np.ndarray, np.ndarray, np.ndarray]  # (N x N block, (V, n, n) own blocks, (r,) multipliers)


def _inner(x: Blocks, y: Blocks) -> float:
    return float(sum(np.sum(a * b) for a, b in zip(x, y, strict=True)))


def _is_pd(m: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        return False
    return True


def _inverse_factors(x: Blocks) -> tuple[np.ndarray, np.ndarray]:
    """``L^{-1}`` of the Cholesky factors ``L L^T`` of the two matrix blocks of ``x``."""
    return np.linalg.inv(np.linalg.cholesky(x[0])), np.linalg.inv(np.linalg.cholesky(x[1]))


def _step(x: Blocks, dx: Blocks, linv: tuple[np.ndarray, np.ndarray], fraction: float) -> float:
    """``fraction`` times the largest ``alpha <= 1`` with ``x + alpha dx >= 0`` on every block (``x > 0``), by the
    eigenvalues of ``L^{-1} dx L^{-T}``; with ``fraction < 1``, shortened until ``x + step dx`` passes a Cholesky
    factorisation (near the end those eigenvalues are inaccurate at the scale of the smallest ones of ``x``)."""
    alpha = 1.0
    for li, dmat in zip(linv, dx[:2], strict=True):
        low = float(np.linalg.eigvalsh(li @ dmat @ li.swapaxes(-1, -2)).min())
        alpha = min(alpha, 1.0 if low >= -1.0 else -1.0 / low)
    neg = dx[2] < 0
    if np.any(neg):
        alpha = min(alpha, float(np.min(-x[2][neg] / dx[2][neg])))
    alpha *= fraction
    for _ in range(30 if fraction < 1 else 0):
        if all(_is_pd(m + alpha * d) for m, d in zip(x[:2], dx[:2], strict=True)):
            break
        alpha *= 0.8
    return alpha


def _sym(m: np.ndarray) -> np.ndarray:
    return (m + m.swapaxes(-1, -2)) / 2


def solve_margin(lmi: MarginLmi, *, tol: float = 3e-6, max_iter: int = 60) -> MarginSolution:
    """Maximise the margin ``s`` of :class:`MarginLmi` (module docstring).

    The dual iterate ``y`` is feasible throughout (its slacks are positive definite), so ``s`` is always an
    attained margin; what the stopping rule bounds is how far below the maximum it is. With a primal ``X >= 0``
    and residual ``r_p = b - A^*(X) - lam a``, weak duality gives ``s* - s <= <X, S> + ||r_p|| (||y|| + ||y*||)``;
    the rule ``<X, S> + ||r_p|| (1 + 2 ||y||) <= tol`` bounds it by about ``tol`` (``||y*||`` taken as ``||y||``).
    A failure is reported by its status (``"iteration limit"``, ``"numerical failure (...)"``), never raised.

    Parameters
    ----------
    lmi : MarginLmi
    tol : float
        Bound on ``s* - s`` (above).
    max_iter : int
        Iterations allowed; ``"iteration limit"`` beyond.
    """
    prob = _Problem(lmi)
    try:
        return _run(prob, tol, max_iter)
    except np.linalg.LinAlgError as exc:  # a slack or primal block lost definiteness to rounding
        return MarginSolution(
            f"numerical failure ({exc})", np.zeros((0, prob.n, prob.n)), np.zeros(0), -math.inf, None, max_iter
        )


def _run(prob: _Problem, tol: float, max_iter: int) -> MarginSolution:
    """The iterations of :func:`solve_margin`."""
    V, n, N, r = prob.V, prob.n, prob.N, prob.r
    b = np.zeros(prob.m)
    b[-1] = 1.0
    y, lam = prob.start(), 0.0
    X: Blocks = (np.eye(N), np.tile(np.eye(n), (V, 1, 1)), np.ones(r))
    for it in range(max_iter):
        S = prob.slack(y)
        gap = _inner(X, S)
        rp = b - prob.adjoint(*X) - lam * prob.a
        if gap + float(np.linalg.norm(rp)) * (1.0 + 2.0 * float(np.linalg.norm(y))) <= tol:
            Xs, t, s = prob.unpack(y)
            return MarginSolution("optimal", Xs, t, s, X[0], it)
        Si: Blocks = (np.linalg.inv(S[0]), np.linalg.inv(S[1]), 1.0 / S[2])
        newton = _Newton(prob, X, Si, b - lam * prob.a)
        _, _, dXa, dSa = newton.direction(0.0, (0.0 * S[0], 0.0 * S[1], 0.0 * S[2]))
        lx, ls = _inverse_factors(X), _inverse_factors(S)
        ap, ad = _step(X, dXa, lx, 1.0), _step(S, dSa, ls, 1.0)
        mu = gap / prob.nu
        sigma = min(
            1.0,
            (
                _inner(
                    tuple(x + ap * d for x, d in zip(X, dXa, strict=True)),
                    tuple(x + ad * d for x, d in zip(S, dSa, strict=True)),
                )
                / gap
            )
            ** 3,
        )
        corr = (dXa[0] @ dSa[0] @ Si[0], dXa[1] @ dSa[1] @ Si[1], dXa[2] * dSa[2] * Si[2])
        dy, dlam, dX, dS = newton.direction(sigma * mu, corr)
        fraction = _STEP + (1 - _STEP) * 0.9 * min(ap, ad)  # SDPT3's rule: longer steps when well centred
        ap, ad = _step(X, dX, lx, fraction), _step(S, dS, ls, fraction)
        X = tuple(x + ap * d for x, d in zip(X, dX, strict=True))
        lam += ap * dlam
        y = y + ad * dy
    return MarginSolution("iteration limit", np.zeros((0, n, n)), np.zeros(0), -math.inf, None, max_iter)


class _Newton:
    """The Schur complement at one iterate, factored once for the predictor and the corrector."""

    def __init__(self, prob: _Problem, X: Blocks, Si: Blocks, rhs: np.ndarray) -> None:
        self.prob, self.X, self.Si, self.rhs = prob, X, Si, rhs  # rhs = b - lam a
        M = prob.schur(X, Si)
        try:  # M is positive definite; near the end rounding can hide that (its condition grows like 1 / mu^2)
            factor = scipy.linalg.cho_factor(M)
            self.solve = lambda v: scipy.linalg.cho_solve(factor, v)
        except np.linalg.LinAlgError:
            lu = scipy.linalg.lu_factor(M)
            self.solve = lambda v: scipy.linalg.lu_solve(lu, v)
        self.Ma = self.solve(prob.a)

    def direction(self, sigma_mu: float, corr: Blocks) -> tuple[np.ndarray, float, Blocks, Blocks]:
        """HKM direction ``(dy, dlam, dX, dS)`` for ``X S = sigma_mu I - corr S`` (``corr`` symmetrised here),
        with ``tr X_0 = 1`` kept (``a^T dy = 0``)."""
        prob, X, Si = self.prob, self.X, self.Si
        target = tuple(_sym(sigma_mu * si - c) for si, c in zip(Si[:2], corr[:2], strict=True)) + (
            sigma_mu * Si[2] - corr[2],
        )
        Mh = self.solve(self.rhs - prob.adjoint(*target))
        dlam = float(prob.a @ Mh) / float(prob.a @ self.Ma)
        dy = Mh - dlam * self.Ma
        dS = prob.slack(dy)
        dX = (
            target[0] - X[0] - _sym(X[0] @ dS[0] @ Si[0]),
            target[1] - X[1] - _sym(X[1] @ dS[1] @ Si[1]),
            target[2] - X[2] - X[2] * dS[2] * Si[2],
        )
        return dy, dlam, dX, dS
