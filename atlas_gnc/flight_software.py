"""The flight software core: mode manager -> navigation -> guidance -> control -> command.

Purpose
    One object that the module adapter (module.py) feeds with plain arrays once per GNC
    step (8 Hz) and that returns the actuator commands (4 Hz), the telemetry and the
    events. It never reads a clock; time is the argument of ``step``.
Sequence per step (ATLAS executeGnc!): IMU mechanisation and measurement updates
(navigation.py, measurements.py), mass properties (massprops.py), the estimate in the
site frame, gates and diverts (modes.py), the phase guidance (guidance.py), the four
control channels and the attitude loop (control.py), then at command instants the
main-engine throttle and the RCS allocation (allocation.py) with minimum-impulse
quantisation.
Frames: navigation in I, braking guidance in M (curvilinear), approach and terminal in L.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from atlas_core.frames import (C_IM, G0_MPS2, OMEGA_MOON_RADPS, Site, dcm, dcm_to_quat, qconj, qmul,
                              qnormalize, quat_from_rotvec, rotvec_from_quat)

from atlas_gnc import guidance as gd
from atlas_gnc.allocation import FacetAllocator, linprog_alloc, simplex_bounded
from atlas_gnc.fastmath import cross3, norm3, qconj4, qdcm, qlog, qmul4, qunit
from atlas_gnc.control import AttitudeControl, Pid, reference_attitude, tilt_limit
from atlas_gnc.gravity import gravity_I
from atlas_gnc.massprops import MassEstimator
from atlas_gnc.measurements import Sensors
from atlas_gnc.modes import (APPROACH, BRAKING, MODE_NAMES, PITCHUP, TERMINAL, TOUCHDOWN, ModeManager)
from atlas_gnc.navigation import N, NX, IMAP, ISCALE, ITERR, NavFilter

MODE_BY_NAME = {"braking": BRAKING, "pitch_up": PITCHUP, "approach": APPROACH, "terminal": TERMINAL}


@dataclass
class Inputs:
    """Sensor data due at one GNC step (plain Python / numpy, from the adapter)."""

    imu: list = field(default_factory=list)          # (t_ns, dt_s, dtheta_B (3), dv_B (3))
    star: list = field(default_factory=list)         # (t_ns, q_IB, sigma_cross, sigma_about, boresight_B)
    craters: list = field(default_factory=list)      # (t_ns, los_C (3n), r_M (3n), sigma (n), q_BC, r_CB_B)
    vo: list = field(default_factory=list)           # (t_ns, t_key_ns, u_C, sigma, q_BC)
    hda: list = field(default_factory=list)          # (t_ns, index, r_target_L)
    alt: list = field(default_factory=list)          # (t_ns, name, range_m, sigma_m, boresight_B)
    doppler: list = field(default_factory=list)      # (t_ns, v_beam, beam_valid, beam_dir_B, sigma)
    lcns: list = field(default_factory=list)         # (t_ns, range, range_rate, r_sat_I, v_sat_I, s_r, s_rr)
    gauging: list = field(default_factory=list)      # (t_ns, per_tank (5), total, sigma)


@dataclass
class Outputs:
    me_on: tuple = (False, False, False)
    me_throttle: tuple = (0.5, 0.5, 0.5)
    rcs_on_time_s: np.ndarray = None
    events: list = field(default_factory=list)       # (t_ns, kind, detail dict)


class FlightSoftware:
    """Parameters: ``cfg`` (params.Params), ``vehicle``, ``site`` mapping, initial estimate
    (r_I, v_I, q_IB, omega_B) and its covariance diagonal, the start time and period."""

    def __init__(self, cfg, vehicle, site, est0, P0_diag, t0_ns: int, dt_s: float, rcs_geometry=None):
        self.cfg = cfg
        self.vehicle = vehicle
        self.dt = dt_s
        self.site = Site(float(site["lat_deg"]), float(site["lon_deg"]), float(site.get("height_m", 0.0)))
        self.R_site = float(np.linalg.norm(self.site.r_LM_M_m))
        self._C_LM = self.site.C_ML.T.copy()
        self._q_LM = dcm_to_quat(self._C_LM)
        r0, v0, q0, w0 = est0
        self.nav = NavFilter(cfg.nav, r0, v0, q0, P0_diag, t0_ns, dt_s)
        self.nav.omega_B = np.asarray(w0, dtype=float).copy()
        self.sensors = Sensors(cfg.nav, self.site.r_LM_M_m)
        self.mass = MassEstimator(vehicle, cfg.nav.mass_flow_sigma)
        self.modes = ModeManager(cfg.gates, cfg.divert, vehicle, MODE_BY_NAME.get(cfg.start_mode, BRAKING))
        self.t0_ns = t0_ns
        # vehicle knowledge
        self.F_eng = float(vehicle.engine_thrust_max_N)
        self.eng_pos = np.asarray(vehicle.engine_positions_B_m, dtype=float)
        self.n_eng = self.eng_pos.shape[0]
        self.F_rcs = float(vehicle.rcs_thrust_N)
        # RCS geometry: the vehicle description's nominal layout (atlas_core)
        if rcs_geometry is None:
            rcs_geometry = vehicle.rcs_layout()
        self.rcs_r, self.rcs_d = (np.asarray(a, dtype=float) for a in rcs_geometry)
        self.n_rcs = self.rcs_r.shape[0]
        self._alloc = None
        self._alloc_com = None
        self.rcs_carry = np.zeros(self.n_rcs)
        self.t_min_s = cfg.command.rcs_min_impulse_Ns / self.F_rcs
        # targets
        self.target_nominal_L = np.zeros(3)
        self.target_L = np.zeros(3)
        # control
        c = cfg.control
        self.att = AttitudeControl(math.radians(c.rate_max_dps))
        self.pid_z = Pid(c.braking.vertical)
        self.pid_e = Pid(c.braking.lateral)
        self.pid_n = Pid(c.braking.lateral)
        self._set_gains()
        # guidance state
        self.T_brake = None
        self.plan = None
        self.leg = 1
        self.x_ref_L = None               # thrust axis reference (unit, L)
        self.q_ref_prev = None
        r_L, v_L = self.site.inertial_to_site(t0_ns * 1e-9, self.nav.r, self.nav.v)
        vh = np.array([v_L[0], v_L[1], 0.0])
        if np.linalg.norm(vh) < 1.0:
            vh = np.array([-r_L[0], -r_L[1], 0.0])
        if np.linalg.norm(vh) < 1.0:
            vh = np.array([1.0, 0.0, 0.0])
        self.d_track_L = vh / np.linalg.norm(vh)
        self.side_L = np.cross(self.d_track_L, np.array([0.0, 0.0, 1.0]))
        if cfg.start_mode != "braking":
            # a start in a later phase keeps its roll: the side axis is the current +y_B
            self.side_L = (self.site.C_IL(t0_ns * 1e-9).T @ dcm(self.nav.q))[:, 1].copy()
        # commands
        self.thrust_cmd_N = 0.0
        self.me_on = tuple(False for _ in range(self.n_eng))
        self.me_thr = tuple(0.5 for _ in range(self.n_eng))
        self.tau_cmd_B = np.zeros(3)
        self.force_cmd_B = np.zeros(3)
        self.rcs_impulse_last = 0.0
        # telemetry quantities
        self.tel = {}
        self.t_go = 0.0
        self.ctrl_err = np.zeros(4)
        self.r_ref_L = np.zeros(3)
        self.v_ref_L = np.zeros(3)
        self.q_ref_L = np.array([1.0, 0.0, 0.0, 0.0])
        self.omega_ref_B = np.zeros(3)
        self.thrust_ff_B = np.zeros(3)
        self.torque_ff_B = np.zeros(3)
        self.rL = r_L
        self.vL = v_L
        self.qLB = np.array([1.0, 0.0, 0.0, 0.0])
        self._started = False
        self.timers = None                # dict stage -> ns when benchmarking (bench.py)
        self._t_upd = 0
        self._sat_thrust = False          # thrust / tilt commands saturated (anti-windup)
        self._sat_tilt = False
        self._agl = None
        self._agl_t = 0
        self._agl_src_t = -10**12
        self._agl_seen = {}

    # ------------------------------------------------------------------------------
    def _set_gains(self):
        c = self.cfg.control
        ph = {BRAKING: c.braking, PITCHUP: c.pitchup, APPROACH: c.approach, TERMINAL: c.terminal,
              TOUCHDOWN: c.terminal}.get(self.modes.mode, c.braking)
        self.pid_z.set_gains(ph.vertical)
        self.pid_e.set_gains(ph.lateral)
        self.pid_n.set_gains(ph.lateral)
        self.att.set_gains(ph.attitude, ph.roll)

    def _mode_event(self, t_ns, new_mode, out: Outputs, extra=None):
        old = self.modes.mode
        self.modes.enter(new_mode, t_ns * 1e-9)
        self._set_gains()
        self.pid_z.reset(); self.pid_e.reset(); self.pid_n.reset()
        detail = {"from": MODE_NAMES[old], "to": MODE_NAMES[new_mode], "t_s": t_ns * 1e-9,
                  "altitude_m": float(self.rL[2] - self.target_L[2]),
                  "r_BL_L_est_m": [float(x) for x in self.rL], "v_BL_L_est_mps": [float(x) for x in self.vL],
                  "engines": [bool(x) for x in self.modes.engines],
                  "mass_est_kg": float(self.mass.mass)}
        if extra:
            detail.update(extra)
        out.events.append((t_ns, "mode", detail))

    # ------------------------------------------------------------------------------
    def _navigate(self, t_ns: int, inp: Inputs):
        nav = self.nav
        for (ts, dt, dth, dv) in inp.imu:
            if ts <= nav.t_ns:
                continue
            nav.propagate(dth, dv, (ts - nav.t_ns) * 1e-9, ts)
        if nav.t_ns < t_ns:
            # no IMU sample: hold the last specific force and rate
            dt = (t_ns - nav.t_ns) * 1e-9
            nav.propagate(nav.omega_B * dt, nav.f_B * dt, dt, t_ns)
        tm = self.timers
        if tm is not None:
            ca = time.thread_time_ns()
        ph = self.modes.nav_phase
        use = self.cfg.nav.use
        sen = self.sensors
        if use.star_tracker[ph]:
            for m in inp.star:
                sen.star_tracker(nav, *m)
        if use.craters[ph]:
            for m in inp.craters:
                sen.craters(nav, *m)
        if use.vo[ph]:
            for m in inp.vo:
                sen.vo(nav, *m)
        for m in inp.alt:
            if getattr(use, m[1])[ph]:
                sen.altimeter(nav, m[1], m[0], m[2], m[3], m[4])
        if use.doppler[ph]:
            for m in inp.doppler:
                sen.doppler(nav, *m)
        if use.lcns[ph]:
            for m in inp.lcns:
                sen.lcns(nav, *m)
        for (ts, per_tank, total, sigma) in inp.gauging:
            self.mass.gauge(per_tank, total, sigma)
        if tm is not None:
            dt_upd = time.thread_time_ns() - ca
            tm["nav_updates"] = tm.get("nav_updates", 0) + dt_upd
            self._t_upd = dt_upd

    def _site_state(self, t_s: float):
        nav = self.nav
        C_MI = C_IM(t_s).T
        r_M = C_MI @ nav.r
        w = OMEGA_MOON_RADPS
        v_M = C_MI @ nav.v - np.array([-w * r_M[1], w * r_M[0], 0.0])
        C_LM = self._C_LM
        self.r_M, self.v_M = r_M, v_M
        self.rL = C_LM @ (r_M - self.site.r_LM_M_m)
        self.vL = C_LM @ v_M
        C_LI = C_LM @ C_MI
        self.C_LI = C_LI
        # q_LB = q_LM (x) q_MI (x) q_IB, q_MI a turn about z by -omega t
        h = 0.5 * OMEGA_MOON_RADPS * t_s
        self.qLB = qunit(qmul4(self._q_LM, qmul4((math.cos(h), 0.0, 0.0, -math.sin(h)), nav.q)))
        self.C_LB = qdcm(self.qLB)
        self.g_L = C_LI @ nav.g_I
        # body rate relative to L (L turns with the Moon)
        self.omega_B = nav.omega_B - w * nav.C_IB[2]

    # ------------------------------------------------------------------------------
    def _thrust_limits(self, engines):
        n = sum(1 for e in engines if e)
        c = self.cfg.command
        return n * self.F_eng * c.throttle_min, n * self.F_eng * c.throttle_max, n

    def _approach_plan(self, t_s, r0, v0, m, leg: int = 1):
        """Polynomial plan of an approach leg: 1 to the low gate LG, 2 from LG to S3."""
        g = self.cfg.gates
        Fmin, Fmax, _ = self._thrust_limits(self.modes.set_approach)
        tgt = self.target_L
        if leg == 1:
            d = tgt[:2] - r0[:2]
            dn = math.hypot(d[0], d[1])
            u = d / dn if dn > 1.0 else self.d_track_L[:2]
            back = min(g.lg_uprange_m, 0.5 * dn)
            rf = np.array([tgt[0] - u[0] * back, tgt[1] - u[1] * back, tgt[2] + g.lg_height_m + g.leg_height_m])
            vf = np.array([u[0] * g.lg_v_horizontal_mps, u[1] * g.lg_v_horizontal_mps, g.lg_v_vertical_mps])
            af = np.zeros(3)
            lim = self.cfg.guidance.approach_tilt_limit_deg
        else:
            rf = tgt + np.array([0.0, 0.0, g.s3_height_m + g.leg_height_m])
            vf = np.array([0.0, 0.0, -g.terminal_speed_mps])
            af = np.array([0.0, 0.0, g.approach_af_z_mps2])
            lim = self.cfg.divert.tilt_max_deg
        self.leg = leg
        if g.approach_duration_s > 0.0:
            return gd.PolyPlan(t_s, g.approach_duration_s, r0, v0, rf, vf, af)
        return gd.choose_duration(t_s, r0, v0, rf, vf, af, self.g_L, m, Fmin * 1.08, Fmax * 0.85,
                                  math.radians(lim), T_min=10.0)

    def _divert(self, t_ns, inp: Inputs, out: Outputs, m):
        t_s = t_ns * 1e-9
        for (ts, idx, r_new) in inp.hda:
            r_new = np.asarray(r_new, dtype=float)
            t_go = self.plan.t_go(t_s) if self.plan is not None else 0.0
            ok, why = self.modes.divert_admissible(int(idx), r_new, self.target_L, self.target_nominal_L, t_go)
            detail = {"divert_index": int(idx), "r_target_l_m": [float(x) for x in r_new],
                      "t_go_s": float(t_go)}
            if ok:
                # retarget from the current reference state with the remaining time to go
                r0, v0, _ = self.plan.at(t_s)
                shift = np.array([r_new[0] - self.target_L[0], r_new[1] - self.target_L[1], r_new[2] - self.target_L[2]])
                rf = self.plan.rf + shift
                new = gd.PolyPlan(t_s, t_go, r0, v0, rf, self.plan.vf, self.plan.af)
                Fmin, Fmax, _ = self._thrust_limits(self.modes.set_approach)
                fits, tilt, Fpk = gd.plan_ok(new, self.g_L, m, Fmin, Fmax * self.cfg.divert.thrust_margin,
                                              math.radians(self.cfg.divert.tilt_max_deg))
                detail.update({"tilt_max_deg": math.degrees(tilt), "thrust_max_N": Fpk})
                if fits:
                    self.plan = new
                    self.target_L = r_new.copy()
                    self.modes.divert_done(int(idx))
                else:
                    ok, why = False, "retargeted trajectory breaks the thrust or tilt limit"
            detail["accepted"] = bool(ok)
            if not ok:
                detail["reason"] = why
                self.modes.divert_taken.add(int(idx))
            out.events.append((t_ns, "divert", detail))

    # ------------------------------------------------------------------------------
    def step(self, t_ns: int, inp: Inputs, command_due: bool) -> Outputs:
        out = Outputs()
        t_s = t_ns * 1e-9
        tm = self.timers
        if tm is not None:
            c0 = time.thread_time_ns()
        self._navigate(t_ns, inp)
        self._site_state(t_s)
        if tm is not None:
            c1 = time.thread_time_ns()
            tm["navigation"] = tm.get("navigation", 0) + c1 - c0 - self._t_upd
            self._t_upd = 0
        m, com, J = self.mass.properties()
        modes = self.modes
        g = self.cfg.gates
        if not self._started:
            self._started = True
            out.events.append((t_ns, "mode", {"from": "coast", "to": MODE_NAMES[modes.mode], "t_s": t_s,
                                              "engines": [bool(x) for x in modes.engines]}))
            if modes.mode in (APPROACH, PITCHUP):
                h = self.rL[2] - self.target_L[2]
                self.plan = self._approach_plan(t_s, self.rL, self.vL, m,
                                                leg=1 if h > g.lg_height_m + 50.0 else 2)
            self.x_ref_L = self.C_LB[:, 0].copy()
        # ---------------- gates
        foot_h = self._foot_height(t_ns) - g.leg_height_m
        pitch_err = 0.0
        if modes.mode == PITCHUP and self.plan is not None:
            f_des = self._approach_accel(t_s, m, update_pid=False) - self.g_L
            pitch_err = math.acos(max(-1.0, min(1.0, float(f_des @ self.x_ref_L) / norm3(f_des))))
        tgo_plan = self.plan.t_go(t_s) if self.plan is not None else math.inf
        if modes.mode == APPROACH and self.leg == 1 and tgo_plan < g.approach_tgo_min_s:
            # low gate LG: second approach leg, to S3 above the target
            self.plan = self._approach_plan(t_s, self.rL, self.vL, m, leg=2)
            tgo_plan = self.plan.t_go(t_s)
            out.events.append((t_ns, "mode", {"from": "approach", "to": "approach", "gate": "LG", "t_s": t_s,
                                              "altitude_m": float(self.rL[2] - self.target_L[2]),
                                              "t_go_plan_s": float(self.plan.T)}))
        nxt = modes.transition(t_s, self.T_brake if self.T_brake is not None else math.inf, pitch_err,
                               tgo_plan if (modes.mode != APPROACH or self.leg == 2) else math.inf, foot_h)
        if nxt is not None:
            if nxt == PITCHUP:
                self.plan = self._approach_plan(t_s, self.rL, self.vL, m)
            elif nxt == APPROACH:
                self.plan = self._approach_plan(t_s, self.rL, self.vL, m)
            self._mode_event(t_ns, nxt, out, {"t_go_plan_s": float(self.plan.T) if self.plan is not None else 0.0})
        if inp.hda:
            self._divert(t_ns, inp, out, m)
        # ---------------- guidance + control
        mode = modes.mode
        engines = modes.engines
        Fmin, Fmax, n_on = self._thrust_limits(engines)
        tilt_max = math.radians(self.cfg.guidance.tilt_max_deg)
        if mode == BRAKING:
            r_M, v_M = self.r_M, self.v_M
            r_T_M = self.site.r_LM_M_m + self.site.C_ML @ self.target_L
            a_max = Fmax * self.cfg.guidance.throttle_margin / m
            a_M, self.T_brake = gd.braking_guidance(
                r_M, v_M, r_T_M, g.s1_downrange_m, g.s1_altitude_m, g.s1_v_horizontal_mps,
                g.s1_v_vertical_mps, self.R_site, 4902.800066e9, a_max, self.T_brake)
            f_L = self.site.C_ML.T @ a_M
            self.t_go = self.T_brake
            nf = norm3(f_L)
            F = min(max(m * nf, Fmin), Fmax)
            x_ref = f_L / nf
            self.r_ref_L, self.v_ref_L = self.rL.copy(), self.vL.copy()
            self.ctrl_err[:] = 0.0
        elif mode in (PITCHUP, APPROACH):
            f_raw = self._approach_accel(t_s, m, update_pid=True) - self.g_L
            f_L = tilt_limit(f_raw, math.radians(self.cfg.guidance.approach_tilt_limit_deg))
            self._sat_tilt = bool(f_L[0] != f_raw[0] or f_L[1] != f_raw[1])
            self.t_go = self.plan.t_go(t_s)
            x_des = f_L / norm3(f_L)
            if mode == PITCHUP:
                x_ref = self._slew(self.x_ref_L, x_des, math.radians(g.pitchup_rate_dps) * self.dt)
            else:
                x_ref = x_des
            F = self._vertical_thrust(f_L, m, Fmin, Fmax)
        elif mode == TERMINAL:
            f_raw = self._terminal_accel(m) - self.g_L
            f_L = tilt_limit(f_raw, tilt_max)
            self._sat_tilt = bool(f_L[0] != f_raw[0] or f_L[1] != f_raw[1])
            self.t_go = max(foot_h, 0.0) / max(g.terminal_speed_mps, 1e-3)
            x_ref = f_L / norm3(f_L)
            F = self._vertical_thrust(f_L, m, Fmin, Fmax)
        else:  # touchdown: engines off, hold attitude upright
            f_L = np.array([0.0, 0.0, 1.0])
            x_ref = f_L
            F = 0.0
            self.t_go = 0.0
        self.x_ref_L = x_ref
        q_ref = reference_attitude(x_ref, self.side_L)
        if self.q_ref_prev is not None:
            w_ref = qlog(qmul4(qconj4(self.q_ref_prev), q_ref)) / self.dt
            nw = norm3(w_ref)
            if nw > self.att.rate_max:
                w_ref *= self.att.rate_max / nw
            w_ref = 0.5 * (w_ref + self.omega_ref_B)          # light smoothing of the difference
        else:
            w_ref = np.zeros(3)
        self.q_ref_prev = q_ref
        self.q_ref_L = q_ref
        self.omega_ref_B = w_ref
        # engine offset torque feed-forward (thrust along x_B at each active engine)
        ty = tz = 0.0
        if n_on and F > 0.0:
            Fi = F / n_on
            cy, cz = float(com[1]), float(com[2])
            for i in range(self.n_eng):
                if engines[i]:
                    # lever x (Fi e_x) = (0, lever_z Fi, -lever_y Fi)
                    ty += (self.eng_pos[i, 2] - cz) * Fi
                    tz -= (self.eng_pos[i, 1] - cy) * Fi
        self.torque_ff_B = np.array([0.0, -ty, -tz])
        self.thrust_ff_B = np.array([F, 0.0, 0.0])
        tau, th_err = self.att.torque(self.qLB, q_ref, self.omega_B, w_ref, J, self.torque_ff_B)
        self.ctrl_err[1] = th_err[0]
        self.tau_cmd_B = tau
        self.thrust_cmd_N = F
        # mass flow of the commanded thrust
        self.mass.propagate(F if n_on else 0.0, self.rcs_impulse_last * 0.5, self.dt)
        if tm is not None:
            c2 = time.thread_time_ns()
            tm["modes_guidance_control"] = tm.get("modes_guidance_control", 0) + c2 - c1
        # ---------------- command
        if command_due:
            if mode == TOUCHDOWN or n_on == 0:
                self.me_on = tuple(False for _ in range(self.n_eng))
                self.me_thr = tuple(0.5 for _ in range(self.n_eng))
            else:
                thr = min(max(F / (n_on * self.F_eng), self.cfg.command.throttle_min), self.cfg.command.throttle_max)
                self.me_on = tuple(bool(e) for e in engines)
                self.me_thr = tuple(thr if e else self.cfg.command.throttle_min for e in engines)
            out.rcs_on_time_s = self._rcs(tau, com)
        out.me_on, out.me_throttle = self.me_on, self.me_thr
        if tm is not None:
            tm["command_allocation"] = tm.get("command_allocation", 0) + time.thread_time_ns() - c2
        return out

    # ------------------------------------------------------------------------------
    def _foot_height(self, t_ns: int) -> float:
        """Height of the body origin above the terrain: an alpha filter on the altimeter
        heights (laser first) propagated with the estimated vertical speed; the navigation
        height above the site when no altimeter is recent."""
        vz = float(self.vL[2])
        nav_h = float(self.rL[2] - self.target_L[2])
        if self._agl is None:
            self._agl, self._agl_t = nav_h, t_ns
        else:
            self._agl += vz * (t_ns - self._agl_t) * 1e-9
            self._agl_t = t_ns
        used = False
        for name in ("laser_altimeter", "radar_altimeter"):
            m = self.sensors.last_agl.get(name)
            if m is not None and m[0] > self._agl_seen.get(name, -1) and not used:
                self._agl_seen[name] = m[0]
                meas_now = m[1] + vz * (t_ns - m[0]) * 1e-9
                k = 0.3 if name == "laser_altimeter" else 0.1
                self._agl += k * (meas_now - self._agl)
                self._agl_src_t = t_ns
                used = True
        if t_ns - self._agl_src_t > 2_000_000_000:
            self._agl = nav_h                      # no recent altimeter: the navigation height
        return self._agl

    def _approach_accel(self, t_s, m, update_pid: bool):
        r_ref, v_ref, a_ref = self.plan.at(t_s)
        self.r_ref_L, self.v_ref_L = r_ref, v_ref
        e = r_ref - self.rL
        ed = v_ref - self.vL
        if update_pid:
            # anti-windup: integrators frozen while the thrust (vertical) or the tilt
            # (lateral) command saturated at the previous step, and clamped
            az = self.pid_z.update(e[2], ed[2], self.dt, self._sat_thrust)
            ae = self.pid_e.update(e[0], ed[0], self.dt, self._sat_tilt)
            an = self.pid_n.update(e[1], ed[1], self.dt, self._sat_tilt)
            self.ctrl_err[0] = ed[2]
            self.ctrl_err[2] = e[0]
            self.ctrl_err[3] = e[1]
        else:
            az = self.pid_z.kp * e[2] + self.pid_z.kd * ed[2] + self.pid_z.i
            ae = self.pid_e.kp * e[0] + self.pid_e.kd * ed[0] + self.pid_e.i
            an = self.pid_n.kp * e[1] + self.pid_n.kd * ed[1] + self.pid_n.i
        return a_ref + np.array([ae, an, az])

    def _terminal_accel(self, m):
        g = self.cfg.gates
        r_ref, v_ref, a_ref = gd.terminal_reference(self.rL, self.target_L, g.terminal_speed_mps, g.leg_height_m)
        self.r_ref_L, self.v_ref_L = r_ref, v_ref
        e = r_ref - self.rL
        ed = v_ref - self.vL
        az = self.pid_z.update(0.0, ed[2], self.dt, self._sat_thrust)
        ae = self.pid_e.update(e[0], ed[0], self.dt, self._sat_tilt)
        an = self.pid_n.update(e[1], ed[1], self.dt, self._sat_tilt)
        self.ctrl_err[:] = (ed[2], self.ctrl_err[1], e[0], e[1])
        return a_ref + np.array([ae, an, az])

    def _vertical_thrust(self, f_L, m, Fmin, Fmax):
        """Thrust magnitude: the vertical channel sets the vertical component along the real axis."""
        xz = float(self.C_LB[2, 0])
        F = m * float(f_L[2]) / max(xz, 0.5)
        self._sat_thrust = F < Fmin or F > Fmax
        return min(max(F, Fmin), Fmax)

    @staticmethod
    def _slew(x_from, x_to, max_angle):
        c = max(-1.0, min(1.0, float(x_from @ x_to)))
        ang = math.acos(c)
        if ang <= max_angle or ang < 1e-9:
            return x_to.copy()
        axis = cross3(x_from, x_to)
        axis /= norm3(axis)
        return (x_from * math.cos(max_angle) + cross3(axis, x_from) * math.sin(max_angle)
                + axis * float(axis @ x_from) * (1.0 - math.cos(max_angle)))

    # ------------------------------------------------------------------------------
    def _rcs(self, tau_B, com):
        c = self.cfg.command
        if self._alloc is None or np.linalg.norm(com - self._alloc_com) > 0.05:
            from atlas_core.rcs_geometry import force_torque_matrix
            B = force_torque_matrix(self.rcs_r, self.rcs_d, com)
            if not c.rcs_force_demand:
                B = B[3:]
            self._B = B
            self._alloc = FacetAllocator(B, self.F_rcs) if c.allocator == "facet" else None
            self._alloc_com = com.copy()
        d = np.concatenate([self.force_cmd_B, tau_B]) if c.rcs_force_demand else np.asarray(tau_B)
        if c.allocator == "facet":
            u, _ = self._alloc.solve(d)
        elif c.allocator == "simplex":
            u, _ = simplex_bounded(self._B, d, self.F_rcs)
        else:
            u, _ = linprog_alloc(self._B, d, self.F_rcs)
        cyc = c.rcs_cycle_s
        t_on = u / self.F_rcs * cyc + self.rcs_carry
        fire = t_on >= self.t_min_s
        on = np.where(fire, np.minimum(t_on, cyc), 0.0)
        self.rcs_carry = np.where(fire, 0.0, t_on)
        self.rcs_impulse_last = float(on.sum()) * self.F_rcs
        return on
