"""The risk statistics of a campaign: the worst tail of |v_vertical|, |v_horizontal|, tilt
and miss, the same in ./atlas mc, ./atlas tune and ./atlas analyze on the same runs.

The process-level check shares one small campaign (3 runs of scenarios/terminal.yaml):
mc with every bag kept, tune of the same campaign at the scenario's own gain (so the same
runs), and analyze of each kept bag alone (its figures rebuilt from the bag, not copied
from the run's summary.json).
"""

from __future__ import annotations

import json
import math
import os
import shutil

import numpy as np
import pytest

from atlas_sim.montecarlo import table
from atlas_sim.montecarlo.stats import worst_tail
from tests.helpers import ROOT, atlas

CAMPAIGN = os.path.join(ROOT, "campaigns", "terminal_mc.yaml")
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
PARAM = "modules.gnc.params.control.terminal.vertical.kd"
RUNS = 3


def percentile_by_hand(values, q):
    """The linear-interpolation percentile (rank q/100 * (n - 1) between the sorted values)."""
    v = sorted(values)
    rank = q / 100.0 * (len(v) - 1)
    lo = math.floor(rank)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (rank - lo) * (v[hi] - v[lo])


def test_worst_tail_is_the_tail_of_the_absolute_value():
    vv = [-0.99, -1.13, -1.0, -0.994, math.nan]
    t = worst_tail(vv)
    a = [0.99, 1.13, 1.0, 0.994]
    assert t == {
        "n": 4,
        "p95": pytest.approx(percentile_by_hand(a, 95)),
        "p99": pytest.approx(percentile_by_hand(a, 99)),
        "max": 1.13,
    }
    assert worst_tail([math.nan]) is None


def _row(k, vv, vh, tilt, miss):
    return {
        "run": k,
        "seed": k,
        "status": "ok",
        "success": True,
        "values": {},
        "summary": {
            "outcome": "landed",
            "touchdown": {
                "v_vertical_mps": vv,
                "v_horizontal_mps": vh,
                "tilt_deg": tilt,
                "rate_dps": 0.1,
                "miss_m": miss,
                "r_BL_L_m": [miss, 0.0, 0.0],
                "within_criteria": True,
            },
        },
    }


def test_campaign_summary_and_terminal_report_the_hard_tail():
    from atlas_sim.montecarlo.cli import _fmt_summary
    import pandas as pd

    # GIVEN touchdowns whose signed p95 (-0.99) is the softest landing and whose hard one is -1.13
    rows = [_row(k, vv, 0.02 * k, -0.3 * k, 2.0 * k) for k, vv in enumerate([-0.98, -0.99, -1.0, -1.13])]
    df = pd.DataFrame([table.table_row(r) for r in rows])
    s = table.campaign_summary(df, wall_s=4.0, workers=1)
    tail = s["touchdown_tail"]
    assert tail["v_vertical_mps"]["max"] == 1.13
    assert tail["v_vertical_mps"]["p99"] == pytest.approx(percentile_by_hand([0.98, 0.99, 1.0, 1.13], 99))
    assert tail["tilt_deg"]["max"] == pytest.approx(0.9)  # |tilt|, whatever its sign
    assert tail["miss_m"]["max"] == 6.0 and tail["v_horizontal_mps"]["max"] == pytest.approx(0.06)
    json.dumps(s, default=str)
    s.update({"campaign": "c", "outcomes": {"landed": 4}})
    text = _fmt_summary(s)
    line = next(ln for ln in text.splitlines() if "|v_vertical| [m/s]" in ln)
    assert line.split()[-1] == "1.13" and "-0.99" not in text
    assert "p95 / p99 / max" in text and "over 4 runs" in text


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    from atlas_sim.linear.linearize import gnc_params
    from atlas_sim.run.scenario import load

    base = tmp_path_factory.mktemp("agree")
    kd = gnc_params(load(TERMINAL)).control.terminal.vertical.kd  # the scenario's own gain: the same runs
    mc = atlas(
        "mc",
        CAMPAIGN,
        "--runs",
        str(RUNS),
        "--workers",
        "0",  # in the command's process: the statistics are the point here, Dask is tested in test_mc
        "--quiet",
        "--keep-bags",
        "0,1,2",
        "--out",
        str(base / "mc"),
        timeout=900,
    )
    tune = atlas(
        "tune",
        TERMINAL,
        "--loop",
        "vertical",
        "--param",
        PARAM,
        "--values",
        str(kd),
        "--runs",
        str(RUNS),
        "--workers",
        "0",
        "--at",
        "terminal",
        "--campaign",
        CAMPAIGN,
        "--out",
        str(base / "tune"),
        timeout=900,
    )
    metrics = []
    for k in range(RUNS):  # each bag alone, so analyze rebuilds the figures from the bag itself
        bag = base / f"bag_{k}"
        shutil.copytree(base / "mc" / "runs" / f"run_{k:05d}" / "bag", bag)
        r = atlas("analyze", str(bag), "--out", str(base / f"analysis_{k}"), "--no-plots", timeout=600)
        assert r.returncode == 0, r.stderr
        metrics.append(json.loads((base / f"analysis_{k}" / "metrics.json").read_text()))
    return mc, tune, metrics, base


@pytest.mark.slow
def test_mc_tune_and_analyze_agree_on_the_same_runs(campaign):
    mc, tune, metrics, base = campaign
    assert mc.returncode == 0, mc.stderr
    assert tune.returncode == 0, tune.stdout + tune.stderr
    mc_tail = json.loads((base / "mc" / "summary.json").read_text())["touchdown_tail"]
    (row,) = json.loads((base / "tune" / "tune.json").read_text())["rows"]
    assert row["runs"] == RUNS and row["touchdown_tail"] == mc_tail
    # THEN analyze's per-run figures (from the bags) give the same tail, computed here by hand
    for key in table.TAIL_KEYS:
        per_run = [abs(m["summary"]["touchdown"][key]) for m in metrics]
        assert mc_tail[key]["n"] == RUNS
        assert mc_tail[key]["max"] == pytest.approx(max(per_run), rel=1e-12), key
        assert mc_tail[key]["p95"] == pytest.approx(percentile_by_hand(per_run, 95), rel=1e-12), key
        assert mc_tail[key]["p99"] == pytest.approx(percentile_by_hand(per_run, 99), rel=1e-12), key
    # AND the terminal of mc and tune's table print those same figures
    for key, label in table.TAIL_KEYS.items():
        cell = table.format_tail(mc_tail[key])
        assert any(label in ln and ln.rstrip().endswith(cell) for ln in mc.stdout.splitlines()), (label, mc.stdout)
        assert cell in tune.stdout
    for r in (mc, tune):
        assert "Warning" not in r.stderr, r.stderr


@pytest.mark.slow
def test_tune_ends_with_one_table(campaign):
    _mc, tune, _metrics, _base = campaign
    lines = tune.stdout.strip().splitlines()
    assert lines[0].startswith("tune vertical: ") and "3 Monte Carlo runs per value" in lines[0]
    assert "atlas mc" not in tune.stdout  # no campaign summary per value
    assert lines[-2].startswith("values meeting the requirements")
    assert lines[-1].startswith("tune.json and tune.png in")
    assert np.isfinite(json.loads((_base / "tune" / "tune.json").read_text())["rows"][0]["wall_per_run_s"])
