"""Rendered descents for the image paths, and the figures of docs/IMAGES.md.

Purpose
    The scenes on which the image-based navigation is measured, shared by its tests and by
    the command that prints its figures:

    - ``crater_views``: the crater camera (AbsNav mount, 40 deg) over a braking pass from
      30 km down to 3 km, nadir (the braking attitude), near the landing site;
    - ``vo_descent``: the RelNav camera (60 deg) over a terminal descent from 500 m to 50 m
      (vertical speed 2 m/s + 1 % of the altitude per second, 1 m/s horizontal, a 0.5 deg/s
      yaw and a 2 deg tilt oscillation), one image a second;

    each rendered by atlas_sen.render with the Sun 10 deg above the local horizon of the
    sub-camera point, azimuth 90 deg.
Usage
    ``PYTHONPATH=. .venv/bin/python -m atlas_sen.vision.evaluate craters [--seeds 1 2] [--views 16]``
    prints the detection rate of the catalogued craters whose apparent diameter exceeds
    10 px and that lie fully inside the image, the centre errors (median, by diameter), the
    sigma model fitted to them, the false matches and the time per image;
    ``... evaluate vo [--seeds 1 2]`` the VO direction errors against the truth and the
    reported sigma, the performance model's on the same poses, the tracking errors of the
    features against the truth (the rendered depth), and the time per image.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

from atlas_core.frames import R_MOON_MEAN_M, Site
from atlas_core.seeding import stream, stream_key
from atlas_sen.crater_catalogue import CraterCatalogue
from atlas_sen.geometry import mount_dcm
from atlas_sen.params import AbsNavParams, CameraRenderParams, RelNavParams
from atlas_sen.render.camera import CameraRenderer, sun_direction_M
from atlas_sen.synthetic import braking_attitude, pose_at, vertical_attitude

SITE = Site(-85.0, 30.0, 0.0)
SUN_ELEVATION_DEG, SUN_AZIMUTH_DEG = 10.0, 90.0


@dataclass
class View:
    """One rendered image with its truth."""

    image: np.ndarray  # (N, N) uint8
    r_CM_M_m: np.ndarray  # camera position in M [m]
    C_MC: np.ndarray  # camera attitude
    sun_dir_M: np.ndarray  # unit vector toward the Sun in M
    altitude_m: float  # vehicle height [m]: above the sphere (crater views), above the ground (VO)
    t_s: float
    pose: object  # the vehicle's Pose
    depth_m: np.ndarray  # (N, N) z_C of each pixel's surface point [m] (inf: sky)


def catalogue(seed: int, site: Site = SITE) -> CraterCatalogue:
    """The run's crater catalogue (the renderer draws its craters) for a seed."""
    return CraterCatalogue(
        AbsNavParams().catalogue,
        seed,
        stream_key("sen", "crater_catalogue"),
        R_MOON_MEAN_M,
        site.r_LM_M_m,
        stream(seed, "sen", "crater_map_tie"),
    )


def local_sun(r_M: np.ndarray, elevation_deg: float = SUN_ELEVATION_DEG, azimuth_deg: float = SUN_AZIMUTH_DEG):
    """Unit vector (3,) in M toward the Sun at elevation_deg above the horizon under r_M."""
    u = r_M / np.linalg.norm(r_M)
    lat, lon = math.degrees(math.asin(u[2])), math.degrees(math.atan2(u[1], u[0]))
    return sun_direction_M(lat, lon, elevation_deg, azimuth_deg)


def _camera(pose, mount):
    C_BC, r_CB_B = mount
    return pose.r_BM_M + pose.C_MB @ r_CB_B, pose.C_MB @ C_BC


def braking_pose(f: float, site: Site = SITE):
    """The vehicle on the braking pass at fraction f in [0, 1]: 30 km high 60 km uprange at
    f = 0, 3 km high 5 km uprange at f = 1, nadir (braking attitude)."""
    x, z = -60e3 + 55e3 * f, 30e3 - 27e3 * f
    v = np.array([1500.0 * (1.0 - f) + 100.0, 0.0, -40.0])
    return pose_at(site, 100.0 + 500.0 * f, [x, 0.0, z], v, braking_attitude(v))


