"""Main engines: delays, build-up and tail-off, throttle-rate limit, realisation errors.

Truth: the closed-form first-order response (and, for the rate-limited throttle, an
independent numerical integration with scipy's solve_ivp).
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from atlas_act.testing import PERIOD_NS, evaluate, ideal_params, make_model
from atlas_core.vehicle import Vehicle

NS = 1_000_000_000
P_S = PERIOD_NS / NS
F = 6000.0


def run(model, commands, n_cycles):
    """Step the model; commands: {cycle index: (on list, throttle list)}. Returns the outputs."""
    outs = []
    for k in range(n_cycles):
        t = k * PERIOD_NS
        if k in commands:
            on, thr = commands[k]
            model.command_me(t, on, thr)
        outs.append(model.update(t))
    return outs


def fx_samples(outs, per_seg=7):
    """Sampled x force of the whole run: times [s] and values [N], inside every segment."""
    ts, vs = [], []
    for o in outs:
        b = o.t_ns
        for k in range(len(b) - 1):
            tt = np.linspace(b[k], b[k + 1], per_seg + 2)[1:-1].astype(np.int64)
            v = evaluate(b, o.force_start_B_N, o.force_end_B_N, tt)[:, 0]
            ts.append(tt / NS)
            vs.append(v)
    return np.concatenate(ts), np.concatenate(vs)


def cycle_impulse_x(o):
    h = np.diff(o.t_ns) / NS
    return float(0.5 * h @ (o.force_start_B_N[:, 0] + o.force_end_B_N[:, 0]))


def test_ignition_delay_and_buildup_match_the_analytic_form():
    # GIVEN ideal engines (no errors), on-delay 0.1 s, tau 0.2 s, all three commanded on at t = 0
    p = ideal_params()
    m = make_model(p)
    d, tau = p.main_engine.on_delay_s, p.main_engine.buildup_tau_s
    outs = run(m, {0: ([True] * 3, [1.0] * 3)}, 16)

    def truth(t):
        s = np.maximum(t - d, 0.0)
        return 3 * F * (1.0 - np.exp(-s / tau))

    def truth_impulse(t0, t1):
        def impulse(t):
            s = max(t - d, 0.0)
            return 3 * F * (s - tau * (1.0 - math.exp(-s / tau)))

        return impulse(t1) - impulse(t0)

    # THEN the impulse of every cycle equals the analytic one (exact pieces)
    for k, o in enumerate(outs):
        assert cycle_impulse_x(o) == pytest.approx(truth_impulse(k * P_S, (k + 1) * P_S), rel=1e-9, abs=1e-6)
    # and no thrust before the delay, and the shape stays within the stated tolerance
    t, v = fx_samples(outs)
    assert np.all(v[t < d] == 0.0)
    assert np.max(np.abs(v - truth(t))) <= 3 * p.main_engine.shape_tol_N * 1.05
    # and the telemetry thrust at the cycle end is the exact analytic value
    for k, o in enumerate(outs):
        assert o.thrust_me_N.sum() == pytest.approx(float(truth((k + 1) * P_S)), rel=1e-9, abs=1e-6)
        assert all(o.me_on)


def test_shutdown_delay_and_tailoff_match_the_analytic_form():
    # GIVEN engines in steady state at full thrust, then an off-command at t = 5 s
    p = ideal_params()
    m = make_model(p)
    d, tau = p.main_engine.off_delay_s, p.main_engine.tailoff_tau_s
    k_off = 20
    outs = run(m, {0: ([True] * 3, [1.0] * 3), k_off: ([False] * 3, [0.0] * 3)}, 40)
    t_sd = k_off * P_S + d
    y0 = outs[k_off - 1].thrust_me_N.sum()  # thrust at the off-command
    assert y0 == pytest.approx(3 * F, rel=1e-6)
    cut = p.main_engine.tailoff_cutoff_frac
    t_end = t_sd + tau * math.log(y0 / (3 * F) / cut)  # tail-off ends at the cutoff

    def truth(t):
        return np.where(t < t_sd, y0, np.where(t < t_end, y0 * np.exp(-(t - t_sd) / tau), 0.0))

    for k in range(k_off, 40):
        t0, t1 = k * P_S, (k + 1) * P_S
        want = quad(lambda s: float(truth(np.array([s]))[0]), t0, t1, points=[t_sd, t_end], limit=200)[0]
        # the cutoff can move the end by 1 ns: its impulse error is below cut * F * 1 ns
        assert cycle_impulse_x(outs[k]) == pytest.approx(want, rel=1e-8, abs=1e-6)
    t, v = fx_samples(outs[k_off:])
    assert np.max(np.abs(v - truth(t))) <= 3 * p.main_engine.shape_tol_N * 1.05
    # engine state: on until the end of the tail-off, then off with zero thrust and flow
    k_end = int(t_end / P_S)
    assert all(outs[k_end - 1].me_on)
    assert not any(outs[k_end + 1].me_on)
    assert np.all(outs[k_end + 1].force_start_B_N == 0.0) and np.all(outs[k_end + 1].mdot_start_kgps[:, :4] == 0.0)


def test_throttle_rate_limit_and_lag_match_a_numerical_truth():
    # GIVEN steady full thrust, then a throttle command 1.0 -> 0.5 at t = 5 s (rate limit 0.5/s)
    p = ideal_params()
    m = make_model(p)
    rate, tau = p.main_engine.throttle_rate_max_ps, p.main_engine.buildup_tau_s
    k_c = 20
    outs = run(m, {0: ([True] * 3, [1.0] * 3), k_c: ([True] * 3, [0.5] * 3)}, 40)
    t_c = k_c * P_S
    y_c = outs[k_c - 1].thrust_me_N[0] / F

    def u(t):
        return max(1.0 - rate * (t - t_c), 0.5)

    sol = solve_ivp(
        lambda t, y: [(u(t) - y[0]) / tau, y[0]],
        (t_c, 40 * P_S),
        [y_c, 0.0],
        rtol=1e-11,
        atol=1e-12,
        max_step=0.01,
        dense_output=True,
    )
    for k in range(k_c, 40):
        t0, t1 = k * P_S, (k + 1) * P_S
        want = 3 * F * (sol.sol(t1)[1] - sol.sol(t0)[1])
        assert cycle_impulse_x(outs[k]) == pytest.approx(want, rel=1e-7)
        assert outs[k].thrust_me_N[0] == pytest.approx(F * sol.sol(t1)[0], rel=1e-7)
    t, v = fx_samples(outs[k_c:])
    assert np.max(np.abs(v - 3 * F * sol.sol(t)[0])) <= 3 * p.main_engine.shape_tol_N * 1.05
    # the reference never moves faster than the rate limit, so neither does the lagged
    # thrust (|dy/dt| <= rate from a steady start): slope of every linear piece
    for o in outs[k_c:]:
        slope = (o.force_end_B_N[:, 0] - o.force_start_B_N[:, 0]) / (np.diff(o.t_ns) / NS)
        assert np.all(np.abs(slope) <= 3 * F * rate * 1.02)


def test_repeated_command_is_level_triggered_and_cancels_pending_events():
    p = ideal_params()
    m = make_model(p)
    # on at 0 and again at every cycle: one ignition only
    outs = [None] * 8
    for k in range(8):
        m.command_me(k * PERIOD_NS, [True] * 3, [1.0] * 3)
        outs[k] = m.update(k * PERIOD_NS)
    ref = run(make_model(p), {0: ([True] * 3, [1.0] * 3)}, 8)
    for a, b in zip(outs, ref):
        assert np.array_equal(a.t_ns, b.t_ns) and np.allclose(a.force_start_B_N, b.force_start_B_N)
    # an off-command followed within the off delay by an on-command: thrust never drops
    m2 = make_model(ideal_params({"main_engine": {"off_delay_s": 0.2}}))
    run(m2, {0: ([True] * 3, [1.0] * 3)}, 20)
    m2.command_me(20 * PERIOD_NS, [False] * 3, [0.0] * 3)
    o = m2.update(20 * PERIOD_NS)  # off takes effect at 20.2 s, i.e. inside this cycle
    assert o.force_end_B_N[-1, 0] < 3 * F * 0.9
    m3 = make_model(ideal_params({"main_engine": {"off_delay_s": 0.3}}))
    run(m3, {0: ([True] * 3, [1.0] * 3)}, 20)
    m3.command_me(20 * PERIOD_NS, [False] * 3, [0.0] * 3)
    o1 = m3.update(20 * PERIOD_NS)
    m3.command_me(21 * PERIOD_NS, [True] * 3, [1.0] * 3)  # before 20.3 s: cancels the shutdown
    o2 = m3.update(21 * PERIOD_NS)
    assert np.min(np.r_[o1.force_start_B_N[:, 0], o2.force_start_B_N[:, 0]]) > 3 * F * 0.999


def test_realisation_errors_are_drawn_per_run_and_act_on_the_steady_state():
    sig = {
        "main_engine": {
            "thrust_bias_sigma_N": 30.0,
            "thrust_scale_sigma": 0.01,
            "misalignment_sigma_deg": 0.2,
            "isp_sigma_frac": 0.01,
        }
    }
    p = ideal_params(sig)
    m1, m1b, m2 = make_model(p, seed=11), make_model(p, seed=11), make_model(p, seed=12)
    e1, e2 = m1.eng_err, m2.eng_err
    assert np.array_equal(e1.scale, m1b.eng_err.scale) and np.array_equal(e1.d_B, m1b.eng_err.d_B)
    assert not np.allclose(e1.scale, e2.scale) and not np.allclose(e1.bias_N, e2.bias_N)
    # one stream per source: changing the bias sigma leaves the other draws unchanged
    p_b = ideal_params({"main_engine": dict(sig["main_engine"], thrust_bias_sigma_N=99.0)})
    m1c = make_model(p_b, seed=11)
    assert np.array_equal(m1c.eng_err.scale, e1.scale) and np.array_equal(m1c.eng_err.d_B, e1.d_B)
    assert np.allclose(m1c.eng_err.bias_N, e1.bias_N * 99.0 / 30.0)
    # steady thrust at throttle 0.7: F (1 + k) 0.7 + b per engine, along the drawn direction
    outs = run(m1, {0: ([True] * 3, [0.7] * 3)}, 60)
    want = F * (1 + e1.scale) * 0.7 + e1.bias_N
    assert np.allclose(outs[-1].thrust_me_N, want, rtol=1e-9)
    r_e = np.array(Vehicle().engine_positions_B_m)
    force = (want[:, None] * e1.d_B).sum(0)
    torque = np.cross(r_e, want[:, None] * e1.d_B).sum(0)
    assert np.allclose(outs[-1].force_end_B_N[-1], force, rtol=1e-9, atol=1e-6)
    assert np.allclose(outs[-1].torque_end_B_Nm[-1], torque, rtol=1e-9, atol=1e-6)
    ang = np.degrees(np.arccos(np.clip(e1.d_B @ np.array([1.0, 0.0, 0.0]), -1, 1)))
    assert np.all(ang > 0.0) and np.all(ang < 5 * 0.2 * math.sqrt(2))


def test_offline_engine_never_fires():
    p = ideal_params({"main_engine": {"enabled": [True, False, True]}})
    m = make_model(p)
    outs = run(m, {0: ([True, True, True], [1.0] * 3)}, 12)  # the model ignores engine 1
    assert outs[-1].thrust_me_N[1] == 0.0 and not outs[-1].me_on[1]
    assert outs[-1].thrust_me_N[0] > 0.9 * F


def _alike_throttles(n, seed=0):
    """Throttles commanded alike to every engine, cycle by cycle: a random level in
    [0.5, 1] on two cycles of three, 0.75 on the third (as a guidance loop does)."""
    rng = np.random.default_rng(seed)
    return [float(rng.uniform(0.5, 1.0)) if k % 3 else 0.75 for k in range(n)]


def test_joint_propagation_of_alike_engines_equals_the_single_engine_one():
    # GIVEN engines with different errors, commanded alike through random throttles
    import copy
    from atlas_act.main_engine import advance_group

    p = ideal_params({"main_engine": {"thrust_bias_sigma_N": 30.0, "thrust_scale_sigma": 0.02}})
    m = make_model(p, seed=3)
    run(m, {0: ([True] * 3, [1.0] * 3)}, 12)
    for k, thr in enumerate(_alike_throttles(80)[12:], start=12):
        t = k * PERIOD_NS
        for e in m.engines:
            e.command(t, True, thr)
        singles = copy.deepcopy(m.engines)
        got = advance_group(m.engines, t, t + PERIOD_NS)
        want = [e.advance(t, t + PERIOD_NS) for e in singles]
        assert got is not None
        b, ys, ye = got
        h = np.diff(b) / NS
        for i, (bw, ysw, yew) in enumerate(want):
            I_group = 0.5 * h @ (np.array(ys)[:, i] + np.array(ye)[:, i])
            I_single = 0.5 * (np.diff(bw) / NS) @ (np.array(ysw) + np.array(yew))
            assert I_group == pytest.approx(I_single, rel=1e-12, abs=1e-15)
            assert m.engines[i].y == pytest.approx(singles[i].y, rel=1e-12)
            assert m.engines[i].u == singles[i].u


def test_alike_engines_through_random_throttles_match_the_integrated_lag():
    # GIVEN three engines with different per-run errors, ignited at t = 0 at full thrust,
    # then commanded alike to a new random throttle every cycle (the joint propagation)
    p = ideal_params({"main_engine": {"thrust_bias_sigma_N": 30.0, "thrust_scale_sigma": 0.02}})
    pe = p.main_engine
    m = make_model(p, seed=3)
    n_cyc = 80
    thr = [1.0] * 12 + _alike_throttles(n_cyc)[12:]
    outs = []
    for k in range(n_cyc):
        m.command_me(k * PERIOD_NS, [True] * 3, [thr[k]] * 3)
        outs.append(m.update(k * PERIOD_NS))
    # THEN each cycle's x impulse and the end thrust of each engine equal an independent
    # integration (solve_ivp) of y' = ((1 + k_i) u + b_i / F - y) / tau_on, with the
    # throttle reference u ramping at the rate limit towards each new command
    err = m.eng_err
    gain, bias = 1.0 + err.scale, err.bias_N / F
    rate, tau = pe.throttle_rate_max_ps, pe.buildup_tau_s

    def rhs(_t, x, u0, slope):
        u = u0 + slope * _t
        return np.concatenate([((gain * u + bias) - x[:3]) / tau, x[:3]])

    x = np.zeros(6)  # y (3,), impulse of the cycle (3,) [fractions of F, s]
    u = thr[0]  # the reference jumps to the command at ignition
    t_on = pe.on_delay_s
    for k in range(n_cyc):
        t0, t1 = k * P_S, (k + 1) * P_S
        x[3:] = 0.0
        start = max(t0, t_on)  # before ignition the thrust is zero
        if t1 > start:
            du = thr[k] - u
            slope = math.copysign(rate, du) if du else 0.0
            t_ramp = abs(du) / rate
            pieces = [(min(t_ramp, t1 - start), slope)]
            if t_ramp < t1 - start:
                pieces.append((t1 - start - t_ramp, 0.0))
            for length, sl in pieces:
                sol = solve_ivp(rhs, (0.0, length), x, args=(u, sl), rtol=1e-12, atol=1e-14, method="DOP853")
                x = sol.y[:, -1]
                u += sl * length
            if t_ramp <= t1 - start:
                u = thr[k]
        want_impulse_x = F * float(x[3:] @ err.d_B[:, 0])
        assert cycle_impulse_x(outs[k]) == pytest.approx(want_impulse_x, rel=1e-8, abs=1e-9)
        assert outs[k].thrust_me_N == pytest.approx(F * x[:3], rel=1e-8, abs=1e-9)
    assert outs[-1].thrust_me_N.min() > 0.45 * F  # the engines stayed lit throughout
