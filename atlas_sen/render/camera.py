"""Rendered pinhole camera: the grid of each view, the surface, and the image.

Purpose
    ``CameraRenderer.render(r_CM_M_m, C_MC, sun_dir_M)`` returns the uint8 mono image (N, N)
    that a pinhole camera at r_CM_M_m (M) with attitude C_MC (columns: the camera axes in
    M) sees of the Moon lit by the Sun from sun_dir_M: rows along +y_C, columns along +x_C,
    principal point at the image centre, f = (N/2) / tan(fov/2) (atlas_sen.geometry), so that
    a point projected by the measurement models (AbsNav's uv_true_px) lands on the same
    pixel (for a render of another resolution, scale its pixel coordinates by N_render / N).
Level of detail
    The view's grid (``grid_for_view``): its tangent plane touches the catalogue sphere at
    the footprint centre (the boresight's hit, else the hit nearest to it); its spacing is
    the ground sample distance there, range / f, divided by ``grid_cells_per_gsd``; it
    covers the rays of the image border between the spheres R + z_lo and R + z_hi (the
    relief's bounds: the largest crater of the footprint and the noise), with a margin
    toward the Sun for the shadows of relief just outside the view, and is clipped to a
    square of ``grid_max_side`` image sides around the centre (an oblique view's far
    field beyond it is the bare sphere).
Exposure
    Fixed: DN = min(255, floor(255 I / white_reflectance + 0.5)) with the Lommel-Seeliger
    reflectance I = albedo mu0 / (mu0 + mu); the defaults (albedo 0.12, white 0.06) put a
    surface seen and lit head-on at 255 and level ground under a 10 deg Sun seen at nadir
    at 75.
Determinism
    The same catalogue (seed), pose and Sun give the same bytes, whatever was rendered
    before: the crater list is the catalogue's query for the view (independent of which
    tiles exist), the noise a hash, every loop in a fixed order; buffers are rewritten.
Limitations
    See atlas_sen.render.surface and atlas_sen.render.raycast; square images only; no
    exposure control, noise, blur or smear. docs/RENDERING.md has the figures.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.frames import C_ML
from atlas_sen.crater_catalogue import CraterCatalogue
from atlas_sen.geometry import focal_px, ray_sphere
from atlas_sen.params import CameraRenderParams
from atlas_sen.render.raycast import project_nodes, shade, shadow_heights, visible_triangles
from atlas_sen.render.surface import HeightField, SurfaceModel, tangent_frame


def sun_direction_M(lat_deg: float, lon_deg: float, elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector (3,) in M toward the Sun seen at elevation_deg above the horizon of the site
    (lat_deg, lon_deg) at azimuth_deg from north toward east."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    s_L = np.array([math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), math.sin(e)])
    return C_ML(lat_deg, lon_deg) @ s_L


def border_rays_C(resolution_px: int, f_px: float, per_edge: int = 16) -> np.ndarray:
    """Unit rays in C (4 per_edge, 3) through points of the image border (pixel edges)."""
    n = resolution_px
    s = np.linspace(0.0, n, per_edge + 1)[:-1]
    uv = np.concatenate(
        [
            np.column_stack([s, np.zeros_like(s)]),
            np.column_stack([np.full_like(s, n), s]),
            np.column_stack([n - s, np.full_like(s, n)]),
            np.column_stack([np.zeros_like(s), n - s]),
        ]
    )
    x = np.column_stack([(uv[:, 0] - 0.5 * n) / f_px, (uv[:, 1] - 0.5 * n) / f_px, np.ones(len(uv))])
    return x / np.linalg.norm(x, axis=1)[:, None]


def _plane_points(o_G, d_G, R, radius):
    """(n, 2) G-plane coordinates of the hits of rays o + t d (d unit, G) on the sphere of
    ``radius`` centred at (0, 0, -R); a ray that misses gives its point at the horizon distance."""
    oc = o_G + np.array([0.0, 0.0, R])
    t = ray_sphere(oc, d_G, radius)
    far = math.sqrt(max(0.0, oc @ oc - radius * radius))
    t = np.where(np.isfinite(t), t, far)
    return o_G[None, :2] + t[:, None] * d_G[:, :2]


def _envelope_hits(o_G, d_G, R, relief, x0, y0, step, delta, samples=128):
    """(2 n, 2) G-plane points that bound where the rays o + t d (n, 3; unit, G) first meet the
    surface of heights ``relief`` (a grid of spacing step [m] from (x0, y0), relative to the
    sphere of radius R centred at (0, 0, -R); clamped beyond it) +- delta [m]: for each ray,
    its point where it enters relief + delta (the sample before) and where it enters
    relief - delta (the sample after), along ``samples`` steps between the spheres of the
    envelope's bounds (or the horizon distance)."""
    top, bot = float(relief.max()) + delta, float(relief.min()) - delta
    oc = o_G + np.array([0.0, 0.0, R])
    rc = float(np.linalg.norm(oc))
    t0 = np.nan_to_num(ray_sphere(oc, d_G, R + top), nan=0.0) if rc > R + top else np.zeros(len(d_G))
    far = math.sqrt(max(0.0, rc * rc - (R + bot) ** 2))
    t1 = ray_sphere(oc, d_G, R + bot) if rc > R + bot else np.full(len(d_G), far)
    t1 = np.where(np.isfinite(t1), t1, far)
    t = t0[:, None] + (t1 - t0)[:, None] * np.linspace(0.0, 1.0, samples)[None, :]  # (n, s)
    p = oc[None, None, :] + t[:, :, None] * d_G[:, None, :]
    hs = np.linalg.norm(p, axis=2) - R
    ny, nx = relief.shape
    fx = np.clip((p[:, :, 0] - x0) / step, 0.0, nx - 1.000001)
    fy = np.clip((p[:, :, 1] - y0) / step, 0.0, ny - 1.000001)
    i, j = fx.astype(int), fy.astype(int)
    tx, ty = fx - i, fy - j
    rel = (
        relief[j, i] * (1 - tx) * (1 - ty)
        + relief[j, i + 1] * tx * (1 - ty)
        + relief[j + 1, i] * (1 - tx) * ty
        + relief[j + 1, i + 1] * tx * ty
    )
    last = samples - 1
    below_top = hs <= rel + delta
    below_bot = hs <= rel - delta
    ka = np.where(below_top.any(axis=1), np.argmax(below_top, axis=1) - 1, last)
    kb = np.where(below_bot.any(axis=1), np.argmax(below_bot, axis=1), last)
    rows = np.arange(len(d_G))
    pa = p[rows, np.maximum(ka, 0), :2]
    pb = p[rows, kb, :2]
    return np.vstack([pa, pb])


