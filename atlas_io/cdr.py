"""Compiled CDR codecs and lean message classes, generated from the atlas_msgs definitions.

Purpose
    The message path of every run mode: adapters build *lean* messages (plain slotted
    objects with the fields of the ROS type, no per-field checks), the runtimes encode
    them once to standard CDR (the bytes that travel on the wire and go to the bag), and
    nodes decode received bytes back into lean messages. For each message type this
    module generates, from the type's field list (the rclpy class introspection), a
    Python encoder and decoder specialised to the layout: scalars packed together with
    one ``struct`` call where their alignment is known when the code is generated, arrays
    through the buffer protocol.

Assumptions
    Little-endian plain CDR (XCDR1) as ROS 2 writes it: a 4-byte encapsulation header
    ``00 01 00 00``, every primitive aligned to its size relative to the end of that
    header, strings and sequences prefixed by a uint32 count (strings count their NUL).
    The canonical form written here has every padding byte zero, no alignment after an
    empty sequence (nothing follows its count) and no trailing bytes: the form rosbags
    writes. Fast CDR (rclpy) reads it, and writes the same layout with unspecified
    padding and trailing bytes, which the decoder ignores; ``canonical(type, data)``
    therefore maps any received bytes to the one canonical form.
Limitations
    wstrings and bounded-string length checks are not handled (atlas_msgs uses neither).
    An encoder accepts any object with the fields (lean or rclpy message); a fixed array
    of the wrong length or a value of the wrong kind raises ValueError naming the type.
References
    OMG DDS-XTypes 1.3, section 7.4.3 (XCDR1 encoding); ROS 2 rosidl type strings.
"""

from __future__ import annotations

import array
import importlib
import re
import struct
from functools import cache

import numpy as np

# ROS type string -> (struct code, size, numpy dtype): the one table of primitive layouts
BASE = {
    "double": ("d", 8, "<f8"),
    "float": ("f", 4, "<f4"),
    "int64": ("q", 8, "<i8"),
    "uint64": ("Q", 8, "<u8"),
    "int32": ("i", 4, "<i4"),
    "uint32": ("I", 4, "<u4"),
    "int16": ("h", 2, "<i2"),
    "uint16": ("H", 2, "<u2"),
    "int8": ("b", 1, "i1"),
    "uint8": ("B", 1, "u1"),
    "octet": ("B", 1, "u1"),
    "byte": ("B", 1, "u1"),
    "char": ("B", 1, "u1"),
    "boolean": ("?", 1, "?"),
}
# the .msg names of the same primitives (rosbags' type store spells them so)
_MSG_NAMES = {"float64": "double", "float32": "float", "bool": "boolean"}


def size_of(base: str) -> int:
    """Size [bytes] of a primitive, by its rosidl name ('double') or its .msg name ('float64')."""
    return BASE[_MSG_NAMES.get(base, base)][1]


def dtype_of(base: str) -> str:
    """Little-endian numpy dtype of a primitive, by its rosidl name or its .msg name."""
    return BASE[_MSG_NAMES.get(base, base)][2]


_DEFAULT = {"d": 0.0, "f": 0.0, "?": False}
_ARRAYCODE = {
    "<f8": "d",
    "<f4": "f",
    "<i8": "q",
    "<u8": "Q",
    "<i4": "i",
    "<u4": "I",
    "<i2": "h",
    "<u2": "H",
    "i1": "b",
    "u1": "B",
}
_SEQ = re.compile(r"^sequence<([^,>]+)(?:,\s*\d+)?>$")
_ARR = re.compile(r"^(.+)\[(\d+)\]$")
_STR = re.compile(r"^w?string(?:<\d+>)?$")


# ----------------------------------------------------------------------------- types
def _norm(typename: str) -> str:
    """'std_msgs/Header' or 'std_msgs/msg/Header' -> 'std_msgs/msg/Header'."""
    parts = typename.split("/")
    return f"{parts[0]}/msg/{parts[-1]}"


