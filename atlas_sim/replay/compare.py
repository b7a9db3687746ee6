"""Message comparison of a replay: CDR bytes first, then field by field to name the first difference."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np

EVENT_TYPE = "atlas_msgs/msg/Event"


@cache
def _to_rclpy(typename: str):
    """A function: rosbags message object -> rclpy message object of the same type."""
    from rosbags.interfaces import Nodetype

    from atlas_io.cdr import ros_class

    from atlas_io.typestore import typestore

    store = typestore()
    cls = ros_class(typename)
    convs = []
    for name, (node, arg) in store.fielddefs[typename][1]:
        if node == Nodetype.NAME:
            convs.append((name, _to_rclpy(arg)))
        elif node == Nodetype.BASE:
            convs.append((name, None))
        else:
            (enode, earg), _n = arg
            if enode == Nodetype.BASE and earg[0] != "string":
                convs.append((name, lambda v: v.tolist() if hasattr(v, "tolist") else list(v)))
            elif enode == Nodetype.BASE:
                convs.append((name, list))
            else:
                sub = _to_rclpy(earg)
                convs.append((name, lambda v, sub=sub: [sub(x) for x in v]))

    def convert(obj):
        return cls(**{n: (getattr(obj, n) if f is None else f(getattr(obj, n))) for n, f in convs})

    return convert


def decode(data: bytes, typename: str):
    """Canonical CDR bytes -> rosbags message object."""
    from atlas_io.typestore import typestore

    return typestore().deserialize_cdr(data, typename)


def to_rclpy(data: bytes, typename: str):
    """Canonical CDR bytes (as recorded) -> rclpy message object."""
    return _to_rclpy(typename)(decode(data, typename))


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.generic):
        return repr(v.item())
    return repr(v)


def _same_float(a: float, b: float, rtol: float, atol: float) -> bool:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def first_difference(a, b, rtol: float = 0.0, atol: float = 0.0, path: str = ""):
    """The first field where two decoded messages differ: (path, value in a, value in b), or None."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        for f in dataclasses.fields(a):
            if f.name.startswith("__"):
                continue
            d = first_difference(
                getattr(a, f.name), getattr(b, f.name), rtol, atol, f"{path}.{f.name}" if path else f.name
            )
            if d:
                return d
        return None
    if isinstance(a, (np.ndarray, list, tuple)) or isinstance(b, (np.ndarray, list, tuple)):
        la, lb = len(a), len(b)
        for i in range(min(la, lb)):
            d = first_difference(a[i], b[i], rtol, atol, f"{path}[{i}]")
            if d:
                return d
        if la != lb:
            return f"{path} (length)", la, lb
        return None
    if isinstance(a, (float, np.floating)) or isinstance(b, (float, np.floating)):
        if not _same_float(float(a), float(b), rtol, atol):
            return path, a, b
        return None
    if isinstance(a, np.generic):
        a = a.item()
    if isinstance(b, np.generic):
        b = b.item()
    return None if a == b else (path, a, b)


@dataclasses.dataclass
class Divergence:
    topic: str
    t_ns: int
    field: str
    recorded: str
    replayed: str

    def where(self, node: str) -> str:
        """``gnc diverged at t = 58.000000 s on /atlas/gnc/me_cmd, field throttle[0]``."""
        return f"{node} diverged at t = {self.t_ns / 1e9:.6f} s on {self.topic}, field {self.field}"

    def text(self, node: str) -> str:
        """The divergence in one line: where, and both values."""
        return f"{self.where(node)}: recorded {self.recorded}, replayed {self.replayed}"

    def as_dict(self) -> dict:
        return {
            "topic": self.topic,
            "t_ns": self.t_ns,
            "t_s": self.t_ns / 1e9,
            "field": self.field,
            "recorded": self.recorded,
            "replayed": self.replayed,
        }


def compare(topic: str, typename: str, t_ns: int, recorded: bytes, replayed: bytes, rtol: float, atol: float):
    """A Divergence if the two serialized messages differ (beyond rtol/atol on floats), else None."""
    if recorded == replayed:
        return None
    a, b = decode(recorded, typename), decode(replayed, typename)
    d = first_difference(a, b, rtol, atol)
    if d is None:
        return None
    return Divergence(topic, t_ns, d[0] or "(message)", _fmt(d[1]), _fmt(d[2]))
