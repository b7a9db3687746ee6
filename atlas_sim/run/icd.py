"""The machine-readable half of the interface control document (docs/ICD.md): vehicle_data.json.

Purpose
    ``vehicle_data(scen)`` gathers what a GNC written outside atlas needs to know about the
    vehicle and its sensors in one run: frames and constants, the site frame L, the main
    engines and the 24 RCS thrusters (geometry and performance), the staging engine sets, the
    sensor mountings and sign conventions, the nominal initial state given to the GNC role,
    the role's topics, and which telemetry fields the summary's ``nav_error`` and touchdown
    figures read. ``write_vehicle_data(scen, run_dir)`` writes it to
    ``RUN_DIR/vehicle_data.json`` (beside ``scenario.yaml``); every run mode calls it, and the
    launchers hand the path to every node in ``ATLAS_VEHICLE_DATA``.
Assumptions
    Everything is read from the objects the models themselves are built from
    (atlas_core.vehicle.Vehicle and its ``rcs_layout()``, atlas_core.frames, atlas_core.mission,
    the atlas_sen parameter schema with the scenario's sensor parameters, the atlas_act
    parameter schema, atlas_gnc's staging rule, atlas_sim.run.summary), so the file cannot drift
    from what flies. Nominal figures: per-run errors (misalignments, scale factors, biases)
    drawn by the truth models are not in it, only their 1-sigma.
Limitations
    Sensor figures are those of the atlas_sen models; a scenario that replaces the SEN module
    by another class gets the atlas_sen defaults, marked ``"source": "atlas_sen defaults"``.
References
    docs/ICD.md (the text, with the conventions spelled out); atlas_msgs/LOCKSTEP.md.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from atlas_core import frames
from atlas_core.config import ConfigError, build
from atlas_core.mission import initial_state, mission_from
from atlas_core.rcs_geometry import AZIMUTHS_DEG

FORMAT = "atlas-icd/1"
FILE_NAME = "vehicle_data.json"
ENV_VAR = "ATLAS_VEHICLE_DATA"


def _plain(x):
    """JSON-able copy: tuples -> lists, numpy -> float/list, dataclasses -> dicts."""
    if dataclasses.is_dataclass(x):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def _role_module(scen, role: str):
    return next(m for m in scen.modules if m.role == role)


def _params_of(scen, role: str, schema, default_cls: str):
    """(params dataclass, source) of the module playing ``role``: its scenario params when it is
    the atlas model, else the schema defaults."""
    m = _role_module(scen, role)
    if m.cls == default_cls:
        try:
            return build(schema, m.params, f"modules.{m.name}.params"), f"modules.{m.name}.params"
        except (ConfigError, TypeError, ValueError):
            pass
    return schema(), f"{default_cls.split('.')[0]} defaults"


def _frames(site) -> dict:
    return {
        "quaternion": "scalar first [w, x, y, z], unit norm, Hamilton product; q_AB rotates vectors from B "
        "into A: v_A = q_AB v_B q_AB*, q_AC = q_AB q_BC",
        "naming": "quantity_point/frame_expressed-in_unit: r_BL_L_m is the position of B relative to the "
        "origin of L, expressed in L, in metres",
        "time": "sim time in integer nanoseconds since the start of the run; header.stamp carries it",
        "units": "SI throughout (m, s, kg, N, rad) unless the field name says otherwise (_deg, _dps, _ppm)",
        "I": "Moon-centred inertial: the axes of M at t = 0",
        "M": "Moon-fixed, rotating about +z_I at omega_moon_radps (I and M coincide at t = 0); "
        "+z_M the spin axis, +x_M through (lat 0, lon 0)",
        "L": "landing-site east-north-up: origin on the site (lat_deg, lon_deg) at radius "
        "radius_mean_m + height_m on a spherical Moon; x_L east, y_L north, z_L up (local vertical "
        "of the sphere); fixed in M",
        "B": "body: origin at the centre of the main-engine mounting plane; +x_B the main-engine thrust "
        "direction (up when landed), y_B and z_B lateral",
        "C_ML": _plain(site.C_ML),
        "q_ML": _plain(site.q_ML),
        "r_LM_M_m": _plain(site.r_LM_M_m),
        "C_IM_of_t": "[[cos wt, -sin wt, 0], [sin wt, cos wt, 0], [0, 0, 1]], w = omega_moon_radps",
        "velocity_in_L": "v_BL_L is the velocity relative to the Moon's surface (M), expressed in L: "
        "v_BL_L = C_LM (C_MI v_BI_I - omega_MI_M x r_BM_M)",
    }


def _moon() -> dict:
    return {
        "mu_m3ps2": frames.MU_MOON_M3PS2,
        "radius_mean_m": frames.R_MOON_MEAN_M,
        "radius_ref_m": frames.R_MOON_REF_M,
        "omega_radps": frames.OMEGA_MOON_RADPS,
        "j2": frames.J2_MOON,
        "g_surface_mps2": frames.MU_MOON_M3PS2 / frames.R_MOON_MEAN_M**2,
        "g0_mps2": frames.G0_MPS2,
        "terrain": "sphere of radius radius_mean_m + site.height_m (plus an optional DKE height map)",
    }


def _mass_properties(veh) -> dict:
    from atlas_dke.massprops import MassModel, system_properties

    prop = list(veh.main_propellant_kg) + [veh.rcs_propellant_kg]
    ms = MassModel(veh).evaluate(prop)
    # the slosh states of each main tank (4 per tank from index 0) at rest
    m, c, J = system_properties(ms, np.zeros(4 * len(veh.main_tank_positions_B_m)), 0)
    return {
        "mass_kg": float(m),
        "com_B_m": _plain(np.asarray(c, float)),
        "inertia_com_B_kgm2": _plain(np.asarray(J, float)),
        "propellant_main_kg": float(sum(prop[:-1])),
        "propellant_rcs_kg": float(prop[-1]),
    }


def _engines(scen, veh) -> dict:
    from atlas_act.params import Params as ActParams
    from atlas_gnc.modes import engine_sets
    from atlas_gnc.params import Params as GncParams

    act, act_src = _params_of(scen, "act", ActParams, "atlas_act.module:ActModule")
    gnc, gnc_src = _params_of(scen, "gnc", GncParams, "atlas_gnc.module:GncModule")
    g = gnc.gates
    brake, approach = engine_sets(veh.engine_positions_B_m, g.engines_braking, g.engines_approach)
    me = act.main_engine
    return {
        "count": len(veh.engine_positions_B_m),
        "positions_B_m": _plain(veh.engine_positions_B_m),
        "direction_B": _plain(veh.engine_direction_B),
        "direction_note": "direction of the thrust force on the body (the exhaust leaves along -direction_B)",
        "thrust_max_N": veh.engine_thrust_max_N,
        "isp_s": veh.engine_isp_s,
        "mass_flow_at_full_thrust_kgps": veh.engine_thrust_max_N / (veh.engine_isp_s * frames.G0_MPS2),
        "throttle_min": me.throttle_min,
        "throttle_max": me.throttle_max,
        "throttle_rate_max_ps": me.throttle_rate_max_ps,
        "on_delay_s": me.on_delay_s,
        "off_delay_s": me.off_delay_s,
        "buildup_tau_s": me.buildup_tau_s,
        "tailoff_tau_s": me.tailoff_tau_s,
        "errors_1sigma": {
            "thrust_bias_N": me.thrust_bias_sigma_N,
            "thrust_scale": me.thrust_scale_sigma,
            "misalignment_deg": me.misalignment_sigma_deg,
            "isp_frac": me.isp_sigma_frac,
        },
        "staging": {
            "before_S2": [i for i, on in enumerate(brake) if on],
            "after_S2": [i for i, on in enumerate(approach) if on],
            "rule": "of each engine count, the set whose thrust centre is nearest the x_B axis; "
            "after S2 (the end of the pitch-up) the vehicle flies these engines to touchdown",
            "source": gnc_src,
        },
        "command": "MainEngineCommand: on[i] and throttle[i] in [throttle_min, throttle_max] per engine, "
        "index i as in positions_B_m; a throttle outside that range is invalid "
        f"(ACT policy: {act.invalid_command_policy})",
        "source": act_src,
    }


def _rcs(scen, veh) -> dict:
    from atlas_act.params import Params as ActParams

    act, act_src = _params_of(scen, "act", ActParams, "atlas_act.module:ActModule")
    r, d = veh.rcs_layout()
    rp = act.rcs
    return {
        "count": int(r.shape[0]),
        "positions_B_m": _plain(r),
        "directions_B": _plain(d),
        "direction_note": "unit direction of the force each thruster applies to the body",
        "thrust_N": veh.rcs_thrust_N,
        "isp_s": veh.rcs_isp_s,
        "layout": {
            "radius_m": veh.rcs_radius_m,
            "x_low_m": veh.rcs_x_low_m,
            "x_high_m": veh.rcs_x_high_m,
            "azimuths_deg": list(AZIMUTHS_DEG),
            "index": "i = 3 c + j; clusters c = 0..3 low (x_low_m, azimuth 90 c deg), 4..7 high "
            "(x_high_m); e_r = (0, cos az, sin az), e_t = x_B x e_r; j = 0 pushes along +e_t, "
            "j = 1 along -e_t, j = 2 axially (+x_B low, -x_B high)",
        },
        "min_impulse_bit_Ns": rp.min_impulse_bit_Ns,
        "open_delay_s": rp.open_delay_s,
        "close_delay_s": rp.close_delay_s,
        "modulation": rp.modulation,
        "carry_subminimum": rp.carry_subminimum,
        "errors_1sigma": {"thrust_scale": rp.thrust_scale_sigma, "misalignment_deg": rp.misalignment_sigma_deg},
        "command": "RcsCommand: cycle_s and on_time_s[i] in [0, cycle_s] per thruster; the thruster fires "
        "for on_time_s[i] from the start of the cycle that begins when ACT receives the command",
        "source": act_src,
    }


def _sensors(scen) -> dict:
    from atlas_sen.params import Params as SenParams

    p, src = _params_of(scen, "sen", SenParams, "atlas_sen.module:SenModule")
    out = {
        "source": src,
        "frame_rule": "a sensor frame S has +z_S = boresight_b; +x_S = right_b orthogonalised against the "
        "boresight; +y_S completes the right-handed frame (image rows grow along +y_S, "
        "columns along +x_S); position_b_m is the sensor origin in B [m]",
    }
    notes = {
        "imu": "ImuMeasurement over (stamp - dt_s, stamp]: dtheta_b_rad the angle increment of B relative "
        "to I, dv_b_mps the velocity increment of the specific force (the non-gravitational "
        "acceleration: add gravity yourself), both in B",
        "star_tracker": "StarTracker.q_ib_meas = q_IB at header.stamp, the measurement epoch; the message "
        "arrives one link latency later",
        "absnav": "CraterBearings: unit line-of-sight vectors to craters in the camera frame C (q_bc, "
        "r_cb_b_m give its mounting) and the catalogued crater centres in M",
        "relnav": "VisualOdometry: unit direction of the camera motion between key frames, camera frame",
        "hda": "HdaTarget: the safe landing target in L chosen by the hazard lidar",
        "radar_altimeter": "Altimeter.range_m: slant range from position_b_m along boresight_b to the first "
        "terrain return; valid within [min_range_m, max_range_m] and below max_incidence_deg",
        "laser_altimeter": "as the radar altimeter, pencil beam",
        "doppler": "DopplerRadar.v_beam_mps[k] = beam_dir_b[k] . (v_BM_B + omega_BI_B x position_b_m): the "
        "velocity of the antenna relative to the surface along beam k, positive away from the "
        "vehicle (towards the ground while descending, so a vertical descent gives positive "
        "values); with three or more valid beams v_BM_B solves beam_dir_b v = v_beam",
        "lcns": "LcnsMeasurement: pseudoranges and range rates to lunar navigation satellites",
    }
    for name, note in notes.items():
        d = _plain(getattr(p, name))
        d["convention"] = note
        out[name] = d
    out["camera"] = _camera(scen, p.camera)
    return out


def _camera(scen, cam) -> dict:
    """The rendered images of the navigation cameras (atlas_sen.cameras): the render figures, the
    run's Sun as a direction in M, and the image conventions a vision node needs."""
    from atlas_sen.render.camera import sun_direction_M

    lat, lon = scen.site["lat_deg"], scen.site["lon_deg"]
    return {
        **_plain(cam),
        "sun_dir_M": _plain(sun_direction_M(lat, lon, cam.sun_elevation_deg, cam.sun_azimuth_deg)),
        "convention": "sensor_msgs/Image mono8 of the crater camera (mount: absnav) and the VO camera "
        "(mount: relnav) at the truth pose of the stamp, where render is true: rows along +y_C, "
        "columns along +x_C, pinhole f = (N/2) / tan(fov_deg/2), CameraInfo K in ROS's pixel "
        "convention (pixel centres on integers: principal point N/2 - 0.5); sun_dir_M the unit "
        "vector to the Sun in M, fixed for the run (sun_elevation_deg above the site's horizon, "
        "sun_azimuth_deg from north toward east); fixed exposure, no noise or blur",
    }


