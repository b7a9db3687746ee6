"""Crater AbsNav: catalogue, projection against an independent computation, FOV, noise statistics."""

import math
from dataclasses import replace

import numpy as np
import pytest

from atlas_sen.absnav import AbsNavModel
from atlas_sen.crater_catalogue import CraterCatalogue
from atlas_sen.params import AbsNavParams, CraterCatalogueParams
from atlas_sen.synthetic import braking_attitude, pose_at
from atlas_core.frames import C_IM, R_MOON_MEAN_M, Site, qconj, rotate
from atlas_core.seeding import stream, stream_key

SITE = Site(-85.0, 30.0, 0.0)


def catalogue(p: CraterCatalogueParams, seed: int) -> CraterCatalogue:
    return CraterCatalogue(
        p,
        seed,
        stream_key("sen", "crater_catalogue"),
        R_MOON_MEAN_M,
        SITE.r_LM_M_m,
        stream(seed, "sen", "crater_map_tie"),
    )


def make(p=None, seed=1):
    p = p or AbsNavParams()
    return AbsNavModel(p, stream(seed, "sen", "craters"), catalogue(p.catalogue, seed))


def exact_params(**kw):
    cat = CraterCatalogueParams(position_sigma_frac=0.0, map_tie_near_m=0.0, map_tie_far_m=0.0)
    base = dict(
        detection_probability=1.0,
        false_match_probability=0.0,
        centroid_sigma_px=0.0,
        centroid_sigma_frac=0.0,
        max_craters=100000,
        catalogue=cat,
    )
    base.update(kw)
    return AbsNavParams(**base)


def braking_pose(alt, x=-20e3, y=0.0, t=50.0, v=(1500.0, 0.0, -30.0), roll=0.0):
    v = np.asarray(v)
    C = braking_attitude(v)
    c, s = math.cos(roll), math.sin(roll)
    C = C @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return pose_at(SITE, t, [x, y, alt], v, C)


def independent_pixels(model, pose, r_M):
    """Pixel coordinates, unit bearing in C, range and cos(emission) of Moon-fixed points, via quaternions."""
    p = model.p
    r_cam_I = pose.r_BI_I + rotate(pose.q_IB, model.r_CB_B)
    f = 0.5 * p.resolution_px / math.tan(math.radians(0.5 * p.fov_deg))
    out = []
    for P in r_M:
        P_I = C_IM(pose.t_s) @ P
        los_I = P_I - r_cam_I
        rng = np.linalg.norm(los_I)
        x_C = rotate(qconj(model.q_BC), rotate(qconj(pose.q_IB), los_I / rng))
        u = 0.5 * p.resolution_px + f * x_C[0] / x_C[2]
        v = 0.5 * p.resolution_px + f * x_C[1] / x_C[2]
        out.append((u, v, x_C, rng, -(los_I @ P_I) / (rng * np.linalg.norm(P_I))))
    return out, f


@pytest.mark.parametrize("alt,roll", [(30000.0, 0.0), (12000.0, 0.2), (5000.0, -0.3), (3200.0, 0.1)])
def test_projection_matches_independent_computation(alt, roll):
    # GIVEN a noise-free camera (every visible crater detected, no catalogue errors)
    m = make(exact_params())
    pose = braking_pose(alt, roll=roll)
    fix = m.measure(pose)
    assert fix.valid and fix.los_C.shape[0] >= 3
    # THEN each line of sight equals the one computed from quaternions, and lies in the image
    pix, f = independent_pixels(m, pose, fix.r_catalogue_M_m)
    N = m.p.resolution_px
    for (u, v, x_C, _, _), los in zip(pix, fix.los_C):
        np.testing.assert_allclose(los, x_C, atol=1e-9)
        assert 0 <= u < N and 0 <= v < N and x_C[2] > 0
    # AND the reported set is exactly the independently visible part of the catalogue
    d_floor = 0.9 * m.p.min_diameter_px * 0.95 * pose.altitude_m / m.f  # below any resolvable size
    r_all, D_all, _ = m.cat.query(pose.r_BM_M / np.linalg.norm(pose.r_BM_M), 2.0 * alt / R_MOON_MEAN_M, d_floor, 1e9)
    pix_all, _ = independent_pixels(m, pose, r_all)
    cos_emax = math.cos(math.radians(m.p.max_emission_deg))
    expected = set()
    for k, (u, v, x_C, rng, cos_e) in enumerate(pix_all):
        dpx = D_all[k] * f / rng
        if (
            x_C[2] > 0
            and 0 <= u < N
            and 0 <= v < N
            and cos_e >= cos_emax
            and dpx * cos_e >= m.p.min_diameter_px
            and dpx <= m.p.max_diameter_px
        ):
            expected.add(tuple(np.round(r_all[k], 3)))
    got = {tuple(np.round(r, 3)) for r in fix.r_catalogue_M_m}
    assert got == expected


