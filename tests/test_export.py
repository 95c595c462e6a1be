"""Results leave the package as NetCDF files: every field reads back equal; xarray, pandas and scipy open them.

References independent of the package's reader: :class:`scipy.io.netcdf_file` and :func:`xarray.open_dataset`
read the same file; the arrays they return are compared with the result's own arrays.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io
from hypothesis import given, settings
from hypothesis import strategies as st

from seqpred_verify import (
    ClosedLoopResult,
    ConstantHistory,
    InputError,
    get_example,
    linear_controller,
    simulate,
    simulate_no_predictor,
    state_feedback,
)
from seqpred_verify._dataset import DatasetIO, Layout, dumps, loads
from seqpred_verify.analysis import StageErrors, stage_errors
from seqpred_verify.control.examples import linear_scalar_system, pendulum
from seqpred_verify.verify.sweep import SweepResult, SweepSpec, run_sweep


def assert_same(a: Any, b: Any, where: str = "result", field: bool = True) -> None:
    """Equal values of equal types, recursively (arrays: dtype, shape and values with NaN equal to NaN).

    An array that is a dataclass field loads read-only, as the results' arrays are."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, (where, a.dtype, b.dtype, a.shape, b.shape)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), where
        assert not (field and b.flags.writeable), f"{where} must load read-only"
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]", False)
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]", False)
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert type(a) is type(b) or (isinstance(a, (int, float)) and isinstance(b, (int, float))), (where, a, b)
        assert a == b, (where, a, b)


def _batch(ex_name: str, T: float, **kwargs: Any) -> ClosedLoopResult:
    ex = get_example(ex_name)
    x0 = np.array([[1.0, 0.0], [0.5, -0.2], [-0.3, 0.4]])
    return simulate(ex.design, ConstantHistory(x0), ex.z_history, T=T, **kwargs)


@pytest.fixture(scope="module")
def state_result() -> ClosedLoopResult:
    return _batch("pendulum-s1", 4.0, save_derivative=True)


@pytest.fixture(scope="module")
def output_result() -> ClosedLoopResult:
    return _batch("pendulum-o1", 3.0)


def test_state_feedback_round_trip(tmp_path: Path, state_result: ClosedLoopResult) -> None:
    path = tmp_path / "s1.nc"
    state_result.save(path)
    back = ClosedLoopResult.load(path, system=state_result.system)
    assert_same(state_result, back)
    assert back.status == state_result.status and back.success and back.message == state_result.message


def test_output_feedback_round_trip(tmp_path: Path, output_result: ClosedLoopResult) -> None:
    assert output_result.y is not None and output_result.dy is None
    output_result.save(tmp_path / "o1.nc")
    back = ClosedLoopResult.load(tmp_path / "o1.nc", system=output_result.system)
    assert_same(output_result, back)
    assert back.kind == "output" and back.y is not None and back.dy is None


def test_the_file_is_plain_netcdf(tmp_path: Path, state_result: ClosedLoopResult) -> None:
    """scipy's own reader finds the arrays on named dimensions, the scalars as attributes, and no array twice."""
    path = tmp_path / "s1.nc"
    state_result.save(path)
    with scipy.io.netcdf_file(path, "r", mmap=False) as f:
        assert f.variables["x"].dimensions == ("member", "t", "state")
        assert f.variables["z"].dimensions == ("member", "t", "block", "state")
        np.testing.assert_array_equal(f.variables["x"][:], state_result.x)
        np.testing.assert_array_equal(f.variables["t"][:], state_result.t)
        np.testing.assert_array_equal(f.variables["block"][:], np.arange(1, state_result.m + 1))
        assert f.m == state_result.m and f.d == state_result.d
        assert f._attributes["raw.status"] == state_result.status and f.seqpred_type == b"ClosedLoopResult"
        # the integrator's state is [x, z]: rebuilt on reading, not stored a second time
        assert "raw.y" not in f.variables and "raw.t" not in f.variables and "raw.dy" not in f.variables


