"""The example candidate GNC (examples/candidate_gnc): swaps in, flies the terminal scenario, is analysed
and replayed against atlas_gnc's bag of the same scenario."""

import ast
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from atlas_sim.modes.composed import run_composed
from atlas_sim.run.scenario import load
from tests.helpers import ROOT, atlas, other_vehicle, read_topics, readme_mismatches, summary

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
CANDIDATE = os.path.join(ROOT, "examples", "candidate_gnc", "candidate_gnc.py")
COMMAND = "python examples/candidate_gnc/candidate_gnc.py"
GNC_OUTPUTS = ("/atlas/gnc/me_cmd", "/atlas/gnc/rcs_cmd", "/atlas/gnc/telemetry")


@pytest.fixture(scope="module")
def candidate_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("candidate") / "run"
    r = atlas("run", TERMINAL, "--gnc-command", COMMAND, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


@pytest.fixture(scope="module")
def own_gnc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("own_gnc")
    s = run_composed(load(TERMINAL), str(out))
    assert s["outcome"] == "landed"
    return out


def test_candidate_imports_nothing_of_atlas_but_the_messages():
    tree = ast.parse(Path(CANDIDATE).read_text())
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module.split(".")[0])
    allowed = {"rclpy", "atlas_msgs", "numpy", "builtin_interfaces", "ament_index_python", "__future__"}
    assert mods - allowed <= set(sys.stdlib_module_names), mods - allowed - set(sys.stdlib_module_names)


def test_candidate_holds_no_vehicle_figure():
    # GIVEN the candidate's source WHEN its numeric literals are listed THEN none is a figure of the
    # vehicle or the Moon (all of those come from the vehicle data file)
    tree = ast.parse(Path(CANDIDATE).read_text())
    nums = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, float)}
    for figure in (1.62, 2.6617e-6, 1737.4e3, 9.80665, 220.0, 6000.0, 320.0, 9500.0, 7500.0, 1150.0, 1.5):
        assert figure not in nums, figure


def test_candidate_rcs_couples_from_the_vehicle_data(tmp_path):
    # independent truth: atlas_act's force/torque matrix of the nominal layout, about a CoM
    sys.path.insert(0, os.path.dirname(CANDIDATE))
    try:
        import candidate_gnc as cand
    finally:
        sys.path.pop(0)
    from atlas_core.rcs_geometry import nominal_matrix
    from atlas_sim.run import icd

    data = icd.vehicle_data(load(TERMINAL))
    rcs = data["rcs"]
    couples = cand.pure_couples(rcs["positions_B_m"], rcs["directions_B"])
    B = nominal_matrix(r_ref_B_m=(1.31, 0.0, 0.0))
    for tau in ([300.0, 0.0, 0.0], [-300.0, 0.0, 0.0], [0.0, 200.0, -150.0], [-50.0, -100.0, 120.0]):
        on = cand.rcs_on_times(np.array(tau), 0.25, couples, rcs["thrust_N"], rcs["count"])
        wrench = B @ (on / 0.25 * rcs["thrust_N"])
        np.testing.assert_allclose(wrench[:3], 0.0, atol=1e-9)  # no net force
        np.testing.assert_allclose(wrench[3:], tau, rtol=1e-12, atol=1e-9)


def test_candidate_reads_its_vehicle_from_the_run_file(candidate_run):
    # the run gave the node the file (same content as generated from the scenario it flew)
    from atlas_sim.run import icd

    on_disk = json.loads((candidate_run / icd.FILE_NAME).read_text())
    assert on_disk == json.loads(json.dumps(icd.vehicle_data(load(str(candidate_run / "scenario.yaml")))))
    assert f"{icd.ENV_VAR}" in Path(CANDIDATE).read_text()


def test_candidate_flies_the_terminal_scenario_to_a_landing(candidate_run):
    s = summary(candidate_run)
    assert s["mode"] == "distributed"
    assert s["outcome"] == "landed", s.get("reason")
    td = s["touchdown"]
    assert abs(td["v_vertical_mps"]) <= 1.5 and td["v_horizontal_mps"] <= 0.5 and td["tilt_deg"] <= 5.0
    assert td["miss_m"] < 10.0
    assert s["act_faults"] == 0


#: the landing figures a README quotes for a candidate on scenarios/terminal.yaml (seed 1, distributed)
LANDING = (
    r"lands at t = (\S+) s, v_vertical (\S+) m/s, v_horizontal (\S+) m/s, tilt (\S+) deg, miss (\S+) m, "
    r"(\S+) kg of propellant"
)


def landing_figures(s: dict) -> dict:
    """The figures of LANDING, from a run's summary."""
    td = s["touchdown"]
    return {
        "t": td["t_s"],
        "v_vertical": td["v_vertical_mps"],
        "v_horizontal": td["v_horizontal_mps"],
        "tilt": td["tilt_deg"],
        "miss": td["miss_m"],
        "propellant": s["propellant_used_kg"],
    }


