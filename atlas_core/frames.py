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

Pure numpy and numba kernels (atlas_core.jit); no ROS import. Every operation has one
implementation, a kernel ``*_to(..., out)``; the plain names (``qmul``, ``dcm``, ...) allocate
their result and work both from Python and inside kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import overload

from atlas_core.jit import kernel

from atlas_core.constants import (  # the constants the kernels read, re-exported for the packages
    C22_MOON,  # noqa: F401
    G0_MPS2,  # noqa: F401
    J2_MOON,  # noqa: F401
    MU_MOON_M3PS2,  # noqa: F401
    OMEGA_MOON_RADPS,
    R_MOON_MEAN_M,
    R_MOON_REF_M,  # noqa: F401
)


# ---------------------------------------------------------------------- quaternion kernels
# One implementation per operation: the kernels below (``*_to`` write into ``out`` and return
# it; usable inside other kernels without allocation). The public names further down are the
# Python entries (any array-like in, a new float64 array out) and are also callable from
# kernels (numba ``overload``), so flight software and truth models share the same code.


@kernel
def qmul_to(p, q, out):
    """out = p (x) q, Hamilton product of scalar-first quaternions; returns out."""
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw
    return out


@kernel
def qconj_to(q, out):
    """out = q* (the inverse of a unit quaternion: q_BA from q_AB); returns out."""
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


@kernel
def qnormalize_to(q, out):
    """out = q / |q| with a non-negative scalar part; returns out (out may be q)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    out[0] = q[0] / n
    out[1] = q[1] / n
    out[2] = q[2] / n
    out[3] = q[3] / n
    return out


@kernel
def dcm_to(q, out):
    """out (3x3) = C_AB of q_AB, so that v_A = C_AB v_B; returns out."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


@kernel
def rotate_to(q, v, out):
    """out = q v q* (v_A from v_B for q = q_AB), without forming the matrix; returns out."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    v0, v1, v2 = v[0], v[1], v[2]
    # t = 2 (u x v), v' = v + w t + u x t, u = (x, y, z)
    t0 = 2.0 * (y * v2 - z * v1)
    t1 = 2.0 * (z * v0 - x * v2)
    t2 = 2.0 * (x * v1 - y * v0)
    out[0] = v0 + w * t0 + (y * t2 - z * t1)
    out[1] = v1 + w * t1 + (z * t0 - x * t2)
    out[2] = v2 + w * t2 + (x * t1 - y * t0)
    return out


@kernel
def dcm_to_quat_to(C, out):
    """out = q_AB of the rotation matrix C_AB (Shepperd's method), scalar part >= 0; returns out."""
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    i = 0
    best = tr
    for k in range(3):
        if C[k, k] > best:
            best = C[k, k]
            i = k + 1
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        out[0], out[1], out[2], out[3] = w, (C[2, 1] - C[1, 2]) * f, (C[0, 2] - C[2, 0]) * f, (C[1, 0] - C[0, 1]) * f
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2.0 * C[0, 0] - tr)
        f = 0.25 / x
        out[0], out[1], out[2], out[3] = (C[2, 1] - C[1, 2]) * f, x, (C[0, 1] + C[1, 0]) * f, (C[0, 2] + C[2, 0]) * f
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2.0 * C[1, 1] - tr)
        f = 0.25 / y
        out[0], out[1], out[2], out[3] = (C[0, 2] - C[2, 0]) * f, (C[0, 1] + C[1, 0]) * f, y, (C[1, 2] + C[2, 1]) * f
    else:
        z = 0.5 * math.sqrt(1.0 + 2.0 * C[2, 2] - tr)
        f = 0.25 / z
        out[0], out[1], out[2], out[3] = (C[1, 0] - C[0, 1]) * f, (C[0, 2] + C[2, 0]) * f, (C[1, 2] + C[2, 1]) * f, z
    return qnormalize_to(out, out)


