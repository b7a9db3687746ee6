"""./atlas replay: open-loop replay of one node against a bag, first divergence, exit status.

Truth is the bag itself: our own module replayed with the seed of the run must give the
recorded bytes; a changed parameter must diverge first where the recorded outputs show
its effect (found from the bag independently of the replay code).
"""

import json
import os

import pytest

from atlas_sim.modes.composed import run_composed
from atlas_sim.run.scenario import load
from tests.helpers import FALLING, ROOT, atlas, read_topics, summary

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
CLI_TIMEOUT = 180


def replay_cli(tmp_path, *args):
    out = tmp_path / f"replay-{len(list(tmp_path.glob('replay-*.json')))}.json"
    r = atlas("replay", *args, "--json", str(out), timeout=CLI_TIMEOUT)
    rep = json.loads(out.read_text()) if out.exists() else None
    return r, rep


@pytest.fixture(scope="module")
def falling_composed(tmp_path_factory):
    out = tmp_path_factory.mktemp("falling_composed")
    s = run_composed(load(FALLING), str(out))
    assert s["outcome"] == "landed"
    return out


@pytest.fixture(scope="module")
def falling_distributed(tmp_path_factory):
    out = tmp_path_factory.mktemp("falling_distributed") / "run"
    r = atlas("run", FALLING, "--out", str(out), "--quiet", timeout=CLI_TIMEOUT)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


@pytest.fixture(scope="module")
def terminal_composed(tmp_path_factory):
    out = tmp_path_factory.mktemp("terminal_composed")
    s = run_composed(load(TERMINAL), str(out))
    assert s["outcome"] == "landed"
    return out


def recorded(bag, topic):
    return read_topics(bag, [topic])[topic]


# ------------------------------------------------------------------ no divergence
def test_own_gnc_in_process_on_composed_terminal_bag_matches(terminal_composed, tmp_path):
    r, rep = replay_cli(tmp_path, str(terminal_composed / "bag"), "--node", "gnc")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "no divergence" in r.stdout
    assert not rep["diverged"] and rep["divergence"] is None
    # every GNC output of the run was compared: the counts of the summary
    s = summary(terminal_composed)
    for tp in ("/atlas/gnc/me_cmd", "/atlas/gnc/rcs_cmd", "/atlas/gnc/telemetry"):
        assert rep["messages_compared"][tp] == s["messages"][tp]
    assert rep["events_compared"] >= 2  # mode changes of the GNC (approach, terminal)
    assert rep["t_last_s"] == pytest.approx(s["t_end_s"])


@pytest.mark.parametrize("node", ["gnc", "dke", "act", "sen"])
def test_every_module_in_process_on_distributed_bag_matches(falling_distributed, tmp_path, node):
    r, rep = replay_cli(tmp_path, str(falling_distributed), "--node", node)
    assert r.returncode == 0, r.stdout + r.stderr
    assert rep["recorded_mode"] == "distributed"
    assert rep["steps"] > 0 and sum(rep["messages_compared"].values()) > 0


def test_outside_node_command_replay_matches(falling_composed, tmp_path):
    # GIVEN the rclpy-only example node, which implements the toy GNC's law
    # WHEN it is replayed as a process (master + input publisher on our side)
    r, rep = replay_cli(
        tmp_path, str(falling_composed / "bag"), "--node", "gnc", "--command", "python examples/outside_node.py"
    )
    # THEN its commands equal the recorded ones, all of them
    assert r.returncode == 0, r.stdout + r.stderr
    assert rep["messages_compared"]["/atlas/gnc/me_cmd"] == summary(falling_composed)["messages"]["/atlas/gnc/me_cmd"]


# ------------------------------------------------------------------ divergence
def first_powered_command(bag):
    """Sim time [s] and throttle of the first recorded command with thrust (the toy law needs two altimeter samples)."""
    for t, m in recorded(bag, "/atlas/gnc/me_cmd"):
        if m.throttle[0] != 0.0:
            return t / 1e9, float(m.throttle[0])
    raise AssertionError("no powered command in the bag")


