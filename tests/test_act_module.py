"""ActModule adapter: profiles tile [t, t + P), message shapes, due topics, determinism,
parameters, and the direct message fill equal to the rosidl constructors.
"""

import numpy as np
import pytest
from atlas_msgs.msg import MainEngineCommand, RcsCommand

from atlas_act.module import ActModule
from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS
from atlas_act.params import Params
from atlas_core.config import ConfigError, build
from atlas_core.module import ModuleError, RunContext
from atlas_io import cdr
from atlas_io.typestore import typestore

P = 250_000_000
BASE = frozenset([T_PROFILE, T_ACT_TEL])


def ctx(seed=3, name="act"):
    return RunContext(
        name=name,
        seed=seed,
        period_ns=P,
        offset_ns=0,
        output_period_ns={T_PROFILE: P, T_ACT_TEL: P, T_GAUGE: 4 * P},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
    )


def scripted_inputs(n, seed=0):
    """A descent-like command script: ignition, throttling, an engine out, shutdown, RCS."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        on = [k >= 2 and k < n - 20, k >= 2 and k < n - 20, 2 <= k < n // 2]
        thr = 0.5 + 0.5 * abs(np.sin(0.05 * k))
        me = MainEngineCommand(on=on, throttle=np.array([thr if o else 0.0 for o in on]))
        u = rng.uniform(0.0, 0.25, 24) * (rng.random(24) < 0.3)
        rc = RcsCommand(cycle_s=0.25, on_time_s=u)
        out.append({T_ME: [me] if k % 7 else [], T_RCS: [rc] if k % 5 else []})
    return out


@pytest.mark.parametrize("modulation", ["pwm", "pam"])
def test_profiles_tile_the_cycle_and_have_consistent_shapes(modulation):
    mod = ActModule({"rcs": {"modulation": modulation}}, ctx())
    for k, inbox in enumerate(scripted_inputs(200)):
        t = k * P
        due = BASE | ({T_GAUGE} if k % 4 == 0 else set())
        r = mod.step(t, inbox, due)
        assert set(r.messages) == set(due)
        p = r.messages[T_PROFILE]
        b = np.array(p.t_ns)
        n = len(b) - 1
        assert b[0] == t and b[-1] == t + P and np.all(np.diff(b) > 0)
        assert p.header.stamp.sec == t // 10**9 and p.header.stamp.nanosec == t % 10**9
        for f in (p.force_start_b_n, p.force_end_b_n, p.torque_start_b_nm, p.torque_end_b_nm):
            assert len(f) == 3 * n and np.isfinite(f).all()
        assert p.n_tanks == 5 and len(p.mdot_start_kgps) == 5 * n and len(p.mdot_end_kgps) == 5 * n
        assert np.all(np.array(p.mdot_start_kgps) >= 0.0) and np.all(np.array(p.mdot_end_kgps) >= 0.0)
        assert list(p.r_ref_b_m) == [0.0, 0.0, 0.0]
        assert n <= 60  # modest segment count
        tel = r.messages[T_ACT_TEL]
        assert tel.fault_count == 0 and tel.fault == ""
        h = np.diff(b) / 1e9
        I = 0.5 * h @ (np.array(p.force_start_b_n).reshape(n, 3) + np.array(p.force_end_b_n).reshape(n, 3))
        assert np.allclose(tel.impulse_b_ns, I, rtol=1e-12, atol=1e-9)
        if T_GAUGE in due:
            g = r.messages[T_GAUGE]
            assert len(g.propellant_kg) == 5 and g.total_kg == pytest.approx(sum(g.propellant_kg))
        # every message encodes to CDR that rosbags reads back
        for m in r.messages.values():
            typestore().deserialize_cdr(cdr.encode(m), cdr.typename_of(m))


def canonical(msg):
    """The message bytes as the recorder and the digest hold them."""
    return cdr.encode(msg)


def test_same_seed_same_bytes_other_seed_other_draws():
    def run(seed):
        mod = ActModule({}, ctx(seed))
        return [
            canonical(mod.step(k * P, inbox, BASE | {T_GAUGE}).messages[name])
            for k, inbox in enumerate(scripted_inputs(60))
            for name in (T_PROFILE, T_ACT_TEL, T_GAUGE)
        ]

    a, b, c = run(5), run(5), run(6)
    assert a == b
    assert a != c


def test_empty_inbox_holds_the_command_in_force():
    mod = ActModule({}, ctx())
    mod.step(0, {T_ME: [MainEngineCommand(on=[True] * 3, throttle=np.array([1.0] * 3))]}, BASE)
    thrust = [mod.step(k * P, {}, BASE).messages[T_ACT_TEL].thrust_me_n[0] for k in range(1, 30)]
    assert thrust[-1] > 5000.0 and np.all(np.diff(thrust) >= 0)


def test_lean_messages_survive_a_round_trip_through_rclpy():
    from rclpy.serialization import deserialize_message, serialize_message

    mod = ActModule({}, ctx())
    r = mod.step(0, scripted_inputs(3)[2], BASE | {T_GAUGE})
    for m in r.messages.values():
        data = canonical(m)
        ros = deserialize_message(data, cdr.ros_class(cdr.typename_of(m)))  # what an outside node reads
        assert cdr.canonical(cdr.typename_of(m), serialize_message(ros)) == data


def test_params_defaults_schema_and_errors_that_name_the_key():
    p = build(Params, {}, "modules.act.params")
    assert p.main_engine.throttle_min == 0.5 and p.rcs.modulation == "pwm" and p.invalid_command_policy == "hold"
    ActModule({}, ctx())
    with pytest.raises(ConfigError, match=r"modules\.act\.params\.rcs\.modulashun"):
        ActModule({"rcs": {"modulashun": "pwm"}}, ctx())
    with pytest.raises(ConfigError, match=r"modules\.act\.params.*rcs\.modulation"):
        ActModule({"rcs": {"modulation": "sigma-delta"}}, ctx())
    with pytest.raises(ConfigError, match=r"invalid_command_policy"):
        ActModule({"invalid_command_policy": "ignore"}, ctx())
    with pytest.raises(ConfigError, match=r"main_engine\.throttle_min"):
        ActModule({"main_engine": {"throttle_min": 0.9, "throttle_max": 0.8}}, ctx())
    with pytest.raises(ModuleError, match=r"main_engine\.enabled"):
        ActModule({"main_engine": {"enabled": [True, True]}}, ctx())
    with pytest.raises(ModuleError, match=r"open_delay_s"):
        ActModule({"rcs": {"open_delay_s": 0.3}}, ctx())
