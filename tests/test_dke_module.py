"""DKE adapter: messages, step semantics, IMU increments at their own rate, terminal events."""

import json
import math

import numpy as np
import pytest

from atlas_core.vehicle import Vehicle

from atlas_msgs.msg import ActuatorProfile
from atlas_io.messages import Event, ImuIdeal, TruthState
from atlas_core import frames
from atlas_core.config import ConfigError
from atlas_core.module import RunContext
from atlas_io.msgutil import stamp_ns
from atlas_core.mission import initial_state
from atlas_dke.model import DkeModel
from atlas_dke.module import DkeModule

P = 125_000_000
TRUTH, IMU, PROF = "/atlas/dke/truth", "/atlas/dke/imu_ideal", "/atlas/act/profile"
SITE = {"lat_deg": 8.5, "lon_deg": -15.0, "height_m": -1200.0}


def _ctx(imu_period=P, period=P):
    return RunContext(
        name="dke", seed=3, period_ns=period, offset_ns=0, output_period_ns={TRUTH: period, IMU: imu_period}, site=SITE
    )


def _profile(t0, T=18000.0, mdot=5.7, dur=250_000_000):
    return ActuatorProfile(
        t_ns=[t0, t0 + dur],
        force_start_b_n=[T, 0.0, 0.0],
        force_end_b_n=[T, 0.0, 0.0],
        torque_start_b_nm=[0.0, 0.0, 0.0],
        torque_end_b_nm=[0.0, 0.0, 0.0],
        r_ref_b_m=[0.0, 0.0, 0.0],
        n_tanks=5,
        mdot_start_kgps=[mdot / 4] * 4 + [0.0],
        mdot_end_kgps=[mdot / 4] * 4 + [0.0],
    )


# the default vehicle's mass at the start: dry + 4 main tanks + RCS
M0_KG = Vehicle().dry_mass_kg + sum(Vehicle().main_propellant_kg) + Vehicle().rcs_propellant_kg


def test_first_step_publishes_the_initial_state():
    mod = DkeModule({}, _ctx())
    res = mod.step(0, {}, frozenset({TRUTH, IMU}))
    tr = res.messages[TRUTH]
    assert isinstance(tr, TruthState) and stamp_ns(tr.header) == 0
    r, v, q, w = initial_state({}, SITE)
    assert np.allclose(tr.r_bi_i_m, r) and np.allclose(tr.v_bi_i_mps, v) and np.allclose(tr.q_ib, q)
    assert tr.altitude_m == pytest.approx(30000.0 + 1200.0, abs=1e-6)  # site 1.2 km below the mean sphere
    assert tr.mass_kg == pytest.approx(M0_KG)
    assert len(tr.propellant_kg) == 5 and len(tr.slosh_x_b_m) == 12 and len(tr.inertia_c_b_kgm2) == 9
    imu = res.messages[IMU]
    assert isinstance(imu, ImuIdeal) and imu.dt_s == 0.0
    assert not res.terminate and not res.events


def test_step_uses_profiles_received_so_far_and_imu_covers_its_interval():
    # GIVEN imu_ideal at 4 Hz (twice the DKE period)
    mod = DkeModule({"gravity": {"model": "j2"}}, _ctx(imu_period=2 * P))
    mod.step(0, {}, frozenset({TRUTH, IMU}))
    m0 = M0_KG
    # ACT's profile stamped 0 arrives at DKE's step at 0.125 s
    r1 = mod.step(P, {PROF: [_profile(0)]}, frozenset({TRUTH}))
    assert IMU not in r1.messages
    tr1 = r1.messages[TRUTH]
    assert stamp_ns(tr1.header) == P
    assert tr1.mass_kg == pytest.approx(m0 - 5.7 * 0.125, rel=1e-12)
    r2 = mod.step(2 * P, {PROF: [_profile(2 * P)]}, frozenset({TRUTH, IMU}))
    imu = r2.messages[IMU]
    assert imu.dt_s == pytest.approx(0.25)
    # dv over 0.25 s of 18 kN thrust ~ 18000 * 0.25 / 9899 m/s along +x_B
    assert imu.dv_b_mps[0] == pytest.approx(18000.0 / 5.7 * 9.0 * 0 + 18000.0 * 0.25 / (m0 - 5.7 * 0.125), rel=1e-3)
    assert r2.messages[TRUTH].mass_kg == pytest.approx(m0 - 5.7 * 0.25, rel=1e-12)
    # no profile covering (0.25, 0.375]? the one stamped 0.25 covers it; then a gap: no force
    mod.step(3 * P, {}, frozenset({TRUTH}))
    mod.step(4 * P, {}, frozenset({TRUTH, IMU}))
    r5 = mod.step(5 * P, {}, frozenset({TRUTH}))
    r6 = mod.step(6 * P, {}, frozenset({TRUTH, IMU}))
    assert r5.messages[TRUTH].mass_kg == r6.messages[TRUTH].mass_kg
    assert abs(r6.messages[IMU].dv_b_mps[0]) < 1e-4


