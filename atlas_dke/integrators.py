"""Fixed-step explicit Runge-Kutta steps: classical RK4, Dormand-Prince 5th order, Heun.

Purpose
    One step x(t) -> x(t + h) of x' = f(t, x) on plain float lists (no allocation beyond
    the stage lists), for the DKE hot path.
References
    Butcher (2008) Numerical Methods for ODEs; Dormand & Prince (1980), J. Comp. Appl. Math. 6(1)
    (the 5th-order solution of the 5(4) pair, used at a fixed step, 6 stages).
"""
from __future__ import annotations


def rk4_step(f, t: float, x: list, h: float) -> list:
    """Classical 4th-order Runge-Kutta step.

    ``f`` may declare ``n_read``: how many leading state entries it reads (the rest are pure
    integrals, e.g. the IMU increments); the stage states are then built only for those.
    """
    n = getattr(f, "n_read", len(x))
    xs = x[:n]
    k1 = f(t, x)
    h2 = 0.5 * h
    k2 = f(t + h2, [a + h2 * b for a, b in zip(xs, k1)])
    k3 = f(t + h2, [a + h2 * b for a, b in zip(xs, k2)])
    k4 = f(t + h, [a + h * b for a, b in zip(xs, k3)])
    h6 = h / 6.0
    return [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
)
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0)
_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)


def dp5_step(f, t: float, x: list, h: float) -> list:
    """Dormand-Prince 5th-order step (fixed step, 6 stages)."""
    k1 = f(t, x)
    a = _A[1]
    k2 = f(t + _C[1] * h, [xi + h * a[0] * p for xi, p in zip(x, k1)])
    a = _A[2]
    k3 = f(t + _C[2] * h, [xi + h * (a[0] * p + a[1] * q) for xi, p, q in zip(x, k1, k2)])
    a = _A[3]
    k4 = f(t + _C[3] * h, [xi + h * (a[0] * p + a[1] * q + a[2] * r) for xi, p, q, r in zip(x, k1, k2, k3)])
    a = _A[4]
    k5 = f(t + _C[4] * h, [xi + h * (a[0] * p + a[1] * q + a[2] * r + a[3] * s)
                           for xi, p, q, r, s in zip(x, k1, k2, k3, k4)])
    a = _A[5]
    k6 = f(t + h, [xi + h * (a[0] * p + a[1] * q + a[2] * r + a[3] * s + a[4] * u)
                   for xi, p, q, r, s, u in zip(x, k1, k2, k3, k4, k5)])
    b = _B
    return [xi + h * (b[0] * p + b[2] * r + b[3] * s + b[4] * u + b[5] * w)
            for xi, p, r, s, u, w in zip(x, k1, k3, k4, k5, k6)]


def heun_step(f, t: float, x: list, h: float) -> list:
    """Heun's 2nd-order step (trapezoid): exact for the impulse of a linear forcing; for short pieces."""
    k1 = f(t, x)
    k2 = f(t + h, [a + h * b for a, b in zip(x[:getattr(f, "n_read", len(x))], k1)])
    h2 = 0.5 * h
    return [a + h2 * (b + c) for a, b, c in zip(x, k1, k2)]


STEPPERS = {"rk4": rk4_step, "dp5": dp5_step}
