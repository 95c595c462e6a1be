"""The hypotheses a certificate-based verdict rests on, each with its status, and the rule that applies them.

The structured certificates (LipSDP and slope-vertex Lipschitz bounds, Lyapunov-Krasovskii / Halanay LMIs, the ISS
gain) are theorems about the *declared* model: the :class:`~seqpred_verify.model.system.LureStructure` with the
declared slope bounds of its nonlinearities, the gain ``K`` of a linear controller, the gain ``L`` of a Luenberger
observer. They say something about the user's ``f``, ``h``, ``alpha`` and ``F`` only if these hypotheses hold:

=====================  ==========================================================================================
id                     hypothesis, and how it is checked
=====================  ==========================================================================================
``phi[i].slopes``      the declared slope bounds of ``phi_i`` on the whole real line (hence its sector, since
                       ``phi(0) = 0``): :attr:`Nonlinearity.certificate <seqpred_verify.model.nonlinearity.
                       Nonlinearity.certificate>` (analytic, interval arithmetic, declared, or sampled only)
``phi[i].sector``      a sector of ``phi_i(v) / v`` narrower than its slopes, used by the Assumption 1
                       certificate (:data:`~seqpred_verify.certificates.KNOWN_SECTORS`; analytic)
``structure.f``        ``f`` is the structure's vector field: certified when ``f`` *is* the structure's own
                       ``f`` (:func:`~seqpred_verify.model.system.lure_system`), else compared on random points
                       of magnitude 1e-3 to 1e8 (sampled, or violated with the discrepancy and the point)
``structure.h``        ``h(x) = H x``, likewise
``structure.alpha``    ``alpha(x) = K x``: certified for :func:`~seqpred_verify.control.design.linear_controller`
                       with this ``K``, else sampled
``structure.F``        ``F = f + L (y - h)``: certified for :func:`~seqpred_verify.control.design.luenberger`
                       with this system and ``L``, else sampled
=====================  ==========================================================================================

Each is a :class:`Hypothesis` with a status: ``certified``, ``declared`` (the user declared it proven),
``sampled`` (checked on samples only: no counterexample, no proof) or ``violated`` (a counterexample). Checks that
rest on hypotheses carry them in ``evidence["hypotheses"]``, a list of :meth:`Hypothesis.to_json` dicts with keys
``id``, ``statement``, ``status``, ``method``, ``detail``, ``fix`` and ``evidence``. :func:`conditional` applies
them to a verdict: a verdict resting on a ``violated`` hypothesis says nothing (``inconclusive``), one resting on a
``sampled`` hypothesis is not ``holds`` (``inconclusive``), one resting on a ``declared`` hypothesis stands and
says so; a ``violated`` verdict from the map's own witness (independent of the hypotheses) stands.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import CodeType
from typing import Any, Literal

import numpy as np

from ..certificates import KNOWN_SECTORS
from ..control.design import Controller, Observer, linear_controller, luenberger
from ..model.system import LureStructure, RetardedSystem, lure_system
from ..verdict import Check, jsonable

__all__ = [
    "HypothesisStatus",
    "Hypothesis",
    "slope_hypotheses",
    "sector_hypotheses",
    "structure_hypotheses",
    "conditional",
]

HypothesisStatus = Literal["certified", "declared", "sampled", "violated"]

_MATCH_RTOL = 1e-9  # a map matches its declared structure to this relative error (rounding is ~1e-15)
_SCALES = np.geomspace(1e-3, 1e8, 12)  # magnitudes of the comparison points
_PER_SCALE = 16
# sin v / v >= cos(v*) at the root v* = 4.4934094579 of tan v = v (lyapunov.KNOWN_SECTORS, rounded down there)
_SECTOR_ARGUMENT = {
    "sin": "analytic: sin(v) / v <= 1 since |sin v| <= |v|, and >= cos(v*) = -0.2172336282... at the root v* = "
    "4.4934094579 of tan v = v, the only critical point in (0, 4.61] below 0 (|sin v / v| < 0.2172 beyond)",
}


_SLOPE_FIX = {
    "certified": "",
    "declared": "",
    "sampled": "write phi with the numpy functions of seqpred_verify.model.intervals (continuous ones), or declare "
    "Nonlinearity(..., proven=True) if you have a proof",
    "violated": "declare slope bounds that contain the witnessed difference quotient",
}


@dataclass(frozen=True)
class Hypothesis:
    """A hypothesis of a certificate, with its status.

    Attributes
    ----------
    id : str
        ``"phi[0].slopes"``, ``"structure.f"``, ... (module docstring).
    statement : str
        What is assumed.
    status : {"certified", "declared", "sampled", "violated"}
    method : str
        How the status was obtained: ``"analytic"``, ``"interval"``, ``"identity"`` (the map is the structure's
        own), ``"sampling"``, ``"declaration"``.
    detail : str
        The argument, or the counterexample with its figures.
    fix : str
        What makes it certified (empty when it is).
    evidence : Mapping
        Figures: the slope certificate, the measured discrepancy and its point.
    """

    id: str
    statement: str
    status: HypothesisStatus
    method: str
    detail: str
    fix: str = ""
    evidence: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The documented dict of ``evidence["hypotheses"]``."""
        return {
            "id": self.id,
            "statement": self.statement,
            "status": self.status,
            "method": self.method,
            "detail": self.detail,
            "fix": self.fix,
            "evidence": jsonable(self.evidence),
        }


