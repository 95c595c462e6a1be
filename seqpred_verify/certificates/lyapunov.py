"""Exponential-stability and ISS certificates with explicit constants for Assumptions 1 and 2 (structured form).

For the Lur'e DDE of :mod:`.lure` (``x' = A[0] x + sum_j A[j] x(t - delta_j) + E w``, ``w`` in a sector box,
also time-varying), each certificate is an LMI feasibility problem (:mod:`.lmi`) searched over its rate
(:mod:`.search`) below the exact rates of the frozen linear systems (:mod:`.rates`); a solution counts only when
the solver reports ``optimal`` AND the matrix inequality re-checks in numpy, otherwise the verdict is
``inconclusive`` with the status:

* :func:`halanay_lmi_certificate`, the paper's method (Lemma 1): ``V = x^T P x`` with
  ``V' <= -a V + b sum_j V(x(t - delta_j))``, hence ``V' <= -a V + k b max_{[t - r, t]} V``
  (``r = max delta_j``, ``k`` delays), and ``||x(t)|| <= sqrt(cond P) ||x_0||_c e^{-lambda t / 2}``
  with ``lambda + k b e^{lambda r} = a``;
* :func:`krasovskii_certificate`, a Lyapunov-Krasovskii functional of ``z = e^{mu t} x`` (:mod:`.lmi`):
  delay-independent (``order=None``), or delay-dependent with the Bessel-Legendre inequality of order ``N``
  (``order=0`` Jensen, 1 Wirtinger (Seuret & Gouaisbaut 2013), ``N >= 2`` Seuret & Gouaisbaut 2015), hence
  ``||x(t)|| <= c ||x_0||_c e^{-mu t}`` with ``c`` of :func:`overshoot`;
* :func:`iss_certificate`, the delay-independent functional driven by an input, with an explicit gain;
* :func:`certified_delay_margin`, the largest delay ``h`` for which ``x' = A_0 x + A_d x(t - h)`` is certified.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._validate import positive
from ..errors import InputError
from ..verdict import Check, VerdictValue
from .halanay import HalanayCertificate, halanay_certificate
from .lmi import SOLVERS, Functional, LmiResult, LmiSolution, RateLmi
from .lure import LureDDE, linear_dde
from .rates import LinearisationRates, linearisation_rates
from .sdp import solver_order
from .search import HalanayProbe, Probe, SearchResult, krasovskii_probe, search_rate

__all__ = [
    "DEFAULT_ORDER",
    "MARGIN_ORDER",
    "StabilityCertificate",
    "SearchRecord",
    "halanay_lmi_certificate",
    "krasovskii_certificate",
    "stability_certificate",
    "IssCertificate",
    "iss_certificate",
    "DelayMargin",
    "certified_delay_margin",
    "overshoot",
]

Method = Literal["krasovskii", "halanay"]
Search = Literal["interpolate", "bisection"]
#: The order of the Bessel-Legendre inequality when a delay-dependent functional is asked for without one
#: (``delay_dependent=True``). Measured (benchmarks/bench_certificates.py, tests/test_bessel_legendre.py): Wirtinger's
#: (1) certifies 0.976-0.9995 of the ceiling where Jensen's (0) certifies 0.51-0.94 (the classical benchmark at
#: h = 1, 3, the scalar loops with b < 0, the pendulum loops), orders 2 and 3 add at most 0.024 there with a larger c
#: (250 and 902 against 7.4 and 58 on a scalar loop and the benchmark at h = 1); on n10-1 Jensen's already reached
#: 0.9995 (the delay-independent functional 0.86) and Wirtinger's LMI (size 54 against 34) solved 5 times slower
#: (1.1 s against 0.21 s a solve by the IPM, median of 4 on the shared machine).
#: The default functional of the certificates stays the delay-independent one: it certifies less (nothing on the
#: classical benchmark, which is not stable for every delay; 0.29-0.90 of the ceiling on the others) but with
#: c = 1.2-3.9 against 4.8-1500, in 2-7 times less time, and the committed reports rest on it.
DEFAULT_ORDER = 1
#: The default order of :func:`certified_delay_margin`: on the classical benchmark (tests/test_bessel_legendre.py)
#: orders 1, 2, 3 certify 6.0592, 6.1688, 6.1723 of the exact 6.1726, and higher orders at most 6.17249
MARGIN_ORDER = 3
# solver="auto": IPM for LMIs of this size and larger, Clarabel below (per solve; benchmarks/RESULTS.md's table from
# bench_certificates.py: size 16 about even (0.8-1.1x between runs), 22 IPM 2.3x faster, 34 (n = 10) 4.2x)
_AUTO_IPM_SIZE = 18
_REFINE = 1e-8  # the IPM's refinement (solve_margin) in the delay-margin bisection
_THREADED = ("CLARABEL", "SCS")  # solvers that release the GIL: the search's two probes run in two threads


@dataclass(frozen=True)
class SearchRecord:
    """How a certificate was found.

    Attributes
    ----------
    solver_status : str
        The solvers' status of the accepted solve (or of the last attempt).
    solves : int
        SDP solves (fallbacks included).
    rounds : int
        Rounds of the rate search (:func:`~.search.search_rate`): one solve each by bisection, two concurrent ones
        by interpolation (Halanay: more per probe, :class:`~.search.HalanayProbe`).
    seconds : float
        Wall time.
    """

    solver_status: str
    solves: int
    rounds: int
    seconds: float


@dataclass(frozen=True, eq=False)
class StabilityCertificate:
    """An exponential-stability certificate ``||x(t)|| <= c ||x_0||_c e^{-rate t}`` for a :class:`LureDDE`.

    Attributes
    ----------
    dde : LureDDE
    functional : Functional
        The method and the order of the functional.
    verdict : {"holds", "inconclusive"}
        ``holds`` only with a solver-optimal, numpy-re-checked solution.
    rate : float
        Certified decay rate of ``||x||`` (0 when none).
    c : float
        The overshoot constant (``inf`` when none).
    rates : LinearisationRates
        Exact rates of the linearisation and the slope vertices.
    search : SearchRecord
    solution : LmiSolution or None
        The re-checked solution (its ``P``, ``Q``, ``R``, ``t`` and re-check figures are also attributes here).
    halanay : HalanayCertificate or None
        Halanay: Lemma 1 with ``(a, k b, max delta)`` for ``V``; ``rate = halanay.norm_rate``.
    message : str
    """

    dde: LureDDE
    functional: Functional
    verdict: VerdictValue
    rate: float
    c: float
    rates: LinearisationRates
    search: SearchRecord
    solution: LmiSolution | None = None
    halanay: HalanayCertificate | None = None
    message: str = ""

    @property
    def method(self) -> str:
        """``"krasovskii"`` or ``"halanay"``."""
        return self.functional.method

    @property
    def order(self) -> int | None:
        """The Bessel-Legendre order (None: delay-independent or Halanay)."""
        return self.functional.order

    @property
    def mu(self) -> float:
        """Krasovskii: the rate of the shifted system ``z = e^{mu t} x`` (= ``rate``); Halanay: 0."""
        return self.rate if self.method == "krasovskii" else 0.0

    @property
    def P(self) -> np.ndarray | None:
        """The functional's matrix of ``xi^T P xi`` (:class:`~.lmi.LmiSolution`)."""
        return None if self.solution is None else self.solution.P

    @property
    def Q(self) -> tuple[np.ndarray, ...]:
        """Weights ``Q_j`` of ``int z^T Q_j z`` (empty for Halanay)."""
        return () if self.solution is None else self.solution.Q

    @property
    def R(self) -> tuple[np.ndarray, ...]:
        """Weights ``R_j`` of the double integrals (empty unless delay-dependent)."""
        return () if self.solution is None else self.solution.R

    @property
    def t(self) -> np.ndarray | None:
        """Sector multipliers (for the nonlinearities with ``sector_min < sector_max``)."""
        return None if self.solution is None else self.solution.t

    @property
    def lambda_max_theta(self) -> float:
        return math.nan if self.solution is None else self.solution.lambda_max_theta

    @property
    def lambda_min_P(self) -> float:
        """``lambda_min`` of the matrix bounding ``V`` below (:class:`~.lmi.LmiSolution`)."""
        return math.nan if self.solution is None else self.solution.lambda_min_P

    @property
    def margin(self) -> float:
        """The re-check's required ``-lambda_max(Theta)``."""
        return math.nan if self.solution is None else self.solution.margin

    @property
    def solver_status(self) -> str:
        return self.search.solver_status

    @property
    def solves(self) -> int:
        return self.search.solves

    @property
    def rounds(self) -> int:
        return self.search.rounds

    @property
    def seconds(self) -> float:
        return self.search.seconds

    @property
    def ratio(self) -> float:
        """``rate / rates.linearised``."""
        return self.rate / self.rates.linearised if self.rates.linearised > 0 else math.nan

    @property
    def statement(self) -> str:
        """The certified bound with the numbers filled in."""
        if self.verdict != "holds":
            return "no certified bound"
        text = f"||x(t)|| <= {self.c:.6g} ||x_0||_c exp(-{self.rate:.6g} t) for every nonlinearity in the sector"
        if self.halanay is not None:
            text += f" (Lemma 1 for V = x^T P x: {self.halanay.statement})"
        return text

    def evidence(self) -> dict[str, Any]:
        """The figures behind the verdict, for :meth:`to_check`."""
        r = self.rates
        evidence: dict[str, Any] = {
            "method": self.method,
            "functional": self.functional.name,
            "order": self.order,
            "delay_dependent": self.order is not None,
            "rate": self.rate,
            "c": self.c,
            "mu": self.mu,
            "exact_rate_linearised": r.linearised,
            "slope0": self.dde.slope0,
            "ratio": self.ratio,
            "vertex_slopes": r.vertex_slopes,
            "vertex_rates": r.vertex_rates,
            "ceiling": r.ceiling,
            "spectral_converged": r.converged,
            "solver_status": self.solver_status,
            "solves": self.solves,
            "rounds": self.rounds,
            "seconds": self.seconds,
            "lambda_max_theta": self.lambda_max_theta,
            "lambda_min_P": self.lambda_min_P,
            "recheck_margin": self.margin,
            "P": self.P,
            "Q": list(self.Q),
            "R": list(self.R),
            "t": self.t,
            "statement": self.statement,
        }
        if self.halanay is not None:
            h = self.halanay
            evidence["halanay"] = {"a": h.a, "b": h.b, "window": h.delay, "V_rate": h.rate}
        return evidence

    def to_check(self, id: str) -> Check:
        """The verdict on "the DDE is globally exponentially stable" (Assumption 1 or 2) as a Check."""
        r, evidence = self.rates, self.evidence()
        if self.verdict == "holds":
            return Check(
                id,
                "holds",
                f"{self.dde.label}: GES certified, {self.statement}; the linearisation decays "
                f"at exactly {r.linearised:.6g} (certified/exact = {self.ratio:.3f}).",
                certified=True,
                margin=self.rate,
                evidence=evidence,
            )
        if r.linearised <= 0 and r.converged:
            return Check(
                id,
                "violated",
                f"{self.dde.label}: the linearisation at 0 (slopes {self.dde.slope0}) has "
                f"spectral abscissa {-r.linearised:.6g} >= 0, so the system is not exponentially stable "
                "(phi'(0) estimated by finite differences); change the gain.",
                certified=False,
                margin=r.linearised,
                evidence=evidence,
            )
        return Check(
            id,
            "inconclusive",
            f"{self.dde.label}: no certificate ({self.message}); exact rate of the "
            f"linearisation {r.linearised:.6g}, best possible for the slope class {r.ceiling:.6g}.",
            evidence=evidence,
        )


