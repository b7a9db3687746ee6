"""The executor of an atlas ROS process and its clean exit, shared by the module node and the
recorder node."""

from __future__ import annotations

import rclpy

__all__ = ["make_executor", "close"]


def make_executor():
    """The events executor of rclpy (the single-threaded one where it is missing)."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    except ImportError:  # pragma: no cover
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


def close(node, ex) -> None:
    """Destroy the node, stop the executor (if any) and leave the ROS context (best effort at exit)."""
    node.destroy_node()
    try:
        if ex is not None:
            ex.shutdown()
        rclpy.shutdown()
    except Exception:  # noqa: BLE001
        pass
