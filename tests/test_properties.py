"""Property suites: simulation evidence of GAS (Theorems 1, 2, 4, 5) and suites that MUST fail.

Each Hypothesis example draws a BATCH of plant histories and independent, nonzero predictor (and
observer) histories and simulates them in one call (h = 0.02). Thresholds, from the exact rates of the
linearisation (spectral abscissa, sin'(0) = 1) and the rates fitted on the paper's initial data:

=============  ====  =========================  ===============================  ==========  ========
example        T     linearised rate: plant     fitted on t >= T/2, paper's data  min_rate    final /
                     loop / stage / observer    (slowest signal)                             peak
=============  ====  =========================  ===============================  ==========  ========
pendulum-s1    30    0.87 / 0.83 / -            0.59 (plant)                      0.2         1e-2
pendulum-s2    40    0.78 / 0.67 / -            0.25 (plant, T = 30)              0.05        5e-2
pendulum-o1    60    0.78 / 1.78 / 0.47         0.37 (plant)                      0.12        1e-2
scalar-cubic   40    0 (x' ~ -x^3) / 6 / -      power law, fit on t >= d          power law   0.5
=============  ====  =========================  ===============================  ==========  ========

``min_rate`` is about a third of the slowest fitted rate (a fifth for pendulum-s2): large histories swing
the pendulum through the nonlinear range and slow the transient. The thorough profile found, for
pendulum-s2 at T = 30, a member fitted at 0.048 on [4, 30] (0.26 on the tail [15, 30]) and one swinging to
9.2 rad fitted at 0.066 on [15, 30]; hence the fit on the tail ``t >= T/2`` and T = 40 for pendulum-s2.
For scalar-cubic ``x(t) ~ x0 / sqrt(1 + 2 x0^2 t)`` gives final / peak = 0.22 at T = 40 for x0 = 0.5,
the smallest plant amplitude drawn there; a power-law envelope is accepted.

The suites that must fail (too few predictors, none, a plant delay larger than designed for, via
``simulate(..., plant_d=)``) use
:func:`hypothesis.find` to find a counterexample and shrink it, and assert that it shrank to the
simplest kind of history (a constant): the properties can fail, and failures come back minimal.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.special
from hypothesis import HealthCheck, Phase, find, given, settings
from hypothesis import strategies as st

from seqpred_verify import (
    ClosedLoopResult,
    ConstantHistory,
    History,
    Lag,
    StateFeedbackDesign,
    concat_histories,
    load_example,
    simulate,
    simulate_no_predictor,
    solve_dde,
    state_feedback,
)
from seqpred_verify.errors import InputError
from seqpred_verify.verify.gas import assert_gas, gas_evidence, judge_gas, stage_errors
from seqpred_verify.verify.strategies import design_window, histories, predictor_histories

BATCH = 4
H_MAX = 0.02
GAS = {
    "pendulum-s1": {"T": 30.0, "t_min": 15.0, "final_ratio": 1e-2, "min_rate": 0.2},
    "pendulum-s2": {"T": 40.0, "t_min": 20.0, "final_ratio": 5e-2, "min_rate": 0.05},
    "pendulum-o1": {"T": 60.0, "t_min": 30.0, "final_ratio": 1e-2, "min_rate": 0.12},
    "scalar-cubic": {"T": 40.0, "final_ratio": 0.5, "min_rate": 0.0, "allow_power": True},
}
PLANT_MIN = {"scalar-cubic": 0.5}
FIND = settings(
    max_examples=10,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
    phases=(Phase.generate, Phase.shrink),
)


def _plant(design: StateFeedbackDesign, batch: int, min_amplitude: float = 0.1) -> st.SearchStrategy[History]:
    return histories(n=design.system.n, r=design_window(design), batch=batch, min_amplitude=min_amplitude)


@pytest.mark.parametrize("name", sorted(GAS))
def test_gas_from_random_histories(name: str, seqpred_example) -> None:
    """GAS evidence for the plant and every stage from a batch of random plant/predictor/observer histories."""
    ex = seqpred_example(name)
    opts = GAS[name]

    @settings(deadline=None)
    @given(
        x_hist=_plant(ex.design, BATCH, PLANT_MIN.get(name, 0.1)), z_hist=predictor_histories(ex.design, batch=BATCH)
    )
    def prop(x_hist: History, z_hist: History) -> None:
        evidence = assert_gas(ex.design, x_hist, z_hist, h_max=H_MAX, **opts)
        plant = evidence.signal("plant")
        assert plant.norm.shape[0] == BATCH
        assert all(c.verdict == "holds" and not c.certified for c in evidence.checks)

    prop()


def test_gas_slow_nonlinear_transient_of_s2(seqpred_example) -> None:
    """Regression: the member the thorough profile found (large z_2, z_8): slow on [4, 30], fast on the tail."""
    ex = seqpred_example("pendulum-s2")
    x_hist = ConstantHistory([0.1, -0.06184235])
    blocks = [[0.05, -0.11968058], [0.87874732, -0.68038055]] + [[0.05, 0.0]] * 5 + [[0.99999, 0.0]]
    z_hist = concat_histories([ConstantHistory(v) for v in blocks])
    evidence = assert_gas(ex.design, x_hist, z_hist, h_max=H_MAX, T=30.0, t_min=15.0, final_ratio=5e-2, min_rate=0.05)
    plant = evidence.signal("plant")
    assert plant.final[0] / plant.peak[0] == pytest.approx(2.39e-2, rel=1e-2)
    assert 0.2 < plant.fit.rate[0] < 0.3  # vs 0.048 for the fit on [d, T] = [4, 30]


def test_stage_errors_decay_at_the_lambert_w_rate(seqpred_example) -> None:
    """linear-scalar (x' = x + 0.5 u, k = 2, h = 0.2): e_1' = e_1 - 2 e_1(t - 0.2), stage i driven by i - 1."""
    ex = seqpred_example("linear-scalar")
    z_hist = concat_histories([ConstantHistory([[0.3], [-0.5]])] * ex.design.m)
    evidence = assert_gas(ex.design, ConstantHistory([[1.0], [0.2]]), z_hist, T=12.0, h_max=0.01, t_min=2.0)
    result = evidence.result
    t, e1 = stage_errors(result)[0][1:]
    shift = int(round(0.2 / (t[1] - t[0])))
    np.testing.assert_array_equal(e1[:, 10], result.z[:, 10, 0] - result.x[:, 10 + shift])  # z_1(t) - x(t + h)
    rate = -(scipy.special.lambertw(-2.0 * 0.2 * np.exp(-0.2), 0) / 0.2 + 1.0).real  # s = 1 - 2 e^{-0.2 s}
    stages = [evidence.signal(f"stage {i}").fit.rate for i in range(1, ex.design.m + 1)]
    np.testing.assert_allclose(stages[0], rate, rtol=1e-3)
    # stage i is driven by stage i - 1 through the same DDE: t^(i-1) e^(-rate t), fitted slower on [2, 12]
    assert np.all(np.diff(np.array(stages), axis=0) < 0) and np.all(stages[-1] > 0.6 * rate)


def test_gas_evidence_rejects_too_short_horizons(seqpred_example) -> None:
    ex = seqpred_example("pendulum-s1")
    with pytest.raises(InputError) as info:
        gas_evidence(ex.design, ex.x_history, ex.z_history, T=0.25)
    assert info.value.argument == "T"
    with pytest.raises(InputError) as info:
        gas_evidence(ex.design, ex.x_history, ex.z_history, T=5.0, final_ratio=2.0)
    assert info.value.argument == "final_ratio"


def test_assert_gas_message_names_member_and_history(seqpred_example) -> None:
    """The paper's data with too few predictors: the message says which stage, member and history failed."""
    ex = seqpred_example("pendulum-s2")
    d0 = ex.design
    design = state_feedback(d0.system, d0.controller, d=d0.d, L_f=d0.L_f, gain=d0.gain, m=2)
    x_hist = ConstantHistory([[0.5, 0.0], [1.0, 0.0]])
    with pytest.raises(AssertionError) as info:
        assert_gas(design, x_hist, ex.z_history, T=20.0, h_max=H_MAX)
    text = str(info.value)
    assert "m = 2" in text
    assert "plant, batch member 1" in text and "stage 2, batch member 0" in text
    assert "ConstantHistory(value=[1., 0.])" in text and "grows at rate" in text


def _gas_passes(design: StateFeedbackDesign, pair: tuple[History, History], T: float) -> bool:
    """pendulum-s2's GAS criteria on one simulation."""
    result = simulate(design, pair[0], pair[1], T=T, h_max=H_MAX)
    opts = GAS["pendulum-s2"]
    return judge_gas(result, *pair, final_ratio=opts["final_ratio"], min_rate=opts["min_rate"], t_min=T / 2).passed


@pytest.mark.parametrize("m", [1, 2])
def test_too_few_predictors_fails_and_shrinks(m: int, seqpred_example) -> None:
    """pendulum-s2 (d = 4) with m = 1 or 2 predictors instead of 8: Hypothesis finds a failure and shrinks it."""
    d0 = seqpred_example("pendulum-s2").design
    design = state_feedback(d0.system, d0.controller, d=d0.d, L_f=d0.L_f, gain=d0.gain, m=m)
    pairs = st.tuples(_plant(design, 1), predictor_histories(design, batch=1))
    x_hist, z_hist = find(pairs, lambda pair: not _gas_passes(design, pair, 20.0), settings=FIND)
    assert isinstance(x_hist, ConstantHistory)  # shrunk to the simplest kind
    assert not _gas_passes(design, (x_hist, z_hist), 20.0)


def test_no_predictor_fails_and_shrinks(seqpred_example) -> None:
    """u(t) = alpha(x(t)) through the delay d = 4 (no predictor): the plant diverges; the shrunk x is constant."""
    design = seqpred_example("pendulum-s2").design

    def diverges(x_hist: History) -> bool:
        result = simulate_no_predictor(design.system, design.controller, x_hist, d=design.d, T=20.0, h_max=H_MAX)
        return not judge_gas(result, x_hist, final_ratio=0.05, min_rate=0.08, t_min=10.0).passed

    x_hist = find(_plant(design, 1), diverges, settings=FIND)
    assert isinstance(x_hist, ConstantHistory)
    assert np.count_nonzero(x_hist.value) == 1  # shrunk to one nonzero component (the guaranteed one)


def simulate_plant_delay(
    design: StateFeedbackDesign,
    d_plant: float,
    x_history: History,
    z_history: History,
    *,
    T: float,
    h: float = 0.01,
    save_every: int = 5,
) -> ClosedLoopResult:
    """The closed loop (u)+(sq') designed for ``design.d`` acting on a plant whose input delay is ``d_plant``.

    Built with the public solver API (``solve_dde``, ``Lag``): plant ``x' = f(x, x(t - delta), u(t - d_plant))``,
    predictors exactly as in (sq') for ``design.d``; ``u = alpha(z_m)`` (0 before t = 0).
    """
    system, alpha, m, k, hp = design.system, design.controller, design.m, design.gain, design.spacing
    n, nd = system.n, system.k
    N = (m + 1) * n
    sched = (d_plant,) + tuple(design.d - i * hp for i in range(1, m))  # u for the plant, then z_1 .. z_{m-1}
    lags = [Lag(sched, slice(m * n, N)), Lag((hp,), slice(n, N))] + ([Lag(system.delays)] if nd else [])

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = y.shape[0]
        X = y.reshape(B, m + 1, n)
        zs = np.concatenate([lagged[0], X[:, m:]], axis=1)
        U = np.where(np.append(started[0], True)[None, :, None], alpha(zs), 0.0)
        Xd = lagged[2].reshape(B, nd, m + 1, n).transpose(0, 2, 1, 3) if nd else np.empty((B, m + 1, 0, n))
        out = system.f(X, Xd, U).copy()
        out[:, 1:] -= k * (lagged[1].reshape(B, m, n) - X[:, :-1])
        return out.reshape(B, N)

    blocks = [z_history] * m if z_history.n == n else [z_history]  # one history for all predictors, or m n
    res = solve_dde(rhs, concat_histories([x_history, *blocks]), T, lags, h=h, save_every=save_every)
    B, S = res.y.shape[:2]
    Y = res.y.reshape(B, S, m + 1, n)
    shift = int(round(design.d / (h * save_every)))
    return ClosedLoopResult(
        kind="state",
        t=res.t,
        x=Y[:, :, 0],
        z=Y[:, :, 1:],
        u=alpha(np.nan_to_num(Y[:, :, m])),
        y=None,
        prediction_t=res.t[: S - shift],
        prediction=Y[:, : S - shift, m],
        x_ahead=Y[:, shift:, 0],
        dy=None,
        raw=res,
        d=design.d,
        tau=0.0,
        spacing=hp,
        m=m,
    )


@pytest.mark.parametrize("d_plant", [2.0, 3.0])
def test_plant_delay_option_matches_a_hand_built_loop(seqpred_example, d_plant) -> None:
    """``simulate(..., plant_d=)`` is the loop (u)+(sq') for ``design.d`` on a plant with input delay ``d_plant``,
    checked against the loop written out above with ``solve_dde`` (for ``d_plant = d`` it is the default loop)."""
    ex = seqpred_example("pendulum-s1")
    ours = simulate_plant_delay(ex.design, d_plant, ex.x_history, ex.z_history, T=10.0)
    ref = simulate(ex.design, ex.x_history, ex.z_history, T=10.0, h=0.01, save_dt=0.05, plant_d=d_plant)
    np.testing.assert_allclose(ours.x, ref.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.z, ref.z, rtol=0, atol=1e-12)


def test_larger_plant_delay_than_designed_fails_and_shrinks(seqpred_example) -> None:
    """pendulum-s1 designed for d = 2, plant delay 3: the prediction is 1 short and the loop diverges."""
    design = seqpred_example("pendulum-s1").design
    window = 3.0

    def fails(pair: tuple[History, History]) -> bool:
        result = simulate(design, pair[0], pair[1], T=20.0, h=0.02, save_dt=0.1, plant_d=window)
        return not judge_gas(result, *pair, final_ratio=1e-2, min_rate=0.2, t_min=10.0).passed

    pairs = st.tuples(histories(n=2, r=window, batch=1, min_amplitude=0.1), predictor_histories(design, batch=1))
    x_hist, z_hist = find(pairs, fails, settings=FIND)
    assert isinstance(x_hist, ConstantHistory)
    evidence = judge_gas(simulate(design, x_hist, z_hist, T=20.0, h=0.02, plant_d=window), x_hist, z_hist)
    assert any(c.verdict == "violated" for c in evidence.checks)


# ------------------------------------------------------------------------------------------ no predictor


def _linear_scalar(d: float) -> StateFeedbackDesign:
    ex = load_example("linear-scalar")
    return state_feedback(ex.design.system, ex.design.controller, d=d, L_f=1.0, eps=1.0, m=5)


@pytest.mark.parametrize(("d", "gas"), [(0.5, True), (1.0, False)])
def test_assert_gas_without_predictor(d: float, gas: bool) -> None:
    """``predictor=False``: x' = x - 2 x(t - d), GAS iff d < arccos(1/2) / sqrt(3) = 0.6046 (Hayes' theorem)."""
    design = _linear_scalar(d)
    x_hist = ConstantHistory([[1.0], [-0.3]])
    if gas:
        evidence = assert_gas(design, x_hist, T=40.0, predictor=False, h_max=0.01)
        assert [s.name for s in evidence.signals] == ["plant"] and evidence.result.m == 0
        # the decay rate: minus the real part of the rightmost root of s = 1 - 2 exp(-s d)
        rate = -(scipy.special.lambertw(-2.0 * d * np.exp(-d), 0) / d + 1.0).real
        assert evidence.signal("plant").fit.rate[0] == pytest.approx(rate, rel=0.05)
    else:
        with pytest.raises(AssertionError) as info:
            assert_gas(design, x_hist, T=40.0, predictor=False, h_max=0.01)
        text = str(info.value)
        assert "(no predictor: u(t) = alpha(x(t)) through d = 1, T = 40)" in text and "plant, batch member 0" in text


def test_no_predictor_needs_state_feedback(seqpred_example) -> None:
    with pytest.raises(InputError) as info:
        gas_evidence(seqpred_example("pendulum-o1").design, [1.0, 0.0], T=10.0, predictor=False)
    assert info.value.argument == "predictor"


# ------------------------------------------------------------------------------------------ failing fast


def test_fast_profile_bounds_shrinking() -> None:
    """Under the plugin's fast profile (this suite's default) a failure is shrunk for at most 15 s / 100 shrinks."""
    from hypothesis.internal.conjecture import engine

    from seqpred_verify.verify import pytest_plugin

    if pytest_plugin.active_profile() != pytest_plugin.FAST:
        pytest.skip("the shrink bounds belong to the fast profile")
    assert engine.MAX_SHRINKING_SECONDS == pytest_plugin.FAST_SHRINK_SECONDS == 15
    assert engine.MAX_SHRINKS == pytest_plugin.FAST_SHRINKS == 100
    pytest_plugin._bound_shrinking(False)  # and they are put back at the end of the session
    try:
        assert (engine.MAX_SHRINKING_SECONDS, engine.MAX_SHRINKS) == (300, 500)
    finally:
        pytest_plugin._bound_shrinking(True)


@pytest.mark.slow
def test_a_failing_user_property_reports_its_shrunk_counterexample(tmp_path) -> None:
    """A user's GAS property of a design with m = 1 (pendulum-s2, d = 4; benchmarks/bench_property_failure.py):
    it fails, is shrunk within the fast profile's bounds and reported with the counterexample. The time it takes
    is what the benchmark measures (no wall-clock assertion here)."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "bench_property_failure.py"
    spec = importlib.util.spec_from_file_location("bench_property_failure", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    _, code, out = bench.run_property(str(tmp_path))
    assert code == 1, out[-3000:]
    assert "Failing test case: test_user_design_is_gas(" in out or "Falsifying example: test_user_design_is_gas(" in out
    assert "no GAS evidence for pendulum (delta = 2) (m = 1, d = 4, T = 20)" in out
    assert "x=ConstantHistory(" in out  # shrunk to the simplest kind of history
