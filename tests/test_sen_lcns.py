"""LCNS receiver: orbits, visibility, pseudorange / range-rate statistics, receiver clock."""

import math

import numpy as np
import pytest

from atlas_sen.lcns import C_MPS, LcnsModel, kepler_states
from atlas_sen.params import LcnsParams
from atlas_sen.synthetic import pose_at, vertical_attitude
from atlas_core.frames import MU_MOON_M3PS2, Site
from atlas_core.seeding import stream

SITE = Site(-85.0, 30.0, 0.0)


def test_kepler_orbits_conserve_energy_and_momentum():
    m = LcnsModel(LcnsParams(), stream(1, "sen", "lcns"))
    el = m.elements
    for t in (0.0, 1234.5, 40000.0):
        r, v = kepler_states(el, t)
        rn, vn = np.linalg.norm(r, axis=1), np.linalg.norm(v, axis=1)
        np.testing.assert_allclose(0.5 * vn**2 - MU_MOON_M3PS2 / rn, -MU_MOON_M3PS2 / (2 * el[:, 0]), rtol=1e-10)
        h = np.linalg.norm(np.cross(r, v), axis=1)
        np.testing.assert_allclose(h, np.sqrt(MU_MOON_M3PS2 * el[:, 0] * (1 - el[:, 1] ** 2)), rtol=1e-10)
    # velocity is the derivative of position
    r1, _ = kepler_states(el, 100.0)
    r2, _ = kepler_states(el, 100.001)
    _, v = kepler_states(el, 100.0005)
    np.testing.assert_allclose((r2 - r1) / 0.001, v, rtol=1e-6)


def test_range_statistics_and_visibility():
    # GIVEN a receiver near the south-pole site (the apolunes are over the south pole)
    p = LcnsParams()
    m = LcnsModel(p, stream(4, "sen", "lcns"))
    pose = pose_at(SITE, 2000.0, [0.0, 0.0, 1000.0], [5.0, 0.0, -20.0], vertical_attitude())
    n = 3000
    res = [m.measure(pose) for _ in range(n)]  # same epoch: the clock does not move
    assert res[0].valid and res[0].range_m.size >= 1
    clock_m, drift = C_MPS * m.clock_bias_s, C_MPS * m.clock_drift
    e_r = np.concatenate([r.range_m - r.true_range_m - clock_m for r in res])
    e_rr = np.concatenate([r.range_rate_mps - r.true_range_rate_mps - drift for r in res])
    assert abs(e_r.mean()) < 4 * p.sigma_range_m / math.sqrt(e_r.size)
    assert e_r.std() == pytest.approx(p.sigma_range_m, rel=0.05)
    assert e_rr.std() == pytest.approx(p.sigma_range_rate_mps, rel=0.05)
    # THEN every reported satellite is above the elevation mask (independent check)
    r0 = res[0]
    up = pose.r_BI_I / np.linalg.norm(pose.r_BI_I)
    los = r0.r_sat_I_m - pose.r_BI_I
    elev = np.degrees(np.arcsin((los @ up) / np.linalg.norm(los, axis=1)))
    assert np.all(elev >= p.elevation_mask_deg - 0.1)  # broadcast ephemeris error shifts it slightly
    # AND the true geometric range agrees with an independent light-time solution
    r_all, _ = kepler_states(m.elements, pose.t_s)
    for rho in r0.true_range_m:
        d = np.linalg.norm(r_all - pose.r_BI_I, axis=1)
        assert np.min(np.abs(d - rho)) < 0.5 * 3000.0  # satellites move < 3 km/s x light time


def test_clock_statistics_over_seeds():
    p = LcnsParams(clock_drift_psd_ps=1e-16)
    pose0 = pose_at(SITE, 0.0, [0.0, 0.0, 1000.0], [0.0, 0.0, 0.0], vertical_attitude())
    pose1 = pose_at(SITE, 100.0, [0.0, 0.0, 1000.0], [0.0, 0.0, 0.0], vertical_attitude())
    b0, dd = [], []
    for s in range(400):
        m = LcnsModel(p, stream(s, "sen", "lcns"))
        m.measure(pose0)
        b0.append(m.clock_bias_s)
        d0 = m.clock_drift
        m.measure(pose1)
        dd.append(m.clock_drift - d0)
    assert np.std(b0) == pytest.approx(p.clock_bias_sigma_s, rel=0.12)
    assert np.std(dd) == pytest.approx(math.sqrt(p.clock_drift_psd_ps * 100.0), rel=0.12)


def test_occulted_satellites_not_reported():
    # a receiver at the surface sees no satellite below its horizon
    p = LcnsParams(elevation_mask_deg=-90.0)  # only the Moon blocks
    m = LcnsModel(p, stream(1, "sen", "lcns"))
    for t in np.linspace(0.0, 20000.0, 21):
        pose = pose_at(SITE, float(t), [0.0, 0.0, 2.0], [0.0, 0.0, 0.0], vertical_attitude())
        r = m.measure(pose)
        up = pose.r_BI_I / np.linalg.norm(pose.r_BI_I)
        if r.range_m.size:
            los = r.r_sat_I_m - pose.r_BI_I
            assert np.all((los @ up) / np.linalg.norm(los, axis=1) > -0.01)
