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


class MassEstimator:
    def __init__(self, vehicle, flow_sigma: float = 0.02):
        self.v = vehicle
        self.dry = float(vehicle.dry_mass_kg)
        self.dry_com = np.asarray(vehicle.dry_com_B_m, dtype=float)
        self.dry_J = np.diag(np.asarray(vehicle.dry_inertia_B_kgm2, dtype=float))
        self.tank_pos = np.vstack([np.asarray(vehicle.main_tank_positions_B_m, dtype=float),
                                   np.asarray(vehicle.rcs_tank_position_B_m, dtype=float)[None, :]])
        self.tanks = np.array(list(vehicle.main_propellant_kg) + [vehicle.rcs_propellant_kg], dtype=float)
        self.var = 100.0 ** 2
        self.flow_sigma = flow_sigma
        self.isp_main = float(vehicle.engine_isp_s)
        self.isp_rcs = float(vehicle.rcs_isp_s)
        self.props_tol_kg = 2.0        # centre of mass and inertia refreshed every 2 kg used
        self._m_props = -1.0
        self._update_props()

    @property
    def mass(self) -> float:
        return self.dry + float(self.tanks.sum())

    def mass_fast(self) -> float:
        return self.dry + sum(self.tanks.tolist())

    def propagate(self, main_thrust_N: float, rcs_impulse_Ns: float, dt: float) -> None:
        """Remove the commanded propellant use over dt [s]."""
        dm_main = main_thrust_N * dt / (self.isp_main * G0_MPS2)
        dm_rcs = rcs_impulse_Ns / (self.isp_rcs * G0_MPS2)
        if dm_main == 0.0 and dm_rcs == 0.0:
            return
        t = self.tanks
        n = len(t) - 1
        d = dm_main / n
        for i in range(n):
            v = t[i] - d
            t[i] = v if v > 0.0 else 0.0
        v = t[n] - dm_rcs
        t[n] = v if v > 0.0 else 0.0
        self.var += (self.flow_sigma * (dm_main + dm_rcs)) ** 2 + 1e-4
        self._dirty = True

    def gauge(self, per_tank_kg, total_kg: float, sigma_kg: float) -> None:
        """Scalar update of the propellant total with the gauged figure."""
        r = max(float(sigma_kg), 1.0) ** 2
        tot = float(self.tanks.sum())
        k = self.var / (self.var + r)
        new_tot = tot + k * (float(total_kg) - tot)
        self.var *= (1.0 - k)
        pt = np.asarray(per_tank_kg, dtype=float)
        if pt.shape == self.tanks.shape and pt.sum() > 0.0:
            self.tanks = np.maximum(pt * (new_tot / pt.sum()), 0.0)
        elif tot > 0.0:
            self.tanks *= new_tot / tot
        self._dirty = True

    def _update_props(self) -> None:
        m_t = self.tanks
        m = self.dry + float(m_t.sum())
        com = (self.dry * self.dry_com + m_t @ self.tank_pos) / m
        J = self.dry_J.copy()
        d = self.dry_com - com
        J += self.dry * (float(d @ d) * np.eye(3) - np.outer(d, d))
        for mi, p in zip(m_t, self.tank_pos):
            d = p - com
            J += mi * (float(d @ d) * np.eye(3) - np.outer(d, d))
        self.com_B = com
        self.J_B = J
        self._m_props = m
        self._dirty = False

    def properties(self):
        """(mass [kg], centre of mass in B [m] (3,), inertia about it in B [kg m^2] (3, 3))."""
        if self._dirty and abs(self.mass - self._m_props) > self.props_tol_kg:
            self._update_props()
        return self.mass, self.com_B, self.J_B
