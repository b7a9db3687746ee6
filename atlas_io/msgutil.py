"""Small helpers shared by module adapters: sim-time stamps and array fields."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import Header


def stamp(t_ns: int) -> Time:
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def header(t_ns: int, frame_id: str = "") -> Header:
    return Header(stamp=stamp(t_ns), frame_id=frame_id)


def stamp_ns(h) -> int:
    """Sim time [ns] of a header (or of a Time)."""
    s = getattr(h, "stamp", h)
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def arr(x) -> np.ndarray:
    """A message array field as a float numpy array."""
    return np.asarray(x, dtype=float)
