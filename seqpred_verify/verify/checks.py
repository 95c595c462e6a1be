"""Checks of the paper's standing assumptions and of each theorem's condition on m, for user systems.

:func:`check_assumptions` takes a design (or a system with a controller and/or an observer) and
returns one :class:`~seqpred_verify.verdict.Check` per claim, with stable ids:

=====================  ===========================================================================
id                     claim
=====================  ===========================================================================
``zero.f``             ``f(0, 0) = 0`` (Section II); likewise ``zero.h``, ``zero.alpha``, ``zero.F``
``lipschitz.f``        (Lf), claimed ``design.L_f``: sampled lower bound on ``f`` itself (witness pair);
                       certified upper bound (LipSDP / slope vertices) for the structured form
``lipschitz.f_state``  (Lff), Assumption 3's norm
``lipschitz.alpha``    ``alpha`` globally Lipschitz (Assumption 1); exact for a linear gain
``lipschitz.h``        (Lh), claimed ``design.L_h``
``lipschitz.F``        (LF'), claimed ``design.L_F`` (observer map; Assumptions 2 and 5)
``assumption1``        (s2) GES: Lyapunov-Krasovskii / Halanay certificate (structured, linear K),
                       else simulation evidence (at best "inconclusive", supported; ``certified=False``)
``assumption2``        (obs) a global exponential observer: certificate (Luenberger, linear H), else
                       simulation evidence (likewise)
``assumption3``        (Lff) holds with a finite certified constant
``assumption4``        (s3) ISS w.r.t. a measurement error: an explicit gain (Krasovskii LMI at half the
                       Assumption 1 rate), else from the strict Assumption 1 certificate
``assumption5``        a global asymptotic observer with (LF'): from ``assumption2`` and ``lipschitz.F``
``gain``               the design's gain exceeds the Lipschitz constant (so ``eps`` in (0, 1] exists)
``bound.stated``       the theorem's condition on m as printed, with certified constants
``bound.corrected``    the corrected condition (:mod:`seqpred_verify.control.theorems`)
``gas.certificate``    the whole loop is GES: the cascade certificate (verdict, rate, C;
                       :mod:`seqpred_verify.certificates.cascade`), designs only
``stage.certificate``  the stage (and observer) error blocks, certified for every slope signal
``m.certified``        field ``m``: the smallest m the cascade certifies, with the switching lower limit
=====================  ===========================================================================

The bound checks use the certified constants: since any upper bound of a Lipschitz constant is a
Lipschitz constant too, the design's fixed gain ``k`` can be read with any valid ``L`` in
``[L_true, k)``; the bound ``m > value(L, eps = k - L)`` is "holds" when met with the certified upper
bound, "violated" when not met even with the witnessed lower bound (no valid constant meets it), and
"inconclusive" in between.

Soundness: every "holds" rests only on what was certified
---------------------------------------------------------
* **Hypotheses.** A structured certificate is a theorem about the declared model; the hypotheses that tie it to
  the user's maps (slope bounds of each nonlinearity on the whole real line, ``f`` equal to its structure,
  ``h = H x``, ``alpha = K x``, ``F`` the Luenberger map) are listed in ``evidence["hypotheses"]`` of every check
  that rests on them, each ``certified``, ``declared``, ``sampled`` or ``violated``
  (:mod:`seqpred_verify.verify.hypotheses`, which documents the structure and the rule): a verdict resting on a
  sampled hypothesis is not "holds", one resting on a violated hypothesis is "inconclusive" (for Assumptions 1
  and 2 the simulation of the user's own maps is then reported), one resting on a declared hypothesis says so.
* **Contradictions.** A sampled ratio of the map itself above the certified upper bound of its declared
  structure is a contradiction: the Lipschitz check is "violated" with both numbers and the witness
  (``evidence["contradiction"]``), and the bound is not used (never clipped to an "exact" value).
* **Simulation supports, never certifies.** Decay of simulated trajectories is labelled ``"supported"``
  (``evidence["simulation"]``: ``"supported"``, ``"not supported"`` or ``"contradicted"``); its verdict is
  "inconclusive", or "violated" when a trajectory grew: a finite one ended above its initial size, or one blew up
  after growing by :data:`~seqpred_verify.verify.sweep.GROWTH` (the sweep's rule). A trajectory that turned
  non-finite without growing met a non-finite value of the user's maps: not evidence of growth, the evidence is "not
  supported" (``evidence["non_finite"]``: which trajectories, when). Decay that stalls (the rate over the second half
  of the horizon below a tenth of that over the first, as for a polynomial decay or trajectories that settle away
  from 0) is not supported.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._validate import positive, positive_int
from ..certificates import (
    LipschitzBound,
    StabilityCertificate,
    cascade_checks,
    closed_loop_dde,
    iss_certificate,
    lipschitz_exact_linear,
    lipschitz_exact_structured,
    lipschitz_lower,
    lipschitz_sdp,
    observer_error_dde,
    stability_certificate,
)
from ..control.closedloop import called
from ..control.design import Controller, Observer, OutputFeedbackDesign, StateFeedbackDesign
from ..control.theorems import MBound, output_bounds, state_bounds
from ..errors import InputError
from ..integrate import Lag, solve_dde
from ..model.history import ConstantHistory
from ..model.system import RetardedSystem
from ..verdict import Check, jsonable
from .hypotheses import Hypothesis, conditional, sector_hypotheses, slope_hypotheses, structure_hypotheses
from .sweep import BLOWUP, GROWTH

__all__ = ["check_assumptions", "checks_to_json", "summarize"]

Method = Literal["krasovskii", "halanay"]

_CONTRADICTION_RTOL = 1e-9  # a sampled ratio above a certified bound by more than this is a contradiction
_STALL = 0.1  # decay whose second-half rate is below this fraction of the first-half rate has stalled


def _zero(id: str, name: str, value: np.ndarray) -> Check:
    """``name = 0`` exactly (Section II): "violated" on a finite nonzero component, "inconclusive" when the value
    is otherwise not a number (a non-finite component shows nothing about the equilibrium)."""
    finite = np.isfinite(value)
    norm = float(np.linalg.norm(np.where(finite, value, 0.0)))
    if norm == 0 and finite.all():  # the paper's condition is exact
        return Check(
            id, "holds", f"{name} = 0 (evaluated exactly).", certified=True, margin=0.0, evidence={"value": value}
        )
    if norm == 0:
        return Check(
            id,
            "inconclusive",
            f"{name} = {value.tolist()} is not a finite number: whether the origin is an equilibrium is not shown; "
            "make the map finite at the origin.",
            evidence={"value": value, "non_finite": np.flatnonzero(~finite)},
        )
    return Check(
        id,
        "violated",
        f"{name} = {np.round(value, 12).tolist()} != 0, so the origin is not an "
        "equilibrium and the paper's results do not apply; shift the coordinates to an equilibrium.",
        certified=True,
        margin=-norm,
        evidence={"value": value, "norm": norm},
    )


@dataclass(frozen=True)
class _Constant:
    """A Lipschitz bracket of a map, the hypotheses its certified upper bound rests on, and a contradiction.

    ``bound`` has the sampled lower bound of the map itself and the best certified upper bound of its declared
    structure; after a contradiction (``contradiction`` set) ``bound`` is the sampled one alone (no upper bound).
    """

    bound: LipschitzBound
    hypotheses: tuple[Hypothesis, ...] = ()
    contradiction: Mapping[str, Any] | None = None

    @property
    def applies(self) -> bool:
        """Whether the certified upper bound is a bound of the map itself (no contradiction, and every hypothesis
        certified or declared)."""
        return (
            self.bound.certified
            and self.contradiction is None
            and all(h.status in ("certified", "declared") for h in self.hypotheses)
        )

    @property
    def usable(self) -> LipschitzBound:
        """The bracket as far as it is known for the map itself: uncertified unless :attr:`applies`."""
        if self.applies or not self.bound.certified:
            return self.bound
        return dataclasses.replace(
            self.bound, upper=math.inf, gap=math.inf, certified=False, verdict="inconclusive", exact=False
        )

    @property
    def reason(self) -> str:
        """Why the certified upper bound does not apply to the map ("" when it does)."""
        if self.contradiction is not None:
            c = self.contradiction
            return (
                f"the sampled ratio {c['witnessed']:.6g} contradicts the certified bound {c['certified_upper']:.6g} "
                "of the declared structure"
            )
        if not self.bound.certified:
            return "no certified upper bound is available"
        weak = [h for h in self.hypotheses if h.status not in ("certified", "declared")]
        if weak:
            return f"the certified bound {self.bound.upper:.6g} rests on " + ", ".join(
                f"{h.id} ({h.status})" for h in weak
            )
        return ""

    @property
    def fix(self) -> str:
        """What would make the certified upper bound apply."""
        if not self.bound.certified and self.contradiction is None:
            return "give the structured form (lure_system) for a certificate"
        weak = [h for h in self.hypotheses if h.status not in ("certified", "declared")]
        return weak[0].fix if weak else "correct the declared structure"

    def to_check(self, id: str, claimed: float | None = None) -> Check:
        """The Lipschitz verdict (:meth:`LipschitzBound.to_check`), "violated" on a contradiction, with the
        hypotheses applied (:func:`~seqpred_verify.verify.hypotheses.conditional`)."""
        base = self.bound.to_check(id, claimed)
        if self.contradiction is None:
            if self.bound.certified and not self.applies:  # the bound is the declared structure's, not the map's
                evidence = {**base.evidence, "certified": False, "exact": False, "upper_of_structure": self.bound.upper}
                base = dataclasses.replace(base, evidence=evidence)
            return conditional(base, self.hypotheses, own_violation=True)
        c = self.contradiction
        weak = [h for h in self.hypotheses if h.status != "certified"]
        cause = (
            "not certified: " + ", ".join(f"{h.id} ({h.status}: {h.detail})" for h in weak)
            if weak
            else "every hypothesis was certified, so this is a defect of the package: please report it"
        )
        evidence = {**base.evidence, "contradiction": dict(c), "counterexample": c["witness"]}
        check = Check(
            id,
            "violated",
            f"contradiction: the map's own sampled ratio {c['witnessed']:.6g} exceeds the certified upper bound "
            f"{c['certified_upper']:.6g} of its declared structure ({c['upper_message']}), so a hypothesis of that "
            f"bound is false ({cause}); the witness pair is in the evidence.",
            certified=True,
            margin=c["certified_upper"] - c["witnessed"],
            evidence=evidence,
        )
        return conditional(check, self.hypotheses, own_violation=True)


def _merge(
    sampled: LipschitzBound, certified: Sequence[LipschitzBound]
) -> tuple[LipschitzBound, dict[str, Any] | None]:
    """The sampled lower bound of the map itself with the best certified upper bound of its structure, or the
    sampled bound and a contradiction when the sample exceeds that upper bound (beyond a relative 1e-9)."""
    good = [c for c in certified if c.certified]
    if not good:
        return sampled, None
    best = min(good, key=lambda c: c.upper)
    if sampled.lower > best.upper * (1.0 + _CONTRADICTION_RTOL):
        contradiction = {
            "witnessed": sampled.lower,
            "certified_upper": best.upper,
            "upper_message": best.message,
            "witness": sampled.witness,
        }
        return sampled, contradiction
    lower = min(sampled.lower, best.upper)  # equal to the rounding of the two: the bound is attained
    gap = best.upper / lower - 1.0 if lower > 0 else (0.0 if best.upper == 0 else math.inf)
    merged = dataclasses.replace(
        best,
        lower=lower,
        gap=gap,
        witness=sampled.witness,
        exact=bool(best.upper <= lower * (1 + 1e-9)),
        message=f"sampled lower bound on the map itself; upper bound: {best.message}",
    )
    return merged, None


def _structured_upper(system: RetardedSystem, A: np.ndarray, extra: np.ndarray, variant: str) -> list[LipschitzBound]:
    s = system.structure
    assert s is not None
    out = [lipschitz_sdp(A, s.C, s.E, extra, s.slope_min, s.slope_max, variant=variant)]
    if s.E.shape[1] <= 10:
        out.append(lipschitz_exact_structured(A, s.C, s.E, extra, s.slope_min, s.slope_max, variant=variant))
    return out


def _checked(name: str, func: Callable[..., Any], width: int) -> Callable[..., np.ndarray]:
    """``func`` with its result checked on every call (:func:`.closedloop.called`): the sampled constants are of
    the user's map as it behaves, and a wrong shape or a complex value is an InputError naming ``name``."""
    return lambda *args: called(name, func, (*args[0].shape[:-1], width), *args)


