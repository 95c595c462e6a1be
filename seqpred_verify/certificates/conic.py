"""The package's own conic methods (numpy and scipy only): a primal-dual interior-point method for the rate LMIs
of :mod:`.lmi` (``solver="IPM"``) and a log-det barrier method for the LipSDP of :mod:`.lipschitz`
(``solver="BARRIER"``). Both return candidates only: the callers re-check every inequality in numpy.

The margin problem (:func:`solve_margin`)
-----------------------------------------
At each probed rate :class:`~seqpred_verify.certificates.lmi.RateLmi` solves the dual-form SDP

    maximise s  subject to  S_0 = -Theta(X, t) - s I >= 0,   S_v = X_v - e_v s I >= 0  (v = 0, ..., V - 1),
                            t >= 0,  tr X_0 = 1,

with symmetric ``n_v x n_v`` matrix variables ``X_v`` (``P``, ``Q_j``, ``R_j``; the sizes may differ: the
augmented ``P`` of a Bessel-Legendre functional is larger than the ``Q_j``), multipliers ``t`` and
``Theta = sum_a (L_a^T X_{v_a} R_a + R_a^T X_{v_a} L_a) + sum_i t_i Sigma_i``: every matrix variable enters by
congruence (:class:`MarginLmi`). It is strictly feasible (take ``s`` low enough) and bounded
(``s <= lambda_min(X_0) <= 1 / n_0``).

Method: Mehrotra's predictor-corrector with the HKM direction (Helmberg, Rendl, Vanderbei, Wolkowicz 1996;
Kojima, Shindoh, Hara 1997; Monteiro 1997), started dual-feasible (the dual iterates stay feasible: the
slacks are affine in ``y``) and primal-infeasible (``X = I`` on every block); steps go a fraction
``0.9 + 0.09 min(predictor steps)`` of the way to the boundary (SDPT3's rule; 0.98 throughout stalled on
near-degenerate probes). It stops when the weak-duality bound on ``s* - s`` (duality gap plus the primal
residual's share, :func:`solve_margin`) is below ``tol = 3e-6``; the primal block ``Z = X_0`` is then the
multiplier of ``Theta <= -s I`` (the dual of the cvxpy constraint). Measured: 10-16 iterations on the n = 10
delay-independent Krasovskii LMIs of ``random_lure_system(1..20)`` at rates across the ceiling
(``tests/test_margin_ipm.py`` compares the margin with Clarabel's), about 0.03 s a solve against Clarabel's 0.13 s
(``benchmarks/bench_certificates.py``). ``tol`` is looser than Clarabel's 1e-8
because the primal residual cannot be driven much lower in double precision (it carries the rounding of the
Schur complement, whose condition grows like ``1 / mu^2``); the margins it misses lie below the rate search's
bracket (``rtol * ceiling`` in rate, about 1e-4 in ``s``). Near a delay margin, where the margins are about 1e-8,
``refine`` keeps iterating as far as rounding allows (:func:`solve_margin`).

Why it is fast: a general conic solver (Clarabel) factors the dense ``N(N+1)/2``-square scaling of the ``N x N``
cone at every iteration (595 x 595 for ``N = 34``). Here the Schur complement ``M_ij = tr(A_i X A_j S^{-1})`` in
the matrix variables is assembled from Kronecker products of blocks of ``U S^{-1} U^T`` and ``U X U^T`` (``U``
the stacked ``L_a, R_a``): for ``A = sym(L_a^T dX R_a)`` and ``B = sym(L_b^T dY R_b)``,

    tr(A X B S^{-1}) = sum_{p, q in {L, R}} tr(dX [U_{a,p} S^{-1} U_{b,q}^T] dY [U_{b,q'} X U_{a,p'}^T])

(``p'`` the other side of the pair), so an iteration costs a few products of ``(2 T n) x N`` matrices and one
Cholesky factorisation of ``M``, of size ``sum_v n_v (n_v + 1) / 2 + r + 1`` (170 for the n = 10, 2-delay
Krasovskii LMI). The own blocks ``S_v`` are kept as one block-diagonal matrix (products, inverses and Cholesky
factors of block-diagonal matrices stay block-diagonal, with exact zeros off the blocks). For small problems
(``m <= 100`` coordinates) the Python loop over the variable pairs costs more than the arithmetic, and the map is
kept as its dense basis ``A(e_i)`` instead (``_DenseProblem``: the Schur complement is two matrix products a block).
Measured per solve (one process, best of 3, ``OPENBLAS_NUM_THREADS=1``, same iterates to 1e-13), structured against
dense: 76 against 25 ms on the Wirtinger LMI of a pendulum stage block (``m = 35``, ``N = 11``), 125 against 52 ms at
order 2 (``m = 69``), 76 against 42 ms (``m = 73``, ``random_lure_system(1, n=3)``, Wirtinger), but 156 against
283 ms at ``m = 185`` and 81 against 237 ms at ``m = 170`` (n = 5 Wirtinger, n = 10 delay-independent).

The barrier problem (:func:`solve_barrier`)
-------------------------------------------
``min c^T z`` subject to ``G(z) = sum_i z_i B_i - K > 0``: a primal log-det barrier method, far cheaper than a
general conic solver for the few multipliers of LipSDP (each Newton step needs one factorisation of ``G`` and an
``m x m`` system).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["MarginLmi", "MarginSolution", "solve_margin", "theta_basis", "BarrierSolution", "solve_barrier"]

_STEP = 0.9  # least fraction of the step to the boundary of the cone
_DENSE_M = 100  # coordinates ``m`` up to which the dense map (_DenseProblem) is used (module docstring)


@dataclass(frozen=True, eq=False)
class MarginLmi:
    """The data of the margin problem (module docstring).

    Attributes
    ----------
    margin : ndarray of bool, shape (V,)
        ``e_v``: ``X_v - s I >= 0`` where True, ``X_v >= 0`` where False.
    factors : tuple of ndarray, each of shape (T_v, 2, n_v, N)
        ``(L, R)`` of the ``T_v`` congruence terms ``L^T X_v R + R^T X_v L`` of ``Theta`` for each variable.
    sigma : ndarray, shape (r, N, N)
        The symmetric matrices of the multipliers ``t``.
    """

    margin: np.ndarray
    factors: tuple[np.ndarray, ...]
    sigma: np.ndarray

    @property
    def sizes(self) -> tuple[int, ...]:
        """``n_v`` of each variable."""
        return tuple(f.shape[2] for f in self.factors)

    def theta(self, X: Sequence[np.ndarray], t: np.ndarray) -> np.ndarray:
        """``Theta`` at the variables ``X`` (each ``n_v x n_v``) and ``t`` (r,)."""
        N = self.sigma.shape[1]
        half = sum(
            (np.einsum("tiN,tiM->NM", f[:, 0], x @ f[:, 1]) for f, x in zip(self.factors, X, strict=True)),
            start=np.zeros((N, N)),
        )
        return half + half.T + np.tensordot(t, self.sigma, 1)


@dataclass(frozen=True, eq=False)
class MarginSolution:
    """What :func:`solve_margin` found.

    Attributes
    ----------
    status : str
        ``"optimal"`` (gap and primal residual below ``tol``), ``"iteration limit"`` or ``"numerical failure"``.
    X : tuple of ndarray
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
    X: tuple[np.ndarray, ...]
    t: np.ndarray
    s: float
    Z: np.ndarray | None
    iterations: int


