"""Verdicts with evidence: the common result type of every check in the package.

A verdict is ``"holds"``, ``"violated"`` or ``"inconclusive"``. ``holds`` is given only when the
claim was checked: a certificate that was re-checked in numpy, an exact computation, or (labelled
``certified=False``) a measured figure for claims that a simulation can only support.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .errors import InputError

__all__ = ["VerdictValue", "Check", "jsonable"]

VerdictValue = Literal["holds", "violated", "inconclusive"]
_VERDICTS = ("holds", "violated", "inconclusive")


def jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays (recursively) to JSON-serialisable Python objects.

    Non-finite floats become the strings ``"nan"``, ``"inf"`` and ``"-inf"`` so that the output is
    strict JSON.
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()] if value.ndim else jsonable(value.item())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        if math.isfinite(v):
            return v
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if hasattr(value, "to_json"):
        return value.to_json()
    return value


@dataclass(frozen=True)
class Check:
    """The outcome of one check.

    Attributes
    ----------
    id : str
        Stable identifier, e.g. ``"lipschitz.f"`` or ``"assumption1.rate"``.
    verdict : {"holds", "violated", "inconclusive"}
        The verdict.
    message : str
        A sentence a person can act on.
    certified : bool
        True when the verdict rests on a re-checked certificate or an exact computation; False
        when it rests on sampling or simulation evidence only.
    margin : float or None
        Signed distance to the threshold of the claim (positive when it holds), when meaningful.
    evidence : Mapping
        Figures, witnesses, solver statuses, commands; JSON-serialisable through :func:`jsonable`.
    """

    id: str
    verdict: VerdictValue
    message: str
    certified: bool = False
    margin: float | None = None
    evidence: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.verdict, str) or self.verdict not in _VERDICTS:
            raise InputError(
                "verdict", self.verdict, f"must be one of {_VERDICTS}", "use holds, violated or inconclusive"
            )
        if self.margin is not None and not math.isfinite(self.margin):
            object.__setattr__(self, "margin", None)

    def to_json(self) -> dict[str, Any]:
        """Return a JSON-serialisable dict of this check."""
        return {
            "id": self.id,
            "verdict": self.verdict,
            "message": self.message,
            "certified": self.certified,
            "margin": jsonable(self.margin),
            "evidence": jsonable(self.evidence),
        }
