"""Terrain: a spherical Moon at the site height plus an optional local height map.

Purpose
    Terrain radius under a point, so that DKE can give the altitude above the terrain and
    find where a leg foot meets the ground.
Assumptions
    Reference sphere of radius R_mean + site height_m (atlas_core.frames.Site). The height map
    is a grid over east/north of the site frame L (metres on the tangent plane; adequate within
    tens of km of the site), heights relative to the reference sphere, bilinear; zero outside.
Limitations
    No global topography; the map's heights are taken along the local vertical of the sphere.
"""
from __future__ import annotations

import math
import os

import numpy as np

DATA_DIR = os.path.join(os.path.dirname(__file__), "data")


def data_path(path: str) -> str:
    """``path`` as given if it exists, else relative to atlas_dke/data."""
    if os.path.isabs(path) or os.path.exists(path):
        return path
    return os.path.join(DATA_DIR, path)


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
        self._east = tuple(float(a) for a in C[:, 0])
        self._north = tuple(float(a) for a in C[:, 1])
        self._pM = tuple(float(a) for a in site.r_LM_M_m)
        if self.has_map:
            d = np.load(data_path(height_map_file))
            self.e = np.asarray(d["east_m"], float)
            self.n = np.asarray(d["north_m"], float)
            self.h = np.asarray(d["height_m"], float)
            if self.h.shape != (self.n.size, self.e.size):
                raise ValueError(f"{height_map_file}: height_m must be (len(north_m), len(east_m))")

    def height_at_en(self, e: float, n: float) -> float:
        """Map height [m] at east e, north n [m] (0 outside the map)."""
        if not self.has_map:
            return 0.0
        E, N, H = self.e, self.n, self.h
        if e < E[0] or e > E[-1] or n < N[0] or n > N[-1]:
            return 0.0
        i = min(int(np.searchsorted(E, e)) , E.size - 1)
        j = min(int(np.searchsorted(N, n)), N.size - 1)
        i = max(i, 1)
        j = max(j, 1)
        fx = (e - E[i - 1]) / (E[i] - E[i - 1])
        fy = (n - N[j - 1]) / (N[j] - N[j - 1])
        return float((1 - fx) * (1 - fy) * H[j - 1, i - 1] + fx * (1 - fy) * H[j - 1, i]
                     + (1 - fx) * fy * H[j, i - 1] + fx * fy * H[j, i])

    def radius_M(self, x: float, y: float, z: float) -> float:
        """Terrain radius [m] under the point (x, y, z) given in M."""
        if not self.has_map:
            return self.r_ref_m
        p = self._pM
        dx, dy, dz = x - p[0], y - p[1], z - p[2]
        e = dx * self._east[0] + dy * self._east[1] + dz * self._east[2]
        n = dx * self._north[0] + dy * self._north[1] + dz * self._north[2]
        return self.r_ref_m + self.height_at_en(e, n)

    def altitude_I(self, t_s: float, x: float, y: float, z: float, omega: float) -> float:
        """Height [m] of the point (x, y, z) in I above the terrain at sim time t_s."""
        r = math.sqrt(x * x + y * y + z * z)
        if not self.has_map:
            return r - self.r_ref_m
        th = omega * t_s
        c, s = math.cos(th), math.sin(th)
        return r - self.radius_M(c * x + s * y, -s * x + c * y, z)
