"""Measurement models of the navigation filter: residuals and Jacobians per sensor (kernels).

Purpose
    For each aiding sensor, the predicted measurement from the nominal state at the
    measurement epoch, the residual, the Jacobian with respect to the 31 error states
    (navigation.NavFilter layout) and the noise covariance, written by one kernel into
    the filter's preallocated y, H, R; then the filter update (navigation.update).

Models
    - star tracker: attitude q_IB, residual the body-frame rotation vector; noise
      sigma_cross across and sigma_about about the boresight;
    - crater bearings: unit lines of sight in the camera frame, residual projected on the
      tangent plane of the predicted line of sight; map-tie consider states with the
      catalogue's near/far blend w(d) = exp(-d^2 / 2 R_near^2) around the site
      (tie = w tie_near + (1 - w) tie_far); per-crater chi-square gate (false matches),
      then the consistency of the image (the worst post-fit residual dropped while it
      fails the gate);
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
FDIR
    ``Fdir``: per sensor, persistent gate rejections are detected, recovered by covariance
    inflation when the filter is inconsistent, or the sensor is isolated and re-admitted
    when its innovations are consistent again (atlas_gnc README, Sensor FDIR).
Assumptions: spherical terrain about the Moon centre, radius of the site plus the
terrain consider state. Limitations: VO without stochastic cloning.
References: Mourikis & Roumeliotis, ICRA 2007 (VO/bearing models); Groves (2013) ch. 9.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import OMEGA_MOON_RADPS, dcm_to, qconj_to, qmul_to, rotvec_from_quat_to
from atlas_core.jit import kernel
from atlas_gnc.navigation import (
    IBG,
    ICB,
    ICD,
    IDOP,
    IMAP,
    IR,
    ISCALE,
    IST,
    ITERR,
    ITH,
    IV,
    N,
    NWK,
    XCLK,
    C_LIGHT,
    NavFilter,
    _cholesky,
    _forward,
    row_times,
    workspace,
)
from atlas_gnc.samples import (
    SENSOR_NAMES,
    AltimeterSample,
    CraterSample,
    DopplerSample,
    LcnsSample,
    StarSample,
    VoSample,
)

NS = 1_000_000_000


# ---------------------------------------------------------------------------------------
# kernels: each reads the epoch state and writes y[:m], H[:m], R[:m, :m] of the filter's
# workspace (navigation.workspace) and returns m (0: not usable)


@kernel(inline="always")
def _tangent(l0, l1, l2):
    """Two unit vectors orthogonal to the unit vector l and to each other."""
    a0 = abs(l0)
    a1 = abs(l1)
    a2 = abs(l2)
    if a0 <= a1 and a0 <= a2:
        e0, e1, e2 = 0.0, l2, -l1  # l x (1, 0, 0)
    elif a1 <= a2:
        e0, e1, e2 = -l2, 0.0, l0  # l x (0, 1, 0)
    else:
        e0, e1, e2 = l1, -l0, 0.0  # l x (0, 0, 1)
    n = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    e0, e1, e2 = e0 / n, e1 / n, e2 / n
    f0 = l1 * e2 - l2 * e1
    f1 = l2 * e0 - l0 * e2
    f2 = l0 * e1 - l1 * e0
    return e0, e1, e2, f0, f1, f2


@kernel
def star_model(mw, mm, q_meas, sigma_cross, sigma_about, b_B, floor):
    """Star tracker: y = log(q_nom* (x) q_meas) (3), H = [dtheta | alignment bias]."""
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    dq = wk[0:4]
    qc = wk[4:8]
    qconj_to(xe[6:10], qc)
    qmul_to(qc, q_meas, dq)
    rotvec_from_quat_to(dq, y)
    bn = math.sqrt(b_B[0] * b_B[0] + b_B[1] * b_B[1] + b_B[2] * b_B[2])
    b0, b1, b2 = b_B[0] / bn, b_B[1] / bn, b_B[2] / bn
    sc = max(sigma_cross, floor)
    sa = max(sigma_about, floor)
    bv = (b0, b1, b2)
    for i in range(3):
        for j in range(N):
            H[i, j] = 0.0
        H[i, ITH + i] = 1.0
        H[i, IST + i] = 1.0
        for j in range(3):
            bb = bv[i] * bv[j]
            R[i, j] = sc * sc * ((1.0 if i == j else 0.0) - bb) + sa * sa * bb
    return 3


@kernel
def crater_model(
    mw,
    mm,
    t_s,
    omega,
    delay,
    los,
    rc,
    sig,
    n,
    q_BC,
    r_CB_B,
    site_unit,
    R_site,
    near_radius,
    floor2,
    cat_sigma,
    P,
    gate_thr,
    kmax,
    max_outliers,
    s2,
    keep,
    act,
):
    """Crater bearings: per-crater gate, image consistency, then the rows of the kept craters.

    los (n, 3) unit lines of sight in C, rc (n, 3) catalogue positions in M [m], sig (n,)
    [rad]. y/H hold 2 n rows while gating; on return the first 2 k rows are those of the
    k kept craters (R diagonal). Returns k; ``keep`` (n,) int64 lists them (``act`` (n,)
    int64 work).
    """
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    wk[NWK - 2] = 0.0
    wk[NWK - 3] = 0.0
    wk[NWK - 4] = 0.0
    th = omega * t_s
    c, s = math.cos(th), math.sin(th)
    # C_IM = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    C_BI = wk[0:9].reshape((3, 3))  # transpose of C_IB
    CI = wk[9:18].reshape((3, 3))
    dcm_to(xe[6:10], CI)
    for i in range(3):
        for j in range(3):
            C_BI[i, j] = CI[j, i]
    C_BC = wk[18:27].reshape((3, 3))
    dcm_to(q_BC, C_BC)  # C_CB = C_BC^T
    A = wk[27:36].reshape((3, 3))  # C_CB C_BI
    Am = wk[36:45].reshape((3, 3))  # C_CB C_BI C_IM
    for i in range(3):
        for j in range(3):
            A[i, j] = C_BC[0, i] * C_BI[0, j] + C_BC[1, i] * C_BI[1, j] + C_BC[2, i] * C_BI[2, j]
    for i in range(3):
        Am[i, 0] = A[i, 0] * c + A[i, 1] * s
        Am[i, 1] = -A[i, 0] * s + A[i, 1] * c
        Am[i, 2] = A[i, 2]
    rI0, rI1, rI2 = xe[0], xe[1], xe[2]
    rM0 = c * rI0 + s * rI1
    rM1 = -s * rI0 + c * rI1
    rM2 = rI2
    for j in range(n):
        # vehicle -> crater in M, then B and C
        xM0 = rc[j, 0] - rM0
        xM1 = rc[j, 1] - rM1
        xM2 = rc[j, 2] - rM2
        xI0 = c * xM0 - s * xM1
        xI1 = s * xM0 + c * xM1
        xI2 = xM2
        xB0 = C_BI[0, 0] * xI0 + C_BI[0, 1] * xI1 + C_BI[0, 2] * xI2
        xB1 = C_BI[1, 0] * xI0 + C_BI[1, 1] * xI1 + C_BI[1, 2] * xI2
        xB2 = C_BI[2, 0] * xI0 + C_BI[2, 1] * xI1 + C_BI[2, 2] * xI2
        pB0, pB1, pB2 = xB0 - r_CB_B[0], xB1 - r_CB_B[1], xB2 - r_CB_B[2]
        pC0 = C_BC[0, 0] * pB0 + C_BC[1, 0] * pB1 + C_BC[2, 0] * pB2
        pC1 = C_BC[0, 1] * pB0 + C_BC[1, 1] * pB1 + C_BC[2, 1] * pB2
        pC2 = C_BC[0, 2] * pB0 + C_BC[1, 2] * pB1 + C_BC[2, 2] * pB2
        dist = math.sqrt(pC0 * pC0 + pC1 * pC1 + pC2 * pC2)
        l0, l1, l2 = pC0 / dist, pC1 / dist, pC2 / dist
        e0, e1, e2, f0, f1, f2 = _tangent(l0, l1, l2)
        y[2 * j] = e0 * los[j, 0] + e1 * los[j, 1] + e2 * los[j, 2]
        y[2 * j + 1] = f0 * los[j, 0] + f1 * los[j, 1] + f2 * los[j, 2]
        # map-tie blend weight
        rn = math.sqrt(rc[j, 0] * rc[j, 0] + rc[j, 1] * rc[j, 1] + rc[j, 2] * rc[j, 2])
        ca = (rc[j, 0] * site_unit[0] + rc[j, 1] * site_unit[1] + rc[j, 2] * site_unit[2]) / rn
        ca = min(1.0, max(-1.0, ca))
        dd = R_site * math.acos(ca) / near_radius
        wt = math.exp(-0.5 * dd * dd)
        for row in range(2):
            k = 2 * j + row
            if row == 0:
                E0, E1, E2 = e0 / dist, e1 / dist, e2 / dist
            else:
                E0, E1, E2 = f0 / dist, f1 / dist, f2 / dist
            for col in range(N):
                H[k, col] = 0.0
            # d rho_C / d dr_I = -C_CB C_BI ; d / d tie_M = C_CB C_BI C_IM
            for a in range(3):
                H[k, IR + a] = -(E0 * A[0, a] + E1 * A[1, a] + E2 * A[2, a])
                mm = E0 * Am[0, a] + E1 * Am[1, a] + E2 * Am[2, a]
                H[k, IMAP + a] = mm * wt
                H[k, IMAP + 3 + a] = mm * (1.0 - wt)
            # attitude: row (C_CB^T e) x x_B
            g0 = C_BC[0, 0] * E0 + C_BC[0, 1] * E1 + C_BC[0, 2] * E2
            g1 = C_BC[1, 0] * E0 + C_BC[1, 1] * E1 + C_BC[1, 2] * E2
            g2 = C_BC[2, 0] * E0 + C_BC[2, 1] * E1 + C_BC[2, 2] * E2
            H[k, ITH] = g1 * xB2 - g2 * xB1
            H[k, ITH + 1] = g2 * xB0 - g0 * xB2
            H[k, ITH + 2] = g0 * xB1 - g1 * xB0
            if delay > 0.0:
                for a in range(3):
                    H[k, IV + a] -= delay * H[k, IR + a]
        cs = cat_sigma / dist
        s2[j] = sig[j] * sig[j] + floor2 + cs * cs
    # stage 1: per-crater gate (2 dof) on the marginal innovation
    nk = 0
    for j in range(n):
        row_times(H, 2 * j, P, HP, 0)
        row_times(H, 2 * j + 1, P, HP, 1)
        a00 = s2[j]
        a11 = s2[j]
        a01 = 0.0
        for col in range(N):
            a00 += HP[0, col] * H[2 * j, col]
            a01 += HP[0, col] * H[2 * j + 1, col]
            a11 += HP[1, col] * H[2 * j + 1, col]
        det = a00 * a11 - a01 * a01
        y0, y1 = y[2 * j], y[2 * j + 1]
        d2 = (a11 * y0 * y0 - 2.0 * a01 * y0 * y1 + a00 * y1 * y1) / det if det != 0.0 else math.inf
        if d2 <= gate_thr:
            keep[nk] = j
            nk += 1
    n1 = nk
    nc = min(nk, 2 * kmax)
    # stage 2: consistency of the image. The true matches share one position / map-tie
    # error, so after the joint fit their residuals are at the noise level; a false match
    # keeps a large post-fit residual. Drop the worst while it fails the gate, and refit.
    # H P and H P H' of the candidates once (R holds the latter); each refit factors the
    # block of the craters still in (act, positions in keep).
    mc = 2 * nc
    for a in range(mc):
        row_times(H, 2 * keep[a // 2] + a % 2, P, HP, a)
    for a in range(mc):
        for b in range(a + 1):
            rb = 2 * keep[b // 2] + b % 2
            t = 0.0
            for col in range(N):
                t += HP[a, col] * H[rb, col]
            R[a, b] = t
            R[b, a] = t
    na = nc
    for jj in range(nc):
        act[jj] = jj
    for _ in range(max_outliers + 1):
        if na < 2:
            break
        m = 2 * na
        for a in range(m):
            pa = 2 * act[a // 2] + a % 2
            for b in range(a + 1):
                t = R[pa, 2 * act[b // 2] + b % 2]
                if a == b:
                    t += s2[keep[act[a // 2]]]
                S[a, b] = t
            w[a, 0] = y[2 * keep[act[a // 2]] + a % 2]
        if not _cholesky(S, m):
            break
        _forward(S, m, w, 1)
        # backward: z = L^-T w = S^-1 y ; dx = (H P)^T z
        for a in range(m - 1, -1, -1):
            t = w[a, 0]
            for b in range(a + 1, m):
                t -= S[b, a] * w[b, 0]
            w[a, 0] = t / S[a, a]
        for col in range(N):
            dx[col] = 0.0
        for a in range(m):
            z = w[a, 0]
            pa = 2 * act[a // 2] + a % 2
            for col in range(N):
                dx[col] += HP[pa, col] * z
        worst, chi_w = 0, -1.0
        for jj in range(na):
            j = keep[act[jj]]
            p0 = y[2 * j]
            p1 = y[2 * j + 1]
            for col in range(N):
                p0 -= H[2 * j, col] * dx[col]
                p1 -= H[2 * j + 1, col] * dx[col]
            chi = (p0 * p0 + p1 * p1) / s2[j]
            if chi > chi_w:
                worst, chi_w = jj, chi
        if chi_w <= gate_thr:
            break
        for jj in range(worst, na - 1):
            act[jj] = act[jj + 1]
        na -= 1
    nk = min(na, kmax)
    # what each stage did (Sensors.craters counts): passed stage 1, candidates of stage 2,
    # consistent after it; the rest were not used (crater_max_per_update)
    wk[NWK - 2] = n1
    wk[NWK - 3] = nc
    wk[NWK - 4] = na
    # compact the kept rows to the front (kept indices are increasing: in place is safe)
    for jj in range(nk):
        j = keep[act[jj]]
        keep[jj] = j
        for r in range(2):
            y[2 * jj + r] = y[2 * j + r]
            for col in range(N):
                H[2 * jj + r, col] = H[2 * j + r, col]
    m = 2 * nk
    for a in range(m):
        for b in range(m):
            R[a, b] = 0.0
        R[a, a] = s2[keep[a // 2]]
    return nk


@kernel
def vo_model(mw, mm, xk, t1, t0, omega, u_C, sigma, q_BC, min_base, sigma_scale):
    """Visual odometry: direction of the camera displacement between key-frames (2 rows)."""
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    dt = t1 - t0
    if dt <= 0.0:
        return 0
    c1, s1 = math.cos(omega * t1), math.sin(omega * t1)
    c0, s0 = math.cos(omega * t0), math.sin(omega * t0)
    # positions in M: C_MI r
    d0 = (c1 * xe[0] + s1 * xe[1]) - (c0 * xk[0] + s0 * xk[1])
    d1 = (-s1 * xe[0] + c1 * xe[1]) - (-s0 * xk[0] + c0 * xk[1])
    d2 = xe[2] - xk[2]
    base = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if base < min_base:
        return 0
    # d_B = C_BI C_IM1 d_M
    dI0 = c1 * d0 - s1 * d1
    dI1 = s1 * d0 + c1 * d1
    dI2 = d2
    CI = wk[0:9].reshape((3, 3))
    dcm_to(xe[6:10], CI)
    CB = wk[9:18].reshape((3, 3))
    dcm_to(q_BC, CB)
    dB0 = CI[0, 0] * dI0 + CI[1, 0] * dI1 + CI[2, 0] * dI2
    dB1 = CI[0, 1] * dI0 + CI[1, 1] * dI1 + CI[2, 1] * dI2
    dB2 = CI[0, 2] * dI0 + CI[1, 2] * dI1 + CI[2, 2] * dI2
    dC0 = CB[0, 0] * dB0 + CB[1, 0] * dB1 + CB[2, 0] * dB2
    dC1 = CB[0, 1] * dB0 + CB[1, 1] * dB1 + CB[2, 1] * dB2
    dC2 = CB[0, 2] * dB0 + CB[1, 2] * dB1 + CB[2, 2] * dB2
    e0, e1, e2, f0, f1, f2 = _tangent(dC0 / base, dC1 / base, dC2 / base)
    y[0] = e0 * u_C[0] + e1 * u_C[1] + e2 * u_C[2]
    y[1] = f0 * u_C[0] + f1 * u_C[1] + f2 * u_C[2]
    sg = max(sigma, 1e-4) * sigma_scale
    for r in range(2):
        if r == 0:
            E0, E1, E2 = e0 / base, e1 / base, e2 / base
        else:
            E0, E1, E2 = f0 / base, f1 / base, f2 / base
        for col in range(N):
            H[r, col] = 0.0
        # G = E C_CB (in B); A_v = C_CB C_BI dt
        g0 = CB[0, 0] * E0 + CB[0, 1] * E1 + CB[0, 2] * E2
        g1 = CB[1, 0] * E0 + CB[1, 1] * E1 + CB[1, 2] * E2
        g2 = CB[2, 0] * E0 + CB[2, 1] * E1 + CB[2, 2] * E2
        for a in range(3):
            H[r, IV + a] = (g0 * CI[a, 0] + g1 * CI[a, 1] + g2 * CI[a, 2]) * dt
        H[r, ITH] = g1 * dB2 - g2 * dB1
        H[r, ITH + 1] = g2 * dB0 - g0 * dB2
        H[r, ITH + 2] = g0 * dB1 - g1 * dB0
        R[r, 0] = 0.0
        R[r, 1] = 0.0
        R[r, r] = sg * sg
    return 2


@kernel
def altimeter_model(
    mw, mm, delay, range_m, sigma_m, b_B, pos_B, half_beam, cos_inc_max, R_site, sigma_floor, rel_sigma, agl
):
    """Altimeter: first return on the site sphere (1 row); agl[0] the measured height of the
    body origin above the terrain [m]."""
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    CI = wk[0:9].reshape((3, 3))
    dcm_to(xe[6:10], CI)
    p0, p1, p2 = pos_B[0], pos_B[1], pos_B[2]
    rs0 = xe[0] + CI[0, 0] * p0 + CI[0, 1] * p1 + CI[0, 2] * p2
    rs1 = xe[1] + CI[1, 0] * p0 + CI[1, 1] * p1 + CI[1, 2] * p2
    rs2 = xe[2] + CI[2, 0] * p0 + CI[2, 1] * p1 + CI[2, 2] * p2
    rn = math.sqrt(rs0 * rs0 + rs1 * rs1 + rs2 * rs2)
    u0, u1, u2 = rs0 / rn, rs1 / rn, rs2 / rn
    bn = math.sqrt(b_B[0] * b_B[0] + b_B[1] * b_B[1] + b_B[2] * b_B[2])
    bb0, bb1, bb2 = b_B[0] / bn, b_B[1] / bn, b_B[2] / bn
    bI0 = CI[0, 0] * bb0 + CI[0, 1] * bb1 + CI[0, 2] * bb2
    bI1 = CI[1, 0] * bb0 + CI[1, 1] * bb1 + CI[1, 2] * bb2
    bI2 = CI[2, 0] * bb0 + CI[2, 1] * bb1 + CI[2, 2] * bb2
    cos_off = -(bI0 * u0 + bI1 * u1 + bI2 * u2)
    off = math.acos(max(-1.0, min(1.0, cos_off)))
    h = rn - R_site
    # u_B = C_IB^T up
    uB0 = CI[0, 0] * u0 + CI[1, 0] * u1 + CI[2, 0] * u2
    uB1 = CI[0, 1] * u0 + CI[1, 1] * u1 + CI[2, 1] * u2
    uB2 = CI[0, 2] * u0 + CI[1, 2] * u1 + CI[2, 2] * u2
    # (u_B x p)
    up0 = uB1 * p2 - uB2 * p1
    up1 = uB2 * p0 - uB0 * p2
    up2 = uB0 * p1 - uB1 * p0
    for col in range(N):
        H[0, col] = 0.0
    if off <= half_beam:
        pred = h
        slant = 1.0
        H[0, IR], H[0, IR + 1], H[0, IR + 2] = u0, u1, u2
        # attitude: lever arm only
        H[0, ITH], H[0, ITH + 1], H[0, ITH + 2] = -up0, -up1, -up2
    else:
        a = off - half_beam
        ca = math.cos(a)
        if ca < cos_inc_max:
            return 0
        pred = h / ca
        slant = 1.0 / ca
        k = h * math.sin(a) / (ca * ca) / max(math.sin(off), 1e-9)
        # d(-b_I . up)/dr = -(b_I - cos_off (-up)) / r ; H_r = up slant - k dcos_dr
        dc0 = -(bI0 + cos_off * u0) / rn
        dc1 = -(bI1 + cos_off * u1) / rn
        dc2 = -(bI2 + cos_off * u2) / rn
        H[0, IR] = u0 * slant - k * dc0
        H[0, IR + 1] = u1 * slant - k * dc1
        H[0, IR + 2] = u2 * slant - k * dc2
        # d(-b_I . up)/d dtheta = u_B x b_B
        dq0 = uB1 * bb2 - uB2 * bb1
        dq1 = uB2 * bb0 - uB0 * bb2
        dq2 = uB0 * bb1 - uB1 * bb0
        H[0, ITH] = -k * dq0 - slant * up0
        H[0, ITH + 1] = -k * dq1 - slant * up1
        H[0, ITH + 2] = -k * dq2 - slant * up2
    H[0, ISCALE] = pred
    H[0, ITERR] = -slant
    if delay > 0.0:
        for a in range(3):
            H[0, IV + a] -= delay * H[0, IR + a]
    y[0] = range_m - pred
    agl_sensor = range_m * (1.0 if off <= half_beam else math.cos(off - half_beam))
    agl[0] = agl_sensor - ((rs0 - xe[0]) * u0 + (rs1 - xe[1]) * u1 + (rs2 - xe[2]) * u2)
    s = max(sigma_m, sigma_floor) + rel_sigma * pred
    R[0, 0] = s * s
    return 1


@kernel
def doppler_model(mw, mm, omega_B, omega, v_beam, beam_valid, beam_dir_B, sigma, pos_B, floor):
    """Doppler: velocity relative to the surface along each valid beam (n rows)."""
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    CI = wk[0:9].reshape((3, 3))
    dcm_to(xe[6:10], CI)
    # v_rel_I = v - omega_M x r, omega_M = (0, 0, omega)
    w0 = xe[3] + omega * xe[1]
    w1 = xe[4] - omega * xe[0]
    w2 = xe[5]
    vb0 = CI[0, 0] * w0 + CI[1, 0] * w1 + CI[2, 0] * w2
    vb1 = CI[0, 1] * w0 + CI[1, 1] * w1 + CI[2, 1] * w2
    vb2 = CI[0, 2] * w0 + CI[1, 2] * w1 + CI[2, 2] * w2
    o0, o1, o2 = omega_B[0], omega_B[1], omega_B[2]
    vr0 = vb0 + (o1 * pos_B[2] - o2 * pos_B[1])
    vr1 = vb1 + (o2 * pos_B[0] - o0 * pos_B[2])
    vr2 = vb2 + (o0 * pos_B[1] - o1 * pos_B[0])
    s = max(sigma, floor)
    m = 0
    nb = beam_valid.shape[0]
    for i in range(nb):
        if not beam_valid[i]:
            continue
        b0, b1, b2 = beam_dir_B[3 * i], beam_dir_B[3 * i + 1], beam_dir_B[3 * i + 2]
        pred = b0 * vr0 + b1 * vr1 + b2 * vr2
        y[m] = v_beam[i] - pred
        for col in range(N):
            H[m, col] = 0.0
        # b^T C_BI
        h0 = b0 * CI[0, 0] + b1 * CI[0, 1] + b2 * CI[0, 2]
        h1 = b0 * CI[1, 0] + b1 * CI[1, 1] + b2 * CI[1, 2]
        h2 = b0 * CI[2, 0] + b1 * CI[2, 1] + b2 * CI[2, 2]
        H[m, IV], H[m, IV + 1], H[m, IV + 2] = h0, h1, h2
        # -(b C_BI) [omega_M]x
        H[m, IR] = -h1 * omega
        H[m, IR + 1] = h0 * omega
        H[m, ITH] = b1 * vb2 - b2 * vb1
        H[m, ITH + 1] = b2 * vb0 - b0 * vb2
        H[m, ITH + 2] = b0 * vb1 - b1 * vb0
        if i < 3:
            H[m, IDOP + i] = pred
        m += 1
    for a in range(m):
        for b in range(m):
            R[a, b] = 0.0
        R[a, a] = s * s
    return m


@kernel
def lcns_model(mw, mm, clock, rng_m, rr_mps, r_sat_I, v_sat_I, n, s_r, s_rr, eph_sigma):
    """LCNS: n pseudoranges and n range rates with the receiver clock states (2 n rows)."""
    xe, y, H, R, HP, S, w, dx, wk = workspace(mw, mm)
    cb, cd = clock[0], clock[1]
    sr = max(s_r, 1.0) ** 2 + eph_sigma * eph_sigma
    sd = max(s_rr, 1e-3) ** 2
    for i in range(2 * n):
        for col in range(N):
            H[i, col] = 0.0
        for b in range(2 * n):
            R[i, b] = 0.0
    for i in range(n):
        d0 = r_sat_I[3 * i] - xe[0]
        d1 = r_sat_I[3 * i + 1] - xe[1]
        d2 = r_sat_I[3 * i + 2] - xe[2]
        rho = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        u0, u1, u2 = d0 / rho, d1 / rho, d2 / rho
        rr = u0 * (v_sat_I[3 * i] - xe[3]) + u1 * (v_sat_I[3 * i + 1] - xe[4]) + u2 * (v_sat_I[3 * i + 2] - xe[5])
        y[i] = rng_m[i] - rho - cb
        y[n + i] = rr_mps[i] - rr - cd
        H[i, IR], H[i, IR + 1], H[i, IR + 2] = -u0, -u1, -u2
        H[i, ICB] = 1.0
        H[n + i, IV], H[n + i, IV + 1], H[n + i, IV + 2] = -u0, -u1, -u2
        H[n + i, ICD] = 1.0
        R[i, i] = sr
        R[n + i, n + i] = sd
    return 2 * n


# ---------------------------------------------------------------------------------------


OK, SUSPECT, ISOLATED = 0, 1, 2
_P3, _V3, _T3 = tuple(range(IR, IR + 3)), tuple(range(IV, IV + 3)), tuple(range(ITH, ITH + 3))
_BG3 = tuple(range(IBG, IBG + 3))
#: per sensor (SENSOR_NAMES order), the estimated error states a recovery inflates: those it
#: observes, and for the star tracker the velocity too (an attitude error the filter did not
#: model has, under thrust, made a velocity error it did not model: dv/dtheta = -C [f]x dt)
#: and the gyro biases (an attitude error that grows is a gyro bias the filter did not model)
FDIR_STATES = (_T3 + _V3 + _BG3, _P3, _V3 + _T3, _P3, _P3, _V3, _P3 + _V3 + (ICB, ICD))
#: sensors that measure the same quantity: when one is accepted while the other is rejected
#: persistently, the filter holds and the rejected one is faulty (radar and laser altimeters)
FDIR_PEERS = ((), (), (), (4,), (3,), (), ())


class Fdir:
    """Fault detection, isolation and recovery of the aiding sensors on the innovation gate.

    Per sensor: a count of consecutive gate rejections. When it reaches ``fdir_persistence``
    (detection), either the filter is inconsistent (its covariance too small for its error)
    or the sensor is faulty:

    - a peer sensor of the same quantity (FDIR_PEERS) accepted in the last
      ``fdir_cross_check_s`` with no rejection since: the filter holds, the sensor is
      isolated;
    - else recovery: covariance inflation of the states the sensor observes (FDIR_STATES),
      by the smallest factor 4^j that makes the last rejected innovation consistent
      (y' S^-1 y <= m), bounded by the largest plausible 1-sigma of those states
      (``fdir_max_*``); the sensor is then suspect. No such factor within the bound: the
      sensor is isolated (excluded).
    - ``fdir_persistence`` rejections again while suspect (the recovery did not bring it
      back): the covariance of those states is set to their plausible bounds (a
      re-initialisation from the sensor: an error that grows, as a gyro bias step does under
      the star tracker, outruns a factor fitted to one innovation), up to
      ``fdir_recoveries`` recoveries in all without an accepted update; then the sensor is
      isolated.

    An isolated sensor's innovations are still computed and tested against the gate without
    being applied; ``fdir_readmit`` consecutive consistent ones re-admit it. Every
    detection, recovery, isolation and re-admission is an event (kind ``fdir``).
    Deterministic: the decisions depend on the innovations only.
    """

    def __init__(self, cfg, names=SENSOR_NAMES):
        self.cfg = cfg
        self.names = tuple(names)
        n = len(self.names)
        self.state = np.zeros(n, dtype=np.int64)
        self.consecutive = np.zeros(n, dtype=np.int64)  # gate rejections in a row
        self.consistent = np.zeros(n, dtype=np.int64)  # consistent innovations in a row, isolated
        self.recoveries = np.zeros(n, dtype=np.int64)  # recoveries since the last accepted update
        self.last_ok_ns = np.full(n, -(2**62), dtype=np.int64)
        self.events = []  # (t_ns, "fdir", detail), drained by the flight software
        a = math.radians(cfg.fdir_max_attitude_deg)
        mx = np.full(N, 0.0)
        mx[IR : IR + 3] = cfg.fdir_max_position_m
        mx[IV : IV + 3] = cfg.fdir_max_velocity_mps
        mx[ITH : ITH + 3] = a
        mx[IBG : IBG + 3] = math.radians(cfg.fdir_max_gyro_bias_dps)
        mx[ICB] = cfg.clock_bias_sigma_s * C_LIGHT
        mx[ICD] = cfg.clock_drift_sigma * C_LIGHT
        self.max_var = mx * mx

    def reset(self) -> None:
        self.state[:] = OK
        self.consecutive[:] = 0
        self.consistent[:] = 0
        self.recoveries[:] = 0
        self.last_ok_ns[:] = -(2**62)
        self.events.clear()

    def usable(self, i: int) -> bool:
        return self.state[i] != ISOLATED

    def _event(self, t_ns: int, i: int, action: str, note: str, **figures) -> None:
        d = {"sensor": self.names[i], "action": action, "t_s": t_ns * 1e-9, "note": note}
        d.update({k: float(v) if isinstance(v, (float, np.floating)) else v for k, v in figures.items()})
        self.events.append((t_ns, "fdir", d))

    def accepted(self, t_ns: int, i: int) -> None:
        self.consecutive[i] = 0
        self.recoveries[i] = 0
        self.last_ok_ns[i] = t_ns
        if self.state[i] == SUSPECT:
            self.state[i] = OK
            self._event(t_ns, i, "recovered", "innovations consistent again after the covariance inflation")

    def rejected(self, t_ns: int, i: int, f: NavFilter, inflation) -> None:
        """A gate rejection of sensor i; ``inflation()`` gives the recovery factor (None: none
        within the bound) from the rejected measurement still in the filter's workspace."""
        self.consecutive[i] += 1
        c = int(self.consecutive[i])
        if c < self.cfg.fdir_persistence:
            return
        self.consecutive[i] = 0
        if self.state[i] == SUSPECT:
            if self.recoveries[i] >= self.cfg.fdir_recoveries:
                self._isolate(t_ns, i, f"still rejected {c} times in a row after {self.recoveries[i]} recoveries")
                return
            k = self.bound_factors(f.P, FDIR_STATES[i])
            self._recover(
                t_ns,
                i,
                f,
                k,
                f"still rejected {c} times in a row after the recovery: covariance of its states set to"
                " their plausible bounds",
            )
            return
        self._event(t_ns, i, "detect", f"rejected by the innovation gate {c} times in a row", rejections=c)
        for j in FDIR_PEERS[i]:
            if (
                self.state[j] == OK
                and self.consecutive[j] == 0
                and t_ns - self.last_ok_ns[j] <= self.cfg.fdir_cross_check_s * 1e9
            ):
                self._isolate(t_ns, i, f"{self.names[j]} of the same quantity is accepted: the filter holds")
                return
        k = inflation()
        if k is None:
            self._isolate(t_ns, i, "no covariance within the plausible bound makes its innovation consistent")
            return
        self.state[i] = SUSPECT
        self.recoveries[i] = 0
        self._recover(
            t_ns, i, f, k, f"covariance of its states inflated up to x {float(np.max(k)):g} (filter inconsistent)"
        )

    def _recover(self, t_ns: int, i: int, f: NavFilter, k, note: str) -> None:
        """A recovery of sensor i: its states' covariance inflated by the factors k, counted, reported."""
        f.inflate(FDIR_STATES[i], k)
        self.recoveries[i] += 1
        self._event(t_ns, i, "inflate", note, inflation=float(np.max(k)), states=[int(x) for x in FDIR_STATES[i]])

    def bound_factors(self, P, states) -> np.ndarray:
        """Per state of ``states``, the factor that takes its variance in P to its plausible bound
        (``fdir_max_*``), at least 1."""
        idx = np.asarray(states, dtype=np.int64)
        return np.maximum(self.max_var[idx] / np.maximum(np.diag(P)[idx], 1e-300), 1.0)

    def _isolate(self, t_ns: int, i: int, why: str) -> None:
        self.state[i] = ISOLATED
        self.consistent[i] = 0
        self._event(t_ns, i, "isolate", why)

    def isolated(self, t_ns: int, i: int, consistent: bool) -> None:
        """The test of an isolated sensor's innovation (not applied)."""
        self.consistent[i] = self.consistent[i] + 1 if consistent else 0
        if self.consistent[i] >= self.cfg.fdir_readmit:
            self.state[i] = OK
            self.consecutive[i] = 0
            self.consistent[i] = 0
            self.last_ok_ns[i] = t_ns
            self._event(t_ns, i, "readmit", f"{self.cfg.fdir_readmit} consistent innovations in a row")

    def inflation(self, P, H, R, y, states, blocks, need: int, thr: float):
        """The smallest level k = 4^j (or the largest bound) with which ``need`` of the row
        ``blocks`` (start, size) of (y, H, R) pass y_b' S_b^-1 y_b <= thr once the covariance of
        ``states`` is inflated: each state by k, or by less where k would take it past its
        plausible bound (``fdir_max_*``); the factors per state, or None when none within the
        bounds."""
        idx = np.asarray(states, dtype=np.int64)
        k_each = self.bound_factors(P, states)  # each state's bound
        k_max = float(np.max(k_each))
        if not k_max > 1.0:
            return None
        ks = []
        k = 4.0
        while k < k_max:
            ks.append(k)
            k *= 4.0
        ks.append(k_max)
        D = np.ones(P.shape[0])
        for k in ks:
            factors = np.minimum(k, k_each)
            D[idx] = np.sqrt(factors)
            Hd = H * D
            S = Hd @ P @ Hd.T + R
            ok = 0
            for a, b in blocks:
                Sb = S[a : a + b, a : a + b]
                yb = y[a : a + b]
                try:
                    d2 = float(yb @ np.linalg.solve(Sb, yb))
                except np.linalg.LinAlgError:
                    continue
                ok += d2 <= thr
            if ok >= need:
                return factors
        return None


class Sensors:
    """Measurement processing for one NavFilter (sensor knowledge from params and samples).

    Parameters
    ----------
    nav_cfg : atlas_gnc.params.Nav
    r_site_M : ndarray (3,)
        Landing-site position in M [m] (the map-tie blend centre and terrain reference).
    """

    NAMES = SENSOR_NAMES

    def __init__(self, nav_cfg, r_site_M: np.ndarray):
        c = self.cfg = nav_cfg
        self.r_site_M = np.asarray(r_site_M, dtype=float)
        self.R_site = float(np.linalg.norm(self.r_site_M))
        self.site_unit = self.r_site_M / self.R_site
        self.radar_pos_B = np.asarray(c.radar_position_b_m, dtype=float)
        self.laser_pos_B = np.asarray(c.laser_position_b_m, dtype=float)
        self.doppler_pos_B = np.asarray(c.doppler_position_b_m, dtype=float)
        self.radar_half_beam = 0.5 * math.radians(c.radar_beamwidth_deg)
        self.cos_inc_max = math.cos(math.radians(c.alt_max_incidence_deg))
        self.crater_thr = max(c.gate_sigma**2, 2.0 + c.gate_sigma * 2.0)
        self.accepted = np.zeros(len(SENSOR_NAMES), dtype=np.int64)
        self.rejected = np.zeros(len(SENSOR_NAMES), dtype=np.int64)
        self.fdir = Fdir(c, SENSOR_NAMES)
        self.last_agl = {}  # altimeter -> its last accepted (epoch ns, body-origin height above terrain [m], sigma)
        self._agl = np.zeros(1)
        self._xk = np.zeros(10)
        self._s2 = np.zeros(32)
        self._keep = np.zeros(32, dtype=np.int64)
        self._act = np.zeros(32, dtype=np.int64)

    def reset(self) -> None:
        self.accepted[:] = 0
        self.rejected[:] = 0
        self.last_agl.clear()
        self.fdir.reset()

    def _update(self, i: int, f: NavFilter, m: int, delay: float) -> bool:
        """The gated update of sensor i with the m rows its model wrote, through the FDIR:
        an isolated sensor's innovation is only tested (and counted as rejected)."""
        fd = self.fdir
        thr = f.threshold(m)
        if not fd.usable(i):
            f.update(m, delay, -1.0)
            fd.isolated(f.t_ns, i, f.innovation_d2() <= thr)
            self.rejected[i] += 1
            return False
        if f.update(m, delay):
            self.accepted[i] += 1
            fd.accepted(f.t_ns, i)
            return True
        self.rejected[i] += 1
        fd.rejected(
            f.t_ns,
            i,
            f,
            lambda: fd.inflation(f.P, f.H[:m], f.R[:m, :m], f.y[:m], FDIR_STATES[i], ((0, m),), 1, float(m)),
        )
        return False

    # ---------------------------------------------------------------------------------
    def star_tracker(self, f: NavFilter, s: StarSample) -> bool:
        if f.epoch(s.t_ns) is None:
            return False
        m = star_model(
            f.mw, f.m_max, s.q_IB, s.sigma_cross_rad, s.sigma_about_rad, s.boresight_B, self.cfg.star_sigma_floor_rad
        )
        return self._update(0, f, m, 0.0)

    def craters(self, f: NavFilter, s: CraterSample) -> bool:
        delay = f.epoch(s.t_ns)
        if delay is None:
            return False
        n = s.los_C.shape[0]
        if n == 0:
            return False
        c = self.cfg
        f.reserve(2 * n)
        if self._s2.shape[0] < n:
            self._s2 = np.zeros(2 * n)
            self._keep = np.zeros(2 * n, dtype=np.int64)
            self._act = np.zeros(2 * n, dtype=np.int64)
        k = crater_model(
            f.mw,
            f.m_max,
            s.t_ns * 1e-9,
            OMEGA_MOON_RADPS,
            delay,
            s.los_C,
            s.r_M,
            s.sigma_rad,
            n,
            s.q_BC,
            s.r_CB_B,
            self.site_unit,
            self.R_site,
            c.map_tie_near_radius_m,
            c.crater_sigma_floor_rad**2,
            c.crater_catalogue_sigma_m,
            f.P,
            self.crater_thr,
            c.crater_max_per_update,
            c.crater_max_outliers,
            self._s2,
            self._keep,
            self._act,
        )
        # the gate's decisions per crater: rejected, those that failed the per-crater gate or
        # were dropped by the image consistency (the false matches, by design ~2 % of the
        # craters); accepted, the consistent ones, of which the first crater_max_per_update
        # are used
        wk = f._wk
        n1, nc, na = int(wk[NWK - 2]), int(wk[NWK - 3]), int(wk[NWK - 4])
        gated = (n - n1) + (nc - na)
        consistent = n - gated
        fd = self.fdir
        if not fd.usable(1):
            fd.isolated(f.t_ns, 1, k > 0)
            self.rejected[1] += n
            return False
        self.rejected[1] += gated
        if k == 0:
            # the whole image rejected: a gate rejection of the sensor (rows of the n craters
            # still in front, not compacted; their noise in s2)
            s2 = np.repeat(self._s2[:n], 2)
            fd.rejected(
                f.t_ns,
                1,
                f,
                lambda: fd.inflation(
                    f.P,
                    f.H[: 2 * n],
                    np.diag(s2),
                    f.y[: 2 * n],
                    FDIR_STATES[1],
                    tuple((2 * j, 2) for j in range(n)),
                    max(1, (n + 1) // 2),
                    self.crater_thr,
                ),
            )
            return False
        # block gate off (already gated per crater)
        ok = f.update(2 * k, 0.0, 1e18)
        if ok:
            self.accepted[1] += consistent
            fd.accepted(f.t_ns, 1)
        else:
            self.rejected[1] += consistent
        return ok

    def vo(self, f: NavFilter, s: VoSample) -> bool:
        if f.epoch(s.t_key_ns) is None:
            return False
        self._xk[:] = f.xe
        if f.epoch(s.t_ns) is None:
            return False
        m = vo_model(
            f.mw,
            f.m_max,
            self._xk,
            s.t_ns * 1e-9,
            s.t_key_ns * 1e-9,
            OMEGA_MOON_RADPS,
            s.u_C,
            s.sigma_rad,
            s.q_BC,
            self.cfg.vo_min_baseline_m,
            self.cfg.vo_sigma_scale,
        )
        if m == 0:
            return False
        return self._update(2, f, m, 0.0)

    def altimeter(self, f: NavFilter, s: AltimeterSample) -> bool:
        delay = f.epoch(s.t_ns)
        if delay is None:
            return False
        laser = s.name == "laser_altimeter"
        c = self.cfg
        m = altimeter_model(
            f.mw,
            f.m_max,
            delay,
            s.range_m,
            s.sigma_m,
            s.boresight_B,
            self.laser_pos_B if laser else self.radar_pos_B,
            0.0 if laser else self.radar_half_beam,
            self.cos_inc_max,
            self.R_site,
            c.alt_sigma_floor_m,
            c.alt_rel_sigma,
            self._agl,
        )
        if m == 0:
            return False
        ok = self._update(4 if laser else 3, f, m, 0.0)
        if ok:  # the foot height takes the heights the filter accepts (not an isolated altimeter's)
            self.last_agl[s.name] = (s.t_ns, float(self._agl[0]), s.sigma_m)
        return ok

    def doppler(self, f: NavFilter, s: DopplerSample) -> bool:
        delay = f.epoch(s.t_ns)
        if delay is None:
            return False
        f.reserve(s.beam_valid.shape[0])
        m = doppler_model(
            f.mw,
            f.m_max,
            f.omega_B,
            OMEGA_MOON_RADPS,
            s.v_beam_mps,
            s.beam_valid,
            s.beam_dir_B,
            s.sigma_mps,
            self.doppler_pos_B,
            self.cfg.doppler_sigma_floor_mps,
        )
        if m == 0:
            return False  # no valid beam
        return self._update(5, f, m, delay)

    def lcns(self, f: NavFilter, s: LcnsSample) -> bool:
        """Pseudoranges and range rates with the receiver clock bias and drift states."""
        delay = f.epoch(s.t_ns)
        if delay is None:
            return False
        n = s.range_m.shape[0]
        if n < 1:
            return False
        f.reserve(2 * n)
        m = lcns_model(
            f.mw,
            f.m_max,
            f.x[XCLK : XCLK + 2],
            s.range_m,
            s.range_rate_mps,
            s.r_sat_I_m,
            s.v_sat_I_mps,
            n,
            s.sigma_range_m,
            s.sigma_range_rate_mps,
            self.cfg.lcns_ephemeris_sigma_m,
        )
        return self._update(6, f, m, delay)
