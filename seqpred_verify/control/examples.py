"""The paper's examples and reference systems, by name (for the CLI and the API).

==================  ======================================================================
name                what
==================  ======================================================================
``pendulum-s1``     Section VI, state feedback (Figs. 1-2): d = 2, delta = 1, m = 4, gain 1.3
``pendulum-s2``     Section VI, state feedback (Figs. 3-4): d = 4, delta = 2, m = 8, gain 1.3
``pendulum-o1``     Section VI, output feedback (Figs. 5-6): d = tau = 1, delta = 2, m = 20,
                    gain 3.1, L = [1, 1.5]^T
``scalar-cubic``    Section V's Example (cex) with alpha(x) = -x (Theorem 5)
``linear-scalar``   x' = x + 0.5 u(t - d), alpha = -4 x: closed-loop and error rates known exactly
``chain-3``         Remark 2's strict-feedback chain with n = 3 (any n via :func:`strict_feedback_chain`)
==================  ======================================================================

The pendulum (pe)/(pen): ``J theta'' + zeta theta'(t - delta) - M g l sin theta = u(t - d)`` with
M = 0.1 kg, l = 10 m, g = 9.8 m/s^2, zeta = 0.5, ``x = (theta, theta')``, ``y = x_1(t - tau)``,
``alpha(x) = -25 (x_1 + x_2)``. Initial data as in the paper: ``x(s) = (1, 0)`` and every predictor
(and observer) ``(0.2, 0.1)`` on [-r, 0].

The designs use the constants the paper states (L_f = 1; L_F = 1.5, L_h = 1); the certificates
module checks them (they do not all survive: proofs/ERRATA.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .._validate import positive, positive_int
from ..errors import InputError
from ..model.history import ConstantHistory, History
from ..model.system import SIN, TANH, RetardedSystem, lure_system
from .design import (
    Controller,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    linear_controller,
    luenberger,
    output_feedback,
    state_feedback,
)

__all__ = [
    "Example",
    "EXAMPLES",
    "get_example",
    "pendulum",
    "PENDULUM_ALPHA",
    "strict_feedback_chain",
    "scalar_cubic_system",
    "linear_scalar_system",
    "random_lure_system",
]

M_, L_, G_, ZETA = 0.1, 10.0, 9.8, 0.5
PENDULUM_ALPHA = np.array([[-25.0, -25.0]])


def pendulum(delta: float) -> RetardedSystem:
    """The pendulum (pen) with state delay ``delta`` and output ``y = x_1`` (delayed in the loop)."""
    J = M_ * L_**2
    return lure_system(
        A0=[[0.0, 1.0], [0.0, 0.0]],
        B=[[0.0], [1.0 / J]],
        delayed=[(positive("delta", delta), [[0.0, 0.0], [0.0, -ZETA / J]])],
        E=[[0.0], [G_ / L_]],
        C0=[[1.0, 0.0]],
        phi=SIN,
        H=[[1.0, 0.0]],
        name=f"pendulum (delta = {delta:g})",
    )


def scalar_cubic_system() -> RetardedSystem:
    """Section V's Example (cex): ``x' = sin(x^5) / (1 + x^4) + u^3`` (no state delay)."""

    def f(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.sin(x**5) / (1.0 + x**4) + u**3

    return RetardedSystem(f=f, n=1, p=1, name="scalar cubic (cex)")


def linear_scalar_system() -> RetardedSystem:
    """``x' = x + 0.5 u``: with ``alpha = -4 x`` the delay-free loop is ``x' = -x``."""
    return lure_system(A0=[[1.0]], B=[[0.5]], H=[[1.0]], name="linear scalar")


def strict_feedback_chain(
    n: int, *, delta: float = 0.5, c: float = 0.2
) -> tuple[RetardedSystem, np.ndarray, np.ndarray]:
    """Remark 2's strict-feedback chain (lts)-(lto) and gains computed for it.

    ``x_i' = x_{i+1} + c sin(x_i(t - delta))`` (``x_{n+1} = u(t - d)``), ``y = x_1(t - tau)``; the
    nonlinearity is GLC with constant ``c``. Returns ``(system, K, L)``: the state-feedback gain ``K``
    (LQR for the chain of integrators with Q = I, R = 1) and observer gains ``L = (l_1..l_n)`` (the dual
    LQR), for the Luenberger observer with error matrix ``A - L C``. Whether they satisfy Assumptions
    1 and 2 with the nonlinearity is for :mod:`seqpred_verify.verify.checks` to decide.
    """
    n = positive_int("n", n)
    A = np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    Cy = np.zeros((1, n))
    Cy[0, 0] = 1.0
    P = scipy.linalg.solve_continuous_are(A, B, np.eye(n), np.eye(1))
    K = -(B.T @ P)
    Po = scipy.linalg.solve_continuous_are(A.T, Cy.T, np.eye(n), np.eye(1))
    Lg = Po @ Cy.T
    system = lure_system(
        A0=A,
        B=B,
        delayed=[(positive("delta", delta), np.zeros((n, n)))],
        E=c * np.eye(n),
        C0=np.zeros((n, n)),
        C_delayed=[np.eye(n)],
        phi=[SIN] * n,
        H=Cy,
        name=f"strict-feedback chain (n = {n})",
    )
    return system, K, Lg


def random_lure_system(seed: int, n: int = 10, r: int = 4) -> RetardedSystem:
    """A random Lur'e system with two state delays and ``r`` tanh channels (issue 4's benchmark size).

    ``rng = numpy.random.default_rng(seed)``, then, with ``N`` standard normal draws taken in this order:
    ``A0 = -2 I + 0.3 N``, ``A1 = 0.1 N``, ``A2 = 0.1 N`` (delays 0.5 and 1), ``B = N`` (n x 2), ``E = 0.3 N``
    (n x r), ``C0 = 0.3 N`` (r x n), ``C1 = C2 = 0.1 N`` (one draw); ``phi = tanh``. Used by
    ``benchmarks/bench_certificates.py`` and the certificate tests (with ``K = 0``).
    """
    n, r = positive_int("n", n), positive_int("r", r)
    rng = np.random.default_rng(seed)
    A0 = -2 * np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A1, A2 = 0.1 * rng.standard_normal((n, n)), 0.1 * rng.standard_normal((n, n))
    B, E, C0 = rng.standard_normal((n, 2)), 0.3 * rng.standard_normal((n, r)), 0.3 * rng.standard_normal((r, n))
    return lure_system(
        A0,
        B,
        delayed=[(0.5, A1), (1.0, A2)],
        E=E,
        C0=C0,
        C_delayed=[0.1 * rng.standard_normal((r, n))] * 2,
        phi=[TANH] * r,
        name=f"random-lure-{seed}",
    )


@dataclass(frozen=True, eq=False)
class Example:
    """A named example: its design, the paper's initial data and the horizon used in reports."""

    name: str
    title: str
    design: StateFeedbackDesign | OutputFeedbackDesign
    x_history: History
    z_history: History
    T: float
    reference: str
    notes: tuple[str, ...] = field(default=())


