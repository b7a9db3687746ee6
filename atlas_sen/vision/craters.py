"""Crater detection on crater-camera images and matching to the catalogue: an image-based AbsNav.

Purpose
    The image path of crater navigation: ``ImageAbsNav.measure(image, r_CM_M_m, C_MC,
    sun_dir_M, altitude_m)`` finds the craters of a mono image (a render of
    atlas_sen.render), matches them to the catalogue and returns the same ``CraterFix``
    as the performance model ``AbsNavModel`` (atlas_sen.absnav), so that the adapter builds
    the same message and the GNC is unchanged.
Method
    Under a low Sun a fresh crater is a dark shadow on the sunward part of its bowl and a
    bright lit crescent on the far inner wall, along the Sun's direction in the image: the
    illumination pattern that Cheng et al. (2003) pair into crater candidates. Here:

    1. shadow: the pixels darker than ``shadow_level`` x the image median (lit level
       ground); its connected components (OpenCV, 8-connected) of at least
       ``min_shadow_area_px`` pixels, not touching the image border, are the candidates;
    2. the Sun's direction in the image at a candidate, from the Sun vector and the camera
       attitude (both known on board): the image of the point moving toward the Sun,
       (s_x - x s_z, s_y - y s_z) with s = C_MC^T sun_dir_M and (x, y) the normalised
       image coordinates;
    3. first guess: the shadow's width across the Sun's direction is the diameter (the
       shadow of a bowl under a Sun low enough runs from horn to horn through the centre)
       and its sunward end is the rim, so the centre lies one radius back from it;
    4. rim edge: rays from the first centre; on the rays toward the Sun (within
       ``rim_sun_half_angle_deg``) the rim is where the ray leaves the shadow, on the rays
       away from it (within ``rim_lit_half_angle_deg``) where it leaves the lit crescent
       (the inner wall is brightest at the crest, the outer flank behind it darker), each
       located to a fraction of a pixel at the level halfway between its two sides;
       rays without the pattern are skipped;
    5. a circle fitted to the rim points by least squares (algebraic fit, then
       Gauss-Newton on the geometric distances, points beyond three robust sigmas
       dropped); its centre and diameter are the detection. A fit with too few points, an
       rms residual above ``max_fit_rms_px + max_fit_rms_frac r`` or far from the first
       guess is rejected; of two detections of one crater (a shadow split in two) the
       larger is kept.

    Matching: the catalogue craters of the footprint are projected from the camera pose
    with AbsNav's own kernels (``footprint``, ``detectable``); each detection takes the
    nearest projected crater within max(``match_gate_px``, ``match_gate_frac`` x its
    apparent diameter) whose apparent diameter is within [``match_ratio_min``,
    ``match_ratio_max``] of the detected one; unmatched detections are dropped, and of two
    detections matched to one crater the nearer is kept. The matching uses the TRUE pose as
    its prior by default (the flight system would use its navigation estimate, given here
    as ``prior``): with the true prior the errors of this path are the detector's. A
    detection's true crater is the projected crater (from the true pose) whose circle
    overlaps its circle most; a match to another one is flagged ``false_match``.
Output
    ``CraterFix``: lines of sight in C from the detected centres (the pixel convention of
    atlas_sen.geometry: pixel (i, j) centred at (i + 0.5, j + 0.5), principal point at N/2),
    the matched catalogue positions (``pool_cat``: the catalogue position with its errors,
    as the performance model gives), the per-crater sigma sigma_px = ``sigma_px`` +
    ``sigma_frac`` D_px (calibrated on this detector's measured errors, docs/IMAGES.md),
    the false-match flags, the ground sample distance, and the truth (true centres in M,
    true pixel coordinates). Valid as AbsNavModel's: altitude in [min, max], at least
    ``min_craters`` matches, the ``max_craters`` of largest detected diameter kept.
Assumptions
    A nadir-looking camera over a surface whose craters are bowls with a raised rim (the
    renderer's model), a Sun low enough for the shadow to reach past the bowl's centre
    (below ~20 deg for depth / diameter 0.2), no sky in the image (the median is lit
    ground). Circles, not ellipses: a nadir view of a level surface keeps them circles.
    The rim crest stands ``rim_height_ratio`` x D above the crater's centre on the
    catalogue sphere (the crater model; 0.04 in the renderer): the measured rim centre is
    brought down to it (``rim_to_centre``), which removes an outward offset of
    0.04 D tan(off-axis angle) / range, up to 0.015 D_px in the 40 deg field.
Limitations
    Oblique views (ellipses), overlapping and degraded craters, craters inside another
    crater's shadow (invisible) or on a deep crater's wall (below the catalogue sphere: out
    of the gate), a high Sun, camera noise and blur are not handled. On rendered craters the
    rim circle reads 0.1-0.2 px toward the Sun and 0.6-1.2 px wider (the renderer's crest,
    shaded with node normals, is half a grid cell wider on either side).
References
    Cheng, Johnson, Matthies, Olson (2003), "Optical landmark detection for spacecraft
    navigation", AAS/AIAA Space Flight Mechanics Meeting (shadow and lit regions paired
    along the Sun's direction, an ellipse fitted to the rim edge). Maass, Krueger, Theil
    (2011), "An edge-free, scale-, pose- and illumination-invariant approach to crater
    detection for spacecraft navigation", ISPA (the same illumination pattern). Kasa
    (1976), "A circle fitting procedure and its error analysis", IEEE Trans. Instrum. Meas.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from atlas_core.jit import kernel
from atlas_sen.absnav import CraterFix, detectable, footprint
from atlas_sen.crater_catalogue import CraterCatalogue
from atlas_sen.geometry import focal_px, pixel_rays, ray_sphere
from atlas_sen.params import ImageAbsNavParams

_STEP_PX = 0.25  # sample spacing along a rim ray [px]


def sun_image_direction(uv: np.ndarray, sun_C: np.ndarray, resolution_px: int, f_px: float) -> np.ndarray:
    """Unit directions (n, 2) in the image toward the Sun at pixel coordinates uv (n, 2).

    The image of a surface point moving along the Sun vector sun_C (C): d(u, v) ~
    (s_x - x s_z, s_y - y s_z) at normalised coordinates (x, y) = (uv - N/2) / f. Zero where
    the Sun is along the ray.
    """
    x = (uv[:, 0] - 0.5 * resolution_px) / f_px
    y = (uv[:, 1] - 0.5 * resolution_px) / f_px
    d = np.column_stack([sun_C[0] - x * sun_C[2], sun_C[1] - y * sun_C[2]])
    n = np.linalg.norm(d, axis=1)
    return np.where(n[:, None] > 1e-12, d / np.maximum(n, 1e-300)[:, None], 0.0)


@kernel
def shadow_extents(labels, cx, cy, sx, sy, out):
    """Extents of the shadow components along and across their Sun direction: for each
    component k > 0 of labels (H, W) (pixel centres at index + 0.5), with centroid (cx[k],
    cy[k]) and Sun direction (sx[k], sy[k]), out[k] = [min a, max a, min b, max b] of
    a = (p - c) . s, b = (p - c) . s_perp, s_perp = (-sy, sx)."""
    for k in range(out.shape[0]):
        out[k, 0] = out[k, 2] = math.inf
        out[k, 1] = out[k, 3] = -math.inf
    h, w = labels.shape
    for j in range(h):
        for i in range(w):
            k = labels[j, i]
            if k <= 0:
                continue
            dx = i + 0.5 - cx[k]
            dy = j + 0.5 - cy[k]
            a = dx * sx[k] + dy * sy[k]
            b = dy * sx[k] - dx * sy[k]
            out[k, 0] = min(out[k, 0], a)
            out[k, 1] = max(out[k, 1], a)
            out[k, 2] = min(out[k, 2], b)
            out[k, 3] = max(out[k, 3], b)


@kernel
def _bilinear(img, u, v):
    """Bilinear value of img at pixel coordinates (u, v) (inside [0.5, W - 0.5] x [0.5, H - 0.5])."""
    h, w = img.shape
    x = min(max(u - 0.5, 0.0), w - 1.000001)
    y = min(max(v - 0.5, 0.0), h - 1.000001)
    i = int(x)
    j = int(y)
    tx = x - i
    ty = y - j
    return (img[j, i] * (1.0 - tx) + img[j, i + 1] * tx) * (1.0 - ty) + (
        img[j + 1, i] * (1.0 - tx) + img[j + 1, i + 1] * tx
    ) * ty


@kernel
def _edge_at(prof, t0, step, m, j, sense):
    """The edge near the crossing between samples j - 1 and j of prof[:m] (at t0 + index step),
    rising (sense 1) or falling (sense -1): where the profile crosses the level halfway between
    its values 1.5 px on either side (linear between samples); nan when it does not."""
    k = int(round(1.5 / step))
    lo = max(0, j - 1 - k)
    hi = min(m - 1, j + k)
    level = 0.5 * (prof[lo] + prof[hi])
    for q in range(lo, hi + 1):
        if (prof[q] - level) * sense >= 0.0:
            if q == lo:
                return math.nan
            a = prof[q - 1]
            b = prof[q]
            frac = (level - a) / (b - a) if b != a else 1.0
            return t0 + (q - 1 + frac) * step
    return math.nan


@kernel
def rim_edges(img, c0x, c0y, r0, sx, sy, cfg, prof, out):
    """Rim edge points of a crater candidate (step 4 of the module docstring).

    img (H, W) float64; first centre (c0x, c0y) and radius r0 [px]; unit Sun direction (sx,
    sy) in the image; cfg = [dark level, lit level (DN), cos of the Sun-side half angle, cos
    of the lit-side half angle, ray spacing [px], sample step [px]]; prof: a work buffer of at
    least (1.4 r0 / step + 2) samples. Writes the points to out (>= 256, 2); returns (number
    of points, number of them on the shadow's side).
    """
    h, w = img.shape
    dark, lit, cos_sun, cos_lit, spacing, step = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4], cfg[5]
    k = int(min(256.0, max(24.0, math.ceil(2.0 * math.pi * r0 / spacing))))
    t0 = 0.2 * r0
    m = int((1.6 * r0 - t0) / step) + 1
    t_max = 1.35 * r0
    j_max = int((t_max - t0) / step)
    n = 0
    n_sun = 0
    for i in range(k):
        ang = 2.0 * math.pi * (i + 0.5) / k
        ex = math.cos(ang)
        ey = math.sin(ang)
        cphi = ex * sx + ey * sy
        sun_side = cphi > cos_sun
        if not sun_side and not cphi < -cos_lit:
            continue
        t1 = t0 + (m - 1) * step
        ok = True
        for t in (t0, t1):
            u = c0x + t * ex
            v = c0y + t * ey
            if not (0.5 <= u <= w - 0.5 and 0.5 <= v <= h - 0.5):
                ok = False
        if not ok:
            continue
        for q in range(m):
            t = t0 + q * step
            prof[q] = _bilinear(img, c0x + t * ex, c0y + t * ey)
        if sun_side:
            # the first exit from the shadow after entering it
            j0 = -1
            for q in range(m):
                if prof[q] < dark:
                    j0 = q
                    break
            if j0 < 0:
                continue
            j = -1
            for q in range(j0 + 1, m):
                if prof[q] >= dark:
                    j = q
                    break
            if j < 0 or j > j_max:
                continue
            sense = 1.0
        else:
            # the outer edge of the lit crescent: after its peak, the fall halfway to the flank
            jp = 0
            for q in range(min(m, j_max + 1)):
                if prof[q] > prof[jp]:
                    jp = q
            if prof[jp] < lit or jp + 1 >= m:
                continue
            low = prof[jp]
            for q in range(jp, m):
                low = min(low, prof[q])
            half = 0.5 * (prof[jp] + low)
            j = -1
            for q in range(jp, m):
                if prof[q] <= half:
                    j = q
                    break
            if j <= 0:
                continue
            sense = -1.0
        r = _edge_at(prof, t0, step, m, j, sense)
        if not math.isfinite(r):
            continue
        out[n, 0] = c0x + r * ex
        out[n, 1] = c0y + r * ey
        n += 1
        if sun_side:
            n_sun += 1
    return n, n_sun


@kernel
def _solve3(a, b, x):
    """x = a^-1 b for a symmetric 3x3 a (Cramer's rule); False when singular."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if not abs(det) > 1e-300:
        return False
    x[0] = (
        b[0] * c00 + b[1] * (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) + b[2] * (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1])
    ) / det
    x[1] = (
        b[0] * c01 + b[1] * (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) + b[2] * (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2])
    ) / det
    x[2] = (
        b[0] * c02 + b[1] * (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) + b[2] * (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])
    ) / det
    return True