@cache
def ros_class(typename: str):
    """The rclpy message class of 'pkg/msg/Type'."""
    pkg, _, name = _norm(typename).split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def typename_of(obj) -> str:
    """'pkg/msg/Type' of a lean or rclpy message (or class)."""
    cls = obj if isinstance(obj, type) else type(obj)
    tn = getattr(cls, "_typename", None)
    if tn is None:
        tn = f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"
    return tn


def _parse(t: str):
    """A rosidl type string -> ('prim', code) | ('string',) | ('msg', type) | ('array'|'seq', elem, n)."""
    m = _SEQ.match(t)
    if m:
        return ("seq", _parse(m.group(1).strip()), None)
    m = _ARR.match(t)
    if m:
        return ("array", _parse(m.group(1)), int(m.group(2)))
    if _STR.match(t):
        return ("string",)
    if t in BASE:
        return ("prim", t)
    if "/" in t:
        return ("msg", _norm(t))
    raise ValueError(f"unsupported field type {t!r}")


def field_types(typename: str) -> dict:
    """{field: rosidl type string} of a message type, in CDR order: from its rclpy class, or
    from the Jazzy type store (``atlas_io.typestore``) for a standard type whose Python
    package is not installed (tf2_msgs)."""
    try:
        return ros_class(typename).get_fields_and_field_types()
    except ImportError:
        from atlas_io.typestore import typestore

        try:
            _consts, defs = typestore().fielddefs[_norm(typename)]
        except KeyError:
            raise AttributeError(f"unknown message type {typename}") from None
        return {name: _rosidl(node, arg) for name, (node, arg) in defs}


def _rosidl(node: int, arg) -> str:
    """A rosbags field definition (node kind, argument) as a rosidl type string."""
    if node == 1:  # BASE: (type, string bound)
        return _MSG_NAMES.get(arg[0], arg[0])
    if node == 2:  # NAME: a message type
        return arg
    (enode, earg), n = arg
    elem = _rosidl(enode, earg)
    return f"{elem}[{n}]" if node == 3 else f"sequence<{elem}>"


@cache
def fields(typename: str) -> tuple:
    """((name, parsed type), ...) of a message type, in CDR order."""
    return tuple((k, _parse(v)) for k, v in field_types(typename).items())


def _constants(cls) -> dict:
    for k, v in type(cls).__dict__.items():
        if k.endswith("__constants") and isinstance(v, dict):
            return dict(v)
    return {}


# ----------------------------------------------------------------------------- lean classes
def _eq(a, b) -> bool:
    if isinstance(a, (np.ndarray, array.array)) or isinstance(b, (np.ndarray, array.array)):
        return len(a) == len(b) and bool(np.array_equal(np.asarray(a), np.asarray(b)))
    return a == b