def _pendulum_state(name: str, d: float, delta: float, m: int, figs: str) -> Example:
    sys_ = pendulum(delta)
    design = state_feedback(
        sys_, linear_controller(PENDULUM_ALPHA, "alpha = -25 (x1 + x2)"), d=d, L_f=1.0, gain=1.3, m=m
    )
    return Example(
        name,
        f"Pendulum, state feedback: d = {d:g}, delta = {delta:g}, m = {m}, gain 1.3",
        design,
        ConstantHistory([1.0, 0.0]),
        ConstantHistory([0.2, 0.1]),
        30.0,
        f"Section VI, {figs}",
        ("L_f = 1 as the paper states (the certified value is about 1.03).",),
    )


def _pendulum_output() -> Example:
    sys_ = pendulum(2.0)
    design = output_feedback(
        sys_,
        linear_controller(PENDULUM_ALPHA, "alpha = -25 (x1 + x2)"),
        luenberger(sys_, [1.0, 1.5]),
        d=1.0,
        tau=1.0,
        L_F=1.5,
        L_h=1.0,
        gain=3.1,
        m=20,
    )
    return Example(
        "pendulum-o1",
        "Pendulum, output feedback: d = tau = 1, delta = 2, m = 20, gain 3.1, L = [1, 1.5]",
        design,
        ConstantHistory([1.0, 0.0]),
        ConstantHistory([0.2, 0.1]),
        30.0,
        "Section VI, Figs. 5-6",
        (
            "Observer sign: + L (y - xhat_1) (the paper prints -; see proofs/ERRATA.md).",
            "L_F = 1.5 as the paper states (not a valid Lipschitz constant: see proofs/ERRATA.md).",
        ),
    )


