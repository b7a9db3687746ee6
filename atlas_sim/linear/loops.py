"""The descent's control loops as discrete linear systems, broken one at a time.

Purpose
    Around one operating point: the DKE plant (atlas_sim.linear.plant, 28 states with the
    slosh modes), the actuators (main-engine first-order lag, the RCS torque after its
    valve delay and the link latencies, all held over the command period: zero-order
    hold) and the flight software's control law with the gains of that phase:
    - the translational PID channels of atlas_gnc (vertical, east, north) give the thrust
      acceleration demand a = kp e + kd e' + ki integral(e) (the terminal descent's vertical
      channel is a rate loop: no position term);
    - the thrust magnitude follows F = m a_z / cos(tilt), the thrust axis
      x_ref = f / |f| (its perturbation is the demand projected normal to the axis);
    - the torque demand is the thrust-vector-control core's (atlas_gnc.tvc), whose
      Jacobians with respect to the attitude, the rate and the thrust axis are taken
      numerically from the production class.
    Each loop is broken at its own signal with every other loop closed (loop-at-a-time
    margins): ``vertical`` and the outer lateral loops ``lateral_<axis>_outer`` at their
    acceleration demands, ``roll`` and the inner lateral loops ``lateral_<axis>_inner`` at
    the torque demand about the body axis that tilts the thrust along that L axis.
Assumptions
    Perfect navigation (the loops see the true perturbation), RCS torque = torque demand
    (allocation and pulse-width modulation taken as linear, above the minimum impulse
    bit), the controller sampled at the command period (the actuator cycle), no
    reference-rate feed-forward in the perturbation.
Limitations
    Frozen time; saturations, the rate limit and the minimum impulse bit are not in the
    linear model (the nonlinear checks in tests/test_linear_nonlinear.py bound their
    effect). Delays that are not multiples of the period enter as Pade approximants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from atlas_core import frames
from atlas_sim.linear import plant as pl

PHASE_KEY = {"braking": "braking", "pitch_up": "pitchup", "approach": "approach", "terminal": "terminal"}
AXES_L = ("east", "north")
CHANNEL_L = {"vertical": 2, "east": 0, "north": 1}  # L index of each translational channel


@dataclass
class LoopSet:
    """The interconnection of one operating point, and the open loops it gives."""

    Phi: np.ndarray  # closed-over-nothing plant + actuators, discrete (n, n)
    Gam: np.ndarray  # (n, 4): inputs F_cmd [N], torque demand B (3) [N m]
    Ts: float
    Ka: np.ndarray  # (3, n): acceleration demand [z, e, n] from the state
    Ki: np.ndarray  # (3, 3): from the integrator states (they hold ki integral(e))
    Ie: np.ndarray  # (3, n): integrator input (ki e)
    gF: float  # thrust per vertical acceleration demand [N per m/s^2]
    Kt: np.ndarray  # (3, n): torque demand from the state
    KtA: np.ndarray  # (3, 3): torque demand from the acceleration demand (via x_ref)
    inner_axis: dict  # L axis -> body torque axis index (1 or 2)
    gains_zero: dict  # loop -> True when the phase has no feedback on it
    Kth: np.ndarray  # (3, 3): torque demand per attitude perturbation (the TVC core's)
    Cth: np.ndarray  # (3, n): the attitude perturbation dtheta_B from the state

    def closed_loop(self):
        """(A_cl, n): every loop closed, the state X = [plant and actuators; integrators]."""
        n, ni = self.Phi.shape[0], 3
        a_X = np.hstack([self.Ka, self.Ki])
        t_X = np.hstack([self.Kt, np.zeros((3, ni))]) + self.KtA @ a_X
        u_X = np.vstack([self.gF * a_X[0:1], t_X])
        A = np.zeros((n + ni, n + ni))
        A[:n, :] = np.hstack([self.Phi, np.zeros((n, ni))]) + self.Gam @ u_X
        A[n:, :] = np.hstack([self.Ie, np.eye(ni)])
        return A, n

    def reference_step(self, axis: int, step_rad: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, dtheta_B[axis]): the attitude's response to a step of the attitude reference
        about body axis ``axis`` (the TVC sees error = step - dtheta), every loop closed."""
        A, n = self.closed_loop()
        b = np.zeros(A.shape[0])
        b[:n] = self.Gam[:, 1:4] @ (-self.Kth[:, axis] * step_rad)
        c = np.hstack([self.Cth[axis], np.zeros(3)])
        x = np.zeros(A.shape[0])
        y = np.zeros(n_steps + 1)
        for k in range(n_steps):
            x = A @ x + b
            y[k + 1] = c @ x
        return np.arange(n_steps + 1) * self.Ts, y

    def open_loop(self, name: str):
        """The loop transfer L(z) of loop ``name`` (negative-feedback convention)."""
        sig, idx = _signal(name, self.inner_axis)
        n, ni = self.Phi.shape[0], 3
        N = n + ni
        # signals as linear maps of X = [x; xi] and the break input w
        a_X = np.hstack([self.Ka, self.Ki])  # (3, N)
        a_w = np.zeros((3, 1))
        v_X, v_w = None, None
        if sig == "a":
            v_X, v_w = a_X[idx : idx + 1].copy(), np.zeros((1, 1))
            a_X = a_X.copy()
            a_X[idx] = 0.0
            a_w[idx, 0] = 1.0
        t_X = np.hstack([self.Kt, np.zeros((3, ni))]) + self.KtA @ a_X
        t_w = self.KtA @ a_w
        if sig == "t":
            v_X, v_w = t_X[idx : idx + 1].copy(), t_w[idx : idx + 1].copy()
            t_X = t_X.copy()
            t_w = t_w.copy()
            t_X[idx] = 0.0
            t_w[idx] = 1.0
        u_X = np.vstack([self.gF * a_X[0:1], t_X])  # (4, N)
        u_w = np.vstack([self.gF * a_w[0:1], t_w])
        A = np.zeros((N, N))
        A[:n, :] = np.hstack([self.Phi, np.zeros((n, ni))]) + self.Gam @ u_X
        A[n:, :] = np.hstack([self.Ie, np.eye(ni)])
        Bw = np.zeros((N, 1))
        Bw[:n] = self.Gam @ u_w
        sys = ct.ss(A, Bw, v_X, v_w, self.Ts)
        return -sys


