"""Tests of the Halanay rate (Lemma 1) against a 50-digit mpmath reference."""

from __future__ import annotations

import itertools

import mpmath as mp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from seqpred_verify.certificates.halanay import (
    HalanayCertificate,
    halanay_certificate,
    halanay_rate,
    halanay_residual,
)
from seqpred_verify.errors import InputError

REL_TOL = 1e-13


@pytest.fixture(autouse=True)
def _fifty_digits():
    """Every test of this module evaluates its mpmath reference with 50 significant digits."""
    with mp.workdps(50):
        yield


def g_mp(lam: float | mp.mpf, a: float, b: float, delay: float) -> mp.mpf:
    """g(lambda) = lambda + b exp(lambda delay) - a at the exact binary values of the floats."""
    return mp.mpf(lam) + mp.mpf(b) * mp.exp(mp.mpf(lam) * mp.mpf(delay)) - mp.mpf(a)


def reference(a: float, b: float, delay: float) -> mp.mpf:
    """Root of g by bisection on the exponent-and-mantissa bracket [0, a - b] (independent of Newton)."""
    lo, hi = mp.mpf(0), mp.mpf(a) - mp.mpf(b)
    if g_mp(hi, a, b, delay) <= 0:
        return hi
    # geometric bisection first, so that roots many decades below a - b are resolved in relative terms
    lo = hi / 2**32
    while g_mp(lo, a, b, delay) > 0:
        hi, lo = lo, lo / 2**32
    for _ in range(300):
        mid = (lo + hi) / 2
        if g_mp(mid, a, b, delay) > 0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= hi * mp.mpf(10) ** -45:
            break
    return (lo + hi) / 2


def check(a: float, b: float, delay: float) -> float:
    lam = halanay_rate(a, b, delay)
    assert isinstance(lam, float)
    ref = reference(a, b, delay)
    rel = abs((mp.mpf(lam) - ref) / ref)
    assert rel <= REL_TOL, (a, b, delay, lam, ref, rel)
    assert g_mp(lam, a, b, delay) <= 0, (a, b, delay, lam)
    return float(rel)


A_VALUES = [1e-280, 1e-8, 1.0, 3.0, 1e8, 1e300]
B_FRACTIONS = [0.0, 1e-12, 0.3, 0.9, 1.0 - 1e-12]
AD_VALUES = [0.0, 1e-8, 1.0, 50.0, 1e4, 1e6]  # a * delay


@pytest.mark.parametrize("a", A_VALUES)
def test_grid_against_mpmath(a: float) -> None:
    worst = 0.0
    for frac, ad in itertools.product(B_FRACTIONS, AD_VALUES):
        worst = max(worst, check(a, a * frac, ad / a))
    assert worst <= REL_TOL


def test_special_cases_exact() -> None:
    assert halanay_rate(2.5, 0.0, 7.0) == 2.5  # b = 0: lambda = a
    assert halanay_rate(2.5, 1.0, 0.0) == 1.5  # delay = 0: lambda = a - b (exact here)
    # delay = 0 with a - b not representable: rounded down, never up
    lam = halanay_rate(1.0, 1e-17, 0.0)
    assert lam == np.nextafter(1.0, 0.0)
    assert g_mp(lam, 1.0, 1e-17, 0.0) < 0


def test_known_value() -> None:
    # lambda + e^lambda = 2 has the root 2 - W(e^2) = 0.4428544010023885...
    ref = mp.findroot(lambda x: x + mp.exp(x) - 2, 0.4)
    assert abs(halanay_rate(2.0, 1.0, 1.0) - float(ref)) <= 1e-16
    assert abs(ref - (2 - mp.lambertw(mp.e**2))) < mp.mpf(10) ** -40


def test_b_close_to_a_no_cancellation() -> None:
    a = 1.0
    for eps in [1e-6, 1e-10, 1e-12, 1e-15]:
        b = a * (1 - eps)
        lam = halanay_rate(a, b, 2.0)
        # lambda ~ (a - b)/(1 + 2 b) to first order
        assert lam == pytest.approx((a - b) / (1 + 2 * b), rel=10 * eps)
        check(a, b, 2.0)


def test_huge_a_delay_overflow_regime() -> None:
    # exp(a * delay) overflows; b tiny makes lambda * delay approach 700 and beyond
    for a, b, delay in [(1.0, 0.5, 1e6), (1.0, 1e-300, 1e6), (2.0, 1e-310, 1e4), (1e300, 1e-300, 1.0)]:
        check(a, b, delay)
        assert np.isfinite(halanay_rate(a, b, delay))


