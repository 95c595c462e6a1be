"""Linear retarded fields scaled to a given Lipschitz constant: the test fields of the counterexample search
(:mod:`.counterexamples`) and of the Hypothesis strategies (:mod:`.strategies`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import positive
from ..certificates import lipschitz_exact_linear

__all__ = ["LinearField", "scaled_linear_field"]


@dataclass(frozen=True, eq=False)
class LinearField:
    """A linear retarded field ``x' = A_0 x + sum_j A_j x(t - delta_j)`` with its Lipschitz constant.

    Attributes
    ----------
    A0 : ndarray (n, n)
    delayed : tuple of (float, ndarray (n, n))
        ``(delta_j, A_j)`` pairs, the form :func:`seqpred_verify.certificates.spectral.spectral_abscissa` takes.
    L : float
        Certified upper bound of the constant of (Lf) in the state (max of block norms), the value the
        field was scaled to.
    L_lower : float
        Certified lower bound (a witness direction attains it); ``L_lower = L`` up to ~1e-9 when exact.
    complex_spectrum : bool
        Whether ``A_0`` has a non-real eigenvalue.
    """

    A0: np.ndarray
    delayed: tuple[tuple[float, np.ndarray], ...]
    L: float
    L_lower: float
    complex_spectrum: bool

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A0.shape[0]

    @property
    def blocks(self) -> np.ndarray:
        """``(k + 1, n, n)``: ``A_0`` then the ``A_j``."""
        return np.stack([self.A0] + [A for _, A in self.delayed])


def scaled_linear_field(A0: np.ndarray, delayed: Sequence[tuple[float, np.ndarray]], L: float) -> LinearField:
    """Scale ``x' = A0 x + sum_j A_j x(t - delta_j)`` so that its certified (Lf) state constant is ``L``.

    The certified upper bound of :func:`~seqpred_verify.certificates.lipschitz.lipschitz_exact_linear`
    becomes ``L`` (the field is then ``L``-Lipschitz); the zero field is replaced by the identity.
    """
    blocks = np.stack([np.asarray(A0, dtype=float)] + [np.asarray(A, dtype=float) for _, A in delayed])
    if not np.any(blocks):
        blocks[0] = np.eye(blocks.shape[1])
    bound = lipschitz_exact_linear(blocks)
    scale = positive("L", L) / bound.upper
    blocks = blocks * scale
    for b in blocks:
        b.setflags(write=False)
    imaginary = np.abs(np.linalg.eigvals(blocks[0]).imag)
    return LinearField(
        blocks[0],
        tuple((float(dl), b) for (dl, _), b in zip(delayed, blocks[1:], strict=True)),
        L,
        bound.lower * scale,
        bool(np.any(imaginary > 1e-6 * L)),
    )