def test_readme_figures_are_the_runs(candidate_run, own_gnc_run):
    # GIVEN the figures examples/candidate_gnc/README.md quotes for both GNCs, WHEN the runs of this
    # module give them (seed 1; atlas_gnc composed, the same bag as distributed), THEN each quoted
    # figure is the run's, to the digit it is printed with
    cand, own = summary(candidate_run), summary(own_gnc_run)
    assert cand["seed"] == own["seed"] == 1 and cand["mode"] == "distributed"
    measured = {
        **landing_figures(cand),
        "atlas_gnc t": own["touchdown"]["t_s"],
        "atlas_gnc propellant": own["propellant_used_kg"],
        "atlas_gnc miss": own["touchdown"]["miss_m"],
    }
    pattern = r"Measured \(seed 1, distributed\): " + LANDING + r" \(atlas_gnc: (\S+) s, (\S+) kg, miss (\S+) m\)"
    assert not readme_mismatches(Path(ROOT, "examples", "candidate_gnc", "README.md"), pattern, measured)


def test_candidate_flies_another_vehicle_from_its_data_file(tmp_path):
    # GIVEN the terminal scenario with engines reordered and another RCS WHEN the unchanged candidate
    # flies it THEN it fires the new post-staging pair (its only source: the vehicle data file) and lands
    out = tmp_path / "run"
    r = atlas("run", other_vehicle(tmp_path), "--gnc-command", COMMAND, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    s = summary(out)
    assert s["outcome"] == "landed" and s["touchdown"]["within_criteria"], s
    me = read_topics(out / "bag", ("/atlas/gnc/me_cmd",))["/atlas/gnc/me_cmd"]
    assert {tuple(m.on) for _, m in me} == {(False, True, True)}


def test_candidate_bag_analysis(candidate_run, tmp_path):
    bag = candidate_run / "bag"
    if os.path.exists(os.path.join(ROOT, "atlas_sim", "analysis", "cli.py")):
        r = atlas("analyze", str(candidate_run), "--out", str(tmp_path / "an"), "--no-plots", timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        m = json.loads((tmp_path / "an" / "metrics.json").read_text())
        assert m["summary"]["outcome"] == "landed"
        assert abs(m["summary"]["touchdown"]["v_vertical_mps"]) <= 1.5
        assert set(GNC_OUTPUTS) <= set(m["topics_present"])
        assert m["tilt"]["peak_deg"] < 15.0  # the candidate's 12 deg limit, plus margin
        assert m["nav_error"]["all"]["position_m"]["max"] < 10.0  # its own estimate, from its telemetry
    # and straight from the bag: the GNC topics obey the lockstep contract and the candidate's limits
    got = read_topics(bag, (*GNC_OUTPUTS, "/atlas/events", "/clock"))
    t_end = got["/clock"][-1][0]
    me, rcs, tel = (got[t] for t in GNC_OUTPUTS)
    assert [t for t, _ in me] == list(range(0, t_end + 1, 250_000_000))  # 4 Hz, one per due instant
    assert [t for t, _ in rcs] == [t for t, _ in me]
    assert [t for t, _ in tel] == list(range(0, t_end + 1, 125_000_000))  # 8 Hz
    for t, m in me:
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
        assert list(m.on) == [True, False, True]
        assert 0.5 <= m.throttle[0] <= 1.0 and m.throttle[0] == m.throttle[2]
    on = np.array([m.on_time_s for _, m in rcs])
    assert on.min() >= 0.0 and on.max() <= 0.25 and on.sum() > 0.0
    touchdown = [json.loads(e.detail_json) for _, e in got["/atlas/events"] if e.kind == "touchdown"]
    assert len(touchdown) == 1 and touchdown[0]["outcome"] == "landed"


def test_candidate_replays_against_its_own_bag_without_divergence(candidate_run, tmp_path):
    r = atlas(
        "replay",
        str(candidate_run),
        "--node",
        "gnc",
        "--command",
        COMMAND,
        "--json",
        str(tmp_path / "rep.json"),
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_candidate_replayed_against_atlas_gnc_bag_diverges_on_a_gnc_output(own_gnc_run, tmp_path):
    r = atlas(
        "replay",
        str(own_gnc_run / "bag"),
        "--node",
        "gnc",
        "--command",
        COMMAND,
        "--json",
        str(tmp_path / "rep.json"),
        timeout=300,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    rep = json.loads((tmp_path / "rep.json").read_text())
    d = rep["divergence"]
    assert d["topic"] in GNC_OUTPUTS
    assert 0.0 <= d["t_s"] <= summary(own_gnc_run)["t_end_s"]
    assert d["field"] and d["recorded"] != d["replayed"]
    assert d["topic"] in r.stdout and d["field"] in r.stdout
