"""Compare atlas's camera renderer with Embree (embreex + trimesh) on the same height field.

Usage
    python3 -m venv /tmp/venv-embree && /tmp/venv-embree/bin/pip install embreex trimesh numpy
    /tmp/venv-embree/bin/python tools/render_compare.py [--sizes 512 1024] [--repeat 3]

It runs only where embreex is importable (and says so otherwise). The atlas side runs in
atlas's own interpreter (``.venv/bin/python tools/render_compare.py --export FILE``, called
by the comparison): it renders the views of atlas_sen's bench (``render``: the crater
camera at a braking pose, 15 km; ``render_low``: the RelNav camera at 100 m; Sun 10 deg),
times them, and saves the height field (as .npy in
the .npz), the camera, the Sun and its image. The Embree side builds the mesh of the same
grid (two triangles per cell, the same diagonal), its BVH, casts the primary rays of the
pixel centres and a shadow ray toward the Sun from every hit, and shades with the same
normals (central-difference node gradients, interpolated with the hit's barycentrics) and the
same Lommel-Seeliger law and exposure, in numpy. It prints, per view and size, the times of
both and the difference of the images on the pixels where both hit the grid.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---------------------------------------------------------------------- atlas side
def export(path: str, sizes: list[int], repeat: int) -> None:
    """Render the views with atlas and save what the Embree side needs (atlas's interpreter)."""
    sys.path.insert(0, ROOT)
    from atlas_core.frames import R_MOON_MEAN_M, Site
    from atlas_sen import bench
    from atlas_sen.params import CameraRenderParams
    from atlas_sen.render import raycast as rc
    from atlas_sen.render.camera import CameraRenderer

    site = Site(bench.SITE["lat_deg"], bench.SITE["lon_deg"], bench.SITE["height_m"])
    cat = bench.catalogue(site)
    sun_M = bench.render_sun_M(site)
    views = bench.render_views(site, cat)
    out = {}
    for name, (r_C, C_MC, fov) in views.items():
        for n in sizes:
            cam = CameraRenderer(CameraRenderParams(resolution_px=n), fov, R_MOON_MEAN_M, 1, cat)
            cam.render(r_C, C_MC, sun_M)  # the catalogue's tiles and the kernels loaded
            t = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                img = cam.render(r_C, C_MC, sun_M)
                t.append(time.perf_counter() - t0)
            hf = cam.grid
            ny, nx = hf.shape
            o = (r_C - hf.origin_M_m) @ hf.C_MG
            C_GC = np.ascontiguousarray(hf.C_MG.T @ C_MC)
            s_G = np.ascontiguousarray(hf.C_MG.T @ sun_M)
            # the ray casting and shading alone, on the built surface
            pu, pv, pz, S = (np.empty((ny, nx)) for _ in range(4))
            zb, tri, im = np.empty((n, n)), np.empty((n, n), dtype=np.int64), np.empty((n, n), dtype=np.uint8)
            dep, g, run = np.empty((n, n)), np.zeros(2), np.empty(nx + ny + 4)
            tc = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                rc.project_nodes(hf.z_m, hf.x0_m, hf.y0_m, hf.spacing_m, o, C_GC, cam.f, n / 2, n / 2, pu, pv, pz)
                rc.visible_triangles(pu, pv, pz, 1e-6 * hf.spacing_m, zb, tri)
                rc.shadow_heights(hf.z_m, hf.spacing_m, s_G, run, S)
                rc.shade(
                    hf.z_m,
                    hf.x0_m,
                    hf.y0_m,
                    hf.spacing_m,
                    S,
                    R_MOON_MEAN_M,
                    o,
                    C_GC,
                    cam.f,
                    n / 2,
                    n / 2,
                    zb,
                    tri,
                    s_G,
                    cam.p.albedo,
                    255.0 / cam.p.white_reflectance,
                    im,
                    dep,
                    g,
                )
                tc.append(time.perf_counter() - t0)
            assert np.array_equal(im, img)
            key = f"{name}_{n}"
            out[key + "_z"] = hf.z_m.copy()
            out[key + "_grid"] = np.array([hf.x0_m, hf.y0_m, hf.spacing_m])
            out[key + "_cam"] = np.concatenate([o, C_GC.ravel(), [cam.f, n]])
            out[key + "_sun"] = s_G
            out[key + "_shade"] = np.array([cam.p.albedo, cam.p.white_reflectance])
            out[key + "_img"] = img
            out[key + "_tri"] = cam._tri.copy()
            out[key + "_ms"] = np.array([1e3 * min(t), 1e3 * min(tc), hf.n_craters])
    np.savez(path, **out)


# ---------------------------------------------------------------------- Embree side
def embree_render(z, grid, cam, s_G, shade, repeat):
    """The same image with Embree: (image uint8, our-convention triangle id per pixel, times [ms])."""
    from embreex import mesh_construction, rtcore_scene

    x0, y0, dx = grid
    ny, nx = z.shape
    o, C_GC, f, n = cam[:3], cam[3:12].reshape(3, 3), cam[12], int(cam[13])
    albedo, white = shade
    times = {}
    t0 = time.perf_counter()
    X, Y = np.meshgrid(dx * np.arange(nx), dx * np.arange(ny))  # relative to (x0, y0): float32 precision
    verts = np.column_stack([X.ravel(), Y.ravel(), z.ravel()]).astype(np.float32)
    a = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
    faces = np.empty((2 * a.size, 3), dtype=np.int32)
    faces[0::2] = np.column_stack([a, a + 1, a + nx + 1])
    faces[1::2] = np.column_stack([a, a + nx + 1, a + nx])
    times["mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, verts, faces)
    scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, -1]], np.float32))  # commits the BVH
    times["bvh"] = time.perf_counter() - t0
    c = np.arange(n) + 0.5
    u, v = np.meshgrid(c, c)
    d = np.stack([(u - n / 2) / f, (v - n / 2) / f, np.ones_like(u)], axis=-1).reshape(-1, 3) @ C_GC.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    org = np.broadcast_to(o - np.array([x0, y0, 0.0]), d.shape).astype(np.float32)
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        hit = scene.run(org, d.astype(np.float32), output=1)
        t_prim = time.perf_counter() - t0
        t0 = time.perf_counter()
        prim = hit["primID"]
        ok = prim >= 0
        tri_nodes = faces[prim[ok]]
        bu, bv = hit["u"][ok].astype(float), hit["v"][ok].astype(float)
        w = np.column_stack([1.0 - bu - bv, bu, bv])
        gx = np.gradient(z, dx, axis=1).ravel()
        gy = np.gradient(z, dx, axis=0).ravel()
        ngx = (w * gx[tri_nodes]).sum(axis=1)
        ngy = (w * gy[tri_nodes]).sum(axis=1)
        nrm = np.column_stack([-ngx, -ngy, np.ones_like(ngx)])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        p = org[ok].astype(float) + hit["tfar"][ok, None].astype(float) * d[ok]
        mu0 = nrm @ s_G
        mu = np.maximum(0.0, -(nrm * d[ok]).sum(axis=1))
        sh_org = (p + 1e-3 * dx * nrm).astype(np.float32)
        t1 = time.perf_counter()
        blocked = scene.run(sh_org, np.broadcast_to(s_G, sh_org.shape).astype(np.float32)) >= 0
        t_shadow = time.perf_counter() - t1
        lit = (mu0 > 0) & ~blocked
        img = np.zeros(n * n, dtype=np.uint8)
        dn = np.floor(255.0 * albedo * mu0 / (mu0 + mu) / white + 0.5)
        img[ok] = np.where(lit, np.minimum(255, dn), 0).astype(np.uint8)
        t_shade = time.perf_counter() - t0 - t_shadow
        if best is None or t_prim + t_shadow + t_shade < sum(best):
            best = (t_prim, t_shadow, t_shade)
    times["primary_rays"], times["shadow_rays"], times["shading_numpy"] = best
    tri = np.full(n * n, -1, dtype=np.int64)
    cell = prim[ok] // 2
    j, i = cell // (nx - 1), cell % (nx - 1)
    tri[ok] = 2 * (j * nx + i) + prim[ok] % 2
    return img.reshape(n, n), tri.reshape(n, n), {k: 1e3 * v for k, v in times.items()}


