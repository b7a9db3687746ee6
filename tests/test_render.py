"""Rendered camera images against independent truth.

Truths: the Lommel-Seeliger value of a bare sphere at every pixel (numpy ray-sphere), the
pinhole projection of a crater's centre, the analytic shadow of a paraboloid bowl, the shadow
mask of a crater cast ray by ray in plain numpy, the limb, AbsNav's own projection of the
catalogue craters, and the bytes of repeated renders.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from atlas_core.frames import R_MOON_MEAN_M
from atlas_core.seeding import stream
from atlas_sen.absnav import AbsNavModel
from atlas_sen.params import AbsNavParams, CameraRenderParams, CraterCatalogueParams
from atlas_sen.render import surface as sf
from atlas_sen.render.camera import CameraRenderer, sun_direction_M
from atlas_sen.synthetic import braking_attitude, pose_at
from tests.test_sen_absnav import SITE, catalogue, exact_params

R = R_MOON_MEAN_M
BARE = CameraRenderParams(relief_amplitude_m=0.0)
LAT, LON = SITE.lat_deg, SITE.lon_deg


def enu(lat=LAT, lon=LON):
    """(east, north, up) unit vectors in M at (lat, lon)."""
    la, lo = math.radians(lat), math.radians(lon)
    e = np.array([-math.sin(lo), math.cos(lo), 0.0])
    n = np.array([-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)])
    u = np.array([math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)])
    return e, n, u


def nadir_camera(h, lat=LAT, lon=LON):
    """Camera h [m] above the sphere at (lat, lon), boresight down, x_C east (so y_C south)."""
    e, n, u = enu(lat, lon)
    return (R + h) * u, np.column_stack([e, -n, -u])


def sun(e_deg, az_deg, lat=LAT, lon=LON):
    e, n, u = enu(lat, lon)
    a, b = math.radians(e_deg), math.radians(az_deg)
    return math.cos(a) * (math.sin(b) * e + math.cos(b) * n) + math.sin(a) * u


def pixel_rays_M(C_MC, N, f):
    """Unit rays (N, N, 3) in M of the pixel centres (row v, column u), independently of the renderer."""
    c = np.arange(N) + 0.5
    u, v = np.meshgrid(c, c)
    d_C = np.stack([(u - N / 2) / f, (v - N / 2) / f, np.ones_like(u)], axis=-1)
    d = d_C @ C_MC.T
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def sphere_hits(o, d, radius):
    b = d @ o
    disc = b * b - (o @ o - radius * radius)
    t = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
    return np.where((disc >= 0) & (t > 0), t, np.nan)


def project(r_C, C_MC, f, N, r_M):
    q = (np.asarray(r_M) - r_C) @ C_MC
    return N / 2 + f * q[..., 0] / q[..., 2], N / 2 + f * q[..., 1] / q[..., 2]


def renderer(p=BARE, fov=40.0, craters=None, catalogue=None, seed=1, f=None):
    if craters is None and catalogue is None:
        craters = (np.zeros((0, 3)), np.zeros(0))
    if f is not None:
        fov = 2.0 * math.degrees(math.atan(0.5 * p.resolution_px / f))
    return CameraRenderer(p, fov, R, seed, catalogue=catalogue, craters=craters)


def expected_dn(p, mu0, mu):
    i = np.where(mu0 > 0, p.albedo * mu0 / (mu0 + np.maximum(mu, 0.0)), 0.0)
    return np.minimum(255, np.floor(255.0 * i / p.white_reflectance + 0.5))


@pytest.mark.parametrize("h, e_deg, az", [(30e3, 30.0, 40.0), (100.0, 12.0, 200.0), (3e3, 60.0, 300.0)])
def test_a_bare_sphere_at_nadir_has_the_lommel_seeliger_value_at_every_pixel(h, e_deg, az):
    # GIVEN a sphere without craters or relief seen at nadir, lit from (e_deg, az)
    p = replace(BARE, resolution_px=128)
    cam = renderer(p)
    r_C, C_MC = nadir_camera(h)
    s = sun(e_deg, az)
    img = cam.render(r_C, C_MC, s)
    # THEN every pixel is I = A mu0 / (mu0 + mu) of the sphere where its ray meets it, within quantisation
    d = pixel_rays_M(C_MC, 128, cam.f)
    t = sphere_hits(r_C, d, R)
    assert np.isfinite(t).all()
    n = r_C + t[..., None] * d
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    want = expected_dn(p, n @ s, -(n * d).sum(axis=-1))
    err = np.abs(img.astype(float) - want)
    assert err.max() <= 1.0
    assert (err == 0).mean() > 0.97
    # AND the depth is the ray's z_C to the sphere
    assert np.allclose(cam.depth_m, t * (d @ C_MC[:, 2]), rtol=1e-6)


def test_the_sky_is_black_beyond_the_limb():
    # GIVEN a camera 20 km up looking at the horizon (boresight 1 deg below it), the Sun behind it
    p = replace(BARE, resolution_px=96)
    e, n, u = enu()
    h = 20e3
    r_C = (R + h) * u
    dip = math.acos(R / (R + h)) + math.radians(1.0)
    z = math.cos(dip) * n - math.sin(dip) * u
    y = -(math.sin(dip) * n + math.cos(dip) * u)
    C_MC = np.column_stack([np.cross(y, z), y, z])
    s = sun(40.0, 180.0)  # from the south: behind
    cam = renderer(p, fov=40.0)
    img = cam.render(r_C, C_MC, s)
    # THEN the pixels whose rays miss the sphere are 0, and those that meet it are lit
    t = sphere_hits(r_C, pixel_rays_M(C_MC, 96, cam.f), R)
    sky = ~np.isfinite(t)
    assert 0.2 < sky.mean() < 0.8
    assert (img[sky] == 0).all()
    assert np.isinf(cam.depth_m[sky]).all()
    assert (img[~sky] > 0).mean() > 0.99


def crater_scene(D, offset_m=(0.0, 0.0), h=10e3, N=256, fov=40.0):
    """A nadir camera h above the site and one crater of diameter D at (east, north) offset."""
    e, n, u = enu()
    c = R * u + offset_m[0] * e + offset_m[1] * n
    c = R * c / np.linalg.norm(c)
    p = replace(BARE, resolution_px=N)
    cam = renderer(p, fov=fov, craters=(c[None, :], np.array([float(D)])))
    r_C, C_MC = nadir_camera(h)
    return cam, r_C, C_MC, c


def four_sun_centroid(cam, r_C, C_MC, suns):
    """Centroid (u, v) [px] of a crater's signature: the summed |departure| of its renders
    under the Suns from those of the bare sphere."""
    flat = renderer(cam.p, fov=None, f=cam.f)
    acc = sum(np.abs(cam.render(r_C, C_MC, s).astype(float) - flat.render(r_C, C_MC, s)) for s in suns)
    v, u = np.mgrid[0 : cam.N, 0 : cam.N] + 0.5
    return (acc * u).sum() / acc.sum(), (acc * v).sum() / acc.sum()


def rim_centroid(cam, r_C, C_MC, D):
    """Centroid (u, v) [px] of the rim: the pixels weighted by how far their rendered surface
    point (from the depth) rises above half the rim height (a band about the rim circle)."""
    d = pixel_rays_M(C_MC, cam.N, cam.f)
    t = cam.depth_m / (d @ C_MC[:, 2])
    P = r_C + t[..., None] * d
    w = np.maximum(0.0, np.linalg.norm(P, axis=-1) - R - 0.5 * cam.p.crater_rim_ratio * D)
    v, u = np.mgrid[0 : cam.N, 0 : cam.N] + 0.5
    assert (w > 0).sum() > 30
    return (w * u).sum() / w.sum(), (w * v).sum() / w.sum()


def test_a_crater_is_drawn_where_its_centre_projects():
    # GIVEN a 1.2 km crater 2.7 deg off the boresight, rendered under four Suns 90 deg apart
    cam, r_C, C_MC, c = crater_scene(1200.0, offset_m=(400.0, -250.0))
    uc, vc = four_sun_centroid(cam, r_C, C_MC, [sun(35.0, az) for az in (0.0, 90.0, 180.0, 270.0)])
    # THEN the centre of its shading is the crater centre's pinhole projection, within half a pixel
    u0, v0 = project(r_C, C_MC, cam.f, cam.N, c)
    assert abs(uc - u0) < 0.5 and abs(vc - v0) < 0.5, (uc, vc, u0, v0)
    # AND far off the boresight (10 deg), its rim circle is centred on it within a third of a pixel
    cam, r_C, C_MC, c = crater_scene(1200.0, offset_m=(1500.0, -900.0))
    cam.render(r_C, C_MC, sun(35.0, 0.0))
    uc, vc = rim_centroid(cam, r_C, C_MC, 1200.0)
    u0, v0 = project(r_C, C_MC, cam.f, cam.N, c)
    assert abs(uc - u0) < 0.33 and abs(vc - v0) < 0.33, (uc, vc, u0, v0)


@pytest.mark.parametrize("e_deg", [8.0, 15.0, 30.0])
def test_the_shadow_in_a_bowl_has_the_length_of_a_paraboloid_shadow(e_deg):
    # GIVEN a 4 km crater at nadir, the Sun at e_deg from the east
    D = 4000.0
    cam, r_C, C_MC, c = crater_scene(D, h=15e3, N=256)
    img = cam.render(r_C, C_MC, sun(e_deg, 90.0))
    # THEN along the row through its centre the shadow runs from the east rim to where the ray
    # grazing it meets the paraboloid z = d ((x/R)^2 - 1) below the rim: x_s = R^2 tan(e) / d - R
    e, n, u = enu()
    Rc, d = D / 2, cam.p.crater_depth_ratio * D
    h_rim = cam.p.crater_rim_ratio * D
    x_s = Rc * Rc * math.tan(math.radians(e_deg)) / d - Rc
    z_s = d * ((x_s / Rc) ** 2 - 1.0)
    rim = c + Rc * e + h_rim * u
    end = c + x_s * e + (h_rim + z_s) * u
    u_rim, v_c = project(r_C, C_MC, cam.f, cam.N, rim)
    u_end, _ = project(r_C, C_MC, cam.f, cam.N, end)
    u_west, _ = project(r_C, C_MC, cam.f, cam.N, c - Rc * e + h_rim * u)
    row = img[int(v_c)]
    cols = np.arange(cam.N) + 0.5
    dark = (cols > u_west + 1) & (cols < u_rim - 1) & (row == 0)
    first_dark = cols[dark].min()
    assert abs(first_dark - u_end) < 1.5, (first_dark, u_end, u_rim)
    assert (row[(cols > u_end + 1) & (cols < u_rim - 1)] == 0).all()
    assert (row[(cols < u_end - 1) & (cols > u_west + 1)] > 0).all()


def crater_surface(x, y, D, p):
    """Analytic heights of one crater at the origin of G on the sphere (the model's formula)."""
    Rc = D / 2
    rr = x * x + y * y
    d, h, reach = p.crater_depth_ratio * D, p.crater_rim_ratio * D, p.ejecta_reach_radii * Rc
    tail = (Rc / reach) ** 3
    r = np.sqrt(rr)
    out = np.where(rr <= Rc * Rc, h - d + d * rr / Rc**2, h * ((Rc / np.maximum(r, 1e-9)) ** 3 - tail) / (1 - tail))
    out = np.where(r >= reach, 0.0, out)
    return out - rr / (R + np.sqrt(R * R - rr))


def test_the_shadowed_pixels_match_a_ray_by_ray_computation():
    # GIVEN a 900 m crater at nadir under a 14 deg Sun from azimuth 35 deg, a 64 px image
    D, N = 900.0, 64
    cam, r_C, C_MC, c = crater_scene(D, h=4e3, N=N, fov=30.0)
    s_M = sun(14.0, 35.0)
    img = cam.render(r_C, C_MC, s_M)
    # WHEN each pixel's ray is marched in plain numpy to the analytic surface, and from its hit
    # a ray toward the Sun is marched for any terrain above it
    e, n, u = enu()
    G = np.column_stack([e, n, u])
    o = (r_C - R * u) @ G
    d = pixel_rays_M(C_MC, N, cam.f).reshape(-1, 3) @ G
    s = s_M @ G
    t_lo, t_hi = np.full(len(d), 3000.0), np.full(len(d), 5500.0)
    for _ in range(60):  # bisection on above/below; the view is steep enough to have a single crossing
        t = 0.5 * (t_lo + t_hi)
        q = o + t[:, None] * d
        above = q[:, 2] > crater_surface(q[:, 0], q[:, 1], D, cam.p)
        t_lo, t_hi = np.where(above, t, t_lo), np.where(above, t_hi, t)
    q = o + t_hi[:, None] * d
    eps = 0.05
    gx = (crater_surface(q[:, 0] + eps, q[:, 1], D, cam.p) - crater_surface(q[:, 0] - eps, q[:, 1], D, cam.p)) / (
        2 * eps
    )
    gy = (crater_surface(q[:, 0], q[:, 1] + eps, D, cam.p) - crater_surface(q[:, 0], q[:, 1] - eps, D, cam.p)) / (
        2 * eps
    )
    nrm = np.column_stack([-gx, -gy, np.ones_like(gx)])
    mu0 = (nrm @ s) / np.linalg.norm(nrm, axis=1)
    blocked = np.zeros(len(d), dtype=bool)
    for step in np.linspace(1.0, 3.0 * D, 600):
        w = q + np.array([0.0, 0.0, 0.01]) + step * s  # lifted 1 cm off the surface
        blocked |= w[:, 2] < crater_surface(w[:, 0], w[:, 1], D, cam.p)
    dark_truth = ((mu0 <= 0) | blocked).reshape(N, N)
    dark = img == 0
    # THEN the renderer's dark pixels are the same, but for a few on the shadow's edge
    assert 0.05 < dark_truth.mean() < 0.5, dark_truth.mean()
    assert abs(dark.mean() - dark_truth.mean()) < 0.01, (dark.mean(), dark_truth.mean())
    assert (dark != dark_truth).mean() < 0.03, (dark != dark_truth).mean()


def test_catalogue_craters_are_drawn_where_absnav_projects_them():
    # GIVEN the crater camera at its nominal braking pose (10 km) and the catalogue of the run
    ap = exact_params(max_craters=40)
    cat = catalogue(ap.catalogue, 3)
    ab = AbsNavModel(ap, stream(3, "sen", "craters"), cat)
    v = np.array([1200.0, 0.0, -30.0])
    pose = pose_at(SITE, 40.0, [-8000.0, 0.0, 10000.0], v, braking_attitude(v))
    fix = ab.measure(pose)
    assert fix.valid
    r_C, C_MC = ab.camera_pose(pose)
    # WHEN three of its detected craters far from the image centre (but whole in the image) are
    # each rendered alone at AbsNav's resolution
    p = replace(BARE, resolution_px=ap.resolution_px)
    idx = [int(np.argmin(np.linalg.norm(cat.pool_r[: cat.n_pool] - r, axis=1))) for r in fix.r_true_M_m]
    D_px = cat.pool_D[idx] * ab.f / np.linalg.norm(fix.r_true_M_m - r_C, axis=1)
    inside = np.all((fix.uv_true_px > D_px[:, None] + 2) & (fix.uv_true_px < 1022 - D_px[:, None]), axis=1)
    far = np.argsort(-np.linalg.norm(fix.uv_true_px - 512.0, axis=1))
    for k in [k for k in far if inside[k]][:3]:
        D = float(cat.pool_D[idx[k]])
        cam = renderer(p, fov=ap.fov_deg, craters=(fix.r_true_M_m[k][None, :], np.array([D])))
        cam.render(r_C, C_MC, sun_direction_M(LAT, LON, 35.0, 0.0))
        uc, vc = rim_centroid(cam, r_C, C_MC, D)
        # THEN its rim circle is centred on AbsNav's true pixel coordinates, within a pixel
        assert np.hypot(uc - fix.uv_true_px[k, 0], vc - fix.uv_true_px[k, 1]) < 1.0, (k, uc, vc, fix.uv_true_px[k])


def braking_view():
    ab = AbsNavModel(AbsNavParams(), stream(1, "sen", "craters"), None)
    v = np.array([1500.0, 0.0, -30.0])
    return ab.camera_pose(pose_at(SITE, 50.0, [-20e3, 0.0, 12e3], v, braking_attitude(v)))


def test_renders_are_bit_identical_whatever_was_rendered_before():
    # GIVEN two catalogues of the same seed, one of which has served other views first
    def cat():
        return catalogue(CraterCatalogueParams(), 5)

    p = CameraRenderParams(resolution_px=128)
    s = sun_direction_M(LAT, LON, 10.0, 90.0)
    r_C, C_MC = braking_view()
    fresh = CameraRenderer(p, 40.0, R, 5, cat())
    first = fresh.render(r_C, C_MC, s)
    used_cat = cat()
    used = CameraRenderer(p, 40.0, R, 5, used_cat)
    for dx in (-3000.0, 2500.0):
        used.render(r_C + np.array([dx, 0.0, 500.0]), C_MC, s)
    CameraRenderer(replace(p, resolution_px=64), 60.0, R, 5, used_cat).render(r_C, C_MC, s)
    # THEN the view renders to the same bytes, again and after the others
    assert np.array_equal(first, fresh.render(r_C, C_MC, s))
    assert np.array_equal(first, used.render(r_C, C_MC, s))
    assert first.std() > 5.0  # craters and relief, not a blank


def test_the_relief_chart_is_moon_fixed():
    # GIVEN a grid tangent 3 km east of the site, its x axis turned 30 deg from east
    model = sf.SurfaceModel(CameraRenderParams(), R, 7, None, site_unit_M=enu()[2])
    e, n, u = enu()
    u2 = (R * u + 3000.0 * e) / np.linalg.norm(R * u + 3000.0 * e)
    C_MG = sf.tangent_frame(u2, math.cos(0.5) * e + math.sin(0.5) * n)
    chart = model._chart_vector(u2, C_MG)
    px, py = np.empty((5, 7)), np.empty((5, 7))
    sf.chart_coords(px, py, -300.0, -200.0, 100.0, R, chart)
    # THEN a node's chart coordinates are its sphere point's east and north coordinates at the site
    x, y = np.meshgrid(-300.0 + 100.0 * np.arange(7), -200.0 + 100.0 * np.arange(5))
    drop = -(x * x + y * y) / (R + np.sqrt(R * R - x * x - y * y))
    P = R * u2 + x[..., None] * C_MG[:, 0] + y[..., None] * C_MG[:, 1] + drop[..., None] * u2
    assert np.allclose(np.linalg.norm(P, axis=-1), R, atol=1e-6)
    assert np.allclose(px, P @ e, atol=1e-6) and np.allclose(py, P @ n, atol=1e-6)


@pytest.mark.parametrize("max_wave_m", [32.0, 1024.0])
def test_overlapping_grids_carry_the_same_relief(max_wave_m):
    # GIVEN two grids of 2 m cells on the same tangent plane, the second offset by (25, 40) nodes
    p = CameraRenderParams(relief_max_wavelength_m=max_wave_m)
    model = sf.SurfaceModel(p, R, 7, None, site_unit_M=enu()[2])
    u = enu()[2]
    none = (np.zeros((0, 3)), np.zeros(0))
    a = model.build(u, -200.0, -200.0, 2.0, 201, 201, craters=none).relief_m()
    b = model.build(u, -150.0, -120.0, 2.0, 151, 121, craters=none).relief_m()
    diff = a[40:161, 25:176] - b
    if max_wave_m <= 32.0:
        # THEN with every octave on the full grid (wavelengths <= 16 cells) they agree bit for bit
        assert np.array_equal(a[40:161, 25:176], b)
    else:
        # AND with the longer octaves on the coarser levels, up to their bilinear upsampling
        assert np.sqrt(np.mean(diff**2)) < 0.03 * b.std()
    # AND a rebuild is bit-identical
    assert np.array_equal(a, model.build(u, -200.0, -200.0, 2.0, 201, 201, craters=none).relief_m())
    assert b.std() > 0.05


def test_the_hash_is_the_same_compiled_and_interpreted():
    # GIVEN lattice nodes with negative and large coordinates (the products wrap in int64)
    ix = np.array([-(2**40), -7, 0, 3, 2**31 + 5, 2**33 - 1])
    for x in ix:
        for key in (0, 1, 0xFFFFFFFF):
            assert sf.mix32(int(x) & sf.M32) == sf.mix32.py_func(int(x) & sf.M32)
            assert sf.lattice_value(int(x), -int(x) - 3, key) == sf.lattice_value.py_func(int(x), -int(x) - 3, key)


def test_a_ray_over_the_grid_edge_meets_the_sphere():
    # GIVEN a grid 40 m below the sphere (a uniform bowl floor), seen obliquely from 1 km so that
    # rays pass over its far edge, and a Sun high behind the camera
    from atlas_sen.render import raycast as rc

    N, R_ = 64, R
    e, n, u = enu()
    r_C = (R_ + 1000.0) * u
    a = math.radians(60.0)  # boresight 60 deg from nadir, toward the north
    z_C = math.sin(a) * n - math.cos(a) * u
    C_MC = np.column_stack([e, np.cross(z_C, e), z_C])
    f = 0.5 * N / math.tan(math.radians(30.0))
    nx, ny, dx = 200, 200, 20.0
    x0, y0 = -2000.0, -500.0
    z = np.empty((ny, nx))
    sf.fill_sphere(z, x0, y0, dx, R_)
    z -= 40.0
    C_MG = np.column_stack([e, n, u])
    o = (r_C - R_ * u) @ C_MG
    C_GC = np.ascontiguousarray(C_MG.T @ C_MC)
    s_G = np.ascontiguousarray(C_MG.T @ sun(60.0, 180.0))
    pu, pv, pz, S = (np.empty((ny, nx)) for _ in range(4))
    zbuf, tri = np.empty((N, N)), np.empty((N, N), dtype=np.int64)
    img, depth = np.empty((N, N), dtype=np.uint8), np.empty((N, N))
    rc.project_nodes(z, x0, y0, dx, o, C_GC, f, N / 2, N / 2, pu, pv, pz)
    rc.visible_triangles(pu, pv, pz, 1e-6 * dx, zbuf, tri)
    rc.shadow_heights(z, dx, s_G, np.empty(nx + ny + 4), S)
    rc.shade(z, x0, y0, dx, S, R_, o, C_GC, f, N / 2, N / 2, zbuf, tri, s_G, 0.12, 255 / 0.06, img, depth, np.zeros(2))
    # THEN every pixel whose ray meets the sphere is lit: on the grid, or on the sphere past its edge
    t = sphere_hits(r_C, pixel_rays_M(C_MC, N, f), R_)
    over = np.isfinite(t) & (tri < 0)
    assert over.sum() > 100 and (tri >= 0).sum() > 100
    assert (img[np.isfinite(t)] > 0).all()
    assert (img[~np.isfinite(t)] == 0).all()