# --------------------------------------------------------------------------------------------------
# The overshoot constant
# --------------------------------------------------------------------------------------------------


def overshoot(dde: LureDDE, solution: LmiSolution, mu: float) -> float:
    """``c`` of ``||x(t)|| <= c ||x_0||_c e^{-mu t}`` for a Krasovskii certificate at rate ``mu``.

    With ``z = e^{mu t} x`` and ``V`` of :mod:`.lmi` nonincreasing along ``z``: ``V(z_t) >= z^T S z`` with ``S`` the
    Schur complement of ``Ptilde`` on the ``z`` block (``lambda_low = lambda_min(S)``; ``lambda_min(P)`` without
    moments), and, at a start time ``t_0`` with ``|z| <= B`` on ``[t_0 - r, t_0]`` (``r = max delta_j``),
    ``V(z_{t_0}) <= kappa B^2``: ``xi^T Ptilde xi <= lambda_max(W^{-1/2} Ptilde W^{-1/2}) (|z|^2 + sum_j sum_k (2k+1)
    |Omega_k^j|^2)`` with ``W = diag(1, 2k+1)`` and ``sum_k (2k+1) |Omega_k^j|^2 <= (1/h_j) int |z|^2`` (Bessel),
    plus ``lambda_max(Q_j) int |z|^2`` and, with ``R_j``, ``lambda_max(R_j) h_j^3 D^2 / 2`` for ``|z'| <= D``
    (:func:`_bound_weights`).

    * Without ``R_j`` the bound starts at ``t_0 = 0`` (``int_{-h}^0 |z|^2 <= (1 - e^{-2 mu h}) / (2 mu) ||x_0||_c^2``):
      ``c^2 = (lambda_max(P) + sum_j lambda_max(Q_j) (1 - e^{-2 mu h_j}) / (2 mu)) / lambda_min(P)``.
    * With ``R_j``, ``V(0)`` needs ``z'`` on the initial segment, so the bound starts at ``t_0 = r``, after the
      transient of :func:`_transient`: ``|z| <= U ||x_0||_c`` and ``|z'| <= D U ||x_0||_c`` on ``[0, r]``, and
      ``c = U max(1, sqrt(kappa / lambda_low))``.
    """
    n, k, moments = dde.n, dde.k, solution.moments
    Pt, low = solution.positivity, _lambda_low(solution, n)
    w = np.concatenate([np.ones(n)] + [np.full(n, 1 / math.sqrt(2 * i + 1)) for _ in range(k) for i in range(moments)])
    top = float(np.linalg.eigvalsh(w[:, None] * Pt * w[None])[-1])
    (w_p, w_q, w_r), growth = _bound_weights(dde, mu, moments, bool(solution.R))
    kappa = w_p * top + sum(wq * np.linalg.eigvalsh(m)[-1] for wq, m in zip(w_q, solution.Q, strict=True))
    kappa += sum(wr * np.linalg.eigvalsh(m)[-1] for wr, m in zip(w_r, solution.R, strict=True))
    return growth * max(1.0, math.sqrt(kappa / low))


