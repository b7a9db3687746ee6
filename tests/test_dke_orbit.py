"""DKE validation: Keplerian 100 x 30 km orbit, engines off, point-mass gravity.

Independent truth: the Kepler period 2 pi sqrt(a^3 / mu) and the conservation of the
specific energy and angular momentum.
"""

import math

import numpy as np
import pytest

from atlas_core import frames
from atlas_core.config import build
from atlas_dke.model import DkeModel
from atlas_dke.params import Params

MU = frames.MU_MOON_M3PS2
STEP_NS = 125_000_000  # the default DKE period


def _model(**over):
    raw = {"gravity": {"model": "point_mass", "gravity_gradient_torque": False}, "slosh": {"enabled": False}}
    raw.update(over)
    return DkeModel(build(Params, raw, "p"), site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0})


def _energy_h(m):
    r, v = m.com_state()
    return 0.5 * v @ v - MU / np.linalg.norm(r), np.linalg.norm(np.cross(r, v))


@pytest.fixture(scope="module")
def one_orbit():
    # GIVEN the nominal descent orbit at periselene, no thrust
    m = _model()
    ev0 = _energy_h(m)
    rp = frames.R_MOON_MEAN_M + 30000.0
    ra = frames.R_MOON_MEAN_M + 100000.0
    a = 0.5 * (rp + ra)
    T_kepler = 2.0 * math.pi * math.sqrt(a**3 / MU)
    # WHEN propagated at the default step until the radial velocity turns positive again

    def rv(x):
        return x[0] * x[3] + x[1] * x[4] + x[2] * x[5]

    t_ns = 0
    while True:
        t_ns += STEP_NS
        prev_x, prev_t = list(m.x), m.t_ns
        m.propagate(t_ns)
        if t_ns > 0.9 * T_kepler * 1e9 and rv(prev_x) < 0.0 <= rv(m.x):
            break
    ev1 = _energy_h(m)
    # locate the periselene passage inside the step by bisection on re-integrated partial steps
    lo, hi = 0.0, STEP_NS * 1e-9
    t0 = prev_t * 1e-9
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        xm = m.step(t0, prev_x, mid)
        if rv(xm) < 0.0:
            lo = mid
        else:
            hi = mid
    return ev0, ev1, t0 + hi, T_kepler


def test_period_matches_kepler(one_orbit):
    x0, x1, T, T_kepler = one_orbit
    assert abs(T_kepler - 6866.0) < 1.0  # REFERENCE.md: 6866 s
    assert abs(T - T_kepler) / T_kepler < 1e-6


def test_energy_and_angular_momentum_conserved(one_orbit):
    (e0, h0), (e1, h1), T, _ = one_orbit
    assert abs(e1 - e0) / abs(e0) < 1e-9
    assert abs(h1 - h0) / h0 < 1e-9


def _kepler(r0, v0, t):
    """Independent two-body propagation (universal variables are not needed: elliptic orbit)."""
    r0 = np.asarray(r0, float)
    v0 = np.asarray(v0, float)
    r = np.linalg.norm(r0)
    E = 0.5 * v0 @ v0 - MU / r
    a = -MU / (2 * E)
    h = np.cross(r0, v0)
    evec = np.cross(v0, h) / MU - r0 / r
    e = np.linalg.norm(evec)
    p_hat = evec / e
    q_hat = np.cross(h / np.linalg.norm(h), p_hat)
    nu0 = math.atan2(r0 @ q_hat, r0 @ p_hat)
    E0 = 2 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(nu0 / 2))
    M0 = E0 - e * math.sin(E0)
    n = math.sqrt(MU / a**3)
    M = M0 + n * t
    Ek = M
    for _ in range(50):
        Ek -= (Ek - e * math.sin(Ek) - M) / (1 - e * math.cos(Ek))
    x = a * (math.cos(Ek) - e)
    y = a * math.sqrt(1 - e * e) * math.sin(Ek)
    return x * p_hat + y * q_hat


@pytest.mark.parametrize("method,order,h_s", [("rk4", 4, 2), ("dp5", 5, 40)])
def test_integrator_convergence_order(method, order, h_s):
    # GIVEN the orbit propagated 2000 s at steps h and h/2 WHEN compared with Kepler
    errs = []
    for h_ns in (h_s * 10**9, h_s * 10**9 // 2):
        m = _model(integrator={"method": method, "max_step_s": h_ns * 1e-9})
        x0 = list(np.concatenate(m.com_state()))
        t = 0
        while t < 2000 * 10**9:
            t += h_ns
            m.propagate(t)
        errs.append(np.linalg.norm(m.com_state()[0] - _kepler(x0[0:3], x0[3:6], 2000.0)))
    # THEN the global error falls as h^order
    ratio = errs[0] / errs[1]
    assert 2**order * 0.7 < ratio < 2**order * 1.4, (errs, ratio)


def test_dp5_more_accurate_than_rk4():
    out = {}
    for method in ("rk4", "dp5"):
        m = _model(integrator={"method": method, "max_step_s": 20.0})
        x0 = list(np.concatenate(m.com_state()))
        t = 0
        while t < 3000 * 10**9:
            t += 20_000_000_000
            m.propagate(t)
        out[method] = np.linalg.norm(m.com_state()[0] - _kepler(x0[0:3], x0[3:6], 3000.0))
    assert out["dp5"] < 0.2 * out["rk4"], out
