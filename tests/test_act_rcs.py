"""RCS modulation: PWM edges and delays, PAM averages, minimum-impulse quantisation.

Truth: the commanded on-times (impulse = F * on-time per thruster) and the valve-delay
edges written out by hand.
"""

import numpy as np
import pytest

from atlas_act.testing import PERIOD_NS, ideal_params, make_model

NS = 1_000_000_000
P = PERIOD_NS
F = 220.0
T_MIN = 5.0 / 220.0


def rcs_model(**rcs):
    return make_model(ideal_params({"rcs": rcs}))


def step(m, k, on_time):
    m.command_rcs(np.asarray(on_time, dtype=float))
    return m.update(k * P)


def one(i, tau):
    u = np.zeros(24)
    u[i] = tau
    return u


def test_pwm_edges_follow_the_valve_delays():
    # GIVEN thruster 5 commanded 0.1 s, open delay 10 ms, close delay 15 ms
    m = rcs_model(open_delay_s=0.010, close_delay_s=0.015)
    o = step(m, 0, one(5, 0.1))
    # THEN thrust is on from 10 ms to 115 ms, as F * d_5, and zero elsewhere
    assert list(o.t_ns) == [0, 10_000_000, 115_000_000, P]
    f5 = F * m.rcs_err.d_B[5]
    assert np.allclose(o.force_start_B_N, [[0, 0, 0], f5, [0, 0, 0]])
    assert np.array_equal(o.force_start_B_N, o.force_end_B_N)
    assert o.rcs_on_time_s[5] == pytest.approx(0.105)
    assert o.mdot_start_kgps[1, 4] == pytest.approx(F / (220.0 * 9.80665))
    assert np.all(o.mdot_start_kgps[:, :4] == 0.0)


def test_pwm_tail_runs_into_the_next_cycle():
    m = rcs_model(open_delay_s=0.010, close_delay_s=0.015)
    o1 = step(m, 0, one(2, 0.245))  # falls at 0.245 + 0.015 = 0.26 s
    o2 = step(m, 1, np.zeros(24))
    assert list(o1.t_ns) == [0, 10_000_000, P]
    assert list(o2.t_ns) == [P, P + 10_000_000, 2 * P]
    assert np.allclose(o2.force_start_B_N[0], F * m.rcs_err.d_B[2]) and np.all(o2.force_start_B_N[1] == 0)
    assert o1.rcs_on_time_s[2] + o2.rcs_on_time_s[2] == pytest.approx(0.245 + 0.005)


def test_a_pulse_held_through_cycles_is_one_pulse():
    m = rcs_model(open_delay_s=0.010, close_delay_s=0.015)
    outs = [step(m, k, one(7, 0.25 if k < 3 else 0.0)) for k in range(5)]
    fx = [o.force_start_B_N for o in outs]
    # on from 10 ms to 3 P + 15 ms without a gap
    assert list(outs[0].t_ns) == [0, 10_000_000, P]
    assert list(outs[1].t_ns) == [P, 2 * P] and list(outs[2].t_ns) == [2 * P, 3 * P]
    assert list(outs[3].t_ns) == [3 * P, 3 * P + 15_000_000, 4 * P]
    assert np.allclose(fx[1][0], F * m.rcs_err.d_B[7]) and np.allclose(fx[2][0], fx[1][0])
    total = sum(o.rcs_on_time_s[7] for o in outs)
    assert total == pytest.approx(3 * 0.25 + 0.015 - 0.010)


def test_equal_edges_are_merged():
    m = rcs_model(open_delay_s=0.010, close_delay_s=0.010)
    o = step(m, 0, np.full(24, 0.05))
    assert len(o.t_ns) == 4  # off, all on, off
    m0 = rcs_model(open_delay_s=0.0, close_delay_s=0.0)
    assert len(step(m0, 0, np.full(24, 0.05)).t_ns) == 3


def test_subminimum_on_times_are_carried_to_the_next_cycle():
    m = rcs_model(open_delay_s=0.0, close_delay_s=0.0)
    got = [step(m, k, one(0, 0.4 * T_MIN)).rcs_on_time_s[0] for k in range(6)]
    # 0.4, 0.8 carried; 1.2 t_min fires; 0.4, 0.8 carried; 1.2 fires
    assert got[0] == got[1] == got[3] == got[4] == 0.0
    assert got[2] == pytest.approx(1.2 * T_MIN, abs=2e-9) and got[5] == pytest.approx(1.2 * T_MIN, abs=2e-9)
    m2 = rcs_model(open_delay_s=0.0, close_delay_s=0.0, carry_subminimum=False)
    assert all(step(m2, k, one(0, 0.9 * T_MIN)).rcs_on_time_s[0] == 0.0 for k in range(5))


