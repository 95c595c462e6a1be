"""python-control interop, against python-control's own matrices, scipy's Riccati solvers and hand-built plants."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.linalg

from seqpred_verify import SIN, TANH, InputError, lure_system, simulate, state_feedback
from seqpred_verify.control.design import output_feedback
from seqpred_verify.control.examples import pendulum, strict_feedback_chain

ct = pytest.importorskip("control")
from seqpred_verify.control.interop import (  # noqa: E402
    from_statespace,
    lqe_observer,
    lqr_controller,
    place_controller,
    place_observer,
    to_statespace,
)

RNG = np.random.default_rng(7)
A = RNG.standard_normal((3, 3))
B = RNG.standard_normal((3, 2))
C = RNG.standard_normal((1, 3))
E = 0.3 * RNG.standard_normal((3, 2))
C0 = 0.3 * RNG.standard_normal((2, 3))
A1 = 0.1 * RNG.standard_normal((3, 3))


def test_from_statespace_is_the_hand_built_lure_system() -> None:
    plant = from_statespace(ct.ss(A, B, C, 0), delayed=[(0.5, A1)], E=E, C0=C0, phi=[TANH, SIN])
    hand = lure_system(A, B, delayed=[(0.5, A1)], E=E, C0=C0, phi=[TANH, SIN], H=C)
    s, r = plant.structure, hand.structure
    assert s is not None and r is not None
    for field in ("A", "B", "E", "C", "H"):
        np.testing.assert_array_equal(getattr(s, field), getattr(r, field))
    assert plant.delays == (0.5,) and plant.q == 1 and [p.name for p in s.phi] == ["tanh", "sin"]
    x, xd, u = RNG.standard_normal((4, 3)), RNG.standard_normal((4, 1, 3)), RNG.standard_normal((4, 2))
    v = x @ C0.T
    by_hand = x @ A.T + xd[:, 0] @ A1.T + u @ B.T + np.stack([np.tanh(v[:, 0]), np.sin(v[:, 1])], -1) @ E.T
    np.testing.assert_allclose(plant.f(x, xd, u), by_hand, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(plant.h(x), x @ C.T, rtol=1e-15)


def test_closed_loop_of_a_converted_pendulum_equals_the_paper_s() -> None:
    """Section VI's pendulum (pen) written as a StateSpace plus sin: the same closed loop, to the last bit."""
    ref = pendulum(1.0)
    s = ref.structure
    assert s is not None and s.H is not None
    plant = from_statespace(ct.ss(s.A[0], s.B, s.H, 0), delayed=[(1.0, s.A[1])], E=s.E, C0=s.C[0], phi=SIN)
    K = lqr_controller(plant, np.eye(2), 1.0)
    runs = [
        simulate(state_feedback(p, K, d=2.0, L_f=1.03, gain=1.3, m=4), [1.0, 0.0], [0.2, 0.1], T=6.0, engine="numpy")
        for p in (plant, ref)
    ]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].z, runs[1].z)


