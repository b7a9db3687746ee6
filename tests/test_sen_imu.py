"""IMU model: error statistics against the configured figures (tests against independent truth)."""

import math

import numpy as np
import pytest

from atlas_sen.imu import ImuModel
from atlas_sen.params import ImuParams
from atlas_core.seeding import stream

DT = 0.125
DEG = math.pi / 180


def quiet(**kw):
    base = dict(
        gyro_bias_instability_deg_ph=0.0,
        gyro_scale_factor_ppm=0.0,
        gyro_misalignment_urad=0.0,
        gyro_quantum_rad=0.0,
        accel_bias_instability_mg=0.0,
        accel_scale_factor_ppm=0.0,
        accel_misalignment_urad=0.0,
        accel_quantum_mps=0.0,
    )
    base.update(kw)
    return ImuParams(**base)


def run(model, n, dtheta=(0.0, 0.0, 0.0), dv=(0.0, 0.0, 0.0), sub=1):
    out_th, out_v = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        for _ in range(sub):
            model.accumulate(DT / sub, np.asarray(dtheta) / sub, np.asarray(dv) / sub)
        dt, th, v = model.sample()
        assert dt == pytest.approx(DT)
        out_th[k], out_v[k] = th, v
    return out_th, out_v


def test_bias_and_random_walk_statistics():
    # GIVEN a static IMU with turn-on bias and white noise only
    p = quiet()
    m = ImuModel(p, stream(3, "sen", "imu"))
    n = 20000
    th, v = run(m, n)
    arw = p.gyro_arw_deg_psqrth * DEG / 60
    vrw = p.accel_vrw_mps_psqrts
    # THEN the mean rate is the drawn bias, within 4 standard errors
    assert np.all(np.abs(th.mean(0) / DT - m.gyro_bias_rps) < 4 * arw / math.sqrt(DT) / math.sqrt(n))
    assert np.all(np.abs(v.mean(0) / DT - m.accel_bias_mps2) < 4 * vrw / math.sqrt(DT) / math.sqrt(n))
    # AND the variance of the increments is N^2 dt (chi-square: relative sd sqrt(2/n) = 1 %)
    np.testing.assert_allclose(th.var(0) / DT, arw**2, rtol=0.05)
    np.testing.assert_allclose(v.var(0) / DT, vrw**2, rtol=0.05)


def test_turn_on_bias_spread_over_seeds():
    p = ImuParams()
    gb = np.array([ImuModel(p, stream(s, "sen", "imu")).gyro_bias_rps for s in range(600)]).ravel()
    ab = np.array([ImuModel(p, stream(s, "sen", "imu")).accel_bias_mps2 for s in range(600)]).ravel()
    assert abs(gb.mean()) < 4 * p.gyro_bias_deg_ph * DEG / 3600 / math.sqrt(gb.size)
    assert gb.std() == pytest.approx(p.gyro_bias_deg_ph * DEG / 3600, rel=0.1)
    assert ab.std() == pytest.approx(p.accel_bias_mg * 1e-3 * 9.80665, rel=0.1)


def test_bias_instability_is_gauss_markov():
    # GIVEN only the Gauss-Markov bias (tau 10 s) over 500 correlation times
    p = quiet(
        gyro_arw_deg_psqrth=0.0,
        accel_vrw_mps_psqrts=0.0,
        gyro_bias_deg_ph=0.0,
        accel_bias_mg=0.0,
        gyro_bias_instability_deg_ph=0.5,
        gyro_bias_tau_s=10.0,
    )
    m = ImuModel(p, stream(4, "sen", "imu"))
    th, _ = run(m, 40000)
    b = th / DT
    sig = 0.5 * DEG / 3600
    # THEN its steady-state sigma and its autocorrelation at one tau match
    assert b.std() == pytest.approx(sig, rel=0.2)
    lag = int(10.0 / DT)
    x = b[:, 0] - b[:, 0].mean()
    rho = (x[:-lag] @ x[lag:]) / (x @ x)
    assert rho == pytest.approx(math.exp(-1), abs=0.15)


def test_scale_factor_and_misalignment():
    # GIVEN a noise-free IMU with scale and misalignment errors, under a large rate
    p = ImuParams(
        gyro_bias_deg_ph=0.0,
        gyro_bias_instability_deg_ph=0.0,
        gyro_arw_deg_psqrth=0.0,
        gyro_quantum_rad=0.0,
        accel_bias_mg=0.0,
        accel_bias_instability_mg=0.0,
        accel_vrw_mps_psqrts=0.0,
        accel_quantum_mps=0.0,
    )
    m = ImuModel(p, stream(5, "sen", "imu"))
    dth, dv = np.array([0.01, -0.02, 0.03]), np.array([0.2, 0.1, -0.3])
    th, v = run(m, 3, dth, dv)
    # THEN the output is the error matrix times the input
    np.testing.assert_allclose(th[-1], m.gyro_error_matrix @ dth, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v[-1], m.accel_error_matrix @ dv, rtol=0, atol=1e-15)
    # AND over seeds the scale factors and misalignments have the configured sigma
    mats = np.array([ImuModel(p, stream(s, "sen", "imu")).gyro_error_matrix for s in range(400)])
    sf = (mats[:, [0, 1, 2], [0, 1, 2]] - 1.0).ravel()
    mis = mats[:, [0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1]].ravel()
    assert sf.std() == pytest.approx(p.gyro_scale_factor_ppm * 1e-6, rel=0.1)
    assert mis.std() == pytest.approx(p.gyro_misalignment_urad * 1e-6, rel=0.1)


def test_quantisation_with_residual_carry():
    # GIVEN a noise-free IMU with only quantisation, fed with DKE increments 4x faster than its output
    q = 1e-4
    p = quiet(
        gyro_arw_deg_psqrth=0.0,
        accel_vrw_mps_psqrts=0.0,
        gyro_bias_deg_ph=0.0,
        accel_bias_mg=0.0,
        gyro_quantum_rad=q,
        accel_quantum_mps=q,
    )
    m = ImuModel(p, stream(6, "sen", "imu"))
    dth = np.array([0.37e-4, -1.23e-4, 2.5e-6])
    th, v = run(m, 500, dth, 2 * dth, sub=4)
    # THEN every output is a whole number of LSBs, and the running sum never drifts by more than half an LSB
    np.testing.assert_allclose(th / q, np.round(th / q), atol=1e-6)
    err = np.cumsum(th, axis=0) - np.arange(1, 501)[:, None] * dth
    assert np.max(np.abs(err)) <= 0.5 * q + 1e-12
    errv = np.cumsum(v, axis=0) - np.arange(1, 501)[:, None] * 2 * dth
    assert np.max(np.abs(errv)) <= 0.5 * q + 1e-12


def test_empty_interval():
    m = ImuModel(ImuParams(), stream(1, "sen", "imu"))
    dt, th, v = m.sample()
    assert dt == 0.0 and not th.any() and not v.any()
