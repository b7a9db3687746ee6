"""Frames, quaternions and Moon constants shared by every atlas model.

Conventions (defined here once, used everywhere):

- Quaternions are numpy arrays ``[w, x, y, z]`` (scalar first), unit norm, Hamilton
  product. ``q_AB`` rotates a vector from frame B into frame A:
  ``v_A = rotate(q_AB, v_B)`` and ``q_AC = qmul(q_AB, q_BC)``.
- Frames: ``I`` Moon-centred inertial (axes of M at t = 0), ``M`` Moon-fixed, rotating
  about +z_I at ``OMEGA_MOON_RADPS``, ``L`` landing-site east-north-up with its origin on
  the site, ``B`` body (+x_B = main-engine thrust direction, up when landed).
- Names: quantity, point/frame, frame expressed in, unit (``r_BI_I_m``: position of B
  relative to I's origin, expressed in I, metres).

Pure numpy; no ROS import.
"""
from __future__ import annotations

import math

import numpy as np

MU_MOON_M3PS2 = 4902.800066e9          # GM, JPL DE430/440 [m^3/s^2]
R_MOON_MEAN_M = 1737.4e3               # mean radius (IAU) [m]
R_MOON_REF_M = 1738.0e3                # gravity-field reference radius [m]
OMEGA_MOON_RADPS = 2.6617e-6           # synchronous rotation rate [rad/s]
J2_MOON = 2.0322e-4                    # unnormalised J2 (from C20 = -9.08843e-5)
G0_MPS2 = 9.80665                      # standard gravity, for Isp [m/s^2]


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p (x) q of scalar-first quaternions."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion): q_BA from q_AB."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def qnormalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part."""
    q = np.asarray(q, dtype=float)
    n = math.sqrt(float(q @ q))
    q = q / n
    return q if q[0] >= 0.0 else -q


def dcm(q: np.ndarray) -> np.ndarray:
    """Rotation matrix C_AB (3x3) of q_AB, so that v_A = C_AB @ v_B."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v_A = q_AB v_B q_AB*, for q = q_AB."""
    return dcm(q) @ v


def dcm_to_quat(C: np.ndarray) -> np.ndarray:
    """Quaternion q_AB of the rotation matrix C_AB (Shepperd's method)."""
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    cands = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w), (C[1, 0] - C[0, 1]) / (4 * w)]
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * C[0, 0] - tr)
        q = [(C[2, 1] - C[1, 2]) / (4 * x), x, (C[0, 1] + C[1, 0]) / (4 * x), (C[0, 2] + C[2, 0]) / (4 * x)]
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * C[1, 1] - tr)
        q = [(C[0, 2] - C[2, 0]) / (4 * y), (C[0, 1] + C[1, 0]) / (4 * y), y, (C[1, 2] + C[2, 1]) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * C[2, 2] - tr)
        q = [(C[1, 0] - C[0, 1]) / (4 * z), (C[0, 2] + C[2, 0]) / (4 * z), (C[1, 2] + C[2, 1]) / (4 * z), z]
    return qnormalize(np.array(q))


def quat_from_rotvec(phi: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector phi [rad] (axis * angle)."""
    a = math.sqrt(float(phi @ phi))
    if a < 1e-12:
        return qnormalize(np.array([1.0, 0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2]]))
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * phi[0], s * phi[1], s * phi[2]])


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a unit quaternion (shortest rotation)."""
    q = qnormalize(q)
    s = math.sqrt(float(q[1:] @ q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    angle = 2.0 * math.atan2(s, q[0])
    return q[1:] * (angle / s)


def C_IM(t_s: float) -> np.ndarray:
    """Rotation matrix Moon-fixed -> inertial at sim time t_s (I and M coincide at t = 0)."""
    th = OMEGA_MOON_RADPS * t_s
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def site_position_M(lat_deg: float, lon_deg: float, height_m: float, radius_m: float = R_MOON_MEAN_M) -> np.ndarray:
    """Landing-site position in M on a spherical Moon [m]."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    r = radius_m + height_m
    return r * np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])


def C_ML(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rotation matrix landing-site ENU -> Moon-fixed (columns: east, north, up in M)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    east = np.array([-so, co, 0.0])
    north = np.array([-sl * co, -sl * so, cl])
    up = np.array([cl * co, cl * so, sl])
    return np.column_stack([east, north, up])


class Site:
    """Landing-site frame L: ENU at (lat, lon, height) on a spherical Moon.

    Converts inertial position/velocity (I) to the site frame at sim time t_s.
    """

    def __init__(self, lat_deg: float, lon_deg: float, height_m: float = 0.0,
                 radius_m: float = R_MOON_MEAN_M):
        self.lat_deg, self.lon_deg, self.height_m, self.radius_m = lat_deg, lon_deg, height_m, radius_m
        self.r_LM_M_m = site_position_M(lat_deg, lon_deg, height_m, radius_m)
        self.C_ML = C_ML(lat_deg, lon_deg)
        self.q_ML = dcm_to_quat(self.C_ML)
        self.omega_MI_M = np.array([0.0, 0.0, OMEGA_MOON_RADPS])

    def C_IL(self, t_s: float) -> np.ndarray:
        """Rotation matrix L -> I at t_s."""
        return C_IM(t_s) @ self.C_ML

    def inertial_to_site(self, t_s: float, r_BI_I_m: np.ndarray, v_BI_I_mps: np.ndarray):
        """(r_BL_L_m, v_BL_L_mps): position and Moon-relative velocity in L."""
        C_MI = C_IM(t_s).T
        r_M = C_MI @ r_BI_I_m
        v_M = C_MI @ v_BI_I_mps - np.cross(self.omega_MI_M, r_M)
        C_LM = self.C_ML.T
        return C_LM @ (r_M - self.r_LM_M_m), C_LM @ v_M

    def site_to_inertial(self, t_s: float, r_BL_L_m: np.ndarray, v_BL_L_mps: np.ndarray):
        """(r_BI_I_m, v_BI_I_mps) from position and Moon-relative velocity in L."""
        r_M = self.r_LM_M_m + self.C_ML @ r_BL_L_m
        v_M = self.C_ML @ v_BL_L_mps + np.cross(self.omega_MI_M, r_M)
        C = C_IM(t_s)
        return C @ r_M, C @ v_M
