"""The atlas_gnc adapter: sensor messages in, engine and RCS commands, telemetry, events out.

``GncModule.step`` converts the due messages to plain arrays (Inputs), runs one step of
the flight software core (flight_software.FlightSoftware) and builds the due output
messages, stamped with the step time. No math here.

Initial estimate: the nominal initial state of atlas_dke/initial.py plus an error drawn
from ``atlas_core.seeding.stream(seed, name, "init")`` with the 1-sigma of
``params.init``; the filter starts with that covariance.
"""
from __future__ import annotations

import array
import json
import math
from typing import Any, Mapping, Sequence

import numpy as np

from atlas_msgs.msg import Event, GncTelemetry, MainEngineCommand, RcsCommand
from atlas_core.config import build
from atlas_core.frames import Site, qmul, qnormalize, quat_from_rotvec
from atlas_core.module import Module, ModuleError, RunContext, StepResult
from atlas_io.msgutil import header, stamp_ns
from atlas_core.seeding import stream

from atlas_gnc.flight_software import FlightSoftware, Inputs
from atlas_gnc.measurements import Sensors
from atlas_gnc.modes import MODE_NAMES
from atlas_gnc.navigation import N, NX, initial_covariance
from atlas_gnc.params import Params

from atlas_core.interfaces import (  # the standard links' topic names
    T_IMU, T_ST, T_CRATERS, T_VO, T_HDA, T_RALT, T_LALT, T_DOPPLER, T_LCNS, T_GAUGE, T_ME, T_RCS,
    T_TEL)


def _d(x) -> array.array:
    a = array.array("d")
    a.frombytes(np.ascontiguousarray(x, dtype=float).tobytes())
    return a


def initial_estimate(cfg, ctx: RunContext):
    """(r_I, v_I, q_IB, omega_B), P0 diagonal: the nominal start plus the drawn error."""
    from atlas_core.mission import initial_state
    ini = cfg.init
    if ini.start_r_L_m is not None:
        site = Site(float(ctx.site["lat_deg"]), float(ctx.site["lon_deg"]), float(ctx.site.get("height_m", 0.0)))
        from atlas_core.frames import dcm_to_quat
        r, v = site.site_to_inertial(0.0, np.asarray(ini.start_r_L_m, float), np.asarray(ini.start_v_L_mps, float))
        q = qnormalize(qmul(dcm_to_quat(site.C_IL(0.0)), np.asarray(ini.start_q_LB, float)))
        w = np.zeros(3)
    else:
        r, v, q, w = initial_state(ctx.mission, ctx.site, ctx.vehicle)
    r, v, q, w = (np.asarray(a, dtype=float) for a in (r, v, q, w))
    sp, sv, sa = ini.position_m, ini.velocity_mps, math.radians(ini.attitude_deg)
    rng = stream(ctx.seed, ctx.name, "init")
    e = rng.standard_normal(9)
    if ini.draw:
        r = r + sp * e[0:3]
        v = v + sv * e[3:6]
        q = qnormalize(qmul(q, quat_from_rotvec(sa * e[6:9])))
    P0 = initial_covariance(cfg.nav, sp, sv, sa)
    return (r, v, q, w), P0


