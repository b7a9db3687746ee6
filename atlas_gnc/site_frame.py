"""The navigation estimate in the landing-site frame L (kernel).

Purpose
    Guidance and control fly in L (east-north-up at the site, turning with the Moon);
    the filter estimates in I. ``site_state`` maps the nominal state into one buffer:
    position and Moon-relative velocity in L and M, attitude q_LB and C_LB, gravity in
    L, and the body rate relative to L.
Frames and conventions: atlas_core.frames (I and M coincide at t = 0, M turns about z_I).
"""

from __future__ import annotations

from atlas_core.jit import kernel

from atlas_core.frames import I_to_M, M_to_L, dcm_to, moon_turn, q_MI_to, qmul_to, qnormalize_to, state_I_to_M
from atlas_gnc.navigation import XCIB, XG, XQ, XR, XV, XW

# buffer layout
SRL, SVL, SQLB, SCLB, SGL, SWB, SRM, SVM = 0, 3, 6, 10, 19, 22, 25, 28
NSL = 31


@kernel
def site_state(x, t_s, C_LM, q_LM, r_site_M, omega, out, wk):
    """Estimate in L into out (layout above) from the nominal state x (navigation layout)."""
    c, s = moon_turn(t_s, omega)
    r0, r1, r2, v0, v1, v2 = state_I_to_M(c, s, omega, x[XR : XR + 3], x[XV : XV + 3])
    out[SRM], out[SRM + 1], out[SRM + 2] = r0, r1, r2
    out[SVM], out[SVM + 1], out[SVM + 2] = v0, v1, v2
    d0, d1, d2 = r0 - r_site_M[0], r1 - r_site_M[1], r2 - r_site_M[2]
    g0, g1, g2 = I_to_M(c, s, x[XG], x[XG + 1], x[XG + 2])
    out[SRL], out[SRL + 1], out[SRL + 2] = M_to_L(C_LM, d0, d1, d2)
    out[SVL], out[SVL + 1], out[SVL + 2] = M_to_L(C_LM, v0, v1, v2)
    out[SGL], out[SGL + 1], out[SGL + 2] = M_to_L(C_LM, g0, g1, g2)
    # q_LB = q_LM (x) q_MI (x) q_IB
    qmi = q_MI_to(t_s, omega, wk[0:4])
    qa = wk[4:8]
    qmul_to(qmi, x[XQ : XQ + 4], qa)
    qb = wk[8:12]
    qmul_to(q_LM, qa, qb)
    q = out[SQLB : SQLB + 4]
    qnormalize_to(qb, q)
    dcm_to(q, out[SCLB : SCLB + 9].reshape((3, 3)))
    # body rate relative to L (L turns with the Moon): omega_B - omega C_BI e_z
    for i in range(3):
        out[SWB + i] = x[XW + i] - omega * x[XCIB + 6 + i]
