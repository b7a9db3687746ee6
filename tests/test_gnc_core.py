"""The flight-software core's contract: reset, the Telemetry record, the TVC core, the phases."""

import math

import numpy as np
import pytest

from atlas_core.frames import dcm
from atlas_core.interfaces import T_ME, T_RCS, T_TEL
from atlas_core.module import RunContext

DUE = frozenset({T_ME, T_RCS, T_TEL})


def _module():
    from atlas_gnc.module import GncModule

    ctx = RunContext(
        name="gnc",
        seed=5,
        period_ns=125_000_000,
        offset_ns=0,
        output_period_ns={T_ME: 250_000_000, T_RCS: 250_000_000, T_TEL: 125_000_000},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
        mission={"site_downrange_deg": 22.0},
    )
    return GncModule({}, ctx)


def _fly(fsw, n):
    """n steps without sensor data (the IMU held); (telemetry copies, RCS on-times) per step."""
    from atlas_gnc.samples import SensorFrame

    out = []
    for k in range(n):
        o = fsw.step(k * 125_000_000, SensorFrame(), k % 2 == 0)
        t = o.telemetry
        out.append(
            (
                t.mode,
                t.r_BI_I_est_m.copy(),
                t.q_LB_ref.copy(),
                t.cov_diag.copy(),
                t.torque_ff_B_Nm.copy(),
                None if o.rcs_on_time_s is None else o.rcs_on_time_s.copy(),
            )
        )
    return out


def test_reset_reproduces_the_run_from_the_start():
    # GIVEN a flight software that flew 40 steps WHEN it is reset and flies them again
    m = _module()
    first = _fly(m.fsw, 40)
    m.fsw.reset()
    again = _fly(m.fsw, 40)
    # THEN every step is the same, bit for bit
    for a, b in zip(first, again):
        assert a[0] == b[0]
        for x, y in zip(a[1:], b[1:]):
            assert (x is None and y is None) or np.array_equal(x, y)


def test_telemetry_message_is_built_from_the_record():
    m = _module()
    res = m.step(0, {}, DUE)
    tel = res.messages[T_TEL]
    rec = m.fsw.tel
    assert tel.mode == rec.mode and tel.mode_name == rec.mode_name == "braking"
    assert np.array_equal(tel.r_bi_i_est_m, rec.r_BI_I_est_m)
    assert np.array_equal(tel.q_lb_est, rec.q_LB_est)
    assert np.array_equal(np.asarray(tel.cov_diag), np.diag(m.fsw.nav.P))
    assert list(tel.sensor_names) == list(rec.sensor_names) and len(tel.accepted) == len(rec.sensor_names)


def test_telemetry_message_is_a_value_that_later_steps_leave_alone():
    # GIVEN the telemetry message of a step, with the full covariance, and a copy of it
    from atlas_gnc.module import GncModule

    m0 = _module()
    m = GncModule({"telemetry_full_cov": True}, m0.ctx)
    tel = m.step(0, {}, DUE).messages[T_TEL]
    fields = [f for f in tel.__slots__ if isinstance(getattr(tel, f), np.ndarray)]
    kept = {f: getattr(tel, f).copy() for f in fields}
    # WHEN the flight software flies on (the filter, guidance and control buffers change)
    for k in range(1, 9):
        later = m.step(k * 125_000_000, {}, DUE).messages[T_TEL]
    assert not np.array_equal(later.r_bi_i_est_m, kept["r_bi_i_est_m"])
    # THEN every array of the first message is as it was published
    assert "cov" in fields and "cov_diag" in fields and len(fields) >= 17
    for f in fields:
        assert np.array_equal(getattr(tel, f), kept[f]), f


def test_tvc_core_feed_forward_and_zero_error_on_reference():
    from atlas_gnc.params import Channel
    from atlas_gnc.tvc import ThrustVectorControl

    # GIVEN one engine on at +y_B of a body already on its reference attitude, at rest
    eng = np.array([[0.0, 0.6, 0.0], [0.0, 0.0, 0.0], [0.0, -0.6, 0.0]])
    tvc = ThrustVectorControl(math.radians(6.0), eng)
    side = np.array([0.0, 1.0, 0.0])
    tvc.reset(side)
    tvc.set_gains(Channel(0.36, 1.1), Channel(0.16, 0.8))
    x_ref = np.array([0.2, -0.1, 1.0]) / math.sqrt(1.05)
    tvc.set_state(np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3), np.diag([9e3, 7e3, 7e3]))
    tvc.set_setpoint(x_ref, 5000.0, (True, False, False))
    tvc.update(0.125)
    q_ref = tvc.q_ref_L.copy()
    C = dcm(q_ref)
    assert np.allclose(C[:, 0], x_ref, atol=1e-12) and abs(C[:, 1] @ x_ref) < 1e-12 and C[:, 1] @ side > 0.0
    tvc.set_state(q_ref, np.zeros(3), np.zeros(3), np.diag([9e3, 7e3, 7e3]))
    tvc.update(0.125)
    # THEN the feed-forward cancels the engine's moment, which is then the whole demand
    moment = np.cross(eng[0], [5000.0, 0.0, 0.0])
    assert np.allclose(tvc.torque_ff_B, -moment)
    assert np.allclose(tvc.thrust_ff_B, [5000.0, 0.0, 0.0])
    assert np.abs(tvc.attitude_error_B).max() < 1e-12 and np.abs(tvc.omega_ref_B).max() < 1e-9
    assert np.allclose(tvc.torque_B, -moment, atol=1e-6)


def test_every_mode_has_one_phase_object_behind_the_interface():
    from atlas_core.frames import MU_MOON_M3PS2
    from atlas_gnc.modes import BRAKING, TOUCHDOWN
    from atlas_gnc.params import Params
    from atlas_gnc.phases import PhaseGuidance, build_phases

    ph = build_phases(Params(), MU_MOON_M3PS2)
    assert set(ph) == set(range(BRAKING, TOUCHDOWN + 1))
    for mode, p in ph.items():
        assert isinstance(p, PhaseGuidance) and p.mode == mode


@pytest.mark.parametrize("sigma", [3.0, 5.0])
def test_update_gate_rejects_outliers_at_the_chi_square_threshold(sigma):
    # GIVEN a scalar position measurement with unit innovation variance
    import dataclasses
    from atlas_gnc.navigation import IR, N, NavFilter, gate_threshold
    from atlas_gnc.params import Nav

    nav = dataclasses.replace(Nav(), gate_sigma=sigma)
    P0 = np.full(N, 1e-6)
    P0[IR] = 0.5
    f = NavFilter(nav, [1.8e6, 0.0, 0.0], [0.0, 1600.0, 0.0], [1.0, 0.0, 0.0, 0.0], P0, 0, 0.125)
    thr = gate_threshold(sigma, 1)
    for y, accepted in ((0.99 * math.sqrt(thr), True), (1.01 * math.sqrt(thr), False)):
        g = NavFilter(nav, f.r, f.v, f.q, P0, 0, 0.125)
        g.H[0, :] = 0.0
        g.H[0, IR] = 1.0
        g.y[0] = y
        g.R[0, 0] = 0.5
        r0 = g.r[0]
        # WHEN it is processed THEN it is applied exactly when inside the gate, with K = 1/2
        assert g.update(1) is accepted
        assert g.r[0] - r0 == pytest.approx(0.5 * y if accepted else 0.0)
        assert g.P[IR, IR] == pytest.approx(0.25 if accepted else 0.5)
