"""Feature tracking on the RelNav camera's images and two-point visual odometry: an image-based VO.

Purpose
    The image path of RelNav: ``ImageVo.measure(image, r_CM_M_m, C_MC, t_ns, altitude_m)``
    tracks corners through the camera's images (1 Hz) and returns the same ``VoResult`` as
    the performance model ``RelNavModel`` (atlas_sen.relnav): the unit direction of motion
    from the previous key-frame to this image, in C of this image, its sigma and the
    number of features, so that the adapter builds the same message.
Method
    - key-frame: Shi-Tomasi corners (OpenCV ``goodFeaturesToTrack``, Shi and Tomasi 1994)
      up to ``n_features``, at least ``corner_min_distance_px`` apart and ``border_px`` from
      the border, on lit ground (not the black sky); the features still tracked are kept and
      new ones fill the image around them;
    - tracking, frame to frame: pyramidal Lucas-Kanade (OpenCV ``calcOpticalFlowPyrLK``,
      Bouguet 2000) from the previous image to this one and back; a track is dropped when
      either pass fails, it leaves the image, or the backward pass misses its start by more
      than ``fb_max_px`` (forward-backward check, Kalal et al. 2010);
    - key-frame policy, RelNav's: the parallax (baseline / mean feature depth, the depth of
      each key-frame feature from its ray to the local sphere of radius |r_C| - altitude)
      reaching ``min_parallax_deg`` closes the pair; a key-frame older than
      ``max_keyframe_age_s`` without enough parallax is replaced; fewer than
      ``min_features`` tracks (or inliers) lose the track and start a key-frame here;
    - outliers: RANSAC on the epipolar constraint with the known rotation R = C_C2C1 (the
      camera attitudes; a flight system propagates the gyros): each pair of features gives
      the translation t ~ (y1 x x2)_i x (y1 x x2)_j (y1 = R x1), a feature is an inlier when
      x2 lies within ``ransac_threshold_px`` of its epipolar great circle,
      |t . (y1 x x2)| / |t x y1|; ``ransac_iterations`` pairs drawn from a fixed stream;
    - the translation direction and its sigma from RelNav's two-point solver (kernel
      ``solve_translation``) on the inliers, with the bearing noise ``pixel_sigma_px`` / f
      (calibrated on this tracker's measured errors, docs/IMAGES.md) as a floor: when the
      inliers' epipolar residuals say the noise is larger (rms / sqrt(2) per bearing, over
      n - 2 degrees of freedom), the sigma is scaled by their ratio (an a-posteriori
      variance factor; the direction does not depend on it).
Assumptions
    A mono image whose rows run along +y_C and columns along +x_C (atlas_sen.render), pixel
    (i, j) centred at (i + 0.5, j + 0.5), the principal point at N/2 (atlas_sen.geometry);
    the true relative rotation (as the performance model's default, rotation_sigma_deg = 0).
Determinism
    Deterministic for the same images and poses: Shi-Tomasi and Lucas-Kanade compute each
    pixel and each point alone (OpenCV's threads split the work, not the arithmetic), the
    corners are sorted by response with ties in raster order, and the RANSAC pairs come from
    a fixed stream. ``cv2.setNumThreads`` is therefore left to the process.
Limitations
    No photometric or scale adaptation beyond the pyramid; no feature depth beyond the
    sphere for the key-frame policy; no rotation error; a dark (shadowed) image has no
    features. Track errors common to neighbouring features (rough ground) are not seen by
    the residuals: there the sigma is low (docs/IMAGES.md).
References
    Shi, Tomasi (1994), "Good features to track", CVPR. Bouguet (2000), "Pyramidal
    implementation of the Lucas Kanade feature tracker", Intel. Kalal, Mikolajczyk, Matas
    (2010), "Forward-backward error: automatic detection of tracking failures", ICPR.
    Kneip, Chli, Siegwart (2011), "Robust real-time visual odometry with a single camera and
    an IMU", BMVC (two-point RANSAC with a known rotation). Fischler, Bolles (1981), RANSAC.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from atlas_sen.geometry import focal_px, pixel_rays, ray_sphere
from atlas_sen.params import ImageVoParams
from atlas_sen.relnav import VoResult, solve_translation


def epipolar_residual(t: np.ndarray, y1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Angular distance [rad] of each x2 (n, 3) from the epipolar great circle of y1 (n, 3)
    for translations t (k, 3): |t . (y1 x x2)| / |t x y1|, shape (k, n)."""
    a = np.cross(y1, x2)
    num = np.abs(t @ a.T)
    den = np.linalg.norm(np.cross(t[:, None, :], y1[None, :, :]), axis=2)
    return num / np.maximum(den, 1e-12)