# ------------------------------------------------------------------------------------------------ nonlinearities


def slope_hypotheses(structure: LureStructure) -> list[Hypothesis]:
    """``phi[i].slopes`` for each distinct nonlinearity of the structure (the first channel that uses it)."""
    out: list[Hypothesis] = []
    seen: list[Any] = []
    for i, p in enumerate(structure.phi):
        if any(p is q for q in seen):
            continue
        seen.append(p)
        channels = [j for j, q in enumerate(structure.phi) if q is p]
        c = p.certificate
        out.append(
            Hypothesis(
                f"phi[{i}].slopes",
                f"{c.slope_min:g} <= (phi(a) - phi(b)) / (a - b) <= {c.slope_max:g} for all real a != b, "
                f"phi = {p.name} (channels {channels})",
                c.status,
                c.method,
                c.detail,
                _SLOPE_FIX[c.status],
                c.to_json(),
            )
        )
    return out


def sector_hypotheses(structure: LureStructure) -> list[Hypothesis]:
    """``phi[i].sector`` for the nonlinearities whose known sector is narrower than their slope bounds."""
    out: list[Hypothesis] = []
    seen: list[Any] = []
    for i, p in enumerate(structure.phi):
        known = next((b for q, b in KNOWN_SECTORS if q is p), None)
        if known is None or any(p is q for q in seen) or (known[0] <= p.slope_min and known[1] >= p.slope_max):
            continue
        seen.append(p)
        out.append(
            Hypothesis(
                f"phi[{i}].sector",
                f"{known[0]:.10g} <= phi(v) / v <= {known[1]:.10g} for v != 0, phi = {p.name}",
                "certified",
                "analytic",
                _SECTOR_ARGUMENT.get(p.name, "analytic (seqpred_verify.certificates.KNOWN_SECTORS)"),
                evidence={"sector": known},
            )
        )
    return out


# ------------------------------------------------------------------------------------------------ structures


def _own_method(func: object, owner: object, method: Callable[..., Any]) -> bool:
    """Whether ``func`` is ``owner.method`` (a bound method of that very object)."""
    return getattr(func, "__self__", None) is owner and getattr(func, "__func__", None) is method


@functools.cache
def _constructor_code() -> tuple[CodeType, CodeType]:
    """The code objects of the maps that :func:`linear_controller` and :func:`luenberger` build."""
    probe = lure_system([[0.0]], [[0.0]], H=[[1.0]], name="probe")
    return linear_controller([[0.0]]).alpha.__code__, luenberger(probe, [[0.0]]).F.__code__


def _closure(func: object, code: CodeType) -> dict[str, Any] | None:
    """The closure variables of ``func`` when it was made by the function whose code is ``code``."""
    if getattr(func, "__code__", None) is not code:
        return None
    try:
        return dict(zip(code.co_freevars, (c.cell_contents for c in func.__closure__ or ()), strict=True))  # type: ignore[attr-defined]
    except (ValueError, AttributeError):
        return None


