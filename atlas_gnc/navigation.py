"""Navigation: 6-DoF error-state Schmidt-Kalman filter with strapdown IMU mechanisation.

Purpose
    Estimate the inertial state of the body origin (position, velocity, attitude q_IB)
    and the IMU biases from the IMU increments and the aiding sensors, with consider
    (Schmidt) states for the biases that are not estimated.

State
    Nominal (``NavFilter.x``, one float64 buffer, layout ``XR``..``XCIB``): r_I [m],
    v_I [m/s], q_IB (scalar first), b_g [rad/s], b_a [m/s^2], receiver clock bias [m]
    and drift [m/s], and the derived gravity g_I, specific force f_B, rate omega_B and
    C_IB (row-major) of the last propagation.
    Error (17 estimated): dx = [dr(3), dv(3), dtheta(3, body, q = q_nom (x) [1, dtheta/2]),
    db_g(3), db_a(3), LCNS receiver clock bias and drift (2, [m], [m/s])]; consider (14):
    map-tie error of the crater catalogue near the site and far from it (3 + 3, in M [m]),
    altimeter scale factor (1, [-]), terrain height under the vehicle (1, [m]), Doppler
    scale factor per beam (3, [-]), star-tracker alignment bias (3, body axes [rad]).
    Covariance P is 31 x 31; the Schmidt update leaves the consider block unchanged
    (Sola 2017 for the error state; REFERENCE.md for the Schmidt-Kalman equations).

Kernels (atlas_core.jit.kernel, on preallocated buffers, no allocation)
    ``propagate``: strapdown mechanisation (mid-point attitude, trapezoidal gravity),
    first-order transition and covariance propagation exploiting its sparsity, and
    the history entry; ``update``: Cholesky form of the Schmidt-Kalman update with the
    chi-square gate, the error injection and the reset of the history corrections;
    ``history_state``: the nominal state at a past epoch.

Delayed measurements
    A measurement stamped at t_m < t is processed at t against the nominal state stored
    for t_m (a ring of past states, shifted by every later correction kept as running
    sums and a running product), with the Jacobian carried to t by
    dr(t_m) = dr(t) - (t - t_m) dv(t).

Assumptions: IMU at the body origin, increments over the GNC period; on-board gravity
atlas_core.gravity.low_degree_I (point mass, J2 and C22, coefficients ``grav = [J2, C22]``
from the parameters), its point-mass gradient in the transition. Limitations: first-order transition matrix; no sculling/coning
compensation beyond the mid-point attitude.
References: Sola, arXiv 1711.02508 (2017); Schmidt (1966); Groves, Principles of GNSS,
Inertial and Multisensor Integrated Navigation (2013), ch. 14.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import (
    C22_MOON,
    G0_MPS2,
    J2_MOON,
    MU_MOON_M3PS2,
    dcm_to,
    qconj_to,
    qmul_to,
    qnormalize_to,
    quat_from_rotvec_to,
)
from atlas_core.gravity import low_degree_I_to
from atlas_core.jit import kernel

NX = 17  # estimated error states
NC = 14  # consider states
N = NX + NC
IR, IV, ITH, IBG, IBA = 0, 3, 6, 9, 12
ICB, ICD = 15, 16  # receiver clock bias [m] and drift [m/s] (LCNS)
IMAP, ISCALE, ITERR = 17, 23, 24  # map tie near (17:20) and far (20:23), altimeter scale, terrain
IDOP = 25  # Doppler scale factor per beam (25:28)
IST = 28  # star-tracker alignment bias, body axes (28:31)
C_LIGHT = 299792458.0

# nominal state buffer layout
XR, XV, XQ, XBG, XBA, XCLK, XG, XF, XW, XCIB = 0, 3, 6, 10, 13, 16, 18, 21, 24, 27
NXS = 36
# history corrections: c_r (3), c_v (3), c_q (4); history row: r - c_r, v - c_v, q, c_q
NHC = 10
NHS = 14


def initial_covariance(cfg, position_m: float, velocity_mps: float, attitude_rad: float) -> np.ndarray:
    """Diagonal of P0 from the initial estimate error and the tuning ``cfg`` (params.Nav)."""
    n = cfg.noise
    P0 = np.zeros(N)
    P0[IR : IR + 3] = position_m**2
    P0[IV : IV + 3] = velocity_mps**2
    P0[ITH : ITH + 3] = attitude_rad**2
    P0[IBG : IBG + 3] = (math.radians(n.gyro_bias_deg_hr) / 3600.0) ** 2
    P0[IBA : IBA + 3] = (n.accel_bias_mg * G0_MPS2 * 1e-3) ** 2
    P0[ICB] = (cfg.clock_bias_sigma_s * C_LIGHT) ** 2
    P0[ICD] = (cfg.clock_drift_sigma * C_LIGHT) ** 2
    P0[IMAP : IMAP + 3] = cfg.map_tie_near_sigma_m**2
    P0[IMAP + 3 : IMAP + 6] = cfg.map_tie_far_sigma_m**2
    P0[ISCALE] = cfg.alt_scale_sigma**2
    P0[ITERR] = cfg.terrain_sigma_m**2
    P0[IDOP : IDOP + 3] = cfg.doppler_scale_sigma**2
    P0[IST : IST + 3] = math.radians(cfg.star_bias_arcsec / 3600.0) ** 2
    return P0


# ---------------------------------------------------------------------------------------
# kernels


@kernel(inline="always")
def row_times(H, k, P, out, a):
    """out[a, :] = H[k, :] @ P, skipping the zeros of the sparse row H[k]."""
    for c in range(P.shape[1]):
        out[a, c] = 0.0
    for l in range(H.shape[1]):
        h = H[k, l]
        if h != 0.0:
            for c in range(P.shape[1]):
                out[a, c] += h * P[l, c]


@kernel
def propagate(x, P, Phi, W, qd, grav, dth_m, dv_m, dt, t0_s, hist_t, hist, corr, hi, t_new_ns, wk):
    """Strapdown mechanisation over (t0, t0 + dt] and covariance propagation, in place.

    Parameters
    ----------
    x : (NXS,) nominal state; P : (N, N) covariance; Phi : (NX, NX), W : (NX, N) work.
    qd : (6,) process noise PSDs [vel, ang, bg, ba, clock bias, clock drift].
    grav : (2,) on-board gravity coefficients [J2, C22]. dth_m, dv_m : (3,) measured IMU
    increments [rad, m/s]. hist_t (nh,) int64, hist (nh, NHS), corr (NHC,), hi (1,) int64:
    the history ring, written with the new epoch t_new_ns. wk : (>= 24,) scratch.
    """
    dth0 = dth_m[0] - x[XBG] * dt
    dth1 = dth_m[1] - x[XBG + 1] * dt
    dth2 = dth_m[2] - x[XBG + 2] * dt
    dvb0 = dv_m[0] - x[XBA] * dt
    dvb1 = dv_m[1] - x[XBA + 1] * dt
    dvb2 = dv_m[2] - x[XBA + 2] * dt
    q = x[XQ : XQ + 4]
    dq = wk[0:4]
    qm = wk[4:8]
    ph = wk[20:23]
    ph[0], ph[1], ph[2] = 0.5 * dth0, 0.5 * dth1, 0.5 * dth2
    quat_from_rotvec_to(ph, dq)
    qmul_to(q, dq, qm)
    C = wk[8:17].reshape((3, 3))
    dcm_to(qm, C)
    dvI0 = C[0, 0] * dvb0 + C[0, 1] * dvb1 + C[0, 2] * dvb2
    dvI1 = C[1, 0] * dvb0 + C[1, 1] * dvb1 + C[1, 2] * dvb2
    dvI2 = C[2, 0] * dvb0 + C[2, 1] * dvb1 + C[2, 2] * dvb2
    g0x, g0y, g0z = x[XG], x[XG + 1], x[XG + 2]
    rp = wk[17:20]
    h = 0.5 * dt
    rp[0] = x[XR] + x[XV] * dt + h * (dvI0 + g0x * dt)
    rp[1] = x[XR + 1] + x[XV + 1] * dt + h * (dvI1 + g0y * dt)
    rp[2] = x[XR + 2] + x[XV + 2] * dt + h * (dvI2 + g0z * dt)
    g1 = x[XG : XG + 3]
    low_degree_I_to(rp, t0_s + dt, grav[0], grav[1], g1)
    for i in range(3):
        vn = x[XV + i] + (dvI0, dvI1, dvI2)[i] + h * ((g0x, g0y, g0z)[i] + g1[i])
        x[XR + i] = x[XR + i] + h * (x[XV + i] + vn)
        x[XV + i] = vn
    ph[0], ph[1], ph[2] = dth0, dth1, dth2
    quat_from_rotvec_to(ph, dq)
    qmul_to(q, dq, qm)
    qnormalize_to(qm, q)
    dcm_to(q, x[XCIB : XCIB + 9].reshape((3, 3)))
    x[XF], x[XF + 1], x[XF + 2] = dvb0 / dt, dvb1 / dt, dvb2 / dt
    x[XW], x[XW + 1], x[XW + 2] = dth0 / dt, dth1 / dt, dth2 / dt
    x[XCLK] += x[XCLK + 1] * dt
    # transition matrix (first order) of the estimated block
    Phi[:, :] = 0.0
    for i in range(NX):
        Phi[i, i] = 1.0
    for i in range(3):
        Phi[IR + i, IV + i] = dt
        Phi[ITH + i, IBG + i] = -dt
    Phi[ICB, ICD] = dt
    # gravity gradient (point mass) dt
    r0, r1, r2 = x[XR], x[XR + 1], x[XR + 2]
    rr = r0 * r0 + r1 * r1 + r2 * r2
    k = MU_MOON_M3PS2 / (rr * math.sqrt(rr))
    a = 3.0 * k / rr
    rv = (r0, r1, r2)
    for i in range(3):
        for j in range(3):
            Phi[IV + i, IR + j] = (a * rv[i] * rv[j] - (k if i == j else 0.0)) * dt
    # dv / dtheta = -C_mid [dvb]x ; dv / dba = -C_mid dt ; dtheta / dtheta = I - [dth]x
    s00, s01, s02 = 0.0, -dvb2, dvb1
    s10, s11, s12 = dvb2, 0.0, -dvb0
    s20, s21, s22 = -dvb1, dvb0, 0.0
    for i in range(3):
        c0, c1, c2 = C[i, 0], C[i, 1], C[i, 2]
        Phi[IV + i, ITH] = -(c0 * s00 + c1 * s10 + c2 * s20)
        Phi[IV + i, ITH + 1] = -(c0 * s01 + c1 * s11 + c2 * s21)
        Phi[IV + i, ITH + 2] = -(c0 * s02 + c1 * s12 + c2 * s22)
        Phi[IV + i, IBA] = -c0 * dt
        Phi[IV + i, IBA + 1] = -c1 * dt
        Phi[IV + i, IBA + 2] = -c2 * dt
    Phi[ITH, ITH + 1] = dth2
    Phi[ITH, ITH + 2] = -dth1
    Phi[ITH + 1, ITH] = -dth2
    Phi[ITH + 1, ITH + 2] = dth0
    Phi[ITH + 2, ITH] = dth1
    Phi[ITH + 2, ITH + 1] = -dth0
    # W = Phi P[:NX, :] (sparse rows of Phi)
    for i in range(NX):
        row_times(Phi, i, P, W, i)
    # P_xx = W[:, :NX] Phi^T ; P_xc = W[:, NX:]
    for j in range(NX):
        for i in range(NX):
            P[i, j] = 0.0
        for l in range(NX):
            f = Phi[j, l]
            if f != 0.0:
                for i in range(NX):
                    P[i, j] += W[i, l] * f
    for i in range(NX):
        for c in range(NX, N):
            P[i, c] = W[i, c]
            P[c, i] = W[i, c]
    # process noise (diagonal)
    for i in range(3):
        P[IV + i, IV + i] += qd[0] * dt
        P[ITH + i, ITH + i] += qd[1] * dt
        P[IBG + i, IBG + i] += qd[2] * dt
        P[IBA + i, IBA + i] += qd[3] * dt
    P[ICB, ICB] += qd[4] * dt
    P[ICD, ICD] += qd[5] * dt
    history_store(x, hist_t, hist, corr, hi, t_new_ns)


@kernel(inline="always")
def history_store(x, hist_t, hist, corr, hi, t_ns):
    i = (hi[0] + 1) % hist_t.shape[0]
    hi[0] = i
    hist_t[i] = t_ns
    for k in range(3):
        hist[i, k] = x[XR + k] - corr[k]
        hist[i, 3 + k] = x[XV + k] - corr[3 + k]
    for k in range(4):
        hist[i, 6 + k] = x[XQ + k]
        hist[i, 10 + k] = corr[6 + k]


NWK = 64
ID2 = NWK - 1  # scratch slot of the last update's normalised innovation y' S^-1 y


def workspace_size(mm: int) -> int:
    """Length of the measurement workspace for mm rows at most."""
    return 10 + 2 * mm + 2 * mm * N + 2 * mm * mm + N + NWK


@kernel(inline="always")
def workspace(mw, mm):
    """Views of the measurement workspace mw for mm rows at most: the epoch state xe (10,)
    = (r, v, q), y (mm,), H (mm, N), R (mm, mm), HP (mm, N), S (mm, mm), w (mm, 1), dx (N,)
    and a scratch wk (NWK,)."""
    o = 10
    y = mw[o : o + mm]
    o += mm
    H = mw[o : o + mm * N].reshape((mm, N))
    o += mm * N
    R = mw[o : o + mm * mm].reshape((mm, mm))
    o += mm * mm
    HP = mw[o : o + mm * N].reshape((mm, N))
    o += mm * N
    S = mw[o : o + mm * mm].reshape((mm, mm))
    o += mm * mm
    w = mw[o : o + mm].reshape((mm, 1))
    o += mm
    dx = mw[o : o + N]
    o += N
    return mw[0:10], y, H, R, HP, S, w, dx, mw[o : o + NWK]


@kernel
def history_state(hist_t, hist, corr, t_ns, out, wk):
    """Nominal (r, v, q) at the past epoch t_ns into out (10,); False when not in the ring."""
    for i in range(hist_t.shape[0]):
        if hist_t[i] == t_ns:
            for k in range(3):
                out[k] = hist[i, k] + corr[k]
                out[3 + k] = hist[i, 3 + k] + corr[3 + k]
            # q0 (x) conj(cq0) (x) c_q
            dq = wk[0:4]
            cq = wk[4:8]
            qconj_to(hist[i, 10:14], cq)
            qmul_to(cq, corr[6:10], dq)
            qmul_to(hist[i, 6:10], dq, cq)
            qnormalize_to(cq, out[6:10])
            return True
    return False


@kernel(inline="always")
def _cholesky(S, m):
    """In-place lower Cholesky factor of S[:m, :m]; False if not positive definite."""
    for j in range(m):
        d = S[j, j]
        for k in range(j):
            d -= S[j, k] * S[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        S[j, j] = d
        for i in range(j + 1, m):
            s = S[i, j]
            for k in range(j):
                s -= S[i, k] * S[j, k]
            S[i, j] = s / d
    return True


@kernel(inline="always")
def _forward(L, m, B, ncol):
    """B[:m, :ncol] <- L^-1 B (L lower, from _cholesky)."""
    for i in range(m):
        for c in range(ncol):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * B[k, c]
            B[i, c] = s / L[i, i]


@kernel
def update(x, P, corr, mw, mm, m, delay_s, thr):
    """Schmidt-Kalman update with residual y[:m], Jacobian H[:m] (at the epoch) and noise
    R[:m, :m] of the workspace mw (``workspace``, mm rows at most).

    The Jacobian of a delayed measurement is carried to now (H modified in place). The
    innovation is gated: accepted when y' S^-1 y <= thr (a negative thr only tests);
    y' S^-1 y is left in the scratch wk[ID2] (inf when S is not positive definite).
    Returns True when applied.
    """
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    if delay_s > 0.0:
        for i in range(m):
            for k in range(3):
                H[i, IV + k] -= delay_s * H[i, IR + k]
    # HP = H P (sparse rows of H)
    for i in range(m):
        row_times(H, i, P, HP, i)
    for i in range(m):
        for j in range(i + 1):
            s = R[i, j]
            for c in range(N):
                s += HP[i, c] * H[j, c]
            S[i, j] = s
            S[j, i] = s
    wk[ID2] = math.inf
    if not _cholesky(S, m):
        return False
    for i in range(m):
        w[i, 0] = y[i]
    _forward(S, m, w, 1)
    d2 = 0.0
    for i in range(m):
        d2 += w[i, 0] * w[i, 0]
    wk[ID2] = d2
    if not d2 <= thr:
        return False
    _forward(S, m, HP, N)  # Z = L^-1 H P
    for i in range(NX):
        s = 0.0
        for k in range(m):
            s += HP[k, i] * w[k, 0]
        dx[i] = s
    for i in range(NX):
        for j in range(i, N):
            s = 0.0
            for k in range(m):
                s += HP[k, i] * HP[k, j]
            P[i, j] -= s
            if j != i:
                if j < NX:
                    P[j, i] = P[i, j]
                else:
                    P[j, i] = P[i, j]
    inject(x, corr, dx, wk)
    return True


@kernel(inline="always")
def inject(x, corr, dx, wk):
    """Nominal state <- nominal (+) dx; the history corrections take the same."""
    dq = wk[0:4]
    q = wk[4:8]
    quat_from_rotvec_to(dx[ITH : ITH + 3], dq)
    for k in range(3):
        x[XR + k] += dx[IR + k]
        x[XV + k] += dx[IV + k]
        x[XBG + k] += dx[IBG + k]
        x[XBA + k] += dx[IBA + k]
        corr[k] += dx[IR + k]
        corr[3 + k] += dx[IV + k]
    x[XCLK] += dx[ICB]
    x[XCLK + 1] += dx[ICD]
    qmul_to(x[XQ : XQ + 4], dq, q)
    qnormalize_to(q, x[XQ : XQ + 4])
    dcm_to(x[XQ : XQ + 4], x[XCIB : XCIB + 9].reshape((3, 3)))
    qmul_to(corr[6:10], dq, q)
    qnormalize_to(q, corr[6:10])


def gate_threshold(gate_sigma: float, m: int) -> float:
    """Chi-square gate with m dof, ~ (m + g sqrt(2m)) generalised from g sigma."""
    g = gate_sigma
    return max(g * g, m + g * math.sqrt(2.0 * m))


class NavFilter:
    """The error-state Schmidt-Kalman filter: buffers and the kernels that update them.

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
    gravity : (J2, C22), optional
        On-board gravity coefficients (unnormalised) of atlas_core.gravity.low_degree_I;
        default the Moon's (atlas_core.frames).
    m_max : int
        Largest measurement vector (buffers grow when a message needs more).
    """

    def __init__(self, nav, r_I, v_I, q_IB, P0_diag, t_ns: int, dt_s: float, gravity=None, m_max: int = 48):
        self.cfg = nav
        n = nav.noise
        self.dt = dt_s
        self.grav = np.array((J2_MOON, C22_MOON) if gravity is None else gravity, dtype=float)
        self.qd = np.array(
            [
                n.accel_vrw_mps_rs**2 + n.accel_process_mps2**2 + n.gravity_process_mps2**2,
                math.radians(n.gyro_arw_deg_rthr) ** 2 / 3600.0,
                (math.radians(n.gyro_bias_rw_deg_hr_rthr) / 3600.0) ** 2 / 3600.0,
                n.accel_bias_rw_mps2_rs**2,
                nav.clock_bias_psd_s2ps * C_LIGHT**2,
                nav.clock_drift_psd_ps * C_LIGHT**2,
            ]
        )
        self.x = np.zeros(NXS)
        self.P = np.zeros((N, N))
        self._Phi = np.zeros((NX, NX))
        self._W = np.zeros((NX, N))
        nh = max(4, int(round(nav.history_s / dt_s)) + 1)
        self.hist_t = np.full(nh, -1, dtype=np.int64)
        self.hist = np.zeros((nh, NHS))
        self.corr = np.zeros(NHC)
        self._hi = np.zeros(1, dtype=np.int64)
        self._alloc(m_max)
        self.reset(r_I, v_I, q_IB, P0_diag, t_ns)

    def _alloc(self, m: int) -> None:
        self.m_max = m
        self._thr = [0.0] + [gate_threshold(self.cfg.gate_sigma, k) for k in range(1, m + 1)]
        self.mw = np.zeros(workspace_size(m))
        self._bind()

    _VIEWS = ("xe", "y", "H", "R", "_HP", "_S", "_w", "_dx", "_wk")

    def _bind(self) -> None:
        """Views of the workspace: the epoch state ``xe`` and the model outputs y, H, R."""
        for name, v in zip(self._VIEWS, workspace(self.mw, self.m_max)):
            setattr(self, name, v)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    def reserve(self, m: int) -> None:
        """Make the measurement buffers hold m rows (grows once, outside the steady loop)."""
        if m > self.m_max:
            self._alloc(max(m, 2 * self.m_max))

    def reset(self, r_I, v_I, q_IB, P0_diag, t_ns: int) -> None:
        x = self.x
        x[:] = 0.0
        x[XR : XR + 3] = r_I
        x[XV : XV + 3] = v_I
        qnormalize_to(np.asarray(q_IB, dtype=float), x[XQ : XQ + 4])
        dcm_to(x[XQ : XQ + 4], x[XCIB : XCIB + 9].reshape((3, 3)))
        low_degree_I_to(x[XR : XR + 3], t_ns * 1e-9, self.grav[0], self.grav[1], x[XG : XG + 3])
        self.P[:] = np.diag(np.asarray(P0_diag, dtype=float))
        self.t_ns = int(t_ns)
        self.hist_t[:] = -1
        self.corr[:] = 0.0
        self.corr[6] = 1.0
        self._hi[0] = 0
        history_store(x, self.hist_t, self.hist, self.corr, self._hi, self.t_ns)

    # views of the nominal state
    @property
    def r(self) -> np.ndarray:
        return self.x[XR : XR + 3]

    @property
    def v(self) -> np.ndarray:
        return self.x[XV : XV + 3]

    @property
    def q(self) -> np.ndarray:
        return self.x[XQ : XQ + 4]

    @property
    def omega_B(self) -> np.ndarray:
        return self.x[XW : XW + 3]

    @property
    def g_I(self) -> np.ndarray:
        return self.x[XG : XG + 3]

    # ---------------------------------------------------------------------------------
    def propagate(self, dtheta_B, dv_B, dt: float, t_new_ns: int) -> None:
        """Strapdown mechanisation over one IMU interval [s] and covariance propagation.

        dtheta_B [rad], dv_B [m/s]: measured increments over (t, t + dt].
        """
        propagate(
            self.x,
            self.P,
            self._Phi,
            self._W,
            self.qd,
            self.grav,
            dtheta_B,
            dv_B,
            dt,
            self.t_ns * 1e-9,
            self.hist_t,
            self.hist,
            self.corr,
            self._hi,
            t_new_ns,
            self._wk,
        )
        self.t_ns = t_new_ns

    def hold(self, t_new_ns: int) -> None:
        """No IMU sample: propagate with the last specific force and rate."""
        dt = (t_new_ns - self.t_ns) * 1e-9
        x = self.x
        self.propagate(x[XW : XW + 3] * dt, x[XF : XF + 3] * dt, dt, t_new_ns)

    def epoch(self, t_m_ns: int):
        """Nominal state at a measurement epoch into ``xe`` (r, v, q); the delay [s], or
        None when the epoch is out of the history."""
        if t_m_ns >= self.t_ns:
            self.xe[:] = self.x[0:10]  # r, v, q: the first entries of x
            return 0.0
        if not history_state(self.hist_t, self.hist, self.corr, t_m_ns, self.xe, self._wk):
            return None
        return (self.t_ns - t_m_ns) * 1e-9

    def update(self, m: int, delay_s: float = 0.0, thr: float | None = None) -> bool:
        """Schmidt-Kalman update with the m rows the measurement model wrote into y, H, R.

        ``thr``: the chi-square gate (default ``gate_threshold(cfg.gate_sigma, m)``).
        """
        if thr is None:
            thr = self._thr[m]
        return update(self.x, self.P, self.corr, self.mw, self.m_max, m, delay_s, thr)

    def innovation_d2(self) -> float:
        """y' S^-1 y of the last ``update`` (inf when S was not positive definite)."""
        return float(self._wk[ID2])

    def threshold(self, m: int) -> float:
        """The chi-square gate of an m-row measurement."""
        return self._thr[m] if m <= self.m_max else gate_threshold(self.cfg.gate_sigma, m)

    def inflate(self, states, k) -> None:
        """Covariance inflation of the error states ``states`` by k >= 1 (one factor, or one
        per state): their variances times k, their covariances with the other states times
        sqrt(k) (P stays positive semi-definite, the correlations are kept)."""
        idx = np.asarray(states, dtype=np.int64)
        s = np.sqrt(np.broadcast_to(np.asarray(k, dtype=float), idx.shape))
        self.P[idx, :] *= s[:, None]
        self.P[:, idx] *= s[None, :]

    def sigma(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))
