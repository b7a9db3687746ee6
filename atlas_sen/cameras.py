"""The navigation cameras as imagers: the crater (AbsNav) camera and the VO (RelNav) camera.

Purpose
    ``NavCamera`` is one camera of the vehicle that takes rendered images: its mount (the
    AbsNav or RelNav parameters' boresight, right and position in B, and field of view),
    its renderer (atlas_sen.render.CameraRenderer, resolution and surface model from
    ``camera:``), the Sun direction of the run, and the image of the current step (rendered
    once per step whoever asks: the image topic, the image-based navigation). ``intrinsics``
    gives the pinhole figures a sensor_msgs/CameraInfo carries.
Assumptions
    The Sun is fixed in the Moon-fixed frame M for the run, at ``camera.sun_elevation_deg``
    above the landing site's horizon and ``camera.sun_azimuth_deg`` from north toward east
    (the Moon turns the Sun by 0.5 deg/h in M: about 0.13 deg over a 900 s descent).
    The image is taken at the step's truth pose (no exposure time, no smear).
Conventions
    atlas pixel coordinates are continuous, (0, 0) the corner of the first pixel, the
    principal point at N/2 (atlas_sen.geometry); ROS's CameraInfo puts pixel centres on
    integers, so its principal point is N/2 - 0.5.
Limitations
    Those of the renderer (docs/RENDERING.md); square images; no lens distortion.
"""

from __future__ import annotations

import numpy as np

from atlas_sen.geometry import Pose, focal_px, mount_dcm, mount_pose_M
from atlas_sen.params import CameraRenderParams
from atlas_sen.render.camera import CameraRenderer, sun_direction_M


class NavCamera:
    """One rendered navigation camera.

    Parameters
    ----------
    name : the camera's frame id ("crater_camera", "vo_camera")
    mount : AbsNavParams or RelNavParams (boresight_b, right_b, position_b_m, fov_deg)
    p : CameraRenderParams (render, resolution, Sun, surface model, exposure)
    site : (lat_deg, lon_deg) of the landing site (the Sun's reference)
    radius_m : the surface sphere's radius [m] (the catalogue's)
    seed : run seed (the fine relief)
    catalogue : the run's crater catalogue (the craters drawn)
    """

    def __init__(self, name: str, mount, p: CameraRenderParams, site, radius_m: float, seed: int, catalogue):
        self.name = name
        self.C_BC = mount_dcm(mount.boresight_b, mount.right_b)
        self.r_CB_B = np.asarray(mount.position_b_m, dtype=float)
        self.N = int(p.resolution_px)
        self.f_px = focal_px(mount.fov_deg, self.N)
        self.sun_dir_M = sun_direction_M(site[0], site[1], p.sun_elevation_deg, p.sun_azimuth_deg)
        self.renderer = CameraRenderer(p, mount.fov_deg, radius_m, seed, catalogue)
        self._t_ns: int | None = None
        self._image: np.ndarray | None = None
        self.r_CM_M_m = np.zeros(3)
        self.C_MC = np.eye(3)

    def image(self, pose: Pose, t_ns: int) -> np.ndarray:
        """The image (N, N) uint8 at ``pose`` (the step's truth), rendered once per step."""
        if self._t_ns != t_ns:
            self.r_CM_M_m, self.C_MC = mount_pose_M(pose, self.r_CB_B, self.C_BC)
            self._image = self.renderer.render(self.r_CM_M_m, self.C_MC, self.sun_dir_M)
            self._t_ns = t_ns
        return self._image

    def intrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """(K (9,), P (12,)), row-major, in ROS's pixel convention (centres on integers)."""
        f, c = self.f_px, 0.5 * self.N - 0.5
        K = np.array([f, 0.0, c, 0.0, f, c, 0.0, 0.0, 1.0])
        P = np.array([f, 0.0, c, 0.0, 0.0, f, c, 0.0, 0.0, 0.0, 1.0, 0.0])
        return K, P
