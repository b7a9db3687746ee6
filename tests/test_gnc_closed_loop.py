"""Closed-loop acceptance of the flight software with DKE, SEN and ACT (all noises on).

- terminal scenario (short, always run): lands within the touchdown criteria;
- nominal (slow): lands within the criteria, miss <= 50 m, propellant left, ~900-1000 s;
  the navigation error stays inside its 3-sigma envelope over the descent and is
  reported in the summary at touchdown;
- divert (slow): both HDA diverts executed and landed at the final target;
- campaign (slow, opt-in with ATLAS_GNC_CAMPAIGN=N runs): >= 99 % landed, miss <= 100 m.

Truth and telemetry are captured from the published messages with the runtime's monitor
hook (atlas_sim.run.runtime.StepRecord).
"""

import math
import os
import shutil
import tempfile

import numpy as np
import pytest

from atlas_core.interfaces import T_TEL, T_TRUTH

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCEN = os.path.join(ROOT, "scenarios")
CRIT = {"v_vertical_mps": 1.5, "v_horizontal_mps": 0.5, "tilt_deg": 5.0, "rate_dps": 3.0}


def run(name, seed=None, capture=False):
    """Composed run of scenarios/<name>.yaml; (summary, capture dict)."""
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    scen = load(os.path.join(SCEN, f"{name}.yaml"), seed=seed)
    cap = {"tel": [], "truth": {}}

    def monitor(rec):
        # messages are values: what is kept is the message's own arrays
        m = rec.result.messages.get(T_TRUTH)
        if m is not None:
            cap["truth"][rec.t_ns] = (m.r_bi_i_m, m.v_bi_i_mps, m.q_ib)
        m = rec.result.messages.get(T_TEL)
        if m is not None:
            cap["tel"].append((rec.t_ns, int(m.mode), m.r_bi_i_est_m, m.v_bi_i_est_mps, m.q_ib_est, m.cov_diag[:9]))

    tmp = tempfile.mkdtemp(prefix=f"gnc_{name}_")
    try:
        summary = run_composed(scen, os.path.join(tmp, "run"), monitor=monitor if capture else None)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary, cap


def assert_landed(s, miss_max):
    assert s["outcome"] == "landed", (s["outcome"], s.get("reason"), s.get("touchdown"))
    td = s["touchdown"]
    for k, lim in CRIT.items():
        assert abs(td[k]) <= lim, (k, td[k])
    assert td["miss_m"] <= miss_max, td
    assert s["propellant_remaining_kg"] > 0.0


def test_terminal_scenario_lands():
    s, _ = run("terminal")
    assert_landed(s, 15.0)  # start estimate 3 m (1-sigma per axis) off, no absolute fix below 3 km
    assert s["t_end_s"] < 150.0


@pytest.fixture(scope="module")
def nominal():
    return run("nominal", capture=True)


@pytest.mark.slow
def test_nominal_lands_within_criteria(nominal):
    s, _ = nominal
    assert_landed(s, 50.0)
    assert 800.0 < s["t_end_s"] < 1100.0
    assert s["diverts_done"] == 0


@pytest.mark.slow
def test_nominal_nav_error_reported_and_inside_3_sigma(nominal):
    from atlas_core.frames import qconj, qmul, rotvec_from_quat

    s, cap = nominal
    ne = s["nav_error"]
    assert ne is not None and ne["position_m"] < 30.0 and ne["velocity_mps"] < 0.5 and ne["attitude_deg"] < 0.5
    # per axis, |error| <= 3 sigma of the filter over the descent (a Gaussian leaves 0.27 %
    # outside; at most 2 % of the samples of any axis may be), up to the touchdown mode
    from atlas_gnc.modes import TOUCHDOWN

    z = []
    for t, mode, r, v, q, d in cap["tel"]:
        tr = cap["truth"].get(t)
        if tr is None or mode == TOUCHDOWN:
            continue
        e = np.concatenate([tr[0] - r, tr[1] - v, rotvec_from_quat(qmul(qconj(q), tr[2]))])
        z.append(np.abs(e) / np.sqrt(d))
    z = np.array(z)
    assert z.shape[0] > 5000
    frac = (z > 3.0).mean(axis=0)
    assert frac.max() < 0.02, frac