Blocks = tuple[np.ndarray, np.ndarray, np.ndarray]  # (N x N block, block-diagonal own blocks, (r,) multipliers)


class _Problem:
    """The linear map ``y -> A(y)`` of the dual form ``S = -A(y)`` (no constant term), its adjoint and the Schur
    complement; ``y = (x_0, ..., x_{V-1}, t, s)`` with ``x_v`` the upper triangle of ``X_v``."""

    def __init__(self, lmi: MarginLmi) -> None:
        self.lmi = lmi
        self.sizes = lmi.sizes
        self.N, self.r = lmi.sigma.shape[1], lmi.sigma.shape[0]
        self.iu = [np.triu_indices(n) for n in self.sizes]
        self.off = [(i != j).astype(float) for i, j in self.iu]
        self.half = [1.0 - 0.5 * (i == j) for i, j in self.iu]
        counts = [len(i) for i, _ in self.iu]
        self.cuts = np.concatenate([[0], np.cumsum(counts)]).astype(int)  # x_v = y[cuts[v]:cuts[v + 1]]
        self.vm = int(self.cuts[-1])
        self.m = self.vm + self.r + 1  # (x_v, t, s)
        edges = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.own = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        self.rows = np.concatenate([[0], np.cumsum([f[:, :, :, 0].size for f in lmi.factors])]).astype(int)
        self.U = np.concatenate([f.reshape(-1, self.N) for f in lmi.factors])
        self.D = np.concatenate([lmi.sigma, np.eye(self.N)[None]])  # the big block's A for t_i and for s
        self.a = np.zeros(self.m)
        self.a[np.flatnonzero(self.iu[0][0] == self.iu[0][1])] = 1.0  # tr X_0 = a @ y
        self.e = lmi.margin.astype(float)
        self.e_own = np.repeat(self.e, self.sizes)
        self.nu = self.N + int(edges[-1]) + self.r

    # -- coordinates -----------------------------------------------------------------------------------------
    def unpack(self, y: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, float]:
        """``(X (list of n_v x n_v), t, s)``."""
        X = []
        for v, n in enumerate(self.sizes):
            x = np.zeros((n, n))
            x[self.iu[v]] = y[self.cuts[v] : self.cuts[v + 1]]
            X.append(x + np.triu(x, 1).T)
        return X, y[self.vm : -1], float(y[-1])

    def gather(self, v: int, mats: np.ndarray) -> np.ndarray:
        """``<E_ij, M>``-type coefficients of variable ``v``: ``M_ij + M_ji`` (``M_ii`` on the diagonal)."""
        i, j = self.iu[v]
        return mats[..., i, j] + self.off[v] * mats[..., j, i]

    def terms(self, v: int, B: np.ndarray, C: np.ndarray | None = None) -> np.ndarray:
        """``sum_a (R_a B C^T L_a^T + L_a B C^T R_a^T)`` of variable ``v``, (..., n_v, n_v), for ``B`` (..., N, N)
        and ``C`` (N, N) or the identity."""
        f = self.lmi.factors[v]
        L, R = f[:, 0], f[:, 1]  # (T, n, N)
        Bx = B[..., None, :, :]
        CL = L if C is None else L @ C
        CR = R if C is None else R @ C
        out = (R @ Bx) @ CL.swapaxes(-1, -2) + (L @ Bx) @ CR.swapaxes(-1, -2)
        return out.sum(axis=-3)

    # -- the map and its adjoint -----------------------------------------------------------------------------
    def slack(self, y: np.ndarray) -> Blocks:
        """``S = -A(y)``: ``(S_0, blockdiag(S_v), t)`` (the problem has no constant term)."""
        X, t, s = self.unpack(y)
        S0 = -self.lmi.theta(X, t) - s * np.eye(self.N)
        return S0, scipy.linalg.block_diag(*X) - s * np.diag(self.e_own), t.copy()

    def adjoint(self, B0: np.ndarray, Bd: np.ndarray, bt: np.ndarray) -> np.ndarray:
        """``A^*(B)_i = sum_k tr(A_{k,i} B_k)`` for the (symmetric) blocks of ``B``."""
        terms = [self.gather(v, self.terms(v, B0) - Bd[o, o]) for v, o in enumerate(self.own)]
        mult = np.einsum("iab,ab->i", self.lmi.sigma, B0) - bt
        s = float(np.trace(B0)) + float(self.e_own @ np.diag(Bd))
        return np.concatenate(terms + [mult, [s]])

    def _pair(self, G: tuple[np.ndarray, np.ndarray], X: Blocks, Si: Blocks, v: int, w: int) -> np.ndarray:
        """The (x_v, x_w) block of the Schur complement from the big block (module docstring).

        ``KK[(a b), (d c)] = sum_{s, t, p, q} GX[w: t, 1 - q, d; v: s, 1 - p, a] GS[v: s, p, b; w: t, q, c]`` (plus
        ``S_v^{-1} kron X_v`` on the own block), and on the symmetric bases ``e_a e_b^T + e_b e_a^T`` (half on the
        diagonal) ``H[(a b), (c d)]`` sums it over the swaps ``a <-> b`` and ``c <-> d``.
        """
        GS, GX = G
        nv, nw = self.sizes[v], self.sizes[w]
        tv, tw = self.lmi.factors[v].shape[0], self.lmi.factors[w].shape[0]
        rv, rw = slice(self.rows[v], self.rows[v + 1]), slice(self.rows[w], self.rows[w + 1])
        m1 = GS[rv, rw].reshape(tv, 2, nv, tw, 2, nw).transpose(0, 3, 1, 4, 2, 5).reshape(-1, nv * nw)  # [b c]
        gx = GX[rw, rv].reshape(tw, 2, nw, tv, 2, nv)[:, ::-1, :, :, ::-1]
        m2 = gx.transpose(3, 0, 4, 1, 2, 5).reshape(-1, nw * nv)  # [d a]
        KK = (m2.T @ m1).reshape(nw, nv, nv, nw).transpose(1, 2, 0, 3).reshape(nv * nv, nw * nw)
        if v == w:
            o = self.own[v]
            KK += np.kron(Si[1][o, o], X[1][o, o])
        (a, b), (c, d) = self.iu[v], self.iu[w]
        rows = KK[a * nv + b] + KK[b * nv + a]
        return (rows[:, d * nw + c] + rows[:, c * nw + d]) * self.half[v][:, None] * self.half[w][None]

    def schur(self, X: Blocks, Si: Blocks) -> np.ndarray:
        """``M_ij = sum_k tr(A_{k,i} X_k A_{k,j} S_k^{-1})`` (module docstring), symmetric positive definite."""
        (X0, Xd, xt), (S0i, Sdi, sti) = X, Si
        G = (self.U @ S0i @ self.U.T, self.U @ X0 @ self.U.T)
        M = np.empty((self.m, self.m))
        V, vm, cuts = len(self.sizes), self.vm, self.cuts
        for v in range(V):
            for w in range(v, V):
                block = self._pair(G, X, Si, v, w)
                M[cuts[v] : cuts[v + 1], cuts[w] : cuts[w + 1]] = block
                M[cuts[w] : cuts[w + 1], cuts[v] : cuts[v + 1]] = block.T
        # matrix x scalar: tr(A_a X0 D_i S0^{-1}); own block of s: tr((-dX) X_v (e_v I) S_v^{-1})
        XD = X0 @ self.D
        for v, o in enumerate(self.own):
            cross = self.terms(v, XD, S0i)  # (r + 1, n_v, n_v)
            cross[-1] -= self.e[v] * (Xd[o, o] @ Sdi[o, o])
            M[cuts[v] : cuts[v + 1], vm:] = self.gather(v, cross).T
        M[vm:, :vm] = M[:vm, vm:].T
        ss = np.einsum("jab,iba->ij", XD, S0i @ self.D)
        ss[:-1, :-1] += np.diag(xt * sti)
        ss[-1, -1] += float(self.e_own @ np.einsum("ab,ba->a", Xd, Sdi))
        M[vm:, vm:] = ss
        return (M + M.T) / 2

    def start(self) -> np.ndarray:
        """A strictly dual-feasible point: ``X_v = I / n_0``, ``t = 1 / n_0``, ``s`` below the slacks' eigenvalues."""
        y = np.zeros(self.m)
        n0 = self.sizes[0]
        for v, n in enumerate(self.sizes):
            y[self.cuts[v] : self.cuts[v + 1]] = np.eye(n)[self.iu[v]] / n0
        y[self.vm : -1] = 1.0 / n0
        S0, Sd, _ = self.slack(y)
        low = min(float(np.linalg.eigvalsh(S0)[0]), float(np.linalg.eigvalsh(Sd)[0]))
        y[-1] = min(low, 0.0) - 1.0 - abs(low)
        return y


