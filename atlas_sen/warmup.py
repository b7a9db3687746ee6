"""Warm-up hook of atlas_sen (atlas_sim.warmup): the kernels the scenario runs do not reach.

The catalogue's Python entries (``query``, ``map_tie``, ``tile``), the altimeter's
``true_range``, the vectorised ``ray_sphere``, and every sensor at a braking pose (10 km)
and a vertical pose (200 m) with the default mounts; a small rendered image of the crater
camera at both poses (atlas_sen.render); a crater detected in a drawn image
(atlas_sen.vision).
"""

from __future__ import annotations

import numpy as np


def run() -> None:
    """Measure once with every sensor model and call the catalogue's entries."""
    from atlas_core.frames import R_MOON_MEAN_M, Site
    from atlas_core.seeding import stream, stream_key
    from atlas_sen import params as sp
    from atlas_sen.absnav import AbsNavModel
    from atlas_sen.crater_catalogue import CraterCatalogue
    from atlas_sen.geometry import ray_sphere
    from atlas_sen.imu import ImuModel
    from atlas_sen.lcns import LcnsModel
    from atlas_sen.ranging import AltimeterModel, DopplerModel
    from atlas_sen.relnav import RelNavModel
    from atlas_sen.star_tracker import StarTrackerModel
    from atlas_sen.synthetic import braking_attitude, pose_at, vertical_attitude

    site = Site(0.0, 0.0, 0.0)
    cat = CraterCatalogue(
        sp.CraterCatalogueParams(),
        1,
        stream_key("sen", "crater_catalogue"),
        R_MOON_MEAN_M,
        site.r_LM_M_m,
        stream(1, "sen", "t"),
    )
    up = site.r_LM_M_m / np.linalg.norm(site.r_LM_M_m)
    cat.query(up, 0.001, 20.0, 1e9)
    cat.map_tie(site.r_LM_M_m[None, :])
    cat.tile(3, 10, 20)
    ray_sphere(site.r_LM_M_m * 1.01, np.array([[-1.0, 0.0, 0.0]]), R_MOON_MEAN_M)
    v = np.array([1600.0, 0.0, -20.0])
    poses = (
        pose_at(site, 0.0, [-3e4, 0.0, 1e4], v, braking_attitude(v)),
        pose_at(site, 1.0, [0.0, 0.0, 200.0], [0.0, 0.0, -2.0], vertical_attitude()),
    )
    p = sp.Params()
    imu = ImuModel(p.imu, stream(1, "sen", "imu"))
    imu.accumulate(0.125, np.zeros(3), np.zeros(3))
    imu.sample()
    models = [
        StarTrackerModel(p.star_tracker, stream(1, "sen", "st")),
        AbsNavModel(p.absnav, stream(1, "sen", "craters"), cat),
        AltimeterModel(p.radar_altimeter, stream(1, "sen", "ralt")),
        AltimeterModel(p.laser_altimeter, stream(1, "sen", "lalt")),
        DopplerModel(p.doppler, stream(1, "sen", "doppler")),
        LcnsModel(p.lcns, stream(1, "sen", "lcns")),
    ]
    vo = RelNavModel(p.relnav, stream(1, "sen", "vo"))
    for pose in poses:
        for m in models:
            m.measure(pose)
        models[2].true_range(pose)
        vo.measure(pose, int(pose.t_s * 1e9))
    render(cat, [models[1].camera_pose(pose) for pose in poses], p.absnav.fov_deg)
    vision()


def render(catalogue, camera_poses, fov_deg: float) -> None:
    """A 32 px image at each camera pose (r_CM_M_m, C_MC): every kernel of atlas_sen.render."""
    from atlas_sen.params import CameraRenderParams
    from atlas_sen.render.camera import CameraRenderer, sun_direction_M

    cam = CameraRenderer(CameraRenderParams(resolution_px=32), fov_deg, catalogue.radius_m, 1, catalogue)
    for r_C, C_MC in camera_poses:
        cam.render(r_C, C_MC, sun_direction_M(0.0, 0.0, 10.0, 90.0))


def vision() -> None:
    """A crater drawn as a shadowed disc with a lit crescent, detected (atlas_sen.vision's kernels)."""
    from atlas_sen.params import ImageAbsNavParams
    from atlas_sen.vision.craters import detect_craters

    v, u = np.mgrid[0:64, 0:64] + 0.5
    r = np.hypot(u - 30.3, v - 33.1)
    img = np.full((64, 64), 75, dtype=np.uint8)
    img[r < 11.0] = 0  # the shadow, toward the Sun (up the image) ...
    img[(r < 11.0) & (v > 38.0)] = 220  # ... and the lit far wall
    detect_craters(img, np.array([0.0, -0.17, -0.98]), 100.0, ImageAbsNavParams())
