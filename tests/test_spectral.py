"""Tests of the spectral abscissa against Lambert W, the argument principle and mpmath root finding."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest

from seqpred_verify.certificates import spectral
from seqpred_verify.certificates.spectral import SpectralResult, scalar_roots_lambertw, spectral_abscissa
from seqpred_verify.errors import InputError

J = np.array([[0.0, 1.0], [-1.0, 0.0]])


def char_det(s: np.ndarray, A0: np.ndarray, delayed: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """det(s I - A0 - sum A_j exp(-s tau_j)) for an array of complex s (batch first)."""
    s = np.asarray(s, dtype=complex)
    n = A0.shape[0]
    M = s[:, None, None] * np.eye(n) - A0
    for tau, A in delayed:
        M = M - np.exp(-s * tau)[:, None, None] * A
    return np.linalg.det(M)


def winding_count(A0: np.ndarray, delayed: list[tuple[float, np.ndarray]], sigma: float) -> int:
    """Number of characteristic roots with Re s > sigma, by the argument principle on a rectangle.

    A root with Re s >= sigma is an eigenvalue of A0 + sum A_j e^{-s tau_j}, so
    |s| <= rho = ||A0|| + sum ||A_j|| e^{-sigma tau_j}; the rectangle [sigma, rho+1] x [-(rho+1), rho+1]
    therefore encloses all of them.
    """
    rho = np.linalg.norm(A0, 2) + sum(np.linalg.norm(A, 2) * math.exp(-sigma * tau) for tau, A in delayed)
    R = rho + 1.0
    corners = np.array([sigma - 1j * R, R - 1j * R, R + 1j * R, sigma + 1j * R, sigma - 1j * R])
    path = np.concatenate(
        [np.linspace(corners[i], corners[i + 1], 2000, endpoint=False) for i in range(4)] + [corners[:1]]
    )
    f = char_det(path, A0, delayed)
    for _ in range(40):  # bisect every step whose phase increment is not small
        increments = np.angle(f[1:] / f[:-1])
        coarse = np.flatnonzero(np.abs(increments) > 0.2)
        if coarse.size == 0:
            break
        mid = 0.5 * (path[coarse] + path[coarse + 1])
        path = np.insert(path, coarse + 1, mid)
        f = np.insert(f, coarse + 1, char_det(mid, A0, delayed))
    assert np.max(np.abs(increments)) <= 0.2  # the contour is sampled finely enough
    total = increments.sum() / (2 * np.pi)
    assert abs(total - round(total)) < 1e-6
    return int(round(total))


@pytest.mark.parametrize(
    ("a", "b", "tau"),
    [
        (-1.0, -5.0, 1.0),  # complex rightmost pair, unstable
        (0.5, -2.0, 1.0),  # complex pair
        (-1.0, 0.5, 2.0),  # real rightmost root
        (-2.0, 1.0, 1.0),  # real root, = -halanay rate of (2, 1, 1)
        (0.0, -1.0, math.pi / 2),  # roots exactly +-i
        (2.0, -3.0, 0.1),
        (-1.0, -0.5, 3.0),  # b < 0 oscillatory, stable
        (-3.0, -4.0, 0.25),
    ],
)
def test_scalar_against_lambertw(a: float, b: float, tau: float) -> None:
    result = spectral_abscissa(a, [(tau, b)])
    assert result.converged, result.message
    ref = scalar_roots_lambertw(a, b, tau)[0]
    # the reference root really solves s = a + b exp(-s tau)
    assert abs(ref - a - b * np.exp(-ref * tau)) < 1e-13 * (1 + abs(ref))
    # no other branch lies further right
    others = scalar_roots_lambertw(a, b, tau, range(-6, 7))
    assert np.max(others.real) <= ref.real + 1e-12
    assert isinstance(result.abscissa, float)
    assert result.abscissa == pytest.approx(ref.real, abs=1e-12 * (1 + abs(ref)))
    assert result.decay_rate == -result.abscissa
    assert np.min(np.abs(result.rightmost - ref)) < 1e-11 * (1 + abs(ref))
    if abs(ref.imag) > 1e-8:  # conjugate pair: both listed
        assert result.rightmost.size == 2
        assert np.min(np.abs(result.rightmost - np.conj(ref))) < 1e-11 * (1 + abs(ref))
    assert result.residual < 1e-13


def test_random_scalar_cases_against_lambertw() -> None:
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(30):
        a, b, tau = rng.uniform(-5, 5), rng.uniform(-20, 20), 10 ** rng.uniform(-2, 1)
        result = spectral_abscissa(a, [(tau, b)])
        assert result.converged, (a, b, tau, result.message)
        ref = scalar_roots_lambertw(a, b, tau)[0].real
        worst = max(worst, abs(result.abscissa - ref) / (1 + abs(ref)))
    assert worst < 1e-12


def test_scalar_matrix_forms_agree() -> None:
    r1 = spectral_abscissa(-1.0, [(1.0, -5.0)])
    r2 = spectral_abscissa([[-1.0]], [(1.0, np.array([[-5.0]]))])
    assert r1.abscissa == pytest.approx(r2.abscissa, abs=1e-14)


def test_real_root_matches_halanay_rate() -> None:
    from seqpred_verify.certificates.halanay import halanay_rate

    # x' = -a x + b x(t - delay): the real root -lambda solves lambda + b e^{lambda delay} = a
    for a, b, delay in [(2.0, 1.0, 1.0), (3.0, 0.5, 0.2), (1.0, 0.9, 5.0)]:
        result = spectral_abscissa(-a, [(delay, b)])
        assert result.abscissa == pytest.approx(-halanay_rate(a, b, delay), rel=1e-12)


A2D = np.array([[-1.0, 2.0], [-0.5, -0.3]])
DELAYED2D = [(1.0, np.array([[0.4, -0.2], [0.6, -0.5]])), (0.3, np.array([[-0.3, 0.1], [0.0, 0.2]]))]


def test_two_dimensional_argument_principle() -> None:
    result = spectral_abscissa(A2D, DELAYED2D)
    assert result.converged, result.message
    alpha = result.abscissa
    assert winding_count(A2D, DELAYED2D, alpha + 1e-6) == 0
    assert winding_count(A2D, DELAYED2D, alpha - 1e-6) == result.rightmost.size >= 1


def test_two_dimensional_grid_search_and_mpmath_newton() -> None:
    result = spectral_abscissa(A2D, DELAYED2D)
    # dense grid of |det| over the region where roots with Re s > alpha - 2 can lie
    sigma = result.abscissa - 2.0
    rho = np.linalg.norm(A2D, 2) + sum(np.linalg.norm(A, 2) * math.exp(-sigma * t) for t, A in DELAYED2D)
    x = np.linspace(sigma, rho + 1, 301)
    y = np.linspace(-(rho + 1) / 600, rho + 1, 602)  # the first interior row is the real axis
    S = x[None, :] + 1j * y[:, None]
    F = np.abs(char_det(S.ravel(), A2D, DELAYED2D)).reshape(S.shape)
    inner = F[1:-1, 1:-1]
    is_min = np.ones_like(inner, dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                is_min &= inner <= F[1 + di : F.shape[0] - 1 + di, 1 + dj : F.shape[1] - 1 + dj]
    starts = S[1:-1, 1:-1][is_min]
    assert starts.size > 0

    def det_mp(s: mp.mpc) -> mp.mpc:
        M = mp.matrix(s * mp.eye(2)) - mp.matrix(A2D.tolist())
        for tau, A in DELAYED2D:
            M -= mp.exp(-s * tau) * mp.matrix(A.tolist())
        return mp.det(M)

    roots = []
    with mp.workdps(30):
        for s0 in starts:
            try:
                r = complex(mp.findroot(det_mp, mp.mpc(s0), tol=1e-25))
            except (ValueError, ZeroDivisionError):
                continue
            if abs(complex(det_mp(mp.mpc(r)))) < 1e-12:
                roots.append(r)
    best = max(r.real for r in roots)
    assert result.abscissa == pytest.approx(best, abs=1e-11)
    rightmost_mp = [r for r in roots if r.real > best - 1e-9]
    for r in rightmost_mp:
        assert np.min(np.abs(result.rightmost - r)) < 1e-9


def test_no_delay_equals_eigenvalues() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 5))
    expected = np.max(np.linalg.eigvals(A).real)
    for delayed in (None, []):
        result = spectral_abscissa(A, delayed)
        assert result.abscissa == expected
        assert result.N == 0 and result.converged
    assert spectral_abscissa(A).abscissa == expected
    # zero delayed matrices are dropped: still the eigenvalues of A0
    result = spectral_abscissa(A, [(0.7, np.zeros((5, 5))), (2.0, np.zeros((5, 5)))])
    assert result.converged and result.N == 0
    assert result.abscissa == expected


def test_decoupled_blocks_union_of_spectra() -> None:
    # a dense 5x5 ODE block beside a scalar delayed block feeding nothing back: the abscissa is the
    # larger of max Re eig(A) and the Lambert W root of the scalar block
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 5)) - 3.0 * np.eye(5)
    A0 = np.zeros((6, 6))
    A0[:5, :5] = A
    A0[5, 5] = 0.5
    A0[5, :5] = 1.0  # the scalar block is driven by the dense block (block-triangular)
    A1 = np.zeros((6, 6))
    A1[5, 5] = -2.0
    result = spectral_abscissa(A0, [(1.0, A1)])
    lam = scalar_roots_lambertw(0.5, -2.0, 1.0)[0]
    eig_max = np.max(np.linalg.eigvals(A).real)
    assert lam.real > eig_max  # the delayed block is the rightmost here
    assert result.converged and result.N > 0
    assert result.abscissa == pytest.approx(lam.real, abs=1e-12)
    A0[5, 5], A1[5, 5] = -4.0, 0.01  # now the ODE block is rightmost
    result = spectral_abscissa(A0, [(1.0, A1)])
    lam = scalar_roots_lambertw(-4.0, 0.01, 1.0)[0]
    assert lam.real < eig_max
    assert result.abscissa == pytest.approx(eig_max, abs=1e-12)


def test_dense_irreducible_system_argument_principle() -> None:
    rng = np.random.default_rng(11)
    n = 6
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - 0.8 * np.eye(n)
    delayed = [(0.4, 0.6 * rng.normal(size=(n, n)) / np.sqrt(n)), (1.3, 0.5 * rng.normal(size=(n, n)) / np.sqrt(n))]
    result = spectral_abscissa(A0, delayed)
    assert result.converged, result.message
    assert "block" not in result.message
    assert winding_count(A0, delayed, result.abscissa + 1e-6) == 0
    assert winding_count(A0, delayed, result.abscissa - 1e-6) == result.rightmost.size >= 1


def predictor_error(h: float, L: float = 1.0, k: float = 1.1) -> SpectralResult:
    """e'(t) = L J e(t) - k e(t - h)."""
    return spectral_abscissa(L * J, [(h, -k * np.eye(2))])