def _lipschitz_f(
    system: RetardedSystem, variant: str, n_samples: int, seed: int, hyps: Mapping[str, Hypothesis]
) -> _Constant:
    f = _checked("f", system.f, system.n)
    sampled = lipschitz_lower(
        f, n=system.n, k=system.k, p=system.p, variant=variant, n_samples=n_samples, seed=seed, m=system.n
    )
    s = system.structure
    if s is None:
        return _Constant(sampled)
    bound, contradiction = _merge(sampled, _structured_upper(system, s.A, s.B, variant))
    return _Constant(bound, (hyps["structure.f"], *slope_hypotheses(s)), contradiction)


def _lipschitz_map(
    name: str,
    func: Callable[[np.ndarray], np.ndarray],
    n: int,
    q: int,
    matrix: np.ndarray | None,
    n_samples: int,
    seed: int,
    hypothesis: Hypothesis | None,
) -> _Constant:
    sampled = lipschitz_lower(
        _checked(name, func, q), n=n, k=0, q=q, variant="output", n_samples=n_samples, seed=seed, m=q
    )
    if matrix is None or hypothesis is None:
        return _Constant(sampled)
    bound, contradiction = _merge(sampled, [lipschitz_exact_linear(np.asarray(matrix, dtype=float)[None])])
    return _Constant(bound, (hypothesis,), contradiction)


