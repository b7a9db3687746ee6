"""On-board gravity model of the navigation filter: point mass, J2 and C22 (kernels).

Purpose: the acceleration the strapdown mechanisation adds to the measured specific
force, and its gradient for the error-state transition.
Coefficients: ``coef = [mu, R_ref, J2, C22, omega]`` (``gravity_coefficients``), the
flight software's knowledge, from its parameters.
Assumptions: the Moon's spin axis is z_I (atlas_core.frames), C22 lies in the
Moon-fixed frame M. Limitations: higher harmonics (the DKE flies a 20x20 field) are
left to the filter's gravity process noise (params ``nav.noise.gravity_process_mps2``).
References: Vallado, Fundamentals of Astrodynamics, 8.6; ../../shared/REFERENCE.md.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import J2_MOON, MU_MOON_M3PS2, OMEGA_MOON_RADPS, R_MOON_REF_M
from atlas_core.jit import kernel

C22_MOON = 2.238e-5


def gravity_coefficients(j2: float = J2_MOON, c22: float = C22_MOON) -> np.ndarray:
    return np.array([MU_MOON_M3PS2, R_MOON_REF_M, j2, c22, OMEGA_MOON_RADPS])


@kernel(inline="always")
def gravity_into(r, t_s, coef, out):
    """Gravitational acceleration at r (3,) in I [m], sim time t_s [s], into out [m/s^2]."""
    x, y, z = r[0], r[1], r[2]
    r2 = x * x + y * y + z * z
    rn = math.sqrt(r2)
    mu, Rr, j2, c22, om = coef[0], coef[1], coef[2], coef[3], coef[4]
    k = -mu / (r2 * rn)
    R2 = Rr * Rr
    f = 1.5 * j2 * R2 / r2
    zz = 5.0 * z * z / r2
    ax = k * x * (1.0 + f * (1.0 - zz))
    ay = k * y * (1.0 + f * (1.0 - zz))
    az = k * z * (1.0 + f * (3.0 - zz))
    th = om * t_s
    c, s = math.cos(th), math.sin(th)
    xm, ym = c * x + s * y, -s * x + c * y
    a = 3.0 * mu * R2 * c22
    r5 = r2 * r2 * rn
    d = xm * xm - ym * ym
    q = 5.0 * d / r2
    gxm = a * (2.0 * xm - q * xm) / r5
    gym = a * (-2.0 * ym - q * ym) / r5
    gz = -a * q * z / r5
    out[0] = ax + c * gxm - s * gym
    out[1] = ay + s * gxm + c * gym
    out[2] = az + gz


@kernel
def gravity_I(r_I, t_s, coef):
    """Gravitational acceleration at r_I [m] in I [m/s^2], shape (3,) (allocates: tests, set-up)."""
    out = np.empty(3)
    gravity_into(r_I, t_s, coef, out)
    return out
