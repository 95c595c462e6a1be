"""``reproduce`` in lanes: the same bytes as one case after another, ``collect`` on given checks, and the plan.

The reference is :func:`~seqpred_verify.report.lanes.reproduce` with ``jobs=1`` (every case in this process, one
after another, as before the lanes): with two lanes (this process and a spawned worker) every file of every report
must be byte-identical. The plan (:class:`~seqpred_verify.report.lanes._Plan`) is checked against the order its
rules give by hand.
"""

from __future__ import annotations

import gc
from pathlib import Path

import pytest

import seqpred_verify.report.lanes as lanes
from seqpred_verify.control.examples import get_example
from seqpred_verify.errors import InputError
from seqpred_verify.report import canonical_json, collect, design_checks, reproduce

OPTIONS = {"T": 4.0, "n_random": 1, "m_search": False}
SECOND = """import dataclasses
from seqpred_verify.control.examples import get_example
from seqpred_verify.model.history import ConstantHistory


def case():
    return dataclasses.replace(get_example("linear-scalar"), name="linear-scalar-b", x_history=ConstantHistory([-0.5]))
"""
"""A second cheap case (linear-scalar from the opposite initial data), imported from the current directory."""


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_two_workers_write_the_same_bytes_as_one_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "second.py").write_text(SECOND)
    cases = ("linear-scalar", "second.py:case")
    frozen = gc.get_freeze_count()
    one = reproduce(tmp_path / "one", cases, jobs=1, show_progress=False, **OPTIONS)
    two = reproduce(tmp_path / "two", cases, jobs=2, show_progress=False, **OPTIONS)
    assert gc.get_freeze_count() == frozen  # the lanes froze this process's objects only while they ran
    assert list(one) == list(two) == list(cases)
    assert one["linear-scalar"].data["simulation"] != one["second.py:case"].data["simulation"]
    sequential, parallel = _files(tmp_path / "one"), _files(tmp_path / "two")
    assert len(sequential) == 2 * 7 and sequential.keys() == parallel.keys()  # data.json, 4 PNG, .md, .html each
    assert [k for k in sequential if sequential[k] != parallel[k]] == []
    for name in cases:
        assert one[name].data == two[name].data
        assert [f.png for f in one[name].figures] == [f.png for f in two[name].figures]


def test_jobs_must_be_a_positive_integer(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="jobs"):
        reproduce(tmp_path, ["linear-scalar"], jobs=0, **OPTIONS)
    assert not (tmp_path / "linear-scalar").exists()


def test_collect_on_checks_computed_elsewhere_is_the_same_report() -> None:
    """reproduce computes a case's checks in one task and the rest of its report in another: the result must be the
    report collect builds in one go (the reference), byte for byte."""
    whole = collect("linear-scalar", **OPTIONS)
    checks = design_checks(get_example("linear-scalar").design, seed=0)
    assert len(checks) >= 10 and {c.verdict for c in checks} <= {"holds", "violated", "inconclusive"}
    split = collect("linear-scalar", checks=checks, **OPTIONS)
    assert canonical_json(split.data) == canonical_json(whole.data)
    assert [f.png for f in split.figures] == [f.png for f in whole.figures]


class _Kernels:
    """A stand-in for the background compiles: the cases in ``compiling`` are not ready."""

    def __init__(self, compiling: set[str]) -> None:
        self.compiling = compiling

    def ready(self, name: str) -> bool:
        return name not in self.compiling


def _drain(plan: lanes._Plan, order: list[int]) -> list[tuple[int, tuple[str, str] | None]]:
    return [(lane, plan.next(lane)) for lane in order]


def test_the_plan_gives_lane_0_the_checks_and_the_worker_the_first_cases() -> None:
    plan = lanes._Plan(["a", "b", "c", "d"], 2, _Kernels(set()))  # type: ignore[arg-type]
    got = _drain(plan, [1, 0, 0, 1, 0, 0, 1, 0, 1, 0])
    assert got == [
        (1, ("runs", "a")),  # the worker starts at once (its finish waits for a's checks)
        (0, ("checks", "a")),
        (0, ("checks", "b")),
        (1, ("runs", "b")),
        (0, ("checks", "c")),
        (0, ("checks", "d")),
        (1, ("runs", "c")),
        (0, ("runs", "d")),  # lane 0 takes the cases from the end once the checks are done
        (1, None),
        (0, None),
    ]


def test_the_plan_of_one_lane_is_every_check_then_every_case_in_order() -> None:
    plan = lanes._Plan(["a", "b", "c"], 1, _Kernels(set()))  # type: ignore[arg-type]
    assert [plan.next(0) for _ in range(7)] == [
        ("checks", "a"), ("checks", "b"), ("checks", "c"), ("runs", "a"), ("runs", "b"), ("runs", "c"), None,
    ]  # fmt: skip


def test_a_worker_helps_with_the_checks_while_the_kernel_compiles() -> None:
    kernels = _Kernels({"a", "b"})
    plan = lanes._Plan(["a", "b", "c"], 2, kernels)  # type: ignore[arg-type]
    assert _drain(plan, [1, 0, 1]) == [(1, ("checks", "a")), (0, ("checks", "b")), (1, ("checks", "c"))]
    assert plan.next(1) == ("runs", "a")  # no check left: the first case, whose kernel the lane then waits for
    kernels.compiling.clear()
    assert _drain(plan, [0, 1]) == [(0, ("runs", "c")), (1, ("runs", "b"))]


def test_a_failing_check_stops_every_lane_and_is_raised(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An error in lane 0 (this process) while the worker's finish waits for those checks: raised, no hang."""

    def broken(*args: object) -> None:
        raise ValueError("broken checks")

    monkeypatch.chdir(tmp_path)
    (tmp_path / "second.py").write_text(SECOND)
    monkeypatch.setattr(lanes, "_checks", broken)
    with pytest.raises(ValueError, match="broken checks"):
        reproduce(tmp_path / "out", ["linear-scalar", "second.py:case"], jobs=2, show_progress=False, **OPTIONS)
    assert not (tmp_path / "out").exists()


def test_the_command_line_called_with_argv_leaves_the_collector_alone(capsys: pytest.CaptureFixture[str]) -> None:
    """main() freezes the collector only as the program (argv None), which exits next; main(argv) does not."""
    from seqpred_verify.cli import main

    frozen = gc.get_freeze_count()
    assert main(["examples"]) == 0 and "pendulum-s1" in capsys.readouterr().out
    assert gc.get_freeze_count() == frozen
