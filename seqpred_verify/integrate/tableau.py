"""Explicit Runge-Kutta tableaux as data, with the dense output the delayed arguments need."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Tableau", "RK4"]


@dataclass(frozen=True)
class Tableau:
    """An explicit Runge-Kutta method.

    Attributes
    ----------
    name : str
        Human-readable name.
    order : int
        Classical order of the method.
    c, a, b : tuple
        Nodes, strictly lower-triangular coefficient rows and weights (Butcher tableau).
    mid : tuple of float
        Weights ``w`` of the dense output at the half step, ``y(t + h/2) ~ y + h sum_i w_i k_i``.
        For RK4 this is the cubic Hermite interpolant on the step with the one-sided slopes
        ``k1`` (right derivative at ``t``) and ``k4`` (left derivative at ``t + h``), evaluated at
        its midpoint: ``(y0 + y1)/2 + h (k1 - k4)/8`` = ``y0 + h (5/24 k1 + 1/6 k2 + 1/6 k3 - 1/24 k4)``.
        Its error is O(h^4), which keeps the global order 4 for delays that are multiples of h.
    """

    name: str
    order: int
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    mid: tuple[float, ...]

    def __post_init__(self) -> None:
        s = len(self.c)
        if len(self.b) != s or len(self.mid) != s or len(self.a) != s:
            raise ValueError(f"tableau {self.name}: c, a, b and mid must all have {s} entries")
        if any(len(row) != i for i, row in enumerate(self.a)):
            raise ValueError(f"tableau {self.name}: row i of a must have i entries (explicit method)")
        if any(c not in (0.0, 0.5, 1.0) for c in self.c):
            raise ValueError(
                f"tableau {self.name}: nodes must lie in {{0, 1/2, 1}} so that delayed "
                "arguments fall on the half-step grid"
            )
        if not np.isclose(sum(self.b), 1.0) or not np.isclose(sum(self.mid), 0.5):
            raise ValueError(f"tableau {self.name}: weights must sum to 1 and mid weights to 1/2")


RK4 = Tableau(
    name="classical RK4",
    order=4,
    c=(0.0, 0.5, 0.5, 1.0),
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    mid=(5 / 24, 1 / 6, 1 / 6, -1 / 24),
)
