"""Right-hand side of the 6-DoF lander with four slosh modes: x' = f(t, x) on one forcing piece.

Purpose
    Translational and rotational dynamics of the vehicle in I, with equivalent-mechanical
    slosh modes coupled both ways, under linear-in-time force, torque and mass flow.
State layout (float64 array, length ``N_STATE``)
    0:3 r_BI_I_m (body origin), 3:6 v_BI_I_mps, 6:10 q_IB (scalar first), 10:13 omega_BI_B_radps,
    13 + 4k .. 16 + 4k: slosh mode k (y_B, z_B, y_B', z_B') [m, m/s] relative to its rest point,
    29:32 integral of omega_BI_B [rad], 32:35 integral of the specific force at the body origin, B [m/s].
Model (REFERENCE.md, Dodge 2000; explicit coupling)
    Rigid part: mass m_r = m - sum m1 (m exact in time from the mass flow), CoM c_r and inertia J_r
    held over the piece. Slosh mass k at d_k = (rest_k - c_r) + x_k, lateral spring-damper
    omega_k^2 = (lambda_k/R) a_x with a_x = F_x / m the axial specific force; force on the tank
    F_k = m1 (omega_k^2 x + 2 zeta omega_k x') laterally and -m1 a_x axially (the slosh mass
    rides axially with the tank). Rigid: f_r = (F + sum F_k) / m_r; about c_r,
    J_r w' = tau_ref + (r_ref - c_r) x F + sum d_k x F_k + tau_gg - w x J_r w. Mode:
    x'' = -P_yz [f_r + w' x d + w x (w x d) + 2 w x x'] - omega^2 x - 2 zeta omega x'.
    Body origin: a_O = g(r_O + C_IB c_r) + C_IB (f_r - w' x c_r - w x (w x c_r)) (gravity at the rigid
    CoM); quaternion q' = q (x) [0, w] / 2.
Kernel arguments (all float64 arrays, preallocated once per run, see the layouts below)
    ``F`` the forcing of the current piece, ``M`` the mass properties (atlas_dke.massprops),
    ``P`` the constant parameters, ``G`` the spherical-harmonic coefficients and work buffers
    (4, N+2, N+2): C, S, V, W; ``D`` the held harmonic perturbation.
Limitations
    Mass properties held over a piece (pieces are <= one DKE step; the total mass is exact);
    no jet damping or I' w term; gravity of the slosh masses taken at the rigid CoM.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core import gravity
from atlas_core.jit import kernel
from atlas_core.frames import J2_MOON, R_MOON_REF_M
from atlas_dke.massprops import I_C, I_J, I_JI, I_TANK, TANK_STRIDE
from atlas_dke.profile import S_F0, S_FS, S_RR, S_T0, S_TQ0, S_TQS

N_STATE = 35
N_MODES = 4
I_SLOSH = 13
I_DTH = 29
I_DV = 32

# forcing array F: from t_a on, force/torque quadratic in tau = t - t_a (B [N], [N m], about r_ref),
# total mass piecewise quadratic: m(tau) = m_start - mdot u - mddot u^2 / 2, u = tau - tau_start
F_TA, F_FC, F_TC, F_RREF, F_NMP, F_MP = 0, 1, 10, 19, 22, 23
MAX_MASS_PIECES = 64
F_SIZE = F_MP + 4 * MAX_MASS_PIECES

# parameter array P (the right-hand side's part; atlas_dke.model appends its own)
P_MU, P_ZETA, P_GRAV, P_SH_STAGE, P_GG, P_SH_DEG, P_SH_R, P_SH_MU = 0, 1, 2, 3, 4, 5, 6, 7
P_RHS_SIZE = 8
GRAV_POINT_MASS, GRAV_J2, GRAV_SH = 0, 1, 2

# held harmonic perturbation D: 0:3 acceleration at D_PERT_T, 3:6 its rate, I [m/s^2, m/s^3]
D_PERT, D_PERT_T = 0, 6


def rhs_params(
    P: np.ndarray, gravity_model: str, sh_field, sh_stage: bool, gg_torque: bool, zeta: float, mu: float
) -> None:
    """Fill the right-hand side's part of the parameter array P."""
    P[P_MU] = mu
    P[P_ZETA] = zeta
    P[P_GRAV] = {"point_mass": GRAV_POINT_MASS, "j2": GRAV_J2, "sh": GRAV_SH}[gravity_model]
    P[P_SH_STAGE] = 1.0 if sh_stage else 0.0
    P[P_GG] = 1.0 if gg_torque else 0.0
    if sh_field is not None:
        P[P_SH_DEG], P[P_SH_R], P[P_SH_MU] = sh_field.degree, sh_field.R, sh_field.mu


