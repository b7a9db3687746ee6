"""Faults as scenario data (atlas_core.faults) and their application by the models that own
the units: the schema refuses a bad entry in one line; the ACT module's engines and thrusters
fail, and recover, as the physics of the fault says."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from atlas_act.module import ActModule
from atlas_act.testing import ideal_mapping
from atlas_core.config import ConfigError
from atlas_core.faults import FaultClock, parse_faults
from atlas_core.interfaces import T_ACT_TEL, T_GAUGE, T_ME, T_PROFILE, T_RCS
from atlas_core.module import RunContext
from atlas_io import cdr
from atlas_io.messages import MainEngineCommand, RcsCommand
from atlas_sim.run.scenario import parse, read_yaml_mapping

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
P = 250_000_000
DUE = frozenset([T_PROFILE, T_ACT_TEL])


def _scenario(faults):
    raw = dict(read_yaml_mapping(os.path.join(ROOT, "scenarios", "terminal.yaml")))
    raw["faults"] = faults
    return parse(raw, "terminal.yaml")


@pytest.mark.parametrize(
    "fault, message",
    [
        ({"unit": "main_engine.3", "mode": "off", "at_s": 1.0}, "faults[0].unit: main_engine needs an index 0..2"),
        ({"unit": "gyro", "mode": "dropout", "at_s": 1.0}, "faults[0].unit: unknown unit 'gyro'"),
        ({"unit": "imu", "mode": "melted", "at_s": 1.0}, "faults[0].mode: imu has no mode 'melted'"),
        ({"unit": "imu", "mode": "dropout", "at_s": 1.0, "colour": 1}, "faults[0].colour: unknown key"),
        ({"unit": "imu", "mode": "dropout"}, "faults[0]: give the trigger as at_s"),
        ({"unit": "rcs.2", "mode": "leak", "at_s": 1.0}, "faults[0].magnitude: this mode needs a magnitude"),
        ({"unit": "rcs.2", "mode": "leak", "at_s": 1.0, "magnitude": 2.0}, "expected a fraction in [0, 1]"),
        ({"unit": "imu", "mode": "dropout", "at_s": 1.0, "magnitude": 2.0}, "this mode has no magnitude"),
        (
            {"unit": "main_engine.0", "mode": "off", "when": {"altitude_below_m": 100.0}},
            "the main_engine model does not see the altitude",
        ),
        ({"unit": "doppler", "mode": "dropout", "when": {"phase": "braking"}}, "faults[0].when.phase: unknown"),
    ],
)
def test_a_bad_fault_entry_is_refused_naming_it(fault, message):
    with pytest.raises(ConfigError) as e:
        _scenario([fault])
    assert message in str(e.value)


def test_the_schema_reads_yaml_off_and_keeps_every_field():
    scen = _scenario(
        [
            {"unit": "main_engine.1", "mode": False, "at_s": 10.0},  # YAML 1.1: a bare off is false
            {"unit": "imu", "mode": "gyro_bias_step", "at_s": 2.5, "duration_s": 4.0, "magnitude": [0.05, 0, 0]},
            {"unit": "radar_altimeter", "mode": "dropout", "when": {"altitude_below_m": 500.0}},
        ]
    )
    f0, f1, f2 = scen.faults
    assert (f0.kind, f0.number, f0.mode, f0.owner, f0.t_start_ns, f0.duration_ns) == (
        "main_engine",
        1,
        "off",
        "act",
        10_000_000_000,
        None,
    )
    assert (f1.owner, f1.duration_ns, f1.magnitude) == ("sen", 4_000_000_000, (0.05, 0.0, 0.0))
    assert (f2.t_start_ns, f2.altitude_below_m) == (None, 500.0)


def test_the_command_line_refuses_a_bad_fault_in_one_line_with_exit_2(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "atlas_sim.cli",
            "run",
            os.path.join(ROOT, "scenarios", "terminal.yaml"),
            "--out",
            str(tmp_path / "run"),
            "--set",
            "faults=[{unit: star_tracker, mode: sunburn, at_s: 3}]",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "faults[0].mode: star_tracker has no mode 'sunburn'" in lines[0]


def test_the_clock_starts_and_ends_faults_at_the_owners_steps():
    faults = parse_faults(
        [
            {"unit": "imu", "mode": "dropout", "at_s": 1.1, "duration_s": 0.5},
            {"unit": "doppler", "mode": "dropout", "when": {"altitude_below_m": 100.0}},
        ],
        3,
    )
    clock = FaultClock(faults)
    seen = []
    for k in range(20):
        t = k * P
        started, ended = clock.step(t, 200.0 - 10.0 * k)
        seen += [(t, "start", f.index) for f in started] + [(t, "end", f.index) for f in ended]
    # the dropout starts at the first step at or after 1.1 s (1.25 s) and lasts 0.5 s from it;
    # the altitude condition holds first at k = 11 (90 m)
    assert seen == [(1_250_000_000, "start", 0), (1_750_000_000, "end", 0), (2_750_000_000, "start", 1)]
    assert clock.idle is False and [f.index for f in clock.active] == [1]


# ---------------------------------------------------------------------- ACT applies them
def _act(faults):
    ctx = RunContext(
        name="act",
        seed=3,
        period_ns=P,
        offset_ns=0,
        output_period_ns={T_PROFILE: P, T_ACT_TEL: P, T_GAUGE: 4 * P},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
        faults=parse_faults(faults, 3),
    )
    return ActModule(ideal_mapping(), ctx)


def _fly(mod, n, on=(True, True, True), throttle=0.8, rcs=None):
    """n cycles of one constant command; per cycle (telemetry, profile, events)."""
    me = MainEngineCommand(on=list(on), throttle=np.array([throttle if o else 0.0 for o in on]))
    rc = RcsCommand(cycle_s=P / 1e9, on_time_s=np.zeros(24) if rcs is None else np.asarray(rcs, dtype=float))
    out = []
    for k in range(n):
        r = mod.step(k * P, {T_ME: [me], T_RCS: [rc]}, DUE)
        out.append((r.messages[T_ACT_TEL], r.messages[T_PROFILE], r.events))
    return out


def _events(cycles, kind):
    return [(k, json.loads(e.detail_json)) for k, (_t, _p, evs) in enumerate(cycles) for e in evs if e.kind == kind]


def test_engine_faults_lose_thrust_stop_the_engine_and_end_on_time():
    cycles = _fly(
        _act(
            [
                {"unit": "main_engine.0", "mode": "thrust_loss", "at_s": 10.0, "duration_s": 10.0, "magnitude": 0.3},
                {"unit": "main_engine.2", "mode": "off", "at_s": 10.0},
            ]
        ),
        120,
    )
    thrust = np.array([tel.thrust_me_n for tel, _p, _e in cycles])
    healthy = thrust[39, 1]  # settled, before the faults
    assert healthy > 0.0 and np.allclose(thrust[39], healthy, rtol=1e-12)
    # engine 0: 70 % of the healthy thrust once the lag has settled, back to 100 % after the 10 s
    assert thrust[79, 0] == pytest.approx(0.7 * healthy, rel=1e-6)
    assert thrust[119, 0] == pytest.approx(healthy, rel=1e-6)
    # engine 2: shut down as if commanded off, and stays off; engine 1 untouched
    assert thrust[79, 2] == 0.0 and thrust[119, 2] == 0.0
    assert np.allclose(thrust[40:, 1], healthy, rtol=1e-12)
    assert not cycles[79][0].me_on[2] and cycles[79][0].me_on[1]
    starts, ends = _events(cycles, "fault_start"), _events(cycles, "fault_end")
    assert starts == [
        (40, {"fault": 0, "unit": "main_engine.0", "mode": "thrust_loss", "magnitude": 0.3}),
        (40, {"fault": 1, "unit": "main_engine.2", "mode": "off"}),
    ]
    assert ends == [(80, {"fault": 0, "unit": "main_engine.0", "mode": "thrust_loss", "magnitude": 0.3})]


def test_a_stuck_engine_ignores_its_commands():
    mod = _act([{"unit": "main_engine.1", "mode": "stuck", "at_s": 5.0}])
    first = _fly(mod, 40, throttle=0.8)
    me = MainEngineCommand(on=[True, True, True], throttle=np.array([0.5, 0.5, 0.5]))
    later = [mod.step((40 + k) * P, {T_ME: [me]}, DUE).messages[T_ACT_TEL] for k in range(40)]
    assert later[-1].thrust_me_n[1] == pytest.approx(first[-1][0].thrust_me_n[1], rel=1e-9)
    assert later[-1].thrust_me_n[0] == pytest.approx(later[-1].thrust_me_n[1] * 0.5 / 0.8, rel=1e-3)


def _profile(p):
    return np.concatenate([p.force_start_b_n, p.force_end_b_n, p.torque_start_b_nm, p.torque_end_b_nm])


def test_a_thruster_stuck_off_gives_what_not_commanding_it_gives():
    on = np.zeros(24)
    on[[3, 7]] = 0.1
    only7 = on.copy()
    only7[3] = 0.0
    failed = _fly(_act([{"unit": "rcs.3", "mode": "stuck_off", "at_s": 0.0}]), 8, on=(False,) * 3, rcs=on)
    healthy = _fly(_act([]), 8, on=(False,) * 3, rcs=only7)
    for (_t1, p1, _e1), (_t2, p2, _e2) in zip(failed, healthy):
        assert np.array_equal(p1.t_ns, p2.t_ns) and np.allclose(_profile(p1), _profile(p2), rtol=0, atol=1e-9)
    assert np.abs(_profile(failed[-1][1])).max() > 1.0  # thruster 7 still fires


@pytest.mark.parametrize("mode, magnitude, fraction", [("stuck_on", None, 1.0), ("leak", 0.4, 0.4)])
def test_a_thruster_stuck_on_or_leaking_fires_whatever_it_is_commanded(mode, magnitude, fraction):
    fault = {"unit": "rcs.5", "mode": mode, "at_s": 0.0}
    if magnitude is not None:
        fault["magnitude"] = magnitude
    failed = _fly(_act([fault]), 8, on=(False,) * 3)  # nothing commanded
    cmd = np.zeros(24)
    cmd[5] = fraction * P / 1e9
    healthy = _fly(_act([]), 8, on=(False,) * 3, rcs=cmd)
    for (t1, p1, _e1), (t2, p2, _e2) in zip(failed, healthy):
        assert np.array_equal(p1.t_ns, p2.t_ns) and np.allclose(_profile(p1), _profile(p2), rtol=0, atol=1e-9)
        assert np.allclose(t1.rcs_on_time_s, t2.rcs_on_time_s)
    assert failed[-1][0].rcs_on_time_s[5] > 0.0


# ---------------------------------------------------------------------- SEN applies them
def _sen_run(faults, n=120, alt0=620.0):
    """A SenModule down a hand-made vertical descent (17 m/s, 8 Hz) with these faults; per step
    {topic: msg} and the events."""
    from atlas_core.frames import Site
    from atlas_core.interfaces import T_IMU_IDEAL, T_TRUTH
    from atlas_io.messages import ImuIdeal, header
    from atlas_sen.module import SenModule
    from atlas_sen.synthetic import pose_at, truth_msg, vertical_attitude
    from tests.test_sen_module import PERIODS, SITE

    site = Site(SITE["lat_deg"], SITE["lon_deg"], SITE["height_m"])
    ctx = RunContext(
        name="sen",
        seed=11,
        period_ns=125_000_000,
        offset_ns=0,
        output_period_ns=dict(PERIODS),
        site=SITE,
        faults=parse_faults(faults, 3),
    )
    m = SenModule({}, ctx)
    steps, events = [], []
    for k in range(n):
        t_ns = k * 125_000_000
        t = t_ns * 1e-9
        pose = pose_at(site, t, [20.0 - 0.5 * t, 5.0, alt0 - 17.0 * t], [-0.5, 0.0, -17.0], vertical_attitude(0.2))
        imu = ImuIdeal(
            header=header(t_ns), dt_s=0.125, dtheta_b_rad=np.array([1.25e-4, 0.0, 0.0]), dv_b_mps=np.array([0.2, 0, 0])
        )
        due = frozenset(tp for tp, per in PERIODS.items() if t_ns % per == 0)
        r = m.step(t_ns, {T_TRUTH: [truth_msg(pose, t_ns)], T_IMU_IDEAL: [imu] if k else []}, due)
        steps.append(r.messages)
        events += [(t_ns, e.kind, json.loads(e.detail_json)) for e in r.events]
    return steps, events


def _by_topic(steps, topic):
    return [(k, s[topic]) for k, s in enumerate(steps) if topic in s]


def test_sensor_faults_change_only_the_failed_sensor_and_exactly_by_the_fault():
    from atlas_core.frames import qconj, qmul, rotvec_from_quat
    from atlas_core.interfaces import T_CRATERS, T_DOPPLER, T_IMU, T_LALT, T_RALT, T_ST, T_VO

    healthy, _ = _sen_run([])
    faults = [
        {"unit": "imu", "mode": "gyro_bias_step", "at_s": 2.0, "duration_s": 3.0, "magnitude": [0.05, -0.02, 0.0]},
        {"unit": "star_tracker", "mode": "bias", "at_s": 1.0, "magnitude": [0.0, 0.0, 0.1]},
        {"unit": "radar_altimeter", "mode": "dropout", "when": {"altitude_below_m": 500.0}},
        {"unit": "doppler", "mode": "beam_lost", "at_s": 0.0, "magnitude": 1},
    ]
    failed, events = _sen_run(faults)
    # untouched sensors: the same bits (each sensor draws as in a healthy run)
    for topic in (T_LALT, T_CRATERS, T_VO):
        for (k, a), (_k, b) in zip(_by_topic(healthy, topic), _by_topic(failed, topic)):
            assert cdr.encode(a) == cdr.encode(b), (topic, k)
    # the IMU: a rate bias of exactly the magnitude over [2 s, 5 s)
    for (k, a), (_k, b) in zip(_by_topic(healthy, T_IMU), _by_topic(failed, T_IMU)):
        d = (np.asarray(b.dtheta_b_rad) - np.asarray(a.dtheta_b_rad)) / a.dt_s if a.valid else np.zeros(3)
        want = np.array([0.05, -0.02, 0.0]) * np.pi / 180.0 if 16 <= k < 40 else np.zeros(3)
        assert np.allclose(d, want, rtol=0, atol=1e-12), k
        assert np.array_equal(a.dv_b_mps, b.dv_b_mps)
    # the star tracker: rotated by 0.1 deg about body z from 1 s on
    for (k, a), (_k, b) in zip(_by_topic(healthy, T_ST), _by_topic(failed, T_ST)):
        if a.valid and k >= 8:
            e = rotvec_from_quat(qmul(qconj(np.asarray(a.q_ib_meas)), np.asarray(b.q_ib_meas)))
            assert np.allclose(e, [0.0, 0.0, 0.1 * np.pi / 180.0], atol=1e-12)
    # the radar altimeter: invalid from the first step below 500 m (7.125 s: 498.9 m) on; its
    # first sample after that is at 7.25 s, the 30th
    valid = [b.valid for _k, b in _by_topic(failed, T_RALT)]
    assert all(valid[:29]) and not any(valid[29:])
    # the Doppler: beam 1 never valid, the rest as healthy
    for (_k, a), (_k2, b) in zip(_by_topic(healthy, T_DOPPLER), _by_topic(failed, T_DOPPLER)):
        assert list(b.beam_valid) == [v and i != 1 for i, v in enumerate(a.beam_valid)]
    kinds = [(t, kind, d["fault"]) for t, kind, d in events if kind.startswith("fault_")]
    assert kinds == [
        (0, "fault_start", 3),
        (1_000_000_000, "fault_start", 1),
        (2_000_000_000, "fault_start", 0),
        (5_000_000_000, "fault_end", 0),
        (7_125_000_000, "fault_start", 2),
    ]


# ---------------------------------------------------------------------- in the loop
TERMINAL_FAULTS = [
    {"unit": "main_engine.0", "mode": "thrust_loss", "at_s": 20.0, "magnitude": 0.2},
    {"unit": "rcs.5", "mode": "leak", "at_s": 10.0, "duration_s": 30.0, "magnitude": 0.1},
    {"unit": "doppler", "mode": "bias", "when": {"altitude_below_m": 150.0}, "magnitude": 0.05},
    {"unit": "star_tracker", "mode": "dropout", "at_s": 30.0, "duration_s": 10.0},
]


@pytest.mark.slow
def test_faulted_runs_give_the_same_bag_composed_and_distributed_and_list_the_faults(tmp_path):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.modes.distributed import run_distributed

    scen = _scenario(TERMINAL_FAULTS)
    c = run_composed(scen, str(tmp_path / "c"))
    d = run_distributed(scen, str(tmp_path / "d"))
    assert c["outcome"] == d["outcome"] == "landed", (c["reason"], d["reason"])
    assert c["digest"] == d["digest"]
    with open(tmp_path / "d" / "summary.json") as fh:
        summary = json.load(fh)
    events = summary["events"]
    assert [f["unit"] for f in summary["faults"]["faults"]] == ["main_engine.0", "rcs.5", "doppler", "star_tracker"]
    got = [(e["t_s"], e["source"], e["kind"], e["detail"]["fault"]) for e in events if e["kind"].startswith("fault_")]
    assert got == [
        (10.0, "act", "fault_start", 1),
        (20.0, "act", "fault_start", 0),
        (20.125, "sen", "fault_start", 2),
        (30.0, "sen", "fault_start", 3),
        (40.0, "act", "fault_end", 1),
        (40.0, "sen", "fault_end", 3),
    ]
    # without the faults, the same scenario gives another bag (they act)
    assert run_composed(_scenario(None), str(tmp_path / "h"))["digest"] != c["digest"]


@pytest.mark.parametrize("name", sorted(os.listdir(os.path.join(ROOT, "campaigns", "faults"))))
def test_the_fault_campaigns_disperse_the_fault_and_validate(name):
    from atlas_sim.montecarlo.campaign import dispersed_values, load_campaign, validate_run

    camp = load_campaign(os.path.join(ROOT, "campaigns", "faults", name))  # every path and spec checked
    paths = [p for p in camp.dispersions if p.startswith("faults.")]
    assert paths, "a fault campaign disperses its fault"
    seen = {p: {repr(dispersed_values(camp, k)[p]) for k in range(12)} for p in paths}
    assert all(len(v) > 1 for v in seen.values()), seen  # the runs differ in their fault
    for k in range(3):  # and each run's scenario carries the fault as drawn
        f = validate_run(camp, k).faults[0]
        got = dispersed_values(camp, k)
        if "faults.0.unit" in got:
            assert f.unit == got["faults.0.unit"]
        if "faults.0.at_s" in got:
            assert f.t_start_ns == round(got["faults.0.at_s"] * 1e9)


def test_the_fault_timeline_gives_latency_isolation_and_false_alarms():
    from atlas_sim.analysis.faults import fault_timeline, table_columns, timeline_lines

    def ev(t, kind, **d):
        return {"t_s": t, "source": "x", "kind": kind, "detail": d}

    events = [
        ev(1.0, "fdir", unit="star_tracker", action="recovered"),  # a healthy sensor's filter recovery
        ev(2.0, "fdir", unit="radar_altimeter", action="isolated"),  # no fault: a false alarm
        ev(10.0, "fault_start", fault=0, unit="main_engine.1", mode="off"),
        ev(10.6, "fdir", unit="main_engine.2", action="detected"),  # the right kind, the wrong engine
        ev(11.0, "fdir", unit="main_engine.1", action="isolated"),  # the first detection counts
        ev(20.0, "fault_start", fault=1, unit="imu", mode="dropout"),
        ev(25.0, "fault_end", fault=1, unit="imu", mode="dropout"),
        ev(28.0, "fdir", unit="imu", action="detected"),  # within the grace after its end
        ev(40.0, "fault_start", fault=2, unit="doppler", mode="bias", magnitude=0.1),
    ]
    tl = fault_timeline(events)
    f0, f1, f2 = tl["faults"]
    assert (f0["latency_s"], f0["isolated_unit"], f0["isolated_right"]) == (pytest.approx(0.6), "main_engine.2", False)
    assert (f1["latency_s"], f1["isolated_right"], f1["t_end_s"]) == (8.0, True, 25.0)
    assert f2["detected_s"] is None
    assert (tl["false_alarms"], tl["detected"], tl["missed"]) == (1, 2, 1)
    assert [e["false_alarm"] for e in tl["fdir"]] == [False, True, False, False, False]
    cols = table_columns(tl)
    assert (cols["fault_unit"], cols["fault_detected"], cols["fdir_false_alarms"]) == ("main_engine.1", True, 1)
    assert cols["fault_latency_s"] == pytest.approx(0.6) and cols["fault_isolated_right"] is False
    text = "\n".join(timeline_lines(tl))
    assert "isolated main_engine.2 (WRONG)" in text and "FALSE ALARM" in text and "missed faults: 1" in text
    assert fault_timeline([ev(1.0, "mode")]) is None
    assert table_columns(None)["fault_detected"] is False


# ---------------------------------------------------------------------- link faults: the lockstep's
def _delivery_by_definition(plan, topic, consumer, t):
    """Messages of ``topic`` the consumer has at its step t, from the definition: message k
    produced at tau_k is seen from tau_k + latency (+ d while the delay acts), never before the
    one ahead of it (a link keeps its order); the same instant's later producer at the next step."""
    ln = plan.links[topic]
    d = plan.delays.get(topic)
    seen_at, last = [], -(10**30)
    tau = ln.offset_ns
    while tau <= t:
        extra = d[2] if d is not None and d[0] <= tau and (d[1] is None or tau < d[1]) else 0
        s = max(tau + ln.latency_ns + extra, last)
        seen_at.append(s)
        last = s
        tau += ln.period_ns
    later = ln.latency_ns == 0 and plan.order[ln.producer] >= plan.order[consumer]
    return sum(
        1
        for k, s in enumerate(seen_at)
        if s < t or (s == t and not (later and s - ln.offset_ns - k * ln.period_ns == 0))
    )


