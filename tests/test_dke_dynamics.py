"""DKE validation: rocket equation, torque-free rigid body, profile edges, mass properties.

Independent truths: Tsiolkovsky's delta-v Isp g0 ln(m0/m1); conservation of kinetic energy
and angular momentum of a torque-free rigid body; impulse of a piecewise-linear force;
parallel-axis sums done here with numpy.
"""

import math

import numpy as np
import pytest

from atlas_core import frames
from atlas_core.config import build
from atlas_core.vehicle import Vehicle
from atlas_dke.massprops import MassModel, cap_centroid_offset, cap_height, system_properties
from atlas_dke.dynamics import I_SLOSH, N_STATE
from atlas_dke.model import DkeModel
from atlas_dke.params import Params

G0 = frames.G0_MPS2
PERIOD = 125_000_000


def _params(**over):
    raw = {"gravity": {"model": "point_mass", "gravity_gradient_torque": False}, "slosh": {"enabled": False}}
    raw.update(over)
    return build(Params, raw, "p")


def _profile(m, t0_ns, T, mdot_per_tank, dur_ns=250_000_000, torque=(0.0, 0.0, 0.0)):
    m.add_profile(
        [t0_ns, t0_ns + dur_ns],
        [T, 0, 0],
        [T, 0, 0],
        list(torque),
        list(torque),
        [0, 0, 0],
        5,
        list(mdot_per_tank),
        list(mdot_per_tank),
    )


@pytest.mark.parametrize("method", ["rk4", "dp5"])
def test_constant_thrust_delta_v_matches_rocket_equation(method):
    # GIVEN three engines at full thrust, Isp 320 s, drawing equally from the four main tanks
    T, isp = 18000.0, 320.0
    mdot = T / (isp * G0)
    p = _params(integrator={"method": method, "max_step_s": 0.125})
    m = DkeModel(p, mission={"rate_frame": "inertial"})
    m0 = m.truth()["mass_kg"]
    dv = np.zeros(3)
    # WHEN burning 120 s with ACT-like 0.25 s profiles
    for i in range(1, 961):
        t = i * PERIOD
        if (t - PERIOD) % 250_000_000 == 0:
            _profile(m, t - PERIOD, T, [mdot / 4] * 4 + [0.0])
        assert m.propagate(t) is None
        dv += np.array(m.take_imu()[2])
    m1 = m.truth()["mass_kg"]
    # THEN mass and the integrated specific force follow the rocket equation
    assert m1 == pytest.approx(m0 - mdot * 120.0, rel=1e-12)
    expected = isp * G0 * math.log(m0 / m1)
    assert abs(dv[0] - expected) / expected < 1e-6
    assert abs(dv[1]) + abs(dv[2]) < 1e-9 * expected


@pytest.mark.parametrize("short", [0.0, 0.02])
def test_profile_edges_are_integrated_exactly(short):
    # GIVEN a lateral pulse with a ramp whose edges fall inside a DKE step (PWM-like), applied
    # through the CoM (torque about the origin c x F), so that the origin does not rotate
    p = _params(integrator={"max_step_s": 0.125, "short_piece_s": short})
    m = DkeModel(p, mission={"rate_frame": "inertial"})
    m.x[10:13] = [0.0, 0.0, 0.0]
    mass = m.truth()["mass_kg"]
    cx = m.ms.c_rigid_B[0]
    t = [0, 30_000_000, 31_000_000, 47_500_000, 52_500_000, 250_000_000]
    f0 = [0, 0, 0, 0, 220.0, 0, 0, 220.0, 0, 0, 220.0, 0, 0, 0, 0]
    f1 = [0, 0, 0, 0, 220.0, 0, 0, 220.0, 0, 0, 0.0, 0, 0, 0, 0]
    tq0 = [0.0] * 15
    tq1 = [0.0] * 15
    for k in range(5):
        tq0[3 * k + 2] = cx * f0[3 * k + 1]
        tq1[3 * k + 2] = cx * f1[3 * k + 1]
    m.add_profile(t, f0, f1, tq0, tq1, [0, 0, 0], 5, [0.0] * 25, [0.0] * 25)
    # WHEN propagated over one DKE step
    m.propagate(PERIOD)
    dv = np.array(m.take_imu()[2])
    # THEN the velocity increment is the exact impulse / mass: 220 N on [30, 47.5) ms plus a
    # linear ramp 220 -> 0 N over [47.5, 52.5) ms
    impulse = 220.0 * (0.0475 - 0.030) + 0.5 * 220.0 * 0.005
    assert dv[1] == pytest.approx(impulse / mass, rel=1e-9)