def test_to_statespace_linearises_the_pendulum() -> None:
    """(pen) at the origin with delta = 0: theta'' = (g/l) theta - (zeta/J) theta' + u/J (by hand)."""
    ss = to_statespace(pendulum(2.0))
    J = 0.1 * 10.0**2
    np.testing.assert_allclose(ss.A, [[0.0, 1.0], [9.8 / 10.0, -0.5 / J]], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(ss.B, [[0.0], [1.0 / J]])
    np.testing.assert_array_equal(ss.C, [[1.0, 0.0]])
    dropped = to_statespace(pendulum(2.0), delays="drop")
    np.testing.assert_allclose(dropped.A, [[0.0, 1.0], [0.98, 0.0]], rtol=1e-10, atol=1e-12)


def test_lqr_gain_against_python_control_and_the_riccati_equation() -> None:
    Q, R = np.diag([1.0, 2.0, 3.0]), np.diag([1.0, 0.5])
    ctrl = lqr_controller(ct.ss(A, B, np.eye(3), 0), Q, R)
    K_ct, _, poles = ct.lqr(A, B, Q, R)
    np.testing.assert_array_equal(ctrl.K, -K_ct)  # u = K x here, u = -K x in python-control
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(ctrl.K, -np.linalg.solve(R, B.T @ P), rtol=1e-8, atol=1e-10)
    closed = np.sort_complex(np.linalg.eigvals(A + B @ ctrl.K))
    np.testing.assert_allclose(closed, np.sort_complex(poles), rtol=1e-8)
    assert closed.real.max() < 0
    x = RNG.standard_normal((5, 3))
    np.testing.assert_allclose(ctrl(x), x @ ctrl.K.T)


def test_lqr_reproduces_the_chain_gain() -> None:
    """Remark 2's chain: the package's own gain (scipy CARE on the chain of integrators, Q = I, R = 1) is
    python-control's; the linearisation of the plant adds c sin(x(t - delta)) ~ c x at the origin."""
    system, K, _ = strict_feedback_chain(4, c=0.2)
    s = system.structure
    assert s is not None
    integrators = ct.ss(s.A[0], s.B, s.H, 0)
    np.testing.assert_allclose(lqr_controller(integrators, np.eye(4), 1.0).K, K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(to_statespace(system).A, np.eye(4, k=1) + 0.2 * np.eye(4), rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(to_statespace(system, delays="drop").A, np.eye(4, k=1))


def test_lqe_observer_against_python_control_and_the_dual_riccati_equation() -> None:
    plant = from_statespace(ct.ss(A, B, C, 0))
    QN, RN = np.eye(3), np.array([[0.2]])
    obs = lqe_observer(plant, QN, RN)
    L_ct, _, poles = ct.lqe(A, np.eye(3), C, QN, RN)
    np.testing.assert_array_equal(obs.L, L_ct)
    P = scipy.linalg.solve_continuous_are(A.T, C.T, QN, RN)
    np.testing.assert_allclose(obs.L, P @ C.T @ np.linalg.inv(RN), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - obs.L @ C)), np.sort_complex(poles), rtol=1e-8)
    x, xd, u, y = (
        RNG.standard_normal((2, 3)),
        np.zeros((2, 0, 3)),
        RNG.standard_normal((2, 2)),
        RNG.standard_normal((2, 1)),
    )
    np.testing.assert_allclose(obs.F(x, xd, u, y), x @ A.T + u @ B.T + (y - x @ C.T) @ obs.L.T, rtol=1e-13)


def test_placed_poles_are_where_asked() -> None:
    want = np.array([-3.0, -2.0, -1.0])
    ctrl = place_controller(ct.ss(A, B, C, 0), want)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A + B @ ctrl.K)), want, rtol=1e-8)
    plant = from_statespace(ct.ss(A, B, C, 0))
    obs = place_observer(plant, [-4.0, -5.0, -6.0])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - obs.L @ C)), [-6.0, -5.0, -4.0], rtol=1e-8)


def test_an_output_feedback_design_from_python_control_gains() -> None:
    """Chain of Remark 2: K by lqr, L by place; the design accepts them and the loop converges."""
    system, _, _ = strict_feedback_chain(2)
    K = lqr_controller(system, np.eye(2), 1.0)
    obs = place_observer(system, [-2.0, -3.0])
    design = output_feedback(system, K, obs, d=0.2, tau=0.2, L_F=6.0, L_h=1.0, eps=0.5, m=8)
    res = simulate(design, [0.5, 0.0], [0.0, 0.0], T=20.0, engine="numpy")
    assert res.success and res.state_norm[0, -1] < 1e-3 * res.state_norm[0, 0]


def test_bad_plants_are_input_errors() -> None:
    with pytest.raises(InputError, match="D.*must be zero"):
        from_statespace(ct.ss(A, B, C, np.ones((1, 2))))
    with pytest.raises(InputError, match="must be continuous-time"):
        from_statespace(ct.ss(A, B, C, 0, 0.1))
    with pytest.raises(InputError, match="must be a control.StateSpace or a lure_system"):
        lqr_controller(A, np.eye(3), np.eye(2))
    with pytest.raises(InputError, match=r"must be a control.StateSpace\. Fix"):
        from_statespace(pendulum(1.0))
    with pytest.raises(InputError, match="must be a structured plant"):
        to_statespace("pendulum")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="E"):
        from_statespace(ct.ss(A, B, C, 0), E=np.ones((2, 2)), C0=C0, phi=[TANH, SIN])
    with pytest.raises(InputError, match="poles"):
        place_controller(ct.ss(A, B, C, 0), [-1.0, -2.0])
    with pytest.raises(InputError, match="Q"):
        lqr_controller(ct.ss(A, B, C, 0), np.eye(2), np.eye(2))


def test_missing_python_control_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(ImportError, match=r"seqpred-verify\[control\]"):
        to_statespace(pendulum(1.0))
