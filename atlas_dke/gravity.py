"""The truth gravity field of DKE: a spherical-harmonic table loaded for atlas_core.gravity's kernels.

Purpose
    Read a shipped coefficient table, truncate and unnormalise it, and hold it with the
    work buffers of the spherical-harmonic kernel (the formulas live once, in
    atlas_core.gravity; the DKE right-hand side calls them).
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

import os
from dataclasses import dataclass

import numpy as np

from atlas_core import gravity as core
from atlas_core.frames import J2_MOON, MU_MOON_M3PS2, R_MOON_REF_M

DATA_DIR = os.path.join(os.path.dirname(__file__), "data")
DEFAULT_TABLE = os.path.join(DATA_DIR, "grgm1200a_sha_deg20.csv")


def j2_perturbation(
    x: float, y: float, z: float, j2: float = J2_MOON, mu: float = MU_MOON_M3PS2, radius_m: float = R_MOON_REF_M
):
    """J2 part of the acceleration [m/s^2] at (x, y, z) [m], z the pole (atlas_core.gravity.j2)."""
    return core.j2(float(x), float(y), float(z), float(j2), float(mu), float(radius_m))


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
    """Unnormalised (C, S) arrays (N+1, N+1) of a fully normalised table (atlas_core.gravity.unnormalise)."""
    return core.unnormalise(table.C, table.S, table.degree)


class SphericalHarmonicField:
    """Non-central part of a spherical-harmonic field (degrees 2..N): coefficients and work buffers.

    The acceleration is atlas_core.gravity's kernel ``sh_M_to`` / ``sh_I_to``, called with
    ``C, S, degree, R, mu, V, W`` (see :meth:`args`); ``perturbation_M(x, y, z)`` and
    ``perturbation_I(t_s, x, y, z)`` are its Python entries.
    """

    def __init__(self, table: ShTable, degree: int | None = None, mu: float = MU_MOON_M3PS2):
        self.degree = table.degree if degree is None else int(degree)
        if self.degree > table.degree:
            raise ValueError(f"degree {self.degree} above table degree {table.degree}")
        self.R = float(table.radius_m)
        self.mu = float(mu)
        C, S = unnormalise(table)
        self.C = np.ascontiguousarray(C[: self.degree + 1, : self.degree + 1])
        self.S = np.ascontiguousarray(S[: self.degree + 1, : self.degree + 1])
        self.V = np.zeros((self.degree + 2, self.degree + 2))
        self.W = np.zeros((self.degree + 2, self.degree + 2))
        self._out = np.zeros(3)

    def args(self):
        """(C, S, degree, R, mu, V, W): the field's arguments of the kernels."""
        return self.C, self.S, self.degree, self.R, self.mu, self.V, self.W

    def perturbation_M(self, x: float, y: float, z: float):
        """Acceleration of degrees 2..N [m/s^2] at (x, y, z) [m] in M."""
        return tuple(core.sh_M_to(float(x), float(y), float(z), *self.args(), self._out))

    def perturbation_I(self, t_s: float, x: float, y: float, z: float):
        """Acceleration of degrees 2..N [m/s^2] at (x, y, z) [m] in I at sim time t_s [s]."""
        return tuple(core.sh_I_to(float(t_s), float(x), float(y), float(z), *self.args(), self._out))
