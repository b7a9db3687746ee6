"""The run recorder: a rosbag2 (MCAP storage) bag in canonical order, and the run digest.

Both run modes give it canonical CDR messages (``atlas_io.cdr``) grouped by *batch*: the
messages produced at the instants of one second of sim time (``FLUSH_PERIOD_NS``). When a
batch is complete the recorder sorts it by (stamp, topic, source, sequence) -- source is
the Event's ``source`` field on /atlas/events and empty on the other topics, which have
one publisher; sequence numbers the messages of one (topic, source) in the order their
publisher produced them -- and writes it as one or more chunks that go to disk at once
(``atlas_sim.bag.bagwriter``). So the bag's bytes never depend on arrival order, and a
killed run leaves a bag readable up to its last complete second.

The digest (README, "The run digest") is SHA-256 over every message of the bag, sorted by
(stamp, topic, bytes): for each, the topic in UTF-8, a NUL byte, the stamp as a signed
64-bit little-endian integer, the data length as an unsigned 32-bit little-endian integer
and the data. ``bag_digest`` recomputes it from a bag with rosbags alone.

It also keeps what the run summary needs (the events, the first and last truth and
telemetry, and every truth and telemetry message for the filter health), taken in the
canonical order too. Lockstep control topics are not recorded.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import struct
import subprocess

from atlas_core.interfaces import CLOCK_TOPIC, EVENTS_TOPIC
from atlas_io import cdr
from atlas_io.typestore import msgdef, type_hash
from atlas_sim.bag.bagwriter import BagWriter, repair
from atlas_sim.run.files import is_disk_full, write_atomic

FLUSH_PERIOD_NS = 1_000_000_000
KEEP_LAST = ("/atlas/dke/truth", "/atlas/gnc/telemetry", "/atlas/act/telemetry")
FIRST_PREFIX = "first:"  # the first message of a KEEP_LAST topic is kept under "first:<topic>"
EVENT_TYPE = "atlas_msgs/msg/Event"
_LEN = struct.Struct("<qI").pack
_STAMP = struct.Struct("<iI").unpack_from


@functools.cache
def code_version() -> str:
    """``git describe`` of the checkout, once per process (a campaign worker flies many runs)."""
    root = os.environ.get("ATLAS_ROOT", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    try:
        rev = subprocess.run(
            ["git", "-C", root, "describe", "--always", "--dirty", "--abbrev=12"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return rev or "unknown"


def event_dict(t_ns: int, ev) -> dict:
    """An Event message (lean or rclpy) as the summary lists it: {t_s, source, kind, detail}."""
    try:
        detail = json.loads(ev.detail_json or "{}")
    except ValueError:
        detail = {"raw": ev.detail_json}
    return {"t_s": t_ns / 1e9, "source": ev.source, "kind": ev.kind, "detail": detail}


def digest_of(items) -> str:
    """The run digest of (stamp, topic, data) items, in any order."""
    h = hashlib.sha256()
    pre: dict[str, bytes] = {}
    for t, topic, data in sorted(items):
        p = pre.get(topic)
        if p is None:
            p = pre[topic] = topic.encode() + b"\x00"
        h.update(p + _LEN(t, len(data)) + data)
    return h.hexdigest()


def bag_digest(bag_dir: str) -> str:
    """The run digest recomputed from a bag with rosbags alone (the README recipe)."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag_dir)]) as reader:
        return digest_of((t, c.topic, bytes(raw)) for c, t, raw in reader.messages())


class RecorderError(OSError):
    """The bag cannot be written (``str`` says why, e.g. 'no space left on device')."""