@kernel
def _add_row(a, b, r0, r1, r2, y):
    """Normal equations of least squares: a += r r^T, b += r y for the row r = (r0, r1, r2)."""
    a[0, 0] += r0 * r0
    a[0, 1] += r0 * r1
    a[0, 2] += r0 * r2
    a[1, 1] += r1 * r1
    a[1, 2] += r1 * r2
    a[2, 2] += r2 * r2
    a[1, 0] = a[0, 1]
    a[2, 0] = a[0, 2]
    a[2, 1] = a[1, 2]
    b[0] += r0 * y
    b[1] += r1 * y
    b[2] += r2 * y


@kernel
def fit_circle(pts, n, keep, work, out):
    """Least-squares circle through pts[:n] (n, 2): Kasa's algebraic fit, then Gauss-Newton on
    the geometric distances; points beyond max(0.5 px, 3 robust sigmas) are dropped and the
    fit repeated (3 rounds at most). keep (n,) int64: 1 for the points kept; work: (>= n,)
    float64. out = [cx, cy, r, rms residual, points kept]; returns False when degenerate
    (fewer than 5 points)."""
    for i in range(n):
        keep[i] = 1
    a = np.empty((3, 3))
    b = np.empty(3)
    x = np.empty(3)
    cx = cy = r = 0.0
    for _ in range(3):
        nk = 0
        mx = my = 0.0
        for i in range(n):
            if keep[i]:
                nk += 1
                mx += pts[i, 0]
                my += pts[i, 1]
        if nk < 5:
            return False
        mx /= nk
        my /= nk
        a[:, :] = 0.0
        b[:] = 0.0
        for i in range(n):
            if keep[i]:
                dx = pts[i, 0] - mx
                dy = pts[i, 1] - my
                _add_row(a, b, 2.0 * dx, 2.0 * dy, 1.0, dx * dx + dy * dy)
        if not _solve3(a, b, x):
            return False
        cx = mx + x[0]
        cy = my + x[1]
        r = math.sqrt(max(x[2] + x[0] * x[0] + x[1] * x[1], 0.0))
        for _ in range(8):  # geometric refinement
            a[:, :] = 0.0
            b[:] = 0.0
            for i in range(n):
                if keep[i]:
                    dx = pts[i, 0] - cx
                    dy = pts[i, 1] - cy
                    d = math.sqrt(dx * dx + dy * dy)
                    if d < 1e-9:
                        return False
                    _add_row(a, b, -dx / d, -dy / d, -1.0, r - d)
            if not _solve3(a, b, x):
                return False
            cx += x[0]
            cy += x[1]
            r += x[2]
            if max(abs(x[0]), abs(x[1]), abs(x[2])) < 1e-6:
                break
        m = 0
        for i in range(n):
            if keep[i]:
                work[m] = abs(math.sqrt((pts[i, 0] - cx) ** 2 + (pts[i, 1] - cy) ** 2) - r)
                m += 1
        mad = 1.4826 * np.median(work[:m])
        lim = max(0.5, 3.0 * mad)
        changed = False
        for i in range(n):
            res = abs(math.sqrt((pts[i, 0] - cx) ** 2 + (pts[i, 1] - cy) ** 2) - r)
            k = 1 if res <= lim else 0
            if k != keep[i]:
                changed = True
                keep[i] = k
        if not changed:
            break
    ss = 0.0
    nk = 0
    for i in range(n):
        if keep[i]:
            ss += (math.sqrt((pts[i, 0] - cx) ** 2 + (pts[i, 1] - cy) ** 2) - r) ** 2
            nk += 1
    if nk < 5:
        return False
    out[0], out[1], out[2], out[3], out[4] = cx, cy, r, math.sqrt(ss / nk), nk
    return True


