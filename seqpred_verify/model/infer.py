"""Recover the structured (Lur'e) form of a plain :class:`~seqpred_verify.model.system.RetardedSystem` by probing.

The certificates (LipSDP bounds on (Lf), the Lyapunov-Krasovskii certificates of Assumptions 1, 2 and 4) need
``f = A_0 x + sum_j A_j x(t - delta_j) + B u + E phi(C_0 x + sum_j C_j x(t - delta_j))`` and ``y = H x``
(:func:`~seqpred_verify.model.system.lure_system`); a system given only as a function ``f`` gets
"inconclusive" for them. :func:`infer_lure` looks for that form:

1. ``B``: ``f(0, 0, e_i) - f(0, 0, 0)``; ``u`` must enter linearly (checked on random samples);
2. the linear part ``G`` at the origin (central differences in ``v = (x, x(t - delta_1), ...)``) and the
   residual ``g(v) = f(v, 0) - G v``;
3. every component ``g_k`` that is not zero must be a ridge function ``a psi(b c.v)`` of one direction ``c``:
   its gradients at random points must be parallel (rank 1), and along ``c`` it must match
   ``a (phi(b w) - phi'(0) b w)`` for one of the candidate nonlinearities (fitted ``a``, ``b``);
4. channels with the same ``phi`` and ``C`` row are merged into one column of ``E``; the linear part is then
   refitted by least squares, ``A v = f(v, 0) - E phi(C v)``;
5. the recovered ``f`` is compared with the user's on fresh random samples at three scales (and ``h`` with
   ``H x``).

This is identification by sampling, **not a proof** that ``f`` has the form: ``LureInference.max_error`` is
the largest mismatch seen on ``LureInference.samples`` points. Where the form is not found, ``reasons`` says
which step failed, for which component, with the numbers. The recovered system keeps the user's ``f`` and
``h`` (simulations use them) and carries the structure for the certificates; to rely on it, adopt it
explicitly (``LureInference.code`` is the equivalent :func:`lure_system` call).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ..errors import InputError, SeqpredError
from .system import SAT, SIN, TANH, LureStructure, Nonlinearity, RetardedSystem

__all__ = ["LureInference", "infer_lure"]

_SCALES = (0.3, 1.0, 3.0)
_STEP = 1e-5  # central differences of the linear part and the gradients
_RANK_TOL = 1e-4  # second singular value of the gradients / the first, below which they are parallel
_BUILTIN = {id(SIN): "SIN", id(TANH): "TANH", id(SAT): "SAT"}


@dataclass(frozen=True, eq=False)
class LureInference:
    """The outcome of :func:`infer_lure`.

    Attributes
    ----------
    found : bool
        The structured form was found and matches ``f`` (and ``h``) on every sample.
    system : RetardedSystem or None
        The user's system (its own ``f`` and ``h``, names and units) with the recovered structure attached.
    structure : LureStructure or None
    reasons : tuple of str
        Why the form was not found (empty when found); also notes such as a nonlinear output map.
    max_error : float
        Largest ``|f_recovered - f|`` (relative to ``1 + max |f|``) over the validation samples.
    samples : int
        Validation samples.
    code : str
        The equivalent ``lure_system(...)`` call (empty when not found).
    """

    found: bool
    system: RetardedSystem | None
    structure: LureStructure | None
    reasons: tuple[str, ...]
    max_error: float
    samples: int
    code: str

    def summary(self) -> str:
        """One paragraph: what was found and on what evidence, or why not."""
        if self.found:
            s = self.structure
            assert s is not None
            phis = f"{s.E.shape[1]} nonlinearity channel(s) ({', '.join(p.name for p in s.phi)})" if s.phi else "linear"
            return (
                f"recovered the Lur'e form by probing: {phis}; it matches f "
                f"on {self.samples} random samples (max relative error {self.max_error:.2g}). Sampled, not a "
                "proof: adopt it explicitly with the lure_system(...) call below."
            )
        return "no Lur'e form recovered: " + "; ".join(self.reasons)


def _batch(f: object, x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.asarray(f(x, xd, u), dtype=float)  # type: ignore[operator]


def _split(v: np.ndarray, n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    return v[:, :n], v[:, n:].reshape(v.shape[0], k, n)


def _samples(rng: np.random.Generator, count: int, dim: int) -> np.ndarray:
    return np.concatenate([scale * rng.standard_normal((count, dim)) for scale in _SCALES])


def _fit_ridge(w: np.ndarray, rho: np.ndarray, phi: Nonlinearity) -> tuple[float, float, float]:
    """Best ``a (phi(b w) - phi'(0) b w)`` for ``rho(w)``: returns ``(a, b, relative residual)``."""
    slope0 = float((phi(np.array([1e-6])) - phi(np.array([-1e-6])))[0] / 2e-6)

    def shape(b: float) -> np.ndarray:
        return np.asarray(phi(b * w), dtype=float) - slope0 * b * w

    def cost(logb: float) -> float:
        psi = shape(float(np.exp(logb)))
        den = float(psi @ psi)
        if den <= 1e-300:
            return float(rho @ rho)
        return float(rho @ rho - (psi @ rho) ** 2 / den)

    grid = np.linspace(np.log(1e-2), np.log(1e2), 81)
    start = grid[int(np.argmin([cost(g) for g in grid]))]
    res = scipy.optimize.minimize_scalar(
        cost, bounds=(start - 0.1, start + 0.1), method="bounded", options={"xatol": 1e-14}
    )
    b = float(np.exp(res.x))
    psi = shape(b)
    den = float(psi @ psi)
    a = float(psi @ rho) / den if den > 0 else 0.0
    resid = float(np.sqrt(max(cost(float(res.x)), 0.0) / max(float(rho @ rho), 1e-300)))
    return a, b, resid


def _code(system: RetardedSystem, s: LureStructure) -> str:
    """The ``lure_system(...)`` call that builds ``s`` (zero matrices left out where the form allows)."""

    def mat(a: np.ndarray) -> str:
        return repr((np.round(a, 12) + 0.0).tolist())

    def nonzero(a: np.ndarray) -> bool:
        return bool(np.any(np.round(a, 12)))

    parts = [f"A0={mat(s.A[0])}", f"B={mat(s.B)}"]
    linear = [
        f"{d!r}: {mat(s.A[j + 1])}"
        for j, d in enumerate(system.delays)
        if nonzero(s.A[j + 1]) or not (s.phi and nonzero(s.C[j + 1]))
    ]
    if linear:
        parts.append("delayed={" + ", ".join(linear) + "}")
    if s.phi:
        parts.append(f"E={mat(s.E)}")
        if nonzero(s.C[0]):
            parts.append(f"C0={mat(s.C[0])}")
        delayed = [f"{d!r}: {mat(s.C[j + 1])}" for j, d in enumerate(system.delays) if nonzero(s.C[j + 1])]
        if delayed:
            parts.append("C_delayed={" + ", ".join(delayed) + "}")
        parts.append("phi=[" + ", ".join(_BUILTIN.get(id(p), repr(p.name)) for p in s.phi) + "]")
    if s.H is not None:
        parts.append(f"H={mat(s.H)}")
    parts.append(f"name={system.name!r}")
    plain = RetardedSystem(f=system.f, n=system.n, p=system.p, delays=system.delays, h=system.h, q=system.q)
    for what in ("state", "input", "output"):
        for field in ("names", "units"):
            value = tuple(getattr(system, f"{what}_{field}"))
            if value != tuple(getattr(plain, f"{what}_{field}")):
                parts.append(f"{what}_{field}={value!r}")
    return "lure_system(\n    " + ",\n    ".join(parts) + ",\n)"


class _NotFound(SeqpredError):
    """A probing step found no Lur'e form; ``reasons`` says which step, for which component, with the numbers
    (caught by :func:`infer_lure`, which returns them in :attr:`LureInference.reasons`)."""

    def __init__(self, *reasons: str) -> None:
        super().__init__(*reasons)
        self.reasons = reasons


def _f(system: RetardedSystem, v: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
    """``f`` at the stacked points ``v = (x, x(t - delta_1), ...)`` (rows), with ``u = 0`` unless given."""
    x, xd = _split(v, system.n, system.k)
    return _batch(system.f, x, xd, np.zeros((v.shape[0], system.p)) if u is None else u)


def _check_arguments(system: object, candidates: Sequence[Nonlinearity]) -> tuple[Nonlinearity, ...]:
    if not isinstance(system, RetardedSystem):
        raise InputError("system", system, "must be a RetardedSystem", "build it with RetardedSystem(...)")
    cands = tuple(candidates)
    if not cands or not all(isinstance(c, Nonlinearity) for c in cands):
        raise InputError("candidates", candidates, "must be a non-empty sequence of Nonlinearity", "pass e.g. (SIN,)")
    return cands


def _input_matrix(system: RetardedSystem, tol: float) -> np.ndarray:
    """Step 1: ``B = f(0, 0, e_i) - f(0, 0, 0)``, after checking that the origin is an equilibrium."""
    f00 = _f(system, np.zeros((1, (system.k + 1) * system.n)))[0]
    if np.max(np.abs(f00)) > tol:
        raise _NotFound(f"f(0, 0, 0) = {np.round(f00, 12).tolist()} != 0: the origin is not an equilibrium")
    return (_f(system, np.zeros((system.p, (system.k + 1) * system.n)), np.eye(system.p)) - f00).T


def _input_enters_linearly(
    system: RetardedSystem, B: np.ndarray, V: np.ndarray, U: np.ndarray, tol: float
) -> tuple[np.ndarray, float]:
    """Step 1, the check on the samples ``(V, U)``: returns ``f(V, 0)`` and the scale ``1 + max |f(V, U)|``."""
    f_vu = _f(system, V, U)
    f_v0 = _f(system, V)
    scale = 1.0 + float(np.max(np.abs(f_vu)))
    gap = float(np.max(np.abs(f_vu - f_v0 - U @ B.T))) / scale
    if gap > tol:
        raise _NotFound(
            f"u does not enter f linearly: f(x, xd, u) - f(x, xd, 0) differs from B u by {gap:.3g} (relative); the "
            "structured form needs x' = ... + B u"
        )
    return f_v0, scale


def _jacobian(system: RetardedSystem, v: np.ndarray) -> np.ndarray:
    """Central differences of ``f(., 0)`` at the stacked point ``v``: ``(n, N)``."""
    probes = np.eye(v.size) * _STEP
    return ((_f(system, v + probes) - _f(system, v - probes)) / (2 * _STEP)).T


def _ridge_direction(
    system: RetardedSystem, comp: int, G: np.ndarray, rng: np.random.Generator, scale: float
) -> np.ndarray:
    """Step 3: the one direction ``c`` of the residual ``g_comp``: its gradients at random points are parallel."""
    points = rng.standard_normal((8, G.shape[1])) * 1.5
    grads = np.array([_jacobian(system, v)[comp] - G[comp] for v in points])
    _, s_vals, vt = np.linalg.svd(grads, compute_uv=True)
    if s_vals[0] <= 1e-9 * scale or (s_vals.size > 1 and s_vals[1] > _RANK_TOL * s_vals[0]):
        raise _NotFound(
            f"component {comp + 1} ({system.state_names[comp]}') has a nonlinear part that depends on more than "
            f"one linear combination of (x, x(t - delta)) (gradient singular values "
            f"{', '.join(f'{v:.3g}' for v in s_vals[:3])}): it is not one phi of one argument"
        )
    c = vt[0] / np.linalg.norm(vt[0])
    return c * np.sign(c[np.argmax(np.abs(c))])


def _ridge_channel(
    system: RetardedSystem, comp: int, G: np.ndarray, c: np.ndarray, cands: tuple[Nonlinearity, ...]
) -> tuple[Nonlinearity, np.ndarray]:
    """Step 3: the candidate ``phi`` and argument row ``b c`` that match ``g_comp`` along ``c``."""
    w = np.linspace(-6.0, 6.0, 241)
    line = w[:, None] * c[None, :]
    rho = _f(system, line)[:, comp] - line @ G[comp]
    fits = [(_fit_ridge(w, rho, phi), phi) for phi in cands]
    (_, b, resid), phi = min(fits, key=lambda item: item[0][2])
    if resid > 1e-4:
        raise _NotFound(
            f"component {comp + 1} ({system.state_names[comp]}'): the nonlinear part along its direction matches "
            f"none of {[q.name for q in cands]} (best {phi.name}, relative residual {resid:.2g})"
        )
    return phi, b * c


def _channels(
    system: RetardedSystem,
    g: np.ndarray,
    G: np.ndarray,
    rng: np.random.Generator,
    cands: tuple[Nonlinearity, ...],
    scale: float,
) -> list[tuple[Nonlinearity, np.ndarray, int]]:
    """Step 3 for every component whose residual ``g`` is not zero: ``(phi, C row, component)``, or every failure."""
    channels: list[tuple[Nonlinearity, np.ndarray, int]] = []
    failed: list[str] = []
    for comp in range(system.n):
        if float(np.max(np.abs(g[:, comp]))) <= 1e-6 * scale:
            continue
        try:
            c = _ridge_direction(system, comp, G, rng, scale)
            channels.append((*_ridge_channel(system, comp, G, c, cands), comp))
        except _NotFound as why:
            failed.extend(why.reasons)
    if failed:
        raise _NotFound(*failed)
    return channels


def _merge(channels: list[tuple[Nonlinearity, np.ndarray, int]]) -> list[tuple[Nonlinearity, np.ndarray, set[int]]]:
    """Step 4: channels that share ``phi`` and argument become one column of ``E``."""
    merged: list[tuple[Nonlinearity, np.ndarray, set[int]]] = []
    for phi, row, comp in channels:
        for mphi, mrow, comps in merged:
            if mphi is phi and np.allclose(mrow, row, rtol=1e-6, atol=1e-9):
                comps.add(comp)
                break
        else:
            merged.append((phi, row, {comp}))
    return merged


def _linear_solve(
    Cflat: np.ndarray, V: np.ndarray, F: np.ndarray, phis: tuple[Nonlinearity, ...], members: list[list[int]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Given the arguments C, the best A and E by least squares (variable projection); and the residual."""
    r, N, n = len(phis), V.shape[1], F.shape[1]
    Cm = Cflat.reshape(r, N)
    W = np.stack([phis[j](V @ Cm[j]) for j in range(r)], axis=-1) if r else np.zeros((V.shape[0], 0))
    A_full, E, resid = np.zeros((n, N)), np.zeros((n, r)), []
    for comp in range(n):
        feats = np.concatenate([V, W[:, members[comp]]], axis=1)
        coef = np.linalg.lstsq(feats, F[:, comp], rcond=None)[0]
        A_full[comp], E[comp, members[comp]] = coef[:N], coef[N:]
        resid.append(feats @ coef - F[:, comp])
    return A_full, E, np.concatenate(resid)


def _fit_structure(
    system: RetardedSystem, channels: list[tuple[Nonlinearity, np.ndarray, int]], V: np.ndarray, f_v0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[Nonlinearity, ...]]:
    """Step 4: merge the channels, refine their arguments and refit ``A``, ``E``: returns ``(A, E, C, phi)``."""
    n, k = system.n, system.k
    merged = _merge(channels)
    r = len(merged)
    phis = tuple(phi for phi, _, _ in merged)
    members = [[j for j, (_, _, comps) in enumerate(merged) if comp in comps] for comp in range(n)]
    C0_flat = np.concatenate([row for _, row, _ in merged]) if r else np.zeros(0)
    if r:  # refine the arguments: the probes above are accurate to the finite-difference error only
        C0_flat = scipy.optimize.least_squares(
            lambda c: _linear_solve(c, V, f_v0, phis, members)[2], C0_flat, xtol=1e-15, ftol=1e-15, gtol=1e-15
        ).x
    A_full, E, _ = _linear_solve(C0_flat, V, f_v0, phis, members)
    Cfull = C0_flat.reshape(r, V.shape[1])
    A = np.stack([A_full[:, j * n : (j + 1) * n] for j in range(k + 1)])
    C = np.stack([Cfull[:, j * n : (j + 1) * n] for j in range(k + 1)])
    return A, E, C, phis


def _output_matrix(
    system: RetardedSystem, rng: np.random.Generator, n_samples: int, tol: float
) -> tuple[np.ndarray | None, list[str]]:
    """``H`` from ``h(e_i) - h(0)``, checked on random samples; ``None`` (with a note) when ``h`` is not linear."""
    if system.h is None:
        return None, []
    n = system.n
    h0 = np.asarray(system.h(np.zeros((1, n))), dtype=float)[0]
    H = (np.asarray(system.h(np.eye(n)), dtype=float) - h0).T
    Xs = _samples(rng, n_samples, n)
    hy = np.asarray(system.h(Xs), dtype=float)
    hgap = float(np.max(np.abs(hy - Xs @ H.T))) / (1.0 + float(np.max(np.abs(hy))))
    if hgap > tol:
        return None, [f"h is not linear (y differs from H x by {hgap:.3g}): no H, so no observer certificate"]
    return H, []


def _validation_error(
    system: RetardedSystem, structure: LureStructure, rng: np.random.Generator, n_samples: int
) -> tuple[float, int]:
    """Step 5: the largest relative ``|f_recovered - f|`` on fresh samples, and their count."""
    V2 = _samples(rng, n_samples, (system.k + 1) * system.n)
    U2 = _samples(rng, n_samples, system.p)
    X2, XD2 = _split(V2, system.n, system.k)
    actual = _batch(system.f, X2, XD2, U2)
    mine = structure.f(X2, XD2, U2)
    return float(np.max(np.abs(actual - mine))) / (1.0 + float(np.max(np.abs(actual)))), V2.shape[0]


def _with_structure(system: RetardedSystem, structure: LureStructure) -> RetardedSystem:
    """The user's system (its own ``f``, ``h``, names and units) with ``structure`` attached."""
    return RetardedSystem(
        f=system.f,
        n=system.n,
        p=system.p,
        delays=system.delays,
        h=system.h,
        q=system.q,
        name=system.name,
        structure=structure,
        state_names=system.state_names,
        state_units=system.state_units,
        input_names=system.input_names,
        input_units=system.input_units,
        output_names=system.output_names,
        output_units=system.output_units,
    )


def infer_lure(
    system: RetardedSystem,
    candidates: Sequence[Nonlinearity] = (SIN, TANH, SAT),
    *,
    seed: int = 0,
    n_samples: int = 200,
    tol: float = 1e-8,
) -> LureInference:
    """Recover the Lur'e structure of a plain system by probing ``f`` (module docstring for the method).

    Parameters
    ----------
    system : RetardedSystem
    candidates : sequence of Nonlinearity
        The nonlinearities a residual may be matched to (default sin, tanh, saturation).
    seed : int
        Seed of the random probes.
    n_samples : int
        Random points per scale (0.3, 1 and 3 times a standard normal).
    tol : float
        Largest accepted relative mismatch ``|f_recovered - f| / (1 + max |f|)``.

    Returns
    -------
    LureInference
    """
    cands = _check_arguments(system, candidates)
    N = (system.k + 1) * system.n
    rng = np.random.default_rng(seed)
    try:
        B = _input_matrix(system, tol)
        V = _samples(rng, n_samples, N)
        f_v0, scale = _input_enters_linearly(system, B, V, _samples(rng, n_samples, system.p), tol)
        G = _jacobian(system, np.zeros(N))
        channels = _channels(system, f_v0 - V @ G.T, G, rng, cands, scale)
    except _NotFound as why:
        return LureInference(False, None, None, why.reasons, float("nan"), 0, "")
    A, E, C, phis = _fit_structure(system, channels, V, f_v0)
    H, notes = _output_matrix(system, rng, n_samples, tol)
    for arr in (A, B, E, C) + ((H,) if H is not None else ()):
        arr.setflags(write=False)
    structure = LureStructure(A=A, B=B, E=E, C=C, phi=phis, H=H)
    err, count = _validation_error(system, structure, rng, n_samples)
    if not err <= tol:
        reason = f"the recovered form differs from f by {err:.3g} (relative) on {count} random samples"
        return LureInference(False, None, None, (reason,), err, count, "")
    return LureInference(
        True, _with_structure(system, structure), structure, tuple(notes), err, count, _code(system, structure)
    )
