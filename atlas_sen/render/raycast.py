"""Kernels of the camera renderer: pixel rays against the height field, Sun shadows, shading.

Purpose
    The image of a pinhole camera over a ``HeightField`` (atlas_sen.render.surface), in
    four kernels, each a fixed-order loop (bit-identical from run to run):

    1. ``project_nodes``: every grid node into the camera (pixel coordinates, depth z_C);
    2. ``visible_triangles``: the first hit of every pixel's ray among the grid's triangles
       (two per cell, split along the diagonal from node (i, j) to (i+1, j+1)). Each cell's
       projected bounding box gives the pixel centres whose rays may cross it; a ray crosses
       a triangle in front of the camera exactly when its pixel centre lies inside the
       triangle's projection, which is tested with edge functions computed once per edge
       orientation (so that neighbouring triangles share them bit for bit: no pixel falls
       through a shared edge), and the depth along the ray is the perspective-correct
       interpolation 1/z = sum(lambda_k / z_k). The nearest hit is kept (a z-buffer): the
       result is a ray cast against the triangle mesh (the same mesh and first hits as a
       general ray tracer given it, e.g. Embree), at the cost of a scan over the cells;
    3. ``shadow_heights``: cast shadows as a sweep along the Sun's azimuth. Parallel lines
       one cell apart cross the grid along the Sun's horizontal direction; along each, the
       shadow height S (the height a point must reach to see the Sun over everything upsun
       of it on the line) obeys S_m = max(S_{m-1}, h_{m-1}) - L tan(e), with h the heights
       interpolated along the grid lines, L the step length and e the Sun's elevation in G;
       S at the nodes is interpolated between the two nearest lines. O(cells);
    4. ``shade``: per pixel, the exact intersection of its ray with its triangle, the normal
       interpolated from the nodes' central-difference gradients, the shadow test
       z >= S (interpolated on the same triangle), and the Lommel-Seeliger law

           I = A mu0 / (mu0 + mu),   mu0 = cos(incidence), mu = cos(emission)

       (Hapke 1981, JGR 86, 3039; McEwen 1991, Icarus 92, 298: the lunar surface away from
       opposition); I = 0 where mu0 <= 0 or in cast shadow. DN = min(255, floor(255 I /
       I_white + 0.5)) (a fixed exposure: I_white maps to 255). Where the ray leaves the
       grid's extent, or passes over its edge, it meets the bare sphere (radial normal, no
       cast shadow); where it misses the sphere the pixel is sky (0).

Frames
    Everything in the grid frame G of the height field. Camera at o (3,) in G, C_GC (3x3)
    the camera axes in G (columns x_C, y_C, z_C); pinhole with focal length f [px] and
    principal point (cu, cv) [px]; pixel (row r, column c) has its centre at u = c + 0.5,
    v = r + 0.5 and its ray along C_GC (u - cu, v - cv, f) / f (atlas_sen.geometry: u along
    +x_C, v along +y_C, boresight +z_C; a point at (x, y, z)_C lands at u = cu + f x / z).
Limitations
    The height field is piecewise planar (two triangles per cell); terrain outside the grid
    casts no shadow into it, and beyond it the surface is the bare sphere; one albedo, no
    opposition surge, no secondary illumination (earthshine, interreflection), no blur or
    noise of the optics and detector; pixels sampled at their centres (no anti-aliasing).
"""

from __future__ import annotations

import math

from atlas_core.jit import kernel

SHADOW_NONE = -1.0e30  # shadow height where no terrain lies upsun


@kernel
def project_nodes(z, x0, y0, dx, o, C_GC, f, cu, cv, pu, pv, pz):
    """Pixel coordinates (pu, pv) [px] and depth pz = z_C [m] of every node of z (ny, nx);
    pu = pv = nan behind the camera (pz <= 0)."""
    ny, nx = z.shape
    for j in range(ny):
        ry = y0 + j * dx - o[1]
        for i in range(nx):
            rx = x0 + i * dx - o[0]
            rz = z[j, i] - o[2]
            xc = C_GC[0, 0] * rx + C_GC[1, 0] * ry + C_GC[2, 0] * rz
            yc = C_GC[0, 1] * rx + C_GC[1, 1] * ry + C_GC[2, 1] * rz
            zc = C_GC[0, 2] * rx + C_GC[1, 2] * ry + C_GC[2, 2] * rz
            pz[j, i] = zc
            if zc > 0.0:
                pu[j, i] = cu + f * xc / zc
                pv[j, i] = cv + f * yc / zc
            else:
                pu[j, i] = math.nan
                pv[j, i] = math.nan


