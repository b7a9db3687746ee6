"""Crater-based absolute navigation: detected and matched craters as camera bearings.

Processing chain modelled (Altair OpNav; Hamel et al. 2025):

1. the catalogue craters around the sub-vehicle point (a spherical cap that covers the
   image footprint) whose apparent size can be resolved are projected through a pinhole
   camera from the true pose;
2. a crater is detectable when it is in front of the camera and inside the image, faces
   the camera with an emission angle below max_emission, and its apparent minor axis
   (D f cos(emission) / range) lies between min_diameter_px and max_diameter_px;
3. each detectable crater is detected with detection_probability; the max_craters with the
   largest apparent size are kept;
4. its centroid is measured with a pixel noise sigma = sqrt(s0^2 + (k D_px)^2) (rim-fit
   noise plus a part that grows with the apparent size), so the ground error of a bearing
   scales with the ground sample distance (GSD = range / f_px);
5. it is matched to a catalogue entry: the true crater's catalogue position (true centre +
   catalogue error + map tie), or, with false_match_probability, another crater of the
   same image (a false match, flagged for analysis only).

The projection and the tests of steps 1-2 are the kernel ``detectable``, over the
catalogue tiles of a cached window that reach the footprint; steps 3-5 are the kernels
``select_detected`` and ``crater_bearings``, on draws taken in numpy (their numbers vary
with the candidates) between them.

Outputs are unit line-of-sight vectors in the camera frame C and catalogue positions in M.
Valid between min_altitude and max_altitude and with at least min_craters matches.
Limitations: no illumination or shadow model, ellipse fitting reduced to its centroid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_sen.crater_catalogue import CraterCatalogue, tile_may_reach
from atlas_core.jit import kernel
from atlas_sen.geometry import Pose, focal_px, mount_dcm, mount_pose_M, ray_sphere_1
from atlas_sen.params import AbsNavParams
from atlas_core.frames import dcm_to_quat

_NONE = np.zeros(0)  # no draws
_NONE_I = np.zeros(0, dtype=np.int64)


@dataclass
class CraterFix:
    valid: bool
    los_C: np.ndarray  # (n, 3) measured unit lines of sight in C
    r_catalogue_M_m: np.ndarray  # (n, 3) matched catalogue positions in M
    sigma_rad: np.ndarray  # (n,) 1-sigma bearing noise
    false_match: np.ndarray  # (n,) bool
    gsd_m: float  # ground sample distance at the image centre [m/px]
    # truth, for tests and analysis
    r_true_M_m: np.ndarray = None
    uv_true_px: np.ndarray = None


@kernel
def footprint(r_C, C_MC, edge_C, R, out):
    """Footprint of the camera at r_C (M, |r_C| > R) with attitude C_MC on the sphere R:
    out = [cap: largest central angle [rad] from the sub-camera point to the ground seen
    along the boundary rays edge_C (n, 3) in C (the horizon if one misses), r_max: their
    largest range [m], d_bore: boresight range [m] or nan]. False when nothing is seen."""
    rn = math.sqrt(r_C[0] * r_C[0] + r_C[1] * r_C[1] + r_C[2] * r_C[2])
    d_bore = ray_sphere_1(r_C[0], r_C[1], r_C[2], C_MC[0, 2], C_MC[1, 2], C_MC[2, 2], R)
    cap = 0.0
    r_max = 0.0
    n_miss = 0
    for k in range(edge_C.shape[0]):
        e0 = C_MC[0, 0] * edge_C[k, 0] + C_MC[0, 1] * edge_C[k, 1] + C_MC[0, 2] * edge_C[k, 2]
        e1 = C_MC[1, 0] * edge_C[k, 0] + C_MC[1, 1] * edge_C[k, 1] + C_MC[1, 2] * edge_C[k, 2]
        e2 = C_MC[2, 0] * edge_C[k, 0] + C_MC[2, 1] * edge_C[k, 1] + C_MC[2, 2] * edge_C[k, 2]
        d = ray_sphere_1(r_C[0], r_C[1], r_C[2], e0, e1, e2, R)
        if not math.isfinite(d):
            n_miss += 1
            continue
        gu = ((r_C[0] + d * e0) * r_C[0] + (r_C[1] + d * e1) * r_C[1] + (r_C[2] + d * e2) * r_C[2]) / rn
        cap = max(cap, math.acos(max(-1.0, min(1.0, gu / R))))
        r_max = max(r_max, d)
    if n_miss == edge_C.shape[0] and not math.isfinite(d_bore):
        return False
    if n_miss > 0:
        cap = math.acos(R / rn)
        r_max = math.sqrt(rn * rn - R * R)
    out[0], out[1], out[2] = cap, r_max, d_bore
    return True


@kernel
def detectable(pool_r, pool_D, starts, counts, centres, radii, tiles, up, cap, r_C, C_MC, cfg, idx, u, v, dpx):
    """Catalogue craters that the camera at r_C (M) with attitude C_MC can detect.

    Scans the craters of the window ``tiles`` (ids into the catalogue's tile arrays) whose
    tile may reach the footprint cap (centre ``up``, radius ``cap`` [rad]); a crater is
    detectable when D >= d_min, it is in front and inside the image, its emission angle is
    below the maximum (cos >= cos_emax), and its apparent minor axis lies in [min_px,
    max_px]. cfg = [R, N, f, d_min, cos_emax, min_px, max_px]. Writes the pool indices (in
    window order), pixel coordinates and apparent diameters to idx, u, v, dpx; returns
    their number.
    """
    R, N, f, d_min, cos_emax, min_px, max_px = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4], cfg[5], cfg[6]
    c = 0.5 * N / f
    m = 0
    for t in tiles:
        if not tile_may_reach(centres, radii, t, up, cap):
            continue
        for i in range(starts[t], starts[t] + counts[t]):
            if pool_D[i] < d_min:
                continue
            q0, q1, q2 = pool_r[i, 0] - r_C[0], pool_r[i, 1] - r_C[1], pool_r[i, 2] - r_C[2]
            x = q0 * C_MC[0, 0] + q1 * C_MC[1, 0] + q2 * C_MC[2, 0]
            y = q0 * C_MC[0, 1] + q1 * C_MC[1, 1] + q2 * C_MC[2, 1]
            z = q0 * C_MC[0, 2] + q1 * C_MC[1, 2] + q2 * C_MC[2, 2]
            if not max(abs(x), abs(y)) < c * z:
                continue
            rng_m = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            cos_e = -(q0 * pool_r[i, 0] + q1 * pool_r[i, 1] + q2 * pool_r[i, 2]) / (rng_m * R)
            dp = pool_D[i] * f / rng_m
            if cos_e >= cos_emax and dp * cos_e >= min_px and dp <= max_px:
                idx[m] = i
                u[m] = 0.5 * N + f * x / z
                v[m] = 0.5 * N + f * y / z
                dpx[m] = dp
                m += 1
    return m


@kernel
def select_detected(u_det, p_det, dpx, m, max_n, keep):
    """Step 3: keep[:n] = the candidates i < m detected (u_det[i] < p_det), reduced to the
    max_n with the largest apparent diameter dpx (ties: the earlier), in ascending order;
    returns n."""
    n = 0
    for i in range(m):
        if u_det[i] < p_det:
            keep[n] = i
            n += 1
    if n > max_n:
        neg = np.empty(n)
        for j in range(n):
            neg[j] = -dpx[keep[j]]
        order = np.argsort(neg, kind="mergesort")
        chosen = np.empty(max_n, dtype=np.int64)
        for j in range(max_n):
            chosen[j] = keep[order[j]]
        chosen.sort()
        keep[:max_n] = chosen
        n = max_n
    return n


@kernel
def crater_bearings(
    keep, first, u, v, dpx, cfg, w, fm_u, other, pool_r, pool_cat, los, sig_rad, cat, false, r_true, uv
):
    """Steps 4-5 for the n = los.shape[0] kept candidates keep[:n] (pool indices first[keep]).

    Centroid sigma sqrt(s0^2 + (k D_px)^2) [px], noisy centroid u + sigma w[:, 0], v + sigma
    w[:, 1], unit line of sight in C; catalogue position, replaced where fm_u < p_false (when
    fm_u holds n draws) by that of crater other (+1 at or above its own index) of the image.
    cfg = [s0^2, k, N / 2, f, p_false]. Writes los (n, 3), sig_rad (n,), cat (n, 3), false (n,),
    r_true (n, 3) and uv (n, 2) (true pixel coordinates).
    """
    s0sq, k, c, f, p_false = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4]
    n = los.shape[0]
    for j in range(n):
        i = keep[j]
        a = k * dpx[i]
        sig = math.sqrt(s0sq + a * a)
        x = (u[i] + sig * w[j, 0] - c) / f
        y = (v[i] + sig * w[j, 1] - c) / f
        nrm = math.sqrt(x * x + y * y + 1.0)
        los[j, 0], los[j, 1], los[j, 2] = x / nrm, y / nrm, 1.0 / nrm
        sig_rad[j] = sig / f
        q = first[i]
        for a3 in range(3):
            cat[j, a3] = pool_cat[q, a3]
            r_true[j, a3] = pool_r[q, a3]
        uv[j, 0], uv[j, 1] = u[i], v[i]
        false[j] = False
    if fm_u.shape[0] == n:
        for j in range(n):
            if fm_u[j] < p_false:
                o = other[j] + (1 if other[j] >= j else 0)
                q = first[keep[o]]
                for a3 in range(3):
                    cat[j, a3] = pool_cat[q, a3]
                false[j] = True


class AbsNavModel:
    def __init__(self, p: AbsNavParams, rng: np.random.Generator, catalogue: CraterCatalogue):
        self.p = p
        self.rng = rng
        self.cat = catalogue
        self.C_BC = mount_dcm(p.boresight_b, p.right_b)
        self.q_BC = dcm_to_quat(self.C_BC)
        self.r_CB_B = np.asarray(p.position_b_m, dtype=float)
        self.N = int(p.resolution_px)
        self.f = focal_px(p.fov_deg, self.N)
        self.cos_emax = math.cos(math.radians(p.max_emission_deg))
        # boundary rays (corners and edge midpoints) in C, for the footprint cap
        c = 0.5 * self.N / self.f
        pts = [(-c, -c), (c, -c), (c, c), (-c, c), (0, -c), (c, 0), (0, c), (-c, 0)]
        rays = np.array([[x, y, 1.0] for x, y in pts])
        self._edge_C = rays / np.linalg.norm(rays, axis=1)[:, None]
        self._win = None
        self._buf = None  # work buffers of the projection kernel
        self._fp = np.zeros(3)
        self._cfg = np.array([0.0, self.N, self.f, 0.0, self.cos_emax, p.min_diameter_px, p.max_diameter_px])
        self._cfg_bearings = np.array(
            [p.centroid_sigma_px**2, p.centroid_sigma_frac, 0.5 * self.N, self.f, p.false_match_probability]
        )

    def _invalid(self, gsd=0.0) -> CraterFix:
        z3 = np.zeros((0, 3))
        return CraterFix(False, z3, z3, np.zeros(0), np.zeros(0, dtype=bool), gsd, z3, np.zeros((0, 2)))

    def _window(self, up: np.ndarray, cap: float, d_min: float, d_max: float) -> np.ndarray:
        """Ids of the catalogue tiles for a cap and diameter range, from a padded cached window.

        The window (cap x 1.4 + margin, diameters / 1.4 .. x 1.4) is re-queried only when
        the request leaves it; it is lazy: a tile's craters are drawn when this footprint
        first reaches it (``generate_reachable``), and the work buffers of the projection
        kernel follow the window's crater count.
        """
        w = self._win
        fresh = True
        if w is not None:
            c0, cap0, dmin0, dmax0, tiles = w
            ang = math.acos(max(-1.0, min(1.0, float(up @ c0))))
            fresh = not (ang + cap <= cap0 and d_min >= dmin0 and d_max <= dmax0)
        if fresh:
            cap0 = 1.4 * cap + 2.0e-4
            dmin0, dmax0 = d_min / 1.4, d_max * 1.4
            tiles = self.cat.window(up, cap0, dmin0, dmax0, lazy=True)
            self._win = (up.copy(), cap0, dmin0, dmax0, tiles)
        if (self.cat.generate_reachable(tiles, up, cap, d_min) or fresh) and tiles.size:
            n = int(self.cat.tile_count[tiles].sum())
            if self._buf is None or self._buf[0].size < n:
                self._buf = (np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n))
                self._keep = np.empty(n, dtype=np.int64)
        return tiles

    def camera_pose(self, pose: Pose):
        """(r_CM_M_m (3,), C_MC (3x3)) of the camera."""
        return mount_pose_M(pose, self.r_CB_B, self.C_BC)

    def measure(self, pose: Pose) -> CraterFix:
        p = self.p
        if not (p.min_altitude_m <= pose.altitude_m <= p.max_altitude_m):
            return self._invalid()
        R = self.cat.radius_m
        r_C, C_MC = self.camera_pose(pose)
        rn = float(np.linalg.norm(r_C))
        if rn <= R:
            return self._invalid()
        h = rn - R
        up = r_C / rn
        # footprint cap around the sub-camera point (kernel)
        fp = self._fp
        if not footprint(r_C, C_MC, self._edge_C, R, fp):
            return self._invalid()
        cap, r_max, d_bore = float(fp[0]), float(fp[1]), float(fp[2])
        # no crater beyond the central angle where the emission angle reaches max_emission
        e_max = math.radians(p.max_emission_deg)
        cap = min(cap, e_max - math.asin(R * math.sin(e_max) / rn))
        gsd = (d_bore if math.isfinite(d_bore) else h) / self.f
        d_min = p.min_diameter_px * h / self.f
        d_max = p.max_diameter_px * r_max / self.f
        cap_req = 1.02 * cap + 1e-6
        tiles = self._window(up, cap_req, d_min, d_max)
        if tiles.size == 0:
            return self._invalid(gsd)
        # projection and detectability of the window craters (kernel)
        catalogue = self.cat
        bi, bu, bv, bd = self._buf
        cfg = self._cfg
        cfg[0], cfg[3] = R, d_min
        m = detectable(
            catalogue.pool_r,
            catalogue.pool_D,
            catalogue.tile_start,
            catalogue.tile_count,
            catalogue.tile_centre,
            catalogue.tile_radius,
            tiles,
            up,
            cap_req,
            r_C,
            C_MC,
            cfg,
            bi,
            bu,
            bv,
            bd,
        )
        # detection (step 3) and bearings and matches (steps 4-5): draws in numpy, math in kernels
        rng = self.rng
        u_det = rng.random(m) if m else _NONE
        n = select_detected(u_det, p.detection_probability, bd, m, p.max_craters, self._keep)
        if n == 0:
            return self._invalid(gsd)
        w = rng.standard_normal((n, 2))
        fm_u, other = _NONE, _NONE_I
        if n > 1 and p.false_match_probability > 0.0:
            fm_u = rng.random(n)
            other = rng.integers(0, n - 1, size=n)
        los, cat, r_true = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        sig_rad, false, uv = np.empty(n), np.empty(n, dtype=np.bool_), np.empty((n, 2))
        crater_bearings(
            self._keep,
            bi,
            bu,
            bv,
            bd,
            self._cfg_bearings,
            w,
            fm_u,
            other,
            catalogue.pool_r,
            catalogue.pool_cat,
            los,
            sig_rad,
            cat,
            false,
            r_true,
            uv,
        )
        return CraterFix(n >= p.min_craters, los, cat, sig_rad, false, gsd, r_true, uv)