def crater_views(renderer: CameraRenderer, n: int, p: AbsNavParams | None = None, site: Site = SITE):
    """n views (View) of the crater camera (mount of p, default AbsNav's) evenly along the
    braking pass, 30 km to 3 km."""
    p = p or AbsNavParams()
    mount = (mount_dcm(p.boresight_b, p.right_b), np.asarray(p.position_b_m, dtype=float))
    for f in np.linspace(0.0, 1.0, n):
        pose = braking_pose(float(f), site)
        r_C, C_MC = _camera(pose, mount)
        s = local_sun(r_C)
        img = renderer.render(r_C, C_MC, s)
        yield View(img, r_C, C_MC, s, pose.altitude_m, pose.t_s, pose, renderer.depth_m.copy())


def terminal_altitude_m(t: float) -> float:
    """Height [m] above the ground t [s] into the terminal descent: 700 exp(-t / 100 s) - 200
    (500 m at 0, 50 m at 103 s)."""
    return 700.0 * math.exp(-t / 100.0) - 200.0


def terminal_pose(t: float, ground_m: float = 0.0, site: Site = SITE):
    """The vehicle t [s] into the terminal descent, terminal_altitude_m(t) above ground
    ground_m [m] above the site's sphere, 1 m/s along x_L, yaw 0.2 rad + 0.5 deg/s, tilt
    2 deg sin(t / 15 s)."""
    h = terminal_altitude_m(t)
    C = vertical_attitude(0.2 + math.radians(0.5) * t)
    a = math.radians(2.0) * math.sin(t / 15.0)
    c, s = math.cos(a), math.sin(a)
    C = C @ np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return pose_at(site, 700.0 + t, [-300.0 + t, 20.0, h + ground_m], [1.0, 0.0, -(2.0 + h / 100.0)], C)


def ground_height_m(renderer: CameraRenderer, x_m: float, y_m: float, site: Site = SITE) -> float:
    """Height [m] of the rendered surface (craters and relief) above the site's sphere at
    (x_m, y_m) of the site frame."""
    r = site.r_LM_M_m + site.C_ML @ np.array([x_m, y_m, 0.0])
    return float(renderer.surface.build(r / np.linalg.norm(r), -0.5, -0.5, 0.5, 3, 3).relief_m()[1, 1])


def vo_descent(renderer: CameraRenderer, t_end_s: float = 103.0, p: RelNavParams | None = None, site: Site = SITE):
    """Views (View) of the RelNav camera (mount of p, default RelNav's) at 1 Hz along the
    terminal descent, 500 m to 50 m above the rendered ground under the vehicle
    (View.altitude_m: that height)."""
    p = p or RelNavParams()
    mount = (mount_dcm(p.boresight_b, p.right_b), np.asarray(p.position_b_m, dtype=float))
    for t in np.arange(0.0, t_end_s + 0.5, 1.0):
        ground = ground_height_m(renderer, -300.0 + t, 20.0, site)
        pose = terminal_pose(float(t), ground, site)
        r_C, C_MC = _camera(pose, mount)
        s = local_sun(r_C)
        img = renderer.render(r_C, C_MC, s)
        h = terminal_altitude_m(float(t))
        yield View(img, r_C, C_MC, s, h, pose.t_s, pose, renderer.depth_m.copy())


# ---------------------------------------------------------------------- figures
def crater_truth(nav, view: View, d_min_px: float = 10.0):
    """The catalogued craters of a view that the detection rate counts: apparent diameter
    above d_min_px, fully inside the image: (pool index (m,), uv (m, 2), D_px (m,))."""
    idx, uv, d, _ = nav.project(view.r_CM_M_m, view.C_MC, d_min_px)
    inside = np.all((uv - 0.5 * d[:, None] > 0.0) & (uv + 0.5 * d[:, None] < nav.N), axis=1) & (d > d_min_px)
    return idx[inside], uv[inside], d[inside]


def fix_pixels(nav, fix) -> np.ndarray:
    """Measured pixel coordinates (n, 2) of a CraterFix's lines of sight."""
    return 0.5 * nav.N + nav.f * fix.los_C[:, :2] / fix.los_C[:, 2:3]


