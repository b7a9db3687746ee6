"""RCS thruster FDIR (atlas_gnc/rcs_fdir.py): the detector and isolator on a rigid body flown
by an independent integrator (thrusters with per-run errors, PWM pulses, an IMU with noise),
and the closed loop of the shipped fault scenarios (isolation, reconfiguration, landing)."""

import math
import os

import numpy as np
import pytest

from atlas_core.rcs_geometry import force_torque_matrix, thruster_layout
from atlas_gnc.rcs_fdir import RcsFdir, RcsFdirParams
from atlas_gnc.samples import ImuSample

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T, F, H = 0.25, 220.0, 0.125  # cycle [s], thrust [N], IMU interval [s]
COM = np.array([1.3, 0.01, -0.02])
J = np.array([[12000.0, 50.0, -30.0], [50.0, 10000.0, 20.0], [-30.0, 20.0, 10500.0]])
MASS = 8000.0


def _truth_layout(rng, k_sigma):
    """Thruster positions and directions with per-run errors at k_sigma (sign drawn), and the
    thrust scale of each: what ACT would fly."""
    r, d = thruster_layout()
    scale = 1.0 + k_sigma * 0.02 * rng.choice([-1.0, 1.0], size=24)
    mis = math.radians(0.5) * k_sigma
    dt = d.copy()
    for i in range(24):
        a, b = np.linalg.svd(d[i : i + 1])[2][1:]  # two cross axes
        dt[i] = d[i] + mis * (rng.choice([-1.0, 1.0]) * a + rng.choice([-1.0, 1.0]) * b)
        dt[i] /= np.linalg.norm(dt[i])
    return r, dt, scale


def _fly(n_cycles, fault=None, k_sigma=3.0, seed=0, gyro_noise=2e-6, demand_scale=600.0):
    """Fly n_cycles of random torque demands; fault = (j, mode, first cycle). Returns the events."""
    rng = np.random.default_rng(seed)
    r_n, d_n = thruster_layout()
    r_t, d_t, scale = _truth_layout(rng, k_sigma)
    Bn = force_torque_matrix(r_n, d_n, COM)
    Bt = force_torque_matrix(r_t, d_t, COM)
    fd = RcsFdir(RcsFdirParams(), r_n, d_n, F, T)
    Jinv = np.linalg.inv(J)
    w = np.array([0.002, -0.001, 0.0015])
    events = []
    for k in range(n_cycles):
        # the command: a torque demand made by a couple per axis, sized to it
        tau = demand_scale * rng.standard_normal(3) - 4.0 * (J @ w)  # a rate loop of 4 rad/s
        u = np.zeros(24)
        for ax in range(3):
            col = Bn[3 + ax]
            for i in np.argsort(-np.sign(tau[ax]) * col)[:2]:
                u[i] += abs(tau[ax]) / (2.0 * abs(col[i]))
        on = np.clip(u / F * T, 0.0, T - 0.010)
        on[on < 0.0227] = 0.0  # minimum impulse bit
        fd.command(k * 250_000_000, on, np.zeros(3), np.zeros(3), MASS, COM, J, (True, True, False))
        start, stop = np.full(24, 0.010), 0.010 + on
        if fault is not None and k >= fault[2]:
            start[fault[0]], stop[fault[0]] = (0.0, T) if fault[1] == "stuck_on" else (0.0, 0.0)
        # exact pulse edges: constant thrust and acceleration between them
        edges = np.unique(np.concatenate([[0.0, H, T], start, stop]))
        dth, dv = np.zeros(3), np.zeros(3)
        for a, b in zip(edges[:-1], edges[1:]):
            firing = (start <= a) & (stop >= b) & (stop > start)
            ft = Bt @ (F * scale * firing)
            h = b - a
            wd = Jinv @ (ft[3:] - np.cross(w, J @ w))  # rates of mrad/s: w x J w barely moves
            dth += w * h + 0.5 * wd * h * h
            w = w + wd * h
            dv += ft[:3] / MASS * (b - a)
            if abs(b - H) < 1e-12 or abs(b - T) < 1e-12:
                t_ns = k * 250_000_000 + int(round(b * 1e9))
                fd.imu([ImuSample(t_ns, H, dth + gyro_noise * rng.standard_normal(3), dv.copy())])
                dth, dv = np.zeros(3), np.zeros(3)
        ev, _ = fd.update((k + 1) * 250_000_000)
        events += [(t * 1e-9, e) for t, _, e in ev]
    return events


def test_errors_within_three_sigma_and_noise_are_never_a_fault():
    # GIVEN thrust scale and misalignment errors at 3 sigma on every thruster, gyro noise
    # WHEN 2 x 2 minutes of busy random torque demands are flown
    # THEN no detection
    for seed in range(2):
        assert _fly(480, seed=seed) == []


@pytest.mark.parametrize(
    "j, mode",
    [(10, "stuck_on"), (5, "stuck_on"), (2, "stuck_on"), (20, "stuck_on"), (3, "stuck_off"), (14, "stuck_off")],
)
def test_a_failed_thruster_is_isolated_within_its_persistence(j, mode):
    # 2 and 20 (also 5 and 23) are pure-pitch pairs: one torque, opposite axial forces;
    # 3 is the thruster opposite 4 and 14 the one opposite 2 (the loop fires them to counter)
    cfg = RcsFdirParams()
    events = _fly(140, fault=(j, mode, 100), seed=1, demand_scale=900.0)
    assert events, "not detected"
    t, e = events[0]
    assert (e["unit"], e["action"], e["mode"]) == (f"rcs.{j}", "isolated", mode)
    latency = t - 100 * T
    persistence = math.ceil(cfg.cusum_threshold / cfg.increment_max) * T
    assert persistence <= latency <= (persistence + 0.5 if mode == "stuck_on" else 4.0), latency


def _flown(name, tmp_path, faults=None):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import parse, read_yaml_mapping

    raw = dict(read_yaml_mapping(os.path.join(ROOT, "scenarios", "faults", name)))
    if faults is not None:
        raw["faults"] = faults
    return run_composed(parse(raw, name), str(tmp_path), bag=False)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, faults",
    [
        ("rcs_stuck_on.yaml", None),  # rcs.10 (roll -, lower) stuck on at 300 s
        # rcs.3 of the shipped scenario fires twice after 300 s (a stuck-off there is harmless and
        # unseen); rcs.20 (upper axial, -x at 180 deg) is the most fired thruster
        ("rcs_stuck_off.yaml", [{"unit": "rcs.20", "mode": "stuck_off", "at_s": 300.0}]),
    ],
)
def test_the_fault_scenarios_isolate_the_thruster_reconfigure_and_land(name, faults, tmp_path):
    s = _flown(name, tmp_path, faults)
    assert s["outcome"] == "landed", s["reason"]
    assert s["touchdown"]["within_criteria"], s["touchdown"]["criteria_failed"]
    tl = s["faults"]
    (f,) = tl["faults"]
    assert f["isolated_right"], tl
    assert tl["false_alarms"] == 0
    assert f["latency_s"] <= (2.0 if f["mode"] == "stuck_on" else 60.0), f
    fdir = [e for e in s["events"] if e["kind"] == "fdir"]
    assert [e["detail"]["action"] for e in fdir] == ["isolated", "reconfigured"]
    assert fdir[0]["detail"]["mode"] == f["mode"]
