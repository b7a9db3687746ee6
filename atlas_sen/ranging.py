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

Kernels: ``altimeter_measure`` and ``doppler_measure`` read the packed pose
(atlas_sen.geometry ``Pose.x``); noise comes from blocks of the sensor's stream
(atlas_sen.draws), one number per altimeter sample and per Doppler beam.

The terrain is the local sphere (radius |r| - altitude). Limitations: no terrain
relief, no beam-footprint averaging for the Doppler, no multipath.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.draws import NormalBlock
from atlas_sen.geometry import X_C_MB, X_OMEGA_BI_B, X_R_BM_M, X_R_TERRAIN, X_V_BM_B, Pose, ray_sphere_1

# altimeter configuration vector (cfg) entries
A_HALF_BEAM, A_BIAS, A_FLOOR, A_FRAC, A_RMIN, A_RMAX, A_COS_INC, A_SIZE = range(8)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


@dataclass
class AltimeterResult:
    valid: bool
    range_m: float
    sigma_m: float
    true_range_m: float


@kernel
def _sensor_point(x, r_SB_B, i):
    """Component i of the sensor position in M: r_BM_M + C_MB r_SB_B."""
    return x[X_R_BM_M + i] + (
        x[X_C_MB + 3 * i] * r_SB_B[0] + x[X_C_MB + 3 * i + 1] * r_SB_B[1] + x[X_C_MB + 3 * i + 2] * r_SB_B[2]
    )


@kernel
def altimeter_range(x, r_SB_B, bore_B, half_beam):
    """(range [m] or nan, cos incidence) of the first return, pose x (geometry.X_*)."""
    R = x[X_R_TERRAIN]
    r0, r1, r2 = _sensor_point(x, r_SB_B, 0), _sensor_point(x, r_SB_B, 1), _sensor_point(x, r_SB_B, 2)
    rn = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    n0, n1, n2 = -r0 / rn, -r1 / rn, -r2 / rn
    b0 = x[X_C_MB + 0] * bore_B[0] + x[X_C_MB + 1] * bore_B[1] + x[X_C_MB + 2] * bore_B[2]
    b1 = x[X_C_MB + 3] * bore_B[0] + x[X_C_MB + 4] * bore_B[1] + x[X_C_MB + 5] * bore_B[2]
    b2 = x[X_C_MB + 6] * bore_B[0] + x[X_C_MB + 7] * bore_B[1] + x[X_C_MB + 8] * bore_B[2]
    off = math.acos(max(-1.0, min(1.0, b0 * n0 + b1 * n1 + b2 * n2)))
    if off <= half_beam:
        return rn - R, 1.0
    if half_beam > 0.0:  # beam edge nearest the nadir: b turned by half_beam towards it
        a0, a1, a2 = b1 * n2 - b2 * n1, b2 * n0 - b0 * n2, b0 * n1 - b1 * n0
        an = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 / an, a1 / an, a2 / an
        ca, sa = math.cos(half_beam), math.sin(half_beam)
        ab = (a0 * b0 + a1 * b1 + a2 * b2) * (1.0 - ca)
        c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        b0, b1, b2 = b0 * ca + c0 * sa + a0 * ab, b1 * ca + c1 * sa + a1 * ab, b2 * ca + c2 * sa + a2 * ab
    d = ray_sphere_1(r0, r1, r2, b0, b1, b2, R)
    if not math.isfinite(d):
        return math.nan, 0.0
    return d, -(b0 * (r0 + d * b0) + b1 * (r1 + d * b1) + b2 * (r2 + d * b2)) / R


@kernel
def altimeter_measure(x, r_SB_B, bore_B, cfg, w, k, out):
    """One altimeter sample: out = [valid, range, sigma, true range], noise w[k]."""
    d, cos_inc = altimeter_range(x, r_SB_B, bore_B, cfg[A_HALF_BEAM])
    out[3] = d
    if not (math.isfinite(d) and cfg[A_RMIN] <= d <= cfg[A_RMAX] and cos_inc >= cfg[A_COS_INC]):
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        return
    sigma = cfg[A_FLOOR] + cfg[A_FRAC] * d
    out[0] = 1.0
    out[1] = d + cfg[A_BIAS] + sigma * w[k]
    out[2] = sigma


