"""Actuator commands: main-engine on/throttle and the RCS on-times of one actuator cycle.

Purpose
    At each command instant (the actuator rate), the thrust magnitude becomes the engine
    switches and throttles, and the torque demand (plus a force demand) becomes RCS
    on-times: the allocation LP (allocation.py) about the estimated centre of mass, then
    minimum-impulse quantisation with carry-over (an on-time below the minimum impulse
    bit is accumulated into the next cycles instead of fired).
Assumptions: the vehicle knowledge of the RCS (atlas_core.vehicle.rcs_layout); B is
rebuilt when the estimated centre of mass moves by more than ``REBUILD_M``. A thruster
isolated as failed (``set_failed``, from rcs_fdir.py) has its column removed (zero: the LP
never uses it); a stuck-on one's force and torque at full thrust are taken off the demand.
"""

from __future__ import annotations

import numpy as np

from atlas_core.jit import kernel
from atlas_core.rcs_geometry import force_torque_matrix

from atlas_gnc.allocation import FacetAllocator, SimplexAllocator, linprog_alloc

REBUILD_M = 0.05


@kernel
def modulate(u, F_rcs, cycle_s, t_min_s, carry, on):
    """On-times [s] of thrusts u [N] over one cycle, minimum-impulse carry-over in place.
    Returns the commanded impulse [N s]."""
    imp = 0.0
    for i in range(u.shape[0]):
        t = u[i] / F_rcs * cycle_s + carry[i]
        if t >= t_min_s:
            v = min(t, cycle_s)
            on[i] = v
            carry[i] = 0.0
            imp += v
        else:
            on[i] = 0.0
            carry[i] = t
    return imp * F_rcs


class _Linprog:
    """HiGHS allocator (reference; allocates per call)."""

    def __init__(self, B, u_max):
        self.B, self.u_max = B, u_max

    def solve(self, d):
        return linprog_alloc(self.B, d, self.u_max)[0]


class RcsCommand:
    """Parameters: ``cfg`` (params.Command), RCS geometry (r_B_m, d_B) (n, 3) each, thrust [N]."""

    def __init__(self, cfg, rcs_r_B_m, rcs_d_B, thrust_N: float):
        self.cfg = cfg
        self.r = np.asarray(rcs_r_B_m, dtype=float)
        self.d = np.asarray(rcs_d_B, dtype=float)
        self.F = float(thrust_N)
        self.n = self.r.shape[0]
        self.t_min_s = cfg.rcs_min_impulse_Ns / self.F
        self.demand = np.zeros(6 if cfg.rcs_force_demand else 3)
        self.on = np.zeros(self.n)
        self.carry = np.zeros(self.n)
        self.impulse_Ns = 0.0
        self._alloc = None
        self._com = np.zeros(3)
        self.failed = np.zeros(self.n, dtype=bool)
        self.stuck_on = np.zeros(self.n, dtype=bool)
        self._B = None

    def reset(self) -> None:
        self.carry[:] = 0.0
        self.on[:] = 0.0
        self.impulse_Ns = 0.0
        self._alloc = None
        self.failed[:] = False
        self.stuck_on[:] = False

    def set_failed(self, j: int, stuck_on: bool) -> None:
        """Thruster j is out of the allocation; stuck on: it fires every cycle at full thrust."""
        self.failed[j] = True
        self.stuck_on[j] = bool(stuck_on)
        self.carry[j] = 0.0
        self._alloc = None  # rebuilt without its column

    def _matrix(self, com_B) -> None:
        B = force_torque_matrix(self.r, self.d, com_B)
        self._B = B * self.F  # full-thrust force and torque of each thruster
        if not self.cfg.rcs_force_demand:
            B = B[3:]
        B = np.ascontiguousarray(B)
        B[:, self.failed] = 0.0
        kind = self.cfg.allocator
        if kind == "simplex" and self._alloc is not None:
            self._alloc.set_matrix(B)
        elif kind == "simplex":
            self._alloc = SimplexAllocator(B, self.F)
        elif kind == "facet":
            self._alloc = FacetAllocator(B, self.F)
        else:
            self._alloc = _Linprog(B, self.F)
        self._com[:] = com_B

    def update(self, torque_B, com_B, force_B=None) -> np.ndarray:
        """On-times (n,) [s] of the cycle for the torque demand about the CoM [N m] (and
        the force demand [N], zero by default); a view, refilled by the next update."""
        c = com_B - self._com
        if self._alloc is None or (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) > REBUILD_M * REBUILD_M:
            self._matrix(com_B)
        d = self.demand
        if self.cfg.rcs_force_demand:
            d[0:3] = 0.0 if force_B is None else force_B
            d[3:6] = torque_B
        else:
            d[:] = torque_B
        if self.stuck_on.any():
            stuck = self._B[:, self.stuck_on].sum(axis=1)
            d -= stuck if self.cfg.rcs_force_demand else stuck[3:]
        u = self._alloc.solve(d)
        self.impulse_Ns = modulate(u, self.F, self.cfg.rcs_cycle_s, self.t_min_s, self.carry, self.on)
        self.on[self.failed] = 0.0
        self.impulse_Ns += self.F * self.cfg.rcs_cycle_s * int(self.stuck_on.sum())
        return self.on
