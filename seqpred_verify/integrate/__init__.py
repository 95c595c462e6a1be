"""Batched fixed-step integration of constant-delay DDEs (the simulator every check runs on)."""

from .grid import ALIGN_RTOL, aligned_step, alignment
from .result import DDEResult
from .solver import RHS, Lag, solve_dde
from .tableau import RK4, Tableau

__all__ = ["ALIGN_RTOL", "aligned_step", "alignment", "DDEResult", "RHS", "Lag", "solve_dde", "RK4", "Tableau"]