def test_predictor_error_stability_switch() -> None:
    L, k = 1.0, 1.1
    h_cross = math.pi / (2 * (L + k))  # s = i omega with omega = L + k, omega h = pi / 2
    assert 0.7 < h_cross < 0.8
    stable, unstable = predictor_error(0.7), predictor_error(0.8)
    assert stable.converged and unstable.converged
    assert stable.abscissa < -0.05
    assert unstable.abscissa > 0.05
    at = predictor_error(h_cross)
    assert abs(at.abscissa) < 1e-12
    assert np.min(np.abs(at.rightmost - 1j * (L + k))) < 1e-10
    assert np.min(np.abs(at.rightmost + 1j * (L + k))) < 1e-10
    assert predictor_error(h_cross - 1e-3).abscissa < 0 < predictor_error(h_cross + 1e-3).abscissa


@pytest.mark.parametrize("h", [0.3, 0.7, 0.8, 1.5])
def test_predictor_error_against_complex_lambertw(h: float) -> None:
    # diagonalising J (eigenvalues +-i) splits the system into s = +-i L - k e^{-s h}
    L, k = 1.0, 1.1
    roots = np.concatenate([scalar_roots_lambertw(sgn * 1j * L, -k, h, range(-8, 9)) for sgn in (1, -1)])
    assert predictor_error(h).abscissa == pytest.approx(np.max(roots.real), abs=1e-11)