class _DenseProblem(_Problem):
    """:class:`_Problem` with the map stored as its dense basis ``A(e_i)`` (``i < m``), for small problems.

    Each operation is then one or two matrix products instead of a loop over the variable pairs in Python, which
    costs more than the arithmetic up to :data:`_DENSE_M` coordinates (module docstring: measured figures).
    """

    def __init__(self, lmi: MarginLmi) -> None:
        super().__init__(lmi)
        m, N, D = self.m, self.N, int(sum(self.sizes))
        self.A0, self.Ad, self.At = np.zeros((m, N, N)), np.zeros((m, D, D)), np.zeros((m, self.r))
        self.A0[:-1] = theta_basis(lmi)
        self.A0[-1] = np.eye(N)
        for v, (i, j) in enumerate(self.iu):  # -X_v on its own block
            rows, o = self.cuts[v] + np.arange(len(i)), self.own[v].start
            self.Ad[rows, o + i, o + j] = self.Ad[rows, o + j, o + i] = -1.0
        self.Ad[-1] = np.diag(self.e_own)
        self.At[self.vm + np.arange(self.r), np.arange(self.r)] = -1.0

    def slack(self, y: np.ndarray) -> Blocks:
        return -np.tensordot(y, self.A0, 1), -np.tensordot(y, self.Ad, 1), -(y @ self.At)

    def adjoint(self, B0: np.ndarray, Bd: np.ndarray, bt: np.ndarray) -> np.ndarray:
        m = self.m
        return self.A0.reshape(m, -1) @ B0.ravel() + self.Ad.reshape(m, -1) @ Bd.ravel() + self.At @ bt

    def schur(self, X: Blocks, Si: Blocks) -> np.ndarray:
        m = self.m
        M = (self.At * (X[2] * Si[2])) @ self.At.T
        for basis, x, si in ((self.A0, X[0], Si[0]), (self.Ad, X[1], Si[1])):
            M += (basis @ x).reshape(m, -1) @ (basis @ si).transpose(0, 2, 1).reshape(m, -1).T
        return (M + M.T) / 2


