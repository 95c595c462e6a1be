"""The Wirtinger and Bessel-Legendre functionals (certificates/lmi.py, certified_delay_margin) against exact delay
margins and exact decay rates.

References, computed here independently of the LMIs:

* the classical benchmark x' = A x + A_d x(t - h), A = [[-2, 0], [0, -0.9]], A_d = [[-1, 0], [-1, -1]]: its
  characteristic matrix is lower triangular, det = (s + 2 + e^{-s h}) (s + 0.9 + e^{-s h}); the first factor has no
  root in Re s >= 0 for any h (|-1| < 2), the second has the imaginary roots s = +-i w, cos(w h) = -0.9,
  sin(w h) = w, so w = sqrt(0.19) and the exact delay margin is h* = arccos(-0.9) / sqrt(0.19) = 6.17258 (confirmed
  below by the sign change of the package's spectral abscissa); published LMI figures: Jensen 4.472 and
  Wirtinger-based 6.059 (Seuret & Gouaisbaut, Automatica 2013);
* x' = -x(t - h): exact margin pi / 2 (the root s = i at h = pi / 2);
* exact decay rates from spectral_abscissa.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from seqpred_verify.certificates import (
    certified_delay_margin,
    krasovskii_certificate,
    linear_dde,
    spectral_abscissa,
)
from seqpred_verify.certificates.lmi import Functional, RateLmi
from seqpred_verify.errors import InputError

A = np.array([[-2.0, 0.0], [0.0, -0.9]])
AD = np.array([[-1.0, 0.0], [-1.0, -1.0]])
EXACT = math.acos(-0.9) / math.sqrt(0.19)  # 6.172581371...


def test_the_exact_benchmark_margin_is_where_the_spectral_abscissa_changes_sign():
    below = spectral_abscissa(A, [(EXACT * (1 - 1e-4), AD)])
    above = spectral_abscissa(A, [(EXACT * (1 + 1e-4), AD)])
    assert below.converged and above.converged and below.abscissa < 0 < above.abscissa
    assert EXACT == pytest.approx(6.1726, abs=1e-4)


@pytest.mark.parametrize(("order", "low"), [(0, 4.47), (1, 6.05), (2, 6.16), (None, 6.172)])
def test_benchmark_delay_margin_by_order(order, low):
    """Certified maximal delays 4.4715, 6.0592, 6.1688, 6.1723 (orders 0-3, the default 3; Clarabel; published: 4.472
    and 6.059 for orders 0 and 1; requiring P_N > 0 instead of the relaxed Ptilde > 0 gave 6.1663 and 6.1719 at
    orders 2 and 3, measured): >= 6.05 at the Wirtinger level and >= 6.16 from order 2, never above h*. The bracket
    holds a certified and an uncertified delay 1e-5 apart, with the re-checked LMI at its lower end, and the rate
    certificate there (below the exact rate, which tends to 0 at h*: Jensen's rate there is below the search's
    resolution, so it is inconclusive)."""
    margin = certified_delay_margin(A, AD) if order is None else certified_delay_margin(A, AD, order=order)
    assert low <= margin.lower <= EXACT and margin.lower < margin.upper <= margin.lower * (1 + 1e-5)
    assert margin.status.endswith("optimal") and margin.order == (3 if order is None else order)
    assert margin.solution is not None and margin.solution.lambda_max_theta <= -margin.solution.margin
    cert = margin.certificate
    assert cert is not None and cert.order == margin.order and cert.dde.delays == (margin.lower,)
    assert cert.rate <= cert.rates.ceiling and (cert.verdict == "holds") == (cert.rate > 0)


@pytest.mark.parametrize("order", [0, 1, 2, 3, 5])
def test_a_delay_just_above_the_exact_margin_is_never_certified(order):
    """At h = 1.001 h* (unstable: the abscissa is positive) no order certifies, with either solver, at rate 0. (At
    order 0 Clarabel reports a margin s = 7e-9 > 0 there, at its accuracy: the numpy re-check refuses it.)"""
    h = EXACT * 1.001
    assert spectral_abscissa(A, [(h, AD)]).abscissa > 0
    dde = linear_dde(A, [(h, AD)])
    for solver in ("CLARABEL", "IPM"):
        lmi = RateLmi(dde, Functional("krasovskii", order), (solver,), {})
        res = lmi.solve(lmi.params(0.0))
        assert res.status.endswith("optimal") and res.solution is None and res.s < 1e-7


@pytest.mark.parametrize(("order", "low", "tol"), [(1, 1.567, 4e-3), (2, math.pi / 2 - 1e-3, 1e-3), (3, 0, 1e-3)])
def test_scalar_delay_margin(order, low, tol):
    """x' = -x(t - h): certified 1.5675 (Wirtinger), 1.570758 and 1.570796 (orders 2, 3) against pi / 2."""
    margin = certified_delay_margin([[0.0]], [[-1.0]], order=order, rtol=1e-4)
    assert max(low, math.pi / 2 - tol) <= margin.lower <= math.pi / 2


