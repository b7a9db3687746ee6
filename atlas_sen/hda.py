"""Hazard detection and avoidance: a safe landing site from the lidar scan.

At each configured trigger altitude (500 m and 150 m by default; the first HDA epoch at
or below it, once each, in order) the lidar chain scans the terrain and returns a safe
site. The hazard map itself is not modelled: the safe site is drawn at random (seeded,
uniform) over the accessible set, which is the intersection of

- the ground seen inside the lidar cone (half-angle fov/2 - margin, range <= max_range)
  from the current pose, on the local level plane of the site frame L;
- the disk of radius divert_total_max around the nominal site (all diverts together);
- the disk of radius divert_step_max around the current target (the previous HDA answer,
  or the nominal site).

Targets are in L (ENU at the nominal site), z = 0. If the accessible set is empty the
current target is kept (no divert) and ``note`` says so (the adapter raises an event).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_sen.geometry import Pose
from atlas_sen.params import HdaParams

_BATCH = 512
_TRIES = 8


@dataclass
class HdaResult:
    valid: bool
    divert_index: int
    r_target_L_m: np.ndarray
    trigger_altitude_m: float
    note: str = ""


class HdaModel:
    def __init__(self, p: HdaParams, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        b = np.asarray(p.boresight_b, dtype=float)
        self.boresight_B = b / np.linalg.norm(b)
        self.r_SB_B = np.asarray(p.position_b_m, dtype=float)
        self.cos_half = math.cos(math.radians(0.5 * p.fov_deg - p.fov_margin_deg))
        self.reset()

    def reset(self) -> None:
        self.next_trigger = 0
        self.target_L_m = np.zeros(3)

    def accessible(self, pose: Pose, pts_L: np.ndarray) -> np.ndarray:
        """Mask of points (n, 3) in L that are in the lidar cone and inside the divert limits."""
        p = self.p
        r_S = pose.r_BL_L + pose.C_LB @ self.r_SB_B
        b_L = pose.C_LB @ self.boresight_B
        rel = pts_L - r_S
        rng_m = np.linalg.norm(rel, axis=1)
        in_cone = (rel @ b_L) >= self.cos_half * rng_m
        total = np.hypot(pts_L[:, 0], pts_L[:, 1]) <= p.divert_total_max_m
        step = np.hypot(pts_L[:, 0] - self.target_L_m[0], pts_L[:, 1] - self.target_L_m[1]) <= p.divert_step_max_m
        return in_cone & (rng_m <= p.max_range_m) & total & step

    def measure(self, pose: Pose) -> HdaResult:
        p = self.p
        trig = p.trigger_altitudes_m
        if self.next_trigger >= len(trig) or pose.altitude_m > trig[self.next_trigger]:
            return HdaResult(False, 0, np.zeros(3), 0.0)
        k = self.next_trigger
        self.next_trigger += 1
        rad = p.divert_total_max_m
        for _ in range(_TRIES):
            u = self.rng.random((_BATCH, 2))
            rr = rad * np.sqrt(u[:, 0])
            th = 2.0 * math.pi * u[:, 1]
            pts = np.column_stack([rr * np.cos(th), rr * np.sin(th), np.zeros(_BATCH)])
            ok = np.flatnonzero(self.accessible(pose, pts))
            if ok.size:
                self.target_L_m = pts[ok[0]].copy()
                return HdaResult(True, k + 1, self.target_L_m.copy(), float(pose.altitude_m))
        return HdaResult(
            True,
            k + 1,
            self.target_L_m.copy(),
            float(pose.altitude_m),
            note="no accessible safe site in the lidar field of view; target kept",
        )