def test_torque_free_rigid_body_conserves_energy_and_momentum():
    # GIVEN an asymmetric body spinning about all axes, no torque, no propellant
    veh = Vehicle(
        dry_inertia_B_kgm2=(9000.0, 7000.0, 4000.0), main_propellant_kg=(0.0, 0.0, 0.0, 0.0), rcs_propellant_kg=0.0
    )
    w0 = np.array([0.05, 0.2, -0.1])
    m = DkeModel(_params(), vehicle=veh, mission={"rate_frame": "inertial"})
    x = m.x
    m = DkeModel(_params(), vehicle=veh, initial=(x[0:3], x[3:6], x[6:10], w0))
    J = np.array(m.ms.J_rigid).reshape(3, 3)

    def invariants():
        w = np.array(m.x[10:13])
        C = frames.dcm(np.array(m.x[6:10]))
        return 0.5 * w @ J @ w, C @ (J @ w)

    e0, H0 = invariants()
    # WHEN propagated 300 s at the default step
    for i in range(1, 2401):
        m.propagate(i * PERIOD)
    e1, H1 = invariants()
    # THEN kinetic energy, |H| and the inertial H are conserved
    assert abs(e1 - e0) / e0 < 1e-8
    assert abs(np.linalg.norm(H1) - np.linalg.norm(H0)) / np.linalg.norm(H0) < 1e-8
    assert np.linalg.norm(H1 - H0) / np.linalg.norm(H0) < 1e-7


def test_torque_about_com_from_offset_force():
    # GIVEN a force along x_B through the body origin, CoM offset laterally
    veh = Vehicle(dry_com_B_m=(1.4, 0.2, 0.0), main_propellant_kg=(0.0,) * 4, rcs_propellant_kg=0.0)
    m = DkeModel(_params(), vehicle=veh, mission={"rate_frame": "inertial"})
    x = m.x
    m = DkeModel(_params(), vehicle=veh, initial=(x[0:3], x[3:6], x[6:10], [0.0, 0.0, 0.0]))
    _profile(m, 0, 1000.0, [0.0] * 5)
    m.propagate(1_000_000)  # 1 ms: rate ~ alpha t
    J = np.array(m.ms.J_rigid).reshape(3, 3)
    # torque about the CoM: (r_ref - c) x F = (-1.4, -0.2, 0) x (1000, 0, 0) = (0, 0, 200)
    alpha = np.linalg.solve(J, [0.0, 0.0, 200.0])
    assert np.allclose(np.array(m.x[10:13]) / 1e-3, alpha, rtol=1e-6, atol=1e-12)


def test_mass_properties_against_numpy_sums():
    veh = Vehicle()
    mm = MassModel(veh, slosh_enabled=True)
    prop = [1150.0, 600.0, 300.0, 1000.0, 250.0]
    ms = mm.evaluate(prop)
    x = np.zeros(N_STATE)
    m, c, J = system_properties(ms, x, I_SLOSH)
    assert m == pytest.approx(veh.dry_mass_kg + sum(prop), rel=1e-12)
    # independent sum: dry + liquid centroids (cap) + RCS
    pts = [(veh.dry_mass_kg, np.array(veh.dry_com_B_m))]
    R = veh.main_tank_radius_m
    for k, mk in enumerate(prop[:4]):
        h = cap_height(mk / veh.propellant_density_kgpm3, R)
        pts.append((mk, np.array(veh.main_tank_positions_B_m[k]) - [cap_centroid_offset(h, R), 0, 0]))
    pts.append((prop[4], np.array(veh.rcs_tank_position_B_m)))
    M = sum(p[0] for p in pts)
    C = sum(p[0] * p[1] for p in pts) / M
    Jn = np.diag(veh.dry_inertia_B_kgm2).astype(float)
    for mk, pk in pts:
        d = pk - C
        Jn += mk * (d @ d * np.eye(3) - np.outer(d, d))
    assert np.allclose(c, C, atol=1e-12)
    assert np.allclose(J, Jn, rtol=1e-12, atol=1e-9)


