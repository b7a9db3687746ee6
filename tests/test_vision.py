"""Image-based navigation (atlas_sen.vision) on rendered images, against independent truth.

Truths: the image of a point moving toward the Sun, a circle's own points, the pinhole
projection of a rendered crater's rim and centre, the catalogue craters of a view projected
in plain numpy, the two-view geometry of exact bearings, the true poses of a rendered
descent and the performance models on the same poses.
"""

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from atlas_core.frames import R_MOON_MEAN_M
from atlas_sen.geometry import focal_px, pixel_rays
from atlas_sen.params import AbsNavParams, CameraRenderParams, ImageAbsNavParams, ImageVoParams, RelNavParams
from atlas_sen.relnav import RelNavModel, solve_translation
from atlas_sen.render.camera import CameraRenderer
from atlas_sen.vision import evaluate as ev
from atlas_sen.vision.craters import ImageAbsNav, detect_craters, fit_circle, sun_image_direction
from atlas_sen.vision.features import ImageVo, ransac_inliers
from atlas_core.seeding import stream

R = R_MOON_MEAN_M
N = 512
FOV = AbsNavParams().fov_deg
F = focal_px(FOV, N)


def enu(site=ev.SITE):
    la, lo = math.radians(site.lat_deg), math.radians(site.lon_deg)
    e = np.array([-math.sin(lo), math.cos(lo), 0.0])
    n = np.array([-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)])
    return e, n, np.array([math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)])


def project(r_C, C_MC, r_M, n=N, f=F):
    q = (np.atleast_2d(r_M) - r_C) @ C_MC
    return n / 2 + f * q[:, :2] / q[:, 2:3]


def measured_pixels(fix, f=F, n=N):
    return n / 2 + f * fix.los_C[:, :2] / fix.los_C[:, 2:3]


# ---------------------------------------------------------------------- detection
def test_the_suns_image_direction_is_where_a_point_moving_sunward_projects():
    # GIVEN a camera tilted 20 deg off nadir, the Sun 10 deg high, and ground points over the image
    e, n, u = enu()
    a = math.radians(20.0)
    z = -math.cos(a) * u + math.sin(a) * e
    x = np.cross(n, z)
    C_MC = np.column_stack([x, np.cross(z, x), z])
    r_C = (R + 5e3) * u
    s = math.cos(math.radians(10.0)) * (0.6 * e + 0.8 * n) + math.sin(math.radians(10.0)) * u
    uv = np.array([[30.0, 40.0], [256.0, 256.0], [480.0, 100.0], [300.0, 500.0]])
    d = pixel_rays(N, F, uv) @ C_MC.T
    P = r_C + 5e3 * d
    # WHEN each point moves 1 m toward the Sun, THEN its image moves along sun_image_direction
    step = project(r_C, C_MC, P + s) - project(r_C, C_MC, P)
    want = step / np.linalg.norm(step, axis=1)[:, None]
    got = sun_image_direction(uv, C_MC.T @ s, N, F)
    assert np.allclose(got, want, atol=2e-4)