@kernel
def _edge(ua, va, ub, vb, su, sv):
    """Edge function of the directed edge a -> b at (su, sv): twice the signed area of (a, b, s)."""
    return (ub - ua) * (sv - va) - (vb - va) * (su - ua)


@kernel
def visible_triangles(pu, pv, pz, z_near, zbuf, tri):
    """First hit of each pixel's ray among the triangles of the grid: zbuf (H, W) its depth
    z_C [m] (inf: none), tri (H, W) its triangle 2 (j nx + i) + t (t = 0: nodes (i, j),
    (i+1, j), (i+1, j+1); t = 1: (i, j), (i+1, j+1), (i, j+1); -1: none). Cells with a node
    at depth <= z_near are skipped. Ties keep the earlier triangle."""
    H, W = zbuf.shape
    for r in range(H):
        for c in range(W):
            zbuf[r, c] = math.inf
            tri[r, c] = -1
    ny, nx = pz.shape
    for j in range(ny - 1):
        for i in range(nx - 1):
            za, zb, zc, zd = pz[j, i], pz[j, i + 1], pz[j + 1, i + 1], pz[j + 1, i]
            if not min(min(za, zb), min(zc, zd)) > z_near:
                continue
            ua, ub, uc, ud = pu[j, i], pu[j, i + 1], pu[j + 1, i + 1], pu[j + 1, i]
            va, vb, vc, vd = pv[j, i], pv[j, i + 1], pv[j + 1, i + 1], pv[j + 1, i]
            c0 = max(0, int(math.ceil(min(min(ua, ub), min(uc, ud)) - 0.5)))
            c1 = min(W - 1, int(math.floor(max(max(ua, ub), max(uc, ud)) - 0.5)))
            if c0 > c1:
                continue
            r0 = max(0, int(math.ceil(min(min(va, vb), min(vc, vd)) - 0.5)))
            r1 = min(H - 1, int(math.floor(max(max(va, vb), max(vc, vd)) - 0.5)))
            if r0 > r1:
                continue
            base = 2 * (j * nx + i)
            ia, ib, ic, idd = 1.0 / za, 1.0 / zb, 1.0 / zc, 1.0 / zd
            for r in range(r0, r1 + 1):
                sv = r + 0.5
                for c in range(c0, c1 + 1):
                    su = c + 0.5
                    # each edge from its lower node index to its higher: shared bit for bit
                    e_ab = _edge(ua, va, ub, vb, su, sv)
                    e_bc = _edge(ub, vb, uc, vc, su, sv)
                    e_ac = _edge(ua, va, uc, vc, su, sv)
                    e_dc = _edge(ud, vd, uc, vc, su, sv)
                    e_ad = _edge(ua, va, ud, vd, su, sv)
                    # triangle 0 (a, b, c): a->b, b->c, c->a
                    if (e_ab >= 0.0 and e_bc >= 0.0 and e_ac <= 0.0) or (e_ab <= 0.0 and e_bc <= 0.0 and e_ac >= 0.0):
                        area = e_ab + e_bc - e_ac
                        if area != 0.0:
                            inv = (e_bc * ia - e_ac * ib + e_ab * ic) / area
                            if inv > 0.0:
                                depth = 1.0 / inv
                                if depth < zbuf[r, c]:
                                    zbuf[r, c] = depth
                                    tri[r, c] = base
                    # triangle 1 (a, c, d): a->c, c->d, d->a
                    if (e_ac >= 0.0 and e_dc <= 0.0 and e_ad <= 0.0) or (e_ac <= 0.0 and e_dc >= 0.0 and e_ad >= 0.0):
                        area = e_ac - e_dc - e_ad
                        if area != 0.0:
                            inv = (-e_dc * ia - e_ad * ic + e_ac * idd) / area
                            if inv > 0.0:
                                depth = 1.0 / inv
                                if depth < zbuf[r, c]:
                                    zbuf[r, c] = depth
                                    tri[r, c] = base + 1


