"""The distributed run's recorder process: subscribes (raw) to every topic of the run and
writes the bag through atlas_sim.recorder.Recorder.

    python -m atlas_sim.recorder_node --scenario FILE --out DIR [--seed N]

It registers with the master like a module (name ``__recorder__``). On the shutdown
Step it waits until it holds every message the master says was published (the counts
travel in the shutdown Step), then closes the bag and writes DIR/record.json (counts,
digest, summary inputs). SIGINT/SIGTERM also close the bag.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time

import rclpy
from rclpy.node import Node

from atlas_sim import lockstep
from atlas_core.interfaces import EVENTS_TOPIC, REGISTER_TOPIC, STEP_TOPIC
from atlas_sim.node import close, make_executor, msg_class
from atlas_sim.qos import DATA_QOS, LOCKSTEP_QOS
from atlas_sim.recorder import Recorder, RecordState, bag_metadata, recorded_topics
from atlas_sim.scenario import load
from atlas_sim.live import LiveView
from atlas_sim.viz import viz_for

RECORDER = "__recorder__"


class RecorderNode(Node):
    def __init__(self, scen, out_dir: str, mode: str, live_port: int | None = None):
        super().__init__("atlas_recorder")
        self.topics = recorded_topics(scen)
        sinks = (LiveView(live_port),) if live_port is not None else ()
        self.rec = Recorder(os.path.join(out_dir, "bag"), self.topics, bag_metadata(scen, mode), derive=viz_for(scen),
                            sinks=sinks)
        self.subs = []
        for tp, ty in sorted(self.topics.items()):
            self.subs.append(self.create_subscription(msg_class(ty), tp, self._writer(tp), DATA_QOS, raw=True))
        self.sub_shutdown = self.create_subscription(msg_class("atlas_msgs/msg/Step"), STEP_TOPIC,
                                                     self.on_step, LOCKSTEP_QOS)
        self.pub_reg = self.create_publisher(msg_class("atlas_msgs/msg/Register"), REGISTER_TOPIC, LOCKSTEP_QOS)
        self.reg_msg = lockstep.register_msg(RECORDER, {}, self.topics)
        self.reg_timer = self.create_timer(0.2, self.register)
        self.n_modules = len(scen.modules)
        self.expected = None
        self.reason = ""

    def register(self):
        """Register once every recorded topic's publishers are matched (see ModuleNode.matched)."""
        for tp, sub in zip(sorted(self.topics), self.subs):
            need = 0 if tp == EVENTS_TOPIC else 1
            if sub.get_publisher_count() < need:
                return
        self.pub_reg.publish(self.reg_msg)

    def _writer(self, topic):
        def cb(data):
            self.rec.write(topic, data)
        return cb

    def on_step(self, msg):
        if self.reg_timer is not None:
            self.reg_timer.cancel()
            self.reg_timer = None
        if msg.shutdown and self.expected is None:
            self.reason = msg.reason
            for item in msg.items:
                if item.module == RECORDER:
                    self.expected = dict(zip(item.input_topics, [int(c) for c in item.input_counts]))
            if self.expected is None:
                self.expected = {}

    def complete(self) -> bool:
        return self.expected is not None and all(self.rec.counts.get(t, 0) >= n for t, n in self.expected.items())

    def missing(self) -> dict:
        return {t: f"{self.rec.counts.get(t, 0)}/{n}" for t, n in (self.expected or {}).items()
                if self.rec.counts.get(t, 0) < n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.recorder_node")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--mode", default="distributed")
    ap.add_argument("--drain-s", type=float, default=5.0)
    ap.add_argument("--live-port", type=int, help="serve the live view (Foxglove WebSocket) on this port")
    args = ap.parse_args(argv)
    scen = load(args.scenario, seed=args.seed)
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signal.Signals(signum).name

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = RecorderNode(scen, args.out, args.mode, args.live_port)
    ex = make_executor()
    ex.add_node(node)
    lost = {}
    try:
        while stop["signal"] is None and node.expected is None:
            ex.spin_once(timeout_sec=0.1)
        deadline = time.monotonic() + args.drain_s
        while stop["signal"] is None and not node.complete() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        t_end = time.monotonic() + 0.05   # a last short drain for anything still in flight
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
        lost = node.missing()
    finally:
        node.rec.close()
        state = RecordState.of(node.rec)
        state.lost, state.signal = lost, stop["signal"]
        state.save(os.path.join(args.out, "record.json"))
        close(node, ex)
    return 0


if __name__ == "__main__":
    sys.exit(main())
