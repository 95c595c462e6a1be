"""Exact decay rates of the frozen linear systems of a :class:`~.lure.LureDDE`: the ceiling of every certificate.

A certificate holds for every nonlinearity (and every time-varying gain) in the sector, so its rate can be at most
the exact decay rate of each frozen linear system ``w = diag(s) v`` with ``s`` in the sector box: the rates of the
linearisation (``s = phi'(0)``) and of the sector vertices are computed exactly
(:func:`~seqpred_verify.certificates.spectral.spectral_abscissa`) and reported beside the certified rate
(:class:`LinearisationRates`); their minimum is the ceiling of the rate search.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .lure import LureDDE
from .spectral import spectral_abscissa

__all__ = ["LinearisationRates", "linearisation_rates"]

_MAX_VERTICES = 10  # at most 2**10 frozen vertex systems
_AUTO_VERTICES = 8  # by default the vertices are computed up to this many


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
