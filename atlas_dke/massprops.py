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
Limitations
    No propellant inertia about its own centroid, no tank-wall flexibility, one mode per
    tank, the liquid centroid ignores lateral acceleration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.vehicle import Vehicle

# sphere slosh table (REFERENCE.md): h/D, lambda = omega^2 R / a, m1 / mL
_HD = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0)
_LAM = (1.072, 1.072, 1.263, 1.560, 2.123, 3.96, 3.96)
_M1 = (0.93, 0.93, 0.77, 0.58, 0.35, 0.09, 0.0)


def _interp(x: float, xs, ys) -> float:
    if x <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if x <= xs[i]:
            f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + f * (ys[i] - ys[i - 1])
    return ys[-1]


def sphere_slosh(fill_hd: float) -> tuple[float, float]:
    """(lambda, m1/mL) of the first lateral mode of a sphere at fill ratio h/D [-]."""
    return _interp(fill_hd, _HD, _LAM), _interp(fill_hd, _HD, _M1)


def cap_height(volume_m3: float, radius_m: float) -> float:
    """Height h [m] of a spherical cap of the given volume, V = pi h^2 (3R - h) / 3."""
    R = radius_m
    vmax = 4.0 / 3.0 * math.pi * R ** 3
    if volume_m3 <= 0.0:
        return 0.0
    if volume_m3 >= vmax:
        return 2.0 * R
    # closed form (trigonometric cubic): with u = V/Vmax and h = R (1 - y), y^3 - 3y + 2 - 4u = 0,
    # the root in [-1, 1] is y = 2 cos((2 pi - acos(2u - 1)) / 3)
    u = volume_m3 / vmax
    return R * (1.0 - 2.0 * math.cos((2.0 * math.pi - math.acos(2.0 * u - 1.0)) / 3.0))


def cap_centroid_offset(h: float, radius_m: float) -> float:
    """Distance [m] from the sphere centre to the centroid of a cap of height h (toward the cap)."""
    R = radius_m
    if h <= 0.0:
        return R
    return 3.0 * (2.0 * R - h) ** 2 / (4.0 * (3.0 * R - h))


@dataclass
class MassState:
    """Mass properties at one instant (float tuples for the hot path)."""

    m_total: float
    m_rigid: float
    c_rigid_B: tuple          # rigid CoM in B [m]
    J_rigid: tuple            # 9 floats, row-major, about c_rigid, incl. slosh axial participation
    Jinv_rigid: tuple         # 9 floats
    slosh_m1: tuple           # per main tank [kg]
    slosh_lam_over_R: tuple   # lambda / R per tank [1/m]: omega^2 = (lambda/R) a
    slosh_rest_B: tuple       # per tank (x, y, z) rest position of the slosh mass in B [m]
    liquid_B: tuple           # per main tank liquid centroid in B [m]


def _inv3(J):
    a, b, c, d, e, f, g, h, i = J
    A = e * i - f * h
    B = -(d * i - f * g)
    Cc = d * h - e * g
    det = a * A + b * B + c * Cc
    inv = (A, -(b * i - c * h), b * f - c * e,
           B, a * i - c * g, -(a * f - c * d),
           Cc, -(a * h - b * g), a * e - b * d)
    return tuple(v / det for v in inv)