def sh_buffers(sh_field) -> np.ndarray:
    """G (4, N+2, N+2): the field's C, S (padded) and the recursion buffers V, W; (4, 3, 3) zeros without a field."""
    if sh_field is None:
        return np.zeros((4, 3, 3))
    n = sh_field.degree + 2
    G = np.zeros((4, n, n))
    G[0, : n - 1, : n - 1] = sh_field.C
    G[1, : n - 1, : n - 1] = sh_field.S
    return G


@kernel
def set_piece_to(F, t_a, segV, i, m_a, mdot_a, mddot):
    """Forcing of profile segment row ``i`` of ``segV`` (or none if i < 0) from t_a [s] into F.

    m(t) = m_a - mdot_a s - mddot s^2 / 2, s = t - t_a. ``segV`` rows: atlas_dke.profile layout,
    the segment start time is the row's S_T0 entry [s].
    """
    F[F_TA] = t_a
    for j in range(F_NMP - F_FC):
        F[F_FC + j] = 0.0
    if i >= 0:
        off = t_a - segV[i, S_T0]
        for j in range(3):
            F[F_FC + j] = segV[i, S_F0 + j] + off * segV[i, S_FS + j]
            F[F_FC + 3 + j] = segV[i, S_FS + j]
            F[F_TC + j] = segV[i, S_TQ0 + j] + off * segV[i, S_TQS + j]
            F[F_TC + 3 + j] = segV[i, S_TQS + j]
            F[F_RREF + j] = segV[i, S_RR + j]
    F[F_NMP] = 1.0
    F[F_MP], F[F_MP + 1], F[F_MP + 2], F[F_MP + 3] = 0.0, m_a, mdot_a, mddot
    return F


@kernel
def mass_at(F, t):
    """Total mass [kg] at t [s] (exact, from the mass pieces of F)."""
    tau = t - F[F_TA]
    j = F_MP
    for k in range(1, int(F[F_NMP])):
        if F[F_MP + 4 * k] <= tau:
            j = F_MP + 4 * k
        else:
            break
    u = tau - F[j]
    return F[j + 1] - u * (F[j + 2] + 0.5 * u * F[j + 3])


