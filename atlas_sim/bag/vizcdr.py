"""CDR encoders for the standard visualisation types atlas adds to every bag.

Purpose
    The recorder derives Foxglove-drawable topics (geometry_msgs/PoseStamped,
    nav_msgs/Path, visualization_msgs/MarkerArray, tf2_msgs/TFMessage,
    geometry_msgs/Vector3Stamped, rcl_interfaces/Log) from the data topics. A generic
    serializer costs ~600 us for a ten-marker array; these writers append pre-packed
    blocks to one bytearray (a few us a marker).
Assumptions
    Plain little-endian CDR (XCDR1) exactly as rosbags writes it, so the bytes are the
    canonical form the recorder digests: 4-byte encapsulation header, primitives aligned
    to their size relative to its end, padding zeroed, strings and sequences prefixed by
    a uint32 count, no alignment after an empty sequence.
Limitations
    Only the fields atlas fills: the other Marker fields (colors, textures, meshes, text)
    are written empty.
References
    OMG DDS-XTypes 1.3, 7.4.3 (XCDR1); ROS 2 Jazzy common_interfaces message definitions.
"""
from __future__ import annotations

import struct

# Marker.type values (visualization_msgs/Marker)
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, CUBE_LIST, SPHERE_LIST = 0, 1, 2, 3, 4, 5, 6, 7
ADD = 0

_HDR = b"\x00\x01\x00\x00"
_I = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_POSE = struct.Struct("<7d")
_BODY = struct.Struct("<iii")            # id, type, action
_SHAPE = struct.Struct("<10d")           # pose (7) + scale (3)
_LOOK = struct.Struct("<4fiIB")          # color rgba, lifetime sec/nsec, frame_locked


class Writer:
    """Append-only CDR writer (alignment relative to the end of the encapsulation header)."""

    __slots__ = ("b",)

    def __init__(self):
        self.b = bytearray(_HDR)

    def align(self, n: int) -> None:
        r = (len(self.b) - 4) % n
        if r:
            self.b += bytes(n - r)

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += _I.pack(v)

    def string(self, s: bytes) -> None:
        """A string given as bytes without the terminating NUL."""
        self.align(4)
        self.b += _I.pack(len(s) + 1)
        self.b += s
        self.b += b"\x00"

    def header(self, t_ns: int, frame_id: bytes) -> None:
        self.align(4)
        self.b += _STAMP.pack(t_ns // 1_000_000_000, t_ns % 1_000_000_000)
        self.string(frame_id)

    def doubles(self, st: struct.Struct, *values: float) -> None:
        self.align(8)
        self.b += st.pack(*values)

    def points(self, xyz) -> None:
        """geometry_msgs/Point[]: count, then x, y, z float64 per point."""
        n = len(xyz)
        self.u32(n)
        if n:
            self.align(8)
            self.b += struct.pack(f"<{3 * n}d", *[float(c) for p in xyz for c in p])

    def bytes(self) -> bytes:
        return bytes(self.b)


def _marker_tail() -> bytes:
    """Marker fields after ``points`` (all empty), packed from a 4-aligned position."""
    w = Writer()
    w.u32(0)                 # colors (ColorRGBA[])
    w.string(b"")            # texture_resource
    w.header(0, b"")         # texture (sensor_msgs/CompressedImage): header
    w.string(b"")            #   format
    w.u32(0)                 #   data (uint8[])
    w.u32(0)                 # uv_coordinates
    w.string(b"")            # text
    w.string(b"")            # mesh_resource
    w.string(b"")            # mesh_file.filename
    w.u32(0)                 # mesh_file.data
    w.b += b"\x00"           # mesh_use_embedded_materials
    return bytes(w.b[4:])


_TAIL = _marker_tail()


def pose_stamped(t_ns: int, frame_id: bytes, p_m, q_wxyz) -> bytes:
    """geometry_msgs/PoseStamped; q given scalar-first (atlas), written x, y, z, w (ROS)."""
    w = Writer()
    w.header(t_ns, frame_id)
    w.doubles(_POSE, p_m[0], p_m[1], p_m[2], q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0])
    return w.bytes()


