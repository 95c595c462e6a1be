"""Tightest exponential upper envelopes of decaying norms.

The proofs of Yu & Lin conclude exponential bounds :math:`\\|e(t)\\| \\le C e^{-r t}` for every stage
error (Halanay's inequality, Lemma 1, applied to (dv1)/(dvi') and their output-feedback analogues).
:func:`fit_envelope` measures the tightest such envelope on simulated data, to be held against the
rates the proofs guarantee.

Method. On the window :math:`[t_s, t_e]` the envelope is the line :math:`\\ell(t) = c - r t` in
:math:`(t, \\log\\|e\\|)` that lies above every sample and minimises the area between itself and the
(piecewise-linear) data. The area is :math:`(t_e - t_s)\\,\\ell((t_s + t_e)/2)` minus a constant, so
the linear program reduces to: the supporting line of the upper convex hull of the samples at the
window's midpoint. It is found by bisection on the slope of the convex function
:math:`g(r) = \\max_i (y_i + r (t_i - \\bar t))` (vectorised over the batch), and then taken exactly
through the two hull vertices that bracket the midpoint, so an exactly exponential signal gives its
:math:`C` and :math:`r` to rounding.

The same fit in :math:`(\\log t, \\log\\|e\\|)` gives a power-law envelope :math:`C_p t^{-p}`. When it
is markedly tighter (mean log gap less than half that of the exponential fit) the decay is reported
as ``"power"``: a power law has no exponential rate, and the exponential fit of one depends on the
window only.

Window. It starts at the first sample with ``t >= t_min`` above the floor and ends before the first
later sample at or below the floor (round-off floor). The floor is ``floor`` when given, else
``1e-13`` times the peak of the norm on ``t >= t_min`` (and never below ``1e-300``); exact zeros are
always at the floor. Non-finite data (a blown-up trajectory) on ``t >= t_min`` make the member
``"insufficient"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_array
from ..errors import InputError

__all__ = ["EnvelopeFit", "fit_envelope", "MIN_POINTS", "RELATIVE_FLOOR", "ABSOLUTE_FLOOR"]

MIN_POINTS = 4
"""Fewest samples in a window for a fit to be valid."""
RELATIVE_FLOOR = 1e-13
"""Default round-off floor, relative to the peak of the norm."""
ABSOLUTE_FLOOR = 1e-300
"""Smallest floor (below it logarithms lose precision to subnormals)."""
_FLAT_DECAY = float(np.log(2.0))  # an envelope changing by less than a factor 2 over its window is "flat"
_POWER_RATIO = 0.5  # the power fit must halve the mean log gap to be preferred
_BISECTIONS = 200


@dataclass(frozen=True, eq=False)
class EnvelopeFit:
    """Exponential upper envelopes ``||e(t)|| <= C exp(-rate t)``, one per batch member.

    Every array has the batch shape of the data (``norm.shape[:-1]``); ``()`` for a single signal.

    Attributes
    ----------
    C, rate : ndarray
        The envelope ``C exp(-rate t)`` (``t`` absolute, not relative to ``t_start``); it lies above
        every sample of the window. NaN where ``kind == "insufficient"``.
    t_start, t_end : ndarray
        The window (NaN where no window exists).
    n_points : ndarray of int
        Samples in the window.
    tightness : ndarray
        Mean gap ``log(envelope) - log(norm)`` over the window's samples (natural log; 0 is exact).
    max_gap : ndarray
        Largest such gap (dips of an oscillating norm make it large; the mean is the robust figure).
    kind : ndarray of str
        ``"exponential"``, ``"power"`` (log-norm linear in ``log t`` fits markedly better; ``rate``
        then depends on the window and ``power_exponent`` is the figure to read), ``"flat"`` (the
        envelope changes by less than a factor 2 over the window: no rate is resolved) or
        ``"insufficient"`` (non-finite data, fewer than :data:`MIN_POINTS` samples above the floor).
    power_exponent, power_C : ndarray
        The power-law envelope ``power_C t**(-power_exponent)`` on the window's samples with ``t > 0``
        (NaN where it could not be fitted).
    power_tightness : ndarray
        Mean log gap of the power-law envelope.
    message : ndarray of str
        One sentence per member.
    valid : ndarray of bool
        Finite data and at least :data:`MIN_POINTS` samples in the window.
    floor : ndarray (..., S)
        The floor per sample (``norm``'s shape) that ends the window.
    """

    C: np.ndarray
    rate: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    n_points: np.ndarray
    tightness: np.ndarray
    max_gap: np.ndarray
    kind: np.ndarray
    power_exponent: np.ndarray
    power_C: np.ndarray
    power_tightness: np.ndarray
    message: np.ndarray
    valid: np.ndarray
    floor: np.ndarray


@dataclass(frozen=True, eq=False)
class _Line:
    """Supporting lines ``c - r x`` of the upper hull, for a flat batch."""

    c: np.ndarray
    r: np.ndarray
    mean_gap: np.ndarray
    max_gap: np.ndarray


def _upper_line(x: np.ndarray, y: np.ndarray, window: np.ndarray) -> _Line:
    """Area-minimising line above the masked points ``(x, y)``, per row of a (B, S) batch.

    Rows need at least two masked points; ``x`` (S,) is strictly increasing.
    """
    yw = np.where(window, y, -np.inf)
    first = np.argmax(window, axis=1)
    last = window.shape[1] - 1 - np.argmax(window[:, ::-1], axis=1)
    xbar = 0.5 * (x[first] + x[last])
    span = np.where(window, yw, np.nan)
    y_range = np.nanmax(span, axis=1) - np.nanmin(span, axis=1)
    bound = y_range / np.min(np.diff(x)) + 1.0
    lo, hi = -bound, bound.copy()
    rows = np.arange(y.shape[0])
    centred = x[None, :] - xbar[:, None]
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        arg = np.argmax(yw + mid[:, None] * centred, axis=1)
        right = centred[rows, arg] > 0
        hi = np.where(right, mid, hi)
        lo = np.where(right, lo, mid)
        if np.all(hi - lo <= 4.0 * np.finfo(float).eps * np.maximum(np.abs(mid), 1.0)):
            break
    i = np.argmax(yw + lo[:, None] * centred, axis=1)
    j = np.argmax(yw + hi[:, None] * centred, axis=1)
    pair = i != j
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (yw[rows, j] - yw[rows, i]) / (x[j] - x[i])
    r = np.where(pair, -slope, 0.5 * (lo + hi))
    c = np.max(yw + r[:, None] * x[None, :], axis=1)
    gap = np.where(window, c[:, None] - r[:, None] * x[None, :] - yw, np.nan)
    return _Line(c=c, r=r, mean_gap=np.nanmean(gap, axis=1), max_gap=np.nanmax(gap, axis=1))


def _windows(norm: np.ndarray, after: np.ndarray, floor: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Window masks (B, S) and the floor (B, S), for finite non-negative rows of ``norm``."""
    peak = np.max(np.where(after, norm, 0.0), axis=1)
    level = floor if floor is not None else np.broadcast_to(RELATIVE_FLOOR * peak[:, None], norm.shape)
    level = np.maximum(level, ABSOLUTE_FLOOR)
    above = after & (norm > level)
    started = np.cumsum(above, axis=1) > 0
    ended = np.cumsum(started & ~above, axis=1) > 0
    return started & ~ended, level


def _describe(kind: str, fit: dict[str, float], floor_hit: bool) -> str:
    """One sentence per member."""
    head = (
        f"||e|| <= {fit['C']:.4g} exp({0.0 - fit['rate']:.6g} t) on [{fit['t_start']:.4g}, {fit['t_end']:.4g}] "
        f"({int(fit['n'])} samples, mean log gap {fit['gap']:.3g}, max {fit['max_gap']:.3g})"
    )
    tail = "; the window ends before the floor" if floor_hit else ""
    if kind == "power":
        return (
            f"power-law decay: ||e|| <= {fit['pC']:.4g} t^-{fit['p']:.6g} (mean log gap {fit['pgap']:.3g}) "
            f"fits better than the exponential {head}; the exponential rate depends on the window{tail}"
        )
    if kind == "flat":
        return f"flat: no decay resolved, {head}{tail}"
    verb = "grows" if fit["rate"] < 0 else "decays"
    return f"exponential: {verb} at rate {abs(fit['rate']):.6g}, {head}{tail}"


def _check_series(t: object, norm: object) -> tuple[np.ndarray, np.ndarray]:
    """``t`` (1-D, strictly increasing) and ``norm`` (``(..., S)``, non-negative) of :func:`fit_envelope`."""
    tv = as_array("t", t, ndim=1)
    if tv.size < 2 or np.any(np.diff(tv) <= 0):
        raise InputError("t", t, "must hold at least 2 strictly increasing times", "pass the sample times in order")
    try:
        nv = np.asarray(norm, dtype=float)
    except (TypeError, ValueError):
        raise InputError("norm", norm, "must be a real numeric array", "pass norms of shape (..., S)") from None
    if nv.ndim < 1 or nv.shape[-1] != tv.size:
        raise InputError(
            "norm",
            nv,
            f"must have shape (..., {tv.size}) (last axis = time)",
            "pass norms with the time axis last, batch axes first",
        )
    if np.any(nv < 0):
        raise InputError("norm", nv, "must be >= 0", "pass norms (absolute values), not signed errors")
    return tv, nv


def _check_floor(floor: object, shape: tuple[int, ...], rows: int) -> np.ndarray | None:
    """The absolute floor broadcast to ``shape`` and flattened to ``(rows, S)``; ``None`` for the default."""
    if floor is None:
        return None
    fv = as_array("floor", floor)
    if np.any(fv < 0):
        raise InputError("floor", floor, "must be >= 0", "pass an absolute floor (a norm level)")
    try:
        return np.broadcast_to(fv, shape).reshape(rows, shape[-1])
    except ValueError:
        raise InputError(
            "floor",
            floor,
            f"must broadcast to the shape of norm {shape}",
            "pass a scalar, one value per sample (S,) or an array of norm's shape",
        ) from None


def _fit_lines(tv: np.ndarray, logs: np.ndarray, window: np.ndarray, valid: np.ndarray) -> dict[str, np.ndarray]:
    """The exponential and power-law upper lines of the valid members (NaN elsewhere), keyed as :func:`_describe`."""
    nan = np.full(logs.shape[0], np.nan)
    fit = {key: nan.copy() for key in ("C", "rate", "gap", "max_gap", "t_start", "t_end", "p", "pC", "pgap")}
    if not np.any(valid):
        return fit
    v = np.flatnonzero(valid)
    line = _upper_line(tv, logs[v], window[v])
    fit["C"][v], fit["rate"][v], fit["gap"][v], fit["max_gap"][v] = np.exp(line.c), line.r, line.mean_gap, line.max_gap
    fit["t_start"][v] = tv[np.argmax(window[v], axis=1)]
    fit["t_end"][v] = tv[tv.size - 1 - np.argmax(window[v][:, ::-1], axis=1)]
    positive_t = tv > 0
    pw = window[v] & positive_t[None, :]
    fits = pw.sum(axis=1) >= MIN_POINTS
    if np.any(fits):
        sel = v[fits]
        keep = np.flatnonzero(positive_t)
        pline = _upper_line(np.log(tv[keep]), logs[sel][:, keep], pw[fits][:, keep])
        fit["p"][sel], fit["pC"][sel], fit["pgap"][sel] = pline.r, np.exp(pline.c), pline.mean_gap
    return fit


def _kind(fit: dict[str, float]) -> str:
    """``"power"`` when the power law fits clearly better, ``"flat"`` when no decay is resolved, else exponential."""
    if np.isfinite(fit["pgap"]) and fit["pgap"] < _POWER_RATIO * fit["gap"]:
        return "power"
    if abs(fit["rate"]) * (fit["t_end"] - fit["t_start"]) < _FLAT_DECAY:
        return "flat"
    return "exponential"


def fit_envelope(t: object, norm: object, *, floor: object = None, t_min: float = 0.0) -> EnvelopeFit:
    """Fit the tightest exponential upper envelope ``||e(t)|| <= C exp(-r t)`` to each norm series.

    Parameters
    ----------
    t : array_like (S,)
        Strictly increasing sample times.
    norm : array_like (..., S)
        Non-negative norms, batch axes first (NaN/inf allowed: that member becomes
        ``"insufficient"``).
    floor : float or array_like, optional
        Absolute floor: a scalar, or an array broadcastable to ``norm`` (per member and sample, e.g. an
        estimate of the numerical error of the data). The window ends before the first sample at or
        below it. Default: ``1e-13`` times the member's peak on ``t >= t_min`` (at least ``1e-300``).
    t_min : float
        Samples before ``t_min`` are ignored (e.g. to skip a transient or the history).

    Returns
    -------
    EnvelopeFit
        Arrays of the batch shape ``norm.shape[:-1]``.

    Raises
    ------
    InputError
        For ``t`` not 1-D, finite and strictly increasing, ``norm`` not of shape ``(..., S)``, a
        negative norm, or a negative, non-finite or non-broadcastable ``floor``.
    """
    tv, nv = _check_series(t, norm)
    t_min_v = float(as_array("t_min", t_min, ndim=0))
    batch = nv.shape[:-1]
    flat = nv.reshape(-1, tv.size)
    floor_v = _check_floor(floor, nv.shape, flat.shape[0])
    after = np.broadcast_to(tv >= t_min_v, flat.shape)
    finite = np.all(np.isfinite(flat) | ~after, axis=1)
    clean = np.where(np.isfinite(flat), flat, 0.0)
    window, level = _windows(clean, after, floor_v)
    window &= finite[:, None]
    n_points = window.sum(axis=1)
    valid = finite & (n_points >= MIN_POINTS)
    fits = _fit_lines(tv, np.log(np.where(window, clean, 1.0)), window, valid)
    fits["n"] = n_points
    floor_hit = valid & ~window[:, -1]
    kinds, messages = [], []
    for k in range(flat.shape[0]):
        fit = {key: value[k] for key, value in fits.items()}
        if not finite[k]:
            bad = np.flatnonzero(~np.isfinite(flat[k]) & after[k])[0]
            kinds.append("insufficient")
            messages.append(f"insufficient: non-finite norm from t = {tv[bad]:.6g} (blown-up trajectory?); no rate")
        elif not valid[k]:
            kinds.append("insufficient")
            messages.append(
                f"insufficient: {int(n_points[k])} sample(s) above the floor (min {level[k].min():.3g}) on "
                f"t >= {t_min_v:.6g} (need {MIN_POINTS}); no rate"
            )
        else:
            kinds.append(_kind(fit))
            messages.append(_describe(kinds[-1], fit, bool(floor_hit[k])))

    def shaped(a: np.ndarray) -> np.ndarray:
        return a.reshape(batch)

    return EnvelopeFit(
        C=shaped(fits["C"]),
        rate=shaped(fits["rate"]),
        t_start=shaped(fits["t_start"]),
        t_end=shaped(fits["t_end"]),
        n_points=shaped(n_points),
        tightness=shaped(fits["gap"]),
        max_gap=shaped(fits["max_gap"]),
        kind=shaped(np.array(kinds, dtype=object)),
        power_exponent=shaped(fits["p"]),
        power_C=shaped(fits["pC"]),
        power_tightness=shaped(fits["pgap"]),
        message=shaped(np.array(messages, dtype=object)),
        valid=shaped(valid),
        floor=level.reshape(nv.shape),
    )
