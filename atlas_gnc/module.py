"""The atlas_gnc adapter: sensor messages in, engine and RCS commands, telemetry, events out.

``GncModule.step`` converts the due messages to typed samples (samples.SensorFrame),
runs one step of the flight software core (flight_software.FlightSoftware) and builds
the due output messages from its commands and its Telemetry record, stamped with the
step time. No math here.

Initial estimate: the nominal initial state of atlas_core/mission.py plus an error drawn
from ``atlas_core.seeding.stream(seed, name, "init")`` with the 1-sigma of
``params.init``; the filter starts with that covariance.
"""

from __future__ import annotations

import json
import math
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from atlas_core.config import build
from atlas_core.frames import Site, qmul, qnormalize, quat_from_rotvec
from atlas_core.module import Module, ModuleError, RunContext, StepResult
from atlas_io.messages import Event, GncTelemetry, MainEngineCommand, RcsCommand, header
from atlas_io.msgutil import stamp_ns
from atlas_core.seeding import stream

from atlas_gnc.flight_software import FlightSoftware, Telemetry
from atlas_gnc.navigation import initial_covariance
from atlas_gnc.params import Params
from atlas_gnc.samples import (
    AltimeterSample,
    CraterSample,
    DopplerSample,
    GaugeSample,
    HdaSample,
    ImuSample,
    LcnsSample,
    SensorFrame,
    StarSample,
    VoSample,
)

from atlas_core.interfaces import (  # the standard links' topic names
    T_IMU,
    T_ST,
    T_CRATERS,
    T_VO,
    T_HDA,
    T_RALT,
    T_LALT,
    T_DOPPLER,
    T_LCNS,
    T_GAUGE,
    T_ME,
    T_RCS,
    T_TEL,
)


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
    Params = Params  # the schema of modules.<name>.params (scenario validation builds it)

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

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def _inputs(inbox) -> SensorFrame:
        inp = SensorFrame()
        g = inbox.get
        f = np.asarray
        for m in g(T_IMU) or ():
            if m.valid:  # fixed-size fields are float64 numpy arrays already
                inp.imu.append(ImuSample(stamp_ns(m.header), m.dt_s, m.dtheta_b_rad, m.dv_b_mps))
        for m in g(T_ST) or ():
            if m.valid:
                inp.star.append(
                    StarSample(
                        stamp_ns(m.header),
                        f(m.q_ib_meas, float),
                        m.sigma_cross_rad,
                        m.sigma_about_rad,
                        f(m.boresight_b, float),
                    )
                )
        for m in g(T_CRATERS) or ():
            if m.valid and m.n > 0:
                inp.craters.append(
                    CraterSample(
                        stamp_ns(m.header),
                        f(m.los_c, float).reshape(-1, 3),
                        f(m.r_crater_m_m, float).reshape(-1, 3),
                        f(m.sigma_rad, float),
                        f(m.q_bc, float),
                        f(m.r_cb_b_m, float),
                    )
                )
        for m in g(T_VO) or ():
            if m.valid and not m.tracking_lost:
                inp.vo.append(
                    VoSample(
                        stamp_ns(m.header), int(m.t_prev_key_ns), f(m.u_motion_c, float), m.sigma_rad, f(m.q_bc, float)
                    )
                )
        for m in g(T_HDA) or ():
            if m.valid:
                inp.hda.append(HdaSample(stamp_ns(m.header), int(m.divert_index), f(m.r_target_l_m, float)))
        for topic, name in ((T_RALT, "radar_altimeter"), (T_LALT, "laser_altimeter")):
            for m in g(topic) or ():
                if m.valid:
                    inp.alt.append(
                        AltimeterSample(stamp_ns(m.header), name, m.range_m, m.sigma_m, f(m.boresight_b, float))
                    )
        for m in g(T_DOPPLER) or ():
            if m.valid:
                inp.doppler.append(
                    DopplerSample(
                        stamp_ns(m.header),
                        f(m.v_beam_mps, float),
                        f(m.beam_valid, bool),
                        f(m.beam_dir_b, float),
                        m.sigma_mps,
                    )
                )
        for m in g(T_LCNS) or ():
            if m.valid and m.n >= 1:
                inp.lcns.append(
                    LcnsSample(
                        stamp_ns(m.header),
                        f(m.range_m, float),
                        f(m.range_rate_mps, float),
                        f(m.r_sat_i_m, float),
                        f(m.v_sat_i_mps, float),
                        m.sigma_range_m,
                        m.sigma_range_rate_mps,
                    )
                )
        for m in g(T_GAUGE) or ():
            inp.gauging.append(GaugeSample(stamp_ns(m.header), f(m.propellant_kg, float), m.total_kg, m.sigma_kg))
        return inp

    # ------------------------------------------------------------------ step
    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        inp = self._inputs(inbox)
        command_due = T_ME in due or T_RCS in due
        out = self.fsw.step(t_ns, inp, command_due)
        res = StepResult()
        h = header(t_ns)
        if T_ME in due:
            res.messages[T_ME] = MainEngineCommand(
                header=h, on=[bool(x) for x in out.me_on], throttle=np.array(out.me_throttle, dtype=float)
            )
        if T_RCS in due:
            on = np.array(out.rcs_on_time_s, dtype=float) if out.rcs_on_time_s is not None else None
            res.messages[T_RCS] = RcsCommand(header=h, cycle_s=self.cycle_s, on_time_s=on)
        if T_TEL in due:
            res.messages[T_TEL] = self._telemetry(h, out.telemetry)
        for ts, kind, detail in out.events:
            res.events.append(
                Event(
                    header=header(ts), source=self.ctx.name, kind=kind, detail_json=json.dumps(detail, sort_keys=True)
                )
            )
        if out.outcome:
            res.terminate, res.outcome = True, out.outcome
        return res

    def _telemetry(self, h, t: Telemetry) -> GncTelemetry:
        # a message is a value: its arrays are copies of the record's views of the core's live
        # buffers (one copy per field is cheaper than one gather plus slices); accepted and
        # rejected are converted to uint32 by the constructor, a copy already
        return GncTelemetry(
            header=h,
            mode=t.mode,
            mode_name=t.mode_name,
            engines_active=t.engines_active,
            r_bl_l_est_m=t.r_BL_L_est_m.copy(),
            v_bl_l_est_mps=t.v_BL_L_est_mps.copy(),
            q_lb_est=t.q_LB_est.copy(),
            r_bi_i_est_m=t.r_BI_I_est_m.copy(),
            v_bi_i_est_mps=t.v_BI_I_est_mps.copy(),
            q_ib_est=t.q_IB_est.copy(),
            mass_est_kg=float(t.mass_est_kg),
            cov_diag=t.cov_diag.copy(),
            cov=t.P.flatten() if self.cfg.telemetry_full_cov else None,
            r_ref_l_m=t.r_ref_L_m.copy(),
            v_ref_l_mps=t.v_ref_L_mps.copy(),
            q_lb_ref=t.q_LB_ref.copy(),
            omega_ref_b_radps=t.omega_ref_B_radps.copy(),
            thrust_ff_b_n=t.thrust_ff_B_N.copy(),
            torque_ff_b_nm=t.torque_ff_B_Nm.copy(),
            r_target_l_m=t.r_target_L_m.copy(),
            t_go_s=float(t.t_go_s),
            control_error=t.control_error.copy(),
            rejected=t.rejected,
            accepted=t.accepted,
            sensor_names=list(t.sensor_names),
            diverts_done=t.diverts_done,
        )
