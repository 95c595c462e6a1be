"""A user's own design through every command and report, as a new user would run it (issue #17).

The end-to-end test writes a module with a design factory into a temporary folder and runs ``check``, ``simulate``,
``report`` and ``sweep`` on ``mymod:factory`` from that folder through a launcher that behaves like the installed
``seqpred-verify`` script (its own folder, not the current one, is ``sys.path[0]``), with ``PYTHONPATH`` naming only
this checkout (so that it is the code under test), never the user's folder. The references: the state names the
factory gave must appear in the report; the loop is linear in the range probed by the report (``|x| <= 1``, the
tanh channel only), so its plant decays at the exact rate of the linearisation, which ``check`` reports.
"""

from __future__ import annotations

import json
import os
import pathlib
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from seqpred_verify import (
    TANH,
    Example,
    SweepSpec,
    as_example,
    linear_controller,
    load_example,
    lure_system,
    run_sweep,
    state_feedback,
)
from seqpred_verify.errors import InputError

REPO = pathlib.Path(__file__).resolve().parents[1]

USER_MODULE = textwrap.dedent("""
    from seqpred_verify import TANH, Example, linear_controller, lure_system, state_feedback


    def cart():
        return lure_system(
            [[0.0, 1.0], [0.0, -0.5]],
            [[0.0], [1.0]],
            E=[[0.0], [0.3]],
            C_delayed={0.5: [[1.0, 0.0]]},  # tanh of the delayed position: no dummy delayed A matrix
            phi=TANH,
            name="cart with a delayed spring",
            state_names=("cart_position", "cart_velocity"),
            state_units=("m", "m/s"),
            input_names=("push",),
            input_units=("N",),
        )


    def factory():
        design = state_feedback(cart(), linear_controller([[-1.0, -1.5]], "u = -x1 - 1.5 x2"), d=0.5, L_f=1.5,
                                eps=0.5, m=6)
        return Example(design, [0.5, 0.0], [0.0, 0.0], T=20.0, name="cart", reference="the lab's notebook",
                       description="A cart held by a delayed, saturating spring.")


    def bare():
        return factory().design
""")

LAUNCHER = "import sys\nfrom seqpred_verify.cli import main\n\nif __name__ == '__main__':\n    sys.exit(main())\n"


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    home = tmp_path_factory.mktemp("user")
    (home / "mymod.py").write_text(USER_MODULE)
    (home / "designs").mkdir()
    (home / "designs" / "rig.py").write_text(USER_MODULE)
    (home / "bin").mkdir()
    (home / "bin" / "seqpred-verify.py").write_text(LAUNCHER)  # run by path: bin/, not the cwd, is sys.path[0]
    return home


def cli(home: pathlib.Path, *argv: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    launcher = home / "bin" / "seqpred-verify.py"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(REPO), OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, str(launcher), *argv], cwd=home, env=env, capture_output=True, text=True, timeout=timeout
    )


def test_user_design_through_every_command(user_dir: pathlib.Path) -> None:
    check = cli(user_dir, "check", "mymod:factory", "--json")
    assert check.returncode == 0, check.stderr
    records = {r["id"]: r for r in json.loads(check.stdout)["checks"]}
    assert records["assumption1"]["verdict"] == "holds" and records["assumption1"]["certified"]
    plant_rate = records["linearisation.plant"]["rate"]

    sim = cli(user_dir, "simulate", "mymod:factory", "--json")
    assert sim.returncode == 0, sim.stderr
    doc = json.loads(sim.stdout)
    assert doc["status"] == "converged" and doc["T"] == pytest.approx(20.0)
    assert [s["name"] for s in doc["final_state"]] == ["cart_position", "cart_velocity"]
    assert [s["unit"] for s in doc["final_state"]] == ["m", "m/s"]
    assert "simulate cart: 2/2" in sim.stderr  # progress as log lines off a terminal, to the last step

    rep = cli(
        user_dir, "report", "mymod:factory", "--out", "rep", "--T", "20", "--random", "2", "--no-m-search", "--json"
    )
    assert rep.returncode == 0, rep.stderr
    assert "report cart: 5/5" in rep.stderr
    md = (user_dir / "rep" / "report.md").read_text()
    assert "cart_position (m), cart_velocity (m/s)" in md and "push (N)" in md
    assert "A cart held by a delayed, saturating spring." in md and "the lab's notebook" in md
    assert "paper" not in md.split("## Lipschitz bounds")[0].lower()  # worded from the design, not the paper
    data = json.loads((user_dir / "rep" / "data.json").read_text())
    assert data["example"]["signals"]["states"] == [
        {"name": "cart_position", "unit": "m"},
        {"name": "cart_velocity", "unit": "m/s"},
    ]
    assert data["example"]["source"] == "mymod:factory" and data["example"]["from_paper"] is False
    envelope = data["simulation"]["plant_envelope"]
    assert envelope["kind"] == "exponential"
    assert envelope["rate"] == pytest.approx(plant_rate, rel=0.1)  # the linearisation's exact rate

    sweep = cli(
        user_dir,
        "sweep",
        "mymod:factory",
        "--m",
        "1",
        "2",
        "8",  # above the corrected bound m > 7, so the bound checks are decided (else exit 3: left open)
        "--N",
        "2",
        "--T",
        "20",
        "--executor",
        "serial",
        "--out",
        "sw.jsonl",
        "--figure",
        "map.png",
        "--json",
    )
    assert sweep.returncode == 0, sweep.stderr
    columns = json.loads(sweep.stdout)["columns"]
    assert [c["m_min"] for c in columns] == [1] and (user_dir / "map.png").stat().st_size > 10_000
    assert "sweep cart: 3/3" in sweep.stderr


