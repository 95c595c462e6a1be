"""Initial histories: continuous functions on [-r, 0], batched (batch axis first).

A history is evaluated at an array of times ``s`` (shape ``(S,)``, ``s <= 0``) and returns an array
of shape ``(B, S, n)``: ``B`` batch members, ``n`` components. Histories compose:
:func:`stack_histories` joins them along the batch axis, :func:`concat_histories` along the
component axis (plant state beside predictor states).

All histories here are continuous on [-r, 0]; the paper's solution theory (x_0 in C([-delta,0], R^n),
Section II) requires it. Outside its knots a piecewise-linear history is held constant, which keeps
it continuous.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .._validate import as_array, positive, positive_int
from ..errors import InputError

__all__ = [
    "History",
    "ConstantHistory",
    "PiecewiseLinearHistory",
    "FourierHistory",
    "PolynomialHistory",
    "CallableHistory",
    "StackedHistory",
    "ConcatHistory",
    "constant",
    "stack_histories",
    "concat_histories",
    "as_history",
    "random_histories",
]


class History:
    """Base class: a batch of ``batch`` continuous functions [-r, 0] -> R^n."""

    batch: int
    n: int

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """Evaluate at times ``s`` (any shape ``(S,)``); returns ``(batch, S, n)``."""
        s = np.atleast_1d(as_array("s", s))
        if s.ndim != 1:
            raise InputError("s", s, "must be a scalar or a 1-D array of times", "pass a 1-D array")
        out = self._evaluate(s)
        return np.broadcast_to(out, (self.batch, s.size, self.n))

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def _batch_values(name: str, value: object) -> np.ndarray:
    arr = as_array(name, value)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] == 0 or arr.shape[0] == 0:
        raise InputError(
            name,
            value,
            "must have shape (n,) or (batch, n) with n >= 1 and batch >= 1",
            "pass one vector per batch member",
        )
    return arr


@dataclass(frozen=True, eq=False)
class ConstantHistory(History):
    """phi(s) = value for every s; ``value`` has shape ``(n,)`` or ``(batch, n)``."""

    value: npt.ArrayLike

    def __post_init__(self) -> None:
        v = _batch_values("value", self.value)
        v.setflags(write=False)
        object.__setattr__(self, "value", v)
        object.__setattr__(self, "batch", v.shape[0])
        object.__setattr__(self, "n", v.shape[1])

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        v = np.asarray(self.value)
        return np.broadcast_to(v[:, None, :], (self.batch, s.size, self.n))


@dataclass(frozen=True, eq=False)
class PiecewiseLinearHistory(History):
    """Linear interpolation between knots ``times`` (strictly increasing, shape ``(K,)``).

    ``values`` has shape ``(K, n)`` or ``(batch, K, n)``; held constant outside the knots.
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = as_array("times", self.times, ndim=1)
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise InputError(
                "times",
                self.times,
                "must be a non-empty, strictly increasing 1-D array",
                "sort the knots and remove duplicates",
            )
        v = as_array("values", self.values)
        if v.ndim == 2:
            v = v[None]
        if v.ndim != 3 or v.shape[1] != t.size or v.shape[2] == 0:
            raise InputError(
                "values",
                self.values,
                f"must have shape ({t.size}, n) or (batch, {t.size}, n)",
                "give one value per knot",
            )
        for a in (t, v):
            a.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "batch", v.shape[0])
        object.__setattr__(self, "n", v.shape[2])

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        t = self.times
        if t.size == 1:
            return np.broadcast_to(self.values[:, :1, :], (self.batch, s.size, self.n))
        sc = np.clip(s, t[0], t[-1])
        i = np.clip(np.searchsorted(t, sc, side="right") - 1, 0, t.size - 2)
        w = ((sc - t[i]) / (t[i + 1] - t[i]))[None, :, None]
        return (1.0 - w) * self.values[:, i, :] + w * self.values[:, i + 1, :]


