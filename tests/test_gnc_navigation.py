"""Navigation filter: Jacobians against finite differences, NEES consistency on a simulated arc."""

import copy
import dataclasses
import math

import numpy as np
import pytest

from atlas_core.frames import C_IM, dcm, qmul, qnormalize, quat_from_rotvec, rotvec_from_quat, qconj, dcm_to_quat
from atlas_core.gravity import low_degree_I as gravity_I
from atlas_gnc.measurements import Sensors
from atlas_gnc.navigation import IR, IV, N, NX, NavFilter, initial_covariance, inject
from atlas_gnc.params import Nav
from atlas_gnc.samples import AltimeterSample, CraterSample, DopplerSample, LcnsSample, StarSample

R_MOON = 1737.4e3
SITE_M = np.array([R_MOON, 0.0, 0.0])


class Capture(NavFilter):
    """A filter whose update records the (y, H, R) the measurement model wrote instead of correcting."""

    def update(self, m, delay_s=0.0, thr=None):
        H = self.H[:m].copy()
        H[:, IV : IV + 3] -= delay_s * H[:, IR : IR + 3]
        self.last = (self.y[:m].copy(), H, self.R[:m, :m].copy())
        return True


def _filter(cls=Capture, nav=None):
    nav = nav or Nav()
    r = (R_MOON + 5000.0) * np.array([math.cos(0.01), math.sin(0.01), 0.0])
    v = np.array([-20.0, 300.0, 5.0])
    # thrust axis up-ish and tilted, camera (-z_B) roughly down
    x = r / np.linalg.norm(r)
    y = np.array([0.0, 0.0, 1.0])
    z = np.cross(x, y)
    q = dcm_to_quat(np.column_stack([x, y, z]))
    q = qmul(q, quat_from_rotvec(np.radians([3.0, 20.0, -5.0])))
    f = cls(nav, r, v, q, np.ones(N), 0, 0.125)
    f.omega_B[:] = np.radians([0.5, -0.3, 0.2])
    return f


def _perturbed(f, dx):
    g = copy.deepcopy(f)
    d = np.zeros(N)
    d[: dx.shape[0]] = dx
    inject(g.x, g.corr, d, np.zeros(8))
    return g


