"""Tests of fit_envelope on signals with known envelopes (exact exponentials, power laws, floors, NaN)."""

from __future__ import annotations

import numpy as np
import pytest

from seqpred_verify.analysis.envelope import fit_envelope
from seqpred_verify.errors import InputError

T = np.linspace(0.0, 30.0, 3001)


def test_exact_exponential_recovers_C_and_rate():
    fit = fit_envelope(T, 2.5 * np.exp(-1.7 * T))
    assert fit.kind == "exponential" and bool(fit.valid)
    assert abs(fit.C - 2.5) <= 1e-9 * 2.5
    assert abs(fit.rate - 1.7) <= 1e-9 * 1.7
    assert fit.tightness < 1e-12


def test_window_ends_before_default_relative_floor():
    fit = fit_envelope(T, 2.5 * np.exp(-1.7 * T))
    # the default floor is 1e-13 of the peak: 2.5 exp(-1.7 t) = 2.5e-13 at t = ln(1e13)/1.7
    t_floor = np.log(1e13) / 1.7
    assert fit.t_end < t_floor and fit.t_end > t_floor - 0.02
    assert "floor" in str(fit.message)


def test_roundoff_plateau_is_cut_by_floor_and_rate_kept():
    signal = np.maximum(np.exp(-2.0 * T), 3e-12)  # decays, then sits on a "noise" plateau
    fit = fit_envelope(T, signal, floor=1e-11)
    assert fit.t_end < np.log(1e11) / 2.0
    assert abs(fit.rate - 2.0) <= 1e-9 * 2.0
    unfloored = fit_envelope(T, signal, floor=0.0)  # with the plateau in the window the rate is wrong
    assert unfloored.rate < 1.5


def test_per_sample_floor_array():
    signal = np.exp(-1.0 * T)
    floor = 1e-3 * np.exp(-0.2 * T)  # an error estimate that decays more slowly than the signal
    fit = fit_envelope(T, signal, floor=floor)
    t_cross = np.log(1e3) / 0.8
    assert fit.t_end < t_cross and fit.t_end > t_cross - 0.02


def test_power_law_is_reported_as_power_with_exponent():
    t = np.linspace(1.0, 100.0, 2000)
    fit = fit_envelope(t, 3.0 * t**-1.5)
    assert fit.kind == "power"
    assert abs(fit.power_exponent - 1.5) <= 1e-9
    assert abs(fit.power_C - 3.0) <= 1e-9 * 3.0
    assert "power" in str(fit.message)


def test_nan_input_is_insufficient_and_batch_is_vectorised():
    good = 2.0 * np.exp(-0.5 * T)
    bad = good.copy()
    bad[500:] = np.nan  # a blown-up trajectory
    fit = fit_envelope(T, np.stack([[good, bad], [bad, good]]))
    assert fit.kind.shape == (2, 2)
    assert list(fit.kind.ravel()) == ["exponential", "insufficient", "insufficient", "exponential"]
    assert np.isnan(fit.rate[0, 1]) and not fit.valid[0, 1]
    assert "non-finite" in fit.message[0, 1]
    assert abs(fit.rate[1, 1] - 0.5) <= 1e-9


def test_envelope_lies_above_oscillating_data_and_is_tight_at_peaks():
    signal = np.exp(-0.3 * T) * (1.2 + np.cos(4.0 * T))
    fit = fit_envelope(T, signal)
    window = (T >= fit.t_start) & (T <= fit.t_end)
    envelope = fit.C * np.exp(-fit.rate * T[window])
    assert np.all(envelope >= signal[window] * (1 - 1e-12))
    assert abs(fit.rate - 0.3) < 1e-3  # the peaks 2.2 exp(-0.3 t) at t = k pi / 2 lie on one line
    assert abs(fit.C - 2.2) < 1e-2


def test_flat_and_zero_signals():
    assert fit_envelope(T, np.ones_like(T)).kind == "flat"
    zero = fit_envelope(T, np.zeros_like(T))
    assert zero.kind == "insufficient" and np.isnan(zero.rate)


def test_t_min_skips_a_transient():
    signal = np.where(T < 5.0, 1e-3, np.exp(-(T - 5.0)))
    fit = fit_envelope(T, signal, t_min=5.0)
    assert fit.t_start == 5.0 and abs(fit.rate - 1.0) <= 1e-9


@pytest.mark.parametrize(
    "t, norm",
    [
        (np.array([0.0, 1.0, 1.0, 2.0]), np.ones(4)),
        (np.linspace(0, 1, 5), -np.ones(5)),
        (np.linspace(0, 1, 5), np.ones(4)),
    ],
)
def test_bad_input_raises(t, norm):
    with pytest.raises(InputError):
        fit_envelope(t, norm)
