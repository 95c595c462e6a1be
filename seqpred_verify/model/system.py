"""Retarded systems x'(t) = f(x(t), x(t - delta_1), ..., x(t - delta_k), u(t - d)), y(t) = h(x(t - tau)).

This is the plant (s1)-(y) of the paper with pointwise state delays (Remark 1, eq. (s4)). The input
delay ``d`` and output delay ``tau`` belong to the design and the closed loop, not to the plant.

Vector fields are vectorised over leading batch axes::

    f(x, xd, u) -> dx      x: (..., n)   xd: (..., k, n)   u: (..., p)   dx: (..., n)
    h(x) -> y              x: (..., n)   y: (..., q)

``xd[..., j, :]`` is ``x(t - delays[j])``. :func:`lure_system` builds ``f`` from the structured
(Lur'e) form and keeps its matrices for the certificates.

Systems carry the names and units of their states, inputs and outputs (``state_names=``, ``state_units=``,
``input_names=``, ...); figures, tables and messages use them (:meth:`RetardedSystem.state_label`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_array, delays_tuple, positive_int
from ..errors import InputError
from .nonlinearity import SAT, SIN, TANH, Nonlinearity

__all__ = [
    "VectorField",
    "OutputMap",
    "Nonlinearity",
    "SIN",
    "TANH",
    "SAT",
    "LureStructure",
    "RetardedSystem",
    "lure_system",
]

VectorField = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
OutputMap = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class LureStructure:
    """Matrices of the structured form
    ``f = A[0] x + sum_j A[j] x(t - delta_j) + B u + E phi(C[0] x + sum_j C[j] x(t - delta_j))``.

    Attributes
    ----------
    A : ndarray, shape (k+1, n, n)
    B : ndarray, shape (n, p)
    E : ndarray, shape (n, r)
    C : ndarray, shape (k+1, r, n)
    phi : tuple of Nonlinearity, length r
    H : ndarray, shape (q, n) or None
        Linear output map ``y = H x``, when the output is linear.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    phi: tuple[Nonlinearity, ...]
    H: np.ndarray | None = None

    @property
    def slope_min(self) -> np.ndarray:
        """Lower slope bounds, shape (r,)."""
        return np.array([p.slope_min for p in self.phi])

    @property
    def slope_max(self) -> np.ndarray:
        """Upper slope bounds, shape (r,)."""
        return np.array([p.slope_max for p in self.phi])

    def f(self, x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Evaluate the structured vector field (vectorised)."""
        A, C = self.A, self.C
        out = x @ A[0].T + u @ self.B.T
        for j in range(1, A.shape[0]):
            out = out + xd[..., j - 1, :] @ A[j].T
        if self.phi:
            v = x @ C[0].T
            for j in range(1, C.shape[0]):
                v = v + xd[..., j - 1, :] @ C[j].T
            if all(p is self.phi[0] for p in self.phi):  # one nonlinearity for every channel: one call
                w = self.phi[0](v)
            else:
                w = np.stack([p(v[..., i]) for i, p in enumerate(self.phi)], axis=-1)
            out = out + w @ self.E.T
        return out

    def h(self, x: np.ndarray) -> np.ndarray:
        """Evaluate the linear output ``H x``."""
        assert self.H is not None
        return x @ self.H.T


@dataclass(frozen=True, eq=False)
class RetardedSystem:
    """A retarded control system with pointwise state delays (paper (s1)-(y), Remark 1).

    Parameters
    ----------
    f : callable
        ``f(x, xd, u)``, vectorised (module docstring). The paper requires ``f(0, 0) = 0`` and global
        Lipschitz continuity (Lf); these are checked by :mod:`seqpred_verify.verify.checks`, not here.
    n, p : int
        State and input dimensions.
    delays : tuple of float
        State delays ``delta_1..delta_k`` (may be empty).
    h : callable, optional
        Output map ``h(x)`` with ``q`` outputs (for output feedback).
    q : int
        Output dimension (0 without output).
    name : str
        Label used in reports.
    structure : LureStructure, optional
        The structured form, when ``f`` was built from one.
    state_names, input_names, output_names : sequence of str, optional
        One name per state component, input and output (default ``x_1..x_n``, ``u_1..u_p``, ``y_1..y_q``;
        ``x``, ``u``, ``y`` when there is only one). A single string is accepted for a dimension of 1.
    state_units, input_units, output_units : sequence of str, optional
        One unit per component, e.g. ``("rad", "rad/s")``; ``""`` (the default) means none stated (labels
        then show the bare name, not a made-up "dimensionless").
    """

    f: VectorField
    n: int
    p: int
    delays: tuple[float, ...] = ()
    h: OutputMap | None = None
    q: int = 0
    name: str = "system"
    structure: LureStructure | None = None
    state_names: Sequence[str] = ()
    state_units: Sequence[str] = ()
    input_names: Sequence[str] = ()
    input_units: Sequence[str] = ()
    output_names: Sequence[str] = ()
    output_units: Sequence[str] = ()

    def __post_init__(self) -> None:
        if not callable(self.f):
            raise InputError("f", self.f, "must be callable as f(x, xd, u)", "pass a vectorised function")
        object.__setattr__(self, "n", positive_int("n", self.n))
        object.__setattr__(self, "p", positive_int("p", self.p))
        object.__setattr__(
            self, "delays", delays_tuple("delays", self.delays) if len(np.atleast_1d(self.delays)) else ()
        )
        if self.h is not None:
            object.__setattr__(self, "q", positive_int("q", self.q))
        elif self.q:
            raise InputError("q", self.q, "must be 0 when no output map h is given", "pass h, or q=0")
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError("name", self.name, "must be a non-empty string", "name the system, e.g. name='pendulum'")
        for what, symbol, size in (("state", "x", self.n), ("input", "u", self.p), ("output", "y", self.q)):
            names = _strings(f"{what}_names", getattr(self, f"{what}_names"), size, what)
            if not names:
                names = (symbol,) if size == 1 else tuple(f"{symbol}_{j + 1}" for j in range(size))
            elif len(set(names)) != len(names):
                raise InputError(f"{what}_names", names, "must not repeat a name", f"give each {what} its own name")
            units = _strings(f"{what}_units", getattr(self, f"{what}_units"), size, what) or ("",) * size
            object.__setattr__(self, f"{what}_names", names)
            object.__setattr__(self, f"{what}_units", units)
        self._probe()

    def state_label(self, j: int) -> str:
        """``"theta (rad)"``: the name of state component ``j`` (0-based) with its unit, if one was given."""
        return _label(self.state_names[j], self.state_units[j])

    def input_label(self, j: int) -> str:
        """The name of input ``j`` with its unit."""
        return _label(self.input_names[j], self.input_units[j])

    def output_label(self, j: int) -> str:
        """The name of output ``j`` with its unit."""
        return _label(self.output_names[j], self.output_units[j])

    @property
    def units_summary(self) -> str:
        """One line naming every signal with its unit (``"theta in rad, ..., u in N m"``)."""
        parts = [
            f"{name} in {unit}" if unit else f"{name} (no unit given)"
            for names, units in (
                (self.state_names, self.state_units),
                (self.input_names, self.input_units),
                (self.output_names, self.output_units),
            )
            for name, unit in zip(names, units, strict=True)
        ]
        return ", ".join(parts)

    @property
    def k(self) -> int:
        """Number of state delays."""
        return len(self.delays)

    @property
    def max_delay(self) -> float:
        """The largest state delay (0 without state delays)."""
        return max(self.delays, default=0.0)

    def _probe(self) -> None:
        """Call f (and h) once on a small random batch to check shapes and finiteness."""
        rng = np.random.default_rng(0)
        x = rng.standard_normal((3, self.n))
        xd = rng.standard_normal((3, self.k, self.n))
        u = rng.standard_normal((3, self.p))
        try:
            out = np.asarray(self.f(x, xd, u), dtype=float)
        except Exception as exc:  # the user's function failed: say where and with which shapes
            raise InputError(
                "f",
                self.f,
                f"raised {type(exc).__name__}: {exc} when called with x{x.shape}, xd{xd.shape}, u{u.shape}",
                "vectorise f over leading batch axes",
            ) from exc
        if out.shape != (3, self.n):
            raise InputError(
                "f",
                self.f,
                f"must return shape (..., n) = (3, {self.n}) for a batch of 3, returned {out.shape}",
                "return one derivative per state component",
            )
        if not np.all(np.isfinite(out)):
            raise InputError(
                "f",
                self.f,
                "returned non-finite values on a standard normal batch",
                "make f finite everywhere (the paper's f is globally Lipschitz)",
            )
        if self.h is not None:
            try:
                y = np.asarray(self.h(x), dtype=float)
            except Exception as exc:
                raise InputError(
                    "h",
                    self.h,
                    f"raised {type(exc).__name__}: {exc} when called with x{x.shape}",
                    "vectorise h over leading batch axes",
                ) from exc
            if y.shape != (3, self.q):
                raise InputError(
                    "h",
                    self.h,
                    f"must return shape (..., q) = (3, {self.q}), returned {y.shape}",
                    "return q outputs per batch member",
                )


def _label(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit else name


def _strings(argument: str, value: object, size: int, what: str) -> tuple[str, ...]:
    """Names or units: empty, or ``size`` strings (a bare string counts as one when ``size == 1``)."""
    if isinstance(value, str):
        if size != 1:
            raise InputError(
                argument,
                value,
                f"must be a sequence of {size} strings (one per {what}), not a single string",
                f"pass e.g. {argument}=({', '.join(repr(f'{what[0]}{j + 1}') for j in range(min(size, 3)))}"
                f"{', ...' if size > 3 else ''})",
            )
        value = (value,)
    try:
        items: tuple[Any, ...] = tuple(value)  # type: ignore[arg-type]
    except TypeError:
        raise InputError(argument, value, "must be a sequence of strings", f"pass one string per {what}") from None
    if items and (len(items) != size or not all(isinstance(v, str) for v in items)):
        raise InputError(
            argument,
            value,
            f"must hold exactly {size} string(s), one per {what} (got {len(items)})",
            f"pass {size} string(s), or leave {argument} out for the defaults",
        )
    return items


def _given(value: object) -> bool:
    """A matrix argument that holds something (an empty array, as a structure with r = 0 stores, holds nothing)."""
    try:
        return bool(np.size(value))  # type: ignore[arg-type]
    except (TypeError, ValueError):  # not array-like: given (and then refused by the caller)
        return True


def _delay_map(argument: str, value: object, fix: str) -> list[tuple[float, object]]:
    """``{delta: M}`` or ``[(delta, M), ...]`` as a list of pairs (delays checked, repeats refused)."""
    try:
        items = list(value.items()) if isinstance(value, Mapping) else list(value)  # type: ignore[call-overload]
    except TypeError:
        raise InputError(argument, value, "must be a mapping {delta_j: matrix} or a sequence of pairs", fix) from None
    if not all(isinstance(pair, (tuple, list)) and len(pair) == 2 for pair in items):
        raise InputError(argument, value, "must be a mapping {delta_j: matrix} or a sequence of (delta_j, matrix)", fix)
    delays = delays_tuple(f"{argument} delays", [d for d, _ in items]) if items else ()
    if len(set(delays)) != len(delays):
        raise InputError(
            argument, value, f"must not repeat a delay (got {list(delays)})", "merge the matrices of a delay"
        )
    return [(d, M) for d, (_, M) in zip(delays, items, strict=True)]


def _plant_matrices(A0: object, B: object) -> tuple[np.ndarray, np.ndarray]:
    """``A0`` (square) and ``B`` (a vector is one input column) of :func:`lure_system`, checked."""
    A0m = as_array("A0", A0, ndim=2)
    n = A0m.shape[0]
    if A0m.shape != (n, n):
        raise InputError("A0", A0m, f"must be square, got {A0m.shape}", "pass an (n, n) matrix")
    Bm = as_array("B", B)
    if Bm.ndim == 1:
        Bm = Bm[:, None]
    if Bm.ndim != 2 or Bm.shape[0] != n:
        raise InputError("B", Bm, f"must have shape ({n}, p)", "pass an (n, p) input matrix")
    return A0m, Bm


def _argument_delays(
    C_delayed: Sequence[object] | Mapping[float, object] | None, delays: list[float], r: int, n: int
) -> dict[float, np.ndarray]:
    """The delayed arguments ``{delta_j: C_j}`` of phi; a delay keyed in a mapping is appended to ``delays``."""
    try:
        mats: list[Any] = list(C_delayed.values()) if isinstance(C_delayed, Mapping) else list(C_delayed or ())
    except TypeError:
        raise InputError(
            "C_delayed", C_delayed, "must be a mapping {delta_j: C_j} or a sequence of matrices", "pass e.g. {1.0: C1}"
        ) from None
    if not r and any(_given(M) for M in mats):
        raise InputError("C_delayed", C_delayed, "needs a nonlinearity phi", "pass phi=..., or leave C_delayed out")
    if not r or C_delayed is None:
        return {}
    if isinstance(C_delayed, Mapping):
        by_delay = {}
        for d, M in _delay_map("C_delayed", C_delayed, "pass e.g. C_delayed={1.0: C1}"):
            by_delay[d] = as_array(f"C_delayed[{d:g}]", M, shape=(r, n))
            if d not in delays:
                delays.append(d)
        return by_delay
    if len(mats) != len(delays):
        raise InputError(
            "C_delayed",
            C_delayed,
            f"must have one matrix per delay of `delayed` ({len(delays)}) when given as a sequence",
            "key them by the delay instead: C_delayed={delta: C}",
        )
    return {d: as_array(f"C_delayed[{j}]", M, shape=(r, n)) for j, (d, M) in enumerate(zip(delays, mats, strict=True))}


def _nonlinear_part(
    E: object | None, C0: object | None, by_delay: dict[float, np.ndarray], delays: list[float], r: int, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """``E`` (n, r) and the stacked arguments ``C`` (k + 1, r, n); empty when there is no phi (then none given)."""
    if not r:
        for argument, value in (("E", E), ("C0", C0)):
            if value is not None and _given(value):
                raise InputError(argument, value, "needs a nonlinearity phi", f"pass phi=..., or leave {argument} out")
        return np.zeros((n, 0)), np.zeros((len(delays) + 1, 0, n))
    Em = as_array("E", E, shape=(n, r))
    C0m = np.zeros((r, n)) if C0 is None else as_array("C0", C0, shape=(r, n))
    return Em, np.stack([C0m] + [by_delay.get(d, np.zeros((r, n))) for d in delays])


def _output_matrix(H: object | None, n: int) -> np.ndarray | None:
    Hm = None if H is None else as_array("H", H, ndim=2)
    if Hm is not None and Hm.shape[1] != n:
        raise InputError("H", H, f"must have shape (q, {n})", "pass a (q, n) output matrix")
    return Hm


def lure_system(
    A0: object,
    B: object,
    *,
    delayed: Sequence[tuple[float, object]] | Mapping[float, object] = (),
    E: object | None = None,
    C0: object | None = None,
    C_delayed: Sequence[object] | Mapping[float, object] | None = None,
    phi: Nonlinearity | Sequence[Nonlinearity] = (),
    H: object | None = None,
    name: str = "lure system",
    state_names: Sequence[str] = (),
    state_units: Sequence[str] = (),
    input_names: Sequence[str] = (),
    input_units: Sequence[str] = (),
    output_names: Sequence[str] = (),
    output_units: Sequence[str] = (),
) -> RetardedSystem:
    """Build a structured (Lur'e) retarded system and keep its matrices.

    ``x' = A0 x + sum_j A_j x(t - delta_j) + B u + E phi(C0 x + sum_j C_j x(t - delta_j))``, ``y = H x``
    (the plant (s1)-(y) with pointwise delays, Remark 1). The certificates of
    :func:`~seqpred_verify.verify.checks.check_assumptions` (LipSDP bounds on (Lf), the Lyapunov-Krasovskii
    certificates of Assumptions 1, 2 and 4) need this form.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
    B : array_like, shape (n, p)
    delayed : mapping {delta_j: A_j} or sequence of (delta_j, A_j)
        State delays that enter linearly, with their matrices A_j of shape (n, n).
    E : array_like, shape (n, r), optional
    C0 : array_like, shape (r, n), optional
        Undelayed argument of phi (zero when omitted).
    C_delayed : mapping {delta_j: C_j} or sequence of array_like, optional
        Delayed arguments of phi, each (r, n). As a mapping, keyed by the delay: a delay that is not in
        ``delayed`` is added (its A_j is zero), so ``phi(x(t - 1))`` needs no dummy matrix:
        ``C_delayed={1.0: C1}``. As a sequence, one matrix per entry of ``delayed``, in its order.
    phi : Nonlinearity or sequence of r Nonlinearity
    H : array_like, shape (q, n), optional
        Linear output matrix.
    name : str
    state_names, state_units, input_names, input_units, output_names, output_units : sequence of str
        Names and units (:class:`RetardedSystem`).

    Examples
    --------
    ``x' = -x + u + 0.5 tanh(x(t - 1))``::

        lure_system([[-1.0]], [[1.0]], E=[[0.5]], C_delayed={1.0: [[1.0]]}, phi=TANH)
    """
    A0m, Bm = _plant_matrices(A0, B)
    n = A0m.shape[0]
    linear = _delay_map("delayed", delayed, "pass e.g. delayed={1.0: A1} or delayed=[(1.0, A1)]")
    delays = [d for d, _ in linear]
    phis = (phi,) if isinstance(phi, Nonlinearity) else tuple(phi)
    by_delay = _argument_delays(C_delayed, delays, len(phis), n)
    A_of = {d: as_array(f"A_{j + 1}", M, shape=(n, n)) for j, (d, M) in enumerate(linear)}
    A = np.stack([A0m] + [A_of.get(d, np.zeros((n, n))) for d in delays])
    Em, C = _nonlinear_part(E, C0, by_delay, delays, len(phis), n)
    Hm = _output_matrix(H, n)
    for arr in (A, Bm, Em, C) + ((Hm,) if Hm is not None else ()):
        arr.setflags(write=False)
    s = LureStructure(A=A, B=Bm, E=Em, C=C, phi=phis, H=Hm)
    return RetardedSystem(
        f=s.f,
        n=n,
        p=Bm.shape[1],
        delays=tuple(delays),
        h=None if Hm is None else s.h,
        q=0 if Hm is None else Hm.shape[0],
        name=name,
        structure=s,
        state_names=state_names,
        state_units=state_units,
        input_names=input_names,
        input_units=input_units,
        output_names=output_names,
        output_units=output_units,
    )
