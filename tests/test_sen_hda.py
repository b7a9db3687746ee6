"""HDA: targets inside the lidar field of view and the divert limits, once per trigger altitude."""

import math

import numpy as np

from atlas_sen.hda import HdaModel
from atlas_sen.params import HdaParams
from atlas_sen.synthetic import pose_at, vertical_attitude
from atlas_core.frames import Site, rotate
from atlas_core.seeding import stream

SITE = Site(-85.0, 30.0, 0.0)


def tilted(yaw, tilt_x, tilt_y):
    C = vertical_attitude(yaw)
    cx, sx, cy, sy = math.cos(tilt_x), math.sin(tilt_x), math.cos(tilt_y), math.sin(tilt_y)
    return C @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]]) @ np.array([[cx, -sx, 0], [sx, cx, 0], [0, 0, 1]])


def test_targets_inside_fov_and_divert_limits():
    p = HdaParams()
    rng = np.random.default_rng(1)
    n_targets = n_notes = 0
    for case in range(200):
        m = HdaModel(p, stream(case, "sen", "hda"))
        prev = np.zeros(3)
        for alt in (499.0, 149.0):
            # GIVEN a random pose above the divert area, tilted up to 8 deg
            horiz = rng.uniform(-60, 60, size=2) * alt / 500.0
            C_LB = tilted(rng.uniform(0, 2 * math.pi), *np.radians(rng.uniform(-8, 8, size=2)))
            pose = pose_at(SITE, 0.0, [horiz[0], horiz[1], alt], [1.0, 0.0, -5.0], C_LB)
            r = m.measure(pose)
            assert r.valid and r.divert_index == (1 if alt > 300 else 2)
            t = r.r_target_L_m
            # THEN inside the divert limits (total and per divert) ...
            assert math.hypot(t[0], t[1]) <= p.divert_total_max_m + 1e-9
            assert math.hypot(t[0] - prev[0], t[1] - prev[1]) <= p.divert_step_max_m + 1e-9
            # ... and inside the lidar cone from the current pose (independent: quaternion q_LB)
            if r.note:
                n_notes += 1
            else:
                r_S = pose.r_BL_L + rotate(pose.q_LB, np.asarray(p.position_b_m))
                b_L = rotate(pose.q_LB, np.asarray(p.boresight_b))
                d = t - r_S
                ang = math.degrees(math.acos(d @ b_L / np.linalg.norm(d)))
                assert ang <= 0.5 * p.fov_deg and np.linalg.norm(d) <= p.max_range_m
                n_targets += 1
            prev = t
    assert n_targets >= 390 and n_notes <= 10


def test_once_per_trigger_and_random():
    p = HdaParams()
    targets = []
    for seed in range(50):
        m = HdaModel(p, stream(seed, "sen", "hda"))
        valid, above = [], math.inf
        for alt in np.arange(800.0, 20.0, -5.0):
            pose = pose_at(SITE, 0.0, [0.0, 0.0, alt], [0.0, 0.0, -5.0], vertical_attitude())
            r = m.measure(pose)
            if r.valid:
                valid.append((r.divert_index, above, pose.altitude_m))
                targets.append(r.r_target_L_m)
            above = pose.altitude_m
        # THEN valid exactly once per trigger, at the first epoch at or below it: the altitude
        # the pose carries (from the Moon-fixed position, so 150 m may read 150 m plus a few
        # ulps and trigger at the next epoch) is at or below the trigger, the previous one above
        assert [v[0] for v in valid] == [1, 2]
        for (_k, prev_alt, alt), trig in zip(valid, p.trigger_altitudes_m):
            assert prev_alt > trig >= alt > trig - 5.0 - 1e-6
    targets = np.array(targets)
    # the sites are spread (seeded random choice), not a fixed answer
    assert targets[:, :2].std(axis=0).min() > 10.0


def test_no_accessible_site_keeps_the_target():
    # the lidar looks at the horizon: no safe site can be seen
    m = HdaModel(HdaParams(), stream(1, "sen", "hda"))
    C = tilted(0.0, 0.0, math.radians(80.0))
    r = m.measure(pose_at(SITE, 0.0, [0.0, 0.0, 400.0], [0.0, 0.0, -5.0], C))
    assert r.valid and r.note and np.allclose(r.r_target_L_m, 0.0)
