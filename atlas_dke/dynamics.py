"""Right-hand side of the 6-DoF lander with four slosh modes: x' = f(t, x) on one forcing piece.

Purpose
    Translational and rotational dynamics of the vehicle in I, with equivalent-mechanical
    slosh modes coupled both ways, under linear-in-time force, torque and mass flow.
State layout (list of floats, length ``N_STATE``)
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
Limitations
    Mass properties held over a piece (pieces are <= one DKE step; the total mass is exact);
    no jet damping or I' w term; gravity of the slosh masses taken at the rigid CoM.
"""
from __future__ import annotations

import math

from atlas_core.frames import MU_MOON_M3PS2, J2_MOON, R_MOON_REF_M

_Z3 = (0.0, 0.0, 0.0)
N_STATE = 35
N_MODES = 4
I_SLOSH = 13
I_DTH = 29
I_DV = 32


class Rhs:
    """Callable f(t, x) -> list, configured per forcing piece with :meth:`set_piece`."""

    n_read = I_DTH     # the right-hand side reads x[:29]; x[29:35] are pure integrals

    def __init__(self, gravity_model: str = "j2", sh_field=None, sh_eval: str = "step",
                 gg_torque: bool = True, zeta: float = 0.01, mu: float = MU_MOON_M3PS2):
        self.mu = mu
        self.use_j2 = gravity_model == "j2"
        self.sh_field = sh_field if gravity_model == "sh" else None
        self.sh_stage = self.sh_field is not None and sh_eval == "stage"
        self.k_j2 = -1.5 * J2_MOON * mu * R_MOON_REF_M * R_MOON_REF_M
        self.gg = gg_torque
        self.zeta = zeta
        self.pert = (0.0,) * 6           # harmonic perturbation at pert_t and its rate, I [m/s^2, m/s^3]
        self.pert_t = 0.0
        self.slosh_on = True
        self.last_out = None             # derivative of the last evaluation (its [32:35]: specific force)
        self.set_mass(None)
        self.set_piece(0.0, None, 1.0, 0.0, 0.0)

    def set_mass(self, ms):
        """Hold the mass properties (atlas_dke.massprops.MassState) for the next pieces."""
        if ms is None:
            self.m1_sum = 0.0
            self.c = (0.0, 0.0, 0.0)
            self.J = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)
            self.Ji = self.J
            self.modes = ()
            return
        self.c = ms.c_rigid_B
        self.J = ms.J_rigid
        self.Ji = ms.Jinv_rigid
        c = ms.c_rigid_B
        self.modes = tuple((m1, lr, rx - c[0], ry - c[1], rz - c[2])
                           for m1, lr, (rx, ry, rz) in zip(ms.slosh_m1, ms.slosh_lam_over_R, ms.slosh_rest_B)
                           if True)
        self.m1_sum = sum(ms.slosh_m1)
        self.slosh_on = self.m1_sum > 0.0

    def set_forcing(self, t_a: float, fc, tc, r_ref, mass_pieces):
        """Forcing from t_a [s] on: force/torque quadratic in tau = t - t_a, mass piecewise quadratic.

        Parameters
        ----------
        fc, tc : 9 floats each, (c0x, c0y, c0z, c1x, ..., c2z): F(tau) = c0 + c1 tau + c2 tau^2, B [N], [N m]
        r_ref : reference point of the torques, B [m]
        mass_pieces : tuple of (tau_start, m_start, mdot, mddot), increasing tau_start, the first at 0:
            m(tau) = m_start - mdot u - mddot u^2 / 2 with u = tau - tau_start [kg]
        """
        self.ta = t_a
        self.fc = fc
        self.tc = tc
        self.rref = r_ref
        self.mass_pieces = mass_pieces
        self.mp0 = mass_pieces[0] if len(mass_pieces) == 1 else None

    def set_piece(self, t_a: float, seg, m_a: float, mdot_a: float, mddot: float):
        """Forcing of one profile segment (or none) from t_a [s]; m(t) = m_a - mdot_a s - mddot s^2 / 2."""
        if seg is None:
            z = (0.0,) * 9
            self.set_forcing(t_a, z, z, (0.0, 0.0, 0.0), ((0.0, m_a, mdot_a, mddot),))
            return
        off = t_a - seg.t0_ns * 1e-9
        dF, dT = seg.f_slope, seg.tq_slope
        if off == 0.0:
            F0, T0 = seg.f0, seg.tq0
        else:
            F0 = (seg.f0[0] + off * dF[0], seg.f0[1] + off * dF[1], seg.f0[2] + off * dF[2])
            T0 = (seg.tq0[0] + off * dT[0], seg.tq0[1] + off * dT[1], seg.tq0[2] + off * dT[2])
        self.set_forcing(t_a, F0 + dF + _Z3, T0 + dT + _Z3, seg.r_ref, ((0.0, m_a, mdot_a, mddot),))

    def mass(self, t: float) -> float:
        """Total mass [kg] at t [s] (exact, from the mass pieces)."""
        tau = t - self.ta
        mp = self.mp0
        if mp is None:
            for p in self.mass_pieces:
                if p[0] <= tau:
                    mp = p
                else:
                    break
        u = tau - mp[0]
        return mp[1] - u * (mp[2] + 0.5 * u * mp[3])

    def __call__(self, t: float, x):
        (r0, r1, r2, v0, v1, v2, qw, qx, qy, qz, wx, wy, wz) = x[:13]
        s = t - self.ta
        mp = self.mp0
        if mp is None:
            for p in self.mass_pieces:
                if p[0] <= s:
                    mp = p
                else:
                    break
        u = s - mp[0]
        m = mp[1] - u * (mp[2] + 0.5 * u * mp[3])
        f = self.fc
        Fx = f[0] + s * (f[3] + s * f[6])
        Fy = f[1] + s * (f[4] + s * f[7])
        Fz = f[2] + s * (f[5] + s * f[8])
        g_ = self.tc
        cx, cy, cz = self.c
        rr = self.rref
        ex, ey, ez = rr[0] - cx, rr[1] - cy, rr[2] - cz
        # torque about c_r of the actuators
        Tx = g_[0] + s * (g_[3] + s * g_[6]) + ey * Fz - ez * Fy
        Ty = g_[1] + s * (g_[4] + s * g_[7]) + ez * Fx - ex * Fz
        Tz = g_[2] + s * (g_[5] + s * g_[8]) + ex * Fy - ey * Fx
        ax_sf = Fx / m
        m_r = m - self.m1_sum
        FRx, FRy, FRz = Fx, Fy, Fz
        modes = self.modes
        zeta2 = 2.0 * self.zeta
        slosh_on = self.slosh_on
        sl = []          # per mode: px, dy, dz, yd, zd, By, Bz (terms of the mode equation without f_r, al)
        if slosh_on:
            i = 13
            for m1, lr, px, py, pz in modes:
                y, z, yd, zd = x[i], x[i + 1], x[i + 2], x[i + 3]
                i += 4
                if ax_sf > 0.0:
                    w2 = lr * ax_sf
                    c2 = zeta2 * math.sqrt(w2)
                else:
                    w2 = c2 = 0.0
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
                # w x d, then lateral parts of w x (w x d) + 2 w x x' + spring-damper
                ox = wy * dz - wz * dy
                oy = wz * px - wx * dz
                oz = wx * dy - wy * px
                sl.append((px, dy, dz, yd, zd, wz * ox - wx * oz - 2.0 * wx * zd + sy,
                           wx * oy - wy * ox + 2.0 * wx * yd + sz))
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
        rsq = R0 * R0 + R1 * R1 + R2 * R2
        rn = math.sqrt(rsq)
        kpm = -self.mu / (rsq * rn)
        gx, gy, gz = kpm * R0, kpm * R1, kpm * R2
        if self.use_j2:
            kj = self.k_j2 / (rsq * rsq * rn)
            zz = 5.0 * R2 * R2 / rsq
            gx += kj * R0 * (1.0 - zz)
            gy += kj * R1 * (1.0 - zz)
            gz += kj * R2 * (3.0 - zz)
        elif self.sh_field is not None:
            if self.sh_stage:
                px_, py_, pz_ = self.sh_field.perturbation_I(t, R0, R1, R2)
            else:
                p_ = self.pert
                s_ = t - self.pert_t
                px_ = p_[0] + s_ * p_[3]
                py_ = p_[1] + s_ * p_[4]
                pz_ = p_[2] + s_ * p_[5]
            gx += px_
            gy += py_
            gz += pz_
        J = self.J
        if self.gg:
            # CoM position in B: C_BI R
            bx = c00 * R0 + c10 * R1 + c20 * R2
            by = c01 * R0 + c11 * R1 + c21 * R2
            bz = c02 * R0 + c12 * R1 + c22 * R2
            kg = 3.0 * self.mu / (rsq * rsq * rn)
            jx = J[0] * bx + J[1] * by + J[2] * bz
            jy = J[3] * bx + J[4] * by + J[5] * bz
            jz = J[6] * bx + J[7] * by + J[8] * bz
            Tx += kg * (by * jz - bz * jy)
            Ty += kg * (bz * jx - bx * jz)
            Tz += kg * (bx * jy - by * jx)
        # Euler: J w' = T - w x J w
        hx = J[0] * wx + J[1] * wy + J[2] * wz
        hy = J[3] * wx + J[4] * wy + J[5] * wz
        hz = J[6] * wx + J[7] * wy + J[8] * wz
        ux = Tx - (wy * hz - wz * hy)
        uy = Ty - (wz * hx - wx * hz)
        uz = Tz - (wx * hy - wy * hx)
        Ji = self.Ji
        alx = Ji[0] * ux + Ji[1] * uy + Ji[2] * uz
        aly = Ji[3] * ux + Ji[4] * uy + Ji[5] * uz
        alz = Ji[6] * ux + Ji[7] * uy + Ji[8] * uz
        # rigid CoM specific force, B
        frx, fry, frz = FRx / m_r, FRy / m_r, FRz / m_r
        sd = []
        for px, dy, dz, yd, zd, By, Bz in sl:
            sd += (yd, zd, -(fry + alz * px - alx * dz) - By, -(frz + alx * dy - aly * px) - Bz)
        if len(sd) < 16:
            sd += [0.0] * (16 - len(sd))
        # specific force at the body origin: f_r - al x c - w x (w x c)
        ox = wy * cz - wz * cy
        oy = wz * cx - wx * cz
        oz = wx * cy - wy * cx
        fox = frx - (aly * cz - alz * cy) - (wy * oz - wz * oy)
        foy = fry - (alz * cx - alx * cz) - (wz * ox - wx * oz)
        foz = frz - (alx * cy - aly * cx) - (wx * oy - wy * ox)
        out = [v0, v1, v2,
               gx + c00 * fox + c01 * foy + c02 * foz,
               gy + c10 * fox + c11 * foy + c12 * foz,
               gz + c20 * fox + c21 * foy + c22 * foz,
               0.5 * (-qx * wx - qy * wy - qz * wz),
               0.5 * (qw * wx + qy * wz - qz * wy),
               0.5 * (qw * wy - qx * wz + qz * wx),
               0.5 * (qw * wz + qx * wy - qy * wx),
               alx, aly, alz, *sd, wx, wy, wz, fox, foy, foz]
        self.last_out = out
        return out
