"""Recovering the Lur'e structure of a plain RetardedSystem by probing (seqpred_verify.model.infer).

References: systems written as plain functions whose structured form is known because the same system is also
built with :func:`lure_system` (the paper's pendulum, Remark 2's strict-feedback chain): the recovered matrices
must equal those, and the certificates computed on the recovered structure must equal the ones on the original.
Systems outside the form must be refused with the step that failed.
"""

from __future__ import annotations

import numpy as np
import pytest

from seqpred_verify import (
    SAT,
    SIN,
    TANH,
    Nonlinearity,
    RetardedSystem,
    check_assumptions,
    infer_lure,
    linear_controller,
    lure_system,
    state_feedback,
)
from seqpred_verify.control.examples import PENDULUM_ALPHA, pendulum, strict_feedback_chain
from seqpred_verify.errors import InputError


def plain(system: RetardedSystem, **names: object) -> RetardedSystem:
    """The same system as a plain function: no structure attached."""
    return RetardedSystem(
        f=lambda x, xd, u: system.f(x, xd, u),
        n=system.n,
        p=system.p,
        delays=system.delays,
        h=None if system.h is None else (lambda x: system.h(x)),  # type: ignore[misc]
        q=system.q,
        name=f"plain {system.name}",
        **names,  # type: ignore[arg-type]
    )


def assert_same_structure(found, reference) -> None:
    np.testing.assert_allclose(found.A, reference.A, atol=1e-9)
    np.testing.assert_allclose(found.B, reference.B, atol=1e-12)
    np.testing.assert_allclose(found.E, reference.E, atol=1e-9)
    np.testing.assert_allclose(found.C, reference.C, atol=1e-9)
    assert [p.name for p in found.phi] == [p.name for p in reference.phi]


def test_pendulum_is_recovered_exactly() -> None:
    reference = pendulum(1.0)
    result = infer_lure(plain(reference, state_names=("theta", "omega")))
    assert result.found and result.reasons == ()
    assert_same_structure(result.structure, reference.structure)
    np.testing.assert_allclose(result.structure.H, [[1.0, 0.0]])
    assert result.max_error < 1e-12 and result.samples == 600
    # the recovered system keeps the user's own f and names, with the structure attached
    assert result.system.structure is result.structure and result.system.state_names == ("theta", "omega")
    assert (
        "E=[[0.0], [0.98]]" in result.code
        and "phi=[SIN]" in result.code
        and "state_names=('theta', 'omega')" in (result.code)
    )


def test_strict_feedback_chain_with_delayed_arguments() -> None:
    reference, _, _ = strict_feedback_chain(3, delta=0.5, c=0.2)  # three sin channels of x_i(t - 0.5)
    result = infer_lure(plain(reference))
    assert result.found
    assert_same_structure(result.structure, reference.structure)
    assert "C_delayed={0.5:" in result.code and "delayed=" not in result.code.replace("C_delayed", "")


def test_code_rebuilds_the_system() -> None:
    reference = pendulum(2.0)
    result = infer_lure(plain(reference))
    namespace = {"lure_system": lure_system, "SIN": SIN, "TANH": TANH, "SAT": SAT}
    rebuilt = eval(result.code, namespace)  # the printed call is the structure
    rng = np.random.default_rng(3)
    x, xd, u = rng.standard_normal((50, 2)), rng.standard_normal((50, 1, 2)), rng.standard_normal((50, 1))
    np.testing.assert_allclose(rebuilt.f(x, xd, u), reference.f(x, xd, u), atol=1e-12)


def test_certificate_on_the_recovered_structure_matches_the_original() -> None:
    reference = pendulum(1.0)
    controller = linear_controller(PENDULUM_ALPHA)
    recovered = infer_lure(plain(reference)).system
    checks = {}
    for name, system in (("reference", reference), ("recovered", recovered), ("plain", plain(reference))):
        design = state_feedback(system, controller, d=2.0, L_f=1.0, gain=1.3, m=4)
        checks[name] = {c.id: c for c in check_assumptions(design)}
    ref, rec = checks["reference"]["assumption1"], checks["recovered"]["assumption1"]
    assert ref.verdict == "holds" and ref.certified
    # the recovered system keeps the user's own f: that f equals the structure is only sampled, so the
    # certificate's verdict cannot be "holds" (issue #18); its rate is the reference's all the same
    assert rec.verdict == "inconclusive" and not rec.certified
    status = {h["id"]: h["status"] for h in rec.evidence["hypotheses"]}
    assert status["structure.f"] == "sampled" and "lure_system" in rec.message
    assert rec.evidence["rate"] == pytest.approx(ref.evidence["rate"], rel=1e-6)
    assert not checks["plain"]["assumption1"].certified  # without the structure: simulation evidence only


@pytest.mark.parametrize(
    ("f", "fragment"),
    [
        (lambda x, xd, u: -x + u**3, "u does not enter f linearly"),
        (
            lambda x, xd, u: np.stack([np.sin(x[..., 0]) + np.tanh(x[..., 1]) + u[..., 0], -x[..., 1]], -1),
            "component 1 (x_1') has a nonlinear part that depends on more than one linear combination",
        ),
        (lambda x, xd, u: -x + np.arctan(x) + u, "matches none of ['sin', 'tanh', 'sat']"),
        (lambda x, xd, u: -x + u + 1.0, "f(0, 0, 0) = [1.0] != 0"),
    ],
)
def test_systems_outside_the_form_are_refused_with_the_reason(f, fragment) -> None:
    n = 2 if "component 1" in fragment else 1
    result = infer_lure(RetardedSystem(f=f, n=n, p=1))
    assert not result.found and result.system is None and result.code == ""
    assert any(fragment in r for r in result.reasons), result.reasons
    assert result.summary().startswith("no Lur'e form recovered: ")


def test_a_user_nonlinearity_as_candidate() -> None:
    arctan = Nonlinearity("arctan", np.arctan, 0.0, 1.0)
    system = RetardedSystem(f=lambda x, xd, u: -x + 0.5 * np.arctan(2.0 * x) + u, n=1, p=1)
    result = infer_lure(system, candidates=(SIN, arctan))
    assert result.found and result.structure.phi == (arctan,)
    assert result.structure.E[0, 0] * result.structure.C[0, 0, 0] == pytest.approx(1.0, rel=1e-9)  # 0.5 * 2
    assert result.structure.C[0, 0, 0] == pytest.approx(2.0, rel=1e-9)
    assert result.structure.A[0, 0, 0] == pytest.approx(-1.0, abs=1e-9)


def test_a_linear_system_has_no_channel() -> None:
    result = infer_lure(RetardedSystem(f=lambda x, xd, u: -x + 0.2 * xd[..., 0, :] + u, n=1, p=1, delays=(1.0,)))
    assert result.found and result.structure.E.shape == (1, 0)
    np.testing.assert_allclose(result.structure.A[:, 0, 0], [-1.0, 0.2], atol=1e-12)
    assert result.summary().startswith("recovered the Lur'e form by probing: linear;")


def test_a_nonlinear_output_is_noted() -> None:
    system = RetardedSystem(f=lambda x, xd, u: -x + u, n=1, p=1, h=lambda x: np.sin(x), q=1)
    result = infer_lure(system)
    assert result.found and result.structure.H is None
    assert any("h is not linear" in r for r in result.reasons)


def test_bad_arguments() -> None:
    with pytest.raises(InputError) as info:
        infer_lure("not a system")  # type: ignore[arg-type]
    assert info.value.argument == "system"
    with pytest.raises(InputError) as info:
        infer_lure(pendulum(1.0), candidates=())
    assert info.value.argument == "candidates"
