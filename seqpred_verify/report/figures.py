"""Plot functions of the package: each takes a result, draws into given axes or a new figure, returns its artists.

In python-control's style (``plot(response, ax=...)`` returning a ``ControlPlot``): a plot function takes the
object a computation returned, accepts ``ax=`` (the axes to draw in; a new figure is made when it is None) and
returns a :class:`Plot` holding the figure, the axes and the artists per axes, so that a caller can restyle a
line, add to a legend or put several plots into one figure. Saving is separate (:func:`png_bytes`,
:func:`save_png`, with fixed metadata so that the bytes are reproducible). Figures are made without pyplot,
so importing this module leaves the caller's Matplotlib backend alone.

Labels come from the system: state, input and output names and units
(:class:`~seqpred_verify.model.system.RetardedSystem`).

* :func:`plot_transient` -- the paper's Figs. 1, 3 and 5: the state components and the input against ``t``;
* :func:`plot_prediction` -- Figs. 2, 4 and 6: the prediction ``z_m(t)`` beside ``x(t + d)``;
* :func:`plot_stage_envelopes` -- the stage errors ``e_i`` of the proofs ((e1)/(ei), (e0)/(ei')) on a log
  scale with their fitted envelopes, and the fitted, exact (linearised) and guaranteed (Halanay, printed
  and corrected constants) rates per stage (from a :class:`~seqpred_verify.analysis.table.StageTable`);
* :func:`plot_property_runs` -- ``||x(t)||`` of a batch of initial histories (from a
  :class:`~seqpred_verify.verify.gas.GasEvidence`), failures in red;
* :func:`plot_sweep` -- the stability maps of a sweep (from a :class:`~seqpred_verify.verify.sweep.SweepResult`).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from ..analysis.table import StageTable
from ..control.result import ClosedLoopResult
from ..errors import InputError
from ..model.system import RetardedSystem
from ..verify.gas import GasEvidence
from ..verify.sweep import SweepResult

__all__ = [
    "Plot",
    "plot_transient",
    "plot_prediction",
    "plot_stage_envelopes",
    "plot_property_runs",
    "plot_sweep",
    "save_png",
    "png_bytes",
]

_DPI = 110
_METADATA = {"Software": None}  # no version string, no date: identical bytes on every run
_RATE_STYLES = {
    "fitted": ("o-", "C0"),
    "exact": ("s--", "C2"),
    "printed": ("v:", "C3"),
    "corrected": ("^-.", "C1"),
    "certified": ("D-", "C4"),
}
_STAGE_LEGEND_MAX = 8  # up to this many stages each gets a legend entry; more get a colour bar
_VERDICT_COLOURS = {"holds": "#2ca02c", "inconclusive": "#ff7f0e", "violated": "#d62728"}
_VERDICT_WORDS = {"holds": "converged", "inconclusive": "inconclusive", "violated": "diverged (violated)"}


@dataclass(frozen=True, eq=False)
class Plot:
    """What a plot function drew.

    Attributes
    ----------
    figure : Figure
    axes : ndarray of Axes
        The axes drawn in, in the order the function documents.
    lines : ndarray of list
        Same shape as ``axes``: the artists drawn in each (lines, collections, texts), in drawing order.
    legends : tuple of Legend
        The legends made.
    """

    figure: Figure
    axes: np.ndarray
    lines: np.ndarray
    legends: tuple[Any, ...]


def _axes(ax: object, count: int, *, height: float, width: float = 7.5) -> tuple[Figure, np.ndarray, bool]:
    """``count`` axes: the caller's (``ax`` an Axes or a sequence of them) or a new figure's (``ax`` None)."""
    if ax is None:
        fig = Figure(figsize=(width, height * count), layout="constrained")
        axes = np.array(fig.subplots(count, 1, squeeze=False)[:, 0], dtype=object)
        return fig, axes, True
    given = [ax] if isinstance(ax, Axes) else list(np.ravel(np.asarray(ax, dtype=object)))
    if len(given) != count or not all(isinstance(a, Axes) for a in given):
        raise InputError("ax", ax, f"must be {count} Axes (got {len(given)})", f"pass {count} axes, or ax=None")
    figure = given[0].get_figure(root=True)
    assert isinstance(figure, Figure)
    return figure, np.array(given, dtype=object), False


def _finish(fig: Figure, axes: np.ndarray, drawn: list[list[Artist]], legends: list[Any], title: str | None) -> Plot:
    if title:
        fig.suptitle(title, fontsize=11)
    lines = np.empty(len(axes), dtype=object)
    for i, artists in enumerate(drawn):
        lines[i] = artists
    return Plot(fig, axes, lines, tuple(legends))


def _system(result: ClosedLoopResult) -> RetardedSystem | None:
    return result.system if isinstance(result.system, RetardedSystem) else None


def _state_names(result: ClosedLoopResult) -> tuple[list[str], list[str]]:
    """Names and labels (name with unit) of the state components; ``x_j`` where the result has no system."""
    system, n = _system(result), result.x.shape[-1]
    if system is None:
        names = ["x"] if n == 1 else [f"x_{j + 1}" for j in range(n)]
        return names, names
    return list(system.state_names), [system.state_label(j) for j in range(n)]


def _member(result: ClosedLoopResult, member: int) -> int:
    B = result.x.shape[0]
    if isinstance(member, bool) or not isinstance(member, (int, np.integer)) or not -B <= member < B:
        raise InputError("member", member, f"must be a batch index in [0, {B})", "pick a trajectory of the batch")
    return int(member) % B


def _check_result(result: object) -> ClosedLoopResult:
    if not isinstance(result, ClosedLoopResult):
        raise InputError("result", result, "must be a ClosedLoopResult", "pass the output of simulate(...)")
    return result


def plot_transient(result: ClosedLoopResult, *, member: int = 0, ax: object = None, title: str | None = None) -> Plot:
    """The transient response (the paper's Figs. 1, 3, 5): state components and input against time.

    Parameters
    ----------
    result : ClosedLoopResult
        A simulation (:func:`seqpred_verify.simulate`); the whole horizon is drawn.
    member : int
        The trajectory of the batch to draw.
    ax : Axes or sequence of 2 Axes, optional
        Where to draw the states and the input; a new figure when None.
    title : str, optional
        Figure title (only for a new figure).

    Returns
    -------
    Plot
        ``axes``: states, then input; ``lines``: one line per state component, one per input.
    """
    result = _check_result(result)
    b = _member(result, member)
    fig, axes, new = _axes(ax, 2, height=2.6)
    _, labels = _state_names(result)
    system = _system(result)
    p = result.u.shape[-1]
    inputs = (
        [system.input_label(j) for j in range(p)] if system else (["u"] if p == 1 else [f"u_{j + 1}" for j in range(p)])
    )
    drawn: list[list[Artist]] = [[], []]
    for j in range(result.x.shape[-1]):
        drawn[0] += axes[0].plot(result.t, result.x[b, :, j], lw=1.4, label=labels[j])
    for j in range(p):
        drawn[1] += axes[1].plot(result.t, result.u[b, :, j], lw=1.2, color=f"C{3 + j}", label=inputs[j])
    axes[0].set_ylabel("state")
    axes[1].set_ylabel("input" + (f" ({system.input_units[0]})" if system and p == 1 and system.input_units[0] else ""))
    legends = []
    for a in axes:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        legends.append(a.legend(loc="upper right", fontsize=8))
        a.set_xlim(result.t[0], result.t[-1])
    return _finish(fig, axes, drawn, legends, title if new else None)


def plot_prediction(result: ClosedLoopResult, *, member: int = 0, ax: object = None, title: str | None = None) -> Plot:
    """The prediction ``z_m(t)`` (``zhat_m`` for output feedback) beside ``x(t + d)`` (the paper's Figs. 2, 4, 6).

    Parameters
    ----------
    result : ClosedLoopResult
        A simulation; drawn for ``t <= T - d``.
    member : int
    ax : Axes or sequence of n Axes, optional
        One per state component; a new figure when None.
    title : str, optional

    Returns
    -------
    Plot
        ``lines`` per axes: the actual ``x_j(t + d)``, then the prediction.
    """
    result = _check_result(result)
    b = _member(result, member)
    n = result.x.shape[-1]
    fig, axes, new = _axes(ax, n, height=2.6)
    names, labels = _state_names(result)
    predictor = "zhat_m" if result.kind == "output" else "z_m"
    drawn: list[list[Artist]] = []
    legends = []
    t = result.prediction_t
    for j in range(n):
        a = axes[j]
        drawn.append(
            a.plot(t, result.x_ahead[b, :, j], lw=2.2, color="0.65", label=f"actual {names[j]}(t + {result.d:g})")
            + a.plot(t, result.prediction[b, :, j], lw=1.1, ls="--", color=f"C{j}", label=f"prediction {predictor}(t)")
        )
        a.set_ylabel(labels[j])
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        legends.append(a.legend(loc="upper right", fontsize=8))
        if t.size:
            a.set_xlim(t[0], t[-1])
    return _finish(fig, axes, drawn, legends, title if new else None)


def _anchor_line(a: Axes, t: np.ndarray, C: float, rate: float, **style: Any) -> list[Line2D]:
    return a.plot(t, C * np.exp(-rate * t), **style)


_RATE_WORDS = {
    "exact": "exact (linearised cascade, spectral)",
    "printed": "guaranteed, printed constants",
    "corrected": "guaranteed, corrected constants",
    "certified": "certified (cascade of block certificates)",
}


def _stage_lines(
    top: Axes, table: StageTable, cmap: ListedColormap, name: str, keyed: bool
) -> tuple[list[Artist], float, float]:
    """Every stage's ``||e_i(t)||`` with its fitted envelope dashed in the same colour; the data's range."""
    drawn: list[Artist] = []
    floor, peak = np.inf, 0.0
    for pos, row in enumerate(table.rows):
        colour = cmap(pos)
        norm = table.errors.norm(row.stage)[0]
        keep = np.isfinite(norm) & (norm > 0)
        t = table.errors.t[keep]
        if keep.any():
            floor = min(floor, float(norm[keep].min()))
            peak = max(peak, float(norm[keep].max()))
        drawn += top.semilogy(
            t, norm[keep], color=colour, lw=1.1, label=f"||{name}_{row.stage}||" if keyed else "_nolegend_"
        )
        if np.isfinite(row.rate) and t.size:
            drawn += _anchor_line(top, t, row.C, row.rate, color=colour, lw=0.8, ls="--", label="_nolegend_")
    return drawn, floor, peak


def _reference_slopes(top: Axes, table: StageTable, certified: Sequence[float | None] | None) -> list[Artist]:
    """Through the first stage's ``C``: its exact, corrected guaranteed and certified slopes."""
    first = table.rows[0] if table.rows else None
    if first is None or not np.isfinite(first.rate):
        return []
    t = table.errors.t[np.isfinite(table.errors.norm(first.stage)[0])]
    lines = [("exact", first.cascade, (0, (1, 1))), ("corrected", first.guaranteed_corrected, "-.")]
    drawn: list[Artist] = []
    for key, rate, ls in lines + ([("certified", certified[0], "-")] if certified else []):
        if rate is not None and np.isfinite(rate):
            label = f"{key} rate {rate:.3g} (stage {first.stage})"
            drawn += _anchor_line(top, t, first.C, rate, color=_RATE_STYLES[key][1], lw=1.0, ls=ls, label=label)
    return drawn


def _stage_colour_bar(fig: Figure, top: Axes, table: StageTable, cmap: ListedColormap) -> Axes:
    """The colour bar of the stage index beside the top panel (more stages than legend entries)."""
    stages = [r.stage for r in table.rows]
    bounds = np.arange(stages[0] - 0.5, stages[-1] + 1.0)
    mappable = ScalarMappable(norm=BoundaryNorm(bounds, cmap.N), cmap=cmap)
    cax = top.inset_axes((1.015, 0.0, 0.025, 1.0))  # beside the panel, in the margin the legends use
    bar = fig.colorbar(mappable, cax=cax)
    bar.set_label("stage i", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    bar.locator = MaxNLocator(integer=True)
    bar.update_ticks()
    return bar.ax


def _error_panel(
    fig: Figure, top: Axes, table: StageTable, certified: Sequence[float | None] | None, name: str
) -> tuple[list[Artist], Any]:
    """The top panel: stage errors, envelopes, reference slopes, their legend and (many stages) the colour bar."""
    count = len(table.rows)
    cmap = ListedColormap([colormaps["viridis"](v) for v in np.linspace(0.0, 0.92, max(count, 1))])
    keyed = count <= _STAGE_LEGEND_MAX
    drawn, floor, peak = _stage_lines(top, table, cmap, name, keyed)
    handles = [Line2D([], [], color="0.3", lw=0.8, ls="--", label="fitted envelope C exp(-r t), same colour")]
    drawn += _reference_slopes(top, table, certified)
    if np.isfinite(floor):  # the data set the range; envelopes extrapolated outside their window are clipped
        top.set_ylim(max(floor, 1e-16) * 0.5, peak * 10.0)
    top.set_xlabel("t (s)")
    top.set_ylabel(f"||{name}_i(t)|| (log scale)")
    top.grid(alpha=0.3, which="both")
    existing, names_ = top.get_legend_handles_labels()
    place = (
        {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0)}
        if keyed
        else {"loc": "lower left", "bbox_to_anchor": (0.0, 1.01), "ncol": 2}  # the colour bar takes the right side
    )
    legend = top.legend(
        existing + handles, names_ + [h.get_label() for h in handles], fontsize=7, borderaxespad=0.0, **place
    )
    if not keyed:
        drawn.append(_stage_colour_bar(fig, top, table, cmap))
    return drawn, legend


def _rate_panel(bottom: Axes, table: StageTable, certified: Sequence[float | None] | None) -> tuple[list[Artist], Any]:
    """The bottom panel: fitted, exact, printed, corrected and certified rates against the stage index."""
    rows = table.rows
    idx = np.array([r.stage for r in rows])
    style = _RATE_STYLES["fitted"]
    drawn: list[Artist] = []
    drawn += bottom.plot(idx, [r.rate for r in rows], style[0], color=style[1], ms=4, label="fitted (simulation)")
    series: dict[str, list[float | None]] = {
        "exact": [r.cascade for r in rows],
        "printed": [r.guaranteed_stated for r in rows],
        "corrected": [r.guaranteed_corrected for r in rows],
    }
    if certified is not None:
        series["certified"] = list(certified)
    for key, values in series.items():
        vals = np.array([np.nan if v is None else float(v) for v in values])
        if np.isfinite(vals).any():
            drawn += bottom.plot(
                idx, vals, _RATE_STYLES[key][0], color=_RATE_STYLES[key][1], ms=4, label=_RATE_WORDS[key]
            )
    if all(v is None for v in series["printed"] + series["corrected"]):
        drawn.append(
            bottom.text(
                0.02,
                0.05,
                "no guaranteed rate: Halanay's condition a > b fails with the design's\n"
                "constants, printed and corrected (the proof gives no rate)",
                transform=bottom.transAxes,
                fontsize=7,
                color=_RATE_STYLES["corrected"][1],
            )
        )
    bottom.axhline(0.0, color="0.3", lw=0.6)
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    bottom.set_xlabel("stage i (0 = observer)" if table.errors.kind == "output" else "stage i")
    bottom.set_ylabel("decay rate (1/s)")
    bottom.grid(alpha=0.3)
    return drawn, bottom.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)


def plot_stage_envelopes(
    table: StageTable,
    *,
    ax: object = None,
    title: str | None = None,
    certified: Sequence[float | None] | None = None,
) -> Plot:
    """Stage errors on a log scale with their fitted envelopes, and the rates per stage.

    The top panel draws ``||e_i(t)||`` of every stage (first batch member), each with its fitted envelope
    ``C exp(-r t)`` dashed in the same colour, and through the first stage's ``C`` lines of its exact,
    corrected guaranteed and certified slopes. Up to eight stages each have a legend entry; more are keyed by a
    colour bar of the stage index. The bottom panel plots the fitted, exact (linearised, cascade), printed,
    corrected and certified rates against the stage index.

    Parameters
    ----------
    table : StageTable
        :func:`seqpred_verify.analysis.table.stage_table`.
    ax : sequence of 2 Axes, optional
    title : str, optional
    certified : sequence of float or None, optional
        Per row of ``table``, the rate the cascade certificate certifies for the stage (the smallest certified block
        rate up to it, ``stage.certificate``: :mod:`seqpred_verify.certificates.cascade`), None where there is none.

    Returns
    -------
    Plot
    """
    if not isinstance(table, StageTable):
        raise InputError("table", table, "must be a StageTable", "pass the output of stage_table(...)")
    fig, axes, new = _axes(ax, 2, height=3.0)
    name = "e~" if table.errors.kind == "output" else "e"
    top, top_legend = _error_panel(fig, axes[0], table, certified, name)
    bottom, bottom_legend = _rate_panel(axes[1], table, certified)
    return _finish(fig, axes, [top, bottom], [top_legend, bottom_legend], title if new else None)


def plot_property_runs(
    evidence: GasEvidence, *, members: Sequence[int] | None = None, ax: object = None, title: str | None = None
) -> Plot:
    """``||x(t)||`` of a batch of initial histories on a log scale: decaying members blue, failing ones red.

    Parameters
    ----------
    evidence : GasEvidence
        :func:`seqpred_verify.verify.gas.gas_evidence`; a member fails when any of its signals fails.
    members : sequence of int, optional
        The batch members to draw (default all).
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    Plot
        ``lines``: one line per drawn member, then the two legend proxies.
    """
    if not isinstance(evidence, GasEvidence):
        raise InputError("evidence", evidence, "must be a GasEvidence", "pass the output of gas_evidence(...)")
    fig, axes, new = _axes(ax, 1, height=3.2)
    a = axes[0]
    result = evidence.result
    passed = np.all([s.passed for s in evidence.signals], axis=0)
    norms = evidence.signal("plant").norm
    chosen = list(range(norms.shape[0])) if members is None else [int(b) for b in members]
    drawn: list[list[Artist]] = [[]]
    for b in chosen:
        keep = np.isfinite(norms[b]) & (norms[b] > 0)
        drawn[0] += a.semilogy(result.t[keep], norms[b, keep], lw=0.9, color="C0" if passed[b] else "C3", alpha=0.8)
    ok = int(sum(passed[b] for b in chosen))
    drawn[0] += a.plot([], [], color="C0", label=f"decays ({ok})")
    drawn[0] += a.plot([], [], color="C3", label=f"fails ({len(chosen) - ok})")
    system = _system(result)
    units = set(system.state_units) if system else {""}
    unit = f" ({units.pop()})" if len(units) == 1 and "" not in units else ""
    a.set_xlabel("t (s)")
    a.set_ylabel(f"||x(t)||{unit} (log scale)")
    a.grid(alpha=0.3, which="both")
    legend = a.legend(loc="upper right", fontsize=8)
    return _finish(fig, axes, drawn, [legend], title if new else None)


def _own_delays(result: SweepResult) -> str:
    """The system's own state delays of a sweep (for "delta = own"), or "" when they cannot be read."""
    points = result.spec.points()
    try:
        delays = result.spec.build(points[0]).system.delays if points else ()
    except Exception:  # a factory that needs its grid values: name the delay without its value
        return ""
    return ", ".join(f"{v:g}" for v in delays) or "none"


def _sweep_axes(ax: object, count: int) -> tuple[Figure, np.ndarray, bool]:
    """One panel per ``(delta, eps)`` side by side: square panels in a new figure, or the given axes."""
    if ax is not None:
        return _axes(ax, count, height=4.2)
    fig = Figure(figsize=(4.8 * count, 4.8), layout="constrained")
    return fig, np.array(fig.subplots(1, count, squeeze=False)[0], dtype=object), True


def _cell_mesh(a: Axes, group: list[Any], code: dict[str, float], cmap: ListedColormap) -> tuple[Artist, np.ndarray]:
    """The (d x m) cells of one panel coloured by verdict (``code``), white where not run; returns the m values."""
    ds = np.array([c.d for c in group])
    ms = np.array(sorted({m for c in group for m in c.m}))
    grid = np.full((ms.size, ds.size), np.nan)
    for j, c in enumerate(group):
        for m, v in zip(c.m, c.verdicts, strict=True):
            grid[np.searchsorted(ms, m), j] = code[v]
    mesh = a.pcolormesh(
        _edges(ds),
        _edges(ms.astype(float)),
        np.ma.masked_invalid(grid),
        cmap=cmap,
        vmin=-0.5,
        vmax=len(code) - 0.5,
        edgecolors="white",
        linewidth=0.5,
    )
    return mesh, ms


def _bound_lines(a: Axes, group: list[Any], top: float) -> list[Artist]:
    """The stated and corrected bounds ``m > value(d)`` (named in the legend when above the panel), and m_min."""
    ds = np.array([c.d for c in group])
    drawn: list[Artist] = []
    for kind, style in (("stated", "k-"), ("corrected", "b--")):
        values = np.array([c.stated_bound if kind == "stated" else c.corrected_bound for c in group])
        label = f"{group[0].label} {kind} bound" + ("" if values.min() < top else f" (above: m > {values.min():.3g})")
        drawn += a.plot(ds, values, style, marker="o", label=label)
    m_min = [c.m_min if c.m_min else np.nan for c in group]
    drawn += a.plot(ds, m_min, "w*", markersize=10, markeredgecolor="k", label="empirical m_min")
    return drawn


def _panel_title(delta: float | None, coef: float | None, coef_name: str, own: str) -> str:
    """``"delta = 1, eps = 0.3"``; the system's own delays (``own``, from :func:`_own_delays`) when delta is None."""
    if delta is not None:
        where = f"delta = {delta:g}"
    elif own == "none":
        where = "no state delay"
    else:
        where = f"delta = {own} (the system's own)" if own else "delta: the system's own"
    return f"{where}, {coef_name} = {'-' if coef is None else f'{coef:g}'}"


def _verdict_legend(a: Axes, verdicts: list[str]) -> Any:
    """The panel's legend below it: its lines, then the colour key of the cells."""
    key: list[Artist] = [
        Patch(facecolor=_VERDICT_COLOURS.get(v, "0.6"), label=_VERDICT_WORDS.get(v, v)) for v in verdicts
    ]
    key.append(Patch(facecolor="white", edgecolor="0.5", label="not run"))
    handles, labels = a.get_legend_handles_labels()
    labels += [k.get_label() for k in key]
    return a.legend(handles + key, labels, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)


def _sweep_panel(
    a: Axes, delta: float | None, coef: float | None, group: list[Any], verdicts: list[str], own: str
) -> tuple[list[Artist], Any]:
    """One stability map: cells, bound lines, axes labels, title and legend."""
    group = sorted(group, key=lambda c: c.d)
    code = {v: float(i) for i, v in enumerate(verdicts)}
    cmap = ListedColormap([_VERDICT_COLOURS.get(v, "0.6") for v in verdicts] or ["0.6"])
    mesh, ms = _cell_mesh(a, group, code, cmap)
    top = ms[-1] + 0.5
    artists = [mesh] + _bound_lines(a, group, top)
    a.set_ylim(ms[0] - 0.5, top)
    a.yaxis.set_major_locator(MaxNLocator(integer=True))
    a.set_xlabel("input delay d (s)")
    a.set_ylabel("number of predictors m")
    a.set_title(_panel_title(delta, coef, group[0].coef_name, own), fontsize=10)
    return artists, _verdict_legend(a, verdicts)


def plot_sweep(result: SweepResult, *, ax: object = None) -> Plot:
    """Stability maps (d x m) of a sweep, one panel per ``(delta, eps)``, with the bounds on m drawn over them.

    Cells: green converged (``holds``), red diverged (``violated``), orange ``inconclusive``, white not run
    (the colour key is in the legend). Curves: the stated and corrected ``m > value(d)`` (a bound above the
    panel is named in the legend), and the empirical minimal m (stars).

    Parameters
    ----------
    result : SweepResult
        :func:`seqpred_verify.verify.sweep.run_sweep`.
    ax : Axes or sequence of Axes, optional
        One per panel; a new figure when None.

    Returns
    -------
    Plot
        ``lines`` per panel: the cell mesh, the stated and corrected bound lines and the empirical m_min.
    """
    if not isinstance(result, SweepResult):
        raise InputError("result", result, "must be a SweepResult", "pass the output of run_sweep(...)")
    panels: dict[tuple[float | None, float | None], list[Any]] = {}
    for c in result.minimal_m():
        panels.setdefault((c.delta, c.coef), []).append(c)
    fig, axes, _ = _sweep_axes(ax, max(len(panels), 1))
    seen = {v for group in panels.values() for c in group for v in c.verdicts}
    verdicts = [v for v in _VERDICT_COLOURS if v in seen] + sorted(seen - set(_VERDICT_COLOURS))
    own = _own_delays(result)
    drawn: list[list[Artist]] = []
    legends = []
    for a, ((delta, coef), group) in zip(axes, panels.items(), strict=False):
        artists, legend = _sweep_panel(a, delta, coef, group, verdicts, own)
        drawn.append(artists)
        legends.append(legend)
    return _finish(fig, axes[: len(drawn)] if drawn else axes, drawn or [[]], legends, None)


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres (half-way between neighbours)."""
    if values.size == 1:
        half = 0.25 * abs(values[0]) or 0.5
        return np.array([values[0] - half, values[0] + half])
    mids = 0.5 * (values[1:] + values[:-1])
    return np.concatenate([[2 * values[0] - mids[0]], mids, [2 * values[-1] - mids[-1]]])


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes without dates or version strings (reproducible)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI, metadata=_METADATA)
    return buf.getvalue()


def save_png(fig: Figure, path: str) -> bytes:
    """Write the figure to ``path`` as PNG (see :func:`png_bytes`) and return the bytes."""
    data = png_bytes(fig)
    with open(path, "wb") as fh:
        fh.write(data)
    return data
