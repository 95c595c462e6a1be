"""Batched fixed-step integration of constant-delay DDEs (the simulator every check runs on)."""

from .grid import ALIGN_RTOL, aligned_step, alignment
from .problem import DDEProblem, Lag
from .result import DDEResult, Status
from .solver import RHS, solve_dde
from .tableau import RK4, Tableau

__all__ = [
    "ALIGN_RTOL",
    "aligned_step",
    "alignment",
    "DDEProblem",
    "DDEResult",
    "RHS",
    "Lag",
    "solve_dde",
    "Status",
    "RK4",
    "Tableau",
]
