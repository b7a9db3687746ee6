"""The standard visualisation messages atlas adds to every bag, as lean messages and their CDR.

Purpose
    The recorder derives Foxglove-drawable topics (geometry_msgs/PoseStamped,
    nav_msgs/Path, visualization_msgs/MarkerArray, tf2_msgs/TFMessage,
    geometry_msgs/Vector3Stamped, rcl_interfaces/Log) from the data topics. This module
    builds them as lean messages (``atlas_io.cdr.lean_class``) and encodes them with the
    generated encoders of ``atlas_io.cdr``, like every other message of a run: the bytes
    are the canonical CDR the recorder digests. The messages of a fixed layout that the
    recorder derives several times a second (poses, TF, vectors) are written from a
    :class:`Template` of those bytes, with only the stamp and the numbers packed.
Assumptions
    Quaternions are given scalar first (atlas, ``atlas_core.frames``) and written x, y, z, w
    (ROS). Point lists are (n, 3) float64 arrays: the encoder writes them as one block
    (a few microseconds for a marker of any size). A message is a value: the shared
    default parts (an empty texture, mesh file, lifetime) are never changed in place.
Limitations
    Only the fields atlas fills: the other Marker fields (colors, textures, meshes, text)
    are left empty.
References
    ROS 2 Jazzy common_interfaces message definitions; OMG DDS-XTypes 1.3, 7.4.3 (XCDR1).
"""

from __future__ import annotations

import struct
from functools import cache

import numpy as np

from atlas_io.cdr import encoder, lean_class, part_encoder
from atlas_io.messages import header, stamp

# Marker.type values (visualization_msgs/Marker)
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, CUBE_LIST, SPHERE_LIST = 0, 1, 2, 3, 4, 5, 6, 7
ADD = 0

Point = lean_class("geometry_msgs/msg/Point")
Quaternion = lean_class("geometry_msgs/msg/Quaternion")
Vector3 = lean_class("geometry_msgs/msg/Vector3")
Pose = lean_class("geometry_msgs/msg/Pose")
PoseStamped = lean_class("geometry_msgs/msg/PoseStamped")
Vector3Stamped = lean_class("geometry_msgs/msg/Vector3Stamped")
Transform = lean_class("geometry_msgs/msg/Transform")
TransformStamped = lean_class("geometry_msgs/msg/TransformStamped")
TFMessage = lean_class("tf2_msgs/msg/TFMessage")
Path = lean_class("nav_msgs/msg/Path")
ColorRGBA = lean_class("std_msgs/msg/ColorRGBA")
Marker = lean_class("visualization_msgs/msg/Marker")
MarkerArray = lean_class("visualization_msgs/msg/MarkerArray")
Log = lean_class("rcl_interfaces/msg/Log")

_enc_pose_stamped = encoder("geometry_msgs/msg/PoseStamped")
_enc_vector3_stamped = encoder("geometry_msgs/msg/Vector3Stamped")
_enc_path = encoder("nav_msgs/msg/Path")
_enc_pose_part = part_encoder("geometry_msgs/msg/PoseStamped")
_enc_tf = encoder("tf2_msgs/msg/TFMessage")
_enc_markers = encoder("visualization_msgs/msg/MarkerArray")
_enc_log = encoder("rcl_interfaces/msg/Log")

_new = object.__new__
_ND, _F8 = np.ndarray, np.dtype(np.float64)
_NO_POINTS = np.zeros((0, 3))
_LIFETIME = lean_class("builtin_interfaces/msg/Duration")()
_TEXTURE = lean_class("sensor_msgs/msg/CompressedImage")()
_MESH_FILE = lean_class("visualization_msgs/msg/MeshFile")()
_ORIGIN = Pose()  # at the origin, the axes of the frame


def _numbers(v):
    """Python numbers of a short vector (a numpy array's elements are slow to unpack one by one)."""
    return v.tolist() if type(v) is _ND else v


def _quaternion(q_wxyz) -> Quaternion:
    q = _new(Quaternion)
    q.w, q.x, q.y, q.z = _numbers(q_wxyz)
    return q


