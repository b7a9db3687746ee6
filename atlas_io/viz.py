"""The standard visualisation messages atlas adds to every bag, as lean messages and their CDR.

Purpose
    The recorder derives Foxglove-drawable topics (geometry_msgs/PoseStamped,
    nav_msgs/Path, visualization_msgs/MarkerArray, tf2_msgs/TFMessage,
    geometry_msgs/Vector3Stamped, rcl_interfaces/Log) from the data topics. This module
    builds them as lean messages (``atlas_io.cdr.lean_class``) and encodes them with the
    generated encoders of ``atlas_io.cdr``, like every other message of a run: the bytes
    are the canonical CDR the recorder digests.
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


def pose_stamped(t_ns: int, frame_id: str, p_m, q_wxyz) -> bytes:
    """geometry_msgs/PoseStamped."""
    return _enc_pose_stamped(_pose_stamped(t_ns, frame_id, p_m, q_wxyz))


def vector3_stamped(t_ns: int, frame_id: str, v) -> bytes:
    """geometry_msgs/Vector3Stamped."""
    m = _new(Vector3Stamped)
    m.header = header(t_ns, frame_id)
    m.vector = _vector3(v)
    return _enc_vector3_stamped(m)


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


def transforms(t_ns: int, items) -> bytes:
    """tf2_msgs/TFMessage from ``items``: (parent frame, child frame, p_m (3), q_wxyz (4))."""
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


def marker_array(t_ns: int, frame_id: str, markers) -> bytes:
    """visualization_msgs/MarkerArray of ``markers`` (``marker``), stamped ``t_ns`` in ``frame_id``."""
    h = header(t_ns, frame_id)
    for m in markers:
        m.header = h
    return _enc_markers(MarkerArray(markers=list(markers)))


def log(t_ns: int, level: int, name: str, text: str) -> bytes:
    """rcl_interfaces/Log (what Foxglove's Log panel shows)."""
    m = _new(Log)
    m.stamp, m.level, m.name, m.msg = stamp(t_ns), level, name, text
    m.file, m.function, m.line = "", "", 0
    return _enc_log(m)
