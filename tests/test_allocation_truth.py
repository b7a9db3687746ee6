"""RCS allocation against the ACT truth: the torque the true RCS applies for the allocated thrusts.

GIVEN the flight software's RCS command (atlas_gnc/command.py with the default allocator,
the simplex, about the centre of mass it estimates) and ACT's actuator model (the RCS of
atlas_act/rcs.py on the vehicle geometry of atlas_core, its per-run thrust and alignment
errors drawn as in a run), WHEN a feasible torque demand is allocated, turned into on-times
and fired by ACT, THEN the torque ACT applies about the true centre of mass is the demand
within 5 % (norm of the error over the norm of the demand, and per axis where that axis
carries at least 30 % of the demand). With ACT's errors set to zero it is the demand to
1e-6 (ACT times are whole nanoseconds): the flight software's B is what ACT produces. The simplex also reaches HiGHS' cost.

The demands: the largest of the nominal, divert and terminal runs (braking pitch 1827 N m,
divert yaw 902 N m, the terminal roll-reference step's 304 N m), roll transients up to
3000 N m (the roll capacity is 8 x 220 N x 2 m = 3520 N m) and sampled ones.

Minimum impulse bit: zero on both sides here. With the 5 N s of the scenarios an on-time
below 22.7 ms is carried into later cycles (both sides), so one cycle's torque is not the
demand: in the terminal roll-step run (kp 0.36, kd 0.5) the commanded roll impulse over
62-63 s is 0.97 of the demand with the simplex and 0.91 with the facet allocator (0.85
over 62-66 s), the remainder held as carry. The closed loop's roll-step overshoot is 0.24
with simplex, facet and HiGHS alike without the bit, 0.243 / 0.272 / 0.240 with it.
"""

import numpy as np
import pytest

from atlas_act.testing import ideal_mapping, make_model
from atlas_core.config import build
from atlas_core.vehicle import Vehicle
from atlas_gnc.allocation import SimplexAllocator, linprog_alloc
from atlas_gnc.command import RcsCommand
from atlas_gnc.params import Command

NO_MIB = {"rcs": {"min_impulse_bit_Ns": 0.0}}
TOL = 0.05
SIGNIFICANT = 0.3  # an axis carrying at least this share of |demand| is checked on its own

# torque demands about the CoM [N m] recorded from composed runs (the scenario files' seeds)
RECORDED = [
    (3.8, 1826.8, -4.6),  # nominal, braking, 774.5 s
    (-2.9, -396.0, -209.0),  # nominal, 748.25 s
    (-33.8, 3.2, -102.1),  # nominal, the largest roll, 293.0 s
    (26.6, 1797.2, 6.6),  # divert, 783.5 s
    (-7.0, -208.6, 902.4),  # divert, 929.5 s
    (40.7, 117.1, 55.9),  # divert, the largest roll, 785.75 s
    (-21.8, -47.3, 382.6),  # terminal, first cycle
    (-1.8, -271.6, -99.4),  # terminal, 0.75 s
    (304.4, -37.2, -24.9),  # terminal, 5 deg roll-reference step at 62 s (kp 0.36, kd 0.5)
    (256.2, -16.4, -32.2),  # its next cycle
]
ROLL_TRANSIENTS = [
    (r, p, y) for r in (150.0, 300.0, -600.0, 1200.0, -1800.0, 3000.0) for p, y in ((0.0, 0.0), (-40.0, 25.0))
]


def _sampled(n=40, seed=3):
    """Feasible torque demands, normal with 30, 300 or 1000 N m per axis (a pure torque is
    made by couples, so its feasibility does not depend on the centre of mass)."""
    from atlas_core.rcs_geometry import nominal_matrix

    B = nominal_matrix((1.4, 0.0, 0.0))
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        tau = rng.normal(0.0, 1.0, 3) * rng.choice([30.0, 300.0, 1000.0])
        if np.abs(linprog_alloc(B, np.concatenate([np.zeros(3), tau]), 220.0)[1]).max() < 1e-6:
            out.append(tuple(tau))
    return out


