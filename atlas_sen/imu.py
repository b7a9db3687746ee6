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
own stream (deterministic, independent of the other sensors), 12 per sample.

Kernels: ``imu_accumulate`` and ``imu_sample`` (atlas_core.jit) update one preallocated
state vector in place.

References: IEEE Std 952-1997 (gyro error model); HG1700 class figures in REFERENCE.md.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel
from atlas_sen.draws import NormalBlock
from atlas_sen.params import ImuParams

DEG = math.pi / 180.0

# state vector: accumulated interval, quantiser residuals, biases
S_DT, S_DTH, S_DV, S_RES_DTH, S_RES_DV = 0, 1, 4, 7, 10
S_GYRO_BIAS, S_ACCEL_BIAS, S_GYRO_GM, S_ACCEL_GM, S_SIZE = 13, 16, 19, 22, 25
# configuration vector
C_SIG_GBI, C_TAU_G, C_SIG_ABI, C_TAU_A, C_ARW, C_VRW, C_Q_G, C_Q_A, C_SIZE = range(9)


@kernel
def imu_accumulate(s, dt_s, dtheta_B_rad, dv_B_mps):
    """Add one ideal DKE interval to the state s."""
    s[S_DT] += dt_s
    for i in range(3):
        s[S_DTH + i] += dtheta_B_rad[i]
        s[S_DV + i] += dv_B_mps[i]


@kernel
def _quantised(x, q, s, i_res):
    """x quantised to the LSB q with the residual s[i_res] carried (q <= 0: x)."""
    if q <= 0.0:
        return x
    r = s[i_res] + x
    out = q * math.floor(r / q + 0.5)
    s[i_res] = r - out
    return out


@kernel
def imu_sample(s, cfg, E_g, E_a, w, k, out):
    """Close the output interval: out = [dt, dtheta (3), dv (3)]; normals w[k:k + 12]."""
    dt = s[S_DT]
    sdt = math.sqrt(dt)
    if cfg[C_TAU_G] > 0.0:
        phi = math.exp(-dt / cfg[C_TAU_G])
        g = cfg[C_SIG_GBI] * math.sqrt(1.0 - phi * phi)
        for i in range(3):
            s[S_GYRO_GM + i] = phi * s[S_GYRO_GM + i] + g * w[k + 6 + i]
    if cfg[C_TAU_A] > 0.0:
        phi = math.exp(-dt / cfg[C_TAU_A])
        g = cfg[C_SIG_ABI] * math.sqrt(1.0 - phi * phi)
        for i in range(3):
            s[S_ACCEL_GM + i] = phi * s[S_ACCEL_GM + i] + g * w[k + 9 + i]
    out[0] = dt
    for i in range(3):
        dth = (
            E_g[i, 0] * s[S_DTH]
            + E_g[i, 1] * s[S_DTH + 1]
            + E_g[i, 2] * s[S_DTH + 2]
            + (s[S_GYRO_BIAS + i] + s[S_GYRO_GM + i]) * dt
            + (cfg[C_ARW] * sdt) * w[k + i]
        )
        dv = (
            E_a[i, 0] * s[S_DV]
            + E_a[i, 1] * s[S_DV + 1]
            + E_a[i, 2] * s[S_DV + 2]
            + (s[S_ACCEL_BIAS + i] + s[S_ACCEL_GM + i]) * dt
            + (cfg[C_VRW] * sdt) * w[k + 3 + i]
        )
        out[1 + i] = _quantised(dth, cfg[C_Q_G], s, S_RES_DTH + i)
        out[4 + i] = _quantised(dv, cfg[C_Q_A], s, S_RES_DV + i)
    for i in range(7):
        s[S_DT + i] = 0.0


class ImuModel:
    """Strapdown IMU error model. ``accumulate`` the ideal increments, ``sample`` at output epochs."""

    def __init__(self, p: ImuParams, rng: np.random.Generator):
        self.p = p
        self.rng = rng
        g0 = 9.80665
        self.sig_gb = p.gyro_bias_deg_ph * DEG / 3600.0  # rad/s
        self.sig_gbi = p.gyro_bias_instability_deg_ph * DEG / 3600.0
        self.arw = p.gyro_arw_deg_psqrth * DEG / 60.0  # rad/sqrt(s)
        self.sig_ab = p.accel_bias_mg * 1e-3 * g0  # m/s^2
        self.sig_abi = p.accel_bias_instability_mg * 1e-3 * g0
        self.vrw = p.accel_vrw_mps_psqrts  # m/s/sqrt(s)
        self.cfg = np.array(
            [
                self.sig_gbi,
                p.gyro_bias_tau_s,
                self.sig_abi,
                p.accel_bias_tau_s,
                self.arw,
                self.vrw,
                p.gyro_quantum_rad,
                p.accel_quantum_mps,
            ]
        )
        self.s = np.zeros(S_SIZE)
        self._out = np.zeros(7)
        # views of the state (read by tests and analysis)
        self.gyro_bias_rps = self.s[S_GYRO_BIAS : S_GYRO_BIAS + 3]
        self.accel_bias_mps2 = self.s[S_ACCEL_BIAS : S_ACCEL_BIAS + 3]
        self.gyro_gm_rps = self.s[S_GYRO_GM : S_GYRO_GM + 3]
        self.accel_gm_mps2 = self.s[S_ACCEL_GM : S_ACCEL_GM + 3]
        self.reset()

    def reset(self) -> None:
        """Draw the constant errors of this run and clear the accumulators."""
        p, rng = self.p, self.rng
        self.s[:] = 0.0
        self.gyro_bias_rps[:] = self.sig_gb * rng.standard_normal(3)
        self.accel_bias_mps2[:] = self.sig_ab * rng.standard_normal(3)
        self.gyro_gm_rps[:] = self.sig_gbi * rng.standard_normal(3)
        self.accel_gm_mps2[:] = self.sig_abi * rng.standard_normal(3)
        self.gyro_error_matrix = self._error_matrix(p.gyro_scale_factor_ppm, p.gyro_misalignment_urad)
        self.accel_error_matrix = self._error_matrix(p.accel_scale_factor_ppm, p.accel_misalignment_urad)
        self._w = NormalBlock(rng)

    def _error_matrix(self, sf_ppm: float, mis_urad: float) -> np.ndarray:
        m = np.eye(3) + np.diag(sf_ppm * 1e-6 * self.rng.standard_normal(3))
        off = mis_urad * 1e-6 * self.rng.standard_normal(6)
        m[0, 1], m[0, 2], m[1, 0], m[1, 2], m[2, 0], m[2, 1] = off
        return m

    def accumulate(self, dt_s: float, dtheta_B_rad, dv_B_mps) -> None:
        """Add one ideal DKE interval (dt [s], dtheta [rad], dv [m/s], all in B)."""
        imu_accumulate(self.s, float(dt_s), np.asarray(dtheta_B_rad, dtype=float), np.asarray(dv_B_mps, dtype=float))

    def sample(self):
        """Close the output interval: (dt_s, dtheta_B_rad (3,), dv_B_mps (3,)) measured.

        An empty interval (nothing accumulated) gives dt = 0 and zero increments.
        """
        if self.s[S_DT] <= 0.0:
            return 0.0, np.zeros(3), np.zeros(3)
        o = self._out
        imu_sample(self.s, self.cfg, self.gyro_error_matrix, self.accel_error_matrix, self._w.buf, self._w.take(12), o)
        return float(o[0]), o[1:4].copy(), o[4:7].copy()