def _lipschitz_F(
    system: RetardedSystem, observer: Observer, n_samples: int, seed: int, hyps: Mapping[str, Hypothesis]
) -> _Constant:
    sampled = lipschitz_lower(
        _checked("observer", observer.F, system.n), n=system.n, k=system.k, p=system.p, q=system.q,
        variant="observer", n_samples=n_samples, seed=seed, m=system.n,
    )  # fmt: skip
    s = system.structure
    if s is None or s.H is None or observer.L is None or "structure.F" not in hyps:
        return _Constant(sampled)
    A = np.asarray(s.A, dtype=float).copy()
    A[0] = A[0] - observer.L @ s.H
    bound, contradiction = _merge(
        sampled, _structured_upper(system, A, np.asarray(observer.L, dtype=float), "observer")
    )
    rests = (hyps["structure.F"], hyps["structure.f"], hyps["structure.h"], *slope_hypotheses(s))
    return _Constant(bound, rests, contradiction)


@dataclass(frozen=True)
class _Decay:
    """Figures of the simulated trajectories of :func:`_simulate_decay`, one entry per history."""

    start: np.ndarray  # norm at t = 0
    ratio: np.ndarray  # final over initial norm (NaN after a blow-up)
    rates: np.ndarray  # measured rate over the second half of T
    first: np.ndarray  # measured rate over the first half
    peak: np.ndarray  # largest finite saved norm
    blown: np.ndarray  # blew up (non-finite or beyond BLOWUP)
    t_blowup: np.ndarray


