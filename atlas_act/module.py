"""ACT adapter: GNC commands in, actuator profile / telemetry / gauging out.

The one place where atlas_msgs messages meet the pure models (atlas_act.model,
atlas_act.command). Each step: offer every due command to the gate (validation and the
invalid-command policy), hand the command in force to the model, run one cycle,
convert the result to messages. Runs unchanged in the composed runner and in the
generic ROS 2 node (atlas_sim.ros.node).

Inputs: /atlas/gnc/me_cmd (MainEngineCommand), /atlas/gnc/rcs_cmd (RcsCommand); an empty
or missing list holds the command in force. Outputs: /atlas/act/profile every step,
/atlas/act/telemetry every step, /atlas/act/gauging when due. A refused command gives an
atlas_msgs/Event (source "act", kind "fault") and counts in the telemetry; it never
raises.
"""

from __future__ import annotations

import json
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from atlas_act.command import CommandGate, Fault
from atlas_act.model import R_REF_B_M, ActuatorModel
from atlas_act.params import Params
from atlas_io.messages import ActuatorProfile, ActuatorTelemetry, Event, PropellantGauging, header
from atlas_core.config import build
from atlas_core.module import Module, ModuleError, RunContext, StepResult
from atlas_core.seeding import stream

from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS  # the standard links' topic names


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
        self.n_tanks = ctx.vehicle.n_tanks
        self._r_ref_b_m = np.array(R_REF_B_M, dtype=np.float64)

    # ------------------------------------------------------------------ step
    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        faults: list[Fault] = []
        for msg in inbox.get(T_ME) or ():
            try:
                f = self.gate.me(getattr(msg, "on", None), getattr(msg, "throttle", None))
            except Exception as exc:  # a malformed message must not stop the run
                f = self.gate.refuse_me(f"me_cmd: malformed message ({type(exc).__name__})")
            if f is not None:
                faults.append(f)
        for msg in inbox.get(T_RCS) or ():
            try:
                f = self.gate.rcs(getattr(msg, "cycle_s", None), getattr(msg, "on_time_s", None))
            except Exception as exc:
                f = self.gate.refuse_rcs(f"rcs_cmd: malformed message ({type(exc).__name__})")
            if f is not None:
                faults.append(f)
        self.model.command_me(t_ns, self.gate.me_on, self.gate.me_throttle)
        self.model.command_rcs(self.gate.rcs_on_time_s)
        out = self.model.update(t_ns)
        fault_text = ""
        if faults:
            f = faults[-1]
            fault_text = f"{f.reason} -> {f.action}"
            self.last_fault = fault_text
        result = StepResult()
        if T_PROFILE in due:
            result.messages[T_PROFILE] = self._profile(t_ns, out)
        if T_ACT_TEL in due:
            result.messages[T_ACT_TEL] = self._telemetry(t_ns, out, fault_text)
        if T_GAUGE in due:
            result.messages[T_GAUGE] = self._gauging(t_ns)
        for f in faults:
            result.events.append(self._event(t_ns, f))
        if out.nonfinite:
            result.events.append(self._event(t_ns, Fault("", "internal: non-finite output replaced by zeros", "zero")))
        return result

    # ------------------------------------------------------------------ conversion
    # lean messages (atlas_io.messages) built in one call from the model's output arrays; the
    # profile, which DKE holds for later instants, gets copies
    def _profile(self, t_ns: int, out) -> ActuatorProfile:
        return ActuatorProfile(
            header=header(t_ns),
            t_ns=out.t_ns.copy(),
            force_start_b_n=out.force_start_B_N.flatten(),
            force_end_b_n=out.force_end_B_N.flatten(),
            torque_start_b_nm=out.torque_start_B_Nm.flatten(),
            torque_end_b_nm=out.torque_end_B_Nm.flatten(),
            r_ref_b_m=self._r_ref_b_m,
            n_tanks=int(self.n_tanks),
            mdot_start_kgps=out.mdot_start_kgps.flatten(),
            mdot_end_kgps=out.mdot_end_kgps.flatten(),
        )

    def _telemetry(self, t_ns: int, out, fault_text: str) -> ActuatorTelemetry:
        return ActuatorTelemetry(
            header=header(t_ns),
            thrust_me_n=out.thrust_me_N,
            me_on=[bool(x) for x in out.me_on],
            rcs_on_time_s=out.rcs_on_time_s,
            impulse_b_ns=out.impulse_B_Ns,
            fault_count=int(self.gate.fault_count),
            fault=fault_text,
        )

    def _gauging(self, t_ns: int) -> PropellantGauging:
        per_tank, total, sigma = self.model.gauge()
        return PropellantGauging(
            header=header(t_ns), propellant_kg=per_tank, total_kg=float(total), sigma_kg=float(sigma)
        )

    def _event(self, t_ns: int, f: Fault) -> Event:
        detail = {"topic": f.topic, "reason": f.reason, "action": f.action, "fault_count": int(self.gate.fault_count)}
        return Event(
            header=header(t_ns), source=self.ctx.name, kind="fault", detail_json=json.dumps(detail, sort_keys=True)
        )