def _lambda_low(solution: LmiSolution, n: int) -> float:
    """``lambda_min`` of the Schur complement of ``Ptilde`` on the ``z`` block: ``V >= lambda_low |z|^2``."""
    Pt = solution.positivity
    schur = Pt[:n, :n] - Pt[:n, n:] @ np.linalg.solve(Pt[n:, n:], Pt[n:, :n]) if solution.moments else Pt
    return float(np.linalg.eigvalsh(schur)[0])


def _least_overshoot(lmi: RateLmi, solution: LmiSolution, mu: float) -> tuple[LmiSolution, float, str]:
    """The solution at ``mu`` with the smallest overshoot bound: :meth:`~.lmi.RateLmi.minimise_bound` with the weights
    of :func:`overshoot`, scaled so that ``lambda_low = 1`` and the margin is half the one of ``solution`` (which,
    scaled, is feasible), kept when it re-checks and ``c`` is smaller; ``(solution, c, note)``."""
    c = overshoot(lmi.dde, solution, mu)
    weights, _ = _bound_weights(lmi.dde, mu, solution.moments, bool(solution.R))
    eps = -solution.lambda_max_theta / (2 * _lambda_low(solution, lmi.n))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the status says what the solvers' warnings would
        status, better = lmi.minimise_bound(solution.params, eps, weights)
    c_better = overshoot(lmi.dde, better, mu) if better is not None else math.inf
    if better is not None and c_better < c:
        return better, c_better, f"; c minimised at the certified rate ({status}: {c:.4g} -> {c_better:.4g})"
    return solution, c, f"; the minimisation of c did not improve it ({status})"


