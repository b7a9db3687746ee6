"""RCS allocation: thrust per thruster from a force/torque demand by linear programming.

Problem (Bodson, JGCD 25(4) 2002)
    min  sum(u) + w sum(s+ + s-)   s.t.  B u + s+ - s- = d,  0 <= u <= u_max,  s+-, s- >= 0
    B (6 x n) maps thrust [N] to [F_B (N); tau_B about the CoM (N m)]. With the slack
    weight w large, the result is the minimum-propellant exact allocation whenever the
    demand is attainable and the least-L1-error one otherwise.

Solvers (kernels on buffers preallocated per allocator: no allocation per call)
    - ``simplex`` (the default): a dense bounded-variable primal simplex (Dantzig pricing, bound
      flipping, ties of the ratio test to the lowest basic index), started from the slack
      basis; m = 6 rows, so a pivot is a rank-one update of a 6 x (n + 12) tableau.
      Dantzig pricing does not exclude cycling in theory; ``max_iter`` (200) bounds the loop
      and ``SimplexAllocator.iterations`` tells whether it stopped short. On the demands of
      the nominal, divert and terminal runs (8244 cycles) it takes at most 18 iterations, on
      sampled demands with many exact zeros at most 27, and reaches HiGHS' cost to 1e-11.
    - ``facet`` (the same optimal cost): for u_max = inf the optimal basis of the LP
      depends only on the direction of d: it is the facet of the polytope conv{b_i} hit
      by the ray through d (min sum(u) is the gauge of that polytope, 0 inside it).
      The facets (scipy ConvexHull, i.e. qhull, at build time) and the inverse of
      each facet's vertex matrix are precomputed; at run time one matrix-vector product
      finds the facet and a 6 x 6 product gives u. When that u breaks u_max (an upper
      bound active) or the facet is singular, the simplex solves the problem.
    - ``linprog``: scipy.optimize.linprog (HiGHS), the reference of the tests.
Assumptions: the columns of B positively span R^6 (true for the 24-thruster layout of
atlas_core/rcs_geometry.py). Limitations: the facet set (qhull, ~0.2 s) is rebuilt when
the centre of mass moves; the simplex needs no rebuild, only B. The LP is degenerate (a
torque is made by couples at either height, or spread over several clusters, at the same
sum(u)), so the solvers may return different thrusts of the same cost and the same B u;
after the minimum impulse bit (atlas_gnc/command.py, atlas_act/rcs.py) those fire
differently, so closed loops with different solvers differ by the quantisation, not by
the torque allocated (tests/test_allocation_truth.py: the torque the ACT truth applies).
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel


@kernel
def simplex_solve(B, d, u_max, w_slack, max_iter, fw, iw, u):
    """Bounded-variable primal simplex for the allocation LP, on preallocated buffers.

    B (m, n), d (m,); work fw (float64, m (n + 2m) + m + 3 (n + 2m)) for the tableau T,
    the basic values xB and the costs, bounds and reduced costs of the n + 2m columns, and
    iw (int64, m + n + 2m) for the basis and the at-upper-bound flags; result u (n,) [N].
    Returns the number of iterations.
    """
    m, n = B.shape
    nt = n + 2 * m
    T = fw[0 : m * nt].reshape((m, nt))
    o = m * nt
    xB = fw[o : o + m]
    cost = fw[o + m : o + m + nt]
    ub = fw[o + m + nt : o + m + 2 * nt]
    red = fw[o + m + 2 * nt : o + m + 3 * nt]
    basis = iw[0:m]
    at_ub = iw[m : m + nt]
    for j in range(nt):
        cost[j] = 1.0 if j < n else w_slack
        ub[j] = u_max if j < n else math.inf
        at_ub[j] = 0
    # slack basis: columns s+ (d_i >= 0) or s- ; T = B_inv A with B_inv = diag(sign d)
    for i in range(m):
        sg = 1.0 if d[i] >= 0.0 else -1.0
        basis[i] = n + i if d[i] >= 0.0 else n + m + i
        for j in range(n):
            T[i, j] = sg * B[i, j]
        for j in range(m):
            T[i, n + j] = sg if j == i else 0.0
            T[i, n + m + j] = -sg if j == i else 0.0
        xB[i] = sg * d[i]
    it = 0
    while it < max_iter:
        it += 1
        jbest, cbest = -1, -math.inf
        for j in range(nt):
            s = cost[j]
            for i in range(m):
                s -= cost[basis[i]] * T[i, j]
            red[j] = s
        for i in range(m):
            red[basis[i]] = 0.0
        for j in range(nt):
            isb = False
            for i in range(m):
                if basis[i] == j:
                    isb = True
            if isb:
                continue
            cj = red[j] if at_ub[j] != 0 else -red[j]
            if cj > cbest:
                jbest, cbest = j, cj
        if cbest <= 1e-9:
            break
        j = jbest
        sgn = -1.0 if at_ub[j] != 0 else 1.0  # direction of change of x_j
        # ratio test: basic x_B - sgn * col * t within [0, ub_B]
        t_max = ub[j]  # bound flip
        leave = -1
        leave_to_ub = False
        for i in range(m):
            a = sgn * T[i, j]
            if a > 1e-12:
                t = xB[i] / a
                if t < t_max - 1e-12 or (leave >= 0 and abs(t - t_max) <= 1e-12 and basis[i] < basis[leave]):
                    t_max, leave, leave_to_ub = t, i, False
            elif a < -1e-12 and math.isfinite(ub[basis[i]]):
                t = (xB[i] - ub[basis[i]]) / a
                if t < t_max - 1e-12 or (leave >= 0 and abs(t - t_max) <= 1e-12 and basis[i] < basis[leave]):
                    t_max, leave, leave_to_ub = t, i, True
        if not math.isfinite(t_max):
            break  # unbounded (cannot happen: costs > 0)
        for i in range(m):
            xB[i] -= sgn * T[i, j] * t_max
        if leave < 0:
            at_ub[j] = 1 - at_ub[j]  # bound flip, basis unchanged
            continue
        # pivot: x_j enters at value (0 or ub) + sgn * t_max
        enter_val = (ub[j] if at_ub[j] != 0 else 0.0) + sgn * t_max
        at_ub[basis[leave]] = 1 if leave_to_ub else 0
        at_ub[j] = 0
        piv = T[leave, j]
        for k in range(nt):
            T[leave, k] /= piv
        xB[leave] = enter_val
        for i in range(m):
            if i != leave:
                f = T[i, j]
                if f != 0.0:
                    for k in range(nt):
                        T[i, k] -= f * T[leave, k]
        basis[leave] = j
    for j in range(n):
        u[j] = u_max if at_ub[j] != 0 else 0.0
    for i in range(m):
        if basis[i] < n:
            u[basis[i]] = xB[i]
    for j in range(n):
        u[j] = min(max(u[j], 0.0), u_max)
    return it


@kernel
def facet_solve(G, inv, simp, d, u_max, g, uf, u):
    """Optimal basis from the facet hit by the ray through d; False when it does not apply
    (an upper bound active, or no facet contains the ray): then the simplex decides."""
    nf, m = G.shape
    gmax = -math.inf
    for f in range(nf):
        s = 0.0
        for i in range(m):
            s += G[f, i] * d[i]
        g[f] = s
        if s > gmax:
            gmax = s
    tol = 1e-9 * max(abs(gmax), 1e-9)
    # coplanar facets of the symmetric layout are triangulated: try every facet on the
    # supporting hyperplane until the ray lies inside one
    for f in range(nf):
        if g[f] < gmax - tol:
            continue
        lo, hi = math.inf, -math.inf
        for i in range(m):
            s = 0.0
            for k in range(m):
                s += inv[f, i, k] * d[k]
            uf[i] = s
            lo = min(lo, s)
            hi = max(hi, s)
        if lo >= -1e-9 * (1.0 + abs(gmax)):
            if hi > u_max:
                return False
            for j in range(u.shape[0]):
                u[j] = 0.0
            for i in range(m):
                u[simp[f, i]] = max(uf[i], 0.0)
            return True
    return False


class SimplexAllocator:
    """The allocation LP by the bounded simplex on preallocated buffers.

    Parameters
    ----------
    B : ndarray (m, n)
        Force/torque matrix about the CoM.
    u_max : float
        Thrust of one thruster [N].
    """

    def __init__(self, B: np.ndarray, u_max: float, w_slack: float = 1e3, max_iter: int = 200):
        self.B = np.ascontiguousarray(B, dtype=float)
        m, n = self.B.shape
        self.u_max, self.w, self.max_iter = float(u_max), float(w_slack), int(max_iter)
        nt = n + 2 * m
        self._fw = np.zeros(m * nt + m + 3 * nt)
        self._iw = np.zeros(m + nt, dtype=np.int64)
        self.u = np.zeros(n)
        self.iterations = 0  # of the last solve; == max_iter: it may have stopped short of the optimum

    def set_matrix(self, B: np.ndarray) -> None:
        """New force/torque matrix of the same shape (the centre of mass moved)."""
        self.B[:] = B

    def solve(self, d: np.ndarray) -> np.ndarray:
        """Thrusts u (n,) [N] (a view, refilled by the next call)."""
        self.iterations = simplex_solve(self.B, d, self.u_max, self.w, self.max_iter, self._fw, self._iw, self.u)
        return self.u


def linprog_alloc(B: np.ndarray, d: np.ndarray, u_max: float, w_slack: float = 1e3):
    """The same LP with scipy.optimize.linprog (HiGHS): the test reference."""
    from scipy.optimize import linprog

    m, n = B.shape
    A = np.hstack([B, np.eye(m), -np.eye(m)])
    c = np.concatenate([np.ones(n), np.full(2 * m, w_slack)])
    bounds = [(0.0, u_max)] * n + [(0.0, None)] * (2 * m)
    res = linprog(c, A_eq=A, b_eq=d, bounds=bounds, method="highs")
    u = res.x[:n]
    return u, B @ u - d


class FacetAllocator:
    """Precomputed optimal simplex bases (facets of conv{b_i}) plus the simplex fallback.

    Parameters
    ----------
    B : ndarray (6, n)
        Force/torque matrix about the CoM.
    u_max : float
        Thrust of one thruster [N].
    """

    def __init__(self, B: np.ndarray, u_max: float, w_slack: float = 1e3):
        from scipy.spatial import ConvexHull

        self.B = np.array(B, dtype=float)
        self.u_max = float(u_max)
        self.w = w_slack
        m, n = self.B.shape
        hull = ConvexHull(self.B.T, qhull_options="Qt")
        eq = hull.equations  # n_f x (m + 1): normal . x + offset <= 0
        off = -eq[:, m]
        good = off > 1e-9
        normals, offs, simp = eq[good, :m], off[good], hull.simplices[good]
        invs, keep = [], []
        for k in range(simp.shape[0]):
            V = self.B[:, simp[k]]
            if abs(np.linalg.det(V)) < 1e-9 * np.prod(np.linalg.norm(V, axis=0)):
                continue
            invs.append(np.linalg.inv(V))
            keep.append(k)
        keep = np.array(keep, dtype=int)
        self.G = np.ascontiguousarray(normals[keep] / offs[keep, None])  # gauge rows: sum(u) = max_f G_f . d
        self.inv = np.ascontiguousarray(np.array(invs))  # (n_f, m, m)
        self.simp = np.ascontiguousarray(simp[keep], dtype=np.int64)
        self.n = n
        self._g = np.zeros(self.G.shape[0])
        self._uf = np.zeros(m)
        self.u = np.zeros(n)
        self._simplex = SimplexAllocator(self.B, self.u_max, w_slack)
        self.n_fallback = 0
        self.n_calls = 0

    def solve(self, d: np.ndarray) -> np.ndarray:
        """Thrusts u (n,) [N] (a view, refilled by the next call)."""
        self.n_calls += 1
        if facet_solve(self.G, self.inv, self.simp, d, self.u_max, self._g, self._uf, self.u):
            return self.u
        self.n_fallback += 1
        return self._simplex.solve(d)
