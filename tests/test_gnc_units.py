"""Control, modes, mass properties and the adapter of atlas_gnc (independent truths)."""

import math

import numpy as np
import pytest

from atlas_core.frames import qconj, qmul, quat_from_rotvec, rotvec_from_quat, qnormalize
from atlas_core.vehicle import Vehicle
from atlas_gnc.control import attitude_torque, channel_gains, pid_update, reference_attitude, tilt_limit
from atlas_gnc.massprops import MassEstimator
from atlas_gnc.modes import APPROACH, BRAKING, ModeManager, engine_sets
from atlas_gnc.params import Channel, Control, Divert, Gates, Params


def test_pid_integrator_is_clamped_and_frozen_when_saturated():
    from atlas_gnc.params import PhaseGains

    ch = Channel(kp=1.0, kd=0.0, ki=1.0, i_limit=0.5)
    gains = channel_gains(PhaseGains(vertical=ch, lateral=ch))
    integ = np.zeros(3)
    for _ in range(100):
        pid_update(gains, integ, 0, 1.0, 0.0, 0.1, False)
    assert integ[0] == pytest.approx(0.5)
    i0 = integ[0]
    pid_update(gains, integ, 0, -1.0, 0.0, 0.1, True)
    assert integ[0] == i0


def test_attitude_loop_converges_on_rigid_body_with_rate_limit():
    # GIVEN a rigid body 170 deg from its reference WHEN the loop runs at 8 Hz (4 Hz torque)
    c = Control()
    att, roll = c.approach.attitude, c.approach.roll
    kp, kd = np.array([roll.kp, att.kp, att.kp]), np.array([roll.kd, att.kd, att.kd])
    wk, th = np.zeros(20), np.zeros(3)
    J = np.diag([10000.0, 8000.0, 8000.0])
    q, w = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
    q_ref = quat_from_rotvec(np.array([math.radians(170.0), 0.3, 0.0]))
    tau, wmax = np.zeros(3), 0.0
    for k in range(480):
        if k % 2 == 0:
            tau = np.zeros(3)
            attitude_torque(q, q_ref, w, np.zeros(3), J, np.zeros(3), kp, kd, math.radians(c.rate_max_dps), tau, th, wk)
            tau = np.clip(tau, -1700.0, 1700.0)
        for _ in range(10):
            h = 0.0125
            w = w + np.linalg.solve(J, tau - np.cross(w, J @ w)) * h
            q = qnormalize(qmul(q, quat_from_rotvec(w * h)))
        wmax = max(wmax, np.linalg.norm(w))
    # THEN it settles within 0.05 deg and the rate never exceeds the limit by much
    assert np.degrees(np.linalg.norm(rotvec_from_quat(qmul(qconj(q), q_ref)))) < 0.05
    assert np.degrees(wmax) < 1.2 * c.rate_max_dps * math.sqrt(2.0)


def test_reference_attitude_axes():
    x = np.array([0.3, -0.2, 0.9])
    side = np.array([0.0, -1.0, 0.0])
    q = np.zeros(4)
    reference_attitude(x, side, q, np.zeros(9))
    from atlas_core.frames import dcm

    C = dcm(q)
    assert np.allclose(C[:, 0], x / np.linalg.norm(x))
    assert abs(C[:, 1] @ x) < 1e-12 and C[:, 1] @ side > 0.0


def test_tilt_limit_keeps_vertical_component():
    f = np.zeros(3)
    assert tilt_limit(np.array([3.0, 4.0, 1.0]), math.radians(30.0), f)
    assert f[2] == 1.0 and math.isclose(math.hypot(f[0], f[1]), math.tan(math.radians(30.0)))


def test_engine_sets_default_and_inline_layouts():
    # three in a row: the outer symmetric pair after S2
    b, a = engine_sets(((0, 0.6, 0), (0, 0, 0), (0, -0.6, 0)), 3, 2)
    assert b == (True, True, True) and a == (True, False, True)
    # default triangle: every pair is off-axis by 0.25 m (recorded in the report)
    b, a = engine_sets(Vehicle().engine_positions_B_m, 3, 2)
    assert sum(a) == 2


def test_divert_limits():
    mm = ModeManager(Gates(), Divert(), Vehicle(), APPROACH)
    z = np.zeros(3)
    ok, _ = mm.divert_admissible(1, np.array([100.0, 0, 0]), z, z, 40.0)
    assert ok
    ok, why = mm.divert_admissible(1, np.array([130.0, 0, 0]), z, z, 40.0)
    assert not ok and "shift" in why
    mm.divert_done(1)
    ok, why = mm.divert_admissible(1, np.array([10.0, 0, 0]), z, z, 40.0)
    assert not ok
    ok, why = mm.divert_admissible(2, np.array([100.0, 0, 0]), np.array([50.0, 0, 0]), z, 4.0)
    assert not ok and "time to go" in why
    mm.mode = BRAKING
    assert not mm.divert_admissible(2, z, z, z, 40.0)[0]


def test_mass_estimator_follows_flow_and_gauging():
    v = Vehicle()
    me = MassEstimator(v)
    m0 = me.mass
    me.propagate(18000.0, 0.0, 10.0)
    assert me.mass == pytest.approx(m0 - 18000.0 * 10.0 / (320.0 * 9.80665))
    tanks = [1000.0, 1000.0, 1000.0, 1000.0, 290.0]
    for _ in range(20):
        me.gauge(tanks, sum(tanks), 5.0)
    assert me.mass == pytest.approx(v.dry_mass_kg + sum(tanks), abs=2.0)
    m, com, J = me.properties()
    assert abs(com[1]) < 1e-9 and abs(com[2]) < 1e-9 and 1.0 < com[0] < 1.6
    assert np.all(np.linalg.eigvalsh(J) > 0.0)


def test_params_empty_mapping_and_unknown_key():
    from atlas_core.config import ConfigError, build

    p = build(Params, {}, "modules.gnc.params")
    assert p.gates.engines_approach == 2
    with pytest.raises(ConfigError, match="modules.gnc.params.gates.nope"):
        build(Params, {"gates": {"nope": 1}}, "modules.gnc.params")


def test_module_publishes_exactly_the_due_topics():
    from atlas_core.module import RunContext
    from atlas_gnc.module import GncModule

    ctx = RunContext(
        name="gnc",
        seed=3,
        period_ns=125_000_000,
        offset_ns=0,
        output_period_ns={
            "/atlas/gnc/me_cmd": 250_000_000,
            "/atlas/gnc/rcs_cmd": 250_000_000,
            "/atlas/gnc/telemetry": 125_000_000,
        },
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
        mission={"site_downrange_deg": 22.0},
    )
    m = GncModule({}, ctx)
    due = frozenset({"/atlas/gnc/me_cmd", "/atlas/gnc/rcs_cmd", "/atlas/gnc/telemetry"})
    r = m.step(0, {}, due)
    assert set(r.messages) == due
    assert any(e.kind == "mode" for e in r.events)
    r = m.step(125_000_000, {}, frozenset({"/atlas/gnc/telemetry"}))
    assert set(r.messages) == {"/atlas/gnc/telemetry"}
    tel = r.messages["/atlas/gnc/telemetry"]
    assert tel.mode_name == "braking" and len(tel.cov_diag) == 31
    me = m.step(250_000_000, {}, due).messages["/atlas/gnc/me_cmd"]
    assert list(me.on) == [True, True, True] and all(0.5 <= x <= 1.0 for x in me.throttle)
