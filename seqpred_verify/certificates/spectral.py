"""Exact exponential decay rates of linear constant-delay systems via the spectral abscissa.

For the retarded system

.. math:: \\dot x(t) = A_0 x(t) + \\sum_{j=1}^m A_j x(t-\\tau_j), \\qquad \\tau_j > 0,

the characteristic matrix is :math:`\\Delta(s) = sI - A_0 - \\sum_j A_j e^{-s\\tau_j}` and the
spectral abscissa :math:`\\alpha = \\max\\{\\operatorname{Re} s : \\det\\Delta(s) = 0\\}` is the exact
exponential rate: every solution decays like :math:`e^{(\\alpha+\\varepsilon)t}`, and no faster rate
holds. This is the reference against which the Lyapunov-Halanay rates of the paper (Lemma 1) are
judged on linear error dynamics, e.g. the predictor error chains of the sequential predictors.

Method (Breda, Maset & Vermiglio, SIAM J. Sci. Comput. 27 (2005) 482-495): the infinitesimal
generator of the solution semigroup on :math:`C([-\\tau_{max}, 0], \\mathbb{R}^n)` is discretised by
Chebyshev collocation of degree ``N``; the rightmost eigenvalues of the resulting
:math:`n(N+1) \\times n(N+1)` matrix approximate the rightmost characteristic roots with spectral
accuracy. Each candidate is refined by Newton's method on the characteristic matrix, using its
smallest singular triplet :math:`(\\sigma, u, v)` of :math:`\\Delta(s)`:
:math:`s \\leftarrow s - \\sigma / (u^H \\Delta'(s) v)`, which converges quadratically also at
semisimple multiple roots, and accepted only if the relative residual
:math:`\\sigma_{min}(\\Delta(s)) / (|s| + \\|A_0\\| + \\sum_j \\|A_j\\| |e^{-s\\tau_j}|)` is tiny. ``N`` is
doubled until the refined abscissa agrees between ``N`` and ``2N``. Before all this the system is
split into the irreducible diagonal blocks of its joint sparsity pattern (cascades such as the
predictor error chains), whose roots together are the characteristic roots.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.csgraph
import scipy.special

from .._validate import as_array, positive, positive_int
from ..errors import InputError

__all__ = ["SpectralResult", "scalar_roots_lambertw", "spectral_abscissa"]

_EPS = np.finfo(float).eps
_MAX_DIM = 2400  # largest discretisation n*(N+1) the doubling may reach
_MAX_NEWTON = 50
_RESIDUAL_TOL = 1e-10  # acceptance threshold of the relative residual of a refined root
_RIGHTMOST_BAND = 1e-6  # roots with Re s >= abscissa - band*(1 + |abscissa|) are reported as rightmost
_MERGE = 1e-8  # refined roots closer than this (relative) are one root


@dataclass(frozen=True, eq=False)
class SpectralResult:
    """Rightmost characteristic roots of a linear constant-delay system.

    Attributes
    ----------
    abscissa : float
        Spectral abscissa :math:`\\alpha`, the largest real part of a characteristic root.
    rightmost : numpy.ndarray
        Complex array of the distinct refined roots with real part within
        ``1e-6 * (1 + |abscissa|)`` of ``abscissa`` (conjugate pairs both listed), sorted by
        imaginary part.
    residual : float
        Largest relative residual :math:`\\sigma_{min}(\\Delta(s)) / (|s| + \\|A_0\\| + \\sum_j \\|A_j\\|
        |e^{-s\\tau_j}|)` over ``rightmost``.
    N : int
        Chebyshev degree of the finest discretisation used (0 when there is no delay).
    converged : bool
        True when the refined abscissa agreed to ``tol`` between degrees ``N/2`` and ``N`` and every
        reported root passed the residual check (always True without delays).
    message : str
        How the result was obtained, or why it is not converged.
    """

    abscissa: float
    rightmost: np.ndarray
    residual: float
    N: int
    converged: bool
    message: str

    @property
    def decay_rate(self) -> float:
        """Exact exponential decay rate ``-abscissa`` (negative for an unstable system)."""
        return -self.abscissa


def _square(name: str, value: object, n: int | None) -> np.ndarray:
    """Return ``value`` as an ``(n, n)`` float matrix (a scalar counts as ``1 x 1``)."""
    if np.iscomplexobj(np.asarray(value)):  # as_array would drop the imaginary part with only a warning
        raise InputError(
            name,
            value,
            "must be real (the system x' = A0 x + ... is real)",
            "pass real matrices; split a complex system into real and imaginary parts",
        )
    arr = as_array(name, value)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    size = arr.shape[0] if n is None and arr.ndim == 2 else n
    if arr.ndim != 2 or arr.shape != (size, size) or arr.size == 0:
        want = "a non-empty square matrix" if n is None else f"shape ({n}, {n}) like A0"
        raise InputError(
            name, value, f"must be {want}, got shape {arr.shape}", "pass an (n, n) array (a scalar only for n = 1)"
        )
    return arr


def _parse_delayed(delayed: object, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate the ``(tau_j, A_j)`` pairs; return delays ``(m,)`` and matrices ``(m, n, n)``."""
    if delayed is None:
        return np.zeros(0), np.zeros((0, n, n))
    if isinstance(delayed, (str, bytes, np.ndarray)) or not isinstance(delayed, Sequence):
        raise InputError(
            "delayed", delayed, "must be a sequence of (tau_j, A_j) pairs", "pass e.g. delayed=[(0.5, A1), (1.0, A2)]"
        )
    taus, mats = [], []
    for j, pair in enumerate(delayed):
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise InputError(
                f"delayed[{j}]",
                pair,
                "must be a pair (tau_j, A_j)",
                "pass each delayed term as a 2-tuple (delay, matrix)",
            )
        taus.append(
            positive(f"delayed[{j}][0]", pair[0], "pass a positive delay tau_j (an undelayed term belongs to A0)")
        )
        mats.append(_square(f"delayed[{j}][1]", pair[1], n))
    return np.asarray(taus, dtype=float), np.asarray(mats, dtype=float).reshape(len(mats), n, n)


