"""Rigid-body mass-property algebra shared by the truth and the flight software.

Purpose
    The parallel-axis theorem (a point mass, or a body's inertia moved to another point)
    and the inverse of a 3x3 inertia, as kernels on 3x3 float64 arrays.
Assumptions
    Inertia matrices are about the stated point, in one frame, kg m^2; d is the vector from
    the reference point to the mass (or to the body's CoM) in the same frame [m].
References
    Goldstein, Classical Mechanics (3rd ed.), sec. 5.3 (Steiner's theorem).
"""

from __future__ import annotations

import numpy as np

from atlas_core.jit import kernel


@kernel
def parallel_axis_add(J, m, dx, dy, dz):
    """J += m (|d|^2 1 - d d^T): a point mass m [kg] at d [m] (or a body of mass m whose CoM is at d).

    ``J`` is a (3, 3) array, updated in place and returned.
    """
    J[0, 0] += m * (dy * dy + dz * dz)
    J[1, 1] += m * (dx * dx + dz * dz)
    J[2, 2] += m * (dx * dx + dy * dy)
    J[0, 1] -= m * dx * dy
    J[1, 0] -= m * dx * dy
    J[0, 2] -= m * dx * dz
    J[2, 0] -= m * dx * dz
    J[1, 2] -= m * dy * dz
    J[2, 1] -= m * dy * dz
    return J


@kernel
def inv3_to(J, out):
    """out = J^-1 for a (3, 3) matrix (cofactors); returns out."""
    a, b, c = J[0, 0], J[0, 1], J[0, 2]
    d, e, f = J[1, 0], J[1, 1], J[1, 2]
    g, h, i = J[2, 0], J[2, 1], J[2, 2]
    A = e * i - f * h
    B = -(d * i - f * g)
    C = d * h - e * g
    det = a * A + b * B + c * C
    out[0, 0], out[0, 1], out[0, 2] = A / det, -(b * i - c * h) / det, (b * f - c * e) / det
    out[1, 0], out[1, 1], out[1, 2] = B / det, (a * i - c * g) / det, -(a * f - c * d) / det
    out[2, 0], out[2, 1], out[2, 2] = C / det, -(a * h - b * g) / det, (a * e - b * d) / det
    return out


def parallel_axis(J, m: float, d) -> np.ndarray:
    """A new (3, 3) inertia: J + m (|d|^2 1 - d d^T) [kg m^2] (see :func:`parallel_axis_add`)."""
    out = np.array(J, dtype=np.float64).reshape(3, 3)
    return parallel_axis_add(out, float(m), float(d[0]), float(d[1]), float(d[2]))