@dataclass(frozen=True, eq=False)
class FourierHistory(History):
    """phi(s) = mean + sum_k [a_k cos(2 pi k s / period) + b_k sin(2 pi k s / period)].

    ``mean`` has shape ``(batch, n)``; ``cos`` and ``sin`` have shape ``(batch, K, n)``.
    """

    mean: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    period: float

    def __post_init__(self) -> None:
        mean = _batch_values("mean", self.mean)
        c = as_array("cos", self.cos, ndim=3)
        s = as_array("sin", self.sin, ndim=3)
        if c.shape != s.shape or c.shape[0] != mean.shape[0] or c.shape[2] != mean.shape[1]:
            raise InputError(
                "cos",
                self.cos,
                f"cos and sin must both have shape (batch, K, n) = "
                f"({mean.shape[0]}, K, {mean.shape[1]}); got {c.shape} and {s.shape}",
                "give coefficient arrays matching mean",
            )
        for a in (mean, c, s):
            a.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cos", c)
        object.__setattr__(self, "sin", s)
        object.__setattr__(self, "period", positive("period", self.period))
        object.__setattr__(self, "batch", mean.shape[0])
        object.__setattr__(self, "n", mean.shape[1])

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        k = np.arange(1, self.cos.shape[1] + 1)
        arg = 2.0 * np.pi * np.outer(s, k) / self.period  # (S, K)
        return (
            self.mean[:, None, :]
            + np.einsum("sk,bkn->bsn", np.cos(arg), self.cos)
            + np.einsum("sk,bkn->bsn", np.sin(arg), self.sin)
        )


@dataclass(frozen=True, eq=False)
class PolynomialHistory(History):
    """phi(s) = sum_j coeffs[:, j, :] s**j; ``coeffs`` has shape ``(deg+1, n)`` or ``(batch, deg+1, n)``."""

    coeffs: np.ndarray

    def __post_init__(self) -> None:
        c = as_array("coeffs", self.coeffs)
        if c.ndim == 2:
            c = c[None]
        if c.ndim != 3 or c.shape[1] == 0 or c.shape[2] == 0:
            raise InputError(
                "coeffs",
                self.coeffs,
                "must have shape (deg+1, n) or (batch, deg+1, n)",
                "give the coefficients of s**0, s**1, ... per component",
            )
        c.setflags(write=False)
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "batch", c.shape[0])
        object.__setattr__(self, "n", c.shape[2])

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        powers = s[:, None] ** np.arange(self.coeffs.shape[1])[None, :]  # (S, J)
        return np.einsum("sj,bjn->bsn", powers, self.coeffs)


@dataclass(frozen=True, eq=False)
class CallableHistory(History):
    """A user function ``func(s) -> (batch, S, n)`` (or broadcastable to it), vectorised over ``s``.

    The function must be continuous on [-r, 0]; its output is checked for shape and finiteness
    when first evaluated.
    """

    func: Callable[[np.ndarray], np.ndarray]
    batch: int
    n: int

    def __post_init__(self) -> None:
        if not callable(self.func):
            raise InputError("func", self.func, "must be callable as func(s)", "pass a vectorised function of s")
        object.__setattr__(self, "batch", positive_int("batch", self.batch))
        object.__setattr__(self, "n", positive_int("n", self.n))

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        raw = self.func(s)
        if np.iscomplexobj(raw):
            raise InputError("func", self.func, "returned complex values", "return real values")
        out = np.asarray(raw, dtype=float)
        try:
            out = np.broadcast_to(out, (self.batch, s.size, self.n))
        except ValueError:
            raise InputError(
                "func",
                self.func,
                f"must return an array broadcastable to (batch, S, n) = "
                f"({self.batch}, {s.size}, {self.n}); got shape {out.shape}",
                "vectorise the history over s and return (batch, len(s), n)",
            ) from None
        if not np.all(np.isfinite(out)):
            raise InputError("func", self.func, "returned non-finite values", "return finite values on [-r, 0]")
        return out


