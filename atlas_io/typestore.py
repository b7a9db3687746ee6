"""The rosbags type store of atlas: every atlas_msgs type registered from its .msg text.

Purpose
    One place for the message definitions as rosbags sees them: the typestore that decodes
    recorded CDR (analysis, replay, the live view, the visualisation), the RIHS01 type hash
    that a Register and a bag connection carry (computed as ROS 2 Jazzy computes it), and the
    ros2msg definition text embedded in the bag.

Assumptions
    The atlas_msgs package is built and on the ament index (``./atlas`` sources ros_ws).
    Imports rosbags and ament_index_python, never rclpy or atlas_sim.
"""

from __future__ import annotations

import glob
import os
from functools import lru_cache, cache

__all__ = ["msg_dir", "typestore", "type_hash", "msgdef"]


def msg_dir() -> str:
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory("atlas_msgs"), "msg")


@lru_cache(maxsize=1)
def typestore():
    """A Jazzy rosbags typestore with every atlas_msgs type registered from its .msg text."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(glob.glob(os.path.join(msg_dir(), "*.msg"))):
        name = os.path.splitext(os.path.basename(path))[0]
        with open(path) as fh:
            types.update(get_types_from_msg(fh.read(), f"atlas_msgs/msg/{name}"))
    store.register(types)
    return store


@cache
def type_hash(msgtype: str) -> str:
    """RIHS01 hash of a message type, from the typestore (as ROS 2 Jazzy computes it)."""
    return typestore().hash_rihs01(msgtype)


@cache
def msgdef(msgtype: str) -> str:
    """The ros2msg definition text (with its dependencies) embedded in the bag."""
    return typestore().generate_msgdef(msgtype, ros_version=2)[0]
