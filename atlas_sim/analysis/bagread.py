"""Read an atlas bag into column arrays, one dict of numpy arrays per topic.

Purpose
    Load only the topics the analysis needs from a rosbag2 (MCAP) bag with rosbags
    ``AnyReader``, whose message types come from the bag itself, so a bag written by any
    GNC that publishes (some of) the atlas topics can be read. Missing topics are simply
    absent from the result.

Assumptions
    Every message's first field is a ``std_msgs/Header`` (or the bag time is used).
    Fixed-size array fields become (n, k) arrays; variable-length ones are padded with
    NaN to the longest message.
Errors
    A bag that cannot be opened or decoded (truncated, corrupt, not a rosbag2 directory)
    raises :class:`BagError` with one line naming the bag and the cause.
Limitations
    Messages are decoded in bulk (atlas_io.cdrbulk: numpy views at the field offsets of each
    distinct layout); a type it cannot handle is parsed per message with rosbags
    (~20-40 us a message), and a message without a header gets stamp 0.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import yaml

from atlas_sim.analysis import camera_nav as _camera_nav

#: topic -> fields kept (message attribute names); ``t_ns`` is always added (header stamp).
TOPIC_FIELDS = {
    "/atlas/dke/truth": (
        "r_bi_i_m",
        "v_bi_i_mps",
        "q_ib",
        "omega_bi_b_radps",
        "r_bl_l_m",
        "v_bl_l_mps",
        "q_lb",
        "altitude_m",
        "mass_kg",
        "propellant_kg",
        "slosh_x_b_m",
    ),
    "/atlas/gnc/telemetry": (
        "mode",
        "mode_name",
        "engines_active",
        "r_bl_l_est_m",
        "v_bl_l_est_mps",
        "q_lb_est",
        "r_bi_i_est_m",
        "v_bi_i_est_mps",
        "q_ib_est",
        "mass_est_kg",
        "cov_diag",
        "r_target_l_m",
        "diverts_done",
        "cov",
    ),
    "/atlas/gnc/me_cmd": ("on", "throttle"),
    "/atlas/gnc/rcs_cmd": ("cycle_s", "on_time_s"),
    "/atlas/act/telemetry": ("thrust_me_n", "me_on", "rcs_on_time_s", "fault_count"),
    "/atlas/act/gauging": ("total_kg", "sigma_kg"),
    "/atlas/sen/hda": ("valid", "divert_index", "r_target_l_m", "trigger_altitude_m"),
}
# read with the default topics where the bag holds a performance model's measurement beside an
# image path (the comparison of atlas_sim.analysis.camera_nav): the crater and VO measurements
CAMERA_TOPICS = _camera_nav.TOPICS
EVENTS_TOPIC = "/atlas/events"
#: message type -> (string array field, the array fields it names element by element)
ARRAY_LABELS = {"atlas_msgs/msg/GncTelemetry": ("sensor_names", ("rejected", "accepted"))}


class BagError(Exception):
    """The bag cannot be read; the message names the bag and the cause."""


def bag_metadata(bag_dir: str) -> dict:
    """The ``custom_data`` of the bag's metadata.yaml (atlas.scenario, atlas.seed, ...), or {}."""
    path = os.path.join(bag_dir, "metadata.yaml")
    try:
        with open(path) as fh:
            meta = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return {}
    if not isinstance(meta, dict):
        return {}
    info = meta.get("rosbag2_bagfile_information", meta)
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return dict(custom) if isinstance(custom, dict) else {}