@kernel
def _height_minor(z, major_x, a, b, nb):
    """Height at major index a and fractional minor coordinate b (clamped to the grid),
    linear between the two nodes of the grid line."""
    bb = min(max(b, 0.0), nb - 1.0)
    k = min(int(bb), nb - 2)
    t = bb - k
    if major_x:
        return z[k, a] + (z[k + 1, a] - z[k, a]) * t
    return z[a, k] + (z[a, k + 1] - z[a, k]) * t


@kernel
def shadow_heights(z, dx, sun_G, run, S):
    """Shadow height S (ny, nx) [m] of every node of z for the Sun direction sun_G (unit, G):
    a point above node (i, j) sees the Sun over the grid when its height is >= S[j, i]
    (SHADOW_NONE where nothing lies upsun). run: work buffer of >= nx + ny + 4 floats."""
    ny, nx = z.shape
    sh = math.sqrt(sun_G[0] * sun_G[0] + sun_G[1] * sun_G[1])
    if sh <= 1e-12:
        for j in range(ny):
            for i in range(nx):
                S[j, i] = SHADOW_NONE
        return
    wx, wy = -sun_G[0] / sh, -sun_G[1] / sh  # downsun, horizontal
    tan_e = sun_G[2] / sh
    major_x = abs(wx) >= abs(wy)
    if major_x:
        na, nb, wa, wb = nx, ny, wx, wy
    else:
        na, nb, wa, wb = ny, nx, wy, wx
    sa = 1 if wa > 0.0 else -1
    a_start = 0 if sa > 0 else na - 1
    s = wb / abs(wa)  # minor shift per major step [cells], |s| <= 1
    drop = dx * tan_e / abs(wa)  # fall of the shadow per major step [m]
    # line k: minor coordinate k + m s at step m; the lines that matter cross [-1, nb]
    span = (na - 1) * s
    kmin = int(math.floor(min(-1.0, -1.0 - span)))
    kmax = int(math.ceil(max(float(nb), nb - span)))
    nk = kmax - kmin + 1
    for q in range(nk):
        run[q] = SHADOW_NONE
    for m in range(na):
        a = a_start + m * sa
        ms = m * s
        # nodes of this major line from the lines on either side (before this step's heights)
        for q in range(nb):
            kr = q - ms
            k0 = int(math.floor(kr))
            t = kr - k0
            s0 = run[k0 - kmin]
            s1 = run[k0 + 1 - kmin]
            val = s0 + (s1 - s0) * t
            if major_x:
                S[q, a] = val
            else:
                S[a, q] = val
        # then every line takes the height at its sample of this major line
        klo = int(math.ceil(-1.0 - ms))
        khi = int(math.floor(nb - ms))
        for k in range(klo, khi + 1):
            h = _height_minor(z, major_x, a, k + ms, nb)
            idx = k - kmin
            run[idx] = max(run[idx], h) - drop


@kernel
def _grad(z, i, j, inv2, out, w):
    """Add w x the central-difference gradient (dz/dx, dz/dy) of node (i, j) to out[0:2]
    (inv2 = 1 / (2 dx); one-sided at the grid's border)."""
    ny, nx = z.shape
    i0, i1 = max(i - 1, 0), min(i + 1, nx - 1)
    j0, j1 = max(j - 1, 0), min(j + 1, ny - 1)
    out[0] += w * (z[j, i1] - z[j, i0]) * (inv2 if i1 - i0 == 2 else 2.0 * inv2)
    out[1] += w * (z[j1, i] - z[j0, i]) * (inv2 if j1 - j0 == 2 else 2.0 * inv2)


