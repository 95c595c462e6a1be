"""``reproduce`` in worker processes: the same bytes as one case after another, and ``collect`` on given checks.

The reference is :func:`~seqpred_verify.report.build.reproduce` with ``jobs=1`` (every case in this process, one
after another, as before the workers): with two workers every file of every report must be byte-identical.
"""

from __future__ import annotations

from pathlib import Path

import pytest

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
    one = reproduce(tmp_path / "one", cases, jobs=1, show_progress=False, **OPTIONS)
    two = reproduce(tmp_path / "two", cases, jobs=2, show_progress=False, **OPTIONS)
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
