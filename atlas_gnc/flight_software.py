"""The flight software core: navigation -> modes -> phase guidance -> thrust-vector control -> command.

Purpose
    One object that the module adapter (module.py) feeds once per GNC step (8 Hz) with
    the typed sensor samples of that step (samples.SensorFrame) and that returns the
    actuator commands (at the command instants), the events, and a Telemetry record.
    It never reads a clock; time is the argument of ``step``. ``reset()`` restarts it
    from an initial estimate.
Sequence per step (ATLAS executeGnc!): IMU mechanisation and measurement updates
(navigation.py, measurements.py), mass properties (massprops.py), the estimate in the
site frame (site_frame.py), gates and diverts (modes.py), the phase guidance
(phases.py), the thrust-vector control (tvc.py), then at command instants the
main-engine throttle and the RCS allocation with minimum-impulse quantisation
(command.py). Each stage is one or a few kernel calls on preallocated buffers. The
main-engine FDIR (fdir.py) tests the step's IMU samples against the commanded thrust and,
at an engine out, takes the engine out of the engine sets (or ends the run with an abort);
in braking, the site is then moved downrange as far as the thrust left needs (retarget.py:
land long) or the run aborts when the propellant cannot do it.
Frames: navigation in I, braking guidance in M (curvilinear), approach and terminal in L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from atlas_core.frames import MU_MOON_M3PS2, OMEGA_MOON_RADPS, Site, dcm, dcm_to_quat, quat_from_rotvec

from atlas_gnc import guidance as gd
from atlas_gnc.command import RcsCommand
from atlas_gnc.fdir import EngineFdir, landing_check
from atlas_gnc.massprops import MassEstimator
from atlas_gnc.measurements import Sensors
from atlas_gnc.modes import APPROACH, BRAKING, MODE_NAMES, PITCHUP, TERMINAL, TOUCHDOWN, ModeManager
from atlas_gnc.navigation import XW, NavFilter
from atlas_gnc.rcs_fdir import RcsFdir
from atlas_gnc.phases import PERR, PF, PRR, PVR, PXR, GuidanceState, build_phases
from atlas_gnc.retarget import PALT, PT, PVH, BrakingReplan
from atlas_gnc.samples import SENSOR_NAMES, SensorFrame
from atlas_gnc.site_frame import SCLB, SQLB, SRL, SRM, SVL, SVM, SWB, site_state
from atlas_gnc.tvc import ThrustVectorControl

MODE_BY_NAME = {"braking": BRAKING, "pitch_up": PITCHUP, "approach": APPROACH, "terminal": TERMINAL}


@dataclass(slots=True)
class Telemetry:
    """What the flight software reports at a step (GncTelemetry's content).

    One record per FlightSoftware, refilled by every step: the arrays are views of the
    core's buffers, valid until the next step (copy what you keep).
    """

    mode: int = 0
    mode_name: str = "coast"
    engines_active: int = 0
    r_BL_L_est_m: np.ndarray = None
    v_BL_L_est_mps: np.ndarray = None
    q_LB_est: np.ndarray = None
    r_BI_I_est_m: np.ndarray = None
    v_BI_I_est_mps: np.ndarray = None
    q_IB_est: np.ndarray = None
    mass_est_kg: float = 0.0
    P: np.ndarray = None  # (31, 31) error-state covariance
    cov_diag: np.ndarray = None  # (31,) its diagonal
    r_ref_L_m: np.ndarray = None
    v_ref_L_mps: np.ndarray = None
    q_LB_ref: np.ndarray = None
    omega_ref_B_radps: np.ndarray = None
    thrust_ff_B_N: np.ndarray = None
    torque_ff_B_Nm: np.ndarray = None
    r_target_L_m: np.ndarray = None
    t_go_s: float = 0.0
    control_error: np.ndarray = None  # vertical [m/s], roll [rad], lateral y [m], z [m]
    accepted: np.ndarray = None  # per sensor (samples.SENSOR_NAMES), cumulative
    rejected: np.ndarray = None
    diverts_done: int = 0
    sensor_names: tuple = SENSOR_NAMES


@dataclass(slots=True)
class Outputs:
    """The commands of a step (the last commanded ones between command instants)."""

    me_on: tuple = (False, False, False)
    me_throttle: tuple = (0.5, 0.5, 0.5)
    rcs_on_time_s: np.ndarray = None  # (24,) [s], None when no command was due
    events: list = field(default_factory=list)  # (t_ns, kind, detail dict)
    telemetry: Telemetry = None
    outcome: str = ""  # non-empty: the flight software ends the run (an abort) with this outcome


def _r1(x: float):
    """x rounded to 0.1 for an event, None when not finite."""
    return round(float(x), 1) if math.isfinite(x) else None


class FootHeight:
    """Height of the body origin above the terrain: an alpha filter on the altimeter
    heights (laser first) propagated with the estimated vertical speed; the navigation
    height above the site when no altimeter is recent (2 s)."""

    GAINS = (("laser_altimeter", 0.3), ("radar_altimeter", 0.1))

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.h = None
        self.t_ns = 0
        self.src_t_ns = -(10**12)
        self.seen = {}

    def update(self, t_ns: int, v_z: float, nav_h: float, last_agl) -> float:
        if self.h is None:
            self.h, self.t_ns = nav_h, t_ns
        else:
            self.h += v_z * (t_ns - self.t_ns) * 1e-9
            self.t_ns = t_ns
        for name, k in self.GAINS:
            m = last_agl.get(name)
            if m is not None and m[0] > self.seen.get(name, -1):
                self.seen[name] = m[0]
                self.h += k * (m[1] + v_z * (t_ns - m[0]) * 1e-9 - self.h)
                self.src_t_ns = t_ns
                break
        if t_ns - self.src_t_ns > 2_000_000_000:
            self.h = nav_h
        return self.h


class FlightSoftware:
    """Parameters: ``cfg`` (params.Params), ``vehicle`` (atlas_core.vehicle.Vehicle), ``site``
    mapping (lat_deg, lon_deg, height_m), initial estimate (r_I, v_I, q_IB, omega_B) and its
    covariance diagonal, the start time [ns] and the GNC period [s]."""

    def __init__(self, cfg, vehicle, site, est0, P0_diag, t0_ns: int, dt_s: float):
        self.cfg = cfg
        self.dt = dt_s
        self.site = Site(float(site["lat_deg"]), float(site["lon_deg"]), float(site.get("height_m", 0.0)))
        self._C_LM = np.ascontiguousarray(self.site.C_ML.T)
        self._q_LM = dcm_to_quat(self._C_LM)
        self._r_site = np.ascontiguousarray(self.site.r_LM_M_m)
        self._wk = np.zeros(16)
        r0, v0, q0, _ = est0
        self.nav = NavFilter(
            cfg.nav, r0, v0, q0, P0_diag, t0_ns, dt_s, gravity=(cfg.nav.gravity_j2, cfg.nav.gravity_c22)
        )
        self.sensors = Sensors(cfg.nav, self.site.r_LM_M_m)
        self.mass = MassEstimator(vehicle, cfg.nav.mass_flow_sigma)
        self.modes = ModeManager(cfg.gates, cfg.divert, vehicle, MODE_BY_NAME.get(cfg.start_mode, BRAKING))
        self.n_eng = len(vehicle.engine_positions_B_m)
        self.g = GuidanceState(cfg, self.site, dt_s, float(vehicle.engine_thrust_max_N))
        self.phases = build_phases(cfg, MU_MOON_M3PS2)
        self.tvc = ThrustVectorControl(math.radians(cfg.control.rate_max_dps), vehicle.engine_positions_B_m)
        r_B, d_B = vehicle.rcs_layout()
        self.rcs = RcsCommand(cfg.command, r_B, d_B, float(vehicle.rcs_thrust_N))
        self.fdir = EngineFdir(cfg.fdir, vehicle, r_B, d_B, float(vehicle.rcs_thrust_N), cfg.command.rcs_cycle_s)
        self._isp_s = float(vehicle.engine_isp_s)
        self.rcs_fdir = RcsFdir(cfg.rcs_fdir, r_B, d_B, float(vehicle.rcs_thrust_N), cfg.command.rcs_cycle_s)
        self.replan = BrakingReplan(cfg, MU_MOON_M3PS2, self._isp_s)
        self.foot = FootHeight()
        self.tel = Telemetry()
        self._init = (est0, np.array(P0_diag, dtype=float), int(t0_ns))
        self.reset()

    # ------------------------------------------------------------------------------
    def reset(self, est0=None, P0_diag=None, t0_ns: int | None = None) -> None:
        """Restart from the initial estimate (the construction's by default)."""
        e0, p0, t0 = self._init
        est0 = e0 if est0 is None else est0
        P0_diag = p0 if P0_diag is None else P0_diag
        t0_ns = t0 if t0_ns is None else int(t0_ns)
        self._init = (est0, np.array(P0_diag, dtype=float), t0_ns)
        r0, v0, q0, w0 = est0
        nav = self.nav
        nav.reset(r0, v0, q0, P0_diag, t0_ns)
        nav.x[XW : XW + 3] = w0  # last body rate
        self.sensors.reset()
        self.mass.reset()
        self.modes.reset(MODE_BY_NAME.get(self.cfg.start_mode, BRAKING))
        self.rcs.reset()
        self.fdir.reset()
        self.rcs_fdir.reset()
        self.foot.reset()
        g = self.g
        g.reset()
        self._site_state(t0_ns * 1e-9)
        r_L, v_L = g.r_L, g.v_L
        vh = np.array([v_L[0], v_L[1], 0.0])
        if np.linalg.norm(vh) < 1.0:
            vh = np.array([-r_L[0], -r_L[1], 0.0])
        if np.linalg.norm(vh) < 1.0:
            vh = np.array([1.0, 0.0, 0.0])
        g.d_track_L[:] = vh / np.linalg.norm(vh)
        side = np.cross(g.d_track_L, np.array([0.0, 0.0, 1.0]))
        if self.cfg.start_mode != "braking":
            # a start in a later phase keeps its roll: the side axis is the current +y_B
            side = (self.site.C_IL(t0_ns * 1e-9).T @ dcm(nav.q))[:, 1].copy()
        self.tvc.reset(side)
        self._test_input_on = False
        self.me_on = tuple(False for _ in range(self.n_eng))
        self.me_thr = tuple(0.5 for _ in range(self.n_eng))
        self._started = False
        self._bind_telemetry()

    def _bind_telemetry(self) -> None:
        t, nav, g, tvc = self.tel, self.nav, self.g, self.tvc
        t.r_BL_L_est_m, t.v_BL_L_est_mps, t.q_LB_est = g.r_L, g.v_L, g.sL[SQLB : SQLB + 4]
        t.r_BI_I_est_m, t.v_BI_I_est_mps, t.q_IB_est = nav.r, nav.v, nav.q
        t.P = nav.P
        t.cov_diag = nav.P.diagonal()
        t.r_ref_L_m, t.v_ref_L_mps = g.sp[PRR : PRR + 3], g.sp[PVR : PVR + 3]
        t.q_LB_ref, t.omega_ref_B_radps = tvc.q_ref_L, tvc.omega_ref_B
        t.thrust_ff_B_N, t.torque_ff_B_Nm = tvc.thrust_ff_B, tvc.torque_ff_B
        t.r_target_L_m = g.target_L
        t.control_error = g.sp[PERR : PERR + 4]
        t.accepted, t.rejected = self.sensors.accepted, self.sensors.rejected

    def _site_state(self, t_s: float) -> None:
        site_state(self.nav.x, t_s, self._C_LM, self._q_LM, self._r_site, OMEGA_MOON_RADPS, self.g.sL, self._wk)

    # ------------------------------------------------------------------------------
    def _navigate(self, t_ns: int, inp: SensorFrame) -> None:
        nav = self.nav
        for s in inp.imu:
            if s.t_ns > nav.t_ns:
                nav.propagate(s.dtheta_B_rad, s.dv_B_mps, (s.t_ns - nav.t_ns) * 1e-9, s.t_ns)
        if nav.t_ns < t_ns:
            nav.hold(t_ns)
        ph = self.modes.nav_phase
        use = self.cfg.nav.use
        sen = self.sensors
        if inp.star and use.star_tracker[ph]:
            for s in inp.star:
                sen.star_tracker(nav, s)
        if inp.craters and use.craters[ph]:
            for s in inp.craters:
                sen.craters(nav, s)
        if inp.vo and use.vo[ph]:
            for s in inp.vo:
                sen.vo(nav, s)
        for s in inp.alt:
            if getattr(use, s.name)[ph]:
                sen.altimeter(nav, s)
        if inp.doppler and use.doppler[ph]:
            for s in inp.doppler:
                sen.doppler(nav, s)
        if inp.lcns and use.lcns[ph]:
            for s in inp.lcns:
                sen.lcns(nav, s)
        for s in inp.gauging:
            self.mass.gauge(s.propellant_kg, s.total_kg, s.sigma_kg)

    def _enter(self, t_ns: int, new_mode: int, out: Outputs, extra=None) -> None:
        old = self.modes.mode
        self.modes.enter(new_mode, t_ns * 1e-9)
        self._enter_phase(t_ns * 1e-9)
        g = self.g
        detail = {
            "from": MODE_NAMES[old],
            "to": MODE_NAMES[new_mode],
            "t_s": t_ns * 1e-9,
            "altitude_m": float(g.r_L[2] - g.target_L[2]),
            "r_BL_L_est_m": [float(x) for x in g.r_L],
            "v_BL_L_est_mps": [float(x) for x in g.v_L],
            "engines": [bool(x) for x in self.modes.engines],
            "mass_est_kg": float(self.mass.mass),
        }
        if extra:
            detail.update(extra)
        out.events.append((t_ns, "mode", detail))

    def _enter_phase(self, t_s: float) -> None:
        ph = self.phases[self.modes.mode]
        ph.enter(self.g, t_s)
        self.tvc.set_gains(ph.gains.attitude, ph.gains.roll)

    # ------------------------------------------------------------------------------
    def _approach_plan(self, t_s: float, leg: int = 1) -> gd.PolyPlan:
        """Polynomial plan of an approach leg: 1 to the low gate LG, 2 from LG to S3."""
        g, gt = self.g, self.cfg.gates
        Fmin, Fmax = g.thrust_limits(self.modes.set_approach)
        tgt, r0, v0 = g.target_L, g.r_L.copy(), g.v_L.copy()
        if leg == 1:
            d = tgt[:2] - r0[:2]
            dn = math.hypot(d[0], d[1])
            u = d / dn if dn > 1.0 else g.d_track_L[:2]
            back = min(gt.lg_uprange_m, 0.5 * dn)
            rf = np.array([tgt[0] - u[0] * back, tgt[1] - u[1] * back, tgt[2] + gt.lg_height_m + gt.leg_height_m])
            vf = np.array([u[0] * gt.lg_v_horizontal_mps, u[1] * gt.lg_v_horizontal_mps, gt.lg_v_vertical_mps])
            af = np.zeros(3)
            lim = self.cfg.guidance.approach_tilt_limit_deg
        else:
            rf = tgt + np.array([0.0, 0.0, gt.s3_height_m + gt.leg_height_m])
            vf = np.array([0.0, 0.0, -gt.terminal_speed_mps])
            af = np.array([0.0, 0.0, gt.approach_af_z_mps2])
            lim = self.cfg.divert.tilt_max_deg
        g.leg = leg
        if gt.approach_duration_s > 0.0:
            return gd.PolyPlan(t_s, gt.approach_duration_s, r0, v0, rf, vf, af)
        return gd.choose_duration(
            t_s, r0, v0, rf, vf, af, g.g_L.copy(), g.mass, Fmin * 1.08, Fmax * 0.85, math.radians(lim), T_min=10.0
        )

    def _divert(self, t_ns: int, inp: SensorFrame, out: Outputs) -> None:
        t_s = t_ns * 1e-9
        g, modes = self.g, self.modes
        for s in inp.hda:
            r_new = np.asarray(s.r_target_L_m, dtype=float)
            idx = int(s.divert_index)
            t_go = g.plan.t_go(t_s) if g.plan is not None else 0.0
            ok, why = modes.divert_admissible(idx, r_new, g.target_L, g.target_nominal_L, t_go)
            detail = {"divert_index": idx, "r_target_l_m": [float(x) for x in r_new], "t_go_s": float(t_go)}
            if ok:
                # retarget from the current reference state with the remaining time to go
                r0, v0, _ = g.plan.at(t_s)
                rf = g.plan.rf + (r_new - g.target_L)
                new = gd.PolyPlan(t_s, t_go, r0, v0, rf, g.plan.vf, g.plan.af)
                Fmin, Fmax = g.thrust_limits(modes.set_approach)
                fits, tilt, Fpk = gd.plan_ok(
                    new,
                    g.g_L,
                    g.mass,
                    Fmin,
                    Fmax * self.cfg.divert.thrust_margin,
                    math.radians(self.cfg.divert.tilt_max_deg),
                )
                detail.update({"tilt_max_deg": math.degrees(tilt), "thrust_max_N": Fpk})
                if fits:
                    g.plan = new
                    g.target_L[:] = r_new
                    modes.divert_done(idx)
                else:
                    ok, why = False, "retargeted trajectory breaks the thrust or tilt limit"
            detail["accepted"] = bool(ok)
            if not ok:
                detail["reason"] = why
                modes.divert_taken.add(idx)
            out.events.append((t_ns, "divert", detail))

    def _gates(self, t_ns: int, t_s: float, inp: SensorFrame, out: Outputs) -> None:
        g, modes, gt = self.g, self.modes, self.cfg.gates
        if not self._started:
            self._started = True
            out.events.append(
                (
                    t_ns,
                    "mode",
                    {
                        "from": "coast",
                        "to": MODE_NAMES[modes.mode],
                        "t_s": t_s,
                        "engines": [bool(x) for x in modes.engines],
                    },
                )
            )
            if modes.mode in (APPROACH, PITCHUP):
                h = g.r_L[2] - g.target_L[2]
                g.plan = self._approach_plan(t_s, leg=1 if h > gt.lg_height_m + 50.0 else 2)
            g.sp[PXR : PXR + 3] = g.sL[SCLB : SCLB + 9 : 3]  # thrust axis: the current +x_B
            self._enter_phase(t_s)
        sL = g.sL
        g.foot_height = (
            self.foot.update(t_ns, float(sL[SVL + 2]), float(sL[SRL + 2] - g.target_L[2]), self.sensors.last_agl)
            - gt.leg_height_m
        )
        mode = modes.mode
        pitch_err = 0.0
        if mode == PITCHUP and g.plan is not None:
            pitch_err = self.phases[PITCHUP].pitch_error(g, t_s)
        tgo_plan = g.plan.t_go(t_s) if g.plan is not None else math.inf
        if mode == APPROACH and g.leg == 1 and tgo_plan < gt.approach_tgo_min_s:
            # low gate LG: second approach leg, to S3 above the target
            g.plan = self._approach_plan(t_s, leg=2)
            tgo_plan = g.plan.t_go(t_s)
            out.events.append(
                (
                    t_ns,
                    "mode",
                    {
                        "from": "approach",
                        "to": "approach",
                        "gate": "LG",
                        "t_s": t_s,
                        "altitude_m": float(g.r_L[2] - g.target_L[2]),
                        "t_go_plan_s": float(g.plan.T),
                    },
                )
            )
        nxt = modes.transition(
            t_s, g.T_brake, pitch_err, tgo_plan if (mode != APPROACH or g.leg == 2) else math.inf, g.foot_height
        )
        if nxt is not None:
            if nxt in (PITCHUP, APPROACH):
                g.plan = self._approach_plan(t_s)
            self._enter(t_ns, nxt, out, {"t_go_plan_s": float(g.plan.T) if g.plan is not None else 0.0})
        if inp.hda:
            self._divert(t_ns, inp, out)

    def _engine_out(self, t_ns: int, det, out: Outputs) -> None:
        """Recovery from a detected engine out: the engine excluded from the engine sets, the
        approach re-planned with the thrust left, or an abort when it cannot land."""
        cfg, g, modes = self.cfg.fdir, self.g, self.modes
        out.events.append((t_ns, "fdir", det.detail(cfg.force_threshold, cfg.persistence)))
        modes.exclude(det.engine, cfg.torque_limit_Nm, g.F_engine)
        n_land = sum(1 for e in modes.set_approach if e)
        F_land = n_land * g.F_engine * self.cfg.command.throttle_max
        speed, grav = float(np.linalg.norm(g.v_L)), float(np.linalg.norm(g.g_L))
        ok, need, m_land = landing_check(F_land, self.mass.mass, speed, grav, self._isp_s, cfg.landing_margin)
        detail = {
            "action": "reconfigured" if ok else "abort",
            "unit": f"main_engine.{det.engine}",
            "t_s": t_ns * 1e-9,
            "mode": MODE_NAMES[modes.mode],
            "engines": [bool(x) for x in modes.engines],
            "engines_braking": [bool(x) for x in modes.set_brake],
            "engines_approach": [bool(x) for x in modes.set_approach],
            "landing_thrust_max_N": F_land,
            "landing_thrust_needed_N": round(need, 1),
            "landing_mass_bound_kg": round(m_land, 1),
            "mass_est_kg": round(float(self.mass.mass), 1),
        }
        if not ok:
            detail["reason"] = (
                f"the engines left give {F_land:.0f} N, below the {need:.0f} N the landing needs"
                f" ({cfg.landing_margin:g} x the weight at {m_land:.0f} kg at most)"
            )
            out.outcome = "abort_engine_out"
        elif modes.mode in (PITCHUP, APPROACH) and g.plan is not None:
            g.plan = self._approach_plan(t_ns * 1e-9, leg=g.leg)
            detail["t_go_plan_s"] = float(g.plan.T)
        out.events.append((t_ns, "fdir", detail))
        if ok and modes.mode == BRAKING:
            self._replan_braking(t_ns, f"main_engine.{det.engine}", out)

    def _replan_braking(self, t_ns: int, unit: str, out: Outputs) -> None:
        """Land long: the braking target (and the site of the approach and terminal descent)
        moved downrange by what the thrust left needs, or an abort when the propellant cannot."""
        g, modes, brk = self.g, self.modes, self.phases[BRAKING]
        F_min, F_max = g.thrust_limits(modes.set_brake)
        sL = g.sL
        prop = float(self.mass.tanks[:-1].sum())
        rp = self.replan.solve(sL[SRM : SRM + 3], sL[SVM : SVM + 3], brk.r_T_M, self.mass.mass, prop, F_min, F_max)
        new_L = self._C_LM @ (rp.r_T_M - self._r_site)
        detail = {
            "action": "replanned" if rp.ok else "abort",
            "unit": unit,
            "t_s": t_ns * 1e-9,
            "mode": MODE_NAMES[modes.mode],
            "target_L_m": [round(float(x), 1) for x in new_L],
            "downrange_shift_m": _r1(rp.shift_m),
            "downrange_shift_full_thrust_m": _r1(rp.shift_full_thrust_m),
            "braking_thrust_max_N": F_max,
            "predicted_s1_t_s": round(t_ns * 1e-9 + float(rp.pred[PT]), 1),
            "predicted_s1_v_horizontal_mps": round(float(rp.pred[PVH]), 1),
            "predicted_s1_altitude_m": round(float(rp.pred[PALT]), 1),
            "propellant_kg": round(prop, 1),
            "predicted_propellant_s1_kg": _r1(rp.propellant_s1_kg),
            "predicted_propellant_landing_kg": _r1(rp.propellant_landing_kg),
        }
        if rp.ok:
            brk.r_T_M[:] = rp.r_T_M
            g.target_L[:] = new_L
        else:
            detail["reason"] = rp.reason
            out.outcome = "abort_engine_out"
        out.events.append((t_ns, "fdir", detail))

    # ------------------------------------------------------------------------------
    def step(self, t_ns: int, inp: SensorFrame, command_due: bool) -> Outputs:
        """One GNC step at sim time t_ns with the samples due; commands when ``command_due``."""
        out = Outputs()
        t_s = t_ns * 1e-9
        self._navigate(t_ns, inp)
        fd = self.sensors.fdir
        if fd.events:
            out.events.extend(fd.events)
            fd.events.clear()
        self.rcs_fdir.imu(inp.imu)
        self._site_state(t_s)
        g, modes = self.g, self.modes
        m, com, J = self.mass.properties()
        g.mass = m
        det = self.fdir.update(t_ns, inp.imu, m, com, J)
        if det is not None:
            self._engine_out(t_ns, det, out)
        self._gates(t_ns, t_s, inp, out)
        # guidance of the phase, then the thrust-vector control
        engines, n_on = modes.engines, modes.n_engines
        c = self.cfg.command
        g.F_min, g.F_max = n_on * g.F_engine * c.throttle_min, n_on * g.F_engine * c.throttle_max
        self.phases[modes.mode].update(g, t_s)
        sp = g.sp
        F = float(sp[PF])
        tvc = self.tvc
        ti = self.cfg.test_input
        if ti.t_s >= 0.0 and not self._test_input_on and t_s >= ti.t_s:
            tvc.set_reference_offset(quat_from_rotvec(np.radians(np.array(ti.attitude_step_B_deg, dtype=float))))
            self._test_input_on = True
        tvc.set_state(g.sL[SQLB : SQLB + 4], g.sL[SWB : SWB + 3], com, J)
        tvc.set_setpoint(sp[PXR : PXR + 3], F, engines)
        tvc.update(self.dt)
        sp[PERR + 1] = tvc.attitude_error_B[0]
        # mass flow of the commanded thrust
        self.mass.propagate(F if n_on else 0.0, self.rcs.impulse_Ns * 0.5, self.dt)
        # commands
        if command_due:
            if modes.mode == TOUCHDOWN or n_on == 0:
                self.me_on = tuple(False for _ in range(self.n_eng))
                self.me_thr = tuple(0.5 for _ in range(self.n_eng))
            else:
                thr = min(max(F / (n_on * g.F_engine), c.throttle_min), c.throttle_max)
                self.me_on = tuple(bool(e) for e in engines)
                self.me_thr = tuple(thr if e else c.throttle_min for e in engines)
            out.rcs_on_time_s = self.rcs.update(tvc.torque_B, com)
            self.fdir.commanded(t_ns, self.me_on, self.me_thr, out.rcs_on_time_s)
            if modes.mode != TOUCHDOWN:
                self._rcs_fdir(t_ns, inp, out, m, com, J)
        out.me_on, out.me_throttle = self.me_on, self.me_thr
        out.telemetry = self._telemetry(t_s)
        return out

    def _rcs_fdir(self, t_ns: int, inp: SensorFrame, out: Outputs, m, com, J) -> None:
        """RCS FDIR (rcs_fdir.py): this cycle's command and IMU samples in; an isolated
        thruster leaves the allocation (a stuck-on one's thrust countered)."""
        fd, eng = self.rcs_fdir, self.me_on
        F_me = sum(th for on, th in zip(eng, self.me_thr) if on) * self.g.F_engine
        fd.command(t_ns, out.rcs_on_time_s, -self.tvc.torque_ff_B, (F_me, 0.0, 0.0), m, com, J, eng)
        events, found = fd.update(t_ns)
        out.events.extend(events)
        for j, mode in found:
            self.rcs.set_failed(j, mode == "stuck_on")
            out.events.append(
                (
                    t_ns,
                    "fdir",
                    {"unit": f"rcs.{j}", "action": "reconfigured", "mode": mode, "t_s": round(t_ns * 1e-9, 9)},
                )
            )

    def _telemetry(self, t_s: float) -> Telemetry:
        t, modes = self.tel, self.modes
        t.mode = modes.mode
        t.mode_name = MODE_NAMES[modes.mode]
        t.engines_active = modes.n_engines
        t.mass_est_kg = self.mass.mass
        tg = self.g.t_go
        t.t_go_s = tg if math.isfinite(tg) else 0.0
        t.diverts_done = modes.diverts_done
        return t
