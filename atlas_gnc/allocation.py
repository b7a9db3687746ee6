"""RCS allocation: thrust per thruster from a force/torque demand by linear programming.

Problem (Bodson, JGCD 25(4) 2002)
    min  sum(u) + w sum(s+ + s-)   s.t.  B u + s+ - s- = d,  0 <= u <= u_max,  s+-, s- >= 0
    B (6 x n) maps thrust [N] to [F_B (N); tau_B about the CoM (N m)]. With the slack
    weight w large, the result is the minimum-propellant exact allocation whenever the
    demand is attainable and the least-L1-error one otherwise.

Solvers
    - ``simplex``: a dense bounded-variable primal simplex (Dantzig pricing, bound
      flipping, Bland's rule against cycling), started from the slack basis; m = 6
      rows, so a pivot is a rank-one update of a 6 x (n + 12) tableau.
    - ``facet`` (the default, same optimum): for u_max = inf the optimal basis of the LP
      depends only on the direction of d: it is the facet of the polytope conv{b_i} hit
      by the ray through d (min sum(u) is the gauge of that polytope, 0 inside it).
      The facets (scipy ConvexHull, i.e. qhull, at build time) and the inverse of
      each facet's vertex matrix are precomputed; at run time one matrix-vector product
      finds the facet and a 6 x 6 product gives u. When that u breaks u_max (an upper
      bound active) or the facet is singular, the simplex solves the problem.
    - ``linprog``: scipy.optimize.linprog (HiGHS), the reference of the tests.
Assumptions: the columns of B positively span R^6 (true for the 24-thruster layout of
atlas_act/rcs_geometry.py). Limitations: the facet set is rebuilt when the centre of
mass moves by more than ``rebuild_m``.
"""
from __future__ import annotations

import math

import numpy as np


def simplex_bounded(B: np.ndarray, d: np.ndarray, u_max: float, w_slack: float = 1e3,
                    max_iter: int = 200):
    """Bounded-variable primal simplex for the allocation LP.

    Parameters
    ----------
    B : ndarray (m, n); d : ndarray (m,); u_max : float (upper bound of every u_i).

    Returns
    -------
    u : ndarray (n,), thrusts [N]; err : ndarray (m,) residual B u - d.
    """
    m, n = B.shape
    # columns: u (n), s+ (m), s- (m)
    A = np.hstack([B, np.eye(m), -np.eye(m)])
    nt = n + 2 * m
    c = np.concatenate([np.ones(n), np.full(2 * m, w_slack)])
    ub = np.concatenate([np.full(n, u_max), np.full(2 * m, np.inf)])
    basis = np.array([n + i if d[i] >= 0.0 else n + m + i for i in range(m)])
    at_ub = np.zeros(nt, dtype=bool)
    # tableau T = B_inv A; xB values
    Binv = np.diag([1.0 if d[i] >= 0.0 else -1.0 for i in range(m)])
    T = Binv @ A
    xB = Binv @ d
    for _ in range(max_iter):
        cB = c[basis]
        red = c - cB @ T
        red[basis] = 0.0
        # candidates: at lower bound with red < 0 (increase), at upper with red > 0 (decrease)
        cand = np.where(at_ub, red, -red)
        cand[basis] = -np.inf
        j = int(np.argmax(cand))
        if cand[j] <= 1e-9:
            break
        col = T[:, j]
        sgn = -1.0 if at_ub[j] else 1.0          # direction of change of x_j
        # ratio test: basic x_B - sgn * col * t within [0, ub_B]
        t_max = ub[j]                            # bound flip
        leave = -1
        leave_to_ub = False
        for i in range(m):
            a = sgn * col[i]
            if a > 1e-12:
                t = xB[i] / a
                if t < t_max - 1e-12 or (leave >= 0 and abs(t - t_max) <= 1e-12 and basis[i] < basis[leave]):
                    t_max, leave, leave_to_ub = t, i, False
            elif a < -1e-12 and math.isfinite(ub[basis[i]]):
                t = (xB[i] - ub[basis[i]]) / a
                if t < t_max - 1e-12 or (leave >= 0 and abs(t - t_max) <= 1e-12 and basis[i] < basis[leave]):
                    t_max, leave, leave_to_ub = t, i, True
        if not math.isfinite(t_max):
            break                                 # unbounded (cannot happen: costs > 0)
        xB = xB - sgn * col * t_max
        if leave < 0:
            at_ub[j] = not at_ub[j]               # bound flip, basis unchanged
            continue
        # pivot: x_j enters at value (0 or ub) + sgn * t_max
        enter_val = (ub[j] if at_ub[j] else 0.0) + sgn * t_max
        out = basis[leave]
        at_ub[out] = leave_to_ub
        at_ub[j] = False
        piv = T[leave, j]
        T[leave] /= piv
        xB[leave] = enter_val
        for i in range(m):
            if i != leave:
                f = T[i, j]
                if f != 0.0:
                    T[i] -= f * T[leave]
        basis[leave] = j
    x = np.where(at_ub, ub, 0.0)
    x[~np.isfinite(x)] = 0.0
    x[basis] = xB
    u = np.clip(x[:n], 0.0, u_max)
    return u, B @ u - d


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
        pts = self.B.T
        hull = ConvexHull(pts, qhull_options="Qt")
        eq = hull.equations                         # n_f x (m + 1): normal . x + offset <= 0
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
        self.G = normals[keep] / offs[keep, None]   # gauge rows: sum(u) = max_f G_f . d
        self.inv = np.array(invs)                   # (n_f, m, m)
        self.simp = simp[keep]
        self.n = n
        self.n_fallback = 0
        self.n_calls = 0

    def solve(self, d: np.ndarray):
        """u (n,) [N] and the residual B u - d."""
        self.n_calls += 1
        g = self.G @ d
        gmax = float(g.max())
        # coplanar facets of the symmetric layout are triangulated: try every facet on
        # the supporting hyperplane until the ray lies inside one
        for f in np.nonzero(g >= gmax - 1e-9 * max(abs(gmax), 1e-9))[0]:
            uf = self.inv[f] @ d
            if uf.min() >= -1e-9 * (1.0 + abs(gmax)):
                if uf.max() > self.u_max:
                    break
                u = np.zeros(self.n)
                u[self.simp[f]] = np.maximum(uf, 0.0)
                return u, self.B @ u - d
        self.n_fallback += 1
        return simplex_bounded(self.B, d, self.u_max, self.w)