def test_truth_site_frame_consistent_with_frames_site():
    mod = DkeModule({}, _ctx())
    tr = mod.step(0, {}, frozenset({TRUTH})).messages[TRUTH]
    site = frames.Site(SITE["lat_deg"], SITE["lon_deg"], SITE["height_m"])
    rL, vL = site.inertial_to_site(0.0, np.array(tr.r_bi_i_m), np.array(tr.v_bi_i_mps))
    assert np.allclose(tr.r_bl_l_m, rL, atol=1e-6) and np.allclose(tr.v_bl_l_mps, vL, atol=1e-9)
    C_LB = site.C_IL(0.0).T @ frames.dcm(np.array(tr.q_ib))
    assert np.allclose(frames.dcm(np.array(tr.q_lb)), C_LB, atol=1e-12)


def test_touchdown_ends_the_run_with_an_event():
    mod = DkeModule({"gravity": {"model": "point_mass"}}, _ctx())
    site = frames.Site(SITE["lat_deg"], SITE["lon_deg"], SITE["height_m"])
    # upright over the site, feet 0.3 m above the ground, at rest relative to the surface
    r, v = site.site_to_inertial(0.0, np.array([0.0, 0.0, 0.3 + 1.5]), np.array([0.0, 0.0, -1.0]))
    q = frames.dcm_to_quat(site.C_IL(0.0) @ np.column_stack([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]]))
    mod.model = DkeModel(mod.cfg, mod.ctx.vehicle, SITE, {}, initial=(r, v, q, [0.0, 0.0, 0.0]))
    mod.step(0, {}, frozenset({TRUTH, IMU}))
    res = None
    for i in range(1, 40):
        res = mod.step(i * P, {}, frozenset({TRUTH, IMU}))
        if res.terminate:
            break
    assert res.terminate and res.outcome in ("landed", "crashed", "tipped")
    (ev,) = res.events
    assert isinstance(ev, Event) and ev.source == "dke" and ev.kind == "touchdown"
    d = json.loads(ev.detail_json)
    for k in ("t_s", "v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps", "r_BL_L_m", "outcome"):
        assert k in d
    assert d["outcome"] == res.outcome == "landed"
    assert stamp_ns(ev.header) == pytest.approx(d["t_s"] * 1e9, abs=1)
    assert stamp_ns(ev.header) < i * P
    tr = res.messages[TRUTH]
    assert stamp_ns(tr.header) == i * P
    assert abs(np.array(tr.r_bl_l_m)[2] - 1.5) < 0.01  # the event state: feet on the ground


def test_touchdown_far_from_the_site_is_judged_against_the_local_vertical():
    """180 km east of the site (a land-long re-plan), upright on the local vertical and
    descending along it at 1 m/s: L's vertical is 5.9 deg off there, the local one is the truth."""
    mod = DkeModule({"gravity": {"model": "point_mass"}}, _ctx())
    site = frames.Site(SITE["lat_deg"], SITE["lon_deg"], SITE["height_m"])
    r_c = site.radius_m + site.height_m
    a = 180e3 / r_c
    up = np.array([math.sin(a), 0.0, math.cos(a)])
    r_L = np.array([r_c * math.sin(a), 0.0, r_c * math.cos(a) - r_c]) + 1.8 * up
    r, v = site.site_to_inertial(0.0, r_L, -1.0 * up)
    C_LB = np.column_stack([up, [0.0, 1.0, 0.0], np.cross(up, [0.0, 1.0, 0.0])])
    q = frames.dcm_to_quat(site.C_IL(0.0) @ C_LB)
    mod.model = DkeModel(mod.cfg, mod.ctx.vehicle, SITE, {}, initial=(r, v, q, [0.0, 0.0, 0.0]))
    mod.step(0, {}, frozenset({TRUTH, IMU}))
    for i in range(1, 40):
        res = mod.step(i * P, {}, frozenset({TRUTH, IMU}))
        if res.terminate:
            break
    d = json.loads(res.events[0].detail_json)
    assert res.outcome == "landed", d
    assert d["tilt_deg"] < 0.05 and d["v_horizontal_mps"] < 0.02
    g = frames.MU_MOON_M3PS2 / r_c**2  # free fall over the 0.3 m to the feet
    assert d["v_vertical_mps"] == pytest.approx(-math.sqrt(1.0 + 2.0 * g * 0.3), abs=0.01)
    # L's own vertical would have called it crashed: tilted by the arc angle
    assert math.degrees(math.acos(C_LB[2, 0])) == pytest.approx(5.94, abs=0.01)


def test_bad_params_name_the_key():
    with pytest.raises(ConfigError, match="modules.dke.params.gravity: model"):
        DkeModule({"gravity": {"model": "egm"}}, _ctx())
    with pytest.raises(ConfigError, match="modules.dke.params.bogus"):
        DkeModule({"bogus": 1}, _ctx())


