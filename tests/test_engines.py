"""The engines side by side: the traced compiled engine against the numpy reference on the benchmark systems,
what blocks a trace (and the fallback that names it), per-call checks of user functions, and hostile sizes.

The numpy engine (:func:`seqpred_verify.control.closedloop.simulate_numpy`) is the reference: same method and
schedule, so the engines agree to rounding (1e-10 asked, about 1e-14 measured).
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from seqpred_verify import (
    ConstantHistory,
    Controller,
    InputError,
    Observer,
    RetardedSystem,
    get_example,
    linear_controller,
    output_feedback,
    simulate,
    state_feedback,
)
from seqpred_verify.control import fast
from seqpred_verify.control.plain import cubic_chain, pendulum_plain

pytest.importorskip("numba")

_RNG = np.random.default_rng(42)


def _diff(a, b) -> float:
    out = [np.abs(a.x - b.x).max(), np.abs(a.z - b.z).max(), np.abs(a.u - b.u).max()]
    if a.dy is not None:
        out.append(np.abs(a.dy - b.dy).max())
    return float(max(out))


@pytest.mark.parametrize(
    "make",
    [  # each compiles a traced kernel of its own (about a minute cold on 2 cores): one in the default suite
        pytest.param(lambda: get_example("scalar-cubic").design, marks=pytest.mark.slow),
        pytest.param(lambda: pendulum_plain("s1"), marks=pytest.mark.slow),
        pytest.param(lambda: pendulum_plain("o1"), marks=pytest.mark.slow),
        cubic_chain,  # neither Lur'e nor affine in u, with a state delay inside a product
    ],
    ids=["scalar-cubic", "pendulum-s1-plain", "pendulum-o1-plain", "cubic-chain"],
)
def test_compiled_engine_matches_numpy_on_benchmark_systems(make):
    design = make()
    n = design.system.n
    x0 = 0.5 * np.random.default_rng(3).standard_normal((3, n))  # one draw whichever cases run (the chain stays finite)
    ready = fast.traced_kernel_cached(design)
    ref = simulate(design, x0, 0.1, T=10.0, engine="numpy")
    auto = simulate(design, x0, 0.1, T=10.0)  # "auto" runs a traced kernel only once it is compiled
    # another process (a test worker, seqpred-verify warmup) may put the kernel into numba's cache meanwhile
    ready_after = fast.traced_kernel_cached(design)
    got = simulate(design, x0, 0.1, T=10.0, engine="compiled")
    assert (ref.engine, got.engine) == ("numpy", "compiled")
    if ready or not ready_after:  # else it became ready in between, and either engine is right
        assert auto.engine == ("compiled" if ready else "numpy")
    assert fast.supports(design) == ("compiled", "") and fast.traced_kernel_cached(design)
    assert simulate(design, x0, 0.1, T=10.0).engine == "compiled"  # now it is ready
    np.testing.assert_array_equal(ref.t, got.t)
    scale = max(1.0, float(np.abs(ref.x).max()))  # 1e-10 relative to the trajectory's size (some grow)
    assert np.abs(ref.x).max() > 0.1 and _diff(ref, got) <= 1e-10 * scale, (_diff(ref, got), scale)


@pytest.mark.parametrize(
    "batch, engine",
    [(2, "auto"), (16, "auto"), (2, "compiled")],  # the Lur'e kernel's one lane and 16 lanes; the traced kernel
)
def test_derivatives_and_delay_mismatch_in_compiled_engines(batch, engine):
    """save_derivative, plant_d and plant_tau no longer force the numpy engine; both compiled engines agree."""
    ex = get_example("pendulum-o1")
    x0 = 0.5 * _RNG.standard_normal((batch, 2))
    kw = dict(T=6.0, save_derivative=True, plant_d=1.2, plant_tau=1.5)
    ref = simulate(ex.design, x0, ex.z_history, engine="numpy", **kw)
    got = simulate(ex.design, x0, ex.z_history, engine=engine, **kw)
    assert got.engine == ("lure" if engine == "auto" else "compiled")
    assert got.dy is not None and got.dy.shape == ref.dy.shape
    assert _diff(ref, got) <= 1e-10 and np.abs(got.y - ref.y).max() <= 1e-10


_SCALE = {0.25: 2.0}


def _dict_keyed_f(x, xd, u):
    scale = np.array([_SCALE.get(v, 1.0) for v in x.ravel()]).reshape(x.shape)  # a dict lookup keyed by the state
    return -x * scale + u


def _branching_f(x, xd, u):
    if np.all(x > 0):  # a Python branch on the state
        return -x + u
    return -2 * x + u


def _random_f(x, xd, u):
    return -x + u + 1e-3 * np.random.default_rng().standard_normal(x.shape)


@pytest.mark.parametrize(
    "f, construct, at_line",
    [
        (_dict_keyed_f, "a Python dict lookup or set keyed by a state value", True),
        (_branching_f, "a branch on a state value", True),
        (_random_f, "f depends on something besides its arguments", False),
    ],
)
def test_untraceable_function_falls_back_and_names_the_construct(f, construct, at_line):
    """The reason names the function, the construct and (when the trace stopped on one) the source line."""
    line = f"test_engines.py:{inspect.getsourcelines(f)[1] + 1}" if at_line else ""  # the body's first line
    design = state_feedback(RetardedSystem(f=f, n=1, p=1), linear_controller([[-1.0]]), d=0.5, L_f=1.0, m=2)
    engine, why = fast.supports(design)
    assert engine == "" and why.startswith("f: ") and construct in why and line in why, why
    r = simulate(design, [0.3], 0.0, T=1.0)
    assert r.engine == "numpy" and r.success
    with pytest.raises(InputError, match="must be an engine that applies") as info:
        simulate(design, [0.3], 0.0, T=1.0, engine="compiled")
    assert construct in str(info.value)


def test_user_function_sees_read_only_state():
    def mutating(x, xd, u):
        x[..., 0] += 1.0  # would corrupt the integrator's state
        return -x + u

    design = state_feedback(RetardedSystem(f=mutating, n=1, p=1), linear_controller([[-1.0]]), d=0.5, L_f=1.0, m=2)
    assert "writing into an array" in fast.supports(design)[1] or "read-only" in fast.supports(design)[1]
    with pytest.raises(ValueError, match="read-only"):
        simulate(design, [0.3], 0.0, T=1.0)


def test_user_function_outputs_are_checked_on_every_call():
    calls = []

    def late_complex(x, xd, u):  # right on the probe, complex from the third call on
        calls.append(1)
        return (-x + u) * (1.0 if len(calls) < 3 else 1.0 + 0j)

    sysc = RetardedSystem(f=late_complex, n=1, p=1)
    design = state_feedback(sysc, linear_controller([[-1.0]]), d=0.5, L_f=1.0, m=2)
    with pytest.raises(InputError, match=r"^f=.*must return real numbers of shape \(1, 3, 1\).*complex"):
        simulate(design, [0.3], 0.0, T=1.0, engine="numpy")
    ints = state_feedback(
        RetardedSystem(f=lambda x, xd, u: np.zeros(x.shape, dtype=int), n=1, p=1),
        Controller(lambda x: [[0.0]] * 0 + np.zeros(x.shape).tolist()),
        d=0.5,
        L_f=1.0,
        m=2,
    )
    r = simulate(ints, [0.3], 0.0, T=1.0, engine="numpy")  # int and list outputs are converted
    assert r.success and np.all(r.x == 0.3)


@pytest.mark.parametrize(
    "kwargs, argument, condition",
    [
        ({"h": 1e-12}, "h", "steps to reach"),
        ({"h": 0.0}, "h", "must be finite and > 0"),
        ({"T": 1e9}, "h", "steps to reach"),  # the automatic step: 1e11 steps
        ({"T": 1e6, "save_dt": 0.01}, "t_end", "GiB"),
    ],
)
def test_hostile_sizes_fail_at_once(kwargs, argument, condition):
    ex = get_example("pendulum-s1")
    with pytest.raises(InputError, match=condition) as info:
        simulate(ex.design, ex.x_history, ex.z_history, **{"T": 1.0, **kwargs})
    assert info.value.argument == argument


def test_hostile_batch_and_predictor_count():
    ex = get_example("pendulum-s1")
    with pytest.raises(InputError, match="GiB") as info:  # 10^6 trajectories: 96 GB of saved states
        simulate(ex.design, ConstantHistory(np.zeros((10**6, 2))), 0.0, T=30.0)
    assert "split the batch" in info.value.fix
    big = state_feedback(ex.design.system, ex.design.controller, d=2.0, L_f=1.0, gain=1.3, m=10**7)
    with pytest.raises(InputError, match="at most 10000") as info:
        simulate(big, ex.x_history, 0.0, T=1.0)
    assert info.value.argument == "m"


def test_observer_of_another_system_is_refused():
    ex = get_example("pendulum-o1")
    sys_, ctl = ex.design.system, ex.design.controller
    kw = dict(d=1.0, tau=1.0, L_F=1.5, L_h=1.0, gain=3.1, m=20)
    with pytest.raises(InputError, match=r"observer.F=3: must be callable"):
        output_feedback(sys_, ctl, Observer(F=3), **kw)
    other = get_example("chain-3").design.observer  # n = 3
    with pytest.raises(InputError, match=r"must be an observer of system 'pendulum \(delta = 2\)'"):
        output_feedback(sys_, ctl, other, **kw)


def test_non_commensurate_closed_loop_runs_at_order_four():
    """d = 1.2345678, m = 3 with the pendulum's delta = 1: no step aligns both; the step aligns d/m, delta is read
    between grid points and its breaking points split steps. Halving h moves the result by the order-4 amount
    (measured 3.4 then 4.0: the first halving, from h = 0.04, is not yet asymptotic)."""
    ex = get_example("pendulum-s1")
    des = state_feedback(ex.design.system, ex.design.controller, d=1.2345678, L_f=1.0, gain=1.3, m=3)
    runs = [simulate(des, ex.x_history, ex.z_history, T=6.0, h_max=0.04 / 2**i, save_dt=des.spacing) for i in range(4)]
    assert all(r.engine == "numpy" and not r.raw.aligned for r in runs)
    assert "split at breaking points" in runs[0].message
    diffs = [np.abs(a.x - b.x).max() for a, b in zip(runs[:-1], runs[1:], strict=True)]
    orders = np.log2(np.array(diffs[:-1]) / np.array(diffs[1:]))
    assert orders[-1] >= 3.7 and orders.min() >= 3.0, (diffs, orders)


def test_warmup_command_compiles_the_examples_kernels(capsys):
    """``seqpred-verify warmup`` compiles the kernels of each example (a Lur'e one: the Lur'e kernel's two widths)."""
    import json

    from seqpred_verify.cli import main

    assert main(["warmup", "--only", "linear-scalar", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["example"], r["engine"]) for r in rows] == [("linear-scalar", "lure")] * 2
    # a user's design (module:factory): its traced kernel, which engine="auto" then runs (the chain's kernel is the
    # one test_compiled_engine_matches_numpy_on_benchmark_systems compiles: one compile for both tests)
    spec = "seqpred_verify.control.plain:cubic_chain"
    assert main(["warmup", "--only", spec]) == 0
    assert capsys.readouterr().out.split()[:2] == [spec, "compiled"]
    design = cubic_chain()
    assert fast.traced_kernel_cached(design) and simulate(design, [0.5, 0.0, 0.0], T=1.0).engine == "compiled"


def test_traced_integer_powers_are_products_within_a_few_ulp_of_numpy():
    """A constant integer exponent becomes an integer power in the traced source (numba multiplies it out, no libm
    ``pow`` call); compiled, it agrees with numpy's ``x ** e`` to 1e-15 relative (a few ulp) on seeded inputs of both
    signs, and a non-integer exponent stays a float power."""
    import numba

    from seqpred_verify.integrate.trace import trace

    traced = trace(lambda x: np.stack([x[:, 0] ** 3.0, x[:, 0] ** 5, x[:, 0] ** 2.5], axis=-1), "_p", [(1,)], 3)
    assert "** 3)" in traced.source and "** 5)" in traced.source and "** 2.5)" in traced.source
    space: dict[str, object] = {"np": np}
    exec(traced.source, space)
    run = numba.njit(space["_p"])
    x = np.random.default_rng(7).uniform(-4.0, 4.0, 200)
    x[:100] = np.abs(x[:100])  # 2.5 only on positive inputs (negative ones give NaN in both)
    S = np.empty((4, 200))  # the argument in row 0, the results in rows 1-3, the points on the last axis
    S[0] = x
    assert run(S, 0, 200) == 0  # no sine, so nothing to re-run
    out = S[1:]
    assert np.allclose(out[0], x**3.0, rtol=1e-15, atol=0.0) and np.allclose(out[1], x**5.0, rtol=1e-15, atol=0.0)
    assert np.allclose(out[2, :100], x[:100] ** 2.5, rtol=1e-15, atol=0.0) and np.isnan(out[2, 100:][x[100:] < 0]).all()


def test_traced_sine_falls_back_to_libm_beyond_the_polynomial_range():
    """The 16-lane kernels' traced sine is a polynomial with an exact argument reduction up to 2^20 pi / 2 (about
    1.6e6); the traced function returns how many arguments lie beyond 1e5 (or are not finite), and its ``_libm``
    twin, which the kernel then runs, uses libm's sine. At ``x + 1e9`` (the polynomial's reduction is off by about
    1e-7 there) the twin agrees with numpy to 1e-15 and the count is the number of columns; within the range the
    polynomial agrees to 1e-15 and counts nothing."""
    from seqpred_verify.integrate import _lanes
    from seqpred_verify.integrate.trace import trace

    traced = trace(lambda x, c: np.sin(x[:, :1] + c[:, :1]), "_s", [(1,), (1,)], 1)
    made = _lanes.traced_functions(traced.source, _lanes.LANES, {"np": np}, "test")
    x = np.random.default_rng(3).uniform(-2.0, 2.0, 40)
    for offset, far in ((1e9, 40), (0.5, 0)):
        S = np.stack([x, np.full(40, offset), np.zeros(40)])
        assert made["_s"](S, np.uint64(0), np.uint64(40)) == far
        if far:
            assert np.abs(S[2] - np.sin(x + offset)).max() > 1e-9  # the polynomial alone is not good enough there
            assert made["_s_libm"](S, np.uint64(0), np.uint64(40)) == 0
        assert np.allclose(S[2], np.sin(x + offset), rtol=0.0, atol=1e-15)


@pytest.mark.slow
def test_traced_kernel_runs_libm_beyond_the_polynomial_range():
    """End to end: ``sin(x + 1e9)`` in a user's f, 17 trajectories on the 16-lane traced kernel, against the numpy
    engine to 1e-11 (the polynomial alone would be off by about 1e-7 in the sine)."""
    system = RetardedSystem(f=lambda x, xd, u: -x + 0.3 * np.sin(x + 1e9) + u, n=1, p=1, name="far sine")
    design = state_feedback(system, Controller(lambda x: -x, name="-x"), d=0.2, L_f=1.3, m=2)
    x0 = ConstantHistory(np.linspace(-1.0, 1.0, 17)[:, None])
    a, b = (simulate(design, x0, T=3.0, h=0.01, engine=e) for e in ("compiled", "numpy"))
    assert a.engine == "compiled" and np.abs(a.raw.y - b.raw.y).max() <= 1e-11


_LIMIT = 10.0


def _clipped(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.clip(-x + u, -_LIMIT, _LIMIT)


def test_traced_model_is_cached_by_what_the_functions_read():
    """``traced_model`` traces a design's plain functions once: a second call returns the same model, and a
    change of a module constant the function reads (a clip level that the random probes never reach) gives a
    new trace, so the compiled run keeps matching the numpy engine (1e-12) before and after the change."""
    global _LIMIT
    design = state_feedback(
        RetardedSystem(f=_clipped, n=1, p=1, name="clipped"), Controller(lambda x: -x, name="-x"), d=0.2, L_f=1.0, m=2
    )
    first = fast.traced_model(design)
    assert fast.traced_model(design) is first and "10.0" in first.source
    try:
        for limit in (10.0, 0.5):
            _LIMIT = limit
            a, b = (simulate(design, [3.0], T=2.0, h=0.01, save_dt=0.01, engine=e) for e in ("compiled", "numpy"))
            assert np.abs(a.raw.y - b.raw.y).max() <= 1e-12
            assert (np.abs(np.diff(a.raw.y[0, :, 0])) <= limit * 0.01 * 1.0001).all()  # the clip binds at 0.5
        assert fast.traced_model(design) is not first and "0.5" in fast.traced_model(design).source
    finally:
        _LIMIT = 10.0
