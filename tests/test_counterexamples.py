"""Tests of the counterexample search against the bounds (m), (m'), (mo), (mo').

References independent of the package: Lambert W (scipy) for the scalar and the rotation cases (the
DDE e' = A e - k e(t - h) with A = J decouples along the eigenvectors of J into s = +-i - k e^{-s h}),
and the classical stability limit k h < pi / 2 of e' = -k e(t - h) (Hayes).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.special

from seqpred_verify.errors import InputError
from seqpred_verify.verify.counterexamples import (
    UNSTABLE_TOL,
    known_candidate,
    main,
    output_trial,
    search,
    state_trial,
)
from seqpred_verify.verify.strategies import scaled_linear_field

BUDGET = {"trials": 120, "refine": 25}


def lambertw_abscissa(a: complex, b: float, tau: float, branches: range = range(-6, 7)) -> float:
    """max Re s over the roots s = a + W_k(b tau e^{-a tau}) / tau of s = a + b e^{-s tau}."""
    roots = [a + scipy.special.lambertw(b * tau * np.exp(-a * tau), k) / tau for k in branches]
    return max(r.real for r in roots)


def test_known_candidate_is_a_counterexample_to_theorem_2() -> None:
    """A0 = J, L_f = 1, eps = 0.1, d = 1.6, m = 2 > (1.1)^2 1.6 = 1.936, yet the stage errors grow."""
    trial = known_candidate()
    assert trial.theorem == "2" and trial.bound.label == "(m')" and trial.bound.met
    assert trial.bound.value == pytest.approx(1.936)
    assert trial.lipschitz == pytest.approx(1.0, abs=1e-12) and trial.gain == pytest.approx(1.1)
    reference = lambertw_abscissa(1j, -1.1, 0.8)
    assert reference == pytest.approx(0.0654094, abs=1e-6)
    assert trial.abscissa == pytest.approx(reference, abs=1e-9)
    assert trial.counterexample and trial.to_check().verdict == "violated" and trial.to_check().certified
    np.testing.assert_allclose(np.sort(np.abs(trial.rightmost.imag)), [2.0419, 2.0419], atol=1e-4)


def test_scalar_small_gain_counterexample_matches_lambert_w() -> None:
    """x' = 0.25 x (L_f = 0.25), eps = 0.25: k = 0.5, d = 3.9, m = 1 > k^2 d = 0.975, but k h = 1.95 > pi/2."""
    fld = scaled_linear_field(np.array([[0.25]]), [], 0.25)
    trial = state_trial(fld, eps=0.25, d=3.9, m=1)
    assert trial.bound.met and trial.bound.value == pytest.approx(0.975)
    assert trial.abscissa == pytest.approx(lambertw_abscissa(0.25, -0.5, 3.9), abs=1e-9)
    assert trial.counterexample
    # the pure delay e' = -k e(t - h) is unstable exactly when k h > pi / 2: the bound allows k h up to 1 / k
    assert 0.5 * 3.9 > math.pi / 2


def test_theorem_1_instance_is_stable_and_matches_lambert_w() -> None:
    """The rotation with eps = 1 (Theorem 1): k = 2, m = 7 > 4 d for d = 1.7: stable."""
    trial = state_trial(scaled_linear_field(np.array([[0.0, 1.0], [-1.0, 0.0]]), [], 1.0), eps=1.0, d=1.7, m=7)
    assert trial.theorem == "1" and trial.bound.met
    assert trial.abscissa == pytest.approx(lambertw_abscissa(1j, -2.0, 1.7 / 7), abs=1e-9)
    assert trial.abscissa < -UNSTABLE_TOL and trial.to_check().verdict == "holds"


def test_output_trial_constants_and_observer() -> None:
    """Theorem 4 trial: L_F of F = (A0 - L H) x + L y is max(|A0 - L H|, |L|); L_h = |H|."""
    fld = scaled_linear_field(np.array([[0.01]]), [], 0.01)
    trial = output_trial(fld, [[1.0]], [[0.05]], eps=0.1, d=10.0, tau=2.0, m=2)
    assert trial.theorem == "4"
    assert trial.lipschitz == pytest.approx(0.05) and trial.L_h == pytest.approx(1.0)
    assert trial.gain == pytest.approx(0.05 + 0.05 + 0.1)
    assert trial.observer_abscissa == pytest.approx(-0.04)
    assert trial.bound.met and trial.bound.value == pytest.approx(0.2**2 * 12.0)
    assert trial.spacing == pytest.approx(6.0)
    assert trial.abscissa == pytest.approx(lambertw_abscissa(0.01, -0.2, 6.0), abs=1e-9)


def test_search_finds_theorem_2_counterexamples_and_is_reproducible() -> None:
    first = search("2", seed=3, **BUDGET)
    again = search("2", seed=3, **BUDGET)
    assert len(first.counterexamples) >= 1
    assert first.to_check().verdict == "violated"
    assert [t.abscissa for t in first.counterexamples] == [t.abscissa for t in again.counterexamples]
    for a, b in zip(first.counterexamples, again.counterexamples, strict=True):
        np.testing.assert_array_equal(a.field.A0, b.field.A0)
        assert (a.eps, a.d, a.m) == (b.eps, b.d, b.m)
    for t in first.counterexamples[:5]:  # each really meets (m') and is unstable (re-decided from its data)
        assert t.bound.met and t.m > (t.lipschitz + t.eps) ** 2 * t.d
        assert t.eps < 1 and t.controller_abscissa < 0
        redo = state_trial(t.field, eps=t.eps, d=t.d, m=t.m)
        assert redo.abscissa == pytest.approx(t.abscissa, abs=1e-9) and redo.counterexample


def test_search_finds_no_theorem_1_counterexample() -> None:
    result = search("1", seed=3, **BUDGET)
    assert result.counterexamples == ()
    assert result.best.abscissa < 0 and result.best.converged
    assert result.to_check().verdict == "inconclusive"  # a search supports, it does not prove


def test_search_theorem_4_counterexample_meets_its_hypotheses() -> None:
    result = search("4", seed=3, **BUDGET)
    assert result.counterexamples
    t = result.counterexamples[0]
    K = t.lipschitz + t.lipschitz * t.L_h + t.eps
    assert t.m > K**2 * (t.d + t.tau) and t.observer_abscissa < 0 and t.abscissa > UNSTABLE_TOL


def test_corrected_bound_of_theorem_2_survives_the_search() -> None:
    result = search("2", seed=3, bound="corrected", **BUDGET)
    assert result.counterexamples == () and result.best.abscissa < 0


def test_search_rejects_bad_arguments() -> None:
    with pytest.raises(InputError, match="theorem"):
        search("5")
    with pytest.raises(InputError, match="bound"):
        search("2", bound="printed")
    with pytest.raises(InputError, match="trials"):
        search("2", trials=0)


def test_cli_prints_candidate_and_counterexamples(capsys: pytest.CaptureFixture[str]) -> None:
    results = main(["--theorem", "2", "--trials", "30", "--refine", "5", "--seed", "1", "--show", "1"])
    out = capsys.readouterr().out
    assert "COUNTEREXAMPLE" in out and "reproduce: python -c" in out
    assert len(results) == 1 and results[0].counterexamples
    trial = results[0].counterexamples[0]
    assert trial.command.startswith('python -c "') and trial.command.endswith('"')
    exec(trial.command[len('python -c "') : -1], {})  # the printed command recomputes the abscissa
    assert float(capsys.readouterr().out) == pytest.approx(trial.abscissa, abs=1e-12)
