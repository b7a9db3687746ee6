"""Small-vector helpers for the 8 Hz loop: 3-vector cross products and norms on floats.

Purpose: numpy's general ``cross``/``norm`` cost ~10x more than the arithmetic on three
floats; these give the same results for shape (3,) (and (n, 3) for ``cross_rows``).
"""
from __future__ import annotations

import math

import numpy as np


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors."""
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b for (n, 3) arrays (either may be (3,), broadcast)."""
    a = np.atleast_2d(a)
    b = np.atleast_2d(b)
    out = np.empty((max(a.shape[0], b.shape[0]), 3))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def norm3(a) -> float:
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    return math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)


def skew3(v) -> np.ndarray:
    x, y, z = v.tolist() if isinstance(v, np.ndarray) else v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def qmul4(p, q) -> np.ndarray:
    """Hamilton product p (x) q, scalar first (as atlas_core.frames.qmul), on floats."""
    pw, px, py, pz = p.tolist() if isinstance(p, np.ndarray) else p
    qw, qx, qy, qz = q.tolist() if isinstance(q, np.ndarray) else q
    return np.array([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw])


def qexp(phi) -> np.ndarray:
    """Quaternion of a rotation vector [rad] (as atlas_core.frames.quat_from_rotvec)."""
    x, y, z = phi.tolist() if isinstance(phi, np.ndarray) else phi
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        w, x, y, z = 1.0, 0.5 * x, 0.5 * y, 0.5 * z
        n = math.sqrt(w * w + x * x + y * y + z * z)
        return np.array([w / n, x / n, y / n, z / n])
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * x, s * y, s * z])


def qunit(q) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part (as atlas_core.frames.qnormalize)."""
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return np.array([w / n, x / n, y / n, z / n])


def qdcm(q) -> np.ndarray:
    """Rotation matrix of q (as atlas_core.frames.dcm)."""
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def qlog(q) -> np.ndarray:
    """Rotation vector of a unit quaternion, shortest rotation (as rotvec_from_quat)."""
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])
    k = 2.0 * math.atan2(s, w) / s
    return np.array([x * k, y * k, z * k])


def qconj4(q) -> np.ndarray:
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    return np.array([w, -x, -y, -z])


def quat_from_axes(x, y, z) -> np.ndarray:
    """q_AB of the orthonormal columns x, y, z (axes of B in A), Shepperd's method on floats
    (as atlas_core.frames.dcm_to_quat)."""
    m00, m10, m20 = x
    m01, m11, m21 = y
    m02, m12, m22 = z
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        q = (w, (m21 - m12) * f, (m02 - m20) * f, (m10 - m01) * f)
    elif m00 >= m11 and m00 >= m22:
        a = 0.5 * math.sqrt(1.0 + 2.0 * m00 - tr)
        f = 0.25 / a
        q = ((m21 - m12) * f, a, (m01 + m10) * f, (m02 + m20) * f)
    elif m11 >= m22:
        a = 0.5 * math.sqrt(1.0 + 2.0 * m11 - tr)
        f = 0.25 / a
        q = ((m02 - m20) * f, (m01 + m10) * f, a, (m12 + m21) * f)
    else:
        a = 0.5 * math.sqrt(1.0 + 2.0 * m22 - tr)
        f = 0.25 / a
        q = ((m10 - m01) * f, (m02 + m20) * f, (m12 + m21) * f, a)
    return qunit(q)