def pose(p_m, q_wxyz) -> Pose:
    """geometry_msgs/Pose of a position [m] (3 numbers) and a scalar-first quaternion (4)."""
    ps = _new(Pose)
    pt = ps.position = _new(Point)
    pt.x, pt.y, pt.z = _numbers(p_m)
    ps.orientation = _quaternion(q_wxyz)
    return ps


def _vector3(v) -> Vector3:
    out = _new(Vector3)
    out.x, out.y, out.z = _numbers(v)
    return out


def _pose_stamped(t_ns: int, frame_id: str, p_m, q_wxyz) -> PoseStamped:
    m = _new(PoseStamped)
    m.header = header(t_ns, frame_id)
    m.pose = pose(p_m, q_wxyz)
    return m


def _pose_stamped_generic(t_ns: int, frame_id: str, p_m, q_wxyz) -> bytes:
    return _enc_pose_stamped(_pose_stamped(t_ns, frame_id, p_m, q_wxyz))


def pose_stamped(t_ns: int, frame_id: str, p_m, q_wxyz) -> bytes:
    """geometry_msgs/PoseStamped."""
    q = _numbers(q_wxyz)
    return _pose_template(frame_id)(t_ns, (*_numbers(p_m), q[1], q[2], q[3], q[0]))


@cache
def _pose_template(frame_id: str):
    return Template.of(lambda t, v: _pose_stamped_generic(t, frame_id, v[:3], (v[6], v[3], v[4], v[5])), 7)


def _vector3_stamped_generic(t_ns: int, frame_id: str, v) -> bytes:
    m = _new(Vector3Stamped)
    m.header = header(t_ns, frame_id)
    m.vector = _vector3(v)
    return _enc_vector3_stamped(m)


def vector3_stamped(t_ns: int, frame_id: str, v) -> bytes:
    """geometry_msgs/Vector3Stamped."""
    return _vector3_template(frame_id)(t_ns, _numbers(v))


@cache
def _vector3_template(frame_id: str):
    return Template.of(lambda t, v: _vector3_stamped_generic(t, frame_id, v), 3)


def path(t_ns: int, frame_id: str, poses) -> bytes:
    """nav_msgs/Path from ``poses``: a sequence of (t_ns, p_m (3), q_wxyz (4))."""
    return _enc_path(Path(header=header(t_ns, frame_id), poses=[_pose_stamped(t, frame_id, p, q) for t, p, q in poses]))


class PathEncoder:
    """nav_msgs/Path of a growing flown path, each pose encoded once when it is appended.

    ``message(t_ns)`` gives the bytes of ``path(t_ns, frame_id, poses)`` for all the poses
    appended so far. The header of a path has one length for one frame id, so the poses do
    not move: each is encoded once at its offset in the message (``cdr.part_encoder``),
    and the message is the header of an empty path, the count and the poses' bytes.
    Publishing the path every ten seconds then costs a copy, not an encoding of the whole
    flight.
    """

    __slots__ = ("_start", "frame_id", "n", "poses")

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        self._start = len(path(0, frame_id, [])) - 4  # body offset of the first pose
        self.poses = bytearray()
        self.n = 0

    def __len__(self) -> int:
        return self.n

    def append(self, t_ns: int, p_m, q_wxyz) -> None:
        self.poses += _enc_pose_part(_pose_stamped(t_ns, self.frame_id, p_m, q_wxyz), self._start + len(self.poses))
        self.n += 1

    def message(self, t_ns: int) -> bytes:
        head = path(t_ns, self.frame_id, [])  # ends with the pose count (0)
        return head[:-4] + self.n.to_bytes(4, "little") + self.poses


def _transforms_generic(t_ns: int, items) -> bytes:
    out = []
    for parent, child, p, q in items:
        ts = _new(TransformStamped)
        ts.header = header(t_ns, parent)
        ts.child_frame_id = child
        tr = ts.transform = _new(Transform)
        tr.translation = _vector3(p)
        tr.rotation = _quaternion(q)
        out.append(ts)
    return _enc_tf(TFMessage(transforms=out))


def transforms(t_ns: int, items) -> bytes:
    """tf2_msgs/TFMessage from ``items``: (parent frame, child frame, p_m (3), q_wxyz (4))."""
    values = []
    for _parent, _child, p, q in items:
        q = _numbers(q)
        values += (*_numbers(p), q[1], q[2], q[3], q[0])
    return _tf_template(tuple((parent, child) for parent, child, _p, _q in items))(t_ns, values)


