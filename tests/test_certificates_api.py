"""The certificates package as a whole: its import cost, its frozen result types, the one solver-fallback loop."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from seqpred_verify.certificates import (
    DelayMargin,
    LmiSolution,
    SearchRecord,
    StabilityCertificate,
    certified_delay_margin,
    krasovskii_certificate,
    linear_dde,
)
from seqpred_verify.certificates.sdp import first_optimal, solver_order

ROOT = Path(__file__).resolve().parents[1]


def test_importing_the_certificates_does_not_import_the_conic_solvers():
    """cvxpy, Clarabel and SCS are imported by the functions that solve with them only."""
    code = "import sys, seqpred_verify.certificates; print(*(m in sys.modules for m in ('cvxpy', 'clarabel', 'scs')))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]


def test_result_types_are_frozen_and_built_by_keyword():
    dde = linear_dde([[-1.0]], [(1.0, [[-0.5]])])
    cert = krasovskii_certificate(dde, order=1)
    margin = certified_delay_margin([[-1.0]], [[0.5]], order=0, h_max=2.0)
    for value in (cert, cert.search, cert.solution, margin):
        assert dataclasses.is_dataclass(value) and type(value).__dataclass_params__.frozen
        with pytest.raises(dataclasses.FrozenInstanceError):
            value.message = "x"
    assert isinstance(cert.solution, LmiSolution) and isinstance(cert.search, SearchRecord)
    assert isinstance(margin, DelayMargin) and margin.lower == 2.0
    again = StabilityCertificate(
        dde=cert.dde,
        functional=cert.functional,
        verdict=cert.verdict,
        rate=cert.rate,
        c=cert.c,
        rates=cert.rates,
        search=cert.search,
        solution=cert.solution,
    )
    assert again.statement == cert.statement and again.P is cert.P and again.solves == cert.solves


def test_first_optimal_tries_each_solver_until_one_is_optimal():
    """Statuses "NAME: status" joined by "; ", a raising solver is "solver error (...)", options go to the first."""
    seen = []

    def attempt(name, options):
        seen.append((name, dict(options)))
        if name == "A":
            raise ValueError("bad option")
        return ("iteration limit", None) if name == "B" else ("optimal", np.ones(1))

    out = first_optimal(solver_order("A", ("C", "B", "A"), True), attempt, {"x": 1})
    assert out.status == "A: solver error (ValueError: bad option); C: optimal" and out.solver == "C"
    assert seen == [("A", {"x": 1}), ("C", {})] and out.value is not None
    none = first_optimal(solver_order("B", ("A", "B"), False), attempt, {})
    assert none.status == "B: iteration limit" and none.value is None and none.solver is None
    assert first_optimal((), attempt, {}).status == "not run"