def test_changed_parameter_diverges_at_the_first_powered_command(falling_composed, tmp_path):
    bag = falling_composed / "bag"
    t_first, thr = first_powered_command(bag)
    r, rep = replay_cli(tmp_path, str(bag), "--node", "gnc", "--set", "modules.gnc.params.mass_kg=1100.0")
    assert r.returncode == 1, r.stdout + r.stderr
    d = rep["divergence"]
    assert d["topic"] == "/atlas/gnc/me_cmd"
    assert d["field"] == "throttle[0]"
    assert d["t_s"] == pytest.approx(t_first)
    assert float(d["recorded"]) == thr
    assert float(d["replayed"]) != thr
    # the printed report names topic, time, field and both values, each once
    for said in ("/atlas/gnc/me_cmd", "throttle[0]", d["recorded"], d["replayed"], f"{t_first:.6f}"):
        assert r.stdout.count(said) == 1, (said, r.stdout)


def test_rtol_absorbs_a_tiny_change(falling_composed, tmp_path):
    bag = str(falling_composed / "bag")
    tiny = "modules.gnc.params.mass_kg=1000.000001"
    r_exact, _ = replay_cli(tmp_path, bag, "--node", "gnc", "--set", tiny)
    r_tol, rep = replay_cli(tmp_path, bag, "--node", "gnc", "--set", tiny, "--rtol", "1e-6")
    assert r_exact.returncode == 1, r_exact.stdout + r_exact.stderr
    assert r_tol.returncode == 0, r_tol.stdout + r_tol.stderr
    assert not rep["diverged"]


def test_first_difference_names_nested_fields():
    from atlas_sim.replay import first_difference
    from atlas_io.typestore import typestore

    store = typestore()
    Step, Item = store.types["atlas_msgs/msg/Step"], store.types["atlas_msgs/msg/StepItem"]
    hdr = store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id=""
    )
    import numpy as np

    def step(count, reason=""):
        item = Item(module="gnc", due_outputs=["/a"], input_topics=["/b"], input_counts=np.array([count], np.uint64))
        return Step(header=hdr, t_ns=1, index=0, items=[item], shutdown=False, reason=reason)

    assert first_difference(step(3), step(3)) is None
    assert first_difference(step(3), step(4)) == ("items[0].input_counts[0]", 3, 4)
    assert first_difference(step(3), step(3, "x")) == ("reason", "", "x")


# ------------------------------------------------------------------ errors
def test_usage_and_bag_errors_exit_2(falling_composed, tmp_path):
    bag = str(falling_composed / "bag")
    for args in (
        (str(tmp_path / "nothing"), "--node", "gnc"),
        (bag, "--node", "nosuch"),
        (bag,),
        (bag, "--node", "gnc", "--set", "no-equals-sign"),
        (bag, "--node", "gnc", "--set", "modules.gnc.period_s=0.3"),
    ):  # a plan that does not divide
        r = atlas("replay", *args, timeout=CLI_TIMEOUT)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "atlas replay" in r.stderr or "usage" in r.stderr


def test_a_command_that_dies_is_a_node_failure(falling_composed, tmp_path):
    r = atlas(
        "replay",
        str(falling_composed / "bag"),
        "--node",
        "gnc",
        "--command",
        "python -c 'raise SystemExit(4)'",
        "--handshake-timeout",
        "20",
        timeout=CLI_TIMEOUT,
    )
    assert r.returncode == 3, r.stdout + r.stderr
    assert "died" in r.stderr and "exit status 4" in r.stderr


def test_a_parameter_the_module_refuses_is_a_usage_error(terminal_composed):
    r = atlas(
        "replay", str(terminal_composed), "--node", "gnc", "--set", "modules.gnc.params.nosuch=1", timeout=CLI_TIMEOUT
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "modules.gnc.params.nosuch" in r.stderr
