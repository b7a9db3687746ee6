"""LCNS receiver: pseudoranges and pseudorange rates to a lunar navigation constellation.

Constellation: Keplerian orbits about the Moon in the inertial frame I, elements
(a, e, i, RAAN, argument of periselene, mean anomaly at t = 0) per satellite (default:
four elliptical lunar frozen orbits with apolune over the south pole, Moonlight-like).

Per epoch and visible satellite (elevation above the local horizontal >= mask and line
of sight not through the Moon):

    rho     = |r_sat(t - tau) - r_rx(t)| + c dt_rx + n_rho
    rhodot  = u . (v_sat - v_rx) + c ddt_rx + n_rhodot

with tau the light time (one fixed-point iteration), u the unit line of sight, dt_rx and
ddt_rx the receiver clock bias and drift (two-state random walk, exact discretisation
with white-frequency and random-walk-frequency PSDs), and white noise. The broadcast
ephemeris sent to the GNC is the true transmit-time state plus a constant per-satellite
position error (signal-in-space error).

Limitations: no relativistic corrections, no ionosphere (none), no multipath, no
satellite clock errors beyond the ephemeris error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atlas_sen.geometry import Pose
from atlas_sen.params import LcnsParams
from atlas_core.frames import MU_MOON_M3PS2

C_MPS = 299792458.0


def kepler_states(elements: np.ndarray, t_s: np.ndarray | float, mu: float = MU_MOON_M3PS2):
    """Inertial positions and velocities (n, 3) of Keplerian orbits at t_s (scalar or (n,)).

    elements: (n, 6) a [m], e, i, raan, argp [rad], mean anomaly at t = 0 [rad].
    """
    a, e, inc, raan, argp, m0 = elements.T
    n_mot = np.sqrt(mu / a**3)
    M = m0 + n_mot * t_s
    E = M.copy()
    for _ in range(8):
        E = E - (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
    cE, sE = np.cos(E), np.sin(E)
    sq = np.sqrt(1.0 - e * e)
    x, y = a * (cE - e), a * sq * sE
    edot = n_mot / (1.0 - e * cE)
    vx, vy = -a * sE * edot, a * sq * cE * edot
    cO, sO, cw, sw, ci, si = np.cos(raan), np.sin(raan), np.cos(argp), np.sin(argp), np.cos(inc), np.sin(inc)
    P = np.column_stack([cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si])
    Q = np.column_stack([-cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si])
    return x[:, None] * P + y[:, None] * Q, vx[:, None] * P + vy[:, None] * Q


@dataclass
class LcnsResult:
    valid: bool
    range_m: np.ndarray
    range_rate_mps: np.ndarray
    r_sat_I_m: np.ndarray  # (n, 3) broadcast positions
    v_sat_I_mps: np.ndarray  # (n, 3)
    sigma_range_m: float
    sigma_range_rate_mps: float
    true_range_m: np.ndarray = None
    true_range_rate_mps: np.ndarray = None


class LcnsModel:
    def __init__(self, p: LcnsParams, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        el = np.array(p.satellites, dtype=float).reshape(-1, 6)
        el[:, 0] *= 1000.0
        el[:, 2:] = np.radians(el[:, 2:])
        self.elements = el
        self.sin_mask = math.sin(math.radians(p.elevation_mask_deg))
        self.reset()

    def reset(self) -> None:
        p = self.p
        n = self.elements.shape[0]
        self.ephemeris_error_m = p.ephemeris_sigma_m * self.rng.standard_normal((n, 3))
        self.clock_bias_s = p.clock_bias_sigma_s * float(self.rng.standard_normal())
        self.clock_drift = p.clock_drift_sigma * float(self.rng.standard_normal())
        self.t_clock_s: float | None = None

    def _propagate_clock(self, t_s: float) -> None:
        if self.t_clock_s is None:
            self.t_clock_s = t_s
            return
        dt = t_s - self.t_clock_s
        if dt <= 0.0:
            return
        q1, q2 = self.p.clock_bias_psd_s2ps, self.p.clock_drift_psd_ps
        Q = np.array([[q1 * dt + q2 * dt**3 / 3.0, q2 * dt**2 / 2.0], [q2 * dt**2 / 2.0, q2 * dt]])
        w = np.linalg.cholesky(Q + 1e-60 * np.eye(2)) @ self.rng.standard_normal(2)
        self.clock_bias_s += self.clock_drift * dt + w[0]
        self.clock_drift += w[1]
        self.t_clock_s = t_s

    def measure(self, pose: Pose) -> LcnsResult:
        p = self.p
        t = pose.t_s
        self._propagate_clock(t)
        n_all = self.elements.shape[0]
        w = self.rng.standard_normal((n_all, 2))
        r_rx, v_rx = pose.r_BI_I, pose.v_BI_I
        r_s, v_s = kepler_states(self.elements, t)
        tau = np.linalg.norm(r_s - r_rx, axis=1) / C_MPS
        r_s, v_s = kepler_states(self.elements, t - tau)
        los = r_s - r_rx
        rho = np.linalg.norm(los, axis=1)
        u = los / rho[:, None]
        up = r_rx / np.linalg.norm(r_rx)
        R = pose.terrain_radius_m
        # occultation: closest approach of the segment receiver -> satellite to the Moon centre
        s = np.clip(-(r_rx @ u.T), 0.0, rho)
        closest = np.linalg.norm(r_rx[None, :] + s[:, None] * u, axis=1)
        vis = ((u @ up) >= self.sin_mask) & (closest > R)
        rr = np.einsum("ij,ij->i", u, v_s - v_rx)
        idx = np.flatnonzero(vis)
        rng_m = rho[idx] + C_MPS * self.clock_bias_s + p.sigma_range_m * w[idx, 0]
        rate = rr[idx] + C_MPS * self.clock_drift + p.sigma_range_rate_mps * w[idx, 1]
        return LcnsResult(
            idx.size >= p.min_satellites,
            rng_m,
            rate,
            r_s[idx] + self.ephemeris_error_m[idx],
            v_s[idx],
            p.sigma_range_m,
            p.sigma_range_rate_mps,
            rho[idx],
            rr[idx],
        )
