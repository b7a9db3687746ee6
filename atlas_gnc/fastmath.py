"""Quaternion and 3-vector helpers callable from the GNC kernels (scalar first, Hamilton).

Purpose: the small algebra of the strapdown, update and control kernels, on
preallocated arrays (results written into ``out``), so the kernels never allocate.
Convention: as atlas_core.frames (q_AB scalar first, v_A = C_AB v_B).
"""
from __future__ import annotations

import math

from atlas_core.jit import kernel


@kernel(inline="always")
def qmul_into(p, q, out):
    """out = p (x) q (out may not alias p or q)."""
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@kernel(inline="always")
def qconjmul_into(p, q, out):
    """out = conj(p) (x) q."""
    pw, px, py, pz = p[0], -p[1], -p[2], -p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@kernel(inline="always")
def qexp_into(x, y, z, out):
    """Quaternion of the rotation vector (x, y, z) [rad]."""
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        w, x, y, z = 1.0, 0.5 * x, 0.5 * y, 0.5 * z
        n = math.sqrt(w * w + x * x + y * y + z * z)
        out[0], out[1], out[2], out[3] = w / n, x / n, y / n, z / n
        return
    s = math.sin(0.5 * a) / a
    out[0], out[1], out[2], out[3] = math.cos(0.5 * a), s * x, s * y, s * z


@kernel(inline="always")
def qunit_inplace(q):
    """Normalise q in place, scalar part made non-negative."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    for i in range(4):
        q[i] /= n


@kernel(inline="always")
def qdcm_into(q, C):
    """C (3, 3) = rotation matrix of q."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    C[0, 0] = 1 - 2 * (y * y + z * z)
    C[0, 1] = 2 * (x * y - w * z)
    C[0, 2] = 2 * (x * z + w * y)
    C[1, 0] = 2 * (x * y + w * z)
    C[1, 1] = 1 - 2 * (x * x + z * z)
    C[1, 2] = 2 * (y * z - w * x)
    C[2, 0] = 2 * (x * z - w * y)
    C[2, 1] = 2 * (y * z + w * x)
    C[2, 2] = 1 - 2 * (x * x + y * y)


@kernel(inline="always")
def qlog_into(q, out):
    """Rotation vector [rad] of a unit quaternion, shortest rotation."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        out[0], out[1], out[2] = 2.0 * x, 2.0 * y, 2.0 * z
        return
    k = 2.0 * math.atan2(s, w) / s
    out[0], out[1], out[2] = x * k, y * k, z * k


@kernel(inline="always")
def quat_from_axes_into(x0, x1, x2, y0, y1, y2, z0, z1, z2, out):
    """q_AB of the orthonormal columns x, y, z (axes of B in A), Shepperd's method."""
    m00, m10, m20 = x0, x1, x2
    m01, m11, m21 = y0, y1, y2
    m02, m12, m22 = z0, z1, z2
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        out[0], out[1], out[2], out[3] = w, (m21 - m12) * f, (m02 - m20) * f, (m10 - m01) * f
    elif m00 >= m11 and m00 >= m22:
        a = 0.5 * math.sqrt(1.0 + 2.0 * m00 - tr)
        f = 0.25 / a
        out[0], out[1], out[2], out[3] = (m21 - m12) * f, a, (m01 + m10) * f, (m02 + m20) * f
    elif m11 >= m22:
        a = 0.5 * math.sqrt(1.0 + 2.0 * m11 - tr)
        f = 0.25 / a
        out[0], out[1], out[2], out[3] = (m02 - m20) * f, (m01 + m10) * f, a, (m12 + m21) * f
    else:
        a = 0.5 * math.sqrt(1.0 + 2.0 * m22 - tr)
        f = 0.25 / a
        out[0], out[1], out[2], out[3] = (m10 - m01) * f, (m02 + m20) * f, (m12 + m21) * f, a
    qunit_inplace(out)