def _chebyshev(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points ``x_i = cos(i pi / N)`` on [-1, 1] and their differentiation matrix (Trefethen)."""
    i = np.arange(N + 1)
    x = np.cos(np.pi * i / N)
    c = np.where((i == 0) | (i == N), 2.0, 1.0) * (-1.0) ** i
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(N + 1))
    D -= np.diag(D.sum(axis=1))
    return x, D


def _interpolation_row(theta: np.ndarray, point: float) -> np.ndarray:
    """Barycentric Lagrange weights of the Chebyshev nodes ``theta`` evaluated at ``point``."""
    N = theta.size - 1
    w = (-1.0) ** np.arange(N + 1)
    w[0] *= 0.5
    w[-1] *= 0.5
    diff = point - theta
    hit = np.abs(diff) <= 4 * _EPS * np.abs(theta).max()
    if np.any(hit):
        return hit.astype(float) / hit.sum()
    q = w / diff
    return q / q.sum()


def _generator(A0: np.ndarray, taus: np.ndarray, mats: np.ndarray, N: int) -> np.ndarray:
    """Pseudospectral discretisation of the infinitesimal generator (Breda-Maset-Vermiglio 2005)."""
    n = A0.shape[0]
    tau_max = float(taus.max())
    x, D = _chebyshev(N)
    theta = 0.5 * tau_max * (x - 1.0)  # theta_0 = 0, theta_N = -tau_max
    G = np.empty((n * (N + 1), n * (N + 1)))
    G[n:, :] = np.kron(D[1:, :] * (2.0 / tau_max), np.eye(n))
    first = np.zeros((n, n * (N + 1)))
    first[:, :n] = A0
    for tau, A in zip(taus, mats, strict=True):
        first += np.kron(_interpolation_row(theta, -tau)[None, :], A)
    G[:n, :] = first
    return G


class _Characteristic:
    """The characteristic matrix Delta(s), its derivative and the residual scale."""

    def __init__(self, A0: np.ndarray, taus: np.ndarray, mats: np.ndarray) -> None:
        self.A0, self.taus, self.mats = A0, taus, mats
        self.eye = np.eye(A0.shape[0])
        self.norm0 = float(np.linalg.norm(A0, 2))
        self.norms = np.array([np.linalg.norm(A, 2) for A in mats])

    def matrices(self, s: complex) -> tuple[np.ndarray, np.ndarray]:
        """Return Delta(s) and Delta'(s) = I + sum tau_j A_j exp(-s tau_j)."""
        with np.errstate(over="ignore", invalid="ignore"):
            e = np.exp(-s * self.taus)
            delta = s * self.eye - self.A0 - np.tensordot(e, self.mats, axes=1)
            ddelta = self.eye + np.tensordot(self.taus * e, self.mats, axes=1)
        return delta, ddelta

    def residual(self, s: complex) -> float:
        """Relative residual sigma_min(Delta(s)) / (|s| + ||A0|| + sum ||A_j|| |exp(-s tau_j)|)."""
        delta, _ = self.matrices(s)
        if not np.all(np.isfinite(delta)):
            return np.inf
        sigma = scipy.linalg.svdvals(delta)[-1]
        scale = abs(s) + self.norm0 + float(np.sum(self.norms * np.abs(np.exp(-s * self.taus))))
        return float(sigma / scale) if scale > 0 else float(sigma)

    def newton(self, s0: complex) -> complex:
        """Refine ``s0`` by Newton's method on the smallest singular triplet of Delta(s).

        Stops at a step below ``4 eps (1 + |s|)``, when the steps stop decreasing below ``1e-8 (1 +
        |s|)`` (the rounding floor of an ill-conditioned root), or after 50 iterations; the caller
        judges the result by its residual.
        """
        s = complex(s0)
        previous = np.inf
        for _ in range(_MAX_NEWTON):
            delta, ddelta = self.matrices(s)
            if not (np.all(np.isfinite(delta)) and np.all(np.isfinite(ddelta))):
                return complex(np.nan, np.nan)
            U, sig, Vh = np.linalg.svd(delta)
            u, v = U[:, -1], Vh[-1].conj()
            denom = u.conj() @ ddelta @ v
            if denom == 0:
                return s
            step = abs(sig[-1] / denom)
            size = 1.0 + abs(s)
            if step >= previous and previous <= 1e-8 * size:
                return s
            s = complex(s - sig[-1] / denom)
            if step <= 4 * _EPS * size:
                return s
            previous = step
        return s


def _merge(roots: list[complex]) -> list[complex]:
    """Drop roots that coincide (relative distance below ``_MERGE``) with an earlier one."""
    kept: list[complex] = []
    for r in sorted(roots, key=lambda z: (-z.real, z.imag)):
        if all(abs(r - k) > _MERGE * (1.0 + abs(r)) for k in kept):
            kept.append(r)
    return kept


def _refined_roots(chi: _Characteristic, eigenvalues: np.ndarray, n: int) -> list[complex]:
    """Refine the rightmost discretisation eigenvalues (upper half plane) and keep verified roots.

    Candidates are the at most ``2n + 8`` rightmost eigenvalues with ``Im >= 0`` whose real part is
    within ``0.5 (1 + |Re mu_max|)`` of the rightmost one ``mu_max``.
    """
    top = float(eigenvalues.real.max())
    near = eigenvalues[
        (eigenvalues.real >= top - 0.5 * (1.0 + abs(top))) & (eigenvalues.imag >= -_MERGE * (1.0 + np.abs(eigenvalues)))
    ]
    roots = []
    for mu in near[np.argsort(-near.real)][: 2 * n + 8]:
        s = chi.newton(mu)
        if not np.isfinite(s) or chi.residual(s) > _RESIDUAL_TOL:
            continue
        if abs(s.imag) <= 1e3 * _EPS * (1.0 + abs(s)):  # real system: a root this close to the axis is real
            s = complex(s.real, 0.0)
        roots.append(s)
        if s.imag != 0.0:
            roots.append(s.conjugate())
    return _merge(roots)


def _irreducible_blocks(A0: np.ndarray, mats: np.ndarray) -> list[np.ndarray]:
    """Index sets of the strongly connected components of the joint sparsity pattern of A0 and the A_j.

    Permuting the state to a topological order of these components makes every matrix block
    triangular at once, so :math:`\\det\\Delta(s)` is the product of the determinants of the diagonal
    blocks and the characteristic roots are the union of the blocks' roots. Cascades such as the
    sequential-predictor error chains split into their small diagonal blocks this way, which also
    removes the (numerically ill-conditioned) multiple roots that identical blocks would create.
    """
    pattern = (A0 != 0) | np.any(mats != 0, axis=0)
    count, labels = scipy.sparse.csgraph.connected_components(
        scipy.sparse.csr_matrix(pattern), directed=True, connection="strong"
    )
    return [np.flatnonzero(labels == c) for c in range(count)]


@dataclass(frozen=True)
class _BlockResult:
    """Verified roots of one diagonal block, with their relative residuals."""

    estimate: float  # max real part of the verified roots, or of the raw eigenvalues if none verified
    roots: tuple[tuple[complex, float], ...]
    N: int
    converged: bool
    message: str


def _verified(chi: _Characteristic, roots: Sequence[complex]) -> tuple[tuple[complex, float], ...]:
    return tuple((r, chi.residual(r)) for r in roots)


def _solve_block(A: np.ndarray, taus: np.ndarray, mats: np.ndarray, N: int | None, tol: float) -> _BlockResult:
    """Rightmost roots of one irreducible block, doubling ``N`` until the refined abscissa is stable."""
    n = A.shape[0]
    chi = _Characteristic(A, taus, mats)
    if taus.size == 0:
        roots = _merge([complex(z) for z in np.linalg.eigvals(A)])
        return _BlockResult(max(r.real for r in roots), _verified(chi, roots), 0, True, "no delays: eigenvalues of A0")
    if N is None:
        rho = chi.norm0 + float(chi.norms.sum())
        N = int(np.clip(np.ceil(float(taus.max()) * rho) + 8, 12, 64))
    previous: float | None = None
    while True:
        eigenvalues = scipy.linalg.eigvals(_generator(A, taus, mats, N), overwrite_a=True, check_finite=False)
        roots = _refined_roots(chi, eigenvalues, n)
        if not roots:
            estimate = float(eigenvalues.real.max())
            message = f"no discretisation eigenvalue at N={N} refined to a verified root"
        else:
            estimate = max(r.real for r in roots)
            if previous is not None and abs(estimate - previous) <= tol * max(1.0, abs(estimate)):
                return _BlockResult(
                    estimate,
                    _verified(chi, roots),
                    N,
                    True,
                    f"rightmost roots agree between N={N // 2} and N={N} (|change| = {abs(estimate - previous):.1e})",
                )
            message = (
                f"abscissa changed from {previous} to {estimate} between N={N // 2} and N={N}"
                if previous is not None
                else f"only one discretisation (N={N}) fits"
            )
        if n * (2 * N + 1) > _MAX_DIM:
            return _BlockResult(
                estimate,
                _verified(chi, roots),
                N,
                False,
                f"not converged: {message}; the next degree {2 * N} would exceed "
                f"{_MAX_DIM} rows (pass a smaller tol or check the roots with a larger N)",
            )
        previous = estimate if roots else None
        N *= 2


def spectral_abscissa(
    A0: object, delayed: Sequence[tuple[float, object]] | None = None, *, N: int | None = None, tol: float = 1e-10
) -> SpectralResult:
    """Spectral abscissa and rightmost roots of :math:`\\dot x = A_0 x + \\sum_j A_j x(t-\\tau_j)`.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Undelayed matrix (a scalar for ``n = 1``).
    delayed : sequence of (float, array_like) pairs, optional
        The delayed terms ``(tau_j, A_j)`` with ``tau_j > 0`` and ``A_j`` of shape ``(n, n)``; equal
        delays may repeat. Omitted or empty: the ODE ``x' = A0 x``, whose abscissa is
        ``max Re eig(A0)``.
    N : int, optional
        Initial Chebyshev degree (``>= 2``). Default, per block: ``clip(ceil(tau_max * rho) + 8, 12,
        64)`` with ``rho = ||A0|| + sum ||A_j||``, which resolves roots of modulus up to about ``rho``.
    tol : float, optional
        The degree is doubled until the refined abscissa at ``N`` and ``2N`` differs by at most
        ``tol * max(1, |abscissa|)``, or the discretisation would exceed 2400 rows.

    Returns
    -------
    SpectralResult
        ``abscissa``, the refined ``rightmost`` roots, their ``residual``, the final ``N`` (largest
        over the blocks), ``converged`` (all blocks) and a ``message``; ``decay_rate`` is
        ``-abscissa``.

    Raises
    ------
    InputError
        For a non-square or non-finite matrix, a mismatched ``A_j`` shape, a delay that is not
        finite and ``> 0``, a malformed pair, ``N < 2`` or ``tol <= 0``.

    Notes
    -----
    The system is first split into the strongly connected components of the joint sparsity
    pattern of all matrices (block-triangular structure, e.g. a cascade of predictor errors); the
    characteristic roots are the union of those of the diagonal blocks, each solved separately
    (residuals are those of the block's characteristic matrix). In each block the rightmost roots
    are found by the discretisation, refined by Newton's method and accepted only when their
    relative residual is below ``1e-10``; a root Newton finds is a true root, so the abscissa can be
    wrong only by a root the discretisation misses at both ``N`` and ``2N``. Roots of modulus well
    above ``N / tau_max`` can be missed; raise ``N`` if such roots are expected (large ``||A_j||``
    with a strongly negative abscissa). Multiple roots that are not split by the block structure
    are ill-conditioned (a k-fold defective root moves by about ``eps**(1/k)``); expect
    ``converged=False`` for them.
    """
    A = _square("A0", A0, None)
    taus, mats = _parse_delayed(delayed, A.shape[0])
    tol_v = positive("tol", tol, "pass a small positive tolerance such as 1e-10")
    N = _degree(N, A.shape[0])
    blocks = _irreducible_blocks(A, mats)
    results = []
    for index in blocks:
        sub = mats[:, index[:, None], index[None, :]]
        keep = np.any(sub != 0, axis=(1, 2))
        results.append(_solve_block(A[np.ix_(index, index)], taus[keep], sub[keep], N, tol_v))
    return _combined(blocks, results)


def _degree(N: int | None, n: int) -> int | None:
    """The validated initial Chebyshev degree of :func:`spectral_abscissa` (None: chosen per block)."""
    if N is None:
        return None
    N = positive_int("N", N, "pass an integer Chebyshev degree >= 2")
    if N < 2:
        raise InputError("N", N, "must be >= 2", "pass an integer Chebyshev degree >= 2")
    if (N + 1) * n > 4 * _MAX_DIM:
        raise InputError(
            "N",
            N,
            f"gives a {(N + 1) * n}-row discretisation, beyond {4 * _MAX_DIM}",
            "pass a smaller N (or none: it is chosen automatically)",
        )
    return N


def _combined(blocks: Sequence[np.ndarray], results: Sequence[_BlockResult]) -> SpectralResult:
    """The :class:`SpectralResult` of the diagonal blocks' results (:func:`spectral_abscissa`)."""
    alpha = float(max(r.estimate for r in results))
    best = max(range(len(results)), key=lambda i: results[i].estimate)
    band = _RIGHTMOST_BAND * (1.0 + abs(alpha))
    pairs = [p for r in results for p in r.roots if p[0].real >= alpha - band]
    right = _merge([p[0] for p in pairs])
    residual = max((res for root, res in pairs if root in right), default=np.inf)
    failed = [f"block {i}: {r.message}" for i, r in enumerate(results) if not r.converged]
    message = (
        results[best].message
        if len(results) == 1
        else (
            f"{len(results)} diagonal blocks of sizes {[int(b.size) for b in blocks]} (block-triangular "
            f"structure: det Delta factorises); rightmost in block {best}: {results[best].message}"
        )
    )
    if failed and len(results) > 1:
        message += "; " + "; ".join(failed)
    return SpectralResult(
        alpha,
        np.array(sorted(right, key=lambda z: z.imag), dtype=complex),
        residual,
        max(r.N for r in results),
        not failed,
        f"{message}; residual {residual:.1e}",
    )


def scalar_roots_lambertw(a: float, b: float, tau: float, branches: Sequence[int] = (0,)) -> np.ndarray:
    """Roots of the scalar characteristic equation :math:`s = a + b e^{-s\\tau}` via Lambert W.

    The roots are :math:`s_k = a + W_k(b\\tau e^{-a\\tau})/\\tau`; for real ``a`` and ``b`` the principal
    branch ``k = 0`` gives the rightmost root (Shinozaki & Mori, Automatica 42 (2006)). Used as an
    independent reference for :func:`spectral_abscissa`.

    Parameters
    ----------
    a, b : float or complex
        Coefficients of the undelayed and the delayed term.
    tau : float
        Delay, ``> 0``.
    branches : sequence of int, optional
        Branch indices ``k`` of Lambert W (default: the principal branch only).

    Returns
    -------
    numpy.ndarray
        Complex roots, one per branch, in the order of ``branches``. For ``b = 0`` only ``k = 0``
        gives a root (``s = a``); other branches give ``-inf``.

    Raises
    ------
    InputError
        If ``tau`` is not finite and ``> 0``, ``a`` or ``b`` is not a finite number, a branch is not
        an integer, or :math:`b\\tau e^{-a\\tau}` overflows.
    """
    t = positive("tau", tau, "pass a positive delay")
    values = {}
    for name, value in (("a", a), ("b", b)):
        try:
            values[name] = complex(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise InputError(name, value, "must be a (real or complex) number", f"pass a number for {name}") from None
        if not np.isfinite(values[name]):
            raise InputError(name, value, "must be finite", f"pass a finite {name}")
    ks = []
    for k in branches:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise InputError("branches", branches, "must contain only integers", "pass e.g. branches=(0, -1, 1)")
        ks.append(int(k))
    av, bv = values["a"], values["b"]
    with np.errstate(over="ignore", invalid="ignore"):
        z = bv * t * np.exp(-av * t)
    if not np.isfinite(z):
        raise InputError(
            "a",
            a,
            f"makes b*tau*exp(-a*tau) overflow (a*tau = {av * t})",
            "rescale time so that |a| * tau is below about 700",
        )
    return np.array([av + scipy.special.lambertw(z, k) / t for k in ks], dtype=complex)