@cache
def _tf_template(frames: tuple[tuple[str, str], ...]):
    def generic(t_ns, v):
        return _transforms_generic(
            t_ns,
            [
                (parent, child, v[7 * k : 7 * k + 3], (v[7 * k + 6], *v[7 * k + 3 : 7 * k + 6]))
                for k, (parent, child) in enumerate(frames)
            ],
        )

    return Template.of(generic, 7 * len(frames))


class Template:
    """The CDR bytes of a message whose layout is fixed, with its stamps and numbers as holes.

    Purpose
        ``Template.of(encode, n)`` takes a function ``encode(t_ns, values) -> bytes`` (the
        generated encoder of a message built from a sim time and ``n`` float64 numbers) and
        gives a function of the same arguments that packs only the stamps and the numbers
        around the constant bytes: one ``struct`` call instead of building and encoding a
        message.
    Assumptions
        Every header stamp of the message is ``t_ns`` and every number is packed as a float64
        at an offset that does not depend on the values (fixed-size fields after fixed
        strings). The holes are found by encoding one probe with distinct values; the
        template is then checked against ``encode`` on a second probe, and ``encode`` itself
        is returned when they differ (the bytes are those of ``encode`` either way).
    Limitations
        Float64 numbers and builtin_interfaces/Time stamps only; no sequence whose length changes.
    """

    _T_PROBE = (1_234_567_890_123, 987_000_123_456)

    @staticmethod
    def of(encode, n: int):
        """The fast form of ``encode`` (or ``encode`` itself when the layout is not fixed)."""
        try:
            fn = Template._build(encode, n)
        except ValueError:
            return lambda t_ns, values: encode(t_ns, list(values))
        probe = [-(2.5e5 * (k + 1) + 0.2718281828459045) for k in range(n)]
        if fn(Template._T_PROBE[1], probe) != encode(Template._T_PROBE[1], probe):
            return lambda t_ns, values: encode(t_ns, list(values))
        return fn

    @staticmethod
    def _build(encode, n: int):
        t0 = Template._T_PROBE[0]
        values = [1.0e7 * (k + 1) + 0.3141592653589793 for k in range(n)]
        data = encode(t0, values)
        holes = []  # (offset, "stamp" | value index)
        st = struct.pack("<iI", *divmod(t0, 1_000_000_000))
        at = data.find(st)
        while at >= 0:
            holes.append((at, -1))
            at = data.find(st, at + 8)
        for k, v in enumerate(values):
            b = struct.pack("<d", v)
            at = data.find(b)
            if at < 0 or data.find(b, at + 1) >= 0:
                raise ValueError("a number is not at one place")
            holes.append((at, k))
        holes.sort()
        fmt, args, pos, consts = "<", [], 0, {}
        for at, k in holes:
            if at < pos:
                raise ValueError("overlapping holes")
            if at > pos:
                name = f"c{len(consts)}"
                consts[name] = data[pos:at]
                fmt += f"{at - pos}s"
                args.append(name)
            if k < 0:
                fmt += "iI"
                args += ["sec", "nsec"]
            else:
                fmt += "d"
                args.append(f"v[{k}]")
            pos = at + 8
        if pos < len(data):
            consts[f"c{len(consts)}"] = data[pos:]
            fmt += f"{len(data) - pos}s"
            args.append(f"c{len(consts) - 1}")
        ns = {"_pack": struct.Struct(fmt).pack, **consts}
        src = (
            "def fill(t_ns, v):\n"
            "    sec, nsec = divmod(int(t_ns), 1_000_000_000)\n"
            f"    return _pack({', '.join(args)})\n"
        )
        exec(compile(src, "<viz template>", "exec"), ns)  # noqa: S102 - generated from the probe's layout
        return ns["fill"]