def _initial_state(scen) -> dict:
    """The nominal initial state the GNC role is given (before its own initial-error draw)."""
    gnc = _role_module(scen, "gnc")
    site = frames.Site(scen.site["lat_deg"], scen.site["lon_deg"], scen.site.get("height_m", 0.0))
    init = dict((gnc.params or {}).get("init") or {})
    from atlas_gnc.params import InitError

    defaults = InitError()
    if init.get("start_r_L_m") is not None:
        r_L = np.asarray(init["start_r_L_m"], float)
        v_L = np.asarray(init.get("start_v_L_mps", defaults.start_v_L_mps), float)
        q_LB = frames.qnormalize(np.asarray(init.get("start_q_LB", defaults.start_q_LB), float))
        r_I, v_I = site.site_to_inertial(0.0, r_L, v_L)
        q_IB = frames.qnormalize(frames.qmul(frames.dcm_to_quat(site.C_IL(0.0)), q_LB))
        w_B = np.zeros(3)
        source = f"modules.{gnc.name}.params.init.start_r_L_m / start_v_L_mps / start_q_LB"
    else:
        r_I, v_I, q_IB, w_B = (np.asarray(a, float) for a in initial_state(mission_from(scen.mission), site))
        r_L, v_L = site.inertial_to_site(0.0, r_I, v_I)
        q_LB = frames.qnormalize(frames.qmul(frames.dcm_to_quat(site.C_IL(0.0).T), q_IB))
        source = "atlas_core.mission.initial_state(mission, site): periselene of the descent orbit"
    return {
        "t_ns": 0,
        "source": source,
        "r_BI_I_m": _plain(r_I),
        "v_BI_I_mps": _plain(v_I),
        "q_IB": _plain(q_IB),
        "omega_BI_B_radps": _plain(w_B),
        "r_BL_L_m": _plain(r_L),
        "v_BL_L_mps": _plain(v_L),
        "q_LB": _plain(q_LB),
        "convention": "nominal state of B at t = 0, as told to the GNC; the truth starts there plus the "
        "DKE dispersions of the scenario, and atlas_gnc adds its own initial-error draw "
        f"(modules.{gnc.name}.params.init.position_m / velocity_mps / attitude_deg, 1-sigma)",
        "init_sigma": {k: init.get(k, getattr(defaults, k)) for k in ("position_m", "velocity_mps", "attitude_deg")},
    }


