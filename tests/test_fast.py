"""The compiled fast path against the numpy reference path (issues 2.7 and 3.7).

The numpy path (:func:`seqpred_verify.simulate`) is the reference: same method, so the two agree to
rounding. Where the closed loop amplifies rounding (S2), the agreement is measured against how much
the numpy path itself moves when the initial value is perturbed by one ulp.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

pytest.importorskip("numba")

from seqpred_verify import (  # noqa: E402
    SAT,
    TANH,
    ConstantHistory,
    Controller,
    FourierHistory,
    Nonlinearity,
    Observer,
    PiecewiseLinearHistory,
    get_example,
    linear_controller,
    lure_system,
    output_feedback,
    simulate,
    stack_histories,
    state_feedback,
)
from seqpred_verify.control import fast  # noqa: E402
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum  # noqa: E402
from seqpred_verify.control.simulate import simulate_fast  # noqa: E402
from seqpred_verify.errors import InputError  # noqa: E402

TOL = 1e-11


def _max_diff(a, b) -> dict[str, float]:
    out = {"x": np.abs(a.x - b.x).max(), "z": np.abs(a.z - b.z).max()}
    if a.y is not None:
        out["y"] = np.abs(a.y - b.y).max()
    return out


def _same_layout(a, b) -> None:
    assert a.kind == b.kind and a.m == b.m and a.d == b.d and a.tau == b.tau and a.spacing == b.spacing
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.prediction_t, b.prediction_t)
    assert a.x.shape == b.x.shape and a.z.shape == b.z.shape and a.u.shape == b.u.shape
    assert a.raw.h == b.raw.h and a.raw.nsteps == b.raw.nsteps and a.raw.nfev == b.raw.nfev
    assert a.raw.history_slots == b.raw.history_slots


@pytest.mark.parametrize("name", ["pendulum-s1", "pendulum-o1"])
def test_paper_examples_match_numpy_path(name):
    ex = get_example(name)
    ref = simulate(ex.design, ex.x_history, ex.z_history, T=ex.T)
    got = simulate_fast(ex.design, ex.x_history, ex.z_history, T=ex.T)
    _same_layout(ref, got)
    diffs = _max_diff(ref, got)
    assert max(diffs.values()) <= TOL, diffs
    # u = K z_m: agreement up to the gain's size; the prediction is z_m and x(t + d) shifted
    assert np.abs(ref.u - got.u).max() <= TOL * np.abs(ex.design.controller.K).sum()
    assert np.abs(ref.prediction_error - got.prediction_error).max() <= 2 * TOL
    assert got.success and not got.blown_up.any()


def test_s2_matches_numpy_path_to_its_rounding_sensitivity():
    ex = get_example("pendulum-s2")
    ref = simulate(ex.design, ex.x_history, ex.z_history, T=ex.T)
    ulp = simulate(ex.design, [1.0 + 2.0**-52, 0.0], ex.z_history, T=ex.T)  # x(0) moved by one ulp
    got = simulate_fast(ex.design, ex.x_history, ex.z_history, T=ex.T)
    _same_layout(ref, got)
    sensitivity = max(_max_diff(ref, ulp).values())
    diff = max(_max_diff(ref, got).values())
    assert sensitivity > 1e-11  # S2 amplifies rounding: one ulp in x(0) moves the solution by ~1e-10
    assert diff <= 2 * sensitivity and diff <= TOL * np.abs(ref.x).max(), (diff, sensitivity)


def test_random_batches_with_nonzero_predictor_histories():
    rng = np.random.default_rng(7)
    s1 = get_example("pendulum-s1").design
    B, m, n = 4, s1.m, 2
    xh = FourierHistory(
        mean=rng.normal(size=(B, n)),
        cos=0.3 * rng.normal(size=(B, 2, n)),
        sin=0.3 * rng.normal(size=(B, 2, n)),
        period=2.0,
    )
    times = np.linspace(-2.0, 0.0, 5)
    zh = stack_histories([PiecewiseLinearHistory(times, rng.normal(size=(5, m * n))) for _ in range(B)])
    ref = simulate(s1, xh, zh, T=12.0)
    got = simulate_fast(s1, xh, zh, T=12.0)
    _same_layout(ref, got)
    assert max(_max_diff(ref, got).values()) <= TOL
    assert np.abs(ref.z[:, 0] - got.z[:, 0]).max() <= TOL and np.abs(got.z[:, 0]).max() > 0.1  # nonzero z(0)

    o1 = get_example("pendulum-o1").design
    xo = ConstantHistory(rng.normal(size=(3, n)))
    zo = ConstantHistory(rng.normal(size=(3, (o1.m + 1) * n)))
    ref = simulate(o1, xo, zo, T=8.0, h=o1.spacing / 4)
    got = simulate_fast(o1, xo, zo, T=8.0, h=o1.spacing / 4)
    _same_layout(ref, got)
    assert got.raw.h == pytest.approx(0.025)
    assert max(_max_diff(ref, got).values()) <= TOL


def test_chain_with_several_nonlinearities_and_state_delay_in_phi():
    ex = get_example("chain-3")  # n = 3, three sin channels of x(t - delta), LQR gains
    ref = simulate(ex.design, ex.x_history, ex.z_history, T=10.0)
    got = simulate_fast(ex.design, ex.x_history, ex.z_history, T=10.0)
    assert max(_max_diff(ref, got).values()) <= TOL


def test_tanh_and_sat_channels():
    rng = np.random.default_rng(3)
    sys_ = lure_system(
        A0=[[0.0, 1.0], [-1.0, 0.2]],
        B=[[0.0], [1.0]],
        delayed=[(0.5, 0.1 * rng.normal(size=(2, 2)))],
        E=[[0.3, 0.0], [0.0, 0.8]],
        C0=[[1.0, 0.0], [0.5, 2.0]],
        C_delayed=[[[0.0, 0.3], [0.2, 0.0]]],
        phi=[TANH, SAT],
        name="tanh/sat",
    )
    design = state_feedback(sys_, linear_controller([[-2.0, -3.0]]), d=1.0, L_f=2.0, eps=0.5, m=5)
    xh = ConstantHistory(rng.normal(size=(3, 2)))
    ref = simulate(design, xh, 0.3, T=10.0)
    got = simulate_fast(design, xh, 0.3, T=10.0)
    assert max(_max_diff(ref, got).values()) <= TOL
    assert np.abs(got.x).max() > 1.0  # the saturation is active (|C x| > 1 somewhere)


@pytest.mark.parametrize("copies", [1, 6])  # 3 trajectories (one lane each); 18 (16 lanes, a padded second chunk)
def test_blow_up_is_detected_per_trajectory_as_in_numpy_path(copies):
    design = state_feedback(pendulum(1.0), linear_controller(PENDULUM_ALPHA), d=2.0, L_f=19.0, gain=20.0, m=4)
    xh = np.tile([[1.0, 0.0], [0.0, 0.0], [0.5, 0.1]], (copies, 1))  # the zero history stays at 0
    ref = simulate(design, xh, 0.0, T=10.0)
    got = simulate_fast(design, xh, 0.0, T=10.0)
    np.testing.assert_array_equal(got.blown_up, [True, False, True] * copies)
    np.testing.assert_array_equal(got.blown_up, ref.blown_up)
    np.testing.assert_array_equal(got.raw.t_blowup, ref.raw.t_blowup)
    assert got.raw.t_blowup[0] == pytest.approx(3.62)
    np.testing.assert_array_equal(np.isnan(got.x), np.isnan(ref.x))
    assert got.status == -1 and not got.success and f"{2 * copies} of {3 * copies} trajectories blew up" in got.message
    fin = np.isfinite(ref.x)
    assert np.abs(ref.x[fin]).max() > 1e4  # the comparison covers the growth up to the threshold
    assert (np.abs(ref.x - got.x)[fin] / np.maximum(1.0, np.abs(ref.x[fin]))).max() <= TOL
    assert np.all(got.x[1::3] == 0.0)


def _nonlinear_controller_design():
    return state_feedback(
        pendulum(1.0), Controller(lambda x: -25.0 * np.tanh(x[..., :1] + x[..., 1:])), d=2.0, L_f=1.0, gain=1.3, m=4
    )


def _general_observer_design():
    sys_ = pendulum(2.0)
    obs = Observer(F=lambda x, xd, u, y: sys_.f(x, xd, u) + (y - sys_.h(x)) @ np.array([[1.0], [1.5]]).T)
    return output_feedback(
        sys_, linear_controller(PENDULUM_ALPHA), obs, d=1.0, tau=1.0, L_F=1.5, L_h=1.0, gain=3.1, m=20
    )


def _design_with_phi(phi: Nonlinearity):
    sys_ = lure_system(A0=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], E=[[0.0], [1.0]], C0=[[1.0, 0.0]], phi=phi)
    return state_feedback(sys_, linear_controller([[-1.0, -2.0]]), d=1.0, L_f=1.0, eps=1.0, m=4)


@pytest.mark.parametrize(
    "make, reason",
    [
        pytest.param(lambda: get_example("scalar-cubic").design, "has no LureStructure", marks=pytest.mark.slow),
        pytest.param(_nonlinear_controller_design, "is not linear", marks=pytest.mark.slow),
        pytest.param(
            lambda: state_feedback(
                pendulum(1.0),
                Controller(lambda x: x @ PENDULUM_ALPHA.T * 2.0, K=PENDULUM_ALPHA),
                d=2.0,
                L_f=1.0,
                gain=1.3,
                m=4,
            ),
            "does not compute alpha(x) = K x",
            marks=pytest.mark.slow,  # each case compiles a kernel of its own (about 20 s)
        ),
        (_general_observer_design, "not a Luenberger observer"),
        pytest.param(
            lambda: _design_with_phi(Nonlinearity("atan", np.arctan, 0.0, 1.0)),
            "has no compiled version",
            marks=pytest.mark.slow,
        ),
        pytest.param(
            lambda: _design_with_phi(Nonlinearity("sin", lambda v: np.sin(v) / 2, -0.5, 0.5)),
            "does not compute",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_designs_outside_the_lure_kernel_run_traced_and_match_numpy(make, reason):
    """What the Lur'e specialisation refuses (with its reason), the traced kernel compiles; both engines agree."""
    design = make()
    assert reason in fast.lure_reason(design)
    assert fast.supports(design) == ("compiled", "")
    with pytest.raises(InputError, match="Lur'e kernel does not apply") as info:
        simulate(design, [1.0, 0.0] if design.system.n == 2 else [1.0], T=1.0, engine="lure")
    assert reason in str(info.value) and "engine='auto'" in info.value.fix
    x0 = [[1.0, 0.0], [0.3, -0.2]] if design.system.n == 2 else [[1.0], [0.5]]
    ref = simulate(design, x0, 0.1, T=6.0, engine="numpy")
    got = simulate(design, x0, 0.1, T=6.0, engine="compiled")
    assert got.engine == "compiled" and ref.engine == "numpy"
    _same_layout(ref, got)
    assert max(_max_diff(ref, got).values()) <= 1e-10


