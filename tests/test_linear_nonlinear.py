"""The linear loop models against the nonlinear closed loop (composed runs of terminal.yaml).

- A 5 deg roll-reference step (test input of the flight software) with an underdamped
  roll tuning: the linear model's overshoot and settling time (to 10 %) agree with the
  nonlinear run's within 20 %. The nonlinear response is the difference of two runs with
  the same seed, with and without the step, so noise and guidance cancel.
- The vertical loop's gain scaled by its reported gain margin oscillates without damping
  in the nonlinear run; at half that gain (6 dB inside the margin) the same oscillation dies.
"""

import os
import tempfile

import numpy as np
import pytest

from atlas_core import frames
from atlas_sim.modes.composed import run_composed
from atlas_sim.linear import linearize as lz
from atlas_sim.linear import loops as lp
from atlas_sim.linear import reference as rf
from atlas_sim.linear.margins import margins
from atlas_sim.linear.response import step_metrics
from atlas_sim.run.scenario import load

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
ROLL = [
    "modules.gnc.params.control.terminal.roll.kp=0.36",
    "modules.gnc.params.control.terminal.roll.kd=0.5",
    # the linear model takes the realised torque as the demanded one (0.283 overshoot). Every
    # allocator delivers the demand (tests/test_allocation_truth.py): without the minimum
    # impulse bit the nonlinear overshoot is 0.24 with simplex, facet and HiGHS alike. With
    # it their equal-cost thrusts are quantised differently (0.243, 0.272, 0.240); the
    # facet's pulses land nearest the linear model, the gap is the quantisation's
    "modules.gnc.params.command.allocator=facet",
]


def _truth(scen, field):
    got = {}

    def monitor(rec):
        if rec.module.role == "dke":
            m = rec.result.messages.get("/atlas/dke/truth")
            if m is not None:
                got[rec.t_ns] = np.array(getattr(m, field), dtype=float)

    summary = run_composed(scen, tempfile.mkdtemp(prefix="atlas_linnl_"), monitor=monitor)
    return got, summary


def _loops(scen, t_s):
    ref = rf.fly(scen)
    op = rf.point(ref, int(t_s * 1e9))
    ls, _P, _A = lp.build(op, scen, lz.command_period_s(scen), lz.delays_s(scen), lz.gnc_params(scen))
    return ls


@pytest.mark.slow
def test_roll_step_response_linear_against_nonlinear():
    t0, deg = 62.0, 5.0
    base = load(TERMINAL, sets=ROLL)
    step = load(
        TERMINAL,
        sets=ROLL
        + [
            f"modules.gnc.params.test_input.t_s={t0}",
            f"modules.gnc.params.test_input.attitude_step_B_deg=[{deg}, 0.0, 0.0]",
        ],
    )
    qa, _ = _truth(base, "q_ib")
    qb, _ = _truth(step, "q_ib")
    ts = sorted(t for t in qa if t in qb and t0 * 1e9 <= t <= (t0 + 25.0) * 1e9)
    y = np.array([frames.rotvec_from_quat(frames.qmul(frames.qconj(qa[t]), qb[t]))[0] for t in ts])
    nl = step_metrics((np.array(ts) - ts[0]) / 1e9, y, np.radians(deg), band=0.10)
    tl, yl = _loops(base, t0 + 5.0).reference_step(0, np.radians(deg), 100)
    li = step_metrics(tl, yl, np.radians(deg), band=0.10)
    assert li["overshoot"] > 0.1  # the tuning is underdamped
    assert nl["overshoot"] == pytest.approx(li["overshoot"], rel=0.20)
    assert nl["settling_time_s"] == pytest.approx(li["settling_time_s"], rel=0.20)


def _oscillation(scen, t_lo, t_hi):
    vz, summary = _truth(scen, "v_bl_l_mps")
    ts = np.array(sorted(vz))
    v = np.array([vz[t][2] for t in ts])
    sel = (ts >= t_lo * 1e9) & (ts <= t_hi * 1e9)
    w = v[sel] - np.convolve(v[sel], np.ones(9) / 9, mode="same")  # the oscillation about the trend
    w = w[8:-8]
    third = len(w) // 3
    return np.abs(w[:third]).max(), np.abs(w[-third:]).max(), summary


@pytest.mark.slow
def test_vertical_gain_at_its_margin_oscillates_without_damping():
    base = load(TERMINAL)
    m = margins(_loops(base, 70.0).open_loop("vertical"))
    assert np.isfinite(m.gain_margin_db) and m.gain_margin_db > 6.0
    k = 10 ** (m.gain_margin_db / 20.0)
    kd = base.module("gnc").params.get("control", {}).get("terminal", {}).get("vertical", {}).get("kd", 0.8)
    at_margin = load(TERMINAL, sets=[f"modules.gnc.params.control.terminal.vertical.kd={kd * k}"])
    inside = load(TERMINAL, sets=[f"modules.gnc.params.control.terminal.vertical.kd={kd * k / 2}"])
    early, late, _ = _oscillation(at_margin, 62.0, 85.0)
    early_in, late_in, _ = _oscillation(inside, 62.0, 85.0)
    assert late >= 0.8 * early  # no damping at the margin
    assert late_in < 0.8 * early_in  # damped 6 dB inside it
    assert early_in < 0.3 * early