def _bound_weights(
    dde: LureDDE, mu: float, moments: int, delay_dependent: bool
) -> tuple[tuple[float, np.ndarray, np.ndarray], float]:
    """``((w_P, w_Q, w_R), U)`` of :func:`overshoot`: ``kappa = w_P lambda_max(W^{-1/2} Ptilde W^{-1/2}) +
    sum_j w_Q_j lambda_max(Q_j) + sum_j w_R_j lambda_max(R_j)`` and ``c = U max(1, sqrt(kappa / lambda_low))``."""
    h = np.asarray(dde.delays, dtype=float)
    if not delay_dependent:
        integral = h if mu == 0 else -np.expm1(-2 * mu * h) / (2 * mu)
        return (1 + (float(np.sum(integral / h)) if moments else 0.0), integral, np.zeros(0)), 1.0
    growth, slope = _transient(dde, mu)
    return (1.0 + (dde.k if moments else 0), h, h**3 * slope**2 / 2), growth


def _transient(dde: LureDDE, mu: float) -> tuple[float, float]:
    """``(U, D)``: ``|z| <= U ||x_0||_c`` and ``|z'| <= D U ||x_0||_c`` on ``[0, r]`` for ``z = e^{mu t} x``.

    ``z' = M_0 z + sum_j M_j z(t - h_j)`` with ``M_0 = A_0 + mu I + E S C_0``, ``M_j = e^{mu h_j} (A_j + E S C_j)``
    and ``S = S_mid + Delta`` anywhere in the sector box (``|Delta_i| <= rad_i``, also time-varying), so
    ``D^+ |z| <= m_0 |z| + sum_j beta_j |z(t - h_j)|`` with the logarithmic norm ``m_0 = mu + lambda_max(sym(A_0 +
    E S_mid C_0)) + ||E diag(rad)|| ||C_0||`` and ``beta_j = e^{mu h_j} (||A_j + E S_mid C_j|| + ||E diag(rad)||
    ||C_j||)``. On each step of length ``delta = min h_j`` the delayed values are bounded by the bound so far, so
    ``|z|`` grows at most by ``max(1, e^{m_0 delta} + sum_j beta_j (e^{m_0 delta} - 1) / m_0)`` a step
    (comparison with the scalar ODE), over ``ceil(r / delta)`` steps; ``D = ||M_0||_box + sum_j beta_j``.
    """
    h = np.asarray(dde.delays, dtype=float)
    mid, rad = (dde.sector_min + dde.sector_max) / 2, (dde.sector_max - dde.sector_min) / 2
    M = dde.A + np.einsum("ni,i,jim->jnm", dde.E, mid, dde.C)
    er = float(np.linalg.norm(dde.E * rad, 2)) if dde.r else 0.0
    cn = np.array([np.linalg.norm(c, 2) if c.size else 0.0 for c in dde.C])
    m0 = mu + float(np.linalg.eigvalsh((M[0] + M[0].T) / 2)[-1]) + er * cn[0]
    beta = sum(
        math.exp(mu * hj) * (float(np.linalg.norm(m, 2)) + er * c) for hj, m, c in zip(h, M[1:], cn[1:], strict=True)
    )
    nu0 = float(np.linalg.norm(M[0] + mu * np.eye(dde.n), 2)) + er * cn[0]
    delta = float(h.min())
    grow = math.expm1(min(m0 * delta, 700.0))
    step = 1 + grow + beta * (grow / m0 if m0 != 0 else delta)
    return max(1.0, step) ** math.ceil(float(h.max()) / delta - 1e-12), nu0 + beta


# --------------------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------------------


def _functional(method: object, delay_dependent: bool, order: int | None) -> Functional:
    """The functional of the arguments: ``order`` given or ``delay_dependent`` make it delay-dependent."""
    if method not in ("krasovskii", "halanay"):
        raise InputError("method", method, "must be 'krasovskii' or 'halanay'", "pick one")
    if method == "halanay":
        if delay_dependent:
            raise InputError(
                "delay_dependent",
                delay_dependent,
                "applies to the Krasovskii functional only",
                "use method='krasovskii' or delay_dependent=False",
            )
        return Functional("halanay", order)
    return Functional("krasovskii", DEFAULT_ORDER if order is None and delay_dependent else order)


