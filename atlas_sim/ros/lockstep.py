"""Lockstep protocol messages (atlas_msgs Step/Done/Register) and the checks of a Done.

Purpose
    Build the protocol messages every run mode and replay use, as lean messages
    (``atlas_io.messages``) encoded and decoded by the generated codecs of ``atlas_io.cdr``
    like every other message (the master's hot path: no rclpy message object per hop),
    check every Done against the plan, and check the recorder's counts of a complete run
    against the plan (``count_breach``, both ROS modes).

Assumptions
    The canonical CDR of ``atlas_io.cdr`` (version 1, little endian, padding zeroed): the
    bytes rclpy reads and writes for these types; a Done or Step from any writer is read
    whatever its padding and trailing bytes.

Limitations
    tests/test_protocol_codec.py checks the bytes against rclpy's own serializer.

References
    atlas_msgs/LOCKSTEP.md (the protocol as an outside node sees it); OMG DDS-XTypes 1.3,
    7.4.3 (XCDR1 encoding).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from atlas_core.interfaces import EVENTS_TOPIC, LOCKSTEP_PROTOCOL
from atlas_io import cdr
from atlas_io.messages import Done, Register, Step, StepItem, header

RECORDER = "__recorder__"
#: stops the master may run ahead: Step k goes out once every instant up to k - LOOKAHEAD is
#: complete (and DKE has done k - 1); the recorder's item of Step k counts events through k - LOOKAHEAD
LOOKAHEAD = 2
_encode_step, _decode_step = cdr.encoder("atlas_msgs/msg/Step"), cdr.decoder("atlas_msgs/msg/Step")
_encode_done, _decode_done = cdr.encoder("atlas_msgs/msg/Done"), cdr.decoder("atlas_msgs/msg/Done")


# ----------------------------------------------------------------------------- messages
def _item(module: str, due_outputs, input_counts) -> StepItem:
    return StepItem(
        module=module,
        due_outputs=sorted(due_outputs),
        input_topics=[tp for tp, _ in input_counts],
        input_counts=[int(c) for _, c in input_counts],
    )


def step_msg(t_ns: int, index: int, steps, events: dict[str, int] | None = None) -> Step:
    """The Step of instant ``t_ns`` (stop ``index``) for the ModuleSteps ``steps``; ``events``
    given (distributed runs, from stop 2 on), a last item for the recorder (module
    ``__recorder__``): per module its cumulative count of events through stop ``index - LOOKAHEAD``."""
    items = [_item(s.module, s.due_outputs, s.input_counts) for s in steps]
    if events is not None:
        items.append(_item(RECORDER, (), sorted(events.items())))
    return Step(
        header=header(t_ns),
        t_ns=int(t_ns),
        index=int(index),
        items=items,
        shutdown=False,
        reason="",
    )


def shutdown_msg(t_ns: int, index: int, reason: str, expected: dict[str, int]) -> Step:
    """The shutdown Step; its one item (module ``__recorder__``) carries the number of messages
    the recorder must hold on each topic before it closes the bag."""
    item = _item(RECORDER, (), [(tp, expected[tp]) for tp in sorted(expected)])
    return Step(header=header(t_ns), t_ns=int(t_ns), index=int(index), items=[item], shutdown=True, reason=reason)


def done_msg(
    module: str,
    t_ns: int,
    index: int,
    compute_ns: int,
    published: dict[str, int],
    terminate: bool = False,
    outcome: str = "",
    error: str = "",
) -> Done:
    topics = sorted(published)
    return Done(
        header=header(t_ns),
        module=module,
        index=int(index),
        t_ns=int(t_ns),
        compute_ns=int(compute_ns),
        output_topics=topics,
        published_counts=[int(published[t]) for t in topics],
        terminate=bool(terminate),
        outcome=outcome,
        error=error,
    )


def register_msg(module: str, pubs: dict[str, str], subs: dict[str, str]) -> Register:
    from atlas_io.typestore import type_hash

    return Register(
        module=module,
        protocol=LOCKSTEP_PROTOCOL,
        pid=os.getpid(),
        pub_topics=list(pubs),
        pub_types=list(pubs.values()),
        pub_type_hashes=[type_hash(t) for t in pubs.values()],
        sub_topics=list(subs),
        sub_types=list(subs.values()),
        sub_type_hashes=[type_hash(t) for t in subs.values()],
    )


# ----------------------------------------------------------------------------- bytes
def encode_step(t_ns: int, index: int, steps, events: dict[str, int] | None = None) -> bytes:
    """CDR bytes of the Step of instant ``t_ns`` (stop ``index``) for the ModuleSteps ``steps`` (``step_msg``)."""
    return _encode_step(step_msg(t_ns, index, steps, events))


def encode_shutdown(t_ns: int, index: int, reason: str, expected: dict[str, int]) -> bytes:
    """CDR bytes of the shutdown Step (``shutdown_msg``)."""
    return _encode_step(shutdown_msg(t_ns, index, reason, expected))


def encode_done(
    module: str,
    t_ns: int,
    index: int,
    compute_ns: int,
    published: dict[str, int],
    terminate: bool = False,
    outcome: str = "",
    error: str = "",
) -> bytes:
    """CDR bytes of a Done (``done_msg``)."""
    return _encode_done(done_msg(module, t_ns, index, compute_ns, published, terminate, outcome, error))


def encode_register(module: str, pubs: dict[str, str], subs: dict[str, str]) -> bytes:
    """CDR bytes of a Register (``register_msg``)."""
    return cdr.encode(register_msg(module, pubs, subs))


@dataclass
class DoneInfo:
    """A decoded Done (the fields the master uses)."""

    module: str
    index: int
    t_ns: int
    compute_ns: int
    counts: dict[str, int]  # topic -> cumulative published count
    terminate: bool
    outcome: str
    error: str


def _cdr_le(data, what: str) -> None:
    if bytes(data[:2]) != b"\x00\x01":
        raise ValueError(f"{what}: not little-endian CDR")


def decode_done(data: bytes) -> DoneInfo:
    """Decode the CDR bytes of a Done (as taken raw from DDS); ValueError if malformed."""
    _cdr_le(data, "Done")
    try:
        d = _decode_done(data)
    except ValueError as exc:
        raise ValueError(f"Done: malformed CDR ({exc})") from exc
    counts = d.published_counts.tolist()
    if len(d.output_topics) != len(counts):
        raise ValueError(
            f"Done from {d.module}: {len(d.output_topics)} output_topics but {len(counts)} published_counts"
        )
    return DoneInfo(
        d.module, d.index, d.t_ns, d.compute_ns, dict(zip(d.output_topics, counts)), d.terminate, d.outcome, d.error
    )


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
    _cdr_le(data, "Step")
    try:
        s = _decode_step(data)
    except ValueError as exc:
        raise ValueError(f"Step: malformed CDR ({exc})") from exc
    items = {
        it.module: (frozenset(it.due_outputs), tuple(zip(it.input_topics, it.input_counts.tolist()))) for it in s.items
    }
    return StepInfo(s.t_ns, s.index, items, s.shutdown, s.reason)


# ----------------------------------------------------------------------------- --plan
def describe_interface(scen) -> str:
    """What each node of the scenario must publish, subscribe to and register (``./atlas run --plan``):
    per module its data topics with type and the ATLAS_EXPECT_SUBSCRIBERS it will be given,
    the lockstep topics, the links of the standard interface that the scenario disables, and
    the optional roles (in the run or not) with the links they take over and consume."""
    from atlas_core.interfaces import (
        CLOCK_TOPIC,
        DONE_TOPIC,
        OPTIONAL_ROLES,
        REGISTER_TOPIC,
        STEP_TOPIC,
        standard_links,
    )

    enabled = {l.topic: l for l in scen.links}
    lines = [
        "",
        "node interfaces (Register lists the data topics only; every node also publishes "
        f"{DONE_TOPIC}, {REGISTER_TOPIC}, {EVENTS_TOPIC} and subscribes to {STEP_TOPIC}; "
        f"{CLOCK_TOPIC} is optional):",
    ]
    for m in scen.modules:
        outs = [l for l in scen.links if l.producer == m.name]
        ins = [l for l in scen.links if m.name in l.consumers]
        lines.append(f"  {m.name} (role {m.role})")
        for l in outs:
            n = len(l.consumers) + 1
            lines.append(
                f"    publishes     {l.topic:<28} {l.type:<34} expect {n} subscriber{'s' if n > 1 else ''} "
                f"({', '.join(l.consumers + ('recorder',))})"
            )
        lines.append(
            f"    publishes     {EVENTS_TOPIC:<28} {'atlas_msgs/msg/Event':<34} expect 1 subscriber (recorder)"
        )
        lines.append(f"    publishes     {DONE_TOPIC:<28} {'atlas_msgs/msg/Done':<34} expect 1 subscriber (master)")
        for l in ins:
            lines.append(f"    subscribes to {l.topic:<28} {l.type:<34} from {l.producer}")
    disabled = [spec for tp, spec in standard_links().items() if tp not in enabled]
    lines += ["", "disabled links (in the standard interface, not in this run: publish and subscribe none of them):"]
    lines += [
        f"  {spec.topic:<28} {spec.type:<34} {spec.producer} -> {', '.join(spec.consumers) or '(recorded only)'}"
        for spec in disabled
    ] or ["  (none)"]
    present = {m.role: m.name for m in scen.modules}
    lines += ["", "optional roles (at most one module each, with a command: or a class:):"]
    for role in OPTIONAL_ROLES:
        takes = [spec for spec in standard_links().values() if spec.taken_over_by == role]
        uses = [spec.topic for spec in standard_links().values() if role in spec.optional_consumers]
        where = f"module {present[role]}" if role in present else "not in this run"
        lines.append(
            f"  {role}: {where}; produces {', '.join(f'{s.topic} in place of {s.producer}' for s in takes) or 'nothing'}"
            f" and consumes {', '.join(uses) or 'nothing'}"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- checks
class ProtocolError(Exception):
    """A node broke the protocol (the run aborts with this text)."""


def at(index: int, t_ns: int) -> str:
    return f"step {index} (t = {t_ns / 1e9:.6f} s)"


class _Where:
    """``node M at step I (t = ...)``, formatted when a breach is raised."""

    __slots__ = ("module", "index", "t_ns")

    def __init__(self, module: str, index: int, t_ns: int):
        self.module, self.index, self.t_ns = module, index, t_ns

    def __format__(self, _spec: str) -> str:
        return f"node {self.module} at {at(self.index, self.t_ns)}"


def check_done(plan, done: DoneInfo, t_ns: int) -> None:
    """Check a Done of a due module against the plan: its cumulative counts on every output
    topic of its role must be exactly what the plan requires after instant ``t_ns``
    (one message per due output, nothing else). Raises ProtocolError naming node, step,
    topic, expected and reported counts."""
    m = done.module
    where = _Where(m, done.index, t_ns)  # the text is built only for a breach
    if done.t_ns != t_ns:
        raise ProtocolError(f"{where}: its Done says t_ns = {done.t_ns}, the step is at t_ns = {t_ns}")
    for tp in plan.outputs[m]:
        want = plan.published_count(tp, t_ns)
        got = done.counts.get(tp)
        if got is None:
            raise ProtocolError(f"{where}: its Done does not report {tp} (expected a cumulative count of {want})")
        if got != want:
            due = plan.link_due(tp, t_ns)
            what = (
                "published more than the due messages"
                if got > want
                else "did not publish its due output"
                if due and got == want - 1
                else "reported a wrong published count"
            )
            raise ProtocolError(
                f"{where}: {what} on {tp}: cumulative count {got}, the plan requires {want} "
                f"({'1 due' if due else 'none due'} at this step)"
            )
    for tp, got in done.counts.items():
        if got and tp not in plan.outputs[m] and tp != EVENTS_TOPIC:
            raise ProtocolError(
                f"{where}: published {got} message(s) on {tp}, which is not an output of its "
                f"role in this scenario (expected 0)"
            )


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
            text = (
                f"the recorder holds {got} messages on {tp}, the plan requires {want[tp]}: node {prod} "
                f"published {'more than its due outputs' if got > want[tp] else 'fewer than its due outputs'}"
            )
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