@pytest.mark.slow
def test_divert_scenario_executes_both_diverts_and_lands():
    s, _ = run("divert")
    assert s["diverts_done"] == 2, s.get("events")
    assert_landed(s, 50.0)
    # the final target is the second HDA site, not the nominal one
    assert math.hypot(*s["touchdown"]["target_L_m"][:2]) > 1.0


def _campaign_one(seed):
    s, _ = run("divert", seed=seed)
    td = s.get("touchdown") or {}
    ok = (
        s["outcome"] == "landed"
        and all(abs(td.get(k, 1e9)) <= lim for k, lim in CRIT.items())
        and td.get("miss_m", 1e9) <= 100.0
        and s.get("propellant_remaining_kg", 0.0) > 0.0
    )
    return seed, ok, s["outcome"], td.get("miss_m")


@pytest.mark.slow
@pytest.mark.skipif(
    not os.environ.get("ATLAS_GNC_CAMPAIGN"),
    reason="100 full descents take ~1-2 h on 2 cores: set ATLAS_GNC_CAMPAIGN=<runs>",
)
def test_campaign_dispersed_runs_land():
    from concurrent.futures import ProcessPoolExecutor

    n = int(os.environ.get("ATLAS_GNC_CAMPAIGN", "100"))
    with ProcessPoolExecutor(max_workers=2) as ex:
        res = list(ex.map(_campaign_one, range(100, 100 + n)))
    good = sum(1 for r in res if r[1])
    assert good >= math.ceil(0.99 * n), [r for r in res if not r[1]]


def test_terminal_campaign_run_with_attitude_off_its_prior_keeps_the_star_tracker():
    # GIVEN run 1 of campaigns/terminal_mc.yaml: the truth attitude dispersed 0.4 deg, flown with
    # the terminal scenario's own GNC prior of 0.05 deg per axis (the campaign gives the GNC the
    # prior of its dispersions; with this one, the innovation gate used to reject the star
    # tracker at all its 184 updates, and the filter ended 0.4 deg off, outside 3 sigma)
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.montecarlo.campaign import load_campaign, run_mapping
    from atlas_sim.run.scenario import parse

    camp = load_campaign(os.path.join(ROOT, "campaigns", "terminal_mc.yaml"))
    raw, _seed, _values = run_mapping(camp, 1)
    init = raw["modules"]["gnc"]["params"]["init"]
    init.update(draw=True, position_m=3.0, attitude_deg=0.05)
    scen = parse(raw, camp.scenario_path)
    tmp = tempfile.mkdtemp(prefix="gnc_terminal_mc1_")
    try:
        s = run_composed(scen, os.path.join(tmp, "run"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    # WHEN it flies THEN the FDIR detects the rejections and recovers by covariance inflation
    fdir = [e["detail"] for e in s["events"] if e["kind"] == "fdir" and e["source"] == "gnc"]
    assert [d["action"] for d in fdir][:3] == ["detect", "inflate", "recovered"], fdir
    assert all(d["sensor"] == "star_tracker" for d in fdir)
    # the star tracker stays in use, the attitude error is inside 3 sigma >= 95 % of the time,
    # no sensor is rejected at more than 10 % of its updates, and it lands within criteria
    fh = s["filter_health"]
    assert fh["inside_3sigma"]["attitude"] >= 0.95, fh["inside_3sigma"]
    for name, c in fh["sensors"].items():
        assert c["rejected_frac"] is None or c["rejected_frac"] <= 0.10, (name, c)
    assert s["nav_error"]["attitude_deg"] < 0.05
    assert_landed(s, 15.0)
