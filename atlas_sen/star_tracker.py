"""Star tracker: measured attitude q_IB with noise across and about the boresight.

    q_IB_meas = q_IB (x) q_BS (x) dq(e_S) (x) q_SB,   e_S = b_S + [s_c n1, s_c n2, s_a n3]

with S the tracker frame (+z_S boresight), b_S a constant alignment / thermo-elastic
residual drawn per run, s_c the cross-boresight and s_a the about-boresight sigma (the
about-boresight error is several times the cross-boresight one, since the roll about the
boresight is resolved only by the star-field lever arm).

Availability: no solution when the body rate exceeds max_rate (star smearing), when the
boresight is closer than moon_exclusion to the lunar limb (or below it), when it is
closer than sun_exclusion to the Sun (if a Sun direction is given), or at random with
dropout_probability. The epoch is the message stamp; the latency is the link's.

Limitations: no star-catalogue or star-count model, no rate-dependent noise growth.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_sen.geometry import Pose, mount_dcm
from atlas_sen.params import StarTrackerParams
from atlas_core.frames import dcm_to_quat, qmul, qnormalize, quat_from_rotvec

ARCSEC = math.pi / 180.0 / 3600.0


class StarTrackerModel:
    def __init__(self, p: StarTrackerParams, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        self.C_BS = mount_dcm(p.boresight_b, p.right_b)
        self.q_BS = dcm_to_quat(self.C_BS)
        self.boresight_B = self.C_BS[:, 2].copy()
        self.sigma_cross_rad = p.sigma_cross_arcsec * ARCSEC
        self.sigma_about_rad = p.sigma_about_arcsec * ARCSEC
        sun = np.asarray(p.sun_direction_i, dtype=float)
        n = np.linalg.norm(sun)
        self.sun_I = sun / n if n > 0 else None
        self.reset()

    def reset(self) -> None:
        self.bias_S_rad = self.p.bias_arcsec * ARCSEC * self.rng.standard_normal(3)

    def available(self, pose: Pose) -> bool:
        """True when the tracker can solve at this pose (rate, Moon limb, Sun)."""
        p = self.p
        if float(np.linalg.norm(pose.omega_BI_B)) > math.radians(p.max_rate_deg_ps):
            return False
        b_I = pose.C_IB @ self.boresight_B
        r = float(np.linalg.norm(pose.r_BI_I))
        nadir_I = -pose.r_BI_I / r
        moon_radius_ang = math.asin(min(1.0, pose.terrain_radius_m / r))
        ang_nadir = math.acos(max(-1.0, min(1.0, float(b_I @ nadir_I))))
        if ang_nadir - moon_radius_ang < math.radians(p.moon_exclusion_deg):
            return False
        if self.sun_I is not None and float(b_I @ self.sun_I) > math.cos(math.radians(p.sun_exclusion_deg)):
            return False
        return True

    def measure(self, pose: Pose):
        """(valid, q_IB_meas (4,)). Draws 4 numbers per call, whether available or not."""
        w = self.rng.standard_normal(3)
        u = self.rng.random()
        if not self.available(pose) or u < self.p.dropout_probability:
            return False, np.array([1.0, 0.0, 0.0, 0.0])
        e_S = self.bias_S_rad + np.array([self.sigma_cross_rad * w[0], self.sigma_cross_rad * w[1],
                                          self.sigma_about_rad * w[2]])
        dq_B = qmul(qmul(self.q_BS, quat_from_rotvec(e_S)), np.array([self.q_BS[0], *(-self.q_BS[1:])]))
        return True, qnormalize(qmul(pose.q_IB, dq_B))
