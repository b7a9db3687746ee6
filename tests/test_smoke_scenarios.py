"""Every scenario file and every campaign file flies for about 1 s of sim time, in both modes.

In the manner of Drake's per-scenario tests: a file that no longer loads, builds or steps
fails here, whichever file it is. A campaign is flown as its run 0 (the campaign's fixed
``set:`` entries and run 0's dispersions applied).
"""

from __future__ import annotations

import glob
import os

import pytest
import yaml

from atlas_sim.modes.composed import run_composed
from atlas_sim.modes.hybrid import run_hybrid
from atlas_sim.montecarlo.campaign import load_campaign, run_mapping
from atlas_sim.run.scenario import canonical_yaml, load, parse
from tests.helpers import ROOT, atlas, summary

SMOKE_T_S = 1.0
SCENARIOS = sorted(glob.glob(os.path.join(ROOT, "scenarios", "*.yaml")))
CAMPAIGNS = sorted(glob.glob(os.path.join(ROOT, "campaigns", "*.yaml")))
FILES = [("scenario", p) for p in SCENARIOS] + [("campaign", p) for p in CAMPAIGNS]
IDS = [f"{kind}-{os.path.splitext(os.path.basename(p))[0]}" for kind, p in FILES]


def smoke_scenario(kind: str, path: str):
    """The scenario of the file, cut to SMOKE_T_S of sim time."""
    if kind == "scenario":
        return load(path, sets={"t_max_s": SMOKE_T_S})
    camp = load_campaign(path)
    raw, _seed, _values = run_mapping(camp, 0)
    return parse(raw, camp.scenario_path, sets={"t_max_s": SMOKE_T_S})


def check(s: dict, scen, out) -> None:
    assert s["outcome"] != "aborted", s.get("reason")
    assert s["t_end_s"] == pytest.approx(SMOKE_T_S) or s["outcome"] != "timeout"
    assert s["messages"].get("/atlas/dke/truth", 0) >= 1
    assert s["seed"] == scen.seed
    if s["messages"].get("/atlas/gnc/telemetry"):
        # the filter health the run computed (the recorder's, in its process) is the bag's
        from atlas_sim.analysis import bagread, metrics

        m, _ne = metrics.compute_metrics(bagread.read_bag(str(out / "bag")))
        assert s["filter_health"] == m["filter_health"] and s["filter_health"]["sensors"]


def test_there_are_files_to_smoke():
    assert len(SCENARIOS) >= 3 and len(CAMPAIGNS) >= 3


@pytest.mark.parametrize("kind, path", FILES, ids=IDS)
def test_composed(kind, path, tmp_path):
    scen = smoke_scenario(kind, path)
    # composed with a commanded module (the vis node of vision_candidate.yaml) runs hybrid
    run = run_hybrid if any(m.command for m in scen.modules) else run_composed
    check(run(scen, str(tmp_path / "run")), scen, tmp_path / "run")


@pytest.mark.slow
@pytest.mark.parametrize("kind, path", FILES, ids=IDS)
def test_distributed(kind, path, tmp_path):
    scen = smoke_scenario(kind, path)
    spath = tmp_path / "scenario.yaml"
    spath.write_text(canonical_yaml(scen))
    out = tmp_path / "run"
    r = atlas("run", str(spath), "--mode", "distributed", "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    check(summary(out), scen, out)
    with open(out / "bag" / "metadata.yaml") as fh:
        meta = yaml.safe_load(fh)["rosbag2_bagfile_information"]["custom_data"]
    assert yaml.safe_load(meta["atlas.scenario_yaml"])["t_max_s"] == SMOKE_T_S
