"""The Bode, Nichols and tune figures as an engineer reads them: the phase wrapped to
(-360, 0] with the -180 deg line, the requirement lines, the run count, a fixed 0-1 success
axis, every label inside the canvas and one legend entry per trace. In process, on
loops whose margins python-control gives independently."""

import math

import control as ct
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.lines import Line2D

from atlas_sim.linear import plots
from atlas_sim.linear.margins import margins
from atlas_sim.linear.requirements import Requirements
from atlas_sim.linear.tune import figure as tune_figure

REQ = Requirements(gain_margin_min_db=6.0, phase_margin_min_deg=30.0)
s = ct.tf("s")
# A double integrator with a lead and two lags (the lateral outer loop's shape): its phase
# starts just below -180 deg, which np.angle reports as about +180 deg.
LEAD_LOOP = 0.05 * (1 + s / 0.05) / (s**2 * (1 + s / 2.0) * (1 + s / 5.0))
# A type-1 loop with a phase crossover at 1 rad/s (|L| = 1/4 there: GM 12.04 dB).
LAG_LOOP = 0.5 / (s * (s + 1) ** 2)


def drawn(fig):
    FigureCanvasAgg(fig).draw()
    return fig


def texts_inside_canvas(fig):
    """The drawn texts (titles, axis labels, tick labels in view, legend entries) that
    reach outside the figure: [] when nothing is clipped."""
    r = fig.canvas.get_renderer()
    texts = list(fig.texts) + ([fig._suptitle] if fig._suptitle else [])
    for ax in fig.axes:
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        if ax.get_legend():
            texts += ax.get_legend().get_texts()
        for axis, lim in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            texts += [t.label1 for t in axis.get_major_ticks() if min(lim) <= t.get_loc() <= max(lim)]
    box = fig.bbox
    out = []
    for t in texts:
        if not (t.get_visible() and t.get_text()):
            continue
        e = t.get_window_extent(r)
        if not (e.x0 >= box.x0 - 0.5 and e.y0 >= box.y0 - 0.5 and e.x1 <= box.x1 + 0.5 and e.y1 <= box.y1 + 0.5):
            out.append(t.get_text())
    return out


def one_legend_entry_per_trace(ax):
    """Every labelled line, patch and error-bar set once in the legend, and nothing else."""
    traces = [a.get_label() for a in [*ax.get_lines(), *ax.patches, *ax.containers]]
    traces = [t for t in traces if not t.startswith("_")]
    legend = ax.get_legend()
    assert legend is not None, ax.get_ylabel()
    entries = [t.get_text() for t in legend.get_texts()]
    assert sorted(entries) == sorted(traces)
    assert len(set(entries)) == len(entries), entries


def hlines_at(ax, y):
    return [
        ln
        for ln in ax.get_lines()
        if len(set(np.asarray(ln.get_ydata(), float))) == 1 and np.isclose(np.asarray(ln.get_ydata(), float)[0], y)
    ]


@pytest.mark.parametrize("L", [LEAD_LOOP, LAG_LOOP], ids=["lead", "lag"])
def test_bode_phase_wrapped_with_the_critical_and_requirement_lines(L):
    m = margins(L)
    fig = drawn(plots.bode_figure(L, m, "loop at a point", REQ))
    a_mag, a_ph = fig.axes
    # THEN the phase axis is the wrapped range and every phase sample lies in it
    assert a_ph.get_ylim() == (-360.0, 0.0)
    trace = a_ph.get_lines()[0]
    ph = np.asarray(trace.get_ydata(), float)
    assert np.nanmin(ph) > -360.0 and np.nanmax(ph) <= 0.0
    # the phase at the gain crossover reads as -180 + PM (the margin's own convention),
    # and PM agrees with python-control's
    w = np.asarray(trace.get_xdata(), float)
    i = np.nanargmin(np.abs(w - m.crossover_radps))
    assert ph[i] == pytest.approx(-180.0 + m.phase_margin_deg, abs=1.0)
    _gm, pm_ct, _wg, _wp = ct.margin(L)
    assert m.phase_margin_deg == pytest.approx(pm_ct, abs=0.05)
    # the -180 deg line, the PM requirement line and the GM requirement line
    assert hlines_at(a_ph, -180.0) and hlines_at(a_ph, -180.0 + REQ.phase_margin_min_deg)
    assert hlines_at(a_mag, -REQ.gain_margin_min_db)
    assert "[dB]" in a_mag.get_ylabel() and "[deg]" in a_ph.get_ylabel() and "[rad/s]" in a_ph.get_xlabel()
    assert texts_inside_canvas(fig) == []
    for ax in fig.axes:
        one_legend_entry_per_trace(ax)


def test_lag_loop_gain_margin_marked_against_its_truth():
    # |L(j1)| = 0.5 / (1 * 2) = 1/4 at the phase crossover w = 1 rad/s: GM = 20 log10 4
    m = margins(LAG_LOOP)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(4.0), abs=1e-6)
    assert m.phase_crossover_radps == pytest.approx(1.0, rel=1e-6)
    fig = drawn(plots.bode_figure(LAG_LOOP, m, "lag", REQ))
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(lb.startswith("GM 12.0 dB") and lb.endswith("pass") for lb in labels), labels


