"""Decay rates of the Halanay inequality (Lemma 1 of Yu & Lin).

Lemma 1 (Halanay inequality): if a :math:`C^1` function :math:`w \\ge 0` satisfies

.. math:: \\dot w(t) \\le -a\\,w(t) + b \\max_{\\theta\\in[-\\delta,0]} w(t+\\theta),\\qquad a > b \\ge 0,

then :math:`w(t) \\le \\max_{[t_0-\\delta,t_0]} w\\; e^{-\\lambda (t-t_0)}` where :math:`\\lambda > 0` is the
unique positive root of :math:`\\lambda + b e^{\\lambda\\delta} = a`.

The root is computed from the well-conditioned form :math:`\\lambda + b\\,\\mathrm{expm1}(\\lambda\\delta)
= a - b` (the left side is convex, increasing and zero at zero, so the relative condition number of
the root with respect to ``a - b`` and ``b`` is at most one). Newton's method starts from the upper
bound :math:`\\min(a-b,\\ \\log(1+(a-b)/b)/\\delta)`, which keeps :math:`\\lambda\\delta \\le \\log(1 +
(a-b)/b)` and hence never overflows even when :math:`e^{a\\delta}` would (:math:`a\\delta \\gg 700`);
beyond :math:`\\lambda\\delta = 700` the term :math:`b e^{\\lambda\\delta}` is evaluated as
:math:`\\exp(\\log b + \\lambda\\delta)`. The closed form :math:`\\lambda = a - W(b\\delta
e^{a\\delta})/\\delta` (Lambert W) is not used: it cancels catastrophically as ``b -> a`` and needs the
logarithm of its argument once :math:`a\\delta > 700`, both of which the form above avoids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_array, nonnegative, positive
from ..errors import InputError

__all__ = ["HalanayCertificate", "halanay_certificate", "halanay_rate", "halanay_residual"]

_EPS = np.finfo(float).eps
_EPS_LD = float(np.finfo(np.longdouble).eps)
_MAX_NEWTON = 200
_MAX_STEP_DOWN = 1100  # the doubling step-down reaches 0 from any float64 within this many steps


def _operand(name: str, value: object) -> np.ndarray:
    """Convert ``value`` to a finite float array, naming the first non-finite element of an array."""
    if np.iscomplexobj(np.asarray(value)):
        raise InputError(name, value, "must be real, not complex", f"pass real numbers for {name}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.ndim > 0 and not np.all(np.isfinite(arr)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise InputError(
            name,
            value,
            f"must contain only finite numbers, but {name}[{index}] = {arr[index]}",
            f"replace the non-finite entry {name}[{index}] by a finite number",
        )
    return as_array(name, value)


def _first_failure(mask: np.ndarray) -> str:
    """Describe the first ``True`` element of ``mask`` (empty for a scalar)."""
    if mask.ndim == 0:
        return ""
    index = tuple(int(i) for i in np.argwhere(mask)[0])
    return f" (first failure at broadcast index {index})"


def _check(a: object, b: object, delay: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and broadcast the arguments of Lemma 1."""
    av, bv, dv = _operand("a", a), _operand("b", b), _operand("delay", delay)
    try:
        av, bv, dv = np.broadcast_arrays(av, bv, dv)
    except ValueError:
        raise InputError(
            "a, b, delay",
            (av.shape, bv.shape, dv.shape),
            "the shapes must broadcast together",
            "pass scalars or arrays of numpy-broadcastable shapes",
        ) from None
    bad = bv < 0
    if np.any(bad):
        raise InputError(
            "b",
            b,
            "must be >= 0 (Lemma 1 needs a > b >= 0)" + _first_failure(bad),
            "pass a non-negative coefficient of the delayed term",
        )
    bad = dv < 0
    if np.any(bad):
        raise InputError("delay", delay, "must be >= 0" + _first_failure(bad), "pass a non-negative delay")
    bad = ~(av > bv)
    if np.any(bad):
        where = _first_failure(bad)
        detail = f"a={float(av[bad].flat[0])!r} <= b={float(bv[bad].flat[0])!r}"
        raise InputError(
            "a",
            a,
            f"must satisfy a > b (Lemma 1 needs a > b >= 0); {detail}{where}",
            "increase the decay coefficient a or reduce the delayed gain b; when a <= b the "
            "Halanay inequality gives no decay",
        )
    return av, bv, dv


