"""Phase guidance: one object per descent phase behind one interface.

Purpose
    Each phase turns the estimate in L into the setpoint of the thrust-vector control:
    the thrust acceleration f_L, the thrust axis x_ref and magnitude F, the reference
    position and velocity, the time to go and the channel errors (telemetry). The
    interface (``PhaseGuidance``) is ``enter(g, t_s)``, called when the phase starts,
    and ``update(g, t_s)``, once per GNC step; ``g`` is the ``GuidanceState`` the phases
    share (estimate buffer, target, plan, mass, thrust limits, setpoint buffer).

Phases (guidance.py for the laws)
    - ``Braking``: fixed-thrust E-guidance to the high gate S1 in the curvilinear frame;
    - ``PitchUp``: the approach plan's thrust direction, reached at a slew-rate limit;
    - ``Approach``: quartic legs to the low gate LG and to S3 tracked by the PID
      channels; retargeted by HDA diverts;
    - ``Terminal``: constant descent speed above the target, horizontal velocity nulled;
    - ``Touchdown``: engines off, upright.
Each per-step update is one kernel call (``braking_step`` or ``track_step``).
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel

from atlas_gnc import guidance as gd
from atlas_gnc.control import channel_gains, pid_output, pid_update, slew_towards, tilt_limit
from atlas_gnc.modes import APPROACH, BRAKING, PITCHUP, TERMINAL, TOUCHDOWN
from atlas_gnc.site_frame import SCLB, SGL, SRL, SRM, SVL, SVM

# setpoint buffer layout
PFL, PXR, PRR, PVR, PERR, PF, PTGO, PSATF, PSATT = 0, 3, 6, 9, 12, 16, 17, 18, 19
NSP = 20


@kernel
def braking_step(sL, r_T_M, C_LM, gate, R_site, mu, m, F_min, F_max, margin, sp, wk):
    """Braking setpoint into sp: E-guidance acceleration, thrust saturated to the limits.
    gate (4,): S1 ground distance [m], altitude [m], horizontal and vertical speed [m/s]."""
    a_M = wk[0:3]
    T = gd.braking_accel(
        sL[SRM : SRM + 3],
        sL[SVM : SVM + 3],
        r_T_M,
        gate[0],
        gate[1],
        gate[2],
        gate[3],
        R_site,
        mu,
        F_max * margin / m,
        wk[3:12].reshape((3, 3)),
        a_M,
    )
    nf = 0.0
    for i in range(3):
        f = C_LM[i, 0] * a_M[0] + C_LM[i, 1] * a_M[1] + C_LM[i, 2] * a_M[2]
        sp[PFL + i] = f
        nf += f * f
    nf = math.sqrt(nf)
    for i in range(3):
        sp[PXR + i] = sp[PFL + i] / nf
        sp[PRR + i] = sL[SRL + i]
        sp[PVR + i] = sL[SVL + i]
    for i in range(4):
        sp[PERR + i] = 0.0
    sp[PF] = min(max(m * nf, F_min), F_max)
    sp[PTGO] = T
    return T


@kernel
def track_step(kind, coef, tau, target_L, speed, sL, gains, integ, dt, tilt_max, m, F_min, F_max, slew_max, sp, wk):
    """Setpoint of a tracking phase into sp.

    kind 0: the plan (coef, at tau) tracked by the PID channels; 1: the same with the
    thrust axis slewed from the previous one by at most slew_max [rad]; 2: terminal
    descent (constant speed above target_L, the vertical channel a rate loop).
    """
    ref = wk[0:9].reshape((3, 3))
    if kind == 2:
        ref[0, 0], ref[0, 1], ref[0, 2] = target_L[0], target_L[1], sL[SRL + 2]
        ref[1, 0], ref[1, 1], ref[1, 2] = 0.0, 0.0, -speed
        ref[2, 0], ref[2, 1], ref[2, 2] = 0.0, 0.0, 0.0
    else:
        gd.plan_eval(coef, tau, ref)
    e0, e1, e2 = ref[0, 0] - sL[SRL], ref[0, 1] - sL[SRL + 1], ref[0, 2] - sL[SRL + 2]
    d0, d1, d2 = ref[1, 0] - sL[SVL], ref[1, 1] - sL[SVL + 1], ref[1, 2] - sL[SVL + 2]
    sat_f = sp[PSATF] > 0.0
    sat_t = sp[PSATT] > 0.0
    # anti-windup: integrators frozen while the thrust (vertical) or the tilt (lateral)
    # command saturated at the previous step, and clamped
    az = pid_update(gains, integ, 0, 0.0 if kind == 2 else e2, d2, dt, sat_f)
    ae = pid_update(gains, integ, 1, e0, d0, dt, sat_t)
    an = pid_update(gains, integ, 2, e1, d1, dt, sat_t)
    sp[PERR] = d2
    sp[PERR + 2] = e0
    sp[PERR + 3] = e1
    for i in range(3):
        sp[PRR + i] = ref[0, i]
        sp[PVR + i] = ref[1, i]
    fr = wk[9:12]
    fr[0] = ref[2, 0] + ae - sL[SGL]
    fr[1] = ref[2, 1] + an - sL[SGL + 1]
    fr[2] = ref[2, 2] + az - sL[SGL + 2]
    f = sp[PFL : PFL + 3]
    sp[PSATT] = 1.0 if tilt_limit(fr, tilt_max, f) else 0.0
    nf = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    xd = wk[12:15]
    for i in range(3):
        xd[i] = f[i] / nf
    x = sp[PXR : PXR + 3]
    if kind == 1:
        xp = wk[15:18]
        xp[0], xp[1], xp[2] = x[0], x[1], x[2]
        slew_towards(xp, xd, slew_max, x)
    else:
        x[0], x[1], x[2] = xd[0], xd[1], xd[2]
    # thrust magnitude: the vertical channel sets the vertical component along the real axis
    F = m * f[2] / max(sL[SCLB + 6], 0.5)
    sp[PSATF] = 1.0 if (F < F_min or F > F_max) else 0.0
    sp[PF] = min(max(F, F_min), F_max)


@kernel
def plan_pitch_error(coef, tau, sL, gains, integ, x_ref, wk):
    """Angle [rad] between the plan's thrust demand (PID outputs not integrated) and x_ref."""
    ref = wk[0:9].reshape((3, 3))
    gd.plan_eval(coef, tau, ref)
    e = (ref[0, 0] - sL[SRL], ref[0, 1] - sL[SRL + 1], ref[0, 2] - sL[SRL + 2])
    d = (ref[1, 0] - sL[SVL], ref[1, 1] - sL[SVL + 1], ref[1, 2] - sL[SVL + 2])
    f0 = ref[2, 0] + pid_output(gains, integ, 1, e[0], d[0]) - sL[SGL]
    f1 = ref[2, 1] + pid_output(gains, integ, 2, e[1], d[1]) - sL[SGL + 1]
    f2 = ref[2, 2] + pid_output(gains, integ, 0, e[2], d[2]) - sL[SGL + 2]
    n = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    c = (f0 * x_ref[0] + f1 * x_ref[1] + f2 * x_ref[2]) / n
    return math.acos(max(-1.0, min(1.0, c)))


