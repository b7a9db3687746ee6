"""Fast canonical CDR serialization of rclpy message objects.

The recorder's canonical form is the CDR layout rosbags writes (little endian, padding
zeroed, no alignment after an empty sequence). Building rosbags objects from rclpy
objects and serializing those costs ~30 us a message; this module compiles, per message
type, a Python function that writes the same bytes straight from the rclpy object
(array fields through the buffer protocol). ``tests/test_msgs_cdr.py`` checks it against
rosbags for every atlas_msgs type and sequence length.
"""
from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np
from rosbags.interfaces import Nodetype

_SIZE = {"float64": 8, "float32": 4, "int64": 8, "uint64": 8, "int32": 4, "uint32": 4,
         "int16": 2, "uint16": 2, "int8": 1, "uint8": 1, "byte": 1, "char": 1, "bool": 1}
_FMT = {"float64": "d", "float32": "f", "int64": "q", "uint64": "Q", "int32": "i", "uint32": "I",
        "int16": "h", "uint16": "H", "int8": "b", "uint8": "B", "byte": "B", "char": "B", "bool": "?"}
_NP = {"float64": "<f8", "float32": "<f4", "int64": "<i8", "uint64": "<u8", "int32": "<i4", "uint32": "<u4",
       "int16": "<i2", "uint16": "<u2", "int8": "i1", "uint8": "u1", "byte": "u1", "char": "u1", "bool": "?"}


def _gen(typename: str, fielddefs, lines: list[str], obj: str, depth: int, ind: str) -> None:
    """Append source lines writing message ``obj`` of ``typename`` to ``out`` (bytearray)."""
    for name, (node, arg) in fielddefs[typename][1]:
        val = f"{obj}.{name}"
        if node == Nodetype.NAME:
            _gen(arg, fielddefs, lines, val, depth + 1, ind)
        elif node == Nodetype.BASE:
            ty = arg[0]
            if ty == "string":
                lines += [f"{ind}_s = {val}.encode()",
                          f"{ind}out += _PAD[(-len(out)) & 3]",
                          f"{ind}out += _U32(len(_s) + 1)",
                          f"{ind}out += _s",
                          f"{ind}out += b'\\x00'"]
            else:
                size = _SIZE[ty]
                if size > 1:
                    lines.append(f"{ind}out += _PAD[(-len(out)) & {size - 1}]")
                lines.append(f"{ind}out += _PK['{_FMT[ty]}']({val})")
        else:
            (enode, earg), n = arg
            seq = node == Nodetype.SEQUENCE
            v = f"_v{depth}"
            lines.append(f"{ind}{v} = {val}")
            if seq:
                lines += [f"{ind}out += _PAD[(-len(out)) & 3]", f"{ind}out += _U32(len({v}))"]
            if enode == Nodetype.BASE and earg[0] != "string":
                size = _SIZE[earg[0]]
                cond = f"len({v})" if seq else "True"
                if size > 1:
                    lines.append(f"{ind}if {cond}: out += _PAD[(-len(out)) & {size - 1}]")
                lines.append(f"{ind}out += _np.asarray({v}, '{_NP[earg[0]]}').tobytes()")
            elif enode == Nodetype.BASE:
                lines += [f"{ind}for _e in {v}:",
                          f"{ind}    _s = _e.encode()",
                          f"{ind}    out += _PAD[(-len(out)) & 3]",
                          f"{ind}    out += _U32(len(_s) + 1)",
                          f"{ind}    out += _s",
                          f"{ind}    out += b'\\x00'"]
            else:
                e = f"_e{depth}"
                lines.append(f"{ind}for {e} in {v}:")
                _gen(earg, fielddefs, lines, e, depth + 1, ind + "    ")
                lines.append(f"{ind}    pass")


@lru_cache(maxsize=None)
def serializer(typename: str):
    """A function rclpy message -> canonical CDR bytes for ``typename`` ('pkg/msg/Type')."""
    from atlas_sim.recorder import typestore
    fielddefs = typestore().fielddefs
    lines = ["def ser(m):", "    out = bytearray(b'\\x00\\x01\\x00\\x00')"]
    body: list[str] = []
    _gen(typename, fielddefs, body, "m", 0, "    ")
    lines += body
    lines.append("    return bytes(out)")
    # offsets count from the end of the 4-byte encapsulation header: shift by 4 (a multiple of 4,
    # not of 8), so alignment is computed on len(out) - 4
    src = "\n".join(lines).replace("(-len(out))", "(4 - len(out))")
    ns = {"_PAD": [b"\x00" * k for k in range(8)], "_U32": struct.Struct("<I").pack,
          "_PK": {f: struct.Struct("<" + f).pack for f in set(_FMT.values())},
          "_np": np}
    exec(compile(src, f"<cdr {typename}>", "exec"), ns)  # noqa: S102 - generated from the type definition
    return ns["ser"]
