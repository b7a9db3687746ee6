"""Live view: a run streamed to Foxglove while it flies, and sim-time pacing for watching it.

Purpose
    ``./atlas run --live [--port 8765] [--realtime [FACTOR]]`` starts a Foxglove WebSocket
    server (foxglove-sdk, protocol ``foxglove.websocket.v1``) in the process that records
    the run (the composed runner, or the recorder node in distributed mode). Every message
    the recorder writes, the atlas topics and the derived visualisation topics
    (atlas_sim.bag.viz), goes out on a channel of the same topic with its ROS 2 message
    definition (schema encoding ``ros2msg``, message encoding ``cdr``), and the server
    broadcasts the sim time, so Foxglove shows the run as it goes: open Foxglove, "Open
    connection", ``ws://localhost:8765``, and load ``docs/foxglove/atlas_layout.json``.
Assumptions
    The server listens on 127.0.0.1 only. Without ``--realtime`` the run goes at full
    speed (Foxglove then shows it faster than real time); ``--realtime F`` paces the sim
    clock at F times wall-clock time (``--realtime`` alone: 1).
Limitations
    Messages are not buffered for late clients: a client sees what is sent after it
    subscribed, as with any live ROS 2 topic.
"""

from __future__ import annotations

import time

DEFAULT_PORT = 8765


class LiveView:
    """A recorder sink that forwards every recorded message to a Foxglove WebSocket server."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1", name: str = "atlas"):
        import foxglove

        self._fg = foxglove
        self.context = foxglove.Context()
        self._server_args = dict(name=name, host=host, port=port, capabilities=[foxglove.Capability.Time])
        self.server = None
        self.port = None
        self.channels: dict = {}
        self._t_broadcast = None

    def add_topics(self, types: dict[str, str]) -> None:
        """Advertise a channel per topic, with its message definition as the schema.

        The server starts once the first topics have their channels: a client that connects
        then sees every channel in its first advertisement. (A client that connected while
        the channels were being made could subscribe to one the server had not yet
        registered for it, and never receive it.)"""
        self._add_channels(types)
        if self.server is None:
            self.server = self._fg.start_server(context=self.context, **self._server_args)
            self.port = self.server.port

    def _add_channels(self, types: dict[str, str]) -> None:
        from atlas_io.typestore import typestore

        store = typestore()
        for topic, typename in sorted(types.items()):
            if topic in self.channels:
                continue
            msgdef, _digest = store.generate_msgdef(typename, ros_version=2)
            schema = self._fg.Schema(name=typename, encoding="ros2msg", data=msgdef.encode())
            self.channels[topic] = self._fg.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        ch = self.channels.get(topic)
        if ch is not None:
            ch.log(data, log_time=t_ns)
        if self.server is not None and (self._t_broadcast is None or t_ns - self._t_broadcast >= 100_000_000):
            self._t_broadcast = t_ns
            self.server.broadcast_time(t_ns)

    def close(self) -> None:
        for ch in self.channels.values():
            ch.close()
        if self.server is not None:
            self.server.stop()


class Pacer:
    """Holds the sim clock to ``factor`` times wall-clock time: ``wait(t_ns)`` before instant t."""

    def __init__(self, factor: float = 1.0):
        if not factor > 0.0:
            raise ValueError(f"realtime factor must be > 0, got {factor!r}")
        self.factor = float(factor)
        self.t0_wall = None
        self.t0_sim = 0

    def wait(self, t_ns: int) -> None:
        now = time.perf_counter()
        if self.t0_wall is None:
            self.t0_wall, self.t0_sim = now, t_ns
            return
        due = self.t0_wall + (t_ns - self.t0_sim) / 1e9 / self.factor
        if due > now:
            time.sleep(due - now)


def live_options(live_port: int | None, realtime: float | None) -> dict:
    """Keyword arguments of the runners for a live view and pacing ({} when neither is asked)."""
    opts = {}
    if live_port is not None:
        opts["live_port"] = int(live_port)
    if realtime is not None:
        opts["realtime"] = float(realtime)
    return opts
