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
deterministic and independent of the order of the queries. The generator's state is
computed by ``atlas_sen.seed_state.TileStreams`` (the same bits as numpy's SeedSequence
and PCG64, without building them per tile). Within a tile the craters
are uniform on the sphere (uniform longitude, uniform sin(latitude)), their number is
Poisson with mean density x tile area, and D follows the truncated power law.

Catalogue errors: each crater carries a centre error (sigma = position_sigma_frac x D,
horizontal, drawn in its tile), and the whole map carries a map-tie error, a smooth
field that blends a near-site offset (1-2 m, a high-resolution map registered to the
site) into a far offset (50-100 m) with a Gaussian of radius map_tie_near_radius_m.

Positions are in the Moon-fixed frame M, on a sphere of radius ``radius_m``.
Storage: every generated tile is appended to one pool of preallocated arrays (true
centre, diameter, catalogue centre), grown by doubling; a tile is an index range of
the pool. A tile is first registered (its id, centre and radius, no draws) and generated
when a query first needs its craters: a plain ``window`` generates every tile it lists, a
lazy one only registers them, and ``generate_reachable`` then draws the tiles a footprint
reaches (kernel ``pending_tiles``, the tile test of the projection); since every tile has
its own generator, the catalogue is the same whichever tiles are drawn first. The per-crater math (tile filling, map tie, cap selection) runs in kernels
(atlas_core.jit); the draws of a tile come from its numpy Generator as before.

Limitations: no crater shapes or depths, no illumination, no secondary-crater clustering.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.params import CraterCatalogueParams
from atlas_sen.seed_state import TileStreams


@kernel
def map_tie_1(r0, r1, r2, site_unit, near, far, R, radius, out, i):
    """out[i] = map-tie offset of the catalogue point (r0, r1, r2) [m]: the near-site offset
    blended into the far one with a Gaussian of ``radius`` [m] in arc length from the site."""
    c = max(-1.0, min(1.0, (r0 * site_unit[0] + r1 * site_unit[1] + r2 * site_unit[2]) / R))
    d = R * math.acos(c)
    w = math.exp(-0.5 * (d / radius) ** 2)
    for a in range(3):
        out[i, a] = w * near[a] + (1.0 - w) * far[a]


@kernel
def _map_tie_n(r, site_unit, near, far, R, radius, out):
    for i in range(r.shape[0]):
        map_tie_1(r[i, 0], r[i, 1], r[i, 2], site_unit, near, far, R, radius, out, i)
    return out


@kernel
def _fill_tile(
    u, e, j, dlon, s_lo, s_hi, d_lo, d_hi, b, sigma_frac, R, site_unit, near, far, radius, start, r_out, D_out, cat_out
):
    """Craters of one tile from its draws u (n, 3), e (n, 2), written at ``start`` of the pool:
    true centre, diameter (truncated power law) and catalogue centre (true + centre error
    along east/north + map tie)."""
    a_lo, a_hi = d_lo**-b, d_hi**-b
    for n in range(u.shape[0]):
        i = start + n
        lon = (j + u[n, 0]) * dlon
        sl = s_lo + u[n, 1] * (s_hi - s_lo)
        cl = math.sqrt(max(0.0, 1.0 - sl * sl))
        D = (a_lo - u[n, 2] * (a_lo - a_hi)) ** (-1.0 / b)
        co, so = math.cos(lon), math.sin(lon)
        r0, r1, r2 = R * cl * co, R * cl * so, R * sl
        k = sigma_frac * D
        # east = (-so, co, 0), north = (-sl co, -sl so, cl)
        e0, e1, e2 = k * (-e[n, 0] * so - e[n, 1] * sl * co), k * (e[n, 0] * co - e[n, 1] * sl * so), k * e[n, 1] * cl
        r_out[i, 0], r_out[i, 1], r_out[i, 2] = r0, r1, r2
        D_out[i] = D
        map_tie_1(r0, r1, r2, site_unit, near, far, R, radius, cat_out, i)
        cat_out[i, 0] += r0 + e0
        cat_out[i, 1] += r1 + e1
        cat_out[i, 2] += r2 + e2


