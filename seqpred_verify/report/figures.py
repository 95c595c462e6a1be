"""Figures of a stability report (Matplotlib, Agg backend); every helper returns ``(fig, axes)``.

The helpers follow python-control's convention: they draw and hand back the figure and its axes, and
saving is separate (:func:`save_png`, with fixed metadata so that the bytes are reproducible).

* :func:`plot_transient` -- the paper's Figs. 1, 3 and 5: ``x_1``, ``x_2`` and ``u`` against ``t``;
* :func:`plot_prediction` -- Figs. 2, 4 and 6: the prediction ``z_m(t)`` beside ``x(t + d)``;
* :func:`plot_stage_envelopes` -- the stage errors ``e_i`` of the proofs ((e1)/(ei), (e0)/(ei')) on a log
  scale with their fitted envelopes, and the fitted, exact (linearised) and guaranteed (Halanay, printed
  and corrected constants) rates per stage;
* :func:`plot_property_runs` -- ``||x(t)||`` of a batch of random initial histories.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

__all__ = [
    "SignalLabels",
    "StageCurves",
    "plot_transient",
    "plot_prediction",
    "plot_stage_envelopes",
    "plot_property_runs",
    "save_png",
    "png_bytes",
]

_DPI = 110
_METADATA = {"Software": None}  # no version string, no date: identical bytes on every run
_RATE_STYLES = {"fitted": ("o-", "C0"), "exact": ("s--", "C2"), "printed": ("v:", "C3"), "corrected": ("^-.", "C1")}


@dataclass(frozen=True)
class SignalLabels:
    """Axis labels with units for a system's state components and inputs.

    Attributes
    ----------
    state : tuple of str
        One label per state component, e.g. ``("x_1 = theta (rad)", "x_2 = theta' (rad/s)")``.
    input : tuple of str
        One label per input, e.g. ``("u (N m)",)``.
    """

    state: tuple[str, ...]
    input: tuple[str, ...]


@dataclass(frozen=True)
class StageCurves:
    """Stage-error norms and their rates, as :func:`plot_stage_envelopes` draws them.

    Attributes
    ----------
    index : tuple of int
        Stage indices (0 is the observer error of output feedback, 1..m the predictors).
    t : tuple of ndarray
        Times of each stage's norm.
    norm : tuple of ndarray
        ``||e_i(t)||`` on the paper's initial data.
    C, fitted : tuple of float
        The fitted envelope ``C exp(-fitted t)`` (NaN where none).
    rates : Mapping[str, Sequence[float or None]]
        Per stage, the ``"exact"``, ``"printed"`` and ``"corrected"`` rates (None where not available).
    """

    index: tuple[int, ...]
    t: tuple[np.ndarray, ...]
    norm: tuple[np.ndarray, ...]
    C: tuple[float, ...]
    fitted: tuple[float, ...]
    rates: Mapping[str, Sequence[float | None]]


def _figure(nrows: int, ncols: int = 1, *, width: float = 7.5, height: float = 2.6) -> tuple[Figure, np.ndarray]:
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height * nrows), squeeze=False, layout="constrained")
    return fig, axes


def _caption(fig: Figure, title: str, caption: str) -> None:
    fig.suptitle(title, fontsize=11)
    if caption:
        fig.get_layout_engine().set(rect=(0, 0.06, 1, 0.94))
        fig.text(0.5, 0.01, caption, ha="center", va="bottom", fontsize=8, wrap=True)


def plot_transient(
    t: np.ndarray, x: np.ndarray, u: np.ndarray, labels: SignalLabels, *, title: str, caption: str = ""
) -> tuple[Figure, np.ndarray]:
    """The transient response (the paper's Figs. 1, 3, 5): state components and input against time.

    Parameters
    ----------
    t : ndarray (S,)
        Times (s).
    x : ndarray (S, n)
        Plant state of one trajectory.
    u : ndarray (S, p)
        Input ``u(t) = alpha(z_m(t))`` (eq. (u) / (uo)).
    labels : SignalLabels
        Labels with units.
    title, caption : str
        Figure title and a caption with the parameters.

    Returns
    -------
    fig : Figure
    axes : ndarray of Axes, shape (2,)
        States, then input.
    """
    fig, ax = _figure(2)
    for j in range(x.shape[1]):
        ax[0, 0].plot(t, x[:, j], lw=1.4, label=labels.state[j])
    for j in range(u.shape[1]):
        ax[1, 0].plot(t, u[:, j], lw=1.2, color=f"C{3 + j}", label=labels.input[j])
    ax[0, 0].set_ylabel("state")
    ax[1, 0].set_ylabel("input")
    for a in ax[:, 0]:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
        a.set_xlim(t[0], t[-1])
    _caption(fig, title, caption)
    return fig, ax[:, 0]


def plot_prediction(
    t: np.ndarray,
    prediction: np.ndarray,
    actual: np.ndarray,
    labels: SignalLabels,
    *,
    d: float,
    title: str,
    caption: str = "",
) -> tuple[Figure, np.ndarray]:
    """The prediction ``z_m(t)`` beside the actual ``x(t + d)`` (the paper's Figs. 2, 4, 6).

    Parameters
    ----------
    t : ndarray (S,)
        Times ``t <= T - d`` (s).
    prediction, actual : ndarray (S, n)
        ``z_m(t)`` (``zhat_m`` for output feedback) and ``x(t + d)``.
    labels : SignalLabels
    d : float
        The input delay.
    title, caption : str

    Returns
    -------
    fig : Figure
    axes : ndarray of Axes, shape (n,)
        One panel per state component.
    """
    n = prediction.shape[1]
    fig, ax = _figure(n)
    for j in range(n):
        a = ax[j, 0]
        a.plot(t, actual[:, j], lw=2.2, color="0.65", label=f"actual x_{j + 1}(t + {d:g})")
        a.plot(t, prediction[:, j], lw=1.1, ls="--", color=f"C{j}", label=f"predictor z_m,{j + 1}(t)")
        a.set_ylabel(labels.state[j])
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
        a.set_xlim(t[0], t[-1])
    _caption(fig, title, caption)
    return fig, ax[:, 0]


def _anchor_line(a: Axes, t: np.ndarray, C: float, rate: float, **style: object) -> None:
    a.plot(t, C * np.exp(-rate * t), **style)


def plot_stage_envelopes(
    curves: StageCurves, *, title: str, caption: str = "", max_curves: int = 8
) -> tuple[Figure, np.ndarray]:
    """Stage errors on a log scale with envelopes, and the rates per stage.

    The top panel draws ``||e_i(t)||`` for up to ``max_curves`` stages (evenly chosen, always the first
    and the last), the fitted envelope ``C exp(-r t)`` of each drawn stage (dashed), and for the first
    drawn stage lines of the exact and corrected guaranteed slopes through the fitted ``C``. The bottom
    panel plots the fitted, exact (linearised), printed and corrected rates against the stage index.

    Parameters
    ----------
    curves : StageCurves
    title, caption : str
    max_curves : int
        Most stages drawn in the top panel.

    Returns
    -------
    fig : Figure
    axes : ndarray of Axes, shape (2,)
    """
    fig, ax = _figure(2, height=3.0)
    top, bottom = ax[0, 0], ax[1, 0]
    count = len(curves.index)
    shown = sorted(set(np.linspace(0, count - 1, min(count, max_curves)).round().astype(int).tolist()))
    cmap = plt.get_cmap("viridis")
    floor, peak = np.inf, 0.0
    for pos in shown:
        colour = cmap(pos / max(count - 1, 1))
        norm = curves.norm[pos]
        positive = norm > 0
        if positive.any():
            floor = min(floor, float(norm[positive].min()))
            peak = max(peak, float(norm[positive].max()))
        top.semilogy(curves.t[pos][positive], norm[positive], color=colour, lw=1.2, label=f"||e_{curves.index[pos]}||")
        if np.isfinite(curves.fitted[pos]):
            _anchor_line(top, curves.t[pos], curves.C[pos], curves.fitted[pos], color=colour, lw=0.8, ls="--")
    first = shown[0] if shown else None
    if first is not None and np.isfinite(curves.fitted[first]):
        for key, ls in (("exact", (0, (1, 1))), ("corrected", "-.")):
            rate = curves.rates[key][first]
            if rate is not None and np.isfinite(rate):
                _anchor_line(
                    top,
                    curves.t[first],
                    curves.C[first],
                    rate,
                    color=_RATE_STYLES[key][1],
                    lw=1.0,
                    ls=ls,
                    label=f"{key} rate {rate:.3g} (stage {curves.index[first]})",
                )
    if np.isfinite(floor):  # the data set the range; envelopes extrapolated outside their window are clipped
        top.set_ylim(max(floor, 1e-16) * 0.5, peak * 10.0)
    top.set_xlabel("t (s)")
    top.set_ylabel("||e_i(t)|| (log scale)")
    top.grid(alpha=0.3, which="both")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    idx = np.array(curves.index)
    bottom.plot(
        idx,
        curves.fitted,
        _RATE_STYLES["fitted"][0],
        color=_RATE_STYLES["fitted"][1],
        ms=4,
        label="fitted (simulation)",
    )
    for key in ("exact", "printed", "corrected"):
        vals = np.array([np.nan if v is None else v for v in curves.rates[key]], dtype=float)
        if np.isfinite(vals).any():
            bottom.plot(
                idx,
                vals,
                _RATE_STYLES[key][0],
                color=_RATE_STYLES[key][1],
                ms=4,
                label={
                    "exact": "exact (linearised, spectral)",
                    "printed": "guaranteed, printed constants",
                    "corrected": "guaranteed, corrected constants",
                }[key],
            )
    if not any(v is not None for key in ("printed", "corrected") for v in curves.rates[key]):
        bottom.text(
            0.02,
            0.05,
            "no guaranteed rate: Halanay's condition a > b fails with the design's\n"
            "constants, printed and corrected (the proof gives no rate)",
            transform=bottom.transAxes,
            fontsize=7,
            color=_RATE_STYLES["corrected"][1],
        )
    bottom.axhline(0.0, color="0.3", lw=0.6)
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    bottom.set_xlabel("stage i (0 = observer)")
    bottom.set_ylabel("decay rate (1/s)")
    bottom.grid(alpha=0.3)
    bottom.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    _caption(fig, title, caption)
    return fig, ax[:, 0]


def plot_property_runs(
    t: np.ndarray, norms: np.ndarray, passed: np.ndarray, *, title: str, caption: str = ""
) -> tuple[Figure, np.ndarray]:
    """``||x(t)||`` of a batch of random initial histories on a log scale (failures in red).

    Parameters
    ----------
    t : ndarray (S,)
    norms : ndarray (B, S)
    passed : ndarray of bool (B,)
    title, caption : str

    Returns
    -------
    fig : Figure
    axes : ndarray of Axes, shape (1,)
    """
    fig, ax = _figure(1, height=3.2)
    a = ax[0, 0]
    for b in range(norms.shape[0]):
        keep = np.isfinite(norms[b]) & (norms[b] > 0)
        a.semilogy(t[keep], norms[b, keep], lw=0.9, color="C0" if passed[b] else "C3", alpha=0.8)
    a.plot([], [], color="C0", label=f"decays ({int(passed.sum())})")
    a.plot([], [], color="C3", label=f"fails ({int((~passed).sum())})")
    a.set_xlabel("t (s)")
    a.set_ylabel("||x(t)|| (log scale)")
    a.grid(alpha=0.3, which="both")
    a.legend(loc="upper right", fontsize=8)
    _caption(fig, title, caption)
    return fig, ax[:, 0]


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes without dates or version strings (reproducible)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI, metadata=_METADATA)
    plt.close(fig)
    return buf.getvalue()


def save_png(fig: Figure, path: str) -> bytes:
    """Write the figure to ``path`` as PNG (see :func:`png_bytes`) and return the bytes."""
    data = png_bytes(fig)
    with open(path, "wb") as fh:
        fh.write(data)
    return data
