"""Figures: importing and drawing any atlas plot leaves the user's matplotlib backend and
pyplot alone (a notebook keeps its inline figures after run.plot()); every standard run
figure, rendered from a real terminal run, reads at a glance: units scaled to the data in
every label, nothing cut at the canvas edge, one legend entry per trace and per phase, the
trajectory and the navigation error in the site frame, overlapping traces told apart."""

import os
import re
import subprocess
import sys

import numpy as np
import pytest

from tests.figcheck import assert_reads_at_a_glance, legend_labels as _legend_labels

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_KEEPS_BACKEND = """
import matplotlib
matplotlib.use("svg")                       # the user's choice, before atlas is imported
import pandas as pd
import atlas_sim.analysis.plots, atlas_sim.linear.plots, atlas_sim.linear.tune
import atlas_sim.montecarlo.plots, atlas_sim.montecarlo.sensitivity
df = pd.DataFrame({"propellant_used_kg": [10.0, 11.0, 12.5]})
atlas_sim.montecarlo.plots.propellant_histogram(df, OUT + "/p.png")
from tests.test_linear_plots import tune_result
atlas_sim.linear.tune.plot(tune_result(), "vertical", "modules.gnc.params.x", OUT + "/t.png")
import matplotlib.pyplot as plt
print(matplotlib.get_backend(), len(plt.get_fignums()))
"""


def test_plots_keep_the_users_backend_and_no_pyplot_state(tmp_path):
    # GIVEN a user who chose a backend WHEN atlas plot modules are imported and draw THEN the
    # backend is still theirs, pyplot holds no atlas figure, and the PNGs are written
    code = f"OUT = {str(tmp_path)!r}\n" + _KEEPS_BACKEND
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["svg", "0"]
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "t.png").stat().st_size > 1000


# ---------------------------------------------------------------- the standard run figures
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
UNIT = re.compile(r"\[[^\]]+\]")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    import atlas_sim.api as atlas

    return atlas.run(TERMINAL, seed=3, out=str(tmp_path_factory.mktemp("plots") / "run"))