@kernel
def shade(z, x0, y0, dx, S, R, o, C_GC, f, cu, cv, zbuf, tri, sun_G, albedo, gain, img, depth, g):
    """Shade every pixel: img (H, W) uint8 DN and depth (H, W) [m] (z_C of the hit, inf in
    the sky). gain = 255 / I_white; g: work buffer of 2 floats. See the module docstring."""
    H, W = img.shape
    ny, nx = z.shape
    xmax = x0 + (nx - 1) * dx
    ymax = y0 + (ny - 1) * dx
    eps = 1e-6 * dx
    inv_dx = 1.0 / dx
    inv2 = 0.5 * inv_dx
    for r in range(H):
        yv = (r + 0.5 - cv) / f
        for c in range(W):
            xv = (c + 0.5 - cu) / f
            d0 = C_GC[0, 0] * xv + C_GC[0, 1] * yv + C_GC[0, 2]
            d1 = C_GC[1, 0] * xv + C_GC[1, 1] * yv + C_GC[1, 2]
            d2 = C_GC[2, 0] * xv + C_GC[2, 1] * yv + C_GC[2, 2]
            dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            inv_dn = 1.0 / dn
            t_hit = math.inf
            k = tri[r, c]
            n0 = n1 = n2 = 0.0
            lit = True
            px = py = pzz = 0.0
            if k >= 0:
                cell = k >> 1
                j = cell // nx
                i = cell - j * nx
                # the triangle's nodes in G
                ax, ay, az = x0 + i * dx, y0 + j * dx, z[j, i]
                cx, cy, cz = ax + dx, ay + dx, z[j + 1, i + 1]
                if k & 1 == 0:
                    bx, by, bz = ax + dx, ay, z[j, i + 1]
                else:
                    bx, by, bz = ax, ay + dx, z[j + 1, i]
                e1x, e1y, e1z = bx - ax, by - ay, bz - az
                e2x, e2y, e2z = cx - ax, cy - ay, cz - az
                nx_ = e1y * e2z - e1z * e2y
                ny_ = e1z * e2x - e1x * e2z
                nz_ = e1x * e2y - e1y * e2x
                den = nx_ * d0 + ny_ * d1 + nz_ * d2
                t = (nx_ * (ax - o[0]) + ny_ * (ay - o[1]) + nz_ * (az - o[2])) / den
                if t > 0.0 and math.isfinite(t):
                    t_hit = t
                    px, py, pzz = o[0] + t * d0, o[1] + t * d1, o[2] + t * d2
                    a = min(1.0, max(0.0, (px - ax) * inv_dx))
                    b = min(1.0, max(0.0, (py - ay) * inv_dx))
                    g[0] = 0.0
                    g[1] = 0.0
                    if k & 1 == 0:  # (i, j), (i+1, j), (i+1, j+1) with a >= b
                        wa, wb, wc = 1.0 - a, max(0.0, a - b), b
                        sh = wa * S[j, i] + wb * S[j, i + 1] + wc * S[j + 1, i + 1]
                        _grad(z, i, j, inv2, g, wa)
                        _grad(z, i + 1, j, inv2, g, wb)
                        _grad(z, i + 1, j + 1, inv2, g, wc)
                    else:  # (i, j), (i+1, j+1), (i, j+1) with b >= a
                        wa, wc, wd = 1.0 - b, a, max(0.0, b - a)
                        sh = wa * S[j, i] + wc * S[j + 1, i + 1] + wd * S[j + 1, i]
                        _grad(z, i, j, inv2, g, wa)
                        _grad(z, i + 1, j + 1, inv2, g, wc)
                        _grad(z, i, j + 1, inv2, g, wd)
                    nn = math.sqrt(g[0] * g[0] + g[1] * g[1] + 1.0)
                    n0, n1, n2 = -g[0] / nn, -g[1] / nn, 1.0 / nn
                    lit = pzz >= sh - eps
            # the bare sphere (centre (0, 0, -R) in G) outside the grid's extent, and for the rays
            # that miss the grid (over its edge)
            oz = o[2] + R
            bq = (o[0] * d0 + o[1] * d1 + oz * d2) * inv_dn
            cq = o[0] * o[0] + o[1] * o[1] + oz * oz - R * R
            disc = bq * bq - cq
            if disc >= 0.0:
                ts = (-bq - math.sqrt(disc)) * inv_dn
                if ts > 0.0 and ts < t_hit:
                    qx, qy = o[0] + ts * d0, o[1] + ts * d1
                    if k < 0 or qx < x0 or qx > xmax or qy < y0 or qy > ymax:
                        t_hit = ts
                        n0, n1, n2 = qx / R, qy / R, (o[2] + ts * d2 + R) / R
                        lit = True
            if not math.isfinite(t_hit):
                img[r, c] = 0
                depth[r, c] = math.inf
                continue
            depth[r, c] = t_hit
            mu0 = n0 * sun_G[0] + n1 * sun_G[1] + n2 * sun_G[2]
            if not lit or mu0 <= 0.0:
                img[r, c] = 0
                continue
            mu = max(0.0, -(n0 * d0 + n1 * d1 + n2 * d2) * inv_dn)
            dnv = math.floor(gain * albedo * mu0 / (mu0 + mu) + 0.5)
            img[r, c] = min(255, int(dnv))