def _signal(name: str, inner_axis: dict):
    if name == "vertical":
        return "a", 0
    if name == "roll":
        return "t", 0
    for k, ax in enumerate(AXES_L):
        if name == f"lateral_{ax}_outer":
            return "a", 1 + k
        if name == f"lateral_{ax}_inner":
            return "t", inner_axis[ax]
    raise KeyError(name)


LOOPS = ("vertical", "roll", "lateral_east_inner", "lateral_east_outer", "lateral_north_inner", "lateral_north_outer")


def q_LB_of(plant: pl.DkePlant) -> np.ndarray:
    C_LI = plant.site.C_IL(plant.t).T
    return frames.dcm_to_quat(C_LI @ frames.dcm(plant.q0))


def tvc_jacobians(gnc_cfg, vehicle, phase_gains, q_LB, thrust_N, engines, com_B, J_B, side_L):
    """(K_theta, K_omega, K_xref) (3, 3) each: torque demand of atlas_gnc's thrust-vector-control
    core per attitude error, body rate and thrust-axis perturbation, by central differences."""
    from atlas_gnc.tvc import ThrustVectorControl

    tvc = ThrustVectorControl(math.radians(gnc_cfg.control.rate_max_dps), vehicle.engine_positions_B_m)
    x_ref0 = frames.dcm(q_LB)[:, 0]

    def torque(dth, dw, dx):
        tvc.reset(np.asarray(side_L, dtype=float))
        tvc.set_gains(phase_gains.attitude, phase_gains.roll)
        q = frames.qmul(q_LB, frames.quat_from_rotvec(np.asarray(dth, dtype=float)))
        x = x_ref0 + dx
        x = x / np.linalg.norm(x)
        tvc.set_state(q, np.asarray(dw, dtype=float), np.asarray(com_B, dtype=float), np.asarray(J_B, dtype=float))
        tvc.set_setpoint(x, thrust_N, engines)
        tvc.update(0.125)
        tvc.update(0.125)  # the reference rate of two equal references is zero
        return tvc.torque_B.copy() - tvc.torque_ff_B.copy()

    h = 1e-5
    K = []
    for which in range(3):
        M = np.zeros((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            args_p = [np.zeros(3), np.zeros(3), np.zeros(3)]
            args_m = [np.zeros(3), np.zeros(3), np.zeros(3)]
            args_p[which], args_m[which] = e, -e
            M[:, j] = (torque(*args_p) - torque(*args_m)) / (2 * h)
        K.append(M)
    return tuple(K)


def build(op: pl.OperatingPoint, scen, Ts: float, delays_s: dict, gnc_cfg) -> tuple[LoopSet, pl.DkePlant, np.ndarray]:
    """The LoopSet of an operating point; also the plant and its continuous A."""
    P = pl.DkePlant(op)
    A, B = P.jacobians()
    act = scen.module("act").params if hasattr(scen, "module") else {}
    tau_me = _act_param(act, ("main_engine", "buildup_tau_s"), 0.20)
    # continuous plant + ME lag state + Pade delays on the four inputs
    nz = pl.NZ
    Ac = np.zeros((nz + 1, nz + 1))
    Ac[:nz, :nz] = A
    Ac[:nz, nz] = B[:, 0]  # the lagged thrust acts along x_B
    Ac[nz, nz] = -1.0 / tau_me
    Bc = np.zeros((nz + 1, 4))
    Bc[nz, 0] = 1.0 / tau_me
    Bc[:nz, 1:4] = B[:, 3:6]
    Gc = ct.ss(Ac, Bc, np.eye(nz + 1), np.zeros((nz + 1, 4)))
    for k, key in enumerate(("me", "rcs", "rcs", "rcs")):
        d = delays_s.get(key, 0.0)
        if d > 0.0:
            num, den = ct.pade(d, 3)
            D = ct.ss(ct.tf(num, den))
            # delay on input k: prepend
            pre = ct.append(*[D if j == k else ct.ss([], [], [], [[1.0]]) for j in range(4)])
            Gc = Gc * pre
    Gd = ct.c2d(Gc, Ts, method="zoh")
    n = Gd.nstates
    # the outputs are the plant's states (z and the thrust lag) whatever the state order
    Cz = np.asarray(Gd.C)[: nz + 1]
    # controller
    phase_key = PHASE_KEY.get(op.phase, "terminal")
    gains = getattr(gnc_cfg.control, phase_key)
    from atlas_gnc.control import channel_gains

    G3 = channel_gains(gains)  # rows: vertical, east, north
    kp, kd, ki = G3[:, 0].copy(), G3[:, 1].copy(), G3[:, 2].copy()
    if op.phase == "terminal":
        kp[0] = 0.0
        ki[0] = 0.0
    Ka = np.zeros((3, n))
    Ie = np.zeros((3, n))
    for c, li in enumerate((CHANNEL_L["vertical"], CHANNEL_L["east"], CHANNEL_L["north"])):
        Ka[c] = -kp[c] * Cz[pl.IR + li] - kd[c] * Cz[pl.IV + li]
        Ie[c] = -ki[c] * Ts * Cz[pl.IR + li]
    q_LB = q_LB_of(P)
    C_LB = frames.dcm(q_LB)
    x_ref = C_LB[:, 0]
    tilt = math.acos(max(-1.0, min(1.0, x_ref[2])))
    gF = op.mass_kg / max(math.cos(tilt), 0.5)
    f_mag = op.thrust_N / op.mass_kg if op.thrust_N > 0 else 1.0
    Px = (np.eye(3) - np.outer(x_ref, x_ref)) / f_mag  # d x_ref per d f (L)
    PxA = Px[:, [CHANNEL_L["vertical"], CHANNEL_L["east"], CHANNEL_L["north"]]]
    from atlas_dke.massprops import I_C

    com = np.array(op.dke.ar.M[I_C : I_C + 3])
    engines = (
        tuple(i < op.engines_active for i in range(len(scen.vehicle.engine_positions_B_m)))
        if op.engines_active
        else (True,) * len(scen.vehicle.engine_positions_B_m)
    )
    side_L = C_LB[:, 1]
    Kth, Kw, Kx = tvc_jacobians(
        gnc_cfg, scen.vehicle, gains, q_LB, op.thrust_N, engines, com, op.inertia_B_kgm2, side_L
    )
    Kt = Kth @ Cz[pl.ITH : pl.ITH + 3] + Kw @ Cz[pl.IW : pl.IW + 3]
    KtA = Kx @ PxA
    # which body torque axis tilts the thrust along east / north: d x_B = C_LB (e_k x e_x)
    inner = {}
    for ax, li in (("east", 0), ("north", 1)):
        eff = [abs((C_LB @ np.cross(np.eye(3)[k], [1.0, 0.0, 0.0]))[li]) for k in (1, 2)]
        inner[ax] = 1 + int(np.argmax(eff))
    if inner["east"] == inner["north"]:
        inner["north"] = 3 - inner["east"]
    zero = {
        "vertical": kp[0] == 0.0 and kd[0] == 0.0,
        "lateral_east_outer": kp[1] == 0.0 and kd[1] == 0.0,
        "lateral_north_outer": kp[2] == 0.0 and kd[2] == 0.0,
        "roll": False,
        "lateral_east_inner": False,
        "lateral_north_inner": False,
    }
    ls = LoopSet(
        np.asarray(Gd.A),
        np.asarray(Gd.B),
        Ts,
        Ka,
        np.eye(3),
        Ie,
        gF,
        Kt,
        KtA,
        inner,
        zero,
        Kth,
        Cz[pl.ITH : pl.ITH + 3],
    )
    return ls, P, A


def _act_param(params, path, default):
    d = params
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return float(d)