def _interface(scen) -> dict:
    from atlas_sim.run.schedule import Plan

    plan = Plan(scen)
    links = plan.links

    def desc(tp):
        l = links[tp]
        return {
            "topic": tp,
            "type": l.type,
            "producer": l.producer,
            "consumers": list(l.consumers),
            "period_s": l.period_ns / 1e9,
            "offset_s": l.offset_ns / 1e9,
            "latency_s": l.latency_ns / 1e9,
        }

    return {
        m.name: {
            "role": m.role,
            "period_s": m.period_ns / 1e9,
            "offset_s": m.offset_ns / 1e9,
            "inputs": [desc(tp) for tp in plan.inputs[m.name]],
            "outputs": [desc(tp) for tp in plan.outputs[m.name]],
        }
        for m in scen.modules
    }


def _telemetry() -> dict:
    from atlas_sim.run import summary

    return {
        "nav_error": {
            k: {"estimate": f"GncTelemetry.{e}", "truth": f"TruthState.{t}", "measure": how}
            for k, (e, t, how) in summary.NAV_ERROR_FIELDS.items()
        },
        "nav_error_when": "the last /atlas/gnc/telemetry message of the run against the last /atlas/dke/truth",
        "touchdown_target": "GncTelemetry.r_target_l_m of the last telemetry message: miss_m is the horizontal "
        "distance between the touchdown point and it (publish zeros to aim at the site)",
        "touchdown_criteria": dict(summary.CRITERIA),
        "analysis": "./atlas analyze also reads r_bi_i_est_m, v_bi_i_est_mps, q_ib_est, cov_diag "
        "(dp, dv, dtheta variances first) and mode_name (phase segments) when present",
    }


