"""The ACT step kernel (atlas_act.cycle.act_cycle) against the Python path of the model.

The same commands stepped through two ActModules, one with every cycle on the Python path
(``model.python_path``): the output bytes of every message and the events are identical,
in PWM and PAM, through ignition, throttling, an engine out, shutdown, invalid commands,
PWM tails across cycles and the propellant cuts (the cases the kernel hands back).
"""

import numpy as np
import pytest
from atlas_msgs.msg import MainEngineCommand, RcsCommand

from atlas_act.module import ActModule
from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS
from atlas_core.module import RunContext
from atlas_core.vehicle import Vehicle
from atlas_io import cdr

P = 250_000_000
DUE = frozenset([T_PROFILE, T_ACT_TEL, T_GAUGE])


def ctx(vehicle=None):
    return RunContext(
        name="act",
        seed=4,
        period_ns=P,
        offset_ns=0,
        output_period_ns={T_PROFILE: P, T_ACT_TEL: P, T_GAUGE: P},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
        **({"vehicle": vehicle} if vehicle is not None else {}),
    )


def script(n, seed=0, long_pulses=False):
    """Ignition, throttling every cycle, an engine out, shutdown and re-ignition, RCS pulses
    (some held through the cycle end), a few invalid commands and a step with two."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        on = [2 <= k < n - 30 or k > n - 10] * 2 + [2 <= k < n // 2]
        thr = 0.55 + 0.45 * abs(np.sin(0.07 * k))
        me = MainEngineCommand(on=on, throttle=np.array([thr if o else 0.0 for o in on]))
        hi = 0.25 if long_pulses else 0.2
        u = rng.uniform(0.0, hi, 24) * (rng.random(24) < 0.3)
        rc = RcsCommand(cycle_s=0.25, on_time_s=u)
        msgs = {T_ME: [me] if k % 7 else [], T_RCS: [rc] if k % 5 else []}
        if k == 40:
            msgs[T_ME] = [MainEngineCommand(on=on, throttle=np.array([np.nan, thr, thr]))]
        if k == 41:
            msgs[T_RCS] = [RcsCommand(cycle_s=0.25, on_time_s=np.r_[0.3, np.zeros(23)])]
        if k == 42:
            msgs[T_ME] = [me, MainEngineCommand(on=[True] * 3, throttle=np.array([1.4, thr, thr]))]
        out.append(msgs)
    return out


def run(params, inputs, python_path, vehicle=None):
    mod = ActModule(params, ctx(vehicle))
    mod.model.python_path = python_path
    res = []
    for k, inbox in enumerate(inputs):
        r = mod.step(k * P, inbox, DUE)
        res.append(([cdr.encode(r.messages[t]) for t in sorted(r.messages)], [e.detail_json for e in r.events]))
    return res


@pytest.mark.parametrize(
    "params, long_pulses",
    [
        ({}, False),
        ({}, True),
        ({"rcs": {"modulation": "pam"}}, False),
        ({"rcs": {"carry_subminimum": False}}, True),
        ({"invalid_command_policy": "shutoff"}, False),
        ({"main_engine": {"enabled": [True, True, False]}}, False),
    ],
)
def test_kernel_step_gives_the_bytes_of_the_python_path(params, long_pulses):
    inputs = script(160, long_pulses=long_pulses)
    assert run(params, inputs, False) == run(params, inputs, True)


def test_kernel_step_through_the_propellant_cuts_gives_the_bytes_of_the_python_path():
    # GIVEN tanks that run dry within the run (main engines at about 25 s, the RCS before)
    v = Vehicle(main_propellant_kg=(12.0, 12.0, 12.0, 12.0), rcs_propellant_kg=1.5)
    inputs = script(200, long_pulses=True)
    a, b = run({}, inputs, False, v), run({}, inputs, True, v)
    assert a == b
