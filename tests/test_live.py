"""Live view: a WebSocket client (the Foxglove protocol) connects to a run while it flies,
subscribes to advertised channels and decodes what it receives."""

import json
import os
import socket
import struct
import threading
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WANTED = ("/atlas/dke/truth", "/atlas/viz/truth/pose", "/atlas/viz/truth/markers")


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _client(port, wanted, n_each=5, timeout_s=60.0):
    """Connect, subscribe to ``wanted`` once they are all advertised, collect messages."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    t0 = time.monotonic()
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=2)
            break
        except OSError:
            if time.monotonic() - t0 > timeout_s:
                raise
            time.sleep(0.05)
    chans, got, subscribed, times = {}, {}, False, []
    with ws:
        while time.monotonic() - t0 < timeout_s:
            try:
                m = ws.recv(timeout=timeout_s)
            except ConnectionClosed:  # the run ended and its server stopped
                break
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    chans.update({c["id"]: c for c in d["channels"]})
                if not subscribed and {c["topic"] for c in chans.values()} >= set(wanted):
                    ids = [cid for cid, c in chans.items() if c["topic"] in wanted]
                    ws.send(
                        json.dumps({"op": "subscribe", "subscriptions": [{"id": cid, "channelId": cid} for cid in ids]})
                    )
                    subscribed = True
            elif m[0] == 1:  # message data: sub id, log time, payload
                sid, log_time = struct.unpack_from("<IQ", m, 1)
                got.setdefault(chans[sid]["topic"], []).append((log_time, bytes(m[13:])))
            elif m[0] == 2:  # time
                times.append(struct.unpack_from("<Q", m, 1)[0])
            if subscribed and all(len(got.get(t, ())) >= n_each for t in wanted):
                break
    return chans, got, times


def _check(chans, got, times):
    from atlas_io.typestore import typestore

    st = typestore()
    by_topic = {c["topic"]: c for c in chans.values()}
    for topic in WANTED:
        c = by_topic[topic]
        assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg"
        assert len(got.get(topic, ())) >= 5, (
            {k: (len(v), v[0][0], v[-1][0]) for k, v in got.items()},
            len(times),
            times[:3],
            times[-3:],
            chans,
        )
        for log_time, payload in got[topic]:
            msg = st.deserialize_cdr(payload, c["schemaName"])
            stamp = (
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                if hasattr(msg, "header")
                else msg.markers[0].header.stamp.sec * 1_000_000_000 + msg.markers[0].header.stamp.nanosec
            )
            assert stamp == log_time
    assert times and times == sorted(times)


def test_live_composed_run(tmp_path):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    port = _free_port()
    result = {}
    th = threading.Thread(
        target=lambda: result.update(
            run_composed(
                load(os.path.join(ROOT, "scenarios", "terminal.yaml")),
                str(tmp_path / "run"),
                live_port=port,
                realtime=20.0,
            )
        )
    )
    th.start()
    try:
        chans, got, times = _client(port, WANTED)
    finally:
        th.join()
    _check(chans, got, times)
    assert result["outcome"] == "landed"


def test_pacer_holds_the_sim_clock():
    from atlas_sim.bag.live import Pacer

    p = Pacer(4.0)
    t0 = time.perf_counter()
    for k in range(5):
        p.wait(k * 100_000_000)  # 0.4 s of sim time at 4x: 0.1 s of wall time
    assert time.perf_counter() - t0 >= 0.1 - 1e-3
    with pytest.raises(ValueError, match="factor"):
        Pacer(0.0)


@pytest.mark.slow
def test_live_distributed_run_through_the_cli(tmp_path):
    # the recorder node serves the live view; the client sees the same channels and data
    import subprocess
    import sys

    port = _free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "atlas_sim.cli",
            "run",
            os.path.join(ROOT, "scenarios", "terminal.yaml"),
            "--out",
            str(tmp_path / "run"),
            "--live",
            "--port",
            str(port),
            "--realtime",
            "30",
            "--quiet",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        chans, got, times = _client(port, WANTED, timeout_s=120.0)
    finally:
        out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    _check(chans, got, times)


def test_cli_refuses_a_bad_realtime_factor_and_port():
    import subprocess
    import sys

    for extra in (["--realtime", "0"], ["--realtime", "-2"], ["--live", "--port", "70000"]):
        r = subprocess.run(
            [sys.executable, "-m", "atlas_sim.cli", "run", os.path.join(ROOT, "scenarios", "terminal.yaml"), *extra],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (extra, r.stderr)