def detect_craters(img: np.ndarray, sun_C: np.ndarray, f_px: float, p: ImageAbsNavParams):
    """Craters in a mono image (H, W) lit by the Sun toward sun_C (C) (module docstring, steps 1-5).

    Returns
    -------
    (uv (n, 2) centres [px], d_px (n,) diameters [px], rms (n,) fit residuals [px]), in
    decreasing diameter.
    """
    none = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    h, w = img.shape
    lit = img[img > 0]
    if lit.size < 0.25 * img.size:
        return none
    bg = float(np.median(lit))
    imf = np.ascontiguousarray(img, dtype=np.float64)
    dark = (imf < p.shadow_level * bg).astype(np.uint8)
    n, labels, stats, cent = cv2.connectedComponentsWithStats(dark, connectivity=8)
    cent = cent + 0.5  # OpenCV's pixel centres are at integers
    s = sun_image_direction(cent, sun_C, w, f_px)
    ext = np.empty((n, 4))
    shadow_extents(
        labels.astype(np.int64),
        np.ascontiguousarray(cent[:, 0]),
        np.ascontiguousarray(cent[:, 1]),
        np.ascontiguousarray(s[:, 0]),
        np.ascontiguousarray(s[:, 1]),
        ext,
    )
    x0, y0, bw, bh, area = (stats[:, i] for i in range(5))
    r0 = 0.5 * (ext[:, 3] - ext[:, 2] + 1.0)
    length = ext[:, 1] - ext[:, 0] + 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        cand = (
            (area >= p.min_shadow_area_px)
            & (x0 > 0)
            & (y0 > 0)
            & (x0 + bw < w)
            & (y0 + bh < h)
            & (np.maximum(bw, bh) <= 1.2 * p.max_diameter_px)
            & (r0 >= 0.5 * p.min_diameter_px)
            & (length > 0.3 * 2.0 * r0)
            & (length < 1.3 * 2.0 * r0)
            & (np.abs(s).sum(axis=1) > 0.0)
        )
    cand[0] = False
    sp = np.column_stack([-s[:, 1], s[:, 0]])
    ext[~cand] = 0.0
    c0 = cent + (ext[:, 1:2] + 0.5 - r0[:, None]) * s + 0.5 * (ext[:, 2:3] + ext[:, 3:4]) * sp
    cfg = np.array(
        [
            p.shadow_level * bg,
            p.lit_level * bg,
            math.cos(math.radians(p.rim_sun_half_angle_deg)),
            math.cos(math.radians(p.rim_lit_half_angle_deg)),
            p.rim_ray_spacing_px,
            _STEP_PX,
        ]
    )
    prof = np.empty(int(1.4 * 0.6 * p.max_diameter_px / _STEP_PX) + 8)
    pts = np.empty((256, 2))
    keep = np.empty(256, dtype=np.int64)
    work = np.empty(256)
    fit = np.empty(5)
    found = []
    for k in np.nonzero(cand)[0]:
        m, n_sun = rim_edges(imf, c0[k, 0], c0[k, 1], r0[k], s[k, 0], s[k, 1], cfg, prof, pts)
        if n_sun < 5 or m < 8 or not fit_circle(pts, m, keep, work, fit):
            continue
        cx, cy, r, rms, n_kept = fit
        if rms > p.max_fit_rms_px + p.max_fit_rms_frac * r or n_kept < 8:
            continue
        if not (0.6 * r0[k] < r < 1.5 * r0[k]) or math.hypot(cx - c0[k, 0], cy - c0[k, 1]) > 0.5 * r0[k]:
            continue
        if 2.0 * r < p.min_diameter_px or 2.0 * r > p.max_diameter_px:
            continue
        found.append((cx, cy, 2.0 * r, rms))
    if not found:
        return none
    det = np.array(sorted(found, key=lambda q: (-q[2], q[0], q[1])))
    # one detection per crater: a smaller one centred within a kept one's half radius goes
    kept = []
    for i in range(len(det)):
        if all(math.hypot(*(det[i, :2] - det[j, :2])) > 0.25 * det[j, 2] for j in kept):
            kept.append(i)
    det = det[kept]
    return det[:, :2].copy(), det[:, 2].copy(), det[:, 3].copy()


