"""Per-run realisation errors of the main engines and the RCS, drawn from the seed.

Purpose
    One draw per run of each error source, each from its own named random stream so
    that changing one source (or its sigma) never changes the draws of another
    (atlas_core.seeding). ``rng_for(name)`` gives the numpy Generator of stream ``name``.

Model
    - thrust scale-factor error k ~ N(0, sigma_k) and bias b ~ N(0, sigma_b) per engine
      (the RCS: a scale error per thruster);
    - direction error: two small rotations ~ N(0, sigma) about two axes orthogonal to
      the nominal direction, d = normalise(d0 + a1 e1 + a2 e2);
    - main-engine Isp error: Isp = Isp0 (1 + e), e ~ N(0, sigma_isp).

Pure numpy; no ROS import.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Callable

import numpy as np

# stream names (one per error source)
STREAM_ME_SCALE = "me_thrust_scale"
STREAM_ME_BIAS = "me_thrust_bias"
STREAM_ME_MISALIGN = "me_misalignment"
STREAM_ME_ISP = "me_isp"
STREAM_RCS_SCALE = "rcs_thrust_scale"
STREAM_RCS_MISALIGN = "rcs_misalignment"
STREAM_GAUGE_BIAS = "gauging_bias"
STREAM_GAUGE_NOISE = "gauging_noise"


def _orthonormal_pair(d: np.ndarray):
    """Two unit vectors orthogonal to unit d and to each other."""
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return e1, e2


def misalign(d_B: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Directions (n, 3) tilted by the small angles (n, 2) [rad] about their cross axes."""
    d_B = np.atleast_2d(np.asarray(d_B, dtype=float))
    out = np.empty_like(d_B)
    for i, d in enumerate(d_B):
        e1, e2 = _orthonormal_pair(d / np.linalg.norm(d))
        v = d + angles_rad[i, 0] * e1 + angles_rad[i, 1] * e2
        out[i] = v / np.linalg.norm(v)
    return out


@dataclass(frozen=True)
class EngineErrors:
    scale: np.ndarray  # (n,) scale-factor error [-]
    bias_N: np.ndarray  # (n,) thrust bias [N]
    d_B: np.ndarray  # (n, 3) realised thrust direction [-]
    isp_s: np.ndarray  # (n,) realised Isp [s]


@dataclass(frozen=True)
class RcsErrors:
    scale: np.ndarray  # (24,) thrust scale error [-]
    d_B: np.ndarray  # (24, 3) realised force directions [-]


def draw_engine_errors(rng_for: Callable[[str], np.random.Generator], p, d0_B, isp0_s: float, n: int) -> EngineErrors:
    """Draw the main-engine errors of a run (p: MainEngineParams)."""
    d0 = np.tile(np.asarray(d0_B, dtype=float), (n, 1))
    scale = rng_for(STREAM_ME_SCALE).normal(0.0, 1.0, n) * p.thrust_scale_sigma
    bias = rng_for(STREAM_ME_BIAS).normal(0.0, 1.0, n) * p.thrust_bias_sigma_N
    ang = rng_for(STREAM_ME_MISALIGN).normal(0.0, 1.0, (n, 2)) * np.radians(p.misalignment_sigma_deg)
    isp = isp0_s * (1.0 + rng_for(STREAM_ME_ISP).normal(0.0, 1.0, n) * p.isp_sigma_frac)
    return EngineErrors(scale, bias, misalign(d0, ang), isp)


def draw_rcs_errors(rng_for: Callable[[str], np.random.Generator], p, d0_B: np.ndarray) -> RcsErrors:
    """Draw the RCS errors of a run (p: RcsParams)."""
    n = len(d0_B)
    scale = rng_for(STREAM_RCS_SCALE).normal(0.0, 1.0, n) * p.thrust_scale_sigma
    ang = rng_for(STREAM_RCS_MISALIGN).normal(0.0, 1.0, (n, 2)) * np.radians(p.misalignment_sigma_deg)
    return RcsErrors(scale, misalign(d0_B, ang))