@cache
def lean_class(typename: str):
    """The lean message class of a type: the fields of the ROS message as plain slots.

    Construct it like the rclpy class (keyword fields, the others get the ROS defaults:
    zeros for numbers and fixed arrays, empty sequences, default sub-messages); fields
    are read and set as attributes, with no checks. Numeric fixed arrays and sequences
    are numpy arrays of the field's dtype (the constructor converts other array-likes,
    as rclpy does; assign arrays of that dtype after construction), bool arrays and
    sequences lists; constants are class attributes.
    """
    typename = _norm(typename)
    fl = fields(typename)
    try:
        rcls = ros_class(typename)
        ros_default = rcls()
    except (ImportError, AttributeError):  # a type known from the type store only
        rcls = ros_default = None
    ns = {"_np": np, "_zeros": np.zeros, "_ND": np.ndarray, "_asarray": np.asarray}
    params, body = [], []
    for name, ty in fl:
        kind = ty[0]
        if kind == "prim":
            # the default of the .msg file (geometry_msgs/Quaternion: w = 1), as rclpy has it
            code = BASE[ty[1]][0]
            dflt = type(_DEFAULT.get(code, 0))(getattr(ros_default, name, 0))
            params.append(f"{name}={dflt!r}")
            body.append(f"    self.{name} = {name}")
            continue
        params.append(f"{name}=None")
        if kind == "string":
            dflt = "''"
        elif kind == "msg":
            ns[f"_C_{name}"] = lean_class(ty[1])
            dflt = f"_C_{name}()"
        elif ty[1][0] == "prim" and ty[1][1] != "boolean":
            # numeric arrays and sequences are numpy arrays of the field's dtype, as in rclpy
            dt = BASE[ty[1][1]][2]
            dts = f"_DT_{name}"
            ns[dts] = np.dtype(dt)
            n0 = ty[2] if kind == "array" else 0
            body.append(f"    if {name} is None: {name} = _zeros({n0}, {dts})")
            body.append(
                f"    elif type({name}) is not _ND or {name}.dtype is not {dts}: {name} = _asarray({name}, {dts})"
            )
            body.append(f"    self.{name} = {name}")
            continue
        elif kind == "array" and ty[1][0] == "prim":
            dflt = f"_zeros({ty[2]}, {BASE[ty[1][1]][2]!r})"
        elif kind == "array":
            ns[f"_C_{name}"] = lean_class(ty[1][1]) if ty[1][0] == "msg" else None
            dflt = f"[_C_{name}() for _ in range({ty[2]})]" if ty[1][0] == "msg" else f"[''] * {ty[2]}"
        else:
            dflt = "[]"
        body.append(f"    self.{name} = {dflt} if {name} is None else {name}")
    src = "def __init__(self, " + ", ".join(params) + "):\n" + ("\n".join(body) or "    pass") + "\n"
    exec(compile(src, f"<lean {typename}>", "exec"), ns)  # noqa: S102 - generated from the type definition
    names = tuple(n for n, _ in fl)

    def __eq__(self, other):
        return type(other) is type(self) and all(_eq(getattr(self, n), getattr(other, n)) for n in names)

    def __repr__(self):
        return (
            f"{typename.replace('/msg/', '.msg.').replace('/', '.')}("
            + ", ".join(f"{n}={getattr(self, n)!r}" for n in names)
            + ")"
        )

    attrs = {
        "__slots__": names,
        "__init__": ns["__init__"],
        "__eq__": __eq__,
        "__repr__": __repr__,
        "__hash__": None,
        "_typename": typename,
        "get_fields_and_field_types": staticmethod(lambda: field_types(typename)),
        "__doc__": f"Lean {typename} (atlas_io.cdr.lean_class).",
    }
    if rcls is not None:
        attrs["SLOT_TYPES"] = rcls.SLOT_TYPES
        attrs.update(_constants(rcls))
    return type(typename.split("/")[-1], (), attrs)


# ----------------------------------------------------------------------------- code generation
class _Gen:
    """Source generator keeping what is known of the offset's alignment (off = rem mod `mod`):
    padding whose size is known when the code is generated goes into the pending ``struct``
    format, the rest is computed at run time (``PAD``)."""

    PAD: tuple[str, ...] = ()

    def __init__(self, ns):
        self.lines: list[str] = []
        self.ns = ns
        self.k = 0
        self.mod, self.rem = 8, 0
        self.fmt, self.items, self.size = "", [], 0
        self.ind = "    "

    def sym(self, prefix, value):
        self.k += 1
        name = f"_{prefix}{self.k}"
        self.ns[name] = value
        return name

    def var(self, prefix="v"):
        self.k += 1
        return f"_{prefix}{self.k}"

    def emit(self, line):
        self.lines.append(self.ind + line)

    def flush(self):
        raise NotImplementedError

    def align(self, a):
        if a == 1:
            return
        if self.mod % a == 0:
            pad = (-self.rem) % a
            if pad:
                self.fmt += f"{pad}x"
                self.size += pad
                self.rem = (self.rem + pad) % self.mod
            return
        self.flush()
        for line in self.PAD:
            self.emit(line.format(m=a - 1))
        self.mod, self.rem = a, 0

    def advance(self, n):
        self.rem = (self.rem + n) % self.mod

    def unknown(self, mod=1):
        self.mod, self.rem = mod, 0

    def scalar(self, item, t):
        code, size, _ = BASE[t]
        self.align(size)
        self.fmt += code
        self.items.append(item)
        self.size += size
        self.advance(size)


