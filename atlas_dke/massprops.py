"""Mass properties of the lander from its tank levels, and the slosh-mode parameters.

Purpose
    Total and rigid-part mass, centre of mass and inertia from the dry vehicle, four
    spherical main-engine tanks and the RCS tank; the equivalent-pendulum parameters of
    each main tank from its fill level.
Assumptions
    Liquid settled toward -x_B (thrust along +x_B accelerates the tank toward +x_B): each
    main tank's liquid is a spherical cap of height h from the aft pole, its centroid at
    3 (2R - h)^2 / (4 (3R - h)) aft of the tank centre. The liquid is a point mass at that
    centroid (a fluid does not spin up with the tank); the RCS propellant is a point mass at
    its tank. Each main tank's liquid mL splits into a fixed mass m0 and one slosh mass m1
    (first lateral mode), both at rest at the liquid centroid.
    Slosh parameters of a sphere (REFERENCE.md, NASA SP-106 / Dodge 2000): lambda =
    omega^2 R / a and m1/mL tabulated against h/D, linear interpolation; h/D above 0.9
    goes linearly to m1 = 0 at full, below 0.1 is held.
    The slosh masses move laterally (y_B, z_B) as separate bodies but follow the tank
    axially: their axial participation is kept in the rigid inertia (a point mass that
    only moves along x_B adds m [0, dz^2, dy^2; -dy dz] about y and z).
Layout
    The mass properties of one instant are a float64 array ``M`` (``MassState.a``):
    0 total mass, 1 rigid mass [kg], 2:5 rigid CoM in B [m], 5:14 rigid inertia about it,
    row-major [kg m^2], 14:23 its inverse, then per main tank k at 23 + 5k: slosh mass m1 [kg],
    lambda / R [1/m], rest point of the slosh mass in B (3) [m]. The kernels evaluate it in place.
Limitations
    No propellant inertia about its own centroid, no tank-wall flexibility, one mode per
    tank, the liquid centroid ignores lateral acceleration.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel
from atlas_core.massprops import inv3_to, parallel_axis_add
from atlas_core.vehicle import Vehicle

# sphere slosh table (REFERENCE.md): h/D, lambda = omega^2 R / a, m1 / mL
_HD = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0)
_LAM = (1.072, 1.072, 1.263, 1.560, 2.123, 3.96, 3.96)
_M1 = (0.93, 0.93, 0.77, 0.58, 0.35, 0.09, 0.0)

# layout of the mass-property array M
I_MTOT, I_MRIG, I_C, I_J, I_JI, I_TANK, TANK_STRIDE = 0, 1, 2, 5, 14, 23, 5


def mass_array_size(n_main: int) -> int:
    """Length of the mass-property array for ``n_main`` main tanks."""
    return I_TANK + TANK_STRIDE * n_main


@kernel
def _interp(x, xs, ys):
    if x <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if x <= xs[i]:
            f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + f * (ys[i] - ys[i - 1])
    return ys[-1]


@kernel
def sphere_slosh(fill_hd):
    """(lambda, m1/mL) of the first lateral mode of a sphere at fill ratio h/D [-]."""
    return _interp(fill_hd, _HD, _LAM), _interp(fill_hd, _HD, _M1)


@kernel
def cap_height(volume_m3, radius_m):
    """Height h [m] of a spherical cap of the given volume, V = pi h^2 (3R - h) / 3."""
    R = radius_m
    vmax = 4.0 / 3.0 * math.pi * R**3
    if volume_m3 <= 0.0:
        return 0.0
    if volume_m3 >= vmax:
        return 2.0 * R
    # closed form (trigonometric cubic): with u = V/Vmax and h = R (1 - y), y^3 - 3y + 2 - 4u = 0,
    # the root in [-1, 1] is y = 2 cos((2 pi - acos(2u - 1)) / 3)
    u = volume_m3 / vmax
    return R * (1.0 - 2.0 * math.cos((2.0 * math.pi - math.acos(2.0 * u - 1.0)) / 3.0))


@kernel
def cap_centroid_offset(h, radius_m):
    """Distance [m] from the sphere centre to the centroid of a cap of height h (toward the cap)."""
    R = radius_m
    if h <= 0.0:
        return R
    return 3.0 * (2.0 * R - h) ** 2 / (4.0 * (3.0 * R - h))


@kernel
def evaluate_to(prop, veh, tanks, slosh_enabled, M, J):
    """Mass properties for propellant masses ``prop`` (main tanks then RCS) [kg] into ``M``.

    Parameters
    ----------
    prop : (n_main + 1,) [kg]
    veh : (12,) dry mass [kg], dry CoM (3) [m], dry principal inertia (3) [kg m^2], tank radius [m],
        propellant density [kg/m^3], RCS tank position (3) [m]
    tanks : (n_main, 3) main tank centres in B [m]
    slosh_enabled : bool
    M : mass-property array (see the module docstring), written
    J : (3, 3) work array
    """
    n_main = tanks.shape[0]
    md, R, rho = veh[0], veh[7], veh[8]
    # rigid points: dry, the fixed part of each main tank's liquid, RCS
    m_r = md
    sx, sy, sz = md * veh[1], md * veh[2], md * veh[3]
    m1_sum = 0.0
    for k in range(n_main):
        mL = max(prop[k], 0.0)
        h = cap_height(mL / rho, R)
        cx = tanks[k, 0] - cap_centroid_offset(h, R)
        lam, frac = 0.0, 0.0
        if slosh_enabled and mL > 0.0:
            lam, frac = sphere_slosh(h / (2.0 * R))
        m1 = frac * mL
        b = I_TANK + TANK_STRIDE * k
        M[b], M[b + 1], M[b + 2], M[b + 3], M[b + 4] = m1, lam / R, cx, tanks[k, 1], tanks[k, 2]
        m0 = mL - m1
        m_r += m0
        m1_sum += m1
        sx += m0 * cx
        sy += m0 * tanks[k, 1]
        sz += m0 * tanks[k, 2]
    mr = max(prop[n_main], 0.0)
    m_r += mr
    sx += mr * veh[9]
    sy += mr * veh[10]
    sz += mr * veh[11]
    c0, c1, c2 = sx / m_r, sy / m_r, sz / m_r
    for i in range(3):
        for j in range(3):
            J[i, j] = 0.0
    J[0, 0], J[1, 1], J[2, 2] = veh[4], veh[5], veh[6]
    parallel_axis_add(J, md, veh[1] - c0, veh[2] - c1, veh[3] - c2)
    for k in range(n_main):
        b = I_TANK + TANK_STRIDE * k
        m1 = M[b]
        parallel_axis_add(J, max(prop[k], 0.0) - m1, M[b + 2] - c0, M[b + 3] - c1, M[b + 4] - c2)
        # axial participation of the slosh mass (it follows the tank along x_B)
        dy, dz = M[b + 3] - c1, M[b + 4] - c2
        J[1, 1] += m1 * dz * dz
        J[2, 2] += m1 * dy * dy
        J[1, 2] -= m1 * dy * dz
        J[2, 1] -= m1 * dy * dz
    parallel_axis_add(J, mr, veh[9] - c0, veh[10] - c1, veh[11] - c2)
    M[I_MTOT], M[I_MRIG], M[I_C], M[I_C + 1], M[I_C + 2] = m_r + m1_sum, m_r, c0, c1, c2
    for i in range(3):
        for j in range(3):
            M[I_J + 3 * i + j] = J[i, j]
    inv3_to(J, J)
    for i in range(3):
        for j in range(3):
            M[I_JI + 3 * i + j] = J[i, j]
    return M


@kernel
def system_properties_to(M, n_main, x, i_slosh, m_now, out):
    """Mass, CoM and inertia of the whole vehicle with the slosh masses displaced, into ``out``.

    Parameters
    ----------
    M : mass-property array of the last evaluation
    n_main : number of main tanks (slosh modes)
    x : state; the lateral displacement (y_B, z_B) [m] of mode k at x[i_slosh + 4k], x[i_slosh + 4k + 1]
    m_now : total mass now [kg] (the rigid part takes the propellant drawn since the evaluation)
    out : (13,) mass [kg], CoM in B (3) [m], inertia about the CoM in B, row-major (9) [kg m^2]
    """
    m1_sum = 0.0
    for k in range(n_main):
        m1_sum += M[I_TANK + TANK_STRIDE * k]
    m_r = m_now - m1_sum
    cx, cy, cz = M[I_C], M[I_C + 1], M[I_C + 2]
    J = out[4:13].reshape((3, 3))
    for i in range(9):
        out[4 + i] = M[I_J + i]
    m = m_r
    sx, sy, sz = m_r * cx, m_r * cy, m_r * cz
    for k in range(n_main):
        b = I_TANK + TANK_STRIDE * k
        m1 = M[b]
        if m1 <= 0.0:
            continue
        # remove the axial-participation term carried by the rigid inertia
        ey, ez = M[b + 3] - cy, M[b + 4] - cz
        J[1, 1] -= m1 * ez * ez
        J[2, 2] -= m1 * ey * ey
        J[1, 2] += m1 * ey * ez
        J[2, 1] += m1 * ey * ez
        sx += m1 * M[b + 2]
        sy += m1 * (M[b + 3] + x[i_slosh + 4 * k])
        sz += m1 * (M[b + 4] + x[i_slosh + 4 * k + 1])
        m += m1
    X, Y, Z = sx / m, sy / m, sz / m
    parallel_axis_add(J, m_r, cx - X, cy - Y, cz - Z)
    for k in range(n_main):
        b = I_TANK + TANK_STRIDE * k
        m1 = M[b]
        if m1 <= 0.0:
            continue
        parallel_axis_add(J, m1, M[b + 2] - X, M[b + 3] + x[i_slosh + 4 * k] - Y, M[b + 4] + x[i_slosh + 4 * k + 1] - Z)
    out[0], out[1], out[2], out[3] = m, X, Y, Z
    return out


class MassState:
    """Mass properties at one instant: a view of the array ``a`` (layout in the module docstring)."""

    def __init__(self, a: np.ndarray, n_main: int):
        self.a = a
        self.n_main = n_main

    m_total = property(lambda s: float(s.a[I_MTOT]))
    m_rigid = property(lambda s: float(s.a[I_MRIG]))
    c_rigid_B = property(lambda s: tuple(s.a[I_C : I_C + 3].tolist()))
    J_rigid = property(lambda s: tuple(s.a[I_J : I_J + 9].tolist()))
    Jinv_rigid = property(lambda s: tuple(s.a[I_JI : I_JI + 9].tolist()))

    def _tank(self, j):
        return tuple(self.a[I_TANK + TANK_STRIDE * k + j] for k in range(self.n_main))

    slosh_m1 = property(lambda s: s._tank(0))
    slosh_lam_over_R = property(lambda s: s._tank(1))
    slosh_rest_B = property(
        lambda s: tuple(
            tuple(s.a[I_TANK + TANK_STRIDE * k + 2 : I_TANK + TANK_STRIDE * k + 5].tolist()) for k in range(s.n_main)
        )
    )
    liquid_B = slosh_rest_B


class MassModel:
    """Mass properties of a :class:`atlas_core.vehicle.Vehicle` as a function of tank levels."""

    def __init__(self, vehicle: Vehicle, slosh_enabled: bool = True):
        self.v = vehicle
        self.slosh_enabled = bool(slosh_enabled)
        self.n_main = len(vehicle.main_tank_positions_B_m)
        self.R = vehicle.main_tank_radius_m
        self.rho = vehicle.propellant_density_kgpm3
        self.capacity_kg = 4.0 / 3.0 * math.pi * self.R**3 * self.rho
        self.veh = np.array(
            [
                vehicle.dry_mass_kg,
                *vehicle.dry_com_B_m,
                *vehicle.dry_inertia_B_kgm2,
                self.R,
                self.rho,
                *vehicle.rcs_tank_position_B_m,
            ],
            dtype=np.float64,
        )
        self.tanks = np.array(vehicle.main_tank_positions_B_m, dtype=np.float64).reshape(self.n_main, 3)
        self._J = np.zeros((3, 3))

    def evaluate_into(self, prop: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Evaluate into the preallocated array M (float64 ``prop``)."""
        return evaluate_to(prop, self.veh, self.tanks, self.slosh_enabled, M, self._J)

    def evaluate(self, prop_kg) -> MassState:
        """Mass properties (a new MassState) for propellant masses ``prop_kg`` (main tanks then RCS) [kg]."""
        M = np.zeros(mass_array_size(self.n_main))
        self.evaluate_into(np.ascontiguousarray(prop_kg, dtype=np.float64), M)
        return MassState(M, self.n_main)


def system_properties(ms: MassState, x, i_slosh: int, m_now: float | None = None):
    """(mass [kg], CoM in B (3,) [m], inertia about the CoM in B (3, 3) [kg m^2]) of the whole vehicle.

    The Python entry of :func:`system_properties_to` (what the truth output runs).
    """
    out = system_properties_to(
        ms.a,
        ms.n_main,
        np.ascontiguousarray(x, dtype=np.float64),
        int(i_slosh),
        float(ms.m_total if m_now is None else m_now),
        np.zeros(13),
    )
    return float(out[0]), tuple(out[1:4].tolist()), out[4:13].reshape(3, 3).copy()
