"""Plot functions (seqpred_verify.report.figures): they take a result, draw into ``ax=``, return their artists, and
label every axis and legend with the system's names and units.

The data drawn is checked against the result it came from (the plotted arrays are the result's arrays), and the
sweep map against exact references: for ``x' = x + 0.5 u(t - d)``, ``alpha = -4 x`` the stage error obeys
``e' = e - 2 e(t - d/m)``, stable iff ``d/m < arccos(1/2)/sqrt(3) = 0.6046`` (Hayes), so the empirical minimal m
is 1 at d = 0.5 and 2 at d = 1; the bounds are (m) ``4 d`` and the corrected ``6 d``.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from seqpred_verify import (
    ConstantHistory,
    Example,
    SweepSpec,
    concat_histories,
    linear_controller,
    lure_system,
    run_sweep,
    simulate,
    state_feedback,
)
from seqpred_verify.analysis.table import stage_table
from seqpred_verify.errors import InputError
from seqpred_verify.report.figures import (
    Plot,
    plot_prediction,
    plot_property_runs,
    plot_stage_envelopes,
    plot_sweep,
    plot_transient,
)
from seqpred_verify.report.render import _signal_rows
from seqpred_verify.verify.gas import gas_evidence


def named_design(m: int = 5):
    system = lure_system(
        [[1.0]],
        [[0.5]],
        H=[[1.0]],
        name="throttle loop",
        state_names="speed",
        state_units="m/s",
        input_names="throttle",
        input_units="N",
        output_names="speed reading",
    )
    return state_feedback(system, linear_controller([[-4.0]]), d=1.0, L_f=1.0, eps=1.0, m=m)


@pytest.fixture(scope="module")
def result():
    design = named_design()
    x = ConstantHistory([[1.0], [0.4]])
    return simulate(design, x, concat_histories([ConstantHistory([[0.0], [0.2]])] * design.m), T=10.0, h_max=0.02)


def legend_texts(plot: Plot, i: int) -> list[str]:
    return [t.get_text() for t in plot.legends[i].get_texts()]


def test_transient_takes_a_result_and_labels_with_names_and_units(result) -> None:
    plot = plot_transient(result, member=1, title="T")
    assert isinstance(plot, Plot) and isinstance(plot.figure, Figure) and plot.axes.shape == (2,)
    assert legend_texts(plot, 0) == ["speed (m/s)"] and legend_texts(plot, 1) == ["throttle (N)"]
    assert plot.axes[1].get_ylabel() == "input (N)"
    (state_line,), (input_line,) = plot.lines
    np.testing.assert_array_equal(state_line.get_ydata(), result.x[1, :, 0])
    np.testing.assert_array_equal(input_line.get_ydata(), result.u[1, :, 0])
    assert state_line.get_xdata()[-1] == pytest.approx(10.0)  # the whole horizon is drawn
    assert plot.axes[0].get_xlim() == pytest.approx((0.0, 10.0))
    assert plot.figure.get_suptitle() == "T"
    assert [t.get_text() for t in plot.figure.texts] == ["T"]  # the title only: reports put captions below


def test_plots_draw_into_given_axes(result) -> None:
    fig = Figure()
    axes = fig.subplots(3, 1)
    plot = plot_transient(result, ax=axes[:2], title="ignored for given axes")
    assert plot.figure is fig and list(plot.axes) == list(axes[:2]) and fig.get_suptitle() == ""
    pred = plot_prediction(result, ax=axes[2])
    assert pred.figure is fig and pred.axes[0] is axes[2]
    with pytest.raises(InputError) as info:
        plot_transient(result, ax=axes[0])
    assert info.value.argument == "ax" and "must be 2 Axes" in str(info.value)
    with pytest.raises(InputError) as info:
        plot_transient(result, member=5)
    assert info.value.argument == "member"
    with pytest.raises(InputError) as info:
        plot_transient("not a result")  # type: ignore[arg-type]
    assert info.value.argument == "result"


def test_prediction_legend_names_the_state(result) -> None:
    plot = plot_prediction(result)
    assert legend_texts(plot, 0) == ["actual speed(t + 1)", "prediction z_m(t)"]
    assert plot.axes[0].get_ylabel() == "speed (m/s)"
    actual, prediction = plot.lines[0]
    np.testing.assert_array_equal(prediction.get_ydata(), result.prediction[0, :, 0])
    np.testing.assert_array_equal(actual.get_ydata(), result.x_ahead[0, :, 0])


def _case(m: int) -> Example:
    return Example(named_design(m), [1.0], [0.0], T=8.0)


def test_stage_envelopes_label_every_stage_and_the_dashed_envelopes() -> None:
    table = stage_table(_case(5), T=8.0, h_max=0.02)
    plot = plot_stage_envelopes(table)
    labels = legend_texts(plot, 0)
    assert [t for t in labels if t.startswith("||e_")] == [f"||e_{i}||" for i in range(1, 6)]
    assert "fitted envelope C exp(-r t), same colour" in labels
    assert any(t.startswith("exact rate 1.96") for t in labels)  # Lambert W rate of e' = e - 2 e(t - 0.2)
    assert [a for a in plot.lines[0] if isinstance(a, Axes)] == []  # no colour bar
    fitted = plot.lines[1][0]
    np.testing.assert_allclose(fitted.get_ydata(), [r.rate for r in table.rows])


def test_many_stages_get_a_colour_bar_not_a_thinned_legend() -> None:
    table = stage_table(_case(12), T=8.0, h_max=0.02)
    plot = plot_stage_envelopes(table)
    labels = legend_texts(plot, 0)
    assert not any(t.startswith("||e_") for t in labels)  # every stage is drawn, keyed by the colour bar
    assert "fitted envelope C exp(-r t), same colour" in labels
    bars = [a for a in plot.lines[0] if isinstance(a, Axes)]
    assert len(bars) == 1 and bars[0].get_ylabel() == "stage i"
    assert bars[0].get_ylim() == pytest.approx((0.5, 12.5))  # one colour band per stage 1..12
    drawn = [line for line in plot.lines[0] if hasattr(line, "get_linestyle") and line.get_linestyle() == "-"]
    assert len(drawn) == 12  # one solid line per stage


def test_property_runs_take_the_evidence_and_colour_failures() -> None:
    design = named_design(m=1)  # d/m = 1 > 0.6046: the stage error grows (Hayes)
    x = ConstantHistory([[1.0], [0.5], [-0.5]])
    evidence = gas_evidence(design, x, ConstantHistory([[0.1], [0.1], [0.1]]), T=10.0, h_max=0.02)
    plot = plot_property_runs(evidence, members=[1, 2])
    runs = plot.lines[0][:2]
    assert [line.get_color() for line in runs] == ["C3", "C3"]
    assert legend_texts(plot, 0) == ["decays (0)", "fails (2)"]
    assert plot.axes[0].get_ylabel() == "||x(t)|| (m/s) (log scale)"


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    spec = SweepSpec("linear-scalar", m=(1, 2, 3), d=(0.5, 1.0), n_histories=1, T=30.0)
    return run_sweep(spec, tmp_path_factory.mktemp("sweep") / "s.jsonl", executor="serial", progress=False)


def test_sweep_map_cells_bounds_and_colour_key(sweep) -> None:
    plot = plot_sweep(sweep)
    ax = plot.axes[0]
    mesh, stated, corrected, empirical = plot.lines[0]
    np.testing.assert_allclose(stated.get_xdata(), [0.5, 1.0])
    np.testing.assert_allclose(stated.get_ydata(), [2.0, 4.0])  # (m): (L_f + 1)^2 d
    np.testing.assert_allclose(corrected.get_ydata(), [3.0, 6.0])  # k (L_f + k) d / eps with k = 2
    np.testing.assert_allclose(empirical.get_ydata(), [1, 2])  # Hayes
    cells = mesh.get_array().reshape(3, 2)  # (m, d): 0 = converged, 1 = diverged
    np.testing.assert_array_equal(cells, [[0, 1], [0, 0], [0, 0]])
    key = legend_texts(plot, 0)
    assert {"converged", "diverged (violated)", "not run"} <= set(key)
    assert ax.get_title() == "no state delay, eps = 1" and "own" not in ax.get_title()
    assert all(float(t).is_integer() for t in ax.get_yticks())


def test_sweep_title_names_the_systems_own_delay(tmp_path) -> None:
    spec = SweepSpec("pendulum-s1", m=(4,), n_histories=1, T=10.0)
    result = run_sweep(spec, tmp_path / "p.jsonl", executor="serial", progress=False)
    assert plot_sweep(result).axes[0].get_title() == "delta = 1 (the system's own), eps = 0.3"


def test_tables_name_signals_with_units() -> None:
    data = {
        "example": {
            "signals": {
                "states": [{"name": "theta", "unit": "rad"}, {"name": "omega", "unit": ""}],
                "inputs": [{"name": "u", "unit": "N m"}],
                "outputs": [],
            }
        }
    }
    assert _signal_rows(data) == [("states", "theta (rad), omega"), ("inputs", "u (N m)")]
    assert _signal_rows({"example": {"units": "dimensionless"}}) == [("units", "dimensionless")]  # schema 1.0.0