def test_supported_examples_and_bad_step():
    for name in ("pendulum-s1", "pendulum-s2", "pendulum-o1", "linear-scalar", "chain-3"):
        assert fast.supports(get_example(name).design) == ("lure", "")
    assert fast.supports("pendulum-s1") == ("", "str is not a StateFeedbackDesign or OutputFeedbackDesign")
    ex = get_example("pendulum-s1")
    with pytest.raises(InputError, match="not all multiples of one step"):
        simulate_fast(ex.design, ex.x_history, T=1.0, h=0.3)
    assert simulate(ex.design, ex.x_history, T=1.0, h=0.3).engine == "numpy"  # auto falls back
    with pytest.raises(InputError, match="T="):
        simulate_fast(ex.design, ex.x_history, T=-1.0)


def test_missing_numba_falls_back_or_says_so(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba now raises ImportError
    ex = get_example("linear-scalar")
    assert simulate(ex.design, ex.x_history, T=1.0).engine == "numpy"
    with pytest.raises(InputError, match="numba cannot be imported"):
        simulate_fast(ex.design, ex.x_history, T=1.0)


def test_horizon_shorter_than_output_delay():
    ex = get_example("pendulum-o1")  # tau = 1 > T: every saved y(t) = H x(t - tau) comes from the history
    ref = simulate(ex.design, ex.x_history, ex.z_history, T=0.5, save_dt=0.1)
    got = simulate_fast(ex.design, ex.x_history, ex.z_history, T=0.5, save_dt=0.1)
    _same_layout(ref, got)
    np.testing.assert_array_equal(got.y, ref.y)
    np.testing.assert_array_equal(got.y[0, :, 0], np.ones(got.t.size))  # x_1 = 1 on the history
    assert max(_max_diff(ref, got).values()) <= TOL


def test_lane_sin_split_and_accuracy():
    """The kernel's vectorisable sin: the three-part pi/2 and the result against mpmath (correctly rounded)."""
    mpmath = pytest.importorskip("mpmath")
    from seqpred_verify.integrate import _lanes

    mpmath.mp.prec = 200
    p1, p2, p3 = _lanes._PIO2
    assert abs(mpmath.mpf(p1) + p2 + p3 - mpmath.pi / 2) < 1e-36
    for part in (p1, p2):  # 33 significant bits: q * part is exact for |q| < 2^20
        mant = int(abs(part).hex().split("p")[0].split(".")[1].rstrip("0") or "0", 16)
        assert mant.bit_length() <= 52 - 20
    rng = np.random.default_rng(11)
    xs = np.concatenate(
        [
            rng.uniform(-4, 4, 3000),
            rng.uniform(-1e5, 1e5, 3000),
            np.arange(-200, 201) * math.pi / 4,
            np.ldexp(1.0, np.arange(-60, 0)),
            [0.0, -0.0, 1e5, -1e5],
        ]
    )
    ulps = []
    for x in xs:
        exact = mpmath.sin(mpmath.mpf(float(x)))
        ulps.append(float(abs(_lanes._sin1(float(x)) - exact)) / (math.ulp(float(exact)) if exact != 0 else 5e-324))
    # measured: max 1.84 ulp (at |x| ~ 2e4, where the reduced argument's own rounding shows), mean 0.31;
    # libm is within 0.51 ulp: the two differ by at most a few ulp, which the trajectory tests absorb
    assert max(ulps) <= 2.0 and np.mean(ulps) <= 0.4, (max(ulps), np.mean(ulps))


@pytest.mark.parametrize("engine", ["lure", "compiled"])
def test_batches_agree_with_single_runs_and_any_thread_count(engine: str) -> None:
    """16-lane chunks (B = 17: a full chunk and a padded one) against one-lane runs, and 1 thread against the
    default, on the Lur'e kernel and on the traced kernel of the same loop written in plain numpy."""
    numba = pytest.importorskip("numba")
    from seqpred_verify.control.plain import pendulum_plain

    rng = np.random.default_rng(5)
    design = get_example("pendulum-s1").design if engine == "lure" else pendulum_plain("s1")
    x0 = rng.normal(scale=0.5, size=(17, 2))
    assert fast.lanes_for(len(x0)) == 16 and fast.lanes_for(1) == 1
    batch = simulate(design, x0, 0.0, T=10.0, engine=engine)
    assert batch.engine == engine
    for b in (0, 8, 15, 16):
        alone = simulate(design, x0[b : b + 1], 0.0, T=10.0, engine=engine)
        assert np.abs(batch.x[b] - alone.x[0]).max() <= 1e-12  # sin differs by <= 1 ulp between the two kernels
    saved = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        serial = simulate(design, x0, 0.0, T=10.0, engine=engine)
    finally:
        numba.set_num_threads(saved)
    np.testing.assert_array_equal(serial.x, batch.x)
    np.testing.assert_array_equal(serial.z, batch.z)


_FORK_AFTER_BATCH = """
import multiprocessing, numpy, numba
from seqpred_verify import get_example
from seqpred_verify.control.simulate import simulate_fast
ex = get_example("pendulum-s1")
simulate_fast(ex.design, numpy.zeros((20, 2)), 0.0, T=1.0)  # the parallel (16-lane) kernel has run
with multiprocessing.get_context("fork").Pool(2) as pool:
    print(numba.threading_layer(), sum(pool.map(abs, [-1, -2])))
"""


def test_fork_after_a_batch_run_is_safe():
    """numba's default GNU OpenMP layer aborts a process that forks after a parallel run: the kernel asks for
    a fork-safe layer (TBB or numba's workqueue)."""
    import subprocess

    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([os.path.dirname(os.path.dirname(__file__)), os.environ.get("PYTHONPATH", "")]),
    )
    env.pop("NUMBA_THREADING_LAYER", None)
    out = subprocess.run(
        [sys.executable, "-c", _FORK_AFTER_BATCH], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    layer, total = out.stdout.split()
    assert layer in ("tbb", "workqueue") and total == "3"
