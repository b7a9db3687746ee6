"""The generic atlas ROS 2 node: one module of a scenario, driven by the lockstep master.

    python -m atlas_sim.ros.node --scenario FILE --module NAME [--seed N]

(the launcher passes the same through ATLAS_SCENARIO / ATLAS_MODULE / ATLAS_SEED). It builds
the module object exactly as the composed runner does, subscribes to its input topics,
and on each Step for it waits until the due number of input messages has arrived, steps
the module (atlas_sim.run.runtime.ModuleHost), publishes the outputs stamped with sim time and
reports Done. Register is repeated every 0.2 s until the first Step (handshake).

No executor: one rcl wait set over the input and Step subscriptions; Steps are taken as
CDR bytes and decoded by atlas_sim.ros.lockstep, Dones are published as bytes.
"""

from __future__ import annotations

import argparse
from collections import deque
import json
import os
import signal
import sys
import time
import traceback

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from atlas_core import kernelcache
from atlas_io import cdr
from atlas_io.cdr import ros_class
from atlas_sim.ros import lockstep
from atlas_core.interfaces import DONE_TOPIC, EVENTS_TOPIC, REGISTER_TOPIC, ROLES_MAY_END, STEP_TOPIC
from atlas_sim.ros.executor import close
from atlas_sim.ros.qos import DATA_QOS, LOCKSTEP_QOS
from atlas_sim.ros.usage import Usage
from atlas_sim.run.runtime import ModuleHost, build_module
from atlas_sim.run.scenario import load
from atlas_sim.run.schedule import Plan

__all__ = ["ModuleNode", "main"]

REGISTER_PERIOD_S = 0.2
FLUSH_LIMIT_S = 1.0