def _decay_figures(res: Any, values: np.ndarray, n: int, blocks: int) -> _Decay:
    """The norms of the simulated state (``blocks = 1``) or observer error (``blocks = 2``) and their rates."""
    err = res.y[:, :, -n:] - (res.y[:, :, :n] if blocks == 2 else 0.0)
    norm = np.linalg.norm(err, axis=-1)
    start = np.linalg.norm(values[:, -n:] - (values[:, :n] if blocks == 2 else 0.0), axis=-1)
    half = len(res.t) // 2
    with np.errstate(divide="ignore", invalid="ignore"):
        rates = -(np.log(norm[:, -1]) - np.log(norm[:, half])) / (res.t[-1] - res.t[half])
        first = -(np.log(norm[:, half]) - np.log(start)) / (res.t[half] - res.t[0])
        peak = np.max(np.where(np.isfinite(norm), norm, 0.0), axis=1)
    blown = np.asarray(res.blown_up, dtype=bool)
    return _Decay(start, norm[:, -1] / start, rates, first, peak, blown, res.t_blowup)


def _blow_up_check(fig: _Decay, id: str, what: str, evidence: dict[str, Any]) -> Check | None:
    """ "violated" when a trajectory grew (a finite one ended above its initial size, or one blew up after growing
    by GROWTH, the sweep's rule), "inconclusive" when one blew up without growing first, else None."""
    blown = fig.blown
    grew = (blown & (fig.peak >= GROWTH * fig.start)) | (~blown & (fig.ratio > 1.0))
    if grew.any():
        evidence["simulation"] = "contradicted"
        evidence["grew"] = np.flatnonzero(grew)
        return Check(
            id,
            "violated",
            f"{what}: a simulated trajectory grew (it ended above its initial size, or blew up after growing by "
            f"{GROWTH:g}: simulation evidence, not a proof); the histories are in the evidence.",
            certified=False,
            margin=-math.inf if (grew & blown).any() else float(-np.max(fig.ratio[grew])),
            evidence=evidence,
        )
    if not blown.any():
        return None
    evidence["simulation"] = "not supported"
    evidence["non_finite"] = [
        {"history": int(i), "t": float(fig.t_blowup[i]), "last_norm": float(fig.peak[i])} for i in np.flatnonzero(blown)
    ]
    i = int(np.flatnonzero(blown)[0])
    return Check(
        id,
        "inconclusive",
        f"{what}: not supported by simulation: {int(blown.sum())} of {len(blown)} trajectories turned non-finite "
        f"(or passed {BLOWUP:g} within one saved interval) without growing by {GROWTH:g} first, the first "
        f"(history {i}) at t = {float(fig.t_blowup[i]):.6g} from a state of norm {float(fig.peak[i]):.4g} (started "
        f"at {float(fig.start[i]):.4g}): a non-finite value of the user's maps is not evidence of growth; the "
        "histories and times are in the evidence.",
        evidence=evidence,
    )


def _simulate_decay(
    rhs: Callable[..., np.ndarray], system: RetardedSystem, blocks: int, T: float, seed: int, id: str, what: str
) -> Check:
    """Simulation evidence of exponential decay from random constant histories: "supported" at best, never
    "holds" (module docstring)."""
    n, k = system.n, system.k
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((8, blocks * n)) * np.geomspace(0.1, 10.0, 8)[:, None]
    lags = [Lag(system.delays)] if k else []
    res = solve_dde(rhs, ConstantHistory(values), T, lags, h_max=0.01, save_every=10, blowup_threshold=BLOWUP)
    fig = _decay_figures(res, values, n, blocks)
    ratio, rates, first = fig.ratio, fig.rates, fig.first
    evidence: dict[str, Any] = {
        "T": T,
        "histories": values,
        "final_over_initial": ratio,
        "measured_rates": rates,
        "first_half_rates": first,
        "blown_up": res.blown_up,
        "status": res.message,
    }
    blow_up = _blow_up_check(fig, id, what, evidence)
    if blow_up is not None:
        return blow_up
    with np.errstate(invalid="ignore"):
        stalled = rates < _STALL * first  # nan (already 0) is not a stall
    if np.all(ratio < 1e-3) and not np.any(stalled):
        evidence["simulation"] = "supported"
        return Check(
            id,
            "inconclusive",
            f"{what}: supported by simulation, not certified: 8 simulated histories decayed by "
            f"{float(ratio.max()):.3g} or more over T = {T:g}, measured rate >= {float(np.min(rates)):.3g}; give the "
            "structured form and a linear gain for a certificate.",
            margin=float(np.min(rates)),
            evidence=evidence,
        )
    evidence["simulation"] = "not supported"
    if np.any(stalled):
        i = int(np.argmax(first - rates))
        why = (
            f"the decay stalls: over the second half of T = {T:g} the measured rate is {float(rates[i]):.3g}, "
            f"against {float(first[i]):.3g} over the first (history {i}): a decay that slows down (polynomial, or "
            "settling away from 0) is not exponential"
        )
    else:
        why = f"simulated trajectories did not decay by 1e-3 over T = {T:g}"
    return Check(
        id,
        "inconclusive",
        f"{what}: not supported by simulation: {why}; simulate longer or give the structured form for a certificate.",
        evidence=evidence,
    )


def _void(sim: Check, rests: Sequence[Hypothesis]) -> Check:
    """The simulation evidence of the user's own maps, when the declared model's certificate does not apply."""
    refuted = [h for h in rests if h.status == "violated"]
    return Check(
        sim.id,
        sim.verdict,
        f"the declared model's certificate does not apply ({', '.join(h.id for h in refuted)} violated: "
        f"{refuted[0].detail}); {sim.message}",
        certified=sim.certified,
        margin=sim.margin,
        evidence={**sim.evidence, "hypotheses": [h.to_json() for h in rests]},
    )


