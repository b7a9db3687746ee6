"""atlas_gnc guidance laws against independent truth (double integrator, kinematics)."""

import math

import numpy as np
import pytest

from atlas_gnc import guidance as gd


@pytest.mark.parametrize("kr", [6.0, 12.0])
def test_polynomial_law_reaches_target_on_double_integrator(kr):
    # GIVEN a double integrator in uniform gravity, flown closed loop with the law
    g = np.array([0.0, 0.0, -1.62])
    r, v = np.array([-2000.0, 300.0, 1500.0]), np.array([60.0, -5.0, -20.0])
    rf, vf, af = np.array([0.0, 0.0, 30.0]), np.array([0.0, 0.0, -1.0]), np.zeros(3)
    T, dt = 90.0, 0.01
    t = 0.0
    # WHEN it runs until the time to go is one step
    aT = np.zeros(3)
    while T - t > dt:
        gd.polynomial_accel(r, v, rf, vf, af, g, T - t, kr, aT)
        a = aT + g
        r, v = r + v * dt + 0.5 * a * dt * dt, v + a * dt
        t += dt
    # THEN it arrives at rf with vf (errors of one step of the law)
    assert np.allclose(r, rf, atol=0.05)
    assert np.allclose(v, vf, atol=0.05)


def test_polyplan_meets_boundary_conditions():
    r0, v0 = np.array([-5000.0, 100.0, 3000.0]), np.array([80.0, -2.0, -30.0])
    rf, vf, af = np.array([10.0, -20.0, 31.5]), np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 0.1])
    p = gd.PolyPlan(100.0, 150.0, r0, v0, rf, vf, af)
    r, v, a = p.at(100.0)
    assert np.allclose(r, r0) and np.allclose(v, v0)
    r, v, a = p.at(250.0)
    assert np.allclose(r, rf, atol=1e-6) and np.allclose(v, vf, atol=1e-9) and np.allclose(a, af, atol=1e-9)
    # the velocity is the derivative of the position (central difference)
    h = 1e-3
    rp, _, _ = p.at(170.0 + h)
    rm, _, _ = p.at(170.0 - h)
    _, vm, _ = p.at(170.0)
    assert np.allclose((rp - rm) / (2 * h), vm, atol=1e-5)


def test_apollo_law_is_the_quartic_reference():
    # the closed-loop Apollo law at t0 equals the initial acceleration of the quartic plan
    g = np.array([0.0, 0.0, -1.62])
    r0, v0 = np.array([-3000.0, 50.0, 2000.0]), np.array([70.0, 0.0, -25.0])
    rf, vf, af = np.array([0.0, 0.0, 30.0]), np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 0.0])
    p = gd.PolyPlan(0.0, 120.0, r0, v0, rf, vf, af)
    _, _, a0 = p.at(0.0)
    # with kr = 12 the law's af is the terminal thrust acceleration (af_total - g)
    aT = np.zeros(3)
    gd.polynomial_accel(r0, v0, rf, vf, af - g, g, 120.0, 12.0, aT)
    assert np.allclose(aT + g, a0, atol=1e-9)


def test_choose_duration_respects_limits():
    g = np.array([0.0, 0.0, -1.62])
    p = gd.choose_duration(
        0.0,
        np.array([-5000.0, 0.0, 3000.0]),
        np.array([70.0, 0.0, -30.0]),
        np.array([0.0, 0.0, 31.5]),
        np.array([0.0, 0.0, -1.0]),
        np.zeros(3),
        g,
        5000.0,
        6000.0,
        11000.0,
        math.radians(45.0),
    )
    ok, tilt, Fmax = gd.plan_ok(p, g, 5000.0, 6000.0, 11000.0, math.radians(45.0))
    assert ok and tilt <= math.radians(45.0) and Fmax <= 11000.0


def test_curvilinear_frame_is_orthonormal_and_angle_right():
    R = 1737.4e3
    r = (R + 30e3) * np.array([1.0, 0.0, 0.0])
    th = math.radians(20.0)
    rT = R * np.array([math.cos(th), math.sin(th), 0.0])
    E = np.zeros((3, 3))
    ang = gd.curvilinear_frame(r, rT, E)
    e_dr, e_cr, e_up = E
    M = np.column_stack([e_dr, e_cr, e_up])
    assert np.allclose(M.T @ M, np.eye(3), atol=1e-12)
    assert abs(ang - th) < 1e-12
    assert np.allclose(e_dr, [0.0, 1.0, 0.0], atol=1e-12)


def test_braking_guidance_reaches_high_gate_on_point_mass():
    # GIVEN a 3-DoF point mass about a spherical Moon, 18 kN, Isp 320 s, from periselene
    mu, R = 4902.800066e9, 1737.4e3
    rp, ra = R + 30e3, R + 100e3
    vp = math.sqrt(mu * (2 / rp - 2 / (rp + ra)))
    r, v = np.array([rp, 0.0, 0.0]), np.array([0.0, vp, 0.0])
    th = math.radians(22.0)
    rT = R * np.array([math.cos(th), math.sin(th), 0.0])
    gate = (6000.0, 3300.0, 70.0, -30.0)
    m, dt, t = 8900.0, 0.5, 0.0
    aT, E = np.zeros(3), np.zeros((3, 3))
    # WHEN braking guidance flies it (fixed-thrust E-guidance, saturated)
    while True:
        a_max = 17460.0 / m
        T = gd.braking_accel(r, v, rT, *gate, R, mu, a_max, E, aT)
        if T < 6.0 or t > 1500.0:
            break
        assert np.linalg.norm(aT) <= a_max * (1 + 1e-9)
        g = -mu * r / np.linalg.norm(r) ** 3
        v = v + (aT + g) * dt
        r = r + v * dt
        m -= np.linalg.norm(aT) * m / (320.0 * 9.80665) * dt
        t += dt
    # THEN it arrives near the gate: altitude, ground distance, speeds
    up = r / np.linalg.norm(r)
    h = np.linalg.norm(r) - R
    dist = R * math.acos(float(up @ rT) / R)
    vz = float(v @ up)
    vh = float(np.linalg.norm(v - vz * up))
    assert abs(h - gate[1]) < 400.0
    assert abs(dist - gate[0]) < 1000.0
    assert abs(vz - gate[3]) < 8.0 and abs(vh - gate[2]) < 15.0
    assert 500.0 < t < 900.0
