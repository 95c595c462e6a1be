"""The framework of proof obligations: one executable check per displayed step of the paper.

An :class:`Obligation` names a step of Yu & Lin's proofs by its equation label, states the claim as
printed, says how it is checked, and carries the function that checks it. Running it gives an
:class:`ObligationResult` with one of three verdicts:

* ``"verified"``: the step follows (symbolically, by sympy, for algebraic implications; numerically,
  on worst-case instances or simulated trajectories, for analytic steps; ``certified`` says which);
* ``"refuted"``: the step is false; ``counterexample`` holds the parameters and numbers that show it
  and ``corrected`` the statement a correct proof supports;
* ``"not mechanically checkable"``: the step rests on a cited result or a statement over an infinite
  class that no finite computation decides; ``reason`` says why, ``evidence`` what was checked.

A refuted step is never reported as verified: :func:`run_obligation` rejects a finding whose
verdict is ``"verified"`` but which carries a counterexample.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from seqpred_verify.verdict import Check, jsonable

__all__ = [
    "ObligationVerdict",
    "Finding",
    "Obligation",
    "ObligationResult",
    "obligation",
    "run_obligation",
    "verified",
    "refuted",
    "unchecked",
    "fmt",
]

ObligationVerdict = Literal["verified", "refuted", "not mechanically checkable", "error"]
_TO_CHECK = {
    "verified": "holds",
    "refuted": "violated",
    "not mechanically checkable": "inconclusive",
    "error": "inconclusive",
}


def fmt(value: Any) -> str:
    """Render a number (or a nested structure of numbers) deterministically with 6 significant digits."""
    value = jsonable(value)
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {fmt(v)}" for k, v in value.items()) + "}"
    return str(value)


@dataclass(frozen=True)
class Finding:
    """What a check returns: the verdict and its support (see :class:`ObligationResult`)."""

    verdict: ObligationVerdict
    reason: str
    evidence: Mapping[str, Any] = field(default_factory=dict)
    counterexample: Mapping[str, Any] | None = None
    corrected: str | None = None
    certified: bool = False


def verified(
    reason: str, evidence: Mapping[str, Any] | None = None, *, certified: bool, corrected: str | None = None
) -> Finding:
    """A verified finding; ``certified`` when symbolic/exact, False when it rests on numerics or simulation."""
    return Finding("verified", reason, dict(evidence or {}), None, corrected, certified)


def refuted(
    reason: str,
    counterexample: Mapping[str, Any],
    corrected: str | None,
    evidence: Mapping[str, Any] | None = None,
    *,
    certified: bool = True,
) -> Finding:
    """A refuted finding with the counterexample that shows it and the corrected statement."""
    return Finding("refuted", reason, dict(evidence or {}), dict(counterexample), corrected, certified)


def unchecked(reason: str, evidence: Mapping[str, Any] | None = None, corrected: str | None = None) -> Finding:
    """A step that is not mechanically checkable, with the reason and whatever supporting evidence exists."""
    return Finding("not mechanically checkable", reason, dict(evidence or {}), None, corrected, False)


@dataclass(frozen=True)
class Obligation:
    """One step of the paper's proofs to be checked.

    Attributes
    ----------
    id : str
        Stable identifier, the equation label where there is one (``"e1cs"``, ``"m'"``, ``"lemma3.alpha3"``).
    source : str
        Where the step sits (``"Theorem 1, proof"``).
    claim : str
        The step as the paper prints it.
    method : str
        How it is checked.
    check : callable
        ``() -> Finding``.
    """

    id: str
    source: str
    claim: str
    method: str
    check: Callable[[], Finding]


@dataclass(frozen=True)
class ObligationResult:
    """The outcome of one obligation (the :class:`Obligation`'s fields and the :class:`Finding`'s)."""

    id: str
    source: str
    claim: str
    method: str
    verdict: ObligationVerdict
    reason: str
    certified: bool
    evidence: Mapping[str, Any]
    counterexample: Mapping[str, Any] | None
    corrected: str | None

    def to_check(self) -> Check:
        """The result as a :class:`~seqpred_verify.verdict.Check` (verified -> holds, refuted -> violated)."""
        ev = dict(self.evidence)
        if self.counterexample is not None:
            ev["counterexample"] = self.counterexample
        if self.corrected is not None:
            ev["corrected"] = self.corrected
        return Check(
            f"proofs.{self.id}",
            _TO_CHECK[self.verdict],
            self.reason,
            certified=self.certified,  # type: ignore[arg-type]
            evidence=ev,
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        return jsonable({k: v for k, v in self.__dict__.items()})


def obligation(id: str, source: str, claim: str, method: str) -> Callable[[Callable[[], Finding]], Obligation]:
    """Decorator: turn a check function into an :class:`Obligation`."""

    def wrap(check: Callable[[], Finding]) -> Obligation:
        return Obligation(id, source, claim, method, check)

    return wrap


def run_obligation(ob: Obligation) -> ObligationResult:
    """Run one obligation; an exception becomes the verdict ``"error"`` with its traceback's last line."""
    try:
        with np.errstate(all="ignore"):
            found = ob.check()
        if found.verdict == "verified" and found.counterexample is not None:
            raise AssertionError(f"{ob.id}: a finding with a counterexample cannot be 'verified'")
        if found.verdict == "refuted" and not found.counterexample:
            raise AssertionError(f"{ob.id}: a refutation needs its counterexample")
    except Exception as exc:  # noqa: BLE001 - every failure of a check is reported, none aborts the run
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        found = Finding("error", f"the check raised {last}")
    return ObligationResult(
        ob.id,
        ob.source,
        ob.claim,
        ob.method,
        found.verdict,
        found.reason,
        found.certified,
        jsonable(found.evidence),
        jsonable(found.counterexample),
        found.corrected,
    )