def _column(values: list, name: str) -> np.ndarray:
    """Stack one field of every message: numbers -> (n,), arrays -> (n, k) (NaN-padded if ragged)."""
    if not values:
        return np.zeros(0)
    first = values[0]
    if isinstance(first, str):
        return np.asarray(values, dtype=object)
    if isinstance(first, (list, tuple)) and first and isinstance(first[0], str):  # string arrays
        out = np.empty(len(values), dtype=object)
        for i, v in enumerate(values):
            out[i] = tuple(v)
        return out
    if np.isscalar(first) or isinstance(first, (bool, np.generic)):
        return np.asarray(values)
    lens = {len(v) for v in values}
    if len(lens) == 1:
        return np.asarray(values, dtype=float)
    out = np.full((len(values), max(lens)), np.nan)
    for i, v in enumerate(values):
        out[i, : len(v)] = v
    return out


def _parse_each(reader, msgtype: str, data: list[bytes], fields: tuple[str, ...]) -> dict:
    """Columns by deserializing every message (rosbags), the general path."""
    c: dict[str, list] = {"t_ns": []}
    for raw in data:
        msg = reader.deserialize(raw, msgtype)
        hdr = getattr(msg, "header", None)
        c["t_ns"].append(int(hdr.stamp.sec) * 1_000_000_000 + int(hdr.stamp.nanosec) if hdr is not None else 0)
        for f in fields:
            if hasattr(msg, f):
                c.setdefault(f, []).append(getattr(msg, f))
    out = {"t_ns": np.asarray(c.pop("t_ns"), dtype=np.int64)}
    for f, vals in c.items():
        out[f] = _column(vals, f)
    return out


def read_bag(bag_dir: str, topics: dict[str, tuple[str, ...]] | None = None) -> dict:
    """Read ``topics`` (default TOPIC_FIELDS, and CAMERA_TOPICS where the bag holds the
    performance models' measurements beside an image path) and the events of a bag.

    Parameters
    ----------
    bag_dir : str
        The rosbag2 directory (holding metadata.yaml and the .mcap file).
    topics : dict, optional
        topic -> field names to keep.

    Returns
    -------
    dict
        ``{"topics": {topic: {"t_ns": (n,) int64, field: array}}, "events": [dict],
        "counts": {topic: n}, "metadata": custom_data, "last_messages": {topic: message}}``
        (the last message of each topic read, whole: string arrays such as
        GncTelemetry.sensor_names included). Topics absent from the bag are
        absent from ``topics``; fields absent from a message type are skipped.

    Raises
    ------
    BagError
        The bag is missing, truncated or corrupt (one line: the bag and the cause).
    """
    if not os.path.isfile(os.path.join(bag_dir, "metadata.yaml")):
        raise BagError(f"{bag_dir}: not a rosbag2 bag (no metadata.yaml)")
    try:
        return _read_bag(bag_dir, topics)
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - any reader or decoder failure is a bag error
        cause = " ".join(str(exc).split()) or type(exc).__name__
        raise BagError(
            f"{bag_dir}: cannot read the bag (truncated or corrupt?): {type(exc).__name__}: {cause[:300]}"
        ) from exc


def _read_bag(bag_dir: str, topics: dict[str, tuple[str, ...]] | None) -> dict:
    import json

    from rosbags.highlevel import AnyReader

    result = {"topics": {}, "events": [], "counts": {}, "metadata": bag_metadata(bag_dir), "last_messages": {}}
    from atlas_io.cdrbulk import decode

    with AnyReader([Path(bag_dir)]) as reader:
        result["counts"] = {c.topic: c.msgcount for c in reader.connections}
        if topics is None:
            image_path = any(t in result["counts"] for t in _camera_nav.MODEL_TOPICS)
            topics = {**TOPIC_FIELDS, **CAMERA_TOPICS} if image_path else TOPIC_FIELDS
        conns = [c for c in reader.connections if c.topic in topics or c.topic == EVENTS_TOPIC]
        raws: dict[str, list[bytes]] = {}
        types: dict[str, str] = {}
        for conn, _t_bag, raw in reader.messages(connections=conns):
            if conn.topic == EVENTS_TOPIC:
                msg = reader.deserialize(raw, conn.msgtype)
                hdr = msg.header
                try:
                    detail = json.loads(msg.detail_json or "{}")
                except ValueError:
                    detail = {"raw": msg.detail_json}
                result["events"].append(
                    {
                        "t_s": (hdr.stamp.sec * 1_000_000_000 + hdr.stamp.nanosec) / 1e9,
                        "source": msg.source,
                        "kind": msg.kind,
                        "detail": detail,
                    }
                )
                continue
            raws.setdefault(conn.topic, []).append(raw)
            types[conn.topic] = conn.msgtype
        for topic, data in raws.items():
            cols = decode(reader.typestore, types[topic], data, topics[topic])
            if cols is None:  # a layout the bulk decoder does not handle: parse every message
                cols = _parse_each(reader, types[topic], data, topics[topic])
            result["topics"][topic] = cols
            result["last_messages"][topic] = reader.deserialize(data[-1], types[topic])
    result["events"].sort(key=lambda e: e["t_s"])
    return result


