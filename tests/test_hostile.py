"""The standing hostile suite: misbehaving user functions and histories through the public API.

A user's ``f``, controller ``alpha`` or history function misbehaves from a drawn call on: it returns another
dtype (ints, float32, complex, objects, a list), a shape that depends on the batch, it mutates its inputs in
place, raises, or returns non-finite values. They go through :func:`seqpred_verify.simulate`,
:func:`~seqpred_verify.check_assumptions`, :func:`~seqpred_verify.run_sweep` and the strategies (which draw
the histories). The oracle:

* an error is either documented (a :class:`~seqpred_verify.errors.SeqpredError`) or the user's own (raised in
  the user's function: :class:`UserBug`, or numpy's error on the user's own line), never another exception
  from inside the package (a *crash*);
* a result equals the result of the same computation with the well-behaved function (the clean twin: the
  same values as float64, no mutation, no exception) -- only a non-finite value may instead show up as a
  blown-up trajectory;
* a verdict is never false: each check of ``check_assumptions`` says what the clean twin's says, or
  ``inconclusive``; a sweep's point is ``holds`` only for an exactly stable loop and ``violated`` only for an
  exactly unstable one (spectral abscissa of the linearised loop), or ``inconclusive``;
* nothing is lost: the points a sweep finished before an error stay in its results file, which stays valid.

Every defect this suite found is fixed; each has its minimal reproducer in :data:`FIXED`, a plain test. A new
defect fails the properties: fix it and add its reproducer there.

Profiles: the default suite runs each property on a fixed set of examples (``derandomize=True``); the slow set
(``-m slow``) runs each again on random examples, 10x as many. ``SEQPRED_HOSTILE_TALLY=path`` writes the count
of outcomes (cases, errors by class, crashes, false verdicts, lost records) to ``path`` as JSON at the end.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import seqpred_verify as sv
from seqpred_verify.certificates import spectral_abscissa
from seqpred_verify.control.examples import linear_scalar_system
from seqpred_verify.errors import InputError, SeqpredError
from seqpred_verify.verify import strategies
from seqpred_verify.verify.sweep import SweepSpec, load_records

FAST = settings(
    deadline=None,
    derandomize=True,
    database=None,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a failure prints its (small) example at once
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much],
)
LONG = settings(FAST, derandomize=False, print_blob=True)
TALLY: collections.Counter[str] = collections.Counter()


class UserBug(Exception):
    """Raised by a misbehaving user function on purpose."""


# ------------------------------------------------------------------------------------------------ misbehaviour

DTYPES = ("int64", "float32", "complex-real", "complex", "object", "list")
SHAPES = ("first", "extra", "squeeze", "transpose", "flat")
MUTATIONS = ("first", "all", "last")  # which positional argument the function writes into
NONFINITE = ("nan", "inf", "-inf", "one-nan")


@dataclasses.dataclass(frozen=True)
class Misbehaviour:
    """What a user function does wrong, from its ``at``-th call on (once, for ``raise`` and ``nonfinite``)."""

    kind: str  # "dtype", "shape", "mutate", "raise", "nonfinite"
    detail: str
    at: int
    fired: list[int] = dataclasses.field(default_factory=list, compare=False, repr=False)  # calls that misbehaved

    def applies(self, call: int) -> bool:
        return call == self.at if self.kind in ("raise", "nonfinite") else call >= self.at

    def misbehave(self, out: np.ndarray, call: int, clean: bool, written: tuple[Any, ...], spoilt: Any) -> Any:
        """``out`` as this misbehaviour returns it at call number ``call``, or (``clean``) its float64 twin.

        ``written`` are the inputs a "mutate" writes into, ``spoilt`` the mask of the one value a "one-nan" spoils.
        """
        if not self.applies(call):
            return out
        if not clean:
            self.fired.append(call)
        if self.kind == "dtype":
            return _dtype(out, self.detail, clean)
        if clean:
            return out
        if self.kind == "shape":
            return _shape(out, self.detail)
        if self.kind == "mutate":
            for a in written:
                if isinstance(a, np.ndarray):
                    a *= 0.5
            return out
        if self.kind == "raise":
            raise UserBug(f"call {call}")
        value = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf, "one-nan": np.nan}[self.detail]
        if self.detail == "one-nan":
            return np.where(spoilt, value, out)
        with np.errstate(invalid="ignore"):  # inf * 0
            return out * value

    def wrap(self, func: Callable[..., Any], clean: bool) -> Callable[..., Any]:
        """The misbehaving function, or (``clean``) its well-behaved twin: the same values as float64."""
        calls = [0]
        mis = self

        def user_function(*args: Any) -> Any:
            calls[0] += 1
            out = np.asarray(func(*args), dtype=float)
            written = {"first": args[:1], "all": args, "last": args[-1:]}.get(mis.detail, ())
            last = np.arange(out.size).reshape(out.shape) == out.size - 1
            return mis.misbehave(out, calls[0], clean, written, last)

        return user_function


def _dtype(out: np.ndarray, detail: str, clean: bool) -> Any:
    if detail == "int64":
        cast = out.astype(np.int64)
        return cast.astype(float) if clean else cast
    if detail == "float32":
        cast = out.astype(np.float32)
        return cast.astype(float) if clean else cast
    if detail == "complex-real":
        return out if clean else out.astype(complex)
    if detail == "complex":
        return out if clean else out + 0.1j  # no real twin: only an error is right
    if detail == "object":
        return out if clean else out.astype(object)
    return out if clean else out.tolist()


def _shape(out: np.ndarray, detail: str) -> Any:
    if detail == "first":
        return out[0] if out.ndim >= 2 else out  # the first member's value, whatever the batch
    if detail == "extra":
        return np.concatenate([out, out], axis=-1)
    if detail == "squeeze":
        return out.squeeze()
    if detail == "transpose":
        return out.T
    return out.ravel()


MISBEHAVIOURS = st.one_of(
    st.builds(Misbehaviour, st.just("dtype"), st.sampled_from(DTYPES), st.integers(1, 40)),
    st.builds(Misbehaviour, st.just("shape"), st.sampled_from(SHAPES), st.integers(1, 40)),
    st.builds(Misbehaviour, st.just("mutate"), st.sampled_from(MUTATIONS), st.integers(1, 40)),
    st.builds(Misbehaviour, st.just("raise"), st.just("UserBug"), st.integers(1, 200)),
    st.builds(Misbehaviour, st.just("nonfinite"), st.sampled_from(NONFINITE), st.integers(1, 200)),
)


# ------------------------------------------------------------------------------------------------ the designs

BASE = linear_scalar_system()  # x' = x + 0.5 u(t - d): e' = e - 2 e(t - d/m) exactly (Hayes: stable iff d/m < 0.6046)


def _f(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    return x + 0.5 * u


def _alpha(x: np.ndarray) -> np.ndarray:
    return -4.0 * x


def design(target: str, mis: Misbehaviour | None, clean: bool, *, d: float = 1.0, m: int = 2) -> sv.StateFeedbackDesign:
    """linear-scalar as a plain RetardedSystem whose ``f`` or ``alpha`` misbehaves (``mis``)."""
    f = mis.wrap(_f, clean) if mis is not None and target == "f" else _f
    alpha = mis.wrap(_alpha, clean) if mis is not None and target == "alpha" else _alpha
    system = sv.RetardedSystem(f, 1, 1, name="hostile")
    return sv.state_feedback(system, sv.Controller(alpha, name="alpha"), d=d, L_f=1.0, eps=1.0, m=m)


def exactly_stable(d: float, m: int) -> bool:
    """The truth for linear-scalar: the plant loop x' = -x and the stages e' = e - 2 e(t - d/m)."""
    return spectral_abscissa([[1.0]], delayed=[(d / m, [[-2.0]])]).abscissa < 0


# ------------------------------------------------------------------------------------------------ the oracle


def _user_frame(exc: BaseException) -> bool:
    """The exception was raised on a line of a user function (the innermost Python frame is one)."""
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last, tb = tb, tb.tb_next
    return last is not None and last.tb_frame.f_code.co_name in ("user_function", "history_function", "misbehave")


def outcome(api: str, call: Callable[[], Any]) -> tuple[str, Any]:
    """``("result", value)``, ``("error", exc)`` (documented), ``("user", exc)``; anything else fails the test."""
    TALLY[f"{api}: cases"] += 1
    try:
        value = call()
    except SeqpredError as exc:
        TALLY[f"{api}: error {type(exc).__name__}"] += 1
        return "error", exc
    except Exception as exc:  # noqa: BLE001  (the point: anything not documented is a crash)
        if isinstance(exc, UserBug) or _user_frame(exc):
            TALLY[f"{api}: user's own {type(exc).__name__}"] += 1
            return "user", exc
        TALLY[f"{api}: CRASH {type(exc).__name__}"] += 1
        raise AssertionError(f"{api} crashed outside seqpred_verify.errors: {type(exc).__name__}: {exc}") from exc
    TALLY[f"{api}: results"] += 1
    return "result", value


def false_result(api: str, detail: str) -> None:
    TALLY[f"{api}: FALSE RESULT"] += 1
    raise AssertionError(f"{api}: a wrong result was returned: {detail}")


def _same(a: sv.ClosedLoopResult, b: sv.ClosedLoopResult, mis: Misbehaviour | None = None) -> bool:
    """Equal trajectories; to float32 accuracy when the function returned float32 (its increments are summed in
    float32 by numpy's promotion rules, so the last digits differ from the float64 twin's)."""
    tol = 1e-5 if mis is not None and mis.detail == "float32" else 1e-12
    return (
        a.x.shape == b.x.shape
        and np.allclose(a.x, b.x, rtol=tol, atol=tol, equal_nan=True)
        and np.allclose(a.z, b.z, rtol=tol, atol=tol, equal_nan=True)
    )


# ------------------------------------------------------------------------------------------------ known defects


def _simulates_like_its_twin(target: str, mis: Misbehaviour, batch: int = 1) -> Callable[[], object]:
    """Reproducer: an InputError, or the clean twin's trajectory."""

    def reproducer() -> object:
        x = np.linspace(0.3, 1.0, batch)[:, None]
        try:
            hostile = sv.simulate(design(target, mis, False), x, 0.2, T=2.0, h_max=0.05)
        except SeqpredError:
            return None
        assert not (mis.detail == "complex" and mis.fired), "complex values were accepted"
        assert _same(hostile, sv.simulate(design(target, mis, True), x, 0.2, T=2.0, h_max=0.05), mis), "a wrong result"
        return hostile

    return reproducer


