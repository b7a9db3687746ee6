"""Recording reliability: deterministic bags in every mode and under load, crash-safe bags,
a full disk.

- every scenario file, in both modes: the summary's digest is the digest recomputed from
  the bag with rosbags alone and with mcap alone (the README recipe, written out here),
  equal between the modes, and the message records of the two bags are identical;
- four distributed runs at once and a sequential series give byte-identical bags (slow);
- a bag copied in the middle of a run is readable by rosbags and mcap up to its last
  second; a bag cut anywhere is repaired by ``./atlas bag repair``; a SIGKILLed recorder
  leaves a bag that the launcher repairs, and the summary says what was recovered;
- a full disk (a small tmpfs) ends the run ``aborted`` with "no space left on device",
  the bag readable up to its last chunk, and no half-written summary.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import ROOT, alive, atlas, node_pid, summary

from atlas_sim.bag.bagwriter import bag_file, scan
from atlas_sim.run.scenario import load

# the shipped scenarios that atlas's own modules fly (vision_candidate.yaml flies an outside
# node: tests/test_vision_node.py checks its bag hybrid and distributed)
SCENARIOS = [
    p for p in sorted(glob.glob(os.path.join(ROOT, "scenarios", "*.yaml"))) if all(m.cls for m in load(p).modules)
] + [os.path.join(ROOT, "tests", "scenarios", "falling.yaml")]
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
SHORT_NS = 12_000_000_000  # 12 s of sim time: a dozen batches


# ----------------------------------------------------------------------------- the recipe
def _digest(items) -> str:
    """README recipe: SHA-256 over every message sorted by (stamp, topic, bytes) of
    topic + NUL + int64 LE stamp + uint32 LE length + bytes."""
    h = hashlib.sha256()
    for t, topic, data in sorted(items):
        h.update(topic.encode() + b"\x00" + struct.pack("<qI", t, len(data)) + data)
    return h.hexdigest()


def digest_rosbags(bag) -> str:
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        return _digest((t, c.topic, bytes(raw)) for c, t, raw in reader.messages())


def digest_mcap(bag) -> str:
    from mcap.reader import make_reader

    with open(_mcap(bag), "rb") as fh:
        return _digest((m.log_time, ch.topic, bytes(m.data)) for _s, ch, m in make_reader(fh).iter_messages())


def decode_all(bag) -> int:
    """Decode every message with rosbags and with mcap-ros2-support; returns the count."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from atlas_io.typestore import typestore

    n = 0
    with AnyReader([Path(bag)], default_typestore=typestore()) as reader:
        for c, _t, raw in reader.messages():
            reader.deserialize(raw, c.msgtype)
            n += 1
    with open(_mcap(bag), "rb") as fh:
        m = sum(1 for _ in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert m == n
    return n


def records(bag):
    """The message records of a bag in file order: (topic, stamp, bytes)."""
    _s, channels, msgs, _good, _summary = scan(_mcap(bag))
    return [(channels[c][0], t, d) for c, t, d in msgs]


def _mcap(bag) -> str:
    """The bag's storage file (named in metadata.yaml, whatever the directory is called)."""
    return glob.glob(os.path.join(str(bag), "*.mcap"))[0]


def short(path):
    scen = load(path)
    return dataclasses.replace(scen, t_max_ns=min(scen.t_max_ns, SHORT_NS))


# ----------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("path", SCENARIOS, ids=os.path.basename)
def test_digest_is_the_bag_recomputation_and_the_same_in_both_modes(tmp_path, path):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.modes.distributed import run_distributed

    scen = short(path)
    c = run_composed(scen, str(tmp_path / "c"))
    d = run_distributed(scen, str(tmp_path / "d"))
    assert c["outcome"] != "aborted" and d["outcome"] != "aborted", (c["reason"], d["reason"])
    for s, bag in ((c, tmp_path / "c" / "bag"), (d, tmp_path / "d" / "bag")):
        assert s["digest"] == digest_rosbags(bag) == digest_mcap(bag)
        assert decode_all(bag) == sum(s["messages"].values())
    assert c["digest"] == d["digest"]
    assert records(tmp_path / "c" / "bag") == records(tmp_path / "d" / "bag")


def test_same_seed_composed_runs_write_byte_identical_bags(tmp_path):
    from atlas_sim.modes.composed import run_composed

    scen = short(TERMINAL)
    a = run_composed(scen, str(tmp_path / "a"))
    b = run_composed(scen, str(tmp_path / "b"))
    assert a["digest"] == b["digest"]
    assert (
        Path(bag_file(str(tmp_path / "a" / "bag"))).read_bytes()
        == Path(bag_file(str(tmp_path / "b" / "bag"))).read_bytes()
    )


@pytest.mark.slow
def test_four_concurrent_distributed_runs_and_one_alone_are_identical(tmp_path):
    # GIVEN the terminal descent, whose touchdown event (DKE) and mode events (GNC) fall on
    # neighbouring instants: four runs at once, then one alone
    outs = [tmp_path / f"par{i}" for i in range(4)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "atlas_sim.cli", "run", TERMINAL, "--out", str(o), "--quiet"],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        for o in outs
    ]
    for p in procs:
        _out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-2000:]
    o = tmp_path / "alone"
    r = atlas("run", TERMINAL, "--out", str(o), "--quiet", timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    outs.append(o)
    r = atlas("run", TERMINAL, "--mode", "composed", "--out", str(tmp_path / "composed"), "--quiet", timeout=600)
    assert r.returncode == 0
    # THEN every bag is byte-identical, and its messages are the composed run's
    ref = Path(bag_file(str(outs[0] / "bag"))).read_bytes()
    digests = {summary(o)["digest"] for o in outs}
    assert digests == {summary(tmp_path / "composed")["digest"]}
    for o in outs[1:]:
        assert Path(bag_file(str(o / "bag"))).read_bytes() == ref, o
    assert records(outs[0] / "bag") == records(tmp_path / "composed" / "bag")


# ----------------------------------------------------------------------------- crash safety
def test_a_bag_is_readable_while_the_run_goes(tmp_path):
    from atlas_sim.modes.composed import run_composed

    scen = short(TERMINAL)
    copied = {}

    def monitor(rec):
        # GIVEN the bag as it stands on disk in the middle of the run (as a SIGKILL leaves it)
        if rec.t_ns >= 6_500_000_000 and not copied:
            shutil.copytree(tmp_path / "run" / "bag", tmp_path / "mid")
            copied["t"] = rec.t_ns

    full = run_composed(scen, str(tmp_path / "run"), monitor=monitor)
    # THEN rosbags and mcap read it without repair, up to the last complete second
    n = decode_all(tmp_path / "mid")
    mid = records(tmp_path / "mid")
    assert n == len(mid) > 0
    assert max(t for _tp, t, _d in mid) < 6_500_000_000
    assert mid == records(tmp_path / "run" / "bag")[: len(mid)]
    assert full["digest"] == digest_rosbags(tmp_path / "run" / "bag")


@pytest.mark.parametrize("cut", [0.31, 0.5, 0.87])
def test_bag_repair_recovers_a_bag_cut_anywhere(tmp_path, cut):
    from atlas_sim.modes.composed import run_composed

    run_composed(short(TERMINAL), str(tmp_path / "run"))
    bag = tmp_path / "run" / "bag"
    whole = records(bag)
    path = Path(bag_file(str(bag)))
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * cut)])  # a write cut short: no footer, a torn chunk
    r = atlas("bag", "repair", str(bag))
    assert r.returncode == 0, r.stderr
    assert "messages" in r.stdout and "Traceback" not in r.stderr
    got = records(bag)
    assert 0 < len(got) < len(whole) and got == whole[: len(got)]
    assert decode_all(bag) == len(got)
    meta = (bag / "metadata.yaml").read_text()
    assert f"message_count: {len(got)}" in meta


