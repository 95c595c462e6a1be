"""Counterexample search against the bounds on m of Theorems 1, 2 and 4, decided by the spectral abscissa.

For a linear plant the closed loop of (u)+(sq') is block triangular in ``(x, e_1, ..., e_m)``: the
stage errors form an autonomous cascade and every stage obeys the same linear DDE (the proof's (e1)):

    e' = A_0 e + sum_j A_j e(t - delta_j) - k e(t - h),     k = L_f + eps,  h = d / m.

The characteristic roots of the closed loop are those of the delay-free loop (Assumption 1) and of
this DDE. So the stage errors are exponentially stable iff its spectral abscissa is negative, and if
it is positive the closed loop has an exponentially growing solution (from nonzero predictor initial
data): the theorem's GAS claim is false for that plant. The abscissa is computed by
:func:`seqpred_verify.certificates.spectral.spectral_abscissa` (Chebyshev collocation, Newton-refined
roots with a residual check) -- an exact decision up to its verified convergence, not a simulation.

Output feedback (sqo') with a linear output ``y = H x(t - tau)`` and the Luenberger observer
``F = f + L (y - H x)``: the observer error obeys ``e_0' = (A_0 - L H) e_0 + sum_j A_j e_0(t - delta_j)``
(Assumption 2 iff this is exponentially stable) and every predictor stage obeys the DDE above with
``k = K = L_F + L_F L_h + eps`` and ``h = (d + tau) / m`` (``F(zhat_i, ..., h(zhat_i)) = f(zhat_i, ...)``);
``L_F`` is the exact constant of (LF') (state blocks ``A_0 - L H, A_j``, output gain ``L``) and
``L_h = ||H||``.

Every trial satisfies its theorem's hypotheses:

* the field is ``L``-Lipschitz in the norm of (Lf) exactly (:func:`~.linear_fields.scaled_linear_field`);
  with ``B = L I`` (so ``||B|| = L`` and (Lf) holds with ``L_f = L``) the law
  ``alpha(x) = -(A_0 + c I) x / L``, ``c = 1 + sum_j ||A_j||``, makes the delay-free loop
  ``x' = -c x + sum_j A_j x(t - delta_j)`` GES (Halanay, ``c > sum_j ||A_j||``): Assumption 1; its
  abscissa is recorded too;
* ``m`` satisfies the stated bound ((m) for Theorem 1, (m') for Theorem 2 / Corollary 1, (mo') for
  Theorem 4), computed by :func:`seqpred_verify.control.theorems.state_bounds` / ``output_bounds``; the
  trial draws ``rho in (0, 1)`` and sets ``h = rho / k^2`` (so ``k^2 d < m`` with ``d = m h``), the
  worst case of the bound being ``rho -> 1``;
* Theorem 4: the observer error is exponentially stable (checked; trials without are skipped).

The search is deterministic (seeded numpy generator): random trials, then a hill climb from the best
ones on the abscissa. Run ``python -m seqpred_verify.verify.counterexamples`` to confirm the known candidate
``A_0 = J = [[0, 1], [-1, 0]]``, ``eps = 0.1``, ``d = 1.6``, ``m = 2`` (abscissa ~ +0.065) and search.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .._validate import as_array, positive_int
from ..certificates import lipschitz_exact_linear, spectral_abscissa
from ..control.theorems import MBound, output_bounds, state_bounds
from ..errors import InputError
from ..verdict import Check, VerdictValue
from .linear_fields import LinearField, scaled_linear_field

__all__ = ["THEOREMS", "Trial", "SearchResult", "state_trial", "output_trial", "known_candidate", "search", "main"]

Theorem = Literal["1", "2", "3", "4"]
THEOREMS: tuple[Theorem, ...] = ("1", "2", "3", "4")
BoundKind = Literal["stated", "corrected"]
UNSTABLE_TOL = 1e-6
"""A trial is a counterexample when the converged abscissa exceeds this (robustly positive)."""
J = np.array([[0.0, 1.0], [-1.0, 0.0]])
_EPS_ONE = ("1", "3")  # Theorems 1 and 3 fix eps = 1
_OUTPUT = ("3", "4")


def _matrix_text(a: np.ndarray) -> str:
    return repr(np.asarray(a, dtype=float).tolist())


@dataclass(frozen=True, eq=False)
class Trial:
    """One parameter set and the exact stability decision of its predictor stage errors.

    Attributes
    ----------
    theorem : {"1", "2", "3", "4"}
    bound : MBound
        The bound ``m`` had to satisfy (stated or corrected), with its value and margin.
    field : LinearField
        ``A_0`` and the delay terms of the plant.
    H, L_obs : ndarray or None
        Output and observer gain (Theorem 4).
    lipschitz : float
        ``L_f`` (Theorems 1, 2) or ``L_F`` (Theorem 4), the exact constant.
    L_h : float
        ``||H||`` (0 for state feedback).
    eps, d, tau : float
    m : int
    gain, spacing : float
        ``k`` and ``h`` of the stage-error DDE.
    abscissa : float
        Spectral abscissa of the stage-error DDE.
    converged : bool
        Whether :func:`spectral_abscissa` verified its result.
    observer_abscissa : float or None
        Abscissa of the observer error (Theorem 4; must be < 0).
    controller_abscissa : float
        Abscissa of the delay-free loop under the Assumption 1 witness law.
    rightmost : ndarray
        Rightmost characteristic roots.
    """

    theorem: Theorem
    bound: MBound
    field: LinearField
    H: np.ndarray | None
    L_obs: np.ndarray | None
    lipschitz: float
    L_h: float
    eps: float
    d: float
    tau: float
    m: int
    gain: float
    spacing: float
    abscissa: float
    converged: bool
    observer_abscissa: float | None
    controller_abscissa: float
    rightmost: np.ndarray = dataclasses.field(repr=False)

    @property
    def valid(self) -> bool:
        """The theorem's hypotheses hold (bound met, Assumptions 1 and 2 verified)."""
        return (
            self.bound.met
            and self.controller_abscissa < 0
            and (self.observer_abscissa is None or self.observer_abscissa < 0)
        )

    @property
    def counterexample(self) -> bool:
        """Hypotheses hold but the stage errors are not exponentially stable (abscissa > tol, converged)."""
        return self.valid and self.converged and self.abscissa > UNSTABLE_TOL

    @property
    def command(self) -> str:
        """A shell command that recomputes the abscissa with the package."""
        delayed = ", ".join(f"({dl!r}, np.array({_matrix_text(A)}))" for dl, A in self.field.delayed)
        n = self.field.n
        stmt = (
            f"import numpy as np; from seqpred_verify.certificates import spectral_abscissa; "
            f"A0 = np.array({_matrix_text(self.field.A0)}); "
            f"print(spectral_abscissa(A0, [{delayed}{', ' if delayed else ''}"
            f"({self.spacing!r}, -{self.gain!r} * np.eye({n}))]).abscissa)"
        )
        return f'python -c "{stmt}"'

    def describe(self) -> str:
        """A multi-line report of the trial."""
        lines = [
            f"Theorem {self.theorem}: {self.bound.label} {self.bound.kind} bound m > {self.bound.formula} = "
            f"{self.bound.value:.6g} met by m = {self.m} (margin {self.bound.margin:.4g})",
            f"  A0 = {_matrix_text(self.field.A0)}",
        ]
        lines += [f"  A_j at delta = {dl:.6g}: {_matrix_text(A)}" for dl, A in self.field.delayed]
        if self.H is not None and self.L_obs is not None:
            lines.append(
                f"  H = {_matrix_text(self.H)}, L = {_matrix_text(self.L_obs)}, L_F = {self.lipschitz:.6g}, "
                f"L_h = {self.L_h:.6g}, observer abscissa {self.observer_abscissa:.6g}"
            )
        else:
            lines.append(f"  L_f = {self.lipschitz:.6g} (exact; complex spectrum: {self.field.complex_spectrum})")
        lines.append(
            f"  eps = {self.eps:.6g}, d = {self.d:.6g}{f', tau = {self.tau:.6g}' if self.tau else ''}, "
            f"gain k = {self.gain:.6g}, spacing h = {self.spacing:.6g}"
        )
        lines.append(
            f"  stage-error abscissa = {self.abscissa:.6g} (converged: {self.converged}); rightmost roots "
            f"{np.array2string(self.rightmost, precision=4)}; delay-free loop abscissa "
            f"{self.controller_abscissa:.4g}"
        )
        lines.append(f"  reproduce: {self.command}")
        return "\n".join(lines)

    def to_check(self) -> Check:
        """``violated`` for a counterexample, ``holds`` when stable, ``inconclusive`` when not converged."""
        verdict: VerdictValue = (
            "inconclusive"
            if not (self.converged and self.valid)
            else "violated"
            if self.abscissa > UNSTABLE_TOL
            else "holds"
            if self.abscissa < -UNSTABLE_TOL
            else "inconclusive"
        )
        return Check(
            f"theorem{self.theorem}.{self.bound.kind}.stage_errors",
            verdict,
            f"stage errors {'not ' if verdict == 'violated' else ''}exponentially stable: abscissa "
            f"{self.abscissa:.6g} with m = {self.m} > {self.bound.value:.6g} ({self.bound.label})",
            certified=self.converged,
            margin=-self.abscissa,
            evidence={
                "A0": self.field.A0,
                "delayed": [(dl, A) for dl, A in self.field.delayed],
                "H": self.H,
                "L": self.L_obs,
                "lipschitz": self.lipschitz,
                "L_h": self.L_h,
                "eps": self.eps,
                "d": self.d,
                "tau": self.tau,
                "m": self.m,
                "gain": self.gain,
                "spacing": self.spacing,
                "bound": self.bound.to_json(),
                "rightmost": [[float(r.real), float(r.imag)] for r in self.rightmost],
                "command": self.command,
            },
        )