@kernel
def quat_from_rotvec_to(phi, out):
    """out = quaternion of the rotation vector phi [rad] (axis * angle); returns out."""
    a = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    if a < 1e-12:
        out[0], out[1], out[2], out[3] = 1.0, 0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2]
        return qnormalize_to(out, out)
    s = math.sin(0.5 * a) / a
    out[0], out[1], out[2], out[3] = math.cos(0.5 * a), s * phi[0], s * phi[1], s * phi[2]
    return out


@kernel
def rotvec_from_quat_to(q, out):
    """out = rotation vector [rad] of a unit quaternion (shortest rotation); returns out."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    out[0], out[1], out[2] = k * x, k * y, k * z
    return out


@kernel(inline="always")
def moon_turn(t_s, omega_radps):
    """(cos, sin) of the angle omega t [rad] that M has turned about +z_I since t = 0 (I and M
    coincide at t = 0): the arguments ``c, s`` of ``I_to_M`` and ``M_to_I``."""
    th = omega_radps * t_s
    return math.cos(th), math.sin(th)


@kernel(inline="always")
def I_to_M(c, s, x_I, y_I, z_I):
    """(x_M, y_M, z_M) = C_MI (x_I, y_I, z_I): a vector of I expressed in M, with ``c, s =
    moon_turn(t_s, omega)``. The one inertial -> Moon-fixed rotation of atlas; scalars in and
    out, so that kernels call it without buffers (and turn several vectors for one cos/sin)."""
    return c * x_I + s * y_I, -s * x_I + c * y_I, z_I


@kernel(inline="always")
def C_MI_to(c, s, out):
    """out (3, 3) = C_MI, the matrix of ``I_to_M`` for ``c, s = moon_turn(t_s, omega)``; returns out."""
    out[0, 0], out[0, 1], out[0, 2] = c, s, 0.0
    out[1, 0], out[1, 1], out[1, 2] = -s, c, 0.0
    out[2, 0], out[2, 1], out[2, 2] = 0.0, 0.0, 1.0
    return out


@kernel(inline="always")
def M_to_I(c, s, x_M, y_M, z_M):
    """(x_I, y_I, z_I) = C_IM (x_M, y_M, z_M): the inverse of ``I_to_M`` (same ``c, s``)."""
    return c * x_M - s * y_M, s * x_M + c * y_M, z_M


@kernel(inline="always")
def M_to_L(C_LM, x_M, y_M, z_M):
    """(x_L, y_L, z_L) = C_LM (x_M, y_M, z_M): a vector of M expressed in the site frame L
    (``C_LM`` (3, 3), rows east, north, up in M; ``Site.C_ML.T``)."""
    return (
        C_LM[0, 0] * x_M + C_LM[0, 1] * y_M + C_LM[0, 2] * z_M,
        C_LM[1, 0] * x_M + C_LM[1, 1] * y_M + C_LM[1, 2] * z_M,
        C_LM[2, 0] * x_M + C_LM[2, 1] * y_M + C_LM[2, 2] * z_M,
    )


@kernel(inline="always")
def state_I_to_M(c, s, omega_radps, r_BI_I_m, v_BI_I_mps):
    """(r_BM_M_m, v_BM_M_mps) as six scalars: position and Moon-relative velocity in M of a
    state in I (``r_BI_I_m``, ``v_BI_I_mps`` (3,)), with ``c, s = moon_turn(t_s, omega_radps)``:
    v_BM_M = C_MI v_BI_I - omega_MI_M x r_BM_M."""
    r0, r1, r2 = I_to_M(c, s, r_BI_I_m[0], r_BI_I_m[1], r_BI_I_m[2])
    v0, v1, v2 = I_to_M(c, s, v_BI_I_mps[0], v_BI_I_mps[1], v_BI_I_mps[2])
    return r0, r1, r2, v0 + omega_radps * r1, v1 - omega_radps * r0, v2


@kernel
def q_MI_to(t_s, omega_radps, out):
    """out = q_MI(t_s), the quaternion of I_to_M (a turn about z by -omega t); returns out."""
    h = 0.5 * (omega_radps * t_s)
    out[0], out[1], out[2], out[3] = math.cos(h), 0.0, 0.0, -math.sin(h)
    return out


@kernel
def C_IM_to(t_s, out):
    """out (3x3) = rotation matrix Moon-fixed -> inertial at sim time t_s [s]; returns out.

    Row i of C_IM is the axis i of I expressed in M (``I_to_M``)."""
    c, s = moon_turn(t_s, OMEGA_MOON_RADPS)
    out[0, 0], out[0, 1], out[0, 2] = I_to_M(c, s, 1.0, 0.0, 0.0)
    out[1, 0], out[1, 1], out[1, 2] = I_to_M(c, s, 0.0, 1.0, 0.0)
    out[2, 0], out[2, 1], out[2, 2] = I_to_M(c, s, 0.0, 0.0, 1.0)
    return out


@kernel
def qmul_rows(p, q):
    """Hamilton products of (n, 4) quaternion arrays, row by row: (n, 4)."""
    out = np.empty((p.shape[0], 4))
    for i in range(p.shape[0]):
        qmul_to(p[i], q[i], out[i])
    return out


@kernel
def qconj_rows(q):
    """Conjugates of (n, 4) quaternions: (n, 4)."""
    out = np.empty((q.shape[0], 4))
    for i in range(q.shape[0]):
        qconj_to(q[i], out[i])
    return out


@kernel
def rotvec_rows(q):
    """Rotation vectors [rad] (n, 3) of (n, 4) unit quaternions (shortest rotation)."""
    out = np.empty((q.shape[0], 3))
    for i in range(q.shape[0]):
        rotvec_from_quat_to(q[i], out[i])
    return out


# ---------------------------------------------------------------------- public entries
def _f(v) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=np.float64)


def _public(to_kernel, shape):
    """The allocating public form of an ``*_to`` kernel, for Python and (by overload) kernels."""

    def decorate(py):
        two = py.__code__.co_argcount == 2
        if two:

            def entry(a, b):
                return to_kernel(_f(a), _f(b), np.empty(shape))

            def _ov(a, b):
                return lambda a, b: to_kernel(a, b, np.empty(shape))
        else:

            def entry(a):
                return to_kernel(_f(a), np.empty(shape))

            def _ov(a):
                return lambda a: to_kernel(a, np.empty(shape))

        entry.__name__, entry.__qualname__, entry.__doc__ = py.__name__, py.__name__, py.__doc__
        overload(entry, jit_options={"cache": True})(_ov)
        return entry

    return decorate


@_public(qmul_to, 4)
def qmul(p, q):
    """Hamilton product p (x) q of scalar-first quaternions, (4,)."""


@_public(qconj_to, 4)
def qconj(q):
    """Conjugate (the inverse of a unit quaternion): q_BA from q_AB, (4,)."""


@_public(qnormalize_to, 4)
def qnormalize(q):
    """Unit quaternion with a non-negative scalar part, (4,)."""


@_public(dcm_to, (3, 3))
def dcm(q):
    """Rotation matrix C_AB (3x3) of q_AB, so that v_A = C_AB @ v_B."""


@_public(rotate_to, 3)
def rotate(q, v):
    """v_A = q_AB v_B q_AB*, for q = q_AB, (3,)."""


@_public(dcm_to_quat_to, 4)
def dcm_to_quat(C):
    """Quaternion q_AB (4,) of the rotation matrix C_AB (Shepperd's method)."""


@_public(quat_from_rotvec_to, 4)
def quat_from_rotvec(phi):
    """Quaternion (4,) of the rotation vector phi [rad] (axis * angle)."""


@_public(rotvec_from_quat_to, 3)
def rotvec_from_quat(q):
    """Rotation vector [rad] (3,) of a unit quaternion (shortest rotation)."""


def C_IM(t_s: float) -> np.ndarray:
    """Rotation matrix Moon-fixed -> inertial at sim time t_s (I and M coincide at t = 0)."""
    return C_IM_to(float(t_s), np.empty((3, 3)))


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

    def __init__(self, lat_deg: float, lon_deg: float, height_m: float = 0.0, radius_m: float = R_MOON_MEAN_M):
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