def vehicle_data(scen) -> dict:
    """The ICD data of ``scen`` as a JSON-able mapping (see the module docstring)."""
    veh = scen.vehicle
    site = frames.Site(scen.site["lat_deg"], scen.site["lon_deg"], scen.site.get("height_m", 0.0))
    feet = np.asarray(veh.feet_B_m, float)
    return {
        "format": FORMAT,
        "scenario": scen.name,
        "doc": "docs/ICD.md",
        "frames": _frames(site),
        "moon": _moon(),
        "site": {**{k: float(v) for k, v in scen.site.items()}, "radius_m": site.radius_m + site.height_m},
        "vehicle": {
            "dry_mass_kg": veh.dry_mass_kg,
            "dry_com_B_m": _plain(veh.dry_com_B_m),
            "dry_inertia_B_kgm2": _plain(veh.dry_inertia_B_kgm2),
            "main_tank_positions_B_m": _plain(veh.main_tank_positions_B_m),
            "main_tank_radius_m": veh.main_tank_radius_m,
            "main_propellant_kg": _plain(veh.main_propellant_kg),
            "propellant_density_kgpm3": veh.propellant_density_kgpm3,
            "rcs_tank_position_B_m": _plain(veh.rcs_tank_position_B_m),
            "rcs_propellant_kg": veh.rcs_propellant_kg,
            "feet_B_m": _plain(veh.feet_B_m),
            "standing_height_m": float(-feet[:, 0].min()),
            "standing_height_note": "height of the origin of B above flat terrain when the vehicle stands "
            "upright on its feet",
            "initial": _mass_properties(veh),
            "initial_note": "mass, centre of mass and inertia about it at t = 0, slosh masses at rest",
        },
        "main_engines": _engines(scen, veh),
        "rcs": _rcs(scen, veh),
        "sensors": _sensors(scen),
        "initial_state": _initial_state(scen),
        "interface": _interface(scen),
        "telemetry": _telemetry(),
    }


def write_vehicle_data(scen, run_dir: str) -> str:
    """Write ``run_dir/vehicle_data.json`` for ``scen`` and return its absolute path."""
    path = os.path.abspath(os.path.join(run_dir, FILE_NAME))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(vehicle_data(scen), fh, indent=1, allow_nan=False)
        fh.write("\n")
    os.replace(tmp, path)
    return path


def main(argv=None) -> int:
    """``./atlas python -m atlas_sim.run.icd SCENARIO [--out DIR]``: the data of a scenario without a run."""
    import argparse
    import sys

    from atlas_sim.run.scenario import load

    ap = argparse.ArgumentParser(prog="python -m atlas_sim.run.icd", description="Write or print the ICD vehicle data.")
    ap.add_argument("scenario")
    ap.add_argument("--out", help="directory to write vehicle_data.json into (default: print it)")
    args = ap.parse_args(argv)
    try:
        scen = load(args.scenario)
    except ConfigError as exc:
        print(f"atlas: scenario refused: {exc}", file=sys.stderr)
        return 2
    if args.out:
        print(write_vehicle_data(scen, args.out))
    else:
        json.dump(vehicle_data(scen), sys.stdout, indent=1, allow_nan=False)
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