@pytest.mark.parametrize(
    "fault",
    [
        {
            "unit": "link",
            "topic": "/atlas/sen/imu",
            "mode": "delayed",
            "at_s": 20.0,
            "duration_s": 5.0,
            "magnitude": 0.5,
        },
        {"unit": "link", "topic": "/atlas/sen/star_tracker", "mode": "delayed", "at_s": 3.1, "magnitude": 0.375},
        {
            "unit": "link",
            "topic": "/atlas/gnc/me_cmd",
            "mode": "delayed",
            "at_s": 1.0,
            "duration_s": 0.2,
            "magnitude": 1.0,
        },
    ],
)
def test_a_delayed_link_delivers_as_its_definition_says_at_every_stop(fault):
    from atlas_sim.run.schedule import Plan

    scen = _scenario([fault])
    plan = Plan(scen)
    topic = fault["topic"]
    consumer = plan.links[topic].consumers[0]
    healthy = Plan(_scenario(None))
    differ = 0
    for t in plan.stops():
        if t > 60_000_000_000:
            break
        for step in plan.instant(t):
            if step.module != consumer:
                continue
            c = dict(step.input_counts)[topic]
            assert c == _delivery_by_definition(plan, topic, consumer, t), t
            differ += c != dict(next(s for s in healthy.instant(t) if s.module == consumer).input_counts)[topic]
    assert differ > 0  # the delay acts


