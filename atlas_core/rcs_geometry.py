"""Nominal geometry of the 24 RCS thrusters and their force/torque matrix.

Purpose
    The one definition of where the RCS thrusters sit and which way they push. ACT uses
    it (plus per-run misalignments) as the truth; GNC imports it as its nominal
    knowledge for allocation. Pure numpy; no ROS import.

Layout (body frame B: origin at the centre of the main-engine plane, +x_B thrust/up)
    8 clusters of 3 thrusters on a circle of radius ``radius_m`` about the x_B axis, at
    the azimuths 0, 90, 180, 270 deg (on +y_B, +z_B, -y_B, -z_B, clear of the landing legs
    on the diagonals) and at two heights: ``x_low_m`` below and ``x_high_m`` above the
    centre of mass (x ~ 1.2-1.5 m). With azimuth phi the radial unit vector is
    e_r = (0, cos phi, sin phi) and the tangential one e_t = e_x x e_r. Each cluster has

    - j = 0: force along +e_t      (roll +, lateral force)
    - j = 1: force along -e_t      (roll -, lateral force)
    - j = 2: axial force, +x_B in the lower clusters, -x_B in the upper clusters.

    Thruster index i = 3 c + j, cluster c = 0..3 lower (azimuth 90 c deg), 4..7 upper.
    Directions are those of the force on the body (opposite to the exhaust).

Capability (verified in tests/test_act_rcs_geometry.py): with non-negative thrusts,
    - pure force +x: the 4 lower axials; -x: the 4 upper axials;
    - pure force +-y, +-z: tangential pairs at the two heights, weighted so that their
      moments about the CoM cancel (possible for any CoM with x_low < x < x_high);
    - pure roll: the same tangential sense on the 4 clusters of one height;
    - pure pitch/yaw: a lower axial (+x) and the upper axial (-x) on the opposite side.
    The 6 x 24 matrix has rank 6 about any point.

Limitations
    Nominal figures [est.]: no public Argonaut RCS layout exists. No plume impingement,
    no cant angles.
"""

from __future__ import annotations

import numpy as np

N_THRUSTERS = 24
N_CLUSTERS = 8
AZIMUTHS_DEG = (0.0, 90.0, 180.0, 270.0)


def thruster_layout(radius_m: float = 2.0, x_low_m: float = 0.3, x_high_m: float = 2.5):
    """Positions and force directions of the 24 thrusters.

    Parameters
    ----------
    radius_m : float
        Cluster distance from the x_B axis [m].
    x_low_m, x_high_m : float
        x_B of the lower and upper clusters [m].

    Returns
    -------
    r_B_m : ndarray, shape (24, 3)
        Thruster positions in B [m].
    d_B : ndarray, shape (24, 3)
        Unit directions of the force each thruster applies to the body, in B [-].
    """
    r = np.zeros((N_THRUSTERS, 3))
    d = np.zeros((N_THRUSTERS, 3))
    ex = np.array([1.0, 0.0, 0.0])
    for c in range(N_CLUSTERS):
        low = c < 4
        phi = np.radians(AZIMUTHS_DEG[c % 4])
        e_r = np.array([0.0, np.cos(phi), np.sin(phi)])
        e_t = np.cross(ex, e_r)
        pos = (x_low_m if low else x_high_m) * ex + radius_m * e_r
        for j, direction in enumerate((e_t, -e_t, ex if low else -ex)):
            i = 3 * c + j
            r[i] = pos
            d[i] = direction
    # exact zeros instead of 6e-17 from cos(90 deg)
    r[np.abs(r) < 1e-12] = 0.0
    d[np.abs(d) < 1e-12] = 0.0
    return r, d


def force_torque_matrix(r_B_m: np.ndarray, d_B: np.ndarray, r_ref_B_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Force/torque per unit thrust of each thruster.

    Parameters
    ----------
    r_B_m : ndarray, shape (n, 3)
        Thruster positions in B [m].
    d_B : ndarray, shape (n, 3)
        Unit force directions in B [-].
    r_ref_B_m : array_like, shape (3,)
        Point about which torques are taken, in B [m] (e.g. the CoM for allocation,
        the body origin for the actuator profile).

    Returns
    -------
    B : ndarray, shape (6, n)
        Rows 0-2: force in B [N per N of thrust]; rows 3-5: torque about r_ref in B
        [N m per N of thrust]. ``B @ thrust_N`` gives [F_B_N; tau_B_Nm].
    """
    r = np.asarray(r_B_m, dtype=float)
    d = np.asarray(d_B, dtype=float)
    lever = r - np.asarray(r_ref_B_m, dtype=float)[None, :]
    B = np.empty((6, r.shape[0]))
    B[:3] = d.T
    cross_rows(lever, d, B[3:])
    return B


def cross_rows(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The cross products of the rows of a and b (n, 3), written as the columns of out (3, n):
    np.cross's arithmetic (a_j b_k - a_k b_j, each product rounded) without its per-call
    overhead (the flight software's FDIR calls this every step)."""
    out[0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def cross3(a, b) -> np.ndarray:
    """a x b of two 3-vectors (np.cross's arithmetic, without its per-call overhead)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def nominal_matrix(
    r_ref_B_m=(0.0, 0.0, 0.0), radius_m: float = 2.0, x_low_m: float = 0.3, x_high_m: float = 2.5
) -> np.ndarray:
    """The 6 x 24 force/torque matrix of the nominal layout about ``r_ref_B_m``."""
    r, d = thruster_layout(radius_m, x_low_m, x_high_m)
    return force_torque_matrix(r, d, r_ref_B_m)
