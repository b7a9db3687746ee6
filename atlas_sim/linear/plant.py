"""Frozen-time linear plant of the lander from the DKE truth model: numerical Jacobians.

Purpose
    At one instant of a reference trajectory, the small-perturbation dynamics
    z' = A z + B u of the truth model (atlas_dke: rigid body, four slosh modes, mass
    properties of that instant), with
    z = [dr_L (3) m, dv_L (3) m/s, dtheta_B (3) rad, domega_B (3) rad/s, slosh (16) m, m/s]
    and u = [dF_B (3) N, dT_B (3) N m] (force on the body and torque about the DKE's
    reference point, in B), obtained by central differences of the DKE right-hand side
    kernel ``rhs_to`` (the one production integrates).
Assumptions
    Frozen time: the operating point holds the main-engine thrust of that instant along
    +x_B, no torque, body rate and slosh at rest, mass and inertia of that instant; the
    attitude perturbation is in body axes, q_IB = q_IB0 (x) exp(dtheta / 2). dr_L and dv_L
    are the site-frame position and Moon-relative velocity (atlas_core.frames.Site), so
    the Moon's rotation is in the model.
Limitations
    No navigation filter (the loops are analysed on the true state), no mass-flow or
    thrust-slope terms inside the linear model.
References
    Wie, Space Vehicle Dynamics and Control, 2nd ed., ch. 6 (linearized rigid body with
    sloshing propellant); Dodge, The New "Dynamic Behavior of Liquids in Moving Containers" (2000).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atlas_core import frames

NZ, NU = 28, 6
IR, IV, ITH, IW, IS = 0, 3, 6, 9, 12  # offsets in z
NAMES_Z = (
    [f"dr_L_m[{i}]" for i in range(3)]
    + [f"dv_L_mps[{i}]" for i in range(3)]
    + [f"dtheta_B_rad[{i}]" for i in range(3)]
    + [f"domega_B_radps[{i}]" for i in range(3)]
    + [f"slosh[{i}]" for i in range(16)]
)
NAMES_U = [f"dF_B_N[{i}]" for i in range(3)] + [f"dT_B_Nm[{i}]" for i in range(3)]


@dataclass
class OperatingPoint:
    """What the linearization needs of one instant of the reference run."""

    t_s: float
    dke: object  # a DkeModel holding that instant's arena (a private copy)
    thrust_N: float  # main-engine thrust along +x_B
    mass_kg: float
    inertia_B_kgm2: np.ndarray  # (3, 3), about the CoM
    phase: str  # the GNC mode of that instant
    engines_active: int


class DkePlant:
    """The DKE right-hand side in perturbation coordinates around an operating point."""

    def __init__(self, op: OperatingPoint):
        from atlas_dke import dynamics as dyn

        self.dyn = dyn
        self.op = op
        m = op.dke  # the point's own model: its forcing is overwritten
        self.model = m
        self.t = float(op.t_s)
        a = m.ar
        self.mass = float(dyn.mass_at(a.F, self.t))
        F = a.F
        F[dyn.F_TA] = self.t
        F[dyn.F_FC : dyn.F_NMP] = 0.0
        F[dyn.F_FC] = op.thrust_N
        F[dyn.F_NMP] = 1.0
        F[dyn.F_MP : dyn.F_MP + 4] = (0.0, self.mass, 0.0, 0.0)
        self.F = F
        x0 = np.array(a.x, dtype=float)
        x0[10:13] = 0.0  # body rate at rest
        x0[dyn.I_SLOSH : dyn.I_SLOSH + 16] = 0.0  # slosh at rest
        self.x0 = x0
        self.site = m.site
        self.rL0, self.vL0 = self.site.inertial_to_site(self.t, x0[0:3], x0[3:6])
        self.q0 = x0[6:10].copy()
        self.r_ref = np.array(F[dyn.F_RREF : dyn.F_RREF + 3])

    def full_state(self, z: np.ndarray) -> np.ndarray:
        """The DKE state of the perturbation z."""
        x = self.x0.copy()
        x[0:3], x[3:6] = self.site.site_to_inertial(self.t, self.rL0 + z[IR : IR + 3], self.vL0 + z[IV : IV + 3])
        x[6:10] = frames.qmul(self.q0, frames.quat_from_rotvec(z[ITH : ITH + 3]))
        x[10:13] = z[IW : IW + 3]
        x[self.dyn.I_SLOSH : self.dyn.I_SLOSH + 16] = z[IS : IS + 16]
        return x

    def f(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """z' for the perturbation z under the input perturbation u."""
        dyn, F = self.dyn, self.F
        F[dyn.F_FC : dyn.F_FC + 3] = (self.op.thrust_N + u[0], u[1], u[2])
        F[dyn.F_TC : dyn.F_TC + 3] = u[3:6]
        x = self.full_state(z)
        xd = self.model.rhs(self.t, x)
        out = np.zeros(NZ)
        # site-frame position and velocity rates: r_L' = v_L, and with r_M = C_MI r, w = Moon rate,
        # v_L' = C_LM (C_MI a - 2 w x (C_MI v) + w x (w x r_M))
        C_MI = frames.C_IM(self.t).T
        C_LM = self.site.C_ML.T
        w = self.site.omega_MI_M
        r_M, v_Mi = C_MI @ x[0:3], C_MI @ x[3:6]
        out[IR : IR + 3] = C_LM @ (v_Mi - np.cross(w, r_M))
        out[IV : IV + 3] = C_LM @ (C_MI @ xd[3:6] - 2.0 * np.cross(w, v_Mi) + np.cross(w, np.cross(w, r_M)))
        # attitude: q = q0 (x) dq, dq' = q0* (x) q', dtheta' from dq' (first order in dtheta)
        dq = frames.qmul(frames.qconj(self.q0), x[6:10])
        dqd = frames.qmul(frames.qconj(self.q0), xd[6:10])
        # dtheta = 2 log(dq): differentiate numerically along dq + s dq'
        s = 1e-6
        out[ITH : ITH + 3] = (frames.rotvec_from_quat(dq + s * dqd) - frames.rotvec_from_quat(dq - s * dqd)) / (2 * s)
        out[IW : IW + 3] = xd[10:13]
        out[IS : IS + 16] = xd[dyn.I_SLOSH : dyn.I_SLOSH + 16]
        return out

    def jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (28, 28), B (28, 6)) by central differences, steps scaled per coordinate."""
        dz = np.array([1.0] * 3 + [0.01] * 3 + [1e-5] * 3 + [1e-6] * 3 + [1e-4, 1e-4, 1e-4, 1e-4] * 4)
        du = np.array([10.0] * 3 + [1.0] * 3)
        z0, u0 = np.zeros(NZ), np.zeros(NU)
        A = np.zeros((NZ, NZ))
        B = np.zeros((NZ, NU))
        for j in range(NZ):
            e = np.zeros(NZ)
            e[j] = dz[j]
            A[:, j] = (self.f(z0 + e, u0) - self.f(z0 - e, u0)) / (2 * dz[j])
        for j in range(NU):
            e = np.zeros(NU)
            e[j] = du[j]
            B[:, j] = (self.f(z0, u0 + e) - self.f(z0, u0 - e)) / (2 * du[j])
        return A, B

    def propagate(self, z: np.ndarray, u: np.ndarray, h_s: float, n: int = 8) -> np.ndarray:
        """The nonlinear flow: the perturbation after h_s under u held (DKE's integrator)."""
        dyn, F = self.dyn, self.F
        F[dyn.F_FC : dyn.F_FC + 3] = (self.op.thrust_N + u[0], u[1], u[2])
        F[dyn.F_TC : dyn.F_TC + 3] = u[3:6]
        x = self.full_state(z)
        t = self.t
        for _ in range(n):
            x = self.model.step(t, x, h_s / n)
            t += h_s / n
        return self.reduce(t, x)

    def reduce(self, t: float, x: np.ndarray) -> np.ndarray:
        """Perturbation coordinates of a DKE state at t, against the reference flown without
        perturbation from the same operating point."""
        z = np.zeros(NZ)
        rL, vL = self.site.inertial_to_site(t, x[0:3], x[3:6])
        z[IR : IR + 3], z[IV : IV + 3] = rL, vL
        z[ITH : ITH + 3] = frames.rotvec_from_quat(frames.qmul(frames.qconj(self.q0), x[6:10]))
        z[IW : IW + 3] = x[10:13]
        z[IS : IS + 16] = x[self.dyn.I_SLOSH : self.dyn.I_SLOSH + 16]
        return z


def slosh_modes(A: np.ndarray) -> list[dict]:
    """Frequencies [rad/s] and damping of the oscillatory modes that live mostly in the slosh states."""
    w, V = np.linalg.eig(A)
    out = []
    for k in range(len(w)):
        lam = w[k]
        if lam.imag <= 1e-9:
            continue
        v = np.abs(V[:, k])
        share = float(np.sum(v[IS : IS + 16] ** 2) / max(np.sum(v**2), 1e-300))
        if share < 0.5:
            continue
        wn = float(abs(lam))
        out.append({"frequency_radps": wn, "damping": float(-lam.real / wn), "slosh_share": share})
    out.sort(key=lambda d: d["frequency_radps"])
    # modes come in pairs of lateral axes with equal frequencies: keep distinct ones
    uniq = []
    for d in out:
        if not uniq or abs(d["frequency_radps"] - uniq[-1]["frequency_radps"]) > 1e-6 * d["frequency_radps"]:
            uniq.append(d)
    return uniq
