"""Exact decay rates of the frozen linear systems of a :class:`~.lure.LureDDE`: the ceiling of every certificate.

A certificate holds for every nonlinearity (and every time-varying gain) in the sector, so its rate can be at most
the exact decay rate of each frozen linear system ``w = diag(s) v`` with ``s`` in the sector box: the rates of the
linearisation (``s = phi'(0)``) and of the sector vertices are computed exactly
(:func:`~seqpred_verify.certificates.spectral.spectral_abscissa`) and reported beside the certified rate
(:class:`LinearisationRates`); their minimum is the ceiling of the rate search.

What no certificate of :mod:`.lmi` can certify (:func:`sector_gain`)
--------------------------------------------------------------------
Write the slopes as ``s = c + diag(rho) delta`` (``c`` the centre of the box, ``rho`` its half-widths,
``|delta_i| <= 1``), ``w~ = w - diag(c) v``. The S-procedure terms of :mod:`.lmi` are then
``t_i (rho_i^2 v_i^2 - w~_i^2)``, so a solution at a rate ``mu >= 0`` (``Theta <= -s I``, ``s > 0``) gives, for
``V`` of ``z = e^{mu t} x`` along the centre system driven by a free input ``w~`` (any functional of the class:
every order, any added delay slots, ``V >= 0`` and ``V = 0`` on the zero history; the Halanay form
``V' <= -a V + b sum_j V(t - h_j)`` with ``a > k b`` integrates to the same inequality),
``V' <= sum_i t_i (w~_i^2 - rho_i^2 v_i^2) - s |w~|^2`` with every ``t_i > 0`` (the ``w~ w~`` block of
``Theta`` is ``-diag(t) + E^T (sum_j h_j^2 R_j) E``, negative only so). Integrated from the zero history:
``||T^{1/2} diag(rho) v||_2 < ||T^{1/2} w~||_2``, the bounded-real inequality of
``G(s) = diag(rho) C(s) (s I - M(s))^{-1} E`` (``M(s) = sum_j (A_j + E diag(c) C_j) e^{-s h_j}``,
``C(s) = sum_j C_j e^{-s h_j}``, ``h_0 = 0``) scaled by ``T = diag(t)``: ``||T^{1/2} G(i omega - mu)
T^{-1/2}|| < 1``. The certificate puts the centre system's roots left of ``-mu``, so ``G`` is analytic and
vanishes at infinity on ``Re s >= -mu``, and the maximum modulus principle (for the norm of an analytic matrix
function, a subharmonic function) carries the bound to the imaginary axis; the spectral radius of ``G(i omega)`` is
at most that scaled norm, whatever ``T``. **One frequency with spectral radius
``>= 1`` therefore proves that no certificate of :mod:`.lmi` exists at any rate** (a witness, not a sample:
sampling only fails to find one). For ``omega > W = sum_j ||M_j|| + ||E diag(rho)|| sum_j ||C_j||`` the Neumann
series gives ``||G(i omega)|| < 1``, so the witness is searched on ``[0, W]``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ..errors import InputError
from .lure import LureDDE
from .spectral import spectral_abscissa

__all__ = ["LinearisationRates", "SectorGain", "linearisation_rates", "sector_gain"]

_MAX_VERTICES = 10  # at most 2**10 frozen vertex systems
_AUTO_VERTICES = 8  # by default the vertices are computed up to this many
_GAIN_POINTS = 4001  # frequencies of the grid of sector_gain on [0, W] (the best then refined)


@dataclass(frozen=True)
class LinearisationRates:
    """Exact decay rates of the frozen linear systems ``w = diag(s) v``.

    Attributes
    ----------
    linearised : float
        ``-abscissa`` at ``s = phi'(0)`` (the linearisation at 0).
    converged : bool
        Whether every spectral computation converged.
    vertex_slopes : ndarray, shape (V, r)
        The slope vertices (empty when not computed: see :func:`linearisation_rates`).
    vertex_rates : ndarray, shape (V,)
        Exact rate at each vertex.
    ceiling : float
        ``min(linearised, vertex_rates)``: no certificate valid for the whole slope class can exceed it.
    """

    linearised: float
    converged: bool
    vertex_slopes: np.ndarray
    vertex_rates: np.ndarray
    ceiling: float


def linearisation_rates(dde: LureDDE, *, vertices: bool | None = None) -> LinearisationRates:
    """Exact rates of the linearisation at 0 and of the slope vertices (:func:`spectral_abscissa`).

    Parameters
    ----------
    dde : LureDDE
    vertices : bool, optional
        Compute the ``2**r`` vertex rates (``r`` counting non-degenerate slope intervals, at most 10);
        by default only when there are at most 8 vertices.
    """
    lin = spectral_abscissa(*dde.frozen(dde.slope0))
    keep = dde.sector_max > dde.sector_min
    active = int(keep.sum())
    if vertices is None:
        vertices = 2**active <= _AUTO_VERTICES
    if dde.r and vertices and active <= _MAX_VERTICES:
        corners = itertools.product(
            *[(lo, hi) if kp else (lo,) for lo, hi, kp in zip(dde.sector_min, dde.sector_max, keep, strict=True)]
        )
        slopes = np.array(list(corners), dtype=float).reshape(-1, dde.r)
    else:
        slopes = np.zeros((0, dde.r))
    results = [spectral_abscissa(*dde.frozen(s)) for s in slopes]
    rates = np.array([res.decay_rate for res in results])
    ceiling = float(min(lin.decay_rate, rates.min(initial=math.inf)))
    return LinearisationRates(
        lin.decay_rate, bool(lin.converged and all(res.converged for res in results)), slopes, rates, ceiling
    )


@dataclass(frozen=True)
class SectorGain:
    """The small-gain bound that every certificate of :mod:`.lmi` implies, and where it fails (module docstring).

    Attributes
    ----------
    centre_rate : float
        Exact decay rate of the frozen system at the centre of the slope box (``s = c``).
    peak : float
        The largest spectral radius of ``G(i omega)`` found on ``[0, bound]`` (grid and refinement: a lower bound
        of the supremum).
    omega : float
        Where ``peak`` was found.
    bound : float
        ``W``: for ``omega > W`` the norm of ``G(i omega)`` is below 1.
    obstructed : bool
        ``peak >= 1`` with the centre system exponentially stable, or the centre not stable: no certificate of
        :mod:`.lmi` exists at any rate ``mu >= 0``.
    message : str
    """

    centre_rate: float
    peak: float
    omega: float
    bound: float
    obstructed: bool
    message: str

    def to_json(self) -> dict[str, object]:
        """A JSON-serialisable dict."""
        return dict(self.__dict__)


def _radius(dde: LureDDE, omega: np.ndarray) -> np.ndarray:
    """Spectral radius of ``G(i omega)`` (module docstring) at each frequency, shape like ``omega``."""
    mid, rad = (dde.sector_min + dde.sector_max) / 2, (dde.sector_max - dde.sector_min) / 2
    M = dde.A + np.einsum("ni,i,jim->jnm", dde.E, mid, dde.C)
    lags = np.exp(-1j * np.multiply.outer(np.atleast_1d(omega), np.concatenate([[0.0], dde.delays])))  # (P, k+1)
    Ms, Cs = np.einsum("pj,jnm->pnm", lags, M), np.einsum("pj,jim->pim", lags, dde.C)
    resolvent = 1j * np.atleast_1d(omega)[:, None, None] * np.eye(dde.n) - Ms
    G = rad[None, :, None] * (Cs @ np.linalg.solve(resolvent, np.broadcast_to(dde.E, Ms.shape[:1] + dde.E.shape)))
    return np.abs(np.linalg.eigvals(G)).max(axis=-1).reshape(np.shape(omega))


def sector_gain(dde: LureDDE) -> SectorGain:
    """Search a frequency where the small-gain bound of every :mod:`.lmi` certificate fails (module docstring).

    Parameters
    ----------
    dde : LureDDE
        With at least one non-degenerate slope interval (else there is nothing to bound: ``peak`` 0).

    Returns
    -------
    SectorGain

    Raises
    ------
    InputError
        When ``dde`` is not a :class:`~.lure.LureDDE`.
    """
    if not isinstance(dde, LureDDE):
        raise InputError("dde", dde, "must be a LureDDE", "build it with stage_block(...) or closed_loop_dde(...)")
    mid, rad = (dde.sector_min + dde.sector_max) / 2, (dde.sector_max - dde.sector_min) / 2
    centre = spectral_abscissa(*dde.frozen(mid))
    if not dde.r or not np.any(rad > 0):
        unstable = bool(centre.converged and centre.decay_rate <= 0)
        return SectorGain(float(centre.decay_rate), 0.0, 0.0, 0.0, unstable, "no slope interval to bound")
    M = dde.A + np.einsum("ni,i,jim->jnm", dde.E, mid, dde.C)
    bound = float(
        sum(np.linalg.norm(m, 2) for m in M)
        + np.linalg.norm(dde.E * rad, 2) * sum(np.linalg.norm(c, 2) if c.size else 0.0 for c in dde.C)
    )
    grid = np.linspace(0.0, bound, _GAIN_POINTS)
    radii = _radius(dde, grid)
    best = int(np.argmax(radii))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    found = scipy.optimize.minimize_scalar(
        lambda w: -float(_radius(dde, np.array([w]))[0]), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
    )
    omega, peak = (float(found.x), -float(found.fun)) if -found.fun > radii[best] else (float(grid[best]), radii[best])
    stable = centre.converged and centre.decay_rate > 0
    obstructed = bool(peak >= 1.0 or (centre.converged and centre.decay_rate <= 0))
    if not stable:
        text = f"the centre of the slope box is not exponentially stable (rate {centre.decay_rate:.4g})"
    elif obstructed:
        text = (
            f"|G(i {omega:.6g})| = {peak:.6g} >= 1 (small-gain witness): no certificate of the LMI class (quadratic "
            "functional, sector S-procedure) exists at any rate"
        )
    else:
        text = f"largest |G(i omega)| found {peak:.6g} < 1 (at omega = {omega:.6g}; a sampled lower bound)"
    return SectorGain(float(centre.decay_rate), float(peak), omega, bound, obstructed, text)