@pytest.fixture(scope="module")
def figures(run):
    """Every standard figure of the run, drawn as ./atlas analyze writes it (DPI, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from atlas_sim.analysis import plots

    out = {}
    for kind in plots.PLOTS:
        fig = run.plot(kind)
        fig.set_dpi(plots.DPI)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        out[kind] = (fig, canvas.get_renderer())
    return out


@pytest.mark.parametrize("kind", ["trajectory", "velocities", "attitude", "actuators", "nav_error", "slosh", "mass"])
def test_figure_reads_units_inside_the_canvas_one_entry_per_trace(figures, kind):
    # GIVEN a standard figure of a real terminal run, drawn as analyze saves it
    fig, renderer = figures[kind]
    # THEN it reads at a glance (units, nothing cut, one legend entry per trace)
    assert_reads_at_a_glance(fig, renderer, kind)


@pytest.mark.parametrize("kind", ["velocities", "attitude", "actuators", "nav_error", "slosh", "mass"])
def test_time_figures_have_a_legend_for_the_phases(figures, run, kind):
    fig, _ = figures[kind]
    phases = dict.fromkeys(run.topic("/atlas/gnc/telemetry")["mode_name"])
    assert [t for t in _legend_labels(fig) if t.startswith("phase ")] == [f"phase {p}" for p in phases]


def test_trajectory_in_the_site_frame_with_the_miss_vector(figures, run):
    # GIVEN the 250 m x 60 m terminal descent THEN plan view, profile and close-up are in m
    fig, _ = figures["trajectory"]
    plan, prof, zoom = fig.axes
    assert (plan.get_xlabel(), plan.get_ylabel()) == ("east [m]", "north [m]")
    assert prof.get_ylabel() == "altitude above the terrain [m]" and "[m]" in prof.get_xlabel()
    truth = run.topic("/atlas/dke/truth")
    x, y = plan.lines[0].get_data()
    np.testing.assert_allclose(x, truth["r_bl_l_m[0]"].to_numpy())
    np.testing.assert_allclose(y, truth["r_bl_l_m[1]"].to_numpy())
    # AND the close-up draws the miss vector from the target to the touchdown point, large
    td = run.touchdown
    arrow = next(a for a in zoom.texts if getattr(a, "arrow_patch", None) is not None)
    np.testing.assert_allclose(arrow.xy, td["r_BL_L_m"][:2])
    np.testing.assert_allclose(arrow.xyann, td["target_L_m"][:2])
    half = zoom.get_xlim()[1]
    assert zoom.get_ylim()[1] == half and td["miss_m"] >= 0.25 * half
    assert f"miss {td['miss_m']:.2f} m" in zoom.get_title()


def test_nav_error_in_the_site_frame_beside_the_body_attitude(figures, run):
    # GIVEN the errors drawn WHEN compared with estimate - truth from the topics THEN the
    # position row is r_bl_l_est_m - r_bl_l_m (east, north, up), in the unit of its label
    from atlas_sim.analysis import plots

    fig, _ = figures["nav_error"]
    axs = np.array(fig.axes).reshape(3, 3)
    assert [a.get_title() for a in axs[0]] == ["east", "north", "up"]
    assert [a.get_title() for a in axs[2]] == ["about x_B", "about y_B", "about z_B"]
    assert "site" in axs[0, 0].get_ylabel() and "body" in axs[2, 0].get_ylabel()
    tel, truth = run.topic("/atlas/gnc/telemetry"), run.topic("/atlas/dke/truth")
    common = tel.index.intersection(truth.index)
    unit = UNIT.search(axs[0, 0].get_ylabel()).group()[1:-1]
    k = next(d for d, name in plots.UNITS["m"] if name == unit)
    for j in range(3):
        want = (tel.loc[common, f"r_bl_l_est_m[{j}]"] - truth.loc[common, f"r_bl_l_m[{j}]"]).to_numpy() / k
        line = next(ln for ln in axs[0, j].lines)
        np.testing.assert_allclose(line.get_ydata(), want, atol=1e-9)


def test_actuator_traces_that_overlap_stay_distinguishable(figures):
    fig, _ = figures["actuators"]
    engines, rcs = fig.axes
    styles = [(ln.get_linestyle(), ln.get_linewidth()) for ln in engines.lines]
    assert len(styles) == 3 and len(set(styles)) == 3
    cmd = next(ln for ln in rcs.lines if ln.get_label() == "commanded (GNC)")
    real = next(ln for ln in rcs.lines if ln.get_label() == "realised (ACT)")
    assert cmd.get_linestyle() != "None" and real.get_linestyle() == "None" and real.get_marker() not in ("", "None")


def test_run_plot_draws_into_a_given_figure(run):
    from matplotlib.figure import Figure

    fig = Figure()
    assert run.plot("velocities", fig=fig) is fig and len(fig.axes) == 2


# ---------------------------------------------------------------- the pieces, against truth
def test_scale_picks_the_unit_of_the_data():
    from atlas_sim.analysis.plots import scale

    assert scale([-60.0, 250.0], "m") == (1.0, "m")
    assert scale([30e3, -658e3], "m") == (1e3, "km")
    assert scale([0.004], "m") == (1e-3, "mm")
    assert scale([0.2], "m/s") == (1e-2, "cm/s")
    assert scale([0.004], "deg") == (1 / 3600, "arcsec")
    assert scale([], "m") == (1.0, "m") and scale([np.nan, 0.0], "deg") == (1.0, "deg")


def test_envelope_of_a_sawtooth_is_its_peak_line_and_a_smooth_curve_is_kept():
    from atlas_sim.analysis.plots import envelope

    # GIVEN a sigma that grows for three samples and drops at every fourth (a 2 Hz update at 8 Hz)
    saw = np.tile([0.25, 0.283, 0.313, 0.341], 40)
    np.testing.assert_allclose(envelope(saw), 0.341)
    smooth = np.exp(-np.linspace(0, 3, 100))
    np.testing.assert_array_equal(envelope(smooth), smooth)
    decaying = np.concatenate([np.linspace(1.0, 0.9, 4) + 0.5 * np.exp(-k) for k in range(30)][::-1])
    assert np.all(envelope(decaying) >= decaying)


def test_covariance_in_the_site_frame_against_scipy_rotations():
    from scipy.spatial.transform import Rotation

    from atlas_sim.analysis.metrics import dcm_n, sigma_in_frame

    rng = np.random.default_rng(4)
    rot = Rotation.random(5, random_state=rng)
    q = rot.as_quat()[:, [3, 0, 1, 2]]  # scipy is scalar last
    np.testing.assert_allclose(dcm_n(q), rot.as_matrix(), atol=1e-12)
    a = rng.normal(size=(5, 3, 3))
    p = a @ a.transpose(0, 2, 1) + np.eye(3)
    c = rot.as_matrix()
    want = np.sqrt(np.array([np.diag(ci @ pi @ ci.T) for ci, pi in zip(c, p)]))
    np.testing.assert_allclose(sigma_in_frame(c, p, None), want, rtol=1e-12)
    # only the diagonal known: exact for an uncorrelated P, and the trace is kept
    d = np.diagonal(p, axis1=1, axis2=2)
    want = np.sqrt(np.array([np.diag(ci @ np.diag(di) @ ci.T) for ci, di in zip(c, d)]))
    np.testing.assert_allclose(sigma_in_frame(c, None, d), want, rtol=1e-12)
    np.testing.assert_allclose((sigma_in_frame(c, None, d) ** 2).sum(1), d.sum(1), rtol=1e-12)


def test_site_frame_sigma_from_the_full_covariance_of_a_real_run(tmp_path):
    # GIVEN a run whose telemetry carries the full covariance WHEN its nav errors are built
    # THEN the site-frame sigma is sqrt(diag(C_LI P C_LI^T)), C_LI from scipy and the truth
    # quaternions, P read back through the API's DataFrames
    from scipy.spatial.transform import Rotation

    import atlas_sim.api as atlas
    from atlas_sim.analysis import bagread, metrics

    run = atlas.run(
        TERMINAL, seed=3, out=str(tmp_path / "run"), set={"modules.gnc.params.telemetry_full_cov": True, "t_max_s": 10}
    )
    T = bagread.read_bag(run.bag_dir)["topics"]
    ne = metrics.nav_errors(T["/atlas/dke/truth"], T["/atlas/gnc/telemetry"])
    assert ne["sigma_l_source"] == "covariance"
    tel, truth = run.topic("/atlas/gnc/telemetry"), run.topic("/atlas/dke/truth")
    common = tel.index.intersection(truth.index)
    n = int(round(np.sqrt(sum(c.startswith("cov[") for c in tel.columns))))
    p = tel.loc[common, [f"cov[{i}]" for i in range(n * n)]].to_numpy().reshape(-1, n, n)[:, :3, :3]

    def rot(q):  # scalar-first columns -> scipy (scalar last)
        return Rotation.from_quat(truth.loc[common, [f"{q}[{i}]" for i in (1, 2, 3, 0)]].to_numpy())

    c_li = (rot("q_lb") * rot("q_ib").inv()).as_matrix()
    want = np.sqrt(np.einsum("nii->ni", c_li @ p @ c_li.transpose(0, 2, 1)))
    np.testing.assert_allclose(ne["sigma_r_l_m"], want, rtol=1e-9)
