"""RCS geometry: rank of the force/torque matrix, pure-force and pure-torque combinations.

Truth: a linear programme (scipy linprog) for non-negative thrusts giving exactly one
unit force or torque about the CoM, for CoM positions across the vehicle's range, and
the hand-derived combinations of the module docstring.
"""

import numpy as np
import pytest
from scipy.optimize import linprog

from atlas_core.rcs_geometry import N_THRUSTERS, force_torque_matrix, nominal_matrix, thruster_layout

AXES = [(i, s) for i in range(6) for s in (1.0, -1.0)]


def test_layout_shapes_units_and_radius():
    r, d = thruster_layout()
    assert r.shape == (N_THRUSTERS, 3) and d.shape == (N_THRUSTERS, 3)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.allclose(np.hypot(r[:, 1], r[:, 2]), 2.0)
    assert set(np.round(r[:, 0], 6)) == {0.3, 2.5}


@pytest.mark.parametrize("x_com", [0.0, 1.2, 1.35, 1.5])
def test_force_torque_matrix_has_rank_6(x_com):
    B = nominal_matrix((x_com, 0.0, 0.0))
    assert B.shape == (6, 24)
    assert np.linalg.matrix_rank(B) == 6
    s = np.linalg.svd(B, compute_uv=False)
    assert s[-1] > 0.5  # well conditioned, not just numerically full rank


def test_matrix_columns_are_force_and_moment_about_the_point():
    r, d = thruster_layout()
    ref = np.array([1.3, 0.1, -0.2])
    B = force_torque_matrix(r, d, ref)
    for i in range(24):
        assert np.allclose(B[:3, i], d[i])
        assert np.allclose(B[3:, i], np.cross(r[i] - ref, d[i]))


@pytest.mark.parametrize("x_com", [1.2, 1.35, 1.5])
@pytest.mark.parametrize("axis,sign", AXES)
def test_pure_force_and_pure_torque_with_non_negative_thrusts(x_com, axis, sign):
    # GIVEN the matrix about the CoM, WHEN asking for a unit force/torque on one axis only
    B = nominal_matrix((x_com, 0.0, 0.0))
    target = np.zeros(6)
    target[axis] = sign
    res = linprog(np.ones(24), A_eq=B, b_eq=target, bounds=[(0, None)] * 24, method="highs")
    # THEN a non-negative combination exists and gives exactly that (nothing on the other axes)
    assert res.status == 0
    assert np.allclose(B @ res.x, target, atol=1e-9)


def test_documented_combinations():
    B0 = nominal_matrix((1.35, 0.0, 0.0))
    u = np.zeros(24)
    u[[2, 5, 8, 11]] = 1.0  # lower axials: pure +x
    assert np.allclose(B0 @ u, [4, 0, 0, 0, 0, 0])
    u = np.zeros(24)
    u[[14, 17, 20, 23]] = 1.0  # upper axials: pure -x
    assert np.allclose(B0 @ u, [-4, 0, 0, 0, 0, 0])
    u = np.zeros(24)
    u[[0, 3, 6, 9]] = 1.0  # +e_t at the 4 lower clusters: pure roll
    assert np.allclose(B0 @ u, [0, 0, 0, 8, 0, 0])
    u = np.zeros(24)
    u[[8, 14]] = 1.0  # lower axial at -y, upper axial at +y: pure +z torque
    assert np.allclose(B0 @ u, [0, 0, 0, 0, 0, 4])
    # pure +y force about the CoM: -e_t at +z and +e_t at -z clusters, both heights,
    # weighted so that the moments about the CoM cancel
    x_lo, x_hi, x_c = 0.3, 2.5, 1.35
    w_lo, w_hi = (x_hi - x_c), (x_c - x_lo)
    u = np.zeros(24)
    u[[4, 9]] = w_lo  # clusters 1 (+z) and 3 (-z), lower
    u[[16, 21]] = w_hi  # clusters 5 and 7, upper
    assert np.allclose(B0 @ u, [0, 2 * (w_lo + w_hi), 0, 0, 0, 0])


