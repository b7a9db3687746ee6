"""SenModule adapter: due messages, valid flags, determinism, independence of the sensor streams."""

import math

import numpy as np
import pytest

from atlas_msgs.msg import ImuIdeal
from atlas_core.interfaces import (
    T_CRATERS,
    T_DOPPLER,
    T_HDA,
    T_IMU,
    T_IMU_IDEAL,
    T_LALT,
    T_LCNS,
    T_RALT,
    T_ST,
    T_TRUTH,
    T_VO,
)
from atlas_sen.module import TOPICS, SenModule
from atlas_sen.synthetic import braking_attitude, pose_at, truth_msg, vertical_attitude
from atlas_core.config import ConfigError
from atlas_core.frames import Site
from atlas_core.module import RunContext
from atlas_io.msgutil import header, stamp_ns
from atlas_io import cdr
from atlas_io.typestore import typestore

SITE = {"lat_deg": -85.0, "lon_deg": 30.0, "height_m": 0.0}
MS = 1_000_000
PERIODS = {
    T_IMU: 125 * MS,
    T_ST: 500 * MS,
    T_CRATERS: 1000 * MS,
    T_VO: 1000 * MS,
    T_HDA: 500 * MS,
    T_RALT: 250 * MS,
    T_LALT: 250 * MS,
    T_DOPPLER: 250 * MS,
    T_LCNS: 1000 * MS,
}


def ctx(seed=11, periods=PERIODS):
    return RunContext(name="sen", seed=seed, period_ns=125 * MS, offset_ns=0, output_period_ns=dict(periods), site=SITE)


def run(params=None, seed=11, periods=PERIODS, n=240, alt0=620.0, braking=False):
    """Step a SenModule down a hand-made vertical descent (17 m/s) at 8 Hz; returns {topic: [(t, msg)]}."""
    site = Site(SITE["lat_deg"], SITE["lon_deg"], SITE["height_m"])
    m = SenModule(params or {}, ctx(seed, periods))
    out = {t: [] for t in TOPICS}
    events = []
    for k in range(n):
        t_ns = k * 125 * MS
        t = t_ns * 1e-9
        v = [-0.5, 0.0, -17.0]
        C_LB = braking_attitude(np.array([300.0, 0.0, 0.0])) if braking else vertical_attitude(0.2)
        pose = pose_at(site, t, [20.0 - 0.5 * t, 5.0, alt0 - 17.0 * t], v, C_LB, omega_BI_B=[0.001, 0.0, 0.0])
        imu = ImuIdeal(
            header=header(t_ns),
            dt_s=0.125,
            dtheta_b_rad=np.array([1.25e-4, 0.0, 0.0]),
            dv_b_mps=np.array([0.2, 0.0, 0.0]),
        )
        inbox = {T_TRUTH: [truth_msg(pose, t_ns)], T_IMU_IDEAL: [imu] if k else []}
        due = frozenset(tp for tp, per in periods.items() if t_ns % per == 0)
        res = m.step(t_ns, inbox, due)
        assert set(res.messages) == set(due)
        for tp, msg in res.messages.items():
            assert stamp_ns(msg.header) == t_ns
            out[tp].append((t_ns, msg))
        events += res.events
    return out, events, m


