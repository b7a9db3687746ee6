"""The actuator model: main engines + RCS + tanks -> one profile per actuator cycle.

Purpose
    Combines atlas_act.main_engine, atlas_act.rcs and atlas_act.propellant into the
    cycle output that DKE integrates: piecewise-linear force and torque about the body
    origin, and the mass flow per tank (4 main + RCS), over [t, t + P) exactly.

Interface (time is an argument; no clock)
    ``reset()``, ``command_me(t_ns, on, throttle)``, ``command_rcs(on_time_s)`` (valid
    commands only: see atlas_act.command), ``update(t_ns) -> CycleOutput``,
    ``gauge()``.

Propellant
    Per cycle, the main-engine profile is cut where it would use more than the main
    tanks hold, the RCS profile likewise for the RCS tank; after the cut the flow and
    thrust of that system are zero and stay zero (flame-out). The tanks are debited with
    exactly the integral of the emitted mass flow, the quantity DKE integrates.

Pure numpy; no ROS import.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from atlas_act import errors as err
from atlas_act import profile as pl
from atlas_act.main_engine import Engine
from atlas_act.propellant import Gauge, Tanks
from atlas_act.rcs import Rcs
from atlas_act.rcs_geometry import force_torque_matrix, thruster_layout

G0_MPS2 = 9.80665
NS = 1_000_000_000
R_REF_B_M = np.zeros(3)


@dataclass
class CycleOutput:
    """One actuator cycle. Arrays per segment k of n; torques about the body origin."""

    t_ns: np.ndarray             # (n+1,) int64 boundaries [ns]
    force_start_B_N: np.ndarray  # (n, 3)
    force_end_B_N: np.ndarray    # (n, 3)
    torque_start_B_Nm: np.ndarray  # (n, 3)
    torque_end_B_Nm: np.ndarray    # (n, 3)
    mdot_start_kgps: np.ndarray  # (n, 5): 4 main tanks, RCS tank
    mdot_end_kgps: np.ndarray    # (n, 5)
    thrust_me_N: np.ndarray      # (3,) realised thrust per engine at the cycle end
    me_on: list                  # (3,) engine state
    rcs_on_time_s: np.ndarray    # (24,) realised on-time per thruster in the cycle
    impulse_B_Ns: np.ndarray     # (3,) total impulse of the cycle
    main_depleted: bool
    rcs_depleted: bool
    nonfinite: bool = False      # a non-finite value was produced and replaced by zero (never expected)


class ActuatorModel:
    """Main engines, RCS and tanks of one vehicle.

    Parameters
    ----------
    params : atlas_act.params.Params
    vehicle : atlas_sim.vehicle.Vehicle
    period_ns : int
        Actuator cycle [ns].
    rng_for : callable name -> numpy Generator
        The run's random streams (atlas_sim.seeding.stream(seed, module, name)).
    """

    def __init__(self, params, vehicle, period_ns: int, rng_for: Callable[[str], np.random.Generator]):
        self.params = params
        self.P = int(period_ns)
        pe, pr = params.main_engine, params.rcs
        r_e = np.asarray(vehicle.engine_positions_B_m, dtype=float)
        self.n_eng = len(r_e)
        if len(pe.enabled) != self.n_eng:
            raise ValueError(f"main_engine.enabled: {len(pe.enabled)} entries for {self.n_eng} engines")
        if pr.open_delay_s * NS >= self.P or pr.close_delay_s * NS >= self.P:
            raise ValueError("rcs.open_delay_s / close_delay_s: must be shorter than the actuator period")
        self.enabled = tuple(pe.enabled)
        # --- main engines: truth with per-run errors
        self.eng_err = err.draw_engine_errors(rng_for, pe, vehicle.engine_direction_B, vehicle.engine_isp_s, self.n_eng)
        F = vehicle.engine_thrust_max_N
        self.engines = [Engine(pe, F, self.eng_err.scale[i], self.eng_err.bias_N[i]) for i in range(self.n_eng)]
        d = self.eng_err.d_B
        # channel vector per unit thrust fraction: force(3), torque(3), main mass flow(1)
        # (channels: force(3), torque(3), main mass flow, RCS mass flow)
        self.g_eng = np.column_stack([F * d, F * np.cross(r_e - R_REF_B_M, d),
                                      F / (self.eng_err.isp_s * G0_MPS2), np.zeros(self.n_eng)])
        # --- RCS
        r_t, d_t = thruster_layout(pr.radius_m, pr.x_low_m, pr.x_high_m)
        self.rcs_err = err.draw_rcs_errors(rng_for, pr, d_t)
        F_i = vehicle.rcs_thrust_N * (1.0 + self.rcs_err.scale)
        B = force_torque_matrix(r_t, self.rcs_err.d_B, R_REF_B_M)
        G = np.vstack([B * F_i[None, :], np.zeros((1, len(F_i))), (F_i / (vehicle.rcs_isp_s * G0_MPS2))[None, :]])
        t_min = pr.min_impulse_bit_Ns / vehicle.rcs_thrust_N
        if pr.open_delay_s > pr.close_delay_s + t_min and pr.min_impulse_bit_Ns > 0:
            raise ValueError("rcs.open_delay_s: exceeds close_delay_s + minimum on-time (pulses would vanish)")
        self.rcs = Rcs(pr, self.P, G, t_min)
        self.n_rcs = self.rcs.n
        self.t_min_s = t_min
        # --- tanks and gauging
        self.tanks = Tanks(vehicle.main_propellant_kg, vehicle.rcs_propellant_kg)
        self.n_main_tanks = len(vehicle.main_propellant_kg)
        self.gauge_model = Gauge(params.gauging, self.n_main_tanks, rng_for(err.STREAM_GAUGE_BIAS),
                                 rng_for(err.STREAM_GAUGE_NOISE))
        self.reset()

    def reset(self) -> None:
        for e in self.engines:
            e.reset()
        self.rcs.reset()
        self.tanks.reset()
        self.rcs_on_time_cmd_s = np.zeros(self.n_rcs)
        self.main_depleted = False
        self.rcs_depleted = False

    # ----------------------------------------------------------------- commands
    def command_me(self, t_ns: int, on, throttle) -> None:
        """Apply a valid main-engine command at t_ns (throttle already in range)."""
        if self.main_depleted:
            return
        for i, e in enumerate(self.engines):
            e.command(t_ns, bool(on[i]) and self.enabled[i], float(throttle[i]))

    def command_rcs(self, on_time_s) -> None:
        """Set the on-times [s] (24,) of the coming cycle(s) (valid, in [0, P])."""
        self.rcs_on_time_cmd_s = np.asarray(on_time_s, dtype=float)

    # ----------------------------------------------------------------- cycle
    def update(self, t_ns: int) -> CycleOutput:
        t1 = t_ns + self.P
        # main engines
        parts = []
        for i, e in enumerate(self.engines):
            b, ys, ye = e.advance(t_ns, t1)
            if len(ys) == 1 and ys[0] == 0.0 and ye[0] == 0.0:
                continue
            g = self.g_eng[i]
            parts.append((np.asarray(b, dtype=np.int64), np.outer(ys, g), np.outer(ye, g)))
        if parts:
            main = pl.merge(parts)
            main_left = self.tanks.main_total_kg
            b, S, E, dep = pl.cut_at_mass(*main, col=6, mass_kg=main_left)
            main = (b, S, E)
            if dep:
                self.main_depleted = True
                for e in self.engines:
                    e.flameout()
        else:
            main = pl.constant(t_ns, t1, np.zeros(8))
        # RCS
        if self.rcs_depleted:
            rcs = pl.constant(t_ns, t1, np.zeros(8))
            on_s = np.zeros(self.n_rcs)
        else:
            rcs, on_s = self.rcs.step(t_ns, self.rcs_on_time_cmd_s)
            if rcs[1][:, 7].any():
                b, S, E, dep = pl.cut_at_mass(*rcs, col=7, mass_kg=self.tanks.rcs_kg)
                if dep:
                    self.rcs_depleted = True
                    rcs = (b, S, E)
                    # realised on-time after the cut: count only the segments left
                    h = np.diff(b) / NS
                    on_s = np.minimum(on_s, float(h[S[:, 7] > 0].sum()))
        grid, S, E = pl.merge([main, rcs])
        # tanks: debit exactly the emitted flows (what DKE integrates)
        w = self.tanks.feed_weights()
        h = np.diff(grid).astype(float) / NS
        m_main, m_rcs = (0.5 * h) @ (S[:, 6:8] + E[:, 6:8])
        self.tanks.draw(w * m_main, m_rcs)
        mdot_S = np.hstack([S[:, 6:7] * w[None, :], S[:, 7:8]])
        mdot_E = np.hstack([E[:, 6:7] * w[None, :], E[:, 7:8]])
        impulse = (0.5 * h) @ (S[:, 0:3] + E[:, 0:3])
        thrust = np.array([e.y * e.F_max for e in self.engines])
        nonfinite = not (np.isfinite(S).all() and np.isfinite(E).all() and np.isfinite(thrust).all())
        if nonfinite:
            S, E = np.nan_to_num(S, nan=0.0, posinf=0.0, neginf=0.0), np.nan_to_num(E, nan=0.0, posinf=0.0, neginf=0.0)
            mdot_S = np.nan_to_num(mdot_S, nan=0.0, posinf=0.0, neginf=0.0)
            mdot_E = np.nan_to_num(mdot_E, nan=0.0, posinf=0.0, neginf=0.0)
            impulse = np.nan_to_num(impulse, nan=0.0, posinf=0.0, neginf=0.0)
            thrust = np.nan_to_num(thrust, nan=0.0, posinf=0.0, neginf=0.0)
        return CycleOutput(
            t_ns=grid, force_start_B_N=S[:, 0:3], force_end_B_N=E[:, 0:3],
            torque_start_B_Nm=S[:, 3:6], torque_end_B_Nm=E[:, 3:6],
            mdot_start_kgps=mdot_S, mdot_end_kgps=mdot_E,
            thrust_me_N=thrust, me_on=[e.is_on for e in self.engines],
            rcs_on_time_s=on_s, impulse_B_Ns=impulse,
            main_depleted=self.main_depleted, rcs_depleted=self.rcs_depleted, nonfinite=nonfinite)

    def gauge(self):
        """Measured propellant: (per tank (5,), total, 1-sigma of the total) [kg]."""
        return self.gauge_model.measure(self.tanks.all_kg())
