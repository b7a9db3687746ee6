"""Main-engine FDIR (atlas_gnc/fdir.py): the detector on synthetic IMU data, then closed loop.

Synthetic: a truth of its own (each engine's thrust a first-order lag after its delays, as
REFERENCE.md's engine response; the rigid body's rates from the engines' torques about the
centre of mass), the IMU's noise (VRW, ARW) and the per-run dispersions (thrust scale and
bias, accelerometer bias) drawn at 3 sigma. Closed loop: the scenarios of
scenarios/faults flown composed in process, an engine lost in braking and after S2.
"""

import math
import os
import shutil
import tempfile

import numpy as np
import pytest

from atlas_core.vehicle import Vehicle
from atlas_gnc.fdir import EngineFdir
from atlas_gnc.params import Fdir
from atlas_gnc.samples import ImuSample

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DT = 0.125
NS = 1_000_000_000
MASS = 8000.0
COM = np.array([1.4, 0.0, 0.0])
J = np.diag([20000.0, 15000.0, 15000.0])
VRW, ARW = 3.3e-4, math.radians(0.125) / 60.0  # [m/s/sqrt(s)], [rad/sqrt(s)]


def fdir():
    v = Vehicle()
    r, d = v.rcs_layout()
    return EngineFdir(Fdir(), v, r, d, v.rcs_thrust_N, 0.25), v


def fly(on, thr, t_end_s, fail=None, t_fail_s=math.inf, scale=(0, 0, 0), bias_N=(0, 0, 0), accel_bias=0.0, seed=0):
    """Feed the detector t_end_s of synthetic flight; (detections, first detection time [s]).

    ``thr(t)`` the commanded throttle (all engines), ``fail`` the engine lost at t_fail_s."""
    f, v = fdir()
    pos = np.asarray(v.engine_positions_B_m)
    F = v.engine_thrust_max_N
    rng = np.random.default_rng(seed)
    y = np.zeros(3)  # truth thrust fractions
    u = np.array([thr(0.0) if e else 0.0 for e in on])  # at ignition the reference jumps to the command
    omega = np.zeros(3)
    dets = []
    t_on = 0.0
    f.commanded(0, on, [thr(0.0)] * 3)
    n = int(round(t_end_s / DT))
    sub = 25
    for k in range(1, n + 1):
        t0 = (k - 1) * DT
        cmd = thr(t0 - (t0 % 0.25))  # commands at the actuator instants, applied from then
        dv = np.zeros(3)
        dth = np.zeros(3)
        h = DT / sub
        for j in range(sub):
            t = t0 + j * h
            tau = np.zeros(3)
            Fx = 0.0
            for i in range(3):
                alive = on[i] and not (fail == i and t >= t_fail_s)
                if alive and t - t_on >= 0.1:
                    u[i] += max(-0.5 * h, min(0.5 * h, cmd - u[i]))
                    tgt, tc = (1.0 + scale[i]) * u[i] + bias_N[i] / F, 0.2
                elif not alive and fail == i and t >= t_fail_s + 0.05:
                    tgt, tc = 0.0, 0.15
                else:
                    tgt, tc = y[i], 1.0
                y[i] = tgt + (y[i] - tgt) * math.exp(-h / tc)
                Fi = y[i] * F
                Fx += Fi
                tau[1] += (pos[i, 2] - COM[2]) * Fi
                tau[2] -= (pos[i, 1] - COM[1]) * Fi
            dv[0] += (Fx / MASS + accel_bias) * h
            omega += np.linalg.solve(J, tau) * h
            dth += omega * h
        dv += VRW * math.sqrt(DT) * rng.standard_normal(3)
        dth += ARW * math.sqrt(DT) * rng.standard_normal(3)
        t_ns = k * DT * NS
        d = f.update(int(round(t_ns)), [ImuSample(int(round(t_ns)), DT, dth, dv)], MASS, COM, J)
        if d is not None:
            dets.append(d)
            on = tuple(e and i != d.engine for i, e in enumerate(on))  # the recovery: commanded off
        if k % 2 == 0:
            f.commanded(int(round(t_ns)), on, [thr(k * DT)] * 3)
    return dets


