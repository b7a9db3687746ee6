"""The atlas_dke adapter: actuator profiles in; truth, ideal IMU increments and terminal events out.

``DkeModule.step(t)``: add the profiles that became due, propagate the model from the
previous instant to t (nothing at t = 0), then publish the truth at t (holding the event
state if a terminal event was found inside the step) and, when due, the ideal IMU
increments since the previous ImuIdeal. On a terminal event: an atlas_msgs/Event and
``StepResult(terminate=True, outcome=...)``. The step is one call of the kernel
``atlas_dke.propagation.dke_step`` on the model's preallocated arrays: the adapter copies
the due profile into the model's staging buffers and wraps the truth and IMU records the
kernel wrote into the messages. No math here: conversion only.
"""

from __future__ import annotations

import json
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from atlas_core.config import build
from atlas_core.module import Module, RunContext, StepResult
from atlas_io.messages import Event, ImuIdeal, TruthState, header

from atlas_dke.dynamics import N_MODES
from atlas_dke.model import DkeModel
from atlas_dke.events import NO_EVENT
from atlas_dke.propagation import (
    DUE_IMU,
    DUE_TRUTH,
    O_DT,
    O_DTH,
    O_DV,
    S_PROF_NB,
    T_ALT,
    T_CB,
    T_J,
    T_MASS,
    T_PROP,
    T_Q_IB,
    T_Q_LB,
    T_R,
    T_RL,
    T_SF,
    T_SLOSH,
    T_V,
    T_VL,
    T_W,
    dke_step,
)
from atlas_dke.params import Params

from atlas_core.interfaces import T_IMU_IDEAL, T_PROFILE, T_TRUTH  # the standard links' topic names

_new = object.__new__  # a message whose every field the adapter sets (as atlas_io.messages.header does)
# the record fields (atlas_dke.propagation T_*, O_*) as slices
_R, _V, _Q_IB, _W = slice(T_R, T_R + 3), slice(T_V, T_V + 3), slice(T_Q_IB, T_Q_IB + 4), slice(T_W, T_W + 3)
_RL, _VL, _Q_LB = slice(T_RL, T_RL + 3), slice(T_VL, T_VL + 3), slice(T_Q_LB, T_Q_LB + 4)
_CB, _J, _SLOSH, _SF = (
    slice(T_CB, T_CB + 3),
    slice(T_J, T_J + 9),
    slice(T_SLOSH, T_SLOSH + 3 * N_MODES),
    slice(T_SF, T_SF + 3),
)
_DTH, _DV = slice(O_DTH, O_DTH + 3), slice(O_DV, O_DV + 3)


class DkeModule(Module):
    """Dynamics, kinematics and environment: the truth (role "dke")."""

    role = "dke"
    Params = Params  # the schema of modules.<name>.params (scenario validation builds it)

    def __init__(self, params: Mapping[str, Any], ctx: RunContext):
        super().__init__(params, ctx)
        self.cfg = build(Params, params, f"modules.{ctx.name}.params")
        self.model = DkeModel(self.cfg, ctx.vehicle, ctx.site or None, ctx.mission)
        self._event_sent = False

    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        m = self.model
        profiles = inbox.get(T_PROFILE)
        if profiles:
            if len(profiles) > 1:  # more than one due at this instant: the earlier ones are added first
                for msg in profiles[:-1]:
                    self._stage(m, msg)
                    dke_step(m.t_ns, 0, *m.step_args)
            self._stage(m, profiles[-1])
        bits = (DUE_TRUTH if T_TRUTH in due else 0) | (DUE_IMU if T_IMU_IDEAL in due else 0)
        code = dke_step(t_ns, bits, *m.step_args)
        if code != NO_EVENT:
            # the state stopped at the event: complete it, then the outputs at the event state
            m.complete_event(code)
            dke_step(t_ns, bits, *m.step_args)
        res = StepResult()
        if bits & DUE_TRUTH:
            res.messages[T_TRUTH] = self._truth(t_ns)
        if bits & DUE_IMU:
            o = m.ar.imu.copy()
            imu = _new(ImuIdeal)
            imu.header = header(t_ns, "B")
            imu.dt_s = float(o[O_DT])
            imu.dtheta_b_rad = o[_DTH]
            imu.dv_b_mps = o[_DV]
            res.messages[T_IMU_IDEAL] = imu
        if m.event is not None and not self._event_sent:
            e = m.event
            self._event_sent = True
            res.events.append(
                Event(
                    header=header(e.t_ns),
                    source=self.ctx.name,
                    kind=e.kind,
                    detail_json=json.dumps(e.detail, sort_keys=True),
                )
            )
            res.terminate = True
            res.outcome = e.outcome
        return res

    @staticmethod
    def _stage(m: DkeModel, msg) -> None:
        """Copy an ActuatorProfile into the model's staging buffers (added by the next step kernel call).

        ``pin_t``: the k + 1 boundaries [ns]; ``pin_v``: force start and end (3k each) [N], torque
        start and end (3k each) [N m], r_ref (3) [m], mass flow start and end (n_tanks k each) [kg/s].
        """
        nt = m.n_tanks
        if msg.n_tanks != nt:
            raise ValueError(f"profile n_tanks {msg.n_tanks} != vehicle tanks {nt}")
        nb = len(msg.t_ns)
        if nb < 2:
            return
        k = nb - 1
        if nb > m.pin_t.shape[0]:
            m.stage_profile_capacity(k)
        m.reserve_segments(nb)
        fields = (
            msg.force_start_b_n,
            msg.force_end_b_n,
            msg.torque_start_b_nm,
            msg.torque_end_b_nm,
            msg.r_ref_b_m,
            msg.mdot_start_kgps,
            msg.mdot_end_kgps,
        )
        m.pin_t[:nb] = msg.t_ns
        try:
            np.concatenate(fields, out=m.pin_v[: (12 + 2 * nt) * k + 3])
        except ValueError:
            raise ValueError(
                f"profile of {k} segments: field lengths {[len(f) for f in fields]}, not (3k, 3k, 3k, 3k, 3, nk, nk)"
            ) from None
        m.S[S_PROF_NB] = nb

    def _truth(self, t_ns: int) -> TruthState:
        # the fields are views of one copy of the model's truth record (every field set: no defaults built)
        T = self.model.ar.T.copy()
        tr = _new(TruthState)
        tr.header = header(t_ns, "I")
        tr.r_bi_i_m = T[_R]
        tr.v_bi_i_mps = T[_V]
        tr.q_ib = T[_Q_IB]
        tr.omega_bi_b_radps = T[_W]
        tr.r_bl_l_m = T[_RL]
        tr.v_bl_l_mps = T[_VL]
        tr.q_lb = T[_Q_LB]
        tr.altitude_m = float(T[T_ALT])
        tr.mass_kg = float(T[T_MASS])
        tr.r_cb_b_m = T[_CB]
        tr.inertia_c_b_kgm2 = T[_J]
        tr.propellant_kg = T[T_PROP : T_PROP + self.model.n_tanks]
        tr.slosh_x_b_m = T[_SLOSH]
        tr.specific_force_b_mps2 = T[_SF]
        return tr
