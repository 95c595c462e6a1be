"""The stage-error DDEs of a design (certificates/stage_dde.py) against hand-built DDEs, exact rates and simulations."""

from __future__ import annotations

import numpy as np
import pytest

from seqpred_verify import get_example, simulate
from seqpred_verify.certificates import (
    closed_loop_dde,
    linearisation_rates,
    observer_error_dde,
    scalar_roots_lambertw,
    spectral_abscissa,
    stage_block,
    stage_dynamics,
)
from seqpred_verify.errors import InputError
from seqpred_verify.integrate import Lag, solve_dde
from seqpred_verify.model.history import ConstantHistory, PiecewiseLinearHistory

M, L, G, ZETA = 0.1, 10.0, 9.8, 0.5  # Section VI: (pen)


def test_pendulum_stage_block_is_the_hand_built_error_dde():
    """(e1)/(ei) for (pen): e' = [[0, 1], [g/l s, 0]] e + [[0, 0], [0, -zeta/(M l^2)]] e(t - delta) - k e(t - h)."""
    design = get_example("pendulum-s1").design  # d = 2, delta = 1, m = 4, k = 1.3
    block = stage_dynamics(design).block
    J = M * L**2
    assert block.delays == (1.0, 0.5)
    np.testing.assert_array_equal(block.A[0], [[0.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(block.A[1], [[0.0, 0.0], [0.0, -ZETA / J]], rtol=1e-15)
    np.testing.assert_array_equal(block.A[2], -1.3 * np.eye(2))
    np.testing.assert_allclose(block.E @ block.C[0], [[0.0, 0.0], [G / L, 0.0]], rtol=1e-15)
    np.testing.assert_array_equal(block.C[1:], 0.0)
    # the incremental sector of sin is its slope range [-1, 1] (not the sector [-0.217, 1] of sin(v)/v)
    assert (block.sector_min[0], block.sector_max[0]) == (-1.0, 1.0)
    assert block.slope0[0] == pytest.approx(1.0, abs=1e-9)
    # the frozen rates are those of the hand-built linear DDEs (spectral_abscissa directly)
    rates = linearisation_rates(block)
    for s, rate in zip(rates.vertex_slopes[:, 0], rates.vertex_rates, strict=True):
        A0 = np.array([[0.0, 1.0], [s * G / L, 0.0]])
        exact = spectral_abscissa(A0, [(1.0, [[0.0, 0.0], [0.0, -ZETA / J]]), (0.5, -1.3 * np.eye(2))])
        assert rate == pytest.approx(exact.decay_rate, rel=1e-9)


def test_spacing_equal_to_a_state_delay_shares_its_slot():
    """d = 2, m = 2: h = delta = 1, so the delayed matrix is A_1 - k I (one delay, the same spectrum)."""
    system = get_example("pendulum-s1").design.system
    block = stage_block(system, 1.3, 1.0)
    assert block.delays == (1.0,)
    np.testing.assert_allclose(block.A[1], system.structure.A[1] - 1.3 * np.eye(2))
    exact = spectral_abscissa(block.A[0] + block.E @ block.C[0], [(1.0, block.A[1])])
    assert linearisation_rates(block).linearised == pytest.approx(exact.decay_rate, rel=1e-9)


def test_scalar_stage_block_rate_is_the_lambert_w_rate():
    """linear-scalar (x' = x + 0.5 u, k = 2, h = 0.2): e' = e - 2 e(t - 0.2), rate from the Lambert W function."""
    design = get_example("linear-scalar").design
    block = stage_dynamics(design).block
    roots = scalar_roots_lambertw(1.0, -2.0, 0.2, branches=(-2, -1, 0, 1, 2))
    assert linearisation_rates(block).linearised == pytest.approx(-float(np.max(roots.real)), rel=1e-9)


def test_simulated_stage_error_solves_the_block_dde():
    """e_1(t) = z_1(t) - x(t + h) of a simulated linear-scalar loop equals the solution of e' = e - 2 e(t - h)
    from the same initial segment (an independent integration of the derived DDE; the segment is interpolated
    linearly between the save points, an O(dt^2) = 1e-6 error: a wrong term in the DDE would give O(1))."""
    design = get_example("linear-scalar").design
    h, dt = design.spacing, 0.005
    res = simulate(design, ConstantHistory([0.7]), ConstantHistory([-0.4]), T=3.0, h=dt, save_dt=dt)
    n_h = int(round(h / dt))
    e1 = res.z[0, :, 0, 0][: res.t.size - n_h] - res.x[0, n_h:, 0]  # t in [0, T - h]
    past = -dt * np.arange(n_h, 0, -1)  # the segment on [-h, 0): z_1 = -0.4, x(t + h) from the history or the run
    x_ahead = np.where(past + h < 0, 0.7, np.interp(past + h, res.t, res.x[0, :, 0]))
    knots = np.concatenate([past, [0.0]])
    values = np.concatenate([-0.4 - x_ahead, [e1[0]]])[:, None]
    block = stage_dynamics(design).block
    A0, A1 = float(block.A[0, 0, 0]), float(block.A[1, 0, 0])

    def rhs(t, y, lagged, started):
        return A0 * y + A1 * lagged[0][:, 0]

    ref = solve_dde(rhs, PiecewiseLinearHistory(knots, values), 2.5, [Lag((h,))], h=dt)
    np.testing.assert_allclose(e1[: ref.t.size], ref.y[0, :, 0], atol=5e-6)


def test_output_feedback_dynamics():
    """O1: (de0) is observer_error_dde, (de1') is driven by L H e~_0(t + H), (dx) reads e~_i(t + tau - i H)."""
    design = get_example("pendulum-o1").design
    dyn = stage_dynamics(design)
    assert dyn.kind == "output" and dyn.blocks == tuple(range(21))
    ref = observer_error_dde(design.system, design.observer)
    np.testing.assert_array_equal(dyn.observer.A, ref.A)
    np.testing.assert_array_equal(dyn.first_coupling, [[1.0, 0.0], [1.5, 0.0]])  # L = [1, 1.5]^T, H = [1, 0]
    assert dyn.first_shift == pytest.approx(0.1) and dyn.observer_start == 1.0
    np.testing.assert_allclose(dyn.reads, 1.0 - 0.1 * np.arange(21), atol=1e-15)
    np.testing.assert_array_equal(dyn.plant.A, closed_loop_dde(design.system, design.controller).A)
    np.testing.assert_allclose(dyn.plant_input, design.system.structure.B @ design.controller.K)
    np.testing.assert_array_equal(dyn.block.A[-1], -3.1 * np.eye(2))  # gain K = 3.1 at spacing H = 0.1
    assert dyn.block.delays == (2.0, pytest.approx(0.1))


def test_state_feedback_reads_and_couplings():
    design = get_example("pendulum-s2").design  # d = 4, m = 8: h = 0.5
    dyn = stage_dynamics(design)
    np.testing.assert_allclose(dyn.reads, -0.5 * np.arange(1, 9))
    np.testing.assert_array_equal(dyn.first_coupling, 0.0)
    np.testing.assert_array_equal(dyn.coupling, 1.3 * np.eye(2))
    assert dyn.observer is None and dyn.blocks == tuple(range(1, 9))


def test_non_structured_systems_are_refused_with_the_fix():
    design = get_example("scalar-cubic").design
    with pytest.raises(InputError, match="system=.*structured"):
        stage_dynamics(design)
    with pytest.raises(InputError, match="spacing"):
        stage_block(get_example("pendulum-s1").design.system, 1.3, 0.0)
