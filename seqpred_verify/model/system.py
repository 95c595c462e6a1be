"""Retarded systems x'(t) = f(x(t), x(t - delta_1), ..., x(t - delta_k), u(t - d)), y(t) = h(x(t - tau)).

This is the plant (s1)-(y) of the paper with pointwise state delays (Remark 1, eq. (s4)). The input
delay ``d`` and output delay ``tau`` belong to the design and the closed loop, not to the plant.

Vector fields are vectorised over leading batch axes::

    f(x, xd, u) -> dx      x: (..., n)   xd: (..., k, n)   u: (..., p)   dx: (..., n)
    h(x) -> y              x: (..., n)   y: (..., q)

``xd[..., j, :]`` is ``x(t - delays[j])``. :func:`lure_system` builds ``f`` from the structured
(Lur'e) form and keeps its matrices for the certificates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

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
    """

    f: VectorField
    n: int
    p: int
    delays: tuple[float, ...] = ()
    h: OutputMap | None = None
    q: int = 0
    name: str = "system"
    structure: LureStructure | None = None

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
        self._probe()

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


def lure_system(
    A0: object,
    B: object,
    *,
    delayed: Sequence[tuple[float, object]] = (),
    E: object | None = None,
    C0: object | None = None,
    C_delayed: Sequence[object] | None = None,
    phi: Nonlinearity | Sequence[Nonlinearity] = (),
    H: object | None = None,
    name: str = "lure system",
) -> RetardedSystem:
    """Build a structured (Lur'e) retarded system and keep its matrices.

    ``x' = A0 x + sum_j A_j x(t - delta_j) + B u + E phi(C0 x + sum_j C_j x(t - delta_j))``, ``y = H x``.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
    B : array_like, shape (n, p)
    delayed : sequence of (delta_j, A_j)
        State delays and their matrices, A_j of shape (n, n).
    E : array_like, shape (n, r), optional
    C0 : array_like, shape (r, n), optional
    C_delayed : sequence of array_like, each (r, n), optional
        One per delay (zero when omitted).
    phi : Nonlinearity or sequence of r Nonlinearity
    H : array_like, shape (q, n), optional
        Linear output matrix.
    name : str
    """
    A0 = as_array("A0", A0, ndim=2)
    n = A0.shape[0]
    if A0.shape != (n, n):
        raise InputError("A0", A0, f"must be square, got {A0.shape}", "pass an (n, n) matrix")
    B = as_array("B", B)
    if B.ndim == 1:
        B = B[:, None]
    if B.ndim != 2 or B.shape[0] != n:
        raise InputError("B", B, f"must have shape ({n}, p)", "pass an (n, p) input matrix")
    delayed = list(delayed)
    if not all(isinstance(pair, (tuple, list)) and len(pair) == 2 for pair in delayed):
        raise InputError(
            "delayed", delayed, "must be a sequence of (delta_j, A_j) pairs", "pass e.g. delayed=[(1.0, A1)]"
        )
    delays = delays_tuple("delayed delays", [d for d, _ in delayed]) if delayed else ()
    A = np.stack([A0] + [as_array(f"A_{j + 1}", M, shape=(n, n)) for j, (_, M) in enumerate(delayed)])
    phis = (phi,) if isinstance(phi, Nonlinearity) else tuple(phi)
    r = len(phis)
    if r:
        E = as_array("E", E, shape=(n, r))
        C0 = as_array("C0", C0, shape=(r, n))
        Cd = (
            [np.zeros((r, n))] * len(delays)
            if C_delayed is None
            else [as_array(f"C_delayed[{j}]", M, shape=(r, n)) for j, M in enumerate(C_delayed)]
        )
        if len(Cd) != len(delays):
            raise InputError(
                "C_delayed",
                C_delayed,
                f"must have one matrix per delay ({len(delays)})",
                "pass zeros for delays that do not enter phi",
            )
        C = np.stack([C0] + Cd)
    else:
        E, C = np.zeros((n, 0)), np.zeros((len(delays) + 1, 0, n))
    Hm = None if H is None else as_array("H", H, ndim=2)
    if Hm is not None and Hm.shape[1] != n:
        raise InputError("H", H, f"must have shape (q, {n})", "pass a (q, n) output matrix")
    for arr in (A, B, E, C) + ((Hm,) if Hm is not None else ()):
        arr.setflags(write=False)
    s = LureStructure(A=A, B=B, E=E, C=C, phi=phis, H=Hm)
    return RetardedSystem(
        f=s.f,
        n=n,
        p=B.shape[1],
        delays=delays,
        h=None if Hm is None else s.h,
        q=0 if Hm is None else Hm.shape[0],
        name=name,
        structure=s,
    )
