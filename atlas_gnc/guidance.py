"""Guidance laws of the descent: braking, pitch-up, polynomial approach, terminal descent.

Purpose
    Per phase, the reference the control channels track: position, velocity and the
    feed-forward acceleration, plus the time to go. The attitude reference follows from
    the thrust direction (control.thrust_attitude).

Laws
    - Braking (S0 -> S1): E-guidance (polynomial law with kr = 6) in the local
      curvilinear frame of the great circle through the vehicle and the target
      (downrange, crossrange, altitude), with the effective gravity g - v_h^2 / r and the
      transport (Coriolis) term of that frame, at fixed maximum thrust: the time to go
      is the root of |a_T(T)| = a_max (a quartic in 1/T, solved by Newton from the
      previous value).
    - Pitch-up (S1 -> S2): the approach polynomial is planned at S1; the thrust axis
      slews towards it at a rate limit (control.slew_towards).
    - Approach (S2 -> S3): a polynomial reference r(tau) from the state at the plan time
      to S3 (rf, vf, af): quartic (Apollo, Klumpp 1974) in each axis of the site frame L;
      the duration is the shortest that keeps the tilt and thrust within limits.
      Retargeted on divert (Apollo P64 redesignation) from the current reference state
      with the remaining time to go.
    - Terminal (S3 -> touchdown): constant descent speed, horizontal velocity nulled and
      the target position held (P66).

Assumptions: a spherical Moon; gravity taken constant over the remaining braking arc in
the curvilinear frame (re-solved at every step, closed loop). Limitations: no
fuel-optimal (convexified) law.
References: Klumpp, Automatica 10 (1974); Lu, JGCD 41(7) 2018; ../../shared/REFERENCE.md.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_gnc.fastmath import cross3, norm3


# ---------------------------------------------------------------------------------------
# the polynomial law (closed loop) and its reference trajectory (open loop)

def polynomial_accel(r, v, rf, vf, af, g, T: float, kr: float = 12.0) -> np.ndarray:
    """Commanded thrust acceleration of the unified polynomial law (Lu 2018).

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

    Returns
    -------
    a_T : ndarray, shape (3,)
        Thrust (non-gravitational) acceleration [m/s^2].
    """
    return ((2.0 / T) * (1.0 - kr / 3.0) * (vf - v) + (kr / (T * T)) * (rf - r - v * T)
            + (kr / 6.0 - 1.0) * af + (kr / 6.0 - 2.0) * g)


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
        M = np.array([[T ** 2, T ** 3, T ** 4], [2 * T, 3 * T ** 2, 4 * T ** 3], [2.0, 6 * T, 12 * T ** 2]])
        c = np.linalg.solve(M, np.vstack([dr, dv, self.af]))
        self.c2, self.c3, self.c4 = c[0], c[1], c[2]

    def t_go(self, t: float) -> float:
        return self.t0 + self.T - t

    def at(self, t: float):
        """(r_ref, v_ref, a_ref) at sim time t [s]; held at the end point after T."""
        tau = min(max(t - self.t0, 0.0), self.T)
        c2, c3, c4 = self.c2, self.c3, self.c4
        t2, t3 = tau * tau, tau * tau * tau
        r = self.r0 + self.v0 * tau + c2 * t2 + c3 * t3 + c4 * t2 * t2
        v = self.v0 + 2.0 * c2 * tau + 3.0 * c3 * t2 + 4.0 * c4 * t3
        a = 2.0 * c2 + 6.0 * c3 * tau + 12.0 * c4 * t2
        return r, v, a

    def sample_accel(self, n: int = 41) -> np.ndarray:
        """Total acceleration at n points along the plan, shape (n, 3)."""
        tau = np.linspace(0.0, self.T, n)[:, None]
        return 2.0 * self.c2 + 6.0 * self.c3 * tau + 12.0 * self.c4 * tau * tau


def plan_ok(plan: PolyPlan, g_L, mass_kg: float, thrust_min_N: float, thrust_max_N: float,
            tilt_max_rad: float, n: int = 41) -> tuple[bool, float, float]:
    """Whether a plan fits thrust and tilt limits: (ok, max tilt [rad], max thrust [N])."""
    aT = plan.sample_accel(n) - np.asarray(g_L)[None, :]
    mag = np.sqrt(np.einsum("ij,ij->i", aT, aT))
    tilt = np.arccos(np.clip(aT[:, 2] / np.maximum(mag, 1e-9), -1.0, 1.0))
    F = mass_kg * mag
    ok = bool(tilt.max() <= tilt_max_rad and F.max() <= thrust_max_N and F.min() >= thrust_min_N)
    return ok, float(tilt.max()), float(F.max())


def choose_duration(t0, r0, v0, rf, vf, af, g_L, mass_kg, thrust_min_N, thrust_max_N, tilt_max_rad,
                    T_min: float = 20.0, T_max: float = 400.0, step: float = 2.0):
    """Shortest plan duration whose quartic reference fits the limits.

    Returns the plan, or the plan of least limit violation when none fits.
    """
    best, best_score = None, math.inf
    T = T_min
    while T <= T_max:
        p = PolyPlan(t0, T, r0, v0, rf, vf, af)
        aT = p.sample_accel(41) - np.asarray(g_L)[None, :]
        mag = np.sqrt(np.einsum("ij,ij->i", aT, aT))
        tilt = np.arccos(np.clip(aT[:, 2] / np.maximum(mag, 1e-9), -1.0, 1.0))
        F = mass_kg * mag
        viol = (max(0.0, tilt.max() - tilt_max_rad) * 1e4 + max(0.0, F.max() - thrust_max_N)
                + max(0.0, thrust_min_N - F.min()))
        if viol == 0.0:
            return p
        if viol < best_score:
            best, best_score = p, viol
        T += step
    return best


# ---------------------------------------------------------------------------------------
# braking: fixed-thrust E-guidance in the curvilinear frame

def curvilinear_frame(r_M: np.ndarray, r_T_M: np.ndarray):
    """Unit vectors (downrange, crossrange, up) of the great circle vehicle -> target, in M.

    Returns (e_dr, e_cr, e_up, angle_to_go_rad).
    """
    rn = norm3(r_M)
    e_up = r_M / rn
    tn = r_T_M / norm3(r_T_M)
    n = cross3(e_up, tn)
    s = norm3(n)
    ang = math.atan2(s, float(e_up @ tn))
    e_cr = n / s if s > 1e-12 else np.array([0.0, 0.0, 1.0])   # left of the track
    e_dr = cross3(e_cr, e_up)
    return e_dr, e_cr, e_up, ang


def _accel_poly(A, B, C, s):
    return A * (s * s) + B * s + C


def solve_tgo_fixed_thrust(A, B, C, a_max: float, T_guess: float | None, T_kin: float) -> float:
    """T with |A/T^2 + B/T + C| = a_max (the E-guidance thrust equal to the maximum).

    The quartic in s = 1/T has several roots; the one that continues ``T_guess`` (Newton)
    is kept, else the root nearest the kinematic estimate ``T_kin`` (constant
    deceleration over the distance to go) within [T_kin/2, 2 T_kin]. Returns nan when
    there is none (the target does not suit a maximum-thrust arc).
    """
    c4 = float(A @ A)
    c3 = 2.0 * float(A @ B)
    c2 = float(B @ B) + 2.0 * float(A @ C)
    c1 = 2.0 * float(B @ C)
    c0 = float(C @ C) - a_max * a_max

    def f(s):
        return (((c4 * s + c3) * s + c2) * s + c1) * s + c0

    def df(s):
        return ((4.0 * c4 * s + 3.0 * c3) * s + 2.0 * c2) * s + c1

    if T_guess is not None and math.isfinite(T_guess) and T_guess > 0.0:
        s = 1.0 / T_guess
        for _ in range(10):
            d = df(s)
            if d == 0.0:
                break
            ds = f(s) / d
            s -= ds
            if abs(ds) < 1e-10 * s:
                break
        if s > 0.0 and abs(1.0 / s - T_guess) < 0.2 * T_guess + 2.0 and abs(f(s)) < 1e-6 * a_max * a_max:
            return 1.0 / s
    if not (T_kin > 0.0 and math.isfinite(T_kin)):
        return math.nan
    s_lo, s_hi = 0.5 / T_kin, 2.0 / T_kin
    n = 64
    best, best_d = math.nan, math.inf
    prev_s, prev_f = s_lo, f(s_lo)
    for i in range(1, n + 1):
        s = s_lo + (s_hi - s_lo) * i / n
        fs = f(s)
        if (fs < 0.0) != (prev_f < 0.0):
            lo, hi, flo = prev_s, s, prev_f
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                fm = f(mid)
                if (fm < 0.0) == (flo < 0.0):
                    lo, flo = mid, fm
                else:
                    hi = mid
            root = 0.5 * (lo + hi)
            d = abs(math.log(root * T_kin))
            if d < best_d:
                best, best_d = 1.0 / root, d
        prev_s, prev_f = s, fs
    return best


def braking_guidance(r_M, v_M, r_T_M, gate_dr_m, gate_alt_m, gate_vh_mps, gate_vz_mps,
                     R_site_m, mu, a_max, T_prev):
    """Fixed-thrust E-guidance towards the high gate S1.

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
    a_max : float
        Thrust acceleration available [m/s^2].
    T_prev : float or None
        Previous time to go (Newton start).

    Returns
    -------
    a_T_M : ndarray (3,)
        Thrust acceleration, in M [m/s^2].
    T_go : float
        Time to go to S1 [s].
    """
    e_dr, e_cr, e_up, ang = curvilinear_frame(r_M, r_T_M)
    rn = norm3(r_M)
    vdr, vcr, vup = float(v_M @ e_dr), float(v_M @ e_cr), float(v_M @ e_up)
    # local coordinates: x downrange from here, y crossrange, z altitude
    x_f = R_site_m * ang - gate_dr_m
    h = rn - R_site_m
    g0 = mu / (rn * rn)
    dr = np.array([x_f, 0.0, gate_alt_m - h])
    v = np.array([vdr, vcr, vup])
    vf = np.array([gate_vh_mps, 0.0, gate_vz_mps])
    # time to go: constant deceleration over the ground distance to go (Apollo P63
    # flies saturated at maximum thrust, the law giving the direction)
    T = 2.0 * x_f / max(vdr + gate_vh_mps, 1.0)
    T = max(T, 1.0)
    # gravity over the arc: the centrifugal relief decays as the horizontal speed goes
    # linearly from vh0 to vhf (integrals in closed form); the transport term is held
    vh0 = math.sqrt(vdr * vdr + vcr * vcr)
    vhf = gate_vh_mps
    dv_g = np.array([-2.0 * vup * vdr / rn * T, -2.0 * vup * vcr / rn * T,
                     -g0 * T + T * (vh0 * vh0 + vh0 * vhf + vhf * vhf) / (3.0 * rn)])
    dr_g = np.array([dv_g[0] * 0.5 * T, dv_g[1] * 0.5 * T,
                     -0.5 * g0 * T * T + T * T * (3.0 * vh0 * vh0 + 2.0 * vh0 * vhf + vhf * vhf) / (12.0 * rn)])
    # E-guidance with a known gravity history: a0 = 6 (dr - v T - dr_g)/T^2 - 2 (dv - dv_g)/T
    a_loc = 6.0 * (dr - v * T - dr_g) / (T * T) - 2.0 * (vf - v - dv_g) / T
    a2 = float(a_loc @ a_loc)
    if a2 > a_max * a_max:
        # saturated: altitude and crossrange first, downrange takes the rest
        vc2 = a_loc[1] * a_loc[1] + a_loc[2] * a_loc[2]
        if vc2 < a_max * a_max:
            a_loc[0] = math.copysign(math.sqrt(a_max * a_max - vc2), a_loc[0])
        else:
            a_loc *= a_max / math.sqrt(a2)
    a_M = a_loc[0] * e_dr + a_loc[1] * e_cr + a_loc[2] * e_up
    return a_M, T


# ---------------------------------------------------------------------------------------
# terminal descent

def terminal_reference(r_L, target_L, speed_mps: float, leg_height_m: float):
    """Reference of the vertical descent: above the target, constant descent speed.

    Returns (r_ref, v_ref, a_ref) in L; r_ref has the current height (the vertical
    channel is a rate loop).
    """
    r_ref = np.array([target_L[0], target_L[1], r_L[2]])
    v_ref = np.array([0.0, 0.0, -speed_mps])
    return r_ref, v_ref, np.zeros(3)