@pytest.mark.slow
def test_link_faults_reach_the_consumer_as_planned_in_both_modes(tmp_path):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.modes.distributed import run_distributed

    faults = [
        {
            "unit": "link",
            "topic": "/atlas/sen/star_tracker",
            "mode": "delayed",
            "at_s": 20.0,
            "duration_s": 5.0,
            "magnitude": 0.5,
        },
        {"unit": "link", "topic": "/atlas/gnc/me_cmd", "mode": "lost", "at_s": 30.0},
        {"unit": "link", "topic": "/atlas/sen/star_tracker", "mode": "outage", "at_s": 40.0, "duration_s": 3.0},
    ]
    scen = _scenario(faults)
    got = {"/atlas/sen/star_tracker": [], "/atlas/gnc/me_cmd": []}

    def monitor(rec):  # the runtime's hook: what each module was handed
        for tp, msgs in rec.inbox.items():
            if tp in got:
                got[tp] += [(rec.t_ns, m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec) for m in msgs]

    c = run_composed(scen, str(tmp_path / "c"), monitor=monitor)
    d = run_distributed(scen, str(tmp_path / "d"))
    assert c["outcome"] == d["outcome"] == "landed" and c["digest"] == d["digest"]
    from atlas_sim.run.schedule import Plan

    lat = Plan(scen).links["/atlas/sen/star_tracker"].latency_ns
    st = got["/atlas/sen/star_tracker"]
    late = [(t, s) for t, s in st if t - s > lat]  # later than the link's own latency
    assert late and all(20e9 <= s < 25e9 + 0.5e9 for _t, s in late)
    assert max(t - s for t, s in late) == lat + 500_000_000
    assert not [s for _t, s in st if 40e9 <= s < 43e9]  # the outage: none of those handed over
    stamps = [s for _t, s in got["/atlas/gnc/me_cmd"]]
    assert 30_000_000_000 not in stamps and 29_750_000_000 in stamps and 30_250_000_000 in stamps
    with open(tmp_path / "d" / "summary.json") as fh:
        kinds = [
            (e["kind"], e["detail"].get("topic")) for e in json.load(fh)["events"] if e["kind"].startswith("fault")
        ]
    assert kinds == [
        ("fault_start", "/atlas/sen/star_tracker"),
        ("fault_end", "/atlas/sen/star_tracker"),
        ("fault_start", "/atlas/gnc/me_cmd"),
        ("fault_start", "/atlas/sen/star_tracker"),
        ("fault_end", "/atlas/sen/star_tracker"),
    ]


