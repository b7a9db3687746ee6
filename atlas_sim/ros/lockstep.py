"""Lockstep protocol messages (atlas_msgs Step/Done/Register) and the checks of a Done.

Purpose
    Build the protocol messages both run modes and replay use, encode a Step straight to
    CDR bytes and decode a Done straight from them (the master's hot path: no rclpy
    message object per hop), check every Done against the plan, and check the recorder's
    counts of a complete run against the plan (``count_breach``, both ROS modes).

Assumptions
    CDR version 1, little endian (what Fast DDS writes on x86-64); alignment counted from
    the end of the 4-byte encapsulation header, as in every ROS 2 serializer. Padding is
    written as zeros; a reader never looks at it.

Limitations
    The codec covers exactly Step (encode) and Done (decode); tests/test_protocol_codec.py
    checks both against rclpy's own serializer.

References
    atlas_msgs/LOCKSTEP.md (the protocol as an outside node sees it); OMG DDS-XTypes 1.3,
    7.4.3 (XCDR1 encoding).
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass

from atlas_msgs.msg import Done, Register, Step, StepItem
from rosgraph_msgs.msg import Clock

from atlas_core.interfaces import EVENTS_TOPIC, LOCKSTEP_PROTOCOL
from atlas_io.msgutil import header, stamp

RECORDER = "__recorder__"
_ENCAP = b"\x00\x01\x00\x00"
_PAD = [b"\x00" * k for k in range(8)]
_U32, _I32, _U64, _I64 = struct.Struct("<I"), struct.Struct("<i"), struct.Struct("<Q"), struct.Struct("<q")


# ----------------------------------------------------------------------------- rclpy objects
def step_msg(t_ns: int, index: int, steps) -> Step:
    items = [StepItem(module=s.module, due_outputs=sorted(s.due_outputs),
                      input_topics=[tp for tp, _ in s.input_counts],
                      input_counts=[int(c) for _, c in s.input_counts]) for s in steps]
    return Step(header=header(t_ns), t_ns=int(t_ns), index=int(index), items=items, shutdown=False, reason="")


def done_msg(module: str, t_ns: int, index: int, compute_ns: int, published: dict[str, int],
             terminate: bool = False, outcome: str = "", error: str = "") -> Done:
    topics = sorted(published)
    return Done(header=header(t_ns), module=module, index=int(index), t_ns=int(t_ns), compute_ns=int(compute_ns),
                output_topics=topics, published_counts=[int(published[t]) for t in topics],
                terminate=bool(terminate), outcome=outcome, error=error)


def clock_msg(t_ns: int) -> Clock:
    return Clock(clock=stamp(t_ns))


def register_msg(module: str, pubs: dict[str, str], subs: dict[str, str]) -> Register:
    from atlas_io.typestore import type_hash
    return Register(module=module, protocol=LOCKSTEP_PROTOCOL, pid=os.getpid(),
                    pub_topics=list(pubs), pub_types=list(pubs.values()),
                    pub_type_hashes=[type_hash(t) for t in pubs.values()],
                    sub_topics=list(subs), sub_types=list(subs.values()),
                    sub_type_hashes=[type_hash(t) for t in subs.values()])


# ----------------------------------------------------------------------------- CDR: Step
class _Writer:
    __slots__ = ("out",)

    def __init__(self):
        self.out = bytearray(_ENCAP)

    def align(self, n: int) -> None:
        self.out += _PAD[(4 - len(self.out)) & (n - 1)]

    def string(self, s: str) -> None:
        b = s.encode()
        self.align(4)
        self.out += _U32.pack(len(b) + 1)
        self.out += b
        self.out += b"\x00"

    def strings(self, seq) -> None:
        self.align(4)
        self.out += _U32.pack(len(seq))
        for s in seq:
            self.string(s)


def _step_bytes(t_ns: int, index: int, items, shutdown: bool, reason: str) -> bytes:
    """items: [(module, due_outputs, input_topics, input_counts)]"""
    w = _Writer()
    w.out += _I32.pack(t_ns // 1_000_000_000) + _U32.pack(t_ns % 1_000_000_000)
    w.string("")                                   # header.frame_id
    w.align(8)
    w.out += _I64.pack(t_ns) + _U64.pack(index)
    w.out += _U32.pack(len(items))
    for module, due, topics, counts in items:
        w.string(module)
        w.strings(due)
        w.strings(topics)
        w.align(4)
        w.out += _U32.pack(len(counts))
        if counts:
            w.align(8)
            w.out += struct.pack(f"<{len(counts)}Q", *counts)
    w.out += b"\x01" if shutdown else b"\x00"
    w.string(reason)
    return bytes(w.out)


def encode_step(t_ns: int, index: int, steps) -> bytes:
    """CDR bytes of the Step of instant ``t_ns`` (stop ``index``) for the ModuleSteps ``steps``."""
    return _step_bytes(int(t_ns), int(index), [(s.module, sorted(s.due_outputs), [tp for tp, _ in s.input_counts],
                                                [int(c) for _, c in s.input_counts]) for s in steps], False, "")


def encode_shutdown(t_ns: int, index: int, reason: str, expected: dict[str, int]) -> bytes:
    """CDR bytes of the shutdown Step; its one item (module ``__recorder__``) carries the
    number of messages the recorder must hold on each topic before it closes the bag."""
    topics = sorted(expected)
    return _step_bytes(int(t_ns), int(index), [(RECORDER, [], topics, [int(expected[t]) for t in topics])],
                       True, reason)


def shutdown_msg(t_ns: int, index: int, reason: str, expected: dict[str, int]) -> Step:
    item = StepItem(module=RECORDER, due_outputs=[], input_topics=sorted(expected),
                    input_counts=[int(expected[k]) for k in sorted(expected)])
    return Step(header=header(t_ns), t_ns=int(t_ns), index=int(index), items=[item], shutdown=True, reason=reason)


# ----------------------------------------------------------------------------- CDR: Done
@dataclass
class DoneInfo:
    """A decoded Done (the fields the master uses)."""

    module: str
    index: int
    t_ns: int
    compute_ns: int
    counts: dict[str, int]      # topic -> cumulative published count
    terminate: bool
    outcome: str
    error: str


class _Reader:
    __slots__ = ("b", "p")

    def __init__(self, b: bytes):
        self.b, self.p = b, 4

    def align(self, n: int) -> None:
        self.p += (4 - self.p) & (n - 1)

    def u32(self) -> int:
        self.align(4)
        v = _U32.unpack_from(self.b, self.p)[0]
        self.p += 4
        return v

    def u64s(self) -> tuple:
        """A uint64[] sequence (no alignment after an empty one)."""
        n = self.u32()
        if n:
            self.align(8)
        v = struct.unpack_from(f"<{n}Q", self.b, self.p)
        self.p += 8 * n
        return v

    def string(self) -> str:
        n = self.u32()
        s = self.b[self.p:self.p + n - 1].decode()
        self.p += n
        return s


def decode_done(data: bytes) -> DoneInfo:
    """Decode the CDR bytes of a Done (as taken raw from DDS); ValueError if malformed."""
    if bytes(data[:2]) != b"\x00\x01":
        raise ValueError("Done: not little-endian CDR")
    try:
        r = _Reader(bytes(data))
        r.p = 12                                   # header.stamp (sec, nanosec)
        r.string()                                 # header.frame_id
        module = r.string()
        r.align(8)
        index, t_ns, compute_ns = struct.unpack_from("<Qqq", r.b, r.p)
        r.p += 24
        topics = [r.string() for _ in range(r.u32())]
        counts = r.u64s()
        n = len(counts)
        terminate = r.b[r.p] != 0
        r.p += 1
        outcome = r.string()
        error = r.string()
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"Done: malformed CDR ({exc})") from exc
    if len(topics) != n:
        raise ValueError(f"Done from {module}: {len(topics)} output_topics but {n} published_counts")
    return DoneInfo(module, index, t_ns, compute_ns, dict(zip(topics, counts)), terminate, outcome, error)


def encode_done(module: str, t_ns: int, index: int, compute_ns: int, published: dict[str, int],
                terminate: bool = False, outcome: str = "", error: str = "") -> bytes:
    """CDR bytes of a Done (the same message as ``done_msg``)."""
    w = _Writer()
    w.out += _I32.pack(t_ns // 1_000_000_000) + _U32.pack(t_ns % 1_000_000_000)
    w.string("")
    w.string(module)
    w.align(8)
    w.out += struct.pack("<Qqq", index, t_ns, compute_ns)
    topics = sorted(published)
    w.strings(topics)
    w.align(4)
    w.out += _U32.pack(len(topics))
    if topics:
        w.align(8)
        w.out += struct.pack(f"<{len(topics)}Q", *(published[t] for t in topics))
    w.out += b"\x01" if terminate else b"\x00"
    w.string(outcome)
    w.string(error)
    return bytes(w.out)


@dataclass
class StepInfo:
    """A decoded Step: its instant, and per listed module (due outputs, ((input topic, count), ...))."""

    t_ns: int
    index: int
    items: dict[str, tuple[frozenset, tuple]]
    shutdown: bool
    reason: str


def decode_step(data: bytes) -> StepInfo:
    """Decode the CDR bytes of a Step; ValueError if malformed."""
    if bytes(data[:2]) != b"\x00\x01":
        raise ValueError("Step: not little-endian CDR")
    try:
        r = _Reader(bytes(data))
        r.p = 12
        r.string()
        r.align(8)
        t_ns, index = struct.unpack_from("<qQ", r.b, r.p)
        r.p += 16
        items = {}
        for _ in range(r.u32()):
            module = r.string()
            due = frozenset(r.string() for _ in range(r.u32()))
            topics = [r.string() for _ in range(r.u32())]
            counts = r.u64s()
            items[module] = (due, tuple(zip(topics, counts)))
        shutdown = r.b[r.p] != 0
        r.p += 1
        reason = r.string()
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"Step: malformed CDR ({exc})") from exc
    return StepInfo(t_ns, index, items, shutdown, reason)


# ----------------------------------------------------------------------------- --plan
def describe_interface(scen) -> str:
    """What each node of the scenario must publish, subscribe to and register (``./atlas run --plan``):
    per module its data topics with type and the ATLAS_EXPECT_SUBSCRIBERS it will be given,
    the lockstep topics, and the links of the standard interface that the scenario disables."""
    from atlas_core.interfaces import CLOCK_TOPIC, DONE_TOPIC, REGISTER_TOPIC, STEP_TOPIC, standard_links
    enabled = {l.topic: l for l in scen.links}
    lines = ["", "node interfaces (Register lists the data topics only; every node also publishes "
             f"{DONE_TOPIC}, {REGISTER_TOPIC}, {EVENTS_TOPIC} and subscribes to {STEP_TOPIC}; "
             f"{CLOCK_TOPIC} is optional):"]
    for m in scen.modules:
        outs = [l for l in scen.links if l.producer == m.name]
        ins = [l for l in scen.links if m.name in l.consumers]
        lines.append(f"  {m.name} (role {m.role})")
        for l in outs:
            n = len(l.consumers) + 1
            lines.append(f"    publishes     {l.topic:<28} {l.type:<34} expect {n} subscriber{'s' if n > 1 else ''} "
                         f"({', '.join(l.consumers + ('recorder',))})")
        lines.append(f"    publishes     {EVENTS_TOPIC:<28} {'atlas_msgs/msg/Event':<34} expect 1 subscriber (recorder)")
        lines.append(f"    publishes     {DONE_TOPIC:<28} {'atlas_msgs/msg/Done':<34} expect 1 subscriber (master)")
        for l in ins:
            lines.append(f"    subscribes to {l.topic:<28} {l.type:<34} from {l.producer}")
    disabled = [spec for tp, spec in standard_links().items() if tp not in enabled]
    lines += ["", "disabled links (in the standard interface, not in this run: publish and subscribe none of them):"]
    lines += [f"  {spec.topic:<28} {spec.type:<34} {spec.producer} -> {', '.join(spec.consumers) or '(recorded only)'}"
              for spec in disabled] or ["  (none)"]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- checks
class ProtocolError(Exception):
    """A node broke the protocol (the run aborts with this text)."""


def at(index: int, t_ns: int) -> str:
    return f"step {index} (t = {t_ns / 1e9:.6f} s)"


def check_done(plan, done: DoneInfo, t_ns: int) -> None:
    """Check a Done of a due module against the plan: its cumulative counts on every output
    topic of its role must be exactly what the plan requires after instant ``t_ns``
    (one message per due output, nothing else). Raises ProtocolError naming node, step,
    topic, expected and reported counts."""
    m = done.module
    where = f"node {m} at {at(done.index, t_ns)}"
    if done.t_ns != t_ns:
        raise ProtocolError(f"{where}: its Done says t_ns = {done.t_ns}, the step is at t_ns = {t_ns}")
    for tp in plan.outputs[m]:
        want = plan.published_count(tp, t_ns)
        got = done.counts.get(tp)
        if got is None:
            raise ProtocolError(f"{where}: its Done does not report {tp} (expected a cumulative count of {want})")
        if got != want:
            due = plan.link_due(tp, t_ns)
            what = ("published more than the due messages" if got > want else
                    "did not publish its due output" if due and got == want - 1 else
                    "reported a wrong published count")
            raise ProtocolError(f"{where}: {what} on {tp}: cumulative count {got}, the plan requires {want} "
                                f"({'1 due' if due else 'none due'} at this step)")
    for tp, got in done.counts.items():
        if got and tp not in plan.outputs[m] and tp != EVENTS_TOPIC:
            raise ProtocolError(f"{where}: published {got} message(s) on {tp}, which is not an output of its "
                                f"role in this scenario (expected 0)")


def plan_counts(plan, t_end: int) -> dict[str, int]:
    """Messages every data link carries in a run whose last complete instant is t_end."""
    return {tp: plan.published_count(tp, t_end) for tp in plan.links}


def count_breach(plan, counts: dict[str, int], t_end: int, bag_dir: str | None = None) -> str | None:
    """Compare the recorder's counts of a complete run with the plan; the text of the first
    disagreement (producer, topic, expected and recorded counts, first step in excess), or None."""
    want = plan_counts(plan, t_end)
    for tp in sorted(want):
        got = counts.get(tp, 0)
        if got != want[tp]:
            prod = plan.links[tp].producer
            text = (f"the recorder holds {got} messages on {tp}, the plan requires {want[tp]}: node {prod} "
                    f"published {'more than its due outputs' if got > want[tp] else 'fewer than its due outputs'}")
            t_first = _first_excess(plan, tp, bag_dir) if bag_dir and got > want[tp] else None
            if t_first is not None:
                index = sum(1 for t in plan.stops() if t < t_first)
                text += f" (first extra message stamped t = {t_first / 1e9:.6f} s, step {index})"
            return text
    return None


def _first_excess(plan, topic: str, bag_dir: str):
    """Stamp of the first message of ``topic`` in the bag beyond the plan's count for its instant."""
    from pathlib import Path

    from rosbags.rosbag2 import Reader
    n = 0
    try:
        with Reader(Path(bag_dir)) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            stamps = sorted(t for _c, t, _raw in reader.messages(connections=conns))
    except Exception:  # noqa: BLE001 - the breach is reported without the step then
        return None
    for t in stamps:
        n += 1
        if n > plan.published_count(topic, t):
            return t
    return None
