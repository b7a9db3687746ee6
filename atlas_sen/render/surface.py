"""Surface model of the rendered cameras: the local height field of one image.

Purpose
    For one view, a regular grid on the tangent plane of the catalogue sphere at the
    footprint centre, covering the footprint at a spacing matched to the ground sample
    distance (the level of detail follows the altitude: ~21 m cells at 30 km for the crater
    camera, ~7 cm at 100 m), with the relief the cameras see:

    - every catalogued crater of diameter >= ``crater_min_cells`` cells whose rim flank
      reaches the grid, as a paraboloid bowl with a raised rim (simple fresh craters: depth
      rim-to-floor d = 0.2 D, rim height h = 0.04 D; Pike 1977, "Size-dependence in the shape
      of fresh impact craters on the Moon") and a flank outside the rim that falls off as
      the ejecta thickness, h (r / R)^-3 (McGetchin et al. 1973; Melosh 1989, "Impact
      Cratering", ch. 6), tapered to zero at ``ejecta_reach_radii`` radii:

          r <= R:  z = h - d + d (r / R)^2
          r >  R:  z = h ((R / r)^3 - q^-3) / (1 - q^-3),   q = ejecta_reach_radii;

      craters superpose additively;
    - below the smallest crater, a fractal value noise (octaves of wavelength 2^k m with
      amplitude ``relief_amplitude_m`` (lambda / 1 m)^H, each on its own lattice rotated by
      the golden angle, smoothstep-interpolated), keyed on the run seed and on the
      Moon-fixed position of each node (through a chart of M: the east and north
      coordinates of the point along the catalogue site's east and north axes), so that
      neighbouring and successive images see the same relief. An octave enters between
      one and two cells of wavelength with a linear weight, so that descending adds detail
      without popping.

Frames and conventions
    G, the grid frame: origin at the tangent point c = R u0 on the catalogue sphere (radius
    R), z_G = u0, x_G east and y_G north at u0 (``tangent_frame``); C_MG has the axes of G
    as columns in M. Node (i, j) lies at x = x0 + i dx, y = y0 + j dx, and ``z[j, i]`` is
    its height above the tangent plane along z_G: the sphere's drop
    -(x^2 + y^2) / (R + sqrt(R^2 - x^2 - y^2)) plus the relief (``HeightField.relief_m``
    gives the relief alone: heights relative to the catalogue sphere).
Assumptions
    The relief is added along z_G, not along the local vertical: over a grid of half-width
    w the two differ by w / R (0.4 deg for the 22 km footprint of 30 km altitude), so a
    2 km deep bowl at the grid edge shifts by ~13 m (under one cell). Crater centres are
    placed by their orthographic projection on the plane (a distance error of (w/R)^2 / 2).
    Deterministic: the crater list is the catalogue's deterministic query for the view, the
    noise a hash of integer lattice coordinates; the sums run in a fixed order.
Limitations
    Only fresh simple bowls (no central peaks, terraces or degraded craters; Pike's complex
    craters above ~15 km are drawn as bowls too); one albedo; no boulders; the noise chart is
    valid within ~60 deg of the site. The relief is exact only at nodes (bilinear cells).
References
    Pike, R. J. (1977), in Impact and Explosion Cratering, 489-509. McGetchin, T. R., Settle,
    M., Head, J. W. (1973), EPSL 20, 226-236. Melosh, H. J. (1989), Impact Cratering.
    Rosenburg, M. A. et al. (2011), JGR 116, E02001 (lunar Hurst exponents).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.crater_catalogue import CraterCatalogue
from atlas_sen.params import CameraRenderParams

M32 = 0xFFFFFFFF
GOLDEN_ANGLE_RAD = math.pi * (3.0 - math.sqrt(5.0))


@kernel
def mix32(h):
    """32-bit integer finaliser (Wellons' lowbias32) on an int64 holding 0 <= h < 2^32; the
    products keep their low 32 bits, so compiled (wrapping) and interpreted code agree."""
    h = h & M32
    h ^= h >> 16
    h = (h * 0x7FEB352D) & M32
    h ^= h >> 15
    h = (h * 0x846CA68B) & M32
    h ^= h >> 16
    return h


@kernel
def lattice_value(ix, iy, key):
    """Value in [-1, 1) of lattice node (ix, iy) of the octave with hash ``key`` (< 2^32)."""
    h = mix32(((ix & M32) * 0x27D4EB2F + (iy & M32) * 0x165667B1 + key) & M32)
    return h * (2.0 / 4294967296.0) - 1.0


@kernel
def sphere_drop(x, y, R):
    """Height [m] of the sphere of radius R below its tangent plane at plane offset (x, y) [m]."""
    rr = x * x + y * y
    return -rr / (R + math.sqrt(max(0.0, R * R - rr)))


@kernel
def fill_sphere(z, x0, y0, dx, R):
    """z[j, i] = the sphere's drop at node (i, j)."""
    ny, nx = z.shape
    for j in range(ny):
        y = y0 + j * dx
        for i in range(nx):
            z[j, i] = sphere_drop(x0 + i * dx, y, R)


@kernel
def chart_coords(px, py, x0, y0, h, R, chart):
    """Chart coordinates (px, py) (ny, nx) [m] of the nodes of a grid of spacing h [m] from
    (x0, y0) in G: (chart[0] + x chart[1] + y chart[2] + zs chart[3], chart[4] + ... + zs
    chart[7]) with zs the node's sphere drop: the east and north coordinates, along the
    site's axes, of the Moon-fixed point of the sphere under the node."""
    ny, nx = px.shape
    for j in range(ny):
        y = y0 + j * h
        for i in range(nx):
            x = x0 + i * h
            zs = sphere_drop(x, y, R)
            px[j, i] = chart[0] + x * chart[1] + y * chart[2] + zs * chart[3]
            py[j, i] = chart[4] + x * chart[5] + y * chart[6] + zs * chart[7]


@kernel
def add_octave(out, px, py, inv_wave, amp, cos_a, sin_a, key):
    """Add one octave of value noise at the chart coordinates (px, py) to out (ny, nx): a
    lattice rotated by (cos_a, sin_a), of spacing 1 / inv_wave [m], node values
    lattice_value(., ., key) x amp, smoothstep-interpolated; corner values are reused from
    one node to the next."""
    ny, nx = out.shape
    for j in range(ny):
        cx = cy = math.nan
        v00 = v10 = v01 = v11 = 0.0
        for i in range(nx):
            qx = (cos_a * px[j, i] + sin_a * py[j, i]) * inv_wave
            qy = (cos_a * py[j, i] - sin_a * px[j, i]) * inv_wave
            fx = np.floor(qx)
            fy = np.floor(qy)
            if fx != cx or fy != cy:
                ix = int(fx)
                iy = int(fy)
                if fy == cy and fx == cx + 1.0:
                    v00, v01 = v10, v11
                    v10 = lattice_value(ix + 1, iy, key)
                    v11 = lattice_value(ix + 1, iy + 1, key)
                elif fy == cy and fx == cx - 1.0:
                    v10, v11 = v00, v01
                    v00 = lattice_value(ix, iy, key)
                    v01 = lattice_value(ix, iy + 1, key)
                else:
                    v00 = lattice_value(ix, iy, key)
                    v10 = lattice_value(ix + 1, iy, key)
                    v01 = lattice_value(ix, iy + 1, key)
                    v11 = lattice_value(ix + 1, iy + 1, key)
                cx, cy = fx, fy
            tx = qx - fx
            ty = qy - fy
            sx = tx * tx * (3.0 - 2.0 * tx)
            sy = ty * ty * (3.0 - 2.0 * ty)
            a = v00 + (v10 - v00) * sx
            b = v01 + (v11 - v01) * sx
            out[j, i] += amp * (a + (b - a) * sy)


@kernel
def upsample_add(fine, coarse):
    """fine[j, i] += coarse bilinear at (i / 2, j / 2): a grid of twice the spacing on the same
    origin (coarse (ny, nx) >= ((fine's - 1) >> 1) + 2)."""
    ny, nx = fine.shape
    for j in range(ny):
        J = j >> 1
        odd_j = j & 1
        for i in range(nx):
            I = i >> 1
            if i & 1:
                a = 0.5 * (coarse[J, I] + coarse[J, I + 1])
                b = 0.5 * (coarse[J + 1, I] + coarse[J + 1, I + 1])
            else:
                a = coarse[J, I]
                b = coarse[J + 1, I]
            fine[j, i] += 0.5 * (a + b) if odd_j else a


@kernel
def crater_height(rr, R, d, h, reach, tail):
    """Height [m] of a crater of radius R, depth d (rim to floor) and rim height h at squared
    distance rr [m^2] from its centre: paraboloid bowl, then h ((R/r)^3 - tail) / (1 - tail)
    out to reach [m] (tail = (R / reach)^3), zero beyond."""
    if rr <= R * R:
        return h - d + d * rr / (R * R)
    if rr >= reach * reach:
        return 0.0
    q = R / math.sqrt(rr)
    return h * (q * q * q - tail) / (1.0 - tail)


@kernel
def stamp_craters(z, x0, y0, dx, xc, yc, D, depth_ratio, rim_ratio, reach_radii):
    """Add craters k (centre (xc[k], yc[k]) in G [m], diameter D[k] [m]) to the heights z,
    in the order given (additive superposition)."""
    ny, nx = z.shape
    tail = reach_radii**-3.0
    for k in range(D.shape[0]):
        R = 0.5 * D[k]
        d = depth_ratio * D[k]
        h = rim_ratio * D[k]
        reach = reach_radii * R
        i0 = max(0, int(math.ceil((xc[k] - reach - x0) / dx)))
        i1 = min(nx - 1, int(math.floor((xc[k] + reach - x0) / dx)))
        j0 = max(0, int(math.ceil((yc[k] - reach - y0) / dx)))
        j1 = min(ny - 1, int(math.floor((yc[k] + reach - y0) / dx)))
        for j in range(j0, j1 + 1):
            ey = y0 + j * dx - yc[k]
            for i in range(i0, i1 + 1):
                ex = x0 + i * dx - xc[k]
                z[j, i] += crater_height(ex * ex + ey * ey, R, d, h, reach, tail)


def tangent_frame(u0: np.ndarray, x_hint_M: np.ndarray | None = None) -> np.ndarray:
    """C_MG (3x3): columns x_G, y_G, z_G = u0 in M at the unit vector u0, with x_G along the
    part of x_hint_M across u0 (default, or when x_hint_M is nearly along u0: east; at a pole
    east is +y_M)."""
    u = np.asarray(u0, dtype=float) / np.linalg.norm(u0)
    e = None
    if x_hint_M is not None:
        h = np.asarray(x_hint_M, dtype=float)
        e = h - (h @ u) * u
        e = None if np.linalg.norm(e) < 1e-6 * np.linalg.norm(h) else e
    if e is None:
        e = np.cross([0.0, 0.0, 1.0], u)
        if np.linalg.norm(e) < 1e-9:
            e = np.array([0.0, 1.0, 0.0])
    e = e / np.linalg.norm(e)
    return np.column_stack([e, np.cross(u, e), u])


@dataclass
class HeightField:
    """Heights z (ny, nx) [m] above the tangent plane at origin_M_m (the point R u0 of the
    catalogue sphere), along z_G, at nodes x0 + i dx, y0 + j dx of the grid frame G (axes the
    columns of C_MG)."""

    origin_M_m: np.ndarray
    C_MG: np.ndarray
    x0_m: float
    y0_m: float
    spacing_m: float
    z_m: np.ndarray
    radius_m: float
    n_craters: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        return self.z_m.shape

    def relief_m(self) -> np.ndarray:
        """Heights (ny, nx) [m] of the nodes relative to the catalogue sphere (along z_G)."""
        drop = np.empty_like(self.z_m)
        fill_sphere(drop, self.x0_m, self.y0_m, self.spacing_m, self.radius_m)
        return self.z_m - drop

    def to_grid(self, r_M_m: np.ndarray) -> np.ndarray:
        """Coordinates in G (n, 3) [m] of points r_M_m (n, 3) in M."""
        return (np.asarray(r_M_m, dtype=float) - self.origin_M_m) @ self.C_MG


class SurfaceModel:
    """Builds the height field of a view: catalogue craters plus fine relief.

    Parameters
    ----------
    p : CameraRenderParams (crater shape, relief, grid figures)
    radius_m : radius of the catalogue sphere [m]
    seed : run seed (keys the fine relief)
    catalogue : CraterCatalogue or None (no catalogued craters)
    site_unit_M : unit vector of the site in M for the relief's chart (default: the
        catalogue's site, else +z_M)
    """

    def __init__(
        self,
        p: CameraRenderParams,
        radius_m: float,
        seed: int,
        catalogue: CraterCatalogue | None = None,
        site_unit_M: np.ndarray | None = None,
    ):
        self.p = p
        self.radius_m = float(radius_m)
        self.catalogue = catalogue
        if site_unit_M is None:
            site_unit_M = catalogue.site_unit if catalogue is not None else np.array([0.0, 0.0, 1.0])
        self._C_MS = tangent_frame(np.asarray(site_unit_M, dtype=float))  # the chart's east, north, up
        s = int(seed)
        self._seed_key = mix32(mix32(s & M32) ^ ((s >> 32) & M32) ^ 0x5EED)
        self._chart = np.empty((2, 0))

    # ------------------------------------------------------------------ craters
    def craters(self, u0: np.ndarray, cap_rad: float, d_min_m: float):
        """Catalogue craters of D >= d_min_m whose flank (ejecta_reach_radii radii) may reach
        the cap of centre u0 and radius cap_rad [rad]: (r_M_m (n, 3), D_m (n,)), in a
        deterministic order (by octave, then the catalogue's query order)."""
        cat = self.catalogue
        if cat is None:
            return np.zeros((0, 3)), np.zeros(0)
        rs, Ds = [], []
        last = len(cat.octaves) - 1
        for k, (d_lo, d_hi, _, _, _) in enumerate(cat.octaves):
            if d_hi < d_min_m:
                continue
            cap = cap_rad + 0.5 * self.p.ejecta_reach_radii * d_hi / cat.radius_m
            r, D, _ = cat.query(u0, min(cap, math.pi), max(d_lo, d_min_m), d_hi)
            keep = (D >= d_lo) & ((D < d_hi) | (k == last))  # each crater in its own octave once
            rs.append(r[keep])
            Ds.append(D[keep])
        if not rs:
            return np.zeros((0, 3)), np.zeros(0)
        return np.concatenate(rs), np.concatenate(Ds)

    # ------------------------------------------------------------------ relief
    def relief_octaves(self, dx: float):
        """(wavelengths [m], amplitudes [m]) of the noise octaves on a grid of spacing dx [m]:
        wavelengths 2^k m from dx (weight 0, rising linearly to 1 at 2 dx) to the maximum."""
        p = self.p
        if p.relief_amplitude_m <= 0.0:
            return np.zeros(0), np.zeros(0)
        k0 = int(math.floor(math.log2(dx))) + 1
        k1 = int(math.floor(math.log2(p.relief_max_wavelength_m)))
        waves, amps = [], []
        for k in range(k0, k1 + 1):
            lam = 2.0**k
            w = min(1.0, max(0.0, lam / dx - 1.0))
            if w > 0.0:
                waves.append(lam)
                amps.append(w * p.relief_amplitude_m * lam**p.relief_hurst)
        return np.array(waves), np.array(amps)

    def relief_bound_m(self, dx: float) -> float:
        """Bound [m] of |fine relief| on a grid of spacing dx (the sum of the amplitudes)."""
        return float(self.relief_octaves(dx)[1].sum())

    def _add_relief(self, z, u0, C_MG, x0, y0, dx):
        """Add the noise octaves to z (ny, nx) as a pyramid: the octaves of wavelength up to
        16 dx on the grid itself, a longer one on the level of spacing 2^L dx that gives it
        8 to 16 nodes per wavelength; each level is bilinearly upsampled into the next finer."""
        waves, amps = self.relief_octaves(dx)
        if not waves.size:
            return
        R = self.radius_m
        chart = self._chart_vector(u0, C_MG)
        ny, nx = z.shape
        levels = [max(0, int(math.ceil(math.log2(w / (16.0 * dx)) - 1e-9))) for w in waves]
        dims = [(ny, nx)]
        for _ in range(max(levels)):
            dims.append((((dims[-1][0] - 1) >> 1) + 2, ((dims[-1][1] - 1) >> 1) + 2))
        acc = None
        for L in range(max(levels), -1, -1):
            shape = dims[L]
            out = z if L == 0 else np.zeros(shape)
            if L in levels:
                px, py = self._chart_buffers(shape)
                chart_coords(px, py, x0, y0, dx * 2.0**L, R, chart)
            for w, a, lv in zip(waves, amps, levels):
                if lv != L:
                    continue
                k = int(round(math.log2(w)))
                ang = GOLDEN_ANGLE_RAD * k
                key = mix32(self._seed_key ^ mix32((k + 1000) & M32))
                add_octave(out, px, py, 1.0 / w, a, math.cos(ang), math.sin(ang), key)
            if acc is not None:
                upsample_add(out, acc)
            acc = out

    def _chart_vector(self, u0, C_MG) -> np.ndarray:
        """The affine map (8,) of ``chart_coords`` for the grid tangent at u0 with axes C_MG."""
        c = self.radius_m * u0
        E, N = self._C_MS[:, 0], self._C_MS[:, 1]
        e, n = C_MG[:, 0], C_MG[:, 1]
        return np.array([c @ E, e @ E, n @ E, u0 @ E, c @ N, e @ N, n @ N, u0 @ N])

    def _chart_buffers(self, shape):
        n = shape[0] * shape[1]
        if self._chart.shape[1] < n:
            self._chart = np.empty((2, n))
        return self._chart[0, :n].reshape(shape), self._chart[1, :n].reshape(shape)

    # ------------------------------------------------------------------ build
    def build(
        self,
        u0: np.ndarray,
        x0_m: float,
        y0_m: float,
        spacing_m: float,
        nx: int,
        ny: int,
        craters=None,
        out: np.ndarray | None = None,
        x_hint_M: np.ndarray | None = None,
    ) -> HeightField:
        """The height field of the grid (nx, ny nodes from (x0, y0) at spacing_m) on the
        tangent plane at unit vector u0.

        ``craters``: (r_M_m (n, 3), D_m (n,)) to draw, default: the catalogue's for the grid
        (``craters`` over its circumscribed cap, D >= crater_min_cells cells). ``out``: a
        float64 buffer of at least ny * nx elements to hold the heights. ``x_hint_M``: the
        direction in M that x_G follows (``tangent_frame``; default east).
        """
        p = self.p
        R = self.radius_m
        u0 = np.asarray(u0, dtype=float) / np.linalg.norm(u0)
        C_MG = tangent_frame(u0, x_hint_M)
        c = R * u0
        dx = float(spacing_m)
        if out is None or out.size < nx * ny:
            out = np.empty(nx * ny)
        z = out[: nx * ny].reshape(ny, nx)
        fill_sphere(z, float(x0_m), float(y0_m), dx, R)
        self._add_relief(z, u0, C_MG, float(x0_m), float(y0_m), dx)
        if craters is None:
            half = 0.5 * math.hypot(nx - 1, ny - 1) * dx
            cx, cy = x0_m + 0.5 * (nx - 1) * dx, y0_m + 0.5 * (ny - 1) * dx
            cap = (math.hypot(cx, cy) + half) / R
            craters = self.craters(u0, cap, p.crater_min_cells * dx)
        r_M, D = craters
        n_c = 0
        if len(D):
            q = (np.asarray(r_M, dtype=float) - c) @ C_MG
            xc, yc = np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1])
            D = np.ascontiguousarray(D, dtype=float)
            stamp_craters(
                z,
                float(x0_m),
                float(y0_m),
                dx,
                xc,
                yc,
                D,
                p.crater_depth_ratio,
                p.crater_rim_ratio,
                p.ejecta_reach_radii,
            )
            n_c = len(D)
        return HeightField(c, C_MG, float(x0_m), float(y0_m), dx, z, R, n_c)