@pytest.mark.parametrize("engine", [0, 1, 2])
@pytest.mark.parametrize("throttle", [1.0, 0.7])
def test_a_step_loss_of_one_engine_is_detected_within_1_s_and_isolated(engine, throttle):
    # GIVEN three engines steady at the throttle, WHEN one stops at 30.1 s
    dets = fly((True, True, True), lambda t: throttle, 40.0, fail=engine, t_fail_s=30.1)
    # THEN one detection, of that engine, within 1 s of the loss
    assert len(dets) == 1, dets
    d = dets[0]
    assert d.engine == engine, d
    assert 30.1 < d.t_ns * 1e-9 <= 31.1, d
    assert 0.0 <= d.latency_s < 1.0
    assert abs(d.y_lost_m - (0.6, 0.0, -0.6)[engine]) < 0.2, d


@pytest.mark.parametrize("engine", [0, 2])
def test_a_loss_of_one_of_the_two_approach_engines_is_detected_and_isolated(engine):
    dets = fly((True, False, True), lambda t: 0.75, 30.0, fail=engine, t_fail_s=20.05)
    assert [d.engine for d in dets] == [engine]
    assert dets[0].t_ns * 1e-9 - 20.05 < 1.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_noise_and_3_sigma_dispersions_never_trip_the_detector(sign):
    # thrust scale 3 x 1 %, bias 3 x 20 N per engine, accelerometer bias 3 x 1 mg, all adding up;
    # the throttle slewing at the rate limit and held, as in braking and the approach
    def thr(t):
        return 1.0 if t < 40.0 else max(0.55, 1.0 - 0.5 * (t - 40.0)) if t < 80.0 else min(0.9, 0.55 + 0.1 * (t - 80))

    dets = fly(
        (True, True, True),
        thr,
        120.0,
        scale=(-0.03 * sign,) * 3,
        bias_N=(-60.0 * sign,) * 3,
        accel_bias=-3 * 9.80665e-3 * sign,
        seed=int(sign > 0),
    )
    assert dets == []


# ---------------------------------------------------------------------------------------
# closed loop


def fly_scenario(path, sets=None):
    """Composed run in process; (summary, fdir events [(t_s, detail)], engine commands seen)."""
    import json

    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    scen = load(path, sets=sets)
    events = []

    def monitor(rec):
        for e in rec.result.events:
            if e.kind == "fdir":
                events.append((e.header.stamp.sec + e.header.stamp.nanosec * 1e-9, json.loads(e.detail_json)))

    tmp = tempfile.mkdtemp(prefix="fdir_")
    try:
        summary = run_composed(scen, os.path.join(tmp, "run"), monitor=monitor)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary, events


def fdir_events(summary):
    return [e for e in summary["events"] if e["kind"] == "fdir"]


def test_the_terminal_scenario_raises_no_false_alarm():
    s, ev = fly_scenario(os.path.join(ROOT, "scenarios", "terminal.yaml"))
    assert s["outcome"] == "landed"
    assert ev == [] and fdir_events(s) == []


@pytest.mark.slow
def test_an_outer_engine_lost_after_s2_is_isolated_and_the_run_aborted():
    # GIVEN engine 0 lost at 800 s, in the approach on engines 0 and 2 (S2 at ~774 s)
    s, ev = fly_scenario(os.path.join(ROOT, "scenarios", "faults", "engine_out_after_s2.yaml"))
    det = [d for _, d in ev if d["action"] == "isolated"]
    # THEN detected within 1 s, isolated to engine 0, and the centre engine alone cannot land
    assert [d["unit"] for d in det] == ["main_engine.0"]
    assert 800.0 < det[0]["t_s"] <= 801.0, det
    assert [d["action"] for _, d in ev] == ["isolated", "abort"]
    assert s["outcome"] == "abort_engine_out", s["outcome"]


@pytest.mark.slow
@pytest.mark.parametrize("engine", [0, 2])
def test_an_outer_engine_lost_in_braking_is_isolated_and_the_run_aborted(engine):
    path = os.path.join(ROOT, "scenarios", "faults", "engine_out_braking.yaml")
    s, ev = fly_scenario(path, [f"faults=[{{unit: main_engine.{engine}, mode: off, at_s: 200.0}}]"])
    det = [d for _, d in ev if d["action"] == "isolated"]
    assert [d["unit"] for d in det] == [f"main_engine.{engine}"]
    assert 200.0 < det[0]["t_s"] <= 201.0, det
    assert s["outcome"] == "abort_engine_out"
