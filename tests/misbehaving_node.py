#!/usr/bin/env python3
"""A GNC node for tests/scenarios/falling.yaml that breaks the lockstep protocol on purpose.

Written like an outside node (rclpy and atlas_msgs only, after atlas_msgs/LOCKSTEP.md).
It behaves until the Step with index ATLAS_BREACH_STEP, then does ATLAS_BREACH:

    extra           publish a second /atlas/gnc/me_cmd in that step (and count both in Done)
    extra_hidden    publish a second /atlas/gnc/me_cmd, and report the planned counts from then on
    skip            publish nothing in that step, and say so in Done
    skip_hidden     publish nothing in that step, and report the planned counts from then on
    miscount        publish correctly, report a count one too high
    zero_counts     publish correctly, report every count as 0
    stall           never answer that step (the process stays alive)
    exit_mid_step   exit with status 3 in that step, before publishing
    die_early       exit with status 4 at start-up, before creating anything
    die_matched     exit with status 5 once matched, before registering
    die_registered  exit with status 6 after registering, before the first Step
    none            behave (the reference)
"""

import json
import os
import time
from collections import deque

import rclpy
from ament_index_python.packages import get_package_share_directory
from atlas_msgs.msg import Altimeter, Done, MainEngineCommand, Register, Step
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
IN_TOPIC, OUT_TOPIC, EVENTS = "/atlas/sen/radar_altimeter", "/atlas/gnc/me_cmd", "/atlas/events"
G_MOON, MASS_KG, THRUST_MAX_N = 1.62, 1000.0, 3000.0
BREACH = os.environ.get("ATLAS_BREACH", "none")
BREACH_STEP = int(os.environ.get("ATLAS_BREACH_STEP", "40"))


def type_hash(type_name):
    pkg, _, name = type_name.split("/")
    with open(os.path.join(get_package_share_directory(pkg), "msg", name + ".json")) as fh:
        return json.load(fh)["type_hashes"][0]["hash_string"]


def _exit(status):
    """Leave at once, writing the wall time (time.time) of the exit to RUN_DIR/breach_time."""
    with open(os.path.join(os.environ["ATLAS_RUN_DIR"], "breach_time"), "w") as fh:
        fh.write(repr(time.time()))
    os._exit(status)


def main():
    if BREACH == "die_early":
        _exit(4)
    module = os.environ["ATLAS_MODULE"]
    rclpy.init()
    node = rclpy.create_node(f"misbehaving_{module}")
    pub_cmd = node.create_publisher(MainEngineCommand, OUT_TOPIC, QOS)
    pub_done = node.create_publisher(Done, "/atlas/lockstep/done", QOS)
    pub_reg = node.create_publisher(Register, "/atlas/lockstep/register", QOS)
    st = {
        "received": 0,
        "delivered": 0,
        "pending": deque(),
        "stepped": False,
        "exit": False,
        "published": 0,
        "history": [],
    }
    fifo = deque()
    reg = Register(
        module=module,
        protocol="atlas-lockstep/1",
        pid=os.getpid(),
        pub_topics=[OUT_TOPIC],
        pub_types=["atlas_msgs/msg/MainEngineCommand"],
        pub_type_hashes=[type_hash("atlas_msgs/msg/MainEngineCommand")],
        sub_topics=[IN_TOPIC],
        sub_types=["atlas_msgs/msg/Altimeter"],
        sub_type_hashes=[type_hash("atlas_msgs/msg/Altimeter")],
    )

    def throttle():
        hist = st["history"][-6:]
        if len(hist) < 2:
            return 0.0
        (t0, h0), (t1, h1) = hist[0], hist[-1]
        v = (h1 - h0) / (t1 - t0) if t1 > t0 else 0.0
        return min(max(MASS_KG * (G_MOON + 1.5 * (-max(1.0, 0.1 * h1) - v)) / THRUST_MAX_N, 0.0), 1.0)

    def run_step(item, t_ns, index, need):
        breach = BREACH if index == BREACH_STEP else "none"
        if breach == "stall":
            st["stalled"] = True
            return
        if breach == "exit_mid_step":
            _exit(3)
        while st["delivered"] < need:
            m = fifo.popleft()
            st["delivered"] += 1
            if m.valid:
                st["history"].append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.range_m))
        stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        if OUT_TOPIC in item.due_outputs:
            copies = {"extra": 2, "extra_hidden": 2, "skip": 0, "skip_hidden": 0}.get(breach, 1)
            for _ in range(copies):
                cmd = MainEngineCommand(on=[True, False, False], throttle=[throttle(), 0.0, 0.0])
                cmd.header.stamp = stamp
                pub_cmd.publish(cmd)
            st["published"] += copies
        if breach in ("extra_hidden", "skip_hidden"):
            st["hidden"] = 1 - copies
        reported = st["published"] + st.get("hidden", 0)
        if breach == "miscount":
            reported += 1
        elif breach == "zero_counts":
            reported = 0
        done = Done(
            module=module,
            index=index,
            t_ns=t_ns,
            compute_ns=0,
            output_topics=[OUT_TOPIC, EVENTS],
            published_counts=[reported, 0],
        )
        done.header.stamp = stamp
        pub_done.publish(done)

    def try_step():
        while st["pending"] and not st.get("stalled"):
            item, t_ns, index = st["pending"][0]
            need = dict(zip(item.input_topics, item.input_counts)).get(IN_TOPIC, 0)
            if st["received"] < need:
                return
            st["pending"].popleft()
            run_step(item, t_ns, index, need)

    def on_data(msg):
        fifo.append(msg)
        st["received"] += 1
        try_step()

    def on_step(msg):
        st["stepped"] = True
        if msg.shutdown:
            st["pending"].clear()
            st["exit"] = True
            return
        for item in msg.items:
            if item.module == module:
                st["pending"].append((item, msg.t_ns, msg.index))
                try_step()

    sub_data = node.create_subscription(Altimeter, IN_TOPIC, on_data, QOS)
    sub_step = node.create_subscription(Step, "/atlas/lockstep/step", on_step, QOS)
    expect = json.loads(os.environ.get("ATLAS_EXPECT_SUBSCRIBERS", "{}"))
    pubs = {OUT_TOPIC: pub_cmd, "/atlas/lockstep/done": pub_done}

    def register():
        if st["stepped"]:
            return
        if (
            all(pubs[t].get_subscription_count() >= n for t, n in expect.items() if t in pubs)
            and sub_data.get_publisher_count() >= 1
            and sub_step.get_publisher_count() >= 1
        ):
            if BREACH == "die_matched":
                _exit(5)
            pub_reg.publish(reg)
            if BREACH == "die_registered":
                pub_reg.wait_for_all_acked()
                _exit(6)

    node.create_timer(0.2, register)
    try:
        while rclpy.ok() and not st["exit"]:
            rclpy.spin_once(node, timeout_sec=0.5)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
