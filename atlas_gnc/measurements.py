"""Measurement models of the navigation filter: residuals and Jacobians per sensor.

Purpose
    For each aiding sensor, the predicted measurement from the nominal state at the
    measurement epoch, the residual, the Jacobian with respect to the 20 error states
    (navigation.NavFilter layout) and the noise covariance; then the filter update.

Models
    - star tracker: attitude q_IB, residual the body-frame rotation vector; noise
      sigma_cross across and sigma_about about the boresight;
    - crater bearings: unit lines of sight in the camera frame, residual projected on the
      tangent plane of the predicted line of sight; map-tie consider states with the
      catalogue's near/far blend w(d) = exp(-d^2 / 2 R_near^2) around the site
      (tie = w tie_near + (1 - w) tie_far); per-crater chi-square gate (false matches);
    - visual odometry: direction of the camera displacement between key-frames, in C;
      the displacement error taken as dv (t - t_key) (the key-frame position error is
      then correlated with the current one; noise inflated by ``vo_sigma_scale``);
    - altimeters: first return of a beam on the local sphere (nadir inside the beam: the
      height; else the beam edge nearest the nadir), consider states altimeter scale and
      terrain height;
    - Doppler: antenna velocity relative to the surface along each beam, lever arm
      omega x r included, per-beam scale factors as consider states;
    - LCNS: pseudoranges and range rates with the receiver clock bias and drift as
      estimated states (works with a single satellite in view).
Assumptions: spherical terrain about the Moon centre, radius of the site plus the
terrain consider state. Limitations: VO without stochastic cloning.
References: Mourikis & Roumeliotis, ICRA 2007 (VO/bearing models); Groves (2013) ch. 9.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import C_IM, dcm, qconj, qmul, rotvec_from_quat

from atlas_gnc.fastmath import cross3, cross_rows, norm3, qconj4, qdcm, qlog, qmul4
from atlas_gnc.navigation import IBA, ICB, ICD, IDOP, IMAP, IR, ISCALE, IST, ITERR, ITH, IV, N, NavFilter, skew

NS = 1_000_000_000


def _tangent_basis(l: np.ndarray):
    """Two unit vectors (n, 3) each orthogonal to the unit vectors l (n, 3) and to each other."""
    a = np.zeros_like(l)
    i = np.argmin(np.abs(l), axis=1)
    a[np.arange(l.shape[0]), i] = 1.0
    e1 = cross_rows(l, a)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = cross_rows(l, e1)
    return e1, e2


class Sensors:
    """Measurement processing for one NavFilter (sensor knowledge from params and messages).

    Parameters
    ----------
    nav_cfg : atlas_gnc.params.Nav
    r_site_M : ndarray (3,)
        Landing-site position in M [m] (the map-tie blend centre and terrain reference).
    """

    NAMES = ("star_tracker", "craters", "vo", "radar_altimeter", "laser_altimeter", "doppler", "lcns")

    def __init__(self, nav_cfg, r_site_M: np.ndarray):
        self.cfg = nav_cfg
        self.r_site_M = np.asarray(r_site_M, dtype=float)
        self.R_site = float(np.linalg.norm(self.r_site_M))
        self.site_unit = self.r_site_M / self.R_site
        self.radar_pos_B = np.asarray(nav_cfg.radar_position_b_m, dtype=float)
        self.laser_pos_B = np.asarray(nav_cfg.laser_position_b_m, dtype=float)
        self.doppler_pos_B = np.asarray(nav_cfg.doppler_position_b_m, dtype=float)
        self.radar_half_beam = 0.5 * math.radians(nav_cfg.radar_beamwidth_deg)
        self.cos_inc_max = math.cos(math.radians(nav_cfg.alt_max_incidence_deg))
        self.last_agl = {}           # altimeter name -> (epoch ns, body-origin height above terrain [m], sigma)

    # ---------------------------------------------------------------------------------
    def _epoch(self, f: NavFilter, t_m_ns: int):
        """Nominal state at the epoch and the delay [s], or None when out of history."""
        if t_m_ns >= f.t_ns:
            return f.r, f.v, f.q, 0.0
        st = f.state_at(t_m_ns)
        if st is None:
            return None
        return st[0], st[1], st[2], (f.t_ns - t_m_ns) * 1e-9

    # ---------------------------------------------------------------------------------
    def star_tracker(self, f: NavFilter, t_m_ns: int, q_meas, sigma_cross, sigma_about, boresight_B) -> bool:
        ep = self._epoch(f, t_m_ns)
        if ep is None:
            return False
        _, _, q, delay = ep
        y = qlog(qmul4(qconj4(q), q_meas))
        b = np.asarray(boresight_B, dtype=float)
        b = b / np.linalg.norm(b)
        sc = max(sigma_cross, self.cfg.star_sigma_floor_rad)
        sa = max(sigma_about, self.cfg.star_sigma_floor_rad)
        bb = np.outer(b, b)
        R = sc * sc * (np.eye(3) - bb) + sa * sa * bb
        H = np.zeros((3, N))
        H[:, ITH:ITH + 3] = np.eye(3)
        H[:, IST:IST + 3] = np.eye(3)                        # alignment bias (consider)
        return f.update("star_tracker", y, H, R, 0.0)

    # ---------------------------------------------------------------------------------
    def craters(self, f: NavFilter, t_m_ns: int, los_C, r_cat_M, sigma, q_BC, r_CB_B) -> bool:
        ep = self._epoch(f, t_m_ns)
        if ep is None:
            return False
        r_I, _, q, delay = ep
        los = np.asarray(los_C, dtype=float).reshape(-1, 3)
        rc = np.asarray(r_cat_M, dtype=float).reshape(-1, 3)
        sig = np.asarray(sigma, dtype=float)
        n = los.shape[0]
        if n == 0:
            return False
        t_s = t_m_ns * 1e-9
        C_IMt = C_IM(t_s)
        C_BI = qdcm(q).T
        C_CB = qdcm(q_BC).T
        r_M = C_IMt.T @ r_I
        x_M = rc - r_M[None, :]                              # vehicle -> crater, in M
        x_B = x_M @ (C_BI @ C_IMt).T                         # in B
        rho_B = x_B - np.asarray(r_CB_B, dtype=float)[None, :]
        rho_C = rho_B @ C_CB.T
        dist = np.linalg.norm(rho_C, axis=1)
        l_pred = rho_C / dist[:, None]
        e1, e2 = _tangent_basis(l_pred)
        y = np.empty(2 * n)
        y[0::2] = np.einsum("ij,ij->i", e1, los)
        y[1::2] = np.einsum("ij,ij->i", e2, los)
        # d rho_C / d dr_I = -C_CB C_BI ; d rho_C / d dtheta = C_CB [x_B]x ; d/d tie_M = C_CB C_BI C_IM
        A_r = -(C_CB @ C_BI)                                 # (3, 3)
        A_m = C_CB @ C_BI @ C_IMt
        # map-tie blend weight of each crater
        cosang = np.clip((rc @ self.site_unit) / np.linalg.norm(rc, axis=1), -1.0, 1.0)
        d_site = self.R_site * np.arccos(cosang)
        w = np.exp(-0.5 * (d_site / self.cfg.map_tie_near_radius_m) ** 2)
        H = np.zeros((2 * n, N))
        E1 = e1 / dist[:, None]
        E2 = e2 / dist[:, None]
        H[0::2, IR:IR + 3] = E1 @ A_r
        H[1::2, IR:IR + 3] = E2 @ A_r
        # attitude: rho_B(true) = rho_B + [x_B]x dtheta; row e^T C_CB [x_B]x = (C_CB^T e) x x_B
        g1 = E1 @ C_CB                                       # (n, 3) in B
        g2 = E2 @ C_CB
        H[0::2, ITH:ITH + 3] = cross_rows(g1, x_B)
        H[1::2, ITH:ITH + 3] = cross_rows(g2, x_B)
        m1 = E1 @ A_m
        m2 = E2 @ A_m
        H[0::2, IMAP:IMAP + 3] = m1 * w[:, None]
        H[1::2, IMAP:IMAP + 3] = m2 * w[:, None]
        H[0::2, IMAP + 3:IMAP + 6] = m1 * (1.0 - w)[:, None]
        H[1::2, IMAP + 3:IMAP + 6] = m2 * (1.0 - w)[:, None]
        if delay > 0.0:
            H[:, IV:IV + 3] -= delay * H[:, IR:IR + 3]
        # bearing noise: the sensor figure, a floor, and the catalogue position error seen
        # from the camera
        s2 = sig * sig + self.cfg.crater_sigma_floor_rad ** 2 + (self.cfg.crater_catalogue_sigma_m / dist) ** 2
        # stage 1: per-crater gate (2 dof) on the marginal innovation
        P = f.P
        keep = []
        g = self.cfg.gate_sigma
        thr = max(g * g, 2.0 + g * 2.0)
        for j in range(n):
            Hj = H[2 * j:2 * j + 2]
            S = Hj @ P @ Hj.T
            S[0, 0] += s2[j]
            S[1, 1] += s2[j]
            yj = y[2 * j:2 * j + 2]
            d2 = float(yj @ np.linalg.solve(S, yj))
            if d2 <= thr:
                keep.append(j)
        kmax = self.cfg.crater_max_per_update
        cand = keep[:2 * kmax]
        # stage 2: consistency of the image. The true matches share one position / map-tie
        # error, so after the joint fit their residuals are at the noise level; a false
        # match keeps a large post-fit residual. Drop the worst one while it exceeds the
        # gate, and refit (at most max_outliers times).
        for _ in range(self.cfg.crater_max_outliers + 1):
            if len(cand) < 2:
                break
            rows = np.array([[2 * j, 2 * j + 1] for j in cand]).ravel()
            Hc, yc = H[rows], y[rows]
            HP = Hc @ P
            S = HP @ Hc.T + np.diag(np.repeat(s2[cand], 2))
            try:
                dx = HP.T @ np.linalg.solve(S, yc)             # joint fit, all states (consider included)
            except np.linalg.LinAlgError:
                break
            post = yc - Hc @ dx
            chi = (post[0::2] ** 2 + post[1::2] ** 2) / s2[cand]
            worst = int(np.argmax(chi))
            if chi[worst] <= thr:
                break
            cand = cand[:worst] + cand[worst + 1:]
        keep = cand[:kmax]
        nrej = n - len(keep)
        if nrej:
            f.rejected["craters"] = f.rejected.get("craters", 0) + nrej
        if not keep:
            return False
        rows = np.array([[2 * j, 2 * j + 1] for j in keep]).ravel()
        Rm = np.diag(np.repeat(s2[keep], 2))
        # block gate off (already gated per crater); count accepted craters
        ok = f.update("craters", y[rows], H[rows], Rm, 0.0, gate=1e9)
        if ok:
            f.accepted["craters"] = f.accepted.get("craters", 0) + len(keep) - 1
        return ok

    # ---------------------------------------------------------------------------------
    def vo(self, f: NavFilter, t_m_ns: int, t_key_ns: int, u_C, sigma, q_BC) -> bool:
        ep = self._epoch(f, t_m_ns)
        if ep is None:
            return False
        st_k = f.state_at(t_key_ns)
        if st_k is None:
            return False
        r_I, v_I, q, delay = ep
        rk_I, _, qk = st_k
        t1, t0 = t_m_ns * 1e-9, t_key_ns * 1e-9
        dt = t1 - t0
        if dt <= 0.0:
            return False
        C_IM1, C_IM0 = C_IM(t1), C_IM(t0)
        C_BI = qdcm(q).T
        C_CB = qdcm(q_BC).T
        # camera positions in M (lever arm ignored: a rotation change of < 1 deg moves it < 3 cm)
        d_M = C_IM1.T @ r_I - C_IM0.T @ rk_I
        base = float(np.linalg.norm(d_M))
        if base < self.cfg.vo_min_baseline_m:
            return False
        d_B = C_BI @ (C_IM1 @ d_M)
        d_C = C_CB @ d_B
        l = d_C / base
        e1, e2 = _tangent_basis(l[None, :])
        e1, e2 = e1[0], e2[0]
        u = np.asarray(u_C, dtype=float)
        y = np.array([e1 @ u, e2 @ u])
        H = np.zeros((2, N))
        E = np.vstack([e1, e2]) / base
        A_v = (C_CB @ C_BI) * dt                              # displacement error ~ dv dt
        H[:, IV:IV + 3] = E @ A_v
        G = E @ C_CB
        H[:, ITH:ITH + 3] = cross_rows(G, d_B)
        s = max(float(sigma), 1e-4) * self.cfg.vo_sigma_scale
        return f.update("vo", y, H, np.eye(2) * s * s, 0.0)

    # ---------------------------------------------------------------------------------
    def altimeter(self, f: NavFilter, name: str, t_m_ns: int, range_m: float, sigma_m: float, boresight_B) -> bool:
        ep = self._epoch(f, t_m_ns)
        if ep is None:
            return False
        r_I, _, q, delay = ep
        laser = name == "laser_altimeter"
        pos_B = self.laser_pos_B if laser else self.radar_pos_B
        half = 0.0 if laser else self.radar_half_beam
        C_IB = qdcm(q)
        rs = r_I + C_IB @ pos_B
        rn = norm3(rs)
        up = rs / rn
        b_B = np.asarray(boresight_B, dtype=float)
        b_B = b_B / norm3(b_B)
        b_I = C_IB @ b_B
        cos_off = -float(b_I @ up)
        off = math.acos(max(-1.0, min(1.0, cos_off)))
        h = rn - self.R_site                                 # height above the site sphere
        H = np.zeros((1, N))
        if off <= half:
            pred = h
            H[0, IR:IR + 3] = up
            # attitude: lever arm only; u^T C [p]x dtheta = dtheta . ((C^T u) x p)
            H[0, ITH:ITH + 3] = -cross3(C_IB.T @ up, pos_B)
            slant = 1.0
        else:
            a = off - half
            ca = math.cos(a)
            if ca < self.cos_inc_max:
                return False
            pred = h / ca
            slant = 1.0 / ca
            # d pred / d r: up / ca (flat-terrain slant); attitude: d(1/cos a)/d theta
            # position: height (up / ca) and the turn of the local vertical with position
            dcos_dr = -(b_I - cos_off * (-up)) / rn          # d(-b_I . up)/dr = -b_I^T (I - u u^T) / r
            H[0, IR:IR + 3] = up * slant + h * math.sin(a) / (ca * ca) * (-dcos_dr / max(math.sin(off), 1e-9))
            # d cos(off)/d dtheta: -(up . C_IB [b]x ... ) -> d b_I = -C_IB [b_B]x dtheta
            u_B = C_IB.T @ up
            dcos = cross3(u_B, b_B)                          # d(-b_I . up)/d dtheta = up^T C_IB [b]x
            H[0, ITH:ITH + 3] = (h * math.sin(a) / (ca * ca) * (-dcos / max(math.sin(off), 1e-9))
                                 - slant * cross3(u_B, pos_B))
        H[0, ISCALE] = pred
        H[0, ITERR] = -slant
        if delay > 0.0:
            H[0, IV:IV + 3] -= delay * H[0, IR:IR + 3]
        y = np.array([float(range_m) - pred])
        # measured height of the body origin above the terrain (for the touchdown logic)
        agl_sensor = float(range_m) * (1.0 if off <= half else math.cos(off - half))
        self.last_agl[name] = (t_m_ns, agl_sensor - float((rs - r_I) @ up), float(sigma_m))
        s = max(float(sigma_m), self.cfg.alt_sigma_floor_m) + self.cfg.alt_rel_sigma * pred
        return f.update(name, y, H, np.array([[s * s]]), 0.0)

    # ---------------------------------------------------------------------------------
    def doppler(self, f: NavFilter, t_m_ns: int, v_beam, beam_valid, beam_dir_B, sigma) -> bool:
        ep = self._epoch(f, t_m_ns)
        if ep is None:
            return False
        r_I, v_I, q, delay = ep
        ok = np.asarray(beam_valid, dtype=bool)
        if not ok.any():
            return False
        b = np.asarray(beam_dir_B, dtype=float).reshape(-1, 3)[ok]
        z = np.asarray(v_beam, dtype=float)[ok]
        C_BI = qdcm(q).T
        w_I = np.array([0.0, 0.0, 2.6617e-6])
        vb = C_BI @ (v_I - cross3(w_I, r_I))
        v_rel_B = vb + cross3(f.omega_B, self.doppler_pos_B)
        pred = b @ v_rel_B
        y = z - pred
        n = b.shape[0]
        H = np.zeros((n, N))
        H[:, IV:IV + 3] = b @ C_BI
        H[:, IR:IR + 3] = -(b @ C_BI) @ skew(w_I)             # v_rel = v - omega_M x r
        H[:, ITH:ITH + 3] = cross_rows(b, vb)                  # b^T [v_B]x
        idx = np.nonzero(ok)[0]
        for row, i in enumerate(idx):
            if i < 3:
                H[row, IDOP + i] = pred[row]                   # per-beam scale factor (consider)
        s = max(float(sigma), self.cfg.doppler_sigma_floor_mps)
        return f.update("doppler", y, H, np.eye(n) * (s * s), delay)

    # ---------------------------------------------------------------------------------
    def lcns(self, f: NavFilter, t_m_ns: int, rng_m, rr_mps, r_sat_I, v_sat_I, s_r, s_rr) -> bool:
        """Pseudoranges and range rates with the receiver clock bias and drift states."""
        ep = self._epoch(f, t_m_ns)
        if ep is None:
            return False
        r_I, v_I, _, delay = ep
        rs = np.asarray(r_sat_I, dtype=float).reshape(-1, 3)
        vs = np.asarray(v_sat_I, dtype=float).reshape(-1, 3)
        n = rs.shape[0]
        if n < 1:
            return False
        d = rs - r_I[None, :]
        rho = np.linalg.norm(d, axis=1)
        u = d / rho[:, None]                                  # receiver -> satellite
        rr = np.einsum("ij,ij->i", u, vs - v_I[None, :])
        cb, cd = f.clock
        y = np.concatenate([np.asarray(rng_m, dtype=float) - rho - cb,
                            np.asarray(rr_mps, dtype=float) - rr - cd])
        H = np.zeros((2 * n, N))
        H[:n, IR:IR + 3] = -u
        H[:n, ICB] = 1.0
        H[n:, IV:IV + 3] = -u
        H[n:, ICD] = 1.0
        sr = max(float(s_r), 1.0) ** 2 + self.cfg.lcns_ephemeris_sigma_m ** 2
        sd = max(float(s_rr), 1e-3) ** 2
        R = np.diag(np.concatenate([np.full(n, sr), np.full(n, sd)]))
        return f.update("lcns", y, H, R, delay)