def _abscissa(A0: np.ndarray, delayed: Sequence[tuple[float, np.ndarray]]) -> tuple[float, bool, np.ndarray]:
    res = spectral_abscissa(A0, list(delayed) or None)
    return res.abscissa, res.converged, res.rightmost


def _controller_abscissa(fld: LinearField) -> float:
    """Abscissa of x' = -c x + sum_j A_j x(t - delta_j), the delay-free loop under alpha = -(A0 + c I) x / L."""
    c = 1.0 + sum(float(np.linalg.norm(A, 2)) for _, A in fld.delayed)
    return _abscissa(-c * np.eye(fld.n), fld.delayed)[0]


def _stage_trial(
    theorem: Theorem,
    bounds: tuple[MBound, ...],
    kind: BoundKind,
    fld: LinearField,
    H: np.ndarray | None,
    L_obs: np.ndarray | None,
    lipschitz: float,
    L_h: float,
    eps: float,
    d: float,
    tau: float,
    m: int,
    gain: float,
    observer: float | None,
) -> Trial:
    h = (d + tau) / m
    a, conv, roots = _abscissa(fld.A0, [*fld.delayed, (h, -gain * np.eye(fld.n))])
    bound = next(b for b in bounds if b.kind == kind)
    return Trial(
        theorem,
        bound,
        fld,
        H,
        L_obs,
        lipschitz,
        L_h,
        eps,
        d,
        tau,
        m,
        gain,
        h,
        a,
        conv,
        observer,
        _controller_abscissa(fld),
        roots,
    )


