"""Interval arithmetic with derivatives (seqpred_verify.model.intervals) and the certification of slope bounds
(seqpred_verify.model.nonlinearity), against multiprecision values (mpmath, 50 digits) and analytic slopes."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from seqpred_verify.errors import InputError
from seqpred_verify.model.intervals import evaluate
from seqpred_verify.model.nonlinearity import SAT, SIN, TANH, Nonlinearity, certify_slopes
from seqpred_verify.model.system import lure_system

mpmath.mp.dps = 50

# (numpy expression, the same function in mpmath) for the enclosure tests
FUNCTIONS = {
    "sin": (np.sin, mpmath.sin),
    "cos": (np.cos, mpmath.cos),
    "tanh": (np.tanh, mpmath.tanh),
    "arctan(2v)/2": (lambda v: np.arctan(2 * v) / 2, lambda v: mpmath.atan(2 * v) / 2),
    "arcsinh": (np.arcsinh, mpmath.asinh),
    "exp(-v^2)": (lambda v: np.exp(-(v**2)), lambda v: mpmath.exp(-(v**2))),
    "expm1": (np.expm1, mpmath.expm1),
    "log1p(|v|)": (lambda v: np.log1p(np.abs(v)), lambda v: mpmath.log1p(abs(v))),
    "sqrt(1+v^2)": (lambda v: np.sqrt(1 + np.square(v)), lambda v: mpmath.sqrt(1 + v**2)),
    "cosh(v/3)": (lambda v: np.cosh(v / 3), lambda v: mpmath.cosh(v / 3)),
    "sinh(v/3)": (lambda v: np.sinh(v / 3), lambda v: mpmath.sinh(v / 3)),
    "v^3 - 2v": (lambda v: v**3 - 2 * v, lambda v: v**3 - 2 * v),
    "v/(1+|v|)": (lambda v: v / (1 + np.abs(v)), lambda v: v / (1 + abs(v))),
    "clip": (lambda v: np.clip(v, -1.0, 0.5), lambda v: min(max(v, -1), mpmath.mpf(0.5))),
    "max(v, sin v)": (lambda v: np.maximum(v, np.sin(v)), lambda v: max(v, mpmath.sin(v))),
    "v sin(v) / (1 + v^2)": (lambda v: v * np.sin(v) / (1 + v * v), lambda v: v * mpmath.sin(v) / (1 + v * v)),
}


def _cells(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    centre = rng.standard_normal(count) * 10.0 ** rng.uniform(-3, 2, count)
    width = 10.0 ** rng.uniform(-6, 1, count)
    return centre - width / 2, centre + width / 2


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_enclosures_contain_the_multiprecision_values_and_derivatives(name):
    """Every point of every cell: the 50-digit value lies in the value enclosure and the 50-digit derivative
    (mpmath.diff; for the kinks of clip and max a one-sided one) in the derivative enclosure."""
    f, g = FUNCTIONS[name]
    rng = np.random.default_rng(7)
    lo, hi = _cells(rng, 60)
    jet = evaluate(f, lo, hi)
    for i in range(lo.size):
        for t in np.linspace(0.0, 1.0, 7):
            x = mpmath.mpf(float(lo[i] + t * (hi[i] - lo[i])))
            value = g(x)
            slope = mpmath.diff(g, x, h=mpmath.mpf(10) ** -20, direction=1)
            assert jet.lo[i] <= value <= jet.hi[i], (name, float(x))
            assert jet.dlo[i] <= slope <= jet.dhi[i], (name, float(x), jet.dlo[i], jet.dhi[i])


def test_trig_extrema_and_tails():
    jet = evaluate(np.sin, np.array([1.5, 4.0, 1e6, 2.0]), np.array([1.6, 5.0, np.inf, 2.5]))
    assert jet.hi[0] == 1.0 and jet.lo[0] == pytest.approx(np.sin(1.5), rel=1e-14)  # pi/2 inside [1.5, 1.6]
    assert jet.lo[1] == -1.0  # 3 pi / 2 inside [4, 5]
    assert (jet.lo[2], jet.hi[2]) == (-1.0, 1.0)  # a tail: the whole range, and cos times 1 (rounded outward)
    assert (jet.dlo[2], jet.dhi[2]) == pytest.approx((-1.0, 1.0), rel=1e-15)
    assert jet.lo[3] == pytest.approx(np.sin(2.5), rel=1e-14) and jet.hi[3] == pytest.approx(np.sin(2.0), rel=1e-14)
    tail = evaluate(np.arctan, np.array([2.0**40]), np.array([np.inf]))
    assert 0.0 <= -tail.dlo[0] <= 1e-300 and tail.dhi[0] <= 1.0 / (1 + 2.0**80) * (1 + 1e-12)  # 1 / (1 + v^2)


def test_discontinuities_are_never_certified_cells():
    step = evaluate(lambda v: np.where(v < 1.0, v, 2 * v), np.array([0.0, 0.5, 2.0]), np.array([0.5, 1.5, 3.0]))
    assert np.isinf(step.dlo[1]) and np.isinf(step.dhi[1])  # the cell with the jump at 1
    assert step.dlo[[0, 2]] == pytest.approx([1.0, 2.0], rel=1e-15) and step.dhi[[0, 2]] == pytest.approx([1.0, 2.0])
    sign = evaluate(np.sign, np.array([-1.0, 1.0]), np.array([1.0, 2.0]))
    assert np.isinf(sign.dhi[0]) and sign.dlo[1] == sign.dhi[1] == 0.0
    with pytest.raises(TypeError):
        evaluate(lambda v: v if v > 0 else -v, np.array([1.0]), np.array([2.0]))  # Python if: no truth value
    with pytest.raises(TypeError):
        evaluate(lambda v: np.floor(v), np.array([1.0]), np.array([2.0]))  # unsupported ufunc


def test_builtins_are_certified_analytically_and_by_intervals():
    """The analytic arguments of SIN, TANH, SAT, and the interval method on fresh objects as a second method."""
    for phi, exact in ((SIN, (-1.0, 1.0)), (TANH, (0.0, 1.0)), (SAT, (0.0, 1.0))):
        cert = phi.certificate
        assert (cert.status, cert.method, cert.enclosure) == ("certified", "analytic", exact)
        fresh = certify_slopes(phi.func, phi.slope_min, phi.slope_max)
        assert fresh.status == "certified" and fresh.method == "interval" and fresh.uncertified == ()
        # the enclosure of the slopes is the exact range up to rounding
        assert fresh.enclosure[0] == pytest.approx(exact[0], abs=1e-12)
        assert fresh.enclosure[1] == pytest.approx(exact[1], rel=1e-12)


def test_smooth_user_phi_certified_on_the_whole_line():
    # phi' = 1 / (1 + 4 v^2): in (0, 1], 1 at v = 0; and 0.1 sin + tanh has slopes in [-0.1, 1.1]
    atan = Nonlinearity("atan", lambda v: 0.5 * np.arctan(2.0 * v), 0.0, 1.0).certificate
    assert atan.status == "certified" and atan.enclosure[1] == pytest.approx(1.0, rel=1e-12)
    mixed = certify_slopes(lambda v: np.tanh(v) + 0.1 * np.sin(v), -0.1, 1.1)
    assert mixed.status == "certified" and mixed.enclosure[0] >= -0.1 - 1e-12 and mixed.enclosure[1] <= 1.1 + 1e-12
    dead = certify_slopes(lambda v: v - np.clip(v, -1.0, 1.0), 0.0, 1.0)  # a dead zone, continuous
    assert dead.status == "certified"


def test_honestly_uncertified_phi_names_the_cells_and_the_fix():
    """v / (1 + |v|) has slopes in (0, 1], but on [T, inf] the interval quotient rule cannot cancel v - |v|: the
    certificate says where it stopped and what to do."""
    cert = Nonlinearity("softsign", lambda v: v / (1 + np.abs(v)), 0.0, 1.0).certificate
    assert cert.status == "sampled" and cert.witness is None and cert.uncertified
    assert all(max(abs(a), abs(b)) > 100.0 for a, b in cert.uncertified)  # certified near 0, not in the tails
    assert "proven=True" in cert.detail
    declared = Nonlinearity("softsign", lambda v: v / (1 + np.abs(v)), 0.0, 1.0, proven=True).certificate
    assert declared.status == "declared" and "proven=True" in declared.detail
    where = certify_slopes(lambda v: np.where(v > 0, v, 0.5 * v), 0.0, 1.0)  # leaky relu via np.where
    assert where.status == "sampled" and any(a <= 0.0 <= b for a, b in where.uncertified)


def test_steep_and_non_monotone_phi_refuted_with_a_witness():
    def steep(v):  # slope 1 for |v| <= 25, 100 beyond (issue 18, case 1)
        return np.where(np.abs(v) <= 25, v, np.sign(v) * (25 + 100 * (np.abs(v) - 25)))

    for proven in (False, True):  # a witness beats a declaration
        with pytest.raises(InputError, match=r"violated by steep: .* = 100 is above 1"):
            Nonlinearity("steep", steep, 0.0, 1.0, proven=proven)
    cert = certify_slopes(steep, 0.0, 1.0)
    assert cert.status == "violated" and cert.witness["quotient"] == pytest.approx(100.0, rel=1e-9)
    assert min(abs(cert.witness["a"]), abs(cert.witness["b"])) >= 25.0
    with pytest.raises(InputError, match="is below 0"):
        Nonlinearity("sin", np.sin, 0.0, 1.0)  # sin is not monotone
    sin = certify_slopes(np.sin, 0.0, 1.0)
    assert sin.status == "violated" and sin.witness["quotient"] < 0.0 and sin.witness["bound"] == 0.0

    def spike(v):  # slope 51 on a 1e-3-wide tent at 12345.678, between the construction grid points
        return v + 50.0 * np.maximum(0.0, 1e-3 - np.abs(v - 12345.678))

    phi = Nonlinearity("spike", spike, 0.0, 1.0)  # the sampling at construction misses it
    w = phi.certificate.witness
    assert phi.certificate.status == "violated" and w["a"] < 12345.679 and w["b"] > 12345.677  # meets the tent
    assert w["quotient"] > 1.0 + 1e-6 and w["quotient"] <= 51.0 * (1 + 1e-9)
    assert (spike(w["b"]) - spike(w["a"])) / (w["b"] - w["a"]) == pytest.approx(w["quotient"], rel=1e-6)


def test_phi_that_intervals_cannot_evaluate_or_that_cheats():
    opaque = certify_slopes(lambda v: np.tanh(np.asarray(v)), 0.0, 1.0)
    assert opaque.status == "sampled" and "interval evaluation failed" in opaque.detail

    def two_faced(v):  # tanh on arrays, tanh / 2 on anything else
        return np.tanh(v) if isinstance(v, np.ndarray) else 0.5 * np.tanh(v)

    cheat = certify_slopes(two_faced, 0.0, 1.0)
    assert cheat.status == "sampled" and "does not contain" in cheat.detail


def test_structure_uses_each_nonlinearity_of_the_same_name():
    """Two different functions named alike: the structured f applies each to its own channel."""
    a, b = Nonlinearity("p", np.tanh, 0.0, 1.0), Nonlinearity("p", lambda v: 0.5 * np.sin(v), -0.5, 0.5)
    s = lure_system(np.zeros((2, 2)), np.zeros((2, 1)), E=np.eye(2), C0=np.eye(2), phi=[a, b])
    x = np.array([[0.7, 2.0]])
    out = s.f(x, np.zeros((1, 0, 2)), np.zeros((1, 1)))
    assert out[0].tolist() == [np.tanh(0.7), 0.5 * np.sin(2.0)]