def _newton(c: np.ndarray, b: np.ndarray, delay: np.ndarray) -> np.ndarray:
    """Solve ``lam + b*expm1(lam*delay) = c`` for 1-D arrays with ``b > 0``, ``delay > 0``, ``c > 0``."""
    logb = np.log(b)
    with np.errstate(over="ignore", divide="ignore"):
        ratio = c / b
        log1p_ratio = np.where(np.isfinite(ratio), np.log1p(ratio), np.log(c) - logb)
        lam = np.minimum(c, log1p_ratio / delay)
    active = np.ones(lam.shape, dtype=bool)
    for _ in range(_MAX_NEWTON):
        if not np.any(active):
            break
        la, ba, da, ca = lam[active], b[active], delay[active], c[active]
        x = la * da
        small = x <= 700.0
        with np.errstate(over="ignore"):
            term = np.where(small, ba * np.expm1(np.minimum(x, 700.0)), np.exp(logb[active] + x))
        slope = 1.0 + da * (term + ba)
        step = (la + term - ca) / slope
        new = np.clip(la - step, 0.0, ca)
        lam[active] = new
        still = np.abs(step) > 2.0 * _EPS * new
        active[np.flatnonzero(active)[~still]] = False
    return lam


def halanay_residual(rate: object, a: object, b: object, delay: object) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate :math:`g(\\lambda) = \\lambda + b e^{\\lambda\\delta} - a` with a rounding-error bound.

    The evaluation uses the form :math:`((\\lambda - c_{hi}) - c_{lo}) + b\\,\\mathrm{expm1}(\\lambda\\delta)`
    in ``numpy.longdouble`` (64-bit significand on x86; plain float64 elsewhere, where the bound
    grows accordingly), where :math:`c_{hi} + c_{lo} = a - b` exactly (TwoSum). Each rounding is bounded
    relative to its computed result, so exact cases (``b = 0``, ``delay = 0`` with ``a - b``
    representable) get a zero bound. The true value of :math:`g` at the given float64 arguments lies
    within ``bound`` of ``g``.

    Parameters
    ----------
    rate, a, b, delay : array_like
        Broadcastable arrays; ``rate * delay`` must be at most about 11000 (``longdouble`` range).

    Returns
    -------
    g : numpy.ndarray
        The computed residual, as ``longdouble``.
    bound : numpy.ndarray
        An upper bound on the rounding error of ``g`` (twice the first-order estimate).
    """
    lam = np.asarray(rate, dtype=np.longdouble)
    al = np.asarray(a, dtype=np.longdouble)
    nb = -np.asarray(b, dtype=np.longdouble)
    x = lam * np.asarray(delay, dtype=np.longdouble)
    c_hi = al + nb  # TwoSum: c_hi + c_lo == a - b exactly
    b_virtual = c_hi - al
    c_lo = (al - (c_hi - b_virtual)) + (nb - b_virtual)
    with np.errstate(over="ignore", invalid="ignore"):  # b = 0 with a huge lam * delay
        term = np.where(nb == 0, 0.0, -nb * np.expm1(x))
    d = lam - c_hi
    d2 = d - c_lo
    g = d2 + term
    # fl(p o q) = (p o q) / (1 + e) with |e| <= u: each rounding is at most u times its result; the
    # term carries the error of x (amplified by at most 1 + x in expm1), of expm1 (about 1 ulp) and of
    # the product with b.
    u = 0.5 * _EPS_LD
    bound = 2.0 * (u * (np.abs(d) + np.abs(d2) + np.abs(g)) + _EPS_LD * (np.abs(x) + 4.0) * np.abs(term))
    return g, bound


def halanay_rate(a: object, b: object, delay: object) -> float | np.ndarray:
    """Return the Halanay decay rate, the positive root of :math:`\\lambda + b e^{\\lambda\\delta} = a`.

    Solves the characteristic equation of Lemma 1 for its unique positive root, elementwise with
    numpy broadcasting. Special cases are exact: ``b = 0`` gives ``a`` and ``delay = 0`` gives
    ``a - b`` (rounded down if needed). The relative error is below ``1e-13`` for results in the
    normal float64 range, including ``b -> a`` (the rate tends to 0 without cancellation) and
    ``a * delay`` far beyond 700, where :math:`e^{a\\delta}` would overflow.

    The result is never above the true root: after the solve, :func:`halanay_residual` evaluates
    :math:`g(\\lambda)` in extended precision with an error bound, and every element whose residual is
    not certified ``<= 0`` is stepped down, first by one ulp with ``numpy.nextafter``, then by doubling
    steps, until it is. Since :math:`g` is increasing, :math:`g(\\lambda) \\le 0` certifies
    :math:`\\lambda \\le` root; the Newton solution is accurate to a few ulps, so in practice at most one
    or two steps occur.

    Parameters
    ----------
    a : array_like
        Coefficient of the undelayed term, ``a > b``.
    b : array_like
        Coefficient of the delayed maximum, ``b >= 0``.
    delay : array_like
        Length ``delta >= 0`` of the maximum's window.

    Returns
    -------
    float or numpy.ndarray
        The rate :math:`\\lambda \\in (0, a]`: a float when all inputs are scalars, else an array of the
        broadcast shape.

    Raises
    ------
    InputError
        If an input is not finite, ``b < 0``, ``delay < 0`` or ``a <= b``; for arrays the message names
        the first failing element.
    """
    av, bv, dv = _check(a, b, delay)
    shape = av.shape
    av, bv, dv = (np.atleast_1d(v).ravel() for v in (av, bv, dv))
    c = av - bv
    lam = c.copy()
    solve = (bv > 0) & (dv > 0)
    if np.any(solve):
        lam[solve] = _newton(c[solve], bv[solve], dv[solve])
    lam = _step_down(lam, av, bv, dv)
    return float(lam[0]) if shape == () else lam.reshape(shape)


def _step_down(lam: np.ndarray, a: np.ndarray, b: np.ndarray, delay: np.ndarray) -> np.ndarray:
    """Lower each element of ``lam`` until ``g(lam) <= 0`` is certified (see :func:`halanay_rate`)."""
    lam = lam.copy()
    for k in range(_MAX_STEP_DOWN):
        g, bound = halanay_residual(lam, a, b, delay)
        fail = g + bound > 0
        if not np.any(fail):
            return lam
        below = np.nextafter(lam[fail], 0.0)
        lam[fail] = np.maximum(lam[fail] - (lam[fail] - below) * 2.0**k, 0.0)
    raise RuntimeError("step-down did not terminate, although g(0) = b - a < 0 is certified for a > b")


@dataclass(frozen=True)
class HalanayCertificate:
    """Exponential decay certified by the Halanay inequality (Lemma 1).

    Attributes
    ----------
    a, b, delay : float
        The data of :math:`\\dot w \\le -a w(t) + b \\max_{[-\\delta,0]} w(t+\\theta)`.
    rate : float
        :math:`\\lambda`, the root of :math:`\\lambda + b e^{\\lambda\\delta} = a`, never above the true
        root.
    norm_rate : float
        ``rate / 2``: for :math:`w = V = |e|^2` the norm :math:`|e|` decays at half the rate.
    residual : float
        :math:`g(\\lambda) = \\lambda + b e^{\\lambda\\delta} - a` evaluated in extended precision; it is
        ``<= 0`` (to within ``residual_bound``), which certifies that ``rate`` is not above the root.
    residual_bound : float
        Rounding-error bound of ``residual``; ``residual + residual_bound <= 0`` holds.
    """

    a: float
    b: float
    delay: float
    rate: float
    norm_rate: float
    residual: float
    residual_bound: float

    @property
    def statement(self) -> str:
        """The decay of ``w`` that Lemma 1 guarantees, with the numbers filled in."""
        return (
            f"w(t) <= max_[t0-{self.delay:.6g}, t0] w * exp(-{self.rate:.17g} (t - t0)) for t >= t0, "
            f"whenever dw/dt <= -{self.a:.6g} w(t) + {self.b:.6g} max_[t-{self.delay:.6g}, t] w "
            f"(Lemma 1); for w = |e|^2, |e(t)| <= max |e| * exp(-{self.norm_rate:.17g} (t - t0))"
        )

    def w_bound(self, w_max: float, t: object, t0: float = 0.0) -> np.ndarray:
        """Return the Lemma 1 bound :math:`\\max_{[t_0-\\delta,t_0]} w \\, e^{-\\lambda(t-t_0)}` at ``t``."""
        w0 = nonnegative("w_max", w_max)
        times = as_array("t", t)
        return w0 * np.exp(-self.rate * (times - t0))

    def norm_bound(self, e_max: float, t: object, t0: float = 0.0) -> np.ndarray:
        """Return :math:`\\max |e| \\, e^{-\\lambda (t-t_0)/2}`, the bound on ``|e|`` if ``w = |e|^2``."""
        e0 = nonnegative("e_max", e_max)
        times = as_array("t", t)
        return e0 * np.exp(-self.norm_rate * (times - t0))


def halanay_certificate(a: float, b: float, delay: float) -> HalanayCertificate:
    """Certify the exponential decay rate of Lemma 1 (Halanay inequality) for scalar data.

    Parameters
    ----------
    a : float
        Coefficient of the undelayed term, ``a > b``.
    b : float
        Coefficient of the delayed maximum, ``b >= 0``.
    delay : float
        Window length ``delta >= 0``.

    Returns
    -------
    HalanayCertificate
        The rate from :func:`halanay_rate`, its half for norms, and the certified residual.

    Raises
    ------
    InputError
        If an argument is not a finite scalar or ``a > b >= 0``, ``delay >= 0`` fail.
    """
    av = positive("a", a, "pass a positive scalar decay coefficient a > b")
    bv = nonnegative("b", b)
    dv = nonnegative("delay", delay)
    rate = float(halanay_rate(av, bv, dv))
    g, bound = halanay_residual(rate, av, bv, dv)
    return HalanayCertificate(
        a=av, b=bv, delay=dv, rate=rate, norm_rate=rate / 2.0, residual=float(g), residual_bound=float(bound)
    )
