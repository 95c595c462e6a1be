"""No false "holds" (issue 18): every verdict rests only on what was certified.

Regression tests for the three false verdicts of the issue (each failed on the main branch before this change:
case 1 certified a loop that blows up, case 2 clipped a witness of 5 to an "exact" 1, case 4 said "holds" for an
unstable origin), and for the hypotheses each certificate-based verdict now lists. References are analytic: the
slope 100 of the steep branch, the Lipschitz constant 5 of ``5 x + u``, the discrepancy ``6 |x|`` between ``5 x``
and ``-x``, the equilibria ``+-2e-6`` of case 4.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from seqpred_verify.cli.main import main
from seqpred_verify.control.design import Controller, Observer, linear_controller, luenberger, state_feedback
from seqpred_verify.errors import InputError
from seqpred_verify.integrate import solve_dde
from seqpred_verify.model.history import ConstantHistory
from seqpred_verify.model.system import Nonlinearity, RetardedSystem, lure_system
from seqpred_verify.report import exit_code
from seqpred_verify.verify.checks import check_assumptions

STRUCTURED = (
    "lipschitz.f",
    "lipschitz.f_state",
    "assumption3",
    "assumption1",
    "assumption4",
    "gain",
    "bound.stated",
    "bound.corrected",
)


def by_id(checks):
    return {c.id: c for c in checks}


def hypotheses(check):
    return {h["id"]: h for h in check.evidence["hypotheses"]}


def steep(threshold: float):
    """Slope 1 on |v| <= threshold, slope 100 beyond (issue 18, case 1 with threshold 25)."""

    def phi(v):
        return np.where(np.abs(v) <= threshold, v, np.sign(v) * (threshold + 100.0 * (np.abs(v) - threshold)))

    return phi


def case1_design(phi: Nonlinearity):
    system = lure_system([[-1.0]], [[1.0]], delayed=[(0.5, [[0.0]])], E=[[0.5]], C0=[[1.0]], phi=phi)
    return state_feedback(system, linear_controller([[0.0]]), d=1.0, L_f=1.01, eps=1.0, m=10)


FACTORY = textwrap.dedent("""
    import numpy as np
    from seqpred_verify import Nonlinearity, linear_controller, lure_system, state_feedback

    def case1():
        phi = Nonlinearity(
            "steep", lambda v: np.where(np.abs(v) <= 25, v, np.sign(v) * (25 + 100 * (np.abs(v) - 25))), 0.0, 1.0
        )
        system = lure_system([[-1.0]], [[1.0]], delayed=[(0.5, [[0.0]])], E=[[0.5]], C0=[[1.0]], phi=phi)
        return state_feedback(system, linear_controller([[0.0]]), d=1.0, L_f=1.01, eps=1.0, m=10)
