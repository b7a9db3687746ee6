"""Star tracker: noise across / about the boresight, bias, availability."""

import math

import numpy as np
import pytest

from atlas_sen.params import StarTrackerParams
from atlas_sen.star_tracker import ARCSEC, StarTrackerModel
from atlas_sen.synthetic import pose_at, braking_attitude, vertical_attitude
from atlas_core.frames import Site, qconj, qmul, rotvec_from_quat
from atlas_core.seeding import stream

SITE = Site(-85.0, 30.0, 0.0)


def test_error_statistics_in_tracker_frame():
    # GIVEN a tracker on a descending vehicle, many samples
    p = StarTrackerParams()
    m = StarTrackerModel(p, stream(2, "sen", "star_tracker"))
    pose = pose_at(SITE, 10.0, [100.0, 0.0, 1000.0], [1.0, 0.0, -10.0], vertical_attitude(0.4))
    n = 8000
    e = np.empty((n, 3))
    for k in range(n):
        ok, q = m.measure(pose)
        assert ok
        # error rotation dq_B = q_BI q_IB_meas, expressed in the tracker frame S
        e[k] = m.C_BS.T @ rotvec_from_quat(qmul(qconj(pose.q_IB), q))
    sig = np.array([p.sigma_cross_arcsec, p.sigma_cross_arcsec, p.sigma_about_arcsec]) * ARCSEC
    # THEN the mean is the drawn bias and the sigmas are the configured ones
    assert np.all(np.abs(e.mean(0) - m.bias_S_rad) < 4 * sig / math.sqrt(n))
    np.testing.assert_allclose(e.std(0), sig, rtol=0.05)


def test_bias_spread_over_seeds():
    p = StarTrackerParams(bias_arcsec=3.0)
    b = np.array([StarTrackerModel(p, stream(s, "sen", "star_tracker")).bias_S_rad for s in range(500)]).ravel()
    assert b.std() == pytest.approx(3.0 * ARCSEC, rel=0.1)


def test_availability():
    m = StarTrackerModel(StarTrackerParams(), stream(1, "sen", "star_tracker"))
    v = np.array([1600.0, 0.0, 0.0])
    # braking (+x_B backwards, +z_B up) and vertical attitudes: the canted tracker sees the sky
    assert m.available(pose_at(SITE, 0.0, [-300e3, 0, 30e3], v, braking_attitude(v)))
    assert m.available(pose_at(SITE, 0.0, [0, 0, 100.0], [0, 0, -1.0], vertical_attitude()))
    # upside down: the boresight is on the Moon
    C = vertical_attitude() @ np.diag([-1.0, 1.0, -1.0])
    assert not m.available(pose_at(SITE, 0.0, [0, 0, 100.0], [0, 0, -1.0], C))
    # too fast a rotation
    assert not m.available(
        pose_at(SITE, 0.0, [0, 0, 100.0], [0, 0, -1.0], vertical_attitude(), omega_BI_B=[0.0, math.radians(5.0), 0.0])
    )
    # the Sun in the field of view
    pose = pose_at(SITE, 0.0, [0, 0, 100.0], [0, 0, -1.0], vertical_attitude())
    sun_I = pose.C_IB @ m.boresight_B
    ms = StarTrackerModel(StarTrackerParams(sun_direction_i=tuple(sun_I)), stream(1, "sen", "star_tracker"))
    assert not ms.available(pose)
    ok, _ = ms.measure(pose)
    assert not ok
