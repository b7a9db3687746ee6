"""IMU model: measured angle and velocity increments from the ideal increments of DKE.

The DKE gives the exact integrals of omega_BI_B and of the specific force over each of
its steps; the IMU accumulates them and, at its own output rate, produces

    d_meas = Q[ (I + S + M) d_ideal + (b0 + b_gm) dt + n ]

per instrument triad, with S = diag(scale factors) and M the small off-diagonal
misalignment / non-orthogonality matrix (both constant over a run), b0 the turn-on bias
(constant), b_gm a first-order Gauss-Markov bias instability (exact discretisation,
steady-state sigma, correlation time tau), n the angle / velocity random walk
(sigma = N sqrt(dt)), and Q a quantiser with residual carry (the LSB remainder is kept
and added to the next interval, as integrating IMUs do, so quantisation does not drift).

Assumptions: errors are applied to the accumulated output interval (the internal
sampling of the instrument is faster than the output); no g-sensitivity, no coning or
sculling residuals, no temperature model. Random draws come in blocks from the IMU's
own stream (deterministic, independent of the other sensors).

References: IEEE Std 952-1997 (gyro error model); HG1700 class figures in REFERENCE.md.
"""
from __future__ import annotations

import math

import numpy as np

from atlas_sen.params import ImuParams

DEG = math.pi / 180.0
_BLOCK = 4096


class ImuModel:
    """Strapdown IMU error model. ``accumulate`` the ideal increments, ``sample`` at output epochs."""

    def __init__(self, p: ImuParams, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        g0 = 9.80665
        self.sig_gb = p.gyro_bias_deg_ph * DEG / 3600.0                # rad/s
        self.sig_gbi = p.gyro_bias_instability_deg_ph * DEG / 3600.0
        self.arw = p.gyro_arw_deg_psqrth * DEG / 60.0                  # rad/sqrt(s)
        self.sig_ab = p.accel_bias_mg * 1e-3 * g0                      # m/s^2
        self.sig_abi = p.accel_bias_instability_mg * 1e-3 * g0
        self.vrw = p.accel_vrw_mps_psqrts                              # m/s/sqrt(s)
        self.reset()

    def reset(self) -> None:
        """Draw the constant errors of this run and clear the accumulators."""
        p, rng = self.p, self.rng
        self.gyro_bias_rps = self.sig_gb * rng.standard_normal(3)
        self.accel_bias_mps2 = self.sig_ab * rng.standard_normal(3)
        self.gyro_gm_rps = self.sig_gbi * rng.standard_normal(3)
        self.accel_gm_mps2 = self.sig_abi * rng.standard_normal(3)
        self.gyro_error_matrix = self._error_matrix(p.gyro_scale_factor_ppm, p.gyro_misalignment_urad)
        self.accel_error_matrix = self._error_matrix(p.accel_scale_factor_ppm, p.accel_misalignment_urad)
        self._blk = rng.standard_normal(_BLOCK)
        self._k = 0
        self._acc_dth = np.zeros(3)
        self._acc_dv = np.zeros(3)
        self._acc_dt = 0.0
        self._res_dth = np.zeros(3)
        self._res_dv = np.zeros(3)

    def _error_matrix(self, sf_ppm: float, mis_urad: float) -> np.ndarray:
        m = np.eye(3) + np.diag(sf_ppm * 1e-6 * self.rng.standard_normal(3))
        off = mis_urad * 1e-6 * self.rng.standard_normal(6)
        m[0, 1], m[0, 2], m[1, 0], m[1, 2], m[2, 0], m[2, 1] = off
        return m

    def _normals(self, n: int) -> np.ndarray:
        if self._k + n > _BLOCK:
            self._blk = self.rng.standard_normal(_BLOCK)
            self._k = 0
        out = self._blk[self._k:self._k + n]
        self._k += n
        return out

    def accumulate(self, dt_s: float, dtheta_B_rad, dv_B_mps) -> None:
        """Add one ideal DKE interval (dt [s], dtheta [rad], dv [m/s], all in B)."""
        self._acc_dt += dt_s
        self._acc_dth += dtheta_B_rad
        self._acc_dv += dv_B_mps

    def sample(self):
        """Close the output interval: (dt_s, dtheta_B_rad (3,), dv_B_mps (3,)) measured.

        An empty interval (nothing accumulated) gives dt = 0 and zero increments.
        """
        dt = self._acc_dt
        p = self.p
        if dt <= 0.0:
            return 0.0, np.zeros(3), np.zeros(3)
        w = self._normals(12)
        sdt = math.sqrt(dt)
        if p.gyro_bias_tau_s > 0.0:
            phi = math.exp(-dt / p.gyro_bias_tau_s)
            self.gyro_gm_rps = phi * self.gyro_gm_rps + self.sig_gbi * math.sqrt(1.0 - phi * phi) * w[6:9]
        if p.accel_bias_tau_s > 0.0:
            phi = math.exp(-dt / p.accel_bias_tau_s)
            self.accel_gm_mps2 = phi * self.accel_gm_mps2 + self.sig_abi * math.sqrt(1.0 - phi * phi) * w[9:12]
        dth = (self.gyro_error_matrix @ self._acc_dth + (self.gyro_bias_rps + self.gyro_gm_rps) * dt
               + (self.arw * sdt) * w[0:3])
        dv = (self.accel_error_matrix @ self._acc_dv + (self.accel_bias_mps2 + self.accel_gm_mps2) * dt
              + (self.vrw * sdt) * w[3:6])
        dth = self._quantise(dth, p.gyro_quantum_rad, self._res_dth)
        dv = self._quantise(dv, p.accel_quantum_mps, self._res_dv)
        self._acc_dth = np.zeros(3)
        self._acc_dv = np.zeros(3)
        self._acc_dt = 0.0
        return dt, dth, dv

    @staticmethod
    def _quantise(x: np.ndarray, q: float, residual: np.ndarray) -> np.ndarray:
        if q <= 0.0:
            return x
        residual += x
        out = q * np.floor(residual / q + 0.5)
        residual -= out
        return out
