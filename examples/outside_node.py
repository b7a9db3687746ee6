#!/usr/bin/env python3
"""An atlas module written outside the framework: only rclpy and atlas_msgs.

It plays the GNC of tests/scenarios/falling.yaml (a 1-D descent-rate controller on the
radar altimeter) and follows atlas_msgs/LOCKSTEP.md step by step. Run it in a run with

    ./atlas run tests/scenarios/falling.yaml --gnc-command "python examples/outside_node.py"
"""

import json
import os
from collections import deque

import rclpy
from ament_index_python.packages import get_package_share_directory
from atlas_msgs.msg import Altimeter, Done, MainEngineCommand, Register, Step
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
IN_TOPIC, OUT_TOPIC = "/atlas/sen/radar_altimeter", "/atlas/gnc/me_cmd"
G_MOON, MASS_KG, THRUST_MAX_N = 1.62, 1000.0, 3000.0


def type_hash(type_name):
    pkg, _, name = type_name.split("/")
    with open(os.path.join(get_package_share_directory(pkg), "msg", name + ".json")) as fh:
        return json.load(fh)["type_hashes"][0]["hash_string"]


def main():
    module = os.environ.get("ATLAS_MODULE", "gnc")
    rclpy.init()
    node = rclpy.create_node(f"outside_{module}")
    pub_cmd = node.create_publisher(MainEngineCommand, OUT_TOPIC, QOS)
    pub_done = node.create_publisher(Done, "/atlas/lockstep/done", QOS)
    pub_reg = node.create_publisher(Register, "/atlas/lockstep/register", QOS)
    fifo, state = (
        deque(),
        {
            "received": 0,
            "delivered": 0,
            "pending": deque(),
            "stepped": False,
            "exit": False,
            "published": 0,
            "history": [],
        },
    )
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

    def controller(t_s):
        hist = state["history"][-6:]
        if len(hist) < 2:
            return 0.0
        (t0, h0), (t1, h1) = hist[0], hist[-1]
        v = (h1 - h0) / (t1 - t0) if t1 > t0 else 0.0
        v_ref = -max(1.0, 0.1 * h1)
        return min(max(MASS_KG * (G_MOON + 1.5 * (v_ref - v)) / THRUST_MAX_N, 0.0), 1.0)

    def try_step():
        # steps are queued: the master may send the next one before this one could run
        while state["pending"]:
            item, t_ns, index = state["pending"][0]
            need = dict(zip(item.input_topics, item.input_counts)).get(IN_TOPIC, 0)
            if state["received"] < need:
                return  # wait for the due inputs
            state["pending"].popleft()
            run_step(item, t_ns, index, need)

    def run_step(item, t_ns, index, need):
        while state["delivered"] < need:  # exactly the messages due at this step
            m = fifo.popleft()
            state["delivered"] += 1
            if m.valid:
                state["history"].append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.range_m))
        stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        if OUT_TOPIC in item.due_outputs:
            cmd = MainEngineCommand(on=[True, False, False], throttle=[controller(t_ns * 1e-9), 0.0, 0.0])
            cmd.header.stamp = stamp
            pub_cmd.publish(cmd)
            state["published"] += 1
        done = Done(
            module=module,
            index=index,
            t_ns=t_ns,
            compute_ns=0,
            output_topics=[OUT_TOPIC, "/atlas/events"],
            published_counts=[state["published"], 0],
        )
        done.header.stamp = stamp
        pub_done.publish(done)

    def on_data(msg):
        fifo.append(msg)
        state["received"] += 1
        try_step()

    def on_step(msg):
        state["stepped"] = True
        if msg.shutdown:
            state["exit"] = True
            return
        for item in msg.items:
            if item.module == module:
                state["pending"].append((item, msg.t_ns, msg.index))
                try_step()

    sub_data = node.create_subscription(Altimeter, IN_TOPIC, on_data, QOS)
    sub_step = node.create_subscription(Step, "/atlas/lockstep/step", on_step, QOS)
    # register only once DDS has matched our endpoints (LOCKSTEP.md, step 2)
    expect = json.loads(os.environ.get("ATLAS_EXPECT_SUBSCRIBERS", "{}"))
    pubs = {OUT_TOPIC: pub_cmd, "/atlas/lockstep/done": pub_done}
    subs = [sub_data, sub_step]

    def register():
        if state["stepped"]:
            return
        if all(pubs[t].get_subscription_count() >= n for t, n in expect.items() if t in pubs) and all(
            s.get_publisher_count() >= 1 for s in subs
        ):
            pub_reg.publish(reg)

    node.create_timer(0.2, register)
    try:
        while rclpy.ok() and not state["exit"]:
            rclpy.spin_once(node, timeout_sec=0.5)
    except KeyboardInterrupt:
        pass
    # LOCKSTEP.md, step 5: let the readers acknowledge our last samples before leaving
    from rclpy.duration import Duration

    for pub in (pub_cmd, pub_done):
        pub.wait_for_all_acked(Duration(seconds=2.0))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