def test_outside_field_of_view_never_reported():
    # GIVEN noisy detections from many random poses (no catalogue error, so the true crater is known)
    m = make(exact_params(centroid_sigma_px=0.3, detection_probability=0.9, max_craters=40))
    rng = np.random.default_rng(0)
    N = m.p.resolution_px
    n_checked = 0
    for _ in range(25):
        pose = braking_pose(
            rng.uniform(3500, 60000),
            x=rng.uniform(-100e3, 0),
            y=rng.uniform(-5e3, 5e3),
            roll=rng.uniform(-0.6, 0.6),
            t=rng.uniform(0, 900),
        )
        fix = m.measure(pose)
        pix, _ = independent_pixels(m, pose, fix.r_catalogue_M_m)
        for u, v, x_C, _, _ in pix:
            assert x_C[2] > 0 and 0 <= u < N and 0 <= v < N
            n_checked += 1
    assert n_checked > 300


def test_bearing_noise_statistics_scale_with_gsd():
    p = replace(exact_params(), centroid_sigma_px=0.3, centroid_sigma_frac=0.01, max_craters=200)
    m = make(p)
    gsd_err = {}
    for alt in (25000.0, 5000.0):
        z, ground = [], []
        for k in range(40):
            pose = braking_pose(alt, x=-20e3 + 30.0 * k, t=50.0 + k)
            fix = m.measure(pose)
            uv = fix.uv_true_px
            um = 0.5 * p.resolution_px + m.f * fix.los_C[:, 0] / fix.los_C[:, 2]
            vm = 0.5 * p.resolution_px + m.f * fix.los_C[:, 1] / fix.los_C[:, 2]
            sig_px = fix.sigma_rad * m.f
            z.append(np.concatenate([(um - uv[:, 0]) / sig_px, (vm - uv[:, 1]) / sig_px]))
            # ground error of a bearing at the image centre, in GSD units
            ground.append(np.median(fix.sigma_rad) * pose.altitude_m / fix.gsd_m)
        z = np.concatenate(z)
        # THEN the normalised pixel errors are standard normal
        assert abs(z.mean()) < 4 / math.sqrt(z.size)
        assert z.std() == pytest.approx(1.0, rel=0.05)
        gsd_err[alt] = np.mean(ground)
    # AND the ground error is a fixed fraction of the GSD at both altitudes (of the order of 1 GSD)
    for g in gsd_err.values():
        assert 0.2 < g < 2.0
    assert gsd_err[25000.0] == pytest.approx(gsd_err[5000.0], rel=0.5)