class MassModel:
    """Mass properties of a :class:`atlas_core.vehicle.Vehicle` as a function of tank levels."""

    def __init__(self, vehicle: Vehicle, slosh_enabled: bool = True):
        self.v = vehicle
        self.slosh_enabled = slosh_enabled
        self.n_main = len(vehicle.main_tank_positions_B_m)
        self.R = vehicle.main_tank_radius_m
        self.rho = vehicle.propellant_density_kgpm3
        self.tanks = tuple(tuple(map(float, p)) for p in vehicle.main_tank_positions_B_m)
        self.rcs = tuple(map(float, vehicle.rcs_tank_position_B_m))
        self.capacity_kg = 4.0 / 3.0 * math.pi * self.R ** 3 * self.rho
        self._cd = tuple(float(a) for a in vehicle.dry_com_B_m)

    def evaluate(self, prop_kg) -> MassState:
        """Mass properties for propellant masses ``prop_kg`` (main tanks then RCS) [kg] (plain floats)."""
        v = self.v
        R = self.R
        md = float(v.dry_mass_kg)
        cd = self._cd
        m1s, lams, rests = [], [], []
        pts = [(md, cd[0], cd[1], cd[2])]
        for k in range(self.n_main):
            mL = prop_kg[k]
            if mL < 0.0:
                mL = 0.0
            h = cap_height(mL / self.rho, R)
            tx, ty, tz = self.tanks[k]
            cx = tx - cap_centroid_offset(h, R)
            if self.slosh_enabled and mL > 0.0:
                lam, frac = sphere_slosh(h / (2.0 * R))
            else:
                lam, frac = 0.0, 0.0
            m1 = frac * mL
            m1s.append(m1)
            lams.append(lam / R)
            rests.append((cx, ty, tz))
            pts.append((mL - m1, cx, ty, tz))
        mr = prop_kg[self.n_main]
        pts.append((mr if mr > 0.0 else 0.0, *self.rcs))
        m_r = sx = sy = sz = 0.0
        for m, x, y, z in pts:
            m_r += m
            sx += m * x
            sy += m * y
            sz += m * z
        c = (sx / m_r, sy / m_r, sz / m_r)
        Jd = v.dry_inertia_B_kgm2
        J = [float(Jd[0]), 0.0, 0.0, 0.0, float(Jd[1]), 0.0, 0.0, 0.0, float(Jd[2])]
        for m, x, y, z in pts:
            dx, dy, dz = x - c[0], y - c[1], z - c[2]
            _add_point(J, m, dx, dy, dz)
        for m1, (x, y, z) in zip(m1s, rests):
            dy, dz = y - c[1], z - c[2]
            J[4] += m1 * dz * dz
            J[8] += m1 * dy * dy
            J[5] -= m1 * dy * dz
            J[7] -= m1 * dy * dz
        Jt = tuple(J)
        liq = tuple(rests)
        return MassState(m_total=m_r + sum(m1s), m_rigid=m_r, c_rigid_B=c, J_rigid=Jt,
                         Jinv_rigid=_inv3(Jt), slosh_m1=tuple(m1s), slosh_lam_over_R=tuple(lams),
                         slosh_rest_B=liq, liquid_B=liq)


def _add_point(J, m, dx, dy, dz):
    """J += m (|d|^2 1 - d d^T) (row-major list of 9)."""
    J[0] += m * (dy * dy + dz * dz)
    J[4] += m * (dx * dx + dz * dz)
    J[8] += m * (dx * dx + dy * dy)
    J[1] -= m * dx * dy
    J[3] -= m * dx * dy
    J[2] -= m * dx * dz
    J[6] -= m * dx * dz
    J[5] -= m * dy * dz
    J[7] -= m * dy * dz


def system_properties(ms: MassState, slosh_yz) -> tuple[float, tuple, np.ndarray]:
    """(mass, CoM in B, inertia about the CoM in B) of the whole vehicle with displaced slosh masses.

    Parameters
    ----------
    ms : MassState
    slosh_yz : sequence of (y, z) displacement per main tank [m]
    """
    m = ms.m_rigid
    c = np.array(ms.c_rigid_B) * m
    pts = []
    for m1, (x, y, z), (dy, dz) in zip(ms.slosh_m1, ms.slosh_rest_B, slosh_yz):
        p = np.array([x, y + dy, z + dz])
        pts.append((m1, p))
        c += m1 * p
        m += m1
    c = c / m
    J = np.array(ms.J_rigid).reshape(3, 3).copy()
    # rigid inertia about c_rigid -> about c (parallel axis), minus the axial participation terms,
    # then the slosh point masses in full
    d = np.array(ms.c_rigid_B) - c
    J += ms.m_rigid * (float(d @ d) * np.eye(3) - np.outer(d, d))
    for m1, (x, y, z) in zip(ms.slosh_m1, ms.slosh_rest_B):
        dy, dz = y - ms.c_rigid_B[1], z - ms.c_rigid_B[2]
        J -= m1 * np.array([[0.0, 0.0, 0.0], [0.0, dz * dz, -dy * dz], [0.0, -dy * dz, dy * dy]])
    for m1, p in pts:
        d = p - c
        J += m1 * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return float(m), tuple(float(a) for a in c), J