def marker(
    ns: str, id: int, kind: int, scale, color, p_m=None, q_wxyz=(1.0, 0.0, 0.0, 0.0), points=_NO_POINTS
) -> Marker:
    """A visualization_msgs/Marker (its header is set by ``marker_array``).

    ``kind`` the Marker type (ARROW, CUBE, ...), ``scale`` (3), ``color`` (r, g, b, a), pose
    ``p_m``/``q_wxyz`` (none: the frame's origin and axes), ``points`` an (n, 3) array [m] (or a
    sequence of 3-vectors)."""
    m = _new(Marker)
    m.ns, m.id, m.type, m.action = ns, id, kind, ADD
    m.pose = _ORIGIN if p_m is None else pose(p_m, q_wxyz)
    m.scale = _vector3(scale)
    c = m.color = _new(ColorRGBA)
    c.r, c.g, c.b, c.a = color
    m.lifetime, m.frame_locked = _LIFETIME, False
    m.points = (
        points
        if type(points) is _ND and points.dtype is _F8 and points.ndim == 2
        else np.asarray(points, dtype=_F8).reshape(-1, 3)
    )
    m.colors, m.texture_resource, m.texture, m.uv_coordinates = (), "", _TEXTURE, ()
    m.text, m.mesh_resource, m.mesh_file, m.mesh_use_embedded_materials = "", "", _MESH_FILE, False
    return m


def _marker_array_generic(t_ns: int, frame_id: str, markers) -> bytes:
    h = header(t_ns, frame_id)
    for m in markers:
        m.header = h
    return _enc_markers(MarkerArray(markers=list(markers)))


_LOOK = struct.Struct("<3d4f").pack  # a marker's scale and colour, exactly, as part of its template key
_MARKER_TEMPLATES: dict[tuple, object] = {}


def marker_array(t_ns: int, frame_id: str, markers) -> bytes:
    """visualization_msgs/MarkerArray of ``markers`` (``marker``), stamped ``t_ns`` in ``frame_id``.

    Written from a template of the markers' layout (their names, kinds, looks, whether they
    have a pose, their point counts) with the poses and points as its numbers."""
    key, values = [frame_id], []
    for m in markers:
        if (
            m.lifetime is not _LIFETIME
            or m.texture is not _TEXTURE
            or m.mesh_file is not _MESH_FILE
            or m.colors
            or m.uv_coordinates
            or m.text
            or m.texture_resource
            or m.mesh_resource
            or m.frame_locked
            or m.mesh_use_embedded_materials
            or m.action != ADD
            or type(m.points) is not _ND
        ):
            return _marker_array_generic(t_ns, frame_id, markers)  # not as ``marker`` makes them
        s, c = m.scale, m.color
        origin = m.pose is _ORIGIN
        key.append((m.ns, m.id, m.type, _LOOK(s.x, s.y, s.z, c.r, c.g, c.b, c.a), origin, len(m.points)))
        if not origin:
            pt, q = m.pose.position, m.pose.orientation
            values += (pt.x, pt.y, pt.z, q.x, q.y, q.z, q.w)
        values += m.points.ravel().tolist()
    key = tuple(key)
    fill = _MARKER_TEMPLATES.get(key)
    if fill is None:
        if len(_MARKER_TEMPLATES) > 512:
            _MARKER_TEMPLATES.clear()
        fill = _MARKER_TEMPLATES[key] = Template.of(lambda t, v: _markers_of(key, t, v), len(values))
    return fill(t_ns, values)


def _markers_of(key: tuple, t_ns: int, values) -> bytes:
    """The marker array of a template key with these numbers, built and encoded."""
    frame_id, ms, k = key[0], [], 0
    for ns, id, kind, look, origin, n in key[1:]:
        sx, sy, sz, r, g, b, a = struct.unpack("<3d4f", look)
        p = q = None
        if not origin:
            p, q = values[k : k + 3], (values[k + 6], values[k + 3], values[k + 4], values[k + 5])
            k += 7
        pts = np.array(values[k : k + 3 * n], dtype=_F8).reshape(n, 3)
        k += 3 * n
        ms.append(marker(ns, id, kind, (sx, sy, sz), (r, g, b, a), p, q or (1.0, 0.0, 0.0, 0.0), points=pts))
    return _marker_array_generic(t_ns, frame_id, ms)


def log(t_ns: int, level: int, name: str, text: str) -> bytes:
    """rcl_interfaces/Log (what Foxglove's Log panel shows)."""
    m = _new(Log)
    m.stamp, m.level, m.name, m.msg = stamp(t_ns), level, name, text
    m.file, m.function, m.line = "", "", 0
    return _enc_log(m)