class _Enc(_Gen):
    PAD = ("_p = -off & {m}", "if _p:", "    ap(_Z[_p]); off += _p")

    def flush(self):
        if self.fmt:
            pk = self.sym("S", struct.Struct("<" + self.fmt).pack)
            self.emit(f"ap({pk}({', '.join(self.items)}))")
            self.emit(f"off += {self.size}")
            self.fmt, self.items, self.size = "", [], 0

    def buffer(self, expr, dt, n=None, code=None):
        """bytes of an array-like ``expr`` as dtype ``dt``: fast paths for numpy arrays,
        array.array and (fixed size ``n``) lists and tuples of Python numbers."""
        v = self.var()
        self.emit(f"{v} = {expr}")
        tc = _ARRAYCODE.get(dt)
        nd = f"type({v}) is _ND and {v}.dtype is {self.sym('DT', np.dtype(dt))}"
        if tc is not None:
            fast = f"({nd}) or (type({v}) is _AR and {v}.typecode == {tc!r})"
        else:
            fast = nd
        slow = f"_asarray({v}, {dt!r}).tobytes()"
        if n is not None:
            pk = self.sym("P", struct.Struct(f"<{n}{code}").pack)
            slow = f"({pk}(*{v}) if type({v}) in _LT else {slow})"
        return v, f"({v}.tobytes() if {fast} else {slow})"

    def string(self, expr):
        self.align(4)
        self.flush()
        s = self.var("s")
        self.emit(f"{s} = {expr}.encode()")
        self.emit(f"ap(_U32(len({s}) + 1)); ap({s}); ap(b'\\x00'); off += len({s}) + 5")
        self.unknown()

    def field(self, expr, ty):
        kind = ty[0]
        if kind == "prim":
            self.scalar(expr, ty[1])
        elif kind == "string":
            self.string(expr)
        elif kind == "msg":
            v = self.var("m")
            self.flush()
            self.emit(f"{v} = {expr}")
            for name, sub in fields(ty[1]):
                self.field(f"{v}.{name}", sub)
        elif kind in ("array", "seq"):
            elem, n = ty[1], ty[2]
            if kind == "seq":
                self.align(4)
                self.flush()
                v = self.var()
                self.emit(f"{v} = {expr}")
                self.emit(f"_n = len({v}); ap(_U32(_n)); off += 4")
                expr, count = v, "_n"
                self.unknown(4)
            else:
                count = str(n)
            if elem[0] == "prim":
                _c, size, dt = BASE[elem[1]]
                if kind == "array":
                    self.align(size)
                    self.flush()
                    _v, b = self.buffer(expr, dt, n, _c)
                    self.emit(f"ap({b}); off += {n * size}")
                    self.advance(n * size)
                else:
                    self.emit("if _n:")
                    self.ind += "    "
                    if size > 1:
                        self.emit(f"_p = -off & {size - 1}")
                        self.emit("if _p:")
                        self.emit("    ap(_Z[_p]); off += _p")
                    _v, b = self.buffer(expr, dt)
                    self.emit(f"ap({b}); off += _n * {size}")
                    self.ind = self.ind[:-4]
                    self.unknown(min(size, 4) if size > 1 else 1)
            elif elem[0] == "string" and kind == "seq":
                # the strings follow the 4-aligned count: their bytes do not depend on where
                self.emit(f"_b = _strseq({expr}); ap(_b); off += len(_b)")
                self.unknown()
            else:
                self.flush()
                flat = _flat(elem[1]) if elem[0] == "msg" else None
                saved = self.ind
                if flat is not None:
                    # messages of one primitive type without padding (Point, ColorRGBA...):
                    # a 2-D numpy array of them (one row per element) is written as it is
                    base, k = flat
                    _c, size, dt = BASE[base]
                    nbytes = f"{count} * {k * size}"
                    ok = (
                        f"type({expr}) is _ND and {expr}.dtype is {self.sym('DT', np.dtype(dt))} and "
                        f"{expr}.shape[1:] == ({k},)"
                    )
                    if kind == "array":
                        ok += f" and len({expr}) == {n}"
                    self.emit(f"if {ok}:")
                    self.emit(f"    if {count}:")
                    if size > 1:
                        self.emit(f"        _p = -off & {size - 1}")
                        self.emit("        if _p:")
                        self.emit("            ap(_Z[_p]); off += _p")
                    self.emit(f"        ap({expr}.tobytes()); off += {nbytes}")
                    self.emit("else:")
                    self.ind += "    "
                e = self.var("e")
                self.emit(f"for {e} in {expr}:")
                self.ind += "    "
                self.unknown()
                self.field(e, elem)
                self.flush()
                self.emit("pass")
                self.ind = saved
                self.unknown()