class GncModule(Module):
    """Flight software of the lander (role "gnc")."""

    role = "gnc"
    Params = Params   # the schema of modules.<name>.params (scenario validation builds it)

    def __init__(self, params: Mapping[str, Any], ctx: RunContext):
        super().__init__(params, ctx)
        path = f"modules.{ctx.name}.params"
        self.cfg = build(Params, params, path)
        try:
            est0, P0 = initial_estimate(self.cfg, ctx)
        except (KeyError, ValueError) as exc:
            raise ModuleError(f"{path}: initial estimate: {exc}") from exc
        self.fsw = FlightSoftware(self.cfg, ctx.vehicle, ctx.site, est0, P0, 0, ctx.period_ns * 1e-9)
        self.cycle_s = self.cfg.command.rcs_cycle_s
        self.names = list(Sensors.NAMES)
        self._tel = None

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def _inputs(inbox) -> Inputs:
        inp = Inputs()
        g = inbox.get
        for m in g(T_IMU) or ():
            if m.valid:
                inp.imu.append((stamp_ns(m.header), m.dt_s, np.asarray(m.dtheta_b_rad, float),
                                np.asarray(m.dv_b_mps, float)))
        for m in g(T_ST) or ():
            if m.valid:
                inp.star.append((stamp_ns(m.header), np.asarray(m.q_ib_meas, float), m.sigma_cross_rad,
                                 m.sigma_about_rad, np.asarray(m.boresight_b, float)))
        for m in g(T_CRATERS) or ():
            if m.valid and m.n > 0:
                inp.craters.append((stamp_ns(m.header), np.asarray(m.los_c, float), np.asarray(m.r_crater_m_m, float),
                                    np.asarray(m.sigma_rad, float), np.asarray(m.q_bc, float),
                                    np.asarray(m.r_cb_b_m, float)))
        for m in g(T_VO) or ():
            if m.valid and not m.tracking_lost:
                inp.vo.append((stamp_ns(m.header), int(m.t_prev_key_ns), np.asarray(m.u_motion_c, float),
                               m.sigma_rad, np.asarray(m.q_bc, float)))
        for m in g(T_HDA) or ():
            if m.valid:
                inp.hda.append((stamp_ns(m.header), int(m.divert_index), np.asarray(m.r_target_l_m, float)))
        for topic, name in ((T_RALT, "radar_altimeter"), (T_LALT, "laser_altimeter")):
            for m in g(topic) or ():
                if m.valid:
                    inp.alt.append((stamp_ns(m.header), name, m.range_m, m.sigma_m, np.asarray(m.boresight_b, float)))
        for m in g(T_DOPPLER) or ():
            if m.valid:
                inp.doppler.append((stamp_ns(m.header), np.asarray(m.v_beam_mps, float), list(m.beam_valid),
                                    np.asarray(m.beam_dir_b, float), m.sigma_mps))
        for m in g(T_LCNS) or ():
            if m.valid and m.n >= 1:
                inp.lcns.append((stamp_ns(m.header), np.asarray(m.range_m, float), np.asarray(m.range_rate_mps, float),
                                 np.asarray(m.r_sat_i_m, float), np.asarray(m.v_sat_i_mps, float),
                                 m.sigma_range_m, m.sigma_range_rate_mps))
        for m in g(T_GAUGE) or ():
            inp.gauging.append((stamp_ns(m.header), np.asarray(m.propellant_kg, float), m.total_kg, m.sigma_kg))
        return inp

    # ------------------------------------------------------------------ step
    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        inp = self._inputs(inbox)
        command_due = T_ME in due or T_RCS in due
        out = self.fsw.step(t_ns, inp, command_due)
        res = StepResult()
        h = header(t_ns)
        if T_ME in due:
            res.messages[T_ME] = MainEngineCommand(header=h, on=list(out.me_on), throttle=[float(x) for x in out.me_throttle])
        if T_RCS in due:
            on = out.rcs_on_time_s if out.rcs_on_time_s is not None else np.zeros(24)
            res.messages[T_RCS] = RcsCommand(header=h, cycle_s=self.cycle_s, on_time_s=on)
        if T_TEL in due:
            res.messages[T_TEL] = self._telemetry(h)
        for (ts, kind, detail) in out.events:
            res.events.append(Event(header=header(ts), source="gnc", kind=kind,
                                    detail_json=json.dumps(detail, sort_keys=True)))
        return res

    def _telemetry(self, h) -> GncTelemetry:
        f = self.fsw
        nav = f.nav
        # one telemetry message, refilled at every step: it has no consumer module, and
        # every runtime serialises it when it is returned
        m = self._tel
        if m is None:
            m = self._tel = GncTelemetry()
            m.sensor_names = self.names
        m.header = h
        m.mode = f.modes.mode
        m.mode_name = MODE_NAMES[f.modes.mode]
        m.engines_active = sum(1 for e in f.modes.engines if e)
        m.r_bl_l_est_m = f.rL
        m.v_bl_l_est_mps = f.vL
        m.q_lb_est = f.qLB
        m.r_bi_i_est_m = nav.r
        m.v_bi_i_est_mps = nav.v
        m.q_ib_est = nav.q
        m.mass_est_kg = float(f.mass.mass)
        m.cov_diag = _d(np.diag(nav.P))
        if self.cfg.telemetry_full_cov:
            m.cov = _d(nav.P.ravel())
        m.r_ref_l_m = f.r_ref_L
        m.v_ref_l_mps = f.v_ref_L
        m.q_lb_ref = f.q_ref_L
        m.omega_ref_b_radps = f.omega_ref_B
        m.thrust_ff_b_n = f.thrust_ff_B
        m.torque_ff_b_nm = f.torque_ff_B
        m.r_target_l_m = f.target_L
        m.t_go_s = float(f.t_go) if math.isfinite(f.t_go) else 0.0
        m.control_error = f.ctrl_err
        m.rejected = array.array("I", [nav.rejected.get(n, 0) for n in self.names])
        m.accepted = array.array("I", [nav.accepted.get(n, 0) for n in self.names])
        m.diverts_done = f.modes.diverts_done
        return m
