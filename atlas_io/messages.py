"""Lean atlas messages for the adapters: ``from atlas_io.messages import TruthState, header``.

Every atlas_msgs type (and std_msgs/Header, builtin_interfaces/Time, rosgraph_msgs/Clock)
as a lean class of ``atlas_io.cdr.lean_class``: built like the rclpy class (keyword
fields), read like it (attributes, numpy arrays for numeric arrays, constants on the
class), without the per-field checks and conversions that make an rclpy message cost
tens of microseconds. The runtimes encode them once (``atlas_io.cdr.encode``) to the same
CDR bytes the rclpy message would give.

A message is a value: once returned from a step, neither the producer nor a consumer
changes it (in composed mode consumers receive the producer's object). Give each field
an array the model will not overwrite later (a fresh result, or a copy).
"""

from __future__ import annotations

from atlas_io.cdr import lean_class

Time = lean_class("builtin_interfaces/msg/Time")
Header = lean_class("std_msgs/msg/Header")
Clock = lean_class("rosgraph_msgs/msg/Clock")
_new = object.__new__
_last: dict[str, tuple[int, object]] = {}


def stamp(t_ns: int):
    """builtin_interfaces/Time of a sim time [ns]."""
    st = _new(Time)
    st.sec, st.nanosec = divmod(int(t_ns), 1_000_000_000)
    return st


def header(t_ns: int, frame_id: str = ""):
    """std_msgs/Header stamped with sim time ``t_ns``. The messages of one instant share one
    header object per frame (headers are values, never changed in place)."""
    hit = _last.get(frame_id)
    if hit is not None and hit[0] == t_ns:
        return hit[1]
    h = _new(Header)
    h.stamp = stamp(t_ns)
    h.frame_id = frame_id
    _last[frame_id] = (t_ns, h)
    return h


def clock(t_ns: int):
    """rosgraph_msgs/Clock of a sim time [ns]."""
    c = _new(Clock)
    c.clock = stamp(t_ns)
    return c


def __getattr__(name: str):
    try:
        cls = lean_class(f"atlas_msgs/msg/{name}")
    except (AttributeError, ImportError) as exc:
        raise AttributeError(f"atlas_io.messages has no message type {name}") from exc
    globals()[name] = cls
    return cls


def fault_events(t_ns: int, source: str, started, ended) -> list:
    """The Events of one step's fault changes (atlas_core.faults.FaultClock.step): kind
    ``fault_start`` or ``fault_end``, the fault's unit, mode and magnitude as the detail."""
    import json

    event = lean_class("atlas_msgs/msg/Event")
    return [
        event(header=header(t_ns), source=source, kind=kind, detail_json=json.dumps(f.detail(), sort_keys=True))
        for kind, faults in (("fault_start", started), ("fault_end", ended))
        for f in faults
    ]