def test_catalogue_errors_and_map_tie():
    cp = CraterCatalogueParams(position_sigma_frac=0.02, map_tie_near_m=1.5, map_tie_far_m=75.0)
    cats = [catalogue(cp, s) for s in range(300)]
    assert np.std([c.tie_near_M_m for c in cats]) == pytest.approx(1.5, rel=0.1)
    assert np.std([c.tie_far_M_m for c in cats]) == pytest.approx(75.0, rel=0.1)
    cat = cats[0]
    up = SITE.r_LM_M_m / np.linalg.norm(SITE.r_LM_M_m)
    r, D, r_cat = cat.query(up, 0.002, 20.0, 1e9)
    e = r_cat - r - cat.map_tie(r)
    # per-crater error: horizontal, sigma = frac x D per axis (chi-square with 2 degrees of freedom)
    assert np.max(np.abs(np.einsum("ij,ij->i", e, r)) / R_MOON_MEAN_M) < 1e-6
    zz = np.linalg.norm(e, axis=1) / (0.02 * D)
    assert np.mean(zz**2) == pytest.approx(2.0, rel=0.15)
    # the map tie is the near value at the site and the far value far away
    np.testing.assert_allclose(cat.map_tie(SITE.r_LM_M_m[None, :])[0], cat.tie_near_M_m, atol=1e-12)
    far = R_MOON_MEAN_M * np.array([[0.0, 0.0, 1.0]])
    np.testing.assert_allclose(cat.map_tie(far)[0], cat.tie_far_M_m, atol=1e-9)


def test_size_frequency_distribution():
    # GIVEN a cap of 50 km radius around the site
    cp = CraterCatalogueParams()
    cat = catalogue(cp, 3)
    up = SITE.r_LM_M_m / np.linalg.norm(SITE.r_LM_M_m)
    rho = 50e3 / R_MOON_MEAN_M
    _, D, _ = cat.query(up, rho, 100.0, 1e9)
    area_km2 = 2 * math.pi * (R_MOON_MEAN_M / 1e3) ** 2 * (1 - math.cos(rho))
    for d in (100.0, 200.0, 400.0, 800.0):
        expect = cp.n_per_km2_at_1km * (d / 1000.0) ** -cp.slope * area_km2
        n = int(np.sum(D >= d))
        # THEN N(>D) follows the power law within Poisson bounds
        assert abs(n - expect) < 4 * math.sqrt(expect) + 2, (d, n, expect)


def test_catalogue_independent_of_query_order():
    a, b = catalogue(CraterCatalogueParams(), 5), catalogue(CraterCatalogueParams(), 5)
    up = SITE.r_LM_M_m / np.linalg.norm(SITE.r_LM_M_m)
    b.query(np.array([0.0, 1.0, 0.0]), 0.01, 50.0, 1e9)  # b has seen another region first
    b.query(up, 0.001, 10.0, 30.0)
    ra, _, ca = a.query(up, 0.005, 30.0, 1e9)
    rb, _, cb = b.query(up, 0.005, 30.0, 1e9)
    np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(ca, cb)
    assert ra.shape[0] > 100
    np.testing.assert_array_equal(a.tile(3, 10, 20)[0], catalogue(CraterCatalogueParams(), 5).tile(3, 10, 20)[0])
    # another seed gives another catalogue
    assert not np.array_equal(catalogue(CraterCatalogueParams(), 6).query(up, 0.005, 30.0, 1e9)[0][:5], ra[:5])


def test_detection_and_false_match_rates():
    base = exact_params()
    m1 = make(base)
    m2 = make(replace(base, detection_probability=0.7, false_match_probability=0.1))
    n_all = n_det = n_false = 0
    for k in range(30):
        pose = braking_pose(8000.0, x=-30e3 + 200.0 * k, t=100.0 + k)
        a, b = m1.measure(pose), m2.measure(pose)
        n_all += a.los_C.shape[0]
        n_det += b.los_C.shape[0]
        n_false += int(b.false_match.sum())
        if b.false_match.any():  # a false match carries another crater's catalogue position
            assert not np.any(np.all(np.isclose(b.r_catalogue_M_m[b.false_match], b.r_true_M_m[b.false_match]), axis=1))
    assert n_det / n_all == pytest.approx(0.7, abs=4 * math.sqrt(0.21 / n_all))
    assert n_false / n_det == pytest.approx(0.1, abs=4 * math.sqrt(0.09 / n_det))


def test_altitude_range():
    m = make()
    assert not m.measure(braking_pose(2500.0)).valid
    assert m.measure(braking_pose(4000.0)).valid
    assert not make(AbsNavParams(max_altitude_m=20000.0)).measure(braking_pose(30000.0)).valid