def test_a_path_to_a_file_and_a_bare_design(user_dir: pathlib.Path) -> None:
    out = cli(user_dir, "check", "designs/rig.py:bare")
    assert out.returncode == 0, out.stderr
    assert "16 holds, 0 violated, 0 inconclusive" in out.stdout


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ("def factory():\n    raise ZeroDivisionError('oops')\n", "the factory raised ZeroDivisionError: oops"),
        ("factory = 42\n", "not callable (it is of type int)"),
        ("def factory():\n    return 'a design?'\n", "is a str, not an Example or a design"),
        ("import no_such_module_h6\n", "could not import"),
        ("def other():\n    pass\n", "has no attribute 'factory'"),
    ],
)
def test_load_example_errors_name_the_design(tmp_path, monkeypatch, body: str, fragment: str) -> None:
    (tmp_path / "h6_badmod.py").write_text(body)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "h6_badmod", raising=False)
    with pytest.raises(InputError) as info:
        load_example("h6_badmod:factory")
    assert info.value.argument == "design" and fragment in str(info.value)


def test_load_example_imports_from_the_current_directory(tmp_path, monkeypatch) -> None:
    (tmp_path / "h6_cwdmod.py").write_text(USER_MODULE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "h6_cwdmod", raising=False)
    ex = load_example("h6_cwdmod:factory")
    assert ex.name == "cart" and ex.source == "h6_cwdmod:factory" and ex.design.m == 6
    assert ex.design.system.state_names == ("cart_position", "cart_velocity")
    rebuilt = pickle.loads(pickle.dumps(ex))  # pickles by reference: rebuilt from its source, not copied
    assert rebuilt is not ex and rebuilt.design.m == 6 and rebuilt.name == "cart"


def _cart_design(m: int = 6):
    system = lure_system(
        [[0.0, 1.0], [0.0, -0.5]],
        [[0.0], [1.0]],
        E=[[0.0], [0.3]],
        C_delayed={0.5: [[1.0, 0.0]]},
        phi=TANH,
        name="cart",
        state_names=("p", "v"),
    )
    return state_feedback(system, linear_controller([[-1.0, -1.5]]), d=0.5, L_f=1.5, eps=0.5, m=m)


def test_a_bare_design_gets_default_data_and_says_so() -> None:
    ex = as_example(_cart_design())
    np.testing.assert_array_equal(ex.x_history(np.zeros(1)), [[[1.0, 1.0]]])
    np.testing.assert_array_equal(ex.z_history(np.zeros(1)), [[[0.0, 0.0]]])
    assert ex.T == pytest.approx(10 * (0.5 + 0.5)) and ex.report_T == pytest.approx(2 * ex.T)
    assert "No initial data given" in ex.notes[0] and ex.name == "cart" and not ex.from_paper
    assert ex.title == "cart, state feedback: d = 0.5, delta = 0.5, m = 6, gain 2"


def test_example_rejects_a_batch_of_histories() -> None:
    with pytest.raises(InputError) as info:
        Example(_cart_design(), [[1.0, 0.0], [0.5, 0.0]])
    assert info.value.argument == "x_history" and "batch 1" in str(info.value)


def test_run_sweep_takes_an_example_object(tmp_path) -> None:
    ex = Example(_cart_design(), [0.5, 0.0], T=12.0, name="cart-object")
    spec = SweepSpec(ex, m=(1, 2), n_histories=2, T=12.0)
    with pytest.raises(InputError) as info:  # its controller is a closure: it cannot go to worker processes
        run_sweep(spec, tmp_path / "p.jsonl", executor="process", progress=False)
    assert info.value.argument == "design" and "executor='serial'" in str(info.value)
    assert not (tmp_path / "p.jsonl").exists()  # refused before anything was computed or written
    result = run_sweep(spec, tmp_path / "s.jsonl", executor="serial", progress=False)
    assert [c.m_min for c in result.minimal_m()] == [1]
    assert [r.d for r in result.records] == [0.5, 0.5]


def test_plain_system_check_explains_the_structure(tmp_path) -> None:
    """A plain RetardedSystem: `check` says why the certificates are inconclusive and offers the recovered form."""
    module = textwrap.dedent("""
        import numpy as np
        from seqpred_verify import RetardedSystem, linear_controller, state_feedback

        def f(x, xd, u):
            return np.stack([x[..., 1], -0.5 * x[..., 1] + 0.3 * np.tanh(xd[..., 0, 0]) + u[..., 0]], axis=-1)

        def factory():
            system = RetardedSystem(f=f, n=2, p=1, delays=(0.5,), name="plain cart")
            return state_feedback(system, linear_controller([[-1.0, -1.5]]), d=0.5, L_f=1.5, eps=0.5, m=6)
    """)
    (tmp_path / "plainmod.py").write_text(module)
    launcher = tmp_path / "bin" / "seqpred-verify.py"
    launcher.parent.mkdir()
    launcher.write_text(LAUNCHER)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(REPO)}
    proc = subprocess.run(
        [sys.executable, str(launcher), "check", "plainmod:factory"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 3, proc.stderr  # inconclusive only: no certificate without the structure
    assert "is a plain RetardedSystem: the certificates" in proc.stdout
    assert "recovered the Lur'e form by probing: 1 nonlinearity channel(s) (tanh)" in proc.stdout
    assert "C_delayed={0.5: [[1.0, 0.0]]}" in proc.stdout and "phi=[TANH]" in proc.stdout
