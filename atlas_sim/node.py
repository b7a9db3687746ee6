"""The generic atlas ROS 2 node: one module of a scenario, driven by the lockstep master.

    python -m atlas_sim.node --scenario FILE --module NAME [--seed N]

(the launcher passes the same through ATLAS_SCENARIO / ATLAS_MODULE / ATLAS_SEED). It builds
the module object exactly as the composed runner does, subscribes to its input topics,
and on each Step for it waits until the due number of input messages has arrived, steps
the module (atlas_sim.runtime.ModuleHost), publishes the outputs stamped with sim time and
reports Done. Register is repeated until the first Step (handshake).
"""
from __future__ import annotations

import argparse
from collections import deque
import os
import signal
import sys
import traceback

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

from atlas_io import cdr
from atlas_sim import lockstep
from atlas_core.interfaces import DONE_TOPIC, EVENTS_TOPIC, REGISTER_TOPIC, ROLE_ORDER, STEP_TOPIC
from atlas_sim.qos import DATA_QOS, LOCKSTEP_QOS
from atlas_sim.runtime import ModuleHost, build_module
from atlas_sim.scenario import load
from atlas_sim.schedule import Plan


def msg_class(type_name: str):
    pkg, _, name = type_name.split("/")
    mod = __import__(f"{pkg}.msg", fromlist=[name])
    return getattr(mod, name)


class ModuleNode(Node):
    def __init__(self, scen, plan, name: str):
        super().__init__(f"atlas_{name}")
        self.name_ = name
        self.host = ModuleHost(name, build_module(scen, plan, name), plan.inputs[name], plan.outputs[name],
                               may_terminate=plan.modules[name].role == ROLE_ORDER[0])
        links = plan.links
        self.pubs = {tp: self.create_publisher(msg_class(links[tp].type), tp, DATA_QOS) for tp in plan.outputs[name]}
        self.pub_events = self.create_publisher(msg_class("atlas_msgs/msg/Event"), EVENTS_TOPIC, DATA_QOS)
        self.pub_done = self.create_publisher(msg_class("atlas_msgs/msg/Done"), DONE_TOPIC, LOCKSTEP_QOS)
        self.pub_reg = self.create_publisher(msg_class("atlas_msgs/msg/Register"), REGISTER_TOPIC, LOCKSTEP_QOS)
        # data travels as canonical CDR (atlas_io.cdr): published as bytes, received raw and
        # decoded into lean messages
        self.encode = {tp: cdr.encoder(links[tp].type) for tp in plan.outputs[name]}
        self.encode[EVENTS_TOPIC] = cdr.encoder("atlas_msgs/msg/Event")
        self.subs = [self.create_subscription(msg_class(links[tp].type), tp,
                                              self._receiver(tp, cdr.decoder(links[tp].type)), DATA_QOS, raw=True)
                     for tp in plan.inputs[name]]
        self.sub_step = self.create_subscription(msg_class("atlas_msgs/msg/Step"), STEP_TOPIC, self.on_step,
                                                 LOCKSTEP_QOS)
        self.reg_msg = lockstep.register_msg(name, {tp: links[tp].type for tp in plan.outputs[name]},
                                             {tp: links[tp].type for tp in plan.inputs[name]})
        # subscribers each publisher must see before the node registers: consumers + recorder
        self.expect = {self.pubs[tp]: len(links[tp].consumers) + 1 for tp in plan.outputs[name]}
        self.expect[self.pub_done] = 2          # the master and the recorder
        self.expect[self.pub_events] = 1        # recorder
        self.reg_timer = self.create_timer(0.2, self.register)
        self.pending = deque()      # Steps received, not yet run (the master may be one instant ahead)
        self.registered_once = False
        self.finished = Future()
        self.register()

    def flush(self, timeout_s: float = 2.0) -> None:
        """Before exit: wait until every reliable sample has been acknowledged by its readers
        (the recorder last of all), so that the final outputs reach the bag."""
        from rclpy.duration import Duration
        for pub in (*self.pubs.values(), self.pub_events, self.pub_done):
            try:
                pub.wait_for_all_acked(Duration(seconds=timeout_s))
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass

    def matched(self) -> bool:
        """Every publisher sees its subscribers and every subscription its publisher (DDS matching
        is not symmetric in time: a sample sent before the writer matched a reader is lost)."""
        return (all(p.get_subscription_count() >= n for p, n in self.expect.items())
                and all(s.get_publisher_count() >= 1 for s in self.subs)
                and self.sub_step.get_publisher_count() >= 1)

    def register(self):
        if self.matched():
            if not self.registered_once:
                self.get_logger().info("endpoints matched; registering with the master")
                self.registered_once = True
            self.pub_reg.publish(self.reg_msg)

    def _receiver(self, topic, decode):
        def cb(data):
            self.host.receive(topic, decode(data))
            if self.pending:
                self.try_run()
        return cb

    def on_step(self, msg):
        if self.reg_timer is not None:
            self.reg_timer.cancel()
            self.reg_timer = None
        if msg.shutdown:
            if not self.finished.done():
                self.finished.set_result(True)
            return
        for item in msg.items:
            if item.module == self.name_:
                self.pending.append((msg.t_ns, msg.index, frozenset(item.due_outputs),
                                     tuple(zip(item.input_topics, [int(c) for c in item.input_counts]))))
                self.try_run()
                return

    def try_run(self):
        """Run the queued steps, oldest first, as far as their inputs have arrived."""
        while self.pending and self.host.ready(self.pending[0][3]):
            self.run_step(*self.pending.popleft())

    def run_step(self, t_ns, index, due, counts):
        error, terminate, outcome = "", False, ""
        try:
            res = self.host.step(t_ns, due, counts)
            for tp in sorted(res.messages):
                self.pubs[tp].publish(self.encode[tp](res.messages[tp]))
            for ev in res.events:
                self.pub_events.publish(self.encode[EVENTS_TOPIC](ev))
            terminate, outcome = res.terminate, res.outcome
        except Exception as exc:  # noqa: BLE001 - reported to the master, which aborts the run
            error = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"step {index} (t = {t_ns / 1e9:.6f} s) failed:\n{traceback.format_exc()}")
        self.pub_done.publish(lockstep.done_msg(self.name_, t_ns, index, self.host.compute_ns, self.host.published,
                                                terminate, outcome, error))


def make_executor():
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.node")
    ap.add_argument("--scenario", default=os.environ.get("ATLAS_SCENARIO"))
    ap.add_argument("--module", default=os.environ.get("ATLAS_MODULE"))
    ap.add_argument("--seed", type=int, default=int(os.environ["ATLAS_SEED"]) if os.environ.get("ATLAS_SEED") else None)
    args = ap.parse_args(argv)
    if not args.scenario or not args.module:
        ap.error("--scenario and --module are required")
    scen = load(args.scenario, seed=args.seed)
    plan = Plan(scen)
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    node = ModuleNode(scen, plan, args.module)
    ex = make_executor()
    ex.add_node(node)
    try:
        while not node.finished.done():
            ex.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.flush()
        close(node, ex)
    return 0


def close(node, ex) -> None:
    """Destroy the node, stop the executor and leave the ROS context (best effort at exit)."""
    node.destroy_node()
    try:
        ex.shutdown()
        rclpy.shutdown()
    except Exception:  # noqa: BLE001
        pass


if __name__ == "__main__":
    sys.exit(main())