class GuidanceState:
    """What the phases share: the estimate in L (``sL``, site_frame layout), the targets,
    the approach plan, mass and thrust limits of the step, and the setpoint ``sp``."""

    def __init__(self, cfg, site, dt_s: float, F_engine_N: float):
        self.cfg = cfg
        self.dt = dt_s
        self.site = site
        self.C_LM = np.ascontiguousarray(site.C_ML.T)
        self.R_site = float(np.linalg.norm(site.r_LM_M_m))
        self.F_engine = F_engine_N
        self.sL = np.zeros(31)
        self.sp = np.zeros(NSP)
        self.wk = np.zeros(32)
        self.target_nominal_L = np.zeros(3)
        self.target_L = np.zeros(3)
        self.d_track_L = np.array([1.0, 0.0, 0.0])
        self.plan = None
        self.leg = 1
        self.mass = 0.0
        self.F_min = self.F_max = 0.0
        self.T_brake = math.inf
        self.foot_height = 0.0

    def reset(self) -> None:
        self.sp[:] = 0.0
        self.sp[PXR] = 1.0
        self.target_L[:] = self.target_nominal_L
        self.plan = None
        self.leg = 1
        self.T_brake = math.inf

    def thrust_limits(self, engines) -> tuple[float, float]:
        n = sum(1 for e in engines if e)
        c = self.cfg.command
        return n * self.F_engine * c.throttle_min, n * self.F_engine * c.throttle_max

    @property
    def r_L(self) -> np.ndarray:
        return self.sL[SRL : SRL + 3]

    @property
    def v_L(self) -> np.ndarray:
        return self.sL[SVL : SVL + 3]

    @property
    def g_L(self) -> np.ndarray:
        return self.sL[SGL : SGL + 3]

    @property
    def x_ref_L(self) -> np.ndarray:
        return self.sp[PXR : PXR + 3]

    @property
    def t_go(self) -> float:
        return float(self.sp[PTGO])


