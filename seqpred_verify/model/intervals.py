"""Interval arithmetic with derivative enclosures, for certifying slope bounds of elementwise functions.

An :class:`IntervalJet` stands for a batch of closed cells ``X_i = [lo_i, hi_i]`` of the extended real line (an
endpoint may be infinite) and carries two enclosures per cell: of the values ``phi(X_i)`` and of the derivative of
``phi`` on ``X_i`` (forward-mode automatic differentiation in interval arithmetic). It implements numpy's
``__array_ufunc__`` and ``__array_function__``, so a user's ``phi`` written with numpy (``np.tanh(2 * v) / 2``,
``np.clip(v, -1, 1)``, ``v / (1 + np.abs(v))``) is evaluated on it unchanged: :func:`evaluate`.

Soundness
---------
* Rounding. Every endpoint of ``+ - * /`` is rounded outward by one ulp (``np.nextafter``), which contains the
  exact result of the correctly rounded IEEE operation. numpy's transcendental functions are not correctly rounded
  (its SIMD paths document errors up to 4 ulp); their endpoints are widened by :data:`_ULPS` = 16 ulp and clamped to
  the exact ranges (``|sin| <= 1``, ``|tanh| <= 1``, ``exp >= 0``). A ``nan`` (``inf - inf``, a domain error) turns
  the enclosure into the whole line, and ``0 * inf`` is 0 in endpoint products (IEEE 1788), so infinite endpoints
  are handled: a cell ``[R, inf]`` is a tail of the real line.
* Derivatives. The supported operations are continuous on every closed cell on which their enclosure is finite,
  and locally Lipschitz there (``abs``, ``maximum``, ``minimum`` and ``clip`` through their Clarke generalised
  derivatives, e.g. ``[-1, 1]`` for ``abs`` on a cell that straddles 0). The derivative enclosure of a composition
  contains the Clarke generalised gradient of the composition at every point of the cell (the chain rule
  inclusion of Clarke, *Optimization and Nonsmooth Analysis*, 1983, Thm. 2.3.9: intervals are convex, so they
  contain its convex hulls). By Lebourg's mean value theorem (ibid., Thm. 2.3.7) every difference quotient
  ``(phi(b) - phi(a)) / (b - a)`` of two points of a cell then lies in the cell's derivative enclosure.
* Discontinuities. Comparisons return three-valued masks (:class:`Tribool`); ``np.where`` and ``np.sign`` take a
  branch on a cell only where the choice is certain on the whole closed cell, and return the whole line for value
  and derivative elsewhere (a jump may lie there), so such a cell is never certified. Python's ``if`` on a cell
  (``bool``) raises ``TypeError``.
* Anything else (other ufuncs, ``np.asarray``, indexing, keyword arguments such as ``out=``) raises ``TypeError``:
  the evaluation then certifies nothing.
* Code that inspects the type of its argument can compute one function on arrays and another on cells; the
  certification (:func:`~seqpred_verify.model.nonlinearity.certify_slopes`) compares the two at 2245 points and
  certifies nothing when they differ, which catches such a function unless it differs only between those points.

What is certified is the real function defined by the same expression with exact operations and the same
floating-point constants.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["IntervalJet", "Tribool", "evaluate", "SUPPORTED_UFUNCS"]

Pair = tuple[np.ndarray, np.ndarray]

_EPS = float(np.finfo(float).eps)
_TINY = float(np.nextafter(0.0, 1.0))
_MAX = float(np.finfo(float).max)
_ULPS = 16.0  # widening of numpy's transcendental functions, in ulp (numpy documents at most 4)
_PI = float(np.pi)
_TWO_PI = 2.0 * _PI
_HALF_PI_UP = float(np.nextafter(np.pi / 2, np.inf))  # float(pi / 2) is below pi / 2: clamp arctan by the next one
_TRIG_BIG = 2.0**40  # beyond this |x| the argument reduction is not trusted: sin, cos in [-1, 1]


# ------------------------------------------------------------------------------------------------ intervals


def _clean(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """A valid enclosure: a nan endpoint makes the whole line; ``lo <= MAX`` and ``hi >= -MAX``."""
    bad = np.isnan(lo) | np.isnan(hi)
    lo = np.where(bad, -np.inf, np.minimum(lo, _MAX))
    hi = np.where(bad, np.inf, np.maximum(hi, -_MAX))
    return lo, hi


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


def _wide_down(y: np.ndarray) -> np.ndarray:
    """A lower bound of the exact value of a transcendental function that numpy returned as ``y``."""
    return np.where(np.isinf(y), y, _down(y - (_ULPS * _EPS * np.abs(y) + _ULPS * _TINY)))


def _wide_up(y: np.ndarray) -> np.ndarray:
    return np.where(np.isinf(y), y, _up(y + (_ULPS * _EPS * np.abs(y) + _ULPS * _TINY)))


def _entire(shape: tuple[int, ...]) -> Pair:
    return np.full(shape, -np.inf), np.full(shape, np.inf)


def _add(a: Pair, b: Pair) -> Pair:
    return _clean(_down(a[0] + b[0]), _up(a[1] + b[1]))


def _neg(a: Pair) -> Pair:
    return -a[1], -a[0]


def _sub(a: Pair, b: Pair) -> Pair:
    return _add(a, _neg(b))


def _mul(a: Pair, b: Pair) -> Pair:
    p = np.stack(np.broadcast_arrays(a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]))
    p = np.where(np.isnan(p), 0.0, p)  # 0 * inf: the endpoint 0 is exact, the product 0
    return _clean(_down(p.min(axis=0)), _up(p.max(axis=0)))


def _recip(a: Pair) -> Pair:
    zero = (a[0] <= 0) & (a[1] >= 0)
    lo, hi = _down(1.0 / np.where(zero, 1.0, a[1])), _up(1.0 / np.where(zero, 1.0, a[0]))
    return _clean(np.where(zero, -np.inf, lo), np.where(zero, np.inf, hi))


def _abs_range(a: Pair) -> Pair:
    """``{|x| : x in a}`` (exact)."""
    straddle = (a[0] < 0) & (a[1] > 0)
    m = np.where(straddle, 0.0, np.minimum(np.abs(a[0]), np.abs(a[1])))
    return m, np.maximum(np.abs(a[0]), np.abs(a[1]))


def _sqr(a: Pair) -> Pair:
    m, big = _abs_range(a)
    return _clean(np.maximum(_down(m * m), 0.0), _up(big * big))


def _hull(a: Pair, b: Pair) -> Pair:
    return np.minimum(a[0], b[0]), np.maximum(a[1], b[1])


def _select(mask: np.ndarray, a: Pair, b: Pair) -> Pair:
    return np.where(mask, a[0], b[0]), np.where(mask, a[1], b[1])


def _increasing(f: Callable[[np.ndarray], np.ndarray], a: Pair, floor: float, ceil: float) -> Pair:
    """Enclosure of an increasing transcendental ``f`` with exact range ``[floor, ceil]``."""
    with np.errstate(all="ignore"):
        lo, hi = _wide_down(f(a[0])), _wide_up(f(a[1]))
    lo, hi = _clean(lo, hi)
    return np.clip(lo, floor, ceil), np.clip(hi, floor, ceil)


def _even(f: Callable[[np.ndarray], np.ndarray], a: Pair, floor: float) -> Pair:
    """Enclosure of an even ``f`` increasing in ``|x|`` (``cosh``, even powers)."""
    m, big = _abs_range(a)
    with np.errstate(all="ignore"):
        lo, hi = _wide_down(f(m)), _wide_up(f(big))
    lo, hi = _clean(lo, hi)
    return np.maximum(lo, floor), np.maximum(hi, floor)


def _trig(f: Callable[[np.ndarray], np.ndarray], a: Pair, peak: float, trough: float) -> Pair:
    """Enclosure of ``sin`` or ``cos`` (maxima at ``peak + 2 k pi``, minima at ``trough + 2 k pi``).

    An extremum counts as inside the cell when it is within a slack (1e-12 periods plus 1e-15 |x|, above the
    rounding of the quotients for |x| <= 2**40) of it: the enclosure can only grow.
    """
    lo, hi = a
    with np.errstate(all="ignore"):
        ylo, yhi = f(lo), f(hi)
        vlo, vhi = _wide_down(np.minimum(ylo, yhi)), _wide_up(np.maximum(ylo, yhi))
        size = np.maximum(np.abs(lo), np.abs(hi))
        big = ~np.isfinite(size) | (size > _TRIG_BIG) | (hi - lo >= _TWO_PI)
        slack = 1e-12 + 1e-15 * size

        def contains(c: float) -> np.ndarray:
            return np.floor((hi - c) / _TWO_PI + slack) >= np.ceil((lo - c) / _TWO_PI - slack)

        top, bottom = big | contains(peak), big | contains(trough)
    vlo, vhi = _clean(np.where(bottom, -1.0, vlo), np.where(top, 1.0, vhi))
    return np.clip(vlo, -1.0, 1.0), np.clip(vhi, -1.0, 1.0)


def _power(a: Pair, p: float) -> Pair:
    """``x ** p`` for a constant ``p``: integer powers on the whole line, others for ``x >= 0`` only."""
    if p == 0:
        return np.ones_like(a[0]), np.ones_like(a[0])
    if p == int(p) and abs(p) <= 64:
        n = int(abs(p))
        if n % 2 == 0:
            out = _even(lambda x: np.power(x, n), a, 0.0)
        else:
            out = _increasing(lambda x: np.power(x, n), a, -np.inf, np.inf)
        return _recip(out) if p < 0 else out
    negative = a[0] < 0  # outside the real domain: the whole line
    with np.errstate(all="ignore"):
        ylo, yhi = np.power(np.maximum(a[0], 0.0), p), np.power(a[1], p)
    if p < 0:
        ylo, yhi = yhi, ylo
    lo, hi = _clean(np.maximum(_wide_down(ylo), 0.0), _wide_up(yhi))
    return np.where(negative, -np.inf, lo), np.where(negative, np.inf, hi)


# ------------------------------------------------------------------------------------------------ the jet


class Tribool:
    """A three-valued mask: ``true`` where a comparison holds on the whole cell, ``false`` where it fails on the
    whole cell, neither where the cell straddles the boundary."""

    __slots__ = ("true", "false")

    def __init__(self, true: np.ndarray, false: np.ndarray) -> None:
        self.true, self.false = np.asarray(true, dtype=bool), np.asarray(false, dtype=bool)

    def __and__(self, other: object) -> Tribool:
        o = _tribool(other)
        return Tribool(self.true & o.true, self.false | o.false)

    def __or__(self, other: object) -> Tribool:
        o = _tribool(other)
        return Tribool(self.true | o.true, self.false & o.false)

    __rand__, __ror__ = __and__, __or__

    def __invert__(self) -> Tribool:
        return Tribool(self.false, self.true)

    def __bool__(self) -> bool:
        raise TypeError("the truth value of a comparison on an interval cell is not certain (use np.where)")

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        if method != "__call__" or kwargs:
            return NotImplemented
        if ufunc is np.logical_and or ufunc is np.bitwise_and:
            return _tribool(inputs[0]) & _tribool(inputs[1])
        if ufunc is np.logical_or or ufunc is np.bitwise_or:
            return _tribool(inputs[0]) | _tribool(inputs[1])
        if ufunc is np.logical_not or ufunc is np.invert:
            return ~_tribool(inputs[0])
        return NotImplemented

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Any:
        if func is np.where and len(args) == 3 and not kwargs:
            return _where(self, _jet(args[1]), _jet(args[2])) if args[0] is self else NotImplemented
        return NotImplemented


def _tribool(value: object) -> Tribool:
    if isinstance(value, Tribool):
        return value
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, np.ndarray) and value.dtype == bool):
        mask = np.asarray(value, dtype=bool)
        return Tribool(mask, ~mask)
    raise TypeError(f"cannot combine a comparison on interval cells with {type(value).__name__}")


class IntervalJet:
    """Enclosures of the values and of the derivative of a function on a batch of closed cells.

    Attributes
    ----------
    lo, hi : ndarray
        The value enclosure ``[lo, hi]`` per cell.
    dlo, dhi : ndarray
        The derivative enclosure ``[dlo, dhi]`` per cell (contains the Clarke generalised gradient at each point).
    """

    __slots__ = ("lo", "hi", "dlo", "dhi")

    def __init__(self, value: Pair, derivative: Pair) -> None:
        self.lo, self.hi = (np.asarray(v, dtype=float) for v in value)
        self.dlo, self.dhi = (np.asarray(v, dtype=float) for v in derivative)

    @classmethod
    def variable(cls, lo: np.ndarray, hi: np.ndarray) -> IntervalJet:
        """The identity on the cells ``[lo, hi]`` (derivative 1)."""
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        return cls((lo, hi), (np.ones_like(lo), np.ones_like(lo)))

    @property
    def value(self) -> Pair:
        return self.lo, self.hi

    @property
    def derivative(self) -> Pair:
        return self.dlo, self.dhi

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(np.broadcast_shapes(self.lo.shape, self.dlo.shape))

    # -- Python operators -------------------------------------------------------------------------------------
    def __add__(self, other: object) -> IntervalJet:
        return _ufunc_add(self, _jet(other))

    def __radd__(self, other: object) -> IntervalJet:
        return _ufunc_add(_jet(other), self)

    def __sub__(self, other: object) -> IntervalJet:
        return _ufunc_sub(self, _jet(other))

    def __rsub__(self, other: object) -> IntervalJet:
        return _ufunc_sub(_jet(other), self)

    def __mul__(self, other: object) -> IntervalJet:
        return _ufunc_mul(self, _jet(other))

    def __rmul__(self, other: object) -> IntervalJet:
        return _ufunc_mul(_jet(other), self)

    def __truediv__(self, other: object) -> IntervalJet:
        return _ufunc_div(self, _jet(other))

    def __rtruediv__(self, other: object) -> IntervalJet:
        return _ufunc_div(_jet(other), self)

    def __pow__(self, other: object) -> IntervalJet:
        return _ufunc_power(self, _jet(other))

    def __neg__(self) -> IntervalJet:
        return _ufunc_neg(self)

    def __pos__(self) -> IntervalJet:
        return self

    def __abs__(self) -> IntervalJet:
        return _ufunc_abs(self)

    def __lt__(self, other: object) -> Tribool:
        return _less(self, _jet(other), strict=True)

    def __le__(self, other: object) -> Tribool:
        return _less(self, _jet(other), strict=False)

    def __gt__(self, other: object) -> Tribool:
        return _less(_jet(other), self, strict=True)

    def __ge__(self, other: object) -> Tribool:
        return _less(_jet(other), self, strict=False)

    def __bool__(self) -> bool:
        raise TypeError("an interval cell has no truth value")

    def __float__(self) -> float:
        raise TypeError("an interval cell is not a float")

    __hash__ = None  # type: ignore[assignment]

    # -- numpy dispatch ---------------------------------------------------------------------------------------
    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        handler = _UFUNCS.get(ufunc)
        if method != "__call__" or kwargs or handler is None:
            return NotImplemented
        return handler(*(_jet(x) for x in inputs))

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Any:
        if func is np.clip:
            a, lo, hi = (list(args) + [kwargs.pop("a_min", None), kwargs.pop("a_max", None)])[:3]
            if kwargs or lo is None or hi is None:
                return NotImplemented
            return _ufunc_minimum(_ufunc_maximum(_jet(a), _jet(lo)), _jet(hi))
        if func is np.where and len(args) == 3 and not kwargs:
            return _where(_tribool(args[0]), _jet(args[1]), _jet(args[2]))
        return NotImplemented


def _jet(value: object) -> IntervalJet:
    """A jet, or a finite real constant (derivative 0)."""
    if isinstance(value, IntervalJet):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating, np.ndarray)):
        raise TypeError(f"interval evaluation does not support operands of type {type(value).__name__}")
    c = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(c)):
        raise TypeError("interval evaluation needs finite constants")
    zero = np.zeros_like(c)
    return IntervalJet((c, c), (zero, zero))


def _unary(value: Pair, slope: Pair, a: IntervalJet) -> IntervalJet:
    """The jet of ``g(a)`` from ``g(a)`` and ``g'(a)`` (chain rule)."""
    return IntervalJet(value, _mul(slope, a.derivative))


