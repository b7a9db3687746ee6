"""DKE validation: J2 nodal precession and the spherical-harmonic field.

Independent truths: the secular J2 nodal rate -3/2 n J2 (R/p)^2 cos i (Vallado 2013, eq. 9-41),
the analytic J2 acceleration, and a finite-difference gradient of the potential written
with scipy's associated Legendre functions.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import lpmv

from atlas_core import frames
from atlas_core.config import build
from atlas_dke import gravity
from atlas_dke.model import DkeModel
from atlas_dke.params import Params

MU = frames.MU_MOON_M3PS2
R = frames.R_MOON_REF_M


def test_table_degree2_matches_reference():
    t = gravity.load_table()
    assert t.degree == 20
    assert t.radius_m == 1738000.0
    assert t.C[2][0] == pytest.approx(-9.08843e-5, rel=1e-5)
    assert -math.sqrt(5) * t.C[2][0] == pytest.approx(frames.J2_MOON, rel=1e-4)
    assert t.C[2][2] == pytest.approx(3.46731e-5, rel=1e-5)


def _zonal2_only(t):
    C = [[0.0] * (n + 1) for n in range(3)]
    S = [[0.0] * (n + 1) for n in range(3)]
    C[0][0] = 1.0
    C[2][0] = t.C[2][0]
    return dataclasses.replace(t, degree=2, C=C, S=S)


@pytest.mark.parametrize("p", [(1.2e6, -0.9e6, 0.8e6), (0.0, 0.0, 1.8e6), (1.77e6, 1e3, -2e5), (3e5, 1.7e6, 1e4)])
def test_sh_degree2_zonal_reproduces_j2(p):
    t = gravity.load_table(degree=2)
    f = gravity.SphericalHarmonicField(_zonal2_only(t))
    a = np.array(f.perturbation_M(*p))
    b = np.array(gravity.j2_perturbation(*p, j2=-math.sqrt(5) * t.C[2][0], radius_m=t.radius_m))
    assert np.linalg.norm(a - b) <= 1e-12 * np.linalg.norm(b)


def _potential(t, degree, x, y, z):
    """Independent potential (degrees 2..N) with scipy Legendre functions (Condon-Shortley phase removed)."""
    r = math.sqrt(x * x + y * y + z * z)
    sphi = z / r
    lam = math.atan2(y, x)
    U = 0.0
    for n in range(2, degree + 1):
        for m in range(n + 1):
            N = math.sqrt((1 if m == 0 else 2) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))
            P = (-1) ** m * lpmv(m, n, sphi)
            U += (t.radius_m / r) ** n * N * P * (t.C[n][m] * math.cos(m * lam) + t.S[n][m] * math.sin(m * lam))
    return MU / r * U


@pytest.mark.parametrize("degree", [2, 8, 20])
@pytest.mark.parametrize("p", [(1.2e6, -0.9e6, 0.8e6), (1.5e5, 1.75e6, -3e5)])
def test_sh_acceleration_is_potential_gradient(degree, p):
    t = gravity.load_table(degree=degree)
    f = gravity.SphericalHarmonicField(t)
    a = np.array(f.perturbation_M(*p))
    h = 2.0
    g = np.zeros(3)
    for i in range(3):
        dp = np.zeros(3)
        dp[i] = h
        g[i] = (_potential(t, degree, *(np.array(p) + dp)) - _potential(t, degree, *(np.array(p) - dp))) / (2 * h)
    assert np.linalg.norm(a - g) < 1e-6 * np.linalg.norm(a)


def test_sh_rotates_with_the_moon():
    f = gravity.SphericalHarmonicField(gravity.load_table(degree=8))
    t = 0.25 * 2 * math.pi / frames.OMEGA_MOON_RADPS  # a quarter turn
    # a point fixed in M at (r, 0, z) is at (0, r, z) in I after a quarter turn
    aM = np.array(f.perturbation_M(1.8e6, 0.0, 2e5))
    aI = np.array(f.perturbation_I(t, 0.0, 1.8e6, 2e5))
    assert np.allclose(aI, [-aM[1], aM[0], aM[2]], rtol=1e-9, atol=1e-15)


def _node(r, v):
    h = np.cross(r, v)
    return math.atan2(h[0], -h[1])


@pytest.mark.slow
def test_j2_nodal_precession_matches_secular_rate():
    # GIVEN a 100 km circular orbit inclined 60 deg, J2 only
    a = R + 100e3
    inc = math.radians(60.0)
    vc = math.sqrt(MU / a)
    r0 = np.array([a, 0.0, 0.0])
    v0 = vc * np.array([0.0, math.cos(inc), math.sin(inc)])
    p = build(
        Params,
        {
            "gravity": {"model": "j2", "gravity_gradient_torque": False},
            "slosh": {"enabled": False},
            "integrator": {"max_step_s": 1.0},
        },
        "p",
    )
    m = DkeModel(p, initial=(r0, v0, [1.0, 0, 0, 0], [0.0, 0, 0]))
    # WHEN propagated over three nodal periods, sampling the node at each ascending-node crossing
    nodes = []
    t_ns = 0
    z_prev = m.com_state()[0][2]
    while len(nodes) < 4:
        t_ns += 1_000_000_000
        m.propagate(t_ns)
        r, v = m.com_state()
        if z_prev < 0.0 <= r[2]:
            nodes.append((t_ns * 1e-9, _node(r, v)))
        z_prev = r[2]
    nodes.insert(0, (0.0, _node(r0, v0)))
    rate = (nodes[-1][1] - nodes[0][1]) / (nodes[-1][0] - nodes[0][0])
    n = math.sqrt(MU / a**3)
    expected = -1.5 * n * frames.J2_MOON * (R / a) ** 2 * math.cos(inc)
    # THEN the measured secular rate matches the analytic one (first order in J2)
    assert rate == pytest.approx(expected, rel=0.005)  # measured 8e-4 (first-order theory)
