"""Control laws: SISO channels, thrust-vector shaping and the attitude loop (kernels).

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
    saturates). Gains per phase (params.Control), one row [kp, kd, ki, i_limit] per
    channel (vertical, east, north) in ``channel_gains``.

Attitude reference: +x_B along the thrust vector; +y_B along d x up projected normal to
x_B, d the approach azimuth (so that -z_B looks down during braking, the AbsNav camera
mount, and the cameras around -x_B look down when the thrust is vertical).
Assumptions: rigid body, torque demand tau = J (omega_dot) + omega x J omega.
Limitations: no notch filter for slosh modes; the lateral channels act in L axes.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel

from atlas_core.frames import dcm_to, dcm_to_quat_to, qconj_to, qmul_to, rotvec_from_quat_to


def channel_gains(phase) -> np.ndarray:
    """(3, 4) gains [kp, kd, ki, i_limit] of the vertical, east and north channels of a
    phase (params.PhaseGains)."""
    v, l = phase.vertical, phase.lateral
    return np.array([[v.kp, v.kd, v.ki, v.i_limit], [l.kp, l.kd, l.ki, l.i_limit], [l.kp, l.kd, l.ki, l.i_limit]])


@kernel(inline="always")
def pid_update(gains, integ, k, e, e_dot, dt, saturated):
    """Channel k: u = kp e + kd e_dot + integral (ki e dt), clamped; frozen when saturated."""
    kp, kd, ki, lim = gains[k, 0], gains[k, 1], gains[k, 2], gains[k, 3]
    if ki > 0.0 and not saturated:
        i = integ[k] + ki * e * dt
        if i > lim:
            i = lim
        elif i < -lim:
            i = -lim
        integ[k] = i
    return kp * e + kd * e_dot + integ[k]


@kernel(inline="always")
def pid_output(gains, integ, k, e, e_dot):
    """Channel k output without integrating."""
    return gains[k, 0] * e + gains[k, 1] * e_dot + integ[k]


@kernel
def reference_attitude(x_ref_L, side_L, out, wk):
    """q_LB into out (4,): +x_B along x_ref_L and +y_B along side_L made normal to it
    (wk: (>= 9,) scratch)."""
    x0, x1, x2 = x_ref_L[0], x_ref_L[1], x_ref_L[2]
    n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / n, x1 / n, x2 / n
    s0, s1, s2 = side_L[0], side_L[1], side_L[2]
    d = s0 * x0 + s1 * x1 + s2 * x2
    y0, y1, y2 = s0 - d * x0, s1 - d * x1, s2 - d * x2
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if ny < 1e-6:
        if abs(x0) < 0.9:
            a0, a1, a2 = 1.0, 0.0, 0.0
        else:
            a0, a1, a2 = 0.0, 1.0, 0.0
        d = a0 * x0 + a1 * x1 + a2 * x2
        y0, y1, y2 = a0 - d * x0, a1 - d * x1, a2 - d * x2
        ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    C = wk[0:9].reshape((3, 3))
    C[0, 0], C[1, 0], C[2, 0] = x0, x1, x2
    C[0, 1], C[1, 1], C[2, 1] = y0, y1, y2
    C[0, 2], C[1, 2], C[2, 2] = z0, z1, z2
    dcm_to_quat_to(C, out)


@kernel
def tilt_limit(f_L, tilt_max_rad, out):
    """Thrust vector with its tilt from the local vertical limited (vertical part kept),
    into out (3,). Returns True when the horizontal part was changed."""
    fz = f_L[2]
    fh = math.hypot(f_L[0], f_L[1])
    if fz <= 0.0:
        fz = 1e-3
    lim = fz * math.tan(tilt_max_rad)
    out[2] = fz
    if fh > lim and fh > 0.0:
        s = lim / fh
        out[0], out[1] = f_L[0] * s, f_L[1] * s
        return True
    out[0], out[1] = f_L[0], f_L[1]
    return False


@kernel
def slew_towards(x_from, x_to, max_angle, out):
    """Unit vector from x_from towards x_to, turned by at most max_angle [rad], into out."""
    c = x_from[0] * x_to[0] + x_from[1] * x_to[1] + x_from[2] * x_to[2]
    ang = math.acos(max(-1.0, min(1.0, c)))
    if ang <= max_angle or ang < 1e-9:
        out[0], out[1], out[2] = x_to[0], x_to[1], x_to[2]
        return
    a0 = x_from[1] * x_to[2] - x_from[2] * x_to[1]
    a1 = x_from[2] * x_to[0] - x_from[0] * x_to[2]
    a2 = x_from[0] * x_to[1] - x_from[1] * x_to[0]
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0, a1, a2 = a0 / n, a1 / n, a2 / n
    cm, sm = math.cos(max_angle), math.sin(max_angle)
    d = a0 * x_from[0] + a1 * x_from[1] + a2 * x_from[2]
    c0 = a1 * x_from[2] - a2 * x_from[1]
    c1 = a2 * x_from[0] - a0 * x_from[2]
    c2 = a0 * x_from[1] - a1 * x_from[0]
    out[0] = x_from[0] * cm + c0 * sm + a0 * d * (1.0 - cm)
    out[1] = x_from[1] * cm + c1 * sm + a1 * d * (1.0 - cm)
    out[2] = x_from[2] * cm + c2 * sm + a2 * d * (1.0 - cm)


@kernel
def attitude_torque(q_LB_est, q_LB_ref, omega_B, omega_ref_B, J_B, tau_ff_B, kp, kd, rate_max, tau, th, wk):
    """Rate-limited attitude loop: torque demand about the CoM into tau (3,) [N m], the
    attitude error rotation vector into th (3,) [rad].

    omega_cmd = clip(kp/kd * theta_err, rate_max) + C_B,ref omega_ref (reference rate in
    its own axes); tau = J kd (omega_cmd - omega) + omega x J omega + tau_ff
    (kp, kd (3,): roll gains on x, tilt gains on y, z).
    """
    qe = wk[0:4]
    qc = wk[16:20]
    qconj_to(q_LB_est, qc)
    qmul_to(qc, q_LB_ref, qe)
    rotvec_from_quat_to(qe, th)
    C = wk[4:13].reshape((3, 3))
    dcm_to(qe, C)
    wc = wk[13:16]
    for i in range(3):
        wr = C[i, 0] * omega_ref_B[0] + C[i, 1] * omega_ref_B[1] + C[i, 2] * omega_ref_B[2]
        u = kp[i] / max(kd[i], 1e-9) * th[i]
        u = min(max(u, -rate_max), rate_max)
        wc[i] = kd[i] * (u + wr - omega_B[i])
    o0, o1, o2 = omega_B[0], omega_B[1], omega_B[2]
    h0 = J_B[0, 0] * o0 + J_B[0, 1] * o1 + J_B[0, 2] * o2
    h1 = J_B[1, 0] * o0 + J_B[1, 1] * o1 + J_B[1, 2] * o2
    h2 = J_B[2, 0] * o0 + J_B[2, 1] * o1 + J_B[2, 2] * o2
    tau[0] = J_B[0, 0] * wc[0] + J_B[0, 1] * wc[1] + J_B[0, 2] * wc[2] + (o1 * h2 - o2 * h1) + tau_ff_B[0]
    tau[1] = J_B[1, 0] * wc[0] + J_B[1, 1] * wc[1] + J_B[1, 2] * wc[2] + (o2 * h0 - o0 * h2) + tau_ff_B[1]
    tau[2] = J_B[2, 0] * wc[0] + J_B[2, 1] * wc[1] + J_B[2, 2] * wc[2] + (o0 * h1 - o1 * h0) + tau_ff_B[2]