def _ufunc_add(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    return IntervalJet(_add(a.value, b.value), _add(a.derivative, b.derivative))


def _ufunc_sub(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    return IntervalJet(_sub(a.value, b.value), _sub(a.derivative, b.derivative))


def _ufunc_neg(a: IntervalJet) -> IntervalJet:
    return IntervalJet(_neg(a.value), _neg(a.derivative))


def _ufunc_mul(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    return IntervalJet(_mul(a.value, b.value), _add(_mul(a.derivative, b.value), _mul(a.value, b.derivative)))


def _ufunc_div(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    inv = _recip(b.value)
    q = _mul(a.value, inv)
    return IntervalJet(q, _mul(_sub(a.derivative, _mul(q, b.derivative)), inv))


def _ufunc_recip(a: IntervalJet) -> IntervalJet:
    return _ufunc_div(_jet(1.0), a)


def _ufunc_square(a: IntervalJet) -> IntervalJet:
    return _unary(_sqr(a.value), _mul((np.array(2.0), np.array(2.0)), a.value), a)


def _ufunc_power(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    exponent = np.unique(np.concatenate([np.ravel(b.lo), np.ravel(b.hi)]))
    if exponent.size != 1 or np.any(b.dlo != 0) or np.any(b.dhi != 0):
        raise TypeError("interval evaluation supports x ** p for a constant scalar p only")
    p = float(exponent[0])
    if p == 0:
        return _jet(np.ones_like(a.lo))
    slope = _mul((np.array(p), np.array(p)), _power(a.value, p - 1.0)) if p != 1 else (np.ones(1), np.ones(1))
    return _unary(_power(a.value, p), slope, a)


def _ufunc_abs(a: IntervalJet) -> IntervalJet:
    pos, neg = a.lo >= 0, a.hi <= 0  # both on [0, 0]: the Clarke derivative [-1, 1]
    sign = (np.where(pos & ~neg, 1.0, -1.0), np.where(neg & ~pos, -1.0, 1.0))
    return _unary(_abs_range(a.value), sign, a)


def _ufunc_maximum(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    value = (np.maximum(a.lo, b.lo), np.maximum(a.hi, b.hi))
    a_wins, b_wins = a.lo >= b.hi, b.lo >= a.hi
    both = _hull(a.derivative, b.derivative)
    return IntervalJet(value, _select(a_wins, a.derivative, _select(b_wins, b.derivative, both)))


def _ufunc_minimum(a: IntervalJet, b: IntervalJet) -> IntervalJet:
    value = (np.minimum(a.lo, b.lo), np.minimum(a.hi, b.hi))
    a_wins, b_wins = a.hi <= b.lo, b.hi <= a.lo
    both = _hull(a.derivative, b.derivative)
    return IntervalJet(value, _select(a_wins, a.derivative, _select(b_wins, b.derivative, both)))


def _ufunc_sign(a: IntervalJet) -> IntervalJet:
    lo, hi = a.value
    pos, neg, zero = lo > 0, hi < 0, (lo == 0) & (hi == 0)
    known = pos | neg | zero
    s = np.where(pos, 1.0, np.where(neg, -1.0, 0.0))
    shape = np.broadcast_shapes(lo.shape, a.dlo.shape)
    whole = _entire(shape)
    value = _select(known, (s, s), whole)
    return IntervalJet(value, _select(known, (np.zeros(shape), np.zeros(shape)), whole))


def _where(cond: Tribool, a: IntervalJet, b: IntervalJet) -> IntervalJet:
    shape = np.broadcast_shapes(cond.true.shape, a.shape, b.shape)
    whole = _entire(shape)
    value = _select(cond.true, a.value, _select(cond.false, b.value, whole))
    return IntervalJet(value, _select(cond.true, a.derivative, _select(cond.false, b.derivative, whole)))


def _less(a: IntervalJet, b: IntervalJet, *, strict: bool) -> Tribool:
    if strict:
        return Tribool(a.hi < b.lo, a.lo >= b.hi)
    return Tribool(a.hi <= b.lo, a.lo > b.hi)


def _equal(a: IntervalJet, b: IntervalJet) -> Tribool:
    same = (a.lo == a.hi) & (b.lo == b.hi) & (a.lo == b.lo)
    return Tribool(same, (a.hi < b.lo) | (b.hi < a.lo))


def _transcendental(
    f: Callable[[np.ndarray], np.ndarray], floor: float, ceil: float, slope: Callable[[Pair], Pair]
) -> Callable[[IntervalJet], IntervalJet]:
    def handler(a: IntervalJet) -> IntervalJet:
        return _unary(_increasing(f, a.value, floor, ceil), slope(a.value), a)

    return handler


def _tanh_slope(x: Pair) -> Pair:
    lo, hi = _sub((np.array(1.0), np.array(1.0)), _sqr(_increasing(np.tanh, x, -1.0, 1.0)))
    return np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)


def _arctan_slope(x: Pair) -> Pair:
    lo, hi = _recip(_add((np.array(1.0), np.array(1.0)), _sqr(x)))
    return np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)


def _arcsinh_slope(x: Pair) -> Pair:
    lo, hi = _recip(_increasing(np.sqrt, _add((np.array(1.0), np.array(1.0)), _sqr(x)), 1.0, np.inf))
    return np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)


def _sin(x: Pair) -> Pair:
    return _trig(np.sin, x, _PI / 2, -_PI / 2)


def _cos(x: Pair) -> Pair:
    return _trig(np.cos, x, 0.0, _PI)


def _cosh(x: Pair) -> Pair:
    return _even(np.cosh, x, 1.0)


def _exp(x: Pair) -> Pair:
    return _increasing(np.exp, x, 0.0, np.inf)


def _log_slope(x: Pair) -> Pair:
    return _recip(x)


def _log1p_slope(x: Pair) -> Pair:
    return _recip(_add((np.array(1.0), np.array(1.0)), x))


def _sqrt_slope(x: Pair) -> Pair:
    return _mul((np.array(0.5), np.array(0.5)), _recip(_increasing(np.sqrt, x, 0.0, np.inf)))


def _ufunc_sin(a: IntervalJet) -> IntervalJet:
    return _unary(_sin(a.value), _cos(a.value), a)


def _ufunc_cos(a: IntervalJet) -> IntervalJet:
    return _unary(_cos(a.value), _neg(_sin(a.value)), a)


def _ufunc_cosh(a: IntervalJet) -> IntervalJet:
    return _unary(_cosh(a.value), _increasing(np.sinh, a.value, -np.inf, np.inf), a)


_UFUNCS: dict[Any, Callable[..., Any]] = {
    np.add: _ufunc_add,
    np.subtract: _ufunc_sub,
    np.multiply: _ufunc_mul,
    np.true_divide: _ufunc_div,
    np.negative: _ufunc_neg,
    np.positive: lambda a: a,
    np.reciprocal: _ufunc_recip,
    np.square: _ufunc_square,
    np.power: _ufunc_power,
    np.absolute: _ufunc_abs,
    np.fabs: _ufunc_abs,
    np.maximum: _ufunc_maximum,
    np.minimum: _ufunc_minimum,
    np.fmax: _ufunc_maximum,
    np.fmin: _ufunc_minimum,
    np.sign: _ufunc_sign,
    np.sin: _ufunc_sin,
    np.cos: _ufunc_cos,
    np.cosh: _ufunc_cosh,
    np.tanh: _transcendental(np.tanh, -1.0, 1.0, _tanh_slope),
    np.arctan: _transcendental(np.arctan, -_HALF_PI_UP, _HALF_PI_UP, _arctan_slope),
    np.arcsinh: _transcendental(np.arcsinh, -np.inf, np.inf, _arcsinh_slope),
    np.sinh: _transcendental(np.sinh, -np.inf, np.inf, _cosh),
    np.exp: _transcendental(np.exp, 0.0, np.inf, _exp),
    np.expm1: _transcendental(np.expm1, -1.0, np.inf, _exp),
    np.log: _transcendental(np.log, -np.inf, np.inf, _log_slope),
    np.log1p: _transcendental(np.log1p, -np.inf, np.inf, _log1p_slope),
    np.sqrt: _transcendental(np.sqrt, 0.0, np.inf, _sqrt_slope),
    np.less: lambda a, b: _less(a, b, strict=True),
    np.less_equal: lambda a, b: _less(a, b, strict=False),
    np.greater: lambda a, b: _less(b, a, strict=True),
    np.greater_equal: lambda a, b: _less(b, a, strict=False),
    np.equal: _equal,
    np.not_equal: lambda a, b: ~_equal(a, b),
}

#: The numpy functions :class:`IntervalJet` evaluates (besides ``np.clip`` and ``np.where``).
SUPPORTED_UFUNCS: tuple[str, ...] = tuple(sorted(u.__name__ for u in _UFUNCS))


def evaluate(func: Callable[[Any], Any], lo: np.ndarray, hi: np.ndarray) -> IntervalJet:
    """Evaluate ``func`` on the cells ``[lo, hi]`` in interval arithmetic with derivatives.

    Parameters
    ----------
    func : callable
        An elementwise function written with the numpy operations of :data:`SUPPORTED_UFUNCS`, ``np.clip`` and
        ``np.where``.
    lo, hi : ndarray, shape (N,)
        The cells (``lo <= hi``; infinite endpoints allowed).

    Returns
    -------
    IntervalJet
        Enclosures of ``func`` and of its derivative on each cell.

    Raises
    ------
    TypeError
        When ``func`` uses anything the interval evaluation does not support (the caller certifies nothing), or
        does not return one jet of shape (N,).
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    with np.errstate(all="ignore"):
        out = func(IntervalJet.variable(lo, hi))
    if not isinstance(out, IntervalJet):
        raise TypeError(f"the function returned {type(out).__name__}, not an interval jet")
    shape = lo.shape
    try:
        value = tuple(np.broadcast_to(v, shape) for v in out.value)
        derivative = tuple(np.broadcast_to(v, shape) for v in out.derivative)
    except ValueError as exc:
        raise TypeError(f"the function is not elementwise: {exc}") from None
    return IntervalJet((value[0], value[1]), (derivative[0], derivative[1]))
