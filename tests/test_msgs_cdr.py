"""Every atlas_msgs type with sequences of every length 0..3, against independent codecs:
rosbags (the bag's reader) and rclpy's Fast CDR (what an outside node uses).

- the canonical bytes of ``atlas_io.cdr`` equal what rosbags writes for the same values;
- bytes from DDS (rclpy) decode into lean messages that encode to those canonical bytes,
  so the canonical form does not depend on uninitialised padding or trailing bytes;
- rclpy reads the canonical bytes (what atlas nodes publish) back to an equal message;
- a lean message built field by field encodes like the rclpy message with those values.
"""

import glob
import os

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from atlas_io import cdr
from atlas_io import messages
from atlas_io.cdr import ros_class
from atlas_io.typestore import msg_dir, typestore

TYPES = sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(msg_dir(), "*.msg")))


def _fill(msg, n, rng):
    for name, ty in msg.get_fields_and_field_types().items():
        if ty.startswith("sequence<"):
            inner = ty[len("sequence<") : -1]
            if inner == "double":
                setattr(msg, name, list(rng.standard_normal(n)))
            elif inner == "boolean":
                setattr(msg, name, [bool(i % 2) for i in range(n)])
            elif inner == "string":
                setattr(msg, name, [f"s{i}" for i in range(n)])
            elif inner.startswith("uint") or inner.startswith("int"):
                setattr(msg, name, list(range(n)))
            elif "/" in inner:
                pkg, nm = inner.split("/")
                setattr(msg, name, [_fill(ros_class(f"{pkg}/msg/{nm}")(), n, rng) for _ in range(n)])
        elif ty == "string":
            setattr(msg, name, "x" * n)
        elif ty == "double":
            setattr(msg, name, float(rng.standard_normal()))
        elif ty.startswith("double["):
            setattr(msg, name, rng.standard_normal(len(getattr(msg, name))))
    if hasattr(msg, "header"):
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345 + n
        msg.header.frame_id = "I" * n
    return msg


def _rosbags_bytes(msg, full):
    """rosbags' own serialization of the values of an rclpy message (via its DDS bytes)."""
    store = typestore()
    return bytes(store.serialize_cdr(_to_rosbags(msg, full), full))


def _to_rosbags(msg, full):
    from rosbags.interfaces import Nodetype

    store = typestore()
    kw = {}
    for name, (node, arg) in store.fielddefs[full][1]:
        v = getattr(msg, name)
        if node == Nodetype.NAME:
            v = _to_rosbags(v, arg)
        elif node != Nodetype.BASE:
            (enode, earg), _n = arg
            if enode == Nodetype.NAME:
                v = [_to_rosbags(x, earg) for x in v]
            elif earg[0] == "string":
                v = list(v)
            else:
                v = np.asarray(
                    v,
                    dtype={
                        "float64": np.float64,
                        "uint32": np.uint32,
                        "int64": np.int64,
                        "uint64": np.uint64,
                        "bool": np.bool_,
                        "uint8": np.uint8,
                    }[earg[0]],
                )
        kw[name] = v
    return store.types[full](**kw)


@pytest.mark.parametrize("name", TYPES)
@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_canonical_bytes_equal_rosbags_and_read_back_everywhere(name, n):
    full = f"atlas_msgs/msg/{name}"
    msg = _fill(ros_class(full)(), n, np.random.default_rng(n))
    want = _rosbags_bytes(msg, full)
    # GIVEN the bytes DDS carries for the message (unspecified padding and tail)
    dds = serialize_message(msg)
    lean = cdr.decoder(full)(dds)
    # THEN the lean message encodes to rosbags' bytes, as does the rclpy message itself
    assert cdr.encode(lean) == want
    assert cdr.encode(msg) == want
    assert cdr.canonical(full, dds) == want
    # AND rclpy and rosbags read the canonical bytes back to the same values
    assert deserialize_message(want, ros_class(full)) == msg
    decoded = typestore().deserialize_cdr(want, full)
    assert bytes(typestore().serialize_cdr(decoded, full)) == want
    assert cdr.decoder(full)(want) == lean
    # AND the canonical length is read off the bytes DDS carries, and off the canonical
    # bytes padded as a DDS sample is (to 4 bytes), without decoding them
    assert cdr.length(full)(dds) == len(want)
    assert cdr.length(full)(want + bytes(-len(want) % 4)) == len(want)


@pytest.mark.parametrize("name", TYPES)
def test_lean_message_built_by_fields_encodes_like_rclpy(name):
    full = f"atlas_msgs/msg/{name}"
    ros = _fill(ros_class(full)(), 2, np.random.default_rng(7))
    cls = getattr(messages, name)
    kw = {f: getattr(ros, f) for f in ros.get_fields_and_field_types()}
    if "header" in kw:
        kw["header"] = messages.header(12 * 10**9 + 347, "II")
    lean = cls(**kw)
    assert cdr.encode(lean) == cdr.encode(ros)
    assert cls.get_fields_and_field_types() == ros_class(full).get_fields_and_field_types()
    assert cdr.encode(cls()) == cdr.encode(ros_class(full)())  # the defaults are the ROS defaults


def test_lean_messages_carry_the_constants_and_refuse_wrong_sizes():
    assert messages.Altimeter.RADAR == ros_class("atlas_msgs/msg/Altimeter").RADAR
    bad = messages.TruthState(r_bi_i_m=np.zeros(2))
    with pytest.raises(ValueError, match="r_bi_i_m"):
        cdr.encode(bad)
    with pytest.raises(ValueError, match="cannot decode"):
        cdr.decoder("atlas_msgs/msg/TruthState")(b"\x00\x01\x00\x00\x01")