def test_due_messages_and_valid_flags():
    out, events, _ = run()
    n = {tp: len(v) for tp, v in out.items()}
    assert n[T_IMU] == 240 and n[T_ST] == 60 and n[T_CRATERS] == 30 and n[T_RALT] == 120
    assert [m.valid for _, m in out[T_IMU]][:3] == [False, True, True]  # nothing accumulated at t = 0
    assert all(m.dt_s == pytest.approx(0.125) for _, m in out[T_IMU][1:])
    assert all(m.valid for _, m in out[T_ST])
    assert not any(m.valid for _, m in out[T_CRATERS])  # below the AbsNav altitude range
    assert all(m.valid for _, m in out[T_LALT]) and all(m.valid for _, m in out[T_DOPPLER])
    assert any(m.valid for _, m in out[T_VO])
    assert all(len(m.v_beam_mps) == 3 and len(m.beam_dir_b) == 9 for _, m in out[T_DOPPLER])
    lcns = [m for _, m in out[T_LCNS] if m.valid]
    assert lcns and all(len(m.range_m) == m.n and len(m.r_sat_i_m) == 3 * m.n for m in lcns)
    hda = [(t, m) for t, m in out[T_HDA] if m.valid]
    assert [m.divert_index for _, m in hda] == [1, 2]
    assert all(math.hypot(m.r_target_l_m[0], m.r_target_l_m[1]) <= 120.0 for _, m in hda)
    assert [e.kind for e in events].count("hda") == 2
    la = out[T_LALT][0][1]
    assert la.kind == la.LASER and out[T_RALT][0][1].kind == la.RADAR


def test_craters_message_at_altitude():
    out, _, _ = run(n=9, alt0=8000.0, braking=True)
    fixes = [m for _, m in out[T_CRATERS]]
    assert fixes[0].valid and fixes[0].n >= 3
    m = fixes[0]
    assert len(m.los_c) == 3 * m.n and len(m.r_crater_m_m) == 3 * m.n and len(m.sigma_rad) == m.n
    assert len(m.false_match) == m.n and m.gsd_m > 0


STORE = typestore()


def serialized(out):
    """CDR bytes of every message, as the recorder holds them (and rosbags reads them)."""

    def canon(m):
        data = cdr.encode(m)
        STORE.deserialize_cdr(data, cdr.typename_of(m))
        return data

    return {tp: [canon(m) for _, m in v] for tp, v in out.items()}


def test_same_seed_same_bytes_other_seed_differs():
    a = serialized(run(n=120, alt0=4000.0, braking=True)[0])
    b = serialized(run(n=120, alt0=4000.0, braking=True)[0])
    assert a == b
    c = serialized(run(seed=12, n=120, alt0=4000.0, braking=True)[0])
    assert c[T_IMU] != a[T_IMU] and c[T_ST] != a[T_ST] and c[T_CRATERS] != a[T_CRATERS]


def test_another_sensor_setting_leaves_measurements_unchanged():
    base = serialized(run(n=120, alt0=4000.0, braking=True)[0])
    changed = serialized(
        run(
            {
                "star_tracker": {"sigma_cross_arcsec": 9.0},
                "imu": {"gyro_arw_deg_psqrth": 0.3},
                "absnav": {"min_craters": 5},
            },
            n=120,
            alt0=4000.0,
            braking=True,
        )[0]
    )
    assert changed[T_ST] != base[T_ST] and changed[T_IMU] != base[T_IMU]
    for tp in (T_VO, T_HDA, T_RALT, T_LALT, T_DOPPLER, T_LCNS):
        assert changed[tp] == base[tp], tp
    # a sensor that does not fly changes nothing either
    fewer = {tp: per for tp, per in PERIODS.items() if tp not in (T_LCNS, T_ST)}
    out, _, m = run(periods=fewer, n=120, alt0=4000.0, braking=True)
    assert m.lcns is None and m.st is None and not out[T_LCNS]
    s = serialized(out)
    for tp in fewer:
        assert s[tp] == base[tp], tp


def test_params_schema():
    m = SenModule({}, ctx())
    assert m.cfg.hda.trigger_altitudes_m == (500.0, 150.0)
    m = SenModule({"laser_altimeter": {"sigma_fraction": 0.002}}, ctx())
    assert m.cfg.laser_altimeter.sigma_floor_m == 0.3 and m.cfg.laser_altimeter.sigma_fraction == 0.002
    with pytest.raises(ConfigError, match=r"modules\.sen\.params\.imu\.gyro_bias"):
        SenModule({"imu": {"gyro_bias": 1.0}}, ctx())
