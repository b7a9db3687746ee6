"""ACT adapter: GNC commands in, actuator profile / telemetry / gauging out.

The one place where atlas_msgs messages meet the pure models (atlas_act.model,
atlas_act.command). Each step: unpack the latest due command of each topic into the
kernel's input arrays (an earlier one, or one that does not unpack, goes through the
Python gate), run the gate (validation and the invalid-command policy) and the cycle in
one kernel call (atlas_act.cycle.act_cycle), and wrap copies of its output arrays into
the messages; a refused command's reason is built in Python only then. Runs unchanged in the composed runner and in the
generic ROS 2 node (atlas_sim.ros.node).

Inputs: /atlas/gnc/me_cmd (MainEngineCommand), /atlas/gnc/rcs_cmd (RcsCommand); an empty
or missing list holds the command in force. Outputs: /atlas/act/profile every step,
/atlas/act/telemetry every step, /atlas/act/gauging when due. A refused command gives an
atlas_msgs/Event (source "act", kind "fault") and counts in the telemetry; it never
raises.
"""

from __future__ import annotations

import itertools
import json
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from atlas_act.command import (
    IN_GAUGE_ROW,
    IN_HAS_ME,
    IN_HAS_RCS,
    IN_I_SIZE,
    IN_ON_BITS,
    CommandGate,
    Fault,
    check_me,
    check_rcs,
)
from atlas_act.cycle import FALLBACK, O_ME_FAULT, O_NONFINITE, O_OFFSETS, O_ON_BITS, O_RCS_FAULT, act_cycle
from atlas_act.model import R_REF_B_M, ActuatorModel
from atlas_act.params import Params
from atlas_io.messages import ActuatorProfile, ActuatorTelemetry, Event, PropellantGauging, fault_events, header
from atlas_core.faults import FaultClock
from atlas_core.config import build
from atlas_core.module import Module, ModuleError, RunContext, StepResult
from atlas_core.seeding import stream

from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS  # the standard links' topic names

_F64 = np.dtype(np.float64)