@pytest.mark.parametrize("h", [1.0, 2.0, 3.0])
def test_benchmark_rates_at_the_highest_order_reach_the_exact_rate(h):
    """Certified / exact rate >= 0.95 on the benchmark at order 6, the highest order shipped (measured 0.9995 at
    h = 1, 2, 3, the search's tolerance; 0.9959, 0.9877, 0.9759 at order 1); the bound is not contradicted by the
    solution for a constant history (Euler steps on the grid of the delay)."""
    exact = spectral_abscissa(A, [(h, AD)]).decay_rate
    cert = krasovskii_certificate(linear_dde(A, [(h, AD)]), order=6)
    assert cert.verdict == "holds" and cert.rates.ceiling == pytest.approx(exact, rel=1e-9)
    assert 0.95 * exact <= cert.rate <= exact and np.isfinite(cert.c)
    # x = (1, 1) on [-h, 0]
    dt, lag = h / 2000, 2000
    steps = int(20 / dt)
    x = np.ones((lag + 1 + steps, 2))
    for i in range(lag + 1, len(x)):
        x[i] = x[i - 1] + dt * (A @ x[i - 1] + AD @ x[i - 1 - lag])
    t = (np.arange(len(x)) - lag) * dt
    norm = np.linalg.norm(x[t >= 0], axis=1)
    assert np.all(norm <= cert.c * math.sqrt(2) * np.exp(-cert.rate * t[t >= 0]))


def test_rates_grow_with_the_order_and_overshoot_stays_small():
    """h = 3: rates 0.0256 (Jensen), 0.0494 (Wirtinger), 0.0506 (N = 2) of the exact 0.0507; c below 200 where the
    former delay-dependent (Jensen, exponentially weighted) certificate had c = 3.8e6 and rate 0.0228."""
    dde = linear_dde(A, [(3.0, AD)])
    certs = [krasovskii_certificate(dde, order=order) for order in (0, 1, 2)]
    rates = [c.rate for c in certs]
    assert rates[0] < rates[1] < rates[2] <= certs[0].rates.ceiling
    assert rates[0] > 0.0228 and all(c.c < 200 for c in certs)


def test_bad_arguments():
    with pytest.raises(InputError, match="order"):
        certified_delay_margin(A, AD, order=-1)
    with pytest.raises(InputError, match="A0"):
        certified_delay_margin(np.ones((2, 3)), AD)
    with pytest.raises(InputError, match="delayed"):
        certified_delay_margin(A, np.ones((3, 3)))
    with pytest.raises(InputError, match="h_max"):
        certified_delay_margin(A, AD, h_max=0.0)


def test_a_delay_independent_system_is_certified_up_to_h_max():
    """x' = -2 x + x(t - h) is stable for every h (|1| < 2): every probe up to h_max is certified."""
    margin = certified_delay_margin([[-2.0]], [[1.0]], order=1, h_max=50.0)
    assert margin.lower == 50.0 and math.isinf(margin.upper) and "h_max" in margin.message


def test_an_unstable_system_and_a_second_scalar_margin():
    """x' = 0.5 x - 0.1 x(t - h) is unstable at h = 0 and so for small h: nothing is certified (no LMI is solved).
    x' = -0.1 x - x(t - h) has the root s = i w at cos(w h) = -0.1, sin(w h) = w, so its exact margin is
    arccos(-0.1) / sqrt(0.99) = 1.6794: order 2 certifies within 0.1 % of it, not above."""
    margin = certified_delay_margin([[0.5]], [[-0.1]], order=1)
    assert margin.lower == 0.0 and margin.certificate is None and margin.solution is None and margin.solves == 0
    exact = math.acos(-0.1) / math.sqrt(0.99)
    margin = certified_delay_margin([[-0.1]], [[-1.0]], order=2, rtol=1e-4)
    assert 0.999 * exact <= margin.lower <= exact