def test_the_plant_is_described_not_stored(tmp_path: Path, output_result: ClosedLoopResult) -> None:
    """A result's system holds functions: the file keeps its name, sizes, delays, names and units, and load
    restores None, or the plant passed to it when it fits that description."""
    system = output_result.system
    assert system is not None
    output_result.save(tmp_path / "o1.nc")
    with scipy.io.netcdf_file(tmp_path / "o1.nc", "r", mmap=False) as f:
        described = json.loads(f._attributes["system"].decode())
    assert described["name"] == system.name and described["n"] == system.n
    assert described["delays"] == list(system.delays) and described["state_names"] == list(system.state_names)
    assert ClosedLoopResult.load(tmp_path / "o1.nc").system is None
    assert ClosedLoopResult.load(tmp_path / "o1.nc", system=system).system is system
    with pytest.raises(InputError, match="differs from the file's system in delays, name"):
        ClosedLoopResult.load(tmp_path / "o1.nc", system=pendulum(0.5))
    with pytest.raises(InputError, match="is not a keyword of ClosedLoopResult.load"):
        ClosedLoopResult.load(tmp_path / "o1.nc", design=system)


def test_blown_up_loop_round_trip(tmp_path: Path) -> None:
    """A failed status, NaN after the blow-up, blow-up flags and times, and the empty predictor block of m = 0."""
    res = simulate_no_predictor(
        linear_scalar_system(), linear_controller([[-4.0]]), [[1.0], [0.01]], d=1.0, T=30.0, blowup_threshold=50.0
    )
    assert not res.success and res.blown_up.tolist() == [True, True] and np.isnan(res.x).any()
    assert res.z.shape[2] == 0
    res.save(tmp_path / "bad.nc")
    back = ClosedLoopResult.load(tmp_path / "bad.nc", system=res.system)
    assert_same(res, back)
    assert not back.success and np.isfinite(back.raw.t_blowup).all()


def test_fields_that_are_not_derived_are_stored(tmp_path: Path, output_result: ClosedLoopResult) -> None:
    """A raw state that is not [x, z] (and a non-ASCII message) is written as it is, not rebuilt."""
    raw = dataclasses.replace(
        output_result.raw, y=output_result.raw.y + 1.0, message="h ≤ 0.01 — every delay on the grid"
    )
    odd = dataclasses.replace(output_result, raw=raw)
    odd.save(tmp_path / "odd.nc")
    with scipy.io.netcdf_file(tmp_path / "odd.nc", "r", mmap=False) as f:
        assert "raw.y" in f.variables
    assert_same(odd, ClosedLoopResult.load(tmp_path / "odd.nc", system=odd.system))


def test_stage_errors_round_trip(tmp_path: Path, state_result: ClosedLoopResult) -> None:
    se = stage_errors(state_result)
    assert se.identity.verdict == "holds"
    se.save(tmp_path / "se.nc")
    back = StageErrors.load(tmp_path / "se.nc")
    assert_same(se, back)
    assert back.identity.to_json() == se.identity.to_json()
    assert isinstance(back.identity.evidence["residual"], np.ndarray)


def test_stage_errors_of_output_feedback_keep_nan(tmp_path: Path) -> None:
    """e~_0 is NaN for t < tau: the NaNs survive, and stage numbering starts at 0."""
    res = _batch("pendulum-o1", 2.5, save_derivative=True)
    se = stage_errors(res)
    assert np.isnan(se.e[:, 0, 0]).all()
    se.save(tmp_path / "se.nc")
    assert_same(se, StageErrors.load(tmp_path / "se.nc"))
    with scipy.io.netcdf_file(tmp_path / "se.nc", "r", mmap=False) as f:
        np.testing.assert_array_equal(f.variables["stage"][:], np.arange(0, res.m + 1))


def _factory(d: float, delta: float | None, eps: float | None, gain: float | None, m: int) -> Any:
    return state_feedback(linear_scalar_system(), linear_controller([[-4.0]]), d=d, L_f=1.0, eps=eps or 1.0, m=m)


def _other_factory(d: float, delta: float | None, eps: float | None, gain: float | None, m: int) -> Any:
    return _factory(d, delta, eps, gain, m)


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory: pytest.TempPathFactory) -> tuple[SweepResult, SweepResult]:
    folder = tmp_path_factory.mktemp("sweep")
    common: dict[str, Any] = {"n_histories": 2, "T": 4.0, "engine": "numpy"}
    named = run_sweep(
        SweepSpec("linear-scalar", m=(1, 4), d=(0.5,), **common), folder / "a.jsonl", executor="serial", progress=False
    )
    made = run_sweep(
        SweepSpec(_factory, m=(2,), d=(0.5, 1.0), **common), folder / "b.jsonl", executor="serial", progress=False
    )
    return named, made


