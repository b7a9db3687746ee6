"""Both run modes on the falling-body test modules: digests, bags, failures, isolation."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from atlas_sim.modes.composed import run_composed
from atlas_sim.run.scenario import load
from tests.helpers import FALLING, ROOT, alive, atlas, falling_variant, node_pid, run_pids, run_records, summary


def read_bag_anyreader(bag):
    from rosbags.highlevel import AnyReader

    counts = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def read_bag_mcap(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = sorted(Path(bag).glob("*.mcap"))
    assert len(files) == 1
    counts = {}
    with open(files[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, _decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


@pytest.fixture(scope="module")
def composed_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("composed")
    return run_composed(load(FALLING), str(out)), out


@pytest.fixture(scope="module")
def distributed_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("distributed") / "run"
    r = atlas("run", FALLING, "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    return summary(out), out


def test_composed_run_lands_and_is_repeatable(composed_run, tmp_path):
    s1, _ = composed_run
    assert s1["outcome"] == "landed"
    assert s1["touchdown"]["v_vertical_mps"] <= 1.5
    s2 = run_composed(load(FALLING), str(tmp_path / "again"))
    assert s2["digest"] == s1["digest"]


def test_another_seed_changes_the_digest(composed_run, tmp_path):
    s = run_composed(load(FALLING, seed=8), str(tmp_path / "seed8"))
    assert s["digest"] != composed_run[0]["digest"]


def test_distributed_and_composed_give_the_same_digest(composed_run, distributed_run):
    sc, sd = composed_run[0], distributed_run[0]
    assert sd["outcome"] == "landed"
    assert sd["messages"] == sc["messages"]
    assert sd["digest"] == sc["digest"]
    assert sd["lost"] == {}


def test_both_modes_write_the_scenario_and_params_as_run(composed_run, distributed_run):
    # scenario.yaml and params.yaml in each run directory, each the text of its bag's metadata,
    # and the same text in both modes
    assert run_records(composed_run[1]) == run_records(distributed_run[1])


def test_bag_opens_with_rosbags_and_mcap_and_counts_match(distributed_run):
    s, out = distributed_run
    bag = out / "bag"
    assert (bag / "metadata.yaml").exists()
    meta = (bag / "metadata.yaml").read_text()
    for key in ("atlas.scenario", "atlas.seed", "atlas.code_version"):
        assert key in meta
    assert read_bag_anyreader(bag) == s["messages"]
    assert read_bag_mcap(bag) == s["messages"]
    assert (out / "logs" / "dke.log").exists() and (out / "logs" / "recorder.log").exists()


def test_two_distributed_runs_side_by_side_match_solo(tmp_path, distributed_run):
    outs = [tmp_path / f"run{i}" for i in range(2)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "atlas_sim.cli", "run", FALLING, "--out", str(o)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        for o in outs
    ]
    for p in procs:
        p.communicate(timeout=300)
        assert p.returncode == 0
    s = [summary(o) for o in outs]
    assert s[0]["domain_id"] != s[1]["domain_id"]
    assert s[0]["digest"] == s[1]["digest"] == distributed_run[0]["digest"]


def test_outside_node_completes_a_run(tmp_path, distributed_run):
    out = tmp_path / "outside"
    r = atlas("run", FALLING, "--out", str(out), "--gnc-command", "python examples/outside_node.py")
    assert r.returncode == 0, r.stdout + r.stderr
    s = summary(out)
    assert s["outcome"] == "landed"
    assert s["digest"] == distributed_run[0]["digest"]


def test_sigkilled_node_aborts_the_run_naming_it(tmp_path):
    # GIVEN a long drop, so that the run is still stepping when DKE is killed
    scen = falling_variant(tmp_path, h0_m=4000.0, v0_mps=-1.0)
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "atlas_sim.cli", "run", scen, "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "ATLAS_PROGRESS": "1"},
    )
    pid = node_pid(out, "dke")
    # WHEN the progress line shows the lockstep well under way, DKE is killed
    buf = ""
    while "real-time factor" not in buf:
        ch = proc.stdout.read(1)
        assert ch, buf
        buf += ch
    os.kill(pid, signal.SIGKILL)
    t_kill = time.monotonic()
    proc.communicate(timeout=60)
    ended_in = time.monotonic() - t_kill
    assert proc.returncode != 0
    assert ended_in < 5.0 + 5.0  # watchdog limit plus closing the bag and stopping processes
    s = summary(out)
    assert s["outcome"] == "aborted"
    assert "dke" in s["reason"] and "step" in s["reason"] and "SIGKILL" in s["reason"]
    counts = read_bag_anyreader(out / "bag")
    assert counts == {k: v for k, v in s["messages"].items() if v}
    assert read_bag_mcap(out / "bag") == counts
    assert counts.get("/atlas/dke/truth", 0) > 0


def test_module_exception_aborts_naming_module_and_step(tmp_path):
    scen = falling_variant(tmp_path, fail_at_s=2.0)
    s = run_composed(load(scen), str(tmp_path / "c"))
    assert s["outcome"] == "aborted"
    assert "module dke failed at step 16" in s["reason"] and "injected failure" in s["reason"]
    out = tmp_path / "d"
    r = atlas("run", scen, "--out", str(out))
    assert r.returncode == 1
    sd = summary(out)
    assert sd["outcome"] == "aborted" and "node dke failed at step 16" in sd["reason"]
    # everything up to the failing instant is in both bags; modules that did not wait for DKE
    # may have completed the failing instant in the distributed run
    assert sd["messages"]["/atlas/dke/truth"] == s["messages"]["/atlas/dke/truth"] == 16
    assert all(sd["messages"][k] >= n for k, n in s["messages"].items())


def test_ctrl_c_stops_every_process_and_closes_the_bag(tmp_path):
    scen = falling_variant(tmp_path, h0_m=4000.0, v0_mps=-1.0)
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [sys.executable, "-m", "atlas_sim.cli", "run", scen, "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "ATLAS_PROGRESS": "1"},
    )
    buf = ""
    while "real-time factor" not in buf:
        ch = proc.stdout.read(1)
        assert ch, buf
        buf += ch
    # WHEN the user presses Ctrl-C
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode != 0
    s = summary(out)
    assert s["outcome"] == "aborted" and "SIGINT" in s["reason"]
    assert read_bag_anyreader(out / "bag") == {k: v for k, v in s["messages"].items() if v}
    # THEN no process of the run is left
    pids = run_pids(out)
    assert set(pids) == {"dke", "sen", "gnc", "act", "recorder"}
    # (the generic nodes of a CLI run are forked from the launcher, which loaded their kernels)
    assert all((out / "logs" / f"{n}.log").read_text().splitlines()[0].endswith("(forked)") for n in pids)
    assert not [n for n, pid in pids.items() if alive(pid)]
    r = subprocess.run(["pgrep", "-f", f"{out}/scenario.yaml"], capture_output=True, text=True)
    assert r.stdout.strip() == ""
