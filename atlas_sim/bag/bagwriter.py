"""A rosbag2 (MCAP storage) writer that keeps the bag readable while it grows, and its repair.

Purpose
    The run recorder's storage. Messages are written in the order they are given (the
    recorder gives the canonical order), in chunks closed at the caller's request (every
    second of sim time) or when they exceed ``CHUNK_BYTES``. After each chunk the file
    ends with a DataEnd record and a Footer without summary, so that the file is a valid
    MCAP at every moment between chunks: rosbags (metadata scan) and the mcap library
    (linear reading) read it up to the last chunk even if the process is killed. ``close``
    appends the summary (schemas, channels, chunk indexes, statistics, the rosbag2
    metadata record) and writes the final ``metadata.yaml``; one is written at open too.
    ``repair`` makes a bag left by a killed or failed writer whole again.

Assumptions
    MCAP format version 0 (https://mcap.dev/spec), profile ``ros2``, CDR messages,
    uncompressed chunks. The file content depends only on what is written (no wall clock,
    no host data), so equal inputs give byte-identical files.
Limitations
    One storage file per bag. No compression.
References
    MCAP specification (Foxglove, 2023); rosbag2 ``metadata.yaml`` version 9.
"""

from __future__ import annotations

import array
import os
import struct
import sys

import yaml

from atlas_sim.run.files import write_atomic

MAGIC = b"\x89MCAP0\r\n"
CHUNK_BYTES = 1 << 20
_U16, _U32, _U64 = struct.Struct("<H").pack, struct.Struct("<I").pack, struct.Struct("<Q").pack
_REC = struct.Struct("<BQ").pack
_MSG = struct.Struct("<BQHIQQ").pack  # opcode, length, channel, sequence, log time, publish time
_MSG_FIXED = 2 + 4 + 8 + 8
_DATA_END = _REC(0x0F, 4) + _U32(0)


if array.array("Q").itemsize != 8 or sys.byteorder != "little":  # the message indexes are written so
    raise ImportError("atlas_sim.bag.bagwriter needs a little-endian host with 8-byte array('Q')")


def _str(s: str) -> bytes:
    b = s.encode()
    return _U32(len(b)) + b


def _record(op: int, body: bytes) -> bytes:
    return _REC(op, len(body)) + body


def _footer(summary_start: int = 0, summary_offset_start: int = 0) -> bytes:
    return _record(0x02, _U64(summary_start) + _U64(summary_offset_start) + _U32(0)) + MAGIC


def _map(pairs) -> bytes:
    body = b"".join(pairs)
    return _U32(len(body)) + body


def bag_file(bag_dir: str) -> str:
    return os.path.join(bag_dir, os.path.basename(os.path.normpath(bag_dir)) + ".mcap")


