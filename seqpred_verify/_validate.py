"""Argument checks shared by the public API; each failure raises :class:`InputError`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import InputError

#: Largest integer argument (dimensions, counts) accepted anywhere: beyond it no array could be allocated.
MAX_INT = 10**7

__all__ = ["as_array", "positive", "nonnegative", "positive_int", "delays_tuple", "finite_array", "real_result"]


def as_array(
    name: str, value: object, *, ndim: int | None = None, shape: Sequence[int | None] | None = None, fix: str = ""
) -> np.ndarray:
    """Convert ``value`` to a finite float64 array and check its rank and shape.

    ``shape`` may contain ``None`` for a free axis. Raises :class:`InputError` for values that are
    not numeric, not finite, or of the wrong rank or shape.
    """
    try:
        raw = np.asarray(value)
        if np.iscomplexobj(raw):
            raise InputError(name, value, "must be real, not complex", fix or "pass real numbers")
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(
            name,
            value,
            f"must be a real numeric array ({exc})",
            fix or "pass a list or numpy array of real numbers (not ragged)",
        ) from None
    if ndim is not None and arr.ndim != ndim:
        raise InputError(
            name, value, f"must have {ndim} dimension(s), got {arr.ndim}", fix or f"reshape it to {ndim} dimension(s)"
        )
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise InputError(
                name, value, f"must have shape {want}, got {arr.shape}", fix or f"pass an array of shape {want}"
            )
    if not np.all(np.isfinite(arr)):
        raise InputError(
            name, value, "must contain only finite numbers (no nan or inf)", fix or "replace the non-finite entries"
        )
    return arr


def finite_array(name: str, value: object, fix: str = "") -> np.ndarray:
    """Convert ``value`` to a finite float64 array of any shape."""
    return as_array(name, value, fix=fix)


def positive(name: str, value: object, fix: str = "") -> float:
    """Return ``value`` as a float, checking that it is finite and > 0."""
    v = _scalar(name, value, fix)
    if not v > 0:
        raise InputError(name, value, "must be finite and > 0", fix or f"pass a positive {name}")
    return v


def nonnegative(name: str, value: object, fix: str = "") -> float:
    """Return ``value`` as a float, checking that it is finite and >= 0."""
    v = _scalar(name, value, fix)
    if not v >= 0:
        raise InputError(name, value, "must be finite and >= 0", fix or f"pass a non-negative {name}")
    return v


def positive_int(name: str, value: object, fix: str = "") -> int:
    """Return ``value`` as an int, checking that it is an integer >= 1."""
    if isinstance(value, (int, np.integer, float, np.floating)) and not isinstance(value, bool) and value > MAX_INT:
        raise InputError(name, value, f"must be at most {MAX_INT:.0e}", fix or f"pass a smaller {name}")
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer() and value >= 1:
            return int(value)
        raise InputError(name, value, "must be an integer >= 1", fix or f"pass a positive integer {name}")
    if value < 1:
        raise InputError(name, value, "must be an integer >= 1", fix or f"pass a positive integer {name}")
    return int(value)


def delays_tuple(name: str, value: object, fix: str = "") -> tuple[float, ...]:
    """Return a tuple of delays, each finite and > 0 (a scalar is accepted as one delay)."""
    arr = np.atleast_1d(as_array(name, value, fix=fix))
    if arr.ndim != 1:
        raise InputError(
            name, value, "must be a scalar or a 1-D sequence of delays", fix or "pass e.g. delays=(1.0, 2.5)"
        )
    if np.any(arr <= 0):
        raise InputError(
            name,
            value,
            "every delay must be finite and > 0",
            fix or "pass positive delays (a term without delay belongs to the undelayed argument)",
        )
    return tuple(float(v) for v in arr)


def _scalar(name: str, value: object, fix: str) -> float:
    if isinstance(value, bool):
        raise InputError(name, value, "must be a real number, not a bool", fix or f"pass a number for {name}")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(name, value, "must be a real number", fix or f"pass a number for {name}") from None
    if not np.isfinite(v):
        raise InputError(name, value, "must be finite (not nan or inf)", fix or f"pass a finite {name}")
    return v


def real_result(name: str, func: object, out: object, shape: tuple[int, ...], inputs: str, fix: str) -> np.ndarray:
    """A user function's result ``out`` as a float64 array of ``shape``, or an InputError naming ``name``.

    Integer, bool and list results are converted; complex values, other shapes and non-numbers are refused
    (every call: a result that changes after the first call is caught). Non-finite values pass: they are the
    integrator's blow-up rule. ``inputs`` says what the function was given (for the message).
    """
    if type(out) is np.ndarray and out.dtype == np.float64 and out.shape == shape:
        return out
    arr = np.asarray(out) if isinstance(out, (np.ndarray, list, tuple, float, int, np.generic)) else None
    if arr is None or arr.dtype.kind not in "fiub" or arr.shape != shape:
        kind = "complex values" if arr is not None and arr.dtype.kind == "c" else f"shape {getattr(arr, 'shape', '?')}"
        raise InputError(
            name,
            func,
            f"must return real numbers of shape {shape} for {inputs}; returned {type(out).__name__} with {kind}",
            fix,
        )
    return arr.astype(np.float64)
