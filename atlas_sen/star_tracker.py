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

Kernel: ``star_tracker_measure`` (availability and the noisy attitude in one call).

Limitations: no star-catalogue or star-count model, no rate-dependent noise growth.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.draws import NormalBlock, UniformBlock
from atlas_sen.geometry import X_C_IB, X_OMEGA_BI_B, X_Q_IB, X_R_BI_I, X_R_TERRAIN, Pose, mount_dcm
from atlas_sen.params import StarTrackerParams
from atlas_core.frames import dcm_to_quat, qmul_to, qnormalize_to, quat_from_rotvec_to

ARCSEC = math.pi / 180.0 / 3600.0


@kernel
def star_tracker_available(x, bore_B, sun_I, cfg):
    """True when the tracker solves at pose x: body rate below cfg[0] [rad/s], boresight
    more than cfg[1] [rad] off the lunar limb, and (|sun_I| > 0) more than cfg[2] off the Sun."""
    w0, w1, w2 = x[X_OMEGA_BI_B], x[X_OMEGA_BI_B + 1], x[X_OMEGA_BI_B + 2]
    if math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) > cfg[0]:
        return False
    c = X_C_IB
    b0 = x[c + 0] * bore_B[0] + x[c + 1] * bore_B[1] + x[c + 2] * bore_B[2]
    b1 = x[c + 3] * bore_B[0] + x[c + 4] * bore_B[1] + x[c + 5] * bore_B[2]
    b2 = x[c + 6] * bore_B[0] + x[c + 7] * bore_B[1] + x[c + 8] * bore_B[2]
    r0, r1, r2 = x[X_R_BI_I], x[X_R_BI_I + 1], x[X_R_BI_I + 2]
    r = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    moon_radius_ang = math.asin(min(1.0, x[X_R_TERRAIN] / r))
    ang_nadir = math.acos(max(-1.0, min(1.0, -(b0 * r0 + b1 * r1 + b2 * r2) / r)))
    if ang_nadir - moon_radius_ang < cfg[1]:
        return False
    if sun_I[0] * sun_I[0] + sun_I[1] * sun_I[1] + sun_I[2] * sun_I[2] > 0.0:
        if b0 * sun_I[0] + b1 * sun_I[1] + b2 * sun_I[2] > math.cos(cfg[2]):
            return False
    return True


@kernel
def star_tracker_measure(x, bore_B, sun_I, cfg, q_BS, q_SB, bias_S, sig, w, k, u, out):
    """One sample into out (4,): q_IB (x) q_BS (x) dq(e_S) (x) q_SB with e_S = bias_S +
    sig * w[k:k + 3] (sig = [cross, cross, about]); returns False (out = identity) when not
    available or dropped (uniform u < cfg[3])."""
    if not star_tracker_available(x, bore_B, sun_I, cfg) or u < cfg[3]:
        out[0], out[1], out[2], out[3] = 1.0, 0.0, 0.0, 0.0
        return False
    e = np.empty(3)
    for i in range(3):
        e[i] = bias_S[i] + sig[i] * w[k + i]
    a = np.empty(4)
    b = np.empty(4)
    quat_from_rotvec_to(e, a)
    qmul_to(q_BS, a, b)
    qmul_to(b, q_SB, a)  # dq_B
    qmul_to(x[X_Q_IB : X_Q_IB + 4], a, out)
    qnormalize_to(out, out)
    return True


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
        self._sun_I = self.sun_I if self.sun_I is not None else np.zeros(3)
        self._cfg = np.array(
            [
                math.radians(p.max_rate_deg_ps),
                math.radians(p.moon_exclusion_deg),
                math.radians(p.sun_exclusion_deg),
                p.dropout_probability,
            ]
        )
        self._sig = np.array([self.sigma_cross_rad, self.sigma_cross_rad, self.sigma_about_rad])
        self.q_SB = np.array([self.q_BS[0], *(-self.q_BS[1:])])
        self.reset()

    def reset(self) -> None:
        self.bias_S_rad = self.p.bias_arcsec * ARCSEC * self.rng.standard_normal(3)
        self._w = NormalBlock(self.rng, 3 * 1024)
        self._u = UniformBlock(self.rng, 1024)

    def available(self, pose: Pose) -> bool:
        """True when the tracker can solve at this pose (rate, Moon limb, Sun)."""
        return star_tracker_available(pose.x, self.boresight_B, self._sun_I, self._cfg)

    def measure(self, pose: Pose):
        """(valid, q_IB_meas (4,)). Takes 3 normal and 1 uniform number per call, whether
        available or not (each from its own block of the tracker's stream)."""
        k = self._w.take(3)
        u = float(self._u.buf[self._u.take(1)])
        q = np.empty(4)
        ok = star_tracker_measure(
            pose.x,
            self.boresight_B,
            self._sun_I,
            self._cfg,
            self.q_BS,
            self.q_SB,
            self.bias_S_rad,
            self._sig,
            self._w.buf,
            k,
            u,
            q,
        )
        return bool(ok), q