@kernel
def rhs_to(t, x, F, M, P, G, D, out):
    """out (N_STATE,) = f(t, x): the derivative of the state on the forcing piece F; returns out."""
    r0, r1, r2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    qw, qx, qy, qz, wx, wy, wz = x[6], x[7], x[8], x[9], x[10], x[11], x[12]
    s = t - F[F_TA]
    m = mass_at(F, t)
    f, g_ = F_FC, F_TC
    Fx = F[f] + s * (F[f + 3] + s * F[f + 6])
    Fy = F[f + 1] + s * (F[f + 4] + s * F[f + 7])
    Fz = F[f + 2] + s * (F[f + 5] + s * F[f + 8])
    cx, cy, cz = M[I_C], M[I_C + 1], M[I_C + 2]
    ex, ey, ez = F[F_RREF] - cx, F[F_RREF + 1] - cy, F[F_RREF + 2] - cz
    # torque about c_r of the actuators
    Tx = F[g_] + s * (F[g_ + 3] + s * F[g_ + 6]) + ey * Fz - ez * Fy
    Ty = F[g_ + 1] + s * (F[g_ + 4] + s * F[g_ + 7]) + ez * Fx - ex * Fz
    Tz = F[g_ + 2] + s * (F[g_ + 5] + s * F[g_ + 8]) + ex * Fy - ey * Fx
    ax_sf = Fx / m
    m1_sum = 0.0
    for k in range(N_MODES):
        m1_sum += M[I_TANK + TANK_STRIDE * k]
    m_r = m - m1_sum
    FRx, FRy, FRz = Fx, Fy, Fz
    zeta2 = 2.0 * P[P_ZETA]
    slosh_on = m1_sum > 0.0
    if slosh_on:
        for k in range(N_MODES):
            b = I_TANK + TANK_STRIDE * k
            m1, lr = M[b], M[b + 1]
            px, py, pz = M[b + 2] - cx, M[b + 3] - cy, M[b + 4] - cz
            i = I_SLOSH + 4 * k
            y, z, yd, zd = x[i], x[i + 1], x[i + 2], x[i + 3]
            if ax_sf > 0.0:
                w2 = lr * ax_sf
                c2 = zeta2 * math.sqrt(w2)
            else:
                w2 = 0.0
                c2 = 0.0
            sy = w2 * y + c2 * yd
            sz = w2 * z + c2 * zd
            fx = -m1 * ax_sf
            fy = m1 * sy
            fz = m1 * sz
            FRx += fx
            FRy += fy
            FRz += fz
            dy, dz = py + y, pz + z
            Tx += dy * fz - dz * fy
            Ty += dz * fx - px * fz
            Tz += px * fy - dy * fx
            # w x d, then lateral parts of w x (w x d) + 2 w x x' + spring-damper (held in out)
            ox = wy * dz - wz * dy
            oy = wz * px - wx * dz
            oz = wx * dy - wy * px
            out[i + 2] = wz * ox - wx * oz - 2.0 * wx * zd + sy
            out[i + 3] = wx * oy - wy * ox + 2.0 * wx * yd + sz
    # attitude matrix C_IB
    xx, yy, zz2 = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wxq, wyq, wzq = qw * qx, qw * qy, qw * qz
    c00 = 1.0 - 2.0 * (yy + zz2)
    c01 = 2.0 * (xy - wzq)
    c02 = 2.0 * (xz + wyq)
    c10 = 2.0 * (xy + wzq)
    c11 = 1.0 - 2.0 * (xx + zz2)
    c12 = 2.0 * (yz - wxq)
    c20 = 2.0 * (xz - wyq)
    c21 = 2.0 * (yz + wxq)
    c22 = 1.0 - 2.0 * (xx + yy)
    # gravity at the rigid CoM r_O + C_IB c_r, I
    R0 = r0 + c00 * cx + c01 * cy + c02 * cz
    R1 = r1 + c10 * cx + c11 * cy + c12 * cz
    R2 = r2 + c20 * cx + c21 * cy + c22 * cz
    mu = P[P_MU]
    gx, gy, gz = gravity.point_mass(R0, R1, R2, mu)
    code = P[P_GRAV]
    if code == GRAV_J2:
        ax, ay, az = gravity.j2(R0, R1, R2, J2_MOON, mu, R_MOON_REF_M)
        gx += ax
        gy += ay
        gz += az
    elif code == GRAV_SH:
        if P[P_SH_STAGE] != 0.0:
            a = out[3:6]
            gravity.sh_I_to(t, R0, R1, R2, G[0], G[1], int(P[P_SH_DEG]), P[P_SH_R], P[P_SH_MU], G[2], G[3], a)
            gx += a[0]
            gy += a[1]
            gz += a[2]
        else:
            s_ = t - D[D_PERT_T]
            gx += D[0] + s_ * D[3]
            gy += D[1] + s_ * D[4]
            gz += D[2] + s_ * D[5]
    J = M[I_J : I_J + 9]
    if P[P_GG] != 0.0:
        # CoM position in B: C_BI R
        ax, ay, az = gravity.gravity_gradient_torque(
            c00 * R0 + c10 * R1 + c20 * R2, c01 * R0 + c11 * R1 + c21 * R2, c02 * R0 + c12 * R1 + c22 * R2, J, mu
        )
        Tx += ax
        Ty += ay
        Tz += az
    # Euler: J w' = T - w x J w
    hx = J[0] * wx + J[1] * wy + J[2] * wz
    hy = J[3] * wx + J[4] * wy + J[5] * wz
    hz = J[6] * wx + J[7] * wy + J[8] * wz
    ux = Tx - (wy * hz - wz * hy)
    uy = Ty - (wz * hx - wx * hz)
    uz = Tz - (wx * hy - wy * hx)
    Ji = I_JI
    alx = M[Ji] * ux + M[Ji + 1] * uy + M[Ji + 2] * uz
    aly = M[Ji + 3] * ux + M[Ji + 4] * uy + M[Ji + 5] * uz
    alz = M[Ji + 6] * ux + M[Ji + 7] * uy + M[Ji + 8] * uz
    # rigid CoM specific force, B
    frx, fry, frz = FRx / m_r, FRy / m_r, FRz / m_r
    for k in range(N_MODES):
        i = I_SLOSH + 4 * k
        if slosh_on:
            b = I_TANK + TANK_STRIDE * k
            px = M[b + 2] - cx
            dy = M[b + 3] - cy + x[i]
            dz = M[b + 4] - cz + x[i + 1]
            By, Bz = out[i + 2], out[i + 3]
            out[i], out[i + 1] = x[i + 2], x[i + 3]
            out[i + 2] = -(fry + alz * px - alx * dz) - By
            out[i + 3] = -(frz + alx * dy - aly * px) - Bz
        else:
            out[i], out[i + 1], out[i + 2], out[i + 3] = 0.0, 0.0, 0.0, 0.0
    # specific force at the body origin: f_r - al x c - w x (w x c)
    ox = wy * cz - wz * cy
    oy = wz * cx - wx * cz
    oz = wx * cy - wy * cx
    fox = frx - (aly * cz - alz * cy) - (wy * oz - wz * oy)
    foy = fry - (alz * cx - alx * cz) - (wz * ox - wx * oz)
    foz = frz - (alx * cy - aly * cx) - (wx * oy - wy * ox)
    out[0], out[1], out[2] = v0, v1, v2
    out[3] = gx + c00 * fox + c01 * foy + c02 * foz
    out[4] = gy + c10 * fox + c11 * foy + c12 * foz
    out[5] = gz + c20 * fox + c21 * foy + c22 * foz
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[10], out[11], out[12] = alx, aly, alz
    out[I_DTH], out[I_DTH + 1], out[I_DTH + 2] = wx, wy, wz
    out[I_DV], out[I_DV + 1], out[I_DV + 2] = fox, foy, foz
    return out