def test_a_circle_is_fitted_through_noisy_points_on_half_its_rim():
    # GIVEN 60 points on half a circle (noise 0.05 px) and 4 points 2 px off it
    rng = np.random.default_rng(3)
    c, r = np.array([123.4, 56.7]), 9.3
    ang = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 64)
    pts = c + (r + 0.05 * rng.standard_normal(64))[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    bad = np.array([5, 20, 41, 60])
    pts[bad] += 2.0 * np.column_stack([np.cos(ang[bad]), np.sin(ang[bad])])
    keep, work, out = np.empty(64, dtype=np.int64), np.empty(64), np.empty(5)
    # THEN the fit finds the circle and drops exactly the four
    assert fit_circle(np.ascontiguousarray(pts), 64, keep, work, out)
    assert np.hypot(out[0] - c[0], out[1] - c[1]) < 0.05 and abs(out[2] - r) < 0.03
    assert set(np.nonzero(keep == 0)[0]) == set(bad)
    assert out[3] < 0.08 and out[4] == 60


def lone_crater(D, offset_m, h, relief=0.0):
    """A nadir camera h above the site, x_C east, and one crater of diameter D at (east, north)."""
    e, n, u = enu()
    c = R * u + offset_m[0] * e + offset_m[1] * n
    c = R * c / np.linalg.norm(c)
    p = CameraRenderParams(relief_amplitude_m=relief)
    cam = CameraRenderer(p, FOV, R, 1, craters=(c[None, :], np.array([float(D)])))
    return cam, (R + h) * u, np.column_stack([e, -n, -u]), c


@pytest.mark.parametrize("az, offset", [(90.0, (900.0, -600.0)), (200.0, (-1500.0, 300.0)), (330.0, (0.0, 1800.0))])
def test_a_lone_crater_is_found_on_its_projected_rim_circle(az, offset):
    # GIVEN a 500 m crater (about 35 px) seen at nadir from 10 km, the Sun 10 deg high at az
    D, h = 500.0, 10e3
    cam, r_C, C_MC, c = lone_crater(D, offset, h, relief=0.02)
    s = ev.local_sun(r_C, 10.0, az)
    img = cam.render(r_C, C_MC, s)
    # WHEN craters are detected
    uv, d_px, rms = detect_craters(img, C_MC.T @ s, F, ImageAbsNavParams())
    # THEN one is found on the rim circle: centred on the projection of the rim's centre (the
    # crest 0.04 D above the crater's centre) within 0.3 px (measured: 0.15 px toward the Sun),
    # its diameter the rim's projected diameter within 1 px + 2 % (measured: 0.6-1.2 px wider:
    # the rendered crest is half a grid cell wider on either side)
    assert len(uv) == 1
    rim_c = c + cam.p.crater_rim_ratio * D * c / np.linalg.norm(c)
    want = project(r_C, C_MC, rim_c)[0]
    assert np.hypot(*(uv[0] - want)) < 0.3, (uv[0], want)
    d_want = D * F / np.linalg.norm(rim_c - r_C)
    assert abs(d_px[0] - d_want) < 1.0 + 0.02 * d_want, (d_px[0], d_want)
    assert rms[0] < 0.3


def test_the_rim_circle_is_brought_down_to_the_crater_centre():
    # GIVEN the projected rim centres (0.04 D above) of craters over the image of a nadir camera
    e, n, u = enu()
    r_C, C_MC = (R + 8e3) * u, np.column_stack([e, -n, -u])
    nav = ImageAbsNav(ImageAbsNavParams(), ev.catalogue(1), FOV, N)
    offs = [(0.0, 0.0), (2500.0, 1000.0), (-2800.0, -2600.0)]
    D = np.array([300.0, 800.0, 2000.0])
    c = np.array([R * (R * u + a * e + b * n) / np.linalg.norm(R * u + a * e + b * n) for a, b in offs])
    rim = c + 0.04 * D[:, None] * c / R
    d_px = D * F / np.linalg.norm(rim - r_C, axis=1)
    # THEN rim_to_centre gives the centres' projections
    got = nav.rim_to_centre(project(r_C, C_MC, rim), d_px, r_C, C_MC)
    assert np.abs(got - project(r_C, C_MC, c)).max() < 0.02
    assert np.abs(project(r_C, C_MC, rim) - project(r_C, C_MC, c))[2].max() > 1.0  # the correction matters


# ---------------------------------------------------------------------- crater fixes on a descent
@pytest.fixture(scope="module")
def crater_descent():
    """Six rendered views of the crater camera from 30 km to 3 km (seed 1) and the tools to measure them."""
    cat = ev.catalogue(1)
    cam = CameraRenderer(CameraRenderParams(), FOV, R, 1, cat)
    return cat, list(ev.crater_views(cam, 6))


def catalogued_truth(cat, view, d_min_px=10.0):
    """The catalogue craters of a view (plain numpy): apparent diameter D f / range above
    d_min_px, in front and fully inside the image: (true centres (m, 3), uv (m, 2))."""
    r_C, C_MC = view.r_CM_M_m, view.C_MC
    h = np.linalg.norm(r_C) - R
    up = r_C / np.linalg.norm(r_C)
    r, D, _ = cat.query(up, 1.5 * h * math.tan(math.radians(0.75 * FOV)) / R, d_min_px * h / F, 1e9)
    q = (r - r_C) @ C_MC
    uv = N / 2 + F * q[:, :2] / q[:, 2:3]
    d_px = D * F / np.linalg.norm(r - r_C, axis=1)
    inside = (q[:, 2] > 0) & (d_px > d_min_px) & np.all((uv > d_px[:, None] / 2) & (uv < N - d_px[:, None] / 2), axis=1)
    return r[inside], uv[inside]


def test_the_catalogued_craters_are_found_on_a_descent(crater_descent):
    # GIVEN the rendered descent, 30 km to 3 km, Sun 10 deg
    cat, views = crater_descent
    nav = ImageAbsNav(ImageAbsNavParams(max_craters=100000), cat, FOV, N)
    n_truth, errs, n_false, n_fix = 0, [], 0, 0
    for view in views:
        fix = nav.measure(view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m)
        assert fix.valid
        n_fix += len(fix.los_C)
        n_false += int(fix.false_match.sum())
        uv = measured_pixels(fix)
        r_t, uv_t = catalogued_truth(cat, view)
        n_truth += len(r_t)
        for k in range(len(r_t)):
            hit = np.nonzero((np.abs(fix.r_true_M_m - r_t[k]).max(axis=1) == 0.0) & ~fix.false_match)[0]
            if hit.size:
                errs.append(np.hypot(*(uv[hit[0]] - uv_t[k])))
    # THEN at least 70 % of the catalogued craters larger than 10 px and whole in the image are
    # found, with a median centre error of at most 1 px (measured: 90 %, 0.16 px)
    assert n_truth > 60
    assert len(errs) / n_truth >= 0.7, (len(errs), n_truth)
    assert np.median(errs) <= 1.0, np.median(errs)
    # AND false matches are rare with the true prior
    assert n_false <= 0.02 * n_fix


def test_the_fix_keeps_absnavs_contract(crater_descent):
    cat, views = crater_descent
    view = views[3]
    p = ImageAbsNavParams(max_craters=100000, sigma_frac=0.01)
    fix = ImageAbsNav(p, cat, FOV, N).measure(view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m)
    n = len(fix.los_C)
    assert fix.valid and n > 10
    # unit lines of sight, the catalogue positions of the matched craters, true pixels from the truth
    assert np.allclose(np.linalg.norm(fix.los_C, axis=1), 1.0)
    idx = [int(np.argmin(np.linalg.norm(cat.pool_r[: cat.n_pool] - r, axis=1))) for r in fix.r_true_M_m]
    assert np.array_equal(fix.r_catalogue_M_m, cat.pool_cat[idx])
    assert np.allclose(fix.uv_true_px, project(view.r_CM_M_m, view.C_MC, fix.r_true_M_m))
    assert np.median(np.hypot(*(measured_pixels(fix) - fix.uv_true_px).T)) < 1.0
    assert fix.gsd_m == pytest.approx((np.linalg.norm(view.r_CM_M_m) - R) / F, rel=0.02)  # nadir
    # the sigma model: sigma_px + sigma_frac D_px over f
    d_det = (fix.sigma_rad * F - p.sigma_px) / p.sigma_frac
    assert (d_det >= p.min_diameter_px - 1e-9).all()
    # max_craters keeps the largest detected craters
    few = ImageAbsNav(replace(p, max_craters=5), cat, FOV, N).measure(
        view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m
    )
    assert len(few.los_C) == 5
    top = np.sort(d_det)[-5:]
    assert np.allclose(np.sort((few.sigma_rad * F - p.sigma_px) / p.sigma_frac), top)
    # min_craters and the altitude range
    assert (
        not ImageAbsNav(replace(p, min_craters=n + 1), cat, FOV, N)
        .measure(view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m)
        .valid
    )
    out = ImageAbsNav(replace(p, min_altitude_m=view.altitude_m + 1.0), cat, FOV, N).measure(
        view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m
    )
    assert not out.valid and len(out.los_C) == 0


def test_a_match_to_another_crater_is_flagged(crater_descent):
    # GIVEN a prior attitude 1.2 deg off the truth (about 15 px in the image) and a 40 px gate,
    # so that some detections take a neighbour for their crater
    cat, views = crater_descent
    view = views[2]
    a = math.radians(1.2)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])
    prior = (view.r_CM_M_m, view.C_MC @ tilt)
    p = ImageAbsNavParams(max_craters=100000, match_gate_px=40.0, match_gate_frac=0.0)
    fix = ImageAbsNav(p, cat, FOV, N).measure(
        view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m, prior=prior
    )
    # THEN a match is flagged exactly when the matched crater's true image is not the detection
    off = np.hypot(*(measured_pixels(fix) - fix.uv_true_px).T)
    assert fix.false_match.sum() >= 3 and (~fix.false_match).sum() >= 3, (fix.false_match.sum(), len(off))
    assert np.array_equal(fix.false_match, off > 3.0), np.round(off, 2)