DEMANDS = RECORDED + ROLL_TRANSIENTS + _sampled()
# true centres of mass across the descent (x 1.3-1.4 m in the runs, a few mm off the axis),
# and the flight software's estimate of them: 7 cm high in x, 1 cm off in y, as in the runs
COMS = [(1.25, 0.004, -0.003), (1.40, -0.002, 0.005), (1.50, 0.0, 0.0)]
KNOWLEDGE_ERROR_M = np.array([0.07, 0.01, 0.0])


def _command():
    cfg = build(Command, {"rcs_min_impulse_Ns": 0.0}, "modules.gnc.params.command")
    veh = Vehicle()
    r_B, d_B = veh.rcs_layout()
    return RcsCommand(cfg, r_B, d_B, float(veh.rcs_thrust_N)), cfg


def _truth_torque(model, on_s, com_B):
    """Mean torque about the true CoM [N m] over the cycle of the on-times (and the valve
    tail of the next one), from ACT's own profile (torques about the body origin)."""
    model.reset()
    tq = np.zeros(3)
    imp = np.zeros(3)
    for k, on in enumerate((on_s, np.zeros_like(on_s))):
        model.command_rcs(on)
        out = model.update(k * model.P)
        h = np.diff(out.t_ns) / 1e9
        tq += 0.5 * h @ (out.torque_start_B_Nm + out.torque_end_B_Nm)
        imp += out.impulse_B_Ns
    return (tq - np.cross(com_B, imp)) / (model.P / 1e9)


def _check(model, com, tol):
    rcs, cfg = _command()
    com = np.asarray(com)
    worst = 0.0
    for tau in DEMANDS:
        tau = np.asarray(tau)
        d = np.concatenate([np.zeros(3), tau])
        on = rcs.update(tau, com + KNOWLEDGE_ERROR_M)
        _u_ref, e_ref = linprog_alloc(rcs._alloc.B, d, rcs.F)
        assert np.abs(e_ref).max() < 1e-6, f"{tau}: not attainable"  # the demands are feasible
        assert on.max() <= cfg.rcs_cycle_s
        got = _truth_torque(model, on, com)
        err = got - tau
        rel = np.linalg.norm(err) / np.linalg.norm(tau)
        assert rel < tol, f"demand {tau} N m: ACT applies {got.round(2)} ({rel:.3f})"
        big = np.abs(tau) >= SIGNIFICANT * np.linalg.norm(tau)
        assert np.all(np.abs(err[big]) < tol * np.abs(tau[big])), f"demand {tau}: axis error {err.round(2)}"
        worst = max(worst, rel)
    return worst


@pytest.mark.parametrize("com", COMS)
def test_ideal_act_applies_the_demanded_torque(com):
    # GIVEN ACT without per-run errors: the truth is the nominal layout the GNC knows
    model = make_model(ideal_mapping(NO_MIB))
    assert _check(model, com, 1e-6) < 1e-6  # on-times are whole ns in ACT


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
@pytest.mark.parametrize("com", COMS)
def test_act_with_its_errors_applies_the_demand_within_5_percent(com, seed):
    # GIVEN ACT with the per-run RCS errors of a run (thrust 2 %, alignment 0.5 deg, 1-sigma)
    model = make_model(NO_MIB, seed=seed)
    assert abs(model.rcs_err.scale).max() > 0.0
    _check(model, com, TOL)


@pytest.mark.parametrize("com", COMS)
def test_simplex_reaches_the_highs_cost_well_within_its_iterations(com):
    from atlas_core.rcs_geometry import nominal_matrix

    B = nominal_matrix(com)
    alloc = SimplexAllocator(B, 220.0)
    for tau in DEMANDS:
        d = np.concatenate([np.zeros(3), tau])
        u = alloc.solve(d)
        assert alloc.iterations < alloc.max_iter // 4
        u_ref, e_ref = linprog_alloc(B, d, 220.0)
        cost = u.sum() + alloc.w * np.abs(B @ u - d).sum()
        cost_ref = u_ref.sum() + alloc.w * np.abs(e_ref).sum()
        assert cost == pytest.approx(cost_ref, rel=1e-9, abs=1e-9)
        assert np.abs(B @ u - d).max() < 1e-9 * (1.0 + np.abs(d).max())