def _points(system: RetardedSystem, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Comparison points ``x, xd, u, y`` with magnitudes 1e-3 .. 1e8 (16 per magnitude)."""
    rng = np.random.default_rng([seed, 18])
    m = len(_SCALES) * _PER_SCALE
    scale = np.repeat(_SCALES, _PER_SCALE)
    n, k, p, q = system.n, system.k, system.p, system.q
    return (
        rng.standard_normal((m, n)) * scale[:, None],
        rng.standard_normal((m, k, n)) * scale[:, None, None],
        rng.standard_normal((m, p)) * scale[:, None],
        rng.standard_normal((m, q)) * scale[:, None],
    )


def _compare(
    id: str,
    statement: str,
    got: Callable[[], Any],
    want: Callable[[], Any],
    terms: Callable[[], Any],
    point: Callable[[int], Mapping[str, Any]],
    fix: str,
) -> Hypothesis:
    """Sampled comparison of a map (``got``) with its declared form (``want``): ``violated`` when they differ by
    more than a relative 1e-9 of the magnitudes involved (``terms``: the sum of the absolute values of the terms of
    ``want``), else ``sampled``."""
    with np.errstate(all="ignore"):
        try:
            a = np.asarray(got(), dtype=float)
        except Exception as exc:  # the user's map fails on large arguments: a discrepancy we can state
            return Hypothesis(
                id, statement, "sampled", "sampling", f"not compared: the map raised {type(exc).__name__}: {exc}", fix
            )
        b, scale = np.asarray(want(), dtype=float), np.asarray(terms(), dtype=float)
        diff = np.linalg.norm(np.nan_to_num(a - b, nan=np.inf), axis=-1)
        tol = _MATCH_RTOL * (np.linalg.norm(a, axis=-1) + np.linalg.norm(b, axis=-1) + np.linalg.norm(scale, axis=-1))
        comparable = np.isfinite(b).all(axis=-1) & np.isfinite(tol)
        bad = comparable & ~(diff <= tol)
        rel = np.where(
            comparable, diff / np.maximum(np.linalg.norm(b, axis=-1) + np.linalg.norm(scale, axis=-1), 1e-300), 0.0
        )
    count = int(comparable.sum())
    if np.any(bad):
        i = int(np.argmax(np.where(bad, rel, -np.inf)))
        where = point(i)
        return Hypothesis(
            id,
            statement,
            "violated",
            "sampling",
            f"the map differs from its declared form by {float(diff[i]):.6g} (relative {float(rel[i]):.3g}) at "
            f"{', '.join(f'{k} = {np.round(np.asarray(v), 6).tolist()}' for k, v in where.items())}: the map "
            f"gives {np.round(a[i], 9).tolist()}, the declared form {np.round(b[i], 9).tolist()}",
            fix,
            {
                "discrepancy": float(diff[i]),
                "relative": float(rel[i]),
                "point": dict(where),
                "map": a[i],
                "declared": b[i],
            },
        )
    return Hypothesis(
        id,
        statement,
        "sampled",
        "sampling",
        f"agrees with its declared form on {count} random points of magnitude 1e-3 to 1e8 (largest relative "
        f"discrepancy {float(np.max(rel, initial=0.0)):.3g}), which does not prove it",
        fix,
        {"points": count, "largest_relative": float(np.max(rel, initial=0.0))},
    )


def _f_terms(s: LureStructure, x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Sum of the absolute values of the terms of the structured ``f`` (the scale of its rounding)."""
    A, C = np.abs(s.A), np.abs(s.C)
    out = np.abs(x) @ A[0].T + np.abs(u) @ np.abs(s.B).T
    v = np.abs(x) @ C[0].T
    for j in range(1, A.shape[0]):
        out = out + np.abs(xd[..., j - 1, :]) @ A[j].T
        v = v + np.abs(xd[..., j - 1, :]) @ C[j].T
    if s.phi:
        slope = max(max(abs(p.slope_min), abs(p.slope_max)) for p in s.phi)
        out = out + slope * v @ np.abs(s.E).T
    return out


def _identity_or_compare(id: str, statement: str, own: bool, why: str, *compare: Any) -> Hypothesis:
    """``certified`` by identity when the map is the package's own (``why``), else :func:`_compare` (``compare``:
    its ``got, want, terms, point, fix``)."""
    if own:
        return Hypothesis(id, statement, "certified", "identity", why)
    return _compare(id, statement, *compare)


_Points = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _f_hypothesis(system: RetardedSystem, s: LureStructure, points: _Points) -> Hypothesis:
    x, xd, u, _ = points
    return _identity_or_compare(
        "structure.f",
        "f(x, xd, u) is the structured (Lur'e) field of system.structure",
        _own_method(system.f, s, LureStructure.f),
        "f is the structure's own f (built by lure_system)",
        lambda: system.f(x, xd, u),
        lambda: s.f(x, xd, u),
        lambda: _f_terms(s, x, xd, u),
        lambda i: {"x": x[i], "xd": xd[i], "u": u[i]},
        "build the system with lure_system so that f is the structure's own",
    )


def _h_hypothesis(system: RetardedSystem, s: LureStructure, H: np.ndarray, points: _Points) -> Hypothesis:
    x = points[0]
    return _identity_or_compare(
        "structure.h",
        "h(x) = H x with system.structure.H",
        _own_method(system.h, s, LureStructure.h),
        "h is the structure's own H x (lure_system)",
        lambda: system.h(x),  # type: ignore[misc]
        lambda: x @ H.T,
        lambda: np.abs(x) @ np.abs(H).T,
        lambda i: {"x": x[i]},
        "build the system with lure_system(..., H=H)",
    )


def _alpha_hypothesis(controller: Controller, points: _Points) -> Hypothesis:
    x = points[0]
    K = np.asarray(controller.K, dtype=float)
    cells = _closure(controller.alpha, _constructor_code()[0])
    return _identity_or_compare(
        "structure.alpha",
        "alpha(x) = K x with controller.K",
        cells is not None and cells.get("Km") is controller.K,
        "alpha is linear_controller(K)'s x -> K x",
        lambda: controller.alpha(x),
        lambda: x @ K.T,
        lambda: np.abs(x) @ np.abs(K).T,
        lambda i: {"x": x[i]},
        "use linear_controller(K)",
    )


def _F_hypothesis(system: RetardedSystem, observer: Observer, h: Callable[..., Any], points: _Points) -> Hypothesis:
    x, xd, u, y = points
    L = np.asarray(observer.L, dtype=float)
    cells = _closure(observer.F, _constructor_code()[1])
    own = cells is not None and cells.get("f") is system.f and cells.get("h") is h and cells.get("Lm") is observer.L
    return _identity_or_compare(
        "structure.F",
        "F(x, xd, u, y) = f(x, xd, u) + L (y - h(x)) with observer.L",
        own,
        "F is luenberger(system, L)'s map",
        lambda: observer.F(x, xd, u, y),
        lambda: system.f(x, xd, u) + (y - h(x)) @ L.T,
        lambda: np.abs(system.f(x, xd, u)) + (np.abs(y) + np.abs(h(x))) @ np.abs(L).T,
        lambda i: {"x": x[i], "xd": xd[i], "u": u[i], "y": y[i]},
        "use luenberger(system, L)",
    )


def structure_hypotheses(
    system: RetardedSystem, controller: Controller | None, observer: Observer | None, *, seed: int = 0
) -> dict[str, Hypothesis]:
    """``structure.f``, ``structure.h``, ``structure.alpha``, ``structure.F`` where they apply (module docstring).

    Parameters
    ----------
    system : RetardedSystem
    controller, observer : optional
    seed : int
        Seed of the comparison points.

    Returns
    -------
    dict of str to Hypothesis
    """
    out: dict[str, Hypothesis] = {}
    points = _points(system, seed)
    s = system.structure
    if s is not None:
        out["structure.f"] = _f_hypothesis(system, s, points)
        if s.H is not None and system.h is not None:
            out["structure.h"] = _h_hypothesis(system, s, s.H, points)
    if controller is not None and controller.K is not None:
        out["structure.alpha"] = _alpha_hypothesis(controller, points)
    if observer is not None and observer.L is not None and system.h is not None:
        out["structure.F"] = _F_hypothesis(system, observer, system.h, points)
    return out


# ------------------------------------------------------------------------------------------------ the rule


def _names(hypotheses: Sequence[Hypothesis]) -> str:
    return ", ".join(f"{h.id} ({h.status})" for h in hypotheses)


def conditional(check: Check, hypotheses: Sequence[Hypothesis], *, own_violation: bool = False) -> Check:
    """Apply the hypotheses a verdict rests on (module docstring).

    Parameters
    ----------
    check : Check
        The verdict of the certificate for the declared model.
    hypotheses : sequence of Hypothesis
    own_violation : bool
        Whether a ``violated`` verdict rests on a witness of the map itself (then it stands whatever the
        hypotheses).

    Returns
    -------
    Check
        With ``evidence["hypotheses"]``; ``inconclusive`` (not certified) when a hypothesis is violated or, for a
        verdict that was not already inconclusive, only sampled.
    """
    evidence = {**check.evidence, "hypotheses": [h.to_json() for h in hypotheses]}
    refuted = [h for h in hypotheses if h.status == "violated"]
    sampled = [h for h in hypotheses if h.status == "sampled"]
    declared = [h for h in hypotheses if h.status == "declared"]
    if check.verdict == "violated" and own_violation:
        return dataclasses.replace(check, evidence=evidence)
    if check.verdict == "inconclusive":  # nothing to withdraw; the message says why already
        return dataclasses.replace(check, evidence=evidence)
    if refuted:
        return Check(
            check.id,
            "inconclusive",
            f"not applicable: the declared model's certificate rests on {_names(refuted)}, which is false: "
            f"{refuted[0].detail}; fix: {refuted[0].fix}. (For the declared model: {check.message})",
            evidence=evidence,
        )
    if sampled:
        return Check(
            check.id,
            "inconclusive",
            f"{check.message} This rests on hypotheses that were not certified: {_names(sampled)}; "
            f"{sampled[0].detail}; fix: {sampled[0].fix}.",
            evidence=evidence,
        )
    if declared:
        return dataclasses.replace(
            check, message=f"{check.message} Given {_names(declared)}: proven=True, by the user.", evidence=evidence
        )
    return dataclasses.replace(check, evidence=evidence)
