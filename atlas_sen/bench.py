"""Timings of atlas_sen: microseconds per call of each sensor model and of the adapter.

``bench()`` returns a dict of figures: ``<sensor>_us`` per model call at a representative
pose (AbsNav over a braking pass from 30 km to 3 km, so tile generation is included),
and ``adapter_step_us`` / ``adapter_900s_s`` for SenModule stepped at 8 Hz over a
synthetic 900 s descent with the standard links (the sensors that fly by default).
``render_<N>_ms`` is a rendered image (atlas_sen.render, surface included) of the crater
camera at a braking pose (15 km, nadir), ``render_low_<N>_ms`` of the RelNav camera at 100 m
(vertical attitude), Sun 10 deg, N = 512 and 1024 px: the mean of 3 after a first render of
the view (``render_1024_first_ms``: that first one, with the catalogue tiles it draws).
"""

from __future__ import annotations

import time

import numpy as np

from atlas_sen.absnav import AbsNavModel
from atlas_sen.crater_catalogue import CraterCatalogue
from atlas_sen.hda import HdaModel
from atlas_sen.imu import ImuModel
from atlas_sen.lcns import LcnsModel
from atlas_sen.params import Params
from atlas_sen.ranging import AltimeterModel, DopplerModel
from atlas_sen.relnav import RelNavModel
from atlas_sen.star_tracker import StarTrackerModel
from atlas_sen.synthetic import braking_attitude, pose_at, vertical_attitude
from atlas_core.frames import R_MOON_MEAN_M, Site
from atlas_core.seeding import stream, stream_key

SITE = {"lat_deg": -85.0, "lon_deg": 30.0, "height_m": 0.0}


def _descent(site: Site, t: float):
    """A rough 900 s descent: braking from 30 km (x from -450 km) to 2 km at 600 s, then vertical-ish."""
    if t < 600.0:
        f = t / 600.0
        x, z = -450e3 * (1 - f) ** 1.6 - 2000.0, 30e3 * (1 - f) + 2e3 * f
        v = np.array([1680.0 * (1 - f) + 40.0, 0.0, -45.0])
        return pose_at(site, t, [x, 0.0, z], v, braking_attitude(v))
    f = (t - 600.0) / 300.0
    return pose_at(site, t, [-2000.0 * (1 - f), 0.0, 2000.0 * (1 - f) + 1.0], [6.7, 0.0, -6.7], vertical_attitude(0.1))