""")


def test_case1_steep_phi_is_refuted_at_construction(tmp_path, monkeypatch, capsys):
    """Issue 18 case 1: slopes [0, 1] declared, slope 100 for |v| > 25; main printed 13 holds and exit 0."""
    with pytest.raises(InputError, match=r"slope bounds=\(0\.0, 1\.0\): are violated by steep: .* = 100 is above 1"):
        Nonlinearity("steep", steep(25.0), 0.0, 1.0)
    (tmp_path / "h4_case1.py").write_text(FACTORY)
    monkeypatch.syspath_prepend(str(tmp_path))
    code = main(["check", "h4_case1:case1", "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and "violated by steep" in err


def test_case1_steep_beyond_every_sample_is_not_certified():
    """The same loop with the steep branch beyond |v| = 1e10, past the construction grid: the certification on the
    whole line refutes the declared slopes with a witness (slope 100), so no structured verdict holds."""
    phi = Nonlinearity("steep", steep(1e10), 0.0, 1.0)
    cert = phi.certificate
    assert cert.status == "violated" and cert.witness["quotient"] == pytest.approx(100.0, rel=1e-9)
    assert min(abs(cert.witness["a"]), abs(cert.witness["b"])) >= 1e10
    checks = by_id(check_assumptions(case1_design(phi), n_samples=128))
    for cid in STRUCTURED:
        assert checks[cid].verdict != "holds", cid
    a1 = checks["assumption1"]
    assert a1.verdict == "inconclusive" and not a1.certified
    assert hypotheses(a1)["phi[0].slopes"]["status"] == "violated" and "phi[0].slopes violated" in a1.message
    assert a1.evidence["simulation"] == "supported"  # from small histories the loop does decay: support only
    assert exit_code(tuple(checks.values())) == 3


def lure_with_f(f):
    s = lure_system([[-1.0]], [[1.0]]).structure
    return RetardedSystem(f=f, n=1, p=1, name="user", structure=s)


def test_case2_witness_above_the_certified_bound_is_a_contradiction():
    """Issue 18 case 2: f = 5 x + u with the structure of x' = -x + u. main reported (Lff) "lower 1.0, exact" over
    its own witness 5 and certified GES of x' = 5 x."""
    design = state_feedback(lure_with_f(lambda x, xd, u: 5.0 * x + u), linear_controller([[0.0]]), d=1.0, L_f=1.01)
    checks = by_id(check_assumptions(design, n_samples=128))
    lff = checks["lipschitz.f_state"]
    assert lff.verdict == "violated" and lff.certified
    c = lff.evidence["contradiction"]
    assert c["witnessed"] == pytest.approx(5.0, rel=1e-9)  # the constant of 5 x is 5
    assert c["certified_upper"] == pytest.approx(1.0, rel=1e-12)  # the structure's: |-1|
    pair = c["witness"]
    f1, f2 = (
        design.system.f(*(np.asarray(pair[k][a], dtype=float)[None] for a in ("x", "xd", "u")))
        for k in ("first", "second")
    )
    dx = np.asarray(pair["first"]["x"], dtype=float) - np.asarray(pair["second"]["x"], dtype=float)
    assert float(np.abs(f1 - f2).max() / np.abs(dx).max()) == pytest.approx(5.0, rel=1e-9)  # the pair is real
    assert "5" in lff.message and "contradiction" in lff.message
    assert lff.evidence["lower"] == pytest.approx(5.0, rel=1e-9)  # not clipped
    mismatch = hypotheses(lff)["structure.f"]
    assert mismatch["status"] == "violated"
    x = mismatch["evidence"]["point"]["x"][0]
    assert mismatch["evidence"]["discrepancy"] == pytest.approx(6.0 * abs(x), rel=1e-9)  # |5 x - (-x)|
    a1 = checks["assumption1"]
    assert a1.verdict == "violated" and not a1.certified and a1.evidence["simulation"] == "contradicted"
    assert checks["lipschitz.f"].verdict == "violated" and checks["gain"].verdict == "violated"  # gain 2.01 < 5
    assert checks["assumption3"].verdict == "inconclusive" and checks["assumption4"].verdict == "inconclusive"


def test_f_equal_to_its_structure_only_on_samples_is_not_certified():
    s = lure_system([[-1.0]], [[1.0]]).structure
    design = state_feedback(lure_with_f(lambda x, xd, u: s.f(x, xd, u)), linear_controller([[-1.0]]), d=1.0, L_f=1.0)
    checks = by_id(check_assumptions(design, n_samples=128))
    for cid in STRUCTURED:
        assert checks[cid].verdict == "inconclusive", cid
    h = hypotheses(checks["assumption1"])["structure.f"]
    assert h["status"] == "sampled" and h["evidence"]["largest_relative"] == 0.0
    assert "structure.f (sampled)" in checks["assumption1"].message and "lure_system" in checks["assumption1"].message


