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


# ---------------------------------------------------------------------------------------
# the braking re-plan after an engine out (atlas_gnc/retarget.py)

R_MOON = 1737.4e3


def _braking_start(downrange_deg=22.0):
    """Periselene of the 100 x 30 km orbit (1681.6 m/s, REFERENCE.md) and a site ahead, in M."""
    a = math.radians(downrange_deg)
    r = np.array([R_MOON + 30e3, 0.0, 0.0])
    v = np.array([0.0, 1681.6, 0.0])
    site = R_MOON * np.array([math.cos(a), math.sin(a), 0.0])
    return r, v, site


def test_the_shifted_target_keeps_its_radius_and_track_and_moves_downrange():
    from atlas_gnc.retarget import shifted_target

    r = np.array([R_MOON + 20e3, 0.0, 3e3])
    site = R_MOON * np.array([math.cos(0.1), math.sin(0.1), 0.002])
    site *= R_MOON / np.linalg.norm(site)
    new = shifted_target(r, site, 50e3)
    assert np.linalg.norm(new) == pytest.approx(R_MOON, rel=1e-12)
    # on the great circle vehicle -> site (crossrange kept), 50 km of ground beyond the site
    n = np.cross(r, site) / np.linalg.norm(np.cross(r, site))
    assert abs(new @ n) < 1e-6
    ang = lambda x, y: math.atan2(np.linalg.norm(np.cross(x, y)), x @ y)  # noqa: E731
    assert R_MOON * ang(site, new) == pytest.approx(50e3, rel=1e-9)
    assert R_MOON * ang(r, new) == pytest.approx(R_MOON * ang(r, site) + 50e3, rel=1e-9)


def test_the_fast_time_braking_agrees_with_an_adaptive_integration_of_the_law():
    # GIVEN the braking law flown from periselene with two engines (12 kN) to a site 29 deg ahead
    # (far enough for them to reach the high gate)
    from scipy.integrate import solve_ivp

    from atlas_core.frames import G0_MPS2, MU_MOON_M3PS2
    from atlas_gnc import guidance as gd
    from atlas_gnc.params import Params
    from atlas_gnc.retarget import PALT, PM, PT, PVH, BrakingReplan

    cfg = Params()
    gt = cfg.gates
    gate = (gt.s1_downrange_m, gt.s1_altitude_m, gt.s1_v_horizontal_mps, gt.s1_v_vertical_mps)
    r0, v0, site = _braking_start(29.0)
    m0, F_min, F_max, ve = 8800.0, 6000.0, 12000.0, 320.0 * G0_MPS2
    E, a = np.zeros((3, 3)), np.zeros(3)

    def law(y):
        r, v, m = y[0:3].copy(), y[3:6].copy(), y[6]
        T = gd.braking_accel(r, v, site, *gate, R_MOON, MU_MOON_M3PS2, F_max * 0.97 / m, E, a)
        na = np.linalg.norm(a)
        F = min(max(m * na, F_min), F_max)
        return T, a * (F / (m * na)), F

    def rhs(t, y):
        _, aT, F = law(y)
        r = y[0:3]
        return np.concatenate([y[3:6], aT - MU_MOON_M3PS2 * r / np.linalg.norm(r) ** 3, [-F / ve]])

    def end(t, y):
        return law(y)[0] - gt.braking_tgo_end_s

    end.terminal, end.direction = True, -1
    y0 = np.concatenate([r0, v0, [m0]])
    # WHEN flown by RK45 (continuous control, 1e-9 relative tolerance) and by the prediction (0.5 s)
    sol = solve_ivp(rhs, (0.0, 1500.0), y0, rtol=1e-9, atol=1e-6, events=end, max_step=2.0)
    rf, vf, mf = sol.y[0:3, -1], sol.y[3:6, -1], sol.y[6, -1]
    up = rf / np.linalg.norm(rf)
    vh = math.sqrt(vf @ vf - (vf @ up) ** 2)
    p = BrakingReplan(cfg, MU_MOON_M3PS2, 320.0).predict(r0, v0, site, R_MOON, m0, F_min, F_max)
    # THEN the same end of braking: time, mass, speed and altitude
    assert sol.status == 1, sol.message
    assert p[PT] == pytest.approx(sol.t[-1], abs=2.0)
    assert p[PM] == pytest.approx(mf, abs=5.0)
    assert p[PVH] == pytest.approx(vh, abs=3.0)
    assert p[PALT] == pytest.approx(np.linalg.norm(rf) - R_MOON, abs=30.0)