def test_mass_properties_with_displaced_slosh_masses_against_numpy_sums():
    # GIVEN the mass properties of partly filled tanks, each slosh mass displaced laterally,
    # and 7 kg drawn (from the rigid part) since the evaluation
    veh = Vehicle()
    ms = MassModel(veh, slosh_enabled=True).evaluate([1150.0, 600.0, 300.0, 1000.0, 250.0])
    x = np.zeros(N_STATE)
    disp = [(0.05, -0.02), (-0.1, 0.03), (0.0, 0.2), (0.07, 0.07)]
    for k, (dy, dz) in enumerate(disp):
        x[I_SLOSH + 4 * k], x[I_SLOSH + 4 * k + 1] = dy, dz
    m_now = ms.m_total - 7.0
    # WHEN the truth's system properties are computed
    m, c, J = system_properties(ms, x, I_SLOSH, m_now)
    # THEN they equal an independent sum: the rigid part (its inertia about its CoM, without the
    # slosh masses' axial participation) plus each slosh mass as a point at its displaced position
    m1 = np.array(ms.slosh_m1)
    assert m1.min() > 0.0
    rest = np.array(ms.slosh_rest_B)
    c_r = np.array(ms.c_rigid_B)
    m_r = m_now - m1.sum()
    J_r = np.array(ms.J_rigid).reshape(3, 3).copy()
    for mk, p in zip(m1, rest):
        d = p - c_r
        J_r -= mk * np.array([[0, 0, 0], [0, d[2] ** 2, -d[1] * d[2]], [0, -d[1] * d[2], d[1] ** 2]])
    pts = [(mk, p + [0.0, dy, dz]) for mk, p, (dy, dz) in zip(m1, rest, disp)]
    M = m_r + m1.sum()
    C = (m_r * c_r + sum(mk * p for mk, p in pts)) / M
    Jn = J_r.copy()
    for mk, p in [(m_r, c_r)] + pts:
        d = p - C
        Jn += mk * (d @ d * np.eye(3) - np.outer(d, d))
    assert m == pytest.approx(m_now, rel=1e-14)
    assert np.allclose(c, C, atol=1e-12)
    assert np.allclose(J, Jn, rtol=1e-12, atol=1e-9)


def test_spherical_cap_geometry():
    R = 0.7
    V = 4 / 3 * math.pi * R**3
    assert cap_height(V / 2, R) == pytest.approx(R, rel=1e-12)
    assert cap_centroid_offset(R, R) == pytest.approx(3 * R / 8, rel=1e-12)  # hemisphere
    assert cap_centroid_offset(2 * R, R) == pytest.approx(0.0, abs=1e-15)
    h = 0.3
    assert cap_height(math.pi * h * h * (3 * R - h) / 3, R) == pytest.approx(h, rel=1e-12)


def test_depletion_is_located_exactly():
    # GIVEN 10 kg in one tank drawn at 3 kg/s
    p = _params()
    m = DkeModel(p, propellant_kg=[10.0, 500.0, 500.0, 500.0, 100.0], mission={"rate_frame": "inertial"})
    for i in range(1, 40):
        t = i * PERIOD
        if (t - PERIOD) % 250_000_000 == 0:
            _profile(m, t - PERIOD, 6000.0, [3.0, 1.0, 1.0, 1.0, 0.0])
        e = m.propagate(t)
        if e is not None:
            break
    # THEN it ends at 10/3 s with that tank empty
    assert e.kind == "propellant_depleted" and e.outcome == "propellant_depleted"
    assert e.t_ns == pytest.approx(10 / 3 * 1e9, abs=1)
    assert m.prop[0] == 0.0 and m.prop[1] == pytest.approx(500 - 10 / 3, rel=1e-12)


