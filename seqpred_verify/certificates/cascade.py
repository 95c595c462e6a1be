"""A certificate of the whole closed loop (plant + predictors (+ observer)), composed from block certificates.

The loop is cut into the error blocks of :mod:`.stage_dde` and the plant. Each block is a retarded Lur'e DDE
whose nonlinearity is a time-varying gain ``Theta(t)`` in a box (the stage and observer blocks: the mean-value
slope, in the incremental sector; the plant: ``phi(v)/v``, in the sector of ``phi``). Along one trajectory of the
loop ``Theta(t)`` is a fixed bounded measurable signal, so each block is a *linear time-varying* retarded equation
``y' = L(t) y_t + G g(t)`` driven by the block before it.

Step 1, block certificates. A Lyapunov-Krasovskii certificate (:func:`~seqpred_verify.certificates
.krasovskii_certificate`) of a block holds for every slope signal in the box: ``||y(t)|| <= c e^{-mu (t - t_0)}
||y_{t_0}||_c`` for every solution of the unforced block, uniformly in ``Theta``. It holds for the fundamental
solution ``X(t, s)`` as well (the history 0 with the jump to ``v`` at ``s``: the limit of continuous histories of
sup-norm ``|v|``, on which the bound holds with the same ``c``), so ``||X(t, s)|| <= c e^{-mu (t - s)}``.

Step 2, fading-memory ISS gains. The variation-of-constants formula for linear time-varying retarded equations
(Hale & Verduyn Lunel, *Introduction to Functional Differential Equations*, 1993, Sec. 6.2) gives
``y(t) = T(t, t_0) y_{t_0} + int_{t_0}^t X(t, s) G g(s) ds``, hence

    ||y(t)|| <= c e^{-mu (t - t_0)} ||y_{t_0}||_c + c ||G|| int_{t_0}^t e^{-mu (t - s)} ||g(s)|| ds.

With the weighted norm ``|f|_nu = sup_{t >= 0} e^{nu t} ||f(t)||`` (``0 < nu < mu``) this is a linear gain:
``|y|_nu <= c ||y_0||_c + c ||G|| / (mu - nu) |g|_nu`` (``int_0^t e^{-(mu - nu)(t - s)} ds <= 1/(mu - nu)``).

Step 3, the chain. With ``eps_b`` the initial-segment norm of block ``b`` and ``E_b = |e_b|_nu``:

* state feedback: ``E_1 <= c_s eps_1``; ``E_i <= c_s eps_i + g E_{i-1}``, ``g = c_s k / (mu_s - nu)``;
* output feedback: (de0) holds for ``t >= tau``, so ``E_0 <= c_0' eps_0`` with ``eps_0 = sup ||e~_0||`` over
  ``[min(0, tau - r_0), tau]`` and ``c_0' = max(1, c_0) e^{nu tau}`` (``nu <= mu_0``); (de1') reads
  ``e~_0(t + H)``, ``|e~_0(. + H)|_nu <= e^{-nu H} E_0``, so ``E_1 <= c_s eps_1 + g_1 E_0``,
  ``g_1 = c_s ||L H_y|| e^{-nu H} / (mu_s - nu)``; ``E_i <= c_s eps_i + g E_{i-1}`` with ``g = c_s K / (mu_s - nu)``.

Step 4, the plant. For ``t >= d`` the plant is (s2) driven by ``B K v(t)``, ``v(t) = sum_b e_b(t + s_b)`` with
``t + s_b >= 0`` ((dx1), (dx)), so ``e^{nu t} ||v(t)|| <= V = sum_b e^{-nu s_b} E_b``; for ``t < d`` it runs with
``u = 0`` and ``||x(t)|| <= e^{lambda_0 t} ||x_0||_c`` (Gronwall with the logarithmic norm: ``lambda_0 = max(0,
max_Theta mu_2(A_0 + E Theta C_0) + sum_j max_Theta ||A_j + E Theta C_j||)``, the maxima at the vertices of the
sector). Step 2 from ``t_0 = d`` with ``||x_d||_c <= e^{lambda_0 d} ||x_0||_c``:
``|x|_nu <= max(1, c_p) e^{(lambda_0 + nu) d} ||x_0||_c + c_p ||B K|| / (mu_p - nu) V``.

Step 5, the statement. Summing, for every ``t >= 0`` and every slope signal,

    ||x(t)|| + sum_b ||e_b(t)|| <= e^{-nu t} (C_x ||x_0||_c + sum_b C_e[b] eps_b)
                                <= C e^{-nu t} (||x_0||_c + sum_b eps_b)

with ``C = max(C_x, max_b C_e[b])``: the loop is globally exponentially stable at rate ``nu``. With (zm)/(zm2) the
predictor states follow: ``||z_i(t)|| <= C_z e^{-nu t} (||x_0||_c + sum_b eps_b)`` (state: ``t >= 0``, output:
``t >= tau``). The constants are explicit and grow like ``g^(m-1)``: the chain multiplies block gains (the true
amplification along the chain is exponential in ``m`` too, e.g. the static gain of a pendulum S1 block is 3.9).
``C`` is kept as ``log10_C`` when it overflows a float.

``nu = fraction * min(mu_s, mu_p, mu_0)`` (default ``fraction = 0.5``). Each step is an obligation of
``proofs/cascade.py``. Where a block is not certified the verdict is ``inconclusive`` (with the reason), and
``violated`` where the linearisation of a block at the origin (``Theta = phi'(0)``) has a root with positive real
part: the loop's linearisation then has it too (for generic initial histories; the stage block's initial
segment is free through its predictor's history), so the loop is not asymptotically stable.

Systems without the structured form get the corrected Halanay route (:mod:`seqpred_verify.control.theorems`) for
the first stage with a declared Lipschitz constant, and an ``inconclusive`` whole loop: the plant's ISS gain
needs a certificate.

:func:`scan_m` finds the smallest ``m`` the cascade certifies, with a robust lower limit below it from
:mod:`.switching` and the largest ``m`` below it at which no certificate of the LMI class can exist (the small-gain
witness of :func:`~seqpred_verify.certificates.sector_gain`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..control.design import OutputFeedbackDesign, StateFeedbackDesign
from ..control.theorems import output_bounds, output_stage_constants, state_bounds, state_stage_constants
from ..errors import InputError
from ..verdict import Check, VerdictValue
from .halanay import HalanayCertificate, halanay_certificate
from .lure import LureDDE
from .lyapunov import StabilityCertificate, krasovskii_certificate
from .rates import SectorGain, linearisation_rates, sector_gain
from .stage_dde import StageDynamics, stage_block, stage_dynamics
from .switching import SwitchingResult, switching_counterexample

__all__ = [
    "DEFAULT_OPTIONS",
    "BlockBound",
    "CascadeCertificate",
    "MScan",
    "ScanRow",
    "cascade_certificate",
    "cascade_checks",
    "growth_bound",
    "scan_m",
]

Design = StateFeedbackDesign | OutputFeedbackDesign
BlockName = Literal["stage", "observer", "plant"]

DEFAULT_OPTIONS: Mapping[str, Any] = {"delay_dependent": True, "rtol": 1e-2, "solver": "IPM"}
"""Options of :func:`~seqpred_verify.certificates.krasovskii_certificate` for every block: the delay-dependent
functional of order :data:`~seqpred_verify.certificates.DEFAULT_ORDER` (Wirtinger), which the stage blocks need
(their delayed term ``-k e(t - h)`` stabilises), with the rate searched to 1 % of the frozen ceiling (about 30 %
fewer solves than 0.1 %; ``nu`` is a fraction of the smallest rate anyway). The plant and the observer take the
delay-independent functional first: its overshoot ``c`` is far smaller. The package's interior-point method
(Clarabel as the fallback) for every block, also the small ones where ``solver="auto"`` takes Clarabel: with its
dense small-problem map (:mod:`.conic`) it is faster there (25 against about 60 ms a solve on the stage blocks),
and its central solutions have smaller overshoots (the pendulum stage blocks: ``c`` 60 against 1330 at S1's
m = 4, 6.7e6 against 5.4e7 at O1's m = 20, so ``log10 C`` 12.3 against 17.7 and 142.8 against 161.0)."""
_MAX_VERTICES = 10  # sector vertices enumerated for the growth bound (2**10); beyond, a norm bound
_LOG10_MAX = 300.0  # C above 10**300 is reported as inf (log10_C keeps it)


@dataclass(frozen=True, eq=False)
class BlockBound:
    """One block's certified bound ``||y(t)|| <= c e^{-rate (t - start)} ||y_start||_c`` (Step 1).

    Attributes
    ----------
    name : {"stage", "observer", "plant"}
    label : str
        The paper's equations: ``(e1)/(ei)``, ``(de1')/(dei')``, ``(de0)``, ``(s2)``.
    verdict : {"holds", "violated", "inconclusive"}
        ``violated``: a frozen slope (vertex or linearisation) makes the block unstable.
    rate, c : float
        ``mu`` and the overshoot (0 and ``inf`` unless it holds).
    start : float
        The block's DDE holds for ``t >= start``.
    input_norm : float
        ``||G||`` of the input that drives it: the gain ``k`` (``K``) of the chain for the stage blocks ``i >= 2``,
        ``||B K||`` for the plant, 0 for the observer.
    certificate : StabilityCertificate or None
    halanay : HalanayCertificate or None
        The corrected Halanay route (systems without the structured form).
    linearised_unstable : bool
        The linearisation at the origin has a root with positive real part (converged).
    hypothesis : str
        What the bound rests on.
    message : str
    """

    name: BlockName
    label: str
    verdict: VerdictValue
    rate: float
    c: float
    start: float
    input_norm: float
    certificate: StabilityCertificate | None
    halanay: HalanayCertificate | None
    linearised_unstable: bool
    hypothesis: str
    message: str

    def to_json(self) -> dict[str, Any]:
        """Figures and statuses (not the matrices) as a JSON-serialisable dict."""
        out: dict[str, Any] = {
            "name": self.name,
            "label": self.label,
            "verdict": self.verdict,
            "rate": self.rate,
            "c": self.c,
            "start": self.start,
            "input_norm": self.input_norm,
            "linearised_unstable": self.linearised_unstable,
            "hypothesis": self.hypothesis,
            "message": self.message,
        }
        cert = self.certificate
        if cert is not None:
            out.update(
                method=cert.method,
                order=cert.order,
                delay_dependent=cert.order is not None,
                solver_status=cert.solver_status,
                ceiling=cert.rates.ceiling,
                exact_rate_linearised=cert.rates.linearised,
                vertex_rates=cert.rates.vertex_rates,
                lambda_max_theta=cert.lambda_max_theta,
                seconds=cert.seconds,
            )
        if self.halanay is not None:
            out.update(halanay_a=self.halanay.a, halanay_b=self.halanay.b, halanay_window=self.halanay.delay)
        return out


@dataclass(frozen=True, eq=False)
class CascadeCertificate:
    """The whole-loop statement of Step 5 (module docstring) with every constant, its blocks and its hypotheses.

    Attributes
    ----------
    kind : {"state", "output"}
    m : int
    verdict : {"holds", "violated", "inconclusive"}
    rate : float
        ``nu`` (0 unless it holds).
    C, log10_C : float
        ``C`` of ``||x(t)|| + sum_b ||e_b(t)|| <= C e^{-nu t} (||x_0||_c + sum_b eps_b)`` (``inf`` unless it holds,
        or beyond ``1e300``: then ``log10_C`` is the value).
    C_x : float
        The coefficient of ``||x_0||_c`` (the plant's history on ``[-max delta_j, 0]``).
    C_e : ndarray, shape (len(blocks),)
        The coefficient of each ``eps_b`` (inf where it overflows).
    C_z : float
        ``||z_i(t)|| <= C_z e^{-nu t} (...)`` for every predictor (``zhat_i`` for ``t >= tau``).
    chain_gain, first_gain, plant_gain, growth : float
        ``g``, ``g_1`` (output; 0 for state feedback), ``c_p ||B K|| / (mu_p - nu)`` and ``lambda_0``.
    fraction : float
        ``nu / min(block rates)``.
    blocks : tuple of int
        The error blocks (1..m or 0..m).
    initial_windows : dict
        Where each initial norm is taken: ``x`` on ``[-max delta_j, 0]``, ``e_b`` on ``[-r_b, 0]``, ``e~_0`` on
        ``[min(0, tau - r_0), tau]``.
    stage, observer, plant : BlockBound or None
    hypotheses : tuple of str
    seconds : float
    message : str
    """

    kind: Literal["state", "output"]
    m: int
    verdict: VerdictValue
    rate: float
    C: float
    log10_C: float
    C_x: float
    C_e: np.ndarray
    C_z: float
    chain_gain: float
    first_gain: float
    plant_gain: float
    growth: float
    fraction: float
    blocks: tuple[int, ...]
    initial_windows: Mapping[str, tuple[float, float]]
    stage: BlockBound | None
    observer: BlockBound | None
    plant: BlockBound | None
    hypotheses: tuple[str, ...]
    seconds: float
    message: str

    @property
    def statement(self) -> str:
        """The certified bound with the numbers filled in."""
        if self.verdict != "holds":
            return "no certified bound"
        e = "e~_b" if self.kind == "output" else "e_b"
        C = f"{self.C:.4g}" if math.isfinite(self.C) else f"10^{self.log10_C:.1f}"
        return (
            f"||x(t)|| + sum_b ||{e}(t)|| <= {C} exp(-{self.rate:.4g} t) (||x_0||_c + sum_b ||{e},0||_c) "
            f"for every t >= 0 and every slope signal in the box (b = {self.blocks[0]}..{self.blocks[-1]})"
        )

    def bound(self, t: object, x0: float, eps: object) -> np.ndarray:
        """``e^{-nu t} (C_x x0 + sum_b C_e[b] eps_b)`` at the times ``t`` (Step 5; the sharper form)."""
        if self.verdict != "holds":
            raise InputError("certificate", self.verdict, "must hold to evaluate its bound", "check .verdict")
        times = np.asarray(t, dtype=float)
        eps_arr = np.asarray(eps, dtype=float)
        if eps_arr.shape != self.C_e.shape:
            raise InputError("eps", eps_arr.shape, f"must have shape {self.C_e.shape}", "one norm per error block")
        return np.exp(-self.rate * times) * (self.C_x * float(x0) + float(self.C_e @ eps_arr))

    def to_checks(self) -> tuple[Check, Check]:
        """The records ``gas.certificate`` (the whole loop) and ``stage.certificate`` (the blocks)."""
        return self._gas_check(), self._stage_check()

    def evidence(self) -> dict[str, Any]:
        """Every constant, the blocks and the hypotheses (JSON-serialisable through ``jsonable``)."""
        return {
            "kind": self.kind,
            "m": self.m,
            "rate": self.rate,
            "C": self.C,
            "log10_C": self.log10_C,
            "C_x": self.C_x,
            "C_e": self.C_e,
            "C_z": self.C_z,
            "chain_gain": self.chain_gain,
            "first_gain": self.first_gain,
            "plant_gain": self.plant_gain,
            "growth": self.growth,
            "fraction": self.fraction,
            "blocks": list(self.blocks),
            "initial_windows": dict(self.initial_windows),
            "stage": None if self.stage is None else self.stage.to_json(),
            "observer": None if self.observer is None else self.observer.to_json(),
            "plant": None if self.plant is None else self.plant.to_json(),
            "hypotheses": list(self.hypotheses),
            "statement": self.statement,
            "seconds": self.seconds,
        }

    def _gas_check(self) -> Check:
        if self.verdict == "holds":
            return Check(
                "gas.certificate",
                "holds",
                f"the closed loop is globally exponentially stable: {self.statement} (cascade of re-checked block "
                "certificates, seqpred_verify.certificates.cascade).",
                certified=True,
                margin=self.rate,
                evidence=self.evidence(),
            )
        return Check("gas.certificate", self.verdict, self.message, certified=False, evidence=self.evidence())

    def _stage_check(self) -> Check:
        blocks = [b for b in (self.observer, self.stage) if b is not None]
        verdicts = {b.verdict for b in blocks}
        verdict: VerdictValue = (
            "violated" if "violated" in verdicts else "holds" if verdicts == {"holds"} else "inconclusive"
        )
        certified = verdict == "holds" and all(b.certificate is not None for b in blocks)
        text = "; ".join(b.message for b in blocks)
        rates = [b.rate for b in blocks if b.verdict == "holds"]
        return Check(
            "stage.certificate",
            verdict,
            text,
            certified=certified,
            margin=min(rates) if verdict == "holds" else None,
            evidence={b.name: b.to_json() for b in blocks},
        )


# --------------------------------------------------------------------------------------------------
# Block certificates (Step 1)
# --------------------------------------------------------------------------------------------------


def _certify(dde: LureDDE, options: Mapping[str, Any], independent_first: bool) -> StabilityCertificate:
    """The block's Krasovskii certificate; the delay-independent functional first when asked (smaller ``c``)."""
    if independent_first:
        independent = {k: v for k, v in options.items() if k not in ("delay_dependent", "order")}
        cert = krasovskii_certificate(dde, **independent)
        if cert.verdict == "holds" or not dde.k:
            return cert
        return krasovskii_certificate(dde, rates=cert.rates, **{**options, "delay_dependent": True})
    return krasovskii_certificate(dde, **options)


def _block(
    name: BlockName, label: str, cert: StabilityCertificate, start: float, input_norm: float, hypothesis: str
) -> BlockBound:
    r = cert.rates
    unstable = bool(r.converged and r.linearised < 0)
    vertex_unstable = bool(r.converged and r.ceiling <= 0)
    if cert.verdict == "holds":
        verdict: VerdictValue = "holds"
        text = f"{label} {name} block: {cert.statement} (certified/ceiling {cert.rate / r.ceiling:.3f})"
    elif unstable or vertex_unstable:
        verdict = "violated"
        what = "its linearisation at 0" if unstable else "a frozen slope vertex"
        text = (
            f"{label} {name} block: {what} is not exponentially stable (exact rates: linearised {r.linearised:.4g}, "
            f"ceiling {r.ceiling:.4g}), so no certificate valid for every slope in the box exists"
        )
    else:
        verdict = "inconclusive"
        text = f"{label} {name} block: no certificate ({cert.message}; ceiling {r.ceiling:.4g})"
    return BlockBound(
        name, label, verdict, cert.rate if verdict == "holds" else 0.0, cert.c if verdict == "holds" else math.inf,
        start, input_norm, cert, None, unstable, hypothesis, text,
    )  # fmt: skip


def _missing(name: BlockName, label: str, why: str) -> BlockBound:
    return BlockBound(name, label, "inconclusive", 0.0, math.inf, 0.0, 0.0, None, None, False, "", why)


def growth_bound(dde: LureDDE) -> float:
    """``lambda_0 >= 0`` with ``||x(t)|| <= e^{lambda_0 t} ||x_0||_c`` for every solution (Step 4).

    ``D+ ||x|| <= mu_2(A_0 + E Theta C_0) ||x|| + sum_j ||A_j + E Theta C_j|| ||x(t - delta_j)||`` with the
    logarithmic norm ``mu_2(M) = lambda_max((M + M^T)/2)``; both are convex in ``Theta``, so their maxima over the
    sector box are at its vertices (beyond ``2**10`` vertices: ``mu_2(A_0) + ||E|| max|Theta| ||C_0||`` and the
    like). The comparison with ``w(t) = e^{lambda t} sup_{[-r, 0]} ||x||``, ``lambda >= max(0, a + b)``, gives the
    bound.
    """
    lo, hi = dde.sector_min, dde.sector_max
    if dde.r <= _MAX_VERTICES:
        corners = [np.array(c, dtype=float) for c in itertools.product(*zip(lo, hi, strict=True))] or [np.zeros(0)]
        mats = [dde.A + np.einsum("ni,i,jim->jnm", dde.E, c, dde.C) for c in corners]
        a = max(float(np.linalg.eigvalsh((M[0] + M[0].T) / 2)[-1]) for M in mats)
        b = sum(max(float(np.linalg.norm(M[j], 2)) for M in mats) for j in range(1, dde.k + 1))
    else:
        big = float(np.max(np.maximum(np.abs(lo), np.abs(hi))))
        e = float(np.linalg.norm(dde.E, 2)) * big
        a = float(np.linalg.eigvalsh((dde.A[0] + dde.A[0].T) / 2)[-1]) + e * float(np.linalg.norm(dde.C[0], 2))
        norms = [
            float(np.linalg.norm(dde.A[j], 2)) + e * float(np.linalg.norm(dde.C[j], 2)) for j in range(1, dde.k + 1)
        ]
        b = sum(norms)
    return max(0.0, a + b)


# --------------------------------------------------------------------------------------------------
# Composition (Steps 2-5)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Composed:
    rate: float
    log_C: float
    C_x: float
    log_C_e: np.ndarray
    C_z: float
    chain_gain: float
    first_gain: float
    plant_gain: float
    growth: float


def _log(value: float) -> float:
    return math.log(value) if value > 0 else -math.inf


def _compose(
    dyn: StageDynamics, stage: BlockBound, observer: BlockBound | None, plant: BlockBound, fraction: float
) -> _Composed:
    """Steps 2-5 in log space (the chain gains multiply ``m`` times)."""
    rates = [stage.rate, plant.rate] + ([observer.rate] if observer is not None else [])
    nu = fraction * min(rates)
    nb = len(dyn.blocks)
    g = stage.c * stage.input_norm / (stage.rate - nu)
    logM = np.full((nb, nb), -math.inf)  # logM[b, j]: log of the coefficient of eps_j in E_b (Step 3)
    first_gain = 0.0
    if observer is not None:  # output: block 0 is e~_0
        logM[0, 0] = _log(max(1.0, observer.c)) + nu * dyn.observer_start
        first = float(np.linalg.norm(dyn.first_coupling, 2))
        first_gain = stage.c * first * math.exp(-nu * dyn.first_shift) / (stage.rate - nu)
        logM[1, 1] = _log(stage.c)
        logM[1, 0] = _log(first_gain) + logM[0, 0]
        rows = range(2, nb)
    else:
        logM[0, 0] = _log(stage.c)
        rows = range(1, nb)
    for b in rows:
        logM[b] = np.logaddexp(_log(g) + logM[b - 1], np.where(np.arange(nb) == b, _log(stage.c), -math.inf))
    growth = growth_bound(dyn.open_loop)
    plant_gain = plant.c * plant.input_norm / (plant.rate - nu)
    weights = np.log1p(plant_gain * np.exp(-nu * dyn.reads))  # log(1 + plant_gain e^{-nu s_b}) (Step 4)
    log_C_e = np.logaddexp.reduce(logM + weights[:, None], axis=0)
    log_C_x = _log(max(1.0, plant.c)) + (growth + nu) * dyn.d
    log_C = max(log_C_x, float(np.max(log_C_e)))
    if dyn.kind == "state":
        z_sum = float(np.sum(np.exp(-nu * dyn.spacing * np.arange(dyn.m + 1))))
    else:
        z_sum = math.exp(nu * dyn.tau) + float(np.sum(np.exp(-nu * dyn.spacing * np.arange(dyn.m + 1))))
    log_C_z = log_C + math.log(z_sum)
    return _Composed(
        nu,
        log_C,
        math.exp(log_C_x) if log_C_x < _LOG10_MAX * math.log(10) else math.inf,
        log_C_e,
        math.exp(log_C_z) if log_C_z < _LOG10_MAX * math.log(10) else math.inf,
        g,
        first_gain,
        plant_gain,
        growth,
    )


def _hypotheses(dyn: StageDynamics | None, design: Design) -> tuple[str, ...]:
    system = design.system
    out = [
        "u(t) = 0 for t < 0 (the paper's initial input)",
        "variation of constants for linear time-varying retarded equations (Hale & Verduyn Lunel 1993, Sec. 6.2) "
        "and the block bounds for the fundamental solution (proofs/cascade.py: cascade.kernel)",
    ]
    if dyn is None:
        return tuple(out)
    phis = ", ".join(f"{p.name} in [{p.slope_min:g}, {p.slope_max:g}]" for p in system.structure.phi)  # type: ignore[union-attr]
    out.insert(0, f"the slope bounds of the structured form ({phis}), sampled when the system was built")
    out.append("each block certificate: solver-optimal LMI solution re-checked in numpy")
    out.append("the exact cancellation of u in (e1)/(ei) (proofs/cascade.py: cascade.stage)")
    if dyn.kind == "output":
        out.append("a Luenberger observer F = f + L (y - H x) with the linear output y = H x(t - tau)")
    return tuple(out)


def _result(
    design: Design,
    verdict: VerdictValue,
    composed: _Composed | None,
    blocks: tuple[int, ...],
    windows: Mapping[str, tuple[float, float]],
    stage: BlockBound | None,
    observer: BlockBound | None,
    plant: BlockBound | None,
    hypotheses: tuple[str, ...],
    start: float,
    message: str,
    fraction: float,
) -> CascadeCertificate:
    kind: Literal["state", "output"] = "state" if isinstance(design, StateFeedbackDesign) else "output"
    nb = len(blocks)
    if composed is None:
        return CascadeCertificate(
            kind, design.m, verdict, 0.0, math.inf, math.inf, math.inf, np.full(nb, math.inf), math.inf, math.nan,
            math.nan, math.nan, math.nan, fraction, blocks, windows, stage, observer, plant, hypotheses,
            time.perf_counter() - start, message,
        )  # fmt: skip
    log10 = composed.log_C / math.log(10)
    C_e = np.where(composed.log_C_e / math.log(10) < _LOG10_MAX, np.exp(np.minimum(composed.log_C_e, 690.0)), math.inf)
    return CascadeCertificate(
        kind,
        design.m,
        verdict,
        composed.rate,
        10**log10 if log10 < _LOG10_MAX else math.inf,
        log10,
        composed.C_x,
        C_e,
        composed.C_z,
        composed.chain_gain,
        composed.first_gain,
        composed.plant_gain,
        composed.growth,
        fraction,
        blocks,
        windows,
        stage,
        observer,
        plant,
        hypotheses,
        time.perf_counter() - start,
        message,
    )


def _windows(dyn: StageDynamics, design: Design) -> dict[str, tuple[float, float]]:
    r_x = design.system.max_delay
    r_e = max(dyn.block.delays)
    out = {"x": (-r_x, 0.0), "e_b (b >= 1)": (-r_e, 0.0)}
    if dyn.observer is not None:
        out["e~_0"] = (min(0.0, dyn.tau - max(dyn.observer.delays, default=0.0)), dyn.tau)
    return out


def cascade_certificate(
    design: Design,
    *,
    options: Mapping[str, Any] | None = None,
    plant: StabilityCertificate | None = None,
    observer: StabilityCertificate | None = None,
    stage: StabilityCertificate | None = None,
    fraction: float = 0.5,
    lipschitz: float | tuple[float, float] | None = None,
) -> CascadeCertificate:
    """Certify the whole closed loop of ``design`` (module docstring, Steps 1-5).

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
    options : mapping, optional
        Keyword options of :func:`~seqpred_verify.certificates.krasovskii_certificate` for every block (default
        :data:`DEFAULT_OPTIONS`; the plant and the observer try ``delay_dependent=False`` first).
    plant, observer, stage : StabilityCertificate, optional
        Certificates already computed for (s2), (de0) and the stage block (e.g. by ``check_assumptions``): they
        must certify the DDEs :func:`~seqpred_verify.certificates.closed_loop_dde`, ``observer_error_dde`` and
        :func:`~seqpred_verify.certificates.stage_block` of the design (checked; an ``InputError`` otherwise).
    fraction : float
        ``nu = fraction * min(block rates)``, in (0, 1).
    lipschitz : float or (float, float), optional
        For a system without the structured form: a declared Lipschitz constant ``L_f`` (state, (Lff)) or
        ``(L_F, L_h)`` (output), for the corrected Halanay route of the first stage (a declared hypothesis).

    Returns
    -------
    CascadeCertificate
    """
    start = time.perf_counter()
    _check_arguments(design, fraction)
    opts = dict(DEFAULT_OPTIONS if options is None else options)
    if not _structured(design):
        return _lipschitz_route(design, lipschitz, start, fraction)
    dyn = stage_dynamics(design)
    stage_b, obs, pl = _block_bounds(design, dyn, opts, stage, observer, plant)
    hyp = _hypotheses(dyn, design)
    windows = _windows(dyn, design)
    verdict, message = _cascade_verdict([b for b in (obs, stage_b, pl) if b is not None])
    composed = _compose(dyn, stage_b, obs, pl, fraction) if verdict == "holds" else None
    return _result(design, verdict, composed, dyn.blocks, windows, stage_b, obs, pl, hyp, start, message, fraction)


def _check_arguments(design: object, fraction: object) -> None:
    if not isinstance(design, (StateFeedbackDesign, OutputFeedbackDesign)):
        raise InputError(
            "design", design, "must be a StateFeedbackDesign or OutputFeedbackDesign", "build it with state_feedback"
        )
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 < fraction < 1:
        raise InputError("fraction", fraction, "must be a number in (0, 1)", "pass e.g. fraction=0.5")


def _structured(design: Design) -> bool:
    """The blocks have the structured form: a Lur'e system (with ``H`` for output feedback), a Luenberger observer."""
    structure = design.system.structure
    if isinstance(design, OutputFeedbackDesign):
        return structure is not None and structure.H is not None and design.observer.L is not None
    return structure is not None


def _block_bounds(
    design: Design,
    dyn: StageDynamics,
    opts: dict[str, Any],
    stage: StabilityCertificate | None,
    observer: StabilityCertificate | None,
    plant: StabilityCertificate | None,
) -> tuple[BlockBound, BlockBound | None, BlockBound]:
    """The stage, observer (output feedback) and plant blocks, each from its given or a new certificate."""
    cert_s = _matching(stage, dyn.block, "stage") or krasovskii_certificate(dyn.block, **opts)
    label = "(de1')/(dei')" if isinstance(design, OutputFeedbackDesign) else "(e1)/(ei)"
    stage_b = _block("stage", label, cert_s, 0.0, dyn.gain, "slope bounds (incremental sector)")
    obs = None
    if dyn.observer is not None:
        cert0 = _matching(observer, dyn.observer, "observer") or _certify(dyn.observer, opts, True)
        obs = _block("observer", "(de0)", cert0, dyn.observer_start, 0.0, "slope bounds (incremental sector)")
    if dyn.plant is None:
        return (
            stage_b,
            obs,
            _missing("plant", "(s2)", "the plant (s2) needs a linear controller u = K x for a certificate"),
        )
    certp = _matching(plant, dyn.plant, "plant") or _certify(dyn.plant, opts, True)
    gain_p = float(np.linalg.norm(np.asarray(dyn.plant_input), 2))
    return stage_b, obs, _block("plant", "(s2)", certp, dyn.d, gain_p, "the sector of phi(v)/v")


def _cascade_verdict(blocks: list[BlockBound]) -> tuple[VerdictValue, str]:
    """Holds when every block holds; violated when a block's linearisation has an unstable root; else inconclusive."""
    if all(b.verdict == "holds" for b in blocks):
        return "holds", ""
    unstable = [b for b in blocks if b.linearised_unstable]
    if unstable:
        return "violated", (
            f"not GAS: {unstable[0].message}; the loop's linearisation at the origin has that root (for generic "
            "initial histories), so the origin is not asymptotically stable."
        )
    missing = "; ".join(b.message for b in blocks if b.verdict != "holds")
    return "inconclusive", f"the cascade does not certify the loop: {missing}."


def _matching(cert: StabilityCertificate | None, dde: LureDDE, name: str) -> StabilityCertificate | None:
    """A precomputed certificate, checked to be of the same DDE (matrices, delays and sector)."""
    if cert is None:
        return None
    if not isinstance(cert, StabilityCertificate):
        raise InputError(name, cert, "must be a StabilityCertificate", f"pass a krasovskii_certificate of the {name}")
    other = cert.dde
    same = (
        other.A.shape == dde.A.shape
        and np.array_equal(other.A, dde.A)
        and np.array_equal(other.E, dde.E)
        and np.array_equal(other.C, dde.C)
        and other.delays == dde.delays
        and np.array_equal(other.sector_min, dde.sector_min)
        and np.array_equal(other.sector_max, dde.sector_max)
    )
    if not same:
        raise InputError(
            name, other.label, f"must certify the design's {name} DDE ({dde.label})", "pass None to compute it"
        )
    return cert


def _lipschitz_route(
    design: Design, lipschitz: float | tuple[float, float] | None, start: float, fraction: float
) -> CascadeCertificate:
    """Systems without the structured form (or a general observer): the corrected Halanay bound of stage 1."""
    output = isinstance(design, OutputFeedbackDesign)
    blocks = tuple(range(0 if output else 1, design.m + 1))
    delta = design.system.max_delay
    windows = {"x": (-delta, 0.0)}
    hyp = _hypotheses(None, design)
    why = "the plant's ISS gain (and the observer) need the structured form with a linear gain"
    label = "(DV12)" if output else "(dv1')"
    if lipschitz is None:
        stage = _missing(
            "stage", label, "no structured form: declare the Lipschitz constant (lipschitz=...) for the corrected "
            "Halanay route, or build the system with lure_system(...) for a certificate",
        )  # fmt: skip
    else:
        stage = _halanay_stage(design, lipschitz, label)
    message = f"the cascade does not certify the loop: {why}; stage: {stage.message}."
    return _result(design, "inconclusive", None, blocks, windows, stage, None, None, hyp, start, message, fraction)


def _halanay_stage(design: Design, lipschitz: float | tuple[float, float], label: str) -> BlockBound:
    """Stage 1 by Lemma 1 with the corrected constants of (dv1') / (DV12) and a declared Lipschitz constant."""
    gain = design.gain
    if isinstance(design, StateFeedbackDesign):
        if isinstance(lipschitz, tuple):
            raise InputError("lipschitz", lipschitz, "must be one number L_f for state feedback", "pass lipschitz=L_f")
        L = float(lipschitz)
        if not (math.isfinite(L) and L >= 0):
            raise InputError("lipschitz", lipschitz, "must be finite and >= 0", "declare a Lipschitz constant")
        if gain <= L:
            return _missing("stage", label, f"the gain {gain:g} does not exceed the declared L_f = {L:g}")
        L = max(L, gain - 1.0)  # an upper bound of a Lipschitz constant is one: eps = gain - L in (0, 1]
        consts = state_stage_constants(L, gain - L, design.d, design.m, design.system.max_delay, 1, "corrected")
        declared = f"declared L_f = {L:g}"
    else:
        if not (isinstance(lipschitz, tuple) and len(lipschitz) == 2):
            raise InputError("lipschitz", lipschitz, "must be (L_F, L_h) for output feedback", "pass (L_F, L_h)")
        L_F, L_h = (float(v) for v in lipschitz)
        if not all(math.isfinite(v) and v >= 0 for v in (L_F, L_h)):
            raise InputError("lipschitz", lipschitz, "must be finite and >= 0", "declare the Lipschitz constants")
        s = max(L_F * (1 + L_h), gain - 1.0)
        if gain <= L_F * (1 + L_h):
            return _missing("stage", label, f"the gain {gain:g} does not exceed L_F + L_F L_h = {L_F * (1 + L_h):g}")
        consts = output_stage_constants(
            s / (1 + L_h), L_h, gain - s, design.d, design.tau, design.m, design.system.max_delay, 1, "corrected"
        )
        declared = f"declared L_F = {L_F:g}, L_h = {L_h:g}"
    if not consts.valid:
        return _missing(
            "stage", label, f"the corrected Halanay condition a > b fails (a = {consts.a:.4g}, b = {consts.b:.4g}): "
            f"m = {design.m} is below the corrected bound",
        )  # fmt: skip
    hc = halanay_certificate(consts.a, consts.b, consts.window)
    return BlockBound(
        "stage", label, "holds", hc.norm_rate, 1.0, design.spacing, 0.0, None, hc, False, declared,
        f"{label} stage 1 (corrected constants, {declared}): |e_1(t)| <= max |e_1| exp(-{hc.norm_rate:.4g} (t - h)) "
        "(Lemma 1)",
    )  # fmt: skip


# --------------------------------------------------------------------------------------------------
# The certified minimal m (item 4)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScanRow:
    """One ``m`` of :func:`scan_m`: the frozen ceiling, and the stage certificate where it was tried.

    ``gain_peak`` is the largest spectral radius of the stage block's ``G(i omega)`` found
    (:func:`~seqpred_verify.certificates.sector_gain`; inf where the centre of the slope box is not exponentially
    stable): ``>= 1`` proves that no certificate of the LMI class exists at this ``m`` (it is ``>= 1`` wherever a
    frozen vertex is unstable and the centre stable: a root crosses the imaginary axis on the way)."""

    m: int
    ceiling: float
    linearised: float
    verdict: VerdictValue
    rate: float
    c: float
    gain_peak: float
    seconds: float

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class MScan:
    """The smallest ``m`` the cascade certifies, and what bounds it from below.

    Attributes
    ----------
    m_certified : int or None
        The smallest ``m`` (from 1 up to ``m_max``) whose stage block is certified, with the plant (and observer)
        certified (None if none).
    lower_limit : int or None
        The largest ``m < m_certified`` at which a slope signal makes the stage block grow (a frozen vertex, or a
        switching signal of :mod:`.switching`): there no certificate valid for all slopes exists.
    counterexample : SwitchingResult or None
        The switching signal at ``lower_limit`` (None when it is a frozen vertex or none was found).
    obstruction_limit : int or None
        The largest ``m < m_certified`` at which no certificate of the LMI class exists
        (:func:`~seqpred_verify.certificates.sector_gain`: a frequency with ``|G(i omega)| >= 1``), so that the
        certified ``m`` cannot be lowered by any functional of :mod:`.lmi`; None when there is none.
    obstruction : SectorGain or None
        The witness at ``obstruction_limit``.
    frozen_limit : int or None
        The largest ``m`` whose frozen vertices are not all exponentially stable (exact rates).
    stated_m, corrected_m : int or None
        The smallest ``m`` meeting the stated and corrected bounds with the design's constants.
    rows : tuple of ScanRow
    cascade : CascadeCertificate or None
        The whole-loop certificate at ``m_certified``.
    seconds : float
    message : str
    """

    m_certified: int | None
    lower_limit: int | None
    counterexample: SwitchingResult | None
    obstruction_limit: int | None
    obstruction: SectorGain | None
    frozen_limit: int | None
    stated_m: int | None
    corrected_m: int | None
    rows: tuple[ScanRow, ...]
    cascade: CascadeCertificate | None
    seconds: float
    message: str

    def to_check(self, design_m: int) -> Check:
        """The record ``m.certified`` (field ``m``: the smallest certified m, with the lower limit).

        It holds when the scan certified an m; its margin is ``design_m - m`` where the design's m is not below it
        (None where it is: ``gas.certificate`` then says what holds at the design's m).
        """
        evidence = {
            "m": self.m_certified,
            "lower_limit": self.lower_limit,
            "frozen_limit": self.frozen_limit,
            "stated_m": self.stated_m,
            "corrected_m": self.corrected_m,
            "design_m": design_m,
            "counterexample": None if self.counterexample is None else self.counterexample.to_json(),
            "obstruction_limit": self.obstruction_limit,
            "obstruction": None if self.obstruction is None else self.obstruction.to_json(),
            "rows": [r.to_json() for r in self.rows],
            "rate": None if self.cascade is None else self.cascade.rate,
            "log10_C": None if self.cascade is None else self.cascade.log10_C,
            "seconds": self.seconds,
        }
        if self.m_certified is None:
            return Check("m.certified", "inconclusive", self.message, evidence=evidence)
        below = design_m < self.m_certified
        where = f"the design's m = {design_m} is below it" if below else f"the design's m = {design_m} meets it"
        return Check(
            "m.certified",
            "holds",
            f"{self.message} ({where})",
            certified=True,
            margin=None if below else float(design_m - self.m_certified),  # the claim is m_certified itself
            evidence=evidence,
        )


def _with_m(design: Design, m: int) -> Design:
    """The design with ``m`` predictors (same gain and delays; its bounds recomputed)."""
    if isinstance(design, StateFeedbackDesign):
        return dataclasses.replace(design, m=m, bounds=state_bounds(design.L_f, design.eps, design.d, m))
    return dataclasses.replace(
        design, m=m, bounds=output_bounds(design.L_F, design.L_h, design.eps, design.d, design.tau, m)
    )


def scan_m(
    design: Design,
    *,
    m_max: int | None = None,
    options: Mapping[str, Any] | None = None,
    lower_limit: bool = True,
    plant: StabilityCertificate | None = None,
    observer: StabilityCertificate | None = None,
    command: str | None = None,
) -> MScan:
    """The smallest ``m`` the cascade certifies for ``design``'s gain and delays, and the robust lower limit.

    For ``m = 1, 2, ...`` the stage block (the only block that depends on ``m``) gets its exact frozen rates
    (:func:`~seqpred_verify.certificates.linearisation_rates`); where every vertex is stable the Krasovskii
    certificate is tried, and the first ``m`` that holds ends the scan (the whole loop is then certified by
    :func:`cascade_certificate`). Below it, ``m = m_certified - 1, ...`` are searched for a destabilising
    switching signal (:func:`~seqpred_verify.certificates.switching_counterexample`) down to the largest ``m``
    with an unstable frozen vertex; the first found is the lower limit. Every row also gets the small-gain witness
    search of :func:`~seqpred_verify.certificates.sector_gain`: the largest ``m`` below the certified one with a
    witness is ``obstruction_limit`` (no functional of :mod:`.lmi` certifies it), and a certified row with a
    witness is reported as a contradiction (then no ``m`` is certified).

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
        Structured, with a linear controller (and a Luenberger observer).
    m_max : int, optional
        Largest ``m`` tried (default ``max(4 design.m, 40)``).
    options : mapping, optional
        As in :func:`cascade_certificate`.
    lower_limit : bool
        Search the switching lower limit.
    plant, observer : StabilityCertificate, optional
        As in :func:`cascade_certificate`.
    command : str, optional
        How to reproduce the switching search at ``m`` (a format string with ``{m}``; default a Python call).
    """
    start = time.perf_counter()
    opts = dict(DEFAULT_OPTIONS if options is None else options)
    m_max = max(4 * design.m, 40) if m_max is None else int(m_max)
    if m_max < 1:
        raise InputError("m_max", m_max, "must be >= 1", "pass a positive m_max")
    spacing = design.d + design.tau
    rows, frozen_limit, found, cert = _scan_stage(design, spacing, m_max, opts)
    if command is None:
        command = f"switching_counterexample(stage_block(system, {design.gain:g}, {spacing:g} / {{m}}))"
    cascade = None
    contradiction = next((r for r in rows if r.verdict == "holds" and r.gain_peak >= 1.0), None)
    if found is not None and contradiction is None:
        cascade = cascade_certificate(_with_m(design, found), options=opts, plant=plant, observer=observer, stage=cert)
        if cascade.verdict != "holds":
            found = None
    elif contradiction is not None:
        found = None
    limit, counterexample = frozen_limit, None
    if found is not None and lower_limit:
        limit, counterexample = _switching_limit(design, spacing, found, frozen_limit, command)
    obstructed = [r.m for r in rows if found is not None and r.m < found and r.gain_peak >= 1.0]
    obstruction_limit = max(obstructed, default=None)
    obstruction = (
        None
        if obstruction_limit is None
        else sector_gain(stage_block(design.system, design.gain, spacing / obstruction_limit))
    )
    seconds = time.perf_counter() - start
    stated_m = next((b.m_min for b in design.bounds if b.kind == "stated"), None)
    corrected_m = next((b.m_min for b in design.bounds if b.kind == "corrected"), None)
    if found is None:
        why = "the plant or observer is not certified" if cascade is not None else f"no m <= {m_max} certified"
        if contradiction is not None:
            why = (
                f"contradiction at m = {contradiction.m}: the stage certificate re-checked, but |G(i omega)| = "
                f"{contradiction.gain_peak:.6g} >= 1 says none can exist (sector_gain); report it"
            )
        message = f"the cascade certifies no m for this gain and these delays ({why})."
    else:
        message = (
            f"the cascade certifies m = {found} (the smallest from 1; design m = {design.m}, stated bound m >= "
            f"{stated_m}, corrected m >= {corrected_m}); {_below(limit, counterexample)}"
            f"{_obstructed(obstruction_limit, obstruction, limit)}."
        )
    return MScan(
        found, limit, counterexample, obstruction_limit, obstruction, frozen_limit, stated_m, corrected_m,
        tuple(rows), cascade, seconds, message,
    )  # fmt: skip


def _scan_stage(
    design: Design, spacing: float, m_max: int, opts: dict[str, Any]
) -> tuple[list[ScanRow], int | None, int | None, StabilityCertificate | None]:
    """``m = 1, 2, ...``: exact frozen rates, then the stage certificate where every vertex is stable, up to the
    first that holds. Returns the rows, the largest ``m`` with an unstable vertex, that first ``m`` and its
    certificate (None, None when none holds up to ``m_max``)."""
    rows: list[ScanRow] = []
    frozen_limit = None
    for m in range(1, m_max + 1):
        tick = time.perf_counter()
        block = stage_block(design.system, design.gain, spacing / m)
        rates = linearisation_rates(block)
        gain = sector_gain(block)
        peak = gain.peak if gain.centre_rate > 0 else math.inf
        if rates.converged and rates.ceiling <= 0:
            frozen_limit = m
            seconds = time.perf_counter() - tick
            rows.append(ScanRow(m, rates.ceiling, rates.linearised, "violated", 0.0, math.inf, peak, seconds))
            continue
        cert = krasovskii_certificate(block, rates=rates, **opts)
        rows.append(
            ScanRow(
                m, rates.ceiling, rates.linearised, cert.verdict, cert.rate, cert.c, peak, time.perf_counter() - tick
            )
        )
        if cert.verdict == "holds":
            return rows, frozen_limit, m, cert
    return rows, frozen_limit, None, None


def _switching_limit(
    design: Design, spacing: float, found: int, frozen_limit: int | None, command: str
) -> tuple[int | None, SwitchingResult | None]:
    """The largest ``m < found`` (above ``frozen_limit``) with a destabilising switching signal, or ``frozen_limit``."""
    for m in range(found - 1, (frozen_limit or 0), -1):
        block = stage_block(design.system, design.gain, spacing / m)
        result = switching_counterexample(block, command=command.format(m=m))
        if result.verdict == "violated":
            return m, result
    return frozen_limit, None


def _below(limit: int | None, counterexample: SwitchingResult | None) -> str:
    """What bounds the certified ``m`` from below, in words."""
    if limit is None:
        return "no lower limit was found"
    return (
        f"at m = {limit} a {'switching signal' if counterexample is not None else 'frozen slope vertex'} makes "
        "the stage block grow (no certificate valid for all slopes exists there)"
    )


def _obstructed(limit: int | None, witness: SectorGain | None, lower: int | None) -> str:
    """The small-gain obstruction below the certified ``m``, in words (empty when there is none or it is not above
    the lower limit ``lower``, which says more)."""
    if limit is None or witness is None or (lower is not None and limit <= lower):
        return ""
    return f"; at m = {limit} {witness.message}"


def cascade_checks(
    design: Design,
    *,
    plant: StabilityCertificate | None = None,
    observer: StabilityCertificate | None = None,
    scan: bool = True,
    command: str | None = None,
) -> tuple[Check, ...]:
    """The records ``gas.certificate``, ``stage.certificate`` and (with ``scan``) ``m.certified`` of a design.

    ``gas.certificate``: :func:`cascade_certificate` of the design at its m (the whole loop: verdict, rate ``nu``,
    ``C``); ``stage.certificate``: its blocks; ``m.certified``: :func:`scan_m` (field ``m``: the smallest m the
    cascade certifies, with the switching lower limit). ``plant`` / ``observer`` are the Assumption 1 / 2
    certificates when already computed (``check_assumptions`` passes them).
    """
    cert = cascade_certificate(design, plant=plant, observer=observer)
    out = cert.to_checks()
    if not scan:
        return out
    plant_cert = None if cert.plant is None else cert.plant.certificate
    if plant_cert is None or cert.stage is None or cert.stage.certificate is None:
        why = "the m scan needs the structured form with a linear gain (and a Luenberger observer)"
        return out + (Check("m.certified", "inconclusive", why, evidence={"m": None, "lower_limit": None}),)
    kwargs: dict[str, Any] = {"plant": plant_cert, "command": command}
    if cert.observer is not None:
        kwargs["observer"] = cert.observer.certificate
    return out + (scan_m(design, **kwargs).to_check(design.m),)
