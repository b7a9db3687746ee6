"""Fixed-step explicit Runge-Kutta steps: classical RK4, Dormand-Prince 5th order, Heun.

Purpose
    One step x(t) -> x(t + h) of the DKE right-hand side (atlas_dke.dynamics.rhs_to) on the
    forcing piece held in F, as one kernel: stage derivatives and stage states live in the
    preallocated work array K (8, N_STATE); K[7] receives the last stage's derivative (its
    I_DV entries are the specific force the truth reports).
References
    Butcher (2008) Numerical Methods for ODEs; Dormand & Prince (1980), J. Comp. Appl. Math. 6(1)
    (the 5th-order solution of the 5(4) pair, used at a fixed step, 6 stages).
"""

from __future__ import annotations


from atlas_core.jit import kernel
from atlas_dke.dynamics import rhs_to

RK4, DP5, HEUN = 0, 1, 2
METHODS = {"rk4": RK4, "dp5": DP5, "heun": HEUN}
K_ROWS = 8

# Dormand-Prince 5(4) tableau (5th-order weights)
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84


@kernel
def step_to(method, t, x, h, xout, F, M, P, G, D, K):
    """xout = x(t + h) by one step of ``method`` (RK4, DP5 or HEUN); returns xout (must not be x)."""
    n = x.shape[0]
    xs = K[6]
    if method == RK4:
        k1, k2, k3, k4 = K[0], K[1], K[2], K[3]
        h2 = 0.5 * h
        rhs_to(t, x, F, M, P, G, D, k1)
        for i in range(n):
            xs[i] = x[i] + h2 * k1[i]
        rhs_to(t + h2, xs, F, M, P, G, D, k2)
        for i in range(n):
            xs[i] = x[i] + h2 * k2[i]
        rhs_to(t + h2, xs, F, M, P, G, D, k3)
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        rhs_to(t + h, xs, F, M, P, G, D, k4)
        h6 = h / 6.0
        for i in range(n):
            xout[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
            K[7, i] = k4[i]
    elif method == DP5:
        k1, k2, k3, k4, k5, k6 = K[0], K[1], K[2], K[3], K[4], K[5]
        rhs_to(t, x, F, M, P, G, D, k1)
        for i in range(n):
            xs[i] = x[i] + h * A21 * k1[i]
        rhs_to(t + C2 * h, xs, F, M, P, G, D, k2)
        for i in range(n):
            xs[i] = x[i] + h * (A31 * k1[i] + A32 * k2[i])
        rhs_to(t + C3 * h, xs, F, M, P, G, D, k3)
        for i in range(n):
            xs[i] = x[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
        rhs_to(t + C4 * h, xs, F, M, P, G, D, k4)
        for i in range(n):
            xs[i] = x[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
        rhs_to(t + C5 * h, xs, F, M, P, G, D, k5)
        for i in range(n):
            xs[i] = x[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
        rhs_to(t + h, xs, F, M, P, G, D, k6)
        for i in range(n):
            xout[i] = x[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
            K[7, i] = k6[i]
    else:
        # Heun's 2nd-order step (trapezoid): exact for the impulse of a linear forcing; for short pieces
        k1, k2 = K[0], K[1]
        rhs_to(t, x, F, M, P, G, D, k1)
        for i in range(n):
            xs[i] = x[i] + h * k1[i]
        rhs_to(t + h, xs, F, M, P, G, D, k2)
        h2 = 0.5 * h
        for i in range(n):
            xout[i] = x[i] + h2 * (k1[i] + k2[i])
            K[7, i] = k2[i]
    return xout