def _count(name: str, value: object) -> int:
    """An integer >= 0 (bools and non-integers rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(name, value, "must be an integer >= 0", f"pass a non-negative integer {name}")
    return int(value)


def _check_kind(kind: object) -> BoundKind:
    if not isinstance(kind, str) or kind not in ("stated", "corrected"):
        raise InputError("bound", kind, "must be 'stated' or 'corrected'", "pick one")
    return kind  # type: ignore[return-value]


def state_trial(fld: LinearField, *, eps: float, d: float, m: int, bound: BoundKind = "stated") -> Trial:
    """Decide one state-feedback parameter set (Theorem 1 for ``eps = 1``, else Theorem 2 / Corollary 1).

    ``L_f = fld.L`` (exact by construction); the stage-error DDE is ``e' = A_0 e + sum_j A_j e(t - delta_j)
    - (L_f + eps) e(t - d/m)``.
    """
    if not isinstance(fld, LinearField):
        raise InputError("fld", fld, "must be a LinearField", "build it with scaled_linear_field(...)")
    bounds = state_bounds(fld.L, eps, d, positive_int("m", m))
    return _stage_trial(
        "1" if eps == 1.0 else "2",
        bounds,
        _check_kind(bound),
        fld,
        None,
        None,
        fld.L,
        0.0,
        eps,
        d,
        0.0,
        m,
        fld.L + eps,
        None,
    )


def output_trial(
    fld: LinearField, H: object, L_obs: object, *, eps: float, d: float, tau: float, m: int, bound: BoundKind = "stated"
) -> Trial:
    """Decide one output-feedback parameter set (Theorem 4 / Corollary 2; Theorem 3 for ``eps = 1``).

    ``L_F`` is the exact constant of (LF') of ``F = f + L_obs (y - H x)``; ``L_h = ||H||_2``.
    """
    if not isinstance(fld, LinearField):
        raise InputError("fld", fld, "must be a LinearField", "build it with scaled_linear_field(...)")
    Hm = np.atleast_2d(as_array("H", H))
    Lm = as_array("L_obs", L_obs)
    Lm = Lm.reshape(fld.n, -1) if Lm.size and Lm.size % fld.n == 0 else Lm
    if Hm.ndim != 2 or Lm.ndim != 2 or Hm.shape != (Lm.shape[1], fld.n):
        raise InputError(
            "H",
            H,
            f"must have shape (q, n) with n = {fld.n}, and L_obs shape (n, q); got {Hm.shape} and {Lm.shape}",
            "pass H (q, n) and L_obs (n, q)",
        )
    obs_blocks = np.stack([fld.A0 - Lm @ Hm] + [A for _, A in fld.delayed])
    L_F = lipschitz_exact_linear(obs_blocks, [Lm]).upper
    L_h = float(np.linalg.norm(Hm, 2))
    bounds = output_bounds(L_F, L_h, eps, d, tau, positive_int("m", m))
    observer = _abscissa(obs_blocks[0], fld.delayed)[0]
    return _stage_trial(
        "3" if eps == 1.0 else "4",
        bounds,
        _check_kind(bound),
        fld,
        Hm,
        Lm,
        L_F,
        L_h,
        eps,
        d,
        tau,
        m,
        L_F + L_F * L_h + eps,
        observer,
    )


def known_candidate() -> Trial:
    """The candidate of the brief: ``A_0 = J``, ``L_f = 1``, ``eps = 0.1``, ``d = 1.6``, ``m = 2`` (Theorem 2)."""
    return state_trial(scaled_linear_field(J, [], 1.0), eps=0.1, d=1.6, m=2)


@dataclass(frozen=True, eq=False)
class SearchResult:
    """The outcome of :func:`search`.

    Attributes
    ----------
    theorem : {"1", "2", "3", "4"}
    bound : {"stated", "corrected"}
    seed, trials, refine : int
        The budget: random trials and hill-climb steps per refined start.
    evaluated, skipped : int
        Trials decided, and trials skipped because a hypothesis failed (Theorem 4's observer).
    best : Trial
        The valid trial with the largest abscissa.
    counterexamples : tuple of Trial
        Every valid trial with a positive converged abscissa, by decreasing abscissa.
    """

    theorem: Theorem
    bound: BoundKind
    seed: int
    trials: int
    refine: int
    evaluated: int
    skipped: int
    best: Trial
    counterexamples: tuple[Trial, ...]

    @property
    def command(self) -> str:
        """The command that reruns this search."""
        return (
            f"python -m seqpred_verify.verify.counterexamples --theorem {self.theorem} --bound {self.bound} "
            f"--trials {self.trials} --refine {self.refine} --seed {self.seed}"
        )

    def to_check(self) -> Check:
        """``violated`` when a counterexample was found; otherwise ``inconclusive`` (a search cannot prove)."""
        found = len(self.counterexamples)
        return Check(
            f"theorem{self.theorem}.{self.bound}.search",
            "violated" if found else "inconclusive",
            f"{found} counterexample(s) to the {self.bound} bound of Theorem {self.theorem} in "
            f"{self.evaluated} decided trials; largest abscissa {self.best.abscissa:.6g}",
            certified=bool(found) and self.counterexamples[0].converged,
            margin=-self.best.abscissa,
            evidence={
                "command": self.command,
                "best": self.best.to_check().to_json(),
                "counterexamples": [t.to_check().to_json() for t in self.counterexamples[:5]],
            },
        )


@dataclass(frozen=True)
class _Params:
    """A point of the search space (raw, unscaled)."""

    A0: np.ndarray
    mats: tuple[np.ndarray, ...]
    deltas: tuple[float, ...]
    L: float
    eps: float
    rho: float
    m: int
    tau_share: float
    H: np.ndarray
    L_obs: np.ndarray


def _draw(rng: np.random.Generator, theorem: Theorem) -> _Params:
    n = int(rng.integers(1, 4))
    A0 = rng.standard_normal((n, n))
    if n >= 2 and rng.random() < 0.6:  # rotation-dominated: near the worst case J of a complex spectrum
        A0 = 0.3 * A0 + np.pad(J, ((0, n - 2), (0, n - 2)))
    k = int(rng.choice([0, 0, 1, 2]))
    mats = tuple(0.5 * rng.standard_normal((n, n)) for _ in range(k))
    deltas = tuple(float(v) for v in np.sort(rng.uniform(0.05, 2.0, k)))
    eps = 1.0 if theorem in _EPS_ONE else float(rng.choice([rng.uniform(0.01, 0.2), rng.uniform(0.01, 0.999)]))
    H = rng.standard_normal((1, n))
    H *= np.exp(rng.uniform(np.log(0.1), np.log(3.0))) / np.linalg.norm(H)
    # observer gain along H^T (so that A0 - L H is damped in the measured direction), with noise
    direction = H.T / np.linalg.norm(H) + 0.3 * rng.standard_normal((n, 1))
    L_obs = np.exp(rng.uniform(np.log(0.05), np.log(3.0))) * direction
    return _Params(
        A0,
        mats,
        deltas,
        float(np.exp(rng.uniform(np.log(0.05), np.log(5.0)))),
        eps,
        float(1.0 - 10.0 ** rng.uniform(-3, 0)),
        int(rng.integers(1, 5)),
        float(rng.uniform(0.1, 0.9)),
        H,
        L_obs,
    )


def _perturb(rng: np.random.Generator, p: _Params, theorem: Theorem, sigma: float) -> _Params:
    def jitter(a: np.ndarray) -> np.ndarray:
        return a + sigma * rng.standard_normal(a.shape)

    deltas = tuple(float(np.clip(dl * np.exp(sigma * rng.standard_normal()), 0.05, 3.0)) for dl in p.deltas)
    eps = 1.0 if theorem in _EPS_ONE else float(np.clip(p.eps * np.exp(sigma * rng.standard_normal()), 1e-3, 0.999))
    rho = float(np.clip(1.0 - (1.0 - p.rho) * np.exp(sigma * rng.standard_normal()), 1e-3, 1.0 - 1e-6))
    return _Params(
        jitter(p.A0),
        tuple(jitter(M) for M in p.mats),
        deltas,
        p.L,
        eps,
        rho,
        p.m,
        p.tau_share,
        jitter(p.H),
        jitter(p.L_obs),
    )


def _evaluate(p: _Params, theorem: Theorem, kind: BoundKind) -> Trial | None:
    """The trial of a point, with ``h = rho / k^2`` (stated bound) or ``rho eps / (k (L + k))`` (corrected)."""
    fld = scaled_linear_field(p.A0, list(zip(p.deltas, p.mats, strict=True)), p.L)
    if theorem in _OUTPUT:
        Lm = p.L_obs
        obs = np.stack([fld.A0 - Lm @ p.H] + [A for _, A in fld.delayed])
        L_F = lipschitz_exact_linear(obs, [Lm]).upper
        s = L_F * (1.0 + float(np.linalg.norm(p.H, 2)))
    else:
        s = fld.L
    k = s + p.eps
    h = p.rho / (k * k) if kind == "stated" else p.rho * p.eps / (k * (s + k))
    total = p.m * h
    if theorem in _OUTPUT:
        trial = output_trial(
            fld, p.H, p.L_obs, eps=p.eps, d=total * (1 - p.tau_share), tau=total * p.tau_share, m=p.m, bound=kind
        )
    else:
        trial = state_trial(fld, eps=p.eps, d=total, m=p.m, bound=kind)
    return trial if trial.valid else None


def search(
    theorem: Theorem,
    *,
    trials: int = 200,
    refine: int = 40,
    starts: int = 3,
    seed: int = 0,
    bound: BoundKind = "stated",
) -> SearchResult:
    """Search for parameter sets meeting a theorem's bound whose predictor stage errors are unstable.

    Parameters
    ----------
    theorem : {"1", "2", "3", "4"}
        Theorem 1 (eps = 1, bound (m)), Theorem 2 / Corollary 1 (eps in (0, 1), (m')), Theorem 3 (linear
        output and Luenberger observer, eps = 1, (mo)) or Theorem 4 / Corollary 2 (eps in (0, 1), (mo')).
    trials : int
        Random trials.
    refine, starts : int
        Hill-climb steps from each of the ``starts`` best trials (abscissa ascent, shrinking steps).
    seed : int
        Seed of the numpy generator; the result is a function of the arguments.
    bound : {"stated", "corrected"}
        Which bound ``m`` must satisfy (:mod:`seqpred_verify.control.theorems`).
    """
    if not isinstance(theorem, str) or theorem not in THEOREMS:
        raise InputError("theorem", theorem, f"must be one of {THEOREMS}", "pick '1', '2', '3' or '4'")
    kind = _check_kind(bound)
    trials, starts = positive_int("trials", trials), positive_int("starts", starts)
    refine, seed = _count("refine", refine), _count("seed", seed)
    rng = np.random.default_rng(seed)
    found: list[tuple[_Params, Trial]] = []
    skipped = 0
    for _ in range(trials):
        p = _draw(rng, theorem)
        trial = _evaluate(p, theorem, kind)
        if trial is None:
            skipped += 1
            continue
        found.append((p, trial))
    if not found:
        raise InputError("trials", trials, f"gave no trial meeting the hypotheses of Theorem {theorem}", "raise trials")
    ranked = sorted(found, key=lambda pt: -pt[1].abscissa)
    for p, trial in ranked[:starts]:
        sigma = 0.2
        for _ in range(refine):
            q = _perturb(rng, p, theorem, sigma)
            cand = _evaluate(q, theorem, kind)
            if cand is None:
                skipped += 1
                continue
            found.append((q, cand))
            if cand.converged and cand.abscissa > trial.abscissa:
                p, trial = q, cand
            else:
                sigma = max(0.7 * sigma, 0.01)
    decided = [t for _, t in found if t.converged]
    counter = tuple(sorted((t for t in decided if t.counterexample), key=lambda t: -t.abscissa))
    best = max(decided or [t for _, t in found], key=lambda t: t.abscissa)
    return SearchResult(theorem, kind, seed, trials, refine, len(found), skipped, best, counter)


def main(argv: Sequence[str] | None = None) -> list[SearchResult]:
    """Command line: confirm the known candidate, then search; prints every counterexample found."""
    parser = argparse.ArgumentParser(
        prog="python -m seqpred_verify.verify.counterexamples",
        description=__doc__.split("\n")[0].rstrip(".")
        + ". Confirms the known candidate (Theorem 2, A0 = J), then searches each theorem's hypotheses for "
        "linear plants whose stage errors grow (spectral abscissa > 0).",
        epilog="exit codes: 0 when the search ran, whatever it found (counterexamples are its output, not a "
        "failure: the stated bounds of Theorems 2 and 4 are refuted); 2 for bad usage.",
    )
    parser.add_argument(
        "--theorem",
        choices=[*THEOREMS, "all"],
        default="all",
        help="the theorem whose bound on m is searched (default: all)",
    )
    parser.add_argument(
        "--bound",
        choices=["stated", "corrected"],
        default="stated",
        help="which bound the trials satisfy: as printed, or as corrected (default: stated)",
    )
    parser.add_argument("--trials", type=int, default=200, help="random trials per theorem (default: 200)")
    parser.add_argument("--refine", type=int, default=40, help="hill-climbing steps from the best trials (default: 40)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random trials (default: 0)")
    parser.add_argument("--show", type=int, default=3, help="counterexamples printed per theorem (default: 3)")
    args = parser.parse_args(argv)
    cand = known_candidate()
    print("Known candidate (Theorem 2, A0 = J):")
    print(cand.describe())
    print(f"  -> {'COUNTEREXAMPLE' if cand.counterexample else 'not a counterexample'}\n")
    results = []
    for thm in THEOREMS if args.theorem == "all" else (args.theorem,):
        res = search(thm, trials=args.trials, refine=args.refine, seed=args.seed, bound=args.bound)
        results.append(res)
        print(
            f"Theorem {thm}, {args.bound} bound: {len(res.counterexamples)} counterexample(s) in {res.evaluated} "
            f"decided trials ({res.skipped} skipped); largest abscissa {res.best.abscissa:.6g}"
        )
        print(f"  rerun: {res.command}")
        for t in res.counterexamples[: max(args.show, 0)]:
            print(t.describe())
        if not res.counterexamples:
            print("  best trial:\n" + "\n".join("  " + line for line in res.best.describe().splitlines()))
        print()
    return results


if __name__ == "__main__":
    main()