@cache
def _flat(typename: str):
    """(primitive, count) when a message is a run of one numeric primitive with no padding
    (geometry_msgs/Point: ('double', 3)), else None."""
    base, k = None, 0
    for _name, ty in fields(typename):
        if ty[0] == "prim":
            b, m = ty[1], 1
        elif ty[0] == "array" and ty[1][0] == "prim":
            b, m = ty[1][1], ty[2]
        elif ty[0] == "msg":
            sub = _flat(ty[1])
            if sub is None:
                return None
            b, m = sub
        else:
            return None
        if b == "boolean" or (base is not None and b != base):
            return None
        base, k = b, k + m
    return (base, k) if base is not None else None


_STRSEQ: dict[tuple, bytes] = {}


def _strseq(v) -> bytes:
    """CDR bytes of the strings of a string sequence that starts 4-aligned (cached: such
    sequences are mostly the same names at every step)."""
    key = tuple(v)
    b = _STRSEQ.get(key)
    if b is None:
        parts, off = [], 0
        for x in key:
            e = x.encode()
            pad = -off & 3
            parts += [b"\x00" * pad, struct.pack("<I", len(e) + 1), e, b"\x00"]
            off += pad + len(e) + 5
        b = b"".join(parts)
        if len(_STRSEQ) > 1024:
            _STRSEQ.clear()
        _STRSEQ[key] = b
    return b


def _generate_encoder(typename: str, part: bool):
    """The encoder of ``typename``: of a whole message (``part`` False: the encapsulation
    header, then the body from offset 0) or of a part of an enclosing message (``part`` True:
    the body from a given offset, its alignment unknown when the code is generated)."""
    typename = _norm(typename)
    ns = {
        "_Z": [b"\x00" * k for k in range(8)],
        "_U32": struct.Struct("<I").pack,
        "_ND": np.ndarray,
        "_AR": array.array,
        "_asarray": np.asarray,
        "_join": b"".join,
        "_LT": (list, tuple),
        "_strseq": _strseq,
        "_SE": struct.error,
        "_diagnose": lambda m: _diagnose(typename, m),
    }
    g = _Enc(ns)
    if part:
        g.unknown()
    for name, ty in fields(typename):
        g.field(f"m.{name}", ty)
    g.flush()
    args = "m, off" if part else "m"
    head = (
        ["    parts = []; ap = parts.append"]
        if part
        else ["    parts = [b'\\x00\\x01\\x00\\x00']; ap = parts.append; off = 0"]
    )
    src = [
        f"def enc({args}):",
        *head,
        *g.lines,
        "    return _join(parts), off",
        "",
        f"def encode({args}):",
        "    try:",
        f"        data, end = enc({args})",
        "    except (TypeError, ValueError, AttributeError, _SE) as exc:",
        f"        raise ValueError('cannot encode {typename}: ' + _diagnose(m) + ' (' + str(exc) + ')') from exc",
    ]
    if not part:
        src += [
            "    if len(data) != end + 4:",
            f"        raise ValueError('cannot encode {typename}: ' + _diagnose(m))",
        ]
    src.append("    return data")
    exec(compile("\n".join(src), f"<encode {'part ' if part else ''}{typename}>", "exec"), ns)  # noqa: S102
    ns["encode"].source = "\n".join(src)
    return ns["encode"]


