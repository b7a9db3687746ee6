"""ACT adapter: GNC commands in, actuator profile / telemetry / gauging out.

The one place where atlas_msgs messages meet the pure models (atlas_act.model,
atlas_act.command). Each step: offer every due command to the gate (validation and the
invalid-command policy), hand the command in force to the model, run one cycle,
convert the result to messages. Runs unchanged in the composed runner and in the
generic ROS 2 node (atlas_sim.node).

Inputs: /atlas/gnc/me_cmd (MainEngineCommand), /atlas/gnc/rcs_cmd (RcsCommand); an empty
or missing list holds the command in force. Outputs: /atlas/act/profile every step,
/atlas/act/telemetry every step, /atlas/act/gauging when due. A refused command gives an
atlas_msgs/Event (source "act", kind "fault") and counts in the telemetry; it never
raises.
"""
from __future__ import annotations

import array
import json
from typing import Any, Mapping, Sequence

import numpy as np
from atlas_msgs.msg import ActuatorProfile, ActuatorTelemetry, Event, PropellantGauging
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from atlas_act.command import CommandGate, Fault
from atlas_act.model import R_REF_B_M, ActuatorModel
from atlas_act.params import Params
from atlas_io import msgutil
from atlas_core.config import build
from atlas_core.module import Module, ModuleError, RunContext, StepResult
from atlas_core.seeding import stream

from atlas_core.interfaces import (  # the standard links' topic names
    T_ME as ME_CMD_TOPIC, T_RCS as RCS_CMD_TOPIC, T_PROFILE as PROFILE_TOPIC,
    T_ACT_TEL as TELEMETRY_TOPIC, T_GAUGE as GAUGING_TOPIC)


def _d(a: np.ndarray) -> array.array:
    """A float64 sequence field from a float64 numpy array (row-major), without per-item checks."""
    out = array.array("d")
    out.frombytes(a.tobytes())          # C order, also for strided views
    return out


def _q(a: np.ndarray) -> array.array:
    """An int64 sequence field from an int64 numpy array."""
    out = array.array("q")
    out.frombytes(a.tobytes())
    return out


def _fast(cls, **fields):
    """Build message ``cls`` by filling its slots directly.

    The generated rosidl constructors evaluate every default (building throw-away
    headers and arrays) and cost ~10 us per message; here every field is given with its
    final type (array.array for sequences, float64 numpy arrays for fixed arrays), so
    the slots are set as they would be. ``_fast_ok`` checks once, against the normal
    constructor, that this gives an equal message; if not, the constructor is used.
    """
    if not _FAST_OK.get(cls, False):
        return cls(**fields)
    m = cls.__new__(cls)
    m._check_fields = False
    for k, v in fields.items():
        setattr(m, "_" + k, v)
    return m


_FAST_OK: dict = {}


def _stamp(t_ns: int):
    t_ns = int(t_ns)
    if not (_FAST_OK.get(Time, False) and _FAST_OK.get(Header, False)):
        return msgutil.header(t_ns)
    st = Time.__new__(Time)
    st._check_fields = False
    st._sec = t_ns // 1_000_000_000
    st._nanosec = t_ns % 1_000_000_000
    h = Header.__new__(Header)
    h._check_fields = False
    h._stamp = st
    h._frame_id = ""
    return h


def _fast_ok(cls, sample: dict) -> bool:
    """True if direct slot filling gives the same message as the constructor."""
    slots = set(getattr(cls, "__slots__", ()))
    if slots != {"_" + k for k in sample} | {"_check_fields"}:
        return False
    _FAST_OK[cls] = True
    try:
        ok = _fast(cls, **sample) == cls(**sample)
    except Exception:
        ok = False
    _FAST_OK[cls] = ok
    return ok


def _self_check_fast_messages() -> None:
    if _FAST_OK:
        return
    _fast_ok(Time, {"sec": 1, "nanosec": 2})
    _fast_ok(Header, {"stamp": Time(sec=1, nanosec=2), "frame_id": ""})
    _fast_ok(ActuatorProfile, dict(
        header=Header(stamp=Time(sec=1, nanosec=2)), t_ns=_q(np.array([0, 5])), force_start_b_n=_d(np.ones(3)),
        force_end_b_n=_d(np.ones(3)), torque_start_b_nm=_d(np.ones(3)), torque_end_b_nm=_d(np.ones(3)),
        r_ref_b_m=np.zeros(3), n_tanks=5, mdot_start_kgps=_d(np.ones(5)), mdot_end_kgps=_d(np.ones(5))))
    _fast_ok(ActuatorTelemetry, dict(
        header=Header(stamp=Time(sec=1, nanosec=2)), thrust_me_n=np.ones(3), me_on=[True, False, True],
        rcs_on_time_s=np.ones(24), impulse_b_ns=np.ones(3), fault_count=3, fault="x"))
    _fast_ok(PropellantGauging, dict(header=Header(stamp=Time(sec=1, nanosec=2)), propellant_kg=_d(np.ones(5)),
                                     total_kg=5.0, sigma_kg=1.0))