def _solvers(
    solver: str, solver_options: Mapping[str, Any] | None, size: int, fallback: bool
) -> tuple[tuple[str, ...], dict[str, Any]]:
    """The solvers in order (``"auto"`` resolved by the LMI's size, :data:`_AUTO_IPM_SIZE`) and the options."""
    choices = ("auto",) + SOLVERS
    if not isinstance(solver, str) or solver not in choices:
        raise InputError("solver", solver, f"must be one of {choices}", f"pass one of {choices}")
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise InputError("solver_options", solver_options, "must be a mapping", "pass e.g. {'max_iter': 100}")
    if solver == "auto":
        solver = "IPM" if size >= _AUTO_IPM_SIZE else "CLARABEL"
    return solver_order(solver, SOLVERS, fallback), dict(solver_options or {})


def _lmi(
    dde: LureDDE, functional: Functional, solver: str, options: Mapping[str, Any] | None, fallback: bool
) -> RateLmi:
    size = dde.n * (1 + dde.k + dde.k * functional.moments) + int(np.sum(dde.sector_max > dde.sector_min))
    solvers, opts = _solvers(solver, options, size, fallback)
    return RateLmi(dde, functional, solvers, opts)


def _run_search(lmis: list[RateLmi], ceiling: float, rtol: float) -> SearchResult:
    """The rate search on one probe per LMI (two run concurrently where the solver releases the GIL)."""
    probes: list[Probe] = [
        krasovskii_probe(lmi) if lmi.functional.method == "krasovskii" else HalanayProbe(lmi) for lmi in lmis
    ]
    threads = len(lmis) if lmis[0].solvers[0] in _THREADED else 1  # the IPM holds the GIL most of the time
    with warnings.catch_warnings(), ThreadPoolExecutor(threads) as pool:
        warnings.simplefilter("ignore")  # the statuses say what the solvers' warnings would
        return search_rate(probes, ceiling, rtol, pool)


def _certificate(
    dde: LureDDE,
    functional: Functional,
    rates: LinearisationRates | None,
    rtol: float,
    solver: str,
    fallback: bool,
    solver_options: Mapping[str, Any] | None,
    search: Search,
    minimise_c: bool | None,
) -> StabilityCertificate:
    if not isinstance(dde, LureDDE):
        raise InputError("dde", dde, "must be a LureDDE", "build it with closed_loop_dde or observer_error_dde")
    rtol = positive("rtol", rtol)
    if search not in ("interpolate", "bisection"):
        raise InputError("search", search, "must be 'interpolate' or 'bisection'", "pick one")
    if functional.order is not None and not dde.k:
        functional = Functional("krasovskii")  # no delay: the delay-dependent terms are void
    start = time.perf_counter()
    lmis = [_lmi(dde, functional, solver, solver_options, fallback) for _ in range(1 if search == "bisection" else 2)]
    rates = linearisation_rates(dde) if rates is None else rates
    if rates.ceiling <= 0:
        found = SearchResult(0.0, None, "not run", 0)
        why = f"the frozen slope class contains a system that is not exponentially stable (rate {rates.ceiling:.6g})"
    else:
        found = _run_search(lmis, rates.ceiling, rtol)
        why = (
            f"no probed rate in (0, {rates.ceiling:.6g}) was certified: the LMI's maximised margin was not positive "
            f"or its solution failed the numpy re-check ({found.status})"
        )
    sol, note = found.solution, ""

    def record() -> SearchRecord:
        return SearchRecord(found.status, sum(lmi.solves for lmi in lmis), found.rounds, time.perf_counter() - start)

    if sol is None:
        return StabilityCertificate(dde, functional, "inconclusive", 0.0, math.inf, rates, record(), message=why)
    if functional.method == "krasovskii":
        rate, hcert = found.rate, None
        small = functional.order is not None and lmis[0].size < _AUTO_IPM_SIZE  # where Clarabel is fast
        if small if minimise_c is None else minimise_c:
            sol, c, note = _least_overshoot(lmis[0], sol, rate)
        else:
            c = overshoot(dde, sol, rate)
    else:
        lam, window, b = 2 * found.rate, max(dde.delays, default=0.0), float(sol.params[1] ** 2) if dde.k else 0.0
        hcert = halanay_certificate(lam + dde.k * b * math.exp(lam * window), dde.k * b, window)
        ev = np.linalg.eigvalsh(sol.P)
        rate, c = hcert.norm_rate, math.sqrt(ev[-1] / ev[0])
    message = f"{functional.name} certificate re-checked in numpy{note}"
    return StabilityCertificate(dde, functional, "holds", rate, c, rates, record(), sol, hcert, message)