class AltimeterModel:
    def __init__(self, p, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        self.boresight_B = _unit(p.boresight_b)
        self.r_SB_B = np.asarray(p.position_b_m, dtype=float)
        self.half_beam = math.radians(0.5 * p.beamwidth_deg)
        self.cos_inc = math.cos(math.radians(p.max_incidence_deg))
        self.cfg = np.zeros(A_SIZE)
        self.cfg[[A_HALF_BEAM, A_FLOOR, A_FRAC, A_RMIN, A_RMAX, A_COS_INC]] = (
            self.half_beam,
            p.sigma_floor_m,
            p.sigma_fraction,
            p.min_range_m,
            p.max_range_m,
            self.cos_inc,
        )
        self._out = np.zeros(4)
        self.reset()

    def reset(self) -> None:
        self.bias_m = self.p.bias_sigma_m * float(self.rng.standard_normal())
        self.cfg[A_BIAS] = self.bias_m
        self._w = NormalBlock(self.rng)

    def true_range(self, pose: Pose):
        """(range [m] or nan, cos incidence) of the first return."""
        return altimeter_range(pose.x, self.r_SB_B, self.boresight_B, self.half_beam)

    def measure(self, pose: Pose) -> AltimeterResult:
        """One sample; draws one normal number per call, valid or not."""
        o = self._out
        altimeter_measure(pose.x, self.r_SB_B, self.boresight_B, self.cfg, self._w.buf, self._w.take(1), o)
        return AltimeterResult(bool(o[0] > 0.0), float(o[1]), float(o[2]), float(o[3]))


@dataclass
class DopplerResult:
    valid: bool
    v_beam_mps: np.ndarray  # (n,)
    beam_valid: np.ndarray  # (n,) bool
    true_v_beam_mps: np.ndarray


@kernel
def doppler_measure(x, r_SB_B, beams_B, scale_error, cfg, w, k, v_out, ok_out, true_out):
    """Beam velocities of one Doppler sample into v_out / ok_out (1.0 valid) / true_out;
    returns the number of valid beams. cfg = [sigma, min range, max range, cos max incidence];
    noise w[k:k + n_beams]."""
    R = x[X_R_TERRAIN]
    r0, r1, r2 = _sensor_point(x, r_SB_B, 0), _sensor_point(x, r_SB_B, 1), _sensor_point(x, r_SB_B, 2)
    om = X_OMEGA_BI_B
    # surface-relative antenna velocity in B: v_BM_B + omega x r_SB
    u0 = x[X_V_BM_B + 0] + x[om + 1] * r_SB_B[2] - x[om + 2] * r_SB_B[1]
    u1 = x[X_V_BM_B + 1] + x[om + 2] * r_SB_B[0] - x[om + 0] * r_SB_B[2]
    u2 = x[X_V_BM_B + 2] + x[om + 0] * r_SB_B[1] - x[om + 1] * r_SB_B[0]
    n_ok = 0
    for j in range(beams_B.shape[0]):
        e0, e1, e2 = beams_B[j, 0], beams_B[j, 1], beams_B[j, 2]
        b0 = x[X_C_MB + 0] * e0 + x[X_C_MB + 1] * e1 + x[X_C_MB + 2] * e2
        b1 = x[X_C_MB + 3] * e0 + x[X_C_MB + 4] * e1 + x[X_C_MB + 5] * e2
        b2 = x[X_C_MB + 6] * e0 + x[X_C_MB + 7] * e1 + x[X_C_MB + 8] * e2
        d = ray_sphere_1(r0, r1, r2, b0, b1, b2, R)
        v_true = e0 * u0 + e1 * u1 + e2 * u2
        true_out[j] = v_true
        ok = False
        if math.isfinite(d):
            cos_inc = -((b0 * r0 + b1 * r1 + b2 * r2) + d) / R  # -b . (r + d b) / R, |b| = 1
            ok = cfg[1] <= d <= cfg[2] and cos_inc >= cfg[3]
        if ok:
            v_out[j] = v_true * (1.0 + scale_error[j]) + cfg[0] * w[k + j]
            ok_out[j] = True
            n_ok += 1
        else:
            v_out[j] = 0.0
            ok_out[j] = False
    return n_ok


class DopplerModel:
    def __init__(self, p, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        self.beams_B = np.array([_unit(b) for b in p.beams_b])
        self.r_SB_B = np.asarray(p.position_b_m, dtype=float)
        self.cos_inc = math.cos(math.radians(p.max_incidence_deg))
        self.cfg = np.array([p.sigma_mps, p.min_range_m, p.max_range_m, self.cos_inc])
        self.reset()

    def reset(self) -> None:
        self.scale_error = self.p.scale_factor_ppm * 1e-6 * self.rng.standard_normal(self.beams_B.shape[0])
        self._w = NormalBlock(self.rng, 1024 * self.beams_B.shape[0])

    def measure(self, pose: Pose) -> DopplerResult:
        """One sample; draws one normal number per beam and call, valid or not."""
        n = self.beams_B.shape[0]
        v, ok, v_true = np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n)
        n_ok = doppler_measure(
            pose.x, self.r_SB_B, self.beams_B, self.scale_error, self.cfg, self._w.buf, self._w.take(n), v, ok, v_true
        )
        return DopplerResult(n_ok >= self.p.min_beams, v, ok, v_true)
