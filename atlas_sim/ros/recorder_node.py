"""The distributed run's recorder process: subscribes (raw) to every recorded data topic, to
/atlas/events and to the Steps, and writes the bag through atlas_sim.bag.recorder.Recorder.

    python -m atlas_sim.ros.recorder_node --scenario FILE --out DIR [--seed N]

It registers with the master like a module (name ``__recorder__``), once its endpoints
are matched. It takes nothing it does not record but the Steps it must see anyway:
/clock is recorded from the Steps (one /clock message per instant, stamped with the
Step's time, the bytes the master publishes), and the events' counts come with the
Steps too. The bag is written in canonical order one batch (the instants of one second
of sim time) at a time, as soon as the batch is complete, which the recorder knows
without asking the master:

- on a data topic, the plan gives how many messages are published up to any instant
  (every module publishes exactly one message per due output);
- on /atlas/events, the ``__recorder__`` item of Step k carries each module's cumulative
  count of events through instant k - LOOKAHEAD (2; as its Dones reported them; LOCKSTEP.md); the
  events of one module are those whose ``source`` field is the module's name, in the
  order it published them.

So a batch is complete when every data topic holds its count, /clock one message per
instant, and the events of every module up to the count through the batch's last
instant have arrived. Events whose source is not a module name are taken with the
batch being completed when they arrive.

Canonical bytes in, canonical bytes out: what a generic atlas node publishes is canonical
CDR already (atlas_io.cdr) and is recorded as it arrives, never decoded; what an outside
node (a scenario ``command``) publishes is brought to the canonical form (decoded and
encoded once), and so is every event (its fields go to the summary).

On the shutdown Step it waits until it holds every message the master says was
published (the counts travel in the shutdown Step), writes the rest, closes the bag and
writes DIR/record.json (counts, digest, summary inputs). SIGINT/SIGTERM also close the
bag. A write error (a full disk) ends the process with status 3 after recording the
error in record.json when it can.

No executor: one rcl wait set over every subscription (as the module node); the recorder is
not on the loop's critical path, so after each wake-up it sleeps BATCH_S and the next one
takes everything that has arrived meanwhile.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import struct
import time
from collections import deque

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from atlas_sim.ros import lockstep
from atlas_sim.ros.lockstep import LOOKAHEAD, RECORDER
from atlas_core.interfaces import CLOCK_TOPIC, EVENTS_TOPIC, REGISTER_TOPIC, STEP_TOPIC
from atlas_io import cdr, messages
from atlas_io.cdr import ros_class
from atlas_sim.ros.executor import close
from atlas_sim.ros.qos import DATA_QOS, LOCKSTEP_QOS
from atlas_sim.ros.usage import Usage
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
        self.last_stop = -1  # index of the batch's last instant
        self.events: dict[int, dict[str, int]] = {}  # instant index -> {module: events through it}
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
                for tp in s.due_outputs:
                    self.need[(tp, "")] = self.need.get((tp, ""), 0) + 1
            self.last_stop = index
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

    def events_through(self, index: int, counts: dict[str, int]) -> None:
        """Every module's cumulative event count through instant ``index`` (from a Step)."""
        self.events[index] = counts
        if index >= self.last_stop:
            self.pump()

    def _have(self, key) -> int:
        q = self.fifo.get(key)
        return self.taken.get(key, 0) + (len(q) if q else 0)

    def pump(self) -> None:
        while self.batch is not None:
            if any(self._have(k) < n for k, n in self.need.items()):
                return
            ev = self.events.get(self.last_stop)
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
            for i in [i for i in self.events if i <= self.last_stop]:
                del self.events[i]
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

    def rest(self, t_end_ns: int | None = None) -> None:
        """Everything still held, as the last batch (the end of the run); with ``t_end_ns``, what
        is stamped after it is left out (an instant started after the run's terminal one)."""
        for key, q in self.fifo.items():
            if t_end_ns is not None:
                kept = deque(item for item in q if _stamp_ns(item[0]) <= t_end_ns)
                q.clear()
                q.extend(kept)
            self._take(key, q, self.taken[key] + len(q))
        self.rec.flush()


_encode_clock = cdr.encoder("rosgraph_msgs/msg/Clock")


