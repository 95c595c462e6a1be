"""The proof obligations of ``proofs/``: verdicts against independent references, and a deterministic report."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.special

from proofs import run, theorem1, theorem2, theorem4
from proofs._obligation import Obligation, refuted, run_obligation, verified
from proofs.example_v import rho_infimum
from proofs.section6 import certified_constants

#: The whole-loop certificates of the three Section VI designs (about 30 s together, most of this file's time):
#: run by the slow test below; tests/test_cascade.py certifies S1 and O1 in the default suite.
SLOW_IDS = ("cascade.S1", "cascade.S2", "cascade.O1")


@pytest.fixture(scope="module")
def results() -> dict[str, object]:
    return {r.id: r for r in run.run_all([ob.id for ob in run.ALL if ob.id not in SLOW_IDS])}


def test_every_obligation_ran(results):
    assert set(results) | set(SLOW_IDS) == {ob.id for ob in run.ALL}
    assert not [r.id for r in results.values() if r.verdict == "error"]
    labels = [
        "dv1",
        "e1cs",
        "dv1'",
        "dvi",
        "eics",
        "dvi'",
        "DV1",
        "f1j",
        "ine1",
        "E1",
        "DV12",
        "ine3",
        "DVi1",
        "ine2",
        "DVi2",
        "m",
        "m'",
        "m''",
        "mo",
        "mo'",
        "mo''",
    ]
    assert set(labels) <= set(results)


def test_refuted_results_carry_counterexamples_and_no_verified_one_does(results):
    for r in results.values():
        if r.verdict == "refuted":
            assert r.counterexample and r.corrected
        if r.verdict == "verified":
            assert r.counterexample is None


def test_e1cs_counterexample_exceeds_the_printed_bound(results):
    r = results["e1cs"]
    assert r.verdict == "refuted"
    ce = r.counterexample
    exact = 3.0 * (1.0 - math.exp(-0.1))  # e' = -e - 2 e(t - 0.1), history 1: int_0^0.1 |e'| = 3 (1 - e^-0.1)
    assert ce["integral"] == pytest.approx(exact, rel=1e-12)
    assert ce["simulated_integral"] == pytest.approx(exact, rel=1e-6)
    assert ce["integral"] > ce["printed_bound"] == pytest.approx(0.2)
    assert ce["integral"] <= ce["corrected_bound"] == pytest.approx(0.3)
    for label in ("eics", "ine1", "ine2"):
        assert results[label].verdict == "refuted"
        assert results[label].counterexample["simulated_integral"] == pytest.approx(exact, rel=1e-6)


def test_dv1_prime_violated_at_t_equal_spacing(results):
    r = results["dv1'"]
    assert r.verdict == "refuted" and not r.certified
    ce = r.counterexample
    # eta -> 0 limit: e(0) = 3 e^{-0.2} - 2, V'(0.2) = 2 (1 - 2 e(0)), printed rhs = -4 + 3.6
    dv_limit = 2 * (1 - 2 * (3 * math.exp(-0.2) - 2))
    assert ce["dV"] == pytest.approx(dv_limit, abs=1e-2)
    assert ce["excess"] > 0.5 and ce["corrected_excess"] <= 0
    for label in ("dvi'", "DV12", "DVi2", "E1"):
        assert results[label].verdict == "refuted"


def test_theorem2_counterexample_matches_lambert_w(results):
    r = results["m'"]
    assert r.verdict == "refuted"
    ce = r.counterexample
    # e' = J e - 1.1 e(t - 0.8): in the eigenbasis of J, s = +-i - 1.1 e^{-0.8 s}; roots a + W_k(b tau e^{-a tau})/tau
    roots = [
        a + scipy.special.lambertw(-1.1 * 0.8 * np.exp(-a * 0.8), k) / 0.8 for a in (1j, -1j) for k in range(-4, 5)
    ]
    assert ce["error_abscissa"] == pytest.approx(max(z.real for z in roots), rel=1e-8)
    assert ce["error_abscissa"] > 0 and ce["stated_bound"] < 2
    assert ce["simulated_growth_rate"] == pytest.approx(ce["error_abscissa"], rel=0.05)
    assert ce["final_state_norm"] > 100 and ce["final_state_norm_at_corrected_m"] < 1e-3
    assert ce["scalar_instance"]["refutes"]
    assert theorem1.first_crossing(1j, 1.1) == pytest.approx(math.pi / (2 * 2.1), rel=1e-12)
    for label in ("m''", "th5", "th2.chain"):
        assert results[label].verdict == "refuted"


def test_theorem4_counterexample_matches_lambert_w(results):
    r = results["mo'"]
    assert r.verdict == "refuted"
    ce = r.counterexample
    K = ce["gain"]
    assert K == pytest.approx(0.055 * 11 + 0.01, rel=1e-9)
    root = 0.5 + scipy.special.lambertw(-K * 2.0 * np.exp(-0.5 * 2.0), 0) / 2.0
    assert ce["error_abscissa"] == pytest.approx(root.real, rel=1e-8)
    assert ce["m"] > ce["stated_bound"] and ce["observer_rate"] < 0
    assert ce["simulated_growth_rate"] == pytest.approx(ce["error_abscissa"], rel=0.05)
    for label in ("mo''", "th6", "th4.chain"):
        assert results[label].verdict == "refuted"


def test_corrected_bounds_verified_symbolically(results):
    for label in ("m.corrected", "mo.corrected", "ine3", "zm", "zm2", "lemma3.decay"):
        assert results[label].verdict == "verified" and results[label].certified
    assert results["m.corrected"].evidence["theorems_rel_error"] <= 1e-12
    for label in ("m", "mo"):
        assert results[label].verdict == "not mechanically checkable"


def test_section6_constants(results):
    lf, lF = results["s6.Lf"], results["s6.LF"]
    assert lf.verdict == lF.verdict == "refuted"
    assert lf.counterexample["lower"] == pytest.approx(0.98 + 0.05, rel=1e-6)
    assert lF.counterexample["upper"] == pytest.approx(2.748891662, rel=1e-8)
    assert results["pob"].verdict == "refuted"
    assert max(np.linalg.eigvals([[1.0, 1.0], [1.5, 0.0]]).real) == pytest.approx((1 + math.sqrt(7)) / 2)
    assert results["s6.arith"].verdict == "verified"
    for label in ("s6.S1", "s6.S2", "s6.O1"):
        assert results[label].verdict == "not mechanically checkable"


def test_section5_constant_c_against_a_fine_grid():
    lo, hi, where = rho_infimum()
    x = np.linspace(0.5, 2.0, 2_000_001)
    grid_min = float(np.min(1 - np.sin(x**5) / (x**3 * (1 + x**4))))
    assert lo <= grid_min <= hi + 1e-12 and hi - lo < 1e-5
    assert grid_min == pytest.approx(0.538046, abs=1e-6) and where == pytest.approx(0.8828, abs=1e-3)


def test_lemma_errata(results):
    for label in ("lemma3.alpha3", "lemma4.step3", "lemma4.domains"):
        assert results[label].verdict == "refuted"
    assert results["lemma1.rate"].verdict == results["lemma1.bound"].verdict == "verified"


def test_a_verified_finding_with_a_counterexample_is_an_error():
    bad = Obligation(
        "bad",
        "test",
        "claim",
        "method",
        lambda: verified("x", certified=True).__class__("verified", "x", {}, {"n": 1}, None, True),
    )
    assert run_obligation(bad).verdict == "error"
    empty = Obligation("empty", "test", "claim", "method", lambda: refuted("x", {}, None))
    assert run_obligation(empty).verdict == "error"


def test_report_is_deterministic(results, tmp_path):
    ids = ["e1cs", "dv1'", "m'", "mo'", "s6.Lf", "exv.c"]
    first = run.render([r for r in results.values() if r.id in ids])
    for cached in (theorem2.state_instances, theorem4.output_counterexample, rho_infimum, certified_constants):
        cached.cache_clear()
    second = run.render(run.run_all(ids))
    assert first == second
    out = tmp_path / "report.md"
    assert run.main(["--only", "e1cs", "ine1", "--report", str(out)]) == 0
    assert out.read_text().count("\n## ") == 2 and "refuted" in out.read_text()
    assert run.main(["--only", "no-such-id"]) == 2
    assert run.main(["--list"]) == 0


@pytest.mark.slow
def test_the_section_vi_designs_are_certified_by_the_cascade():
    """proofs/cascade.py's instances: S1 (m = 4), S2 (m = 8) and O1 (m = 20) certified, as proofs/REPORT.md says."""
    found = {r.id: r for r in run.run_all(list(SLOW_IDS))}
    assert {k: r.verdict for k, r in found.items()} == dict.fromkeys(SLOW_IDS, "verified")
