"""Lunar gravity formulas: point mass, J2, C22 and the spherical-harmonic field, as kernels.

Purpose
    The one implementation of the Moon's gravitational acceleration, shared by the truth
    model (atlas_dke, a spherical-harmonic table) and the flight software (atlas_gnc, point
    mass + J2 + C22), plus the gravity-gradient torque on a rigid body.
Assumptions
    The Moon-fixed frame M is the principal-axis frame of the field and rotates about +z_I
    at ``OMEGA_MOON_RADPS`` (atlas_core.frames); I and M coincide at t = 0. Coefficients
    are unnormalised (``unnormalise`` converts a 4-pi fully normalised table).
Limitations
    No third bodies, no tides. The recursion is in unnormalised form (degree <= 60 is safe
    in double precision).
References
    Montenbruck & Gill, Satellite Orbits (2000), sec. 3.2.4-3.2.5 (V/W recursion);
    Vallado, Fundamentals of Astrodynamics (2013), 8.6; REFERENCE.md (J2, C22).
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import (
    C22_MOON,
    J2_MOON,
    MU_MOON_M3PS2,
    OMEGA_MOON_RADPS,
    R_MOON_REF_M,
    I_to_M,
    M_to_I,
    moon_turn,
)
from atlas_core.jit import kernel


@kernel
def point_mass(x, y, z, mu):
    """-mu r / r^3 [m/s^2] at (x, y, z) [m] (any Moon-centred frame), as a tuple."""
    r2 = x * x + y * y + z * z
    k = -mu / (r2 * math.sqrt(r2))
    return k * x, k * y, k * z


@kernel
def j2(x, y, z, j2_, mu, radius_m):
    """J2 part of the acceleration [m/s^2] at (x, y, z) [m], z the pole, as a tuple.

    a = -(3/2) J2 mu R^2 / r^5 [x (1 - 5 z^2/r^2), y (1 - 5 z^2/r^2), z (3 - 5 z^2/r^2)].
    The pole of M is +z_I, so the same expression holds in I.
    """
    r2 = x * x + y * y + z * z
    r = math.sqrt(r2)
    k = -1.5 * j2_ * mu * radius_m * radius_m / (r2 * r2 * r)
    zz = 5.0 * z * z / r2
    return k * x * (1.0 - zz), k * y * (1.0 - zz), k * z * (3.0 - zz)


@kernel
def c22_M(x, y, z, c22, mu, radius_m):
    """C22 part of the acceleration [m/s^2] at (x, y, z) [m] in M, as a tuple.

    From U = 3 mu R^2 C22 (x^2 - y^2) / r^5.
    """
    r2 = x * x + y * y + z * z
    r5 = r2 * r2 * math.sqrt(r2)
    a = 3.0 * mu * radius_m * radius_m * c22 / r5
    q = 5.0 * (x * x - y * y) / r2
    return a * (2.0 - q) * x, -a * (2.0 + q) * y, -a * q * z


@kernel
def low_degree_I_to(r_I, t_s, j2_, c22, out):
    """out (3,) = point mass + J2 + C22 acceleration [m/s^2] at r_I [m] in I at t_s [s]; returns out.

    The on-board model of the navigation filter (C22 in M, rotated with the Moon).
    """
    x, y, z = r_I[0], r_I[1], r_I[2]
    ax, ay, az = point_mass(x, y, z, MU_MOON_M3PS2)
    bx, by, bz = j2(x, y, z, j2_, MU_MOON_M3PS2, R_MOON_REF_M)
    c, s = moon_turn(t_s, OMEGA_MOON_RADPS)
    xm, ym, zm = I_to_M(c, s, x, y, z)
    cx, cy, cz = c22_M(xm, ym, zm, c22, MU_MOON_M3PS2, R_MOON_REF_M)
    # back to I written out: M_to_I's sums would change the order of these additions
    out[0] = ax + bx + c * cx - s * cy
    out[1] = ay + by + s * cx + c * cy
    out[2] = az + bz + cz
    return out


def low_degree_I(r_I, t_s: float, j2: float = J2_MOON, c22: float = C22_MOON) -> np.ndarray:
    """Point mass + J2 + C22 acceleration [m/s^2], (3,), at r_I [m] in I at sim time t_s [s]."""
    return low_degree_I_to(np.ascontiguousarray(r_I, dtype=np.float64), float(t_s), float(j2), float(c22), np.empty(3))


@kernel
def sh_M_to(x, y, z, C, S, degree, radius_m, mu, V, W, out):
    """out (3,) = acceleration of degrees 2..N [m/s^2] at (x, y, z) [m] in M; returns out.

    Parameters
    ----------
    C, S : (>= N+1, >= N+1) unnormalised coefficients C[n, m], S[n, m]
    degree : int, N
    V, W : (>= N+2, >= N+2) work buffers (overwritten)
    """
    N = degree
    R = radius_m
    r2 = x * x + y * y + z * z
    rho = R / r2
    x0, y0, z0 = x * rho, y * rho, z * rho
    rho2 = R * rho  # R^2 / r^2
    for n in range(N + 2):
        for m in range(N + 2):
            V[n, m] = 0.0
            W[n, m] = 0.0
    V[0, 0] = R / math.sqrt(r2)
    for m in range(N + 2):
        if m > 0:
            c = 2 * m - 1
            vp, wp = V[m - 1, m - 1], W[m - 1, m - 1]
            V[m, m] = c * (x0 * vp - y0 * wp)
            W[m, m] = c * (x0 * wp + y0 * vp)
        if m <= N:
            c = (2 * m + 1) * z0
            V[m + 1, m] = c * V[m, m]
            W[m + 1, m] = c * W[m, m]
        for n in range(m + 2, N + 2):
            a = (2 * n - 1) / (n - m) * z0
            b = (n + m - 1) / (n - m) * rho2
            V[n, m] = a * V[n - 1, m] - b * V[n - 2, m]
            W[n, m] = a * W[n - 1, m] - b * W[n - 2, m]
    ax = 0.0
    ay = 0.0
    az = 0.0
    for n in range(2, N + 1):
        c0 = C[n, 0]
        ax -= c0 * V[n + 1, 1]
        ay -= c0 * W[n + 1, 1]
        az -= (n + 1) * c0 * V[n + 1, 0]
        for m in range(1, n + 1):
            c, s = C[n, m], S[n, m]
            Vp, Wp, Vm, Wm = V[n + 1, m + 1], W[n + 1, m + 1], V[n + 1, m - 1], W[n + 1, m - 1]
            fac = 0.5 * (n - m + 1) * (n - m + 2)
            ax += 0.5 * (-c * Vp - s * Wp) + fac * (c * Vm + s * Wm)
            ay += 0.5 * (-c * Wp + s * Vp) + fac * (-c * Wm + s * Vm)
            az += (n - m + 1) * (-c * V[n + 1, m] - s * W[n + 1, m])
    g = mu / (R * R)
    out[0], out[1], out[2] = g * ax, g * ay, g * az
    return out


@kernel
def sh_I_to(t_s, x, y, z, C, S, degree, radius_m, mu, V, W, out):
    """out (3,) = acceleration of degrees 2..N [m/s^2] at (x, y, z) [m] in I at t_s [s]; returns out."""
    c, s = moon_turn(t_s, OMEGA_MOON_RADPS)
    xm, ym, zm = I_to_M(c, s, x, y, z)
    sh_M_to(xm, ym, zm, C, S, degree, radius_m, mu, V, W, out)
    out[0], out[1], out[2] = M_to_I(c, s, out[0], out[1], out[2])
    return out


@kernel
def gravity_gradient_torque(bx, by, bz, J, mu):
    """Gravity-gradient torque [N m] about the CoM, 3 mu / r^5 (r_B x J r_B), as a tuple.

    (bx, by, bz): CoM relative to the Moon centre in B [m]; J: (9,) inertia about the CoM in B,
    row-major [kg m^2].
    """
    r2 = bx * bx + by * by + bz * bz
    k = 3.0 * mu / (r2 * r2 * math.sqrt(r2))
    jx = J[0] * bx + J[1] * by + J[2] * bz
    jy = J[3] * bx + J[4] * by + J[5] * bz
    jz = J[6] * bx + J[7] * by + J[8] * bz
    return k * (by * jz - bz * jy), k * (bz * jx - bx * jz), k * (bx * jy - by * jx)


def unnormalise(Cbar, Sbar, degree: int):
    """Unnormalised (C, S) arrays (N+1, N+1) from 4-pi fully normalised ones (nested sequences).

    C_nm = N_nm Cbar_nm, N_nm = sqrt((2 - delta_m0) (2n + 1) (n - m)! / (n + m)!).
    """
    C = np.zeros((degree + 1, degree + 1))
    S = np.zeros((degree + 1, degree + 1))
    for n in range(degree + 1):
        for m in range(n + 1):
            f = math.sqrt((1.0 if m == 0 else 2.0) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))
            C[n, m] = f * Cbar[n][m]
            S[n, m] = f * Sbar[n][m]
    return C, S