class ActModule(Module):
    """Main engines and RCS of the lander (role "act")."""

    role = "act"
    Params = Params   # the schema of modules.<name>.params (scenario validation builds it)

    def __init__(self, params: Mapping[str, Any], ctx: RunContext):
        super().__init__(params, ctx)
        path = f"modules.{ctx.name}.params"
        self.cfg = build(Params, params, path)
        try:
            self.model = ActuatorModel(self.cfg, ctx.vehicle, ctx.period_ns,
                                       lambda s: stream(ctx.seed, ctx.name, s))
        except ValueError as exc:
            raise ModuleError(f"{path}.{exc}") from exc
        pe = self.cfg.main_engine
        self.gate = CommandGate(self.cfg.invalid_command_policy, pe.enabled, pe.throttle_min,
                                pe.throttle_max, self.model.n_rcs, ctx.period_ns / 1e9)
        self.last_fault = ""
        self.n_tanks = ctx.vehicle.n_tanks
        _self_check_fast_messages()

    # ------------------------------------------------------------------ step
    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        faults: list[Fault] = []
        for msg in inbox.get(ME_CMD_TOPIC) or ():
            try:
                f = self.gate.me(getattr(msg, "on", None), getattr(msg, "throttle", None))
            except Exception as exc:          # a malformed message must not stop the run
                f = self.gate.refuse_me(f"me_cmd: malformed message ({type(exc).__name__})")
            if f is not None:
                faults.append(f)
        for msg in inbox.get(RCS_CMD_TOPIC) or ():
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
        if PROFILE_TOPIC in due:
            result.messages[PROFILE_TOPIC] = self._profile(t_ns, out)
        if TELEMETRY_TOPIC in due:
            result.messages[TELEMETRY_TOPIC] = self._telemetry(t_ns, out, fault_text)
        if GAUGING_TOPIC in due:
            result.messages[GAUGING_TOPIC] = self._gauging(t_ns)
        for f in faults:
            result.events.append(self._event(t_ns, f))
        if out.nonfinite:
            result.events.append(self._event(t_ns, Fault("", "internal: non-finite output replaced by zeros", "zero")))
        return result

    def summary(self) -> dict:
        """Figures for the run summary."""
        return {"act_fault_count": self.gate.fault_count, "act_last_fault": self.last_fault,
                "act_propellant_kg": [float(x) for x in self.model.tanks.all_kg()]}

    # ------------------------------------------------------------------ conversion
    def _profile(self, t_ns: int, out) -> ActuatorProfile:
        return _fast(
            ActuatorProfile, header=_stamp(t_ns),
            t_ns=_q(out.t_ns),
            force_start_b_n=_d(out.force_start_B_N), force_end_b_n=_d(out.force_end_B_N),
            torque_start_b_nm=_d(out.torque_start_B_Nm), torque_end_b_nm=_d(out.torque_end_B_Nm),
            r_ref_b_m=np.array(R_REF_B_M, dtype=np.float64),
            n_tanks=int(self.n_tanks),
            mdot_start_kgps=_d(out.mdot_start_kgps), mdot_end_kgps=_d(out.mdot_end_kgps))

    def _telemetry(self, t_ns: int, out, fault_text: str) -> ActuatorTelemetry:
        return _fast(
            ActuatorTelemetry, header=_stamp(t_ns),
            thrust_me_n=np.array(out.thrust_me_N, dtype=np.float64),
            me_on=[bool(x) for x in out.me_on],
            rcs_on_time_s=np.array(out.rcs_on_time_s, dtype=np.float64),
            impulse_b_ns=np.array(out.impulse_B_Ns, dtype=np.float64),
            fault_count=int(self.gate.fault_count),
            fault=fault_text)

    def _gauging(self, t_ns: int) -> PropellantGauging:
        per_tank, total, sigma = self.model.gauge()
        return _fast(PropellantGauging, header=_stamp(t_ns), propellant_kg=_d(per_tank),
                                 total_kg=float(total), sigma_kg=float(sigma))

    def _event(self, t_ns: int, f: Fault) -> Event:
        detail = {"topic": f.topic, "reason": f.reason, "action": f.action,
                  "fault_count": int(self.gate.fault_count)}
        return Event(header=msgutil.header(t_ns), source="act", kind="fault",
                     detail_json=json.dumps(detail, sort_keys=True))
