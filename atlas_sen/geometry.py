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
import numpy as np

from atlas_core.frames import OMEGA_MOON_RADPS, C_MI_to, dcm_to, moon_turn
from atlas_core.jit import kernel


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


def mount_pose_M(pose, r_CB_B: np.ndarray, C_BC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r_CM_M_m (3,), C_MC (3x3)) of a sensor mounted at r_CB_B [m] with attitude C_BC, at ``pose``."""
    return pose.r_BM_M + pose.C_MB @ r_CB_B, pose.C_MB @ C_BC


def focal_px(fov_deg: float, resolution_px: int) -> float:
    """Focal length [px] of a square pinhole image with full field of view fov_deg."""
    return 0.5 * resolution_px / math.tan(math.radians(0.5 * fov_deg))


# layout of the packed pose buffer ``Pose.x`` that the sensor kernels read (float64)
X_R_BI_I, X_V_BI_I, X_Q_IB, X_OMEGA_BI_B = 0, 3, 6, 10
X_R_BL_L, X_V_BL_L, X_Q_LB, X_ALT, X_T = 13, 16, 19, 23, 24
X_C_IB, X_C_MI, X_C_MB, X_C_LB = 25, 34, 43, 52  # 3x3, row-major
X_R_BM_M, X_V_BM_B, X_R_TERRAIN, X_SIZE = 61, 64, 67, 68


@kernel
def _derive(x):
    """Fill the derived entries of a packed pose from its truth entries."""
    dcm_to(x[X_Q_IB : X_Q_IB + 4], x[X_C_IB : X_C_IB + 9].reshape((3, 3)))
    dcm_to(x[X_Q_LB : X_Q_LB + 4], x[X_C_LB : X_C_LB + 9].reshape((3, 3)))
    c, s = moon_turn(x[X_T], OMEGA_MOON_RADPS)
    C_MI_to(c, s, x[X_C_MI : X_C_MI + 9].reshape((3, 3)))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += x[X_C_MI + 3 * i + k] * x[X_C_IB + 3 * k + j]
            x[X_C_MB + 3 * i + j] = acc
    rr = 0.0
    for i in range(3):
        a = 0.0
        v = 0.0
        for k in range(3):
            a += x[X_C_MI + 3 * i + k] * x[X_R_BI_I + k]
            v += x[X_C_LB + 3 * k + i] * x[X_V_BL_L + k]  # C_LB^T v_BL_L
        x[X_R_BM_M + i] = a
        x[X_V_BM_B + i] = v
        rr += a * a
    x[X_R_TERRAIN] = math.sqrt(rr) - x[X_ALT]


class Pose:
    """Vehicle truth at one instant (sim time t_s), with derived rotations.

    Attributes: r_BI_I, v_BI_I [m, m/s]; q_IB; omega_BI_B [rad/s]; r_BL_L, v_BL_L [m, m/s]
    (velocity relative to the surface); q_LB; altitude_m; and derived C_IB, C_MI, C_MB,
    C_LB, r_BM_M [m], v_BM_B [m/s] (surface-relative velocity in B), terrain_radius_m.
    All array attributes are views into one packed float64 buffer ``x`` (layout ``X_*``
    above), the argument of the sensor kernels. ``Pose.buffer()`` and ``load`` give the
    adapter one pose per run, overwritten in place at each new truth.
    """

    __slots__ = (
        "x",
        "t_s",
        "altitude_m",
        "terrain_radius_m",
        "r_BI_I",
        "v_BI_I",
        "q_IB",
        "omega_BI_B",
        "r_BL_L",
        "v_BL_L",
        "q_LB",
        "C_IB",
        "C_MI",
        "C_MB",
        "C_LB",
        "r_BM_M",
        "v_BM_B",
    )

    def __init__(self, t_s, r_BI_I, v_BI_I, q_IB, omega_BI_B, r_BL_L, v_BL_L, q_LB, altitude_m):
        self._views(np.empty(X_SIZE))
        self.load(t_s, r_BI_I, v_BI_I, q_IB, omega_BI_B, r_BL_L, v_BL_L, q_LB, altitude_m)

    @classmethod
    def buffer(cls) -> Pose:
        """A Pose to be filled by ``load`` (zeros until then): the one preallocated pose of a run."""
        pose = cls.__new__(cls)
        pose._views(np.zeros(X_SIZE))
        pose.t_s = pose.altitude_m = pose.terrain_radius_m = 0.0
        return pose

    def load(self, t_s, r_BI_I, v_BI_I, q_IB, omega_BI_B, r_BL_L, v_BL_L, q_LB, altitude_m) -> None:
        """Overwrite the truth entries in place and derive the rest (kernel ``_derive``)."""
        x = self.x
        x[X_R_BI_I : X_R_BI_I + 3] = r_BI_I
        x[X_V_BI_I : X_V_BI_I + 3] = v_BI_I
        x[X_Q_IB : X_Q_IB + 4] = q_IB
        x[X_OMEGA_BI_B : X_OMEGA_BI_B + 3] = omega_BI_B
        x[X_R_BL_L : X_R_BL_L + 3] = r_BL_L
        x[X_V_BL_L : X_V_BL_L + 3] = v_BL_L
        x[X_Q_LB : X_Q_LB + 4] = q_LB
        x[X_ALT] = altitude_m
        x[X_T] = t_s
        _derive(x)
        self.t_s = float(t_s)
        self.altitude_m = float(altitude_m)
        self.terrain_radius_m = float(x[X_R_TERRAIN])

    def _views(self, x: np.ndarray) -> None:
        self.x = x
        self.r_BI_I, self.v_BI_I = x[X_R_BI_I : X_R_BI_I + 3], x[X_V_BI_I : X_V_BI_I + 3]
        self.q_IB, self.omega_BI_B = x[X_Q_IB : X_Q_IB + 4], x[X_OMEGA_BI_B : X_OMEGA_BI_B + 3]
        self.r_BL_L, self.v_BL_L, self.q_LB = (
            x[X_R_BL_L : X_R_BL_L + 3],
            x[X_V_BL_L : X_V_BL_L + 3],
            x[X_Q_LB : X_Q_LB + 4],
        )
        self.C_IB = x[X_C_IB : X_C_IB + 9].reshape(3, 3)
        self.C_MI = x[X_C_MI : X_C_MI + 9].reshape(3, 3)
        self.C_MB = x[X_C_MB : X_C_MB + 9].reshape(3, 3)
        self.C_LB = x[X_C_LB : X_C_LB + 9].reshape(3, 3)
        self.r_BM_M, self.v_BM_B = x[X_R_BM_M : X_R_BM_M + 3], x[X_V_BM_B : X_V_BM_B + 3]


@kernel
def ray_sphere_1(o0, o1, o2, d0, d1, d2, radius):
    """Distance along the unit ray o + s d to its first intersection with a centred sphere
    of ``radius`` [m], or nan when it misses (or the sphere is behind)."""
    b = d0 * o0 + d1 * o1 + d2 * o2
    c = o0 * o0 + o1 * o1 + o2 * o2 - radius * radius
    disc = b * b - c
    if disc < 0.0:
        return math.nan
    d = -b - math.sqrt(disc)
    return d if d > 0.0 else math.nan


@kernel
def ray_sphere_n(origin, dirs, radius, out):
    """out[i] = ray_sphere_1 of the rays dirs[i] (n, 3) from ``origin``; returns out."""
    for i in range(dirs.shape[0]):
        out[i] = ray_sphere_1(origin[0], origin[1], origin[2], dirs[i, 0], dirs[i, 1], dirs[i, 2], radius)
    return out


def ray_sphere(origin: np.ndarray, dirs: np.ndarray, radius: float):
    """Distance along unit rays to the first intersection with a centred sphere.

    Parameters
    ----------
    origin : (3,) ray origin [m], outside or on the sphere
    dirs : (n, 3) or (3,) unit directions
    radius : sphere radius [m]

    Returns
    -------
    (n,) array or float distance [m]; nan where the ray misses (or points away).
    """
    o = np.ascontiguousarray(origin, dtype=float)
    d = np.ascontiguousarray(dirs, dtype=float)
    if d.ndim == 1:
        return ray_sphere_1(o[0], o[1], o[2], d[0], d[1], d[2], float(radius))
    return ray_sphere_n(o, d, float(radius), np.empty(d.shape[0]))


def pixel_rays(resolution_px: int, f_px: float, uv: np.ndarray) -> np.ndarray:
    """Unit rays in C (n, 3) of pixel coordinates uv (n, 2) [px]."""
    c = 0.5 * resolution_px
    x = np.empty((uv.shape[0], 3))
    x[:, 0] = (uv[:, 0] - c) / f_px
    x[:, 1] = (uv[:, 1] - c) / f_px
    x[:, 2] = 1.0
    return x / np.linalg.norm(x, axis=1)[:, None]