class ActModule(Module):
    """Main engines and RCS of the lander (role "act")."""

    role = "act"
    Params = Params  # the schema of modules.<name>.params (scenario validation builds it)

    def __init__(self, params: Mapping[str, Any], ctx: RunContext):
        super().__init__(params, ctx)
        path = f"modules.{ctx.name}.params"
        self.cfg = build(Params, params, path)
        try:
            self.model = ActuatorModel(self.cfg, ctx.vehicle, ctx.period_ns, lambda s: stream(ctx.seed, ctx.name, s))
        except ValueError as exc:
            raise ModuleError(f"{path}.{exc}") from exc
        pe = self.cfg.main_engine
        self.gate = CommandGate(
            self.cfg.invalid_command_policy,
            pe.enabled,
            pe.throttle_min,
            pe.throttle_max,
            self.model.n_rcs,
            ctx.period_ns / 1e9,
        )
        self.last_fault = ""
        self.n_tanks = int(ctx.vehicle.n_tanks)
        self._r_ref_b_m = np.array(R_REF_B_M, dtype=np.float64)
        # the kernel's input arrays (atlas_act.command IN_*): throttle, cycle_s, on-times
        n = self._n_eng = self.model.n_eng
        self._n_rcs = self.model.n_rcs
        self._cmd_i = np.zeros(IN_I_SIZE, dtype=np.int64)
        self._sigma_kg = float(self.model.gauge_model.sigma_total_kg)
        self._cmd_f = np.zeros(n + 1 + self.model.n_rcs)
        self._cmd_f_thr = self._cmd_f[:n]
        self._cmd_f_rcs = self._cmd_f[n + 1 :]
        # the engines' on flags as bits, and back (bits i: engine i)
        flags = list(itertools.product((False, True), repeat=n))
        self._on_bits = {f: sum(1 << i for i, v in enumerate(f) if v) for f in flags}
        self._on_lists = [tuple(bool(b >> i & 1) for i in range(n)) for b in range(1 << n)]
        self._args = self.model.cycle_args(self.gate, self._cmd_i, self._cmd_f, recommand=True)
        self.faults = FaultClock(ctx.faults)  # the engines' and thrusters' faults of the scenario

    # ------------------------------------------------------------------ step
    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        # the commands in: the latest of each topic unpacked for the kernel's gate, any
        # earlier one (and one the fast unpacking does not take) through the Python gate
        me_msgs = inbox.get(T_ME) or ()
        rcs_msgs = inbox.get(T_RCS) or ()
        cmd_i = self._cmd_i
        cmd_i[IN_HAS_ME] = cmd_i[IN_HAS_RCS] = 0
        gauge = T_GAUGE in due
        row = cmd_i[IN_GAUGE_ROW] = self.model.gauge_model.next_row() if gauge else -1
        faults_me: list[Fault] = []
        faults_rcs: list[Fault] = []
        if me_msgs:
            for msg in me_msgs[:-1]:
                self._gate_me_py(msg, faults_me)
            if not self._unpack_me(me_msgs[-1]):
                self._gate_me_py(me_msgs[-1], faults_me)
        if rcs_msgs:
            for msg in rcs_msgs[:-1]:
                self._gate_rcs_py(msg, faults_rcs)
            if not self._unpack_rcs(rcs_msgs[-1]):
                self._gate_rcs_py(rcs_msgs[-1], faults_rcs)
        # ---- the faults that start or end at this cycle, then the gate and the cycle: one kernel call
        model = self.model
        changes = None
        if not self.faults.idle:
            changes = self.faults.step(t_ns)
            if changes[0] or changes[1]:
                model.set_faults(self.faults.active)
        n = act_cycle(t_ns, *self._args)
        if n == FALLBACK:
            n = model.finish_py(t_ns, row)
        out_i = model.out_i
        fault_text = ""
        if out_i[O_ME_FAULT] or out_i[O_RCS_FAULT] or faults_me or faults_rcs:
            if out_i[O_ME_FAULT]:
                faults_me.append(self._refused_me(me_msgs[-1]))
            if out_i[O_RCS_FAULT]:
                faults_rcs.append(self._refused_rcs(rcs_msgs[-1]))
            faults = faults_me + faults_rcs
            fault_text = f"{faults[-1].reason} -> {faults[-1].action}"
            self.last_fault = fault_text
        else:
            faults = faults_me
        # ---- the messages out, wrapped around one copy of the kernel's output arrays
        o = out_i[O_OFFSETS:].tolist()
        f = model.out_f[: o[9]].copy()
        result = StepResult()
        h = header(t_ns)
        if T_PROFILE in due:
            result.messages[T_PROFILE] = ActuatorProfile(
                header=h,
                t_ns=model.grid[: n + 1].copy(),
                force_start_b_n=f[o[3] : o[4]],
                force_end_b_n=f[o[4] : o[5]],
                torque_start_b_nm=f[o[5] : o[6]],
                torque_end_b_nm=f[o[6] : o[7]],
                r_ref_b_m=self._r_ref_b_m,
                n_tanks=self.n_tanks,
                mdot_start_kgps=f[o[7] : o[8]],
                mdot_end_kgps=f[o[8] : o[9]],
            )
        if T_ACT_TEL in due:
            result.messages[T_ACT_TEL] = ActuatorTelemetry(
                header=h,
                thrust_me_n=f[o[0] : o[1]],
                me_on=list(self._on_lists[out_i[O_ON_BITS]]),
                rcs_on_time_s=f[o[1] : o[2]],
                impulse_b_ns=f[o[2] : o[3]],
                fault_count=int(self.gate.count[0]),
                fault=fault_text,
            )
        if gauge:
            g = model.gauge_out.copy()
            result.messages[T_GAUGE] = PropellantGauging(
                header=h, propellant_kg=g[:-1], total_kg=float(g[-1]), sigma_kg=self._sigma_kg
            )
        if changes is not None:
            result.events += fault_events(t_ns, self.ctx.name, *changes)
        for fl in faults:
            result.events.append(self._event(t_ns, fl))
        if out_i[O_NONFINITE]:
            result.events.append(self._event(t_ns, Fault("", "internal: non-finite output replaced by zeros", "zero")))
        return result

    # ------------------------------------------------------------------ commands in
    # A lean command unpacks into the kernel's input arrays (cmd_i, cmd_f); one that does not
    # (a candidate's garbage, a list of strings, a wrong length) goes through the Python gate
    # of atlas_act.command, which refuses it with its reason or takes it as before.
    def _unpack_me(self, msg) -> bool:
        try:
            bits = self._on_bits[tuple(msg.on)]  # bools (or values equal to them) only
            thr = msg.throttle
            if len(thr) != self._n_eng:
                return False
            if type(thr) is np.ndarray and thr.dtype is _F64:
                self._cmd_f_thr[:] = thr
            else:
                np.copyto(self._cmd_f_thr, thr, casting="same_kind")
        except Exception:  # noqa: BLE001 - anything else is the Python gate's to judge
            return False
        self._cmd_i[IN_ON_BITS] = bits
        self._cmd_i[IN_HAS_ME] = 1
        return True

    def _unpack_rcs(self, msg) -> bool:
        try:
            cyc = float(msg.cycle_s)
            t = msg.on_time_s
            if len(t) != self._n_rcs:
                return False
            if type(t) is np.ndarray and t.dtype is _F64:
                self._cmd_f_rcs[:] = t
            else:
                np.copyto(self._cmd_f_rcs, t, casting="same_kind")
        except Exception:  # noqa: BLE001 - anything else is the Python gate's to judge
            return False
        self._cmd_f[self._n_eng] = cyc
        self._cmd_i[IN_HAS_RCS] = 1
        return True

    def _gate_me_py(self, msg, faults: list) -> None:
        try:
            f = self.gate.me(getattr(msg, "on", None), getattr(msg, "throttle", None))
        except Exception as exc:  # a malformed message must not stop the run
            f = self.gate.refuse_me(f"me_cmd: malformed message ({type(exc).__name__})")
        if f is not None:
            faults.append(f)

    def _gate_rcs_py(self, msg, faults: list) -> None:
        try:
            f = self.gate.rcs(getattr(msg, "cycle_s", None), getattr(msg, "on_time_s", None))
        except Exception as exc:
            f = self.gate.refuse_rcs(f"rcs_cmd: malformed message ({type(exc).__name__})")
        if f is not None:
            faults.append(f)

    def _refused_me(self, msg) -> Fault:
        """The fault of a main-engine command the kernel's gate refused: its reason as the
        Python gate gives it."""
        g = self.gate
        reason = check_me(msg.on, msg.throttle, g.enabled, g.tmin, g.tmax)[0]
        return Fault(T_ME, reason or "me_cmd: refused", g.policy)

    def _refused_rcs(self, msg) -> Fault:
        g = self.gate
        reason = check_rcs(msg.cycle_s, msg.on_time_s, g.n_rcs, g.period_s)[0]
        return Fault(T_RCS, reason or "rcs_cmd: refused", g.policy)

    # ------------------------------------------------------------------ events
    def _event(self, t_ns: int, f: Fault) -> Event:
        detail = {"topic": f.topic, "reason": f.reason, "action": f.action, "fault_count": int(self.gate.fault_count)}
        return Event(
            header=header(t_ns), source=self.ctx.name, kind="fault", detail_json=json.dumps(detail, sort_keys=True)
        )
