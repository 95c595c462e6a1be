"""Sweeps (seqpred_verify.verify.sweep): empirical minimal m against exact stability, resumption, executors.

Reference: on ``linear-scalar`` (x' = x + 0.5 u(t - d), alpha = -4 x, predictor gain k = 2) the first
stage error obeys e' = e - 2 e(t - d/m) exactly, and every later stage and the plant are cascades of it
driven into the stable loop x' = -x; so the loop is stable iff the spectral abscissa of that scalar DDE
is negative (Hayes: spacing d/m < arccos(1/2)/sqrt(3) = 0.6046). The sweep must find, for
d = 0.5, 1, 1.5, the minimal m = 1, 2, 3.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from seqpred_verify._progress import Progress
from seqpred_verify.certificates.spectral import spectral_abscissa
from seqpred_verify.cli.main import main
from seqpred_verify.control.design import StateFeedbackDesign, linear_controller, state_feedback
from seqpred_verify.control.examples import linear_scalar_system, pendulum
from seqpred_verify.errors import InputError
from seqpred_verify.model.system import RetardedSystem
from seqpred_verify.verify import sweep_file
from seqpred_verify.verify.sweep import PointRecord, SweepResult, SweepSpec, _with_delta, load_records, run_sweep

GRID = {"m": (1, 2, 3, 4), "d": (0.5, 1.0, 1.5)}
N, T = 3, 30.0


def _abscissa(spacing: float) -> float:
    return spectral_abscissa([[1.0]], delayed=[(spacing, [[-2.0]])]).abscissa


def _strip(records: tuple[PointRecord, ...]) -> list[dict[str, object]]:
    return [{k: v for k, v in dataclasses.asdict(r).items() if k != "seconds"} for r in records]


CALLS: list[tuple[float, int]] = []
FAIL_AFTER: list[int] = []  # the factory raises on call number FAIL_AFTER[0] + 1


def counting_factory(
    d: float, delta: float | None, eps: float | None, gain: float | None, m: int
) -> StateFeedbackDesign:
    """linear-scalar, counting calls (and failing after FAIL_AFTER calls, to interrupt a sweep)."""
    if FAIL_AFTER and len(CALLS) >= FAIL_AFTER[0]:
        raise RuntimeError("interrupted")
    CALLS.append((d, m))
    return state_feedback(linear_scalar_system(), linear_controller([[-4.0]]), d=d, L_f=1.0, eps=eps, gain=gain, m=m)


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> SweepResult:
    spec = SweepSpec("linear-scalar", n_histories=N, T=T, **GRID)
    return run_sweep(spec, tmp_path_factory.mktemp("sweep") / "serial.jsonl", executor="serial", progress=False)


def test_minimal_m_matches_exact_stability(serial: SweepResult) -> None:
    assert serial.complete and serial.computed == 12
    for rec in serial.records:
        a = _abscissa(rec.d / rec.m)
        assert rec.spacing == pytest.approx(rec.d / rec.m)
        # converged iff exactly stable; the unstable points are judged diverging, not merely inconclusive
        assert rec.converged == (a < 0), rec
        assert rec.verdict == ("holds" if a < 0 else "violated")
        assert rec.status == ("converged" if a < 0 else "diverged")
        # growth certified by the unstable root, or a blow-up within T = 30 (d = 1.5, m = 1: rate 0.6)
        assert rec.divergence == ("" if a < 0 else "blow-up" if rec.blown_up else "unstable root")
        # the linearised loop: plant x' = -x (root -1) and the stage's rightmost root
        assert rec.abscissa == pytest.approx(max(a, -1.0), abs=1e-9)
        assert rec.members_converged == (N if a < 0 else 0) and (a > 0 or rec.blown_up == 0)
        if rec.m == 1:  # one stage: its fitted envelope rate (over members not blown up) is exactly -abscissa
            assert rec.stage_rate == pytest.approx(-a, rel=2e-2, abs=5e-3)
        # Theorem 1 with L_f = 1, eps = 1: stated (L_f + 1)^2 d, corrected k (L_f + k) d / eps with k = 2
        assert (rec.label, rec.stated_bound, rec.corrected_bound) == (
            "(m)",
            pytest.approx(4 * rec.d),
            pytest.approx(6 * rec.d),
        )
    cols = {c.d: c for c in serial.minimal_m()}
    exact = {d: min(m for m in GRID["m"] if _abscissa(d / m) < 0) for d in GRID["d"]}
    assert exact == {0.5: 1, 1.0: 2, 1.5: 3}
    assert {d: c.m_min for d, c in cols.items()} == exact
    assert all(c.monotone for c in cols.values())
    assert (cols[1.0].stated_m_min, cols[1.0].corrected_m_min) == (5, 7)


def test_bound_checks_and_table(serial: SweepResult) -> None:
    checks = {(c.evidence["bound"], c.id): c for c in serial.checks()}
    # d = 0.5: stated m > 2, so m = 3, 4 are tested and converge; corrected m > 3: m = 4
    assert checks[(2.0, "sweep.bound.stated")].verdict == "holds"
    assert checks[(2.0, "sweep.bound.stated")].evidence["m"] == [3, 4]
    assert checks[(3.0, "sweep.bound.corrected")].verdict == "holds"
    # d = 1: m > 4 has no grid point: not checked, so not "holds"
    assert checks[(4.0, "sweep.bound.stated")].verdict == "inconclusive"
    assert not any(c.certified for c in checks.values())
    table = serial.table().splitlines()
    assert len(table) == 2 + 3
    assert table[3].startswith("| 1 | own | 1 | 3 | 1..4 (4) | 2, 3, 4 | 1 | - | 2 | yes | (m) m > 4 (m >= 5) | m > 6")


def test_not_monotone_is_reported(serial: SweepResult) -> None:
    flipped = tuple(
        dataclasses.replace(r, converged=False, verdict="inconclusive") if (r.d, r.m) == (1.0, 3) else r
        for r in serial.records
    )
    col = next(c for c in dataclasses.replace(serial, records=flipped).minimal_m() if c.d == 1.0)
    assert (col.m_min, col.monotone) == (2, False)
    assert "**no**" in dataclasses.replace(serial, records=flipped).table()


def test_resume_after_interruption(tmp_path: Path, serial: SweepResult) -> None:
    spec = SweepSpec(counting_factory, n_histories=N, T=T, eps=(1.0,), **GRID)
    path = tmp_path / "resume.jsonl"
    CALLS.clear()
    FAIL_AFTER[:] = [5]
    with pytest.raises(RuntimeError, match="interrupted"):
        run_sweep(spec, path, executor="serial", progress=False)
    assert len(path.read_text().splitlines()) == 1 + 5 and len(CALLS) == 5  # the header and 5 records
    first = list(CALLS)
    CALLS.clear()
    FAIL_AFTER.clear()
    resumed = run_sweep(spec, path, executor="serial", progress=False)
    assert resumed.computed == 7 and len(CALLS) == 7
    assert not set(first) & set(CALLS)  # no point recomputed
    assert len(path.read_text().splitlines()) == 1 + 12
    # the factory builds the same designs as the example: same records as an uninterrupted run
    assert [{k: v for k, v in r.items() if k != "spec"} for r in _strip(resumed.records)] == [
        {k: v for k, v in r.items() if k != "spec"} for r in _strip(serial.records)
    ]
    CALLS.clear()
    again = run_sweep(spec, path, executor="serial", progress=False)
    assert again.computed == 0 and not CALLS and _strip(again.records) == _strip(resumed.records)


def test_results_of_another_sweep_are_refused(tmp_path: Path, serial: SweepResult) -> None:
    other = dataclasses.replace(serial.spec, n_histories=N + 1)
    with pytest.raises(InputError, match="another sweep"):
        run_sweep(other, serial.path, executor="serial", progress=False)
    # only the grids may change: a larger m grid resumes and runs the new column only
    wider = dataclasses.replace(serial.spec, m=(1, 2, 3, 4, 5), d=(1.0,))
    path = tmp_path / "wider.jsonl"
    path.write_text(open(serial.path).read())
    result = run_sweep(wider, path, executor="serial", progress=False)
    assert result.computed == 1 and [r.m for r in result.records] == [1, 2, 3, 4, 5]


def test_process_pool_gives_identical_records(tmp_path: Path, serial: SweepResult) -> None:
    result = run_sweep(serial.spec, tmp_path / "pool.jsonl", executor="process", workers=2, progress=False)
    assert result.computed == 12
    assert _strip(result.records) == _strip(serial.records)


def test_dask_local_cluster_gives_identical_records(tmp_path: Path, serial: SweepResult) -> None:
    distributed = pytest.importorskip("distributed")
    spec = dataclasses.replace(serial.spec, d=(1.0, 1.5))  # 8 points
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as lc,
        distributed.Client(lc) as client,
    ):
        result = run_sweep(spec, tmp_path / "dask.jsonl", executor="dask", dask_address=client, progress=False)
    assert result.computed == 8
    assert _strip(result.records) == _strip(serial.records[4:])


def test_dask_missing_is_a_clear_input_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, serial: SweepResult
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(InputError, match=r"pip install seqpred-verify\[dask\]"):
        run_sweep(serial.spec, tmp_path / "nodask.jsonl", executor="dask", progress=False)


def test_delta_sweep_rebuilds_the_structured_system() -> None:
    rebuilt, direct = _with_delta(pendulum(1.0), 0.5), pendulum(0.5)
    assert rebuilt.delays == (0.5,)
    rng = np.random.default_rng(1)
    x, xd, u = rng.standard_normal((5, 2)), rng.standard_normal((5, 1, 2)), rng.standard_normal((5, 1))
    np.testing.assert_allclose(rebuilt.f(x, xd, u), direct.f(x, xd, u), rtol=1e-15)
    spec = SweepSpec("pendulum-s1", m=(4,), delta=(0.5, 1.0))
    designs = [spec.build(p) for p in spec.points()]
    assert [d.system.delays for d in designs] == [(0.5,), (1.0,)]
    assert [(d.d, d.gain, d.m) for d in designs] == [(2.0, 1.3, 4)] * 2
    with pytest.raises(InputError, match="one state delay"):
        SweepSpec("linear-scalar", m=(1,), delta=(0.5,)).build(
            SweepSpec("linear-scalar", m=(1,), delta=(0.5,)).points()[0]
        )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"design": "nope", "m": (1,)}, "must be one of"),
        ({"design": "linear-scalar", "m": (1,), "eps": (1.0,), "gain": (2.0,)}, "together with gain"),
        ({"design": counting_factory, "m": (1,)}, "must be given with a design factory"),
        ({"design": "linear-scalar", "m": ()}, "must not be empty"),
        ({"design": "linear-scalar", "m": (1, 1)}, "must not repeat"),
        ({"design": "linear-scalar", "m": (0,)}, "integer >= 1"),
        ({"design": "linear-scalar", "m": (1,), "d": (-1.0,)}, "> 0"),
        ({"design": "linear-scalar", "m": (1,), "engine": "gpu"}, "'numpy', 'fast' or 'auto'"),
        ({"design": "linear-scalar", "m": (1,), "final_ratio": 2.0}, r"must lie in \(0, 1\]"),
    ],
)
def test_bad_spec(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(InputError, match=match):
        SweepSpec(**kwargs)  # type: ignore[arg-type]


def test_cli_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, fig = tmp_path / "cli.jsonl", tmp_path / "map.png"
    args = [
        "sweep",
        "linear-scalar",
        "--m",
        "1",
        "2",
        "--d",
        "1",
        "--N",
        "2",
        "--T",
        "30",
        "--executor",
        "serial",
        "--out",
        str(out),
        "--figure",
        str(fig),
        "--json",
    ]
    assert main(args) == 3  # m = 2 converges, m = 1 diverges; no grid m above the bounds 4 and 6: open
    doc = json.loads(capsys.readouterr().out)
    assert not doc["ok"] and doc["computed"] == 2 and doc["columns"][0]["m_min"] == 2 and doc["notes"] == []
    assert [c["verdict"] for c in doc["checks"]] == ["inconclusive", "inconclusive"]
    assert fig.stat().st_size > 0
    assert main(args[:-1]) == 3  # resumed: nothing computed
    assert "0 point(s) computed, 2 read" in capsys.readouterr().out
    assert (
        main(
            [
                "sweep",
                "linear-scalar",
                "--m",
                "1",
                "--d",
                "1.5",
                "--N",
                "2",
                "--T",
                "30",
                "--executor",
                "serial",
                "--out",
                str(tmp_path / "fail.jsonl"),
            ]
        )
        == 3
    )  # no converging m in the grid: open, not violated (m = 1 lies below the bounds)
    assert main(["sweep", "linear-scalar", "--m", "0", "--out", str(tmp_path / "x.jsonl")]) == 2
    assert math.isfinite(doc["columns"][0]["stated_bound"])


def test_progress_bar_shows_count_and_eta() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    bar = Progress(4, "sweep x", stream=stream)
    bar.step()
    bar.step()
    bar.close()
    text = stream.getvalue()
    assert "sweep x [############............] 2/4" in text and "ETA" in text and text.endswith("\n")
    silent = io.StringIO()  # not a terminal: nothing is written
    quiet = Progress(4, "sweep x", stream=silent)
    quiet.step()
    quiet.close()
    assert silent.getvalue() == ""


# ------------------------------------------------------------------------------------------------ honest judgement
# Issue #18 item 3: `sweep linear-scalar --m 1 2 3 4 5 6 --d 0.5 1.0 --N 4` refuted the corrected bound with
# m = 4, 5, 6 "diverged", exit 0: the horizon T = 10 d = 5 ended mid-transient, although every root of the
# linearised loop is negative (reference: the spectral abscissa of e' = e - 2 e(t - d/m), Lambert W).


@pytest.fixture(scope="module")
def transient(tmp_path_factory: pytest.TempPathFactory) -> SweepResult:
    spec = SweepSpec("linear-scalar", m=(4, 5, 6), d=(0.5,), n_histories=4)
    return run_sweep(spec, tmp_path_factory.mktemp("transient") / "t.jsonl", executor="serial", progress=False)


def test_a_long_transient_is_not_divergence(transient: SweepResult) -> None:
    for rec in transient.records:
        a = _abscissa(0.5 / rec.m)
        assert a < 0 and rec.verdict == "holds", rec.failure  # main: "violated" at T = 5
        assert rec.status == "converged" and rec.abscissa == pytest.approx(max(a, -1.0), abs=1e-9)
        # the first horizon follows the slowest linearised block: m stages at rate -a, so >= d + 4 m / -a
        assert rec.T >= 0.5 + 4 * rec.m / max(-a, 1.0) and rec.extensions == 0
    checks = {c.id: c for c in transient.checks()}
    assert checks["sweep.bound.corrected"].verdict == "holds"  # m > 3: 4, 5, 6 converged
    assert checks["sweep.bound.stated"].verdict == "holds"  # m > 2
    assert transient.exit_code == 0 and transient.ok


def test_cli_exit_code_follows_the_verdicts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["sweep", "linear-scalar", "--N", "4", "--executor", "serial", "--json"]
    assert main([*base, "--m", "4", "5", "6", "--d", "0.5", "--out", str(tmp_path / "a.jsonl")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and {c["verdict"] for c in doc["checks"]} == {"holds"}


def test_an_unsettled_point_is_undecided_not_diverged(tmp_path: Path) -> None:
    spec = SweepSpec("linear-scalar", m=(6,), d=(0.5,), n_histories=4, T=5.0, extensions=0)
    result = run_sweep(spec, tmp_path / "short.jsonl", executor="serial", progress=False)
    (rec,) = result.records
    assert rec.verdict == "inconclusive" and rec.T == 5.0  # main: "violated"
    assert (rec.status, rec.divergence) == ("undecided", "")
    assert rec.failure.startswith("undecided at T = 5:")
    corrected = next(c for c in result.checks() if c.id == "sweep.bound.corrected")
    assert corrected.verdict == "inconclusive" and "undecided" in corrected.message
    assert result.exit_code == 3
    # allowed to extend, the same point settles at a doubled horizon
    longer = run_sweep(
        dataclasses.replace(spec, extensions=3), tmp_path / "ext.jsonl", executor="serial", progress=False
    )
    (rec,) = longer.records
    assert rec.verdict == "holds" and rec.extensions >= 1 and rec.T == 5.0 * 2**rec.extensions


def unstable_plant_factory(
    d: float, delta: float | None, eps: float | None, gain: float | None, m: int
) -> StateFeedbackDesign:
    """linear-scalar with K = 0: the delay-free loop x' = x is unstable (Assumption 1 fails), whatever m."""
    return state_feedback(linear_scalar_system(), linear_controller([[0.0]]), d=d, L_f=1.0, eps=eps, gain=gain, m=m)


