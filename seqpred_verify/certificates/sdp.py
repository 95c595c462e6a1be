"""How every SDP of the package is solved: one solver after the other until one reports ``optimal``.

:func:`first_optimal` is the one fallback loop that :mod:`.lmi` (the rate LMIs) and :mod:`.lipschitz` (LipSDP)
share. Its status spelling is the same everywhere: one ``"NAME: status"`` per attempt, joined by ``"; "``, with
``status`` the solver's own word (cvxpy's ``"optimal"``, ``"infeasible"``, ``"user_limit"``, ...; the in-house
methods of :mod:`.conic` say ``"optimal"``, ``"iteration limit"``, ``"numerical failure (...)"``) or
``"solver error (Type: message)"`` when the solver raised (a bad option, a failing library): a failure is a
status, never an exception. A value counts only when its solver said ``optimal``; the callers then re-check it
in numpy.

cvxpy (and through it Clarabel and SCS) is imported inside the functions that solve with it only, so that
importing :mod:`seqpred_verify.certificates` does not import it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

__all__ = ["SolverOutcome", "first_optimal", "solver_order"]

T = TypeVar("T")


@dataclass(frozen=True, eq=False)
class SolverOutcome(Generic[T]):
    """The result of :func:`first_optimal`.

    Attributes
    ----------
    status : str
        ``"NAME: status"`` of every attempt, in order, joined by ``"; "`` (``"not run"`` when none was made).
    solver : str or None
        The solver whose value was accepted.
    value : object or None
        What that solver returned (None when no solver reported ``optimal``).
    """

    status: str
    solver: str | None
    value: T | None


def solver_order(primary: str, solvers: Sequence[str], fallback: bool) -> tuple[str, ...]:
    """``primary`` first, then (with ``fallback``) the other ``solvers`` in their order."""
    return (primary,) + tuple(name for name in solvers if fallback and name != primary)


def first_optimal(
    solvers: Sequence[str],
    attempt: Callable[[str, Mapping[str, Any]], tuple[str, T | None]],
    options: Mapping[str, Any],
) -> SolverOutcome[T]:
    """Call ``attempt(name, options) -> (status, value)`` for each solver until one returns ``"optimal"`` with a value.

    Parameters
    ----------
    solvers : sequence of str
        The solvers in order (:func:`solver_order`).
    attempt : callable
        Solves with one solver; ``status`` is the solver's own word (without the name).
    options : mapping
        Keyword options for the first solver only (the fallbacks run with their defaults).
    """
    statuses = []
    for i, name in enumerate(solvers):
        try:
            status, value = attempt(name, options if i == 0 else {})
        except Exception as exc:  # a failing solver (or a bad option) gives a status, never an exception
            statuses.append(f"{name}: solver error ({type(exc).__name__}: {exc})")
            continue
        statuses.append(f"{name}: {status}")
        if status == "optimal" and value is not None:
            return SolverOutcome("; ".join(statuses), name, value)
    return SolverOutcome("; ".join(statuses) or "not run", None, None)