class PhaseGuidance:
    """The interface of a phase. ``gains`` (params.PhaseGains) also set the attitude loop."""

    mode = -1

    def __init__(self, gains):
        self.gains = gains
        self.pid = channel_gains(gains)
        self.integ = np.zeros(3)

    def enter(self, g: GuidanceState, t_s: float) -> None:
        self.integ[:] = 0.0

    def update(self, g: GuidanceState, t_s: float) -> None:
        raise NotImplementedError


class Braking(PhaseGuidance):
    mode = BRAKING

    def __init__(self, gains, cfg, mu: float):
        super().__init__(gains)
        gt = cfg.gates
        self.gate = np.array([gt.s1_downrange_m, gt.s1_altitude_m, gt.s1_v_horizontal_mps, gt.s1_v_vertical_mps])
        self.margin = cfg.guidance.throttle_margin
        self.mu = mu
        self.r_T_M = np.zeros(3)

    def enter(self, g, t_s):
        super().enter(g, t_s)
        self.r_T_M[:] = g.site.r_LM_M_m + g.site.C_ML @ g.target_L

    def update(self, g, t_s):
        g.T_brake = braking_step(
            g.sL, self.r_T_M, g.C_LM, self.gate, g.R_site, self.mu, g.mass, g.F_min, g.F_max, self.margin, g.sp, g.wk
        )


class _Tracking(PhaseGuidance):
    kind = 0

    def __init__(self, gains, tilt_max_rad: float, slew_rate_rad: float = 0.0):
        super().__init__(gains)
        self.tilt_max = tilt_max_rad
        self.slew_rate = slew_rate_rad
        self._zero = np.zeros((5, 3))

    def update(self, g, t_s):
        p = g.plan
        tau = min(max(t_s - p.t0, 0.0), p.T)
        track_step(
            self.kind,
            p.coef,
            tau,
            g.target_L,
            0.0,
            g.sL,
            self.pid,
            self.integ,
            g.dt,
            self.tilt_max,
            g.mass,
            g.F_min,
            g.F_max,
            self.slew_rate * g.dt,
            g.sp,
            g.wk,
        )
        g.sp[PTGO] = p.t_go(t_s)

    def pitch_error(self, g, t_s) -> float:
        """Angle between the plan's thrust demand now and the current thrust axis [rad]."""
        p = g.plan
        tau = min(max(t_s - p.t0, 0.0), p.T)
        return plan_pitch_error(p.coef, tau, g.sL, self.pid, self.integ, g.x_ref_L, g.wk)


class PitchUp(_Tracking):
    mode = PITCHUP
    kind = 1


class Approach(_Tracking):
    mode = APPROACH
    kind = 0


class Terminal(_Tracking):
    mode = TERMINAL
    kind = 2

    def __init__(self, gains, tilt_max_rad: float, speed_mps: float):
        super().__init__(gains, tilt_max_rad)
        self.speed = speed_mps

    def update(self, g, t_s):
        track_step(
            2,
            self._zero,
            0.0,
            g.target_L,
            self.speed,
            g.sL,
            self.pid,
            self.integ,
            g.dt,
            self.tilt_max,
            g.mass,
            g.F_min,
            g.F_max,
            0.0,
            g.sp,
            g.wk,
        )
        g.sp[PTGO] = max(g.foot_height, 0.0) / max(self.speed, 1e-3)


class Touchdown(PhaseGuidance):
    mode = TOUCHDOWN

    def update(self, g, t_s):
        sp = g.sp
        sp[PFL : PFL + 3] = (0.0, 0.0, 1.0)
        sp[PXR : PXR + 3] = (0.0, 0.0, 1.0)
        sp[PF] = 0.0
        sp[PTGO] = 0.0


def build_phases(cfg, mu: float) -> dict[int, PhaseGuidance]:
    """The phase objects of the descent, by mode (modes.py)."""
    c, gt = cfg.control, cfg.gates
    approach_tilt = math.radians(cfg.guidance.approach_tilt_limit_deg)
    return {
        BRAKING: Braking(c.braking, cfg, mu),
        PITCHUP: PitchUp(c.pitchup, approach_tilt, math.radians(gt.pitchup_rate_dps)),
        APPROACH: Approach(c.approach, approach_tilt),
        TERMINAL: Terminal(c.terminal, math.radians(cfg.guidance.tilt_max_deg), gt.terminal_speed_mps),
        TOUCHDOWN: Touchdown(c.terminal),
    }
