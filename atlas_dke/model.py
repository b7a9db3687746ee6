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
Limitations
    Contact dynamics are not modelled: the run ends at the first foot contact.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from atlas_core import frames
from atlas_core.vehicle import Vehicle

from atlas_dke import gravity
from atlas_dke.dynamics import I_DTH, I_DV, I_SLOSH, N_STATE, Rhs
from atlas_dke.events import classify, illinois, tip_over
from atlas_core.mission import initial_state, mission_from
from atlas_dke.integrators import STEPPERS, heun_step
from atlas_dke.massprops import MassModel, system_properties
from atlas_dke.params import DkeParams
from atlas_dke.profile import ProfileTimeline
from atlas_dke.terrain import Terrain, data_path


@dataclass
class DkeEvent:
    """A terminal event found during propagation."""

    kind: str                 # touchdown | propellant_depleted | slosh_limit
    t_ns: int
    outcome: str
    detail: dict = field(default_factory=dict)


class DkeModel:
    """Truth dynamics of the lander.

    Parameters
    ----------
    params : DkeParams
    vehicle : atlas_core.vehicle.Vehicle
    site : Mapping with lat_deg, lon_deg, height_m
    mission : Mapping (schema atlas_core.mission.Mission)
    initial : optional (r_BI_I_m, v_BI_I_mps, q_IB, omega_BI_B_radps) overriding the mission's
    propellant_kg : optional initial tank masses overriding the vehicle's (4 main + RCS)
    """

    def __init__(self, params: DkeParams | None = None, vehicle: Vehicle | None = None,
                 site=None, mission=None, initial=None, propellant_kg=None):
        self.p = params or DkeParams()
        self.vehicle = vehicle or Vehicle()
        site = site or {"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0}
        self.site = frames.Site(float(site["lat_deg"]), float(site["lon_deg"]), float(site.get("height_m", 0.0)))
        self.mission = mission_from(mission)
        self._initial = initial
        self._prop0 = propellant_kg
        self.terrain = Terrain(self.site, self.p.terrain.height_map_file)
        C = self.site.C_ML
        self._site_axes = (tuple(float(a) for a in C[:, 0]), tuple(float(a) for a in C[:, 1]),
                           tuple(float(a) for a in C[:, 2]), tuple(float(a) for a in self.site.r_LM_M_m))
        q = self.site.q_ML
        self._q_LM = (float(q[0]), -float(q[1]), -float(q[2]), -float(q[3]))
        self.mass_model = MassModel(self.vehicle, self.p.slosh.enabled)
        g = self.p.gravity
        sh = None
        if g.model == "sh":
            table = gravity.load_table(data_path(g.table) if g.table else gravity.DEFAULT_TABLE)
            sh = gravity.SphericalHarmonicField(table, g.degree)
        self.sh = sh
        self.rhs = Rhs(g.model, sh, "stage" if g.sh_update_s == 0.0 else "step", g.gravity_gradient_torque,
                       self.p.slosh.damping_ratio)
        self.sh_update_ns = int(round(g.sh_update_s * 1e9))
        self.step_fn = STEPPERS[self.p.integrator.method]
        self.max_step_ns = max(1, int(round(self.p.integrator.max_step_s * 1e9)))
        self.edges = self.p.integrator.edges
        self.short_piece_s = self.p.integrator.short_piece_s
        self._lim2 = self.p.slosh.amplitude_max_m ** 2
        self.n_tanks = self.vehicle.n_tanks
        self.timeline = ProfileTimeline(self.n_tanks)
        feet = self.vehicle.feet_B_m
        self.feet = tuple(tuple(float(a) for a in f) for f in feet)
        self._foot_reach = max(math.sqrt(sum(a * a for a in f)) for f in self.feet) if feet else 0.0
        self.r_foot_m = float(np.mean([math.hypot(f[1], f[2]) for f in self.feet])) if feet else 1.0
        self.x_foot_m = float(np.mean([f[0] for f in self.feet])) if feet else 0.0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self):
        """Initial state at t = 0 (nominal plus the dispersion parameters)."""
        if self._initial is not None:
            r, v, q, w = (np.asarray(a, float) for a in self._initial)
        else:
            r, v, q, w = initial_state(self.mission, {"lat_deg": self.site.lat_deg, "lon_deg": self.site.lon_deg,
                                                      "height_m": self.site.height_m}, self.vehicle)
        d = self.p.dispersion
        if any(d.dr_L_m) or any(d.dv_L_mps):
            rL, vL = self.site.inertial_to_site(0.0, r, v)
            r, v = self.site.site_to_inertial(0.0, rL + np.array(d.dr_L_m), vL + np.array(d.dv_L_mps))
        if any(d.dattitude_B_deg):
            q = frames.qmul(q, frames.quat_from_rotvec(np.radians(np.array(d.dattitude_B_deg))))
        w = np.asarray(w, float) + np.radians(np.array(d.domega_B_dps))
        q = frames.qnormalize(q)
        x = [0.0] * N_STATE
        x[0:3] = [float(a) for a in r]
        x[3:6] = [float(a) for a in v]
        x[6:10] = [float(a) for a in q]
        x[10:13] = [float(a) for a in w]
        y0, z0 = self.p.slosh.initial_displacement_m
        if self.p.slosh.enabled:
            for k in range(4):
                x[I_SLOSH + 4 * k] = float(y0)
                x[I_SLOSH + 4 * k + 1] = float(z0)
        self.x = x
        if self._prop0 is not None:
            prop = [float(a) for a in self._prop0]
        else:
            prop = [float(a) for a in self.vehicle.main_propellant_kg] + [float(self.vehicle.rcs_propellant_kg)]
        prop = [max(0.0, a + b) for a, b in zip(prop, d.dpropellant_kg)]
        self.prop = prop
        self.prop0 = list(prop)
        self.t_ns = 0
        self.t_imu_ns = 0
        self._sh_next_ns = 0
        self._stage_valid = False
        self.done = False
        self.event: DkeEvent | None = None
        self.ms = self.mass_model.evaluate(self.prop)
        self._prop_sum_ms = sum(self.prop)
        self.rhs.set_mass(self.ms)

    def add_profile(self, *args):
        """Add one actuator profile (see ProfileTimeline.add)."""
        self.timeline.add(*args)

    # ------------------------------------------------------------------ propagation
    def propagate(self, t1_ns: int) -> DkeEvent | None:
        """Integrate the state from the current time to t1_ns; returns a terminal event or None."""
        if self.done or t1_ns <= self.t_ns:
            return None
        t0_ns = self.t_ns
        rhs = self.rhs
        if self._prop_sum_ms - sum(self.prop) >= self.p.mass_update_kg:
            self.ms = self.mass_model.evaluate(self.prop)
            self._prop_sum_ms = sum(self.prop)
            rhs.set_mass(self.ms)
        if self.sh is not None and not rhs.sh_stage and t0_ns >= self._sh_next_ns:
            self._update_sh(t0_ns, self.x)
        pieces = self.timeline.pieces(t0_ns, t1_ns)
        if self.edges == "moments":
            ev = self._propagate_moments(t0_ns, t1_ns, pieces)
        else:
            ev = self._propagate_split(t0_ns, t1_ns, pieces)
        if ev is None:
            self.t_ns = t1_ns
            self.timeline.prune(t1_ns)
        self._stage_valid = self.rhs.last_out is not None
        return ev

    # split: one integrator step (or more, <= max_step) per profile segment -----------------
    def _propagate_split(self, t0_ns, t1_ns, pieces):
        rhs = self.rhs
        x = self.x
        prop = self.prop
        nt = self.n_tanks
        for a_ns, b_ns, seg in pieces:
            ta = a_ns * 1e-9
            dur = (b_ns - a_ns) * 1e-9
            md_a, md_s = _mdot(seg, ta, nt)
            rhs.set_piece(ta, seg, self._mass_now(), sum(md_a), sum(md_s))
            t_dep, k_dep = _first_depletion(prop, md_a, md_s, dur)
            t_end_piece = ta + (t_dep if t_dep is not None else dur)
            step = self.step_fn if dur >= self.short_piece_s else heun_step
            n = max(1, -(-(b_ns - a_ns) // self.max_step_ns))
            h = dur / n
            t = ta
            for i in range(n):
                te = ta + (i + 1) * h
                if te > t_end_piece:
                    te = t_end_piece
                if te <= t:
                    break
                xn = step(rhs, t, x, te - t)
                _normalise(xn)
                kind = self._event_check(te, xn)
                if kind is not None:
                    x0, tt = x, t

                    def restep(tau, x0=x0, tt=tt, step=step):
                        xr = step(rhs, tt, x0, tau - tt) if tau > tt else list(x0)
                        _normalise(xr)
                        return xr

                    tau, xn = self._locate(kind, tt, te, x0, xn, restep)
                    self._draw(md_a, md_s, tau - ta)
                    return self._finish(kind, xn, tau)
                x, t = xn, te
            self._draw(md_a, md_s, t - ta)
            if t_dep is not None:
                prop[k_dep] = 0.0
                return self._finish("propellant_depleted", x, ta + t_dep, tank=k_dep)
        self.x = x
        return None

    # moments: fixed steps on the DKE grid, each step's forcing represented by the quadratic with
    # the same 0th, 1st and 2nd time moments as the piecewise-linear profile ---------------------
    def _propagate_moments(self, t0_ns, t1_ns, pieces):
        rhs = self.rhs
        nt = self.n_tanks
        # exact depletion over the whole interval
        prop = list(self.prop)
        t_end_ns, k_dep = t1_ns, -1
        for a_ns, b_ns, seg in pieces:
            ta = a_ns * 1e-9
            md_a, md_s = _mdot(seg, ta, nt)
            t_dep, k = _first_depletion(prop, md_a, md_s, (b_ns - a_ns) * 1e-9)
            if t_dep is not None:
                t_end_ns, k_dep = a_ns + int(round(t_dep * 1e9)), k
                break
            s_ = (b_ns - a_ns) * 1e-9
            for j in range(nt):
                prop[j] -= s_ * (md_a[j] + 0.5 * s_ * md_s[j])
        x = self.x
        n = max(1, -(-(t_end_ns - t0_ns) // self.max_step_ns))
        grid = [t0_ns + ((t_end_ns - t0_ns) * i) // n for i in range(n + 1)]
        step = self.step_fn
        m_now = self._mass_now()
        for i in range(n):
            a_ns, b_ns = grid[i], grid[i + 1]
            sub = [p for p in pieces if p[1] > a_ns and p[0] < b_ns]
            m_b = self._set_moment_forcing(a_ns, b_ns, sub, m_now)
            ta, te = a_ns * 1e-9, b_ns * 1e-9
            xn = step(rhs, ta, x, te - ta)
            _normalise(xn)
            kind = self._event_check(te, xn)
            if kind is not None:
                x0 = x

                def restep(tau, x0=x0, a_ns=a_ns, sub=sub, m_now=m_now):
                    tau_ns = int(round(tau * 1e9))
                    if tau_ns <= a_ns:
                        return list(x0)
                    self._set_moment_forcing(a_ns, tau_ns, sub, m_now)
                    xr = step(rhs, a_ns * 1e-9, x0, (tau_ns - a_ns) * 1e-9)
                    _normalise(xr)
                    return xr

                tau, xn = self._locate(kind, ta, te, x0, xn, restep)
                self._draw_pieces(pieces, t0_ns, int(round(tau * 1e9)))
                return self._finish(kind, xn, tau)
            x, m_now = xn, m_b
        self._draw_pieces(pieces, t0_ns, t_end_ns)
        if k_dep >= 0:
            self.prop[k_dep] = 0.0
            return self._finish("propellant_depleted", x, t_end_ns * 1e-9, tank=k_dep)
        self.x = x
        return None

    def _set_moment_forcing(self, a_ns, b_ns, sub, m_a):
        """Quadratic forcing on [a, b] with the profile's moments; returns the mass at b."""
        h = (b_ns - a_ns) * 1e-9
        mu = [0.0] * 18          # (mu0, mu1, mu2) x 6 channels
        mass_pieces = []
        m = m_a
        rref = (0.0, 0.0, 0.0)
        nt = self.n_tanks
        for pa, pb, seg in sub:
            pa, pb = max(pa, a_ns), min(pb, b_ns)
            if pb <= pa:
                continue
            tau_a = (pa - a_ns) * 1e-9
            dur = (pb - pa) * 1e-9
            md_a, md_s = _mdot(seg, pa * 1e-9, nt)
            mdot, mdd = sum(md_a), sum(md_s)
            mass_pieces.append((tau_a, m, mdot, mdd))
            m -= dur * (mdot + 0.5 * dur * mdd)
            if seg is None:
                continue
            rref = seg.r_ref
            sa = tau_a / h
            sb = sa + dur / h
            # moments of a linear function u on [sa, sb]: mu_k = ua Wa_k + ub Wb_k, with
            # Wa_k = int (sb - s) s^k ds / (sb - sa), Wb_k = int (s - sa) s^k ds / (sb - sa)
            d = sb - sa
            sa2, sb2 = sa * sa, sb * sb
            I1 = d
            I2 = 0.5 * (sb2 - sa2)
            I3 = (sb2 * sb - sa2 * sa) / 3.0
            I4 = 0.25 * (sb2 * sb2 - sa2 * sa2)
            wb0 = (I2 - sa * I1) / d
            wb1 = (I3 - sa * I2) / d
            wb2 = (I4 - sa * I3) / d
            wa0, wa1, wa2 = I1 - wb0, I2 - wb1, I3 - wb2
            if pa == seg.t0_ns and pb == seg.t1_ns:
                UA = seg.f0 + seg.tq0
                UB = seg.f1 + seg.tq1
            else:
                sd = seg.t1_ns - seg.t0_ns
                fa = (pa - seg.t0_ns) / sd
                fb = (pb - seg.t0_ns) / sd
                UA = tuple(v0 + fa * (v1 - v0) for v0, v1 in zip(seg.f0 + seg.tq0, seg.f1 + seg.tq1))
                UB = tuple(v0 + fb * (v1 - v0) for v0, v1 in zip(seg.f0 + seg.tq0, seg.f1 + seg.tq1))
            j = 0
            for ua, ub in zip(UA, UB):
                mu[j] += ua * wa0 + ub * wb0
                mu[j + 1] += ua * wa1 + ub * wb1
                mu[j + 2] += ua * wa2 + ub * wb2
                j += 3
        if not mass_pieces:
            mass_pieces.append((0.0, m_a, 0.0, 0.0))
        coef = []
        for c in range(6):
            m0, m1, m2 = mu[3 * c], mu[3 * c + 1], mu[3 * c + 2]
            a0 = m0
            a1 = 3.0 * (2.0 * m1 - m0)
            a2 = 5.0 * (6.0 * m2 - 6.0 * m1 + m0)
            coef.append((a0 - a1 + a2, (2.0 * a1 - 6.0 * a2) / h, 6.0 * a2 / (h * h)))
        fc = tuple(coef[c][k] for k in range(3) for c in range(3))
        tc = tuple(coef[3 + c][k] for k in range(3) for c in range(3))
        self.rhs.set_forcing(a_ns * 1e-9, fc, tc, rref, tuple(mass_pieces))
        return m

    def _draw_pieces(self, pieces, a_ns, b_ns):
        nt = self.n_tanks
        for pa, pb, seg in pieces:
            pa, pb = max(pa, a_ns), min(pb, b_ns)
            if pb <= pa or seg is None:
                continue
            md_a, md_s = _mdot(seg, pa * 1e-9, nt)
            self._draw(md_a, md_s, (pb - pa) * 1e-9)

    def _locate(self, kind, ta, te, x0, xn, restep):
        """Event time in (ta, te] and the state there, by Illinois root finding on re-steps."""
        g0 = self._event_value(kind, ta, x0)
        g1 = self._event_value(kind, te, xn)
        if g0 <= 0.0:
            return ta, list(x0)
        tau, _ = illinois(lambda t: self._event_value(kind, t, restep(t)), ta, te, g0, g1, tol=1e-9)
        return tau, restep(tau)

    def _finish(self, kind, x, tau, tank=-1):
        self.x = x
        self.t_ns = int(round(tau * 1e9))
        return self._terminal(kind, x, tank=tank)

    def _update_sh(self, t_ns: int, x):
        """Harmonic perturbation at the CoM now and at its straight-line prediction ahead."""
        t = t_ns * 1e-9
        C = frames.dcm(x[6:10]).ravel()
        c = self.ms.c_rigid_B
        R = [x[i] + C[3 * i] * c[0] + C[3 * i + 1] * c[1] + C[3 * i + 2] * c[2] for i in range(3)]
        d = self.sh_update_ns * 1e-9
        a0 = self.sh.perturbation_I(t, *R)
        a1 = self.sh.perturbation_I(t + d, R[0] + d * x[3], R[1] + d * x[4], R[2] + d * x[5])
        self.rhs.pert = (*a0, *((b - a) / d for a, b in zip(a0, a1)))
        self.rhs.pert_t = t
        self._sh_next_ns = t_ns + self.sh_update_ns

    def _mass_now(self) -> float:
        """Total mass [kg] now: the mass properties' total less the propellant drawn since."""
        return self.ms.m_total - (self._prop_sum_ms - sum(self.prop))

    def _draw(self, md_a, md_s, s):
        prop = self.prop
        for k in range(len(prop)):
            if md_a[k] != 0.0 or md_s[k] != 0.0:
                prop[k] -= s * (md_a[k] + 0.5 * s * md_s[k])
                if prop[k] < 0.0:
                    prop[k] = 0.0

    def _event_check(self, t, x):
        if self.feet and self._touch_value(t, x) <= 0.0:
            return "touchdown"
        if self.p.slosh.enabled and self.rhs.slosh_on:
            lim2 = self._lim2
            for k in range(4):
                i = I_SLOSH + 4 * k
                if x[i] * x[i] + x[i + 1] * x[i + 1] > lim2:
                    return "slosh_limit"
        return None

    def _event_value(self, kind, t, x):
        if kind == "touchdown":
            return self._touch_value(t, x)
        amp = max(x[I_SLOSH + 4 * k] ** 2 + x[I_SLOSH + 4 * k + 1] ** 2 for k in range(4))
        return self.p.slosh.amplitude_max_m - math.sqrt(amp)

    def _touch_value(self, t, x):
        """Lowest foot height above the terrain [m]."""
        r0, r1, r2 = x[0], x[1], x[2]
        alt = self.terrain.altitude_I(t, r0, r1, r2, frames.OMEGA_MOON_RADPS)
        if alt > self._foot_reach + 200.0:
            return alt - self._foot_reach
        C = frames.dcm(x[6:10]).ravel()
        best = math.inf
        for fx, fy, fz in self.feet:
            px = r0 + C[0] * fx + C[1] * fy + C[2] * fz
            py = r1 + C[3] * fx + C[4] * fy + C[5] * fz
            pz = r2 + C[6] * fx + C[7] * fy + C[8] * fz
            h = self.terrain.altitude_I(t, px, py, pz, frames.OMEGA_MOON_RADPS)
            if h < best:
                best = h
        return best

    def _terminal(self, kind, x, tank=-1) -> DkeEvent:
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
                I_piv = float(max(J[1, 1], J[2, 2])) + tr["mass_kg"] * (self.r_foot_m ** 2 + h_com ** 2)
                w = tr["omega_bi_b_radps"]
                rate_t = math.hypot(w[1], w[2])
                g_s = frames.MU_MOON_M3PS2 / self.terrain.r_ref_m ** 2
                tipped = tip_over(tr["mass_kg"], I_piv, d["v_horizontal_mps"], rate_t,
                                  math.radians(d["tilt_deg"]), self.r_foot_m, h_com, g_s)
            outcome = classify(d["v_vertical_mps"], d["v_horizontal_mps"], d["tilt_deg"], d["rate_dps"], lim, tipped)
        else:
            outcome = kind
            if tank >= 0:
                d["tank"] = tank
        d["outcome"] = outcome
        self.event = DkeEvent(kind, self.t_ns, outcome, d)
        return self.event

    # ------------------------------------------------------------------ outputs
    def truth(self) -> dict:
        """Truth at the current time: a dict with the TruthState fields (plain floats/lists)."""
        x = self.x
        t = self.t_ns * 1e-9
        site = self.site
        th = frames.OMEGA_MOON_RADPS * t
        c, s = math.cos(th), math.sin(th)
        r0, r1, r2, v0, v1, v2 = x[0:6]
        # I -> M
        rm = (c * r0 + s * r1, -s * r0 + c * r1, r2)
        vm0 = c * v0 + s * v1
        vm1 = -s * v0 + c * v1
        om = frames.OMEGA_MOON_RADPS
        vm = (vm0 + om * rm[1], vm1 - om * rm[0], v2)
        e_, n_, u_, p = self._site_axes
        dr = (rm[0] - p[0], rm[1] - p[1], rm[2] - p[2])
        rL = [e_[0] * dr[0] + e_[1] * dr[1] + e_[2] * dr[2], n_[0] * dr[0] + n_[1] * dr[1] + n_[2] * dr[2],
              u_[0] * dr[0] + u_[1] * dr[1] + u_[2] * dr[2]]
        vL = [e_[0] * vm[0] + e_[1] * vm[1] + e_[2] * vm[2], n_[0] * vm[0] + n_[1] * vm[1] + n_[2] * vm[2],
              u_[0] * vm[0] + u_[1] * vm[1] + u_[2] * vm[2]]
        q_IB = x[6:10]
        q_MI = (math.cos(0.5 * th), 0.0, 0.0, -math.sin(0.5 * th))
        q_LM = self._q_LM
        q_LB = frames.qmul(frames.qmul(q_LM, q_MI), q_IB).tolist()
        if q_LB[0] < 0.0:
            q_LB = [-a for a in q_LB]
        alt = self.terrain.altitude_I(t, r0, r1, r2, om)
        ms = self.ms
        m, cB, J = system_properties(ms, x, I_SLOSH, self._mass_now())
        J = J.ravel().tolist()
        # specific force: the integrator's last stage (at t, the left limit of the forcing, on the
        # state predicted by the stage; within O(h^4) of the final state) or one evaluation at t = 0
        der = self.rhs.last_out if self._stage_valid else self.rhs(t, x)
        return {
            "t_ns": self.t_ns,
            "r_bi_i_m": [r0, r1, r2], "v_bi_i_mps": [v0, v1, v2], "q_ib": list(q_IB),
            "omega_bi_b_radps": list(x[10:13]), "r_bl_l_m": rL, "v_bl_l_mps": vL, "q_lb": list(q_LB),
            "altitude_m": alt, "mass_kg": m, "r_cb_b_m": list(cB), "inertia_c_b_kgm2": J,
            "propellant_kg": list(self.prop),
            "slosh_x_b_m": [v for k in range(4) for v in (0.0, x[I_SLOSH + 4 * k], x[I_SLOSH + 4 * k + 1])],
            "specific_force_b_mps2": [der[32], der[33], der[34]],
        }

    def com_state(self):
        """(r_CI_I_m, v_CI_I_mps) of the rigid-part centre of mass (numpy arrays)."""
        x = self.x
        C = frames.dcm(x[6:10])
        c = np.array(self.ms.c_rigid_B)
        w = np.array(x[10:13])
        return np.array(x[0:3]) + C @ c, np.array(x[3:6]) + C @ np.cross(w, c)

    def take_imu(self):
        """(dt_s, dtheta_B_rad, dv_B_mps) since the previous call; resets the accumulators."""
        x = self.x
        out = ((self.t_ns - self.t_imu_ns) * 1e-9, x[I_DTH:I_DTH + 3], x[I_DV:I_DV + 3])
        for i in range(I_DTH, I_DV + 3):
            x[i] = 0.0
        self.t_imu_ns = self.t_ns
        return out

    def touchdown_state(self, tr: dict | None = None) -> dict:
        """Touchdown figures of the current state: v_vertical_mps, v_horizontal_mps, tilt_deg, rate_dps, r_BL_L_m."""
        tr = tr or self.truth()
        vL = tr["v_bl_l_mps"]
        q = tr["q_lb"]
        w, x_, y_, z_ = q
        c20 = 2.0 * (x_ * z_ - w * y_)   # (C_LB)[2, 0]: up component of +x_B
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, c20))))
        om = tr["omega_bi_b_radps"]
        return {
            "v_vertical_mps": float(vL[2]),
            "v_horizontal_mps": float(math.hypot(vL[0], vL[1])),
            "tilt_deg": tilt,
            "rate_dps": math.degrees(math.sqrt(om[0] ** 2 + om[1] ** 2 + om[2] ** 2)),
            "r_BL_L_m": [float(a) for a in tr["r_bl_l_m"]],
            "mass_kg": tr["mass_kg"],
            "propellant_kg": [float(a) for a in tr["propellant_kg"]],
        }


# ---------------------------------------------------------------------- helpers
def _mdot(seg, t_s: float, nt: int):
    """(mass flow per tank at t_s, its slope per second) of a segment (zeros for None)."""
    if seg is None:
        z = (0.0,) * nt
        return z, z
    off = t_s - seg.t0_ns * 1e-9
    md_s = seg.md_slope
    if off == 0.0:
        return seg.md0, md_s
    return tuple(s + off * k for s, k in zip(seg.md0, md_s)), md_s


def _first_depletion(prop, md_a, md_s, dur):
    """(time from the piece start [s], tank) of the first tank to empty within dur, or (None, -1)."""
    t_dep, k_dep = None, -1
    for k in range(len(prop)):
        if dur * (md_a[k] + 0.5 * dur * md_s[k]) < prop[k]:
            continue
        s_k = _depletion_time(prop[k], md_a[k], md_s[k], dur)
        if s_k is not None and (t_dep is None or s_k < t_dep):
            t_dep, k_dep = s_k, k
    return t_dep, k_dep


def _depletion_time(m: float, md0: float, mds: float, dur: float):
    """Smallest s in (0, dur] with md0 s + mds s^2 / 2 = m (mass drawn reaches m), or None."""
    if md0 <= 0.0 and mds <= 0.0:
        return None
    drawn = dur * (md0 + 0.5 * dur * mds)
    if drawn < m:
        return None
    if m <= 0.0:
        return 0.0
    if abs(mds) < 1e-15:
        return m / md0
    # 0.5 mds s^2 + md0 s - m = 0
    disc = md0 * md0 + 2.0 * mds * m
    if disc < 0.0:
        return None
    sq = math.sqrt(disc)
    # numerically stable root
    s = (2.0 * m) / (md0 + sq) if md0 + sq != 0.0 else (-md0 + sq) / mds
    return s if 0.0 < s <= dur * (1.0 + 1e-12) else None


def _normalise(x):
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    if x[6] < 0.0:
        n = -n
    x[6] /= n
    x[7] /= n
    x[8] /= n
    x[9] /= n