class CameraRenderer:
    """Renders the images of one camera.

    Parameters
    ----------
    p : CameraRenderParams (resolution, Sun-independent figures, surface model, exposure)
    fov_deg : full field of view of the square image [deg]
    radius_m : radius of the catalogue sphere [m]
    seed : run seed (the fine relief)
    catalogue : CraterCatalogue or None (no catalogued craters)
    craters : optional fixed craters (r_M_m (n, 3), D_m (n,)) drawn instead of the catalogue's
    """

    def __init__(
        self,
        p: CameraRenderParams,
        fov_deg: float,
        radius_m: float,
        seed: int,
        catalogue: CraterCatalogue | None = None,
        craters=None,
    ):
        self.p = p
        self.N = int(p.resolution_px)
        self.f = focal_px(fov_deg, self.N)
        self.radius_m = float(radius_m)
        self.surface = SurfaceModel(p, radius_m, seed, catalogue)
        self.fixed_craters = craters
        self._border_C = border_rays_C(self.N, self.f)
        n = self.N
        self.depth_m = np.full((n, n), np.inf)  # z_C of each pixel's hit after a render (inf: sky)
        self._zbuf = np.empty((n, n))
        self._tri = np.empty((n, n), dtype=np.int64)
        self._img = np.empty((n, n), dtype=np.uint8)
        self._heights = np.empty(0)
        self._nodes = (np.empty(0), np.empty(0), np.empty(0), np.empty(0))
        self._run = np.empty(0)
        self._g = np.zeros(2)
        self.grid: HeightField | None = None  # the height field of the last render

    # ------------------------------------------------------------------ level of detail
    def grid_for_view(self, r_CM_M_m: np.ndarray, C_MC: np.ndarray, sun_dir_M: np.ndarray):
        """The grid of a view: (u0, x_hint_M, x0, y0, spacing, nx, ny, craters) (the arguments
        of ``SurfaceModel.build``), or None when no ray of the image meets the sphere. See the
        module docstring (level of detail)."""
        p, R, N = self.p, self.radius_m, self.N
        r_C = np.asarray(r_CM_M_m, dtype=float)
        C_MC = np.asarray(C_MC, dtype=float)
        border_M = self._border_C @ C_MC.T
        bore = C_MC[:, 2]
        rays = np.vstack([bore[None, :], border_M])
        t = ray_sphere(r_C, rays, R)
        hit = np.isfinite(t)
        if not hit.any():
            return None
        k = 0 if hit[0] else int(np.argmax(np.where(hit, rays @ bore, -np.inf)))
        centre = r_C + t[k] * rays[k]
        u0 = centre / np.linalg.norm(centre)
        dx = float(t[k]) * float(rays[k] @ bore) / self.f / p.grid_cells_per_gsd
        C_MG = tangent_frame(u0, C_MC[:, 0])
        o_G = (r_C - R * u0) @ C_MG
        d_G = rays @ C_MG
        half = 0.5 * p.grid_max_side * N * dx  # the clip square [-half, half]^2

        def clip(lo, hi):
            return np.maximum(lo, -half), np.minimum(hi, half)

        xy0 = _plane_points(o_G, d_G[1:], R, R)
        lo, hi = clip(xy0.min(axis=0), xy0.max(axis=0))
        # the craters that may reach the clip square, and a coarse relief around the footprint
        craters = self.fixed_craters
        if craters is None:
            craters = self.surface.craters(u0, math.sqrt(2.0) * half / R, p.crater_min_cells * dx)
        pad = 0.25 * (hi - lo) + 4.0 * dx
        a, b = clip(lo - pad, hi + pad)
        n = 65
        step = float(max(b - a)) / (n - 1)
        coarse = self.surface.build(u0, float(a[0]), float(a[1]), step, n, n, craters, x_hint_M=C_MC[:, 0]).relief_m()
        # what the coarse relief does not resolve: short noise octaves and small craters
        waves, amps = self.surface.relief_octaves(dx)
        D_c = np.asarray(craters[1])
        small = D_c[D_c < 4.0 * step]
        delta = float(amps[waves <= 4.0 * step].sum()) + (
            p.crater_depth_ratio * float(small.max()) if small.size else 0.0
        )
        # each border ray's first hit lies where it enters the relief's envelope (coarse +- delta)
        pts = _envelope_hits(o_G, d_G[1:], R, coarse, float(a[0]), float(a[1]), step, delta)
        lo = pts.min(axis=0) - 2.0 * dx
        hi = pts.max(axis=0) + 2.0 * dx
        # toward the Sun, room for the shadows of relief just outside the view
        s_G = np.asarray(sun_dir_M, dtype=float) @ C_MG
        sh = math.hypot(s_G[0], s_G[1])
        if sh > 1e-9 and s_G[2] > 0.0:
            z_range = float(coarse.max() - coarse.min()) + 2.0 * delta
            m = min(z_range * sh / s_G[2], p.shadow_margin * float(np.max(hi - lo)))
            w = s_G[:2] / sh
            lo = lo + np.minimum(w, 0.0) * m
            hi = hi + np.maximum(w, 0.0) * m
        lo, hi = clip(lo, hi)
        nx = max(2, int(math.ceil((hi[0] - lo[0]) / dx)) + 1)
        ny = max(2, int(math.ceil((hi[1] - lo[1]) / dx)) + 1)
        return u0, C_MC[:, 0].copy(), float(lo[0]), float(lo[1]), dx, nx, ny, craters

    # ------------------------------------------------------------------ render
    def render(self, r_CM_M_m: np.ndarray, C_MC: np.ndarray, sun_dir_M: np.ndarray) -> np.ndarray:
        """The image (N, N) uint8 of the camera at r_CM_M_m [m] (M) with attitude C_MC, the Sun
        toward the unit vector sun_dir_M (M). Also sets ``depth_m`` (z_C of each pixel's hit
        [m], inf in the sky) and ``grid`` (the height field)."""
        N = self.N
        view = self.grid_for_view(r_CM_M_m, C_MC, sun_dir_M)
        if view is None:
            self._img[:] = 0
            self.depth_m[:] = np.inf
            self.grid = None
            return self._img.copy()
        u0, x_hint, x0, y0, dx, nx, ny, craters = view
        if self._heights.size < nx * ny:
            self._heights = np.empty(nx * ny)
            self._nodes = tuple(np.empty(nx * ny) for _ in range(4))
        hf = self.surface.build(u0, x0, y0, dx, nx, ny, craters, self._heights, x_hint)
        self.grid = hf
        z = hf.z_m
        o = (np.asarray(r_CM_M_m, dtype=float) - hf.origin_M_m) @ hf.C_MG
        C_GC = np.ascontiguousarray(hf.C_MG.T @ np.asarray(C_MC, dtype=float))
        s = np.asarray(sun_dir_M, dtype=float)
        sun_G = np.ascontiguousarray(hf.C_MG.T @ (s / np.linalg.norm(s)))
        pu, pv, pz, S = (b[: nx * ny].reshape(ny, nx) for b in self._nodes)
        c = 0.5 * N
        project_nodes(z, x0, y0, dx, o, C_GC, self.f, c, c, pu, pv, pz)
        visible_triangles(pu, pv, pz, 1e-6 * dx, self._zbuf, self._tri)
        if self._run.size < nx + ny + 4:
            self._run = np.empty(nx + ny + 4)
        shadow_heights(z, dx, sun_G, self._run, S)
        p = self.p
        shade(
            z,
            x0,
            y0,
            dx,
            S,
            self.radius_m,
            o,
            C_GC,
            self.f,
            c,
            c,
            self._zbuf,
            self._tri,
            sun_G,
            p.albedo,
            255.0 / p.white_reflectance,
            self._img,
            self.depth_m,
            self._g,
        )
        return self._img.copy()