def test_a_changed_rcs_layout_reaches_both_the_act_truth_and_the_gnc_knowledge():
    # GIVEN the terminal scenario with the RCS clusters moved (vehicle.rcs_*) and ideal
    # ACT thrusters (no per-run errors): one vehicle description for truth and knowledge
    import copy

    from atlas_act.testing import ideal_mapping
    from atlas_sim.run.runtime import build_module
    from atlas_sim.run.scenario import parse, read_yaml_mapping
    from atlas_sim.run.schedule import Plan

    radius, x_low, x_high = 1.6, 0.2, 2.9
    raw = copy.deepcopy(dict(read_yaml_mapping("scenarios/terminal.yaml")))
    raw["vehicle"].update(rcs_radius_m=radius, rcs_x_low_m=x_low, rcs_x_high_m=x_high)
    raw["modules"]["act"]["params"] = ideal_mapping(raw["modules"]["act"].get("params"))
    scen = parse(raw, "terminal-moved-rcs")
    plan = Plan(scen)
    act = build_module(scen, plan, "act")
    gnc = build_module(scen, plan, "gnc")
    F = scen.vehicle.rcs_thrust_N
    P_s = act.ctx.period_ns / 1e9
    # hand-derived (module docstring): thruster 3 = lower cluster on +z_B pushing along
    # e_x x e_z = -y_B; thruster 14 = upper cluster on +y_B, axial, pushing along -x_B
    want = {3: ((x_low, 0.0, radius), (0.0, -1.0, 0.0)), 14: ((x_high, radius, 0.0), (-1.0, 0.0, 0.0))}
    for i, (r_i, d_i) in want.items():
        # WHEN ACT fires thruster i alone for a tenth of a cycle
        on = np.zeros(N_THRUSTERS)
        on[i] = 0.1 * P_s
        act.model.reset()
        act.model.command_rcs(on)
        out = act.model.update(0)
        h = np.diff(out.t_ns) / 1e9
        torque_impulse = 0.5 * h @ (out.torque_start_B_Nm + out.torque_end_B_Nm)
        # THEN the truth's impulse and angular impulse (about the body origin) are those of
        # the moved thruster, and the flight software's layout is the same thruster
        assert np.allclose(out.impulse_B_Ns, F * 0.1 * P_s * np.array(d_i), rtol=1e-12, atol=1e-12)
        assert np.allclose(torque_impulse, F * 0.1 * P_s * np.cross(r_i, d_i), rtol=1e-12, atol=1e-12)
        assert np.allclose(gnc.fsw.rcs.r[i], r_i, atol=1e-12)
        assert np.allclose(gnc.fsw.rcs.d[i], d_i, atol=1e-12)
    # WHEN the flight software allocates a torque demand about the CoM and ACT fires it
    com = np.array([1.4, 0.0, 0.0])
    tau = np.array([250.0, -300.0, 400.0])
    on = np.array(gnc.fsw.rcs.update(tau, com))
    assert on.max() > 0.0
    act.model.reset()
    act.model.command_rcs(on)
    out = act.model.update(0)
    h = np.diff(out.t_ns) / 1e9
    torque_impulse_O = 0.5 * h @ (out.torque_start_B_Nm + out.torque_end_B_Nm)
    torque_impulse_com = torque_impulse_O - np.cross(com, out.impulse_B_Ns)
    # THEN the true RCS delivers the demanded torque over the cycle (truth = knowledge)
    assert np.allclose(torque_impulse_com / P_s, tau, rtol=1e-6, atol=1e-6)
    # and the default layout is not that one (the check above would catch a stale copy)
    r0, _ = thruster_layout()
    assert not np.allclose(r0[3], want[3][0]) and not np.allclose(r0[14], want[14][0])