def random_commands(n, seed=5):
    rng = np.random.default_rng(seed)
    u = rng.uniform(0.0, 0.25, (n, 24)) * (rng.random((n, 24)) < 0.4)
    u[rng.random((n, 24)) < 0.15] = 0.25  # some held pulses
    small = rng.random((n, 24)) < 0.2
    u[small] = rng.uniform(0.0, T_MIN, small.sum())  # sub-minimum requests
    return u


@pytest.mark.parametrize("modulation", ["pwm", "pam"])
def test_impulse_per_cycle_equals_the_commanded_one_within_the_minimum_impulse(modulation):
    # GIVEN zero valve delays (the cycle impulse is then the pulse impulse)
    m = rcs_model(modulation=modulation, open_delay_s=0.0, close_delay_s=0.0)
    u = random_commands(300)
    B = m.rcs.G[0:3]  # force per thruster when on [N]
    cum_cmd = np.zeros(24)
    cum_got = np.zeros(24)
    for k in range(len(u)):
        o = step(m, k, u[k])
        # per thruster, per cycle and cumulatively: within one minimum on-time
        assert np.all(np.abs(o.rcs_on_time_s - u[k]) <= T_MIN + 1e-9)
        cum_cmd += u[k]
        cum_got += o.rcs_on_time_s
        assert np.all(np.abs(cum_got - cum_cmd) <= T_MIN + 1e-8)
        # and the profile delivers exactly that impulse (independent segment integration)
        h = np.diff(o.t_ns) / NS
        I = 0.5 * h @ (o.force_start_B_N + o.force_end_B_N)
        assert np.allclose(I, B @ o.rcs_on_time_s, atol=1e-9)
        assert np.allclose(I, B @ u[k], atol=np.abs(B).sum(1) * T_MIN + 1e-9)


def test_pwm_and_pam_give_the_same_mean_impulse_with_delays():
    # GIVEN unequal delays (each new pulse is 5 ms longer than commanded)
    u = random_commands(400, seed=9)
    u[-8:] = 0.0  # flush the tails at the end
    tot = {}
    for mod in ("pwm", "pam"):
        m = rcs_model(modulation=mod, open_delay_s=0.010, close_delay_s=0.015)
        I = np.zeros(3)
        on = np.zeros(24)
        for k in range(len(u)):
            o = step(m, k, u[k])
            h = np.diff(o.t_ns) / NS
            I += 0.5 * h @ (o.force_start_B_N + o.force_end_B_N)
            on += o.rcs_on_time_s
        tot[mod] = (I / len(u), on)
    assert np.allclose(tot["pwm"][1], tot["pam"][1], rtol=0, atol=1e-9)
    assert np.allclose(tot["pwm"][0], tot["pam"][0], rtol=1e-10, atol=1e-9)
    # and the PWM total is the commanded total plus 5 ms per pulse, within t_min per thruster
    assert np.all(np.abs(tot["pwm"][1] - u.sum(0)) <= T_MIN + 0.005 * len(u))


def test_pam_is_one_segment_of_average_thrust():
    m = rcs_model(modulation="pam", open_delay_s=0.01, close_delay_s=0.01)
    o = step(m, 0, one(3, 0.1))
    assert list(o.t_ns) == [0, P]
    assert np.allclose(o.force_start_B_N[0], F * m.rcs_err.d_B[3] * 0.1 / 0.25)
    assert np.array_equal(o.force_start_B_N, o.force_end_B_N)


def test_rcs_errors_are_drawn_per_run():
    a = make_model(ideal_params({"rcs": {"thrust_scale_sigma": 0.02, "misalignment_sigma_deg": 0.5}}), seed=3)
    b = make_model(ideal_params({"rcs": {"thrust_scale_sigma": 0.02, "misalignment_sigma_deg": 0.5}}), seed=4)
    assert not np.allclose(a.rcs_err.scale, b.rcs_err.scale)
    assert np.std(a.rcs_err.scale) == pytest.approx(0.02, rel=0.6)
    o = step(a, 0, one(0, 0.1))
    assert np.linalg.norm(o.force_start_B_N[1]) == pytest.approx(F * (1 + a.rcs_err.scale[0]))
