"""Guidance laws of the descent: braking, pitch-up, polynomial approach, terminal descent.

Purpose
    Per phase, the reference the control channels track: position, velocity and the
    feed-forward acceleration, plus the time to go. The attitude reference follows from
    the thrust direction (control.thrust_attitude).

Laws
    - Braking (S0 -> S1): E-guidance (polynomial law with kr = 6) in the local
      curvilinear frame of the great circle through the vehicle and the target
      (downrange, crossrange, altitude), with the gravity history over the arc (the
      centrifugal relief decays with the horizontal speed) and the transport term of
      that frame; time to go from a constant deceleration over the distance to go;
      flown at maximum thrust while the law saturates (vertical and crossrange
      priority), then throttled by the law (Apollo P63 style).
    - Pitch-up (S1 -> S2): the approach polynomial is planned at S1; the thrust axis
      slews towards it at a rate limit (control.slew_towards).
    - Approach (S2 -> LG -> S3): polynomial references r(tau) from the state at the
      plan time: quartic (Apollo, Klumpp 1974) in each axis of the site frame L, to
      the low gate LG (a few hundred metres above and just before the target, so that
      the HDA lidar around -x_B sees the site) and from LG to S3 (rf, vf, af); each
      leg's duration is the shortest that keeps the tilt and thrust within limits.
      Retargeted on divert (Apollo P64 redesignation) from the current reference state
      with the remaining time to go.
    - Terminal (S3 -> touchdown): constant descent speed, horizontal velocity nulled and
      the target position held (P66).

Assumptions: a spherical Moon; gravity taken constant over the remaining braking arc in
the curvilinear frame (re-solved at every step, closed loop). Limitations: no
fuel-optimal (convexified) law.
Kernels: the per-step laws (``braking_accel``, ``curvilinear_frame``, ``plan_eval``,
``polynomial_accel``) are atlas_core.jit kernels writing into preallocated outputs; the
plan construction and its limit checks run at phase changes and diverts only.
References: Klumpp, Automatica 10 (1974); Lu, JGCD 41(7) 2018; ../../shared/REFERENCE.md.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel


# ---------------------------------------------------------------------------------------
# the polynomial law (closed loop) and its reference trajectory (open loop)


@kernel
def polynomial_accel(r, v, rf, vf, af, g, T, kr, out):
    """Commanded thrust acceleration of the unified polynomial law (Lu 2018), into out.

    Parameters
    ----------
    r, v : ndarray, shape (3,)
        Current position [m] and velocity [m/s].
    rf, vf, af : ndarray, shape (3,)
        Target position, velocity and thrust acceleration at T (af unused for kr = 6).
    g : ndarray, shape (3,)
        Gravity [m/s^2], taken constant.
    T : float
        Time to go [s], > 0.
    kr : float
        6: E-guidance, 12: Apollo.
    out : ndarray, shape (3,)
        Thrust (non-gravitational) acceleration a_T [m/s^2].
    """
    for i in range(3):
        out[i] = (
            (2.0 / T) * (1.0 - kr / 3.0) * (vf[i] - v[i])
            + (kr / (T * T)) * (rf[i] - r[i] - v[i] * T)
            + (kr / 6.0 - 1.0) * af[i]
            + (kr / 6.0 - 2.0) * g[i]
        )


@kernel
def plan_eval(coef, tau, out):
    """(r, v, a) of a quartic plan at tau [s] from its start into the rows of out (3, 3).

    coef (5, 3): r0, v0, c2, c3, c4 (r = r0 + v0 tau + c2 tau^2 + c3 tau^3 + c4 tau^4).
    """
    t2 = tau * tau
    t3 = t2 * tau
    for i in range(3):
        c2, c3, c4 = coef[2, i], coef[3, i], coef[4, i]
        out[0, i] = coef[0, i] + coef[1, i] * tau + c2 * t2 + c3 * t3 + c4 * t2 * t2
        out[1, i] = coef[1, i] + 2.0 * c2 * tau + 3.0 * c3 * t2 + 4.0 * c4 * t3
        out[2, i] = 2.0 * c2 + 6.0 * c3 * tau + 12.0 * c4 * t2


class PolyPlan:
    """Quartic reference per axis from (r0, v0) at t0 to (rf, vf, af) at t0 + T.

    r(tau) = r0 + v0 tau + c2 tau^2 + c3 tau^3 + c4 tau^4, which is the trajectory the
    Apollo law (kr = 12) flies in a uniform field.
    """

    def __init__(self, t0: float, T: float, r0, v0, rf, vf, af):
        self.t0, self.T = float(t0), float(T)
        self.r0 = np.array(r0, dtype=float)
        self.v0 = np.array(v0, dtype=float)
        self.rf = np.array(rf, dtype=float)
        self.vf = np.array(vf, dtype=float)
        self.af = np.array(af, dtype=float)
        T = self.T
        # residual conditions after the linear part
        dr = self.rf - self.r0 - self.v0 * T
        dv = self.vf - self.v0
        # [T^2 T^3 T^4; 2T 3T^2 4T^3; 2 6T 12T^2] c = [dr; dv; af]
        M = np.array([[T**2, T**3, T**4], [2 * T, 3 * T**2, 4 * T**3], [2.0, 6 * T, 12 * T**2]])
        c = np.linalg.solve(M, np.vstack([dr, dv, self.af]))
        self.coef = np.vstack([self.r0, self.v0, c])
        self.c2, self.c3, self.c4 = c[0], c[1], c[2]

    def t_go(self, t: float) -> float:
        return self.t0 + self.T - t

    def eval_into(self, t: float, out: np.ndarray) -> None:
        """(r_ref, v_ref, a_ref) at sim time t [s] into the rows of out (3, 3); held at the
        end point after T."""
        plan_eval(self.coef, min(max(t - self.t0, 0.0), self.T), out)

    def at(self, t: float):
        """(r_ref, v_ref, a_ref) copies at sim time t [s]."""
        out = np.empty((3, 3))
        self.eval_into(t, out)
        return out[0], out[1], out[2]

    def sample_accel(self, n: int = 41) -> np.ndarray:
        """Total acceleration at n points along the plan, shape (n, 3)."""
        tau = np.linspace(0.0, self.T, n)[:, None]
        return 2.0 * self.c2 + 6.0 * self.c3 * tau + 12.0 * self.c4 * tau * tau


def _limits(plan: PolyPlan, g_L, mass_kg: float, n: int):
    aT = plan.sample_accel(n) - np.asarray(g_L)[None, :]
    mag = np.sqrt(np.einsum("ij,ij->i", aT, aT))
    tilt = np.arccos(np.clip(aT[:, 2] / np.maximum(mag, 1e-9), -1.0, 1.0))
    return tilt, mass_kg * mag


def plan_ok(
    plan: PolyPlan, g_L, mass_kg: float, thrust_min_N: float, thrust_max_N: float, tilt_max_rad: float, n: int = 41
) -> tuple[bool, float, float]:
    """Whether a plan fits thrust and tilt limits: (ok, max tilt [rad], max thrust [N])."""
    tilt, F = _limits(plan, g_L, mass_kg, n)
    ok = bool(tilt.max() <= tilt_max_rad and F.max() <= thrust_max_N and F.min() >= thrust_min_N)
    return ok, float(tilt.max()), float(F.max())


def choose_duration(
    t0,
    r0,
    v0,
    rf,
    vf,
    af,
    g_L,
    mass_kg,
    thrust_min_N,
    thrust_max_N,
    tilt_max_rad,
    T_min: float = 20.0,
    T_max: float = 400.0,
    step: float = 2.0,
):
    """Shortest plan duration whose quartic reference fits the limits.

    Returns the plan, or the plan of least limit violation when none fits.
    """
    best, best_score = None, math.inf
    T = T_min
    while T <= T_max:
        p = PolyPlan(t0, T, r0, v0, rf, vf, af)
        tilt, F = _limits(p, g_L, mass_kg, 41)
        viol = (
            max(0.0, tilt.max() - tilt_max_rad) * 1e4
            + max(0.0, F.max() - thrust_max_N)
            + max(0.0, thrust_min_N - F.min())
        )
        if viol == 0.0:
            return p
        if viol < best_score:
            best, best_score = p, viol
        T += step
    return best


# ---------------------------------------------------------------------------------------
# braking: fixed-thrust E-guidance in the curvilinear frame


@kernel
def curvilinear_frame(r_M, r_T_M, E):
    """Unit vectors of the great circle vehicle -> target, in M, as the rows of E (3, 3):
    downrange, crossrange (left of the track), up. Returns the angle to go [rad]."""
    rn = math.sqrt(r_M[0] * r_M[0] + r_M[1] * r_M[1] + r_M[2] * r_M[2])
    u0, u1, u2 = r_M[0] / rn, r_M[1] / rn, r_M[2] / rn
    tn = math.sqrt(r_T_M[0] * r_T_M[0] + r_T_M[1] * r_T_M[1] + r_T_M[2] * r_T_M[2])
    t0, t1, t2 = r_T_M[0] / tn, r_T_M[1] / tn, r_T_M[2] / tn
    n0 = u1 * t2 - u2 * t1
    n1 = u2 * t0 - u0 * t2
    n2 = u0 * t1 - u1 * t0
    s = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    ang = math.atan2(s, u0 * t0 + u1 * t1 + u2 * t2)
    if s > 1e-12:
        c0, c1, c2 = n0 / s, n1 / s, n2 / s
    else:
        c0, c1, c2 = 0.0, 0.0, 1.0
    E[0, 0] = c1 * u2 - c2 * u1
    E[0, 1] = c2 * u0 - c0 * u2
    E[0, 2] = c0 * u1 - c1 * u0
    E[1, 0], E[1, 1], E[1, 2] = c0, c1, c2
    E[2, 0], E[2, 1], E[2, 2] = u0, u1, u2
    return ang


@kernel
def braking_accel(r_M, v_M, r_T_M, gate_dr_m, gate_alt_m, gate_vh_mps, gate_vz_mps, R_site_m, mu, a_max, E, out):
    """E-guidance towards the high gate S1, flown at maximum thrust while it saturates.

    Time to go from a constant deceleration over the ground distance to go; the
    gravity history over the arc includes the centrifugal relief, which decays as the
    horizontal speed falls linearly to the gate's (closed-form integrals); when the
    commanded acceleration exceeds ``a_max`` the vertical and crossrange parts are
    kept and the downrange part takes the rest (Apollo P63 flew saturated, the law
    giving the direction).

    Parameters
    ----------
    r_M, v_M : ndarray (3,)
        Estimated position [m] and Moon-relative velocity [m/s] in M.
    r_T_M : ndarray (3,)
        Landing target in M [m].
    gate_* : float
        S1: ground distance to go [m], altitude [m], horizontal speed towards the
        target [m/s], vertical speed [m/s].
    R_site_m : float
        Radius of the target [m].
    mu : float
        Gravitational parameter [m^3/s^2].
    a_max : float
        Thrust acceleration available [m/s^2].
    E : ndarray (3, 3)
        Work: the curvilinear frame (rows downrange, crossrange, up).
    out : ndarray (3,)
        Thrust acceleration, in M [m/s^2].

    Returns
    -------
    T_go : float
        Time to go to S1 [s].
    """
    ang = curvilinear_frame(r_M, r_T_M, E)
    rn = math.sqrt(r_M[0] * r_M[0] + r_M[1] * r_M[1] + r_M[2] * r_M[2])
    v0, v1, v2 = v_M[0], v_M[1], v_M[2]
    vdr = v0 * E[0, 0] + v1 * E[0, 1] + v2 * E[0, 2]
    vcr = v0 * E[1, 0] + v1 * E[1, 1] + v2 * E[1, 2]
    vup = v0 * E[2, 0] + v1 * E[2, 1] + v2 * E[2, 2]
    # local coordinates: x downrange from here, y crossrange, z altitude
    x_f = R_site_m * ang - gate_dr_m
    z_f = gate_alt_m - (rn - R_site_m)
    g0 = mu / (rn * rn)
    T = max(2.0 * x_f / max(vdr + gate_vh_mps, 1.0), 1.0)
    vh0 = math.sqrt(vdr * vdr + vcr * vcr)
    vhf = gate_vh_mps
    cor = -2.0 * vup / rn  # transport term of the turning local frame
    dvg_x, dvg_y = cor * vdr * T, cor * vcr * T
    dvg_z = -g0 * T + T * (vh0 * vh0 + vh0 * vhf + vhf * vhf) / (3.0 * rn)
    drg_x, drg_y = 0.5 * dvg_x * T, 0.5 * dvg_y * T
    drg_z = -0.5 * g0 * T * T + T * T * (3.0 * vh0 * vh0 + 2.0 * vh0 * vhf + vhf * vhf) / (12.0 * rn)
    # a0 = 6 (dr - v T - dr_g) / T^2 - 2 (vf - v - dv_g) / T
    k6, k2 = 6.0 / (T * T), 2.0 / T
    ax = k6 * (x_f - vdr * T - drg_x) - k2 * (gate_vh_mps - vdr - dvg_x)
    ay = k6 * (0.0 - vcr * T - drg_y) - k2 * (0.0 - vcr - dvg_y)
    az = k6 * (z_f - vup * T - drg_z) - k2 * (gate_vz_mps - vup - dvg_z)
    a2 = ax * ax + ay * ay + az * az
    am2 = a_max * a_max
    if a2 > am2:
        vc2 = ay * ay + az * az
        if vc2 < am2:
            ax = math.copysign(math.sqrt(am2 - vc2), ax)
        else:
            k = a_max / math.sqrt(a2)
            ax, ay, az = ax * k, ay * k, az * k
    for i in range(3):
        out[i] = ax * E[0, i] + ay * E[1, i] + az * E[2, i]
    return T
