"""Every atlas_msgs type with sequences of every length 0..3: the bytes DDS carries (rclpy,
Fast CDR) become the recorder's canonical bytes, which rosbags reads back to the same
values; the canonical form is a fixed point and does not depend on uninitialised padding."""
import glob
import os

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from atlas_sim.cdr import serializer
from atlas_sim.node import msg_class
from atlas_sim.recorder import canonical_cdr, msg_dir, serialize_canonical, typestore

TYPES = sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(msg_dir(), "*.msg")))


def _fill(msg, n, rng):
    for name, ty in msg.get_fields_and_field_types().items():
        if ty.startswith("sequence<"):
            inner = ty[len("sequence<"):-1]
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
                setattr(msg, name, [_fill(msg_class(f"{pkg}/msg/{nm}")(), n, rng) for _ in range(n)])
        elif ty == "string":
            setattr(msg, name, "x" * n)
        elif ty == "double":
            setattr(msg, name, float(rng.standard_normal()))
    return msg


@pytest.mark.parametrize("name", TYPES)
@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_dds_bytes_become_canonical_bytes_that_rosbags_reads(name, n):
    full = f"atlas_msgs/msg/{name}"
    msg = _fill(msg_class(full)(), n, np.random.default_rng(n))
    canon = canonical_cdr(full, serialize_message(msg))
    assert canon == serialize_canonical(msg, full)
    assert serializer(full)(msg) == canon          # the fast path writes the same bytes
    store = typestore()
    decoded = store.deserialize_cdr(canon, full)
    assert bytes(store.serialize_cdr(decoded, full)) == canon
    for field, ty in msg.get_fields_and_field_types().items():
        if ty.startswith("sequence<double") or ty.startswith("double["):
            assert np.array_equal(np.asarray(getattr(decoded, field)), np.asarray(getattr(msg, field)))
