"""The processes of the transport benchmark (atlas_sim.bench.transport): a writer and its readers.

    python -m atlas_sim.ros.transport_peer --child writer|reader --id K --readers 1,2 --cases JSON ...

Started by the benchmark, never by hand. Each is its own rclpy context and takes messages the way
atlas_sim.ros.node and atlas_sim.ros.master do: raw CDR bytes out with ``publish(bytes)``, one rcl
wait set, ``take_message(..., raw=True)``. For each case (a QoS and a reader wait timeout) and each
phase (1 reader, then 2...), the writer runs a ping-pong (phase 1 only), warm-up rounds, N measured
rounds and a STOP round, each round one 480-byte message and a 32-byte acknowledgement from every
reader; each process reports its ``getrusage`` over the measured rounds as one JSON line on stdout,
its progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import sys
import time

MSG_BYTES = 480
ACK_BYTES = 32
# CDR of std_msgs/msg/UInt8MultiArray: encapsulation, layout.dim (empty), layout.data_offset, data length
_HDR = struct.Struct("<4sIII")
_BODY = struct.Struct("<QBB")  # sequence number, mode, reader id
PING, WARM, MEAS, STOP = 1, 2, 3, 4
WRITER_TIMEOUT_MS = 50  # the master's poll period (atlas_sim.ros.master.POLL_S)
RESEND_S = 0.2  # best effort: a round without every acknowledgement is sent again after this
ACK_DEPTH_MIN = 10
IDLE_S = 0.3  # phase 1: the writer waits this long before the first message
WAIT_LIMIT_S = 90.0  # a reader's wait for its writer (the benchmark kills a set after as long)


def _log(text: str) -> None:
    """A child's progress, with its clock, on its stderr (the set's log file)."""
    print(f"{time.monotonic():.3f} {text}", file=sys.stderr, flush=True)


def _msg(seq: int, mode: int, rid: int, size: int) -> bytes:
    n = size - _HDR.size
    body = _BODY.pack(seq, mode, rid)
    return _HDR.pack(b"\x00\x01\x00\x00", 0, 0, n) + body + bytes(n - len(body))


def _parse(data: bytes) -> tuple[int, int, int]:
    return _BODY.unpack_from(data, _HDR.size)


def _snap(calls=(0, 0, 0)) -> tuple:
    import resource

    s = resource.getrusage(resource.RUSAGE_SELF)
    t = resource.getrusage(resource.RUSAGE_THREAD)
    return (
        time.perf_counter_ns(),
        round((s.ru_utime + s.ru_stime) * 1e9),
        s.ru_nvcsw,
        s.ru_nivcsw,
        round((t.ru_utime + t.ru_stime) * 1e9),
        t.ru_nvcsw,
        *calls,
    )


def _window(a: tuple, b: tuple, **extra) -> dict:
    keys = ("wall_ns", "cpu_ns", "vcsw", "ivcsw", "py_cpu_ns", "py_vcsw", "publish_ns", "wait_ns", "take_ns")
    d = {k: y - x for k, x, y in zip(keys, a, b)}
    d.update(extra)
    return d


def _shm_maps() -> list[int]:
    """Sizes of the Fast DDS shared-memory segments this process maps (the transport in use)."""
    sizes = []
    try:
        with open("/proc/self/maps") as fh:
            for line in fh:
                if "/dev/shm/fastrtps_" in line and "port" not in line.rsplit("/", 1)[-1]:
                    lo, hi = line.split()[0].split("-")
                    sizes.append(int(hi, 16) - int(lo, 16))
    except OSError:
        pass
    return sorted(set(sizes))


class _Child:
    def __init__(self, role: str, rid: int):
        import rclpy
        from rclpy.context import Context
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from std_msgs.msg import UInt8MultiArray

        self.rclpy, self._rclpy, self.type = rclpy, _rclpy, UInt8MultiArray
        self.role, self.rid = role, rid
        self.ctx = Context()
        rclpy.init(context=self.ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        # no parameter services, no rosout: idle endpoints that only slow the start
        self.node = rclpy.create_node(
            f"bench_{role}{rid}", context=self.ctx, start_parameter_services=False, enable_rosout=False
        )
        self.ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, self.ctx.handle)
        self.calls = [0, 0, 0]  # main-thread CPU (ns) in publish, in the wait, in take_message

    def qos(self, case: dict, depth_min: int = 1):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy[case["history"]],
            depth=max(case["depth"], depth_min),
            reliability=ReliabilityPolicy[case["reliability"]],
            durability=DurabilityPolicy.VOLATILE,
        )

    def endpoints(self, k: str, case: dict, out_topic: str, in_topic: str):
        """The case's QoS on the data topic; on the acknowledgement topic, which every reader
        writes to, a KEEP_LAST depth of at least ACK_DEPTH_MIN: with depth 1 the writer's reader
        keeps only the last of two acknowledgements that arrive together, and the round never
        completes (a many-to-one topic like Done cannot be KEEP_LAST 1)."""
        data, ack = self.qos(case), self.qos(case, ACK_DEPTH_MIN)
        out_qos, in_qos = (data, ack) if out_topic == "data" else (ack, data)
        pub = self.node.create_publisher(self.type, f"/bench{k}/{out_topic}", out_qos)
        sub = self.node.create_subscription(self.type, f"/bench{k}/{in_topic}", lambda _m: None, in_qos, raw=True)
        return pub, sub

    def wait_matched(self, pub, sub, n: int, limit_s: float = 20.0) -> None:
        """Poll the match counts: every 2 ms at first, then at most every 20 ms (a reader that
        waits for the next phase while the others measure stays nearly idle)."""
        t0 = time.monotonic()
        while pub.get_subscription_count() < n or sub.get_publisher_count() < n:
            dt = time.monotonic() - t0
            if dt > limit_s:
                raise RuntimeError(f"{self.role}{self.rid}: endpoints not matched within {limit_s} s")
            time.sleep(min(0.002 + dt / 10, 0.02))

    def publish(self, pub, data: bytes) -> None:
        t0 = time.thread_time_ns()
        pub.publish(data)
        self.calls[0] += time.thread_time_ns() - t0

    def take(self, sub, timeout_ns: int) -> list[bytes]:
        """One wait of the wait set (as atlas's loops do), then every sample that is there."""
        ws, calls, clock = self.ws, self.calls, time.thread_time_ns
        t0 = clock()
        ws.clear_entities()
        ws.add_subscription(sub.handle)
        ws.wait(timeout_ns)
        ready = sub.handle.pointer in ws.get_ready_entities("subscription")
        t1 = clock()
        calls[1] += t1 - t0
        if not ready:
            return []
        out = []
        h, ty = sub.handle, sub.msg_type
        while True:
            got = h.take_message(ty, True)
            if got is None:
                calls[2] += clock() - t1
                return out
            out.append(got[0])

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def _writer(c: _Child, k: str, case: dict, readers: int, n: int, ping: int, warm: int) -> dict:
    pub, sub = c.endpoints(k, case, "data", "ack")
    c.wait_matched(pub, sub, readers)
    _log(f"writer: {k} matched")
    reliable = case["reliability"] == "RELIABLE"
    timeout_ns = WRITER_TIMEOUT_MS * 1_000_000
    state = {"resends": 0, "empty": 0}

    def round_(seq: int, mode: int, limit_s: float = 20.0) -> bool:
        data = _msg(seq, mode, 0, MSG_BYTES)
        c.publish(pub, data)
        got = set()
        t_pub = t0 = time.monotonic()
        while len(got) < readers:
            msgs = c.take(sub, timeout_ns)
            if not msgs:
                state["empty"] += 1
            for m in msgs:
                s, _mode, rid = _parse(m)
                if s == seq:
                    got.add(rid)
            now = time.monotonic()
            if len(got) < readers and not reliable and now - t_pub > RESEND_S:
                c.publish(pub, data)
                state["resends"] += 1
                t_pub = now
            if now - t0 > limit_s:
                if mode == STOP:
                    return False
                raise RuntimeError(f"writer: round {seq} (mode {mode}) without every acknowledgement in {limit_s} s")
        return True

    if ping:
        time.sleep(IDLE_S)  # the readers wait: their idle cost
    seq = 0
    rtt = []
    for _ in range(ping):
        t0 = time.perf_counter_ns()
        round_(seq, PING)
        rtt.append(time.perf_counter_ns() - t0)
        seq += 1
    for _ in range(warm):
        round_(seq, WARM)
        seq += 1
    state["resends"] = state["empty"] = 0
    a = _snap(c.calls)
    for _ in range(n):
        round_(seq, MEAS)
        seq += 1
    b = _snap(c.calls)
    res = _window(a, b, resends=state["resends"], empty_wakeups=state["empty"])
    _log(f"writer: {k} measured")
    stopped = round_(seq, STOP, limit_s=2.0)
    _log(f"writer: {k} stopped ({stopped})")
    if rtt:
        rtt.sort()
        res["rtt_us"] = [x / 1e3 for x in rtt]
    res["stop_acked"] = stopped
    c.node.destroy_publisher(pub)
    c.node.destroy_subscription(sub)
    return res


def _reader(c: _Child, k: str, case: dict) -> dict:
    from rclpy.duration import Duration

    pub, sub = c.endpoints(k, case, "ack", "data")
    c.wait_matched(pub, sub, 1, limit_s=WAIT_LIMIT_S)
    _log(f"reader{c.rid}: {k} matched")
    timeout_ns = case["timeout_ms"] * 1_000_000 if case["timeout_ms"] >= 0 else -1
    last = -1
    a = b = idle = None
    empty = 0
    empty_at_start = 0
    deadline = time.monotonic() + WAIT_LIMIT_S
    i0 = _snap()
    while b is None:
        msgs = c.take(sub, timeout_ns)
        if not msgs:
            empty += 1
            if time.monotonic() > deadline:
                raise RuntimeError(f"reader{c.rid}: no STOP within {WAIT_LIMIT_S} s")
            continue
        if idle is None:  # from matched to the first message: the writer sleeps IDLE_S (phase R1)
            idle = _window(i0, _snap(), empty_wakeups=empty)
        for m in msgs:
            seq, mode, _rid = _parse(m)
            if mode == PING:
                c.publish(pub, m)
                continue
            if seq > last:
                last = seq
                if mode == MEAS and a is None:
                    a = _snap(c.calls)
                    empty_at_start = empty
                elif mode == STOP and b is None:
                    b = _snap(c.calls)
            c.publish(pub, _msg(seq, mode, c.rid, ACK_BYTES))
    if a is None:
        a = b
    res = _window(a, b, empty_wakeups=empty - empty_at_start)
    res["idle"] = idle
    _log(f"reader{c.rid}: {k} stopped")
    if case["reliability"] == "RELIABLE":
        pub.wait_for_all_acked(Duration(seconds=1))
    else:
        time.sleep(RESEND_S * 2)  # a resent STOP finds the acknowledgement writer still there
        while c.take(sub, 0):
            pass
    c.node.destroy_publisher(pub)
    c.node.destroy_subscription(sub)
    return res


def child_main(args) -> int:
    cases = json.loads(args.cases)
    phases = [int(x) for x in args.readers.split(",")]
    _log(f"{args.child}{args.id}: started")
    c = _Child(args.child, args.id)
    _log(f"{args.child}{args.id}: node up")

    def on_signal(_signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_signal)
    out = {"role": args.child, "id": args.id, "cases": []}
    try:
        for k, case in enumerate(cases):
            # phase R1: the writer and reader 1 (ping-pong first), then R2: the writer and readers 1, 2...
            got = {}
            for r in phases:
                if args.child == "writer":
                    got[f"R{r}"] = _writer(c, f"{k}r{r}", case, r, args.n, args.ping if r == 1 else 0, args.warm)
                elif args.id <= r:
                    got[f"R{r}"] = _reader(c, f"{k}r{r}", case)
            out["cases"].append(got)
        out["threads"] = len(os.listdir("/proc/self/task"))
        out["shm_segments"] = _shm_maps()
    finally:
        c.close()
        _log(f"{args.child}{args.id}: closed")
    print(json.dumps(out), flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.ros.transport_peer")
    ap.add_argument("--child", choices=("writer", "reader"), required=True)
    ap.add_argument("--id", type=int, default=0)
    ap.add_argument("--readers", default="1", help="the phases: reader counts, e.g. 1,2")
    ap.add_argument("--cases", required=True, help="JSON list of cases")
    ap.add_argument("--n", type=int, default=0)
    ap.add_argument("--ping", type=int, default=0)
    ap.add_argument("--warm", type=int, default=0)
    return child_main(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
