"""Invalid commands: every kind is refused with a fault, the policy applies, no NaN leaks.

Each case steps ActModule with valid commands, then one invalid command, and checks
the fault event, the telemetry counter and text, the safe behaviour (hold / shutoff)
against a reference run, and that every output number is finite.
"""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from atlas_msgs.msg import MainEngineCommand, RcsCommand

from atlas_act.module import ActModule
from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS
from atlas_act.testing import PERIOD_NS, ideal_mapping
from atlas_core.module import RunContext

P = PERIOD_NS
DUE = frozenset([T_PROFILE, T_ACT_TEL, T_GAUGE])
NAN, INF = float("nan"), float("inf")


def ctx():
    return RunContext(
        name="act",
        seed=2,
        period_ns=P,
        offset_ns=0,
        output_period_ns={T_PROFILE: P, T_ACT_TEL: P, T_GAUGE: P},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
    )


def good_me(thr=0.8):
    return MainEngineCommand(on=[True] * 3, throttle=np.array([thr] * 3))


def good_rcs():
    u = np.zeros(24)
    u[[0, 3, 6, 9]] = 0.1
    return RcsCommand(cycle_s=0.25, on_time_s=u)


def raw(cls, **fields):
    """A message whose fields bypass the rosidl checks (wrong lengths etc.)."""
    return cls(check_fields=False, **fields)


ME_CASES = {
    "nan throttle": lambda: MainEngineCommand(on=[True] * 3, throttle=np.array([NAN, 0.8, 0.8])),
    "inf throttle": lambda: MainEngineCommand(on=[True] * 3, throttle=np.array([0.8, INF, 0.8])),
    "nan throttle of an engine commanded off": lambda: MainEngineCommand(
        on=[True, True, False], throttle=np.array([0.8, 0.8, NAN])
    ),
    "throttle below range": lambda: MainEngineCommand(on=[True] * 3, throttle=np.array([0.3, 0.8, 0.8])),
    "throttle above range": lambda: MainEngineCommand(on=[True] * 3, throttle=np.array([0.8, 0.8, 1.2])),
    "negative throttle": lambda: MainEngineCommand(on=[True] * 3, throttle=np.array([-0.8, 0.8, 0.8])),
    "short on": lambda: raw(MainEngineCommand, on=[True, True], throttle=np.array([0.8] * 3)),
    "long throttle": lambda: raw(MainEngineCommand, on=[True] * 3, throttle=np.array([0.8] * 4)),
    "missing fields": lambda: SimpleNamespace(),
    "non-numeric throttle": lambda: SimpleNamespace(on=[True] * 3, throttle=["a", "b", "c"]),
    "off-line engine on": lambda: MainEngineCommand(on=[True] * 3, throttle=np.array([0.8] * 3)),
}

RCS_CASES = {
    "nan on-time": lambda: RcsCommand(cycle_s=0.25, on_time_s=np.r_[NAN, np.zeros(23)]),
    "inf on-time": lambda: RcsCommand(cycle_s=0.25, on_time_s=np.r_[np.zeros(23), INF]),
    "negative on-time": lambda: RcsCommand(cycle_s=0.25, on_time_s=np.r_[np.zeros(23), -0.01]),
    "on-time over the cycle": lambda: RcsCommand(cycle_s=0.25, on_time_s=np.r_[0.3, np.zeros(23)]),
    "wrong cycle": lambda: RcsCommand(cycle_s=0.5, on_time_s=np.zeros(24)),
    "nan cycle": lambda: RcsCommand(cycle_s=NAN, on_time_s=np.zeros(24)),
    "short on-times": lambda: raw(RcsCommand, cycle_s=0.25, on_time_s=np.zeros(23)),
    "2-D on-times": lambda: raw(RcsCommand, cycle_s=0.25, on_time_s=np.zeros((2, 24))),
    "missing fields": lambda: SimpleNamespace(cycle_s=0.25),
}


def all_numbers(res):
    """Every float in the output messages of a step."""
    p, t, g = res.messages[T_PROFILE], res.messages[T_ACT_TEL], res.messages[T_GAUGE]
    vals = [
        *p.force_start_b_n,
        *p.force_end_b_n,
        *p.torque_start_b_nm,
        *p.torque_end_b_nm,
        *p.mdot_start_kgps,
        *p.mdot_end_kgps,
        *p.r_ref_b_m,
        *t.thrust_me_n,
        *t.rcs_on_time_s,
        *t.impulse_b_ns,
        *g.propellant_kg,
        g.total_kg,
        g.sigma_kg,
    ]
    return np.array(vals, dtype=float)


