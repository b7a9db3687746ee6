"""./atlas analyze: metrics.json, PNG plots and report.html, on a closed-loop run and on a
bag without GNC telemetry; and the pure figure functions against independent truth."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from atlas_sim.analysis import metrics as M
from atlas_core.frames import qmul, quat_from_rotvec, rotvec_from_quat
from tests.helpers import FALLING, ROOT, atlas

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
PLOTS = ("trajectory", "velocities", "attitude", "actuators", "nav_error", "slosh", "mass")


@pytest.fixture(scope="module")
def terminal_run(tmp_path_factory):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    d = str(tmp_path_factory.mktemp("terminal"))
    run_composed(load(TERMINAL), d)
    return d


@pytest.fixture(scope="module")
def falling_run(tmp_path_factory):
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    d = str(tmp_path_factory.mktemp("falling"))
    run_composed(load(FALLING), d)
    return d


def test_analyze_closed_loop_run(terminal_run, tmp_path):
    from atlas_sim.analysis.cli import analyze_bag

    out = str(tmp_path / "an")
    analyze_bag(os.path.join(terminal_run, "bag"), out)
    with open(os.path.join(out, "metrics.json")) as fh:
        m = json.load(fh)
    for key in (
        "summary",
        "phases",
        "nav_error",
        "propellant_per_phase_kg",
        "slosh",
        "tilt",
        "divert",
        "compute_time_per_step",
        "plots",
    ):
        assert m.get(key) is not None, key
    s = json.load(open(os.path.join(terminal_run, "summary.json")))
    assert m["summary"]["outcome"] == s["outcome"] and m["summary"]["digest"] == s["digest"]
    # phases from the telemetry; nav error per phase with its 3-sigma check
    names = [p["name"] for p in m["phases"]]
    assert "approach" in names and "terminal" in names
    for ph in ["all"] + names[:-1]:
        assert m["nav_error"][ph]["position_m"]["n"] > 0
    assert 0.0 <= m["nav_error"]["all"]["position_m"]["inside_3sigma_frac"] <= 1.0
    # the end-of-run nav error in L equals the summary's (same stamps, same frame)
    assert m["nav_error"]["all"]["position_l_m"]["final"] == pytest.approx(s["nav_error"]["position_m"], rel=1e-9)
    # propellant per phase adds up to the run's total
    total = sum(v["total_kg"] for v in m["propellant_per_phase_kg"].values())
    assert total == pytest.approx(s["propellant_used_kg"], rel=1e-6)
    assert set(m["compute_time_per_step"]) == {"dke", "sen", "gnc", "act"}
    assert m["tilt"]["final_deg"] == pytest.approx(s["touchdown"]["tilt_deg"], abs=0.5)
    html = open(os.path.join(out, "report.html")).read()
    for name in PLOTS:
        png = os.path.join(out, f"{name}.png")
        assert os.path.getsize(png) > 1000, name
        assert f"{name}.png" in html


def test_filter_health_of_analyze_is_the_run_summarys(terminal_run, tmp_path):
    # GIVEN a closed-loop run WHEN analysed THEN metrics.json's filter health equals the one
    # summary.json got at the end of the run (one function, from the recorder's bytes there)
    from atlas_sim.analysis.cli import analyze_bag

    analyze_bag(os.path.join(terminal_run, "bag"), str(tmp_path / "an"), plots=False)
    m = json.load(open(tmp_path / "an" / "metrics.json"))
    s = json.load(open(os.path.join(terminal_run, "summary.json")))
    assert m["filter_health"] == s["filter_health"]
    assert set(s["filter_health"]["sensors"]) >= {"star_tracker", "radar_altimeter", "doppler"}
    ins = s["filter_health"]["inside_3sigma"]
    assert ins["samples"] > 100 and all(0.0 <= ins[k] <= 1.0 for k in ("position", "velocity", "attitude"))
    assert ins["position"] == m["nav_error"]["all"]["position_m"]["inside_3sigma_frac"]


def test_filter_health_counts_unnamed_sensors_and_sensors_without_updates():
    h = M.filter_health(None, ["a"], [3, 0], [1, 0])
    assert h["sensors"] == {
        "a": {"accepted": 3, "rejected": 1, "rejected_frac": 0.25},
        "sensor1": {"accepted": 0, "rejected": 0, "rejected_frac": None},
    }
    assert h["inside_3sigma"] == {"position": None, "velocity": None, "attitude": None, "samples": 0}


def test_compute_time_statistics_name_the_outliers():
    from atlas_sim.analysis.report import render_report

    # GIVEN 100 steps of 1 ms, but the first at 0 s takes 500 ms and one at 2.5 s 40 ms
    c = [1e6] * 100
    c[0], c[20] = 500e6, 40e6
    st = M.compute_stats({"gnc": {"t_ns": [i * 125_000_000 for i in range(100)], "compute_ns": c}})["gnc"]
    # THEN the median and p95 are the typical step, the mean is above p95, and both outliers are named
    assert st["p50_ms"] == 1.0 and st["p95_ms"] == pytest.approx(1.0) and st["max_ms"] == 500.0
    assert st["mean_ms"] == pytest.approx(638 / 100) and st["mean_ms"] > st["p95_ms"]
    o = st["outliers"]
    assert o["count"] == 2 and o["largest"] == [{"t_s": 0.0, "ms": 500.0}, {"t_s": 2.5, "ms": 40.0}]
    assert o["mean_without_ms"] == 1.0 and o["share_of_total"] == pytest.approx(540 / 638)
    html = render_report({"compute_time_per_step": {"gnc": st}}, {}, "t")
    for text in (
        "<th>median</th>",
        "<th>p95</th>",
        "<th>max</th>",
        "<th>mean</th>",
        "t = 0.000 s: 500.000",
        "t = 2.500 s: 40.000",
        "above its p95",
        "pull",
    ):
        assert text in html, text


def test_analyze_bag_without_gnc_telemetry(falling_run, tmp_path):
    # GIVEN the falling toy scenario: truth but no GNC or ACT telemetry, no slosh or attitude data
    out = tmp_path / "an"
    r = atlas("analyze", os.path.join(falling_run, "bag"), "--out", str(out), timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["nav_error"] is None and m["phases"] == []
    assert m["summary"]["outcome"] in ("landed", "crashed")
    assert "/atlas/gnc/telemetry" not in m["topics_present"]
    assert "trajectory" in m["plots"] and "nav_error" not in m["plots"]
    html = (out / "report.html").read_text()
    for fname in m["plots"].values():
        assert (out / fname).stat().st_size > 1000 and fname in html


def test_analyze_without_run_directory_files(falling_run, tmp_path):
    # a bare bag (no summary.json / timing.json beside it): figures are rebuilt from the bag
    import shutil
    from atlas_sim.analysis.cli import analyze_bag

    bag = tmp_path / "copy" / "bag"
    shutil.copytree(os.path.join(falling_run, "bag"), bag)
    m = analyze_bag(str(bag), str(tmp_path / "an"))
    assert m["compute_time_per_step"] is None
    assert m["summary"]["scenario"] == "falling" and m["summary"]["outcome"] in ("landed", "crashed")


def test_missing_bag_is_refused(tmp_path):
    r = atlas("analyze", str(tmp_path / "nothing"), timeout=60)
    assert r.returncode == 2 and "no rosbag2 bag" in r.stderr


# ------------------------------------------------------------------ pure figures
def test_vectorised_rotvec_and_products_match_frames():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3))
    q = np.array([quat_from_rotvec(x) for x in v])
    p = np.array([quat_from_rotvec(x) for x in rng.normal(size=(50, 3))])
    np.testing.assert_allclose(M.qmul_n(q, p), [qmul(a, b) for a, b in zip(q, p)], atol=1e-12)
    np.testing.assert_allclose(M.rotvec_n(q), [rotvec_from_quat(x) for x in q], atol=1e-9)


def test_tilt_of_known_attitudes():
    up = [1.0, 0.0, 0.0, 0.0]  # x_B = x_L (horizontal): 90 deg
    pitched = quat_from_rotvec(np.array([0.0, -math.pi / 2, 0.0]))  # x_B -> +z_L: 0 deg
    np.testing.assert_allclose(M.tilt_deg(np.array([up, pitched])), [90.0, 0.0], atol=1e-9)


def test_phase_segments_and_propellant_per_phase():
    t = np.arange(6, dtype=np.int64) * 1_000_000_000
    names = np.array(["a", "a", "b", "b", "b", "c"], dtype=object)
    seg = M.phase_segments(t, names)
    assert seg == [("a", 0, 2e9), ("b", 2e9, 5e9), ("c", 5e9, 5e9)]
    truth = {"t_ns": t, "propellant_kg": np.array([[10.0 - k, 5.0 - 0.5 * k] for k in range(6)])}
    pp = M.propellant_per_phase(truth, seg)
    assert pp["a"]["main_kg"] == 2.0 and pp["a"]["rcs_kg"] == 1.0 and pp["b"]["total_kg"] == 4.5
    assert sum(v["total_kg"] for v in pp.values()) == pytest.approx(7.5)


def test_nav_errors_at_equal_stamps():
    t = np.array([0, 1, 2, 3], dtype=np.int64)
    truth = {
        "t_ns": t,
        "r_bi_i_m": np.zeros((4, 3)),
        "v_bi_i_mps": np.zeros((4, 3)),
        "q_ib": np.tile([1.0, 0, 0, 0], (4, 1)),
    }
    tel = {
        "t_ns": t[1:],
        "r_bi_i_est_m": np.ones((3, 3)),
        "v_bi_i_est_mps": np.zeros((3, 3)),
        "q_ib_est": np.tile([1.0, 0, 0, 0], (3, 1)),
        "cov_diag": np.full((3, 31), 4.0),
        "mode_name": np.array(["x", "x", "y"], dtype=object),
    }
    ne = M.nav_errors(truth, tel)
    np.testing.assert_array_equal(ne["t_ns"], [1, 2, 3])
    np.testing.assert_allclose(ne["dr_i_m"], 1.0)
    np.testing.assert_allclose(ne["sigma_r_m"], 2.0)
    st = M.nav_error_stats(ne)
    assert st["all"]["position_m"]["rms"] == pytest.approx(math.sqrt(3))
    assert st["x"]["position_m"]["n"] == 2 and st["all"]["position_m"]["inside_3sigma_frac"] == 1.0


def test_bulk_decoding_equals_per_message_parsing(terminal_run):
    # independent truth: rosbags' own deserializer, message by message
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    from atlas_io import cdrbulk
    from atlas_sim.analysis import bagread

    bag = os.path.join(terminal_run, "bag")
    with AnyReader([Path(bag)]) as reader:
        for conn in reader.connections:
            if conn.topic not in bagread.TOPIC_FIELDS:
                continue
            raws = [raw for _, _, raw in reader.messages(connections=[conn])]
            fields = bagread.TOPIC_FIELDS[conn.topic]
            bulk = cdrbulk.decode(reader.typestore, conn.msgtype, raws, fields)
            each = bagread._parse_each(reader, conn.msgtype, raws, fields)
            assert bulk is not None, conn.topic
            assert set(bulk) == set(each), conn.topic
            for f in each:
                a, b = bulk[f], each[f]
                if b.dtype == object:
                    assert (a == b).all(), (conn.topic, f)
                else:
                    np.testing.assert_array_equal(
                        np.asarray(a, float), np.asarray(b, float), err_msg=f"{conn.topic} {f}"
                    )