def _fly(short=0.0, max_step=0.125, t_end_s=30.0, slosh=True):
    from atlas_dke.bench import representative_profile

    p = build(
        Params,
        {
            "integrator": {"short_piece_s": short, "max_step_s": max_step},
            "slosh": {"enabled": slosh, "initial_displacement_m": [0.01, 0.0]},
        },
        "p",
    )
    m = DkeModel(p, site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0})
    rng = np.random.default_rng(5)
    n = int(t_end_s * 8)
    for i in range(1, n + 1):
        t = i * PERIOD
        if (t - PERIOD) % 250_000_000 == 0:
            m.add_profile(*representative_profile((t - PERIOD) // 250_000_000, rng))
        assert m.propagate(t) is None
    return m


@pytest.mark.parametrize(
    "short,tol",
    [
        # measured (30 s): split/Heun dr 1.1e-5 m, dv 5.9e-6 m/s, dq 8.7e-8, dw 6.1e-7 rad/s, ds 2.8e-5
        (0.02, (1e-4, 1e-4, 1e-6, 1e-5, 1e-4)),
    ],
)
def test_short_pieces_by_heun_agree_with_split_rk4(short, tol):
    # GIVEN 30 s of a PWM-like profile (3-6 RCS pulses and a throttle ramp per 0.25 s cycle);
    # reference: split at every edge, RK4, 1/64 s sub-steps
    ref = _fly(0.0, max_step=1 / 64)
    m = _fly(short)
    dr = np.linalg.norm(np.array(m.x[0:3]) - ref.x[0:3])
    dv = np.linalg.norm(np.array(m.x[3:6]) - ref.x[3:6])
    dq = np.linalg.norm(np.array(m.x[6:10]) - ref.x[6:10])
    dw = np.linalg.norm(np.array(m.x[10:13]) - ref.x[10:13])
    ds = max(abs(a - b) for a, b in zip(m.x[13:29], ref.x[13:29]))
    assert m.prop == pytest.approx(ref.prop, rel=1e-12)
    assert dr < tol[0] and dv < tol[1]  # [m], [m/s]
    assert dq < tol[2] and dw < tol[3]  # [-], [rad/s]
    assert ds < tol[4]  # slosh displacement/velocity [m, m/s]


def test_gravity_gradient_torque_matches_analytic():
    # GIVEN a body at rest, pitched 30 deg from the local vertical, no actuator torque
    veh = Vehicle(
        dry_com_B_m=(0.0, 0.0, 0.0),
        dry_inertia_B_kgm2=(9000.0, 7000.0, 4000.0),
        main_propellant_kg=(0.0,) * 4,
        rcs_propellant_kg=0.0,
    )
    p = build(
        Params, {"gravity": {"model": "point_mass", "gravity_gradient_torque": True}, "slosh": {"enabled": False}}, "p"
    )
    a = math.radians(30.0)
    q = np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])  # about z_B = z_I
    r = np.array([frames.R_MOON_MEAN_M + 1e4, 0.0, 0.0])
    m = DkeModel(p, vehicle=veh, initial=(r, [0.0, 1600.0, 0.0], q, [0.0, 0.0, 0.0]))
    d = m.rhs(0.0, m.x)
    # THEN omega' = J^-1 3 mu / r^3 (n x J n), n the unit position in B (Hughes 1986, eq. 8.29)
    J = np.diag([9000.0, 7000.0, 4000.0])
    n_B = frames.dcm(q).T @ (r / np.linalg.norm(r))
    tau = 3 * frames.MU_MOON_M3PS2 / np.linalg.norm(r) ** 3 * np.cross(n_B, J @ n_B)
    assert np.allclose(d[10:13], np.linalg.solve(J, tau), rtol=1e-12, atol=1e-18)
    assert abs(tau[2]) > 0
