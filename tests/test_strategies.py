"""Tests of the Hypothesis strategies: shapes, bounds, shrinking, build-time validation, exact constants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, find, given, settings
from scipy.optimize import minimize

from seqpred_verify import (
    ConstantHistory,
    FourierHistory,
    OutputFeedbackDesign,
    PiecewiseLinearHistory,
    StateFeedbackDesign,
    get_example,
)
from seqpred_verify.certificates.lipschitz import lipschitz_exact_structured
from seqpred_verify.errors import InputError
from seqpred_verify.verify.strategies import (
    LinearField,
    design_window,
    designs,
    histories,
    lipschitz_linear_systems,
    predictor_histories,
    structured_systems,
)

CHEAP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FIND = settings(max_examples=200, database=None, derandomize=True, phases=(Phase.generate, Phase.shrink))
GRID = np.linspace(-1.5, 0.0, 3001)


@CHEAP
@given(hist=histories(n=3, r=1.5, batch=4, max_amplitude=2.0, min_amplitude=0.5))
def test_histories_shape_bounds_nonzero_and_continuous(hist) -> None:
    values = hist(GRID)
    assert values.shape == (4, GRID.size, 3) and hist.batch == 4 and hist.n == 3
    assert np.max(np.abs(values)) <= 2.0 * (1 + 1e-12)
    assert np.all(np.max(np.abs(values[:, -1, :]), axis=1) >= 0.5)  # a component of phi(0) >= min_amplitude
    # continuity: no jump between neighbouring samples beyond the largest slope of the kinds drawn
    # (piecewise linear: 2 A (K - 1) / r = 4 with K = 4; Fourier: 2 pi K / (2 r) * A / 2 * 2 < 8)
    assert np.max(np.abs(np.diff(values, axis=1))) <= 8.0 * (GRID[1] - GRID[0])


def test_histories_shrink_to_simple_kinds() -> None:
    """Constants first, then piecewise linear with 2 knots, then Fourier with one harmonic."""
    simplest = find(histories(n=2, r=1.0, batch=1), lambda h: True, settings=FIND)
    assert isinstance(simplest, ConstantHistory)
    np.testing.assert_array_equal(simplest.value, [[0.0, 0.0]])

    def varies(h) -> bool:
        v = h(np.linspace(-1.0, 0.0, 11))
        return bool(np.ptp(v, axis=1).max() > 0.1)  # varies in time

    pwl = find(histories(n=2, r=1.0), varies, settings=FIND)
    assert isinstance(pwl, PiecewiseLinearHistory) and pwl.times.size == 2
    fourier = find(histories(n=1, r=1.0, kind=("fourier",)), varies, settings=FIND)
    assert isinstance(fourier, FourierHistory) and fourier.cos.shape == (1, 1, 1)


def test_nonzero_histories_shrink_to_one_positive_component() -> None:
    h = find(histories(n=3, r=1.0, min_amplitude=0.25, kind=("constant",)), lambda h: True, settings=FIND)
    assert h.value[0, 0] >= 0.25 and np.count_nonzero(h.value) == 1  # the guaranteed component, sign +


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"n": 0, "r": 1.0}, "n"),
        ({"n": 1.5, "r": 1.0}, "n"),
        ({"n": 10**6, "r": 1.0}, "n"),
        ({"n": 1, "r": 0.0}, "r"),
        ({"n": 1, "r": float("nan")}, "r"),
        ({"n": 1, "r": 1.0, "batch": 0}, "batch"),
        ({"n": 1, "r": 1.0, "kind": ()}, "kind"),
        ({"n": 1, "r": 1.0, "kind": ("spline",)}, "kind"),
        ({"n": 1, "r": 1.0, "max_amplitude": -1.0}, "max_amplitude"),
        ({"n": 1, "r": 1.0, "min_amplitude": 0.6}, "min_amplitude"),
        ({"n": 1, "r": 1.0, "min_amplitude": -0.1}, "min_amplitude"),
        ({"n": 1, "r": 1.0, "max_knots": 1}, "max_knots"),
        ({"n": 1, "r": 1.0, "max_harmonics": 0}, "max_harmonics"),
    ],
)
def test_histories_reject_bad_arguments_when_built(kwargs: dict, argument: str) -> None:
    with pytest.raises(InputError) as info:
        histories(**kwargs)
    assert info.value.argument == argument


@pytest.mark.parametrize(
    ("factory", "kwargs", "argument"),
    [
        (lipschitz_linear_systems, {"n": 0}, "n"),
        (lipschitz_linear_systems, {"L": 0.0}, "L"),
        (lipschitz_linear_systems, {"k_delays": -1}, "k_delays"),
        (lipschitz_linear_systems, {"n": 1, "complex_spectrum": True}, "n"),
        (lipschitz_linear_systems, {"complex_spectrum": "yes"}, "complex_spectrum"),
        (lipschitz_linear_systems, {"delay_range": (2.0, 1.0)}, "delay_range"),
        (lipschitz_linear_systems, {"max_condition": 0.5}, "max_condition"),
        (structured_systems, {"r": -1}, "r"),
        (structured_systems, {"nonlinearities": ()}, "nonlinearities"),
        (structured_systems, {"max_entry": 0.0}, "max_entry"),
        (designs, {"kind": "hybrid"}, "kind"),
        (designs, {"eps_range": (0.5, 1.5)}, "eps_range"),
        (designs, {"m": 0}, "m"),
        (designs, {"systems": 3}, "systems"),
    ],
)
def test_other_factories_reject_bad_arguments_when_built(factory, kwargs: dict, argument: str) -> None:
    with pytest.raises(InputError) as info:
        factory(**kwargs)
    assert info.value.argument == argument


S1, O1 = get_example("pendulum-s1").design, get_example("pendulum-o1").design


@settings(max_examples=3, deadline=None)
@given(zs=predictor_histories(S1, batch=3), zo=predictor_histories(O1, batch=2))
def test_predictor_histories_layout(zs, zo) -> None:
    """m n components for state feedback (m = 4), (m + 1) n for output feedback (zhat_0..zhat_20)."""
    assert (zs.batch, zs.n) == (3, 4 * 2) and (zo.batch, zo.n) == (2, 21 * 2)
    assert zs(np.linspace(-2.0, 0.0, 5)).shape == (3, 5, 8)


def test_predictor_histories_window_and_validation() -> None:
    s1, o1 = S1, O1
    assert design_window(s1) == 2.0 and design_window(o1) == 2.0
    with pytest.raises(InputError) as info:
        predictor_histories(s1, min_amplitude=0.0)
    assert info.value.argument == "min_amplitude"
    with pytest.raises(InputError):
        predictor_histories("pendulum-s1")


@CHEAP
@given(z=predictor_histories(S1, batch=2, min_amplitude=0.2))
def test_every_predictor_block_is_nonzero(z) -> None:
    at0 = z(0.0)[:, 0].reshape(2, 4, 2)  # (batch, block, n)
    assert np.all(np.max(np.abs(at0), axis=-1) >= 0.2)


def test_predictor_blocks_are_independent() -> None:
    """Some draw has different histories for different predictors (they are not one history repeated)."""
    z = find(predictor_histories(S1), lambda h: not np.allclose(h(0.0)[0, 0, :2], h(0.0)[0, 0, 2:4]), settings=FIND)
    assert z.n == 8


def _block_constant(blocks: np.ndarray) -> float:
    """max ||sum_j M_j a_j|| over ||a_j|| <= 1 as max_{||w|| = 1} sum_j ||M_j^T w|| (duality; not the package).

    The dual is maximised over a dense set of unit vectors w (n <= 3) and refined by Nelder-Mead.
    """
    n = blocks.shape[1]
    if n == 1:
        return float(np.abs(blocks).sum())
    if n == 2:
        theta = np.linspace(0.0, np.pi, 20001)
        w = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    else:
        i = np.arange(40000) + 0.5  # Fibonacci sphere
        z, phi = 1 - 2 * i / i.size, np.pi * (1 + 5**0.5) * i
        w = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], axis=1)

    def dual(v: np.ndarray) -> np.ndarray:
        v = v / np.linalg.norm(v, axis=-1, keepdims=True)
        return np.linalg.norm(np.einsum("jmn,...m->...jn", blocks, v), axis=-1).sum(axis=-1)

    best = w[np.argmax(dual(w))]
    return -minimize(
        lambda v: -float(dual(v)), best, method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-15}
    ).fun


@CHEAP
@given(fld=lipschitz_linear_systems(n=(1, 2, 3), L=1.7, k_delays=(0, 1)))
def test_linear_fields_are_exactly_L_lipschitz(fld: LinearField) -> None:
    assert fld.L == 1.7 and fld.L_lower == pytest.approx(1.7, rel=1e-9)
    if not fld.delayed:
        assert np.linalg.norm(fld.A0, 2) == pytest.approx(1.7, rel=1e-9)
    else:
        assert _block_constant(fld.blocks) == pytest.approx(1.7, rel=1e-7)
        assert all(0.1 <= dl <= 2.0 for dl, _ in fld.delayed)


@pytest.mark.parametrize("complex_spectrum", [True, False])
def test_linear_fields_have_the_requested_spectrum(complex_spectrum: bool) -> None:
    @CHEAP
    @given(fld=lipschitz_linear_systems(n=(2, 3), complex_spectrum=complex_spectrum, k_delays=(0, 1, 2)))
    def prop(fld: LinearField) -> None:
        has_complex = bool(np.any(np.abs(np.linalg.eigvals(fld.A0).imag) > 1e-6))
        assert fld.complex_spectrum is has_complex is complex_spectrum

    prop()


@CHEAP
@given(system=structured_systems(n=(1, 2), r=(0, 1, 2), k_delays=(0, 1), q=(0, 1)))
def test_structured_systems_evaluate_batched(system) -> None:
    x = np.ones((5, system.n))
    xd = np.ones((5, system.k, system.n))
    u = np.ones((5, system.p))
    assert system.f(x, xd, u).shape == (5, system.n) and system.structure is not None
    np.testing.assert_array_equal(system.f(0 * x, 0 * xd, 0 * u), 0.0)  # f(0, 0) = 0


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(design=designs(kind="state"))
def test_state_designs_use_a_valid_lipschitz_constant(design: StateFeedbackDesign) -> None:
    s = design.system.structure
    exact = lipschitz_exact_structured(s.A, s.C, s.E, s.B, s.slope_min, s.slope_max, variant="full")
    assert exact.lower <= design.L_f * (1 + 1e-9)  # L_f bounds the witnessed constant
    assert design.gain == pytest.approx(design.L_f + design.eps) and 0 < design.eps <= 1


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(design=designs(kind="output"))
def test_output_designs_use_valid_constants(design: OutputFeedbackDesign) -> None:
    s = design.system.structure
    L = design.observer.L
    A = np.concatenate([(s.A[0] - L @ s.H)[None], s.A[1:]])
    exact = lipschitz_exact_structured(A, s.C, s.E, L, s.slope_min, s.slope_max, variant="observer")
    assert exact.lower <= design.L_F * (1 + 1e-9)
    assert design.L_h == pytest.approx(np.linalg.norm(s.H, 2))
    assert design.gain == pytest.approx(design.L_F * (1 + design.L_h) + design.eps)


def test_designs_accept_a_custom_system_strategy() -> None:
    design = find(designs(systems=structured_systems(n=2, r=0, k_delays=1), m=3), lambda d: True, settings=FIND)
    assert design.m == 3 and design.system.n == 2 and design.system.k == 1
