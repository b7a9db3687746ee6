"""Altimeters and Doppler radar: noise statistics, geometry, validity limits."""

import math

import numpy as np
import pytest

from atlas_sen.params import DopplerParams, LaserAltimeterParams, RadarAltimeterParams
from atlas_sen.ranging import AltimeterModel, DopplerModel
from atlas_sen.synthetic import pose_at, braking_attitude, vertical_attitude
from atlas_core.frames import Site
from atlas_core.seeding import stream

SITE = Site(10.0, 20.0, 0.0)


@pytest.mark.parametrize("kind", ["radar", "laser"])
def test_altimeter_statistics(kind):
    # GIVEN a vehicle standing vertically 2 km above flat (spherical) terrain
    p = RadarAltimeterParams(bias_sigma_m=3.0) if kind == "radar" else LaserAltimeterParams(bias_sigma_m=0.5)
    m = AltimeterModel(p, stream(7, "sen", kind))
    pose = pose_at(SITE, 0.0, [0.0, 0.0, 2000.0], [0.0, 0.0, -20.0], vertical_attitude(0.3))
    n = 6000
    res = [m.measure(pose) for _ in range(n)]
    assert all(r.valid for r in res)
    err = np.array([r.range_m - r.true_range_m for r in res])
    d = res[0].true_range_m
    sigma = p.sigma_floor_m + p.sigma_fraction * d
    # THEN mean = drawn bias, sd = floor + fraction x range
    assert abs(err.mean() - m.bias_m) < 4 * sigma / math.sqrt(n)
    assert err.std() == pytest.approx(sigma, rel=0.05)
    assert res[0].sigma_m == pytest.approx(sigma)


def test_altimeter_geometry():
    pose = pose_at(SITE, 0.0, [0.0, 0.0, 2000.0], [0.0, 0.0, -20.0], vertical_attitude())
    h = pose.altitude_m
    # laser along -x_B (nadir): range = height of the sensor
    la = AltimeterModel(LaserAltimeterParams(position_b_m=(0.0, 0.0, 0.0)), stream(1, "sen", "l"))
    assert la.true_range(pose)[0] == pytest.approx(h, abs=1e-6)
    # radar canted 45 deg with a 20 deg beam: first return on the beam edge 35 deg from nadir
    ra = AltimeterModel(RadarAltimeterParams(position_b_m=(0.0, 0.0, 0.0)), stream(1, "sen", "r"))
    R = pose.terrain_radius_m
    r = R + h
    a = math.radians(35.0)
    exact = r * math.cos(a) - math.sqrt(R * R - (r * math.sin(a)) ** 2)  # ray-sphere, law of cosines
    assert ra.true_range(pose)[0] == pytest.approx(exact, rel=1e-9)
    # a 90 deg beam contains the nadir: the first return is the height
    wide = AltimeterModel(RadarAltimeterParams(position_b_m=(0.0, 0.0, 0.0), beamwidth_deg=95.0), stream(1, "sen", "r"))
    assert wide.true_range(pose)[0] == pytest.approx(h, abs=1e-6)


def test_altimeter_validity():
    la = AltimeterModel(LaserAltimeterParams(), stream(1, "sen", "l"))
    v = np.array([1600.0, 0.0, 0.0])
    assert not la.measure(pose_at(SITE, 0.0, [-10e3, 0, 20e3], v, braking_attitude(v))).valid  # looks at the horizon
    assert not la.measure(pose_at(SITE, 0.0, [0, 0, 20e3], [0, 0, -1.0], vertical_attitude())).valid  # too far
    assert la.measure(pose_at(SITE, 0.0, [0, 0, 2e3], [0, 0, -1.0], vertical_attitude())).valid


def test_doppler_statistics_and_geometry():
    # GIVEN a vehicle 1 km up moving and rotating
    p = DopplerParams(scale_factor_ppm=0.0)
    m = DopplerModel(p, stream(8, "sen", "doppler"))
    v_L = np.array([12.0, -3.0, -25.0])
    omega = np.array([0.01, -0.02, 0.03])
    pose = pose_at(SITE, 5.0, [50.0, 20.0, 1000.0], v_L, vertical_attitude(0.7), omega_BI_B=omega)
    # independent truth: antenna velocity relative to the surface along each beam
    v_B = pose.C_LB.T @ v_L + np.cross(omega, np.asarray(p.position_b_m))
    truth = np.array([np.asarray(b) / np.linalg.norm(b) for b in p.beams_b]) @ v_B
    n = 5000
    res = [m.measure(pose) for _ in range(n)]
    assert all(r.valid and r.beam_valid.all() for r in res)
    np.testing.assert_allclose(res[0].true_v_beam_mps, truth, atol=1e-9)
    err = np.array([r.v_beam_mps for r in res]) - truth
    assert np.all(np.abs(err.mean(0)) < 4 * p.sigma_mps / math.sqrt(n))
    np.testing.assert_allclose(err.std(0), p.sigma_mps, rtol=0.06)


def test_doppler_scale_factor_and_limits():
    p = DopplerParams(sigma_mps=0.0, scale_factor_ppm=1000.0)
    m = DopplerModel(p, stream(9, "sen", "doppler"))
    pose = pose_at(SITE, 0.0, [0.0, 0.0, 1000.0], [10.0, 0.0, -20.0], vertical_attitude())
    r = m.measure(pose)
    np.testing.assert_allclose(r.v_beam_mps, r.true_v_beam_mps * (1 + m.scale_error), rtol=1e-12)
    # above the maximum range, no beam is valid
    r = m.measure(pose_at(SITE, 0.0, [0.0, 0.0, 6000.0], [10.0, 0.0, -20.0], vertical_attitude()))
    assert not r.valid and not r.beam_valid.any()
    # beams looking at the horizon during braking
    v = np.array([1600.0, 0.0, 0.0])
    assert not m.measure(pose_at(SITE, 0.0, [0, 0, 3000.0], v, braking_attitude(v))).valid