def _scalar_cubic() -> Example:
    design = state_feedback(
        scalar_cubic_system(), Controller(lambda x: -x, name="alpha = -x"), d=0.25, L_f=5.0, eps=1.0, m=10
    )
    return Example(
        "scalar-cubic",
        "Scalar non-affine system (cex), alpha(x) = -x, d = 0.25, m = 10 (Theorem 5)",
        design,
        ConstantHistory([1.0]),
        ConstantHistory([0.0]),
        40.0,
        "Section V, Example",
        (
            "The paper gives no delay or m; d = 0.25 and m = 10 > (L_f + 1)^2 d = 9 are chosen here.",
            "L_f = sup |d/dx sin(x^5)/(1+x^4)| = 5 (approached as |x| -> inf).",
            "The closed loop is GAS but not exponentially stable (x' ~ -x^3 near 0).",
        ),
    )


def _linear_scalar() -> Example:
    design = state_feedback(
        linear_scalar_system(), linear_controller([[-4.0]], "alpha = -4 x"), d=1.0, L_f=1.0, eps=1.0, m=5
    )
    return Example(
        "linear-scalar",
        "x' = x + 0.5 u(t - 1), alpha = -4x, m = 5 (Theorem 1)",
        design,
        ConstantHistory([1.0]),
        ConstantHistory([0.0]),
        20.0,
        "reference system",
        ("Error dynamics e_1' = e_1 - 2 e_1(t - 0.2): rate from the Lambert W function.",),
    )


def _chain3() -> Example:
    sys_, K, Lg = strict_feedback_chain(3)
    design = output_feedback(
        sys_,
        linear_controller(K, "LQR gain"),
        luenberger(sys_, Lg),
        d=0.5,
        tau=0.5,
        L_F=float(np.linalg.norm(Lg)) + 2.0,
        L_h=1.0,
        eps=0.5,
        m=40,
    )
    return Example(
        "chain-3",
        "Remark 2 strict-feedback chain, n = 3, d = tau = 0.5",
        design,
        ConstantHistory([0.5, 0.0, 0.0]),
        ConstantHistory([0.0, 0.0, 0.0]),
        30.0,
        "Remark 2",
        ("L_F here is a rough value for the gain; check_assumptions gives certified bounds.",),
    )


EXAMPLES: dict[str, Callable[[], Example]] = {
    "pendulum-s1": lambda: _pendulum_state("pendulum-s1", 2.0, 1.0, 4, "Figs. 1-2"),
    "pendulum-s2": lambda: _pendulum_state("pendulum-s2", 4.0, 2.0, 8, "Figs. 3-4"),
    "pendulum-o1": _pendulum_output,
    "scalar-cubic": _scalar_cubic,
    "linear-scalar": _linear_scalar,
    "chain-3": _chain3,
}


def get_example(name: str) -> Example:
    """Return the example called ``name`` (see the module docstring)."""
    if not isinstance(name, str) or name not in EXAMPLES:
        raise InputError("name", name, f"must be one of {sorted(EXAMPLES)}", "pick a listed example")
    return EXAMPLES[name]()
