"""Propellant: mass flow integrates to the propellant taken, Isp holds, tanks run dry,
feed logic, gauging statistics.

Truth: segment-wise integration of the emitted profile (what DKE integrates), the
rocket relation impulse = m Isp g0, and the conservation of the loaded mass.
"""

import dataclasses

import numpy as np
import pytest

from atlas_act.testing import PERIOD_NS, ideal_params, make_model
from atlas_core.vehicle import Vehicle

NS = 1_000_000_000
G0 = 9.80665


def integrate(o):
    """(impulse vector [N s], mass per tank (5,) [kg]) of one cycle's profile."""
    h = np.diff(o.t_ns) / NS
    I = 0.5 * h @ (o.force_start_B_N + o.force_end_B_N)
    m = 0.5 * h @ (o.mdot_start_kgps + o.mdot_end_kgps)
    return I, m


def burn(m, n, throttle=lambda k: 0.8, rcs=None, on=lambda k: [True] * 3):
    outs = []
    for k in range(n):
        thr = throttle(k)
        m.command_me(k * PERIOD_NS, on(k), [thr] * 3)
        m.command_rcs(rcs(k) if rcs is not None else np.zeros(24))
        outs.append(m.update(k * PERIOD_NS))
    return outs


def test_integrated_mass_flow_equals_the_propellant_taken_from_the_tanks():
    # GIVEN a default model (with per-run errors), engines throttling and the RCS firing
    m = make_model(seed=4)
    rng = np.random.default_rng(1)
    start = m.tanks.all_kg()
    outs = burn(
        m,
        400,
        throttle=lambda k: 0.6 + 0.4 * ((k // 17) % 2),
        rcs=lambda k: rng.uniform(0, 0.2, 24) * (rng.random(24) < 0.3),
        on=lambda k: [True, True, k < 200],
    )
    used = sum(integrate(o)[1] for o in outs)
    assert np.allclose(start - m.tanks.all_kg(), used, rtol=1e-12, atol=1e-9)
    assert used[4] > 0.5 and used[:4].min() > 50.0


def test_isp_holds_for_the_main_engines_and_the_rcs():
    # main engines only (ideal: Isp 320 s); transients included
    m = make_model(ideal_params())
    outs = burn(m, 80, throttle=lambda k: 1.0 if k < 40 else 0.5, on=lambda k: [True] * 3 if k < 70 else [False] * 3)
    I = sum(integrate(o)[0] for o in outs)
    mass = sum(integrate(o)[1] for o in outs)
    assert np.linalg.norm(I) / (mass[:4].sum() * G0) == pytest.approx(320.0, rel=1e-12)
    # and segment by segment: force / mass flow = Isp g0
    for o in outs:
        mt = o.mdot_start_kgps[:, :4].sum(1)
        on = mt > 0
        assert np.allclose(o.force_start_B_N[on, 0] / mt[on], 320.0 * G0, rtol=1e-12)
    # RCS only (ideal: Isp 220 s per thruster); with drawn Isp errors the realised one holds
    m = make_model(ideal_params())
    outs = burn(m, 20, rcs=lambda k: np.where(np.arange(24) == 2, 0.1, 0.0), on=lambda k: [False] * 3)
    I = sum(integrate(o)[0] for o in outs)
    mass = sum(integrate(o)[1] for o in outs)
    assert np.linalg.norm(I) / (mass[4] * G0) == pytest.approx(220.0, rel=1e-12)
    m = make_model(ideal_params({"main_engine": {"isp_sigma_frac": 0.01}}), seed=8)
    outs = burn(m, 40, throttle=lambda k: 1.0, on=lambda k: [True, False, False])
    I = sum(integrate(o)[0] for o in outs)
    mass = sum(integrate(o)[1] for o in outs)
    assert np.linalg.norm(I) / (mass[:4].sum() * G0) == pytest.approx(m.eng_err.isp_s[0], rel=1e-12)


def test_feed_logic_draws_in_proportion_and_all_main_tanks_run_dry_together():
    v = dataclasses.replace(Vehicle(), main_propellant_kg=(4.0, 2.0, 3.0, 1.0), rcs_propellant_kg=0.05)
    m = make_model(ideal_params(), vehicle=v)
    start = m.tanks.all_kg()
    outs = burn(m, 60, throttle=lambda k: 1.0, rcs=lambda k: np.full(24, 0.25))
    used = sum(integrate(o)[1] for o in outs)
    # everything loaded was used, exactly, and nothing more
    assert np.allclose(used, start, rtol=1e-9, atol=1e-12)
    assert np.all(m.tanks.all_kg() == 0.0)
    # in proportion to the load (the balanced equal draw for equal loads)
    assert np.allclose(used[:4] / used[:4].sum(), np.array([4, 2, 3, 1]) / 10.0, rtol=1e-9)
    # after depletion: no thrust, no flow, engines off, RCS off
    last = outs[-1]
    assert np.all(last.force_start_B_N == 0.0) and np.all(last.mdot_start_kgps == 0.0)
    assert not any(last.me_on) and last.main_depleted and last.rcs_depleted
    # the cycle in which the main tanks ran dry is cut inside the cycle
    k_dep = next(k for k, o in enumerate(outs) if o.main_depleted)
    o = outs[k_dep]
    assert o.mdot_end_kgps[-1, :4].sum() == 0.0 and o.mdot_start_kgps[0, :4].sum() > 0.0


def test_gauging_noise_bias_and_stated_sigma():
    p = ideal_params(
        {
            "gauging": {
                "main_noise_sigma_kg": 5.0,
                "main_bias_sigma_kg": 10.0,
                "rcs_noise_sigma_kg": 1.0,
                "rcs_bias_sigma_kg": 2.0,
            }
        }
    )
    m = make_model(p, seed=21)
    true = m.tanks.all_kg()
    samples = np.array([m.gauge()[0] for _ in range(4000)])
    bias = m.gauge_model.bias_kg
    assert np.allclose(samples.mean(0), true + bias, atol=4 * np.array([5, 5, 5, 5, 1]) / np.sqrt(4000))
    assert np.allclose(samples.std(0), [5, 5, 5, 5, 1], rtol=0.06)
    per, total, sigma = m.gauge()
    assert total == pytest.approx(per.sum())
    assert sigma == pytest.approx(np.sqrt(4 * (25 + 100) + 1 + 4))
    # another seed gives another bias; the same seed the same
    assert not np.allclose(make_model(p, seed=22).gauge_model.bias_kg, bias)
    assert np.array_equal(make_model(p, seed=21).gauge_model.bias_kg, bias)
    # an empty tank never reads negative
    v = dataclasses.replace(Vehicle(), rcs_propellant_kg=0.0)
    assert np.all(make_model(p, vehicle=v).gauge()[0] >= 0.0)