def _stamp_ns(data: bytes) -> int:
    """The header stamp of canonical CDR bytes (every recorded type starts with its stamp)."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nsec


#: the recorder sleeps this long after each wake-up, so that the next one takes everything that
#: arrived meanwhile (a few stops' messages) instead of waking for every message
BATCH_S = 0.005


class RecorderNode(Node):
    def __init__(self, scen, out_dir: str, mode: str, live_port: int | None = None):
        super().__init__("atlas_recorder")
        self.topics = recorded_topics(scen)
        sinks = (LiveView(live_port),) if live_port is not None else ()
        self.rec = Recorder(
            os.path.join(out_dir, "bag"), self.topics, bag_metadata(scen, mode), derive=viz_for(scen), sinks=sinks
        )
        plan = Plan(scen)
        self.batches = Batches(plan, self.rec)
        # what a generic atlas node publishes is canonical already; an outside node's bytes are not
        outside = {m.name for m in scen.modules if m.command}
        self.subs = []  # (subscription, topic, canonical length of the bytes, or None: decode them)
        for tp, ty in sorted(self.topics.items()):
            if tp == CLOCK_TOPIC:
                continue  # recorded from the Steps
            trusted = tp != EVENTS_TOPIC and tp in plan.links and plan.links[tp].producer not in outside
            sub = self.create_subscription(ros_class(ty), tp, lambda _m: None, DATA_QOS, raw=True)
            self.subs.append((sub, tp, cdr.length(ty) if trusted else None))
        self.sub_step = self.create_subscription(
            ros_class("atlas_msgs/msg/Step"), STEP_TOPIC, lambda _m: None, LOCKSTEP_QOS, raw=True
        )
        self.pub_reg = self.create_publisher(ros_class("atlas_msgs/msg/Register"), REGISTER_TOPIC, LOCKSTEP_QOS)
        self.reg_msg = lockstep.encode_register(RECORDER, {}, {tp: ty for tp, ty in self.topics.items()})
        self.expected = None
        self.t_end_ns = None
        self.reason = ""
        self.received = {tp: 0 for tp in self.topics}
        self.failed = False
        self.stepped = False
        self.usage = Usage(RECORDER)
        self.ws = _rclpy.WaitSet(len(self.subs) + 1, 0, 0, 0, 0, 0, self.context.handle)

    def register(self):
        """Register once every recorded topic's publisher and the master's Step publisher are
        matched (see ModuleNode.matched)."""
        for sub, tp, _length in self.subs:
            if tp != EVENTS_TOPIC and sub.get_publisher_count() < 1:
                return
        if self.sub_step.get_publisher_count() < 1:
            return
        self.pub_reg.publish(self.reg_msg)

    def on_data(self, topic: str, length, data) -> None:
        self.received[topic] += 1
        if length is not None:  # DDS pads a sample to 4 bytes: the canonical bytes end before
            self.batches.add(topic, data[: length(data)])
        else:
            canon, msg = self.rec.from_wire(topic, data)  # decoded once: an event's fields come along
            self.batches.add(topic, canon, msg if topic == EVENTS_TOPIC else None)

    def on_step(self, data) -> None:
        s = lockstep.decode_step(data)
        if s.shutdown:
            self.usage.end()
            self.t_end_ns = s.t_ns  # the run's last instant
            self.reason = s.reason
            item = s.items.get(RECORDER)
            self.expected = dict(item[1]) if item is not None else {}
            return
        if not self.stepped:
            self.stepped = True
            self.usage.begin()
        self.usage.stops += 1
        self.received[CLOCK_TOPIC] += 1
        self.batches.add(CLOCK_TOPIC, _encode_clock(messages.clock(s.t_ns)))
        item = s.items.get(RECORDER)
        if item is not None:
            self.batches.events_through(s.index - LOOKAHEAD, dict(item[1]))

    def spin_once(self, timeout_s: float) -> None:
        """Wait up to timeout_s and take every message there is (RecorderError: the bag failed)."""
        ws, usage = self.ws, self.usage
        ws.clear_entities()
        for sub, _tp, _length in self.subs:
            ws.add_subscription(sub.handle)
        ws.add_subscription(self.sub_step.handle)
        ws.wait(int(timeout_s * 1e9))
        usage.wakes += 1
        ready = ws.get_ready_entities("subscription")
        if not ready:
            return
        for sub, tp, length in self.subs:
            h = sub.handle
            if h.pointer in ready:
                while True:
                    got = h.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    usage.takes += 1
                    self.on_data(tp, length, got[0])
        h = self.sub_step.handle
        if h.pointer in ready:
            while True:
                got = h.take_message(self.sub_step.msg_type, True)
                if got is None:
                    break
                usage.takes += 1
                self.on_step(got[0])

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
    lost = {}

    def spin(timeout_s: float) -> None:
        try:
            node.spin_once(timeout_s)
        except RecorderError:
            node.failed = True

    try:
        next_reg = 0.0
        while stop["signal"] is None and node.expected is None and not node.failed:
            if not node.stepped and time.monotonic() >= next_reg:
                node.register()
                next_reg = time.monotonic() + 0.2
            spin(0.1 if node.stepped else 0.05)
            if node.stepped:  # not on the loop's critical path: take what arrives in bulk
                time.sleep(BATCH_S)
        deadline = time.monotonic() + args.drain_s
        while stop["signal"] is None and not node.complete() and not node.failed and time.monotonic() < deadline:
            spin(0.01)
        t_end = time.monotonic() + 0.05  # a last short drain for anything still in flight
        while time.monotonic() < t_end and not node.failed:
            spin(0.01)
        lost = node.missing()
    finally:
        try:
            if not node.failed:
                node.batches.rest(node.t_end_ns)
            node.rec.close()
        except RecorderError:
            node.failed = True
        state = RecordState.of(node.rec)
        state.lost, state.signal = lost, stop["signal"]
        try:
            state.save(os.path.join(args.out, "record.json"))
        except OSError as exc:
            print(f"recorder: cannot write record.json: {exc}", file=sys.stderr)
        node.usage.end()
        node.usage.save(args.out)
        close(node, None)
    return 3 if node.failed else 0


if __name__ == "__main__":
    sys.exit(main())