def test_the_replan_moves_the_site_as_far_as_two_engines_need_and_checks_the_propellant():
    from atlas_core.frames import MU_MOON_M3PS2
    from atlas_gnc.params import Params
    from atlas_gnc.retarget import PVH, BrakingReplan, shifted_target

    cfg = Params()
    rp = BrakingReplan(cfg, MU_MOON_M3PS2, 320.0)
    r0, v0, site = _braking_start(22.0)
    # three engines reach the gate without a shift; two need one, and the shift then found
    # (0.99 of their thrust) reaches it with the full thrust left too
    three = rp.solve(r0, v0, site, 8800.0, 4800.0, 9000.0, 18000.0)
    assert three.ok and three.shift_m == 0.0
    two = rp.solve(r0, v0, site, 8800.0, 4800.0, 6000.0, 12000.0)
    assert two.shift_m > two.shift_full_thrust_m > 50e3
    p = rp.predict(r0, v0, two.r_T_M, R_MOON, 8800.0, 6000.0, 12000.0)
    assert p[PVH] <= cfg.gates.s1_v_horizontal_mps + cfg.fdir.replan_speed_tol_mps
    short = rp.predict(r0, v0, shifted_target(r0, site, two.shift_full_thrust_m - 2e3), R_MOON, 8800.0, 6000.0, 12000.0)
    assert short[PVH] > cfg.gates.s1_v_horizontal_mps + cfg.fdir.replan_speed_tol_mps
    # the propellant: the answer flies on with the reserve left at touchdown, not with less
    reserve = cfg.fdir.replan_reserve_kg
    assert two.ok == (two.propellant_landing_kg >= reserve)
    for extra, ok in ((10.0, True), (-10.0, False)):
        p = rp.solve(r0, v0, site, 8800.0, 4800.0 - two.propellant_landing_kg + reserve + extra, 6000.0, 12000.0)
        assert p.ok == ok and p.propellant_landing_kg == pytest.approx(reserve + extra, abs=1e-6)
        assert ok or "reserve" in p.reason


def _replan_event(ev):
    return [d for _, d in ev if d["action"] in ("replanned", "abort") and "downrange_shift_m" in d]


@pytest.mark.slow
def test_the_centre_engine_lost_at_200_s_in_braking_aborts_before_the_crash():
    # GIVEN the centre engine lost at 200 s (the braking law alone crashes at ~597 s)
    s, ev = fly_scenario(os.path.join(ROOT, "scenarios", "faults", "engine_out_braking.yaml"))
    # THEN isolated, reconfigured, and the re-plan finds the shift but too little propellant
    assert [d["action"] for _, d in ev] == ["isolated", "reconfigured", "abort"], ev
    (rp,) = _replan_event(ev)
    assert rp["unit"] == "main_engine.1" and 150e3 < rp["downrange_shift_m"] < 250e3, rp
    assert rp["predicted_propellant_landing_kg"] < Fdir().replan_reserve_kg
    assert "reserve" in rp["reason"]
    assert s["outcome"] == "abort_engine_out", s["outcome"]
    assert s["t_end_s"] < 201.0 and s.get("touchdown") is None


@pytest.mark.slow
def test_the_centre_engine_lost_at_400_s_in_braking_lands_long():
    path = os.path.join(ROOT, "scenarios", "faults", "engine_out_braking.yaml")
    s, ev = fly_scenario(path, ["faults=[{unit: main_engine.1, mode: off, at_s: 400.0}]", "t_max_s=1500"])
    assert [d["action"] for _, d in ev] == ["isolated", "reconfigured", "replanned"], ev
    (rp,) = _replan_event(ev)
    assert 60e3 < rp["downrange_shift_m"] < 120e3 and rp["predicted_propellant_landing_kg"] > 50.0, rp
    # THEN landed within the criteria at the re-planned site (the summary's miss is to it)
    td = s["touchdown"]
    assert s["outcome"] == "landed" and td["within_criteria"], td
    assert np.allclose(td["target_L_m"], rp["target_L_m"], atol=0.1)
    assert td["miss_m"] < 50.0
    # the original site is the shift away
    assert math.hypot(*td["r_BL_L_m"][:2]) == pytest.approx(rp["downrange_shift_m"], abs=1e3)
    assert s["propellant_remaining_kg"] > 0.0