def _linearises_or_refuses() -> object:
    """Reproducer: the sweep's linearisation of an f whose output has an extra column raises an InputError naming
    ``f``, the shape it returned and the shape expected."""
    from seqpred_verify.analysis.stages import exact_plant_rate

    with pytest.raises(InputError) as info:
        exact_plant_rate(design("f", Misbehaviour("shape", "extra", 2), False))  # call 1: the system's probe
    assert info.value.argument == "f" and "shape (2, 1)" in str(info.value) and "shape (2, 2)" in str(info.value)
    return info.value


def _writes_are_refused() -> object:
    """Reproducer: an f (or alpha) that writes into its inputs gets read-only arrays on every path that calls it
    (numpy closed loop, solve_dde of the simulation evidence): the write raises the user's own ValueError, or the
    result is its clean twin's."""
    x = np.linspace(0.3, 1.0, 2)[:, None]
    cases = [("f", "first", 2), ("f", "all", 2), ("f", "last", 2), ("alpha", "first", 1)]
    for target, which, at in cases:
        mis = Misbehaviour("mutate", which, at)
        try:
            hostile = sv.simulate(design(target, mis, False), x, 0.2, T=2.0, h_max=0.05, engine="numpy")
        except ValueError as exc:
            assert _user_frame(exc) and "read-only" in str(exc), (target, which, exc)
            continue
        clean = sv.simulate(design(target, mis, True), x, 0.2, T=2.0, h_max=0.05, engine="numpy")
        assert _same(hostile, clean), f"{target} writing into argument {which}: a wrong trajectory"
    rhs_calls = [0]

    def user_function(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        rhs_calls[0] += 1
        y *= 0.5  # the right-hand side of solve_dde writes into the state
        return -y

    with pytest.raises(ValueError, match="read-only"):
        sv.solve_dde(user_function, sv.ConstantHistory([[1.0]]), 1.0, [])
    assert rhs_calls[0] == 1
    return None


def _checks_like_its_twin(target: str, mis: Misbehaviour) -> Callable[[], object]:
    """Reproducer: an InputError, or no verdict of check_assumptions flips from its clean twin's."""

    def reproducer() -> object:
        try:
            hostile = _verdicts(target, mis, False)
        except SeqpredError:
            return None
        clean = _verdicts(target, mis, True)
        flips = {k: (clean[k], v) for k, v in hostile.items() if v not in (clean[k], "inconclusive")}
        assert not flips, f"verdicts flipped: {flips}"
        return hostile

    return reproducer


ENGINE = "outputs are validated on the first call only (issue #18 items 9-10: h/engine)"
FIXED: list[tuple[str, Callable[[], object]]] = [
    (
        f"closed loop: an f returning int64 crashes with UFuncTypeError in closedloop.py ({ENGINE})",
        _simulates_like_its_twin("f", Misbehaviour("dtype", "int64", 1)),
    ),
    (
        f"closed loop: an f returning a list crashes with TypeError 'list indices must be integers' ({ENGINE})",
        _simulates_like_its_twin("f", Misbehaviour("dtype", "list", 1)),
    ),
    (
        f"closed loop: an f or alpha output of another shape after the first call crashes with ValueError or "
        f"IndexError in closedloop.py (reshape, broadcast) instead of an InputError ({ENGINE})",
        _simulates_like_its_twin("f", Misbehaviour("shape", "extra", 2)),
    ),
    (
        f"solver: solve_dde (integrate/solver.py, reached through check_assumptions' simulation evidence) crashes "
        f"with ValueError or TypeError when the rhs output changes shape or becomes a list after the first call "
        f"({ENGINE})",
        _checks_like_its_twin("f", Misbehaviour("shape", "extra", 150)),
    ),
    (
        f"solver: an f returning the first member's value for the whole batch from call 150 on is broadcast by "
        f"solve_dde, and assumption1's simulation evidence becomes 'violated' (its clean twin's: 'inconclusive', "
        f"decay supported) ({ENGINE})",
        _checks_like_its_twin("f", Misbehaviour("shape", "first", 150)),
    ),
    (
        f"closed loop: an alpha that returns the first member's value for the whole batch (a shape that depends on "
        f"the batch) is broadcast silently: a wrong trajectory ({ENGINE})",
        _simulates_like_its_twin("alpha", Misbehaviour("shape", "first", 2), batch=3),
    ),
    (
        f"closed loop: an f returning complex values is accepted with a ComplexWarning, its imaginary part "
        f"dropped: a wrong trajectory (realness not checked: {ENGINE})",
        _simulates_like_its_twin("f", Misbehaviour("dtype", "complex", 1)),
    ),
    (
        "closed loops and checks: alpha's output reaches f unchecked (a list or a wrong shape from alpha makes the "
        "user's own f raise TypeError or ValueError) (verify/checks.py built f(x, xd, alpha(x)) unchecked)",
        _checks_like_its_twin("alpha", Misbehaviour("dtype", "list", 1)),
    ),
    (
        "closed loop: an f that writes into its input x corrupts the integrator's state (the state is not handed "
        "over read-only: issue #18 items 9-10)",
        _writes_are_refused,
    ),
    (
        "analysis: jacobians_at_origin (analysis/stages.py) reshapes f's output unchecked: ValueError instead of "
        "an InputError for an output of the wrong shape (reached by run_sweep's linearisation)",
        _linearises_or_refuses,
    ),
    (
        "checks: one NaN from f during assumption1's simulation evidence makes it 'violated' (its clean twin's: "
        "'inconclusive', decay supported): verify/checks.py _simulate_decay counts a non-finite state as growth",
        _checks_like_its_twin("f", Misbehaviour("nonfinite", "nan", 400)),
    ),
    (
        "checks: f(0, 0) = NaN gives zero.f 'violated' ('the origin is not an equilibrium') instead of an InputError "
        "or 'inconclusive' (verify/checks.py _zero)",
        _checks_like_its_twin("f", Misbehaviour("nonfinite", "nan", 2)),
    ),
]
"""(defect, minimal reproducer) of defects the hostile suite found and h/engine or h/hostile2 fixed: each must pass."""


@pytest.mark.parametrize(
    "reproducer", [pytest.param(fn, id=f"{i}-{name.split(':')[0]}") for i, (name, fn) in enumerate(FIXED)]
)
def test_fixed_defect(reproducer: Callable[[], object]) -> None:
    """A defect found by this suite and fixed stays fixed: its reproducer passes (the engine's per-call checks)."""
    reproducer()


# ------------------------------------------------------------------------------------------------ properties


def _both(examples: int, **given_kwargs: Any) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """The property on ``examples`` fixed examples in the default suite, and ``<name>_long`` on 10x as many random
    ones (slow)."""

    def wrap(body: Callable[..., None]) -> Callable[..., None]:
        long = settings(LONG, max_examples=10 * examples)(given(**given_kwargs)(body))
        globals()[f"{body.__name__}_long"] = pytest.mark.slow(long)
        return settings(FAST, max_examples=examples)(given(**given_kwargs)(body))

    return wrap


@_both(25, mis=MISBEHAVIOURS, target=st.sampled_from(["f", "alpha"]), batch=st.integers(1, 3), data=st.data())
def test_simulate_with_a_misbehaving_function(mis: Misbehaviour, target: str, batch: int, data: st.DataObject) -> None:
    clean_design = design(target, mis, True)
    x = data.draw(strategies.histories(n=1, r=clean_design.window, batch=batch, max_amplitude=1.0))
    z = data.draw(strategies.predictor_histories(clean_design, batch=batch, max_amplitude=0.5))
    label = f"simulate {target} {mis!r}"
    kind, value = outcome("simulate", lambda: sv.simulate(design(target, mis, False), x, z, T=3.0, h_max=0.05))
    if kind != "result":
        return
    clean = sv.simulate(clean_design, x, z, T=3.0, h_max=0.05)
    if _same(value, clean, mis) and not (mis.detail == "complex" and mis.fired):  # complex values have no twin
        return
    if mis.kind == "nonfinite" and value.blown_up.any():
        TALLY["simulate: non-finite shown as a blow-up"] += 1
        return
    false_result("simulate", label)


def _history(mis: Misbehaviour, clean: bool, batch: int) -> sv.CallableHistory:
    calls = [0]

    def base(s: np.ndarray) -> np.ndarray:
        return np.broadcast_to(
            (1.0 + 0.3 * np.cos(np.arange(1, batch + 1)[:, None, None] * s[None, :, None])), (batch, s.size, 1)
        )

    def history_function(s: np.ndarray) -> Any:
        calls[0] += 1
        return mis.misbehave(np.array(base(s)), calls[0], clean, (s,), s[None, :, None] == s.min())

    return sv.CallableHistory(history_function, batch, 1)


@_both(15, mis=MISBEHAVIOURS, batch=st.integers(1, 3))
def test_simulate_with_a_misbehaving_history(mis: Misbehaviour, batch: int) -> None:
    good = design("f", None, True)
    kind, value = outcome(
        "simulate-history", lambda: sv.simulate(good, _history(mis, False, batch), 0.2, T=3.0, h_max=0.05)
    )
    if kind != "result":
        return
    clean = sv.simulate(good, _history(mis, True, batch), 0.2, T=3.0, h_max=0.05)
    if not _same(value, clean, mis) or (mis.detail == "complex" and mis.fired):
        false_result("simulate-history", f"history {mis!r}")


CLEAN_CHECKS: dict[str, dict[str, str]] = {}


def _verdicts(target: str, mis: Misbehaviour, clean: bool) -> dict[str, str]:
    return {c.id: c.verdict for c in sv.check_assumptions(design(target, mis, clean), n_samples=64, T=8.0)}


@pytest.mark.filterwarnings("ignore::numpy.exceptions.ComplexWarning")
@_both(5, mis=MISBEHAVIOURS, target=st.sampled_from(["f", "alpha"]))
def test_check_assumptions_never_gives_a_false_verdict(mis: Misbehaviour, target: str) -> None:
    kind, hostile = outcome("check_assumptions", lambda: _verdicts(target, mis, False))
    if kind != "result":
        return
    key = f"{target}|{mis.detail if mis.kind == 'dtype' else ''}"
    if key not in CLEAN_CHECKS:  # the clean twin depends on the misbehaviour only through a dtype's values
        CLEAN_CHECKS[key] = _verdicts(target, mis, True)
    clean = CLEAN_CHECKS[key]
    flips = {k: (clean.get(k), v) for k, v in hostile.items() if v not in (clean.get(k), "inconclusive")}
    TALLY["check_assumptions: false holds"] += sum(v == "holds" for _, v in flips.values())
    if flips:
        false_result("check_assumptions", f"{target} {mis}: verdicts flipped (clean, hostile) {flips}")


@_both(
    6, mis=MISBEHAVIOURS, target=st.sampled_from(["f", "alpha"]), point=st.sampled_from([(1.0, 1), (1.0, 2), (0.5, 6)])
)
def test_run_sweep_never_gives_a_false_verdict_nor_loses_a_record(
    mis: Misbehaviour, target: str, point: tuple[float, int], tmp_path_factory: pytest.TempPathFactory
) -> None:
    d, m = point  # after m = 3, a well-behaved point computed first: its record must survive whatever follows

    def factory(
        d: float, delta: float | None, eps: float | None, gain: float | None, m_: int
    ) -> sv.StateFeedbackDesign:
        return design(target, mis if m_ == m else None, False, d=d, m=m_)

    spec = SweepSpec(factory, m=(3, m), d=(d,), eps=(1.0,), n_histories=2, T=6.0, extensions=1)
    path = tmp_path_factory.mktemp("hostile") / "r.jsonl"
    kind, result = outcome("run_sweep", lambda: sv.run_sweep(spec, path, executor="serial", progress=False))
    records = load_records(path, spec)  # the file stays a valid results file
    TALLY["run_sweep: lost records"] += int(spec.points()[0].key not in records)
    assert spec.points()[0].key in records, "the record of the point finished first was lost"
    if kind != "result":
        return
    rec = next(r for r in result.records if r.m == m)
    truth = "holds" if exactly_stable(d, m) else "violated"
    if rec.verdict not in (truth, "inconclusive"):
        TALLY["run_sweep: false holds"] += rec.verdict == "holds"
        false_result("run_sweep", f"{target} {mis} at d = {d}, m = {m}: {rec.verdict}, exactly {truth} ({rec.failure})")


# ------------------------------------------------------------------------------------------------ the tally


@pytest.fixture(scope="module", autouse=True)
def _write_tally() -> Any:
    yield
    target = os.environ.get("SEQPRED_HOSTILE_TALLY")
    if target:
        Path(target).write_text(json.dumps(dict(sorted(TALLY.items())), indent=2) + "\n")