def fix_pool(cat: CraterCatalogue, fix) -> np.ndarray:
    """Pool indices (n,) of a fix's matched craters (by their true centres)."""
    pool = cat.pool_r[: cat.n_pool]
    return np.array([int(np.argmin(np.linalg.norm(pool - r, axis=1))) for r in fix.r_true_M_m], dtype=np.int64)


def crater_figures(seeds, n_views: int, resolution_px: int = 512) -> dict:
    """ImageAbsNav (defaults, every match kept) on n_views crater views per seed: the detection
    rate and centre errors of the craters ``crater_truth`` counts, the errors of every good
    match by apparent diameter, the sigma model a + b D_px fitted to them (weighted by count),
    the false matches and the median time per image."""
    from atlas_sen.params import ImageAbsNavParams
    from atlas_sen.vision.craters import ImageAbsNav

    ap = AbsNavParams()
    ip = ImageAbsNavParams(max_craters=100000)
    n_truth = n_found = n_false = n_matched = 0
    err_truth, errs, times = [], [], []
    for seed in seeds:
        cat = catalogue(seed)
        cam = CameraRenderer(CameraRenderParams(resolution_px=resolution_px), ap.fov_deg, R_MOON_MEAN_M, seed, cat)
        nav = ImageAbsNav(ip, cat, ap.fov_deg, resolution_px)
        for view in crater_views(cam, n_views, ap):
            t0 = time.perf_counter()
            fix = nav.measure(view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m)
            times.append(time.perf_counter() - t0)
            uv = fix_pixels(nav, fix)
            pool = fix_pool(cat, fix)
            d_px = cat.pool_D[pool] * nav.f / np.linalg.norm(fix.r_true_M_m - view.r_CM_M_m, axis=1)
            n_matched += len(pool)
            n_false += int(fix.false_match.sum())
            good = ~fix.false_match
            errs += [(e[0], e[1], d) for e, d in zip((uv - fix.uv_true_px)[good], d_px[good])]
            idx, uv_t, _ = crater_truth(nav, view)
            n_truth += len(idx)
            for k, i in enumerate(idx):
                hit = np.nonzero((pool == i) & good)[0]
                if hit.size:
                    n_found += 1
                    err_truth.append(uv[hit[0]] - uv_t[k])
    e = np.array(errs)
    et = np.linalg.norm(np.array(err_truth), axis=1)
    bins = [6, 8, 10, 14, 20, 30, 50, 80, 256]
    rows, centres, sig = [], [], []
    for lo, hi in zip(bins[:-1], bins[1:]):
        m = (e[:, 2] >= lo) & (e[:, 2] < hi)
        if m.sum() < 5:
            continue
        q = e[m, :2]
        q = q[np.linalg.norm(q, axis=1) < 3.0]  # gross errors (overlaps) left out of the sigma
        s = float(np.sqrt(np.mean(q * q)))
        rows.append((lo, hi, int(m.sum()), s, float(1.4826 * np.median(np.abs(q)))))
        centres.append(float(np.median(e[m, 2])))
        sig.append(s)
    b, a = np.polyfit(centres, sig, 1, w=np.sqrt([r[2] for r in rows]))
    return dict(
        detection_rate=n_found / max(n_truth, 1),
        n_truth=n_truth,
        median_centre_error_px=float(np.median(et)),
        p90_centre_error_px=float(np.percentile(et, 90)),
        n_matched=n_matched,
        n_false=n_false,
        bins=rows,
        sigma_fit=(float(a), float(b)),
        ms_per_image=1e3 * float(np.median(times)),
    )


