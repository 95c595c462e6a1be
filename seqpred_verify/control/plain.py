"""Closed loops written as a user writes them: plain numpy callables, no ``lure_system`` structure.

They are what the traced compiled engine (:mod:`seqpred_verify.control.fast`) is measured and tested on
(``benchmarks/bench_closed_loop.py``, ``tests/test_engines.py``):

* :func:`pendulum_plain`: the pendulum loops of Section VI with ``f``, ``alpha``, ``h`` and the observer
  ``F`` as numpy functions (the same equations as :func:`~seqpred_verify.control.examples.pendulum`);
* :func:`cubic_chain`: a 3-state chain that is neither Lur'e nor affine in ``u``,
  ``x1' = x2 + 0.1 sin(x1(t - 0.5)) x3``, ``x2' = x3``, ``x3' = u(t - d)^3 / (1 + u(t - d)^2) + x1 x2``,
  with ``alpha(x) = g^{-1}(v)``, ``v = K x - x1 x2`` (``K`` the LQR gain of the triple integrator),
  ``g(u) = u^3 / (1 + u^2)``: the delay-free loop is ``x3' = K x`` (feedback linearisation). ``g^{-1}`` is
  the real root of ``u^3 - v u^2 - v = 0`` (Cardano, written without cancellation); it is not smooth at
  ``v = 0`` but ``g(alpha(x)) = v`` is, so the plant's right-hand side stays smooth.
"""

from __future__ import annotations

import numpy as np

from ..model.system import RetardedSystem
from .design import (
    Controller,
    Observer,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    output_feedback,
    state_feedback,
)

__all__ = ["pendulum_plain", "cubic_chain", "CHAIN_K"]

_J, _ZETA, _G_L = 10.0, 0.5, 0.98
#: LQR gain of the triple integrator with Q = I, R = 1 (scipy.linalg.solve_continuous_are, rounded).
CHAIN_K = np.array([-1.0, -2.414213562373095, -2.414213562373095])


def _pendulum_f(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.stack([x[..., 1], u[..., 0] / _J - _ZETA / _J * xd[..., 0, 1] + _G_L * np.sin(x[..., 0])], axis=-1)


def _pendulum_h(x: np.ndarray) -> np.ndarray:
    return x[..., :1]


def _pendulum_alpha(x: np.ndarray) -> np.ndarray:
    return -25.0 * (x[..., :1] + x[..., 1:])


def _pendulum_F(x: np.ndarray, xd: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    return _pendulum_f(x, xd, u) + (y - x[..., :1]) * np.array([1.0, 1.5])


def pendulum_plain(kind: str) -> StateFeedbackDesign | OutputFeedbackDesign:
    """The pendulum design ``"s1"`` (d = 2, delta = 1, m = 4, gain 1.3) or ``"o1"`` (d = tau = 1, delta = 2,
    m = 20, gain 3.1, L = [1, 1.5]) of Section VI, as plain numpy callables."""
    delta = 1.0 if kind == "s1" else 2.0
    system = RetardedSystem(f=_pendulum_f, n=2, p=1, delays=(delta,), h=_pendulum_h, q=1, name=f"plain pendulum {kind}")
    alpha = Controller(_pendulum_alpha, name="alpha = -25 (x1 + x2)")
    if kind == "s1":
        return state_feedback(system, alpha, d=2.0, L_f=1.0, gain=1.3, m=4)
    return output_feedback(
        system, alpha, Observer(_pendulum_F, name="F = f + L (y - x1)"), d=1.0, tau=1.0, L_F=1.5, L_h=1.0,
        gain=3.1, m=20,
    )  # fmt: skip


def _chain_f(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
    x1, x2, x3, v = x[..., 0], x[..., 1], x[..., 2], u[..., 0]
    return np.stack([x2 + 0.1 * np.sin(xd[..., 0, 0]) * x3, x3, v**3 / (1.0 + v**2) + x1 * x2], axis=-1)


def _chain_alpha(x: np.ndarray) -> np.ndarray:
    v = x @ CHAIN_K - x[..., 0] * x[..., 1]
    c = np.cbrt(v**3 / 27 + v / 2 + v * np.sqrt(0.25 + v**2 / 27))
    return (v / 3 + c + v**2 / (9 * np.where(c == 0, 1.0, c)))[..., None]


def cubic_chain(d: float = 0.5, m: int = 10) -> StateFeedbackDesign:
    """The 3-state chain of the module docstring under state feedback with ``m`` predictors (gain 2)."""
    system = RetardedSystem(f=_chain_f, n=3, p=1, delays=(0.5,), name="cubic chain")
    return state_feedback(system, Controller(_chain_alpha, name="g^-1(K x - x1 x2)"), d=d, L_f=1.0, gain=2.0, m=m)