def test_a_sigkilled_recorder_leaves_a_bag_the_launcher_repairs(tmp_path):
    out = str(tmp_path / "run")
    p = subprocess.Popen(
        [sys.executable, "-m", "atlas_sim.cli", "run", TERMINAL, "--out", out, "--quiet"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # WHEN the recorder has written a few seconds of the run, it is killed
    deadline = time.monotonic() + 240
    mcap = bag_file(os.path.join(out, "bag"))
    while time.monotonic() < deadline and p.poll() is None:
        if os.path.exists(mcap) and os.path.getsize(mcap) > 300_000:
            break
        time.sleep(0.05)
    pid = node_pid(out, "recorder")
    assert alive(pid) and p.poll() is None
    os.kill(pid, signal.SIGKILL)
    _o, err = p.communicate(timeout=120)
    # THEN the run ends aborted, naming the recorder, with a summary that says what was recovered
    assert p.returncode == 1 and "Traceback" not in err
    s = summary(out)
    assert s["outcome"] == "aborted" and "recorder" in s["reason"]
    rec = s["recovered"]
    assert rec["messages"] > 0 and rec["messages"] == sum(s["messages"].values())
    assert s["digest"] == digest_rosbags(os.path.join(out, "bag")) == digest_mcap(os.path.join(out, "bag"))
    assert decode_all(os.path.join(out, "bag")) == rec["messages"]


# ----------------------------------------------------------------------------- full disk
@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=80m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("mode", ["composed", "distributed"])
def test_a_full_disk_aborts_the_run_and_keeps_the_bag_readable(small_disk, mode):
    out = small_disk / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "atlas_sim.cli", "run", TERMINAL, "--mode", mode, "--out", str(out), "--quiet"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # WHEN the disk fills up once the run has started (the start checks that there is room)
    mcap = out / "bag" / "bag.mcap"
    deadline = time.monotonic() + 240
    while not mcap.exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    st = os.statvfs(small_disk)
    with open(small_disk / "filler", "wb") as fh:
        os.posix_fallocate(fh.fileno(), 0, st.f_bavail * st.f_frsize - 400_000)
    stdout, stderr = p.communicate(timeout=600)
    # THEN the run ends aborted for that reason, without a traceback
    assert p.returncode == 1, stderr[-2000:]
    assert "Traceback" not in stderr and "Traceback" not in stdout
    summary_path = out / "summary.json"
    if summary_path.exists():  # written whole, or not at all
        s = json.loads(summary_path.read_text())
        assert s["outcome"] == "aborted" and "no space left on device" in s["reason"]
    else:
        assert "no space left on device" in stderr
    assert not [f for f in os.listdir(out) if ".tmp" in f]
    # AND the bag is readable up to its last chunk
    n = decode_all(out / "bag")
    assert n > 0
