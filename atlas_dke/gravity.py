"""Lunar gravity: point mass, J2, and a spherical-harmonic field from a shipped table.

Purpose
    Gravitational acceleration of the Moon at a point, in the inertial frame I, and the
    gravity-gradient torque on a rigid body.
Assumptions
    The Moon-fixed frame M is the principal-axis frame of the field and rotates about
    +z_I at ``OMEGA_MOON_RADPS`` (atlas_core.frames); I and M coincide at t = 0.
    The central term always uses ``MU_MOON_M3PS2`` (DE430/440); the harmonic terms use
    the table's own reference radius (1738.0 km). The table's GM (4902.80011526 km^3/s^2)
    differs from DE430's by 1e-8 relative and is not used.
Limitations
    No third bodies (Earth, Sun), no tides, no relativistic terms. The spherical-harmonic
    recursion is in unnormalised form (degree <= 60 is safe in double precision).
References
    Montenbruck & Gill, Satellite Orbits (2000), sec. 3.2.4-3.2.5 (V/W recursion).
    Lemoine et al. (2014), GRGM900C; Goossens et al. (2016), GRGM1200A, NASA PDS
    GRAIL-L-LGRS-5-RDR-V1.0 (see data/README.md).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from atlas_core.frames import J2_MOON, MU_MOON_M3PS2, OMEGA_MOON_RADPS, R_MOON_REF_M

DATA_DIR = os.path.join(os.path.dirname(__file__), "data")
DEFAULT_TABLE = os.path.join(DATA_DIR, "grgm1200a_sha_deg20.csv")


def point_mass(x: float, y: float, z: float, mu: float = MU_MOON_M3PS2):
    """Point-mass acceleration -mu r / r^3 [m/s^2] at (x, y, z) [m] (any Moon-centred frame)."""
    r2 = x * x + y * y + z * z
    k = -mu / (r2 * math.sqrt(r2))
    return k * x, k * y, k * z


def j2_perturbation(x: float, y: float, z: float, j2: float = J2_MOON,
                    mu: float = MU_MOON_M3PS2, radius_m: float = R_MOON_REF_M):
    """J2 part of the acceleration [m/s^2] at (x, y, z) [m] in a frame whose z is the pole.

    a = -(3/2) J2 mu R^2 / r^5 [x (1 - 5 z^2/r^2), y (1 - 5 z^2/r^2), z (3 - 5 z^2/r^2)].
    The pole of M is +z_I, so the same expression holds in I.
    """
    r2 = x * x + y * y + z * z
    r = math.sqrt(r2)
    k = -1.5 * j2 * mu * radius_m * radius_m / (r2 * r2 * r)
    zz = 5.0 * z * z / r2
    return k * x * (1.0 - zz), k * y * (1.0 - zz), k * z * (3.0 - zz)


@dataclass(frozen=True)
class ShTable:
    """Fully normalised Stokes coefficients C[n][m], S[n][m] up to ``degree``."""

    degree: int
    radius_m: float
    C: tuple  # tuple of tuples, C[n][m]
    S: tuple
    source: str


def load_table(path: str = DEFAULT_TABLE, degree: int | None = None) -> ShTable:
    """Read a coefficient CSV (n, m, C, S; '#' comments; 'reference_radius_m = ...').

    Parameters
    ----------
    path : str
        CSV file (see data/README.md for the format).
    degree : int, optional
        Truncation degree; default the table's full degree.
    """
    radius = R_MOON_REF_M
    rows = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            if line.startswith("#"):
                if "reference_radius_m" in line:
                    radius = float(line.split("=")[1])
                continue
            if line.startswith("n,"):
                continue
            n, m, c, s = line.split(",")
            rows.append((int(n), int(m), float(c), float(s)))
    nmax = max(r[0] for r in rows)
    if degree is None:
        degree = nmax
    if degree > nmax:
        raise ValueError(f"gravity table {os.path.basename(path)} has degree {nmax} < requested {degree}")
    C = [[0.0] * (n + 1) for n in range(degree + 1)]
    S = [[0.0] * (n + 1) for n in range(degree + 1)]
    C[0][0] = 1.0
    for n, m, c, s in rows:
        if n <= degree:
            C[n][m] = c
            S[n][m] = s
    return ShTable(degree, radius, tuple(map(tuple, C)), tuple(map(tuple, S)), path)


def unnormalise(table: ShTable):
    """Unnormalised (C, S) lists from the 4-pi fully normalised ones.

    C_nm = N_nm Cbar_nm, N_nm = sqrt((2 - delta_m0) (2n + 1) (n - m)! / (n + m)!).
    """
    C, S = [], []
    for n in range(table.degree + 1):
        cn, sn = [], []
        for m in range(n + 1):
            N = math.sqrt((1.0 if m == 0 else 2.0) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))
            cn.append(N * table.C[n][m])
            sn.append(N * table.S[n][m])
        C.append(cn)
        S.append(sn)
    return C, S


class SphericalHarmonicField:
    """Non-central part of a spherical-harmonic field (degrees 2..N), Montenbruck-Gill recursion.

    ``perturbation_M(x, y, z)`` gives the acceleration [m/s^2] at a point given in M;
    ``perturbation_I(t_s, r_I)`` rotates in and out of M at sim time t_s.
    """

    def __init__(self, table: ShTable, degree: int | None = None, mu: float = MU_MOON_M3PS2):
        self.degree = table.degree if degree is None else degree
        if self.degree > table.degree:
            raise ValueError(f"degree {self.degree} above table degree {table.degree}")
        self.R = table.radius_m
        self.mu = mu
        C, S = unnormalise(table)
        self.C = C
        self.S = S
        N = self.degree
        # flat index k(n, m) = n*(N+2) + m for V/W up to degree N+1
        self._w = N + 2
        self._nv = (N + 2) * (N + 2)
        # precomputed recursion factors, per order m: lists over n = m + 2 .. N + 1
        self._f12 = []
        for m in range(N + 2):
            self._f12.append(tuple(((2 * n - 1) / (n - m), (n + m - 1) / (n - m)) for n in range(m + 2, N + 2)))
        self._Cn = [tuple(C[n]) for n in range(N + 1)]
        self._Sn = [tuple(S[n]) for n in range(N + 1)]

    def perturbation_M(self, x: float, y: float, z: float):
        """Acceleration of degrees 2..N [m/s^2] at (x, y, z) [m] in M."""
        N = self.degree
        R = self.R
        r2 = x * x + y * y + z * z
        rho = R / r2
        x0, y0, z0 = x * rho, y * rho, z * rho
        rho2 = R * rho  # R^2 / r^2
        w = self._w
        V = [0.0] * self._nv
        W = [0.0] * self._nv
        V[0] = R / math.sqrt(r2)
        f12 = self._f12
        for m in range(N + 2):
            km = m * w + m
            if m > 0:
                kp = km - w - 1
                c = 2 * m - 1
                vp, wp = V[kp], W[kp]
                V[km] = c * (x0 * vp - y0 * wp)
                W[km] = c * (x0 * wp + y0 * vp)
            if m <= N:
                c = (2 * m + 1) * z0
                V[km + w] = c * V[km]
                W[km + w] = c * W[km]
            fm = f12[m]
            if not fm:
                continue
            k = km + 2 * w
            v2, v1 = V[km], V[km + w]
            u2, u1 = W[km], W[km + w]
            for a, b in fm:
                a *= z0
                b *= rho2
                v = a * v1 - b * v2
                u = a * u1 - b * u2
                V[k] = v
                W[k] = u
                v2, v1 = v1, v
                u2, u1 = u1, u
                k += w
        ax = ay = az = 0.0
        Cs, Ss = self._Cn, self._Sn
        for n in range(2, N + 1):
            kn1 = (n + 1) * w
            Cn, Sn = Cs[n], Ss[n]
            c0 = Cn[0]
            ax -= c0 * V[kn1 + 1]
            ay -= c0 * W[kn1 + 1]
            az -= (n + 1) * c0 * V[kn1]
            for m in range(1, n + 1):
                c, s = Cn[m], Sn[m]
                k = kn1 + m
                Vp, Wp, Vm, Wm = V[k + 1], W[k + 1], V[k - 1], W[k - 1]
                fac = 0.5 * (n - m + 1) * (n - m + 2)
                ax += 0.5 * (-c * Vp - s * Wp) + fac * (c * Vm + s * Wm)
                ay += 0.5 * (-c * Wp + s * Vp) + fac * (-c * Wm + s * Vm)
                az += (n - m + 1) * (-c * V[k] - s * W[k])
        g = self.mu / (R * R)
        return g * ax, g * ay, g * az

    def perturbation_I(self, t_s: float, x: float, y: float, z: float):
        """Acceleration of degrees 2..N [m/s^2] at (x, y, z) [m] in I at sim time t_s [s]."""
        th = OMEGA_MOON_RADPS * t_s
        c, s = math.cos(th), math.sin(th)
        xm, ym = c * x + s * y, -s * x + c * y
        ax, ay, az = self.perturbation_M(xm, ym, z)
        return c * ax - s * ay, s * ax + c * ay, az


def gravity_gradient_torque(r_B: np.ndarray, J_B: np.ndarray, mu: float = MU_MOON_M3PS2) -> np.ndarray:
    """Gravity-gradient torque [N m] about the CoM: 3 mu / r^5 (r_B x J r_B).

    Parameters
    ----------
    r_B : (3,) position of the CoM relative to the Moon centre, in B [m]
    J_B : (3, 3) inertia about the CoM, in B [kg m^2]
    """
    r = float(np.linalg.norm(r_B))
    return 3.0 * mu / r ** 5 * np.cross(r_B, J_B @ r_B)