@kernel(inline="always")
def tile_may_reach(centres, radii, t, up, cap):
    """True when tile t (unit centre, angular radius [rad]) may reach the cap of centre up
    and radius cap [rad] (the tile test of ``atlas_sen.absnav.detectable``)."""
    return not (
        centres[t, 0] * up[0] + centres[t, 1] * up[1] + centres[t, 2] * up[2] < math.cos(min(math.pi, cap + radii[t]))
    )


@kernel
def pending_tiles(tiles, done, centres, radii, d_max, up, cap, d_min, out):
    """Tiles of ``tiles`` not generated yet (done[t] == 0) that may hold a crater of D >= d_min
    (d_max[t] >= d_min) and reach the cap (tile_may_reach): written to out, their number returned."""
    m = 0
    for t in tiles:
        if done[t] == 0 and d_max[t] >= d_min and tile_may_reach(centres, radii, t, up, cap):
            out[m] = t
            m += 1
    return m


@kernel
def in_query(r, D, i, centre, cos_radius, R, d_min, d_max):
    """True when pool crater i has d_min <= D <= d_max and lies within the cap (centre unit
    vector, cos of its radius) on the sphere of radius R."""
    if D[i] < d_min or D[i] > d_max:
        return False
    return r[i, 0] * centre[0] + r[i, 1] * centre[1] + r[i, 2] * centre[2] >= R * cos_radius


@kernel
def _select(r, D, starts, counts, centre, cos_radius, R, d_min, d_max, out):
    """Pool indices (in tile order) of the craters of the tiles that pass in_query; returns their number."""
    m = 0
    for t in range(starts.shape[0]):
        for i in range(starts[t], starts[t] + counts[t]):
            if in_query(r, D, i, centre, cos_radius, R, d_min, d_max):
                out[m] = i
                m += 1
    return m