def ransac_inliers(x1: np.ndarray, x2: np.ndarray, R21: np.ndarray, thr_rad: float, iterations: int) -> np.ndarray:
    """Inlier mask (n,) of the two-point RANSAC with known rotation (module docstring), with a
    last refit of the direction on the best pair's inliers (RelNav's solver, unit weights)."""
    n = x1.shape[0]
    if n < 3:
        return np.ones(n, dtype=bool)
    y1 = x1 @ R21.T
    a = np.cross(y1, x2)
    rng = np.random.default_rng(0x5EED)
    i = rng.integers(0, n, size=iterations)
    j = (i + 1 + rng.integers(0, n - 1, size=iterations)) % n
    t = np.cross(a[i], a[j])
    nt = np.linalg.norm(t, axis=1)
    t = t[nt > 1e-12] / nt[nt > 1e-12, None]
    if t.shape[0] == 0:
        return np.ones(n, dtype=bool)
    inl = epipolar_residual(t, y1, x2) < thr_rad
    best = inl[int(np.argmax(inl.sum(axis=1)))]
    if best.sum() >= 2:
        u = np.empty(3)
        solve_translation(
            np.ascontiguousarray(x1[best]), np.ascontiguousarray(x2[best]), np.ascontiguousarray(R21), 1.0, u
        )
        refit = epipolar_residual(u[None, :], y1, x2)[0] < thr_rad
        if refit.sum() >= best.sum():
            best = refit
    return best


class _Key:
    __slots__ = ("t_ns", "r_C_M", "C_MC", "x_C", "P_M")

    def __init__(self, t_ns, r_C_M, C_MC, x_C, P_M):
        self.t_ns, self.r_C_M, self.C_MC, self.x_C, self.P_M = t_ns, r_C_M, C_MC, x_C, P_M