def _calls(f0):
    """Measurement calls with data fixed from the base filter f0 (the 'truth')."""
    q_meas = qmul(f0.q, quat_from_rotvec(np.array([1e-4, -2e-4, 3e-4])))
    rng = np.random.default_rng(3)
    r_M = C_IM(0.0).T @ f0.r
    up = r_M / np.linalg.norm(r_M)
    pts = []
    for _ in range(6):
        p = R_MOON * up + rng.normal(0, 2000.0, 3)
        pts.append(R_MOON * p / np.linalg.norm(p))
    pts = np.array(pts)
    q_BC = dcm_to_quat(np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
    r_CB = np.array([1.5, 0.0, -1.2])
    C_BI, C_CB = dcm(f0.q).T, dcm(q_BC).T
    los = []
    for p in pts:
        rho = C_CB @ (C_BI @ (C_IM(0.0) @ p - f0.r) - r_CB) + 0.2
        los.append(rho / np.linalg.norm(rho))
    los = np.array(los).ravel()
    beams = np.array([[-0.94, 0.34, 0.0], [-0.94, -0.17, 0.29], [-0.94, -0.17, -0.29]]).ravel()
    sats_r = np.array([[5e6, 3e6, 4e6], [-2e6, 6e6, 1e6], [4e6, -1e6, 7e6]]).ravel()
    sats_v = np.array([[100.0, 200, 0], [0, 100, 300], [50, 0, 100]]).ravel()
    star = StarSample(0, q_meas, 1e-5, 5e-5, np.array([0.7071, 0.0, 0.7071]))
    dop = DopplerSample(0, np.array([1.0, 2.0, 3.0]), np.array([True, True, True]), beams, 0.03)
    laser = AltimeterSample(0, "laser_altimeter", 6000.0, 1.0, np.array([-1.0, 0.0, 0.0]))
    radar = AltimeterSample(0, "radar_altimeter", 6000.0, 1.0, np.array([-0.7071, 0.0, -0.7071]))
    lcns = LcnsSample(0, np.array([1e7, 1.1e7, 1.2e7]), np.array([10.0, -20.0, 5.0]), sats_r, sats_v, 5.0, 0.01)
    craters = CraterSample(0, los.reshape(-1, 3), pts, np.full(6, 1e-4), q_BC, r_CB)
    return {
        "star": lambda s, f: s.star_tracker(f, star),
        "doppler": lambda s, f: s.doppler(f, dop),
        "laser": lambda s, f: s.altimeter(f, laser),
        "radar": lambda s, f: s.altimeter(f, radar),
        "lcns": lambda s, f: s.lcns(f, lcns),
        "craters": lambda s, f: s.craters(f, craters),
    }


NAMES = ("star", "doppler", "laser", "radar", "lcns", "craters")


@pytest.mark.parametrize("name", NAMES)
def test_measurement_jacobian_matches_finite_difference(name):
    f = _filter()
    s = Sensors(f.cfg, SITE_M)
    call = _calls(f)[name]
    assert call(s, f)
    y0, H, _ = f.last
    for k in list(range(0, 9)):
        h = 1.0 if k < 3 else (0.01 if k < 6 else 1e-5)
        dx = np.zeros(NX)
        dx[k] = h
        g = _perturbed(f, dx)
        assert call(s, g)
        y1 = g.last[0]
        num = (y0 - y1) / h
        ana = H[:, k]
        # tolerance: relative to the column, plus a floor relative to the whole block
        blk = np.abs(H[:, 3 * (k // 3) : 3 * (k // 3) + 3]).max()
        scale = max(np.abs(ana).max(), np.abs(num).max())
        assert np.allclose(num, ana, atol=2e-3 * scale + 1e-5 * blk + 1e-12), (name, k, num, ana)


def _simulate_nees(seed, t_end=120.0):
    """Truth arc with constant body rate and specific force; IMU + star tracker + craters."""
    rng = np.random.default_rng(seed)
    nav = dataclasses.replace(Nav(), map_tie_near_sigma_m=1.0, map_tie_far_sigma_m=1.0)
    n = nav.noise
    dt = 0.125
    f_true = _filter(NavFilter, nav)
    r, v, q = f_true.r.copy(), f_true.v.copy(), f_true.q.copy()
    w_B = np.radians([0.2, -0.1, 0.15])
    fB = np.array([2.0, 0.1, -0.05])
    sp, sv, sa = 50.0, 0.2, math.radians(0.05)
    bg = np.radians(n.gyro_bias_deg_hr) / 3600.0 * rng.standard_normal(3)
    ba = n.accel_bias_mg * 9.80665e-3 * rng.standard_normal(3)
    P0 = initial_covariance(nav, sp, sv, sa)
    f = NavFilter(
        nav,
        r + sp * rng.standard_normal(3),
        v + sv * rng.standard_normal(3),
        qmul(q, quat_from_rotvec(sa * rng.standard_normal(3))),
        P0,
        0,
        dt,
    )
    tie = rng.standard_normal(3) * 1.0
    s = Sensors(nav, SITE_M)
    q_BC = dcm_to_quat(np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
    arw = math.radians(n.gyro_arw_deg_rthr) / 60.0
    nees = []
    t = 0.0
    k = 0
    while t < t_end - 1e-9:
        # truth over one step: 10 RK2 sub-steps
        h = dt / 10
        for _ in range(10):
            a1 = dcm(q) @ fB + gravity_I(r, t)
            q_half = qmul(q, quat_from_rotvec(w_B * h / 2))
            rm = r + v * h / 2
            vm = v + a1 * h / 2
            a2 = dcm(q_half) @ fB + gravity_I(rm, t + h / 2)
            r = r + vm * h
            v = v + a2 * h
            q = qnormalize(qmul(q, quat_from_rotvec(w_B * h)))
            t += h
        k += 1
        t_ns = k * 125_000_000
        dth = w_B * dt + bg * dt + arw * math.sqrt(dt) * rng.standard_normal(3)
        dvm = fB * dt + ba * dt + n.accel_vrw_mps_rs * math.sqrt(dt) * rng.standard_normal(3)
        f.propagate(dth, dvm, dt, t_ns)
        if k % 4 == 0:
            qm = qmul(q, quat_from_rotvec(2e-5 * rng.standard_normal(3)))
            s.star_tracker(f, StarSample(t_ns, qm, 2e-5, 2e-5, np.array([0.7071, 0.0, 0.7071])))
        if k % 8 == 0:
            r_M = C_IM(t).T @ r
            up = r_M / np.linalg.norm(r_M)
            C_BI, C_CB = dcm(q).T, dcm(q_BC).T
            pts, los = [], []
            for _ in range(8):
                p = R_MOON * up + rng.normal(0.0, 1500.0, 3)
                p = R_MOON * p / np.linalg.norm(p)
                rho = C_CB @ (C_BI @ (C_IM(t) @ p - r))
                l = rho / np.linalg.norm(rho)
                l = l + 1e-4 * rng.standard_normal(3)
                pts.append(p + tie)
                los.append(l / np.linalg.norm(l))
            s.craters(f, CraterSample(t_ns, np.array(los), np.array(pts), np.full(8, 1e-4), q_BC, np.zeros(3)))
        e = np.concatenate([r - f.r, v - f.v, rotvec_from_quat(qmul(qconj(f.q), q))])
        Pk = f.P[:9, :9]
        nees.append(float(e @ np.linalg.solve(Pk, e)))
    return np.array(nees)


@pytest.mark.slow
def test_filter_nees_is_consistent():
    # GIVEN 8 independent runs WHEN the filter fuses IMU, star tracker and craters
    runs = np.array([_simulate_nees(s) for s in range(8)])
    mean = runs.mean(axis=0)
    # THEN the mean NEES (9 dof) stays inside a two-sided chi-square band most of the time
    lo, hi = 9.0 * 0.45, 9.0 * 1.9
    frac = np.mean((mean[40:] > lo) & (mean[40:] < hi))
    assert frac > 0.9, (frac, mean[40::40])