def _assumption1(
    system: RetardedSystem, controller: Controller, method: Method, T: float, seed: int, hyps: Mapping[str, Hypothesis]
) -> tuple[Check, StabilityCertificate | None, tuple[Hypothesis, ...]]:
    delays, f = system.delays, system.f

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = y.shape[0]
        xd = lagged[0] if delays else np.zeros((B, 0, system.n))
        return called("f", f, (B, system.n), y, xd, called("alpha", controller.alpha, (B, system.p), y))

    s = system.structure
    if s is None or controller.K is None:
        return _simulate_decay(rhs, system, 1, T, seed, "assumption1", "closed loop (s2)"), None, ()
    rests = (hyps["structure.f"], hyps["structure.alpha"], *slope_hypotheses(s), *sector_hypotheses(s))
    if any(h.status == "violated" for h in rests):
        return _void(_simulate_decay(rhs, system, 1, T, seed, "assumption1", "closed loop (s2)"), rests), None, rests
    cert = stability_certificate(closed_loop_dde(system, controller), method)
    return conditional(cert.to_check("assumption1"), rests), cert, rests


def _assumption2(
    system: RetardedSystem,
    observer: Observer,
    controller: Controller | None,
    method: Method,
    T: float,
    seed: int,
    hyps: Mapping[str, Hypothesis],
) -> Check:
    n, k, f, h, F = system.n, system.k, system.f, system.h, observer.F
    assert h is not None

    def rhs(t: float, y: np.ndarray, lagged: tuple, started: tuple) -> np.ndarray:
        B = y.shape[0]
        x, xh = y[:, :n], y[:, n:]
        xd = lagged[0] if k else np.zeros((B, 0, 2 * n))
        u = called("alpha", controller.alpha, (B, system.p), x) if controller is not None else np.zeros((B, system.p))
        yx = called("h", h, (B, system.q), x)
        dx, dxh = called("f", f, (B, n), x, xd[:, :, :n], u), called("observer", F, (B, n), xh, xd[:, :, n:], u, yx)
        return np.concatenate([dx, dxh], axis=1)

    s = system.structure
    if s is None or s.H is None or observer.L is None or "structure.F" not in hyps:
        return _simulate_decay(rhs, system, 2, T, seed, "assumption2", "observer error (obs)")
    rests = (hyps["structure.F"], hyps["structure.f"], hyps["structure.h"], *slope_hypotheses(s))
    if any(hy.status == "violated" for hy in rests):
        return _void(_simulate_decay(rhs, system, 2, T, seed, "assumption2", "observer error (obs)"), rests)
    cert = stability_certificate(observer_error_dde(system, observer), method)
    return conditional(cert.to_check("assumption2"), rests)


def _assumption4(
    check1: Check | None,
    cert: StabilityCertificate | None,
    rests: Sequence[Hypothesis],
    controller: Controller | None,
    system: RetardedSystem,
) -> Check:
    """(s3): ISS with respect to a measurement error: an explicit gain from a Krasovskii certificate at half the
    Assumption 1 rate (:func:`iss_certificate`), else qualitatively from the strict Assumption 1 certificate; on the
    hypotheses of Assumption 1."""
    if check1 is not None and check1.verdict == "holds" and cert is not None and cert.verdict == "holds":
        assert system.structure is not None and controller is not None and controller.K is not None
        iss = iss_certificate(cert.dde, system.structure.B @ controller.K, rate=cert.rate / 2)
        if iss.verdict == "holds":
            check = Check(
                "assumption4",
                "holds",
                f"ISS w.r.t. mu in alpha(x + mu) = K x + K mu: {iss.message}; "
                f"the LMI margin at that rate is m = {iss.margin:.3g} and the gain is "
                "||P B K|| / sqrt(2 rate m lambda_min(P)) (Young's inequality on 2 x^T P B K mu).",
                certified=True,
                margin=iss.margin,
                evidence={
                    "rate": iss.rate,
                    "gain": iss.gain,
                    "c": iss.c,
                    "lmi_margin": iss.margin,
                    "lambda_min_P": iss.lambda_min_P,
                    "norm_PBK": iss.norm_PG,
                    "solver_status": iss.solver_status,
                    "assumption1_rate": cert.rate,
                },
            )
        else:
            check = Check(
                "assumption4",
                "holds",
                "ISS w.r.t. mu in alpha(x + mu) = K x + K mu: the Assumption 1 LMI is "
                f"strict (lambda_max = {cert.lambda_max_theta:.3g} = -m < 0); the perturbation adds "
                "2 x^T P B K mu <= (m/2) |x|^2 + (2/m) |P B K mu|^2 to the derivative of V (Young): an ISS gain.",
                certified=True,
                margin=-cert.lambda_max_theta,
                evidence={"lambda_max_theta": cert.lambda_max_theta, "rate": cert.rate},
            )
        return conditional(check, rests)
    if controller is None:
        reason = "no controller given"
    elif check1 is not None and rests and check1.verdict != "holds":
        reason = f"it rests on the Assumption 1 certificate, which is {check1.verdict} (see assumption1)"
    else:
        reason = "ISS of this loop needs a certificate (structured form with a linear gain); none was obtained"
    return Check(
        "assumption4",
        "inconclusive",
        f"(s3) not checked: {reason}.",
        evidence={"reason": reason, "hypotheses": [h.to_json() for h in rests]},
    )


