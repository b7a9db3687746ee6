"""Protocol breaches of a node end the run `aborted`, naming the node, the step and the topic.

A GNC written like an outside node (tests/misbehaving_node.py, rclpy and atlas_msgs only)
flies tests/scenarios/falling.yaml and breaks the protocol at step 40 (t = 5 s; its
/atlas/gnc/me_cmd is due every other step, and at step 40). Truth is the plan of the
scenario: at step 40 the cumulative count of /atlas/gnc/me_cmd must be 21. Each run must
end with outcome aborted, a reason that names gnc (or the node the breach shows up in
first), the step and the topic, a non-zero exit status, and a closed bag that rosbags and
mcap both read with the counts of the summary.
"""

import os
import time

import pytest

from tests.helpers import FALLING, atlas, summary
from tests.test_framework_runs import read_bag_anyreader, read_bag_mcap

NODE = "python tests/misbehaving_node.py"
STEP = 40
ME = "/atlas/gnc/me_cmd"
SHORT = "t_max_s=8.0"  # a breach the run flies past: 3 s beyond step 40 are enough to end it
# LOCKSTEP.md: a process exit is noticed within 50 ms and the run ends at once; idle, 13-100 ms
# here. The bound is for a loaded machine (the suite's other worker), well under the 5 s
# watchdog a death that was not noticed would wait for
DEATH_NOTICED_S = 2.0


def breach_run(tmp_path, breach, mode="distributed", step=STEP, sets=()):
    out = tmp_path / f"{breach}-{mode}"
    r = atlas(
        "run",
        FALLING,
        "--mode",
        mode,
        "--gnc-command",
        NODE,
        "--out",
        str(out),
        "--quiet",
        *(a for kv in sets for a in ("--set", kv)),
        env={**os.environ, "ATLAS_BREACH": breach, "ATLAS_BREACH_STEP": str(step)},
        timeout=120,
    )
    t_end = time.time()
    s = summary(out)
    return r, s, out, t_end


def assert_aborted_with_readable_bag(r, s, out):
    assert r.returncode == 1, r.stdout + r.stderr
    assert s["outcome"] == "aborted"
    counts = read_bag_anyreader(out / "bag")
    assert counts == {k: v for k, v in s["messages"].items() if v}
    assert read_bag_mcap(out / "bag") == counts


@pytest.mark.parametrize(
    "breach,words",
    [
        ("extra", ["published more than the due messages", "cumulative count 22", "requires 21"]),
        ("skip", ["did not publish its due output", "cumulative count 20", "requires 21"]),
        ("miscount", ["cumulative count 22", "requires 21"]),
        ("zero_counts", ["wrong published count", "cumulative count 0", "requires 21"]),
    ],
)
def test_a_done_that_disagrees_with_the_plan_aborts_at_that_step(tmp_path, breach, words):
    r, s, out, _ = breach_run(tmp_path, breach)
    assert_aborted_with_readable_bag(r, s, out)
    assert s["reason"].startswith(f"node gnc at step {STEP} (t = 5.000000 s)"), s["reason"]
    assert ME in s["reason"]
    for w in words:
        assert w in s["reason"], s["reason"]
    # nothing past the breach: DKE never started an instant beyond step 41
    assert s["messages"]["/atlas/dke/truth"] <= STEP + 2


def test_an_extra_message_hidden_from_done_is_caught_by_the_recorder_counts(tmp_path):
    # GIVEN a node that publishes a second command at step 40 and reports the planned counts
    r, s, out, _ = breach_run(tmp_path, "extra_hidden", sets=(SHORT,))
    # THEN the run flies to its end, and the recorder's counts disagree with the plan
    assert_aborted_with_readable_bag(r, s, out)
    assert f"holds {s['messages'][ME]} messages on {ME}" in s["reason"]
    assert "node gnc published more than its due outputs" in s["reason"]
    assert f"step {STEP}" in s["reason"] and "t = 5.000000 s" in s["reason"]


def test_a_skipped_output_hidden_from_done_is_blamed_on_its_producer(tmp_path):
    r, s, out, _ = breach_run(tmp_path, "skip_hidden", sets=(SHORT, "watchdog_s=2.0"))
    assert_aborted_with_readable_bag(r, s, out)
    assert s["reason"].startswith(f"node gnc reported 21 messages on {ME}"), s["reason"]
    assert f"step {STEP} (t = 5.000000 s)" in s["reason"]


def test_a_stall_is_blamed_on_the_stalled_node_and_its_step(tmp_path):
    r, s, out, t_end = breach_run(tmp_path, "stall", sets=("watchdog_s=2.0",))
    assert_aborted_with_readable_bag(r, s, out)
    assert s["reason"].startswith(f"node gnc did not finish step {STEP} (t = 5.000000 s) within the 2 s watchdog")
    assert ME in s["reason"]


@pytest.mark.parametrize(
    "breach,when",
    [
        (
            "exit_mid_step",
            f"(exit status 3) during step {STEP} (t = 5.000000 s), before reporting its due outputs {ME}",
        ),
        ("die_early", "(exit status 4) before registering"),
        ("die_matched", "(exit status 5) before registering"),
        ("die_registered", "(exit status 6)"),
    ],
)
def test_a_death_in_any_phase_ends_the_run_at_once_naming_node_and_step(tmp_path, breach, when):
    r, s, out, t_end = breach_run(tmp_path, breach)
    assert_aborted_with_readable_bag(r, s, out)
    assert s["reason"].startswith(f"node gnc died {when}"), s["reason"]
    died = float((out / "breach_time").read_text())
    # from the death, or from when the master's participant was up if the node died before it
    # (the processes start first: a loaded machine can take a second to start them)
    assert s["abort_wall_time"] - max(died, s["watch_wall_time"]) < DEATH_NOTICED_S


def test_hybrid_mode_catches_the_same_breach(tmp_path):
    r, s, out, _ = breach_run(tmp_path, "extra", mode="hybrid")
    assert_aborted_with_readable_bag(r, s, out)
    assert s["mode"] == "hybrid"
    assert s["reason"].startswith(f"node gnc at step {STEP} (t = 5.000000 s)") and ME in s["reason"]
