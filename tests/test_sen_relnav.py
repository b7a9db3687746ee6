"""RelNav: visual odometry direction against the true motion, key-frame policy, tracking losses."""

import math
from dataclasses import replace

import numpy as np
import pytest

from atlas_sen.params import RelNavParams
from atlas_sen.relnav import RelNavModel
from atlas_sen.synthetic import pose_at, vertical_attitude
from atlas_core.frames import C_IM, Site, qconj, rotate
from atlas_core.seeding import stream

SITE = Site(-85.0, 30.0, 0.0)


def trajectory(t):
    """Descending, slowing, yawing approach: position, velocity in L and attitude."""
    r = np.array([-400.0 + 12.0 * t - 0.05 * t * t, 30.0 - 1.0 * t, 1500.0 - 25.0 * t + 0.1 * t * t])
    v = np.array([12.0 - 0.1 * t, -1.0, -25.0 + 0.2 * t])
    C = vertical_attitude(0.3 + 0.01 * t)
    tilt = 0.05 * math.sin(0.2 * t)
    C = C @ np.array([[math.cos(tilt), 0, math.sin(tilt)], [0, 1, 0], [-math.sin(tilt), 0, math.cos(tilt)]])
    return pose_at(SITE, t, r, v, C)


def camera_I(model, pose):
    return pose.r_BI_I + rotate(pose.q_IB, model.r_CB_B)


def test_direction_of_motion_within_noise():
    # GIVEN VO at 1 Hz along a descent, several seeds
    errs, sigmas = [], []
    for seed in range(4):
        m = RelNavModel(RelNavParams(), stream(seed, "sen", "vo"))
        poses = {}
        for k in range(50):
            t_ns = k * 1_000_000_000
            pose = poses[t_ns] = trajectory(float(k))
            r = m.measure(pose, t_ns)
            if not r.valid:
                continue
            # THEN the direction is the true camera translation between key-frames, independently computed:
            # camera positions in M (I rotated back by the Moon rotation) at both epochs, expressed in C now
            p0 = poses[r.t_prev_key_ns]
            c0 = C_IM(p0.t_s).T @ camera_I(m, p0)
            c1 = C_IM(pose.t_s).T @ camera_I(m, pose)
            d_I = C_IM(pose.t_s) @ (c1 - c0)
            u = rotate(qconj(m.q_BC), rotate(qconj(pose.q_IB), d_I))
            u /= np.linalg.norm(u)
            err = math.acos(min(1.0, float(u @ r.u_motion_C)))
            errs.append(err)
            sigmas.append(r.sigma_rad)
            assert np.linalg.norm(r.u_motion_C) == pytest.approx(1.0)
    errs, sigmas = np.array(errs), np.array(sigmas)
    assert errs.size > 100
    # a 2-D direction error: E[err^2] = 2 sigma^2
    assert np.mean(errs**2) / np.mean(2 * sigmas**2) == pytest.approx(1.0, abs=0.3)
    assert np.all(errs < 6 * sigmas)


def test_noise_free_is_exact():
    m = RelNavModel(RelNavParams(pixel_sigma_px=1e-9, loss_probability=0.0), stream(1, "sen", "vo"))
    n_valid = 0
    for k in range(10):
        r = m.measure(trajectory(float(k)), k * 1_000_000_000)
        if r.valid:
            n_valid += 1
            assert math.acos(min(1.0, float(r.u_true_C @ r.u_motion_C))) < 1e-6
    assert n_valid >= 4  # pairs close when the parallax reaches min_parallax (1 deg: ~1-2 s here)


def test_tracking_losses_and_new_key_frame():
    # GIVEN a tracker that loses most features every frame
    m = RelNavModel(RelNavParams(loss_probability=0.6, min_features=20), stream(2, "sen", "vo"))
    lost = 0
    for k in range(30):
        r = m.measure(trajectory(float(k)), k * 1_000_000_000)
        if r.tracking_lost:
            lost += 1
            assert not r.valid
            assert m.key.t_ns == k * 1_000_000_000  # a new key-frame starts at once
    assert lost >= 5


def test_key_frame_policy_hover_and_altitude():
    # GIVEN a hovering vehicle: no parallax, so no measurement, and the key-frame is renewed at max age
    p = replace(RelNavParams(), max_keyframe_age_s=4.0, loss_probability=0.0)
    m = RelNavModel(p, stream(3, "sen", "vo"))
    pose = pose_at(SITE, 0.0, [0.0, 0.0, 500.0], [0.0, 0.0, 0.0], vertical_attitude())
    keys = set()
    for k in range(12):
        r = m.measure(pose, k * 1_000_000_000)
        assert not r.valid and not r.tracking_lost
        keys.add(m.key.t_ns)
    assert sorted(keys) == [0, 4_000_000_000, 8_000_000_000]
    # above the altitude range: no measurement, the track is dropped
    r = m.measure(pose_at(SITE, 0.0, [0.0, 0.0, 20000.0], [0.0, 0.0, -50.0], vertical_attitude()), 13_000_000_000)
    assert not r.valid and r.tracking_lost and m.key is None