@dataclass(frozen=True, eq=False)
class StackedHistory(History):
    """Histories joined along the batch axis."""

    parts: tuple[History, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise InputError("histories", self.parts, "must contain at least one history", "pass a history")
        ns = {p.n for p in self.parts}
        if len(ns) != 1:
            raise InputError(
                "histories",
                self.parts,
                f"must all have the same n, got {sorted(ns)}",
                "stack histories of the same dimension",
            )
        object.__setattr__(self, "batch", sum(p.batch for p in self.parts))
        object.__setattr__(self, "n", ns.pop())

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        return np.concatenate([p(s) for p in self.parts], axis=0)


@dataclass(frozen=True, eq=False)
class ConcatHistory(History):
    """Histories joined along the component axis (all with the same batch, or batch 1 broadcast)."""

    parts: tuple[History, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise InputError("histories", self.parts, "must contain at least one history", "pass a history")
        batches = {p.batch for p in self.parts} - {1}
        if len(batches) > 1:
            raise InputError(
                "histories",
                self.parts,
                f"batch sizes must agree (or be 1), got {sorted(batches)}",
                "give every part the same batch size",
            )
        object.__setattr__(self, "batch", batches.pop() if batches else 1)
        object.__setattr__(self, "n", sum(p.n for p in self.parts))

    def _evaluate(self, s: np.ndarray) -> np.ndarray:
        return np.concatenate([np.broadcast_to(p(s), (self.batch, s.size, p.n)) for p in self.parts], axis=-1)


def constant(value: object) -> ConstantHistory:
    """Shorthand for :class:`ConstantHistory`."""
    return ConstantHistory(np.asarray(value, dtype=float) if not isinstance(value, np.ndarray) else value)


def _histories_arg(histories: object) -> tuple[History, ...]:
    items: tuple[object, ...] = tuple(histories) if isinstance(histories, Iterable) else ()
    parts = tuple(h for h in items if isinstance(h, History))
    if not parts or len(parts) != len(items):
        raise InputError(
            "histories",
            histories,
            "must be a non-empty sequence of History objects",
            "build them with seqpred_verify.model.history (e.g. ConstantHistory)",
        )
    return parts


def stack_histories(histories: Sequence[History]) -> History:
    """Join histories along the batch axis."""
    histories = _histories_arg(histories)
    return histories[0] if len(histories) == 1 else StackedHistory(histories)


def concat_histories(histories: Sequence[History]) -> History:
    """Join histories along the component axis."""
    histories = _histories_arg(histories)
    return histories[0] if len(histories) == 1 else ConcatHistory(histories)


def as_history(name: str, value: object, n: int) -> History:
    """Accept a :class:`History` or an array-like constant value (a scalar fills all ``n`` components)."""
    if isinstance(value, History):
        hist = value
    else:
        arr = as_array(name, value)
        hist = ConstantHistory(np.full(n, float(arr)) if arr.ndim == 0 else arr)
    if hist.n != n:
        raise InputError(
            name,
            value,
            f"must have n = {n} components, got {hist.n}",
            f"give a history with {n} components per batch member",
        )
    return hist


def random_histories(rng: np.random.Generator, batch: int, n: int, window: float, amplitude: float) -> FourierHistory:
    """Seeded random Fourier histories on ``[-window, 0]``: a mean of magnitude in ``[0.1, 1] amplitude`` with
    random sign (never zero) and two harmonics of size up to ``0.3 amplitude``."""
    mean = rng.choice([-1.0, 1.0], size=(batch, n)) * rng.uniform(0.1, 1.0, size=(batch, n)) * amplitude
    cos, sin = (rng.uniform(-0.3, 0.3, size=(batch, 2, n)) * amplitude for _ in range(2))
    return FourierHistory(mean, cos, sin, period=2.0 * window)