def compare(sizes: list[int], repeat: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "atlas_views.npz")
        try:
            import atlas_sen  # noqa: F401 - the same interpreter holds atlas

            export(path, sizes, repeat)
        except ImportError:
            py = os.path.join(ROOT, ".venv", "bin", "python")
            env = dict(os.environ, PYTHONPATH=ROOT)
            cmd = [py, os.path.abspath(__file__), "--export", path, "--repeat", str(repeat), "--sizes"]
            subprocess.run(cmd + [str(s) for s in sizes], check=True, env=env, cwd=ROOT)
        data = dict(np.load(path))
    report = {}
    keys = sorted({k.rsplit("_", 1)[0] for k in data if k.endswith("_img")})
    for key in keys:
        z = data[key + "_z"]
        img_e, tri_e, t_e = embree_render(
            z, data[key + "_grid"], data[key + "_cam"], data[key + "_sun"], data[key + "_shade"], repeat
        )
        ours, tri_o = data[key + "_img"], data[key + "_tri"]
        both = (tri_e >= 0) & (tri_o >= 0)
        diff = np.abs(ours.astype(int) - img_e.astype(int))[both]
        dark_o, dark_e = (ours == 0)[both], (img_e == 0)[both]
        ms = data[key + "_ms"]
        report[key] = {
            "grid_nodes": int(z.size),
            "triangles": int(2 * (z.shape[0] - 1) * (z.shape[1] - 1)),
            "craters": int(ms[2]),
            "atlas_render_ms": round(float(ms[0]), 1),
            "atlas_raycast_shade_ms": round(float(ms[1]), 1),
            "embree_ms": {k: round(v, 1) for k, v in t_e.items()},
            "embree_total_ms": round(sum(t_e.values()), 1),
            "pixels_compared": int(both.sum()),
            "same_triangle": round(float((tri_e == tri_o)[both].mean()), 4),
            "mean_abs_dn": round(float(diff.mean()), 3),
            "frac_dn_over_2": round(float((diff > 2).mean()), 4),
            "dark_frac_atlas": round(float(dark_o.mean()), 4),
            "dark_frac_embree": round(float(dark_e.mean()), 4),
            "dark_disagree": round(float((dark_o != dark_e).mean()), 4),
        }
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tools/render_compare.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--export", metavar="FILE", help="atlas side only: render and save the views to FILE (.npz)")
    args = ap.parse_args(argv)
    if args.export:
        export(args.export, args.sizes, args.repeat)
        return 0
    try:
        import embreex  # noqa: F401
    except ImportError:
        print(
            "tools/render_compare.py: embreex is not importable here; run it with an interpreter that has "
            "embreex and trimesh (python3 -m venv /tmp/venv-embree && /tmp/venv-embree/bin/pip install "
            "embreex trimesh numpy)",
            file=sys.stderr,
        )
        return 0
    print(json.dumps(compare(args.sizes, args.repeat), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