def krasovskii_certificate(
    dde: LureDDE,
    *,
    rates: LinearisationRates | None = None,
    rtol: float = 1e-3,
    solver: str = "auto",
    fallback: bool = True,
    solver_options: Mapping[str, Any] | None = None,
    delay_dependent: bool = False,
    order: int | None = None,
    search: Search = "interpolate",
    minimise_c: bool | None = None,
) -> StabilityCertificate:
    """Largest certified rate ``mu`` of a Lyapunov-Krasovskii functional of ``z = e^{mu t} x`` (:mod:`.lmi`).

    The largest certified ``mu`` in ``(0, rates.ceiling)`` is searched to a bracket of ``rtol * rates.ceiling``
    (:func:`~.search.search_rate`); ``c`` is :func:`overshoot`'s.

    Parameters
    ----------
    dde : LureDDE
        From :func:`~.lure.closed_loop_dde` (Assumption 1), :func:`~.lure.observer_error_dde` (Assumption 2) or
        :func:`~.lure.linear_dde`.
    rates : LinearisationRates, optional
        Precomputed :func:`~.rates.linearisation_rates`.
    rtol : float
        Relative tolerance of the search: ``rate`` is certified and ``rate + rtol * rates.ceiling`` is not
        (or is the ceiling).
    solver : {"auto", "IPM", "CLARABEL", "SCS"}
        Primary solver: ``"IPM"`` the dedicated interior-point method (:mod:`.conic`), ``"CLARABEL"`` and
        ``"SCS"`` through cvxpy; ``"auto"`` takes the IPM for LMIs of size 18 and more (the length of
        ``zeta``, :mod:`.lmi`) and Clarabel for smaller ones, where it is faster. ``fallback`` retries with the
        others, in the order of ``("IPM", "CLARABEL", "SCS")``, when the status is not ``optimal``.
    solver_options : mapping, optional
        Keyword options for the primary solver.
    delay_dependent : bool
        Use the delay-dependent functional (with the double integrals of ``z'^T R_j z'``) of order ``order``, or
        :data:`DEFAULT_ORDER` when ``order`` is None. It certifies more where the delayed terms stabilise (e.g.
        ``x' = -a x + b x(t - tau)`` with ``b < 0``); ``c`` then carries the transient of :func:`overshoot`
        because ``V(0)`` involves ``x'`` on the initial segment.
    order : int, optional
        The order ``N`` of the Bessel-Legendre inequality: 0 Jensen, 1 Wirtinger, ``N >= 2`` (up to 8) the
        hierarchy of Seuret & Gouaisbaut; giving it makes the functional delay-dependent. The LMI has size
        ``n (1 + k (N + 1)) + r``.
    search : {"interpolate", "bisection"}
        How the rate is searched (:func:`~.search.search_rate`): two concurrent solves a round placed by
        interpolation of the LMI's margin (4-5 rounds measured), or one solve a round by bisection (10 rounds for
        ``rtol = 1e-3``). Same guarantee; the rates agree to ``rtol * rates.ceiling``.
    minimise_c : bool, optional
        After the search, minimise the bound on ``c`` among the certificates at the certified rate (one more solve,
        by Clarabel through cvxpy: :func:`_least_overshoot`). By default only for the delay-dependent functionals
        with LMIs smaller than 18, where Clarabel is fast: it made ``c`` 1.1 to 2 times smaller on the classical
        benchmark and the pendulum loop (the delay-independent ``c`` of the pendulum loop went from 3.596 to 3.592
        only), and Clarabel took 40 times an IPM solve on the size-54 Wirtinger LMI of an n = 10 system
        (``benchmarks/bench_certificates.py``).
    """
    functional = _functional("krasovskii", delay_dependent, order)
    return _certificate(dde, functional, rates, rtol, solver, fallback, solver_options, search, minimise_c)


def halanay_lmi_certificate(
    dde: LureDDE,
    *,
    rates: LinearisationRates | None = None,
    rtol: float = 1e-3,
    solver: str = "auto",
    fallback: bool = True,
    solver_options: Mapping[str, Any] | None = None,
    search: Search = "interpolate",
) -> StabilityCertificate:
    """Largest certified Halanay rate of a single quadratic ``V = x^T P x`` (Lemma 1, module docstring).

    For a target norm rate ``rho`` the LMI is tried with ``a = 2 rho + k b e^{2 rho r}`` and ``b`` maximising its
    margin (:class:`~.search.HalanayProbe`), so that the root of ``lambda + k b e^{lambda r} = a`` is
    ``lambda = 2 rho``; the reported rate is :func:`~.halanay.halanay_certificate`'s (never above the root).
    Arguments as in :func:`krasovskii_certificate`.
    """
    return _certificate(dde, Functional("halanay"), rates, rtol, solver, fallback, solver_options, search, False)


def stability_certificate(
    dde: LureDDE,
    method: Method = "krasovskii",
    *,
    rates: LinearisationRates | None = None,
    rtol: float = 1e-3,
    solver: str = "auto",
    fallback: bool = True,
    solver_options: Mapping[str, Any] | None = None,
    delay_dependent: bool = False,
    order: int | None = None,
    search: Search = "interpolate",
    minimise_c: bool | None = None,
) -> StabilityCertificate:
    """Dispatch to :func:`krasovskii_certificate` or :func:`halanay_lmi_certificate` by ``method``."""
    functional = _functional(method, delay_dependent, order)
    minimise = minimise_c if functional.method == "krasovskii" else False
    return _certificate(dde, functional, rates, rtol, solver, fallback, solver_options, search, minimise)