def test_case4_decay_that_stalls_is_not_holds():
    """Issue 18 case 4: x' = -x + 2 clip(x, +-1e-6) + u, u = 0: equilibria at +-2e-6 (x = 2e-6 solves
    -x + 2e-6 = 0), the origin unstable; main said "holds ... decayed by 0.000159"."""

    def f(x, xd, u):
        return -x + 2.0 * np.clip(x, -1e-6, 1e-6) + u

    system = RetardedSystem(f=f, n=1, p=1, name="case 4")
    a1 = by_id(check_assumptions(system, controller=Controller(lambda x: 0.0 * x), n_samples=64))["assumption1"]
    assert a1.verdict == "inconclusive" and not a1.certified
    assert a1.evidence["simulation"] == "not supported" and "stalls" in a1.message
    res = solve_dde(lambda t, y, lag, st: f(y, None, 0.0), ConstantHistory(np.array([[0.5], [-3.0]])), 30.0, [])
    assert res.y[:, -1, 0] == pytest.approx([2e-6, -2e-6], rel=1e-3)  # the trajectories settle, as the check says


def test_declared_bounds_hold_and_say_so():
    """softsign v / (1 + |v|) in [0, 1]: not certified by intervals (tails), so not "holds"; declared proven by the
    user, the same verdicts hold with the declaration in the message and the evidence."""
    phi = Nonlinearity("softsign", lambda v: v / (1 + np.abs(v)), 0.0, 1.0)
    checks = by_id(check_assumptions(case1_design(phi), n_samples=128))
    assert all(checks[cid].verdict == "inconclusive" for cid in STRUCTURED)
    assert hypotheses(checks["assumption1"])["phi[0].slopes"]["status"] == "sampled"
    declared = Nonlinearity("softsign", lambda v: v / (1 + np.abs(v)), 0.0, 1.0, proven=True)
    checks = by_id(check_assumptions(case1_design(declared), n_samples=128))
    for cid in STRUCTURED:
        assert checks[cid].verdict == "holds", cid
        assert "phi[0].slopes (declared)" in checks[cid].message
        assert hypotheses(checks[cid])["phi[0].slopes"]["status"] == "declared"
    # x' = -x + 0.5 phi(x): the certificate's rate is at most the exact rate 0.5 of the vertex slope 1
    assert 0.45 < checks["assumption1"].evidence["rate"] <= 0.5 * (1 + 1e-9)


def test_structure_hypotheses_of_alpha_h_and_F():
    """Maps that contradict the declared gains: each hypothesis violated, with the discrepancy at the point."""
    from seqpred_verify.verify.hypotheses import structure_hypotheses

    system = lure_system([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], H=[[1.0, 0.0]])
    K = np.array([[-1.0, -2.0]])
    good = structure_hypotheses(system, linear_controller(K), luenberger(system, [1.0, 1.0]))
    assert {k: (h.status, h.method) for k, h in good.items()} == {
        "structure.f": ("certified", "identity"),
        "structure.h": ("certified", "identity"),
        "structure.alpha": ("certified", "identity"),
        "structure.F": ("certified", "identity"),
    }
    borrowed = Controller(linear_controller(2 * K).alpha, K=K)  # linear_controller's code with another gain
    wrong_F = Observer(lambda x, xd, u, y: system.f(x, xd, u), L=np.array([[1.0], [1.0]]))  # no injection
    bad = structure_hypotheses(system, borrowed, wrong_F)
    alpha = bad["structure.alpha"]
    assert alpha.status == "violated"
    x = np.asarray(alpha.evidence["point"]["x"])
    assert alpha.evidence["discrepancy"] == pytest.approx(abs(float((K @ x)[0])), rel=1e-9)  # |2 K x - K x|
    F = bad["structure.F"]
    assert F.status == "violated"
    pt = F.evidence["point"]
    assert F.evidence["discrepancy"] == pytest.approx(
        np.sqrt(2.0) * abs(pt["y"][0] - pt["x"][0]), rel=1e-9
    )  # |L (y - x_1)| with L = (1, 1)
    h_system = RetardedSystem(
        f=system.f, n=2, p=1, h=lambda x: 2.0 * x[..., :1], q=1, structure=system.structure, name="h = 2 x_1"
    )
    h = structure_hypotheses(h_system, None, None)["structure.h"]
    assert h.status == "violated" and h.evidence["discrepancy"] == pytest.approx(
        abs(h.evidence["point"]["x"][0]), rel=1e-9
    )