@cache
def encoder(typename: str):
    """A function message -> canonical CDR bytes for ``typename`` ('pkg/msg/Type').

    The message may be a lean message or an rclpy message (any object with the fields)."""
    return _generate_encoder(typename, part=False)


@cache
def part_encoder(typename: str):
    """A function (message, offset) -> the canonical CDR bytes of the message as an element of
    an enclosing message, where it starts at body ``offset`` (bytes after the encapsulation
    header; its padding depends on the offset modulo 8).

    ``encoder(Outer)`` of an outer message equals its parts encoded in turn at their offsets:
    what lets a growing sequence be encoded one element at a time (``atlas_io.viz.PathEncoder``)."""
    return _generate_encoder(typename, part=True)


def _diagnose(typename: str, m) -> str:
    for name, ty in fields(typename):
        v = getattr(m, name, None)
        if v is None:
            return f"field {name} is missing"
        if ty[0] == "array" and ty[1][0] == "prim":
            try:
                a = np.asarray(v, dtype=BASE[ty[1][1]][2])
            except (TypeError, ValueError):
                return f"field {name} is not an array of {ty[1][1]}"
            if a.size != ty[2]:
                return f"field {name} must have {ty[2]} {ty[1][1]} values, got {a.size}"
        if ty[0] == "seq" and ty[1][0] == "prim":
            a = np.asarray(v)
            if a.ndim != 1:
                return f"field {name}: a 1-D sequence of {ty[1][1]} is required, got shape {a.shape}"
    return "a field has the wrong size or kind"


class _Dec(_Gen):
    """Generates ``dec(d)`` reading absolute offsets ``o`` (the body starts at 4)."""

    PAD = ("o += (4 - o) & {m}",)

    def flush(self):
        if self.fmt:
            up = self.sym("U", struct.Struct("<" + self.fmt).unpack_from)
            tg = ", ".join(self.items) + ("," if len(self.items) == 1 else "")
            self.emit(f"{tg} = {up}(d, o)" if self.items else "pass")
            self.emit(f"o += {self.size}")
            self.fmt, self.items, self.size = "", [], 0

    def obj(self, typename, target):
        """Decode a message of ``typename`` into a new lean object assigned to ``target``."""
        self.flush()
        cls = self.sym("C", lean_class(typename))
        v = self.var("m")
        self.emit(f"{v} = _new({cls})")
        for name, ty in fields(typename):
            self.field(f"{v}.{name}", ty)
        self.flush()
        self.emit(f"{target} = {v}")

    def field(self, target, ty):
        kind = ty[0]
        if kind == "prim":
            self.scalar(target, ty[1])
        elif kind == "string":
            self.align(4)
            self.flush()
            self.emit("_n, = _U32(d, o)")
            self.emit(f"{target} = d[o + 4:o + 3 + _n].decode(); o += 4 + _n")
            self.unknown()
        elif kind == "msg":
            self.obj(ty[1], target)
        else:
            elem, n = ty[1], ty[2]
            if kind == "seq":
                self.align(4)
                self.flush()
                self.emit("_n, = _U32(d, o); o += 4")
                count = "_n"
                self.unknown(4)
            else:
                count = str(n)
            if elem[0] == "prim":
                _c, size, dt = BASE[elem[1]]
                if kind == "seq":
                    if size > 1:
                        self.emit(f"if _n: o += (4 - o) & {size - 1}")
                    self.unknown(min(size, 4) if size > 1 else 1)
                else:
                    self.align(size)
                    self.flush()
                if elem[1] == "boolean":
                    self.emit(f"{target} = [x != 0 for x in d[o:o + {count}]]")
                else:
                    self.emit(f"{target} = _fb(d, {dt!r}, {count}, o)")
                self.emit(f"o += {count} * {size}")
                if kind == "array":
                    self.advance(n * size)
            else:
                self.flush()
                lst = self.var("l")
                e = self.var("e")
                self.emit(f"{lst} = []")
                self.emit(f"for _i in range({count}):")
                saved = self.ind
                self.ind += "    "
                self.unknown()
                if elem[0] == "string":
                    self.field(e, elem)
                else:
                    self.obj(elem[1], e)
                self.flush()
                self.emit(f"{lst}.append({e})")
                self.ind = saved
                self.emit(f"{target} = {lst}")
                self.unknown()


