"""The ``seqpred-verify`` command line: one JSON document per command, exit codes that follow the verdicts."""

from __future__ import annotations

import importlib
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
    # the cascade's records: field m of m.certified is the smallest certified m (tests/test_cascade.py)
    assert records["m.certified"]["m"] == 4 and records["m.certified"]["lower_limit"] == 3
    assert records["gas.certificate"]["verdict"] == "holds" and records["gas.certificate"]["log10_C"] > 0


def test_check_user_factories_exit_codes(capsys, factories):
    code, out, _ = run(capsys, "check", f"{factories}:good", "--json")
    doc = json.loads(out)
    assert code == 0 and {r["verdict"] for r in doc["checks"]} == {"holds"}
    code, out, _ = run(capsys, "check", f"{factories}:bad", "--json")
    doc = json.loads(out)
    violated = {r["id"] for r in doc["checks"] if r["verdict"] == "violated"}
    assert code == 1 and "lipschitz.f" in violated
    code, out, _ = run(capsys, "check", f"{factories}:example")  # an Example is accepted: its design is checked
    # linear-scalar has m = 5 <= k (L_f + k) d / eps = 6: only the corrected bound fails (the cascade certifies it)
    assert code == 1 and "17 holds, 1 violated, 0 inconclusive" in out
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
    code, out, err = run(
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
    lines = err.strip().splitlines()  # stderr is not a terminal here: progress as plain log lines, to the end
    assert lines[0].startswith("report linear-scalar: 1/5 (") and lines[-1].startswith("report linear-scalar: 5/5 (")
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


# ------------------------------------------------------------------------------------------ the front door


def test_version(capsys):
    from seqpred_verify import __version__

    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"seqpred-verify {__version__}"


def _subparsers():
    from seqpred_verify.cli.main import _parser

    parser = _parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return parser, action.choices


def test_every_option_of_every_subcommand_has_a_help_text(capsys):
    parser, subs = _subparsers()
    assert set(subs) == {"examples", "check", "simulate", "report", "reproduce", "sweep", "proofs", "warmup"}
    for name, sub in subs.items():
        for action in sub._actions:
            assert action.help and action.help.strip(), (name, action.dest)
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "``" not in out and ":mod:" not in out
    assert "exit codes:" in out and "4    internal error" in out and "130  interrupted" in out
    for name in subs:
        code, out, _ = run(capsys, name, "--help")
        assert code == 0 and "exit codes:" in out and f"{name}: exit 0" in out, name


def test_proofs_help_shows_its_options(capsys):
    code, out, _ = run(capsys, "proofs", "--help")
    assert code == 0
    assert "--only" in out and "--list" in out and "--report" in out
    assert "exit 0 when every obligation ran, whatever its verdict" in out


def test_counterexample_search_help_has_option_texts(capsys):
    from seqpred_verify.verify import counterexamples

    with pytest.raises(SystemExit) as info:
        counterexamples.main(["--help"])
    out = capsys.readouterr().out
    assert info.value.code == 0
    for option, text in (
        ("--theorem", "the theorem whose bound on m is searched"),
        ("--bound", "as printed, or as corrected"),
        ("--trials", "random trials per theorem"),
        ("--refine", "hill-climbing steps"),
        ("--seed", "seed of the random trials"),
        ("--show", "counterexamples printed per theorem"),
    ):
        assert option in out and text in " ".join(out.split()), option
    assert "exit codes: 0 when the search ran, whatever it found" in " ".join(out.split())


BAD_FACTORIES = textwrap.dedent("""
    def raises():
        raise RuntimeError("the rig is offline")

    NOT_CALLABLE = 3.5

    def not_a_design():
        return {"m": 4}
""")


@pytest.fixture
def computing(monkeypatch):
    """Every computation the commands start, replaced by a marker that fails the test when reached."""
    reached = []

    def marker(name):
        def stub(*args, **kwargs):
            reached.append(name)
            raise AssertionError(f"{name} was started before the input was checked")

        return stub

    import seqpred_verify.control.simulate as simulate_module
    import seqpred_verify.report.build as build
    import seqpred_verify.report.lanes as lanes
    import seqpred_verify.verify.sweep as sweep

    monkeypatch.setattr(build, "build_report", marker("build_report"))
    monkeypatch.setattr(lanes, "reproduce", marker("reproduce"))
    monkeypatch.setattr(build, "design_checks", marker("design_checks"))
    monkeypatch.setattr(sweep, "run_sweep", marker("run_sweep"))
    monkeypatch.setattr(simulate_module, "simulate", marker("simulate"))
    return reached


def _bad_inputs(tmp: pathlib.Path) -> list[tuple[str, list[str], str]]:
    (tmp / "afile").write_text("not a folder")
    (tmp / "latin1.jsonl").write_bytes(b"\xff\xfe caf\xe9\n")
    (tmp / "deep.jsonl").write_text("[" * 200_000 + "]" * 200_000 + "\n")
    (tmp / "notes.jsonl").write_text("my notes about the sweep\nsecond line\n")
    cases = [
        ("report --out a file", ["report", "linear-scalar", "--out", str(tmp / "afile")], "is a file, not a folder"),
        ("report --out under a file", ["report", "linear-scalar", "--out", str(tmp / "afile" / "sub")], "is a file"),
        ("reproduce --out a file", ["reproduce", "--out", str(tmp / "afile")], "is a file, not a folder"),
        ("reproduce --jobs 0", ["reproduce", "--jobs", "0"], "'0' is not an integer >= 1"),
        ("sweep --figure f.xyz", ["sweep", "linear-scalar", "--m", "1", "--figure", str(tmp / "f.xyz")], ".xyz"),
        (
            "sweep --out in a missing folder",
            ["sweep", "linear-scalar", "--m", "1", "--out", str(tmp / "missing" / "s.jsonl")],
            "does not exist",
        ),
        (
            "results file with bad encoding",
            ["sweep", "linear-scalar", "--m", "1", "--out", str(tmp / "latin1.jsonl")],
            "invalid start byte",
        ),
        (
            "results file nested too deep",
            ["sweep", "linear-scalar", "--m", "1", "--out", str(tmp / "deep.jsonl")],
            "RecursionError",
        ),
        (
            "a text file as results file",
            ["sweep", "linear-scalar", "--m", "1", "--out", str(tmp / "notes.jsonl")],
            "is not a seqpred-verify sweep results file",
        ),
        ("factory raises", ["check", "h6_bad_factories:raises"], "the factory raised RuntimeError: the rig is offline"),
        ("factory not callable", ["simulate", "h6_bad_factories:NOT_CALLABLE"], "not callable (it is of type float)"),
        ("factory returns a dict", ["report", "h6_bad_factories:not_a_design"], "is a dict, not an Example"),
        ("negative horizon", ["simulate", "linear-scalar", "--T", "-1"], "is not a finite number > 0"),
        ("zero predictors", ["sweep", "linear-scalar", "--m", "0"], "is not an integer >= 1"),
    ]
    if os.path.isdir("/proc/self"):  # a folder that cannot be created whatever the permissions (root included)
        cases.append(("report --out unwritable", ["report", "linear-scalar", "--out", "/proc/h6-x"], "not writable"))
    return cases


def test_bad_input_exits_2_before_computing(capsys, tmp_path, monkeypatch, computing):
    (tmp_path / "h6_bad_factories.py").write_text(BAD_FACTORIES)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "h6_bad_factories", raising=False)
    for what, argv, fragment in _bad_inputs(tmp_path):
        code, out, err = run(capsys, *argv)
        assert (code, out) == (2, ""), (what, code, err)
        assert fragment in err and ("error:" in err), (what, err)
        assert "Traceback" not in err, what
    assert computing == []


def test_a_crash_has_its_own_exit_code(capsys, monkeypatch):
    cli_main = importlib.import_module("seqpred_verify.cli.main")  # the module (the package exports main itself)

    def broken(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli_main, "_cmd_examples", broken)
    code, out, err = run(capsys, "examples")
    assert code == 4 and out == ""
    assert "internal error" in err and "Traceback" in err and "RuntimeError: a bug" in err


@pytest.mark.slow
def test_simulate_pendulum_o1_converges_at_the_default_horizon(capsys):
    """The README's own example: pendulum-o1 at its default T = 60 shows GAS evidence (at 30 it did not)."""
    code, out, _ = run(capsys, "simulate", "pendulum-o1", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "converged" and doc["T"] == pytest.approx(60.0)
