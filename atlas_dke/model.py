"""The DKE model: state, propagation across actuator-profile pieces, events, truth outputs.

Purpose
    ``DkeModel`` owns the truth state. ``propagate(t1_ns)`` integrates from the current
    time to t1 with the profiles received so far (split at every segment boundary, then
    into equal sub-steps no longer than ``integrator.max_step_s``), locates terminal events
    inside the step, and ``truth()`` / ``take_imu()`` give the outputs. Time is an argument:
    the model never reads a clock.
Assumptions
    See dynamics.py (equations), massprops.py (mass properties, recomputed at the start of a
    DKE step once ``mass_update_kg`` of propellant was drawn since the last update; the total
    mass is exact in time), gravity.py, terrain.py, events.py. The spherical-harmonic
    part of the field (degrees >= 2) is evaluated at the CoM and at its prediction ahead
    every ``gravity.sh_update_s`` and interpolated (the central term at every stage).
    Propellant depletion is located exactly (the drawn mass is quadratic in time on a piece);
    touchdown and the slosh limit by Illinois root finding on re-integrated partial steps.
Implementation
    The state, the propellant, the mass properties, the forcing and every work buffer live in
    one preallocated arena (atlas_dke.propagation.Arena), the times, flags and segment count in
    the int64 array ``S`` (S_*), the profile being added in the staging buffers ``pin_t`` /
    ``pin_v``. A DKE step of the adapter is one kernel call (``dke_step``, arguments
    ``step_args``); ``propagate``, ``truth`` and ``take_imu`` are the same kernels' Python
    entries. ``x``, ``prop`` and ``ms`` are views of the arena.
Limitations
    Contact dynamics are not modelled: the run ends at the first foot contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from atlas_core import frames
from atlas_core.mission import initial_state, mission_from
from atlas_core.vehicle import Vehicle

from atlas_dke import gravity
from atlas_dke.dynamics import I_DTH, I_DV, I_SLOSH, N_MODES, N_STATE, rhs_params, rhs_to, set_piece_to, sh_buffers
from atlas_dke.events import EVENT_KINDS, NO_EVENT, classify, tip_over
from atlas_dke.integrators import METHODS, step_to
from atlas_dke.massprops import MassModel, MassState
from atlas_dke.params import Params
from atlas_dke.profile import ProfileTimeline
from atlas_dke import propagation as pg
from atlas_dke.propagation import (
    D_PROP_SUM,
    D_TANK,
    D_TAU,
    S_DONE,
    S_N_SEG,
    S_SIZE,
    S_STAGE_VALID,
    S_T_IMU_NS,
    S_T_NS,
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
    Arena,
)
from atlas_dke.terrain import TP_SIZE, Terrain, data_path


@dataclass
class DkeEvent:
    """A terminal event found during propagation."""

    kind: str  # touchdown | propellant_depleted | slosh_limit
    t_ns: int
    outcome: str
    detail: dict = field(default_factory=dict)


# segments of one actuator profile the staging buffers hold before they grow
PROFILE_STAGE_SEGMENTS = 64


class DkeModel:
    """Truth dynamics of the lander.

    Parameters
    ----------
    params : Params
    vehicle : atlas_core.vehicle.Vehicle
    site : Mapping with lat_deg, lon_deg, height_m
    mission : Mapping (schema atlas_core.mission.Mission)
    initial : optional (r_BI_I_m, v_BI_I_mps, q_IB, omega_BI_B_radps) overriding the mission's
    propellant_kg : optional initial tank masses overriding the vehicle's (4 main + RCS)
    """

    def __init__(
        self,
        params: Params | None = None,
        vehicle: Vehicle | None = None,
        site=None,
        mission=None,
        initial=None,
        propellant_kg=None,
    ):
        self.p = params or Params()
        self.vehicle = vehicle or Vehicle()
        site = site or {"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0}
        self.site = frames.Site(float(site["lat_deg"]), float(site["lon_deg"]), float(site.get("height_m", 0.0)))
        self.mission = mission_from(mission)
        self._initial = initial
        self._prop0 = propellant_kg
        self.terrain = Terrain(self.site, self.p.terrain.height_map_file)
        self.mass_model = MassModel(self.vehicle, self.p.slosh.enabled)
        if self.mass_model.n_main != N_MODES:
            raise ValueError(f"vehicle: {self.mass_model.n_main} main tanks, the DKE state has {N_MODES} slosh modes")
        g = self.p.gravity
        sh = None
        if g.model == "sh":
            table = gravity.load_table(data_path(g.table) if g.table else gravity.DEFAULT_TABLE)
            sh = gravity.SphericalHarmonicField(table, g.degree)
        self.sh = sh
        self.G = sh_buffers(sh)
        self.method = METHODS[self.p.integrator.method]
        self.n_tanks = self.vehicle.n_tanks
        self.S = np.zeros(S_SIZE, dtype=np.int64)
        self.timeline = ProfileTimeline(self.n_tanks, count=self.S[S_N_SEG : S_N_SEG + 1])
        self.stage_profile_capacity(PROFILE_STAGE_SEGMENTS)
        feet = self.vehicle.feet_B_m
        self.ar = Arena(self.n_tanks, len(feet))
        self.ar.feet[:] = np.array(feet, dtype=float).reshape(-1, 3)
        foot_reach = max(math.sqrt(sum(a * a for a in f)) for f in feet) if feet else 0.0
        self.r_foot_m = float(np.mean([math.hypot(f[1], f[2]) for f in feet])) if feet else 1.0
        self.x_foot_m = float(np.mean([f[0] for f in feet])) if feet else 0.0
        P = self.ar.P
        rhs_params(
            P,
            g.model,
            sh,
            g.sh_update_s == 0.0,
            g.gravity_gradient_torque,
            self.p.slosh.damping_ratio,
            frames.MU_MOON_M3PS2,
        )
        P[pg.P_SLOSH_EN] = 1.0 if self.p.slosh.enabled else 0.0
        P[pg.P_AMP_MAX] = self.p.slosh.amplitude_max_m
        P[pg.P_FOOT_REACH] = foot_reach
        P[pg.P_MAX_STEP_NS] = max(1, int(round(self.p.integrator.max_step_s * 1e9)))
        P[pg.P_SHORT] = self.p.integrator.short_piece_s
        P[pg.P_METHOD] = self.method
        P[pg.P_MASS_UPD] = self.p.mass_update_kg
        P[pg.P_SH_UPD_NS] = int(round(g.sh_update_s * 1e9))
        P[pg.P_OMEGA] = frames.OMEGA_MOON_RADPS
        P[pg.P_TERR : pg.P_TERR + TP_SIZE] = self.terrain.TP
        P[pg.P_VEH : pg.P_VEH + 12] = self.mass_model.veh
        P[pg.P_TANKS : pg.P_TANKS + 3 * N_MODES] = self.mass_model.tanks.ravel()
        q = self.site.q_ML
        self.ar.site[:] = [q[0], -q[1], -q[2], -q[3]]  # q_LM
        self.site_arr = self.ar.site
        self._grid = (self.terrain.e, self.terrain.n, self.terrain.h)
        self._refresh_step_args()
        self.reset()

    # ------------------------------------------------------------------ the step kernel's arrays
    def stage_profile_capacity(self, k_seg: int):
        """Make the profile staging buffers (``pin_t``, ``pin_v``) hold a profile of k_seg segments."""
        if getattr(self, "pin_t", None) is not None and self.pin_t.shape[0] >= k_seg + 1:
            return
        cap = max(k_seg, PROFILE_STAGE_SEGMENTS)
        self.pin_t = np.zeros(cap + 1, dtype=np.int64)
        self.pin_v = np.zeros(pg.profile_stage_size(cap, self.n_tanks))
        if hasattr(self, "ar"):
            self._refresh_step_args()

    def reserve_segments(self, k_seg: int):
        """Make room in the timeline for k_seg more segments (the step kernel does not grow it)."""
        if self.S[S_N_SEG] + k_seg > self.timeline.seg_t.shape[0] and self.timeline.reserve(k_seg):
            self._refresh_step_args()

    def _refresh_step_args(self):
        a, tl = self.ar, self.timeline
        self.step_args = (
            a.A,
            a.L,
            self.G,
            tl.seg_t,
            tl.seg_v,
            tl.piece_buf,
            self.S,
            self.pin_t,
            self.pin_v,
            *self._grid,
        )

    # ------------------------------------------------------------------ integer state (cells of S)
    @property
    def t_ns(self) -> int:
        """Time of the state [ns]."""
        return int(self.S[S_T_NS])

    @t_ns.setter
    def t_ns(self, value: int):
        self.S[S_T_NS] = value

    @property
    def t_imu_ns(self) -> int:
        """Time of the previous ideal IMU increments [ns]."""
        return int(self.S[S_T_IMU_NS])

    @t_imu_ns.setter
    def t_imu_ns(self, value: int):
        self.S[S_T_IMU_NS] = value

    @property
    def done(self) -> bool:
        """True once a terminal event was met (the state stays at the event)."""
        return bool(self.S[S_DONE])

    @done.setter
    def done(self, value: bool):
        self.S[S_DONE] = 1 if value else 0

    @property
    def _stage_valid(self) -> bool:
        return bool(self.S[S_STAGE_VALID])

    @_stage_valid.setter
    def _stage_valid(self, value: bool):
        self.S[S_STAGE_VALID] = 1 if value else 0

    # ------------------------------------------------------------------ state (views of the arena)
    @property
    def x(self) -> np.ndarray:
        """The state (N_STATE,), layout atlas_dke.dynamics (a view: writes change the model)."""
        return self.ar.x

    @x.setter
    def x(self, value):
        self.ar.x[:] = value

    @property
    def prop(self) -> np.ndarray:
        """Propellant per tank, main tanks then RCS [kg] (a view)."""
        return self.ar.prop

    @property
    def ms(self) -> MassState:
        """The mass properties held (a view)."""
        return MassState(self.ar.M, N_MODES)

    def reset(self):
        """Initial state at t = 0 (nominal plus the dispersion parameters)."""
        if self._initial is not None:
            r, v, q, w = (np.asarray(a, float) for a in self._initial)
        else:
            r, v, q, w = initial_state(
                self.mission,
                {"lat_deg": self.site.lat_deg, "lon_deg": self.site.lon_deg, "height_m": self.site.height_m},
                self.vehicle,
            )
        d = self.p.dispersion
        if any(d.dr_L_m) or any(d.dv_L_mps):
            rL, vL = self.site.inertial_to_site(0.0, r, v)
            r, v = self.site.site_to_inertial(0.0, rL + np.array(d.dr_L_m), vL + np.array(d.dv_L_mps))
        if any(d.dattitude_B_deg):
            q = frames.qmul(q, frames.quat_from_rotvec(np.radians(np.array(d.dattitude_B_deg))))
        w = np.asarray(w, float) + np.radians(np.array(d.domega_B_dps))
        q = frames.qnormalize(q)
        x = np.zeros(N_STATE)
        x[0:3], x[3:6], x[6:10], x[10:13] = r, v, q, w
        y0, z0 = self.p.slosh.initial_displacement_m
        if self.p.slosh.enabled:
            for k in range(N_MODES):
                x[I_SLOSH + 4 * k] = float(y0)
                x[I_SLOSH + 4 * k + 1] = float(z0)
        self.ar.x[:] = x
        if self._prop0 is not None:
            prop = [float(a) for a in self._prop0]
        else:
            prop = [float(a) for a in self.vehicle.main_propellant_kg] + [float(self.vehicle.rcs_propellant_kg)]
        prop = [max(0.0, a + b) for a, b in zip(prop, d.dpropellant_kg)]
        self.ar.prop[:] = prop
        self.prop0 = list(prop)
        self.t_ns = 0
        self.t_imu_ns = 0
        self.ar.D[:] = 0.0
        self._stage_valid = False
        self.done = False
        self.event: DkeEvent | None = None
        self.mass_model.evaluate_into(self.ar.prop, self.ar.M)
        self.ar.D[D_PROP_SUM] = float(np.sum(self.ar.prop))
        set_piece_to(self.ar.F, 0.0, self.timeline.seg_v, -1, self._mass_now(), 0.0, 0.0)

    def add_profile(self, *args):
        """Add one actuator profile (see ProfileTimeline.add)."""
        seg_t = self.timeline.seg_t
        self.timeline.add(*args)
        if self.timeline.seg_t is not seg_t:
            self._refresh_step_args()

    # ------------------------------------------------------------------ kernels' Python entries
    def rhs(self, t: float, x) -> np.ndarray:
        """f(t, x) on the forcing held (a new array)."""
        a = self.ar
        return rhs_to(float(t), np.ascontiguousarray(x, dtype=float), a.F, a.M, a.P, self.G, a.D, np.zeros(N_STATE))

    def step(self, t: float, x, h: float) -> np.ndarray:
        """One step of the configured method from (t, x) over h [s] on the forcing held (a new array)."""
        a = self.ar
        return step_to(
            self.method,
            float(t),
            np.ascontiguousarray(x, dtype=float),
            float(h),
            np.zeros(N_STATE),
            a.F,
            a.M,
            a.P,
            self.G,
            a.D,
            a.K,
        )

    # ------------------------------------------------------------------ propagation
    def propagate(self, t1_ns: int) -> DkeEvent | None:
        """Integrate the state from the current time to t1_ns; returns a terminal event or None."""
        if self.done or t1_ns <= self.t_ns:
            return None
        t0_ns = self.t_ns
        a = self.ar
        tl = self.timeline
        code = pg.propagate_split(t0_ns, t1_ns, a.A, a.L, self.G, tl.seg_t, tl.seg_v, tl.n, tl.piece_buf, *self._grid)
        self._stage_valid = True
        if code == NO_EVENT:
            self.t_ns = t1_ns
            tl.prune(t1_ns)
            return None
        return self.complete_event(code)

    def complete_event(self, code: int) -> DkeEvent:
        """After a propagation that stopped at a terminal event (code): its time, truth and outcome."""
        self.t_ns = int(round(float(self.ar.D[D_TAU]) * 1e9))
        return self._terminal(EVENT_KINDS[int(code)], tank=int(self.ar.D[D_TANK]))

    def _mass_now(self) -> float:
        """Total mass [kg] now: the mass properties' total less the propellant drawn since."""
        a = self.ar
        return float(pg.mass_now(a.M, a.D, a.prop))

    def _terminal(self, kind, tank=-1) -> DkeEvent:
        self.done = True
        tr = self.truth()
        d = self.touchdown_state(tr)
        d["t_s"] = self.t_ns * 1e-9
        if kind == "touchdown":
            lim = self.p.touchdown
            tipped = False
            if lim.tip_check:
                J = np.array(tr["inertia_c_b_kgm2"]).reshape(3, 3)
                h_com = tr["r_cb_b_m"][0] - self.x_foot_m
                I_piv = float(max(J[1, 1], J[2, 2])) + tr["mass_kg"] * (self.r_foot_m**2 + h_com**2)
                w = tr["omega_bi_b_radps"]
                rate_t = math.hypot(w[1], w[2])
                g_s = frames.MU_MOON_M3PS2 / self.terrain.r_ref_m**2
                tipped = tip_over(
                    tr["mass_kg"],
                    I_piv,
                    d["v_horizontal_mps"],
                    rate_t,
                    math.radians(d["tilt_deg"]),
                    self.r_foot_m,
                    h_com,
                    g_s,
                )
            outcome = classify(d["v_vertical_mps"], d["v_horizontal_mps"], d["tilt_deg"], d["rate_dps"], lim, tipped)
        else:
            outcome = kind
            if kind == "propellant_depleted" and tank >= 0:
                d["tank"] = tank
        d["outcome"] = outcome
        self.event = DkeEvent(kind, self.t_ns, outcome, d)
        return self.event

    # ------------------------------------------------------------------ outputs
    def truth_array(self) -> np.ndarray:
        """Truth at the current time as the arena's record (a view, layout atlas_dke.propagation T_*)."""
        a = self.ar
        if not self._stage_valid:
            # no step yet: one evaluation at t on the forcing held gives the specific force
            rhs_to(self.t_ns * 1e-9, a.x, a.F, a.M, a.P, self.G, a.D, a.K[7])
            self._stage_valid = True
        return pg.truth_to(self.t_ns * 1e-9, a.A, a.L, *self._grid, self.site_arr)

    def truth(self) -> dict:
        """Truth at the current time: a dict with the TruthState fields (plain floats/lists)."""
        T = self.truth_array().tolist()
        return {
            "t_ns": self.t_ns,
            "r_bi_i_m": T[T_R : T_R + 3],
            "v_bi_i_mps": T[T_V : T_V + 3],
            "q_ib": T[T_Q_IB : T_Q_IB + 4],
            "omega_bi_b_radps": T[T_W : T_W + 3],
            "r_bl_l_m": T[T_RL : T_RL + 3],
            "v_bl_l_mps": T[T_VL : T_VL + 3],
            "q_lb": T[T_Q_LB : T_Q_LB + 4],
            "altitude_m": T[T_ALT],
            "mass_kg": T[T_MASS],
            "r_cb_b_m": T[T_CB : T_CB + 3],
            "inertia_c_b_kgm2": T[T_J : T_J + 9],
            "propellant_kg": T[T_PROP : T_PROP + self.n_tanks],
            "slosh_x_b_m": T[T_SLOSH : T_SLOSH + 3 * N_MODES],
            "specific_force_b_mps2": T[T_SF : T_SF + 3],
        }

    def com_state(self):
        """(r_CI_I_m, v_CI_I_mps) of the rigid-part centre of mass (numpy arrays)."""
        x = self.x
        C = frames.dcm(x[6:10])
        c = np.array(self.ms.c_rigid_B)
        return x[0:3] + C @ c, x[3:6] + C @ np.cross(x[10:13], c)

    def take_imu(self):
        """(dt_s, dtheta_B_rad, dv_B_mps) since the previous call; resets the accumulators."""
        x = self.x
        out = ((self.t_ns - self.t_imu_ns) * 1e-9, x[I_DTH : I_DTH + 3].tolist(), x[I_DV : I_DV + 3].tolist())
        x[I_DTH : I_DV + 3] = 0.0
        self.t_imu_ns = self.t_ns
        return out

    def touchdown_state(self, tr: dict | None = None) -> dict:
        """Touchdown figures of the current state: v_vertical_mps, v_horizontal_mps, tilt_deg, rate_dps, r_BL_L_m.

        Vertical is the local vertical at the vehicle (the radial from the Moon's centre,
        expressed in L), not L's: after a land-long re-plan the lander touches down up to
        some 200 km from the site, where L's vertical is 6-7 deg off the local one.
        """
        tr = tr or self.truth()
        vL = tr["v_bl_l_mps"]
        rL = tr["r_bl_l_m"]
        r_c = self.site.radius_m + self.site.height_m  # the Moon's centre is at (0, 0, -r_c) in L (ENU)
        u = (rL[0], rL[1], rL[2] + r_c)
        nu = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        u = (u[0] / nu, u[1] / nu, u[2] / nu)
        w, x_, y_, z_ = tr["q_lb"]
        # +x_B in L: the first column of C_LB
        xb = (1.0 - 2.0 * (y_ * y_ + z_ * z_), 2.0 * (x_ * y_ + w * z_), 2.0 * (x_ * z_ - w * y_))
        c_up = xb[0] * u[0] + xb[1] * u[1] + xb[2] * u[2]
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, c_up))))
        v_up = vL[0] * u[0] + vL[1] * u[1] + vL[2] * u[2]
        v_h = math.sqrt(max(vL[0] ** 2 + vL[1] ** 2 + vL[2] ** 2 - v_up * v_up, 0.0))
        om = tr["omega_bi_b_radps"]
        return {
            "v_vertical_mps": float(v_up),
            "v_horizontal_mps": float(v_h),
            "tilt_deg": tilt,
            "rate_dps": math.degrees(math.sqrt(om[0] ** 2 + om[1] ** 2 + om[2] ** 2)),
            "r_BL_L_m": [float(a) for a in tr["r_bl_l_m"]],
            "mass_kg": tr["mass_kg"],
            "propellant_kg": [float(a) for a in tr["propellant_kg"]],
        }