def _gain_check(gain: float, upper: float, lower: float, certified: bool, reasons: Sequence[str]) -> Check:
    """``gain``: the design's gain exceeds the Lipschitz constant, with the certified (``upper``) and the witnessed
    (``lower``) constants (before the hypotheses are applied)."""
    ev = {"gain": gain, "L_upper": upper, "L_lower": lower, "constants_certified": certified}
    if not gain > lower:
        fix = f"raise the gain above {upper:.6g}" if math.isfinite(upper) else "the map may not be globally Lipschitz"
        return Check(
            "gain",
            "violated",
            f"the gain {gain:.6g} does not exceed the witnessed Lipschitz value {lower:.6g}: no eps > 0 exists; {fix}.",
            certified=True,
            margin=gain - lower,
            evidence=ev,
        )
    if not (certified and gain > upper):
        why = f"not the certified upper bound {upper:.6g}" if certified else "; ".join(reasons)
        return Check(
            "gain",
            "inconclusive",
            f"the gain {gain:.6g} exceeds the witnessed value {lower:.6g} but "
            f"{why}; tighten the Lipschitz bounds or raise the gain.",
            evidence=ev,
        )
    return Check(
        "gain",
        "holds",
        f"the gain {gain:.6g} exceeds the certified Lipschitz value {upper:.6g}: "
        f"with L = max({upper:.6g}, gain - 1) the margin eps = {gain - max(upper, gain - 1):.6g} "
        "lies in (0, 1].",
        certified=True,
        margin=gain - upper,
        evidence=ev,
    )


def _bound_not_applicable(gain_check: Check, b: MBound, m: int, rests: Sequence[Hypothesis]) -> Check:
    """``bound.<kind>`` when the gain check is not "holds": the theorem's bound needs eps > 0 first."""
    return Check(
        f"bound.{b.kind}",
        gain_check.verdict,
        f"{b.kind} bound {b.label} of {b.theorem}: not applicable "
        f"with the checked constants ({gain_check.message}); the design's own constants give m > "
        f"{b.value:.6g}, which m = {m} {'meets' if b.met else 'fails'}.",
        certified=gain_check.certified,
        evidence={
            "m": m,
            "formula": b.formula,
            "value_design": b.value,
            "design_claims_met": b.met,
            "hypotheses": [h.to_json() for h in rests],
        },
    )


def _bound_check(b_up: MBound, b_lo: MBound, b_design: MBound, m: int) -> Check:
    """``bound.<kind>``: "holds" when met with the certified constant (``b_up``), "violated" when not met even
    with the witnessed one (``b_lo``), else "inconclusive" (before the hypotheses are applied)."""
    evidence = {
        "m": m,
        "formula": b_up.formula,
        "theorem": b_up.theorem,
        "label": b_up.label,
        "value_certified": b_up.value,
        "value_witnessed": b_lo.value,
        "value_design": b_design.value,
        "m_min_certified": b_up.m_min,
        "design_claims_met": b_design.met,
    }
    what = f"{b_up.kind} bound {b_up.label} of {b_up.theorem}: m > {b_up.formula}"
    if b_up.met:
        return Check(
            f"bound.{b_up.kind}",
            "holds",
            f"{what} = {b_up.value:.6g} with certified constants; m = {m} meets it.",
            certified=True,
            margin=b_up.margin,
            evidence=evidence,
        )
    if not b_lo.met:
        return Check(
            f"bound.{b_up.kind}",
            "violated",
            f"{what} = {b_lo.value:.6g} even with the witnessed constant; m = {m} fails it: use m >= {b_up.m_min}.",
            certified=True,
            margin=b_lo.margin,
            evidence=evidence,
        )
    return Check(
        f"bound.{b_up.kind}",
        "inconclusive",
        f"{what}: met with the witnessed constant "
        f"({b_lo.value:.6g}) but not the certified one ({b_up.value:.6g}); use m >= "
        f"{b_up.m_min} or tighten the bounds.",
        margin=b_up.margin,
        evidence=evidence,
    )


def _bound_checks(
    bounds_at: Callable[[float], tuple[MBound, ...]],
    constants: Sequence[_Constant],
    combine: Callable[[Sequence[float]], float],
    gain: float,
    design_bounds: tuple[MBound, ...],
    m: int,
) -> list[Check]:
    """``gain``, ``bound.stated`` and ``bound.corrected`` with the certified and the witnessed constants (a
    certified constant counts only where it applies to the map itself: :attr:`_Constant.applies`)."""
    lipschitz = [c.usable for c in constants]
    upper = combine([b.upper for b in lipschitz])
    lower = combine([b.lower for b in lipschitz])
    certified = all(b.certified for b in lipschitz)
    reasons = [c.reason for c in constants if c.reason]
    rests = list({h.id: h for c in constants for h in c.hypotheses}.values())
    gain_check = conditional(_gain_check(gain, upper, lower, certified, reasons), rests, own_violation=True)
    if gain_check.verdict != "holds":  # the theorem's bound needs eps > 0 before it can be evaluated
        return [gain_check] + [_bound_not_applicable(gain_check, b, m, rests) for b in design_bounds]
    at_upper, at_lower = bounds_at(max(upper, gain - 1)), bounds_at(max(lower, gain - 1))
    bound_checks = [
        _bound_check(b_up, b_lo, b_design, m)
        for b_up, b_lo, b_design in zip(at_upper, at_lower, design_bounds, strict=True)
    ]
    return [gain_check] + [conditional(c, rests, own_violation=True) for c in bound_checks]


