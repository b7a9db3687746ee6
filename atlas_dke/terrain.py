"""Terrain: a spherical Moon at the site height plus an optional local height map.

Purpose
    Terrain radius under a point, so that DKE can give the altitude above the terrain and
    find where a leg foot meets the ground.
Assumptions
    Reference sphere of radius R_mean + site height_m (atlas_core.frames.Site). The height map
    is a grid over east/north of the site frame L (metres on the tangent plane; adequate within
    tens of km of the site), heights relative to the reference sphere, bilinear; zero outside.
Kernel
    ``altitude_I_k(t, x, y, z, omega, TP, E, N, H)``: TP (TP_SIZE,) = reference radius, map flag,
    the site position in M and C_LM (row-major: east, north, up in M); E, N, H the map grid
    (dummies without a map). :meth:`Terrain.altitude_I` is its Python entry.
Limitations
    No global topography; the map's heights are taken along the local vertical of the sphere.
"""

from __future__ import annotations

import math
import os

import numpy as np

from atlas_core.frames import I_to_M, M_to_L, moon_turn
from atlas_core.jit import kernel

DATA_DIR = os.path.join(os.path.dirname(__file__), "data")
TP_RREF, TP_HAS_MAP, TP_POS, TP_C_LM, TP_SIZE = 0, 1, 2, 5, 14


def data_path(path: str) -> str:
    """``path`` as given if it exists, else relative to atlas_dke/data."""
    if os.path.isabs(path) or os.path.exists(path):
        return path
    return os.path.join(DATA_DIR, path)


@kernel
def height_at_en_k(e, n, E, N, H):
    """Map height [m] at east e, north n [m], bilinear (0 outside the map)."""
    if e < E[0] or e > E[-1] or n < N[0] or n > N[-1]:
        return 0.0
    i = max(min(np.searchsorted(E, e), E.size - 1), 1)
    j = max(min(np.searchsorted(N, n), N.size - 1), 1)
    fx = (e - E[i - 1]) / (E[i] - E[i - 1])
    fy = (n - N[j - 1]) / (N[j] - N[j - 1])
    return (
        (1 - fx) * (1 - fy) * H[j - 1, i - 1]
        + fx * (1 - fy) * H[j - 1, i]
        + (1 - fx) * fy * H[j, i - 1]
        + fx * fy * H[j, i]
    )


@kernel
def altitude_I_k(t_s, x, y, z, omega, TP, E, N, H):
    """Height [m] of the point (x, y, z) in I above the terrain at sim time t_s [s]."""
    r = math.sqrt(x * x + y * y + z * z)
    if TP[TP_HAS_MAP] == 0.0:
        return r - TP[TP_RREF]
    c, s = moon_turn(t_s, omega)
    xm, ym, zm = I_to_M(c, s, x, y, z)
    e, n, _ = M_to_L(
        TP[TP_C_LM : TP_C_LM + 9].reshape((3, 3)), xm - TP[TP_POS], ym - TP[TP_POS + 1], zm - TP[TP_POS + 2]
    )
    return r - (TP[TP_RREF] + height_at_en_k(e, n, E, N, H))


class Terrain:
    """Terrain radius function around a landing site.

    Parameters
    ----------
    site : atlas_core.frames.Site
    height_map_file : str, optional
        .npz with ``east_m`` (nx,), ``north_m`` (ny,), ``height_m`` (ny, nx) [m].
    """

    def __init__(self, site, height_map_file: str = ""):
        self.site = site
        self.r_ref_m = site.radius_m + site.height_m
        self.has_map = bool(height_map_file)
        C = site.C_ML
        self.TP = np.zeros(TP_SIZE)
        self.TP[TP_RREF] = self.r_ref_m
        self.TP[TP_HAS_MAP] = 1.0 if self.has_map else 0.0
        self.TP[TP_POS : TP_POS + 3] = site.r_LM_M_m
        self.TP[TP_C_LM : TP_C_LM + 9] = C.T.ravel()
        self.e = np.zeros(2)
        self.n = np.zeros(2)
        self.h = np.zeros((2, 2))
        if self.has_map:
            d = np.load(data_path(height_map_file))
            self.e = np.ascontiguousarray(d["east_m"], dtype=np.float64)
            self.n = np.ascontiguousarray(d["north_m"], dtype=np.float64)
            self.h = np.ascontiguousarray(d["height_m"], dtype=np.float64)
            if self.h.shape != (self.n.size, self.e.size):
                raise ValueError(f"{height_map_file}: height_m must be (len(north_m), len(east_m))")

    def grid(self):
        """(TP, E, N, H): the terrain's kernel arguments."""
        return self.TP, self.e, self.n, self.h

    def height_at_en(self, e: float, n: float) -> float:
        """Map height [m] at east e, north n [m] (0 outside the map)."""
        if not self.has_map:
            return 0.0
        return float(height_at_en_k(float(e), float(n), self.e, self.n, self.h))

    def altitude_I(self, t_s: float, x: float, y: float, z: float, omega: float) -> float:
        """Height [m] of the point (x, y, z) in I above the terrain at sim time t_s."""
        return float(altitude_I_k(float(t_s), float(x), float(y), float(z), float(omega), *self.grid()))
