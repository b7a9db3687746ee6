"""Relative navigation: opportunistic features tracked between key-frames, two-point VO.

Processing chain modelled:

- at a new key-frame, ``n_features`` features are spread uniformly over the image and
  back-projected onto the terrain (local sphere); they are anonymous surface points, not
  catalogued, so they carry no absolute information;
- at every camera epoch the features of the current key-frame are re-projected from the
  true pose; a feature is lost when it leaves the image, turns beyond max_emission, or at
  random with loss_probability per frame (tracker failures); its pixel position is
  measured with pixel_sigma_px noise;
- with fewer than min_features left the track is lost: tracking_lost, no measurement,
  and a new key-frame starts here;
- key-frame policy: when the parallax (baseline / mean feature depth) reaches
  min_parallax, the pair (key-frame, current image) gives a measurement and the current
  image becomes the next key-frame (tracked features kept, new ones added); a key-frame
  older than max_keyframe_age without enough parallax is replaced (hover, slow motion);
- two-point VO with known rotation (gyro-propagated, here the true relative rotation plus
  an optional error): with x1, x2 the unit bearings in the two frames and R = C_C2C1,
  the translation t (in C2) satisfies t . (R x1 x x2) = 0 for each feature; two features
  fix the direction, more are solved by weighted least squares (smallest right singular
  vector), sign from positive depths. The reported sigma is the first-order covariance
  of that solution given the pixel noise.

Output: the unit direction of motion of the camera from the previous key-frame to the
current one, in C of the current one (scale-free). REFERENCE.md: sigma_v ~ sigma_px h /
(f_px dt), i.e. a direction error ~ sigma_px / f_px x depth / baseline.
Limitations: flat features (no relief), no outlier rejection stage, true rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.geometry import Pose, focal_px, mount_dcm, pixel_rays, ray_sphere
from atlas_sen.params import RelNavParams
from atlas_core.frames import dcm, dcm_to_quat, quat_from_rotvec


@dataclass
class VoResult:
    valid: bool
    tracking_lost: bool
    t_prev_key_ns: int
    u_motion_C: np.ndarray  # (3,) unit translation direction, in C of the current key-frame
    sigma_rad: float
    n_features: int
    u_true_C: np.ndarray = None  # truth, for tests and analysis


class _KeyFrame:
    __slots__ = ("t_ns", "r_C_M", "C_MC", "P_M", "x_C")

    def __init__(self, t_ns, r_C_M, C_MC, P_M, x_C):
        self.t_ns, self.r_C_M, self.C_MC, self.P_M, self.x_C = t_ns, r_C_M, C_MC, P_M, x_C


@kernel
def solve_translation(x1, x2, R21, sig_ang, t_out):
    """Translation direction t (unit, in C2) from the epipolar constraints t . (y1 x x2) = 0,
    y1 = R21 x1, weighted by the residual variance of each feature (bearing noise sig_ang
    [rad]); writes t_out and returns the 1-sigma direction error [rad] per axis."""
    n = x1.shape[0]
    y1 = np.empty((n, 3))
    a = np.empty((n, 3))
    for i in range(n):
        for r in range(3):
            y1[i, r] = R21[r, 0] * x1[i, 0] + R21[r, 1] * x1[i, 1] + R21[r, 2] * x1[i, 2]
        a[i, 0] = y1[i, 1] * x2[i, 2] - y1[i, 2] * x2[i, 1]
        a[i, 1] = y1[i, 2] * x2[i, 0] - y1[i, 0] * x2[i, 2]
        a[i, 2] = y1[i, 0] * x2[i, 1] - y1[i, 1] * x2[i, 0]
    _, _, vt = np.linalg.svd(a, full_matrices=False)
    t0, t1, t2 = vt[2, 0], vt[2, 1], vt[2, 2]
    # residual variance per feature: r = t . (y1 x x2); d r / d x2 = t x y1, d r / d y1 = x2 x t
    aw = np.empty((n, 3))
    for i in range(n):
        g20 = t1 * y1[i, 2] - t2 * y1[i, 1]
        g21 = t2 * y1[i, 0] - t0 * y1[i, 2]
        g22 = t0 * y1[i, 1] - t1 * y1[i, 0]
        g10 = x2[i, 1] * t2 - x2[i, 2] * t1
        g11 = x2[i, 2] * t0 - x2[i, 0] * t2
        g12 = x2[i, 0] * t1 - x2[i, 1] * t0
        p2 = g20 * x2[i, 0] + g21 * x2[i, 1] + g22 * x2[i, 2]
        p1 = g10 * y1[i, 0] + g11 * y1[i, 1] + g12 * y1[i, 2]
        g20, g21, g22 = g20 - p2 * x2[i, 0], g21 - p2 * x2[i, 1], g22 - p2 * x2[i, 2]
        g10, g11, g12 = g10 - p1 * y1[i, 0], g11 - p1 * y1[i, 1], g12 - p1 * y1[i, 2]
        var = sig_ang**2 * (g10 * g10 + g11 * g11 + g12 * g12 + g20 * g20 + g21 * g21 + g22 * g22) + 1e-30
        w = 1.0 / math.sqrt(var)
        for c in range(3):
            aw[i, c] = a[i, c] * w
    _, _, vt = np.linalg.svd(aw, full_matrices=False)
    t0, t1, t2 = vt[2, 0], vt[2, 1], vt[2, 2]
    lam = 0.0
    for i in range(n):
        c0 = t1 * x2[i, 2] - t2 * x2[i, 1]
        c1 = t2 * x2[i, 0] - t0 * x2[i, 2]
        c2 = t0 * x2[i, 1] - t1 * x2[i, 0]
        lam += c0 * a[i, 0] + c1 * a[i, 1] + c2 * a[i, 2]
    s = -1.0 if lam < 0.0 else 1.0
    t_out[0], t_out[1], t_out[2] = s * t0, s * t1, s * t2
    # information about the two directions orthogonal to t: J = e (aw' aw) e'
    M = aw.T @ aw
    e = vt[:2]
    J = e @ M @ e.T
    cov = np.linalg.inv(J)
    return math.sqrt(0.5 * (cov[0, 0] + cov[1, 1]))


@kernel
def observe_to(p_C, rng_m, dot_rel_P, R, cfg, w, ok, x):
    """Image test and noisy bearings of n points seen from a camera (``RelNavModel._observe``).

    p_C (n, 3): points relative to the camera in C [m]; rng_m (n,): their ranges [m];
    dot_rel_P (n,): (point - camera) . point in M [m^2]; R: terrain radius [m];
    cfg = [N, f, cos max emission, pixel sigma]; w (n, 2) standard normal draws. ok[i]: in
    front, inside the image, emission below the maximum; x[i]: unit ray in C of the pixel
    position plus sigma w[i].
    """
    N, f, cos_emax, sig_px = cfg[0], cfg[1], cfg[2], cfg[3]
    c = 0.5 * N
    for i in range(p_C.shape[0]):
        z = p_C[i, 2]
        cos_e = -dot_rel_P[i] / (rng_m[i] * R)
        u = c + f * p_C[i, 0] / z
        v = c + f * p_C[i, 1] / z
        ok[i] = z > 0 and u >= 0 and u < N and v >= 0 and v < N and cos_e >= cos_emax
        x0 = (u + w[i, 0] * sig_px - c) / f
        x1 = (v + w[i, 1] * sig_px - c) / f
        nrm = math.sqrt(x0 * x0 + x1 * x1 + 1.0)
        x[i, 0], x[i, 1], x[i, 2] = x0 / nrm, x1 / nrm, 1.0 / nrm


class RelNavModel:
    def __init__(self, p: RelNavParams, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        self.C_BC = mount_dcm(p.boresight_b, p.right_b)
        self.q_BC = dcm_to_quat(self.C_BC)
        self.r_CB_B = np.asarray(p.position_b_m, dtype=float)
        self.N = int(p.resolution_px)
        self.f = focal_px(p.fov_deg, self.N)
        self.sig_ang = p.pixel_sigma_px / self.f
        self.cos_emax = math.cos(math.radians(p.max_emission_deg))
        self._cfg = np.array([float(self.N), self.f, self.cos_emax, p.pixel_sigma_px])
        self.reset()

    def reset(self) -> None:
        self.key: _KeyFrame | None = None

    # --------------------------------------------------------------- helpers
    def _observe(self, P_M, r_C, C_MC, R):
        """Visible mask and noisy unit bearings (n, 3) in C of points P_M from the camera.

        The products of points and frames stay numpy (their summation order is numpy's);
        the image test and the noisy rays are the kernel ``observe_to``.
        """
        rel = P_M - r_C
        p_C = rel @ C_MC
        rng_m = np.sqrt(np.einsum("ij,ij->i", rel, rel))
        dot = np.einsum("ij,ij->i", rel, P_M)
        w = self.rng.standard_normal((P_M.shape[0], 2))
        ok, x = np.empty(P_M.shape[0], dtype=np.bool_), np.empty((P_M.shape[0], 3))
        observe_to(p_C, rng_m, dot, R, self._cfg, w, ok, x)
        return ok, x

    def _new_features(self, n, r_C, C_MC, R):
        uv = self.rng.random((n, 2)) * self.N
        rays_M = pixel_rays(self.N, self.f, uv) @ C_MC.T
        d = ray_sphere(r_C, rays_M, R)
        P = r_C + d[:, None] * rays_M
        hit = np.isfinite(d)
        P = P[hit]
        if P.shape[0] == 0:
            return P, np.zeros((0, 3))
        ok, x = self._observe(P, r_C, C_MC, R)
        return P[ok], x[ok]

    def _start_key(self, t_ns, r_C, C_MC, R, P_keep=None, x_keep=None):
        n_keep = 0 if P_keep is None else P_keep.shape[0]
        P_new, x_new = self._new_features(max(0, self.p.n_features - n_keep), r_C, C_MC, R)
        if n_keep:
            P_new, x_new = np.vstack([P_keep, P_new]), np.vstack([x_keep, x_new])
        self.key = _KeyFrame(t_ns, r_C.copy(), C_MC.copy(), P_new, x_new)

    def solve(self, x1: np.ndarray, x2: np.ndarray, R21: np.ndarray):
        """Two-point (n-point) translation direction with known rotation (kernel ``solve_translation``).

        Parameters
        ----------
        x1, x2 : (n, 3) unit bearings of the same points in frames C1 and C2
        R21 : (3, 3) rotation C_C2C1

        Returns
        -------
        (t (3,) unit direction of C2's origin from C1's, in C2; sigma [rad] per axis)
        """
        t = np.empty(3)
        sigma = solve_translation(
            np.ascontiguousarray(x1, dtype=float),
            np.ascontiguousarray(x2, dtype=float),
            np.ascontiguousarray(R21, dtype=float),
            self.sig_ang,
            t,
        )
        return t, float(sigma)

    # ---------------------------------------------------------------- update
    def measure(self, pose: Pose, t_ns: int) -> VoResult:
        p = self.p
        r_C = pose.r_BM_M + pose.C_MB @ self.r_CB_B
        C_MC = pose.C_MB @ self.C_BC
        R = pose.terrain_radius_m
        zero = np.zeros(3)
        if not (p.min_altitude_m <= pose.altitude_m <= p.max_altitude_m):
            lost = self.key is not None
            self.key = None
            return VoResult(False, lost, t_ns, zero, 0.0, 0)
        key = self.key
        if key is None:
            self._start_key(t_ns, r_C, C_MC, R)
            return VoResult(False, False, t_ns, zero, 0.0, int(self.key.P_M.shape[0]))
        ok, x2 = self._observe(key.P_M, r_C, C_MC, R)
        ok &= self.rng.random(ok.size) >= p.loss_probability
        n = int(ok.sum())
        if n < p.min_features:
            t_prev = key.t_ns
            self._start_key(t_ns, r_C, C_MC, R)
            return VoResult(False, True, t_prev, zero, 0.0, n)
        key.P_M, key.x_C, x2 = key.P_M[ok], key.x_C[ok], x2[ok]
        base = r_C - key.r_C_M
        depth = float(np.mean(np.linalg.norm(key.P_M - key.r_C_M, axis=1)))
        parallax = float(np.linalg.norm(base)) / depth
        if parallax < math.radians(p.min_parallax_deg):
            t_prev = key.t_ns
            if (t_ns - key.t_ns) * 1e-9 >= p.max_keyframe_age_s:
                self._start_key(t_ns, r_C, C_MC, R, key.P_M, x2)
            return VoResult(False, False, t_prev, zero, 0.0, n)
        R21 = C_MC.T @ key.C_MC
        if p.rotation_sigma_deg > 0.0:
            R21 = dcm(quat_from_rotvec(math.radians(p.rotation_sigma_deg) * self.rng.standard_normal(3))) @ R21
        u, sigma = self.solve(key.x_C, x2, R21)
        u_true = C_MC.T @ base
        u_true /= np.linalg.norm(u_true)
        t_prev = key.t_ns
        self._start_key(t_ns, r_C, C_MC, R, key.P_M, x2)
        return VoResult(True, False, t_prev, u, sigma, n, u_true)