def _cascade(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    plant: StabilityCertificate | None,
    hyps: Mapping[str, Hypothesis],
) -> list[Check]:
    """The cascade's records (:func:`~seqpred_verify.certificates.cascade_checks`) on the hypotheses they rest on:
    ``f``, ``alpha`` (and ``F``, ``h``) equal to their structure, the slope bounds and the sector of ``phi``."""
    s = design.system.structure
    names = ("structure.f", "structure.alpha", "structure.F", "structure.h")
    rests = [hyps[k] for k in names if k in hyps] + ([] if s is None else slope_hypotheses(s) + sector_hypotheses(s))
    return [conditional(c, rests) for c in cascade_checks(design, plant=plant)]


def _theorem_bounds(design: StateFeedbackDesign | OutputFeedbackDesign, constants: Sequence[_Constant]) -> list[Check]:
    """``gain`` and the theorem's bounds on m (:func:`_bound_checks`): with (LF') and (Lh) for output feedback,
    ``L_F + L_F L_h``; with (Lff) alone for state feedback (in (e1)/(ei) both f's take the same input, so the proofs
    use only the state constant, Assumption 3; proofs obligation "e1": the constant the gain must exceed, for
    Theorems 1, 2 and 5 alike)."""
    if isinstance(design, OutputFeedbackDesign):
        out = design
        return _bound_checks(
            lambda S: output_bounds(S, 0.0, out.gain - S, out.d, out.tau, out.m),
            constants,
            lambda c: c[0] + c[0] * c[1],
            out.gain,
            out.bounds,
            out.m,
        )
    return _bound_checks(
        lambda L: state_bounds(L, design.gain - L, design.d, design.m),
        constants,
        lambda c: c[0],
        design.gain,
        design.bounds,
        design.m,
    )


def _parts(
    design_or_system: object, controller: object, observer: object
) -> tuple[StateFeedbackDesign | OutputFeedbackDesign | None, RetardedSystem, Controller | None, Observer | None]:
    """The design (or None), system, controller and observer of :func:`check_assumptions`' arguments, checked."""
    design = design_or_system if isinstance(design_or_system, (StateFeedbackDesign, OutputFeedbackDesign)) else None
    if design is not None:
        system, controller = design.system, design.controller
        observer = design.observer if isinstance(design, OutputFeedbackDesign) else None
    elif isinstance(design_or_system, RetardedSystem):
        system = design_or_system
    else:
        raise InputError(
            "design_or_system",
            design_or_system,
            "must be a design or a RetardedSystem",
            "pass state_feedback(...), output_feedback(...) or a system",
        )
    if controller is not None and not isinstance(controller, Controller):
        raise InputError("controller", controller, "must be a Controller", "use linear_controller(K) or Controller")
    if observer is not None and not isinstance(observer, Observer):
        raise InputError("observer", observer, "must be an Observer", "use luenberger(system, L) or Observer(F)")
    return design, system, controller, observer


def _zero_checks(system: RetardedSystem, controller: Controller | None, observer: Observer | None) -> list[Check]:
    """``zero.f``, ``zero.h``, ``zero.alpha`` and ``zero.F``: each map at the origin (Section II)."""
    n, k, p = system.n, system.k, system.p
    zx, zd, zu = np.zeros((1, n)), np.zeros((1, k, n)), np.zeros((1, p))
    checks = [_zero("zero.f", "f(0, 0)", called("f", system.f, (1, n), zx, zd, zu)[0])]
    if system.h is not None:
        checks.append(_zero("zero.h", "h(0)", called("h", system.h, (1, system.q), zx)[0]))
    if controller is not None:
        checks.append(_zero("zero.alpha", "alpha(0)", called("alpha", controller.alpha, (1, p), zx)[0]))
    if observer is not None:
        zy = np.zeros((1, system.q))
        checks.append(_zero("zero.F", "F(0, 0, 0)", called("observer", observer.F, (1, n), zx, zd, zu, zy)[0]))
    return checks


def _assumption3(lff: _Constant) -> Check:
    """(Lff) with a finite certified constant, on the hypotheses of that constant."""
    usable = lff.usable
    a3 = Check(
        "assumption3",
        "holds" if usable.certified else "inconclusive",
        f"(Lff) holds with L_f <= {usable.upper:.6g} (certified)."
        if usable.certified
        else f"(Lff): {lff.reason} (sampled lower bound {usable.lower:.6g}); {lff.fix}.",
        certified=usable.certified,
        evidence={"lower": usable.lower, "upper": usable.upper},
    )
    return conditional(a3, lff.hypotheses)