def test_vectorised_shapes_and_values() -> None:
    a = np.array([[1.0], [2.0], [5.0]])
    b = np.array([0.1, 0.5, 0.9])
    delay = 0.75
    lam = halanay_rate(a, b, delay)
    assert isinstance(lam, np.ndarray) and lam.shape == (3, 3)
    for i, j in itertools.product(range(3), range(3)):
        assert lam[i, j] == halanay_rate(float(a[i, 0]), float(b[j]), delay)
    assert halanay_rate([1.0], 0.0, 1.0).shape == (1,)
    assert halanay_rate(np.float64(2.0), 1, 1) == halanay_rate(2.0, 1.0, 1.0)


def test_residual_certificate() -> None:
    cert = halanay_certificate(3.0, 1.0, 0.5)
    assert isinstance(cert, HalanayCertificate)
    assert cert.norm_rate == cert.rate / 2
    assert cert.residual + cert.residual_bound <= 0
    assert abs(cert.residual) < 1e-14
    ref = reference(3.0, 1.0, 0.5)
    assert abs(cert.rate - float(ref)) <= 2e-16 * float(ref)
    assert f"{cert.rate:.17g}" in cert.statement and "Lemma 1" in cert.statement
    t = np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(cert.w_bound(4.0, t), 4.0 * np.exp(-cert.rate * t), rtol=1e-15)
    np.testing.assert_allclose(cert.norm_bound(2.0, t, t0=1.0), 2.0 * np.exp(-cert.rate * (t - 1) / 2), rtol=1e-15)
    with pytest.raises(AttributeError):
        cert.rate = 1.0  # type: ignore[misc]


def test_residual_bound_brackets_true_value() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(0.5, 5.0, 50)
    b = a * rng.uniform(0, 0.99, 50)
    d = rng.uniform(0, 10, 50)
    lam = halanay_rate(a, b, d) * (1 + rng.uniform(-1e-3, 1e-3, 50))
    g, bound = halanay_residual(lam, a, b, d)
    for i in range(50):
        true = g_mp(float(lam[i]), float(a[i]), float(b[i]), float(d[i]))
        assert abs(mp.mpf(float(g[i])) - true) <= mp.mpf(float(bound[i])) + abs(true) * 1e-18


# the autouse precision fixture holds no per-example state, so sharing it across examples is safe
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(a=st.floats(1e-6, 1e6), frac=st.floats(0.0, 1.0, exclude_max=True), ad=st.floats(0.0, 1e5))
def test_property_random(a: float, frac: float, ad: float) -> None:
    b = a * frac
    assume(a > b)
    check(a, b, ad / a)


@pytest.mark.parametrize(
    ("args", "argument", "fragment"),
    [
        ((1.0, 1.0, 1.0), "a", "a > b"),
        ((1.0, 2.0, 1.0), "a", "a > b"),
        ((0.0, 0.0, 1.0), "a", "a > b"),
        ((1.0, -0.1, 1.0), "b", ">= 0"),
        ((1.0, 0.5, -1.0), "delay", ">= 0"),
        ((float("nan"), 0.5, 1.0), "a", "finite"),
        ((1.0, 0.5, float("inf")), "delay", "finite"),
        (("x", 0.5, 1.0), "a", "numeric"),
    ],
)
def test_bad_inputs(args: tuple, argument: str, fragment: str) -> None:
    with pytest.raises(InputError) as info:
        halanay_rate(*args)
    assert info.value.argument == argument
    assert str(info.value).startswith(argument + "=")
    assert fragment in str(info.value) and "Fix:" in str(info.value)


def test_bad_array_element_is_named() -> None:
    with pytest.raises(InputError, match=r"first failure at broadcast index \(2,\)") as info:
        halanay_rate([3.0, 2.0, 1.0], [0.5, 0.5, 1.5], 1.0)
    assert "a=1.0 <= b=1.5" in str(info.value)
    with pytest.raises(InputError, match=r"b\[\(1,\)\] = nan"):
        halanay_rate(3.0, [0.5, np.nan], 1.0)
    with pytest.raises(InputError, match=r"index \(0, 1\)"):
        halanay_rate(3.0, 1.0, [[0.0, -1.0]])
    with pytest.raises(InputError, match="broadcast"):
        halanay_rate([1.0, 2.0], [0.1, 0.2, 0.3], 1.0)
    with pytest.raises(InputError, match="a > b"):
        halanay_certificate(1.0, 1.0, 1.0)
    with pytest.raises(InputError) as info:
        halanay_certificate([2.0], 1.0, 1.0)  # type: ignore[arg-type]
    assert info.value.argument == "a"
