"""Navigation: 6-DoF error-state Schmidt-Kalman filter with strapdown IMU mechanisation.

Purpose
    Estimate the inertial state of the body origin (position, velocity, attitude q_IB)
    and the IMU biases from the IMU increments and the aiding sensors, with consider
    (Schmidt) states for the biases that are not estimated.

State
    Nominal: r_I [m], v_I [m/s], q_IB (scalar first), b_g [rad/s], b_a [m/s^2].
    Error (17 estimated): dx = [dr(3), dv(3), dtheta(3, body, q = q_nom (x) [1, dtheta/2]),
    db_g(3), db_a(3), LCNS receiver clock bias and drift (2, [m], [m/s])]; consider (14): map-tie error of the crater catalogue near the site
    and far from it (3 + 3, in M [m]), altimeter scale factor (1, [-]), terrain height
    under the vehicle (1, [m]), Doppler scale factor per beam (3, [-]), star-tracker
    alignment bias (3, body axes [rad]). Covariance P is 31 x 31; the Schmidt update leaves the consider block unchanged
    (Sola 2017 for the error state; REFERENCE.md for the Schmidt-Kalman equations).

Delayed measurements
    A measurement stamped at t_m < t is processed at t against the nominal state stored
    for t_m (a short history, shifted by every later correction), with the Jacobian
    carried to t by dr(t_m) = dr(t) - (t - t_m) dv(t).

Assumptions: IMU at the body origin, increments over the GNC period; gravity model
gravity.py. Limitations: first-order transition matrix; no sculling/coning
compensation beyond the mid-point attitude.
References: Sola, arXiv 1711.02508 (2017); Schmidt (1966); Groves, Principles of GNSS,
Inertial and Multisensor Integrated Navigation (2013), ch. 14.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import C_IM, qmul, qnormalize, quat_from_rotvec, rotvec_from_quat, dcm

from atlas_gnc.fastmath import qdcm, qexp, qmul4, qunit
from atlas_gnc.gravity import gravity_I, gravity_gradient_I

NX = 17          # estimated error states
NC = 14          # consider states
N = NX + NC
IR, IV, ITH, IBG, IBA = 0, 3, 6, 9, 12
ICB, ICD = 15, 16                     # receiver clock bias [m] and drift [m/s] (LCNS)
IMAP, ISCALE, ITERR = 17, 23, 24      # map tie near (17:20) and far (20:23), altimeter scale, terrain
IDOP = 25                             # Doppler scale factor per beam (25:28)
IST = 28                              # star-tracker alignment bias, body axes (28:31)
C_LIGHT = 299792458.0


def initial_covariance(cfg, position_m: float, velocity_mps: float, attitude_rad: float) -> np.ndarray:
    """Diagonal of P0 from the initial estimate error and the tuning ``cfg`` (params.Nav)."""
    n = cfg.noise
    P0 = np.zeros(N)
    P0[IR:IR + 3] = position_m ** 2
    P0[IV:IV + 3] = velocity_mps ** 2
    P0[ITH:ITH + 3] = attitude_rad ** 2
    P0[IBG:IBG + 3] = (math.radians(n.gyro_bias_deg_hr) / 3600.0) ** 2
    P0[IBA:IBA + 3] = (n.accel_bias_mg * 9.80665e-3) ** 2
    P0[ICB] = (cfg.clock_bias_sigma_s * C_LIGHT) ** 2
    P0[ICD] = (cfg.clock_drift_sigma * C_LIGHT) ** 2
    P0[IMAP:IMAP + 3] = cfg.map_tie_near_sigma_m ** 2
    P0[IMAP + 3:IMAP + 6] = cfg.map_tie_far_sigma_m ** 2
    P0[ISCALE] = cfg.alt_scale_sigma ** 2
    P0[ITERR] = cfg.terrain_sigma_m ** 2
    P0[IDOP:IDOP + 3] = cfg.doppler_scale_sigma ** 2
    P0[IST:IST + 3] = math.radians(cfg.star_bias_arcsec / 3600.0) ** 2
    return P0


def skew(v) -> np.ndarray:
    x, y, z = v.tolist() if isinstance(v, np.ndarray) else v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class NavFilter:
    """The error-state Schmidt-Kalman filter (pure numpy, time as an argument).

    Parameters
    ----------
    nav : atlas_gnc.params.Nav
        Tuning.
    r_I, v_I : ndarray (3,)
        Initial estimate [m, m/s]; q_IB (4,) initial attitude estimate.
    P0_diag : ndarray (31,)
        Initial covariance diagonal.
    t_ns : int
        Epoch of the initial estimate.
    dt_s : float
        GNC period (history spacing).
    """

    def __init__(self, nav, r_I, v_I, q_IB, P0_diag, t_ns: int, dt_s: float):
        self.cfg = nav
        n = nav.noise
        self.r = np.array(r_I, dtype=float)
        self.v = np.array(v_I, dtype=float)
        self.q = qunit(np.array(q_IB, dtype=float))
        self.bg = np.zeros(3)
        self.ba = np.zeros(3)
        self.clock = [0.0, 0.0]          # receiver clock bias [m], drift [m/s]
        self.P = np.diag(np.asarray(P0_diag, dtype=float))
        self.t_ns = int(t_ns)
        self.dt = dt_s
        self.C_IB = qdcm(self.q)
        self.g_I = gravity_I(self.r, t_ns * 1e-9)
        self.f_B = np.zeros(3)           # last specific force [m/s^2]
        self.omega_B = np.zeros(3)       # last body rate, bias-corrected [rad/s]
        # process noise spectral densities
        self.q_vel = (n.accel_vrw_mps_rs ** 2 + (n.accel_process_mps2 ** 2 + n.gravity_process_mps2 ** 2) * 1.0)
        self.q_ang = math.radians(n.gyro_arw_deg_rthr) ** 2 / 3600.0
        self.q_bg = (math.radians(n.gyro_bias_rw_deg_hr_rthr) / 3600.0) ** 2 / 3600.0
        self.q_ba = n.accel_bias_rw_mps2_rs ** 2
        self.q_cb = nav.clock_bias_psd_s2ps * C_LIGHT ** 2
        self.q_cd = nav.clock_drift_psd_ps * C_LIGHT ** 2
        self._Phi = np.eye(N)
        self._phi_dt = None
        self._k = 0
        self._I3 = np.eye(3)
        self._diag = (np.arange(N), np.arange(N))
        self._Qd = np.zeros(N)
        # history of the nominal state for delayed measurements; corrections applied
        # after a sample was stored are kept as running sums (position, velocity) and a
        # running product (attitude), so a correction costs O(1)
        nh = max(4, int(round(nav.history_s / dt_s)) + 1)
        self.h_t = [-1] * nh
        self.h = [None] * nh
        self.h_i = 0
        self.c_r = np.zeros(3)
        self.c_v = np.zeros(3)
        self.c_q = np.array([1.0, 0.0, 0.0, 0.0])
        self._store()
        self.accepted: dict[str, int] = {}
        self.rejected: dict[str, int] = {}

    # -------------------------------------------------------------------------------
    def _store(self):
        i = self.h_i = (self.h_i + 1) % len(self.h_t)
        self.h_t[i] = self.t_ns
        self.h[i] = (self.r - self.c_r, self.v - self.c_v, self.q, self.c_q)

    def state_at(self, t_ns: int):
        """(r, v, q) of the nominal state at t_ns from the history (with the corrections
        made since), or None."""
        try:
            i = self.h_t.index(t_ns)
        except ValueError:
            return None
        r0, v0, q0, cq0 = self.h[i]
        w, x, y, z = cq0.tolist()
        dq = qmul4(np.array([w, -x, -y, -z]), self.c_q)
        return r0 + self.c_r, v0 + self.c_v, qunit(qmul4(q0, dq))

    # -------------------------------------------------------------------------------
    def propagate(self, dtheta_B, dv_B, dt: float, t_new_ns: int) -> None:
        """Strapdown mechanisation over one IMU interval and covariance propagation.

        dtheta_B [rad], dv_B [m/s]: measured increments over (t, t + dt].
        """
        t0 = self.t_ns * 1e-9
        dth = np.asarray(dtheta_B, dtype=float) - self.bg * dt
        dvb = np.asarray(dv_B, dtype=float) - self.ba * dt
        q_mid = qmul4(self.q, qexp(0.5 * dth))
        C_mid = qdcm(q_mid)
        g0 = self.g_I                      # gravity at the start of the interval (previous end)
        dv_I = C_mid @ dvb
        r_pred = self.r + self.v * dt + (0.5 * dt) * (dv_I + g0 * dt)
        g1 = gravity_I(r_pred, t0 + dt)
        self.g_I = g1                       # gravity at the new epoch (used by guidance)
        v_new = self.v + dv_I + (0.5 * dt) * (g0 + g1)
        self.r = self.r + (0.5 * dt) * (self.v + v_new)
        self.v = v_new
        self.q = qunit(qmul4(self.q, qexp(dth)))
        self.C_IB = qdcm(self.q)
        self.f_B = dvb / dt
        self.omega_B = dth / dt
        self.clock[0] += self.clock[1] * dt
        # transition matrix (first order), in place
        Phi = self._Phi
        d = self._Qd
        if dt != self._phi_dt:
            self._phi_dt = dt
            Phi[IR:IR + 3, IV:IV + 3] = self._I3 * dt
            Phi[ITH:ITH + 3, IBG:IBG + 3] = self._I3 * (-dt)
            Phi[ICB, ICD] = dt
            d[ICB] = self.q_cb * dt
            d[ICD] = self.q_cd * dt
            d[IV:IV + 3] = self.q_vel * dt
            d[ITH:ITH + 3] = self.q_ang * dt
            d[IBG:IBG + 3] = self.q_bg * dt
            d[IBA:IBA + 3] = self.q_ba * dt
        self._k += 1
        if self._k % 8 == 1:
            # the gravity gradient turns slowly (1e-3 rad/s in orbit): refreshed every 8 steps
            Phi[IV:IV + 3, IR:IR + 3] = gravity_gradient_I(self.r) * dt
        Phi[IV:IV + 3, ITH:ITH + 3] = -C_mid @ skew(dvb)
        Phi[IV:IV + 3, IBA:IBA + 3] = C_mid * (-dt)
        Phi[ITH:ITH + 3, ITH:ITH + 3] = self._I3 - skew(dth)
        P = self.P
        Px = Phi[:NX, :NX] @ P[:NX, :]          # (15, 20)
        Pxx = Px[:, :NX] @ Phi[:NX, :NX].T
        P[:NX, NX:] = Px[:, NX:]
        P[NX:, :NX] = Px[:, NX:].T
        P[:NX, :NX] = Pxx
        P[self._diag] += d
        self.t_ns = int(t_new_ns)
        self._store()

    # -------------------------------------------------------------------------------
    def update(self, name: str, y: np.ndarray, H: np.ndarray, R: np.ndarray, delay_s: float = 0.0,
               gate: float | None = None) -> bool:
        """Schmidt-Kalman update with residual y (m,), Jacobian H (m, 31) at the epoch, R (m, m).

        Jacobian of a delayed measurement is carried to now. Returns False when the
        innovation fails the chi-square gate (counted as rejected).
        """
        if delay_s > 0.0:
            H = H.copy()
            H[:, IV:IV + 3] -= delay_s * H[:, IR:IR + 3]
        P = self.P
        m = y.shape[0]
        g = self.cfg.gate_sigma if gate is None else gate
        if m == 1:
            # scalar measurement: vector products only (the xx block of K HP is symmetric)
            h = H[0]
            hp = P @ h                             # (N,) = (H P)^T, P symmetric
            s = float(hp @ h) + float(R[0, 0])
            y0 = float(y[0])
            if not s > 0.0 or not y0 * y0 / s <= max(g * g, 1.0 + g * math.sqrt(2.0)):
                self.rejected[name] = self.rejected.get(name, 0) + 1
                return False
            k = hp[:NX] * (1.0 / s)
            P[:NX, :] -= np.outer(k, hp)
            P[NX:, :NX] = P[:NX, NX:].T
            self._inject(k * y0)
            self.accepted[name] = self.accepted.get(name, 0) + 1
            return True
        HP = H @ P                             # (m, N)
        S = HP @ H.T + R
        try:
            Sinv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            self.rejected[name] = self.rejected.get(name, 0) + 1
            return False
        d2 = float(y @ Sinv @ y)
        # gate: chi-square with m dof, threshold ~ (m + g * sqrt(2m)) generalised from g sigma
        thr = max(g * g, m + g * math.sqrt(2.0 * m))
        if not d2 <= thr:
            self.rejected[name] = self.rejected.get(name, 0) + 1
            return False
        K = HP[:, :NX].T @ Sinv                # (NX, m)
        dx = K @ y
        P[:NX, :] -= K @ HP
        P[NX:, :NX] = P[:NX, NX:].T
        Pxx = P[:NX, :NX]
        P[:NX, :NX] = 0.5 * (Pxx + Pxx.T)
        self._inject(dx)
        self.accepted[name] = self.accepted.get(name, 0) + 1
        return True

    def _inject(self, dx: np.ndarray) -> None:
        dr, dv, dth = dx[IR:IR + 3], dx[IV:IV + 3], dx[ITH:ITH + 3]
        self.r += dr
        self.v += dv
        dq = qexp(dth)
        self.q = qunit(qmul4(self.q, dq))
        self.C_IB = qdcm(self.q)
        self.bg += dx[IBG:IBG + 3]
        self.ba += dx[IBA:IBA + 3]
        self.clock[0] += dx[ICB]
        self.clock[1] += dx[ICD]
        # the stored history takes the same correction (running sums / product)
        self.c_r += dr
        self.c_v += dv
        self.c_q = qunit(qmul4(self.c_q, dq))

    def sigma(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))