def _assumption5(check2: Check, lF: _Constant) -> Check:
    """A global asymptotic observer with (LF'): from a certified ``assumption2`` and a certified (LF') bound."""
    uF = lF.usable
    ok = check2.verdict == "holds" and check2.certified and uF.certified
    a5 = Check(
        "assumption5",
        "holds" if ok else "inconclusive",
        f"a global exponential (hence asymptotic) observer with (LF') L_F <= {uF.upper:.6g} (certified)."
        if ok
        else "needs a certified observer (assumption2) and a certified (LF') bound; "
        f"assumption2 is {check2.verdict} (certified={check2.certified}), L_F <= {uF.upper:.6g}"
        + (f" ({lF.reason})." if lF.reason else "."),
        certified=ok,
        evidence={"assumption2": check2.verdict, "L_F_upper": uF.upper},
    )
    return conditional(a5, lF.hypotheses)


def check_assumptions(
    design_or_system: StateFeedbackDesign | OutputFeedbackDesign | RetardedSystem,
    *,
    controller: Controller | None = None,
    observer: Observer | None = None,
    seed: int = 0,
    method: Method = "krasovskii",
    n_samples: int = 1024,
    T: float = 30.0,
    cascade: bool = True,
) -> tuple[Check, ...]:
    """Check the standing assumptions and the theorem's condition on m (module docstring for the ids).

    Parameters
    ----------
    design_or_system : StateFeedbackDesign, OutputFeedbackDesign or RetardedSystem
        A design supplies its system, controller, observer and claimed constants; a bare system
        is checked with the given ``controller`` and ``observer``.
    controller, observer : optional
        For a bare system (ignored for a design).
    seed : int
        Seed of the sampling and of the simulated histories.
    method : {"krasovskii", "halanay"}
        The stability certificate (:mod:`seqpred_verify.certificates.lyapunov`).
    n_samples : int
        Random pairs of the sampled Lipschitz lower bounds.
    T : float
        Horizon of the simulation evidence (systems without a certificate).
    cascade : bool
        For a design, add ``gas.certificate``, ``stage.certificate`` and ``m.certified``: the whole-loop cascade
        certificate and the smallest certified m (:func:`~seqpred_verify.certificates.cascade_checks`; a few
        seconds for a Section VI design).

    Returns
    -------
    tuple of Check
    """
    design, system, controller, observer = _parts(design_or_system, controller, observer)
    if method not in ("krasovskii", "halanay"):
        raise InputError("method", method, "must be 'krasovskii' or 'halanay'", "pick one")
    n_samples, T = positive_int("n_samples", n_samples), positive("T", T)
    n, p = system.n, system.p
    checks = _zero_checks(system, controller, observer)
    hyps = structure_hypotheses(system, controller, observer, seed=seed)
    lf = _lipschitz_f(system, "full", n_samples, seed, hyps)
    lff = _lipschitz_f(system, "state", n_samples, seed, hyps)
    checks.append(lf.to_check("lipschitz.f", design.L_f if isinstance(design, StateFeedbackDesign) else None))
    checks.append(lff.to_check("lipschitz.f_state"))
    checks.append(_assumption3(lff))
    lh = None
    if system.h is not None:
        H = system.structure.H if system.structure is not None else None
        lh = _lipschitz_map("h", system.h, n, system.q, H, n_samples, seed, hyps.get("structure.h"))
        checks.append(lh.to_check("lipschitz.h", design.L_h if isinstance(design, OutputFeedbackDesign) else None))
    check1: Check | None = None
    cert1: StabilityCertificate | None = None
    rests1: tuple[Hypothesis, ...] = ()
    if controller is not None:
        la = _lipschitz_map("alpha", controller.alpha, n, p, controller.K, n_samples, seed, hyps.get("structure.alpha"))
        checks.append(la.to_check("lipschitz.alpha"))
        check1, cert1, rests1 = _assumption1(system, controller, method, T, seed, hyps)
        checks.append(check1)
    checks.append(_assumption4(check1, cert1, rests1, controller, system))
    if observer is not None:
        lF = _lipschitz_F(system, observer, n_samples, seed, hyps)
        checks.append(lF.to_check("lipschitz.F", design.L_F if isinstance(design, OutputFeedbackDesign) else None))
        check2 = _assumption2(system, observer, controller, method, T, seed, hyps)
        checks += [check2, _assumption5(check2, lF)]
        if isinstance(design, OutputFeedbackDesign) and lh is not None:
            checks += _theorem_bounds(design, [lF, lh])
    elif isinstance(design, StateFeedbackDesign):
        checks += _theorem_bounds(design, [lff])
    if cascade and design is not None:
        checks += _cascade(design, cert1, hyps)
    return tuple(checks)


def checks_to_json(checks: Sequence[Check], *, indent: int | None = 2) -> str:
    """Serialise checks to a strict-JSON list (numpy values converted by :func:`~seqpred_verify.verdict.jsonable`)."""
    return json.dumps([jsonable(c) for c in checks], indent=indent, allow_nan=False)


def summarize(checks: Sequence[Check]) -> str:
    """One line per check (verdict, certified flag, id, message) and a count of the verdicts."""
    lines = [f"{c.verdict:<12} {'certified' if c.certified else 'evidence':<9}  {c.id:<18} {c.message}" for c in checks]
    counts = {v: sum(c.verdict == v for c in checks) for v in ("holds", "violated", "inconclusive")}
    lines.append(", ".join(f"{count} {v}" for v, count in counts.items()))
    return "\n".join(lines)
