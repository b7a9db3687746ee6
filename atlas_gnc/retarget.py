"""Braking re-plan after an engine out: land long with the thrust left, or abort.

Purpose
    When FDIR takes an engine out in braking, the braking law (guidance.braking_accel)
    still flies to the high gate S1 before the landing site; with less thrust it
    saturates, cannot slow down over the distance to go and reaches S1 (T_go below
    ``braking_tgo_end_s``) far too fast. This module decides, once, at the
    reconfiguration, where the lander can still get to: it flies the braking law in fast
    time from the current estimate with the thrust left, finds the smallest downrange
    shift of the target (the site moved along the great circle vehicle -> site, beyond
    it, on the site's sphere: the crossrange kept) for which the braking ends at S1 at
    the gate's speed, and checks the propellant (braking, then the approach and terminal
    descent's delta-v budget) and the altitude along the way.
Prediction (``braking_predict``)
    Point mass in M under central gravity mu / r^2, the thrust of the law (braking_accel
    with a_max = F_max margin / m, the magnitude clamped to [F_min, F_max] as in
    phases.braking_step) held over each step dt, the mass flow F / (Isp g0), integrated
    with the midpoint rule until the law's time to go falls below the end of braking.
Margin
    The shift is solved with ``replan_thrust_frac`` of the thrust left (thrust scale
    errors, the mass estimate, the law's closed-loop losses), so the law flown with the
    full thrust left has that margin in hand at S1; the shift of the full thrust is
    reported too (the difference is the margin in metres). The margin is small on
    purpose: a site farther than needed costs propellant (the law then throttles and the
    braking lasts longer: about 5 kg per km with two engines from 200 s), and propellant
    is what runs short. The prediction at touchdown is conservative (the approach's
    budget 440 m/s against 422 m/s flown nominally, the end mass of the lower thrust):
    45-66 kg below the propellant left in the flown cases (docs/faults.md).
Assumptions: a spherical Moon, Moon-fixed frame taken as inertial over the prediction
(Coriolis about 0.01 m/s^2 at orbital speed: some 100 m over the remaining braking); the
engine set left is flown to the end of braking. Limitations: a shift downrange only (no
crossrange or uprange solution); the approach's propellant is a delta-v budget, not a
prediction of the approach flown; the site frame L stays the original site's (DKE judges
the touchdown against the local vertical), and the HDA diverts are still judged against the original site (their
total-shift limit refuses them after a land-long).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.frames import G0_MPS2
from atlas_core.jit import kernel

from atlas_gnc import guidance as gd

# outputs of braking_predict
PT, PM, PALT_MIN, PALT, PVH, PVZ, PDR, PTGO = range(8)
NPRED = 8


@kernel
def braking_predict(
    r_M, v_M, r_T_M, gate, R_site_m, mu, m0, F_min, F_max, margin, ve_mps, tgo_end_s, dt, t_max, wk, out
):
    """Fly the braking law in fast time to its end; the end state into out (NPRED,).

    Parameters
    ----------
    r_M, v_M : ndarray (3,)
        Start position [m] and velocity [m/s] in M.
    r_T_M : ndarray (3,)
        Landing target in M [m].
    gate : ndarray (4,)
        S1: ground distance to go [m], altitude [m], horizontal and vertical speed [m/s].
    R_site_m, mu : float
        Radius of the target [m], gravitational parameter [m^3/s^2].
    m0, F_min, F_max, margin, ve_mps : float
        Start mass [kg], thrust limits [N], the braking's throttle margin [-], exhaust
        speed Isp g0 [m/s].
    tgo_end_s, dt, t_max : float
        End of braking (the law's time to go) [s], step [s], longest flight [s].
    wk : ndarray (24,)
        Work.
    out : ndarray (NPRED,)
        Duration [s], end mass [kg], least altitude [m], end altitude [m], horizontal
        speed [m/s], vertical speed [m/s], ground distance to the target [m], the law's
        last time to go [s] (all above the target's sphere).
    """
    r = wk[0:3]
    v = wk[3:6]
    a = wk[6:9]
    rm = wk[9:12]
    vm = wk[12:15]
    E = wk[15:24].reshape((3, 3))
    for i in range(3):
        r[i] = r_M[i]
        v[i] = v_M[i]
    m = m0
    t = 0.0
    alt_min = 1e30
    T = 1e30
    c = 1.0 / ve_mps
    while t < t_max:
        rn = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        alt = rn - R_site_m
        if alt < alt_min:
            alt_min = alt
        if alt < 0.0:
            break
        T = gd.braking_accel(r, v, r_T_M, gate[0], gate[1], gate[2], gate[3], R_site_m, mu, F_max * margin / m, E, a)
        if T < tgo_end_s:
            break
        na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        F = min(max(m * na, F_min), F_max)
        k = F / (m * na) if na > 0.0 else 0.0
        for i in range(3):
            a[i] *= k
        # midpoint step with the thrust acceleration held (the mass flow over the step)
        g = -mu / (rn * rn * rn)
        for i in range(3):
            rm[i] = r[i] + 0.5 * dt * v[i]
            vm[i] = v[i] + 0.5 * dt * (a[i] + g * r[i])
        rmn = math.sqrt(rm[0] * rm[0] + rm[1] * rm[1] + rm[2] * rm[2])
        gm = -mu / (rmn * rmn * rmn)
        dm = F * c * dt
        am = m / (m - 0.5 * dm)
        for i in range(3):
            r[i] += dt * vm[i]
            v[i] += dt * (a[i] * am + gm * rm[i])
        m -= dm
        t += dt
    rn = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    ang = gd.curvilinear_frame(r, r_T_M, E)
    vup = (v[0] * r[0] + v[1] * r[1] + v[2] * r[2]) / rn
    vh2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - vup * vup
    out[PT] = t
    out[PM] = m
    out[PALT_MIN] = alt_min
    out[PALT] = rn - R_site_m
    out[PVH] = math.sqrt(max(vh2, 0.0))
    out[PVZ] = vup
    out[PDR] = R_site_m * ang
    out[PTGO] = T


def shifted_target(r_M, r_T_M, shift_m: float) -> np.ndarray:
    """The target moved ``shift_m`` [m] of ground distance beyond itself along the great
    circle vehicle -> target (its radius kept), in M [m]."""
    r, tg = np.asarray(r_M, dtype=float), np.asarray(r_T_M, dtype=float)
    R = float(np.linalg.norm(tg))
    n = np.cross(r, tg)
    n /= np.linalg.norm(n)
    ang = shift_m / R
    # Rodrigues rotation of tg about n by ang (n is normal to tg)
    return tg * math.cos(ang) + np.cross(n, tg) * math.sin(ang)


@dataclass
class Replan:
    """What the re-plan found."""

    ok: bool
    shift_m: float  # downrange shift of the target, with the margin [m]
    shift_full_thrust_m: float  # the shift the full thrust left needs [m]
    r_T_M: np.ndarray  # new target in M [m]
    pred: np.ndarray  # braking_predict's output for the new target (planning thrust)
    propellant_s1_kg: float  # main propellant predicted at S1 [kg]
    propellant_landing_kg: float  # predicted at touchdown [kg]
    reason: str = ""


class BrakingReplan:
    """The land-long search. Parameters: ``cfg`` (params.Params), ``mu``, ``isp_s``."""

    def __init__(self, cfg, mu: float, isp_s: float):
        self.cfg = cfg
        gt = cfg.gates
        self.gate = np.array([gt.s1_downrange_m, gt.s1_altitude_m, gt.s1_v_horizontal_mps, gt.s1_v_vertical_mps])
        self.mu = mu
        self.isp = isp_s
        self.wk = np.zeros(24)
        self.out = np.zeros(NPRED)

    def predict(self, r_M, v_M, r_T_M, R_site_m, m_kg, F_min, F_max) -> np.ndarray:
        c = self.cfg
        braking_predict(
            np.ascontiguousarray(r_M, dtype=float),
            np.ascontiguousarray(v_M, dtype=float),
            np.ascontiguousarray(r_T_M, dtype=float),
            self.gate,
            float(R_site_m),
            self.mu,
            float(m_kg),
            float(F_min),
            float(F_max),
            float(c.guidance.throttle_margin),
            self.isp * G0_MPS2,
            float(c.gates.braking_tgo_end_s),
            float(c.fdir.replan_step_s),
            float(c.fdir.replan_t_max_s),
            self.wk,
            self.out,
        )
        return self.out.copy()

    def _reaches(self, p) -> bool:
        f = self.cfg.fdir
        return bool(
            p[PVH] <= self.gate[2] + f.replan_speed_tol_mps and p[PALT_MIN] > 0.0 and p[PTGO] < 1e29 and p[PT] > 0.0
        )

    def _shift(self, r_M, v_M, r_T_M, R, m, F_min, F_max) -> tuple[float, np.ndarray]:
        """Smallest shift [m] (to ``replan_shift_tol_m``) whose prediction reaches S1; inf if none."""
        f = self.cfg.fdir
        p0 = self.predict(r_M, v_M, r_T_M, R, m, F_min, F_max)
        if self._reaches(p0):
            return 0.0, p0
        hi = f.replan_shift_max_m
        p_hi = self.predict(r_M, v_M, shifted_target(r_M, r_T_M, hi), R, m, F_min, F_max)
        if not self._reaches(p_hi):
            return math.inf, p_hi
        lo = 0.0
        while hi - lo > f.replan_shift_tol_m:
            mid = 0.5 * (lo + hi)
            p = self.predict(r_M, v_M, shifted_target(r_M, r_T_M, mid), R, m, F_min, F_max)
            if self._reaches(p):
                hi, p_hi = mid, p
            else:
                lo = mid
        return hi, p_hi

    def solve(self, r_M, v_M, r_T_M, m_kg: float, propellant_kg: float, F_min: float, F_max: float) -> Replan:
        """The re-plan from the estimate (r_M, v_M), the current target r_T_M, the mass and
        main propellant [kg] and the thrust limits of the engines left [N]."""
        f = self.cfg.fdir
        R = float(np.linalg.norm(r_T_M))
        full, _ = self._shift(r_M, v_M, r_T_M, R, m_kg, F_min, F_max)
        k = f.replan_thrust_frac
        shift, p = self._shift(r_M, v_M, r_T_M, R, m_kg, F_min * k, F_max * k)
        if not math.isfinite(shift):
            return Replan(
                False,
                shift,
                full,
                np.asarray(r_T_M, dtype=float).copy(),
                p,
                math.nan,
                math.nan,
                f"no downrange shift up to {f.replan_shift_max_m:.0f} m lets the braking reach the high gate"
                f" with {k:g} x {F_max:.0f} N (ends at {p[PVH]:.0f} m/s, least altitude {p[PALT_MIN]:.0f} m)",
            )
        # propellant: the braking predicted with the full thrust left to the new target (it
        # throttles), the approach and terminal descent's delta-v budget after S1
        r_new = shifted_target(r_M, r_T_M, shift)
        p_full = self.predict(r_M, v_M, r_new, R, m_kg, F_min, F_max)
        m_s1 = min(p[PM], p_full[PM])
        prop_s1 = propellant_kg - (m_kg - m_s1)
        prop_land = prop_s1 - m_s1 * (1.0 - math.exp(-f.replan_approach_dv_mps / (self.isp * G0_MPS2)))
        ok, reason = True, ""
        if prop_land < f.replan_reserve_kg:
            ok = False
            reason = (
                f"landing {shift:.0f} m long leaves {prop_land:.0f} kg of propellant at touchdown"
                f" (below the {f.replan_reserve_kg:.0f} kg reserve)"
            )
        return Replan(ok, shift, full, r_new, p, prop_s1, prop_land, reason)
