"""The linear plant from the DKE truth model: Jacobian blocks against the analytic rigid-body
values, step-size independence, and the linear flow against the nonlinear propagation."""

import os

import numpy as np
import pytest
from scipy.linalg import expm

from atlas_core import frames
from atlas_sim.linear import plant as pl
from atlas_sim.linear import reference as rf
from atlas_sim.run.scenario import load

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def op(tmp_path_factory):
    scen = load(os.path.join(ROOT, "scenarios", "terminal.yaml"))
    ref = rf.fly(scen, str(tmp_path_factory.mktemp("lin")))
    return ref, rf.point(ref, 70_000_000_000)


def test_reference_phases_and_default_points(op):
    ref, p = op
    assert [ph[0] for ph in ref.phases][:2] == ["approach", "terminal"]
    labels = [lbl for lbl, _t in rf.default_points(ref)]
    assert "approach middle" in labels and "terminal middle" in labels and "approach -> terminal" in labels
    assert p.phase == "terminal" and p.thrust_N > 0.0 and abs(p.t_s - 70.0) <= 0.5


def test_jacobian_blocks_against_the_rigid_body(op):
    _ref, p = op
    P = pl.DkePlant(p)
    A, B = P.jacobians()
    J = p.inertia_B_kgm2
    # torque -> body acceleration: J^-1 (slosh masses do not take torque directly at rest)
    np.testing.assert_allclose(B[pl.IW : pl.IW + 3, 3:6], np.linalg.inv(J), rtol=1e-5, atol=1e-12)
    # attitude kinematics at rest: dtheta' = domega; position: dr_L' = dv_L
    np.testing.assert_allclose(A[pl.ITH : pl.ITH + 3, pl.IW : pl.IW + 3], np.eye(3), atol=1e-6)
    np.testing.assert_allclose(A[pl.IR : pl.IR + 3, pl.IV : pl.IV + 3], np.eye(3), atol=1e-6)
    # axial force accelerates the whole vehicle (the slosh masses ride axially) along x_B in L
    C_LI = P.site.C_IL(P.t).T
    x_B_L = (C_LI @ frames.dcm(P.q0))[:, 0]
    np.testing.assert_allclose(B[pl.IV : pl.IV + 3, 0], x_B_L / P.mass, rtol=1e-4, atol=1e-9)
    # a tilt turns the thrust: dv_L'/dtheta = (F/m) C_LB (e_k x e_x) for the lateral axes
    C_LB = C_LI @ frames.dcm(P.q0)
    for k in (1, 2):
        expect = p.thrust_N / P.mass * C_LB @ np.cross(np.eye(3)[k], [1.0, 0.0, 0.0])
        np.testing.assert_allclose(A[pl.IV : pl.IV + 3, pl.ITH + k], expect, rtol=2e-3, atol=1e-6)


def test_jacobians_do_not_depend_on_the_difference_step(op):
    _ref, p = op
    P = pl.DkePlant(p)
    z0, u0 = np.zeros(pl.NZ), np.zeros(pl.NU)
    A, _B = P.jacobians()
    for j in (pl.IV + 2, pl.ITH + 1, pl.IW + 1, pl.IS):
        for h in (1e-7, 1e-5):
            e = np.zeros(pl.NZ)
            e[j] = h if j >= pl.ITH else h * 1e4
            col = (P.f(z0 + e, u0) - P.f(z0 - e, u0)) / (2 * e[j])
            np.testing.assert_allclose(col, A[:, j], rtol=1e-3, atol=1e-8)


def test_linear_flow_matches_the_nonlinear_propagation(op):
    # GIVEN a small perturbation of every kind WHEN flown 0.5 s by the DKE integrator and by
    # exp(A h) THEN they agree to the size of the second-order terms
    _ref, p = op
    P = pl.DkePlant(p)
    A, B = P.jacobians()
    h = 0.5
    z = np.zeros(pl.NZ)
    z[pl.IV : pl.IV + 3] = (0.05, -0.03, 0.02)
    z[pl.ITH : pl.ITH + 3] = np.radians((0.1, -0.2, 0.15))
    z[pl.IW : pl.IW + 3] = np.radians((0.05, 0.02, -0.04))
    z[pl.IS : pl.IS + 4] = (0.002, -0.001, 0.0005, 0.0)
    u = np.array([50.0, 5.0, -5.0, 3.0, -4.0, 2.0])
    base = P.propagate(np.zeros(pl.NZ), np.zeros(pl.NU), h)
    pert = P.propagate(z, u, h)
    n = A.shape[0]
    M = expm(np.block([[A, B], [np.zeros((pl.NU, n + pl.NU))]]) * h)
    lin = M[:n, :n] @ z + M[:n, n:] @ u
    d = pert - base
    for sl, tol in (
        (slice(pl.IV, pl.IV + 3), 2e-4),
        (slice(pl.ITH, pl.ITH + 3), 1e-6),
        (slice(pl.IW, pl.IW + 3), 1e-6),
        (slice(pl.IS, pl.IS + 16), 1e-5),
    ):
        np.testing.assert_allclose(d[sl], lin[sl], rtol=0.02, atol=tol)


def test_slosh_modes_are_the_pendulum_frequencies(op):
    # omega_k^2 = (lambda_k / R) a_x: the modes sit near sqrt(1.x / 0.7 * F / m)
    _ref, p = op
    A, _B = pl.DkePlant(p).jacobians()
    modes = pl.slosh_modes(A)
    assert modes
    a_x = p.thrust_N / p.mass_kg
    for m in modes:
        assert 0.5 * np.sqrt(a_x / 0.7) < m["frequency_radps"] < 3.0 * np.sqrt(a_x / 0.7)
        assert 0.0 < m["damping"] < 0.1