def _time(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def bench() -> dict:
    p = Params()
    site = Site(SITE["lat_deg"], SITE["lon_deg"], SITE["height_m"])
    low = pose_at(site, 700.0, [-300.0, 0.0, 1000.0], [5.0, 0.0, -20.0], vertical_attitude(0.2))
    out = {}
    imu = ImuModel(p.imu, stream(1, "sen", "imu"))

    def imu_step():
        imu.accumulate(0.125, np.array([1e-4, 0.0, 0.0]), np.array([0.2, 0.0, 0.0]))
        imu.sample()

    out["imu_us"] = _time(imu_step, 4000)
    st = StarTrackerModel(p.star_tracker, stream(1, "sen", "st"))
    out["star_tracker_us"] = _time(lambda: st.measure(low), 1000)
    cat = catalogue(site)
    ab = AbsNavModel(p.absnav, stream(1, "sen", "craters"), cat)
    poses = [_descent(site, float(t)) for t in range(0, 600)]
    t0 = time.perf_counter()
    for ps in poses:
        ab.measure(ps)
    out["absnav_us"] = (time.perf_counter() - t0) / len(poses) * 1e6
    out["absnav_tiles"] = cat.n_tiles
    vo = RelNavModel(p.relnav, stream(1, "sen", "vo"))
    vposes = [_descent(site, 600.0 + k) for k in range(200)]
    t0 = time.perf_counter()
    for k, ps in enumerate(vposes):
        vo.measure(ps, (600 + k) * 1_000_000_000)
    out["vo_us"] = (time.perf_counter() - t0) / len(vposes) * 1e6
    hda = HdaModel(p.hda, stream(1, "sen", "hda"))
    out["hda_us"] = _time(lambda: hda.measure(low), 1000)
    ra = AltimeterModel(p.radar_altimeter, stream(1, "sen", "ra"))
    out["radar_altimeter_us"] = _time(lambda: ra.measure(low), 1000)
    dop = DopplerModel(p.doppler, stream(1, "sen", "d"))
    out["doppler_us"] = _time(lambda: dop.measure(low), 1000)
    lc = LcnsModel(p.lcns, stream(1, "sen", "lcns"))
    out["lcns_us"] = _time(lambda: lc.measure(low), 1000)
    out.update(_render(site, cat))
    out.update(_adapter(site))
    return {k: round(v, 2) if isinstance(v, float) else v for k, v in out.items()}


def catalogue(site: Site) -> CraterCatalogue:
    """The bench's crater catalogue (seed 1) on the sphere of the site."""
    p = Params()
    key = stream_key("sen", "crater_catalogue")
    return CraterCatalogue(p.absnav.catalogue, 1, key, R_MOON_MEAN_M, site.r_LM_M_m, stream(1, "sen", "tie"))


def render_views(site: Site, cat: CraterCatalogue) -> dict:
    """The rendered views of the bench, {name: (r_CM_M_m, C_MC, fov_deg)}: ``render``, the
    crater camera at a braking pose (15 km, nadir); ``render_low``, the RelNav camera at 100 m
    (vertical attitude). Sun: ``render_sun_M``."""
    from atlas_sen.geometry import mount_dcm

    p = Params()
    v = np.array([1500.0, 0.0, -30.0])
    r_C, C_MC = AbsNavModel(p.absnav, stream(1, "sen", "craters"), cat).camera_pose(
        pose_at(site, 50.0, [-20e3, 0.0, 15e3], v, braking_attitude(v))
    )
    low = pose_at(site, 700.0, [-30.0, 0.0, 100.0], [1.0, 0.0, -2.0], vertical_attitude(0.2))
    r_low = low.r_BM_M + low.C_MB @ np.asarray(p.relnav.position_b_m)
    C_low = low.C_MB @ mount_dcm(p.relnav.boresight_b, p.relnav.right_b)
    return {"render": (r_C, C_MC, p.absnav.fov_deg), "render_low": (r_low, C_low, p.relnav.fov_deg)}


def render_sun_M(site: Site) -> np.ndarray:
    """The Sun of the rendered views: 10 deg above the site's horizon, from the east."""
    from atlas_sen.render.camera import sun_direction_M

    return sun_direction_M(site.lat_deg, site.lon_deg, 10.0, 90.0)


def _render(site: Site, cat: CraterCatalogue) -> dict:
    from atlas_sen.params import CameraRenderParams
    from atlas_sen.render.camera import CameraRenderer

    sun = render_sun_M(site)
    out = {}
    for name, (r_C, C_MC, fov) in render_views(site, cat).items():
        for n in (512, 1024):
            cam = CameraRenderer(CameraRenderParams(resolution_px=n), fov, cat.radius_m, 1, cat)
            t0 = time.perf_counter()
            cam.render(r_C, C_MC, sun)
            if name == "render" and n == 1024:
                out["render_1024_first_ms"] = (time.perf_counter() - t0) * 1e3
            out[f"{name}_{n}_ms"] = _time(lambda c=cam, r=r_C, C=C_MC: c.render(r, C, sun), 3) * 1e-3
    return out


def _adapter(site: Site) -> dict:
    from atlas_msgs.msg import ImuIdeal

    from atlas_core.interfaces import T_IMU_IDEAL, T_TRUTH
    from atlas_sen.module import SenModule
    from atlas_sen.synthetic import truth_msg
    from atlas_core.interfaces import standard_links
    from atlas_core.module import RunContext
    from atlas_io.msgutil import header

    periods = {}
    for tp, link in standard_links().items():
        if link.producer == "sen" and link.enabled:
            periods[tp] = int(round((link.period_s or 0.125) * 1e9))
    ctx = RunContext(name="sen", seed=1, period_ns=125_000_000, offset_ns=0, output_period_ns=periods, site=SITE)
    m = SenModule({}, ctx)
    n = 7200
    inboxes, dues = [], []
    for k in range(n):
        t_ns = k * 125_000_000
        imu = ImuIdeal(
            header=header(t_ns), dt_s=0.125, dtheta_b_rad=np.array([1e-4, 0.0, 0.0]), dv_b_mps=np.array([0.2, 0.0, 0.0])
        )
        inboxes.append({T_TRUTH: [truth_msg(_descent(site, t_ns * 1e-9), t_ns)], T_IMU_IDEAL: [imu]})
        dues.append(frozenset(tp for tp, per in periods.items() if t_ns % per == 0))
    t0 = time.perf_counter()
    for k in range(n):
        m.step(k * 125_000_000, inboxes[k], dues[k])
    wall = time.perf_counter() - t0
    return {"adapter_step_us": wall / n * 1e6, "adapter_900s_s": wall}


if __name__ == "__main__":
    import json

    print(json.dumps(bench(), indent=1))
