"""Control: four SISO channels and the attitude reference from the thrust direction.

Channels (ATLAS GNC, Figure 2 of the paper)
    - vertical: PID on the height and vertical-speed errors, in L, gives the vertical
      acceleration correction (the main-engine thrust magnitude follows);
    - lateral east and north (cascaded): PID on the horizontal position and velocity
      errors gives a horizontal acceleration demand; together with the guidance
      feed-forward it sets the thrust vector, whose direction becomes the attitude
      command (the vehicle redirects the main-engine thrust); the inner attitude loop is
      a rate-limited P-PD on the tilt error;
    - roll: PD on the rotation about the thrust axis.
    Integrators are clamped (anti-windup by clamping and by freezing while the command
    saturates). Gains per phase (params.Control).

Attitude reference: +x_B along the thrust vector; +y_B along d x up projected normal to
x_B, d the approach azimuth (so that -z_B looks down during braking, the AbsNav camera
mount, and the cameras around -x_B look down when the thrust is vertical).
Assumptions: rigid body, torque demand tau = J (omega_dot) + omega x J omega.
Limitations: no notch filter for slosh modes; the lateral channels act in L axes.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import dcm, dcm_to_quat, qconj, qmul, rotvec_from_quat

from atlas_gnc.fastmath import cross3, qconj4, qdcm, qlog, qmul4, quat_from_axes


class Pid:
    """One channel: u = kp e + kd e_dot + ki integral(e), integrator clamped."""

    __slots__ = ("kp", "kd", "ki", "lim", "i")

    def __init__(self, ch):
        self.set_gains(ch)
        self.i = 0.0

    def set_gains(self, ch):
        self.kp, self.kd, self.ki, self.lim = ch.kp, ch.kd, ch.ki, ch.i_limit

    def update(self, e: float, e_dot: float, dt: float, saturated: bool = False) -> float:
        if self.ki > 0.0 and not saturated:
            self.i += self.ki * e * dt
            if self.i > self.lim:
                self.i = self.lim
            elif self.i < -self.lim:
                self.i = -self.lim
        return self.kp * e + self.kd * e_dot + self.i

    def reset(self):
        self.i = 0.0


def reference_attitude(x_ref_L: np.ndarray, side_L: np.ndarray) -> np.ndarray:
    """q_LB of the body with +x_B along x_ref_L and +y_B along side_L made normal to it."""
    x0, x1, x2 = x_ref_L.tolist()
    n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / n, x1 / n, x2 / n
    s0, s1, s2 = side_L.tolist()
    d = s0 * x0 + s1 * x1 + s2 * x2
    y0, y1, y2 = s0 - d * x0, s1 - d * x1, s2 - d * x2
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if ny < 1e-6:
        a0, a1, a2 = (1.0, 0.0, 0.0) if abs(x0) < 0.9 else (0.0, 1.0, 0.0)
        d = a0 * x0 + a1 * x1 + a2 * x2
        y0, y1, y2 = a0 - d * x0, a1 - d * x1, a2 - d * x2
        ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    return quat_from_axes((x0, x1, x2), (y0, y1, y2), (z0, z1, z2))


def tilt_limit(f_L: np.ndarray, tilt_max_rad: float) -> np.ndarray:
    """Thrust vector with its tilt from the local vertical limited (vertical part kept)."""
    fz = f_L[2]
    fh = math.hypot(f_L[0], f_L[1])
    if fz <= 0.0:
        fz = 1e-3
    lim = fz * math.tan(tilt_max_rad)
    if fh > lim and fh > 0.0:
        s = lim / fh
        return np.array([f_L[0] * s, f_L[1] * s, fz])
    return np.array([f_L[0], f_L[1], fz])


class AttitudeControl:
    """Rate-limited attitude loop: torque demand about the CoM.

    omega_cmd = clip(kp/kd * theta_err, rate_max) + C_B,ref omega_ref (reference rate in its own axes);
    tau = J kd (omega_cmd - omega) + omega x J omega + tau_ff (tilt gains on y, z, roll on x).
    """

    def __init__(self, rate_max_rad: float):
        self.rate_max = rate_max_rad
        self.kp = np.zeros(3)
        self.kd = np.zeros(3)

    def set_gains(self, att, roll):
        self.kp = np.array([roll.kp, att.kp, att.kp])
        self.kd = np.array([roll.kd, att.kd, att.kd])

    def torque(self, q_LB_est, q_LB_ref, omega_B, omega_ref_B, J_B, tau_ff_B):
        """(torque demand in B [N m], attitude error rotation vector in B [rad])."""
        q_err = qmul4(qconj4(q_LB_est), q_LB_ref)
        th = qlog(q_err)
        # the reference rate is given in the reference body axes: rotate it into B
        w_ref = qdcm(q_err) @ omega_ref_B
        w_cmd = np.clip(self.kp / np.maximum(self.kd, 1e-9) * th, -self.rate_max, self.rate_max) + w_ref
        tau = J_B @ (self.kd * (w_cmd - omega_B)) + cross3(omega_B, J_B @ omega_B) + tau_ff_B
        return tau, th
