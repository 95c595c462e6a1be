"""Destabilising slope signals (certificates/switching.py) against exact monodromies (matrix exponentials of switched
ODEs, spectral abscissae of frozen DDEs) and against the Krasovskii certificates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from seqpred_verify import get_example
from seqpred_verify.certificates import (
    LureDDE,
    SwitchingSignal,
    krasovskii_certificate,
    monodromy,
    simulate_switched,
    spectral_abscissa,
    stage_block,
    switching_counterexample,
)
from seqpred_verify.errors import InputError
from seqpred_verify.model.history import ConstantHistory


def ode_block(A0: np.ndarray, E: np.ndarray, C0: np.ndarray, lo: float, hi: float, delay: float = 1.0) -> LureDDE:
    """The switched ODE x' = (A0 + Theta E C0) x as a LureDDE with a zero delayed term (its segments need r > 0)."""
    n, r = A0.shape[0], E.shape[1]
    A = np.stack([A0, np.zeros((n, n))])
    C = np.stack([C0, np.zeros((r, n))])
    return LureDDE(A, E, C, (delay,), np.full(r, lo), np.full(r, hi), np.zeros(r), "ode", "switched ODE")


def exact_radius(dde: LureDDE, signal: SwitchingSignal) -> float:
    """Spectral radius of expm(A_2 (1 - duty) T) expm(A_1 duty T) (the ODE's period map)."""
    A1 = dde.A[0] + dde.E @ np.diag(signal.first) @ dde.C[0]
    A2 = dde.A[0] + dde.E @ np.diag(signal.second) @ dde.C[0]
    T = signal.period
    M = scipy.linalg.expm(A2 * (1 - signal.duty) * T) @ scipy.linalg.expm(A1 * signal.duty * T)
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def oscillator() -> LureDDE:
    """x'' + 0.04 x' + (1 + 0.5 Theta) x = 0: both frozen systems are damped, switching pumps it (parametric
    resonance near the period pi)."""
    return ode_block(np.array([[0.0, 1.0], [-1.0, -0.04]]), np.array([[0.0], [1.0]]), np.array([[-0.5, 0.0]]), -1, 1)


def test_switch_placement_is_exact_on_a_scalar_ode():
    """x' = Theta x, Theta = -1 on [0, 0.3 T), 0.5 after: the period map is exp(-0.3 T + 0.35 T) exactly."""
    dde = ode_block(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), -1.0, 0.5, delay=0.5)
    signal = SwitchingSignal(np.array([-1.0]), np.array([0.5]), 2.0, 0.3)
    radius, _ = monodromy(dde, signal, step=0.01)
    assert radius == pytest.approx(math.exp(-0.3 * 2.0 + 0.5 * 0.7 * 2.0), rel=1e-9)


def test_monodromy_of_a_switched_oscillator_is_the_matrix_exponential_product():
    dde = oscillator()
    signal = SwitchingSignal(np.array([-1.0]), np.array([1.0]), 3.2, 0.5)
    exact = exact_radius(dde, signal)
    assert exact > 1  # parametric resonance
    radius, M = monodromy(dde, signal, step=0.01)
    assert radius == pytest.approx(exact, rel=1e-7)
    assert M.shape == (2 * 101, 2 * 101)


def test_frozen_signal_gives_the_spectral_abscissa():
    """first == second: the period map of the frozen S1 block (m = 4, Theta = 1) has radius exp(abscissa T)."""
    block = stage_block(get_example("pendulum-s1").design.system, 1.3, 0.5)
    one = np.array([1.0])
    signal = SwitchingSignal(one, one, 1.5, 0.5)
    exact = spectral_abscissa(block.A[0] + block.E @ block.C[0], [(1.0, block.A[1]), (0.5, block.A[2])])
    radius, _ = monodromy(block, signal, step=0.0125)
    assert radius == pytest.approx(math.exp(exact.abscissa * 1.5), rel=2e-4)


def test_search_finds_the_parametric_resonance_with_its_exact_radius():
    dde = oscillator()
    result = switching_counterexample(dde)
    assert result.verdict == "violated"
    assert result.spectral_radius == pytest.approx(exact_radius(dde, result.signal), rel=1e-6)
    assert result.growth_per_period == pytest.approx(result.spectral_radius, rel=2e-2)
    assert result.growth_rate == pytest.approx(math.log(result.spectral_radius) / result.signal.period)
    assert result.frozen_rate < 0  # both vertices are damped: the growth is the switching's


def test_s1_with_three_predictors_has_a_destabilising_signal():
    """m = 3: every frozen vertex is stable (ceiling 0.0139), yet a bang-bang signal grows: no certificate valid
    for every slope can exist; the growth is confirmed by two steps of the monodromy and a simulation."""
    block = stage_block(get_example("pendulum-s1").design.system, 1.3, 2.0 / 3)
    result = switching_counterexample(block)
    assert result.verdict == "violated" and result.frozen_rate < 0
    assert result.spectral_radius > 1 and result.spectral_radius_coarse > 1
    assert result.spectral_radius == pytest.approx(result.spectral_radius_coarse, rel=1e-3)
    assert result.growth_per_period == pytest.approx(result.spectral_radius, rel=2e-2)
    res = simulate_switched(block, result.signal, ConstantHistory([1.0, 0.0]), periods=40, step=result.step)
    norms = np.linalg.norm(res.y[0], axis=-1)
    per = int(round(result.signal.period / result.step))
    assert norms[-1] / norms[-1 - 20 * per] == pytest.approx(result.spectral_radius**20, rel=0.05)


def test_no_signal_is_found_where_a_certificate_holds():
    """m = 5: the Krasovskii certificate holds for every slope signal, so the search must come back empty."""
    block = stage_block(get_example("pendulum-s1").design.system, 1.3, 0.4)
    assert krasovskii_certificate(block, delay_dependent=True).verdict == "holds"
    result = switching_counterexample(block)
    assert result.verdict == "inconclusive" and result.spectral_radius < 1
    assert "no growing switched solution" in result.message


def test_bad_arguments():
    dde = oscillator()
    with pytest.raises(InputError, match="duties"):
        switching_counterexample(dde, duties=(0.0, 0.5))
    with pytest.raises(InputError, match="dde"):
        switching_counterexample("not a dde")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="signal"):
        simulate_switched(dde, "square", ConstantHistory([1.0, 0.0]), periods=1, step=0.01)  # type: ignore[arg-type]