def test_initial_state_geometry():
    mission = {"site_downrange_deg": 12.0, "approach_azimuth_deg": 60.0}
    r, v, q, w = initial_state(mission, SITE)
    assert np.linalg.norm(r) - frames.R_MOON_MEAN_M == pytest.approx(30000.0, abs=1e-6)
    assert np.linalg.norm(v) == pytest.approx(1681.6, abs=0.1)  # REFERENCE.md v_p
    assert abs(r @ v) < 1e-6 * np.linalg.norm(r) * np.linalg.norm(v)  # periselene
    site = frames.Site(SITE["lat_deg"], SITE["lon_deg"], 0.0)
    s_I = frames.C_IM(900.0) @ site.r_LM_M_m
    h = np.cross(r, v)
    assert abs(h @ s_I) / (np.linalg.norm(h) * np.linalg.norm(s_I)) < 1e-12  # plane over the site
    ang = math.degrees(math.acos(r @ s_I / (np.linalg.norm(r) * np.linalg.norm(s_I))))
    assert ang == pytest.approx(12.0, abs=1e-9)
    assert np.cross(r, s_I) @ h > 0  # flying toward it
    x_B = frames.dcm(q)[:, 0]
    v_rel = v - np.cross([0, 0, frames.OMEGA_MOON_RADPS], r)
    assert x_B @ v_rel / np.linalg.norm(v_rel) == pytest.approx(-1.0, abs=1e-12)  # retrograde
    # ground-track heading at the site: 60 deg from north
    v_site = np.cross(h, s_I)
    C_LI = site.C_IL(900.0).T
    d = C_LI @ v_site
    assert math.degrees(math.atan2(d[0], d[1])) == pytest.approx(60.0, abs=1e-9)


def test_module_runs_a_pwm_profile_at_16_hz():
    # GIVEN DKE at 16 Hz, imu_ideal at 8 Hz, ACT-like PWM profiles every 0.25 s
    from atlas_dke.bench import representative_profile

    P16 = 62_500_000
    mod = DkeModule({}, _ctx(imu_period=2 * P16, period=P16))
    rng = np.random.default_rng(2)
    dv_sum = np.zeros(3)
    m_prev = None
    for i in range(0, 161):
        t = i * P16
        inbox = {}
        if i > 0 and (t - P16) % 250_000_000 == 0:
            a = representative_profile((t - P16) // 250_000_000, rng)
            inbox[PROF] = [
                ActuatorProfile(
                    t_ns=a[0],
                    force_start_b_n=a[1],
                    force_end_b_n=a[2],
                    torque_start_b_nm=a[3],
                    torque_end_b_nm=a[4],
                    r_ref_b_m=a[5],
                    n_tanks=a[6],
                    mdot_start_kgps=a[7],
                    mdot_end_kgps=a[8],
                )
            ]
        due = {TRUTH} | ({IMU} if i % 2 == 0 else set())
        res = mod.step(t, inbox, frozenset(due))
        assert not res.terminate
        tr = res.messages[TRUTH]
        assert all(math.isfinite(v) for v in tr.r_bi_i_m) and abs(np.linalg.norm(tr.q_ib) - 1) < 1e-12
        if m_prev is not None:
            assert tr.mass_kg <= m_prev
        m_prev = tr.mass_kg
        if IMU in due:
            imu = res.messages[IMU]
            assert imu.dt_s == pytest.approx(0.0 if i == 0 else 0.125)
            dv_sum += np.array(imu.dv_b_mps)
    # THEN 10 s of braking at ~17 kN (1.7 m/s^2 on a 9.9 t vehicle) show up in the ideal increments
    scale = 9900.0 / M0_KG
    assert 15.0 * scale < dv_sum[0] < 20.0 * scale


def test_retrograde_z_up_is_the_retrograde_attitude_rolled_about_the_thrust_axis():
    r, v, q, _ = initial_state({}, SITE)
    r2, v2, q2, _ = initial_state({"attitude": "retrograde_z_up"}, SITE)
    assert np.allclose(r, r2) and np.allclose(v, v2)
    C, C2 = frames.dcm(q), frames.dcm(q2)
    up = r / np.linalg.norm(r)
    assert np.allclose(C2[:, 0], C[:, 0])  # same thrust axis (retrograde)
    assert C[:, 2] @ up < -0.99 and C2[:, 2] @ up > 0.99  # +z_B nadir vs +z_B zenith
    ctx = RunContext(
        name="dke",
        seed=3,
        period_ns=P,
        offset_ns=0,
        output_period_ns={TRUTH: P},
        site=SITE,
        mission={"attitude": "sideways"},
    )
    with pytest.raises((ConfigError, ValueError), match="attitude"):
        DkeModule({}, ctx)