@pytest.mark.slow
def test_an_abort_of_the_flight_software_ends_both_modes_at_the_same_instant(tmp_path):
    # the GNC's terminal event is seen by the distributed master after the next instant has
    # started (the lookahead): the run still ends at the abort's instant, and the bag is the same
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.modes.distributed import run_distributed

    scen = _scenario([{"unit": "main_engine.0", "mode": "off", "at_s": 20.0}])  # the approach pair broken
    c = run_composed(scen, str(tmp_path / "c"))
    d = run_distributed(scen, str(tmp_path / "d"))
    assert c["outcome"] == d["outcome"] == "abort_engine_out", (c["reason"], d["reason"])
    assert c["digest"] == d["digest"] and c["messages"] == d["messages"]
    with open(tmp_path / "d" / "summary.json") as fh:
        tl = json.load(fh)["faults"]
    f = tl["faults"][0]
    assert f["isolated_right"] and 0.0 < f["latency_s"] <= 1.0 and tl["false_alarms"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["gyro_bias_step", "star_tracker_blinded", "altimeter_lost"])
def test_the_sensor_fault_scenarios_land_within_the_criteria(tmp_path, name):
    # (the engine and thruster scenarios are flown by tests/test_fdir_engine.py and test_fdir_rcs.py)
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    s = run_composed(load(os.path.join(ROOT, "scenarios", "faults", f"{name}.yaml")), str(tmp_path / "run"))
    with open(tmp_path / "run" / "summary.json") as fh:
        summary = json.load(fh)
    assert s["outcome"] == "landed" and summary["touchdown"]["within_criteria"], summary["touchdown"]
    assert [f["unit"] for f in summary["faults"]["faults"]] == [load_unit(name)]
    assert summary["faults"]["false_alarms"] == 0


def load_unit(name):
    from atlas_core.faults import parse_faults
    from atlas_sim.run.scenario import read_yaml_mapping

    raw = read_yaml_mapping(os.path.join(ROOT, "scenarios", "faults", f"{name}.yaml"))
    return parse_faults(raw["faults"], 3)[0].unit
