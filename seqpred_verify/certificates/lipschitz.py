"""Lipschitz constants of retarded vector fields in the norms of Yu & Lin, Section II.

The paper's global Lipschitz condition (Lf) reads

    ||f(phi, u) - f(psi, v)|| <= L_f (||phi - psi||_c + ||u - v||),

with ``||.||_c`` the sup norm over the history segment and Euclidean vector norms. For a field with
pointwise delays, ``f(x_t, u) = g(x(t), x(t - delta_1), ..., x(t - delta_k), u)``, any values at
the k + 1 sample points are realised by a continuous segment whose sup norm is the largest of their
norms, so the constant of (Lf) is

    L = sup ||Delta g|| / (max_j ||Delta x_j|| + sum_l ||Delta v_l||),

state blocks combined by the maximum of their norms, the additive vector arguments (``u`` for
(Lf), ``y`` for (LF')) by the sum. The variants are

* ``"full"``: state and input, eq. (Lf);
* ``"state"``: state only, uniformly in a common input, Assumption 3, eq. (Lff);
* ``"observer"``: the observer map ``F(phi, u, y)`` in state and output with a common input,
  Assumption 5, eq. (LF');
* ``"output"``: the output map ``h(x)``, plain Euclidean, eq. (Lh) (sampling only).

For a linear map ``sum_j M_j Delta x_j + sum_l N_l Delta v_l`` the constant is
``max(L_x, ||N_1||_2, ..., ||N_r||_2)`` with ``L_x = max_{||a_j|| <= 1} ||sum_j M_j a_j||``.

Three tools bound L:

* :func:`lipschitz_lower`, a sampling lower bound for any vectorised callable, with a witness pair;
* :func:`lipschitz_sdp`, a certified LipSDP upper bound (Fazlyab et al., 2019) for the structured
  (Lur'e) form ``A[0] x + sum_j A[j] x(t - delta_j) + B u + E phi(C[0] x + sum_j C[j] x(t -
  delta_j))`` with elementwise slopes of ``phi_i`` in ``[alpha_i, beta_i]``;
* :func:`lipschitz_exact_linear` and :func:`lipschitz_exact_structured`, exact values (with a
  numpy-checked certificate) for linear maps and, by the 2**r slope vertices, for the Lur'e form.

:func:`lipschitz_bounds` combines them. The structured bounds hold for the whole class of
nonlinearities with the given slope bounds, which is what (Lf) must hold for when only those bounds
are known.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from .._validate import as_array, positive, positive_int
from ..errors import InputError
from ..verdict import Check, VerdictValue
from .conic import solve_barrier
from .sdp import first_optimal, solver_order

__all__ = [
    "VARIANTS",
    "LipschitzBound",
    "lipschitz_lower",
    "lipschitz_sdp",
    "lipschitz_exact_linear",
    "lipschitz_exact_structured",
    "lipschitz_bounds",
    "structured_map",
]

VARIANTS = ("full", "state", "observer", "output")
_SDP_VARIANTS = ("full", "state", "observer")
_SOLVERS = ("CLARABEL", "SCS", "BARRIER")
_LABEL = {"full": "(Lf)", "state": "(Lff)", "observer": "(LF')", "output": "(Lh)", "linear": "linear map"}
_EXACT_RTOL = 1e-9  # lower and upper must agree to this relative tolerance for "exact"
_VIOLATION_RTOL = 1e-9  # a claim is violated only when it is below the witnessed ratio by this much
_HOLDS_RTOL = 1e-12  # certificates carry safety margins of this order; a claim within them holds
_ROUNDING = 8 * np.finfo(float).eps  # discount of a difference of two evaluations of f
_LMI_MARGIN = 1e-9  # required smallest eigenvalue of the normalised LMI in the numpy re-check
_KKT_MARGIN = 1e-13  # margin of the eigenvalue re-check of a KKT certificate (normalised data)


@dataclass(frozen=True)
class LipschitzBound:
    """A bracket ``lower <= L <= upper`` on a Lipschitz constant, with its evidence.

    Attributes
    ----------
    lower : float
        A lower bound, attained (up to rounding) by ``witness``.
    upper : float
        An upper bound; ``inf`` when none was certified.
    gap : float
        ``upper / lower - 1`` (0 when both are 0, ``inf`` when only ``lower`` is 0).
    witness : Mapping or None
        What attains ``lower``: ``kind="pair"`` holds two argument sets ``first`` and ``second``
        (keys ``x``, ``xd``, ``u``, ``y``) and their difference ``ratio``; ``kind="direction"``
        holds unit block directions ``dx`` of shape ``(k + 1, n)`` (or an index ``extra`` of the
        dominating additive argument) and, for the structured form, the slope vector ``s``.
    multipliers : Mapping or None
        The LMI multipliers behind ``upper`` (``lambda`` per state block in the original scale,
        ``sum(lambda) = L_x**2``; ``t`` per nonlinearity; the normalisation ``scale``).
    solver_status : str
        The SDP solver status (``"not run"`` when no SDP was solved).
    certified : bool
        True when ``upper`` rests on an LMI or KKT certificate re-checked in numpy.
    verdict : {"holds", "inconclusive"}
        Verdict on the statement "L <= upper": ``holds`` only when certified.
    variant : str
        ``"full"``, ``"state"``, ``"observer"``, ``"output"`` or ``"linear"``.
    message : str
        A sentence describing the result.
    exact : bool
        True when ``lower`` and ``upper`` agree to a relative 1e-9 and ``upper`` is certified.
    """

    lower: float
    upper: float
    gap: float
    witness: Mapping[str, Any] | None
    multipliers: Mapping[str, Any] | None
    solver_status: str
    certified: bool
    verdict: VerdictValue
    variant: str
    message: str
    exact: bool = False

    def to_check(self, id: str, claimed: float | None = None) -> Check:
        """Return the verdict on a claimed Lipschitz constant as a :class:`~seqpred_verify.verdict.Check`.

        Parameters
        ----------
        id : str
            Identifier of the check, e.g. ``"lipschitz.f"``.
        claimed : float, optional
            The claimed constant (e.g. the paper's ``L_f = 1``). ``violated`` when it is below the
            witnessed ``lower`` by more than a relative 1e-9 (the witness is the counterexample),
            ``holds`` when it is at least the certified ``upper`` (to a relative 1e-12, the size of
            the safety margins built into the certificates), ``inconclusive`` otherwise.
            Without a claim the check states that ``L <= upper``.
        """
        label = _LABEL.get(self.variant, self.variant)
        evidence: dict[str, Any] = {
            "variant": self.variant,
            "lower": self.lower,
            "upper": self.upper,
            "gap": self.gap,
            "certified": self.certified,
            "exact": self.exact,
            "solver_status": self.solver_status,
            "witness": self.witness,
            "multipliers": self.multipliers,
        }
        if claimed is None:
            return self._unclaimed(id, label, evidence)
        claimed = float(claimed)
        evidence["claimed"] = claimed
        if not math.isfinite(claimed):
            raise InputError("claimed", claimed, "must be a finite number", "pass the claimed constant")
        if claimed < self.lower * (1.0 - _VIOLATION_RTOL):
            evidence["counterexample"] = self.witness
            return Check(
                id,
                "violated",
                f"{label}: claimed L = {claimed:.6g} is below the witnessed ratio "
                f"{self.lower:.6g}; the witness in the evidence is a counterexample.",
                certified=True,
                margin=claimed - self.lower,
                evidence=evidence,
            )
        if self.certified and claimed >= self.upper * (1.0 - _HOLDS_RTOL):
            return Check(
                id,
                "holds",
                f"{label}: claimed L = {claimed:.6g} is at least the certified upper bound {self.upper:.6g}.",
                certified=True,
                margin=claimed - self.upper,
                evidence=evidence,
            )
        if self.certified:
            text = (
                f"claimed L = {claimed:.6g} lies between the lower bound {self.lower:.6g} and the certified upper "
                f"bound {self.upper:.6g}; tighten the bounds to decide."
            )
        else:
            text = (
                f"claimed L = {claimed:.6g} is not below the lower bound {self.lower:.6g}, but no upper bound was "
                f"certified ({self.message}); certify one (lipschitz_sdp, lipschitz_exact_structured) to decide."
            )
        return Check(
            id,
            "inconclusive",
            f"{label}: {text}",
            margin=claimed - self.upper if self.certified else None,
            evidence=evidence,
        )

    def _unclaimed(self, id: str, label: str, evidence: dict[str, Any]) -> Check:
        """:meth:`to_check` without a claim: "L <= upper" when certified."""
        if self.certified:
            return Check(
                id,
                "holds",
                f"{label}: the Lipschitz constant is at most {self.upper:.6g} "
                f"(certified; lower bound {self.lower:.6g}).",
                certified=True,
                evidence=evidence,
            )
        return Check(
            id,
            "inconclusive",
            f"{label}: no certified upper bound ({self.message}); lower bound {self.lower:.6g}.",
            evidence=evidence,
        )


def _gap(lower: float, upper: float) -> float:
    if lower > 0:
        return upper / lower - 1.0
    return 0.0 if upper == 0 else math.inf


def _bound(
    lower: float,
    upper: float,
    *,
    witness: Mapping[str, Any] | None,
    multipliers: Mapping[str, Any] | None,
    solver_status: str,
    certified: bool,
    variant: str,
    message: str,
) -> LipschitzBound:
    exact = certified and upper <= lower * (1.0 + _EXACT_RTOL) + 1e-300
    return LipschitzBound(
        lower=float(lower),
        upper=float(upper),
        gap=_gap(lower, upper),
        witness=witness,
        multipliers=multipliers,
        solver_status=solver_status,
        certified=certified,
        verdict="holds" if certified else "inconclusive",
        variant=variant,
        message=message,
        exact=bool(exact),
    )


def _nonneg_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(name, value, "must be an integer >= 0", f"pass a non-negative integer {name}")
    return int(value)


def _choice(name: str, value: object, options: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in options:
        raise InputError(name, value, f"must be one of {tuple(options)}", f"pass one of {tuple(options)}")
    return value


# --------------------------------------------------------------------------------------------------
# Sampling lower bound for any vectorised callable
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Layout:
    """Packing of the arguments of f into one flat vector z = (x, xd, u, y) per batch row."""

    variant: str
    n: int
    k: int
    p: int
    q: int
    m: int | None = None  # the width of f's output, when the caller knows it

    @property
    def nz(self) -> int:
        return self.n * (self.k + 1) + self.p + self.q

    @property
    def state_blocks(self) -> list[slice]:
        return [slice(j * self.n, (j + 1) * self.n) for j in range(self.k + 1)]

    @property
    def extra_blocks(self) -> list[slice]:
        start = self.n * (self.k + 1)
        if self.variant == "full" and self.p:
            return [slice(start, start + self.p)]
        if self.variant == "observer" and self.q:
            return [slice(start + self.p, start + self.p + self.q)]
        return []

    def free(self) -> np.ndarray:
        """Indices of z that differ between the two arguments of the pair."""
        return np.concatenate([np.arange(b.start, b.stop) for b in self.state_blocks + self.extra_blocks])

    def split(self, z: np.ndarray) -> dict[str, np.ndarray]:
        n, k, p = self.n, self.k, self.p
        s = n * (k + 1)
        return {
            "x": z[..., :n],
            "xd": z[..., n:s].reshape(z.shape[:-1] + (k, n)),
            "u": z[..., s : s + p],
            "y": z[..., s + p :],
        }

    def denominator(self, d: np.ndarray) -> np.ndarray:
        state = np.max(np.stack([np.linalg.norm(d[..., b], axis=-1) for b in self.state_blocks]), axis=0)
        return state + sum(
            (np.linalg.norm(d[..., b], axis=-1) for b in self.extra_blocks), start=np.zeros(d.shape[:-1])
        )


def _evaluate(f: Callable[..., Any], layout: _Layout, z: np.ndarray) -> np.ndarray:
    """Evaluate f on the batch z of shape (B, nz); returns (B, m) (non-finite rows become nan)."""
    a = layout.split(z)
    if layout.variant == "output":
        out = f(a["x"])
    elif layout.variant == "observer":
        out = f(a["x"], a["xd"], a["u"], a["y"])
    else:
        out = f(a["x"], a["xd"], a["u"])
    if np.iscomplexobj(out):
        raise InputError("f", f, "must return real numbers, returned complex values", "return a real numpy array")
    out = np.asarray(out, dtype=float)
    if out.ndim == 1 and out.shape[0] == z.shape[0]:
        out = out[:, None]
    if out.ndim != 2 or out.shape[0] != z.shape[0] or (layout.m is not None and out.shape[1] != layout.m):
        raise InputError(
            "f",
            f,
            f"must return an array of shape (batch, {layout.m or 'm'}) for a batch of {z.shape[0]} "
            f"argument rows, got shape {out.shape}",
            "vectorise f over the leading batch axes of its arguments",
        )
    bad = ~np.all(np.isfinite(out), axis=1)
    if np.any(bad):
        out = out.copy()
        out[bad] = np.nan
    return out


def _ratios(f: Callable[..., Any], layout: _Layout, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
    """Difference quotients of f at the pairs (z1, z2), in the norm of the variant (nan -> -inf).

    The numerator is reduced by 8 eps (|f(z1)| + |f(z2)|), the rounding error of the difference of two
    correctly rounded values, so that cancellation at tiny differences does not overstate the ratio.
    """
    out = _evaluate(f, layout, np.concatenate([z1, z2]))
    f1, f2 = out[: len(z1)], out[len(z1) :]
    rounding = _ROUNDING * (np.linalg.norm(f1, axis=1) + np.linalg.norm(f2, axis=1))
    num = np.maximum(np.linalg.norm(f2 - f1, axis=1) - rounding, 0.0)
    den = layout.denominator(z2 - z1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(den > 0, num / den, 0.0)
    return np.where(np.isfinite(ratio), ratio, -np.inf)


class _Smooth:
    """Smooth parametrisation of a pair for local maximisation of the ratio.

    theta = (z, log D, logits, directions). The difference has state blocks D w_0 b(a_j) and additive
    blocks D w_l b(c_l), with w = softmax(logits) and b(a) = tanh(|a|) a / |a| mapping onto the open
    unit ball, so its true denominator is at most D and ||Delta f|| / D is a lower bound of the true
    ratio: the optimisation never overstates. The objective is divided by ``unit`` (the best sampled
    ratio), which makes the optimisation invariant under scaling of f.
    """

    def __init__(self, f: Callable[..., Any], layout: _Layout, scale: float, unit: float) -> None:
        self.f, self.layout, self.scale, self.unit = f, layout, scale, unit
        self.blocks = layout.state_blocks + layout.extra_blocks
        self.nw = 1 + len(layout.extra_blocks)
        self.nf = sum(b.stop - b.start for b in self.blocks)
        self.dim = layout.nz + 1 + self.nw + self.nf

    def pair(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (z1, z2, D) for a batch of parameters of shape (B, dim)."""
        nz, nw = self.layout.nz, self.nw
        z = theta[:, :nz]
        big_d = np.exp(theta[:, nz])
        logits = theta[:, nz + 1 : nz + 1 + nw]
        w = np.exp(logits - logits.max(axis=1, keepdims=True))
        w /= w.sum(axis=1, keepdims=True)
        dirs = theta[:, nz + 1 + nw :]
        d = np.zeros_like(z)
        pos = 0
        for i, b in enumerate(self.blocks):
            size = b.stop - b.start
            a = dirs[:, pos : pos + size]
            pos += size
            rho = np.linalg.norm(a, axis=1, keepdims=True)
            factor = np.where(rho > 1e-8, np.tanh(rho) / np.maximum(rho, 1e-300), 1.0 - rho**2 / 3.0)
            weight = w[:, 0] if i <= self.layout.k else w[:, i - self.layout.k]
            d[:, b] = (big_d * weight)[:, None] * factor * a
        return z, z + d, big_d

    def objective(self, theta: np.ndarray) -> np.ndarray:
        z1, z2, big_d = self.pair(theta)
        out = _evaluate(self.f, self.layout, np.concatenate([z1, z2]))
        val = np.linalg.norm(out[len(z1) :] - out[: len(z1)], axis=1) / (big_d * self.unit)
        return np.where(np.isfinite(val), val, -1e300)

    def value_and_grad(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """Negative objective and its central-difference gradient, all in one batched call of f."""
        h = 1e-6 * np.maximum(np.abs(theta), self.typical)
        eye = np.diag(h)
        batch = np.concatenate([theta[None], theta + eye, theta - eye])
        vals = self.objective(batch)
        grad = (vals[1 : self.dim + 1] - vals[self.dim + 1 :]) / (2.0 * h)
        return -float(vals[0]), -grad

    @property
    def typical(self) -> np.ndarray:
        typ = np.ones(self.dim)
        typ[: self.layout.nz] = self.scale
        return typ

    def bounds(self) -> list[tuple[float, float]]:
        nz = self.layout.nz
        zb = 1e3 * self.scale
        return (
            [(-zb, zb)] * nz
            + [(math.log(1e-5 * self.scale), math.log(1e3 * self.scale))]
            + [(-30.0, 30.0)] * self.nw
            + [(-10.0, 10.0)] * self.nf
        )

    def start(self, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """Parameters reproducing (nearly) the sampled pair (z1, z2)."""
        d = z2 - z1
        norms = np.array([np.linalg.norm(d[b]) for b in self.blocks])
        k = self.layout.k
        shares = np.concatenate([[norms[: k + 1].max()], norms[k + 1 :]])
        big_d = max(float(shares.sum()), 1e-300)
        caps = np.concatenate([np.full(k + 1, shares[0]), shares[1:]])
        dirs = []
        for b, nrm, cap in zip(self.blocks, norms, caps, strict=True):
            rel = min(nrm / cap, 0.999) if cap > 0 else 0.0
            dirs.append(d[b] / nrm * math.atanh(rel) if nrm > 0 else np.zeros(b.stop - b.start))
        lo, hi = self.bounds()[self.layout.nz]
        theta = np.concatenate(
            [z1, [min(max(math.log(big_d), lo), hi)], np.log(np.maximum(shares / big_d, 1e-12)), *dirs]
        )
        return np.clip(theta, [b[0] for b in self.bounds()], [b[1] for b in self.bounds()])


def lipschitz_lower(
    f: Callable[..., Any],
    *,
    n: int,
    k: int,
    p: int = 0,
    q: int = 0,
    variant: str,
    scale: float = 1.0,
    n_samples: int = 4096,
    n_starts: int = 6,
    maxiter: int = 300,
    seed: int = 0,
    m: int | None = None,
) -> LipschitzBound:
    """Sampling lower bound of the Lipschitz constant of a vectorised map, with a witness pair.

    Random pairs are drawn at several scales (base points of magnitude ``scale * 10**[-2, 1]`` and
    exactly 0, differences of magnitude ``scale * 10**[-4, 1]``); the best ``n_starts`` pairs are
    then improved by L-BFGS-B on a smooth parametrisation whose objective never exceeds the true
    difference quotient. The reported ``lower`` is the quotient recomputed at the returned witness,
    with its numerator reduced by the rounding error of the difference (8 eps times the norms of the
    two values); it is a true lower bound when f is evaluated to within that error.

    Parameters
    ----------
    f : callable
        ``f(x, xd, u) -> (..., m)`` for ``"full"`` and ``"state"``, ``F(x, xd, u, y)`` for
        ``"observer"``, ``h(x)`` for ``"output"``; ``x`` has shape ``(..., n)``, ``xd`` shape
        ``(..., k, n)`` (the k delayed states), ``u`` ``(..., p)``, ``y`` ``(..., q)``; vectorised
        over the leading batch axis.
    n, k, p, q : int
        State dimension, number of state delays, input and output dimensions.
    variant : {"full", "state", "observer", "output"}
        The norm: (Lf) in state and input; (Lff) in the state with a common input; (LF') in state
        and ``y`` with a common input; (Lh) Euclidean in ``x`` (``k`` must then be 0).
    scale : float
        Typical magnitude of the arguments.
    n_samples, n_starts, maxiter : int
        Random pairs, local maximisations and their iteration limit.
    seed : int
        Seed of the random generator; the result is deterministic for a seed.
    m : int, optional
        The width of ``f``'s output when known (``n`` for a vector field, ``p`` for a controller, ``q`` for an
        output map): a result of another width is an :class:`InputError`, not a constant of another map.

    Returns
    -------
    LipschitzBound
        ``lower`` and its ``witness`` (``kind="pair"``); ``upper = inf``, not certified.
    """
    if not callable(f):
        raise InputError("f", f, "must be a callable", "pass the vector field as a vectorised function")
    layout = dataclasses.replace(_layout(variant, n, k, p, q), m=None if m is None else positive_int("m", m))
    scale = positive("scale", scale)
    n_samples, n_starts = positive_int("n_samples", n_samples), _nonneg_int("n_starts", n_starts)
    maxiter = positive_int("maxiter", maxiter)
    rng = np.random.default_rng(_nonneg_int("seed", seed))

    base, d = _sample_pairs(layout, rng, n_samples, scale)
    ratios = _ratios(f, layout, base, base + d)
    best_ratio, best_pair = _maximise(f, layout, scale, (base, d, ratios), n_starts, maxiter)
    if not np.isfinite(best_ratio):
        raise InputError("f", f, "returned non-finite values at every sampled pair", "check f, or pass a smaller scale")
    first, second = layout.split(best_pair[0]), layout.split(best_pair[1])
    witness = {"kind": "pair", "first": first, "second": second, "ratio": best_ratio}
    return _bound(
        best_ratio,
        math.inf,
        witness=witness,
        multipliers=None,
        solver_status="not run",
        certified=False,
        variant=layout.variant,
        message=f"sampled lower bound from {n_samples} pairs and {n_starts} local maximisations",
    )


def _layout(variant: object, n: object, k: object, p: object, q: object) -> _Layout:
    """The validated :class:`_Layout` of :func:`lipschitz_lower`'s arguments."""
    name = _choice("variant", variant, VARIANTS)
    dim = positive_int("n", n)
    kk, pp, qq = _nonneg_int("k", k), _nonneg_int("p", p), _nonneg_int("q", q)
    if name == "output" and (kk or pp):
        raise InputError(
            "k" if kk else "p",
            kk or pp,
            "must be 0 for the output map h(x) of (Lh)",
            "pass k=0 and p=0; q is the output dimension",
        )
    return _Layout(name, dim, kk, pp if name != "output" else 0, qq if name == "observer" else 0)


def _sample_pairs(
    layout: _Layout, rng: np.random.Generator, n_samples: int, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Random base points and differences at several scales (:func:`lipschitz_lower`)."""
    base = rng.standard_normal((n_samples, layout.nz)) * (scale * 10.0 ** rng.uniform(-2, 1, (n_samples, 1)))
    base[rng.random(n_samples) < 0.1] = 0.0
    free = layout.free()
    d = np.zeros_like(base)
    d[:, free] = rng.standard_normal((n_samples, free.size))
    for b in layout.state_blocks + layout.extra_blocks:  # unequal block sizes, some nearly zero
        d[:, b] *= 10.0 ** rng.uniform(-3, 0, (n_samples, 1))
    d *= scale * 10.0 ** rng.uniform(-4, 1, (n_samples, 1))
    return base, d


def _maximise(
    f: Callable[..., Any],
    layout: _Layout,
    scale: float,
    sampled: tuple[np.ndarray, np.ndarray, np.ndarray],
    n_starts: int,
    maxiter: int,
) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
    """The best ratio and pair after L-BFGS-B from the ``n_starts`` best sampled pairs ``(base, d, ratios)``."""
    base, d, ratios = sampled
    order = np.argsort(-ratios, kind="stable")
    best = int(order[0])
    best_pair = (base[best], base[best] + d[best])
    best_ratio = float(ratios[best])
    smooth = _Smooth(f, layout, scale, best_ratio if np.isfinite(best_ratio) and best_ratio > 0 else 1.0)
    bounds = smooth.bounds()
    for i in order[:n_starts]:
        if not np.isfinite(ratios[i]):
            continue
        res = minimize(
            smooth.value_and_grad,
            smooth.start(base[i], base[i] + d[i]),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": maxiter},
        )
        z1, z2, _ = smooth.pair(res.x[None])
        ratio = float(_ratios(f, layout, z1, z2)[0])
        if ratio > best_ratio:
            best_ratio, best_pair = ratio, (z1[0], z2[0])
    return best_ratio, best_pair


# --------------------------------------------------------------------------------------------------
# Structured (Lur'e) form
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Lure:
    """Validated data of f = sum_j A[j] x_j + B v + E phi(sum_j C[j] x_j), slopes in [alpha, beta]."""

    A: np.ndarray  # (k + 1, n, n)
    C: np.ndarray  # (k + 1, r, n)
    E: np.ndarray  # (n, r)
    B: np.ndarray  # (n, p)
    alpha: np.ndarray  # (r,)
    beta: np.ndarray  # (r,)

    @property
    def n(self) -> int:
        """Dimension of each state block (A[j] may be non-square for a linear map)."""
        return self.A.shape[2]

    @property
    def nb(self) -> int:
        return self.A.shape[0]

    @property
    def r(self) -> int:
        return self.E.shape[1]

    def blocks(self, s: np.ndarray) -> np.ndarray:
        """The linear blocks A[j] + E diag(s) C[j] for slope vectors s of shape (V, r): (V, k+1, n, n)."""
        return self.A[None] + np.einsum("ir,vr,jrm->vjim", self.E, s, self.C)

    def extra(self, variant: str) -> list[np.ndarray]:
        return [self.B] if variant in ("full", "observer") and self.B.shape[1] else []


def _lure(A: object, C: object, E: object, B: object, alpha: object, beta: object) -> _Lure:
    a = as_array("A", A, ndim=3, fix="pass A of shape (k + 1, n, n); A[j] multiplies x(t - delta_j)")
    nb, n = a.shape[0], a.shape[1]
    if nb < 1 or a.shape[2] != n or n < 1:
        raise InputError(
            "A",
            A,
            f"must have shape (k + 1, n, n) with n >= 1, got {a.shape}",
            "pass A[j] as square n x n matrices, A[0] for the undelayed state",
        )
    e = np.zeros((n, 0)) if E is None else as_array("E", E, ndim=2, shape=(n, None), fix="pass E of shape (n, r)")
    r = e.shape[1]
    c = (
        np.zeros((nb, 0, n))
        if C is None and r == 0
        else as_array("C", C, ndim=3, shape=(nb, r, n), fix=f"pass C of shape (k + 1, r, n) = ({nb}, {r}, {n})")
    )
    b = (
        np.zeros((n, 0))
        if B is None
        else as_array("B", B, ndim=2, shape=(n, None), fix="pass B of shape (n, p), or None")
    )
    lo = (
        np.zeros(0)
        if alpha is None and r == 0
        else as_array("alpha", alpha, ndim=1, shape=(r,), fix=f"pass {r} lower slope bounds")
    )
    hi = (
        np.zeros(0)
        if beta is None and r == 0
        else as_array("beta", beta, ndim=1, shape=(r,), fix=f"pass {r} upper slope bounds")
    )
    if np.any(lo > hi):
        raise InputError(
            "alpha",
            lo,
            f"must satisfy alpha <= beta elementwise (beta={hi.tolist()})",
            "swap the offending slope bounds",
        )
    for name, arr in (("A", a), ("C", c), ("E", e), ("B", b), ("alpha", lo), ("beta", hi)):
        _magnitude(name, arr)
    return _Lure(a, c, e, b, lo, hi)


def _magnitude(name: str, arr: np.ndarray) -> None:
    """Reject entries so large that squaring them (in the LMIs) overflows float64."""
    if arr.size and float(np.abs(arr).max()) > 1e150:
        raise InputError(
            name,
            f"max |entry| = {float(np.abs(arr).max()):.3g}",
            "must have entries <= 1e150 in magnitude (the matrix inequalities square them)",
            "rescale the system (the bounds scale linearly with f)",
        )


def structured_map(
    A: object,
    C: object,
    E: object,
    B: object,
    alpha: object,
    beta: object,
    *,
    variant: str = "full",
    phi: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Callable[..., np.ndarray]:
    """Return the vectorised map of the structured (Lur'e) form.

    ``f(x, xd, u) = A[0] x + sum_j A[j] xd[j - 1] + B u + E phi(C[0] x + sum_j C[j] xd[j - 1])``;
    for ``variant="observer"`` it is ``F(x, xd, u, y)`` with ``B y`` in place of ``B u`` (``u`` is
    unused: a common input drops out of (LF')). The default ``phi_i(v) = m_i v + rho_i sin v``,
    ``m = (alpha + beta) / 2``, ``rho = (beta - alpha) / 2``, has slopes filling ``[alpha_i,
    beta_i]``; a user ``phi`` maps ``(..., r)`` to ``(..., r)`` and must respect the slope bounds.
    """
    variant = _choice("variant", variant, _SDP_VARIANTS)
    data = _lure(A, C, E, B, alpha, beta)
    mid, rad = (data.alpha + data.beta) / 2, (data.beta - data.alpha) / 2
    if phi is not None and not callable(phi):
        raise InputError(
            "phi",
            phi,
            "must be callable (elementwise, slopes in [alpha, beta])",
            "pass a vectorised function, or None for the default",
        )
    nonlin = phi if phi is not None else (lambda v: mid * v + rad * np.sin(v))

    def core(x: np.ndarray, xd: np.ndarray, v: np.ndarray) -> np.ndarray:
        xs = np.concatenate([np.asarray(x, dtype=float)[..., None, :], np.asarray(xd, dtype=float)], axis=-2)
        out = np.einsum("jim,...jm->...i", data.A, xs)
        if data.r:
            out = out + np.asarray(nonlin(np.einsum("jrm,...jm->...r", data.C, xs))) @ data.E.T
        if data.B.shape[1]:
            out = out + np.asarray(v, dtype=float) @ data.B.T
        return out

    if variant == "observer":
        return lambda x, xd, u, y: core(x, xd, y)
    return core


def _normalise(data: _Lure) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Loop transformation and scaling of the LipSDP data.

    With m = (alpha + beta)/2 and rho = (beta - alpha)/2, Delta f = A_m dx + sum_i Ebar_i s_i v_i with
    A_m = A + E diag(m) C, Ebar = E diag(rho), s_i in [-1, 1]. Nonlinearities with rho_i = 0 (folded
    into A_m) or a zero column of Ebar or row of C are dropped. Everything is divided by
    sigma = max(||A_m||, max_i ||Ebar_i|| ||C_i||), the factors of Ebar_i and C_i are balanced.
    Returns (sigma, Ahat (n, N), Ehat (n, r'), Chat (r', N), kept indices, gamma) with
    v_hat = gamma * v on the kept nonlinearities.
    """
    n, nb = data.n, data.nb
    a_cat = np.concatenate(list(data.A), axis=1)
    c_cat = np.concatenate(list(data.C), axis=1) if data.r else np.zeros((0, nb * n))
    mid, rad = (data.alpha + data.beta) / 2, (data.beta - data.alpha) / 2
    a_m = a_cat + (data.E * mid) @ c_cat
    e_bar = data.E * rad
    e_norm, c_norm = np.linalg.norm(e_bar, axis=0), np.linalg.norm(c_cat, axis=1)
    kappa = e_norm * c_norm
    keep = np.flatnonzero(kappa > 0)
    sigma = max(float(np.linalg.norm(a_m, 2)) if a_m.size else 0.0, float(kappa.max(initial=0.0)))
    if sigma == 0:
        return 0.0, a_m, e_bar[:, keep], c_cat[keep], keep, np.zeros(keep.size)
    root = np.sqrt(kappa[keep] / sigma)
    e_hat = e_bar[:, keep] / e_norm[keep] * root
    c_hat = c_cat[keep] / c_norm[keep, None] * root[:, None]
    return sigma, a_m / sigma, e_hat, c_hat, keep, root / c_norm[keep]


def _lmi_matrix(nb: int, n: int, c_hat: np.ndarray, lam: np.ndarray, t: np.ndarray, kmat: np.ndarray) -> np.ndarray:
    """G = [[blockdiag(lam_j I) - Chat^T diag(t) Chat, 0], [0, diag(t)]] - [Ahat Ehat]^T [Ahat Ehat]."""
    big_n = nb * n
    g = -kmat.copy()
    g[:big_n, :big_n] += np.diag(np.repeat(lam, n)) - (c_hat.T * t) @ c_hat
    g[big_n:, big_n:] += np.diag(t)
    return g


def _solve_lmi(
    nb: int,
    n: int,
    a_hat: np.ndarray,
    e_hat: np.ndarray,
    c_hat: np.ndarray,
    solver: str,
    options: Mapping[str, Any],
    fallback: bool,
) -> tuple[str, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """Minimise sum(lambda) s.t. G(lambda, t) >= 0, lambda, t >= 0; returns (status, lam, t, dual)."""
    big_n, r = nb * n, e_hat.shape[1]
    mm = np.hstack([a_hat, e_hat])
    kmat = mm.T @ mm
    size = big_n + r
    basis = np.zeros((nb + r, size, size))
    for j in range(nb):
        basis[j, j * n : (j + 1) * n, j * n : (j + 1) * n] = np.eye(n)
    for i in range(r):
        basis[nb + i, :big_n, :big_n] = -np.outer(c_hat[i], c_hat[i])
        basis[nb + i, big_n + i, big_n + i] = 1.0
    cost = np.concatenate([np.ones(nb), np.zeros(r)])

    def attempt(name: str, opts: Mapping[str, Any]) -> tuple[str, tuple[np.ndarray, np.ndarray | None] | None]:
        if name != "BARRIER":
            return _cvxpy_lmi(basis, kmat, cost, name, opts)
        t0 = 2.0 * (1.0 + float(np.linalg.norm(kmat, 2)))
        c_norm2 = float(np.linalg.norm(c_hat, 2)) ** 2 if r else 0.0
        z0 = np.concatenate([np.full(nb, t0 * (1.0 + c_norm2)), np.full(r, t0)])
        sol = solve_barrier(basis, kmat, cost, z0, **opts)
        return sol.status, None if sol.z is None else (sol.z, sol.dual)

    outcome = first_optimal(solver_order(solver, _SOLVERS, fallback), attempt, options)
    if outcome.value is None:
        return outcome.status, None, None, None
    zv, dual = outcome.value
    zv = np.maximum(zv, 0.0)
    return outcome.status, zv[:nb], zv[nb:], dual


def _cvxpy_lmi(
    basis: np.ndarray, kmat: np.ndarray, cost: np.ndarray, solver: str, options: Mapping[str, Any]
) -> tuple[str, tuple[np.ndarray, np.ndarray | None] | None]:
    """min cost^T z s.t. sum_i z_i basis_i - K >= 0, z >= 0, through cvxpy: (status, (z, dual) or None)."""
    import cvxpy as cp

    z = cp.Variable(len(basis), nonneg=True)
    lmi = sum((z[i] * basis[i] for i in range(len(basis))), start=cp.Constant(-kmat))
    constraint = lmi >> 0
    problem = cp.Problem(cp.Minimize(cost @ z), [constraint])
    opts = {"eps": 1e-9, "max_iters": 100000, **options} if solver == "SCS" else dict(options)
    with warnings.catch_warnings():  # an inaccurate solve is reported through its status
        warnings.simplefilter("ignore", UserWarning)
        problem.solve(solver=solver, **opts)
    if problem.status != cp.OPTIMAL or z.value is None:
        return str(problem.status), None
    dual = None if constraint.dual_value is None else np.asarray(constraint.dual_value, dtype=float)
    return "optimal", (np.asarray(z.value, dtype=float), dual)


def _block_power(m: np.ndarray, starts: np.ndarray, iters: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """Generalised power method for max ||sum_j M_j a_j|| over unit a_j, batched.

    ``m`` (V, nb, mo, n), ``starts`` (V, S, nb, n). The update a_j <- M_j^T y / ||M_j^T y|| with
    y = sum_j M_j a_j never decreases the (convex) objective. Returns the final a and values ||y||.
    """
    a = starts / np.maximum(np.linalg.norm(starts, axis=-1, keepdims=True), 1e-300)
    val = np.zeros(a.shape[:2])
    for _ in range(iters):
        y = np.einsum("vjon,vsjn->vso", m, a)
        g = np.einsum("vjon,vso->vsjn", m, y)
        gn = np.linalg.norm(g, axis=-1, keepdims=True)
        a = np.where(gn > 1e-300, g / np.maximum(gn, 1e-300), a)
        new = np.linalg.norm(np.einsum("vjon,vsjn->vso", m, a), axis=-1)
        if np.all(new - val <= 1e-14 * np.maximum(new, 1e-300)):
            val = new
            break
        val = new
    return a, val


def _kkt_certify(m: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """KKT certificate of the block problem at unit directions a: returns (value, certified upper).

    ``m`` (V, nb, mo, n), ``a`` (V, nb, n). With y = sum_j M_j a_j the multipliers lambda_j =
    ||M_j^T y|| satisfy sum_j lambda_j = ||y||**2 at a stationary point; when blockdiag(lambda_j I)
    - M^T M >= 0 (checked by eigenvalues, after shifting lambda to clear rounding) then
    ||M dx||**2 <= sum_j lambda_j ||dx_j||**2 for every dx, so sqrt(sum_j lambda_j) is a certified
    upper bound, equal to the value when a is the global maximiser. Uncertified entries are inf.
    """
    v, nb, mo, n = m.shape
    y = np.einsum("vjon,vjn->vo", m, a)
    value = np.linalg.norm(y, axis=-1)
    lam = np.linalg.norm(np.einsum("vjon,vo->vjn", m, y), axis=-1)
    m_cat = np.moveaxis(m, 1, 2).reshape(v, mo, nb * n)
    gram = np.einsum("voi,voj->vij", m_cat, m_cat)
    scale = np.maximum(np.linalg.norm(gram, 2, axis=(1, 2)), 1e-300)
    h = np.repeat(lam, n, axis=1)[:, :, None] * np.eye(nb * n) - gram
    low = np.linalg.eigvalsh(h)[:, 0]
    shift = np.maximum(0.0, _KKT_MARGIN * scale - low)
    ok = low >= -1e-9 * scale  # a larger deficit means a is not the global maximiser
    lam_c = lam + 2.0 * shift[:, None]
    recheck = np.linalg.eigvalsh(np.repeat(lam_c, n, axis=1)[:, :, None] * np.eye(nb * n) - gram)[:, 0]
    ok &= recheck > 0
    upper = np.where(ok, np.sqrt(lam_c.sum(axis=1)) * (1.0 + 1e-15), np.inf)
    return value, upper


def _linear_blocks(m: np.ndarray, n_starts: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best lower value, its directions and a KKT-certified upper for each of V block maps (V, nb, mo, n)."""
    v, nb, mo, n = m.shape
    rng = np.random.default_rng(seed)
    m_cat = np.moveaxis(m, 1, 2).reshape(v, mo, nb * n)
    top = np.linalg.svd(m_cat)[2][:, :1, :].reshape(v, 1, nb, n)  # leading right singular vectors
    starts = np.concatenate([top, rng.standard_normal((v, n_starts, nb, n))], axis=1)
    a, val = _block_power(m, starts, iters=200)  # screen all starts, then converge the best one
    a, _ = _block_power(m, a[np.arange(v), np.argmax(val, axis=1)][:, None])
    a_best = a[:, 0]
    value, upper = _kkt_certify(m, a_best)
    return value, a_best, upper


def _linear_sdp_upper(m: np.ndarray, solver: str) -> tuple[float, str]:
    """LipSDP upper bound of one linear block map (nb, mo, n) (no nonlinearity); inf if not certified."""
    data = _Lure(
        m,
        np.zeros((m.shape[0], 0, m.shape[2])),
        np.zeros((m.shape[1], 0)),
        np.zeros((m.shape[1], 0)),
        np.zeros(0),
        np.zeros(0),
    )
    res = _sdp(data, "state", solver=solver, solver_options={}, fallback=True)
    return res.upper if res.certified else math.inf, res.solver_status


def lipschitz_exact_linear(
    M_blocks: object,
    extra_blocks: Sequence[object] = (),
    *,
    n_starts: int = 16,
    seed: int = 0,
    solver: str = "CLARABEL",
) -> LipschitzBound:
    """Lipschitz constant of a linear map in the max-of-blocks plus sum-of-extras norm.

    For ``g = sum_j M_j Delta x_j + sum_l N_l Delta v_l`` the constant is ``max(L_x, ||N_l||_2)``,
    ``L_x = max_{||a_j|| <= 1} ||sum_j M_j a_j||`` (the norm of (Lf), (Lff) or (LF') restricted to
    linear maps). One block: ``L_x`` is the spectral norm. Several blocks: a multi-start generalised
    power method gives the lower value; its KKT multipliers, re-checked by eigenvalues, certify the
    same value as upper bound when the S-procedure is lossless (always so for two blocks); otherwise
    the LipSDP bound is the upper bound and the result is a bracket (``exact=False``).

    Parameters
    ----------
    M_blocks : array_like, shape (k + 1, m, n)
        The state blocks (``A[0]`` for ``x(t)``, ``A[j]`` for ``x(t - delta_j)``).
    extra_blocks : sequence of array_like, each (m, p_l)
        Matrices of the additive arguments (``B`` for ``u`` in (Lf), the ``y`` gain in (LF')).
    n_starts : int
        Random starts of the power method (besides the leading singular vector).
    seed : int
        Seed of the starts.
    solver : {"CLARABEL", "SCS", "BARRIER"}
        SDP solver for the fallback upper bound.
    """
    m = as_array("M_blocks", M_blocks, ndim=3, fix="pass the state blocks as an array of shape (k + 1, m, n)")
    _magnitude("M_blocks", m)
    if min(m.shape) < 1:
        raise InputError(
            "M_blocks",
            M_blocks,
            f"must have non-empty shape (k + 1, m, n), got {m.shape}",
            "pass at least one block with m, n >= 1",
        )
    extras = [
        as_array(
            f"extra_blocks[{i}]",
            b,
            ndim=2,
            shape=(m.shape[1], None),
            fix=f"pass each additive matrix with {m.shape[1]} rows",
        )
        for i, b in enumerate(extra_blocks)
    ]
    solver = _choice("solver", solver, _SOLVERS)
    return _exact_from_vertices(
        m[None], extras, None, positive_int("n_starts", n_starts), _nonneg_int("seed", seed), solver, "linear"
    )


def _exact_from_vertices(
    m: np.ndarray,
    extras: list[np.ndarray],
    slopes: np.ndarray | None,
    n_starts: int,
    seed: int,
    solver: str,
    variant: str,
) -> LipschitzBound:
    """max over vertex maps m (V, nb, mo, n) of the linear constant, certified per vertex."""
    value, a_best, upper = _linear_blocks(m, n_starts, seed)
    statuses = []
    for i in np.flatnonzero(~np.isfinite(upper)):
        if m.shape[1] == 1:  # one block: the spectral norm is the constant
            upper[i] = float(np.linalg.norm(m[i, 0], 2)) * (1.0 + 1e-12)
            continue
        upper[i], status = _linear_sdp_upper(m[i], solver)
        statuses.append(status)
    best = int(np.argmax(value))
    lower_x, upper_x = float(value[best]), float(upper.max())
    witness: dict[str, Any] = {"kind": "direction", "dx": a_best[best]}
    if slopes is not None:
        witness["s"] = slopes[best]
    extra_norms = [float(np.linalg.norm(b, 2)) if b.size else 0.0 for b in extras]
    lower, upper_all = lower_x, upper_x
    if extra_norms and max(extra_norms) > lower_x:
        l_best = int(np.argmax(extra_norms))
        lower = extra_norms[l_best]
        dv = np.linalg.svd(extras[l_best])[2][0]
        witness = {"kind": "direction", "extra": l_best, "dv": dv}
    if extra_norms:
        upper_all = max(upper_x, max(extra_norms) * (1.0 + 1e-12))
    certified = bool(np.isfinite(upper_all))
    status = "; ".join(statuses) if statuses else "not run"
    how = "KKT certificate" if not statuses else "KKT certificate and LipSDP"
    return _bound(
        lower,
        upper_all,
        witness=witness,
        multipliers=None,
        solver_status=status,
        certified=certified,
        variant=variant,
        message=f"{'exact' if certified and upper_all <= lower * (1 + _EXACT_RTOL) else 'bracket'}"
        f" value over {m.shape[0]} linear map(s) ({how})",
    )


def lipschitz_exact_structured(
    A: object,
    C: object,
    E: object,
    B: object,
    alpha: object,
    beta: object,
    *,
    variant: str = "full",
    max_r: int = 10,
    n_starts: int = 16,
    seed: int = 0,
    solver: str = "CLARABEL",
) -> LipschitzBound:
    """Exact constant of the structured form over all nonlinearities with the given slope bounds.

    ``Delta f = (A + E S C) Delta x + B Delta v`` with ``S = diag(s)``, ``s_i in [alpha_i, beta_i]``.
    The norm of ``(A + E S C) dx`` is convex in ``S``, so the worst case is at one of the ``2**r``
    vertices; the value is the largest :func:`lipschitz_exact_linear` value over them (``exact`` when
    every vertex is certified to its lower value). Arguments as in :func:`lipschitz_sdp`; ``max_r``
    caps the number of nonlinearities (``2**r`` vertices).
    """
    variant = _choice("variant", variant, _SDP_VARIANTS)
    data = _lure(A, C, E, B, alpha, beta)
    max_r = _nonneg_int("max_r", max_r)
    if data.r > max_r:
        raise InputError(
            "E",
            data.E,
            f"has r={data.r} nonlinearities, more than max_r={max_r} (2**r vertices)",
            "use lipschitz_sdp for the upper bound, or raise max_r",
        )
    solver = _choice("solver", solver, _SOLVERS)
    corners = list(itertools.product(*zip(data.alpha, data.beta, strict=True)))
    slopes = np.unique(np.array(corners, dtype=float).reshape(len(corners), data.r), axis=0)
    n_starts, seed = positive_int("n_starts", n_starts), _nonneg_int("seed", seed)
    return _exact_from_vertices(data.blocks(slopes), data.extra(variant), slopes, n_starts, seed, solver, variant)


# --------------------------------------------------------------------------------------------------
# LipSDP upper bound
# --------------------------------------------------------------------------------------------------


def lipschitz_sdp(
    A: object,
    C: object,
    E: object,
    B: object,
    alpha: object,
    beta: object,
    *,
    variant: str = "full",
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    fallback: bool = True,
) -> LipschitzBound:
    """Certified LipSDP upper bound for the structured (Lur'e) form.

    With ``v = C dx`` and ``w = Delta phi`` the slope bounds give ``(w - alpha v)^T T (beta v - w)
    >= 0`` for every ``T = diag(t) >= 0``. If, for all ``dx`` and ``w``,

        ||A dx + E w||**2 <= sum_j lambda_j ||dx_j||**2 - 2 (w - alpha v)^T T (beta v - w),

    (an LMI in ``lambda, t``) then ``||Delta f|| <= sqrt(sum lambda) max_j ||dx_j||`` on the
    restricted set; the smallest ``sum lambda`` gives ``L_x``. The problem is solved after a loop
    transformation to slopes in ``[-1, 1]`` and a scaling to unit size (so the bound scales with
    ``f``), re-checked in numpy by eigenvalues with a margin (the multipliers are inflated so that
    the check passes strictly; the reported bound is the inflated one), and rescaled.
    For ``"full"`` (Lf) and ``"observer"`` (LF') the constant is ``max(L_x, ||B||_2)``.

    Parameters
    ----------
    A : array_like, shape (k + 1, n, n)
        ``A[0]`` multiplies ``x(t)``, ``A[j]`` multiplies ``x(t - delta_j)``.
    C : array_like, shape (k + 1, r, n), or None when r = 0
        Arguments of the nonlinearities.
    E : array_like, shape (n, r), or None when r = 0
        Input matrix of the nonlinearities.
    B : array_like, shape (n, p), or None
        Matrix of the additive argument: ``u`` for ``"full"``, ``y`` for ``"observer"`` (the common
        input drops out of (LF')); ignored for ``"state"``.
    alpha, beta : array_like, shape (r,)
        Slope bounds, ``alpha <= beta``.
    variant : {"full", "state", "observer"}
        The norm: (Lf), (Lff) or (LF').
    solver : {"CLARABEL", "SCS", "BARRIER"}
        Primary solver (``"BARRIER"``: a dedicated numpy log-det barrier method, several times faster).
    solver_options : mapping, optional
        Keyword options for the primary solver (e.g. ``{"max_iter": 50}``).
    fallback : bool
        Retry with the other solver when the primary one does not report ``optimal``.

    Returns
    -------
    LipschitzBound
        ``upper`` certified when the solver reported ``optimal`` and the numpy re-check passed;
        otherwise ``upper = inf`` and verdict ``inconclusive`` with the solver status. ``lower`` is
        the constant at the slope vector read off the dual solution (a valid lower bound of the
        class).
    """
    variant = _choice("variant", variant, _SDP_VARIANTS)
    data = _lure(A, C, E, B, alpha, beta)
    solver = _choice("solver", solver, _SOLVERS)
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise InputError(
            "solver_options",
            solver_options,
            "must be a mapping of solver keyword options",
            "pass e.g. {'max_iter': 100}",
        )
    return _sdp(data, variant, solver=solver, solver_options=dict(solver_options or {}), fallback=fallback)


def _sdp(
    data: _Lure, variant: str, *, solver: str, solver_options: Mapping[str, Any], fallback: bool
) -> LipschitzBound:
    n, nb = data.n, data.nb
    extras = data.extra(variant)
    b_norm = float(np.linalg.norm(extras[0], 2)) if extras else 0.0
    sigma, a_hat, e_hat, c_hat, keep, gamma = _normalise(data)
    mid, rad = (data.alpha + data.beta) / 2, (data.beta - data.alpha) / 2
    if sigma == 0:
        upper = b_norm * (1.0 + 1e-12)
        return _bound(
            b_norm,
            upper,
            witness=None,
            multipliers={"lambda": np.zeros(nb), "t": np.zeros(data.r), "scale": 0.0},
            solver_status="not run",
            certified=True,
            variant=variant,
            message="the state part of the map is zero",
        )
    status, lam, t, dual = _solve_lmi(nb, n, a_hat, e_hat, c_hat, solver, solver_options, fallback)
    if lam is None or t is None:
        return _bound(
            b_norm,
            math.inf,
            witness=None,
            multipliers=None,
            solver_status=status,
            certified=False,
            variant=variant,
            message=f"LipSDP not solved to optimality ({status})",
        )
    mm = np.hstack([a_hat, e_hat])
    kmat = mm.T @ mm
    margin = _LMI_MARGIN * max(1.0, float(np.linalg.norm(kmat, 2)))
    low = float(np.linalg.eigvalsh(_lmi_matrix(nb, n, c_hat, lam, t, kmat))[0])
    inflation = 0.0
    if low < margin:  # adding eps (1 + ||Chat||^2) to lambda and eps to t raises every eigenvalue by >= eps
        inflation = (margin - low) * (1.0 + 1e-6)
        c_norm2 = float(np.linalg.norm(c_hat, 2)) ** 2 if c_hat.size else 0.0
        lam = lam + inflation * (1.0 + c_norm2)
        t = t + inflation
        low = float(np.linalg.eigvalsh(_lmi_matrix(nb, n, c_hat, lam, t, kmat))[0])
    if not low > 0:
        return _bound(
            b_norm,
            math.inf,
            witness=None,
            multipliers=None,
            solver_status=status,
            certified=False,
            variant=variant,
            message=f"LipSDP solution failed the numpy re-check (min eigenvalue {low:.3g})",
        )
    upper_x = sigma * math.sqrt(float(lam.sum())) * (1.0 + 1e-12)
    t_orig = np.zeros(data.r)
    t_orig[keep] = sigma**2 * t * gamma**2 / (2.0 * rad[keep] ** 2)
    multipliers = {"lambda": sigma**2 * lam, "t": t_orig, "scale": sigma, "inflation": inflation, "min_eigenvalue": low}
    lower_x, witness = _dual_lower(data, dual, keep, gamma, mid, rad, nb, n)
    lower = max(lower_x, b_norm)
    if b_norm > lower_x:
        witness = {"kind": "direction", "extra": 0, "dv": np.linalg.svd(extras[0])[2][0]}
    upper = max(upper_x, b_norm * (1.0 + 1e-12))
    return _bound(
        lower,
        upper,
        witness=witness,
        multipliers=multipliers,
        solver_status=status,
        certified=True,
        variant=variant,
        message=f"LipSDP upper bound, re-checked in numpy (min eigenvalue {low:.3g})",
    )


def _dual_lower(
    data: _Lure,
    dual: np.ndarray | None,
    keep: np.ndarray,
    gamma: np.ndarray,
    mid: np.ndarray,
    rad: np.ndarray,
    nb: int,
    n: int,
    n_round: int = 32,
) -> tuple[float, dict[str, Any]]:
    """Lower bound of the class from the LMI dual solution X (randomised rounding).

    Samples (dx, w) ~ N(0, X) (and the leading eigenvector), reads the slopes s_i = w_i / v_i off each
    (clipped to the slope interval), and maximises the linear block map at each s by the power method
    started at dx. Any s in the box is realised by some nonlinearity, so the value is a lower bound.
    """
    nk = keep.size
    c_cat = np.concatenate(list(data.C), axis=1)[keep] if data.r else np.zeros((0, nb * n))
    if dual is None:
        samples = np.ones((1, nb * n + nk))
    else:
        evals, evecs = np.linalg.eigh((dual + dual.T) / 2)
        root = evecs * np.sqrt(np.maximum(evals, 0.0))
        rng = np.random.default_rng(0)
        samples = np.concatenate([evecs[:, -1:].T, rng.standard_normal((n_round, evals.size)) @ root.T])
    dx, w = samples[:, : nb * n], samples[:, nb * n :]
    v_hat = gamma * (dx @ c_cat.T)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_hat = np.where(np.abs(v_hat) > 1e-12, w / v_hat, 0.0)
    s = np.tile(mid, (len(samples), 1))
    s[:, keep] = mid[keep] + rad[keep] * np.clip(s_hat, -1.0, 1.0)
    starts = np.where(np.linalg.norm(dx, axis=1, keepdims=True) > 0, dx, 1.0).reshape(-1, 1, nb, n)
    a, val = _block_power(data.blocks(s), starts)
    best = int(np.argmax(val[:, 0]))
    return float(val[best, 0]), {"kind": "direction", "dx": a[best, 0], "s": s[best]}


# --------------------------------------------------------------------------------------------------
# Combination
# --------------------------------------------------------------------------------------------------


def lipschitz_bounds(
    A: object,
    C: object,
    E: object,
    B: object,
    alpha: object,
    beta: object,
    *,
    variant: str = "full",
    phi: Callable[[np.ndarray], np.ndarray] | None = None,
    exact: bool | None = None,
    scale: float = 1.0,
    n_samples: int = 2048,
    n_starts: int = 4,
    seed: int = 0,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
) -> LipschitzBound:
    """Bracket of the constant of (Lf), (Lff) or (LF') for the structured (Lur'e) form.

    Combines the sampled lower bound of :func:`lipschitz_lower` on the concrete map of
    :func:`structured_map` (with ``phi``, default ``m v + rho sin v``), the certified LipSDP upper
    bound of :func:`lipschitz_sdp` and, when ``exact`` (default: when ``r <= 10``), the vertex value of
    :func:`lipschitz_exact_structured`. ``lower`` is the best lower bound (its witness is a concrete
    pair when sampling attains it to 1e-6, else a slope vertex and directions, realisable by some
    nonlinearity in the class), ``upper`` the best certified upper bound.
    """
    variant = _choice("variant", variant, _SDP_VARIANTS)
    data = _lure(A, C, E, B, alpha, beta)
    f = structured_map(data.A, data.C, data.E, data.B, data.alpha, data.beta, variant=variant, phi=phi)
    q = data.B.shape[1] if variant == "observer" else 0
    p = data.B.shape[1] if variant != "observer" else 0
    sampled = lipschitz_lower(
        f,
        n=data.n,
        k=data.nb - 1,
        p=p,
        q=q,
        variant=variant,
        scale=scale,
        n_samples=n_samples,
        n_starts=n_starts,
        seed=seed,
    )
    sdp = lipschitz_sdp(
        data.A,
        data.C,
        data.E,
        data.B,
        data.alpha,
        data.beta,
        variant=variant,
        solver=solver,
        solver_options=solver_options,
    )
    results = [sampled, sdp]
    if exact if exact is not None else data.r <= 10:
        results.append(
            lipschitz_exact_structured(
                data.A, data.C, data.E, data.B, data.alpha, data.beta, variant=variant, seed=seed, solver=solver
            )
        )
    return _combine(results, variant)


def _combine(results: Sequence[LipschitzBound], variant: str) -> LipschitzBound:
    """The bracket of :func:`lipschitz_bounds` from ``(sampled, LipSDP[, vertex enumeration])``."""
    sampled, sdp = results[0], results[1]
    lower_src = max(results, key=lambda res: res.lower)
    witness = sampled.witness if sampled.lower >= lower_src.lower * (1 - 1e-6) else lower_src.witness
    certified = [res for res in results if res.certified]
    upper_src = min(certified, key=lambda res: res.upper) if certified else None
    upper = upper_src.upper if upper_src is not None else math.inf
    names = ("sampling", "LipSDP", "vertex enumeration")
    parts = ", ".join(f"{name}: [{res.lower:.6g}, {res.upper:.6g}]" for name, res in zip(names, results, strict=False))
    return _bound(
        lower_src.lower,
        upper,
        witness=witness,
        multipliers=sdp.multipliers,
        solver_status=sdp.solver_status,
        certified=upper_src is not None,
        variant=variant,
        message=f"bracket from {parts}",
    )