def _read_run_json(bag_dir: str, name: str) -> dict | None:
    """RUN_DIR/<name> next to the bag, or None when it is missing or unreadable."""
    import json

    path = os.path.join(os.path.dirname(os.path.abspath(bag_dir.rstrip("/"))), name)
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def read_timing(bag_dir: str) -> dict | None:
    """RUN_DIR/timing.json next to the bag (per-module compute time per step), or None."""
    return _read_run_json(bag_dir, "timing.json")


def read_summary(bag_dir: str) -> dict | None:
    """RUN_DIR/summary.json next to the bag, or None."""
    return _read_run_json(bag_dir, "summary.json")


def topic_types(bag_dir: str) -> dict[str, str]:
    """topic -> message type of every topic in a bag (from its metadata, nothing decoded)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag_dir)]) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def _columnar(node, arg) -> bool:
    """A field that becomes columns: a primitive or string, or an array/sequence of them."""
    from rosbags.interfaces import Nodetype

    if node == Nodetype.BASE:
        return True
    if node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (enode, _earg), _n = arg
        return enode == Nodetype.BASE
    return False


def read_columns(bag_dir: str, topics: list[str] | None = None) -> dict:
    """Every top-level field of ``topics`` (default: all but the events) as column arrays.

    Returns ``{topic: {"t_ns": (n,) int64, field: array}}`` in one pass over the bag, with
    the bulk decoder where the layout allows it; a string array is an object array of
    tuples of str. Nested message fields (other than the header) are left out.
    """
    from rosbags.highlevel import AnyReader

    from atlas_io.cdrbulk import decode

    out: dict[str, dict] = {}
    with AnyReader([Path(bag_dir)]) as reader:
        conns = [
            c
            for c in reader.connections
            if (topics is None and c.topic != EVENTS_TOPIC) or (topics is not None and c.topic in topics)
        ]
        raws: dict[str, list[bytes]] = {c.topic: [] for c in conns}
        stamps: dict[str, list[int]] = {c.topic: [] for c in conns}
        types = {c.topic: c.msgtype for c in conns}
        for conn, t_bag, raw in reader.messages(connections=conns):
            raws[conn.topic].append(raw)
            stamps[conn.topic].append(t_bag)
        store = reader.typestore
        for topic, data in raws.items():
            fields = tuple(name for name, (node, arg) in store.fielddefs[types[topic]][1] if _columnar(node, arg))
            t_bag = np.asarray(stamps[topic], dtype=np.int64)
            cols = decode(store, types[topic], data, fields) if data and fields else None
            if cols is None and fields:
                cols = _parse_each(reader, types[topic], data, fields)
                if "header" not in dict(store.fielddefs[types[topic]][1]):
                    cols["t_ns"] = t_bag  # no header: the bag's time is the sim time
            out[topic] = cols if cols is not None else {"t_ns": t_bag}
    return out


def read_events(bag_dir: str) -> list[dict]:
    """The events of a bag: [{t_s, source, kind, detail}], by time."""
    return read_bag(bag_dir, topics={})["events"]