class CraterCatalogue:
    def __init__(
        self,
        p: CraterCatalogueParams,
        seed: int,
        key: list[int],
        radius_m: float,
        site_M_m: np.ndarray,
        map_tie_rng: np.random.Generator,
    ):
        self.p = p
        self.seed = int(seed)
        self.key = tuple(int(k) for k in key)
        self._streams = TileStreams(self.seed, self.key)
        self.radius_m = float(radius_m)
        self.site_M_m = np.asarray(site_M_m, dtype=float)
        self.site_unit = self.site_M_m / np.linalg.norm(self.site_M_m)
        self.tie_near_M_m = p.map_tie_near_m * map_tie_rng.standard_normal(3)
        self.tie_far_M_m = p.map_tie_far_m * map_tie_rng.standard_normal(3)
        b = p.slope
        k_m = p.n_per_km2_at_1km * 1e-6 * (1000.0**b)  # N(>D) per m^2 = k_m D^-b, D in m
        self.octaves = []  # (D_lo, D_hi, dlat_rad, n_lat, density_per_m2)
        d = p.diameter_min_m
        while d < p.diameter_max_m:
            d_hi = min(2.0 * d, p.diameter_max_m)
            density = k_m * (d**-b - d_hi**-b)
            n_lat = max(1, int(math.ceil(math.pi * self.radius_m / (p.tile_diameters * d))))
            self.octaves.append((d, d_hi, math.pi / n_lat, n_lat, density))
            d = d_hi
        # the pool of generated craters and the tiles as index ranges of it
        self.n_pool = 0
        self.pool_r = np.empty((4096, 3))
        self.pool_D = np.empty(4096)
        self.pool_cat = np.empty((4096, 3))
        self._rows: dict[tuple[int, int], np.ndarray] = {}  # (k, i) -> tile id per column j (-1: not yet)
        self.n_tiles = 0
        self.tile_start = np.empty(1024, dtype=np.int64)
        self.tile_count = np.empty(1024, dtype=np.int64)
        self.tile_centre = np.empty((1024, 3))  # unit vector of the tile centre
        self.tile_radius = np.empty(1024)  # bound of its angular half-size [rad]
        self.tile_done = np.zeros(1024, dtype=np.int64)  # 1: its craters are drawn
        self.tile_d_max = np.empty(1024)  # bound of the diameters of its octave [m]
        self.tile_key = np.empty((1024, 3), dtype=np.int64)  # (k, i, j)
        self._pending = np.empty(1024, dtype=np.int64)

    # ------------------------------------------------------------------ tiles
    def _n_lon(self, k: int, i: int) -> int:
        _, _, dlat, _, _ = self.octaves[k]
        lat_lo = -0.5 * math.pi + i * dlat
        c = max(math.cos(lat_lo), math.cos(lat_lo + dlat))
        return max(1, int(math.ceil(2.0 * math.pi * c / dlat)))

    def _grow_pool(self, need: int) -> None:
        cap = self.pool_D.shape[0]
        while cap < need:
            cap *= 2
        for name in ("pool_r", "pool_D", "pool_cat"):
            old = getattr(self, name)
            new = np.empty((cap,) + old.shape[1:])
            new[: self.n_pool] = old[: self.n_pool]
            setattr(self, name, new)

    def _grow_tiles(self) -> None:
        t = self.tile_start.shape[0]
        self.tile_start = np.concatenate([self.tile_start, np.zeros(t, dtype=np.int64)])
        self.tile_count = np.concatenate([self.tile_count, np.zeros(t, dtype=np.int64)])
        self.tile_centre = np.vstack([self.tile_centre, np.empty((t, 3))])
        self.tile_radius = np.concatenate([self.tile_radius, np.empty(t)])
        self.tile_done = np.concatenate([self.tile_done, np.zeros(t, dtype=np.int64)])
        self.tile_d_max = np.concatenate([self.tile_d_max, np.empty(t)])
        self.tile_key = np.vstack([self.tile_key, np.empty((t, 3), dtype=np.int64)])

    def _register(self, k: int, i: int, j: int, row: np.ndarray) -> int:
        """Id of tile (k, i, j) with its geometry (centre, radius), its craters not drawn yet."""
        t = self.n_tiles
        if t == self.tile_start.shape[0]:
            self._grow_tiles()
        _, d_hi, dlat, _, _ = self.octaves[k]
        dlon = 2.0 * math.pi / row.shape[0]
        lat_lo = -0.5 * math.pi + i * dlat
        lat_hi = min(0.5 * math.pi, lat_lo + dlat)
        lat_c, lon_c = 0.5 * (lat_lo + lat_hi), (j + 0.5) * dlon
        self.tile_centre[t] = (math.cos(lat_c) * math.cos(lon_c), math.cos(lat_c) * math.sin(lon_c), math.sin(lat_c))
        self.tile_radius[t] = 0.5 * (dlat + dlon * max(math.cos(lat_lo), math.cos(lat_hi)))  # >= half-diagonal
        self.tile_start[t] = self.tile_count[t] = self.tile_done[t] = 0
        self.tile_d_max[t] = d_hi * (1.0 + 1e-6)  # with a margin for the rounding of the drawn D
        self.tile_key[t] = (k, i, j)
        row[j] = t
        self.n_tiles = t + 1
        return t

    def _row(self, k: int, i: int) -> np.ndarray:
        """Tile id per longitude column of row (k, i) (-1: not registered yet)."""
        row = self._rows.get((k, i))
        if row is None:
            row = self._rows[(k, i)] = np.full(self._n_lon(k, i), -1, dtype=np.int64)
        return row

    def generate(self, t: int) -> None:
        """Draw the craters of registered tile t (once) from its own generator into the pool."""
        if self.tile_done[t]:
            return
        k, i, j = (int(v) for v in self.tile_key[t])
        d_lo, d_hi, dlat, _, density = self.octaves[k]
        n_lon = self._n_lon(k, i)
        dlon = 2.0 * math.pi / n_lon
        lat_lo = -0.5 * math.pi + i * dlat
        lat_hi = min(0.5 * math.pi, lat_lo + dlat)
        s_lo, s_hi = math.sin(lat_lo), math.sin(lat_hi)
        area = self.radius_m**2 * dlon * (s_hi - s_lo)
        rng = self._streams.generator((k, i, j))  # the generator of SeedSequence(seed, key + (k, i, j))
        n = int(rng.poisson(density * area))
        start = self.n_pool
        if n:
            u = rng.random((n, 3))
            e = rng.standard_normal((n, 2))
            if start + n > self.pool_D.shape[0]:
                self._grow_pool(start + n)
            p = self.p
            _fill_tile(
                u,
                e,
                j,
                dlon,
                s_lo,
                s_hi,
                d_lo,
                d_hi,
                p.slope,
                p.position_sigma_frac,
                self.radius_m,
                self.site_unit,
                self.tie_near_M_m,
                self.tie_far_M_m,
                p.map_tie_near_radius_m,
                start,
                self.pool_r,
                self.pool_D,
                self.pool_cat,
            )
            self.n_pool = start + n
        self.tile_start[t], self.tile_count[t], self.tile_done[t] = start, n, 1

    def tile_id(self, k: int, i: int, j: int) -> int:
        """Id of tile (octave k, latitude row i, longitude column j), generated on first use."""
        row = self._row(k, i)
        t = int(row[j]) if row[j] >= 0 else self._register(k, i, j, row)
        self.generate(t)
        return t

    def generate_reachable(self, tiles: np.ndarray, up: np.ndarray, cap: float, d_min: float) -> int:
        """Generate the tiles of a lazy window (``window(..., lazy=True)``) that the crater
        projection (``atlas_sen.absnav.detectable``) will scan for this footprint (centre up,
        radius cap [rad]) and smallest diameter d_min [m]; returns how many it generated."""
        if self._pending.shape[0] < tiles.shape[0]:
            self._pending = np.empty(tiles.shape[0], dtype=np.int64)
        m = pending_tiles(
            tiles, self.tile_done, self.tile_centre, self.tile_radius, self.tile_d_max, up, cap, d_min, self._pending
        )
        for t in self._pending[:m].tolist():
            self.generate(t)
        return m

    def tile(self, k: int, i: int, j: int):
        """Craters of tile (octave k, latitude row i, longitude column j).

        Returns (r_M_m (n, 3) true centres, D_m (n,), cat_err_M_m (n, 3) catalogue centre
        error: catalogue centre - true centre - map tie).
        """
        t = self.tile_id(k, i, j)
        a, n = int(self.tile_start[t]), int(self.tile_count[t])
        r = self.pool_r[a : a + n].copy()
        return r, self.pool_D[a : a + n].copy(), self.pool_cat[a : a + n] - r - self.map_tie(r)

    def _rows_in_cap(self, k: int, centre_unit_M: np.ndarray, radius_rad: float):
        """(latitude row i, longitude columns js (int64, ascending)) of the tiles of octave k
        that may hold points within radius_rad of centre_unit_M."""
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
        for i in range(i0, i1 + 1):
            n_lon = self._n_lon(k, i)
            dlon = 2.0 * math.pi / n_lon
            if dlam >= math.pi or 2.0 * dlam + dlon >= 2.0 * math.pi:
                js = np.arange(n_lon)
            else:
                j0 = int(math.floor((lon_c - dlam) / dlon))
                j1 = int(math.floor((lon_c + dlam) / dlon))
                js = np.unique(np.arange(j0, j1 + 1) % n_lon)
            yield i, js

    def window(
        self, centre_unit_M: np.ndarray, radius_rad: float, d_min_m: float, d_max_m: float, lazy: bool = False
    ) -> np.ndarray:
        """Ids (int64, in query order) of the tiles that may hold craters with D in [d_min,
        d_max] within radius_rad of centre_unit_M: the non-empty ones, generated on first use;
        with ``lazy``, every tile registered but none generated (``generate_reachable``)."""
        parts = []
        for k, (d_lo, d_hi, _, _, _) in enumerate(self.octaves):
            if d_hi < d_min_m or d_lo > d_max_m:
                continue
            for i, js in self._rows_in_cap(k, centre_unit_M, radius_rad):
                row = self._row(k, i)
                ids = row[js]
                if (ids < 0).any():
                    for j in js[ids < 0].tolist():
                        self._register(k, i, j, row)
                    ids = row[js]
                if not lazy:
                    for t in ids.tolist():
                        self.generate(t)
                    ids = ids[self.tile_count[ids] > 0]
                parts.append(ids)
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def query(self, centre_unit_M: np.ndarray, radius_rad: float, d_min_m: float, d_max_m: float):
        """Craters with D in [d_min, d_max] in the tiles that cover a spherical cap.

        Returns (r_M_m (n, 3), D_m (n,), r_catalogue_M_m (n, 3)): true centres, diameters and
        catalogue centres (true + per-crater error + map tie), in a deterministic order.
        Only craters inside the cap are returned.
        """
        ids = self.window(centre_unit_M, radius_rad, d_min_m, d_max_m)
        starts, counts = self.tile_start[ids], self.tile_count[ids]
        out = np.empty(int(counts.sum()), dtype=np.int64)
        m = _select(
            self.pool_r,
            self.pool_D,
            starts,
            counts,
            np.asarray(centre_unit_M, dtype=float),
            math.cos(radius_rad),
            self.radius_m,
            float(d_min_m),
            float(d_max_m),
            out,
        )
        idx = out[:m]
        return self.pool_r[idx], self.pool_D[idx], self.pool_cat[idx]

    def map_tie(self, r_M_m: np.ndarray) -> np.ndarray:
        """Map-tie offset (n, 3) [m] of catalogue points r_M_m (n, 3)."""
        r = np.ascontiguousarray(r_M_m, dtype=float).reshape(-1, 3)
        return _map_tie_n(
            r,
            self.site_unit,
            self.tie_near_M_m,
            self.tie_far_M_m,
            self.radius_m,
            self.p.map_tie_near_radius_m,
            np.empty_like(r),
        )


def run_catalogue(p, seed: int, sen_name: str, lat_deg: float, lon_deg: float, height_m: float) -> CraterCatalogue:
    """The crater catalogue of a run: the craters, catalogue errors and map tie that the SEN
    module named ``sen_name`` of run ``seed`` flies (and renders) at the site (lat_deg, lon_deg,
    height_m), on the sphere of radius R_MOON_MEAN_M + height_m.

    It is also the map an on-board vision system carries (examples/vision_node): the catalogue
    positions (``pool_cat``, ``query``'s third array) are what it may use; the true centres are
    the world's. ``p``: CraterCatalogueParams, or its mapping (the run's vehicle data,
    ``sensors.absnav.catalogue``).
    """
    from atlas_core.frames import R_MOON_MEAN_M, site_position_M
    from atlas_core.seeding import stream, stream_key

    if not isinstance(p, CraterCatalogueParams):
        p = CraterCatalogueParams(**dict(p))
    return CraterCatalogue(
        p,
        seed,
        stream_key(sen_name, "crater_catalogue"),
        R_MOON_MEAN_M + height_m,
        site_position_M(lat_deg, lon_deg, height_m),
        stream(seed, sen_name, "crater_map_tie"),
    )