def vo_figures(seeds, resolution_px: int = 512) -> dict:
    """ImageVo (defaults) on the terminal descent of each seed: the direction errors against
    the truth and the reported sigma, the performance model's errors on the same poses (at
    the image's resolution and as flown), the tracking errors (``track_errors``) and the
    median time per image."""
    from atlas_sen.params import ImageVoParams
    from atlas_sen.relnav import RelNavModel
    from atlas_sen.vision.features import ImageVo

    rp = RelNavParams()
    err, perf, perf_1024, track, times, lost = [], [], [], [], [], 0
    for seed in seeds:
        cam = CameraRenderer(
            CameraRenderParams(resolution_px=resolution_px), rp.fov_deg, R_MOON_MEAN_M, seed, catalogue(seed)
        )
        vo = ImageVo(ImageVoParams(), rp.fov_deg, resolution_px)
        models = (
            (RelNavModel(RelNavParams(resolution_px=resolution_px), stream(seed, "sen", "vo")), perf),
            (RelNavModel(rp, stream(seed, "sen", "vo")), perf_1024),
        )
        views = {}
        for view in vo_descent(cam, p=rp):
            t_ns = int(round(view.t_s * 1e9))
            views[t_ns] = view
            t0 = time.perf_counter()
            r = vo.measure(view.image, view.r_CM_M_m, view.C_MC, t_ns, view.altitude_m)
            times.append(time.perf_counter() - t0)
            lost += int(r.tracking_lost)
            if r.valid:
                err.append((math.acos(min(1.0, float(r.u_motion_C @ r.u_true_C))), r.sigma_rad))
            for m, out in models:
                q = m.measure(view.pose, t_ns)
                if q.valid:
                    out.append(math.acos(min(1.0, float(q.u_motion_C @ q.u_true_C))))
            if r.t_prev_key_ns != t_ns and r.t_prev_key_ns in views:
                track.append(track_errors(vo.f, *vo.tracked, views[r.t_prev_key_ns], view))
    e = np.array(err)
    ratio = e[:, 0] / e[:, 1]
    tr = np.concatenate(track) if track else np.zeros((0, 2))
    tr = tr[np.linalg.norm(tr, axis=1) < 3.0]  # gross errors (occlusions, lost texture) left out
    return dict(
        n_valid=len(e),
        tracking_lost=lost,
        median_error_rad=float(np.median(e[:, 0])),
        p90_error_rad=float(np.percentile(e[:, 0], 90)),
        median_sigma_rad=float(np.median(e[:, 1])),
        median_error_over_sigma=float(np.median(ratio)),
        within_3_sigma=float(np.mean(ratio <= 3.0)),
        perf_model_512_median_rad=float(np.median(perf)),
        perf_model_1024_median_rad=float(np.median(perf_1024)),
        track_error_rms_px=float(np.sqrt(np.mean(tr * tr))) if len(tr) else math.nan,
        track_error_robust_px=float(1.4826 * np.median(np.abs(tr))) if len(tr) else math.nan,
        ms_per_image=1e3 * float(np.median(times)),
    )


def track_errors(f_px: float, x_key_C: np.ndarray, uv: np.ndarray, key: View, view: View) -> np.ndarray:
    """Per-axis pixel errors (n, 2) of tracks at uv (n, 2) in view against the true image of
    the surface points under their key-frame bearings x_key_C (n, 3) (the key view's rendered
    depth, bilinear between pixel centres)."""
    N = key.image.shape[0]
    uv_key = 0.5 * N + f_px * x_key_C[:, :2] / x_key_C[:, 2:3]
    g = np.clip(uv_key - 0.5, 0.0, N - 1.000001)
    i, j = g[:, 0].astype(np.int64), g[:, 1].astype(np.int64)
    tx, ty = g[:, 0] - i, g[:, 1] - j
    d = key.depth_m
    z = (d[j, i] * (1 - tx) + d[j, i + 1] * tx) * (1 - ty) + (d[j + 1, i] * (1 - tx) + d[j + 1, i + 1] * tx) * ty
    ok = np.isfinite(z)
    P = key.r_CM_M_m + (z[ok, None] / x_key_C[ok, 2:3]) * (x_key_C[ok] @ key.C_MC.T)
    q = (P - view.r_CM_M_m) @ view.C_MC
    return uv[ok] - (0.5 * N + f_px * q[:, :2] / q[:, 2:3])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sen.vision.evaluate")
    ap.add_argument("what", choices=("craters", "vo"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--views", type=int, default=16, help="crater views per seed (30 km to 3 km)")
    a = ap.parse_args(argv)
    out = crater_figures(a.seeds, a.views) if a.what == "craters" else vo_figures(a.seeds)
    for k, v in out.items():
        if k == "bins":
            print("centre error by apparent diameter: D_px range, n, rms per axis (|e| < 3 px), robust sigma [px]")
            for lo, hi, n, s, rs in v:
                print(f"  {lo:>4}-{hi:<4} {n:>5} {s:.3f} {rs:.3f}")
        else:
            print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