class ImageVo:
    """Image-based VO: tracked corners, RelNav's key-frame policy and two-point solver.

    Parameters
    ----------
    p : ImageVoParams
    fov_deg : full field of view of the square image [deg] (the RelNav camera's)
    resolution_px : pixels per side of the images given to ``measure``
    """

    def __init__(self, p: ImageVoParams, fov_deg: float, resolution_px: int):
        self.p = p
        self.N = int(resolution_px)
        self.f = focal_px(fov_deg, self.N)
        self.sig_ang = p.pixel_sigma_px / self.f
        w = int(p.klt_window_px)
        self._lk = dict(
            winSize=(w, w),
            maxLevel=int(p.klt_levels),
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
        )
        self.reset()

    def reset(self) -> None:
        self.key: _Key | None = None
        self.prev: np.ndarray | None = None  # the last image
        self.pts = np.zeros((0, 1, 2), dtype=np.float32)  # track positions in it (OpenCV pixels)
        # for analysis: the tracks of the last image, (key-frame bearings in C (n, 3), their
        # pixel coordinates (n, 2) in that image) before any new key-frame
        self.tracked = (np.zeros((0, 3)), np.zeros((0, 2)))

    # --------------------------------------------------------------- helpers
    def _corners(self, image: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """New corners (m, 1, 2) (OpenCV pixels: centres at integers) away from the kept ones."""
        p = self.p
        want = p.n_features - keep.shape[0]
        if want <= 0:
            return np.zeros((0, 1, 2), dtype=np.float32)
        b = int(p.border_px)
        mask = np.zeros(image.shape, dtype=np.uint8)
        mask[b:-b, b:-b] = 255
        mask[image == 0] = 0
        r = int(math.ceil(p.corner_min_distance_px))
        for x, y in keep.reshape(-1, 2):
            cv2.circle(mask, (int(round(float(x))), int(round(float(y)))), r, 0, -1)
        c = cv2.goodFeaturesToTrack(image, want, p.corner_quality, p.corner_min_distance_px, mask=mask)
        return np.zeros((0, 1, 2), dtype=np.float32) if c is None else c.astype(np.float32)

    def _start_key(self, image, t_ns, r_C, C_MC, R, keep=None) -> None:
        keep = np.zeros((0, 1, 2), dtype=np.float32) if keep is None else keep
        pts = np.concatenate([keep, self._corners(image, keep)])
        x_C = pixel_rays(self.N, self.f, pts.reshape(-1, 2).astype(np.float64) + 0.5)
        rays_M = x_C @ C_MC.T
        d = ray_sphere(r_C, rays_M, R) if len(x_C) else np.zeros(0)
        hit = np.isfinite(d)
        self.key = _Key(t_ns, r_C.copy(), C_MC.copy(), x_C[hit], r_C + d[hit, None] * rays_M[hit])
        self.pts = np.ascontiguousarray(pts[hit])
        self.prev = image

    def _track(self, image: np.ndarray):
        """Mask (n,) of the tracks that survive into image, and their positions (n, 1, 2)."""
        if self.pts.shape[0] == 0:
            return np.zeros(0, dtype=bool), self.pts
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(self.prev, image, self.pts, None, **self._lk)
        p0, st0, _ = cv2.calcOpticalFlowPyrLK(image, self.prev, p1, None, **self._lk)
        fb = np.linalg.norm((p0 - self.pts).reshape(-1, 2), axis=1)
        q = p1.reshape(-1, 2)
        inside = (q >= 0.0).all(axis=1) & (q <= self.N - 1.0).all(axis=1)
        ok = (st1.ravel() == 1) & (st0.ravel() == 1) & (fb < self.p.fb_max_px) & inside
        return ok, p1

    # ---------------------------------------------------------------- update
    def measure(
        self, image: np.ndarray, r_CM_M_m: np.ndarray, C_MC: np.ndarray, t_ns: int, altitude_m: float
    ) -> VoResult:
        """The VO result of one image.

        Parameters
        ----------
        image : (N, N) uint8 mono image of the RelNav camera (rows +y_C, columns +x_C)
        r_CM_M_m : (3,) camera position in M [m] (the key-frame policy's baseline and depths)
        C_MC : (3, 3) camera attitude (columns: the camera axes in M): the known rotation
        t_ns : image epoch [ns]
        altitude_m : vehicle altitude [m] (validity range; the local sphere |r_C| - altitude)

        Returns
        -------
        VoResult (atlas_sen.relnav), with the truth direction u_true_C from the poses.
        """
        p = self.p
        image = np.ascontiguousarray(image, dtype=np.uint8)
        r_C = np.asarray(r_CM_M_m, dtype=float)
        C_MC = np.asarray(C_MC, dtype=float)
        R = float(np.linalg.norm(r_C)) - float(altitude_m)
        zero = np.zeros(3)
        if not (p.min_altitude_m <= altitude_m <= p.max_altitude_m):
            lost = self.key is not None
            self.reset()
            return VoResult(False, lost, t_ns, zero, 0.0, 0)
        key = self.key
        if key is None:
            self._start_key(image, t_ns, r_C, C_MC, R)
            return VoResult(False, False, t_ns, zero, 0.0, int(self.key.x_C.shape[0]))
        ok, pts = self._track(image)
        n = int(ok.sum())
        t_prev = key.t_ns
        if n < p.min_features:
            self._start_key(image, t_ns, r_C, C_MC, R)
            return VoResult(False, True, t_prev, zero, 0.0, n)
        key.x_C, key.P_M, pts = key.x_C[ok], key.P_M[ok], np.ascontiguousarray(pts[ok])
        self.pts, self.prev = pts, image
        self.tracked = (key.x_C, pts.reshape(-1, 2).astype(np.float64) + 0.5)
        base = r_C - key.r_C_M
        depth = float(np.mean(np.linalg.norm(key.P_M - key.r_C_M, axis=1)))
        if np.linalg.norm(base) / depth < math.radians(p.min_parallax_deg):
            if (t_ns - key.t_ns) * 1e-9 >= p.max_keyframe_age_s:
                self._start_key(image, t_ns, r_C, C_MC, R, pts)
            return VoResult(False, False, t_prev, zero, 0.0, n)
        R21 = C_MC.T @ key.C_MC
        x2 = pixel_rays(self.N, self.f, pts.reshape(-1, 2).astype(np.float64) + 0.5)
        inl = ransac_inliers(key.x_C, x2, R21, p.ransac_threshold_px / self.f, p.ransac_iterations)
        n = int(inl.sum())
        if n < p.min_features:
            self._start_key(image, t_ns, r_C, C_MC, R)
            return VoResult(False, True, t_prev, zero, 0.0, n)
        x1i, x2i = np.ascontiguousarray(key.x_C[inl]), np.ascontiguousarray(x2[inl])
        u = np.empty(3)
        sigma = solve_translation(x1i, x2i, np.ascontiguousarray(R21), self.sig_ang, u)
        # a-posteriori: the residuals' own bearing noise when above the floor (the solver's
        # sigma scales with it; the direction does not)
        res = epipolar_residual(u[None, :], x1i @ R21.T, x2i)[0]
        sig_hat = math.sqrt(float(res @ res) / (2.0 * max(n - 2, 1)))
        sigma *= max(1.0, sig_hat / self.sig_ang)
        u_true = C_MC.T @ base
        u_true /= np.linalg.norm(u_true)
        self._start_key(image, t_ns, r_C, C_MC, R, np.ascontiguousarray(pts[inl]))
        return VoResult(True, False, t_prev, u, float(sigma), n, u_true)