@cache
def decoder(typename: str):
    """A function CDR bytes -> lean message of ``typename``.

    Reads the canonical form and the form DDS serializers write (padding ignored,
    trailing bytes ignored); numeric arrays are writable numpy arrays on a private copy
    of the bytes."""
    typename = _norm(typename)
    ns = {"_U32": struct.Struct("<I").unpack_from, "_fb": np.frombuffer, "_new": object.__new__}
    g = _Dec(ns)
    g.obj(typename, "res")
    src = [
        "def dec(d):",
        "    d = bytearray(d); o = 4",
        *g.lines,
        "    return res, o",
        "",
        "def decode(data):",
        "    try:",
        "        return dec(data)[0]",
        "    except (struct.error, ValueError, IndexError, UnicodeDecodeError) as exc:",
        f"        raise ValueError('cannot decode {typename}: ' + str(exc)) from exc",
    ]
    ns["struct"] = struct
    exec(compile("\n".join(src), f"<decode {typename}>", "exec"), ns)  # noqa: S102
    return ns["decode"]


class _Len(_Dec):
    """Generates ``length(d)``: the end offset of the message, reading only the counts of its
    strings and sequences (the layout walk of ``_Dec``, nothing decoded)."""

    def flush(self):
        if self.size:
            self.emit(f"o += {self.size}")
        self.fmt, self.items, self.size = "", [], 0

    def obj(self, typename, target=None):
        for _name, ty in fields(typename):
            self.field(None, ty)

    def field(self, target, ty):
        kind = ty[0]
        if kind == "prim":
            self.scalar(None, ty[1])
        elif kind == "string":
            self.align(4)
            self.flush()
            self.emit("_n, = _U32(d, o); o += 4 + _n")
            self.unknown()
        elif kind == "msg":
            self.obj(ty[1])
        else:
            elem, n = ty[1], ty[2]
            if kind == "seq":
                self.align(4)
                self.flush()
                self.emit("_n, = _U32(d, o); o += 4")
                count = "_n"
                self.unknown(4)
            else:
                count = str(n)
            if elem[0] == "prim":
                _c, size, _dt = BASE[elem[1]]
                if kind == "seq":
                    if size > 1:
                        self.emit(f"if _n: o += (4 - o) & {size - 1}")
                    self.unknown(min(size, 4) if size > 1 else 1)
                    self.emit(f"o += _n * {size}")
                else:
                    self.align(size)
                    self.size += n * size
                    self.advance(n * size)
            else:
                self.flush()
                self.emit(f"for _i in range({count}):")
                saved = self.ind
                self.ind += "    "
                self.unknown()
                self.field(None, elem)
                self.flush()
                self.emit("pass")
                self.ind = saved
                self.unknown()


@cache
def length(typename: str):
    """A function CDR bytes of ``typename`` -> the length of its canonical form: what an
    atlas encoder wrote, without the padding DDS adds at the end of a sample (the end offset
    of the last field; nothing is decoded)."""
    typename = _norm(typename)
    ns = {"_U32": struct.Struct("<I").unpack_from}
    g = _Len(ns)
    g.obj(typename)
    g.flush()
    src = ["def length(d):", "    o = 4", *g.lines, "    return o"]
    exec(compile("\n".join(src), f"<length {typename}>", "exec"), ns)  # noqa: S102
    return ns["length"]


def encode(msg) -> bytes:
    """Canonical CDR bytes of a lean or rclpy message."""
    return encoder(typename_of(msg))(msg)


def canonical(typename: str, data) -> bytes:
    """The canonical form of CDR bytes of ``typename`` (from any writer)."""
    return encoder(typename)(decoder(typename)(data))


def stamp_ns(data) -> int:
    """Sim time [ns] of serialized bytes whose first field is a Header or a Time."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nsec
