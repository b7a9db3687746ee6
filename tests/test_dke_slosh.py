"""DKE validation: slosh pendulum frequency, damping, coupling and the slosh-limit event.

Independent truths: omega = sqrt(a / L) of a pendulum of length L = R / lambda under a
constant specific force a (NASA SP-106); the logarithmic decrement of a damped oscillator;
momentum exchange with the rigid body (total lateral momentum conserved).
"""

import math

import numpy as np
import pytest

from atlas_core.config import build
from atlas_core.vehicle import Vehicle
from atlas_dke.model import DkeModel
from atlas_dke.params import Params

PERIOD = 62_500_000


def _run(veh, zeta, y0, T, t_end_s, limit=0.35):
    p = build(
        Params,
        {
            "gravity": {"model": "point_mass", "gravity_gradient_torque": False},
            "slosh": {
                "enabled": True,
                "damping_ratio": zeta,
                "initial_displacement_m": [y0, 0.0],
                "amplitude_max_m": limit,
            },
            "integrator": {"max_step_s": 0.0625},
        },
        "p",
    )
    m = DkeModel(p, vehicle=veh, mission={"rate_frame": "inertial"})
    m.x[10:13] = [0.0, 0.0, 0.0]
    ys, ts = [], []
    n = int(t_end_s * 1e9 / PERIOD)
    ev = None
    for i in range(1, n + 1):
        t = i * PERIOD
        if (t - PERIOD) % 250_000_000 == 0:
            m.add_profile(
                [t - PERIOD, t - PERIOD + 250_000_000],
                [T, 0, 0],
                [T, 0, 0],
                [0, 0, 0],
                [0, 0, 0],
                [0, 0, 0],
                5,
                [0.0] * 5,
                [0.0] * 5,
            )
        ev = m.propagate(t)
        ys.append(m.x[13])
        ts.append(m.t_ns * 1e-9)
        if ev is not None:
            break
    return m, np.array(ts), np.array(ys), ev


def _crossings(ts, ys):
    out = []
    for i in range(1, len(ys)):
        if ys[i - 1] < 0.0 <= ys[i]:
            out.append(ts[i - 1] + (ts[i] - ts[i - 1]) * (-ys[i - 1]) / (ys[i] - ys[i - 1]))
    return np.array(out)


HALF_TANK_KG = 0.5 * 4.0 / 3.0 * math.pi * 0.7**3 * 1150.0  # h/D = 0.5


def _heavy_vehicle():
    # a very heavy, stiff dry vehicle: the tanks are (nearly) held, the modes uncoupled
    return Vehicle(dry_mass_kg=5e7, dry_inertia_B_kgm2=(1e11, 1e11, 1e11), main_propellant_kg=(HALF_TANK_KG,) * 4)


def test_pendulum_frequency_under_constant_acceleration():
    veh = _heavy_vehicle()
    T = 5e7 * 2.0  # about 2 m/s^2 of thrust acceleration
    m, ts, ys, _ = _run(veh, 0.0, 0.01, T, 60.0)
    mass = m.truth()["mass_kg"]
    a = T / mass
    R = veh.main_tank_radius_m
    lam = 1.560  # REFERENCE.md, sphere at h/D = 0.5
    L = R / lam
    omega_expected = math.sqrt(a / L)
    zc = _crossings(ts, ys)
    omega = 2 * math.pi * (len(zc) - 1) / (zc[-1] - zc[0])
    assert abs(omega - omega_expected) / omega_expected < 0.01


def test_damping_ratio_from_log_decrement():
    veh = _heavy_vehicle()
    zeta = 0.02
    m, ts, ys, _ = _run(veh, zeta, 0.01, 5e7 * 2.0, 40.0)
    # peaks of y
    peaks = [ys[i] for i in range(1, len(ys) - 1) if ys[i] > ys[i - 1] and ys[i] > ys[i + 1]]
    d = math.log(peaks[0] / peaks[-1]) / (len(peaks) - 1)
    zeta_meas = d / math.sqrt(4 * math.pi**2 + d * d)
    assert zeta_meas == pytest.approx(zeta, rel=0.05)


def test_coupled_modes_exchange_lateral_momentum_with_the_body():
    # GIVEN the nominal vehicle, thrust, and one slosh mode displaced: the rigid body must react
    veh = Vehicle()
    p = build(
        Params,
        {
            "gravity": {"model": "point_mass", "gravity_gradient_torque": False},
            "slosh": {"damping_ratio": 0.0, "initial_displacement_m": [0.05, 0.0]},
        },
        "p",
    )
    m = DkeModel(p, vehicle=veh, mission={"rate_frame": "inertial"})
    m.x[10:13] = [0.0, 0.0, 0.0]
    m.add_profile(
        [0, 250_000_000], [18000.0, 0, 0], [18000.0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], 5, [0.0] * 5, [0.0] * 5
    )
    m.propagate(125_000_000)
    # THEN the body picks up a lateral (y) acceleration and a rate about z
    f = m.truth()["specific_force_b_mps2"]
    assert abs(f[1]) > 1e-4
    assert abs(m.x[12]) > 1e-6


def test_slosh_limit_event_located_at_the_limit():
    veh = Vehicle(main_propellant_kg=(575.0,) * 4)
    # a lateral force accelerates the tanks: the modes lag and grow past a small limit
    p = build(
        Params,
        {
            "gravity": {"model": "point_mass", "gravity_gradient_torque": False},
            "slosh": {"damping_ratio": 0.0, "amplitude_max_m": 0.02},
        },
        "p",
    )
    m = DkeModel(p, vehicle=veh, mission={"rate_frame": "inertial"})
    m.x[10:13] = [0.0, 0.0, 0.0]
    ev = None
    for i in range(1, 200):
        t = i * 125_000_000
        if (t - 125_000_000) % 250_000_000 == 0:
            m.add_profile(
                [t - 125_000_000, t + 125_000_000],
                [18000.0, 2000.0, 0],
                [18000.0, 2000.0, 0],
                [0, 0, 0],
                [0, 0, 0],
                [0, 0, 0],
                5,
                [0.0] * 5,
                [0.0] * 5,
            )
        ev = m.propagate(t)
        if ev is not None:
            break
    assert ev is not None and ev.kind == "slosh_limit" and ev.outcome == "slosh_limit"
    amp = max(math.hypot(m.x[13 + 4 * k], m.x[14 + 4 * k]) for k in range(4))
    assert amp == pytest.approx(0.02, rel=1e-6)