def test_the_same_image_gives_the_same_fix_whatever_the_threads(crater_descent):
    cat, views = crater_descent
    view = views[4]
    args = (view.image, view.r_CM_M_m, view.C_MC, view.sun_dir_M, view.altitude_m)
    a = ImageAbsNav(ImageAbsNavParams(), cat, FOV, N).measure(*args)
    n0 = cv2.getNumThreads()
    try:
        cv2.setNumThreads(1)
        b = ImageAbsNav(ImageAbsNavParams(), cat, FOV, N).measure(*args)
    finally:
        cv2.setNumThreads(n0)
    for name in ("los_C", "r_catalogue_M_m", "sigma_rad", "false_match", "r_true_M_m", "uv_true_px"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


# ---------------------------------------------------------------------- visual odometry
def test_ransac_keeps_the_points_of_the_true_motion():
    # GIVEN 50 points seen from two poses (known rotation), exact bearings, 10 of the second
    # view's bearings replaced by others
    rng = np.random.default_rng(7)
    P = np.column_stack([rng.uniform(-80, 80, 50), rng.uniform(-80, 80, 50), rng.uniform(150, 250, 50)])
    a = 0.05
    R21 = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    c2 = np.array([1.0, -0.5, 3.0])  # camera 2's origin in C1
    x1 = P / np.linalg.norm(P, axis=1)[:, None]
    q = (P - c2) @ R21.T
    x2 = q / np.linalg.norm(q, axis=1)[:, None]
    bad = rng.choice(50, 10, replace=False)
    x2[bad] = x2[rng.permutation(bad)] + 0.02 * rng.standard_normal((10, 3))
    x2 /= np.linalg.norm(x2, axis=1)[:, None]
    # THEN RANSAC keeps exactly the points within 1 px of their epipolar circle of the true
    # motion (the 40, and any replaced one that happens to lie that close)
    thr = 1.0 / 443.0
    t_true = R21 @ c2 / np.linalg.norm(c2)
    y1 = x1 @ R21.T
    dist = np.abs(np.cross(y1, x2) @ t_true) / np.linalg.norm(np.cross(t_true, y1), axis=1)
    assert (dist < thr).sum() >= 40 + 0 and (dist[bad] < thr).sum() <= 2
    inl = ransac_inliers(x1, x2, R21, thr, 200)
    assert np.array_equal(inl, dist < thr)
    t = np.empty(3)
    good = np.setdiff1d(np.arange(50), bad)
    solve_translation(np.ascontiguousarray(x1[good]), np.ascontiguousarray(x2[good]), R21, 1e-3, t)
    assert np.allclose(t, t_true, atol=1e-9)


def test_vo_on_a_rendered_terminal_descent():
    # GIVEN the RelNav camera's images of a terminal descent from 500 m to 50 m at 1 Hz (seed 1)
    rp = RelNavParams()
    cam = CameraRenderer(CameraRenderParams(), rp.fov_deg, R, 1, ev.catalogue(1))
    vo = ImageVo(ImageVoParams(), rp.fov_deg, N)
    twin = ImageVo(ImageVoParams(), rp.fov_deg, N)
    perf = RelNavModel(rp, stream(1, "sen", "vo"))
    err, sig, perf_err, agree, lost, r_cam = [], [], [], [], 0, {}
    for k, view in enumerate(ev.vo_descent(cam, p=rp)):
        t_ns = int(round(view.t_s * 1e9))
        r_cam[t_ns] = view.r_CM_M_m
        r = vo.measure(view.image, view.r_CM_M_m, view.C_MC, t_ns, view.altitude_m)
        if k < 12:  # AND a second tracker on the same images gives the same results
            r2 = twin.measure(view.image.copy(), view.r_CM_M_m, view.C_MC, t_ns, view.altitude_m)
            assert (r2.valid, r2.n_features, r2.t_prev_key_ns, r2.sigma_rad) == (
                r.valid,
                r.n_features,
                r.t_prev_key_ns,
                r.sigma_rad,
            )
            assert np.array_equal(r2.u_motion_C, r.u_motion_C)
        q = perf.measure(view.pose, t_ns)
        lost += int(r.tracking_lost)
        agree.append(q.valid == r.valid)
        if r.valid:
            # the truth direction is the camera's displacement since the key-frame, in C
            want = view.C_MC.T @ (view.r_CM_M_m - r_cam[r.t_prev_key_ns])
            assert np.allclose(r.u_true_C, want / np.linalg.norm(want), atol=1e-9)
            err.append(math.acos(min(1.0, float(r.u_motion_C @ r.u_true_C))))
            sig.append(r.sigma_rad)
            assert r.n_features >= ImageVoParams().min_features
        if q.valid:
            perf_err.append(math.acos(min(1.0, float(q.u_motion_C @ q.u_true_C))))
    err, sig = np.array(err), np.array(sig)
    # THEN the track holds, and the key-frames close where the performance model's do
    assert lost == 0
    assert len(err) >= 0.9 * len(perf_err) and np.mean(agree) >= 0.9
    # AND the direction is within three reported sigmas in most frames (measured: 100 %, median
    # error / sigma 0.91), its median no worse than 1.5 x the performance model's as flown
    # (1024 px, 0.5 px noise; measured: 0.0031 rad against 0.0066 rad)
    ratio = err / sig
    assert np.mean(ratio <= 3.0) >= 0.8, np.mean(ratio <= 3.0)
    assert np.median(ratio) <= 2.0, np.median(ratio)
    assert np.median(err) <= 1.5 * np.median(perf_err), (np.median(err), np.median(perf_err))


def test_vo_outside_its_altitude_range_is_invalid_and_a_held_track_is_lost():
    rp = RelNavParams()
    cam = CameraRenderer(CameraRenderParams(), rp.fov_deg, R, 1, ev.catalogue(1))
    views = ev.vo_descent(cam, t_end_s=1.0, p=rp)
    vo = ImageVo(ImageVoParams(max_altitude_m=480.0), rp.fov_deg, N)
    a = next(views)
    r = vo.measure(a.image, a.r_CM_M_m, a.C_MC, 0, a.altitude_m)
    assert not r.valid and not r.tracking_lost and r.n_features == 0  # 500 m: above the range
    vo = ImageVo(ImageVoParams(), rp.fov_deg, N)
    r = vo.measure(a.image, a.r_CM_M_m, a.C_MC, 0, a.altitude_m)
    assert not r.valid and not r.tracking_lost and r.n_features >= 30  # the first key-frame
    b = next(views)
    r = vo.measure(b.image, b.r_CM_M_m, b.C_MC, 10**9, 2.0)  # below the range with a track held
    assert not r.valid and r.tracking_lost
