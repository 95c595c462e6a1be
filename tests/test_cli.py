"""The ``seqpred-verify`` command line: one JSON document per command, exit codes that follow the verdicts."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import textwrap
import types

import numpy as np
import pytest
from scipy.special import lambertw

from seqpred_verify.cli.main import main
from seqpred_verify.report import exit_code, validate
from seqpred_verify.verdict import Check

REPO = pathlib.Path(__file__).resolve().parents[1]

FACTORIES = textwrap.dedent("""
    from seqpred_verify import linear_controller, state_feedback
    from seqpred_verify.control.examples import PENDULUM_ALPHA, get_example, linear_scalar_system, pendulum


    def good():
        # x' = x + 0.5 u(t - 1): L_f = 1 exactly, gain 2, m = 7 > k (L_f + k) d / eps = 6
        return state_feedback(linear_scalar_system(), linear_controller([[-4.0]]), d=1.0, L_f=1.0, eps=1.0, m=7)


    def bad():
        # the pendulum with a claimed L_f = 0.5 (its constant is 1.03): (Lf) is violated
        return state_feedback(pendulum(1.0), linear_controller(PENDULUM_ALPHA), d=2.0, L_f=0.5, gain=1.3, m=4)


    def example():
        return get_example("linear-scalar")


    def not_a_design():
        return 42
""")


@pytest.fixture
def factories(tmp_path, monkeypatch):
    (tmp_path / "h9_user_designs.py").write_text(FACTORIES)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "h9_user_designs"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_examples_json(capsys):
    code, out, _ = run(capsys, "examples", "--json")
    rows = json.loads(out)
    assert code == 0
    assert {r["name"] for r in rows} >= {"pendulum-s1", "pendulum-s2", "pendulum-o1", "scalar-cubic"}


def test_check_paper_design_is_violated(capsys):
    code, out, _ = run(capsys, "check", "pendulum-s1", "--json")
    doc = json.loads(out)
    records = {r["id"]: r for r in doc["checks"]}
    assert code == 1 == doc["exit_code"]
    for r in doc["checks"]:
        assert set(r) >= {"id", "verdict", "message", "certified"} and r["verdict"] in (
            "holds",
            "violated",
            "inconclusive",
        )
    lf = records["lipschitz.f"]
    assert lf["verdict"] == "violated" and lf["claimed"] == 1.0
    assert lf["lower"] == pytest.approx(1.03, rel=1e-6) and lf["upper"] == pytest.approx(1.03, rel=1e-6)
    cert = records["assumption1"]
    assert cert["verdict"] == "holds" and 0 < cert["rate"] <= cert["exact_rate_linearised"] * (1 + 1e-9)
    plant = records["linearisation.plant"]
    assert plant["rate"] == pytest.approx(cert["exact_rate_linearised"], rel=1e-6)  # two independent linearisations


def test_check_user_factories_exit_codes(capsys, factories):
    code, out, _ = run(capsys, "check", f"{factories}:good", "--json")
    doc = json.loads(out)
    assert code == 0 and {r["verdict"] for r in doc["checks"]} == {"holds"}
    code, out, _ = run(capsys, "check", f"{factories}:bad", "--json")
    doc = json.loads(out)
    violated = {r["id"] for r in doc["checks"] if r["verdict"] == "violated"}
    assert code == 1 and "lipschitz.f" in violated
    code, out, _ = run(capsys, "check", f"{factories}:example")  # an Example is accepted: its design is checked
    # linear-scalar has m = 5 <= k (L_f + k) d / eps = 6: only the corrected bound fails
    assert code == 1 and "14 holds, 1 violated, 0 inconclusive" in out
    assert [line.split()[0] for line in out.splitlines() if "bound.corrected" in line] == ["violated"]


@pytest.mark.parametrize("spec", ["no-such-example", "h9_nowhere.module:factory", "{m}:missing", "{m}:not_a_design"])
def test_check_bad_input_exits_2(capsys, factories, spec):
    code, out, err = run(capsys, "check", spec.format(m=factories), "--json")
    assert code == 2 and out == ""
    assert err.startswith("error: design=") and "Fix:" in err


def test_exit_code_rule():
    holds = Check("a", "holds", "ok")
    assert exit_code([holds]) == 0
    assert exit_code([holds, Check("b", "inconclusive", "?")]) == 3
    assert exit_code([holds, Check("b", "inconclusive", "?"), Check("c", "violated", "no")]) == 1


def test_simulate_json_with_stage_rates(capsys):
    code, out, _ = run(capsys, "simulate", "linear-scalar", "--T", "20", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "converged" and doc["engine"] in ("numpy", "compiled", "lure")
    assert doc["T"] == pytest.approx(20.0)
    assert 0 <= doc["final_state_norm"] < 1e-3 * doc["max_state_norm"]
    assert [s["index"] for s in doc["stages"]] == [1, 2, 3, 4, 5]
    H = 1.0 / 5  # e_1' = e_1 - 2 e_1(t - H): rightmost root from Lambert W
    exact = float(-(1.0 + lambertw(-2.0 * H * np.exp(-H), 0) / H).real)
    assert doc["stages"][0]["rate"] == pytest.approx(exact, rel=1e-3)


def test_simulate_output_feedback_has_observer_stage(capsys):
    code, out, _ = run(capsys, "simulate", "pendulum-o1", "--T", "4", "--json")
    doc = json.loads(out)
    assert [s["index"] for s in doc["stages"]] == list(range(21))  # observer 0, predictors 1..20
    assert doc["stages"][0]["name"] == "observer"
    assert code == (0 if doc["status"] == "converged" else 1) == 1  # 4 s is too short to converge
    assert doc["max_state_norm"] >= doc["final_state_norm"] > 0


def test_report_and_reproduce_write_folders(capsys, tmp_path):
    code, out, _ = run(
        capsys,
        "report",
        "linear-scalar",
        "--out",
        str(tmp_path / "one"),
        "--T",
        "12",
        "--random",
        "2",
        "--no-m-search",
        "--json",
    )
    doc = json.loads(out)
    assert code == 0 and doc["ok"] and doc["reports"]["linear-scalar"]["status"] == "converged"
    files = doc["reports"]["linear-scalar"]["files"]
    for key in ("data", "markdown", "html", "transient", "prediction", "stages", "property"):
        assert os.path.getsize(files[key]) > 0
    assert validate(json.loads(pathlib.Path(files["data"]).read_text())) == []
    code, out, _ = run(
        capsys,
        "reproduce",
        "--only",
        "linear-scalar",
        "--out",
        str(tmp_path / "all"),
        "--T",
        "12",
        "--random",
        "2",
        "--no-m-search",
    )
    assert code == 0 and "linear-scalar" in out
    assert (tmp_path / "all" / "linear-scalar" / "data.json").read_bytes() == pathlib.Path(files["data"]).read_bytes()


def test_proofs_subcommand_runs_proofs_main(capsys, monkeypatch):
    seen = []
    fake = types.ModuleType("seqpred_verify._proofs.run")
    fake.main = lambda argv=None: seen.append(argv) or 7
    monkeypatch.setitem(sys.modules, "seqpred_verify._proofs.run", fake)
    code, _, _ = run(capsys, "proofs", "--quick")
    assert code == 7 and seen == [["--quick"]]


def test_entry_point_process_exit_code(factories, tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(tmp_path)]), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-m", "seqpred_verify.cli", "check", f"{factories}:bad", "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 1
    assert json.loads(proc.stdout)["exit_code"] == 1
    assert proc.stderr == ""  # no progress bar or warnings when stderr is not a terminal