def test_nichols_critical_point_and_requirement_zone():
    m = margins(LEAD_LOOP)
    fig = drawn(plots.nichols_figure(LEAD_LOOP, m, "lead", REQ))
    (ax,) = fig.axes
    assert ax.get_xlim() == (-360.0, 0.0)
    ph = np.asarray(ax.get_lines()[0].get_xdata(), float)
    assert np.nanmin(ph) > -360.0 and np.nanmax(ph) <= 0.0
    crit = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [-180.0] and list(ln.get_ydata()) == [0.0]]
    assert crit
    (zone,) = ax.patches
    x0, y0 = zone.get_xy()
    assert (x0, y0, zone.get_width(), zone.get_height()) == (-210.0, -6.0, 60.0, 12.0)
    assert texts_inside_canvas(fig) == []
    one_legend_entry_per_trace(ax)


def tune_result(runs=4):
    from atlas_sim.montecarlo.stats import wilson_interval

    tail = {"n": runs, "p95": 1.05, "p99": 1.1, "max": 1.13}
    rows = [
        {
            "value": v,
            "gain_margin_db": gm,
            "phase_margin_deg": pm,
            "delay_margin_s": 1.0,
            "crossover_radps": 0.3,
            "margins_pass": pm >= 30,
            "meets": pm >= 30,
            "runs": runs,
            "successes": runs,
            "success_rate": 1.0,
            "success_ci95_wilson": list(wilson_interval(runs, runs)),
            "touchdown_tail": {
                "v_vertical_mps": tail,
                "v_horizontal_mps": dict(tail, max=0.1, p95=0.05),
                "tilt_deg": tail,
                "miss_m": tail,
            },
            "propellant_used_kg_p50": 200.0,
        }
        for v, gm, pm in ((0.3, 7.2, 29.1), (0.6, 2.0, 9.7))
    ]
    return {
        "campaign": "campaigns/terminal_mc.yaml",
        "runs": runs,
        "requirements": {"gain_margin_min_db": 6.0, "phase_margin_min_deg": 30.0, "delay_margin_min_s": 0.0},
        "rows": rows,
    }


def test_tune_figure_requirements_run_count_and_fixed_success_axis():
    fig = drawn(tune_figure(tune_result(runs=10), "lateral_east_outer", "modules.gnc.params.x.kd"))
    a_gm, a_pm, a_ok, a_v = fig.axes
    # all successes (a Wilson bound a hair below 1): the axis stays 0-1 (it used to auto-scale to 0.96-1.04)
    assert a_ok.get_ylim() == (0.0, 1.0)
    assert "10 Monte Carlo runs per value" in fig._suptitle.get_text()
    for ax, y in ((a_gm, 6.0), (a_pm, 30.0), (a_v, 1.5), (a_v, 0.5)):
        assert hlines_at(ax, y), (ax.get_ylabel(), y)
        lo, hi = ax.get_ylim()
        assert lo < y < hi, (ax.get_ylabel(), y, lo, hi)  # the requirement is in view, not on the edge
    for ax, unit in ((a_gm, "[dB]"), (a_pm, "[deg]"), (a_ok, "[-]"), (a_v, "[m/s]")):
        assert unit in ax.get_ylabel()
        one_legend_entry_per_trace(ax)
    assert texts_inside_canvas(fig) == []
    assert all(isinstance(ln, Line2D) for ln in a_v.get_lines())


def test_tune_figure_keeps_a_hard_touchdown_in_view():
    res = tune_result(runs=4)
    res["rows"][1]["touchdown_tail"]["v_vertical_mps"] = {"n": 4, "p95": 2.0, "p99": 2.4, "max": 2.5}
    a_v = drawn(tune_figure(res, "vertical", "kd")).axes[3]
    assert a_v.get_ylim()[1] > 2.5


def test_the_phase_margin_mark_ends_on_the_curve_of_a_loop_with_a_slosh_resonance():
    # a rigid attitude loop times a lightly damped slosh-like pole-zero pair: three gain
    # crossovers, the resonance's at a phase of +30 deg (-330 deg wrapped); the margin is the
    # distance to -180 deg on either side, and its mark runs from -180 deg to the curve
    wz, wp, zeta = 2.2, 2.5, 0.01
    L = (
        (2 * s + 1)
        / (s**2 * (0.25 * s + 1))
        * (s**2 / wz**2 + 2 * zeta * s / wz + 1)
        / (s**2 / wp**2 + 2 * zeta * s / wp + 1)
    )
    m = margins(L)
    fig = drawn(plots.bode_figure(L, m, "loop with a resonance", REQ))
    _a_mag, a_ph = fig.axes
    (mark,) = [
        ln for ln in a_ph.get_lines() if ln.get_label().startswith("PM ") and "requirement" not in ln.get_label()
    ]
    y0, y1 = np.asarray(mark.get_ydata(), float)
    assert y0 == -180.0 and abs(y1 + 180.0) == pytest.approx(m.phase_margin_deg, abs=1e-6)
    trace = a_ph.get_lines()[0]
    w, ph = np.asarray(trace.get_xdata(), float), np.asarray(trace.get_ydata(), float)
    i = np.nanargmin(np.abs(w - m.crossover_radps))
    assert ph[i] == pytest.approx(y1, abs=1.0)
    # both requirement lines of the keep-out band around -180 deg
    assert hlines_at(a_ph, -180.0 + REQ.phase_margin_min_deg) and hlines_at(a_ph, -180.0 - REQ.phase_margin_min_deg)
    for ax in fig.axes:
        one_legend_entry_per_trace(ax)