def vector3_stamped(t_ns: int, frame_id: bytes, v) -> bytes:
    """geometry_msgs/Vector3Stamped."""
    w = Writer()
    w.header(t_ns, frame_id)
    w.align(8)
    w.b += struct.pack("<3d", float(v[0]), float(v[1]), float(v[2]))
    return w.bytes()


def path(t_ns: int, frame_id: bytes, poses) -> bytes:
    """nav_msgs/Path from ``poses``: a sequence of (t_ns, p_m (3), q_wxyz (4))."""
    w = Writer()
    w.header(t_ns, frame_id)
    w.u32(len(poses))
    for t, p, q in poses:
        w.header(t, frame_id)
        w.doubles(_POSE, p[0], p[1], p[2], q[1], q[2], q[3], q[0])
    return w.bytes()


class PathEncoder:
    """nav_msgs/Path of a growing flown path, each pose encoded once when it is appended.

    ``message(t_ns)`` gives the bytes of ``path(t_ns, frame_id, poses)`` for all the poses
    appended so far: the header and the count in front of the poses' bytes, which do not
    move (the header has a fixed length for a fixed frame id). Publishing the path every
    second then costs a copy, not an encoding of the whole flight.
    """

    __slots__ = ("frame_id", "w", "n", "_start")

    def __init__(self, frame_id: bytes):
        self.frame_id = frame_id
        self.w = Writer()
        self.w.header(0, frame_id)
        self.w.u32(0)
        self._start = len(self.w.b)
        self.n = 0

    def __len__(self) -> int:
        return self.n

    def append(self, t_ns: int, p, q_wxyz) -> None:
        self.w.header(t_ns, self.frame_id)
        self.w.doubles(_POSE, p[0], p[1], p[2], q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0])
        self.n += 1

    def message(self, t_ns: int) -> bytes:
        head = Writer()
        head.header(t_ns, self.frame_id)
        head.u32(self.n)
        return bytes(head.b) + self.w.b[self._start:]


def transforms(t_ns: int, items) -> bytes:
    """tf2_msgs/TFMessage from ``items``: (parent frame, child frame, p_m (3), q_wxyz (4))."""
    w = Writer()
    w.u32(len(items))
    for parent, child, p, q in items:
        w.header(t_ns, parent)
        w.string(child)
        w.doubles(_POSE, p[0], p[1], p[2], q[1], q[2], q[3], q[0])
    return w.bytes()


def marker_array(t_ns: int, frame_id: bytes, markers) -> bytes:
    """visualization_msgs/MarkerArray.

    ``markers``: sequence of dicts with ns (bytes), id, type, pose ((3), q_wxyz (4)),
    scale (3), color (r, g, b, a) and optionally points [(x, y, z), ...].
    """
    w = Writer()
    w.u32(len(markers))
    for m in markers:
        w.header(t_ns, frame_id)
        w.string(m["ns"])
        w.align(4)
        w.b += _BODY.pack(m["id"], m["type"], ADD)
        (p, q), s = m.get("pose", ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))), m["scale"]
        w.doubles(_SHAPE, p[0], p[1], p[2], q[1], q[2], q[3], q[0], s[0], s[1], s[2])
        w.b += _LOOK.pack(*m["color"], 0, 0, 0)
        w.points(m.get("points", ()))
        w.align(4)
        w.b += _TAIL
    return w.bytes()


def log(t_ns: int, level: int, name: bytes, text: bytes) -> bytes:
    """rcl_interfaces/Log (what Foxglove's Log panel shows)."""
    w = Writer()
    w.align(4)
    w.b += _STAMP.pack(t_ns // 1_000_000_000, t_ns % 1_000_000_000)
    w.b += bytes((level,))
    w.string(name)
    w.string(text)
    w.string(b"")            # file
    w.string(b"")            # function
    w.u32(0)                 # line
    return w.bytes()
