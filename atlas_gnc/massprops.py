"""On-board mass-properties estimation: mass, centre of mass, inertia.

Purpose
    The mass the guidance and control scale their forces by, and the centre of mass and
    inertia the attitude loop and the allocation use.
Model
    A scalar Kalman filter on the propellant mass: propagated with the commanded mass
    flow (thrust / (Isp g0), relative error ``mass_flow_sigma``), updated with the
    gauged total (ACT PropellantGauging). Per-tank masses from the gauging split the
    estimate; the centre of mass and inertia follow from the vehicle description (dry
    part plus point-mass tanks; solid spheres of the tank radius scaled by fill, a
    simple bound of a liquid's rigid-body inertia).
Assumptions: engines draw from the four main tanks equally. Limitations: no slosh
mass separation (the slosh masses are part of the rigid inertia).
"""

from __future__ import annotations

import numpy as np

from atlas_core.frames import G0_MPS2
from atlas_core.jit import kernel
from atlas_core.massprops import parallel_axis_add


@kernel
def point_mass_properties(dry_kg, dry_com_B, dry_J_B, pos_B, m_kg, com_B, J_B):
    """Centre of mass com_B (3,) [m] and inertia about it J_B (3, 3) [kg m^2] of a rigid
    dry part (inertia about its own centre of mass) plus point masses m_kg (n,) at pos_B
    (n, 3), written in place (parallel-axis theorem). Returns the total mass [kg]."""
    m = dry_kg
    c0 = dry_kg * dry_com_B[0]
    c1 = dry_kg * dry_com_B[1]
    c2 = dry_kg * dry_com_B[2]
    for k in range(m_kg.shape[0]):
        m += m_kg[k]
        c0 += m_kg[k] * pos_B[k, 0]
        c1 += m_kg[k] * pos_B[k, 1]
        c2 += m_kg[k] * pos_B[k, 2]
    c0, c1, c2 = c0 / m, c1 / m, c2 / m
    com_B[0], com_B[1], com_B[2] = c0, c1, c2
    for i in range(3):
        for j in range(3):
            J_B[i, j] = dry_J_B[i, j]
    parallel_axis_add(J_B, dry_kg, dry_com_B[0] - c0, dry_com_B[1] - c1, dry_com_B[2] - c2)
    for k in range(m_kg.shape[0]):
        parallel_axis_add(J_B, m_kg[k], pos_B[k, 0] - c0, pos_B[k, 1] - c1, pos_B[k, 2] - c2)
    return m


@kernel
def draw_propellant(tanks_kg, dm_main_kg, dm_rcs_kg):
    """Remove dm_main equally from the main tanks (all but the last) and dm_rcs from the
    last (RCS) tank, none below empty, in place. Returns the propellant left [kg]."""
    n = tanks_kg.shape[0] - 1
    d = dm_main_kg / n
    tot = 0.0
    for i in range(n + 1):
        v = tanks_kg[i] - (d if i < n else dm_rcs_kg)
        v = v if v > 0.0 else 0.0
        tanks_kg[i] = v
        tot += v
    return tot


class MassEstimator:
    """Parameters: ``vehicle`` (atlas_core.vehicle.Vehicle), ``flow_sigma`` relative error of
    the commanded mass flow [-]."""

    def __init__(self, vehicle, flow_sigma: float = 0.02):
        self.v = vehicle
        self.dry = float(vehicle.dry_mass_kg)
        self.dry_com = np.asarray(vehicle.dry_com_B_m, dtype=float)
        self.dry_J = np.diag(np.asarray(vehicle.dry_inertia_B_kgm2, dtype=float))
        self.tank_pos = np.ascontiguousarray(
            np.vstack(
                [
                    np.asarray(vehicle.main_tank_positions_B_m, dtype=float),
                    np.asarray(vehicle.rcs_tank_position_B_m, dtype=float)[None, :],
                ]
            )
        )
        self.tanks0 = np.array(list(vehicle.main_propellant_kg) + [vehicle.rcs_propellant_kg], dtype=float)
        self.flow_sigma = flow_sigma
        self.isp_main = float(vehicle.engine_isp_s)
        self.isp_rcs = float(vehicle.rcs_isp_s)
        self.props_tol_kg = 2.0  # centre of mass and inertia refreshed every 2 kg used
        self.com_B = np.zeros(3)
        self.J_B = np.zeros((3, 3))
        self.reset()

    def reset(self) -> None:
        self.tanks = self.tanks0.copy()
        self.var = 100.0**2
        self.mass = self.dry + float(self.tanks.sum())
        self._update_props()

    def propagate(self, main_thrust_N: float, rcs_impulse_Ns: float, dt: float) -> None:
        """Remove the commanded propellant use over dt [s]."""
        dm_main = main_thrust_N * dt / (self.isp_main * G0_MPS2)
        dm_rcs = rcs_impulse_Ns / (self.isp_rcs * G0_MPS2)
        if dm_main == 0.0 and dm_rcs == 0.0:
            return
        self.mass = self.dry + draw_propellant(self.tanks, dm_main, dm_rcs)
        self.var += (self.flow_sigma * (dm_main + dm_rcs)) ** 2 + 1e-4

    def gauge(self, per_tank_kg, total_kg: float, sigma_kg: float) -> None:
        """Scalar update of the propellant total with the gauged figure."""
        r = max(float(sigma_kg), 1.0) ** 2
        tot = float(self.tanks.sum())
        k = self.var / (self.var + r)
        new_tot = tot + k * (float(total_kg) - tot)
        self.var *= 1.0 - k
        pt = np.asarray(per_tank_kg, dtype=float)
        if pt.shape == self.tanks.shape and pt.sum() > 0.0:
            self.tanks[:] = np.maximum(pt * (new_tot / pt.sum()), 0.0)
        elif tot > 0.0:
            self.tanks *= new_tot / tot
        self.mass = self.dry + float(self.tanks.sum())

    def _update_props(self) -> None:
        self._m_props = point_mass_properties(
            self.dry, self.dry_com, self.dry_J, self.tank_pos, self.tanks, self.com_B, self.J_B
        )

    def properties(self):
        """(mass [kg], centre of mass in B [m] (3,), inertia about it in B [kg m^2] (3, 3)).

        The centre of mass and inertia are refreshed when the mass changed by more than
        ``props_tol_kg`` since the last refresh (views, refilled in place)."""
        if abs(self.mass - self._m_props) > self.props_tol_kg:
            self._update_props()
        return self.mass, self.com_B, self.J_B
