"""Synthetic lunar crater catalogue, generated lazily by tiles from the run seed.

Size-frequency distribution: cumulative power law N(>D) = K (D / 1 km)^-b per km^2
(K ~ 1e-2, b ~ 2 for small craters on mare surfaces near equilibrium; Neukum et al.
2001 for the production function; Melosh 1989 for equilibrium slopes). Diameters are
split into octaves [D0 2^k, D0 2^(k+1)); octave k lives on its own latitude/longitude
tile grid, whose tile side is ``tile_diameters`` x its smallest diameter, so that every
tile holds about the same number of craters and a query only visits the octaves that a
camera can resolve at its range.

Each tile (k, i_lat, i_lon) is drawn from its own generator, seeded with the run seed
and the spawn key (stream key of the sensor, k, i_lat, i_lon): the catalogue is
deterministic and independent of the order of the queries. Within a tile the craters
are uniform on the sphere (uniform longitude, uniform sin(latitude)), their number is
Poisson with mean density x tile area, and D follows the truncated power law.

Catalogue errors: each crater carries a centre error (sigma = position_sigma_frac x D,
horizontal, drawn in its tile), and the whole map carries a map-tie error, a smooth
field that blends a near-site offset (1-2 m, a high-resolution map registered to the
site) into a far offset (50-100 m) with a Gaussian of radius map_tie_near_radius_m.

Positions are in the Moon-fixed frame M, on a sphere of radius ``radius_m``.
Limitations: no crater shapes or depths, no illumination, no secondary-crater clustering.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_sen.params import CraterCatalogueParams


class CraterCatalogue:
    def __init__(self, p: CraterCatalogueParams, seed: int, key: list[int], radius_m: float,
                 site_M_m: np.ndarray, map_tie_rng: np.random.Generator):
        self.p = p
        self.seed = int(seed)
        self.key = tuple(int(k) for k in key)
        self.radius_m = float(radius_m)
        self.site_M_m = np.asarray(site_M_m, dtype=float)
        self.site_unit = self.site_M_m / np.linalg.norm(self.site_M_m)
        self.tie_near_M_m = p.map_tie_near_m * map_tie_rng.standard_normal(3)
        self.tie_far_M_m = p.map_tie_far_m * map_tie_rng.standard_normal(3)
        b = p.slope
        k_m = p.n_per_km2_at_1km * 1e-6 * (1000.0 ** b)     # N(>D) per m^2 = k_m D^-b, D in m
        self.octaves = []                                    # (D_lo, D_hi, dlat_rad, n_lat, density_per_m2)
        d = p.diameter_min_m
        while d < p.diameter_max_m:
            d_hi = min(2.0 * d, p.diameter_max_m)
            density = k_m * (d ** -b - d_hi ** -b)
            n_lat = max(1, int(math.ceil(math.pi * self.radius_m / (p.tile_diameters * d))))
            self.octaves.append((d, d_hi, math.pi / n_lat, n_lat, density))
            d = d_hi
        self._cache: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._empty = (np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)))

    # ------------------------------------------------------------------ tiles
    def _n_lon(self, k: int, i: int) -> int:
        _, _, dlat, _, _ = self.octaves[k]
        lat_lo = -0.5 * math.pi + i * dlat
        c = max(math.cos(lat_lo), math.cos(lat_lo + dlat))
        return max(1, int(math.ceil(2.0 * math.pi * c / dlat)))

    def tile(self, k: int, i: int, j: int):
        """Craters of tile (octave k, latitude row i, longitude column j).

        Returns (r_M_m (n, 3) true centres, D_m (n,), cat_err_M_m (n, 3) catalogue centre error).
        """
        key = (k, i, j)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        d_lo, d_hi, dlat, _, density = self.octaves[k]
        n_lon = self._n_lon(k, i)
        dlon = 2.0 * math.pi / n_lon
        lat_lo = -0.5 * math.pi + i * dlat
        s_lo, s_hi = math.sin(lat_lo), math.sin(min(0.5 * math.pi, lat_lo + dlat))
        area = self.radius_m ** 2 * dlon * (s_hi - s_lo)
        ss = np.random.SeedSequence(entropy=self.seed, spawn_key=self.key + key)
        rng = np.random.Generator(np.random.PCG64(ss))
        n = int(rng.poisson(density * area))
        if n == 0:
            self._cache[key] = self._empty
            return self._empty
        u = rng.random((n, 3))
        e = rng.standard_normal((n, 2))
        lon = (j + u[:, 0]) * dlon
        sl = s_lo + u[:, 1] * (s_hi - s_lo)
        cl = np.sqrt(np.maximum(0.0, 1.0 - sl * sl))
        b = self.p.slope
        D = (d_lo ** -b - u[:, 2] * (d_lo ** -b - d_hi ** -b)) ** (-1.0 / b)
        co, so = np.cos(lon), np.sin(lon)
        up = np.column_stack([cl * co, cl * so, sl])
        east = np.column_stack([-so, co, np.zeros(n)])
        north = np.column_stack([-sl * co, -sl * so, cl])
        err = (self.p.position_sigma_frac * D)[:, None] * (e[:, 0:1] * east + e[:, 1:2] * north)
        out = (self.radius_m * up, D, err)
        self._cache[key] = out
        return out

    def tiles_in_cap(self, k: int, centre_unit_M: np.ndarray, radius_rad: float) -> list[tuple[int, int, int]]:
        """Tile indices of octave k that may hold points within radius_rad of centre_unit_M."""
        _, _, dlat, n_lat, _ = self.octaves[k]
        lat_c = math.asin(max(-1.0, min(1.0, float(centre_unit_M[2]))))
        lon_c = math.atan2(float(centre_unit_M[1]), float(centre_unit_M[0])) % (2.0 * math.pi)
        i0 = max(0, int(math.floor((lat_c - radius_rad + 0.5 * math.pi) / dlat)))
        i1 = min(n_lat - 1, int(math.floor((lat_c + radius_rad + 0.5 * math.pi) / dlat)))
        polar = lat_c + radius_rad >= 0.5 * math.pi or lat_c - radius_rad <= -0.5 * math.pi
        s = math.sin(radius_rad)
        cos_lat = math.cos(lat_c)
        if polar or s >= cos_lat:
            dlam = math.pi
        else:
            dlam = math.asin(s / cos_lat)
        out = []
        for i in range(i0, i1 + 1):
            n_lon = self._n_lon(k, i)
            dlon = 2.0 * math.pi / n_lon
            if dlam >= math.pi or 2.0 * dlam + dlon >= 2.0 * math.pi:
                js = range(n_lon)
            else:
                j0 = int(math.floor((lon_c - dlam) / dlon))
                j1 = int(math.floor((lon_c + dlam) / dlon))
                js = sorted({j % n_lon for j in range(j0, j1 + 1)})
            out.extend((k, i, j) for j in js)
        return out

    def query(self, centre_unit_M: np.ndarray, radius_rad: float, d_min_m: float, d_max_m: float):
        """Craters with D in [d_min, d_max] in the tiles that cover a spherical cap.

        Returns (r_M_m (n, 3), D_m (n,), r_catalogue_M_m (n, 3)): true centres, diameters and
        catalogue centres (true + per-crater error + map tie), in a deterministic order.
        Only craters inside the cap are returned.
        """
        parts = []
        for k, (d_lo, d_hi, _, _, _) in enumerate(self.octaves):
            if d_hi < d_min_m or d_lo > d_max_m:
                continue
            for key in self.tiles_in_cap(k, centre_unit_M, radius_rad):
                t = self.tile(*key)
                if t[1].size:
                    parts.append(t)
        if not parts:
            return np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
        r = np.concatenate([t[0] for t in parts])
        D = np.concatenate([t[1] for t in parts])
        err = np.concatenate([t[2] for t in parts])
        sel = (D >= d_min_m) & (D <= d_max_m) & (r @ centre_unit_M >= self.radius_m * math.cos(radius_rad))
        r, D, err = r[sel], D[sel], err[sel]
        return r, D, r + err + self.map_tie(r)

    def map_tie(self, r_M_m: np.ndarray) -> np.ndarray:
        """Map-tie offset (n, 3) [m] of catalogue points r_M_m (n, 3)."""
        cosang = np.clip((r_M_m @ self.site_unit) / self.radius_m, -1.0, 1.0)
        d = self.radius_m * np.arccos(cosang)
        w = np.exp(-0.5 * (d / self.p.map_tie_near_radius_m) ** 2)[:, None]
        return w * self.tie_near_M_m + (1.0 - w) * self.tie_far_M_m