# --------------------------------------------------------------------------------------------------
# ISS
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class IssCertificate:
    """An ISS bound ``||x(t)|| <= c ||x_0||_c e^{-rate t} + gain sup_{[0, t]} |e|`` for the DDE driven by ``G e``.

    For Assumption 4, (s3), ``G = B K``: ``alpha(x + e) = K x + K e`` adds ``B K e`` to the closed loop (s2).

    Attributes
    ----------
    verdict : {"holds", "inconclusive"}
    rate, gain, c : float
        The bound's constants (``gain = inf``, ``c = inf`` when inconclusive).
    margin : float
        ``m = -lambda_max(Theta)`` of the re-checked Krasovskii LMI at ``rate``.
    lambda_min_P, norm_PG : float
        ``lambda_min(P)`` and ``||P G||_2`` of that certificate.
    solver_status, message : str
    """

    verdict: VerdictValue
    rate: float
    gain: float
    c: float
    margin: float
    lambda_min_P: float
    norm_PG: float
    solver_status: str
    message: str


def iss_certificate(dde: LureDDE, input_matrix: object, *, rate: float, solver: str = "auto") -> IssCertificate:
    """Certify ISS of ``dde`` with respect to an input ``e`` entering as ``x' = ... + G e``, with an explicit gain.

    One delay-independent Krasovskii LMI at ``mu = rate`` with its margin ``s`` maximised (:class:`~.lmi.RateLmi`),
    re-checked in numpy: ``xi^T Theta xi <= -m |xi|^2``. Along ``x' = ... + G e``, ``V' + 2 mu V <= -m |x|^2 +
    2 x^T P G e <= ||P G||^2 |e|^2 / m`` (Young), so ``V(t) <= e^{-2 mu t} V(0) + ||P G||^2 sup|e|^2 / (2 mu m)`` and,
    with ``lambda_min(P) |x|^2 <= V``, ``||x(t)|| <= c ||x_0||_c e^{-mu t} + gain sup|e|`` where
    ``gain = ||P G|| / sqrt(2 mu m lambda_min(P))`` and ``c`` is :func:`overshoot`'s. A rate below the largest
    certified one (e.g. half of it) leaves a margin ``m`` that makes the gain usable; at the largest, ``m`` is
    the solver's accuracy and the gain huge.

    Parameters
    ----------
    dde : LureDDE
    input_matrix : array_like, shape (n, p)
        ``G``.
    rate : float
        ``mu > 0``.
    solver : str
        As in :func:`krasovskii_certificate`.
    """
    if not isinstance(dde, LureDDE):
        raise InputError("dde", dde, "must be a LureDDE", "build it with closed_loop_dde")
    rate = positive("rate", rate)
    G = np.asarray(input_matrix, dtype=float)
    if G.ndim != 2 or G.shape[0] != dde.n or not np.all(np.isfinite(G)):
        raise InputError("input_matrix", G.shape, f"must be a finite ({dde.n}, p) matrix", "pass B @ K")
    lmi = _lmi(dde, Functional("krasovskii"), solver, None, True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the status says what the solvers' warnings would
        res = lmi.solve(lmi.params(rate))
    sol = res.solution
    if sol is None:
        why = (
            f"the Krasovskii LMI at rate {rate:.6g} was not certified: its maximised margin {res.s:.3g} is not "
            f"positive or its solution failed the numpy re-check ({res.status})"
        )
        return IssCertificate("inconclusive", rate, math.inf, math.inf, math.nan, math.nan, math.nan, res.status, why)
    m, low = -sol.lambda_max_theta, sol.lambda_min_P
    norm = float(np.linalg.norm(sol.P @ G, 2))
    gain, c = norm / math.sqrt(2 * rate * m * low), overshoot(dde, sol, rate)
    return IssCertificate(
        "holds",
        rate,
        gain,
        c,
        m,
        low,
        norm,
        res.status,
        f"||x(t)|| <= {c:.4g} ||x_0||_c e^(-{rate:.4g} t) + {gain:.4g} sup|e| (Krasovskii LMI re-checked in numpy)",
    )


# --------------------------------------------------------------------------------------------------
# The delay margin
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DelayMargin:
    """The largest certified delay of ``x' = A_0 x + A_d x(t - h)`` (:func:`certified_delay_margin`).

    Attributes
    ----------
    order : int
        The Bessel-Legendre order of the functional.
    lower : float
        The largest probed ``h`` whose LMI (at rate 0) was certified (0 when none).
    upper : float
        The smallest probed ``h`` above it that was not (``inf`` when every probe up to ``h_max`` was; 0 when
        ``A0 + Ad`` is not Hurwitz and nothing was probed).
    solution : LmiSolution or None
        The re-checked LMI at rate 0 and ``h = lower``: exponential stability with some rate (None when
        ``lower = 0``).
    certificate : StabilityCertificate or None
        :func:`krasovskii_certificate` at ``h = lower``, the explicit rate and ``c`` (``inconclusive`` when the rate
        certified there is below the search's resolution ``rtol * ceiling``, as for Jensen's functional at its
        margin; None when ``lower = 0``).
    solves : int
        SDP solves of the bisection (the certificate's not included).
    status : str
        The solvers' status at ``lower`` (or of the last probe when none was certified).
    message : str
    """

    order: int
    lower: float
    upper: float
    solution: LmiSolution | None
    certificate: StabilityCertificate | None
    solves: int
    status: str
    message: str


def certified_delay_margin(
    A0: object,
    Ad: object,
    *,
    order: int = MARGIN_ORDER,
    rtol: float = 1e-5,
    h_max: float = 1e3,
    solver: str = "auto",
    fallback: bool = True,
) -> DelayMargin:
    """The largest ``h`` for which ``x' = A0 x + Ad x(t - h)`` is certified by the functional of order ``order``.

    When ``A0 + Ad`` is not Hurwitz nothing is certified (the system is unstable for small delays: the roots are
    continuous at ``h = 0`` for retarded systems). Otherwise the LMI at rate 0 (``Theta < 0``: exponential stability
    with some rate) is solved at ``h = 1 / ||[A0 Ad]||``,
    then at doubled (or halved) delays until the bracket ``[lower, upper]`` of a certified and an uncertified delay is
    found (or ``h_max`` is certified, ``upper = inf``), then by bisection until ``upper - lower <= rtol * lower``.
    The certified delays are taken to form an interval from 0 (the bisection finds one end of certification).
    ``solution`` is the re-checked LMI at ``h = lower``, ``certificate`` :func:`krasovskii_certificate` there.

    Parameters
    ----------
    A0, Ad : array_like, shape (n, n)
    order : int
        The Bessel-Legendre order (0 Jensen, 1 Wirtinger, ...; :data:`MARGIN_ORDER` by default).
    rtol : float
        Relative width of the final bracket.
    h_max : float
        The largest delay probed.
    solver, fallback : as in :func:`krasovskii_certificate`.
    """
    functional = Functional("krasovskii", order)
    rtol, h_max = positive("rtol", rtol), positive("h_max", h_max)
    probe = _DelayProbe(A0, Ad, functional, solver, fallback)
    if np.max(np.linalg.eigvals(probe.dde.A[0] + probe.dde.A[1]).real) >= 0:
        why = "A0 + Ad is not Hurwitz: the system is unstable without delay, and so for small delays"
        return DelayMargin(order, 0.0, 0.0, None, None, 0, "not run", why)
    lower, upper = _bracket(probe, min(1.0 / probe.scale, h_max), h_max)
    while math.isfinite(upper) and lower > 0 and upper - lower > rtol * lower:
        mid = (lower + upper) / 2
        lower, upper = (mid, upper) if probe(mid) else (lower, mid)
    dde = linear_dde(A0, [(lower, Ad)]) if lower > 0 else None
    cert = None if dde is None else krasovskii_certificate(dde, order=order, solver=solver, fallback=fallback)
    what = f"{functional.name}: certified for h <= {lower:.8g}"
    what += f", not at {upper:.8g}" if math.isfinite(upper) else f" (every probe up to h_max = {h_max:g})"
    found = probe.results.get(lower)
    status = found.status if found is not None else probe.last
    solution = found.solution if found is not None else None
    return DelayMargin(order, lower, upper, solution, cert, probe.solves, status, what)


class _DelayProbe:
    """``h -> certified?`` for the LMI at rate 0 of ``x' = A0 x + Ad x(t - h)``, recording solves and statuses."""

    def __init__(self, A0: object, Ad: object, functional: Functional, solver: str, fallback: bool) -> None:
        self.dde = linear_dde(A0, [(1.0, Ad)])
        self.functional, self.solver, self.fallback = functional, solver, fallback
        self.scale = float(np.linalg.norm(np.hstack(list(self.dde.A)), 2)) or 1.0
        self.solves, self.last = 0, "not run"
        self.results: dict[float, LmiResult] = {}

    def __call__(self, h: float) -> bool:
        dde = linear_dde(self.dde.A[0], [(h, self.dde.A[1])])
        lmi = _lmi(dde, self.functional, self.solver, None, self.fallback)
        if lmi.solvers[0] == "IPM":  # the margins near the largest certified delay are about 1e-8
            lmi.options = {"refine": _REFINE}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the status says what the solvers' warnings would
            res = lmi.solve(lmi.params(0.0))
        self.solves, self.results[h], self.last = self.solves + lmi.solves, res, res.status
        return res.solution is not None


def _bracket(probe: _DelayProbe, h: float, h_max: float) -> tuple[float, float]:
    """``(certified, uncertified)`` delays by doubling up from ``h`` (or halving down to ``1e-6 h``)."""
    if probe(h):
        while h < h_max:
            nxt = min(2 * h, h_max)
            if not probe(nxt):
                return h, nxt
            h = nxt
        return h, math.inf
    floor = 1e-6 * h
    while h > floor:
        h /= 2
        if probe(h):
            return h, 2 * h
    return 0.0, h
