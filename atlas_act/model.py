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

import math
from dataclasses import dataclass
from collections.abc import Callable

import numpy as np

from atlas_act import errors as err
from atlas_act import profile as pl
from atlas_act.main_engine import MAX_PIECES, OFF, Engine, advance_group
from atlas_act.propellant import Gauge, Tanks
from atlas_act.rcs import Rcs
from atlas_core.rcs_geometry import force_torque_matrix
from atlas_core.frames import G0_MPS2
from atlas_core.jit import kernel

NS = 1_000_000_000
R_REF_B_M = np.zeros(3)


@dataclass
class CycleOutput:
    """One actuator cycle. Arrays per segment k of n; torques about the body origin."""

    t_ns: np.ndarray  # (n+1,) int64 boundaries [ns]
    force_start_B_N: np.ndarray  # (n, 3)
    force_end_B_N: np.ndarray  # (n, 3)
    torque_start_B_Nm: np.ndarray  # (n, 3)
    torque_end_B_Nm: np.ndarray  # (n, 3)
    mdot_start_kgps: np.ndarray  # (n, 5): 4 main tanks, RCS tank
    mdot_end_kgps: np.ndarray  # (n, 5)
    thrust_me_N: np.ndarray  # (3,) realised thrust per engine at the cycle end
    me_on: list  # (3,) engine state
    rcs_on_time_s: np.ndarray  # (24,) realised on-time per thruster in the cycle
    impulse_B_Ns: np.ndarray  # (3,) total impulse of the cycle
    main_depleted: bool
    rcs_depleted: bool
    nonfinite: bool = False  # a non-finite value was produced and replaced by zero (never expected)


@kernel
def total_profile(mb, mS, mE, rb, rS, w_main, grid, S, E, mdot_S, mdot_E, integ):
    """The cycle output of the main-engine profile (mb, mS, mE) and the piecewise-constant
    RCS profile (rb, rS): their sum on one grid (grid, S, E), the mass flow per tank
    (main flow split by the feed weights w_main, then the RCS flow) and the integral of
    every channel over the cycle (integ, (8,)). Buffers preallocated; returns the number
    of segments."""
    n = pl.merge_linear_constant_into(mb, mS, mE, rb, rS, grid, S, E)
    m = S.shape[1]
    n_main = w_main.shape[0]
    for c in range(m):
        integ[c] = 0.0
    for k in range(n):
        h = (grid[k + 1] - grid[k]) * (0.5 / NS)
        for c in range(m):
            integ[c] += h * (S[k, c] + E[k, c])
        for t in range(n_main):
            mdot_S[k, t] = S[k, 6] * w_main[t]
            mdot_E[k, t] = E[k, 6] * w_main[t]
        mdot_S[k, n_main] = S[k, 7]
        mdot_E[k, n_main] = E[k, 7]
    return n