def test_block_triangular_chain() -> None:
    # three predictor-error blocks with different delays and a lower-triangular coupling: the
    # spectrum is the union of the blocks' spectra
    L, k, hs = 1.0, 1.1, (0.3, 0.5, 0.6)
    n = 6
    A0 = np.kron(np.eye(3), L * J) + np.kron(np.eye(3, k=-1), np.array([[0.7, 0.2], [-0.4, 0.9]]))
    delayed = []
    for i, h in enumerate(hs):
        E = np.zeros((3, 3))
        E[i, i] = 1.0
        delayed.append((h, np.kron(E, -k * np.eye(2))))
    delayed.append((0.6, np.kron(np.eye(3, k=-2), 0.3 * np.ones((2, 2)))))
    result = spectral_abscissa(A0, delayed)
    assert result.converged and A0.shape == (n, n)
    expected = max(np.max(scalar_roots_lambertw(sgn * 1j * L, -k, h, range(-8, 9)).real) for h in hs for sgn in (1, -1))
    assert result.abscissa == pytest.approx(expected, abs=1e-11)


def test_forty_state_predictor_chain() -> None:
    # m = 20 sequential predictor errors e_i' = L J e_i - k e_i(t - h_i) + couplings to e_{i-1}: a
    # 40-state cascade with three delays; identical blocks would give 7-fold roots if not split
    m, L, k, hs = 20, 1.0, 1.1, (0.2, 0.4, 0.6)
    A0 = np.kron(np.eye(m), L * J) + np.kron(np.eye(m, k=-1), np.array([[0.5, 0.1], [-0.2, 0.4]]))
    delayed = []
    for j, h in enumerate(hs):
        E = np.diag([1.0 if i % 3 == j else 0.0 for i in range(m)])
        delayed.append((h, np.kron(E, -k * np.eye(2)) + np.kron(0.2 * np.eye(m, k=-1), np.ones((2, 2)))))
    result = spectral_abscissa(A0, delayed)
    assert result.converged, result.message
    expected = max(np.max(scalar_roots_lambertw(sgn * 1j * L, -k, h, range(-8, 9)).real) for h in hs for sgn in (1, -1))
    assert result.abscissa == pytest.approx(expected, abs=1e-12)
    assert result.rightmost.size == 2  # the pair of the h = 0.6 blocks, merged across blocks


