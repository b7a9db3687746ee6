"""The distributed run's recorder process: subscribes (raw) to every recorded topic and to
the Done messages, and writes the bag through atlas_sim.bag.recorder.Recorder.

    python -m atlas_sim.ros.recorder_node --scenario FILE --out DIR [--seed N]

It registers with the master like a module (name ``__recorder__``), once its endpoints
are matched. The bag is written in canonical order one batch (the instants of one second
of sim time) at a time, as soon as the batch is complete, which the recorder knows
without asking the master:

- on a data topic, the plan gives how many messages are published up to any instant
  (every module publishes exactly one message per due output);
- on /atlas/events, a module's Done carries the cumulative count of its events
  (``published_counts``); the events of one module are those whose ``source`` field is
  the module's name (LOCKSTEP.md), in the order it published them.

So a batch is complete when every data topic holds its count, /clock one message per
instant, and for every module the Done of its last step in the batch is in and its
events up to that count have arrived. Events whose source is not a module name are
taken with the batch being completed when they arrive.

On the shutdown Step it waits until it holds every message the master says was
published (the counts travel in the shutdown Step), writes the rest, closes the bag and
writes DIR/record.json (counts, digest, summary inputs). SIGINT/SIGTERM also close the
bag. A write error (a full disk) ends the process with status 3 after recording the
error in record.json when it can.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections import deque

import rclpy
from rclpy.node import Node

from atlas_sim.ros import lockstep
from atlas_sim.ros.lockstep import RECORDER
from atlas_core.interfaces import CLOCK_TOPIC, DONE_TOPIC, EVENTS_TOPIC, REGISTER_TOPIC, STEP_TOPIC
from atlas_io.cdr import ros_class
from atlas_sim.ros.executor import close, make_executor
from atlas_sim.ros.qos import DATA_QOS, LOCKSTEP_QOS
from atlas_sim.bag.recorder import FLUSH_PERIOD_NS, Recorder, RecorderError, RecordState, bag_metadata, recorded_topics
from atlas_sim.run.scenario import load
from atlas_sim.bag.live import LiveView
from atlas_sim.run.schedule import Plan
from atlas_sim.bag.viz import viz_for


class Batches:
    """Sorts received messages into the batches of the plan and hands complete batches to the recorder."""

    def __init__(self, plan: Plan, rec: Recorder, period_ns: int = FLUSH_PERIOD_NS):
        self.plan, self.rec, self.period = plan, rec, period_ns
        self.modules = set(plan.modules)
        self.fifo: dict[tuple[str, str], deque] = {}
        self.taken: dict[tuple[str, str], int] = {}
        self.need: dict[tuple[str, str], int] = {}  # data topics: cumulative count through the batch
        self.last_index: dict[str, int] = {}  # module -> index of its last due step so far
        self.dones: dict[str, dict[int, int]] = {m: {} for m in plan.modules}
        self._stops = enumerate(plan.stops())
        self._next = next(self._stops, None)
        self.batch = None if self._next is None else self._next[1] // period_ns
        self._advance()

    def _advance(self) -> None:
        """Targets of batch ``self.batch``: add the instants of the batch to the cumulative counts."""
        if self.batch is None:
            return
        end = (self.batch + 1) * self.period
        while self._next is not None and self._next[1] < end:
            index, t = self._next
            self.need[(CLOCK_TOPIC, "")] = self.need.get((CLOCK_TOPIC, ""), 0) + 1
            for s in self.plan.instant(t):
                self.last_index[s.module] = index
                for tp in s.due_outputs:
                    self.need[(tp, "")] = self.need.get((tp, ""), 0) + 1
            self._next = next(self._stops, None)

    def add(self, topic: str, data: bytes, event=None) -> None:
        """Hold canonical bytes of ``topic`` (on /atlas/events with the Event they encode)."""
        key = (topic, "" if event is None else event.source)
        q = self.fifo.get(key)
        if q is None:
            q = self.fifo[key] = deque()
            self.taken[key] = 0
        q.append((data, event))
        # a batch completes when its last missing message arrives: only then is it worth a look
        if topic == EVENTS_TOPIC or self.taken[key] + len(q) == self.need.get(key, -1):
            self.pump()

    def done(self, module: str, index: int, events: int) -> None:
        self.dones.setdefault(module, {})[index] = events
        self.pump()

    def _have(self, key) -> int:
        q = self.fifo.get(key)
        return self.taken.get(key, 0) + (len(q) if q else 0)

    def _event_needs(self):
        """{module: events due through the batch}, or None while a Done is missing."""
        out = {}
        for m, idx in self.last_index.items():
            c = self.dones.get(m, {}).get(idx)
            if c is None:
                return None
            out[m] = c
        return out

    def pump(self) -> None:
        while self.batch is not None:
            if any(self._have(k) < n for k, n in self.need.items()):
                return
            ev = self._event_needs()
            if ev is None or any(self._have((EVENTS_TOPIC, m)) < n for m, n in ev.items()):
                return
            targets = dict(self.need)
            targets.update({(EVENTS_TOPIC, m): n for m, n in ev.items()})
            for key, q in self.fifo.items():
                upto = targets.get(key)
                if upto is None and key[0] == EVENTS_TOPIC and key[1] not in self.modules:
                    upto = self.taken[key] + len(q)  # an unknown source: taken as it comes
                self._take(key, q, upto)
            self.rec.flush()
            if self._next is None:
                self.batch = None
            else:
                self.batch = max(self.batch + 1, self._next[1] // self.period)
                self._advance()

    def _take(self, key, q, upto) -> None:
        if upto is None:
            return
        topic = key[0]
        while self.taken[key] < upto and q:
            self.rec.add(topic, *q.popleft())
            self.taken[key] += 1

    def rest(self) -> None:
        """Everything still held, as the last batch (the end of the run)."""
        for key, q in self.fifo.items():
            self._take(key, q, self.taken[key] + len(q))
        self.rec.flush()


class RecorderNode(Node):
    def __init__(self, scen, out_dir: str, mode: str, live_port: int | None = None):
        super().__init__("atlas_recorder")
        self.topics = recorded_topics(scen)
        sinks = (LiveView(live_port),) if live_port is not None else ()
        self.rec = Recorder(
            os.path.join(out_dir, "bag"), self.topics, bag_metadata(scen, mode), derive=viz_for(scen), sinks=sinks
        )
        self.batches = Batches(Plan(scen), self.rec)
        self.subs = []
        for tp, ty in sorted(self.topics.items()):
            self.subs.append(self.create_subscription(ros_class(ty), tp, self._writer(tp), DATA_QOS, raw=True))
        self.sub_shutdown = self.create_subscription(
            ros_class("atlas_msgs/msg/Step"), STEP_TOPIC, self.on_step, LOCKSTEP_QOS, raw=True
        )
        self.sub_done = self.create_subscription(
            ros_class("atlas_msgs/msg/Done"), DONE_TOPIC, self.on_done, LOCKSTEP_QOS, raw=True
        )
        self.pub_reg = self.create_publisher(ros_class("atlas_msgs/msg/Register"), REGISTER_TOPIC, LOCKSTEP_QOS)
        self.reg_msg = lockstep.encode_register(RECORDER, {}, self.topics)
        self.reg_timer = self.create_timer(0.2, self.register)
        self.n_modules = len(scen.modules)
        self.expected = None
        self.reason = ""
        self.received = {tp: 0 for tp in self.topics}
        self.failed = False

    def register(self):
        """Register once every recorded topic's publishers and every module's Done publisher
        are matched (see ModuleNode.matched)."""
        for tp, sub in zip(sorted(self.topics), self.subs):
            need = 0 if tp == EVENTS_TOPIC else 1
            if sub.get_publisher_count() < need:
                return
        if self.sub_done.get_publisher_count() < self.n_modules:
            return
        self.pub_reg.publish(self.reg_msg)

    def _writer(self, topic):
        events = topic == EVENTS_TOPIC
        from_wire = self.rec.from_wire

        def cb(data):
            if self.failed:
                return
            self.received[topic] += 1
            canon, msg = from_wire(topic, data)  # decoded once: an event's fields come along
            try:
                self.batches.add(topic, canon, msg if events else None)
            except RecorderError:
                self.failed = True

        return cb

    def on_done(self, data):
        if self.failed:
            return
        try:
            d = lockstep.decode_done(data)
        except ValueError:
            return  # the master refuses the run and names the node
        if d.module == RECORDER:
            return
        try:
            self.batches.done(d.module, d.index, d.counts.get(EVENTS_TOPIC, 0))
        except RecorderError:
            self.failed = True

    def on_step(self, data):
        if self.reg_timer is not None:
            self.reg_timer.cancel()
            self.reg_timer = None
        if self.expected is not None:
            return
        s = lockstep.decode_step(data)
        if s.shutdown:
            self.reason = s.reason
            item = s.items.get(RECORDER)
            self.expected = dict(item[1]) if item is not None else {}

    def complete(self) -> bool:
        return self.expected is not None and all(self.received.get(t, 0) >= n for t, n in self.expected.items())

    def missing(self) -> dict:
        return {
            t: f"{self.received.get(t, 0)}/{n}" for t, n in (self.expected or {}).items() if self.received.get(t, 0) < n
        }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.ros.recorder_node")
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
        while stop["signal"] is None and node.expected is None and not node.failed:
            ex.spin_once(timeout_sec=0.1)
        deadline = time.monotonic() + args.drain_s
        while stop["signal"] is None and not node.complete() and not node.failed and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        t_end = time.monotonic() + 0.05  # a last short drain for anything still in flight
        while time.monotonic() < t_end and not node.failed:
            ex.spin_once(timeout_sec=0.01)
        lost = node.missing()
    finally:
        try:
            if not node.failed:
                node.batches.rest()
            node.rec.close()
        except RecorderError:
            node.failed = True
        state = RecordState.of(node.rec)
        state.lost, state.signal = lost, stop["signal"]
        try:
            state.save(os.path.join(args.out, "record.json"))
        except OSError as exc:
            print(f"recorder: cannot write record.json: {exc}", file=sys.stderr)
        close(node, ex)
    return 3 if node.failed else 0


if __name__ == "__main__":
    sys.exit(main())