def circle_overlap(c1: np.ndarray, r1: np.ndarray, c2: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Intersection over union of circles (c1 (n, 2), r1 (n,)) and (c2 (m, 2), r2 (m,)): (n, m)."""
    d = np.linalg.norm(c1[:, None, :] - c2[None, :, :], axis=2)
    a, b = r1[:, None], r2[None, :]
    small = np.minimum(a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        x1 = np.clip((d * d + a * a - b * b) / (2.0 * d * a), -1.0, 1.0)
        x2 = np.clip((d * d + b * b - a * a) / (2.0 * d * b), -1.0, 1.0)
        lens = (
            a * a * np.arccos(x1)
            + b * b * np.arccos(x2)
            - 0.5 * np.sqrt(np.maximum((-d + a + b) * (d + a - b) * (d - a + b) * (d + a + b), 0.0))
        )
    inter = np.where(d >= a + b, 0.0, np.where(d <= np.abs(a - b), math.pi * small * small, lens))
    return inter / (math.pi * (a * a + b * b) - inter)


class ImageAbsNav:
    """Image-based crater AbsNav: detections in the image, matched to the catalogue.

    Parameters
    ----------
    p : ImageAbsNavParams
    catalogue : CraterCatalogue of the run (the craters the renderer draws)
    fov_deg : full field of view of the square image [deg] (the AbsNav camera's)
    resolution_px : pixels per side of the images given to ``measure``

    Deterministic: the same image and pose give the same fix (no random draws).
    """

    def __init__(self, p: ImageAbsNavParams, catalogue: CraterCatalogue, fov_deg: float, resolution_px: int):
        self.p = p
        self.cat = catalogue
        self.N = int(resolution_px)
        self.f = focal_px(fov_deg, self.N)
        c = 0.5 * self.N / self.f
        pts = [(-c, -c), (c, -c), (c, c), (-c, c), (0, -c), (c, 0), (0, c), (-c, 0)]
        rays = np.array([[x, y, 1.0] for x, y in pts])
        self._edge_C = rays / np.linalg.norm(rays, axis=1)[:, None]
        self._cos_emax = math.cos(math.radians(p.max_emission_deg))

    def _invalid(self, gsd: float = 0.0) -> CraterFix:
        z3 = np.zeros((0, 3))
        return CraterFix(False, z3, z3, np.zeros(0), np.zeros(0, dtype=bool), gsd, z3, np.zeros((0, 2)))

    def project(self, r_CM_M_m: np.ndarray, C_MC: np.ndarray, d_min_px: float):
        """Catalogue craters seen from the camera at r_CM_M_m (M) with attitude C_MC, of apparent
        diameter (minor axis) from d_min_px to max_diameter_px: (pool index (m,), uv (m, 2) [px],
        apparent diameter (m,) [px], gsd [m/px]), or None when no ground is seen. AbsNav's
        kernels ``footprint`` and ``detectable`` over the catalogue tiles of the footprint."""
        R = self.cat.radius_m
        r_C = np.ascontiguousarray(r_CM_M_m, dtype=float)
        C_MC = np.ascontiguousarray(C_MC, dtype=float)
        rn = float(np.linalg.norm(r_C))
        fp = np.zeros(3)
        if rn <= R or not footprint(r_C, C_MC, self._edge_C, R, fp):
            return None
        e_max = math.radians(self.p.max_emission_deg)
        cap = min(float(fp[0]), e_max - math.asin(R * math.sin(e_max) / rn))
        h = rn - R
        gsd = (float(fp[2]) if math.isfinite(fp[2]) else h) / self.f
        d_min = d_min_px * h / self.f
        d_max = self.p.max_diameter_px * float(fp[1]) / self.f
        up = r_C / rn
        cap = 1.02 * cap + 1e-6
        tiles = self.cat.window(up, cap, d_min, d_max)
        n = int(self.cat.tile_count[tiles].sum()) if tiles.size else 0
        idx, u, v, dpx = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n)
        cfg = np.array([R, self.N, self.f, d_min, self._cos_emax, d_min_px, self.p.max_diameter_px])
        cat = self.cat
        m = 0
        if n:
            m = detectable(
                cat.pool_r,
                cat.pool_D,
                cat.tile_start,
                cat.tile_count,
                cat.tile_centre,
                cat.tile_radius,
                tiles,
                up,
                cap,
                r_C,
                C_MC,
                cfg,
                idx,
                u,
                v,
                dpx,
            )
        return idx[:m], np.column_stack([u[:m], v[:m]]), dpx[:m], gsd

    def rim_to_centre(self, uv: np.ndarray, d_px: np.ndarray, r_CM_M_m: np.ndarray, C_MC: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) of the crater centres on the catalogue sphere from those of
        their rim circles uv (n, 2), diameters d_px (n,) [px], seen from r_CM_M_m with C_MC.

        The rim crest stands rim_height_ratio x D above the sphere: its circle's centre Q is
        where the ray through uv meets the sphere of radius R + h (h from D = d_px x range / f,
        the range to Q by two fixed-point steps), the crater centre is Q brought down its
        vertical to R, projected back.
        """
        k = self.p.rim_height_ratio
        if k == 0.0 or len(uv) == 0:
            return uv
        R = self.cat.radius_m
        d_M = pixel_rays(self.N, self.f, uv) @ C_MC.T
        rng = ray_sphere(r_CM_M_m, d_M, R)
        out = uv.copy()
        for i in np.nonzero(np.isfinite(rng))[0]:
            t = rng[i]
            for _ in range(2):  # the range to the rim, then the rim height from it
                t = ray_sphere(r_CM_M_m, d_M[i], R + k * d_px[i] * t / self.f)
                if not math.isfinite(t):
                    break
            if not math.isfinite(t):
                continue
            Q = r_CM_M_m + t * d_M[i]
            q = (R / np.linalg.norm(Q) * Q - r_CM_M_m) @ C_MC
            out[i] = 0.5 * self.N + self.f * q[:2] / q[2]
        return out

    def match(self, uv: np.ndarray, d_px: np.ndarray, uv_cat: np.ndarray, d_cat: np.ndarray) -> np.ndarray:
        """Index into the projected craters (n,) of each detection's match, -1 when none: the
        nearest within the gate with a compatible diameter; of two detections with one match
        the nearer keeps it."""
        p = self.p
        n = len(uv)
        out = np.full(n, -1, dtype=np.int64)
        if n == 0 or len(uv_cat) == 0:
            return out
        dist = np.linalg.norm(uv[:, None, :] - uv_cat[None, :, :], axis=2)
        ratio = d_px[:, None] / d_cat[None, :]
        gate = np.maximum(p.match_gate_px, p.match_gate_frac * d_cat)[None, :]
        ok = (dist <= gate) & (ratio >= p.match_ratio_min) & (ratio <= p.match_ratio_max)
        dist = np.where(ok, dist, np.inf)
        best = np.argmin(dist, axis=1)
        has = np.isfinite(dist[np.arange(n), best])
        for i in np.argsort(dist[np.arange(n), best], kind="stable"):
            if has[i] and not (out == best[i]).any():
                out[i] = best[i]
        return out

    def measure(
        self,
        image: np.ndarray,
        r_CM_M_m: np.ndarray,
        C_MC: np.ndarray,
        sun_dir_M: np.ndarray,
        altitude_m: float,
        prior=None,
    ) -> CraterFix:
        """The crater fix of one image.

        Parameters
        ----------
        image : (N, N) uint8 mono image of the crater camera (rows +y_C, columns +x_C)
        r_CM_M_m : (3,) true camera position in M [m]
        C_MC : (3, 3) true camera attitude (columns: the camera axes in M)
        sun_dir_M : (3,) unit vector toward the Sun in M
        altitude_m : vehicle altitude [m] (validity range)
        prior : optional (r_CM_M_m, C_MC) the matching projects from (default: the truth)

        Returns
        -------
        CraterFix (atlas_sen.absnav), the truth fields from the true pose.
        """
        p = self.p
        if not (p.min_altitude_m <= altitude_m <= p.max_altitude_m):
            return self._invalid()
        r_C = np.asarray(r_CM_M_m, dtype=float)
        C_MC = np.asarray(C_MC, dtype=float)
        r_P, C_P = (r_C, C_MC) if prior is None else (np.asarray(prior[0], float), np.asarray(prior[1], float))
        d_min_cat = p.min_diameter_px * p.match_ratio_min
        truth = self.project(r_C, C_MC, d_min_cat)
        if truth is None:
            return self._invalid()
        gsd = truth[3]
        sun_C = C_P.T @ (np.asarray(sun_dir_M, dtype=float) / np.linalg.norm(sun_dir_M))
        uv, d_px, _ = detect_craters(np.asarray(image), sun_C, self.f, p)
        uv = self.rim_to_centre(uv, d_px, r_P, C_P)
        ref = truth if prior is None else self.project(r_P, C_P, d_min_cat)
        if ref is None or len(uv) == 0:
            return self._invalid(gsd)
        idx_r, uv_r, d_r, _ = ref
        j = self.match(uv, d_px, uv_r, d_r)
        keep = np.nonzero(j >= 0)[0]
        if keep.size > p.max_craters:
            order = np.argsort(-d_px[keep], kind="stable")[: p.max_craters]
            keep = np.sort(keep[order])
        if keep.size == 0:
            return self._invalid(gsd)
        pool = idx_r[j[keep]]
        # truth: each detection's crater of largest overlap in the true projection
        idx_t, uv_t, d_t, _ = truth
        false = np.ones(keep.size, dtype=bool)
        if len(idx_t):
            iou = circle_overlap(uv[keep], 0.5 * d_px[keep], uv_t, 0.5 * d_t)
            best = np.argmax(iou, axis=1)
            false = (idx_t[best] != pool) | (iou[np.arange(keep.size), best] <= 0.0)
        cat = self.cat
        r_true = cat.pool_r[pool].copy()
        q = (r_true - r_C) @ C_MC
        uv_true = 0.5 * self.N + self.f * q[:, :2] / q[:, 2:3]
        sig_px = p.sigma_px + p.sigma_frac * d_px[keep]
        return CraterFix(
            bool(keep.size >= p.min_craters),
            pixel_rays(self.N, self.f, uv[keep]),
            cat.pool_cat[pool].copy(),
            sig_px / self.f,
            false,
            gsd,
            r_true,
            uv_true,
        )
