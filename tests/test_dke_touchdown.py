"""DKE validation: touchdown of a dropped lander at the analytic time; outcome classification.

Independent truth: the radial free-fall time in a point-mass field from rest,
t = sqrt(r0^3 / (2 mu)) (sqrt(x (1 - x)) + acos(sqrt(x))), x = r1 / r0, with r1 the radius of
the body origin when the lowest foot reaches the terrain (from the leg geometry).
"""

import math

import numpy as np
import pytest

from atlas_core import frames
from atlas_core.config import build
from atlas_core.vehicle import Vehicle
from atlas_dke.model import DkeModel
from atlas_dke.params import Params

MU = frames.MU_MOON_M3PS2
RT = frames.R_MOON_MEAN_M


def _params(**over):
    raw = {"gravity": {"model": "point_mass", "gravity_gradient_torque": False}, "slosh": {"enabled": False}}
    raw.update(over)
    return build(Params, raw, "p")


def _drop(height_m, step_ns=125_000_000, v0=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), **kw):
    veh = Vehicle()
    r1 = 1.5 + math.sqrt(RT**2 - 2.5**2)  # feet at x_B = -1.5, 2.5 m off the axis
    r0 = r1 + height_m
    m = DkeModel(
        _params(**kw),
        vehicle=veh,
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
        initial=([r0, 0.0, 0.0], list(v0), list(q), list(w)),
    )
    t = 0
    ev = None
    while ev is None and t < 10**12:
        t += step_ns
        ev = m.propagate(t)
    return m, ev, r0, r1


@pytest.mark.parametrize("method", ["rk4", "dp5"])
@pytest.mark.parametrize("step_ns", [125_000_000, 62_500_000])
def test_drop_touches_down_at_analytic_time(method, step_ns):
    m, ev, r0, r1 = _drop(100.0, step_ns, integrator={"method": method})
    # the CoM (c_x above the origin, on the radial line) falls freely from rest
    c = m.ms.c_rigid_B[0]
    r0, r1 = r0 + c, r1 + c
    x = r1 / r0
    t_exact = math.sqrt(r0**3 / (2 * MU)) * (math.sqrt(x * (1 - x)) + math.acos(math.sqrt(x)))
    assert ev.kind == "touchdown"
    assert abs(ev.t_ns * 1e-9 - t_exact) < 1e-3
    assert abs(ev.t_ns * 1e-9 - t_exact) < 1e-6  # achieved: root finding to 1 ns
    v_exact = math.sqrt(2 * MU * (1 / r1 - 1 / r0))
    # (v_vertical is along the site's up axis; the lander, at rest in I, is ~50 m west of the site
    # at touchdown, so the surface's rotation velocity adds omega r theta = 1.4e-4 m/s along it)
    assert ev.detail["v_vertical_mps"] == pytest.approx(-v_exact, abs=2e-4)
    # the truth holds the event state: lowest foot on the terrain
    assert m.truth()["altitude_m"] == pytest.approx(r1 - c - RT, abs=1e-5)
    assert ev.outcome == "crashed"  # ~18 m/s down: the gear fails


def test_soft_touchdown_is_landed():
    # at rest in I the surface moves under the lander at the Moon's rotation speed: 4.6 m/s
    # east, so give it that velocity to be at rest relative to the surface
    m, ev, r0, r1 = _drop(0.2, v0=(-0.8, frames.OMEGA_MOON_RADPS * (RT + 2.0), 0.0))
    assert ev.outcome == "landed", ev.detail
    assert ev.detail["v_horizontal_mps"] < 0.01
    assert ev.detail["tilt_deg"] < 1e-3  # the Moon turns 1e-4 deg meanwhile
    for k in ("t_s", "v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps", "r_BL_L_m", "outcome"):
        assert k in ev.detail


def test_fast_horizontal_touchdown_tips_over():
    # 1 m/s down, ~7.6 m/s across the surface (3 m/s plus the surface's 4.6 m/s the other way)
    _, ev, _, _ = _drop(0.2, v0=(-0.8, 3.0 + 2 * frames.OMEGA_MOON_RADPS * RT, 0.0))
    assert ev.outcome == "tipped", ev.detail


def test_classification_rules():
    from atlas_dke.events import classify
    from atlas_dke.params import TouchdownParams

    lim = TouchdownParams()
    assert classify(-1.0, 0.2, 2.0, 1.0, lim, False) == "landed"
    assert classify(-3.0, 0.2, 2.0, 1.0, lim, True) == "crashed"
    assert classify(-1.0, 2.0, 2.0, 1.0, lim, True) == "tipped"
    assert classify(-1.0, 0.7, 2.0, 1.0, lim, False) == "crashed"


def test_large_tilt_tips_over():
    # tilted 45 deg about z_B (beyond the static tip angle atan(2.5 / ~2.9) ~ 40 deg)
    a = math.radians(45.0)
    q = (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))
    _, ev, _, _ = _drop(0.2, q=q, v0=(-0.5, frames.OMEGA_MOON_RADPS * RT, 0.0))
    assert ev.outcome == "tipped"
    assert ev.detail["tilt_deg"] == pytest.approx(45.0, abs=0.01)


def test_tilted_slow_touchdown_outside_limits_is_crashed():
    a = math.radians(10.0)
    q = (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))
    _, ev, _, _ = _drop(1.0, q=q, v0=(-0.5, frames.OMEGA_MOON_RADPS * RT, 0.0))
    assert ev.outcome == "crashed"


def test_height_map_raises_the_terrain(tmp_path):
    # GIVEN a 20 m plateau around the site
    e = np.linspace(-1000, 1000, 21)
    n = np.linspace(-1000, 1000, 21)
    f = tmp_path / "map.npz"
    np.savez(f, east_m=e, north_m=n, height_m=np.full((21, 21), 20.0))
    m, ev, r0, r1 = _drop(100.0, terrain={"height_map_file": str(f)})
    # THEN the feet touch 20 m higher: after falling ~80 m
    c = m.ms.c_rigid_B[0]
    x = (r1 + c + 20.0) / (r0 + c)
    r0 = r0 + c
    t_exact = math.sqrt(r0**3 / (2 * MU)) * (math.sqrt(x * (1 - x)) + math.acos(math.sqrt(x)))
    assert abs(ev.t_ns * 1e-9 - t_exact) < 1e-3