def theta_basis(lmi: MarginLmi) -> np.ndarray:
    """``Theta`` of each coordinate: shape ``(sum_v n_v (n_v + 1) / 2 + r, N, N)``, the upper triangles of ``X_v``
    on the symmetric basis ``e_a e_b^T + e_b e_a^T`` (``e_a e_a^T`` on the diagonal) in turn, then ``t``."""
    out = []
    for f in lmi.factors:
        i, j = np.triu_indices(f.shape[2])
        half = np.einsum("tan,tbk->abnk", f[:, 0], f[:, 1])  # sum_t L_t^T e_a e_b^T R_t
        g = half[i, j] + (i != j)[:, None, None] * half[j, i]
        out.append(g + g.transpose(0, 2, 1))
    return np.concatenate(out + [lmi.sigma])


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
        low = float(np.linalg.eigvalsh(li @ dmat @ li.T)[0])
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
    return (m + m.T) / 2


def _moved(x: Blocks, dx: Blocks, alpha: float) -> Blocks:
    return (x[0] + alpha * dx[0], x[1] + alpha * dx[1], x[2] + alpha * dx[2])


def solve_margin(
    lmi: MarginLmi, *, tol: float = 3e-6, refine: float | None = None, max_iter: int = 60
) -> MarginSolution:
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
        Bound on ``s* - s`` for ``"optimal"``.
    refine : float, optional
        Once ``tol`` is reached, keep iterating until the bound is below ``refine`` and return the last iterate
        that reached ``tol`` when rounding stops the iterations first (still ``"optimal"``). Margins near ``0``
        (a delay near the largest certified one) need it: measured on the benchmark of
        :func:`~seqpred_verify.certificates.lyapunov.certified_delay_margin`, ``tol = 1e-7`` reached Clarabel's
        margins of 1e-8 where ``3e-6`` missed them, and ``1e-8`` failed on rounding on 3 of 5 probes.
    max_iter : int
        Iterations allowed; ``"iteration limit"`` beyond (unless ``tol`` was reached).
    """
    prob = _DenseProblem(lmi) if _coordinates(lmi) <= _DENSE_M else _Problem(lmi)
    return _run(prob, tol, tol if refine is None else min(refine, tol), max_iter)


def _coordinates(lmi: MarginLmi) -> int:
    """``m``, the length of ``y = (x_0, ..., x_{V-1}, t, s)``."""
    return sum(n * (n + 1) // 2 for n in lmi.sizes) + lmi.sigma.shape[0] + 1


def _run(prob: _Problem, tol: float, target: float, max_iter: int) -> MarginSolution:
    """The iterations of :func:`solve_margin`: the last iterate within ``tol``, once within ``target`` or when the
    iterations stop."""
    b = np.zeros(prob.m)
    b[-1] = 1.0
    y, lam = prob.start(), 0.0
    X: Blocks = (np.eye(prob.N), np.eye(sum(prob.sizes)), np.ones(prob.r))
    best = None
    for it in range(max_iter):
        S = prob.slack(y)
        gap = _inner(X, S)
        rp = b - prob.adjoint(*X) - lam * prob.a
        bound = gap + float(np.linalg.norm(rp)) * (1.0 + 2.0 * float(np.linalg.norm(y)))
        if bound <= tol:
            Xs, t, s = prob.unpack(y)
            best = MarginSolution("optimal", tuple(Xs), t, s, X[0], it)
            if bound <= target:
                return best
        try:
            X, y, lam = _iterate(prob, X, S, y, lam, gap, b)
        except np.linalg.LinAlgError as exc:  # a slack or primal block lost definiteness to rounding
            return best or MarginSolution(f"numerical failure ({exc})", (), np.zeros(0), -math.inf, None, it)
    return best or MarginSolution("iteration limit", (), np.zeros(0), -math.inf, None, max_iter)


def _iterate(
    prob: _Problem, X: Blocks, S: Blocks, y: np.ndarray, lam: float, gap: float, b: np.ndarray
) -> tuple[Blocks, np.ndarray, float]:
    """One predictor-corrector step from ``(X, y, lam)`` (``S`` the slack of ``y``, ``gap = <X, S>``)."""
    Si: Blocks = (np.linalg.inv(S[0]), np.linalg.inv(S[1]), 1.0 / S[2])
    newton = _Newton(prob, X, Si, b - lam * prob.a)
    _, _, dXa, dSa = newton.direction(0.0, (0.0 * S[0], 0.0 * S[1], 0.0 * S[2]))
    lx, ls = _inverse_factors(X), _inverse_factors(S)
    ap, ad = _step(X, dXa, lx, 1.0), _step(S, dSa, ls, 1.0)
    mu = gap / prob.nu
    sigma = min(1.0, (_inner(_moved(X, dXa, ap), _moved(S, dSa, ad)) / gap) ** 3)
    corr = (dXa[0] @ dSa[0] @ Si[0], dXa[1] @ dSa[1] @ Si[1], dXa[2] * dSa[2] * Si[2])
    dy, dlam, dX, dS = newton.direction(sigma * mu, corr)
    fraction = _STEP + (1 - _STEP) * 0.9 * min(ap, ad)  # SDPT3's rule: longer steps when well centred
    ap, ad = _step(X, dX, lx, fraction), _step(S, dS, ls, fraction)
    return _moved(X, dX, ap), y + ad * dy, lam + ap * dlam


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
        target: Blocks = (
            _sym(sigma_mu * Si[0] - corr[0]),
            _sym(sigma_mu * Si[1] - corr[1]),
            sigma_mu * Si[2] - corr[2],
        )
        Mh = self.solve(self.rhs - prob.adjoint(*target))
        dlam = float(prob.a @ Mh) / float(prob.a @ self.Ma)
        dy = Mh - dlam * self.Ma
        dS = prob.slack(dy)
        dX: Blocks = (
            target[0] - X[0] - _sym(X[0] @ dS[0] @ Si[0]),
            target[1] - X[1] - _sym(X[1] @ dS[1] @ Si[1]),
            target[2] - X[2] - X[2] * dS[2] * Si[2],
        )
        return dy, dlam, dX, dS


# --------------------------------------------------------------------------------------------------
# The log-det barrier method
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BarrierSolution:
    """What :func:`solve_barrier` found.

    Attributes
    ----------
    status : str
        ``"optimal"`` (on the stopping rule) or ``"iteration limit"``.
    z : ndarray or None
        The multipliers (None unless optimal).
    dual : ndarray or None
        ``X = mu G(z)^{-1}``, dual feasible on the central path (None unless optimal).
    """

    status: str
    z: np.ndarray | None
    dual: np.ndarray | None


def solve_barrier(
    basis: np.ndarray, kmat: np.ndarray, cost: np.ndarray, z: np.ndarray, *, max_iter: int = 500, tol: float = 1e-11
) -> BarrierSolution:
    """Primal log-det barrier method for ``min cost^T z`` s.t. ``G(z) = sum_i z_i basis_i - kmat > 0``.

    ``z`` must be strictly feasible. On the central path ``X = mu G^{-1}`` is dual feasible and the gap is
    ``size * mu``, so stopping at ``size * mu <= tol * max(1, cost^T z)`` bounds the relative suboptimality by
    ``tol``. Status ``"optimal"`` only on that stopping rule.

    Parameters
    ----------
    basis : ndarray, shape (m, N, N)
    kmat : ndarray, shape (N, N)
    cost : ndarray, shape (m,)
    z : ndarray, shape (m,)
        A strictly feasible start.
    max_iter : int
        Newton steps allowed.
    tol : float
        Relative suboptimality (above).
    """
    size = kmat.shape[0]
    mu = max(float(cost @ z), 1.0) / size

    def merit(point: np.ndarray) -> float:  # inf outside the cone
        try:
            chol = np.linalg.cholesky(np.tensordot(point, basis, 1) - kmat)
        except np.linalg.LinAlgError:
            return math.inf
        return float(cost @ point) / mu - 2.0 * float(np.sum(np.log(np.diag(chol))))

    steps = 0
    while True:
        final = size * mu <= tol * max(1.0, float(cost @ z))
        for _ in range(100):  # centring: Newton with backtracking on cost^T z / mu - log det G(z)
            if steps >= max_iter:
                return BarrierSolution("iteration limit", None, None)
            steps += 1
            g_inv = np.linalg.inv(np.tensordot(z, basis, 1) - kmat)
            prod = g_inv @ basis
            grad = cost / mu - np.trace(prod, axis1=1, axis2=2)
            hess = np.einsum("aij,bji->ab", prod, prod)
            dz = -np.linalg.lstsq(hess, grad, rcond=None)[0]
            dec2 = max(float(-grad @ dz), 0.0)
            if dec2 < (1e-12 if final else 1e-2):
                break
            step, current = 1.0, merit(z)
            while merit(z + step * dz) > current - 0.25 * step * dec2 and step > 1e-12:
                step /= 2.0
            z = z + step * dz
        if final:
            return BarrierSolution("optimal", z, mu * np.linalg.inv(np.tensordot(z, basis, 1) - kmat))
        mu /= 50.0