def test_sweep_round_trip(tmp_path: Path, sweeps: tuple[SweepResult, SweepResult]) -> None:
    named, _ = sweeps
    assert any(r.delta is None for r in named.records)  # optional floats: None, not NaN, after reading
    named.save(tmp_path / "a.nc")
    back = SweepResult.load(tmp_path / "a.nc")
    # the built-in example is rebuilt from its name (an Example holds functions: compared by what it is)
    assert back.spec.design.source == named.spec.design.source == "linear-scalar"
    assert back.spec.fingerprint() == named.spec.fingerprint()
    assert_same(dataclasses.replace(named, spec=dataclasses.replace(named.spec, design=back.spec.design)), back)
    assert back.records == named.records
    assert back.table() == named.table() and [c.to_json() for c in back.checks()] == [
        c.to_json() for c in named.checks()
    ]


def test_sweep_over_a_factory_needs_the_factory(tmp_path: Path, sweeps: tuple[SweepResult, SweepResult]) -> None:
    """A file names a function but never imports it: load asks for it, and refuses another one."""
    _, made = sweeps
    made.save(tmp_path / "b.nc")
    with pytest.raises(InputError, match=r"spec\.design.*test_export:_factory.*describes but cannot hold.*design="):
        SweepResult.load(tmp_path / "b.nc")
    with pytest.raises(InputError, match="differs from the file's spec.design in function"):
        SweepResult.load(tmp_path / "b.nc", design=_other_factory)
    back = SweepResult.load(tmp_path / "b.nc", design=_factory)
    assert_same(made, back)
    assert back.spec.fingerprint() == made.spec.fingerprint() == back.records[0].spec


def test_sweep_without_records(tmp_path: Path, sweeps: tuple[SweepResult, SweepResult]) -> None:
    empty = dataclasses.replace(sweeps[0], records=(), computed=0)
    empty.save(tmp_path / "e.nc")
    back = SweepResult.load(tmp_path / "e.nc")
    assert back.records == () and back.spec.fingerprint() == empty.spec.fingerprint()


def test_wrong_files_are_input_errors(tmp_path: Path, state_result: ClosedLoopResult) -> None:
    with pytest.raises(InputError, match="must be an existing file"):
        ClosedLoopResult.load(tmp_path / "missing.nc")
    (tmp_path / "junk.nc").write_text("not netcdf")
    with pytest.raises(InputError, match="is not a NetCDF-3 file"):
        ClosedLoopResult.load(tmp_path / "junk.nc")
    state_result.save(tmp_path / "s.nc")
    with pytest.raises(InputError, match="must hold a StageErrors .it holds a ClosedLoopResult"):
        StageErrors.load(tmp_path / "s.nc")


def test_save_replaces_a_file_whole(tmp_path: Path, state_result: ClosedLoopResult, output_result: Any) -> None:
    path = tmp_path / "r.nc"
    state_result.save(path)
    output_result.save(path)
    assert ClosedLoopResult.load(path).kind == "output"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.nc"]  # no temporary file left behind


_json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.text(max_size=5), inner, max_size=4)
        | st.lists(st.floats(allow_nan=True), max_size=5).map(np.array)
    ),
    max_leaves=12,
)


@settings(max_examples=150, deadline=None)
@given(_json_values)
def test_attribute_json_round_trips(value: Any) -> None:
    """Evidence and metadata: NaN, infinities, big integers, arrays and nesting read back equal, as strict JSON."""
    text = dumps(value)
    assert "NaN" not in text and "Infinity" not in text
    assert_same(value, loads(text), "value", False)


# ------------------------------------------------------------------------------------------- xarray, pandas
def test_xarray_opens_the_file(tmp_path: Path, state_result: ClosedLoopResult) -> None:
    xr = pytest.importorskip("xarray")
    path = tmp_path / "s1.nc"
    state_result.save(path)
    with xr.open_dataset(path) as ds:
        np.testing.assert_array_equal(ds["x"].sel(state=2).values, state_result.x[:, :, 1])
        np.testing.assert_array_equal(ds["z"].sel(block=state_result.m).values, state_result.z[:, :, -1])
        np.testing.assert_array_equal(ds["t"].values, state_result.t)
        assert ds["raw.blown_up"].dtype == bool and ds.attrs["m"] == state_result.m
        assert ds.attrs["raw.message"] == state_result.message
        xr.testing.assert_equal(ds, state_result.to_xarray())