class ActuatorModel:
    """Main engines, RCS and tanks of one vehicle.

    Parameters
    ----------
    params : atlas_act.params.Params
    vehicle : atlas_core.vehicle.Vehicle
    period_ns : int
        Actuator cycle [ns].
    rng_for : callable name -> numpy Generator
        The run's random streams (atlas_core.seeding.stream(seed, module, name)).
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
        self._zero8 = np.zeros(8)
        self._group_work = (
            np.empty(MAX_PIECES + 1, dtype=np.int64),
            np.empty((MAX_PIECES, self.n_eng)),
            np.empty((MAX_PIECES, self.n_eng)),
        )
        d = self.eng_err.d_B
        # channel vector per unit thrust fraction: force(3), torque(3), main mass flow(1)
        # (channels: force(3), torque(3), main mass flow, RCS mass flow)
        self.g_eng = np.column_stack(
            [F * d, F * np.cross(r_e - R_REF_B_M, d), F / (self.eng_err.isp_s * G0_MPS2), np.zeros(self.n_eng)]
        )
        # --- RCS
        r_t, d_t = vehicle.rcs_layout()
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
        self._lin_b = np.zeros(2, dtype=np.int64)  # a one-piece main-engine profile
        self._lin_S, self._lin_E = np.zeros((1, 8)), np.zeros((1, 8))
        self.gauge_model = Gauge(
            params.gauging, self.n_main_tanks, rng_for(err.STREAM_GAUGE_BIAS), rng_for(err.STREAM_GAUGE_NOISE)
        )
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
    def _engines(self, t_ns: int, t1: int):
        """The engines over the cycle: ("lin", (S, E)) for one linear piece, each (8,),
        or ("pl", (b, S, E)) for a multi-piece profile (channels as g_eng)."""
        g = self.g_eng
        # engines that are off (and stay off) contribute nothing: leave them out
        idx = [i for i, e in enumerate(self.engines) if e.phase != OFF]
        if not idx:
            return "lin", (self._zero8, self._zero8)
        if len(idx) < self.n_eng:
            g = g[idx]
        group = advance_group([self.engines[i] for i in idx], t_ns, t1, self._group_work)
        if group is not None:
            b, ys, ye = group
            if len(b) == 2:
                return "lin", (ys[0] @ g, ye[0] @ g)
            return "pl", (b.copy(), ys @ g, ye @ g)
        g = self.g_eng
        pieces = [e.advance(t_ns, t1) for e in self.engines]
        if all(len(ys) == 1 for _, ys, _ in pieces):
            return "lin", (np.array([p[1][0] for p in pieces]) @ g, np.array([p[2][0] for p in pieces]) @ g)
        live = [i for i, (_, ys, ye) in enumerate(pieces) if not (len(ys) == 1 and ys[0] == 0.0 and ye[0] == 0.0)]
        b0 = pieces[live[0]][0]
        if all(pieces[i][0] == b0 for i in live):
            gl = g[live]
            return "pl", (
                np.array(b0, dtype=np.int64),
                np.array([pieces[i][1] for i in live]).T @ gl,
                np.array([pieces[i][2] for i in live]).T @ gl,
            )
        parts = [
            (np.asarray(pieces[i][0], dtype=np.int64), np.outer(pieces[i][1], g[i]), np.outer(pieces[i][2], g[i]))
            for i in live
        ]
        return "pl", pl.merge(parts)

    def update(self, t_ns: int) -> CycleOutput:
        """Run one actuator cycle [t_ns, t_ns + P) with the commands in force."""
        t1 = t_ns + self.P
        P_s = self.P / NS
        # ---- main engines; cut where the main tanks run dry (once per run)
        kind, main = self._engines(t_ns, t1)
        if kind == "lin":
            main_int = 0.5 * P_s * (main[0] + main[1])
        else:
            main_int = pl.integral(*main)
        m_need = float(main_int[6])
        if m_need > self.tanks.main_total_kg:
            if kind == "lin":
                main = (np.array([t_ns, t1], dtype=np.int64), main[0][None, :], main[1][None, :])
                kind = "pl"
            b, S, E, _ = pl.cut_at_mass(*main, col=6, mass_kg=self.tanks.main_total_kg)
            main = (b, S, E)
            self.main_depleted = True
            for e in self.engines:
                e.flameout()
        # ---- RCS (constant segments; integrals straight from the on-times)
        if self.rcs_depleted:
            z = np.zeros((1, 8))
            rcs = (np.array([t_ns, t1], dtype=np.int64), z, z)
            on_s = np.zeros(self.n_rcs)
        else:
            rcs, on_s = self.rcs.step(t_ns, self.rcs_on_time_cmd_s)
            if float(on_s @ self.rcs.GT[:, 7]) > self.tanks.rcs_kg:  # RCS propellant of the cycle
                b, S, E, dep = pl.cut_at_mass(*rcs, col=7, mass_kg=self.tanks.rcs_kg)
                if dep:
                    self.rcs_depleted = True
                    rcs = (b, S, E)
                    hb = (b[1:] - b[:-1]) / NS
                    on_s = np.minimum(on_s, float(hb[S[:, 7] > 0].sum()))
        # ---- total on one grid, its integral and the flow per tank
        if kind == "lin":
            mb = self._lin_b
            mb[0], mb[1] = t_ns, t1
            self._lin_S[0], self._lin_E[0] = main
            main = (mb, self._lin_S, self._lin_E)
        if rcs[1] is not rcs[2]:  # an RCS depletion cut (once per run): linear RCS segments
            main = pl.merge([main, rcs])
            rcs = (np.array([t_ns, t1], dtype=np.int64), np.zeros((1, 8)), None)
        w = self.tanks.feed_weights()
        rows = len(main[0]) + len(rcs[0]) - 2
        grid = np.empty(rows + 1, dtype=np.int64)
        S, E = np.empty((rows, 8)), np.empty((rows, 8))
        mdot_S, mdot_E = np.empty((rows, self.n_main_tanks + 1)), np.empty((rows, self.n_main_tanks + 1))
        integ = np.empty(8)
        n = total_profile(
            main[0],
            np.ascontiguousarray(main[1]),
            np.ascontiguousarray(main[2]),
            rcs[0],
            np.ascontiguousarray(rcs[1]),
            w,
            grid,
            S,
            E,
            mdot_S,
            mdot_E,
            integ,
        )
        if n < rows:
            grid, S, E, mdot_S, mdot_E = grid[: n + 1], S[:n], E[:n], mdot_S[:n], mdot_E[:n]
        # ---- tanks: debit exactly the emitted flows (what DKE integrates)
        self.tanks.draw_fed(float(integ[6]), float(integ[7]))
        if self.main_depleted:
            self.tanks.empty_main()  # rounding residue of the cut (< 1e-15 kg)
        if self.rcs_depleted:
            self.tanks.rcs_kg = 0.0
        thrust = [e.y * e.F_max for e in self.engines]
        # a non-finite value in a part (engines, RCS) makes its integral non-finite
        nonfinite = not (math.isfinite(float(integ.sum())) and math.isfinite(sum(thrust)))
        if nonfinite:
            fix = lambda x: np.nan_to_num(np.asarray(x, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)  # noqa: E731
            S, E, mdot_S, mdot_E, integ, thrust = map(fix, (S, E, mdot_S, mdot_E, integ, thrust))
        return CycleOutput(
            t_ns=grid,
            force_start_B_N=S[:, 0:3],
            force_end_B_N=E[:, 0:3],
            torque_start_B_Nm=S[:, 3:6],
            torque_end_B_Nm=E[:, 3:6],
            mdot_start_kgps=mdot_S,
            mdot_end_kgps=mdot_E,
            thrust_me_N=np.array(thrust),
            me_on=[e.is_on for e in self.engines],
            rcs_on_time_s=on_s,
            impulse_B_Ns=integ[0:3],
            main_depleted=self.main_depleted,
            rcs_depleted=self.rcs_depleted,
            nonfinite=nonfinite,
        )

    def gauge(self):
        """Measured propellant: (per tank (5,), total, 1-sigma of the total) [kg]."""
        return self.gauge_model.measure(self.tanks.all_kg())