class ModuleNode(Node):
    def __init__(self, scen, plan, name: str):
        super().__init__(f"atlas_{name}")
        self.name_ = name
        self.host = ModuleHost(
            name,
            build_module(scen, plan, name),
            plan.inputs[name],
            plan.outputs[name],
            may_terminate=plan.modules[name].role in ROLES_MAY_END,
            lost=plan.lost_for(name),
            link_faults=plan.link_faults.get(name, ()),
        )
        kernelcache.load_cached()  # the kernels loaded before registering: step 0 is a step like the others
        links = plan.links
        self.pubs = {tp: self.create_publisher(ros_class(links[tp].type), tp, DATA_QOS) for tp in plan.outputs[name]}
        self.pub_events = self.create_publisher(ros_class("atlas_msgs/msg/Event"), EVENTS_TOPIC, DATA_QOS)
        self.pub_done = self.create_publisher(ros_class("atlas_msgs/msg/Done"), DONE_TOPIC, LOCKSTEP_QOS)
        self.pub_reg = self.create_publisher(ros_class("atlas_msgs/msg/Register"), REGISTER_TOPIC, LOCKSTEP_QOS)
        noop = lambda _m: None  # noqa: E731 - messages are taken in the wait loop
        # data travels as canonical CDR (atlas_io.cdr): published as bytes, taken raw and decoded
        # into lean messages
        self.subs = [
            (self.create_subscription(ros_class(links[tp].type), tp, noop, DATA_QOS, raw=True), tp)
            for tp in plan.inputs[name]
        ]
        self.encode = {tp: cdr.encoder(links[tp].type) for tp in plan.outputs[name]}
        self.encode_event = cdr.encoder("atlas_msgs/msg/Event")
        self.decode = {tp: cdr.decoder(links[tp].type) for tp in plan.inputs[name]}
        self.sub_step = self.create_subscription(
            ros_class("atlas_msgs/msg/Step"), STEP_TOPIC, noop, LOCKSTEP_QOS, raw=True
        )
        self.reg_msg = lockstep.encode_register(
            name, {tp: links[tp].type for tp in plan.outputs[name]}, {tp: links[tp].type for tp in plan.inputs[name]}
        )
        # subscribers each publisher must see before the node registers: consumers + recorder
        self.expect = {self.pubs[tp]: len(links[tp].consumers) + 1 for tp in plan.outputs[name]}
        # the master and (distributed) the recorder: the launcher says how many
        self.expect[self.pub_done] = int(
            json.loads(os.environ.get("ATLAS_EXPECT_SUBSCRIBERS") or "{}").get(DONE_TOPIC, 2)
        )
        self.expect[self.pub_events] = 1  # recorder
        self.pending = deque()  # Steps received, not yet run (the master may be one instant ahead)
        self.stepped = False
        self.registered_once = False
        self.finished = False
        self.stop_signal = None
        self.ws = _rclpy.WaitSet(len(self.subs) + 1, 0, 0, 0, 0, 0, self.context.handle)
        self.usage = Usage(name)

    def flush(self, limit_s: float = FLUSH_LIMIT_S) -> None:
        """Before exit: wait, at most limit_s in all, until every reliable sample has been
        acknowledged by its readers, so that the final outputs reach the bag."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + limit_s
        for pub in (*self.pubs.values(), self.pub_events, self.pub_done):
            left = deadline - time.monotonic()
            if left <= 0:
                return
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass

    def matched(self) -> bool:
        """Every publisher sees its subscribers and every subscription its publisher (DDS matching
        is not symmetric in time: a sample sent before the writer matched a reader is lost)."""
        return (
            all(p.get_subscription_count() >= n for p, n in self.expect.items())
            and all(s.get_publisher_count() >= 1 for s, _tp in self.subs)
            and self.sub_step.get_publisher_count() >= 1
        )

    def register(self):
        if self.matched():
            if not self.registered_once:
                self.get_logger().info("endpoints matched; registering with the master")
                self.registered_once = True
            self.pub_reg.publish(self.reg_msg)

    def on_step(self, data: bytes):
        s = lockstep.decode_step(data)
        self.stepped = True
        if s.shutdown:
            self.usage.end()
            self.pending.clear()  # a shutdown Step jumps ahead of every queued Step
            self.finished = True
            return
        item = s.items.get(self.name_)
        if item is not None:
            self.pending.append((s.t_ns, s.index, item[0], item[1]))

    def try_run(self):
        """Run the queued steps, oldest first, as far as their inputs have arrived."""
        while self.pending and self.host.ready(self.pending[0][3]):
            self.run_step(*self.pending.popleft())

    def run_step(self, t_ns, index, due, counts):
        error, terminate, outcome = "", False, ""
        usage = self.usage
        if usage.loop0 is None:
            usage.begin()
        usage.stops += 1
        try:
            res = self.host.step(t_ns, due, counts)
            for tp in sorted(res.messages):
                self.pubs[tp].publish(self.encode[tp](res.messages[tp]))
            for ev in res.events:
                self.pub_events.publish(self.encode_event(ev))
            usage.publishes += len(res.messages) + len(res.events)
            terminate, outcome = res.terminate, res.outcome
        except Exception as exc:  # noqa: BLE001 - reported to the master, which aborts the run
            error = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"step {index} (t = {t_ns / 1e9:.6f} s) failed:\n{traceback.format_exc()}")
        self.pub_done.publish(
            lockstep.encode_done(
                self.name_, t_ns, index, self.host.compute_ns, self.host.published, terminate, outcome, error
            )
        )
        usage.publishes += 1

    def spin(self) -> None:
        """The wait loop: take Steps and inputs, run what is ready, register until the first Step."""
        ws, host, usage = self.ws, self.host, self.usage
        step_h = self.sub_step.handle
        subs = [(s.handle, s.msg_type, tp, self.decode[tp]) for s, tp in self.subs]
        next_reg = 0.0
        while not self.finished and self.stop_signal is None:
            timeout = -1
            if not self.stepped:
                now = time.monotonic()
                if now >= next_reg:
                    self.register()
                    next_reg = now + REGISTER_PERIOD_S
                timeout = next_reg - now
            ws.clear_entities()
            ws.add_subscription(step_h)
            for h, _ty, _tp, _dec in subs:
                ws.add_subscription(h)
            ws.wait(int(min(timeout, 0.2) * 1e9) if timeout >= 0 else 200_000_000)
            ready = ws.get_ready_entities("subscription")
            usage.wakes += 1
            if not ready:
                continue
            for h, ty, tp, dec in subs:
                if h.pointer in ready:
                    while True:
                        got = h.take_message(ty, True)
                        if got is None:
                            break
                        usage.takes += 1
                        host.receive(tp, dec(got[0]))
            if step_h.pointer in ready:
                while True:
                    got = step_h.take_message(self.sub_step.msg_type, True)
                    if got is None:
                        break
                    usage.takes += 1
                    self.on_step(got[0])
                    if self.finished:
                        return
            if self.pending:
                self.try_run()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.ros.node")
    ap.add_argument("--scenario", default=os.environ.get("ATLAS_SCENARIO"))
    ap.add_argument("--module", default=os.environ.get("ATLAS_MODULE"))
    ap.add_argument("--seed", type=int, default=int(os.environ["ATLAS_SEED"]) if os.environ.get("ATLAS_SEED") else None)
    args = ap.parse_args(argv)
    if not args.scenario or not args.module:
        ap.error("--scenario and --module are required")
    scen = load(args.scenario, seed=args.seed)
    plan = Plan(scen)
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = ModuleNode(scen, plan, args.module)

    def on_signal(signum, _frame):
        node.stop_signal = signal.Signals(signum).name

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        node.spin()
    finally:
        node.usage.end()
        node.flush()
        node.usage.save(os.environ.get("ATLAS_RUN_DIR"))
        close(node, None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
