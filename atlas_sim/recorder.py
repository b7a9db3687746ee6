"""The run recorder: rosbag2 (MCAP storage) through rosbags, plus the run digest.

Both run modes feed it serialized CDR messages with their sim-time stamps; it writes
every topic with the message definitions embedded, the scenario, seed and code version
in the bag metadata, counts messages per topic, and computes the digest: SHA-256 over
every recorded data message's topic, sim-time stamp and bytes, in the canonical order
(stamp, topic, sequence within the topic). Lockstep control topics are not recorded.

It also keeps what the run summary needs (the events, the last truth and telemetry).
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import struct
import subprocess
from functools import lru_cache

import numpy as np

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from atlas_core.interfaces import CLOCK_TOPIC, EVENTS_TOPIC

DIGEST_EXCLUDED_PREFIX = "/atlas/lockstep/"
KEEP_LAST = ("/atlas/dke/truth", "/atlas/gnc/telemetry", "/atlas/act/telemetry")
FIRST_PREFIX = "first:"      # the first message of a KEEP_LAST topic is kept under "first:<topic>"


def msg_dir() -> str:
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory("atlas_msgs"), "msg")


@lru_cache(maxsize=1)
def typestore():
    """A Jazzy typestore with every atlas_msgs type registered from its .msg text."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(glob.glob(os.path.join(msg_dir(), "*.msg"))):
        name = os.path.splitext(os.path.basename(path))[0]
        with open(path) as fh:
            types.update(get_types_from_msg(fh.read(), f"atlas_msgs/msg/{name}"))
    store.register(types)
    return store


@lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """RIHS01 hash of a message type, from the typestore (as ROS 2 Jazzy computes it)."""
    return typestore().hash_rihs01(msgtype)


