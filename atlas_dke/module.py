"""The atlas_dke adapter: actuator profiles in; truth, ideal IMU increments and terminal events out.

``DkeModule.step(t)``: add the profiles that became due, propagate the model from the
previous instant to t (nothing at t = 0), then publish the truth at t (holding the event
state if a terminal event was found inside the step) and, when due, the ideal IMU
increments since the previous ImuIdeal. On a terminal event: an atlas_msgs/Event and
``StepResult(terminate=True, outcome=...)``. No math here: conversion only.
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
from atlas_dke.propagation import (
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
)
from atlas_dke.params import Params

from atlas_core.interfaces import T_IMU_IDEAL, T_PROFILE, T_TRUTH  # the standard links' topic names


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
        for msg in inbox.get(T_PROFILE, ()) or ():
            m.add_profile(
                msg.t_ns,
                msg.force_start_b_n,
                msg.force_end_b_n,
                msg.torque_start_b_nm,
                msg.torque_end_b_nm,
                msg.r_ref_b_m,
                msg.n_tanks,
                msg.mdot_start_kgps,
                msg.mdot_end_kgps,
            )
        if t_ns > m.t_ns:
            m.propagate(t_ns)
        res = StepResult()
        if T_TRUTH in due:
            res.messages[T_TRUTH] = self._truth(t_ns)
        if T_IMU_IDEAL in due:
            dt, dth, dv = m.take_imu()
            res.messages[T_IMU_IDEAL] = ImuIdeal(
                header=header(t_ns, "B"),
                dt_s=float(dt),
                dtheta_b_rad=np.array(dth, float),
                dv_b_mps=np.array(dv, float),
            )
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

    def _truth(self, t_ns: int) -> TruthState:
        # the fields are views of one copy of the model's truth record (no per-field conversion)
        T = self.model.truth_array().copy()
        n = self.model.n_tanks
        return TruthState(
            header=header(t_ns, "I"),
            r_bi_i_m=T[T_R : T_R + 3],
            v_bi_i_mps=T[T_V : T_V + 3],
            q_ib=T[T_Q_IB : T_Q_IB + 4],
            omega_bi_b_radps=T[T_W : T_W + 3],
            r_bl_l_m=T[T_RL : T_RL + 3],
            v_bl_l_mps=T[T_VL : T_VL + 3],
            q_lb=T[T_Q_LB : T_Q_LB + 4],
            altitude_m=float(T[T_ALT]),
            mass_kg=float(T[T_MASS]),
            r_cb_b_m=T[T_CB : T_CB + 3],
            inertia_c_b_kgm2=T[T_J : T_J + 9],
            propellant_kg=T[T_PROP : T_PROP + n],
            slosh_x_b_m=T[T_SLOSH : T_SLOSH + 3 * N_MODES],
            specific_force_b_mps2=T[T_SF : T_SF + 3],
        )
