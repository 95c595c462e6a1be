"""The step grid: a step h for which every delay is an integer multiple of h."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._validate import positive
from ..errors import InputError, NotCommensurateError

__all__ = ["ALIGN_RTOL", "aligned_step", "alignment", "auto_step"]

#: Relative tolerance within which ``delay / h`` must be an integer for the delay to count as aligned.
ALIGN_RTOL = 1e-12
#: The automatic step is never smaller than h_max / _MAX_REFINE (beyond that the delays count as incommensurate).
_MAX_REFINE = 64


def alignment(delays: Sequence[float], h: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(K, aligned)``: the nearest integers ``K_j ~ delay_j / h`` and whether each is exact.

    A delay is aligned when ``|delay - K h| <= ALIGN_RTOL * delay``.
    """
    d = np.asarray(delays, dtype=float)
    k = np.rint(d / h)
    return k.astype(np.int64), np.abs(d - k * h) <= ALIGN_RTOL * d


def aligned_step(delays: Sequence[float], h_max: float) -> tuple[float, np.ndarray]:
    """Largest ``h <= h_max`` for which every delay is an integer multiple of ``h``.

    Parameters
    ----------
    delays : sequence of float
        Positive delays (at least one).
    h_max : float
        Upper bound on the step.

    Returns
    -------
    h : float
        The step, ``min(delays) / n`` for the smallest admissible integer ``n``.
    K : ndarray of int
        ``delays / h`` as integers.

    Raises
    ------
    NotCommensurateError
        When no ``h >= h_max / 64`` aligns every delay to ``ALIGN_RTOL``.
    """
    h_max = positive("h_max", h_max)
    d = np.asarray(delays, dtype=float)
    if d.size == 0:
        raise InputError("delays", delays, "must contain at least one delay", "pass the delays to align")
    dmin = float(d.min())
    n0 = max(1, int(np.ceil(dmin / h_max * (1 - 1e-12))))
    if n0 > 10**7:
        raise InputError(
            "h_max",
            h_max,
            f"is too small for the delays: min(delays)/h_max = {n0:.3g} > 1e7 steps per delay",
            "pass a larger h_max",
        )
    n = np.arange(n0, _MAX_REFINE * n0 + 1, dtype=float)
    ratio = d[:, None] * n[None, :] / dmin  # delay_j / h for h = dmin / n
    ok = np.all(np.abs(ratio - np.rint(ratio)) <= ALIGN_RTOL * ratio, axis=0)
    if ok.any():
        h = dmin / n[np.argmax(ok)]
        steps = float(d.max()) / h
        if steps > 10**7:
            raise InputError(
                "delays",
                tuple(float(v) for v in d),
                f"span too many steps: the step that fits the "
                f"smallest delay is h = {h:.3g}, so the largest delay is {steps:.3g} > 1e7 steps",
                "pass delays of comparable size (or rescale time)",
            )
        return h, np.rint(d / h).astype(np.int64)
    raise NotCommensurateError(
        "delays",
        tuple(float(v) for v in d),
        f"no step h in [h_max/{_MAX_REFINE}, h_max] (h_max={h_max:g}) makes every delay an integer multiple "
        f"of h to relative tolerance {ALIGN_RTOL:g}",
        "round the delays to commensurate values, or pass h explicitly (the delays are then read by "
        "Hermite interpolation and the order drops near breaking points)",
    )


def auto_step(spans: Sequence[float], others: Sequence[float], h_max: float) -> float:
    """The step a closed loop integrates at: aligned to every delay when one ``h >= h_max / 64`` is, else aligned
    to ``spans`` (the delays the saved grid must step in whole strides: prediction spacing, input and output
    delays) with the ``others`` read between grid points, else ``min(h_max, every delay)``.

    The solver keeps order 4 in every case (non-aligned delays: Hermite reads and split steps).
    """
    h_max = positive("h_max", h_max)
    for group in (list(spans) + list(others), list(spans)):
        try:
            return aligned_step(group, h_max)[0]
        except NotCommensurateError:
            continue
    return min([h_max, *spans, *others])