class Recorder:
    """Write one run's bag in canonical order; always close it (call close() in a finally).

    ``add`` takes canonical bytes into the open batch (an Event with the message they
    encode: the summary and /rosout take its fields from it, so an event is encoded once
    and never decoded to be recorded), ``flush`` writes the batch (sorted) and closes its
    chunk. ``begin_instant(t)`` flushes when ``t`` starts a new batch (the
    composed runner's way); the distributed recorder node calls ``flush`` itself once a
    batch is complete. A write error (a full disk) stops the recording: ``error`` says
    why, the bag keeps everything up to its last chunk, and RecorderError is raised.
    """

    def __init__(
        self,
        bag_dir: str,
        topics: dict[str, str],
        metadata: dict[str, str],
        flush_period_ns: int = FLUSH_PERIOD_NS,
        derive=None,
        sinks=(),
        store=BagWriter,
    ):
        """``derive``: a deriver (atlas_sim.bag.viz.VizDeriver) fed every message in canonical order,
        with ``topics`` ({topic: type} of what it derives), whose derived messages are recorded
        too (a derived topic gets its connection with its first message); ``sinks``: objects with ``add_topics(types)``, ``write(topic, t_ns, data)``
        and ``close()`` that see every recorded message as its batch is written (the live view);
        ``store``: the bag's storage class (BagWriter; bagwriter.CountingStore records no file)."""
        self.bag_dir = bag_dir
        self.types = dict(topics)
        self.derive = derive
        self.sinks = tuple(sinks)
        self.writer = store(bag_dir, {tp: (ty, msgdef(ty), type_hash(ty)) for tp, ty in topics.items()}, metadata)
        self._keep = frozenset(KEEP_LAST)
        self.flush_period_ns = int(flush_period_ns)
        self.batch: list[tuple] = []
        self.batch_index = 0
        self._seq: dict[tuple[str, str], int] = {}
        self._digest: list[tuple[int, str, bytes]] = []
        self.events: list[dict] = []
        self.last: dict[str, bytes] = {}
        self.series: dict[str, list[bytes]] = {t: [] for t in KEEP_LAST}  # every message of those, in order
        self.error = ""
        self.closed = False
        self._enc = {tp: cdr.encoder(ty) for tp, ty in topics.items()}
        self._dec = {tp: cdr.decoder(ty) for tp, ty in topics.items()}
        self._wanted = frozenset() if derive is None else derive.wanted
        if derive is not None:
            self.types.update(derive.topics)
        for sink in self.sinks:
            sink.add_topics(self.types)

    # -- input -------------------------------------------------------------------------
    def add(self, topic: str, data: bytes, event=None) -> None:
        """Take canonical bytes of ``topic`` into the open batch; on /atlas/events, ``event`` is
        the Event message the bytes encode. Its ``source`` orders it (module docstring): the
        sequence numbers the messages of one (topic, source) in arrival order, which is the
        publisher's order."""
        sec, nsec = _STAMP(data, 4)
        t = sec * 1_000_000_000 + nsec
        if topic != EVENTS_TOPIC:
            # one publisher, one message per instant: no two share a stamp, no sequence needed
            self.batch.append((t, topic, "", 0, data, None))
            return
        key = (topic, event.source)
        n = self._seq.get(key, 0)
        self._seq[key] = n + 1
        self.batch.append((t, topic, event.source, n, data, event_dict(t, event)))

    def write_msg(self, topic: str, msg) -> None:
        """Record a message object (composed mode): encoded once, canonically. Only the bytes
        are kept (the batch is written a second of sim time later: what is recorded and derived
        is the message as it was when produced)."""
        data = self._enc[topic](msg)
        if topic == EVENTS_TOPIC:
            self.add(topic, data, msg)
            return
        sec, nsec = _STAMP(data, 4)  # as ``add``: one message per instant, no sequence
        self.batch.append((sec * 1_000_000_000 + nsec, topic, "", 0, data, None))

    def from_wire(self, topic: str, data) -> tuple[bytes, object]:
        """The canonical bytes and the lean message of ``topic`` bytes received from DDS (any
        writer: DDS leaves padding and trailing bytes unspecified), decoded once."""
        msg = self._dec[topic](data)
        return self._enc[topic](msg), msg

    def write(self, topic: str, data) -> object:
        """Record bytes received from DDS (any writer), brought to the canonical form; the
        lean message they encode is returned (for the consumers in this process)."""
        canon, msg = self.from_wire(topic, data)
        self.add(topic, canon, msg if topic == EVENTS_TOPIC else None)
        return msg

    def begin_instant(self, t_ns: int) -> None:
        b = t_ns // self.flush_period_ns
        if b != self.batch_index:
            self.flush()
            self.batch_index = b

    # -- output ------------------------------------------------------------------------
    def flush(self) -> None:
        """Write the open batch in canonical order and put it on disk."""
        if self.closed or not self.batch:
            self.batch = []
            return
        batch = self.batch
        self.batch = []
        if self.derive is not None:
            batch = self._derived(sorted(batch), self.derive.feed)
        self._write_batch(sorted(batch))

    def _derived(self, batch, feed) -> list:
        """The batch with the messages derived from it (the topics the deriver reads, fed in
        canonical order; an event as its summary entry)."""
        out = list(batch)
        k = 0
        wanted = self._wanted
        for t, topic, _src, _n, data, event in batch:
            if topic not in wanted:
                continue
            for tp, t_d, d in feed(topic, t, data if event is None else event):
                out.append((t_d, tp, "~", k, d, None))
                k += 1
        return out

    def _write_batch(self, batch) -> None:
        items = [(t, topic, data) for t, topic, _src, _n, data, _event in batch]
        w, keep, last, cid = self.writer, self._keep, self.last, self.writer.cid
        for _t, topic, _src, _n, data, event in batch:
            if topic not in cid:
                ty = self.types[topic]
                w.add_topic(topic, (ty, msgdef(ty), type_hash(ty)))
            if topic in keep:
                if topic not in last:
                    last[FIRST_PREFIX + topic] = data
                last[topic] = data
                self.series[topic].append(data)
            elif event is not None:
                self.events.append(event)
        self._digest += items
        try:
            self.writer.write_many(items)
            self.writer.end_chunk()
        except OSError as exc:
            self._fail(exc)
        for sink in self.sinks:
            for t, topic, data in items:
                sink.write(topic, t, data)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (derived topics once they have one)."""
        c = self.writer.counts
        return {tp: c[cid] for tp, cid in self.writer.cid.items()}

    def _fail(self, exc: OSError) -> None:
        self.error = "no space left on device" if is_disk_full(exc) else f"cannot write the bag: {exc.strerror or exc}"
        self.writer.abort()
        self.closed = True
        raise RecorderError(f"{self.error} ({self.bag_dir})") from exc

    def digest(self) -> str:
        return digest_of(self._digest)

    def last_message(self, topic: str, first: bool = False):
        data = self.last.get(FIRST_PREFIX + topic if first else topic)
        return None if data is None else cdr.decoder(self.types[topic])(data)

    def filter_health(self) -> dict | None:
        """The run's filter health (atlas_sim.run.summary.health_from_cdr) from the truth and
        telemetry recorded."""
        from atlas_sim.run.summary import health_from_cdr

        return health_from_cdr(self.series, self.types)

    def close(self) -> None:
        """Write what is left and the summary of the bag (no-op after an error)."""
        if self.closed:
            return
        try:
            self.flush()
            if self.derive is not None and not self.closed:
                self._write_batch(sorted((t, tp, "~", k, d, None) for k, (tp, t, d) in enumerate(self.derive.finish())))
            if not self.closed:
                self.closed = True
                self.writer.close()
                for sink in self.sinks:
                    sink.close()
        except OSError as exc:
            self.closed = False
            self._fail(exc)


def recorded_topics(scen) -> dict[str, str]:
    """Every topic a run of this scenario records, with its type: the data links, the events
    and /clock. The lockstep control topics (register, step, done) are not recorded; the
    per-step compute times they carry go to timing.json in the run directory."""
    topics = {l.topic: l.type for l in scen.links}
    topics[EVENTS_TOPIC] = EVENT_TYPE
    topics[CLOCK_TOPIC] = "rosgraph_msgs/msg/Clock"
    return topics


def bag_metadata(scen, mode: str) -> dict[str, str]:
    from atlas_sim.run.scenario import canonical_yaml, params_yaml

    return {
        "atlas.scenario": scen.name,
        "atlas.scenario_yaml": canonical_yaml(scen),
        "atlas.params_yaml": params_yaml(scen),
        "atlas.seed": str(scen.seed),
        "atlas.code_version": code_version(),
        "atlas.mode": mode,
    }


class RecordState:
    """What a closed recording leaves for the summary: counts, digest, events, last messages.

    The distributed recorder process saves it as record.json; the launcher loads it.
    ``error`` is a write failure of the recorder; ``recovered`` what ``recover`` found in
    the bag of a recorder that left no record.
    """

    def __init__(
        self, counts, digest, events, last, types, lost=None, signal=None, error="", recovered=None, health=None
    ):
        self.counts, self._digest, self.events, self.last, self.types = (
            dict(counts),
            digest,
            list(events),
            dict(last),
            dict(types),
        )
        self.health = health
        self.lost = dict(lost or {})
        self.signal = signal
        self.error = error
        self.recovered = recovered

    @classmethod
    def of(cls, rec: Recorder) -> RecordState:
        return cls(
            rec.counts, rec.digest(), rec.events, rec.last, rec.types, error=rec.error, health=rec.filter_health()
        )

    def digest(self) -> str:
        return self._digest

    def filter_health(self) -> dict | None:
        return self.health

    def last_message(self, topic: str, first: bool = False):
        data = self.last.get(FIRST_PREFIX + topic if first else topic)
        return None if data is None else cdr.decoder(self.types[topic])(data)

    def save(self, path: str) -> None:
        write_atomic(
            path,
            json.dumps(
                {
                    "counts": self.counts,
                    "digest": self._digest,
                    "events": self.events,
                    "last": {k: v.hex() for k, v in self.last.items()},
                    "types": self.types,
                    "lost": self.lost,
                    "signal": self.signal,
                    "error": self.error,
                    "health": self.health,
                }
            ),
        )

    @classmethod
    def load(cls, path: str) -> RecordState:
        with open(path) as fh:
            d = json.load(fh)
        return cls(
            d["counts"],
            d["digest"],
            d["events"],
            {k: bytes.fromhex(v) for k, v in d["last"].items()},
            d["types"],
            d.get("lost"),
            d.get("signal"),
            d.get("error", ""),
            health=d.get("health"),
        )


def recover(bag_dir: str, types: dict[str, str]) -> RecordState:
    """The record of a bag whose recorder died: the bag repaired (``bagwriter.repair``) and read
    back; ``recovered`` says what was found."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    error = ""
    try:
        info = repair(bag_dir)
    except OSError as exc:
        if not is_disk_full(exc):
            raise
        # no room to rewrite it: the bag is read as it stands (valid up to its last chunk)
        error = "no space left on device"
        info = {"repaired": False, "reason": error}
    counts = {t: 0 for t in types}
    items, events, last = [], [], {}
    with AnyReader([Path(bag_dir)]) as reader:
        for c, t, raw in reader.messages():
            data = bytes(raw)
            counts[c.topic] = counts.get(c.topic, 0) + 1
            items.append((t, c.topic, data))
    items.sort(key=lambda x: x[0])
    info.setdefault("repaired", True)
    info.setdefault("messages", len(items))
    rec = RecordState(counts, digest_of(items), events, last, types, error=error, recovered=info)
    for t, topic, data in items:
        if topic in KEEP_LAST:
            last.setdefault(FIRST_PREFIX + topic, data)
            last[topic] = data
        elif topic == EVENTS_TOPIC:  # a bag read back: its events are decoded for the summary
            events.append(event_dict(t, cdr.decoder(EVENT_TYPE)(data)))
    from atlas_sim.run.summary import health_from_cdr

    rec.health = health_from_cdr({tp: [d for _t, top, d in items if top == tp] for tp in KEEP_LAST}, types)
    return rec