def test_result_is_frozen_and_explicit_N() -> None:
    result = spectral_abscissa(-1.0, [(1.0, -5.0)], N=8, tol=1e-12)
    assert result.N >= 16 and result.N % 8 == 0
    with pytest.raises(AttributeError):
        result.abscissa = 0.0  # type: ignore[misc]


def test_not_converged_when_dimension_cap_reached(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(spectral, "_MAX_DIM", 8)
    ref = scalar_roots_lambertw(-1.0, -5.0, 1.0)[0]
    # the coarse N = 4 discretisation alone is far off ...
    raw = np.linalg.eigvals(spectral._generator(np.array([[-1.0]]), np.array([1.0]), np.array([[[-5.0]]]), 4))
    assert np.min(np.abs(raw - ref)) > 1e-3
    result = spectral_abscissa(-1.0, [(1.0, -5.0)], N=4)
    assert not result.converged
    assert result.N == 4 and "not converged" in result.message
    # ... and Newton's refinement still lands on the root
    assert result.abscissa == pytest.approx(ref.real, abs=1e-13)
    assert np.min(np.abs(result.rightmost - ref)) < 1e-13


@pytest.mark.parametrize(
    ("args", "kwargs", "argument"),
    [
        ((np.ones((2, 3)),), {}, "A0"),
        ((np.ones(3),), {}, "A0"),
        ((np.array([[1.0, np.nan], [0.0, 1.0]]),), {}, "A0"),
        ((np.eye(2), [(1.0, np.eye(3))]), {}, "delayed[0][1]"),
        ((np.eye(2), [(0.0, np.eye(2))]), {}, "delayed[0][0]"),
        ((np.eye(2), [(1.0, np.eye(2)), (-1.0, np.eye(2))]), {}, "delayed[1][0]"),
        ((np.eye(2), [(float("nan"), np.eye(2))]), {}, "delayed[0][0]"),
        ((np.eye(2), [(1.0,)]), {}, "delayed[0]"),
        ((np.eye(2), "abc"), {}, "delayed"),
        ((np.eye(2), np.eye(2)), {}, "delayed"),
        ((np.eye(2), [(1.0, np.eye(2))]), {"N": 1}, "N"),
        ((np.eye(2), [(1.0, np.eye(2))]), {"N": 2.5}, "N"),
        ((np.eye(2), [(1.0, np.eye(2))]), {"tol": 0.0}, "tol"),
        ((np.eye(2) * 1j,), {}, "A0"),
        ((np.eye(2), [(1.0, np.eye(2) * (1 + 1j))]), {}, "delayed[0][1]"),
    ],
)
def test_bad_inputs(args: tuple, kwargs: dict, argument: str) -> None:
    with pytest.raises(InputError) as info:
        spectral_abscissa(*args, **kwargs)
    assert info.value.argument == argument
    assert str(info.value).startswith(argument + "=") and "Fix:" in str(info.value)


def test_lambertw_bad_inputs() -> None:
    with pytest.raises(InputError, match="tau"):
        scalar_roots_lambertw(1.0, 1.0, 0.0)
    with pytest.raises(InputError, match="branches"):
        scalar_roots_lambertw(1.0, 1.0, 1.0, (0.5,))
    with pytest.raises(InputError, match="overflow"):
        scalar_roots_lambertw(-1000.0, 1.0, 1.0)
    with pytest.raises(InputError, match="finite"):
        scalar_roots_lambertw(float("inf"), 1.0, 1.0)
