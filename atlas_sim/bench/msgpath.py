"""./atlas bench, message path: microseconds per message for each topic type.

For every recorded topic, messages of a real composed run (``scenarios/terminal.yaml``,
captured through the runtime monitor) are put through the production path again, timed
with the thread's CPU clock (best of several repeats, so other processes on the machine
count little):

- build: the lean message constructed from its field values (``atlas_io.messages``);
- serialize: its canonical CDR encoding (``atlas_io.cdr``);
- record: the recorder taking the bytes, writing the sorted batch to the bag, and its
  share of the digest;
- decode (distributed nodes only, not part of the composed path): bytes to a lean message.

``nominal`` weighs the per-type figures with the message counts of the nominal descent
(its plan, up to the 978 s touchdown) and gives the message path's total for that run.
"""

from __future__ import annotations

import os
import tempfile
import time

from atlas_core.interfaces import CLOCK_TOPIC, EVENTS_TOPIC
from atlas_io import cdr, messages

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
TARGET_US = 3.0
NOMINAL_T_END_NS = 977_875_000_000


def _cpu(fn, repeats=5) -> float:
    best = None
    for _ in range(repeats):
        t0 = time.thread_time_ns()
        fn()
        dt = time.thread_time_ns() - t0
        best = dt if best is None or dt < best else best
    return best


def capture(scenario: str, per_topic: int = 400) -> dict:
    """{topic: [message, ...]} of a composed run of ``scenario`` (at most ``per_topic`` each)."""
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    got: dict[str, list] = {}

    def monitor(rec):
        for tp, m in rec.result.messages.items():
            lst = got.setdefault(tp, [])
            if len(lst) < per_topic:
                lst.append(m)
        lst = got.setdefault(EVENTS_TOPIC, [])
        lst.extend(rec.result.events[: max(per_topic - len(lst), 0)])

    with tempfile.TemporaryDirectory(prefix="atlas-msgbench-") as tmp:
        run_composed(load(scenario), os.path.join(tmp, "run"), monitor=monitor)
    got[CLOCK_TOPIC] = [messages.clock(k * 125_000_000) for k in range(per_topic)]
    return {tp: v for tp, v in got.items() if v}


def nominal_counts(path: str) -> dict[str, int]:
    from atlas_sim.run.schedule import Plan
    from atlas_sim.run.scenario import load

    plan = Plan(load(path))
    counts = {CLOCK_TOPIC: 0}
    for t in plan.stops():
        if t > NOMINAL_T_END_NS:
            break
        counts[CLOCK_TOPIC] += 1
        for s in plan.instant(t):
            for tp in s.due_outputs:
                counts[tp] = counts.get(tp, 0) + 1
    return counts


def per_type(msgs: list, topic: str, tmp: str) -> dict:
    from atlas_sim.bag.recorder import Recorder

    m0 = msgs[0]
    ty = cdr.typename_of(m0)
    cls = cdr.lean_class(ty)
    names = list(cls.get_fields_and_field_types())
    fields = [{k: getattr(m, k) for k in names} for m in msgs]
    hdr = [(cdr.stamp_ns(cdr.encode(m)), m.header.frame_id) if "header" in names else None for m in msgs]
    enc, dec = cdr.encoder(ty), cdr.decoder(ty)
    n = len(msgs)

    def build():
        for f, h in zip(fields, hdr):
            if h is not None:
                messages._last.clear()
                f["header"] = messages.header(*h)
            cls(**f)

    datas = [enc(m) for m in msgs]

    def serialize():
        for m in msgs:
            enc(m)

    def decode():
        for d in datas:
            dec(d)

    k = [0]

    def record():
        k[0] += 1
        rec = Recorder(os.path.join(tmp, f"{topic.strip('/').replace('/', '_')}{k[0]}"), {topic: ty}, {})
        evs = [m if topic == EVENTS_TOPIC else None for m in msgs]
        t0 = time.thread_time_ns()
        for d, ev in zip(datas, evs):
            rec.add(topic, d, ev)
        rec.flush()
        rec.digest()
        dt = time.thread_time_ns() - t0
        rec.close()
        return dt

    t_build = _cpu(build) - _cpu(lambda: [messages._last.clear() for _ in hdr])
    t_ser = _cpu(serialize)
    t_rec = min(record() for _ in range(5))
    t_dec = _cpu(decode)
    us = lambda ns: round(ns / n / 1e3, 3)  # noqa: E731
    row = {
        "type": ty.split("/")[-1],
        "bytes": round(sum(map(len, datas)) / n),
        "build_us": us(t_build),
        "serialize_us": us(t_ser),
        "record_us": us(t_rec),
    }
    row["total_us"] = round(row["build_us"] + row["serialize_us"] + row["record_us"], 3)
    row["decode_us"] = us(t_dec)
    return row


def bench(scenario: str | None = None, nominal: str | None = None) -> dict:
    scenario = scenario or os.path.join(ROOT, "scenarios", "terminal.yaml")
    nominal = nominal or os.path.join(ROOT, "scenarios", "nominal.yaml")
    msgs = capture(scenario)
    with tempfile.TemporaryDirectory(prefix="atlas-msgbench-") as tmp:
        rows = {tp: per_type(v, tp, tmp) for tp, v in sorted(msgs.items())}
    counts = nominal_counts(nominal)
    total_ns = sum(c * rows[tp]["total_us"] * 1e3 for tp, c in counts.items() if tp in rows)
    n = sum(c for tp, c in counts.items() if tp in rows)
    return {
        "per_topic": rows,
        "nominal": {
            "messages": n,
            "us_per_message": round(total_ns / n / 1e3, 3) if n else None,
            "message_path_s": round(total_ns / 1e9, 3),
            "target_us_per_message": TARGET_US,
            "target_message_path_s": 0.3,
        },
        "clock": "thread CPU time, best of 5",
    }
