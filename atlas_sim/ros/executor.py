"""The clean exit of an atlas ROS process, shared by the module node and the recorder node
(neither uses an executor: each waits on an rcl wait set of its own)."""

from __future__ import annotations

import rclpy

__all__ = ["close"]


def close(node, ex) -> None:
    """Destroy the node, stop the executor (if any) and leave the ROS context (best effort at exit)."""
    node.destroy_node()
    try:
        if ex is not None:
            ex.shutdown()
        rclpy.shutdown()
    except Exception:  # noqa: BLE001
        pass