def code_version() -> str:
    root = os.environ.get("ATLAS_ROOT", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        rev = subprocess.run(["git", "-C", root, "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return rev or "unknown"


def stamp_of(data: bytes) -> int:
    """Sim time [ns] of a serialized message whose first field is a Header or a Time."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nsec


_NP = {"float64": np.float64, "float32": np.float32, "int64": np.int64, "uint64": np.uint64,
       "int32": np.int32, "uint32": np.uint32, "int16": np.int16, "uint16": np.uint16,
       "int8": np.int8, "uint8": np.uint8, "byte": np.uint8, "char": np.uint8, "bool": np.bool_}


@lru_cache(maxsize=None)
def _converter(typename: str):
    """A function: rclpy message object -> rosbags message object of the same type."""
    store = typestore()
    cls = store.types[typename]
    convs = []
    for name, (node, arg) in store.fielddefs[typename][1]:
        if node == Nodetype.NAME:
            convs.append((name, _converter(arg)))
        elif node == Nodetype.BASE:
            convs.append((name, None))
        else:
            (enode, earg), _n = arg
            if enode == Nodetype.BASE and earg[0] != "string":
                dt = _NP[earg[0]]
                convs.append((name, lambda v, dt=dt: np.asarray(v, dtype=dt)))
            elif enode == Nodetype.BASE:
                convs.append((name, list))
            else:
                sub = _converter(earg)
                convs.append((name, lambda v, sub=sub: [sub(x) for x in v]))

    def convert(msg):
        return cls(**{n: (getattr(msg, n) if f is None else f(getattr(msg, n))) for n, f in convs})
    return convert


def serialize_canonical(msg, typename: str) -> bytes:
    """CDR bytes of an rclpy message as rosbags writes them: padding zeroed, no alignment
    after an empty sequence. Deterministic, unlike DDS serializers, which leave padding
    uninitialised (and pad after empty 8-byte sequences)."""
    return bytes(typestore().serialize_cdr(_converter(typename)(msg), typename))


@lru_cache(maxsize=None)
def _rclpy_class(typename: str):
    pkg, _, name = typename.split("/")
    return getattr(__import__(f"{pkg}.msg", fromlist=[name]), name)


def canonical_cdr(typename: str, data: bytes) -> bytes:
    """The canonical form of bytes that came from DDS: parsed with the DDS side's own
    deserializer (rclpy), re-serialized canonically."""
    from rclpy.serialization import deserialize_message

    from atlas_sim.cdr import serializer
    return serializer(typename)(deserialize_message(data, _rclpy_class(typename)))


class Recorder:
    """Write one run's bag; always close it (call close() in a finally)."""

    def __init__(self, bag_dir: str, topics: dict[str, str], metadata: dict[str, str], derive=None, sinks=()):
        """``derive``: a VizDeriver (atlas_sim.viz) whose derived topics are recorded too;
        ``sinks``: objects with ``add_topics(types)``, ``write(topic, t_ns, data)`` and
        ``close()`` that see every recorded message (the live view)."""
        self.bag_dir = bag_dir
        self.derive = derive
        self.sinks = tuple(sinks)
        self.writer = Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        for k, v in metadata.items():
            self.writer.set_custom_data(k, v)
        self.store = typestore()
        self.conns = {}
        self.types = dict(topics)
        self.counts = {t: 0 for t in topics}
        if derive is not None:               # derived topics: a connection once they have a message
            from atlas_sim.viz import VIZ_TOPICS
            self.types.update(VIZ_TOPICS)
        self._digest_items: list[tuple[int, str, int, bytes]] = []
        self.events: list[dict] = []
        self.last: dict[str, bytes] = {}
        self.closed = False
        for topic in sorted(topics):
            self._conn(topic)
        for sink in self.sinks:
            sink.add_topics(self.types)

    def _conn(self, topic: str):
        c = self.conns.get(topic)
        if c is None:
            c = self.writer.add_connection(topic, self.types[topic], typestore=self.store)
            self.conns[topic] = c
        return c

    def write_msg(self, topic: str, msg) -> None:
        """Record an rclpy message object (composed mode): serialized canonically once."""
        from atlas_sim.cdr import serializer
        self.write(topic, serializer(self.types[topic])(msg), canonical=True)

    def write(self, topic: str, data: bytes, t_ns: int | None = None, canonical: bool = False) -> None:
        """Record serialized bytes; DDS bytes are first brought to the canonical form."""
        if self.closed:
            return
        data = bytes(data)
        t = stamp_of(data) if t_ns is None else t_ns
        digested = not topic.startswith(DIGEST_EXCLUDED_PREFIX)
        if not canonical:
            data = self.canonical(topic, data)
        self._record(topic, t, data, digested)
        if self.derive is not None:
            for tp, t_d, d in self.derive.feed(topic, t, data):
                self._record(tp, t_d, d, True)

    def _record(self, topic: str, t: int, data: bytes, digested: bool) -> None:
        self.writer.write(self._conn(topic), t, data)
        for sink in self.sinks:
            sink.write(topic, t, data)
        n = self.counts.get(topic, 0)
        self.counts[topic] = n + 1
        if digested:
            self._digest_items.append((t, topic, n, hashlib.sha256(data).digest()))
        if topic == EVENTS_TOPIC:
            ev = self.store.deserialize_cdr(data, self.types[topic])
            try:
                detail = json.loads(ev.detail_json or "{}")
            except ValueError:
                detail = {"raw": ev.detail_json}
            self.events.append({"t_s": t / 1e9, "source": ev.source, "kind": ev.kind, "detail": detail})
        elif topic in KEEP_LAST:
            if topic not in self.last:
                self.last[FIRST_PREFIX + topic] = data
            self.last[topic] = data

    def canonical(self, topic: str, data: bytes) -> bytes:
        """The canonical CDR form of DDS bytes (see ``canonical_cdr``)."""
        return canonical_cdr(self.types[topic], data)

    def digest(self) -> str:
        h = hashlib.sha256()
        for t, topic, n, d in sorted(self._digest_items):
            h.update(topic.encode())
            h.update(struct.pack("<qQ", t, n))
            h.update(d)
        return h.hexdigest()

    def last_message(self, topic: str, first: bool = False):
        data = self.last.get(FIRST_PREFIX + topic if first else topic)
        return None if data is None else self.store.deserialize_cdr(data, self.types[topic])

    def close(self) -> None:
        if not self.closed:
            if self.derive is not None:
                for tp, t_d, d in self.derive.finish():
                    self._record(tp, t_d, d, True)
            self.closed = True
            self.writer.close()
            for sink in self.sinks:
                sink.close()


def recorded_topics(scen) -> dict[str, str]:
    """Every topic a run of this scenario records, with its type: the data links, the events
    and /clock. The lockstep control topics (register, step, done) are not recorded; the
    per-step compute times they carry go to timing.json in the run directory."""
    topics = {l.topic: l.type for l in scen.links}
    topics[EVENTS_TOPIC] = "atlas_msgs/msg/Event"
    topics[CLOCK_TOPIC] = "rosgraph_msgs/msg/Clock"
    return topics


def bag_metadata(scen, mode: str) -> dict[str, str]:
    from atlas_sim.scenario import canonical_yaml
    return {"atlas.scenario": scen.name, "atlas.scenario_yaml": canonical_yaml(scen),
            "atlas.seed": str(scen.seed), "atlas.code_version": code_version(), "atlas.mode": mode}


class RecordState:
    """What a closed recording leaves for the summary: counts, digest, events, last messages.

    The distributed recorder process saves it as record.json; the launcher loads it.
    """

    def __init__(self, counts, digest, events, last, types, lost=None, signal=None):
        self.counts, self._digest, self.events, self.last, self.types = dict(counts), digest, list(events), dict(last), dict(types)
        self.lost = dict(lost or {})
        self.signal = signal

    @classmethod
    def of(cls, rec: "Recorder") -> "RecordState":
        return cls(rec.counts, rec.digest(), rec.events, rec.last, rec.types)

    def digest(self) -> str:
        return self._digest

    def last_message(self, topic: str, first: bool = False):
        data = self.last.get(FIRST_PREFIX + topic if first else topic)
        return None if data is None else typestore().deserialize_cdr(data, self.types[topic])

    def save(self, path: str) -> None:
        with open(path, "w") as fh:
            json.dump({"counts": self.counts, "digest": self._digest, "events": self.events,
                       "last": {k: v.hex() for k, v in self.last.items()}, "types": self.types,
                       "lost": self.lost, "signal": self.signal}, fh)

    @classmethod
    def load(cls, path: str) -> "RecordState":
        with open(path) as fh:
            d = json.load(fh)
        return cls(d["counts"], d["digest"], d["events"], {k: bytes.fromhex(v) for k, v in d["last"].items()},
                   d["types"], d.get("lost"), d.get("signal"))


def write_timing(path: str, timing: dict) -> None:
    """Per-module compute time of every step: {module: {"t_ns": [...], "compute_ns": [...]}}."""
    with open(path, "w") as fh:
        json.dump(timing, fh)
