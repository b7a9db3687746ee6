"""The lockstep messages through the generated codec (atlas_io.cdr) against rclpy's own
serializer, and the Done check against counts worked out by hand from the plan."""

import pytest
from atlas_msgs.msg import Done, Step, StepItem
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header

from atlas_sim.ros import lockstep
from atlas_sim.ros.lockstep import DoneInfo, ProtocolError, check_done
from atlas_sim.run.scenario import load
from atlas_sim.run.schedule import ModuleStep, Plan
from tests.helpers import FALLING

STEPS = [
    [],
    [ModuleStep("gnc", frozenset(), ())],
    [ModuleStep("dke", frozenset({"/a", "/bb"}), (("/x", 3), ("/yy", 0)))],
    [
        ModuleStep("dke", frozenset({"/a"}), ()),
        ModuleStep("sen", frozenset(), (("/q", 5),)),
        ModuleStep("act", frozenset({"/z"}), (("/q", 1), ("/r", 2))),
    ],
]


def _header(t_ns):
    return Header(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000), frame_id="")


def _rclpy_step(t_ns, index, items, shutdown=False, reason=""):
    """The Step as an rclpy message, built from LOCKSTEP.md: items (module, due, ((topic, count), ...))."""
    return Step(
        header=_header(t_ns),
        t_ns=t_ns,
        index=index,
        shutdown=shutdown,
        reason=reason,
        items=[
            StepItem(
                module=m,
                due_outputs=sorted(due),
                input_topics=[tp for tp, _ in counts],
                input_counts=[c for _, c in counts],
            )
            for m, due, counts in items
        ],
    )


@pytest.mark.parametrize("t_ns", [0, 1_500_000_001, 978_000_000_000])
@pytest.mark.parametrize("steps", STEPS)
def test_step_bytes_decode_with_rclpy_and_back(t_ns, steps):
    b = lockstep.encode_step(t_ns, 7, steps)
    ref = _rclpy_step(t_ns, 7, [(s.module, s.due_outputs, s.input_counts) for s in steps])
    assert deserialize_message(b, Step) == ref
    assert len(b) == len(bytes(serialize_message(ref)))  # same layout (padding included)
    s = lockstep.decode_step(bytes(serialize_message(ref)))
    assert (s.t_ns, s.index, s.shutdown) == (t_ns, 7, False)
    assert s.items == {x.module: (x.due_outputs, x.input_counts) for x in steps}


@pytest.mark.parametrize("expected", [{}, {"/a": 3, "/clock": 4}])
def test_shutdown_step(expected):
    b = lockstep.encode_shutdown(5, 6, "why", expected)
    assert deserialize_message(b, Step) == _rclpy_step(
        5, 6, [("__recorder__", (), sorted(expected.items()))], shutdown=True, reason="why"
    )
    s = lockstep.decode_step(b)
    assert (
        s.shutdown and s.reason == "why" and s.items == {"__recorder__": (frozenset(), tuple(sorted(expected.items())))}
    )


@pytest.mark.parametrize("published", [{}, {"/a": 1}, {"/atlas/gnc/me_cmd": 4, "/atlas/events": 0, "/x": 123}])
@pytest.mark.parametrize("error", ["", "boom"])
def test_done_bytes_both_ways(published, error):
    topics = sorted(published)
    ref = Done(
        header=_header(1_250_000_000),
        module="gnc",
        index=9,
        t_ns=1_250_000_000,
        compute_ns=1234,
        output_topics=topics,
        published_counts=[published[t] for t in topics],
        terminate=True,
        outcome="landed",
        error=error,
    )
    d = lockstep.decode_done(bytes(serialize_message(ref)))
    assert (d.module, d.index, d.t_ns, d.compute_ns) == ("gnc", 9, 1_250_000_000, 1234)
    assert d.counts == published and d.terminate and d.outcome == "landed" and d.error == error
    b = lockstep.encode_done("gnc", 1_250_000_000, 9, 1234, published, True, "landed", error)
    assert deserialize_message(b, Done) == ref


def test_malformed_done_is_refused():
    with pytest.raises(ValueError):
        lockstep.decode_done(b"\x00\x01\x00\x00\x05")


# falling.yaml: gnc every 0.125 s, /atlas/gnc/me_cmd every 0.25 s from t = 0:
# after the instant t = 5 s (step 40) 21 commands, after t = 5.125 s still 21.
def done(counts, t_ns=5_000_000_000, index=40):
    return DoneInfo("gnc", index, t_ns, 0, counts, False, "", "")


def test_check_done_accepts_the_planned_counts():
    plan = Plan(load(FALLING))
    check_done(plan, done({"/atlas/gnc/me_cmd": 21, "/atlas/events": 3}), 5_000_000_000)
    check_done(plan, done({"/atlas/gnc/me_cmd": 21}, 5_125_000_000, 41), 5_125_000_000)


@pytest.mark.parametrize(
    "counts,words",
    [
        (
            {"/atlas/gnc/me_cmd": 22},
            "published more than the due messages on /atlas/gnc/me_cmd: cumulative count 22, "
            "the plan requires 21 (1 due at this step)",
        ),
        ({"/atlas/gnc/me_cmd": 20}, "did not publish its due output on /atlas/gnc/me_cmd: cumulative count 20"),
        ({"/atlas/gnc/me_cmd": 0}, "reported a wrong published count on /atlas/gnc/me_cmd: cumulative count 0"),
        ({}, "its Done does not report /atlas/gnc/me_cmd (expected a cumulative count of 21)"),
        (
            {"/atlas/gnc/me_cmd": 21, "/atlas/gnc/rcs_cmd": 1},
            "published 1 message(s) on /atlas/gnc/rcs_cmd, which is not an output of its role",
        ),
    ],
)
def test_check_done_names_node_step_topic_and_counts(counts, words):
    plan = Plan(load(FALLING))
    with pytest.raises(ProtocolError) as e:
        check_done(plan, done(counts), 5_000_000_000)
    assert str(e.value).startswith("node gnc at step 40 (t = 5.000000 s): ")
    assert words in str(e.value)


def test_check_done_refuses_a_wrong_instant():
    plan = Plan(load(FALLING))
    with pytest.raises(ProtocolError, match="t_ns = 5125000000, the step is at t_ns = 5000000000"):
        check_done(plan, done({"/atlas/gnc/me_cmd": 21}, 5_125_000_000), 5_000_000_000)
