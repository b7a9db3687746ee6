"""Figures: importing and drawing any atlas plot leaves the user's matplotlib backend and
pyplot alone (a notebook keeps its inline figures after run.plot())."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_KEEPS_BACKEND = """
import matplotlib
matplotlib.use("svg")                       # the user's choice, before atlas is imported
import pandas as pd
import atlas_sim.analysis.plots, atlas_sim.linear.plots, atlas_sim.linear.tune
import atlas_sim.montecarlo.plots, atlas_sim.montecarlo.sensitivity
df = pd.DataFrame({"propellant_used_kg": [10.0, 11.0, 12.5]})
atlas_sim.montecarlo.plots.propellant_histogram(df, OUT + "/p.png")
rows = [{"value": 0.2, "gain_margin_db": 8.0, "phase_margin_deg": 40.0, "success_rate": 1.0, "miss_m_p95": 3.0},
        {"value": 0.3, "gain_margin_db": 7.0, "phase_margin_deg": 35.0, "success_rate": 1.0, "miss_m_p95": 2.0}]
atlas_sim.linear.tune.plot(rows, "vertical", "modules.gnc.params.x", OUT + "/t.png")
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
