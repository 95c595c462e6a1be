"""Fuzzing of the public API: every call either works or raises InputError (with a message and a fix).

Each public constructor and entry point (``seqpred_verify.__all__``, the certificates, the strategies, the
testing helpers and the counterexample search) is called with arbitrary shapes, dtypes, non-finite
numbers, zero/negative delays and empty batches. A call passes when it returns or raises
:class:`~seqpred_verify.errors.InputError` (or a subclass) whose message names the argument and has a
``Fix:``. Anything else -- an exception from deep inside numpy/scipy/cvxpy -- is a crash. There is no time
limit (no wall-clock assertion in the default suite: performance lives in ``benchmarks/``), and the examples are
derandomised, so CI runs the same calls every time. Misbehaving user functions and histories are the subject of
``tests/test_hostile.py``.

``FIXED`` holds the crashes found earlier by this suite and fixed since, as regression tests. A new crash fails
the fuzz tests: fix it and add its minimal reproducer there.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import seqpred_verify as sv
from seqpred_verify.analysis import fit_envelope
from seqpred_verify.certificates import lipschitz as lp
from seqpred_verify.certificates.halanay import halanay_rate
from seqpred_verify.certificates.spectral import spectral_abscissa
from seqpred_verify.errors import InputError
from seqpred_verify.verify import counterexamples, strategies
from seqpred_verify.verify import gas as testing

FUZZ = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def call(name: str, fn: Callable[..., object], *args: object, **kwargs: object) -> object:
    """Call ``fn``; return its value, or None after a well-formed InputError. Fail on any other exception."""
    try:
        return fn(*args, **kwargs)
    except InputError as exc:
        text = str(exc)
        assert exc.argument and "Fix:" in text and len(text) > 20, f"{name}: uninformative InputError {text!r}"
        return None
    except Exception as exc:  # noqa: BLE001  (the point: anything else is a crash)
        raise AssertionError(f"{name} crashed with {type(exc).__name__}: {exc}") from exc


# ------------------------------------------------------------------------------------------------
# Arbitrary values
# ------------------------------------------------------------------------------------------------

SPECIAL = st.sampled_from(
    [0.0, -0.0, -1.0, 1.0, 0.5, 2.0, 1e-300, 1e300, -1e300, float("nan"), float("inf"), -float("inf")]
)
NUMBERS = st.one_of(SPECIAL, st.integers(-3, 5), st.floats(-10, 10), st.booleans())
DTYPES = st.sampled_from([np.float64, np.int64, np.bool_, np.complex128, np.float32])


def arrays(max_dims: int = 3, max_side: int = 3) -> st.SearchStrategy[np.ndarray]:
    """Arrays of any small shape (including empty and 0-d), several dtypes, non-finite entries."""
    return DTYPES.flatmap(
        lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=max_side))
    )


JUNK = st.one_of(
    NUMBERS,
    arrays(),
    st.none(),
    st.text(max_size=3),
    st.lists(NUMBERS, max_size=3),
    st.lists(st.lists(NUMBERS, max_size=2), max_size=2),
)
SMALL_T = st.one_of(SPECIAL.filter(lambda v: v != 1e300), st.floats(-1.0, 2.0))  # no astronomically long runs


def matrices(n: int) -> st.SearchStrategy[object]:
    """Mostly (n, n) arrays, sometimes other shapes or junk."""
    return st.one_of(hnp.arrays(np.float64, (n, n), elements=st.floats(-2, 2)), arrays(), JUNK)


MODERATE = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([float("nan"), float("inf"), -float("inf")]))
"""Entries for the spectral abscissa: moderate or non-finite (huge entries are the slow case in SLOW)."""


def moderate_matrices(n: int) -> st.SearchStrategy[object]:
    """(n, n) or other small shapes with moderate or non-finite entries, or junk without huge numbers."""
    shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3)
    return st.one_of(
        hnp.arrays(np.float64, (n, n), elements=MODERATE),
        hnp.arrays(np.float64, shapes, elements=MODERATE),
        st.none(),
        st.text(max_size=2),
        st.lists(MODERATE, max_size=3),
    )


# ------------------------------------------------------------------------------------------------
# Histories
# ------------------------------------------------------------------------------------------------


@FUZZ
@given(value=JUNK, times=JUNK, values=JUNK, mean=JUNK, cos=JUNK, sin=JUNK, period=NUMBERS, coeffs=JUNK, s=JUNK)
def test_fuzz_histories(value, times, values, mean, cos, sin, period, coeffs, s) -> None:
    built = [
        call("ConstantHistory", sv.ConstantHistory, value),
        call("PiecewiseLinearHistory", sv.PiecewiseLinearHistory, times, values),
        call("FourierHistory", sv.FourierHistory, mean, cos, sin, period),
        call("PolynomialHistory", sv.PolynomialHistory, coeffs),
    ]
    for hist in built:
        if hist is not None:
            out = call("History.__call__", hist, s)
            if out is not None:
                assert out.shape[0] == hist.batch and out.shape[2] == hist.n


@FUZZ
@given(batch=NUMBERS, n=NUMBERS, ret=arrays())
def test_fuzz_callable_history(batch, n, ret) -> None:
    hist = call("CallableHistory", sv.CallableHistory, lambda s: ret, batch, n)
    if hist is not None:
        call("CallableHistory", hist, np.linspace(-1.0, 0.0, 3))


@FUZZ
@given(shapes=st.lists(st.tuples(st.integers(0, 3), st.integers(1, 3)), min_size=0, max_size=3))
def test_fuzz_stack_and_concat(shapes) -> None:
    parts = [sv.ConstantHistory(np.ones((b, n))) if b else sv.ConstantHistory(np.ones(n)) for b, n in shapes]
    call("stack_histories", sv.stack_histories, parts)
    call("concat_histories", sv.concat_histories, parts)


# ------------------------------------------------------------------------------------------------
# Systems, controllers, observers, designs, bounds
# ------------------------------------------------------------------------------------------------


@FUZZ
@given(
    A0=matrices(2),
    B=JUNK,
    delay=NUMBERS,
    A1=matrices(2),
    E=JUNK,
    C0=JUNK,
    H=JUNK,
    phi=st.sampled_from([(), sv.SIN, (sv.TANH, sv.SAT)]),
)
def test_fuzz_lure_system(A0, B, delay, A1, E, C0, H, phi) -> None:
    system = call("lure_system", sv.lure_system, A0, B, delayed=[(delay, A1)], E=E, C0=C0, phi=phi, H=H)
    if system is not None:
        out = system.f(np.zeros((2, system.n)), np.zeros((2, system.k, system.n)), np.zeros((2, system.p)))
        np.testing.assert_array_equal(out, 0.0)


@FUZZ
@given(n=NUMBERS, p=NUMBERS, delays=JUNK, q=NUMBERS, out_shape=st.sampled_from(["ok", "wrong", "nan"]))
def test_fuzz_retarded_system(n, p, delays, q, out_shape) -> None:
    def f(x, xd, u):
        if out_shape == "wrong":
            return x[..., :1]
        return x * np.nan if out_shape == "nan" else -x

    call("RetardedSystem", sv.RetardedSystem, f, n, p, delays=delays)
    call("RetardedSystem", sv.RetardedSystem, f, n, p, delays=delays, h=lambda x: x[..., :1], q=q)


@FUZZ
@given(
    lo=NUMBERS,
    hi=NUMBERS,
    func=st.sampled_from([np.sin, np.tanh, lambda v: 2 * v, lambda v: v + 1, lambda v: np.zeros(3)]),
)
def test_fuzz_nonlinearity(lo, hi, func) -> None:
    call("Nonlinearity", sv.Nonlinearity, "phi", func, lo, hi)


S1 = sv.get_example("pendulum-s1").design
O1 = sv.get_example("pendulum-o1").design


@FUZZ
@given(K=JUNK, L=JUNK)
def test_fuzz_controllers_and_observers(K, L) -> None:
    ctrl = call("linear_controller", sv.linear_controller, K)
    if ctrl is not None:
        call("state_feedback", sv.state_feedback, S1.system, ctrl, d=1.0, L_f=1.0, m=2)
    call("luenberger", sv.luenberger, S1.system, L)


@FUZZ
@given(
    d=NUMBERS,
    L_f=NUMBERS,
    m=st.one_of(st.none(), NUMBERS),
    eps=st.one_of(st.none(), NUMBERS),
    gain=st.one_of(st.none(), NUMBERS),
    require=st.sampled_from([None, "stated", "corrected", "bogus"]),
    basis=st.sampled_from(["stated", "corrected", "bogus"]),
)
def test_fuzz_state_feedback(d, L_f, m, eps, gain, require, basis) -> None:
    design = call(
        "state_feedback",
        sv.state_feedback,
        S1.system,
        S1.controller,
        d=d,
        L_f=L_f,
        m=m,
        eps=eps,
        gain=gain,
        require=require,
        basis=basis,
    )
    if design is not None:
        assert design.m >= 1 and design.gain == pytest.approx(design.L_f + design.eps)


@FUZZ
@given(
    d=NUMBERS,
    tau=NUMBERS,
    L_F=NUMBERS,
    L_h=NUMBERS,
    m=st.one_of(st.none(), NUMBERS),
    eps=st.one_of(st.none(), NUMBERS),
    basis=st.sampled_from(["stated", "corrected", "bogus"]),
)
def test_fuzz_output_feedback(d, tau, L_F, L_h, m, eps, basis) -> None:
    call(
        "output_feedback",
        sv.output_feedback,
        O1.system,
        O1.controller,
        O1.observer,
        d=d,
        tau=tau,
        L_F=L_F,
        L_h=L_h,
        m=m,
        eps=eps,
        basis=basis,
    )


@FUZZ
@given(a=NUMBERS, b=NUMBERS, eps=NUMBERS, d=NUMBERS, tau=NUMBERS, m=NUMBERS)
def test_fuzz_bounds(a, b, eps, d, tau, m) -> None:
    call("state_bounds", sv.state_bounds, a, eps, d, m)
    call("output_bounds", sv.output_bounds, a, b, eps, d, tau, m)


@FUZZ
@given(name=JUNK, verdict=st.one_of(st.sampled_from(["holds", "violated", "inconclusive"]), JUNK))
def test_fuzz_get_example_and_check(name, verdict) -> None:
    call("get_example", sv.get_example, name)
    call("Check", sv.Check, "id", verdict, "message")


# ------------------------------------------------------------------------------------------------
# Simulation and the solver
# ------------------------------------------------------------------------------------------------


@FUZZ
@given(
    x=JUNK,
    z=JUNK,
    T=SMALL_T,
    h_max=st.one_of(st.just(0.05), NUMBERS),
    save_dt=st.one_of(st.just(0.1), NUMBERS),
    threshold=st.one_of(st.just(1e8), NUMBERS),
)
def test_fuzz_simulate(x, z, T, h_max, save_dt, threshold) -> None:
    res = call("simulate", sv.simulate, S1, x, z, T=T, h_max=h_max, save_dt=save_dt, blowup_threshold=threshold)
    if res is not None:
        assert res.x.shape[0] == res.z.shape[0] and res.t[-1] >= min(float(T), res.t[-1])


@FUZZ
@given(x=JUNK, d=NUMBERS, T=SMALL_T)
def test_fuzz_simulate_no_predictor(x, d, T) -> None:
    call("simulate_no_predictor", sv.simulate_no_predictor, S1.system, S1.controller, x, d=d, T=T, h_max=0.05)


@FUZZ
@given(delays=JUNK, components=st.one_of(st.none(), st.builds(slice, st.integers(-3, 3), st.integers(-3, 3)), JUNK))
def test_fuzz_lag(delays, components) -> None:
    call("Lag", sv.Lag, delays, components)


@FUZZ
@given(
    t_end=SMALL_T,
    delay=st.one_of(st.just(0.5), NUMBERS),
    h=st.one_of(st.none(), NUMBERS),
    save_every=st.one_of(st.just(1), NUMBERS),
    start=st.integers(-2, 3),
    stop=st.integers(-2, 3),
    ret=st.sampled_from(["ok", "list", "shape"]),
)
def test_fuzz_solve_dde(t_end, delay, h, save_every, start, stop, ret) -> None:
    def rhs(t, y, lagged, started):
        if ret == "list":
            return [0.0]
        return -y[:, :1] if ret == "shape" else -y

    lag = call("Lag", sv.Lag, (delay,), slice(start, stop))
    if lag is not None:
        call(
            "solve_dde",
            sv.solve_dde,
            rhs,
            sv.ConstantHistory([1.0, 2.0]),
            t_end,
            [lag],
            h=h,
            h_max=0.05,
            save_every=save_every,
        )


# ------------------------------------------------------------------------------------------------
# Certificates, analysis, strategies, testing helpers, counterexamples
# ------------------------------------------------------------------------------------------------


@FUZZ
@given(a=st.one_of(NUMBERS, arrays(2, 2)), b=st.one_of(NUMBERS, arrays(2, 2)), delay=st.one_of(NUMBERS, arrays(2, 2)))
def test_fuzz_halanay_rate(a, b, delay) -> None:
    rate = call("halanay_rate", halanay_rate, a, b, delay)
    if rate is not None:
        assert np.all((np.asarray(rate) > 0) & (np.asarray(rate) <= np.asarray(a, dtype=float)))


@FUZZ
@given(
    A0=moderate_matrices(2),
    tau=NUMBERS,
    A1=moderate_matrices(2),
    N=st.one_of(st.none(), NUMBERS),
    tol=st.one_of(st.just(1e-10), NUMBERS),
)
def test_fuzz_spectral_abscissa(A0, tau, A1, N, tol) -> None:
    call("spectral_abscissa", spectral_abscissa, A0, [(tau, A1)], N=N, tol=tol)
    call("spectral_abscissa", spectral_abscissa, A0)


@FUZZ
@given(
    M=arrays(3, 3),
    extra=arrays(2, 3),
    scale=NUMBERS,
    n=NUMBERS,
    k=NUMBERS,
    variant=st.sampled_from(["full", "state", "observer", "output", "bogus"]),
)
def test_fuzz_lipschitz(M, extra, scale, n, k, variant) -> None:
    call("lipschitz_exact_linear", lp.lipschitz_exact_linear, M, [extra])
    call(
        "lipschitz_lower",
        lp.lipschitz_lower,
        lambda x, *rest: 2.0 * x,
        n=n,
        k=k,
        p=1,
        variant=variant,
        scale=scale,
        n_samples=64,
        n_starts=1,
        maxiter=20,
    )


@settings(FUZZ, max_examples=15)
@given(
    A=arrays(3, 2),
    C=arrays(3, 2),
    E=arrays(2, 2),
    B=st.one_of(st.none(), arrays(2, 2)),
    alpha=arrays(1, 2),
    beta=arrays(1, 2),
    variant=st.sampled_from(["full", "state", "observer", "bogus"]),
)
def test_fuzz_lipschitz_structured(A, C, E, B, alpha, beta, variant) -> None:
    call("lipschitz_sdp", lp.lipschitz_sdp, A, C, E, B, alpha, beta, variant=variant)
    call("lipschitz_exact_structured", lp.lipschitz_exact_structured, A, C, E, B, alpha, beta, variant=variant)


@FUZZ
@given(t=JUNK, norm=JUNK, floor=st.one_of(st.none(), NUMBERS), t_min=NUMBERS)
def test_fuzz_fit_envelope(t, norm, floor, t_min) -> None:
    call("fit_envelope", fit_envelope, t, norm, floor=floor, t_min=t_min)


@FUZZ
@given(
    n=NUMBERS,
    r=NUMBERS,
    batch=NUMBERS,
    kind=st.one_of(st.sampled_from(strategies.HISTORY_KINDS), JUNK),
    amplitude=NUMBERS,
    low=NUMBERS,
)
def test_fuzz_strategy_factories(n, r, batch, kind, amplitude, low) -> None:
    call(
        "histories", strategies.histories, n=n, r=r, batch=batch, kind=kind, max_amplitude=amplitude, min_amplitude=low
    )
    call("lipschitz_linear_systems", strategies.lipschitz_linear_systems, n=n, L=amplitude, k_delays=batch)
    call("structured_systems", strategies.structured_systems, n=n, r=batch, max_entry=amplitude)
    call("designs", strategies.designs, m=n, d_range=(low, amplitude))


@settings(FUZZ, max_examples=15)
@given(T=SMALL_T, final_ratio=NUMBERS, min_rate=NUMBERS, t_min=st.one_of(st.none(), NUMBERS), x=JUNK)
def test_fuzz_gas_evidence(T, final_ratio, min_rate, t_min, x) -> None:
    call(
        "gas_evidence",
        testing.gas_evidence,
        S1,
        x,
        0.0,
        T=T,
        final_ratio=final_ratio,
        min_rate=min_rate,
        t_min=t_min,
        h_max=0.05,
    )


@settings(FUZZ, max_examples=15)
@given(
    theorem=st.one_of(st.sampled_from(counterexamples.THEOREMS), JUNK),
    trials=NUMBERS,
    seed=NUMBERS,
    bound=st.sampled_from(["stated", "corrected", "bogus"]),
)
def test_fuzz_counterexample_search(theorem, trials, seed, bound) -> None:
    small = trials if not isinstance(trials, (int, float)) or not np.isfinite(trials) or trials < 3 else 3
    call("search", counterexamples.search, theorem, trials=small, refine=1, starts=1, seed=seed, bound=bound)


# ------------------------------------------------------------------------------------------------
# The crashes found (fixed, as regressions) and the known slow calls (xfail until fixed)
# ------------------------------------------------------------------------------------------------

FIXED: list[tuple[str, Callable[[], object]]] = [
    (
        "get_example(['a']) -> TypeError: unhashable type (examples.py, `name not in EXAMPLES`)",
        lambda: sv.get_example(["a"]),
    ),
    (
        "Check('x', 'maybe', 'm') -> plain ValueError, not InputError (verdict.py __post_init__)",
        lambda: sv.Check("x", "maybe", "m"),
    ),
    (
        "CallableHistory(3, 1, 1)(np.zeros(2)) -> TypeError: 'int' object is not callable (func unchecked)",
        lambda: sv.CallableHistory(3, 1, 1)(np.zeros(2)),
    ),
    (
        "stack_histories([1, 2]) -> AttributeError: 'int' object has no attribute 'n'",
        lambda: sv.stack_histories([1, 2]),
    ),
    (
        "concat_histories([1, 2]) -> AttributeError: 'int' object has no attribute 'batch'",
        lambda: sv.concat_histories([1, 2]),
    ),
    ("Lag('ab') -> ValueError: could not convert string to float (solver.py Lag.__post_init__)", lambda: sv.Lag("ab")),
    (
        "Lag([[1.0, 2.0]]) -> TypeError: only 0-dimensional arrays can be converted to Python scalars",
        lambda: sv.Lag([[1.0, 2.0]]),
    ),
    (
        "state_feedback(..., basis='foo') with m=None -> StopIteration (design.py, next(...) on the bounds)",
        lambda: sv.state_feedback(S1.system, S1.controller, d=1.0, L_f=1.0, basis="foo"),
    ),
    (
        "output_feedback(..., basis='foo') with m=None -> StopIteration",
        lambda: sv.output_feedback(
            O1.system, O1.controller, O1.observer, d=1.0, tau=1.0, L_F=1.0, L_h=1.0, basis="foo"
        ),
    ),
    (
        "state_feedback('sys', ...) -> AttributeError: 'str' object has no attribute 'n' (system unchecked)",
        lambda: sv.state_feedback("sys", S1.controller, d=1.0, L_f=1.0, m=2),
    ),
    ("luenberger('s', [1.0]) -> AttributeError: 'str' object has no attribute 'h'", lambda: sv.luenberger("s", [1.0])),
    (
        "state_bounds(1.0, 0.5, 1.0, 'a') -> TypeError: '>' not supported (m unchecked in theorems.py)",
        lambda: sv.state_bounds(1.0, 0.5, 1.0, "a"),
    ),
    (
        "state_bounds(1e300, 0.5, 1e300, 1) -> OverflowError: cannot convert float infinity to integer (m_min)",
        lambda: sv.state_bounds(1e300, 0.5, 1e300, 1),
    ),
    (
        "output_bounds(1e200, 1e200, 0.5, 1.0, 1.0, 3) -> OverflowError (m_min = floor(inf) + 1)",
        lambda: sv.output_bounds(1e200, 1e200, 0.5, 1.0, 1.0, 3),
    ),
    (
        "lure_system(I, B, delayed=[(1.0,)]) -> ValueError: not enough values to unpack (system.py)",
        lambda: sv.lure_system(np.eye(2), np.ones((2, 1)), delayed=[(1.0,)]),
    ),
    (
        "lure_system(I, B, delayed=[1.0]) -> TypeError: cannot unpack non-iterable float object",
        lambda: sv.lure_system(np.eye(2), np.ones((2, 1)), delayed=[1.0]),
    ),
    (
        "Nonlinearity('x', 3, 0.0, 1.0) -> TypeError: 'int' object is not callable (func unchecked)",
        lambda: sv.Nonlinearity("x", 3, 0.0, 1.0),
    ),
    (
        "Nonlinearity('x', np.sin, 'a', 1.0) -> TypeError: ufunc 'isfinite' not supported (slopes unchecked)",
        lambda: sv.Nonlinearity("x", np.sin, "a", 1.0),
    ),
    (
        "simulate(S1, [1, 0], T=1e15) -> MemoryError allocating (1, 2e16, 10) (no bound on T / h)",
        lambda: sv.simulate(S1, [1.0, 0.0], T=1e15),
    ),
    (
        "simulate(S1, [1, 0], T=1, h_max=1e-13) -> MemoryError in aligned_step's np.arange(n0, 64 n0)",
        lambda: sv.simulate(S1, [1.0, 0.0], T=1.0, h_max=1e-13),
    ),
    (
        "simulate(S1, [1, 0], T=1, h_max=1e-300) -> ValueError: Maximum allowed size exceeded (aligned_step)",
        lambda: sv.simulate(S1, [1.0, 0.0], T=1.0, h_max=1e-300),
    ),
    (
        "simulate_no_predictor(system, alpha, [1, 0], d=1e-300, T=1) -> ValueError: Maximum allowed dimension "
        "exceeded (h = d, then np.empty of T / h steps)",
        lambda: sv.simulate_no_predictor(S1.system, S1.controller, [1.0, 0.0], d=1e-300, T=1.0),
    ),
    (
        "simulate_no_predictor('s', ...) -> AttributeError: 'str' object has no attribute 'n'",
        lambda: sv.simulate_no_predictor("s", S1.controller, [1.0, 0.0], d=1.0, T=1.0),
    ),
    (
        "simulate_no_predictor(system, 'c', ...) -> TypeError: 'str' object is not callable (controller unchecked)",
        lambda: sv.simulate_no_predictor(S1.system, "c", [1.0, 0.0], d=1.0, T=1.0),
    ),
    (
        "solve_dde(None, hist, 1.0) -> TypeError: 'NoneType' object is not callable (rhs unchecked)",
        lambda: sv.solve_dde(None, sv.ConstantHistory([1.0]), 1.0),
    ),
    (
        "solve_dde(rhs, hist, 1.0, lags=3) -> TypeError: 'int' object is not iterable",
        lambda: sv.solve_dde(lambda t, y, lagged, started: -y, sv.ConstantHistory([1.0]), 1.0, 3),
    ),
    (
        "solve_dde(rhs, hist, 1e15) -> MemoryError (no bound on t_end / h)",
        lambda: sv.solve_dde(lambda t, y, lagged, started: -y, sv.ConstantHistory([1.0]), 1e15),
    ),
    (
        "spectral_abscissa(np.zeros((0, 0))) -> ValueError: max() arg is an empty sequence (spectral.py)",
        lambda: spectral_abscissa(np.zeros((0, 0))),
    ),
    (
        "lipschitz_sdp(1e300 * ones((1,1,1)), ones((1,1,1)), ones((1,1)), None, [0], [1]) -> OverflowError",
        lambda: lp.lipschitz_sdp(np.full((1, 1, 1), 1e300), np.ones((1, 1, 1)), np.ones((1, 1)), None, [0.0], [1.0]),
    ),
    (
        "lipschitz_exact_linear(np.full((2, 2, 2), 1e300)) -> LinAlgError: Eigenvalues did not converge",
        lambda: lp.lipschitz_exact_linear(np.full((2, 2, 2), 1e300)),
    ),
    (
        "lipschitz_bounds(..., phi=3) -> TypeError: 'int' object is not callable (phi unchecked)",
        lambda: lp.lipschitz_bounds(np.ones((1, 1, 1)), np.ones((1, 1, 1)), np.ones((1, 1)), None, [0.0], [1.0], phi=3),
    ),
    (
        "ConstantHistory([1.0])('') -> ValueError: could not convert string to float (History.__call__, s unchecked)",
        lambda: sv.ConstantHistory([1.0])(""),
    ),
    (
        "CallableHistory(lambda s: (1+1j) * ones((1, len(s), 1)), 1, 1)(zeros(2)) -> returns the real part with "
        "only a ComplexWarning (history.py; as_array rejects complex input elsewhere)",
        lambda: sv.CallableHistory(lambda s: (1 + 1j) * np.ones((1, s.size, 1)), 1, 1)(np.zeros(2)),
    ),
    (
        "simulate(S1, np.zeros((0, 2)), T=1) (empty batch) -> ValueError: cannot reshape array of size 0 "
        "(closedloop.py)",
        lambda: sv.simulate(S1, np.zeros((0, 2)), T=1.0),
    ),
    (
        "ConstantHistory([[1.0], [1.0, 2.0]]) (ragged) -> ValueError: inhomogeneous shape, from np.iscomplexobj "
        "in _validate.as_array, which runs before its try (every array argument of the package)",
        lambda: sv.ConstantHistory([[1.0], [1.0, 2.0]]),
    ),
    (
        "RetardedSystem(f, 1, 1e300) -> ValueError: Maximum allowed dimension exceeded (positive_int accepts any "
        "integral float; the probe allocates (3, p))",
        lambda: sv.RetardedSystem(lambda x, xd, u: x, 1, 1e300),
    ),
    (
        "Check('x', np.array([]), 'm') -> ValueError: truth value of an empty array is ambiguous (verdict.py; "
        "likewise np.array([0., 0.]))",
        lambda: sv.Check("x", np.array([]), "m"),
    ),
    (
        "simulate_no_predictor(system, alpha, [1, 0], d=1e13, T=1) -> MemoryError: 14 PiB in the solver's "
        "history ring (the step limit counts steps, not the delay's slots)",
        lambda: sv.simulate_no_predictor(S1.system, S1.controller, [1.0, 0.0], d=1e13, T=1.0),
    ),
    (
        "solve_dde(rhs, hist, 1.0, [Lag((1e300,))], h=1.0) -> ValueError: Maximum allowed size exceeded (history "
        "ring of 2 K + 3 slots for a delay of K = 1e300 steps)",
        lambda: sv.solve_dde(
            lambda t, y, lagged, started: -y, sv.ConstantHistory([1.0]), 1.0, [sv.Lag((1e300,))], h=1.0
        ),
    ),
    (
        "spectral_abscissa(1, [(1, 1)], N=10**6) -> MemoryError: 7 TiB collocation matrix (N unbounded)",
        lambda: spectral_abscissa(np.eye(1), [(1.0, np.eye(1))], N=10**6),
    ),
    (
        "spectral_abscissa(1, [(1, 1)], N=1e300) -> ValueError: Maximum allowed size exceeded",
        lambda: spectral_abscissa(np.eye(1), [(1.0, np.eye(1))], N=1e300),
    ),
    (
        "simulate(S1, [1, 0], T=1, h=0.0) -> ZeroDivisionError: float division by zero (h unchecked; issue #18 "
        "item 10, h/engine)",
        lambda: sv.simulate(S1, [1.0, 0.0], T=1.0, h=0.0),
    ),
]
"""Crashes found by this suite and since fixed: each reproducer now raises InputError (regressions)."""


SLOW: list[tuple[str, Callable[[], object]]] = [
    (
        "spectral_abscissa(-1e100, [(1.7374734562734755, -1e100)]) -> 6-40 s (doubles N to 2048, slower under "
        "load), then converged=False with abscissa 1.07e6; with -1e300: abscissa +1.6e-156 (entries not scaled)",
        lambda: spectral_abscissa(-1e100, [(1.7374734562734755, -1e100)]),
    ),
]
"""Calls that do not crash but take seconds to tens of seconds (the Chebyshev degree doubles to 2048) without a
converged answer."""


@pytest.mark.slow
@pytest.mark.parametrize(
    "reproducer",
    [
        pytest.param(fn, id=text.split(" -> ")[0], marks=pytest.mark.xfail(strict=True, reason=text))
        for text, fn in SLOW
    ],
)
def test_known_slow_call_converges_at_a_small_degree(reproducer: Callable[[], object]) -> None:
    """Once fixed: a converged result at Chebyshev degree <= 256 (the work, not the wall clock), or InputError
    (until then: xfail, strict; slow)."""
    result = call("slow call", reproducer)
    assert result is None or (result.converged and result.N <= 256)


def test_fuzzing_is_untimed_and_deterministic() -> None:
    """Issue #18 item 12: a 5 s deadline failed the default suite under load; CI must replay the same examples."""
    assert FUZZ.deadline is None and FUZZ.derandomize
    assert FIXED and SLOW  # no test parametrised over an empty list (it is always skipped)


@pytest.mark.parametrize("reproducer", [pytest.param(fn, id=text.split(" -> ")[0]) for text, fn in FIXED])
def test_fixed_crash_raises_input_error(reproducer: Callable[[], object]) -> None:
    """Regression: each crash found earlier now raises a well-formed InputError."""
    assert call("fixed crash", reproducer) is None
