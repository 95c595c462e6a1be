"""The stage-error dynamics of sequential-predictor designs for Lur'e plants, as retarded Lur'e DDEs.

The plant is structured (:func:`~seqpred_verify.model.system.lure_system`)::

    f(x, x_d, u) = A_0 x + sum_j A_j x(t - delta_j) + B u + E phi(C_0 x + sum_j C_j x(t - delta_j)),

with each ``phi_i`` slope-bounded: ``slope_min_i <= (phi_i(a) - phi_i(b)) / (a - b) <= slope_max_i``.

State feedback, (sq') with gain ``k`` and spacing ``h = d/m``
-------------------------------------------------------------
With (z0t) ``z_0 = x`` and the predictors ``z_i' = f(z_i, z_i(t - delta), u(t - d + i h)) - k (z_i(t - h) -
z_{i-1}(t))``, the stage errors are (er) ``e_i(t) = z_i(t) - z_{i-1}(t + h)``, ``i = 1..m``. The predictor
``z_{i-1}`` at time ``t + h`` reads the input ``u(t + h - d + (i - 1) h) = u(t - d + i h)``, the same input as
``z_i`` at ``t`` (for ``i = 1`` it is the plant, ``x'(t + h) = f(x(t + h), x(t + h - delta), u(t + h - d))``),
so ``B u`` cancels and (e1), (ei) read

    e_i' = A_0 e_i + sum_j A_j e_i(t - delta_j) + E w_i - k e_i(t - h) + k e_{i-1}(t),    e_0 = 0,
    w_i = phi(a_i) - phi(a_i - Dv_i),   Dv_i = C_0 e_i + sum_j C_j e_i(t - delta_j),

with ``a_i`` the argument of ``phi`` along ``z_i``. By the slope bounds ``w_i = Theta_i(t) Dv_i`` with a
(trajectory-dependent, measurable) diagonal ``Theta_i(t)`` in the box ``[slope_min, slope_max]``: ``w_i`` lies
in the *incremental* sector of ``Dv_i`` (not in the narrower sector of ``phi(v) / v``, which holds only at
``a_i - Dv_i = 0``). Every block is the same retarded Lur'e DDE (:func:`stage_block`), driven by the block
before it through ``k e_{i-1}(t)``; ``e_1`` is autonomous. It holds for ``t >= 0`` (the derivatives taken are
those of the plant and the predictors at ``t + h >= 0``); the initial segment of ``e_i`` on ``[-r, 0]``,
``r = max(delta_j, h)``, reads ``z_{i-1}`` up to ``t = h``.

(zm): the errors telescope, ``z_m(t) = x(t + d) + sum_{j=0}^{m-1} e_{m-j}(t + j h)``, so for ``t >= d`` the
plant input is ``u(t - d) = K z_m(t - d) = K x(t) + K v(t)`` with ``v(t) = sum_{i=1}^m e_i(t - i h)`` (dx1):
the closed loop (s2) with ``alpha = K x`` driven by ``B K v``. For ``t < d`` the plant sees the initial input
``u = 0``.

Output feedback, (sqo') with gain ``K`` and spacing ``H = (d + tau)/m``
------------------------------------------------------------------------
The observer is Luenberger, ``F = f + L (y - H_y x)`` with a linear output ``y = H_y x(t - tau)`` (the sign of
(err): proofs/ERRATA.md, entry pob-sign). Then ``F(zhat_i, ..., h(zhat_i)) = f(zhat_i, ...)`` for ``i >= 1``:
the predictors run the plant model, ``zhat_i' = f(zhat_i, zhat_i(t - delta), u(t - d - tau + i H)) - K (zhat_i(t -
H) - zhat_{i-1}(t))``. With (e0) ``e~_0(t) = zhat_0(t) - x(t - tau)`` and (ei') ``e~_i(t) = zhat_i(t) -
zhat_{i-1}(t + H)``:

* (de0): ``e~_0' = (A_0 - L H_y) e~_0 + sum_j A_j e~_0(t - delta_j) + E w_0`` with ``w_0`` in the incremental
  sector of ``C e~_0`` (``x(t - tau)'`` is the plant at ``t - tau``, so this holds for ``t >= tau``); the DDE of
  :func:`~seqpred_verify.certificates.observer_error_dde` (for ``x - xhat``: the same DDE);
* (de1'): ``zhat_0'(t + H)`` carries ``L (y(t + H) - H_y zhat_0(t + H)) = -L H_y e~_0(t + H)``, so
  ``e~_1' = [the stage block with gain K, spacing H] + L H_y e~_0(t + H)`` (the paper bounds this input by
  ``L_F L_h |e~_0(t + H)|``, (f1j));
* (dei'): ``e~_i' = [the same block] + K e~_{i-1}(t)``, ``i = 2..m``; (de1') and (dei') hold for ``t >= 0``.

(zm2): ``zhat_m(t) = x(t + d) + sum_{j=0}^m e~_{m-j}(t + j H)``, so for ``t >= d``, ``u(t - d) = K x(t) + K v~(t)``
with ``v~(t) = sum_{i=0}^m e~_i(t + tau - i H)`` (dx).

:func:`stage_dynamics` returns these DDEs, their couplings and the reads of (dx1)/(dx) for a design;
:mod:`seqpred_verify.certificates.cascade` composes their certificates into one for the whole loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .._validate import positive
from ..control.design import OutputFeedbackDesign, StateFeedbackDesign, linear_controller
from ..errors import InputError
from ..model.system import RetardedSystem
from .lure import LureDDE, _structure, closed_loop_dde, observer_error_dde

__all__ = ["StageDynamics", "stage_block", "stage_dynamics", "open_loop_dde"]

_SAME_DELAY = 1e-12  # relative: a spacing this close to a state delay is merged with it


def _structured(system: object, what: str) -> RetardedSystem:
    _structure(system, what, "build it with lure_system(...); cascade_certificate gives a general system the "
               "Lipschitz/Halanay route")  # fmt: skip
    assert isinstance(system, RetardedSystem)
    return system


def stage_block(system: RetardedSystem, gain: float, spacing: float, *, label: str | None = None) -> LureDDE:
    """The stage-error block (e1)/(ei) (and (de1')/(dei')) without its input, as a :class:`LureDDE`.

    ``e' = A_0 e + sum_j A_j e(t - delta_j) - gain e(t - spacing) + E w``, ``w`` in the incremental sector
    ``[slope_min, slope_max]`` of ``C_0 e + sum_j C_j e(t - delta_j)`` (module docstring). A spacing equal to a
    state delay (to ``1e-12`` relative) shares its delay slot.

    Parameters
    ----------
    system : RetardedSystem
        With the structured form.
    gain : float
        The predictor gain ``k`` (state) or ``K`` (output), > 0.
    spacing : float
        ``h = d/m`` or ``H = (d + tau)/m``, > 0.
    label : str, optional
        For messages.
    """
    system = _structured(system, "a stage-error block")
    gain, spacing = positive("gain", gain), positive("spacing", spacing)
    s = system.structure
    assert s is not None
    n = system.n
    delays = list(system.delays)
    A, C = [np.asarray(a, dtype=float) for a in s.A], [np.asarray(c, dtype=float) for c in s.C]
    same = [j for j, dl in enumerate(delays) if abs(dl - spacing) <= _SAME_DELAY * max(dl, spacing)]
    if same:
        A[same[0] + 1] = A[same[0] + 1] - gain * np.eye(n)
    else:
        delays.append(spacing)
        A.append(-gain * np.eye(n))
        C.append(np.zeros_like(C[0]))
    text = label or f"stage error (e1)/(ei) of {system.name}, gain {gain:g}, spacing {spacing:g}"
    return LureDDE(
        np.stack(A),
        np.asarray(s.E, dtype=float),
        np.stack(C),
        tuple(delays),
        s.slope_min,
        s.slope_max,
        open_loop_dde(system).slope0,  # phi'(0): the linearisation of the loop at the origin
        "stage",
        text,
    )


def open_loop_dde(system: RetardedSystem) -> LureDDE:
    """The plant with ``u = 0``, ``phi`` in the sector of ``phi(v) / v`` (for the growth before ``t = d``)."""
    system = _structured(system, "the open-loop growth bound")
    return closed_loop_dde(system, linear_controller(np.zeros((system.p, system.n)), "u = 0"))


@dataclass(frozen=True, eq=False)
class StageDynamics:
    """The error DDEs of a design and how they are coupled (module docstring).

    Attributes
    ----------
    kind : {"state", "output"}
    m : int
    gain, spacing, d, tau : float
    blocks : tuple of int
        The error blocks in cascade order: ``(1, ..., m)`` (state) or ``(0, 1, ..., m)`` (output, 0 the observer).
    block : LureDDE
        The stage block of ``e_1..e_m`` (``e~_1..e~_m``), :func:`stage_block`.
    coupling : ndarray, shape (n, n)
        ``e_i' = ... + coupling e_{i-1}(t)`` for ``i >= 2``: ``gain * I``.
    first_coupling : ndarray, shape (n, n)
        ``e_1' = ... + first_coupling e_0(t + first_shift)``: zero (state, ``e_0 = 0``) or ``L H_y`` (output).
    first_shift : float
        0 (state) or ``H`` (output: (de1') reads ``e~_0(t + H)``).
    observer : LureDDE or None
        (de0) for output feedback.
    observer_start : float
        ``tau``: (de0) holds for ``t >= tau`` (0 for state feedback).
    plant : LureDDE or None
        (s2) with ``alpha = K x`` (None for a nonlinear controller).
    plant_input : ndarray or None, shape (n, n)
        ``B K``: the plant is (s2) driven by ``B K v(t)`` for ``t >= d``.
    reads : ndarray, shape (len(blocks),)
        ``v(t) = sum_b e_b(t + reads[b])``: ``-i h`` (state, (dx1)) or ``tau - i H`` (output, (dx)).
    open_loop : LureDDE
        The plant with ``u = 0`` (the initial input, ``t < d``).
    """

    kind: Literal["state", "output"]
    m: int
    gain: float
    spacing: float
    d: float
    tau: float
    blocks: tuple[int, ...]
    block: LureDDE
    coupling: np.ndarray
    first_coupling: np.ndarray
    first_shift: float
    observer: LureDDE | None
    observer_start: float
    plant: LureDDE | None
    plant_input: np.ndarray | None
    reads: np.ndarray
    open_loop: LureDDE


def stage_dynamics(design: StateFeedbackDesign | OutputFeedbackDesign) -> StageDynamics:
    """The stage-error DDEs (e1)/(ei) or (de0)/(de1')/(dei') of a design, with (dx1)/(dx) (module docstring).

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
        Its system must be structured; output feedback needs a Luenberger observer (``observer.L``) and a linear
        output (``H``).

    Raises
    ------
    InputError
        For a non-structured system, a general observer map or a nonlinear output.
    """
    if not isinstance(design, (StateFeedbackDesign, OutputFeedbackDesign)):
        raise InputError(
            "design", design, "must be a StateFeedbackDesign or OutputFeedbackDesign", "build it with state_feedback"
        )
    system = _structured(design.system, "the stage-error DDEs")
    s = system.structure
    assert s is not None
    n, m = system.n, design.m
    block = stage_block(system, design.gain, design.spacing)
    K = design.controller.K
    plant = None if K is None else closed_loop_dde(system, design.controller)
    plant_input = None if K is None else np.asarray(s.B, dtype=float) @ np.asarray(K, dtype=float)
    coupling = design.gain * np.eye(n)
    if isinstance(design, StateFeedbackDesign):
        return StageDynamics(
            "state",
            m,
            design.gain,
            design.spacing,
            design.d,
            0.0,
            tuple(range(1, m + 1)),
            block,
            coupling,
            np.zeros((n, n)),
            0.0,
            None,
            0.0,
            plant,
            plant_input,
            -design.spacing * np.arange(1, m + 1),
            open_loop_dde(system),
        )
    observer = design.observer
    if observer.L is None or s.H is None:
        raise InputError(
            "design.observer",
            observer.name,
            "must be a Luenberger observer (luenberger(system, L)) of a system with a linear output H",
            "use luenberger(...) and lure_system(..., H=...); a general F gets simulation evidence only",
        )
    L = np.asarray(observer.L, dtype=float)
    return StageDynamics(
        "output",
        m,
        design.gain,
        design.spacing,
        design.d,
        design.tau,
        tuple(range(0, m + 1)),
        block,
        coupling,
        L @ np.asarray(s.H, dtype=float),
        design.spacing,
        observer_error_dde(system, observer),
        design.tau,
        plant,
        plant_input,
        design.tau - design.spacing * np.arange(0, m + 1),
        open_loop_dde(system),
    )
