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

from atlas_core.frames import C22_MOON, J2_MOON, MU_MOON_M3PS2
from atlas_core.gravity import low_degree_I

def gravity_I(r_I: np.ndarray, t_s: float) -> np.ndarray:
    """Gravitational acceleration at r_I [m] in I [m/s^2], shape (3,) (atlas_core.gravity.low_degree_I)."""
    return low_degree_I(r_I, t_s, J2_MOON, C22_MOON)


def gravity_gradient_I(r_I: np.ndarray) -> np.ndarray:
    """Point-mass gravity gradient d g / d r [1/s^2], shape (3, 3)."""
    x, y, z = r_I.tolist()
    r2 = x * x + y * y + z * z
    k = MU_MOON_M3PS2 / (r2 * math.sqrt(r2))
    a = 3.0 * k / r2
    return np.array([[a * x * x - k, a * x * y, a * x * z],
                     [a * x * y, a * y * y - k, a * y * z],
                     [a * x * z, a * y * z, a * z * z - k]])
