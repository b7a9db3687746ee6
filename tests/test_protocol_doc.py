"""atlas_msgs/LOCKSTEP.md states what the code does: the standard interface table, the
ATLAS_EXPECT_SUBSCRIBERS rule, the timeouts and graces of the master."""

import os
import re

from atlas_core.interfaces import STANDARD_LINKS
from atlas_sim.ros import master
from atlas_sim.run.scenario import load
from atlas_sim.run.schedule import Plan
from tests.helpers import ROOT, atlas

DOC = open(os.path.join(ROOT, "atlas_msgs", "LOCKSTEP.md")).read()


def test_the_interface_table_is_the_standard_interface():
    rows = {}
    for line in DOC.splitlines():
        m = re.match(
            r"\| `(/atlas/[a-z_/]+)` \| `(\w+/msg/\w+)` \| ([^|]+) \| ([^|]+) \| ([^|]+) \| ([^|]+) \| (yes|no)([^|]*)\|",
            line,
        )
        if m:
            rows[m.group(1)] = m.groups()[1:]
    assert set(rows) == {l.topic for l in STANDARD_LINKS}
    for l in STANDARD_LINKS:
        ty, prod, cons, period, latency, enabled, by = rows[l.topic]
        # an optional role's part: "sen, or vis if present" takes the link over, "vis if present" consumes it
        assert ty == l.type and prod.strip() == l.producer + (
            f", or {l.taken_over_by} if present" * bool(l.taken_over_by)
        )
        optional = tuple(f"{r} if present" for r in l.optional_consumers)
        assert cons.strip() == (", ".join(l.consumers + optional) or "(recorded only)")
        assert period.strip() == ("module period" if l.period_s is None else f"{l.period_s:g} s")
        assert latency.strip() == f"{l.latency_s:g} s"
        assert (enabled == "yes") == l.enabled
        assert by.strip() == (f"(yes with `{l.enabled_by}`)" if l.enabled_by else "")


def test_expected_subscribers_as_documented():
    plan = Plan(load(os.path.join(ROOT, "scenarios", "terminal.yaml")))
    e = master.expected_subscribers(plan, "gnc")
    assert e == {
        "/atlas/gnc/me_cmd": 2,
        "/atlas/gnc/rcs_cmd": 2,
        "/atlas/gnc/telemetry": 1,
        "/atlas/events": 1,
        "/atlas/lockstep/done": 1,
    }  # Done: the master (the recorder has the event counts from the Steps)
    assert "| `/atlas/lockstep/done` | 1 (the master) |" in DOC
    alone = master.expected_subscribers(plan, "gnc", consumers_of=lambda _t: 0)
    assert {v for t, v in alone.items() if t != "/atlas/lockstep/done"} == {1}


def test_timeouts_and_graces_are_the_documented_ones():
    assert master.POLL_S == 0.05 and "within 50 ms" in DOC
    assert master.GRACE_S == 2.0 and master.ABORT_GRACE_S == 0.5 and master.KILL_AFTER_S == 2.0
    assert "| a node's exit after the recorder is done | 2 s (0.5 s after an abort" in DOC
    assert master.RECORDER_WAIT_S == 10.0 and "at most 10 s" in DOC
    assert master.SETTLE_S == 0.25 and "before the shutdown Step (DDS repairs" in DOC
    from atlas_sim.ros import node

    assert node.FLUSH_LIMIT_S == 1.0 and "at most 1 s in all" in DOC
    assert node.REGISTER_PERIOD_S == 0.2 and "every 0.2 s" in DOC
    scen = load(os.path.join(ROOT, "scenarios", "terminal.yaml"))
    assert scen.handshake_timeout_s == 60.0 and scen.watchdog_s == 5.0
    assert "| 60 s | scenario `handshake_timeout_s` |" in DOC and "| 5 s | scenario `watchdog_s` |" in DOC


def test_plan_lists_each_node_interface_and_the_disabled_links():
    r = atlas("run", os.path.join(ROOT, "scenarios", "terminal.yaml"), "--plan")
    assert r.returncode == 0, r.stderr
    assert "disabled links" in r.stdout and "/atlas/sen/hda" in r.stdout.split("disabled links")[1]
    gnc = r.stdout.split("  gnc (role gnc)")[1].split("  act (role act)")[0]
    assert "publishes     /atlas/gnc/me_cmd" in gnc and "expect 2 subscribers (act, recorder)" in gnc
    assert "subscribes to /atlas/sen/doppler" in gnc and "/atlas/sen/hda" not in gnc
