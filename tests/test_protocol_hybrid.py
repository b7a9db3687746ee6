"""Hybrid mode: the built-in modules composed, the candidate GNC a ROS 2 node through the same lockstep.

Truth is a fully distributed run of the same candidate: the bag holds the same messages
(counts per topic, and the digest over every message's topic, stamp and bytes)."""

import os

import pytest
import yaml

from tests.helpers import FALLING, ROOT, atlas, run_records, summary
from tests.test_framework_runs import read_bag_anyreader

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
CANDIDATE = "python examples/candidate_gnc/candidate_gnc.py"


def run(tmp_path, name, *args):
    out = tmp_path / name
    r = atlas("run", *args, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return summary(out), out, r


@pytest.fixture(scope="module")
def candidate_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hybrid")
    hyb = run(tmp, "hybrid", TERMINAL, "--mode", "hybrid", "--gnc-command", CANDIDATE)
    dist = run(tmp, "distributed", TERMINAL, "--gnc-command", CANDIDATE)
    return hyb, dist


def bag_messages(bag):
    """{topic: sorted [(stamp, bytes)]} of a bag."""
    from pathlib import Path

    from rosbags.rosbag2 import Reader

    out = {}
    with Reader(Path(bag)) as r:
        for c, t, raw in r.messages():
            out.setdefault(c.topic, []).append((t, bytes(raw)))
    return {k: sorted(v) for k, v in out.items()}


def test_candidate_in_hybrid_mode_gives_the_bag_of_a_distributed_run(candidate_runs):
    (sh, oh, _), (sd, od, _) = candidate_runs
    assert sh["mode"] == "hybrid" and sd["mode"] == "distributed"
    assert sh["outcome"] == sd["outcome"] == "landed"
    assert sh["messages"] == sd["messages"]
    assert (
        read_bag_anyreader(oh / "bag")
        == read_bag_anyreader(od / "bag")
        == {k: v for k, v in sd["messages"].items() if v}
    )
    # every message byte for byte, the visualisation topics the recorder derives included
    # (it derives them in the canonical order, never in arrival order), and so the digest
    h, d = bag_messages(oh / "bag"), bag_messages(od / "bag")
    for tp in sorted(set(h) | set(d)):
        assert h.get(tp) == d.get(tp), tp
    assert sh["digest"] == sd["digest"]
    assert (oh / "logs" / "gnc.log").exists()
    # the same records in both modes: the scenario as run, and the params (the candidate's as given)
    scenario_text, params_text = run_records(oh)
    assert (scenario_text, params_text) == run_records(od)
    gnc = yaml.safe_load(params_text)["modules"]["gnc"]
    assert gnc["command"] == CANDIDATE and yaml.safe_load(scenario_text)["modules"]["gnc"]["command"] == CANDIDATE


def test_composed_with_a_command_runs_hybrid_and_says_so(tmp_path):
    s, _out, r = run(tmp_path, "c", FALLING, "--mode", "composed", "--gnc-command", "python examples/outside_node.py")
    assert "running hybrid" in r.stderr
    assert s["mode"] == "hybrid" and s["outcome"] == "landed"
    d, _o, _r = run(tmp_path, "d", FALLING)
    assert s["digest"] == d["digest"]


def test_hybrid_without_a_command_is_refused(tmp_path):
    r = atlas("run", FALLING, "--mode", "hybrid", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("atlas: --mode hybrid needs a module command")