class BagWriter:
    """Write one rosbag2 MCAP bag. ``topics``: {topic: (type, msgdef text, type hash)}."""

    def __init__(
        self,
        bag_dir: str,
        topics: dict[str, tuple[str, str, str]],
        custom_data: dict[str, str],
        file_name: str | None = None,
    ):
        os.makedirs(bag_dir)
        self.bag_dir = bag_dir
        self.path = os.path.join(bag_dir, file_name) if file_name else bag_file(bag_dir)
        self.custom = dict(custom_data)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.topics = sorted(topics)
        self.cid = {tp: i + 1 for i, tp in enumerate(self.topics)}
        self.info = dict(topics)
        types = sorted({ty for ty, _d, _h in topics.values()})
        self.sid = {ty: i + 1 for i, ty in enumerate(types)}
        defs = {ty: d for ty, d, _h in topics.values()}
        self.schemas = [self._schema(ty, defs[ty]) for ty in types]
        self.channels = [self._channel(tp) for tp in self.topics]
        head = MAGIC + _record(0x01, _str("ros2") + _str("atlas")) + b"".join(self.schemas) + b"".join(self.channels)
        self.data_end = 0
        self.closed = False
        self.counts = {c: 0 for c in self.cid.values()}
        self.t_min, self.t_max = None, None
        self.chunk_indexes: list[bytes] = []
        self._new_topics = False
        self._new_chunk()
        self._write_at_end(head)
        self.write_metadata()

    def _schema(self, ty: str, definition: str) -> bytes:
        return _record(0x03, _U16(self.sid[ty]) + _str(ty) + _str("ros2msg") + _str(definition))

    def _channel(self, tp: str) -> bytes:
        return _record(
            0x04,
            _U16(self.cid[tp])
            + _U16(self.sid[self.info[tp][0]])
            + _str(tp)
            + _str("cdr")
            + _map([_str("offered_qos_profiles") + _str("[]")]),
        )

    def add_topic(self, topic: str, info: tuple[str, str, str]) -> None:
        """A topic known only once it has a message: its schema and channel go into the open
        chunk, before its first message (and into the summary)."""
        ty, definition, _h = info
        self.info[topic] = info
        self.cid[topic] = len(self.cid) + 1
        self.topics.append(topic)
        self.counts[self.cid[topic]] = 0
        recs = b""
        if ty not in self.sid:
            self.sid[ty] = len(self.sid) + 1
            self.schemas.append(self._schema(ty, definition))
            recs += self.schemas[-1]
        self.channels.append(self._channel(topic))
        self.buf += recs + self.channels[-1]
        self._new_topics = True

    # -- low level ---------------------------------------------------------------------
    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]

    def _write_at_end(self, data: bytes, tail: bytes = _DATA_END + _footer()) -> None:
        """Append ``data`` at the end of the data section, then a DataEnd and a Footer. On an
        error (a full disk) the file is cut back to the previous end, which stays valid."""
        try:
            os.lseek(self.fd, self.data_end, os.SEEK_SET)
            self._write_all(data + tail)
            os.ftruncate(self.fd, self.data_end + len(data) + len(tail))
        except OSError:
            try:
                os.ftruncate(self.fd, self.data_end)
                os.lseek(self.fd, self.data_end, os.SEEK_SET)
                self._write_all(_DATA_END + _footer())
            except OSError:
                pass
            raise
        self.data_end += len(data)

    def _new_chunk(self) -> None:
        self.buf = bytearray()
        self.index: dict[int, list[int]] = {}  # channel -> [log time, offset, ...]
        self.c_min, self.c_max = None, None

    # -- writing -----------------------------------------------------------------------
    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Append one message (sim-time stamp ``t_ns``) to the open chunk."""
        self.write_many([(t_ns, topic, data)])

    def write_many(self, items) -> None:
        """Append messages ``(t_ns, topic, data)`` to the open chunk, in this order."""
        cids, counts, index, buf = self.cid, self.counts, self.index, self.buf
        c_min, c_max = self.c_min, self.c_max
        pack = _MSG
        for t, topic, data in items:
            cid = cids[topic]
            seq = counts[cid]
            counts[cid] = seq + 1
            idx = index.get(cid)
            if idx is None:
                idx = index[cid] = []
            idx.append(t)
            idx.append(len(buf))
            buf += pack(0x05, _MSG_FIXED + len(data), cid, seq & 0xFFFFFFFF, t, t)
            buf += data
            if c_min is None or t < c_min:
                c_min = t
            if c_max is None or t > c_max:
                c_max = t
            if len(buf) >= CHUNK_BYTES:
                self.c_min, self.c_max = c_min, c_max
                self.end_chunk()
                index, buf, c_min, c_max = self.index, self.buf, None, None
        self.c_min, self.c_max = c_min, c_max

    def end_chunk(self) -> None:
        """Write the open chunk (if any) and its message indexes; the file stays a valid MCAP."""
        if not self.buf:
            return
        buf, index, c_min, c_max = bytes(self.buf), self.index, self.c_min, self.c_max
        self._new_chunk()
        chunk = _record(0x06, _U64(c_min) + _U64(c_max) + _U64(len(buf)) + _U32(0) + _str("") + _U64(len(buf)) + buf)
        start = self.data_end
        offsets, idx_recs, pos = [], [], start + len(chunk)
        for cid in sorted(index):
            flat = index[cid]
            rec = _record(0x07, _U16(cid) + _U32(8 * len(flat)) + array.array("Q", flat).tobytes())
            offsets.append(_U16(cid) + _U64(pos))
            idx_recs.append(rec)
            pos += len(rec)
        idx = b"".join(idx_recs)
        self._write_at_end(chunk + idx)
        self.chunk_indexes.append(
            _record(
                0x08,
                _U64(c_min)
                + _U64(c_max)
                + _U64(start)
                + _U64(len(chunk))
                + _map(offsets)
                + _U64(len(idx))
                + _str("")
                + _U64(len(buf))
                + _U64(len(buf)),
            )
        )
        self.t_min = c_min if self.t_min is None else min(self.t_min, c_min)
        self.t_max = c_max if self.t_max is None else max(self.t_max, c_max)
        if self._new_topics:  # readers take the topics from metadata.yaml: name the new ones
            self._new_topics = False
            self.write_metadata()

    def metadata(self) -> dict:
        """The rosbag2 metadata of what has been written so far (the chunks on disk)."""
        counts = dict(self.counts)
        for cid, lst in self.index.items():  # messages of the open chunk are not on disk yet
            counts[cid] -= len(lst) // 2
        return bag_metadata_dict(
            os.path.basename(self.path),
            self.topics,
            self.info,
            {tp: counts[self.cid[tp]] for tp in self.topics},
            self.t_min,
            self.t_max,
            self.custom,
        )

    def write_metadata(self) -> None:
        write_atomic(os.path.join(self.bag_dir, "metadata.yaml"), yaml.safe_dump(self.metadata(), sort_keys=True))

    def close(self) -> None:
        """Write the last chunk, the summary and the final metadata.yaml."""
        if self.closed:
            return
        try:
            self.end_chunk()
            meta = self.metadata()
            info = yaml.safe_dump(meta["rosbag2_bagfile_information"], sort_keys=True)
            md = _record(0x0C, _str("rosbag2") + _map([_str("serialized_metadata") + _str(info)]))
            md_start = self.data_end
            data_end = md_start + len(md) + len(_DATA_END)
            groups, summary, pos = [], [], data_end
            for op, recs in ((0x03, self.schemas), (0x04, self.channels), (0x08, self.chunk_indexes)):
                if recs:
                    body = b"".join(recs)
                    groups.append((op, pos, len(body)))
                    summary.append(body)
                    pos += len(body)
            chan_counts = [_U16(c) + _U64(n) for c, n in sorted(self.counts.items())]
            stats = _record(
                0x0B,
                _U64(sum(self.counts.values()))
                + _U16(len(self.schemas))
                + _U32(len(self.channels))
                + _U32(0)
                + _U32(1)
                + _U32(len(self.chunk_indexes))
                + _U64(self.t_min or 0)
                + _U64(self.t_max or 0)
                + _map(chan_counts),
            )
            groups.append((0x0B, pos, len(stats)))
            summary.append(stats)
            pos += len(stats)
            mdi = _record(0x0D, _U64(md_start) + _U64(len(md)) + _str("rosbag2"))
            groups.append((0x0D, pos, len(mdi)))
            summary.append(mdi)
            pos += len(mdi)
            offsets = b"".join(_record(0x0E, bytes([op]) + _U64(s) + _U64(n)) for op, s, n in groups)
            tail = _DATA_END + b"".join(summary) + offsets + _footer(data_end, pos)
            self._write_at_end(md, tail)
            self.write_metadata()
        finally:
            self.closed = True
            os.close(self.fd)

    def abort(self) -> None:
        """Stop writing (after an error): the file keeps its last valid end."""
        if not self.closed:
            self.closed = True
            os.close(self.fd)


class CountingStore:
    """BagWriter's interface without a file: the topics and message counts of a recording
    whose bag is not kept (a Monte Carlo run that succeeded; the Recorder digests it all the same)."""

    def __init__(
        self,
        bag_dir: str,
        topics: dict[str, tuple[str, str, str]],
        custom_data: dict[str, str],
        file_name: str | None = None,
    ):
        self.bag_dir = bag_dir
        self.topics = sorted(topics)
        self.cid = {tp: i + 1 for i, tp in enumerate(self.topics)}
        self.counts = {c: 0 for c in self.cid.values()}

    def add_topic(self, topic: str, info: tuple[str, str, str]) -> None:
        self.cid[topic] = len(self.cid) + 1
        self.topics.append(topic)
        self.counts[self.cid[topic]] = 0

    def write_many(self, items) -> None:
        cids, counts = self.cid, self.counts
        for _t, topic, _data in items:
            counts[cids[topic]] += 1

    def end_chunk(self) -> None:
        pass

    def close(self) -> None:
        pass

    def abort(self) -> None:
        pass


def bag_metadata_dict(fname, topics, info, counts, t_min, t_max, custom) -> dict:
    start = t_min or 0
    duration = (t_max - t_min) if t_min is not None else 0
    total = sum(counts.values())
    return {
        "rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [fname],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": tp,
                        "type": info[tp][0],
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [],
                        "type_description_hash": info[tp][2],
                    },
                    "message_count": counts[tp],
                }
                for tp in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": fname,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }
            ],
            "custom_data": dict(custom) or None,
            "ros_distro": "jazzy",
        }
    }


# ----------------------------------------------------------------------------- repair
def scan(path: str):
    """Read an MCAP file record by record as far as it is whole.

    Returns (schemas {id: (name, data)}, channels {id: (topic, schema id)}, messages
    [(channel, log time, data)] in file order, end offset of the last whole record of the
    data section, whether the file had a valid summary)."""
    with open(path, "rb") as fh:
        blob = fh.read()
    if not blob.startswith(MAGIC):
        raise ValueError(f"{path}: not an MCAP file")
    schemas, channels, messages = {}, {}, []
    pos, good, n = len(MAGIC), len(MAGIC), len(blob)
    summary = False

    def parse_records(data, base, inside):
        nonlocal good
        p = 0
        while p + 9 <= len(data):
            op, length = struct.unpack_from("<BQ", data, p)
            body_end = p + 9 + length
            if body_end > len(data):
                return False
            body = data[p + 9 : body_end]
            if op == 0x03:
                (sid,) = struct.unpack_from("<H", body, 0)
                (ln,) = struct.unpack_from("<I", body, 2)
                name = bytes(body[6 : 6 + ln]).decode()
                schemas[sid] = (name, body)
            elif op == 0x04:
                cid, sid = struct.unpack_from("<HH", body, 0)
                (ln,) = struct.unpack_from("<I", body, 4)
                channels[cid] = (bytes(body[8 : 8 + ln]).decode(), sid, body)
            elif op == 0x05:
                cid, _seq, t, _pt = struct.unpack_from("<HIQQ", body, 0)
                messages.append((cid, t, bytes(body[22:])))
            elif op == 0x06 and not inside:
                (rec_len,) = struct.unpack_from("<Q", body, 8 + 8 + 8 + 4 + 4 + struct.unpack_from("<I", body, 28)[0])
                off = 8 + 8 + 8 + 4 + 4 + struct.unpack_from("<I", body, 28)[0] + 8
                before = len(messages)
                if not parse_records(body[off : off + rec_len], 0, True):
                    del messages[before:]
                    return False
            elif op in (0x0F, 0x02) and not inside:
                return True
            p = body_end
            if not inside:
                good = base + p
        return p == len(data) or inside

    parse_records(memoryview(blob)[pos:], pos, False)
    try:
        summary = blob.endswith(MAGIC) and struct.unpack_from("<Q", blob, n - 8 - 20 + 0)[0] > 0
    except struct.error:
        summary = False
    return schemas, channels, messages, good, summary


def repair(bag_dir: str, custom_data: dict | None = None) -> dict:
    """Make a bag left by a killed writer whole: rewrite its MCAP file from every complete
    chunk, with indexes and summary, and its metadata.yaml. Returns what was recovered:
    {"messages": n, "per_topic": {...}, "t_last_s": ..., "was_complete": bool}."""
    path = bag_file(bag_dir)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{bag_dir}: no {os.path.basename(path)}")
    schemas, channels, messages, _good, had_summary = scan(path)
    old_meta = {}
    mpath = os.path.join(bag_dir, "metadata.yaml")
    if os.path.exists(mpath):
        with open(mpath) as fh:
            old_meta = (yaml.safe_load(fh) or {}).get("rosbag2_bagfile_information", {}) or {}
    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash", "")
        for t in old_meta.get("topics_with_message_count", []) or []
    }
    topics = {}
    for _cid, (topic, sid, _body) in sorted(channels.items()):
        name, body = schemas[sid]
        (ln,) = struct.unpack_from("<I", body, 2)
        p = 6 + ln
        (ln2,) = struct.unpack_from("<I", body, p)
        p += 4 + ln2
        (dl,) = struct.unpack_from("<I", body, p)
        topics[topic] = (name, bytes(body[p + 4 : p + 4 + dl]).decode(), hashes.get(topic, ""))
    custom = custom_data if custom_data is not None else (old_meta.get("custom_data") or {})
    tmp_dir = bag_dir.rstrip("/") + ".repair"
    if os.path.exists(tmp_dir):
        import shutil

        shutil.rmtree(tmp_dir)
    w = BagWriter(tmp_dir, topics, custom, file_name=os.path.basename(path))
    by_cid = {cid: topic for cid, (topic, _s, _b) in channels.items()}
    per_topic = {tp: 0 for tp in topics}
    for cid, t, data in messages:
        w.write(by_cid[cid], t, data)
        per_topic[by_cid[cid]] += 1
    w.close()
    os.replace(w.path, path)
    os.replace(os.path.join(tmp_dir, "metadata.yaml"), mpath)
    os.rmdir(tmp_dir)
    t_last = max((t for _c, t, _d in messages), default=None)
    return {
        "messages": len(messages),
        "per_topic": per_topic,
        "t_last_s": None if t_last is None else t_last / 1e9,
        "was_complete": bool(had_summary),
    }