def nan_band_factory(
    d: float, delta: float | None, eps: float | None, gain: float | None, m: int
) -> StateFeedbackDesign:
    """linear-scalar whose f is NaN for 1e-3 < |x| < 2e-3: decaying trajectories meet it (not a growth)."""

    def f(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = x + 0.5 * u
        return np.where((np.abs(x) > 1e-3) & (np.abs(x) < 2e-3), np.nan, out)

    system = RetardedSystem(f, 1, 1, name="nan band")
    return state_feedback(system, linear_controller([[-4.0]]), d=d, L_f=1.0, eps=eps, gain=gain, m=m)


def test_divergence_is_certain_or_the_point_is_undecided(tmp_path: Path) -> None:
    # an unstable root with growth: diverged, and the bound it lies above is refuted (exit 1)
    spec = SweepSpec(unstable_plant_factory, m=(6,), d=(0.5,), eps=(1.0,), n_histories=2, T=10.0, extensions=0)
    result = run_sweep(spec, tmp_path / "unstable.jsonl", executor="serial", progress=False)
    (rec,) = result.records
    assert (rec.verdict, rec.divergence) == ("violated", "unstable root") and rec.abscissa == pytest.approx(1.0)
    assert "root 1+0j" in rec.failure
    assert {c.verdict for c in result.checks()} == {"violated"} and result.exit_code == 1
    # the same loop run long enough to pass the blow-up threshold: a blow-up after growth
    blown = run_sweep(dataclasses.replace(spec, T=40.0), tmp_path / "blown.jsonl", executor="serial", progress=False)
    (rec,) = blown.records
    assert (rec.verdict, rec.divergence, rec.blown_up) == ("violated", "blow-up", 2) and "blew up" in rec.failure
    # a stable loop whose f turns NaN on the way to 0 is not a divergence: undecided
    # (numpy engine: a traced kernel of this f would be compiled for this one test, about 30 s cold)
    spec = SweepSpec(
        nan_band_factory, m=(2,), d=(1.0,), eps=(1.0,), n_histories=2, T=20.0, extensions=1, engine="numpy"
    )
    (rec,) = run_sweep(spec, tmp_path / "nan.jsonl", executor="serial", progress=False).records
    assert (rec.verdict, rec.divergence, rec.blown_up, rec.extensions) == ("inconclusive", "", 2, 1)
    assert "non-finite" in rec.failure and "not evidence of growth" in rec.failure


# ------------------------------------------------------------------------------------------ errors across processes
# Issue #18 item 8: an InputError raised in a worker of the default process executor became BrokenProcessPool
# (exit 1, not 2), because InputError did not pickle.


def test_input_error_in_a_worker_reaches_the_caller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = SweepSpec("linear-scalar", m=(1, 2), delta=(0.5,), n_histories=1, T=5.0)  # build() raises in the worker
    with pytest.raises(InputError, match="can only be swept for a lure_system") as info:
        run_sweep(spec, tmp_path / "w.jsonl", executor="process", workers=2, progress=False)
    assert info.value.argument == "delta" and info.value.value == 0.5
    out = str(tmp_path / "cli.jsonl")
    assert main(["sweep", "linear-scalar", "--m", "1", "--delta", "0.5", "--executor", "process", "--out", out]) == 2
    assert "error: delta=0.5: can only be swept" in capsys.readouterr().err


def test_a_factory_that_does_not_pickle_is_refused_before_any_work(tmp_path: Path) -> None:
    def local_factory(
        d: float, delta: float | None, eps: float | None, gain: float | None, m: int
    ) -> StateFeedbackDesign:
        return counting_factory(d, delta, eps, gain, m)

    spec = SweepSpec(local_factory, m=(1,), d=(1.0,), eps=(1.0,), n_histories=1)
    with pytest.raises(InputError, match="must pickle to be sent to worker processes \\(executor='process'"):
        run_sweep(spec, tmp_path / "p.jsonl", executor="process", progress=False)
    assert not (tmp_path / "p.jsonl").exists()


# ------------------------------------------------------------------------------------------------ the results file
# Issue #18 item 6: `sweep --out` on an existing file whose last line lacks a newline cut that line as a
# "truncated record" (a user's note, a minified JSON file, or the last record of a complete results file).
# Item 7: tampered or duplicated records changed the reported minimal m and verdicts while the run said ok.


def _cli(path: Path, *extra: str) -> int:
    return main(
        [
            "sweep",
            "linear-scalar",
            "--m",
            "1",
            "2",
            "3",
            "4",
            "--d",
            "0.5",
            "1.0",
            "1.5",
            "--N",
            str(N),
            "--T",
            str(T),
            "--executor",
            "serial",
            "--out",
            str(path),
            *extra,
        ]
    )


@pytest.mark.parametrize("text", ["remember to rerun with N = 16", '{"a":1,"b":[1,2]}', "\n\n", "x\ny\n"])
def test_a_foreign_file_is_refused_and_left_untouched(
    tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "notes.txt"
    path.write_text(text)
    assert _cli(path) == 2
    assert "is not a seqpred-verify sweep results file" in capsys.readouterr().err
    assert path.read_text() == text


def test_a_complete_last_record_without_newline_is_kept(tmp_path: Path, serial: SweepResult) -> None:
    lines = Path(serial.path).read_bytes().splitlines(keepends=True)
    assert len(lines) == 1 + 12
    path = tmp_path / "nonl.jsonl"
    kept = b"".join(lines[:-2]) + lines[-2].rstrip(b"\n")  # the header, 11 records, the 11th without its newline
    path.write_bytes(kept)
    assert len(load_records(path, serial.spec)) == 11
    result = run_sweep(serial.spec, path, executor="serial", progress=False)
    assert result.computed == 1 and _strip(result.records) == _strip(serial.records)
    data = path.read_bytes()
    assert data.startswith(kept) and data[len(kept) : len(kept) + 1] == b"\n"  # nothing cut, the newline added
    assert len(data.splitlines()) == 13 and data.endswith(b"\n")


def test_an_incomplete_last_record_is_refused_with_the_command_that_removes_it(
    tmp_path: Path, serial: SweepResult
) -> None:
    data = Path(serial.path).read_bytes()
    cut = data[: len(data) - 40]  # the last record cut short (a crash mid-write)
    path = tmp_path / "cut.jsonl"
    path.write_bytes(cut)
    keep = cut.rfind(b"\n") + 1
    with pytest.raises(InputError, match=rf"ends with an incomplete line 13 .*truncate -s {keep} "):
        run_sweep(serial.spec, path, executor="serial", progress=False)
    assert path.read_bytes() == cut
    path.write_bytes(cut[:keep])  # the user's fix, as the message says
    assert run_sweep(serial.spec, path, executor="serial", progress=False).computed == 1


def test_a_file_of_the_earlier_layout_is_refused(tmp_path: Path, serial: SweepResult) -> None:
    path = tmp_path / "v1.jsonl"
    old = "".join(r.to_json() + "\n" for r in serial.records)  # version 1: records only, no header, no checksum
    path.write_text(old)
    with pytest.raises(InputError, match="no header"):
        run_sweep(serial.spec, path, executor="serial", progress=False)
    assert path.read_text() == old


def _edit(line: bytes, recompute: bool, **changes: object) -> bytes:
    entries = json.loads(line)
    entries.update(changes)
    if recompute:
        entries["checksum"] = sweep_file.checksum(entries)
    return (json.dumps(entries, sort_keys=True) + "\n").encode()


def test_a_tampered_record_is_refused(tmp_path: Path, serial: SweepResult, capsys: pytest.CaptureFixture[str]) -> None:
    lines = Path(serial.path).read_bytes().splitlines(keepends=True)
    i = next(i for i, line in enumerate(lines) if json.loads(line).get("key") == "d=1.0|delta=own|eps=1.0|m=1")
    assert json.loads(lines[i])["verdict"] == "violated"  # d = 1, m = 1: unstable
    path = tmp_path / "tampered.jsonl"
    forged = lines[:i] + [_edit(lines[i], False, converged=True, verdict="holds")] + lines[i + 1 :]
    path.write_bytes(b"".join(forged))
    assert _cli(path) == 2
    assert f"line {i + 1} fails its checksum" in capsys.readouterr().err
    assert path.read_bytes() == b"".join(forged)
    # a record rewritten with a valid checksum but a key that contradicts its fields is refused too
    path.write_bytes(b"".join(lines[:i] + [_edit(lines[i], True, m=5)] + lines[i + 1 :]))
    with pytest.raises(InputError, match=f"line {i + 1} contradicts itself"):
        load_records(path, serial.spec)


def test_duplicated_records_are_reported(
    tmp_path: Path, serial: SweepResult, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = Path(serial.path).read_bytes().splitlines(keepends=True)
    path = tmp_path / "dup.jsonl"
    path.write_bytes(b"".join(lines + [_edit(lines[3], True, seconds=99.0)]))  # the same point again (another run)
    assert _cli(path, "--json") == 3
    doc = json.loads(capsys.readouterr().out)
    assert doc["computed"] == 0 and doc["notes"] == [
        f"line 14 repeats the record of line 4 ({json.loads(lines[3])['key']}); used once"
    ]
    assert [c["m_min"] for c in doc["columns"]] == [1, 2, 3]
    # a second record of a point that differs (here a forged verdict with a recomputed checksum) is refused
    path.write_bytes(b"".join(lines + [_edit(lines[3], True, converged=False, verdict="violated")]))
    assert _cli(path) == 2
    assert "lines 4 and 14 hold different records of the point" in capsys.readouterr().err
