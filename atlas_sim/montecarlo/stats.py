"""Campaign statistics: binomial confidence intervals, percentiles, dispersion ellipses.

Pure numpy/scipy. References: Wilson (1927); Clopper and Pearson (1934); for the
k-sigma ellipse of a 2-D Gaussian, the contour x^T C^-1 x = k^2 (it holds
1 - exp(-k^2 / 2) of the mass: 39.3 %, 86.5 %, 98.9 % for k = 1, 2, 3).
"""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    from scipy.special import ndtri

    z = float(ndtri(0.5 + confidence / 2.0))
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def clopper_pearson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion."""
    if n <= 0:
        return 0.0, 1.0
    from scipy.special import betaincinv  # the beta quantile, without importing scipy.stats

    a = 1.0 - confidence
    lo = 0.0 if successes == 0 else float(betaincinv(successes, n - successes + 1, a / 2))
    hi = 1.0 if successes == n else float(betaincinv(successes + 1, n - successes, 1 - a / 2))
    return lo, hi


def describe(x) -> dict | None:
    """n, mean, std, min, max and the 1/5/50/95/99th percentiles of the finite values."""
    a = np.asarray(x, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    p = np.percentile(a, [1, 5, 50, 95, 99])
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
        "min": float(a.min()),
        "max": float(a.max()),
        "p1": float(p[0]),
        "p5": float(p[1]),
        "p50": float(p[2]),
        "p95": float(p[3]),
        "p99": float(p[4]),
    }


def worst_tail(x) -> dict | None:
    """n, p95, p99 and max of |x| over its finite values: the tail where the risk is (a
    touchdown at -1.13 m/s is harder than one at -0.99 m/s, whatever the sign convention)."""
    a = np.abs(np.asarray(x, float))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    p95, p99 = np.percentile(a, [95, 99])
    return {"n": int(a.size), "p95": float(p95), "p99": float(p99), "max": float(a.max())}


def sigma_ellipse(xy: np.ndarray, k: float, n_points: int = 100) -> np.ndarray:
    """(n_points, 2) points of the k-sigma ellipse of the sample covariance of (m, 2) points."""
    xy = np.asarray(xy, float)
    c = np.cov(xy.T) if len(xy) > 1 else np.zeros((2, 2))
    w, v = np.linalg.eigh(c)
    a = np.linspace(0.0, 2.0 * math.pi, n_points)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    return xy.mean(axis=0) + k * (circle * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def ellipse_axes(xy: np.ndarray) -> dict | None:
    """Centre [m], 1-sigma semi-axes [m] and orientation [deg from +x] of the landing points."""
    xy = np.asarray(xy, float)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) < 2:
        return None
    w, v = np.linalg.eigh(np.cov(xy.T))
    return {
        "centre_m": xy.mean(axis=0).tolist(),
        "sigma_major_m": float(math.sqrt(max(w[1], 0.0))),
        "sigma_minor_m": float(math.sqrt(max(w[0], 0.0))),
        "major_axis_deg": float(math.degrees(math.atan2(v[1, 1], v[0, 1]))),
    }
