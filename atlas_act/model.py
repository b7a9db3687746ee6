"""The actuator model: main engines + RCS + tanks -> one profile per actuator cycle.

Purpose
    Combines atlas_act.main_engine, atlas_act.rcs and atlas_act.propellant into the
    cycle output that DKE integrates: piecewise-linear force and torque about the body
    origin, and the mass flow per tank (4 main + RCS), over [t, t + P) exactly.

Interface (time is an argument; no clock)
    ``reset()``, ``command_me(t_ns, on, throttle)``, ``command_rcs(on_time_s)`` (valid
    commands only: see atlas_act.command), ``update(t_ns) -> CycleOutput``,
    ``gauge()``; for the module's step, ``cycle_args(gate, cmd_i, cmd_f, recommand)`` once,
    then per step atlas_act.cycle.act_cycle(t_ns, *args) (the gate on the unpacked commands,
    then the cycle and the gauging, in one kernel call) and ``finish_py`` for a cycle it
    hands back; the results packed in ``out_f`` / ``grid`` / ``out_i`` / ``gauge_out``
    (atlas_act.cycle.pack_offsets_to).

State
    Preallocated arrays, updated in place, shared by the kernel and the Python path
    (``update_py``, which finishes the cycles the kernel hands back): the engines' ``ei``,
    ``ef`` (atlas_act.main_engine), the RCS ``rcs.state``, ``rcs.flags``, the tanks
    ``tanks.x``, the depletion flags ``flags``.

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

from atlas_act import cycle as cy
from atlas_act import errors as err
from atlas_act import profile as pl
from atlas_act.command import IN_HAS_ME, IN_HAS_RCS, IN_I_SIZE
from atlas_act.cycle import total_profile
from atlas_act.main_engine import MAX_PIECES, OFF, Engine, advance_group
from atlas_act.propellant import Gauge, Tanks
from atlas_act.rcs import Rcs
from atlas_core.rcs_geometry import force_torque_matrix
from atlas_core.frames import G0_MPS2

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
        self.ei = np.zeros((self.n_eng, 2), dtype=np.int64)  # [phase, event time ns] per engine
        self.ef = np.zeros((self.n_eng, 3))  # [y, u, target] per engine
        self.engines = [
            Engine(pe, F, self.eng_err.scale[i], self.eng_err.bias_N[i], state=(self.ei, self.ef, i))
            for i in range(self.n_eng)
        ]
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
        # --- the cycle kernel: parameters, work and output buffers
        e0 = self.engines[0]
        ci = np.zeros(cy.C_SIZE, dtype=np.int64)
        ci[cy.C_P], ci[cy.C_ON_DELAY], ci[cy.C_OFF_DELAY] = self.P, e0.on_delay_ns, e0.off_delay_ns
        ci[cy.C_T_FIRE], ci[cy.C_CARRY] = self.rcs.t_fire_ns, int(self.rcs.carry_on)
        ci[cy.C_DO], ci[cy.C_DC], ci[cy.C_PWM] = self.rcs.do, self.rcs.dc, int(self.rcs.pwm)
        ci[cy.C_SHUTOFF] = int(params.invalid_command_policy == "shutoff")
        cf = np.zeros(cy.CF_SIZE)
        cf[cy.CF_TAU_ON], cf[cy.CF_TOL], cf[cy.CF_RATE], cf[cy.CF_F_MAX] = e0.tau_on, e0.tol, e0.rate, e0.F_max
        cf[cy.CF_TMIN], cf[cy.CF_TMAX], cf[cy.CF_PERIOD_S] = pe.throttle_min, pe.throttle_max, self.P / 1e9
        self._ci, self._cf = ci, cf
        self._enabled = np.array([int(bool(v)) for v in self.enabled], dtype=np.int64)
        self._gains = np.array([e.gain for e in self.engines])
        self._biases = np.array([e.bias_frac for e in self.engines])
        self._g_eng = np.ascontiguousarray(self.g_eng)
        rows = 4 * MAX_PIECES + self.n_rcs + 8  # bound of the segments of a cycle (the Python path's too)
        self.grid = np.zeros(rows + 1, dtype=np.int64)
        self._S, self._E = np.zeros((rows, 8)), np.zeros((rows, 8))
        nt = self.n_main_tanks + 1
        self._mdot_S, self._mdot_E = np.zeros((rows, nt)), np.zeros((rows, nt))
        self._integ = np.zeros(8)
        self.out_i = np.zeros(cy.O_I_SIZE, dtype=np.int64)
        self.gauge_out = np.zeros(nt + 1)  # measured [per tank, total] [kg] (cycle with a gauging)
        self.out_f = np.zeros(cy.pack_layout(self.n_eng, self.n_rcs, nt, rows)[-1])
        self._r_work = np.zeros((4, self.n_rcs), dtype=np.int64)
        # no gate: a model commanded directly (command_me / command_rcs)
        self._no_cmd_i = np.full(IN_I_SIZE, -1, dtype=np.int64)
        self._no_cmd_i[[IN_HAS_ME, IN_HAS_RCS]] = 0
        self._no_cmd_f = np.zeros(self.n_eng + 1 + self.n_rcs)
        self._no_gate = (np.zeros(2 * self.n_eng), np.zeros(self.n_rcs), np.zeros(1, dtype=np.int64))
        self.flags = np.zeros(2, dtype=np.int64)  # [main depleted, RCS depleted]
        self.rcs_on_time_cmd_s = np.zeros(self.n_rcs)
        self.rcs_forced_s = np.zeros(self.n_rcs)  # on-time a failed thruster gives whatever it is commanded
        # the healthy values the faults replace (set_faults)
        self._health0 = self._enabled.copy()
        self._gains0, self._biases0 = self._gains.copy(), self._biases.copy()
        self._lag0 = [(e.tau_on, e.rate, e.gain, e.bias_frac) for e in self.engines]
        self._GT0 = self.rcs.GT.copy()
        self.reset()

    @property
    def python_path(self) -> bool:
        """True: every cycle runs ``update_py`` after the kernel's gate and commands (the
        reference of the tests)."""
        return bool(self._ci[cy.C_PYTHON])

    @python_path.setter
    def python_path(self, on: bool) -> None:
        self._ci[cy.C_PYTHON] = int(on)

    main_depleted = property(lambda s: bool(s.flags[0]), lambda s, v: s.flags.__setitem__(0, int(v)))
    rcs_depleted = property(lambda s: bool(s.flags[1]), lambda s, v: s.flags.__setitem__(1, int(v)))

    def reset(self) -> None:
        for e in self.engines:
            e.reset()
        self.rcs.reset()
        self.tanks.reset()
        self.rcs_on_time_cmd_s[:] = 0.0
        self.flags[:] = 0
        # the kernel's arguments after the gate's (the state arrays of this run)
        self._state_args = (
            self._enabled,
            self.ei,
            self.ef,
            self._gains,
            self._biases,
            self._g_eng,
            self.rcs.GT,
            self.rcs.state,
            self.rcs.flags,
            self.rcs_on_time_cmd_s,
            self.rcs_forced_s,
            self.tanks.x,
            self.flags,
            *self._group_work,
            self._r_work,
            self.rcs._rows,
            self.rcs._b,
            self.rcs._v,
            self.grid,
            self._S,
            self._E,
            self._mdot_S,
            self._mdot_E,
            self._integ,
            self.gauge_model.par,
            self.gauge_model.draws,
            self.out_i,
            self.out_f,
            self.gauge_out,
        )
        self._own_args = self.cycle_args()

    # ----------------------------------------------------------------- faults
    def set_faults(self, active) -> None:
        """Put in force the faults ``active`` (atlas_core.faults.Fault of the units
        ``main_engine.<i>`` and ``rcs.<j>``, in list order) and restore every unit they leave.

        Main engine: ``off`` (commands taken, no thrust: the engine shuts down as commanded
        off), ``stuck`` (holds its state, commands ignored), ``thrust_loss`` (thrust and bias
        scaled by 1 - f), ``slow_response`` (lag time constant times k, throttle rate over k).
        RCS thruster: ``stuck_off`` (no thrust, no flow), ``stuck_on`` (fires the whole cycle,
        whatever it is commanded), ``leak`` (fires at least the fraction f of each cycle)."""
        health, gains, biases = self._enabled, self._gains, self._biases
        health[:] = self._health0
        gains[:] = self._gains0
        biases[:] = self._biases0
        for e, (tau, rate, gain, bias) in zip(self.engines, self._lag0):
            e.tau_on, e.rate, e.gain, e.bias_frac = tau, rate, gain, bias
        GT = self.rcs.GT
        GT[:] = self._GT0
        self.rcs_forced_s[:] = 0.0
        P_s = self.P / NS
        for f in active:
            i = f.number
            if f.kind == "main_engine":
                if health[i] == cy.ENG_DISABLED:
                    continue
                e = self.engines[i]
                if f.mode == "off":
                    health[i] = cy.ENG_FAILED_OFF
                elif f.mode == "stuck":
                    health[i] = cy.ENG_STUCK
                elif f.mode == "thrust_loss":
                    gains[i] *= 1.0 - f.magnitude
                    biases[i] *= 1.0 - f.magnitude
                    e.gain, e.bias_frac = float(gains[i]), float(biases[i])
                elif f.mode == "slow_response":
                    if health[i] == cy.ENG_OK:
                        health[i] = cy.ENG_SLOW
                    e.tau_on *= f.magnitude
                    e.rate /= f.magnitude
            elif f.kind == "rcs":
                if f.mode == "stuck_off":
                    GT[i] = 0.0
                elif f.mode == "stuck_on":
                    self.rcs_forced_s[i] = P_s
                elif f.mode == "leak":
                    self.rcs_forced_s[i] = max(self.rcs_forced_s[i], f.magnitude * P_s)
        self.rcs.GT_per_ns[:] = GT / float(self.P)

    # ----------------------------------------------------------------- commands
    def command_me(self, t_ns: int, on, throttle) -> None:
        """Apply a valid main-engine command at t_ns (throttle already in range)."""
        if self.main_depleted:
            return
        for i, e in enumerate(self.engines):
            h = int(self._enabled[i])
            if h != cy.ENG_STUCK:
                e.command(t_ns, bool(on[i]) and h in (cy.ENG_OK, cy.ENG_SLOW), float(throttle[i]))

    def command_rcs(self, on_time_s) -> None:
        """Set the on-times [s] (24,) of the coming cycle(s) (valid, in [0, P])."""
        self.rcs_on_time_cmd_s[:] = np.maximum(np.asarray(on_time_s, dtype=float), self.rcs_forced_s)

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

    def cycle_args(self, gate=None, cmd_i=None, cmd_f=None, recommand: bool = False) -> tuple:
        """The arguments of atlas_act.cycle.act_cycle after the time, bound once: with a
        ``gate`` (atlas_act.command.CommandGate) and the arrays the commands of a step are
        unpacked into (``cmd_i``, ``cmd_f``, layout atlas_act.command ``IN_*``), the gate runs
        first and, with ``recommand``, the engines and the RCS take its command in force;
        without, the model keeps the commands of ``command_me`` / ``command_rcs``. Bind them
        again after ``reset()``."""
        if gate is None:
            g_me, g_rcs, g_count = self._no_gate
            cmd_i, cmd_f = self._no_cmd_i, self._no_cmd_f
        else:
            g_me, g_rcs, g_count = gate.me_state, gate.rcs_on_time_s, gate.count
        return (bool(recommand), self._ci, self._cf, cmd_i, cmd_f, g_me, g_rcs, g_count, *self._state_args)

    def cycle(self, t_ns: int, args: tuple | None = None) -> int:
        """Run one actuator cycle [t_ns, t_ns + P) (``args``: of ``cycle_args``, default
        none: no gate); returns the number of segments n. The results are in
        ``grid[: n + 1]``, ``out_f`` (at the offsets ``out_i[O_OFFSETS:]``,
        atlas_act.cycle.pack_offsets_to) and ``out_i`` (faults, non-finite, engines on)."""
        n = cy.act_cycle(t_ns, *(args or self._own_args))
        if n == cy.FALLBACK:
            n = self.finish_py(t_ns)
        return n

    def finish_py(self, t_ns: int, gauge_row: int = -1) -> int:
        """Finish a cycle the kernel handed back (``FALLBACK``: the commands applied) on the
        Python path, with the gauging of draws row ``gauge_row`` (-1: none); returns n, the
        results where the kernel puts them."""
        n = self._pack(self.update_py(t_ns))
        if gauge_row >= 0:
            per_tank, total, _ = self.gauge_model.measure(self.tanks.all_kg(), gauge_row)
            self.gauge_out[:-1] = per_tank
            self.gauge_out[-1] = total
        return n

    def _pack(self, out: CycleOutput) -> int:
        """Write a cycle of the Python path into the kernel's output buffers; returns n."""
        n = len(out.t_ns) - 1
        offs = self.out_i[cy.O_OFFSETS :]
        cy.pack_offsets_to(self.n_eng, self.n_rcs, self.n_main_tanks + 1, n, offs)
        o = offs.tolist()
        f = self.out_f
        self.grid[: n + 1] = out.t_ns
        f[o[0] : o[1]] = out.thrust_me_N
        f[o[1] : o[2]] = out.rcs_on_time_s
        f[o[2] : o[3]] = out.impulse_B_Ns
        for k, a in enumerate(
            (
                out.force_start_B_N,
                out.force_end_B_N,
                out.torque_start_B_Nm,
                out.torque_end_B_Nm,
                out.mdot_start_kgps,
                out.mdot_end_kgps,
            )
        ):
            f[o[3 + k] : o[4 + k]] = np.asarray(a).ravel()
        self.out_i[cy.O_NONFINITE] = int(out.nonfinite)
        self.out_i[cy.O_ON_BITS] = sum(1 << i for i, on in enumerate(out.me_on) if on)
        return n

    def update(self, t_ns: int) -> CycleOutput:
        """Run one actuator cycle [t_ns, t_ns + P) with the commands in force."""
        n = self.cycle(t_ns)
        o = self.out_i[cy.O_OFFSETS :].tolist()
        f = self.out_f
        nt = self.n_main_tanks + 1
        bits = int(self.out_i[cy.O_ON_BITS])
        return CycleOutput(
            t_ns=self.grid[: n + 1].copy(),
            force_start_B_N=f[o[3] : o[4]].reshape(n, 3).copy(),
            force_end_B_N=f[o[4] : o[5]].reshape(n, 3).copy(),
            torque_start_B_Nm=f[o[5] : o[6]].reshape(n, 3).copy(),
            torque_end_B_Nm=f[o[6] : o[7]].reshape(n, 3).copy(),
            mdot_start_kgps=f[o[7] : o[8]].reshape(n, nt).copy(),
            mdot_end_kgps=f[o[8] : o[9]].reshape(n, nt).copy(),
            thrust_me_N=f[o[0] : o[1]].copy(),
            me_on=[bool(bits >> i & 1) for i in range(self.n_eng)],
            rcs_on_time_s=f[o[1] : o[2]].copy(),
            impulse_B_Ns=f[o[2] : o[3]].copy(),
            main_depleted=self.main_depleted,
            rcs_depleted=self.rcs_depleted,
            nonfinite=bool(self.out_i[cy.O_NONFINITE]),
        )

    def update_py(self, t_ns: int) -> CycleOutput:
        """The cycle in Python (numpy and the part kernels), the commands already applied:
        the cases ``atlas_act.cycle.act_cycle`` hands back, and the reference it is tested
        against."""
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
