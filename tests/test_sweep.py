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
    assert table[3].startswith("| 1 | own | 1 | 3 | 1..4 (4) | 2, 3, 4 | 2 | yes | (m) m > 4 (m >= 5) | m > 6")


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
    assert len(path.read_text().splitlines()) == 5 and len(CALLS) == 5
    first = list(CALLS)
    CALLS.clear()
    FAIL_AFTER.clear()
    resumed = run_sweep(spec, path, executor="serial", progress=False)
    assert resumed.computed == 7 and len(CALLS) == 7
    assert not set(first) & set(CALLS)  # no point recomputed
    assert len(path.read_text().splitlines()) == 12
    # the factory builds the same designs as the example: same records as an uninterrupted run
    assert [{k: v for k, v in r.items() if k != "spec"} for r in _strip(resumed.records)] == [
        {k: v for k, v in r.items() if k != "spec"} for r in _strip(serial.records)
    ]
    CALLS.clear()
    again = run_sweep(spec, path, executor="serial", progress=False)
    assert again.computed == 0 and not CALLS and _strip(again.records) == _strip(resumed.records)


def test_truncated_last_line_is_tolerated(tmp_path: Path, serial: SweepResult) -> None:
    path = tmp_path / "cut.jsonl"
    lines = open(serial.path).read().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][: len(lines[-1]) // 2])
    assert len(load_records(path)) == 11
    result = run_sweep(serial.spec, path, executor="serial", progress=False)
    assert result.computed == 1
    assert _strip(result.records) == _strip(serial.records)
    assert [json.loads(line)["key"] for line in path.read_text().splitlines()] == [
        json.loads(line)["key"] for line in lines
    ]  # the partial line was replaced, every line parses
    bad = tmp_path / "bad.jsonl"
    bad.write_text(lines[0][:20] + "\n" + lines[1] + "\n")
    with pytest.raises(InputError, match="line 1 is not a sweep record"):
        load_records(bad)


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
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and doc["computed"] == 2 and doc["columns"][0]["m_min"] == 2
    assert fig.stat().st_size > 0
    assert main(args[:-1]) == 0  # resumed: nothing computed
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
        == 1
    )  # no converging m in the grid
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
