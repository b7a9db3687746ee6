"""Sensor geometry shared by the atlas_sen models: truth pose, mounts, pinhole camera, rays.

``Pose`` is the truth the sensors see at one instant, as numpy arrays, with the derived
rotations that several models need (computed once per step). The surface is a sphere:
the local terrain radius is ``|r_BM| - altitude`` (so it agrees with the DKE altitude
whatever terrain model DKE uses); the crater catalogue lives on the reference sphere of
the landing site.

Camera frame C: +z_C boresight, +x_C image columns (u), +y_C image rows (v); pinhole with
the principal point at the image centre, focal length f_px = (N/2) / tan(fov/2).

Pure numpy; conventions of atlas_core.frames (scalar-first quaternions, q_AB: B -> A).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.frames import OMEGA_MOON_RADPS, dcm


def mount_dcm(boresight_b, right_b=None) -> np.ndarray:
    """C_BS (3x3) of a sensor frame S with +z_S = boresight and +x_S ~ right (orthogonalised).

    Columns are x_S, y_S, z_S expressed in B.
    """
    z = np.asarray(boresight_b, dtype=float)
    z = z / np.linalg.norm(z)
    if right_b is None:
        right_b = (0.0, 1.0, 0.0) if abs(z[1]) < 0.9 else (1.0, 0.0, 0.0)
    x = np.asarray(right_b, dtype=float)
    x = x - (x @ z) * z
    n = np.linalg.norm(x)
    if n < 1e-9:
        raise ValueError("right_b is parallel to boresight_b")
    x = x / n
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def focal_px(fov_deg: float, resolution_px: int) -> float:
    """Focal length [px] of a square pinhole image with full field of view fov_deg."""
    return 0.5 * resolution_px / math.tan(math.radians(0.5 * fov_deg))


@dataclass
class Pose:
    """Vehicle truth at one instant (sim time t_s), with derived rotations.

    Attributes: r_BI_I, v_BI_I [m, m/s]; q_IB; omega_BI_B [rad/s]; r_BL_L, v_BL_L [m, m/s]
    (velocity relative to the surface); q_LB; altitude_m; and derived C_IB, C_MI, C_MB,
    C_LB, r_BM_M [m], v_BM_B [m/s] (surface-relative velocity in B), terrain_radius_m.
    """

    t_s: float
    r_BI_I: np.ndarray
    v_BI_I: np.ndarray
    q_IB: np.ndarray
    omega_BI_B: np.ndarray
    r_BL_L: np.ndarray
    v_BL_L: np.ndarray
    q_LB: np.ndarray
    altitude_m: float

    def __post_init__(self):
        self.C_IB = dcm(self.q_IB)
        th = OMEGA_MOON_RADPS * self.t_s
        c, s = math.cos(th), math.sin(th)
        self.C_MI = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        self.C_MB = self.C_MI @ self.C_IB
        self.C_LB = dcm(self.q_LB)
        self.r_BM_M = self.C_MI @ self.r_BI_I
        self.v_BM_B = self.C_LB.T @ self.v_BL_L
        self.terrain_radius_m = float(math.sqrt(self.r_BM_M @ self.r_BM_M)) - float(self.altitude_m)


def ray_sphere(origin: np.ndarray, dirs: np.ndarray, radius: float) -> np.ndarray:
    """Distance along unit rays to the first intersection with a centred sphere.

    Parameters
    ----------
    origin : (3,) ray origin [m], outside or on the sphere
    dirs : (n, 3) or (3,) unit directions
    radius : sphere radius [m]

    Returns
    -------
    (n,) or scalar distance [m]; nan where the ray misses (or points away).
    """
    b = dirs @ origin
    c = float(origin @ origin) - radius * radius
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        d = -b - np.sqrt(disc)
    return np.where((disc >= 0.0) & (d > 0.0), d, np.nan)


def pixel_rays(resolution_px: int, f_px: float, uv: np.ndarray) -> np.ndarray:
    """Unit rays in C (n, 3) of pixel coordinates uv (n, 2) [px]."""
    c = 0.5 * resolution_px
    x = np.empty((uv.shape[0], 3))
    x[:, 0] = (uv[:, 0] - c) / f_px
    x[:, 1] = (uv[:, 1] - c) / f_px
    x[:, 2] = 1.0
    return x / np.linalg.norm(x, axis=1)[:, None]


def project(p_C: np.ndarray, resolution_px: int, f_px: float) -> np.ndarray:
    """Pixel coordinates (n, 2) of points p_C (n, 3) in front of the camera."""
    c = 0.5 * resolution_px
    return np.column_stack([c + f_px * p_C[:, 0] / p_C[:, 2], c + f_px * p_C[:, 1] / p_C[:, 2]])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (numpy's cross has a large per-call overhead)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def crossn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (n, 3) arrays (either may be a (3,) vector)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