def run(params, bad_me=None, bad_rcs=None, n=24, k_bad=10, good=good_me):
    mod = ActModule(params, ctx())
    res = []
    for k in range(n):
        me = [bad_me()] if (bad_me and k == k_bad) else ([good()] if k < k_bad or not bad_me else [])
        rcs = [bad_rcs()] if (bad_rcs and k == k_bad) else ([good_rcs()] if k < k_bad or not bad_rcs else [])
        res.append(mod.step(k * P, {T_ME: me, T_RCS: rcs}, DUE))
    return mod, res


def check_fault(mod, res, k_bad=10, topic=T_ME):
    faults = [(k, e) for k, r in enumerate(res) for e in r.events if e.kind == "fault"]
    assert [k for k, _ in faults] == [k_bad]
    ev = faults[0][1]
    assert ev.source == "act"
    detail = json.loads(ev.detail_json)
    assert detail["topic"] == topic and detail["reason"] and detail["fault_count"] == 1
    tel = [r.messages[T_ACT_TEL] for r in res]
    assert [t.fault_count for t in tel] == [0] * k_bad + [1] * (len(res) - k_bad)
    assert tel[k_bad].fault and all(t.fault == "" for i, t in enumerate(tel) if i != k_bad)
    for r in res:
        assert np.isfinite(all_numbers(r)).all()
    return detail


@pytest.mark.parametrize("case", sorted(ME_CASES))
def test_invalid_engine_command_is_refused_and_held(case):
    offline = case == "off-line engine on"
    params = ideal_mapping({"main_engine": {"enabled": [True, False, True]}} if offline else {})
    good = good_me
    if offline:  # the valid commands leave the off-line engine off

        def good():
            return MainEngineCommand(on=[True, False, True], throttle=np.array([0.8, 0.0, 0.8]))

    mod, res = run(params, bad_me=ME_CASES[case], good=good)
    _, ref = run(params, good=good)  # never sees the bad command
    check_fault(mod, res)
    # hold: identical profiles to the run that never saw the bad command
    for a, b in zip(res, ref):
        assert list(a.messages[T_PROFILE].force_start_b_n) == list(b.messages[T_PROFILE].force_start_b_n)


@pytest.mark.parametrize("case", sorted(RCS_CASES))
def test_invalid_rcs_command_is_refused_and_held(case):
    mod, res = run(ideal_mapping(), bad_rcs=RCS_CASES[case])
    check_fault(mod, res, topic=T_RCS)
    # hold: the RCS keeps the last valid on-times
    for r in res[10:]:
        on = np.array(r.messages[T_ACT_TEL].rcs_on_time_s)
        assert np.allclose(on[[0, 3, 6, 9]], 0.1) and np.count_nonzero(on) == 4


def test_shutoff_policy_shuts_the_engines_down_and_the_rcs_off():
    params = ideal_mapping({"invalid_command_policy": "shutoff"})
    mod, res = run(params, bad_me=ME_CASES["nan throttle"], n=40)
    check_fault(mod, res)
    tel = [r.messages[T_ACT_TEL] for r in res]
    assert all(tel[9].me_on) and not any(tel[-1].me_on) and max(tel[-1].thrust_me_n) == 0.0
    # the shutdown is a normal one (off delay, tail-off), not a jump to zero
    assert 0.0 < tel[10].thrust_me_n[0] < tel[9].thrust_me_n[0]
    mod, res = run(params, bad_rcs=RCS_CASES["nan on-time"])
    check_fault(mod, res, topic=T_RCS)
    assert all(not any(r.messages[T_ACT_TEL].rcs_on_time_s) for r in res[11:])


def test_latest_valid_command_of_several_is_used_and_each_bad_one_counts():
    mod = ActModule(ideal_mapping(), ctx())
    r = mod.step(0, {T_ME: [good_me(0.6), ME_CASES["nan throttle"](), good_me(0.9), ME_CASES["short on"]()]}, DUE)
    assert r.messages[T_ACT_TEL].fault_count == 2 and len(r.events) == 2
    assert mod.gate.me_throttle.tolist() == [0.9] * 3
    assert "wrong length" in r.messages[T_ACT_TEL].fault
    assert math.isfinite(sum(r.messages[T_PROFILE].force_end_b_n))