def test_xarray_reads_sweep_tables(tmp_path: Path, sweeps: tuple[SweepResult, SweepResult]) -> None:
    xr = pytest.importorskip("xarray")
    named = sweeps[0]
    named.save(tmp_path / "a.nc")
    with xr.open_dataset(tmp_path / "a.nc") as ds:
        assert list(ds["records.key"].values) == [r.key for r in named.records]
        assert list(ds["records.converged"].values) == [r.converged for r in named.records]
        assert np.isnan(ds["records.delta"].values).all()


def test_closed_loop_to_pandas(state_result: ClosedLoopResult) -> None:
    pytest.importorskip("pandas")
    df = state_result.to_pandas()
    B, S, n = state_result.x.shape
    assert df.shape[0] == B * S and list(df.index.names) == ["member", "t"]
    np.testing.assert_array_equal(df.loc[2]["x_2"].to_numpy(), state_result.x[2, :, 1])
    np.testing.assert_array_equal(df.loc[1]["z_3_1"].to_numpy(), state_result.z[1, :, 2, 0])
    np.testing.assert_array_equal(df.loc[0]["u_1"].to_numpy(), state_result.u[0, :, 0])
    np.testing.assert_array_equal(df.loc[0].index.to_numpy(), state_result.t)


def test_stage_errors_to_pandas(state_result: ClosedLoopResult) -> None:
    pytest.importorskip("pandas")
    se = stage_errors(state_result)
    df = se.to_pandas()
    np.testing.assert_array_equal(df.loc[1]["e_2_1"].to_numpy(), se.stage(2)[0][1, :, 0])
    np.testing.assert_array_equal(df.loc[0]["error_estimate_1"].to_numpy(), se.uncertainty(1)[0][0])


def test_sweep_to_pandas(sweeps: tuple[SweepResult, SweepResult]) -> None:
    pytest.importorskip("pandas")
    named = sweeps[0]
    df = named.to_pandas()
    assert list(df["key"]) == [r.key for r in named.records]
    assert list(df["m"]) == [r.m for r in named.records] and df["converged"].dtype == bool
    np.testing.assert_array_equal(df["stated_bound"].to_numpy(), [r.stated_bound for r in named.records])
    assert df["delta"].isna().all()


def test_missing_xarray_says_how_to_install(monkeypatch: pytest.MonkeyPatch, state_result: ClosedLoopResult) -> None:
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"seqpred-verify\[io\]"):
        state_result.to_xarray()


def test_enums_of_the_package_round_trip() -> None:
    """A status enum (the integrator's status codes may become one) reads back as the same member."""
    from seqpred_verify.verify import sweep

    Kind = enum.Enum("Kind", "A B", module=sweep.__name__, qualname="Kind")  # a package enum, as a file names it
    sweep.Kind = Kind  # type: ignore[attr-defined]
    try:
        assert loads(dumps({"status": Kind.B, "codes": (Kind.A,)})) == {"status": Kind.B, "codes": [Kind.A]}
    finally:
        del sweep.Kind  # type: ignore[attr-defined]
    with pytest.raises(InputError, match="enum from outside seqpred_verify"):
        dumps(enum.Enum("Other", "X").X)


class _Code(enum.IntEnum):
    OK = 0
    FAILED = -1


@dataclasses.dataclass(frozen=True)
class _Coded(DatasetIO):
    code: _Code
    values: np.ndarray
    _layout = Layout(dims={"values": ("i",)})


def test_enum_fields_are_stored_as_their_values(tmp_path: Path) -> None:
    """A status-code field is the plain number in the file (MATLAB, xarray) and the enum member again on loading."""
    _Coded(_Code.FAILED, np.arange(3.0)).save(tmp_path / "c.nc")
    with scipy.io.netcdf_file(tmp_path / "c.nc", "r", mmap=False) as f:
        assert f.code == -1
    back = _Coded.load(tmp_path / "c.nc")
    assert back.code is _Code.FAILED
