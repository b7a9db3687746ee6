"""On-board gravity model of the navigation filter: point mass, J2 and C22.

Purpose: the acceleration the strapdown mechanisation adds to the measured specific
force, and its gradient for the error-state transition.
Assumptions: the Moon's spin axis is z_I (atlas_core.frames), C22 lies in the
Moon-fixed frame M. Limitations: higher harmonics (the DKE flies a 20x20 field) are
left to the filter's gravity process noise (params ``nav.noise.gravity_process_mps2``).
References: Vallado, Fundamentals of Astrodynamics, 8.6; ../../shared/REFERENCE.md.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import J2_MOON, MU_MOON_M3PS2, OMEGA_MOON_RADPS, R_MOON_REF_M

C22_MOON = 2.238e-5


def gravity_I(r_I: np.ndarray, t_s: float) -> np.ndarray:
    """Gravitational acceleration at r_I [m] in I [m/s^2], shape (3,)."""
    x, y, z = r_I.tolist() if isinstance(r_I, np.ndarray) else r_I
    r2 = x * x + y * y + z * z
    r = math.sqrt(r2)
    mu = MU_MOON_M3PS2
    k = -mu / (r2 * r)
    # J2
    R2 = R_MOON_REF_M * R_MOON_REF_M
    f = 1.5 * J2_MOON * R2 / r2
    zz = 5.0 * z * z / r2
    ax = k * x * (1.0 + f * (1.0 - zz))
    ay = k * y * (1.0 + f * (1.0 - zz))
    az = k * z * (1.0 + f * (3.0 - zz))
    # C22 in M
    th = OMEGA_MOON_RADPS * t_s
    c, s = math.cos(th), math.sin(th)
    xm, ym = c * x + s * y, -s * x + c * y
    a = 3.0 * mu * R2 * C22_MOON
    r5 = r2 * r2 * r
    d = xm * xm - ym * ym
    q = 5.0 * d / r2
    gxm = a * (2.0 * xm - q * xm) / r5
    gym = a * (-2.0 * ym - q * ym) / r5
    gz = -a * q * z / r5
    return np.array([ax + c * gxm - s * gym, ay + s * gxm + c * gym, az + gz])


def gravity_gradient_I(r_I: np.ndarray) -> np.ndarray:
    """Point-mass gravity gradient d g / d r [1/s^2], shape (3, 3)."""
    x, y, z = r_I.tolist()
    r2 = x * x + y * y + z * z
    k = MU_MOON_M3PS2 / (r2 * math.sqrt(r2))
    a = 3.0 * k / r2
    return np.array([[a * x * x - k, a * x * y, a * x * z],
                     [a * x * y, a * y * y - k, a * y * z],
                     [a * x * z, a * y * z, a * z * z - k]])
