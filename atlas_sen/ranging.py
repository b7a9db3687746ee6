"""Surface ranging sensors: radar / laser altimeter and multi-beam Doppler radar.

Altimeter: the first return of a beam of full width ``beamwidth`` is the nearest terrain
inside the beam: when the local nadir lies inside the beam that is the sensor's height,
otherwise the slant range along the beam edge nearest the nadir (a pencil beam,
beamwidth 0, measures along its boresight). Noise sigma = floor + fraction x range plus
a constant turn-on bias. Valid when the range is within [min_range, max_range] and the
incidence angle of the ray on the terrain is below max_incidence.

Doppler radar: each beam measures the velocity of the antenna relative to the surface
along the beam direction (positive away from the vehicle, i.e. towards the ground when
closing), including the lever arm omega x r, with a constant per-beam scale-factor error
and white noise. A beam is valid when its range to the terrain is within limits and the
incidence is below max_incidence; the measurement is valid with at least min_beams.

The terrain is the local sphere (radius |r| - altitude). Limitations: no terrain
relief, no beam-footprint averaging for the Doppler, no multipath.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_sen.geometry import Pose, cross3, ray_sphere


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


@dataclass
class AltimeterResult:
    valid: bool
    range_m: float
    sigma_m: float
    true_range_m: float


class AltimeterModel:
    def __init__(self, p, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        self.boresight_B = _unit(p.boresight_b)
        self.r_SB_B = np.asarray(p.position_b_m, dtype=float)
        self.half_beam = math.radians(0.5 * p.beamwidth_deg)
        self.cos_inc = math.cos(math.radians(p.max_incidence_deg))
        self.reset()

    def reset(self) -> None:
        self.bias_m = self.p.bias_sigma_m * float(self.rng.standard_normal())

    def true_range(self, pose: Pose):
        """(range [m] or nan, cos incidence) of the first return."""
        r = pose.r_BM_M + pose.C_MB @ self.r_SB_B
        R = pose.terrain_radius_m
        rn = float(np.linalg.norm(r))
        nadir = -r / rn
        b = pose.C_MB @ self.boresight_B
        off = math.acos(max(-1.0, min(1.0, float(b @ nadir))))
        if off <= self.half_beam:
            return rn - R, 1.0
        if self.half_beam > 0.0:                    # beam edge nearest the nadir
            ax = cross3(b, nadir)
            ax /= np.linalg.norm(ax)
            a = self.half_beam
            b = b * math.cos(a) + cross3(ax, b) * math.sin(a) + ax * (ax @ b) * (1.0 - math.cos(a))
        d = float(ray_sphere(r, b, R))
        if not math.isfinite(d):
            return math.nan, 0.0
        hit = r + d * b
        return d, float(-(b @ hit) / R)

    def measure(self, pose: Pose) -> AltimeterResult:
        p = self.p
        w = float(self.rng.standard_normal())
        d, cos_inc = self.true_range(pose)
        if not (math.isfinite(d) and p.min_range_m <= d <= p.max_range_m and cos_inc >= self.cos_inc):
            return AltimeterResult(False, 0.0, 0.0, d)
        sigma = p.sigma_floor_m + p.sigma_fraction * d
        return AltimeterResult(True, d + self.bias_m + sigma * w, sigma, d)


@dataclass
class DopplerResult:
    valid: bool
    v_beam_mps: np.ndarray      # (n,)
    beam_valid: np.ndarray      # (n,) bool
    true_v_beam_mps: np.ndarray


class DopplerModel:
    def __init__(self, p, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        self.beams_B = np.array([_unit(b) for b in p.beams_b])
        self.r_SB_B = np.asarray(p.position_b_m, dtype=float)
        self.cos_inc = math.cos(math.radians(p.max_incidence_deg))
        self.reset()

    def reset(self) -> None:
        self.scale_error = self.p.scale_factor_ppm * 1e-6 * self.rng.standard_normal(self.beams_B.shape[0])

    def measure(self, pose: Pose) -> DopplerResult:
        p = self.p
        n = self.beams_B.shape[0]
        w = self.rng.standard_normal(n)
        r = pose.r_BM_M + pose.C_MB @ self.r_SB_B
        R = pose.terrain_radius_m
        b_M = self.beams_B @ pose.C_MB.T
        d = ray_sphere(r, b_M, R)
        hit_d = np.isfinite(d)
        d0 = np.where(hit_d, d, 0.0)
        cos_inc = -((b_M @ r) + d0) / R                  # -b . (r + d b) / R, |b| = 1
        ok = hit_d & (d0 >= p.min_range_m) & (d0 <= p.max_range_m) & (cos_inc >= self.cos_inc)
        v_B = pose.v_BM_B + cross3(pose.omega_BI_B, self.r_SB_B)
        v_true = self.beams_B @ v_B
        v = np.where(ok, v_true * (1.0 + self.scale_error) + p.sigma_mps * w, 0.0)
        return DopplerResult(int(ok.sum()) >= p.min_beams, v, ok, v_true)
