"""The optional vision role ``vis`` (atlas_core.interfaces) and the candidate vision node of examples/vision_node.

Truths: the links of the four required roles rebuilt from the standard interface by the rule
that held before the optional role (every shipped scenario flies the same links); the schedule's
definition (a vis step at t is due the telemetry of the GNC's instants before t); craters
rendered at known places (the detector finds them where the pinhole puts them); a known image
offset among clutter; the truth of a run (the true centres of the run's catalogue craters seen
from the truth pose), the GNC's own gate counts, SEN's crater model on the same descent, and the
bytes of a rerun and of a distributed run.
"""

from __future__ import annotations

import ast
import copy
import glob
import math
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from atlas_core.config import ConfigError
from atlas_core.interfaces import STANDARD_LINKS, T_CRATER_IMAGE, T_CRATER_INFO, T_CRATERS, T_TEL
from atlas_sim.modes.composed import run_composed
from atlas_sim.run.runtime import build_module, make_context
from atlas_sim.run.scenario import load, parse, read_yaml_mapping
from atlas_sim.run.schedule import Plan
from atlas_io.msgutil import stamp_ns
from tests.helpers import ROOT, atlas, read_topics, readme_mismatches, summary

SCENARIO = os.path.join(ROOT, "scenarios", "vision_candidate.yaml")
EXAMPLE = os.path.join(ROOT, "examples", "vision_node")
NODE = os.path.join(EXAMPLE, "vision_node.py")
SHIPPED = sorted(
    p
    for p in glob.glob(os.path.join(ROOT, "scenarios", "**", "*.yaml"), recursive=True)
    + glob.glob(os.path.join(ROOT, "tests", "scenarios", "*.yaml"))
    if p != SCENARIO
)


def vision_node():
    """The example's module (its pure parts: geometry, detector, matcher, core)."""
    sys.path.insert(0, EXAMPLE)
    try:
        import vision_node as vn
    finally:
        sys.path.pop(0)
    return vn


def vision_raw():
    return copy.deepcopy(dict(read_yaml_mapping(SCENARIO)))


# ------------------------------------------------------------------------ the optional role
@pytest.mark.parametrize("path", SHIPPED, ids=[os.path.relpath(p, ROOT) for p in SHIPPED])
def test_without_a_vis_module_every_link_is_the_four_roles_one(path):
    # GIVEN a shipped scenario (no vis module) WHEN it is loaded THEN each enabled link has the
    # producer and consumers of the standard interface's four roles, as before the optional role
    scen = load(path)
    by_role = {m.role: m for m in scen.modules}
    assert "vis" not in by_role and [m.role for m in scen.modules] == ["dke", "sen", "gnc", "act"]
    links_raw = scen.raw.get("links") or {}
    want = []
    for spec in STANDARD_LINKS:
        on = (links_raw.get(spec.topic) or {}).get("enabled")
        if on is None:
            flag = by_role[spec.producer].params
            for key in spec.enabled_by.split(".") if spec.enabled_by else ():
                flag = flag.get(key, {}) if isinstance(flag, dict) else {}
            on = spec.enabled or flag is True
        if on:
            want.append((spec.topic, by_role[spec.producer].name, tuple(by_role[r].name for r in spec.consumers)))
    assert [(ln.topic, ln.producer, ln.consumers) for ln in scen.links] == want
    plan = Plan(scen)
    assert sorted(plan.order, key=plan.order.get) == ["dke", "sen", "gnc", "act"]


def test_a_vis_module_produces_the_craters_in_sens_place():
    scen = load(SCENARIO)
    plan = Plan(scen)
    spec = {s.topic: s for s in STANDARD_LINKS}[T_CRATERS]
    craters = plan.links[T_CRATERS]
    assert (craters.producer, craters.consumers) == ("vis", ("gnc",))
    assert (craters.period_ns, craters.latency_ns) == (round(spec.period_s * 1e9), round(spec.latency_s * 1e9))
    assert sorted(plan.order, key=plan.order.get) == ["dke", "sen", "vis", "gnc", "act"]
    assert plan.outputs["vis"] == (T_CRATERS,)
    assert plan.inputs["vis"] == (T_CRATER_IMAGE, T_CRATER_INFO, T_TEL)
    assert T_CRATERS not in plan.outputs["sen"] and T_CRATER_IMAGE in plan.outputs["sen"]
    # SEN does not fly its crater model (its context lacks the topic), but takes the images
    assert T_CRATERS not in make_context(scen, plan, "sen").output_period_ns
    sen = build_module(scen, plan, "sen")
    assert sen.absnav is None and sen.crater_camera is not None


def test_a_vis_step_is_due_the_telemetry_of_the_gnc_steps_before_it():
    # GNC runs after VIS in the instant: at a vis step t (latency 0) the telemetry due is that of
    # every GNC instant before t, never the one of t itself
    scen = load(SCENARIO)
    plan = Plan(scen)
    gnc = plan.modules["gnc"]
    for t in range(0, 20 * 1_000_000_000 + 1, 1_000_000_000):
        step = next(s for s in plan.instant(t) if s.module == "vis")
        before = sum(1 for k in range(t // gnc.period_ns + 1) if k * gnc.period_ns < t)
        assert dict(step.input_counts) == {T_CRATER_IMAGE: t // 10**9 + 1, T_CRATER_INFO: t // 10**9 + 1, T_TEL: before}
        assert step.due_outputs == frozenset({T_CRATERS})


def _drop_render(raw):
    raw["modules"]["sen"]["params"]["camera"]["render"] = False


def _second_vis(raw):
    raw["modules"]["vis2"] = dict(raw["modules"]["vis"])


def _no_command(raw):
    del raw["modules"]["vis"]["command"]


def _link_off(topic):
    def change(raw):
        raw.setdefault("links", {})[topic] = {"enabled": False}

    return change


@pytest.mark.parametrize(
    "change, text",
    [
        (_second_vis, "modules: more than one module has the role 'vis' (vis, vis2)"),
        (_no_command, "modules.vis: atlas has no implementation of the role 'vis': give a command:"),
        (_drop_render, f"modules.vis: the vis module consumes {T_CRATER_IMAGE}, which this scenario does not fly "),
        (_link_off(T_CRATER_INFO), f"({'links.' + T_CRATER_INFO}.enabled is false)"),
        (_link_off(T_CRATERS), f"modules.vis: the vis module produces {T_CRATERS}, which this scenario does not fly"),
    ],
    ids=["two vis", "no command or class", "no images", "no camera_info", "no craters"],
)
def test_a_vis_module_that_cannot_fly_is_refused_in_one_line(change, text):
    raw = vision_raw()
    change(raw)
    with pytest.raises(ConfigError) as exc:
        parse(raw, SCENARIO)
    assert text in str(exc.value) and "\n" not in str(exc.value)
    if change is _drop_render:
        assert "set modules.sen.params.camera.render: true" in str(exc.value)


def test_a_vis_module_with_a_class_flies_in_process(tmp_path):
    # GIVEN the other way to fill the role, a module class of the scenario's (a toy that finds no
    # crater) WHEN it flies composed for 2 s THEN its fixes reach the bag and the GNC, and each of
    # its steps had the image of its instant and the telemetry of the GNC's steps before it
    raw = vision_raw()
    raw["modules"]["vis"] = {"role": "vis", "period_s": 1.0, "class": "tests.toy_modules:ToyVis"}
    raw["t_max_s"] = 2.0
    scen = parse(raw, SCENARIO)
    seen = []

    def monitor(rec):
        if rec.name == "vis":
            seen.append((rec.t_ns, [stamp_ns(m.header) for m in rec.inbox[T_TEL]], len(rec.inbox[T_CRATER_IMAGE])))

    s = run_composed(scen, str(tmp_path / "run"), monitor=monitor)
    assert s["outcome"] == "timeout" and s["messages"][T_CRATERS] == 3
    assert seen == [
        (0, [], 1),
        (10**9, [k * 125_000_000 for k in range(8)], 1),
        (2 * 10**9, [k * 125_000_000 for k in range(8, 16)], 1),
    ]
    got = read_topics(tmp_path / "run" / "bag", [T_CRATERS])[T_CRATERS]
    assert [t for t, _m in got] == [0, 10**9, 2 * 10**9] and not any(m.valid for _t, m in got)


def test_plan_prints_the_vis_node_interface_and_the_optional_role():
    r = atlas("run", SCENARIO, "--plan", timeout=120)
    assert r.returncode == 0, r.stderr
    vis = r.stdout.split("  vis (role vis)")[1].split("  gnc (role gnc)")[0]
    assert "publishes     /atlas/sen/craters" in vis and "expect 2 subscribers (gnc, recorder)" in vis
    for tp in (T_CRATER_IMAGE, T_CRATER_INFO, T_TEL):
        assert f"subscribes to {tp}" in vis
    sen = r.stdout.split("  sen (role sen)")[1].split("  vis (role vis)")[0]
    assert T_CRATERS not in sen
    assert "vis: module vis; produces /atlas/sen/craters in place of sen" in r.stdout
    assert "vis -> gnc" in r.stdout.split("links:")[1]


def test_vehicle_data_gives_the_sun_and_the_vis_interface():
    from atlas_core.frames import C_ML
    from atlas_sim.run import icd

    scen = load(SCENARIO)
    data = icd.vehicle_data(scen)
    cam = data["sensors"]["camera"]
    s = np.array(cam["sun_dir_M"])
    east, north, up = C_ML(scen.site["lat_deg"], scen.site["lon_deg"]).T
    assert np.linalg.norm(s) == pytest.approx(1.0, abs=1e-12)
    assert math.degrees(math.asin(s @ up)) == pytest.approx(cam["sun_elevation_deg"], abs=1e-9)
    assert math.degrees(math.atan2(s @ east, s @ north)) % 360.0 == pytest.approx(cam["sun_azimuth_deg"], abs=1e-9)
    vis = data["interface"]["vis"]
    assert vis["role"] == "vis" and [o["topic"] for o in vis["outputs"]] == [T_CRATERS]
    assert [i["topic"] for i in vis["inputs"]] == [T_CRATER_IMAGE, T_CRATER_INFO, T_TEL]
    assert T_CRATERS not in [o["topic"] for o in data["interface"]["sen"]["outputs"]]


def test_the_nodes_map_is_the_catalogue_sen_flies():
    # GIVEN the nominal scenario (SEN's crater model on) WHEN the catalogue of run_catalogue (what the
    # node builds from the vehicle data) and SEN's own answer the same query THEN the same craters
    from atlas_sen.crater_catalogue import run_catalogue
    from atlas_sim.run import icd

    scen = load(os.path.join(ROOT, "scenarios", "nominal.yaml"))
    sen = build_module(scen, Plan(scen), "sen")
    data = icd.vehicle_data(scen)
    site = data["site"]
    mine = run_catalogue(
        data["sensors"]["absnav"]["catalogue"], scen.seed, "sen", site["lat_deg"], site["lon_deg"], site["height_m"]
    )
    up = np.array([math.cos(math.radians(-20.0)), math.sin(math.radians(-20.0)), 0.0])
    for a, b in zip(sen.absnav.cat.query(up, 0.01, 200.0, 20000.0), mine.query(up, 0.01, 200.0, 20000.0)):
        assert a.shape[0] > 50 and np.array_equal(a, b)


def test_the_node_imports_of_atlas_only_the_crater_map():
    tree = ast.parse(Path(NODE).read_text())
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module)
    allowed = {"rclpy", "rclpy.qos", "rclpy.duration", "atlas_msgs.msg", "sensor_msgs.msg", "builtin_interfaces.msg"}
    allowed |= {"numpy", "cv2", "ament_index_python.packages", "__future__", "atlas_sen.crater_catalogue"}
    assert mods - allowed <= set(sys.stdlib_module_names), mods - allowed - set(sys.stdlib_module_names)


# ------------------------------------------------------------------------ detector and matcher
@pytest.mark.parametrize("sun_elevation_deg", [10.0, 25.0])
def test_the_detector_finds_rendered_craters_where_the_pinhole_puts_them(sun_elevation_deg):
    # GIVEN 12 craters (320 m to 2.2 km) rendered at known places by atlas_sen's renderer, seen at
    # nadir from 30 km (42.7 m/px, relief noise on), the Sun in the west
    from atlas_core.frames import R_MOON_MEAN_M as R
    from atlas_sen.params import CameraRenderParams
    from atlas_sen.render.camera import CameraRenderer, sun_direction_M

    vn = vision_node()
    lat, lon, h, N, fov = 0.0, -15.0, 30000.0, 512, 40.0
    from atlas_core.frames import C_ML

    east, north, up = C_ML(lat, lon).T
    r_C, C_MC = (R + h) * up, np.column_stack([east, -north, -up])
    rng = np.random.default_rng(3)
    xy = np.array([(x, y) for x in (-7000.0, -2300.0, 2300.0, 7000.0) for y in (-6000.0, 0.0, 6000.0)])
    xy += rng.uniform(-800.0, 800.0, xy.shape)
    D = np.exp(rng.uniform(math.log(320.0), math.log(2200.0), len(xy)))
    pts = R * up + xy[:, :1] * east + xy[:, 1:] * north
    r_M = R * pts / np.linalg.norm(pts, axis=1)[:, None]
    p = CameraRenderParams(resolution_px=N)
    sun = sun_direction_M(lat, lon, sun_elevation_deg, 270.0)
    img = CameraRenderer(p, fov, R, 1, craters=(r_M, D)).render(r_C, C_MC, sun)
    f = 0.5 * N / math.tan(math.radians(0.5 * fov))
    K = np.array([[f, 0.0, 0.5 * N - 0.5], [0.0, f, 0.5 * N - 0.5], [0.0, 0.0, 1.0]])
    # WHEN the node's detector looks at the image
    det, d_det = vn.detect(img, K, C_MC.T @ sun)
    # THEN each crater is found within 0.6 px (plus 2 % of its diameter) of its pinhole centre, and
    # its diameter within 25 % (0.1-0.7 px and +1 to +19 % measured, 8 to 43 px across)
    q = (r_M - r_C) @ C_MC
    truth = np.column_stack([f * q[:, 0] / q[:, 2], f * q[:, 1] / q[:, 2]]) + 0.5 * N - 0.5
    d_true = D * f / np.linalg.norm(r_M - r_C, axis=1)
    for uv, d in zip(truth, d_true):
        k = int(np.argmin(np.linalg.norm(det - uv, axis=1)))
        assert np.linalg.norm(det[k] - uv) < 0.6 + 0.02 * d, (uv, d, det[k])
        assert abs(d_det[k] / d - 1.0) < 0.25, (d, d_det[k])
    assert len(det) <= len(D) + 2  # the relief makes next to no false craters


def test_the_offset_vote_recovers_a_shift_among_clutter():
    # GIVEN 40 predictions, 30 of them detected 13.4 px away (0.3 px noise), and 20 clutter
    # detections WHEN the vote runs THEN the shift and 30 supporters come out, and the matches are those
    vn = vision_node()
    rng = np.random.default_rng(7)
    pred = rng.uniform(20.0, 490.0, (40, 2))
    d_pred = rng.uniform(5.0, 30.0, 40)
    shift = np.array([9.0, -10.0])
    det = np.vstack([pred[:30] + shift + 0.3 * rng.standard_normal((30, 2)), rng.uniform(20.0, 490.0, (20, 2))])
    d_det = np.concatenate([d_pred[:30] * rng.uniform(0.9, 1.1, 30), rng.uniform(5.0, 30.0, 20)])
    off, support = vn.best_offset(det, d_det, pred, d_pred, 30.0)
    assert support >= 30 and np.linalg.norm(off - shift) < 0.2
    pairs = vn.match(det, pred + off, vn.MATCH_GATE_PX)
    assert {(i, j) for i, j in pairs} >= {(i, i) for i in range(30)} and len(pairs) <= 32


# ------------------------------------------------------------------------ the example flown
def flown(out, *args):
    r = atlas("run", SCENARIO, "--out", str(out), "--quiet", *args, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return summary(out)


@pytest.fixture(scope="module")
def hybrid_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("vision") / "hybrid"
    return flown(out, "--mode", "composed"), out


@pytest.fixture(scope="module")
def sen_model_run(tmp_path_factory):
    """The same descent with SEN's crater model (no vis module, no images): the reference."""
    raw = vision_raw()
    del raw["modules"]["vis"]
    _drop_render(raw)
    out = tmp_path_factory.mktemp("vision") / "sen_model"
    return run_composed(parse(raw, SCENARIO), str(out)), out


def node_stats(out):
    """The vision node's counts of the run (its log's last line)."""
    text = (Path(out) / "logs" / "vis.log").read_text()
    m = re.search(
        r"vision_node: (\d+) images, (\d+) valid; detected (\d+), predicted (\d+), matched (\d+), published (\d+)", text
    )
    assert m, text[-2000:]
    return dict(zip(("images", "valid", "detected", "predicted", "matched", "published"), map(int, m.groups())))


def crater_counts(bag):
    """(accepted, rejected) of the GNC's crater gate at the end of a run (its last telemetry)."""
    tel = read_topics(bag, ["/atlas/gnc/telemetry"])["/atlas/gnc/telemetry"][-1][1]
    i = list(tel.sensor_names).index("craters")
    return int(tel.accepted[i]), int(tel.rejected[i])


def bearing_errors(out):
    """Angle [rad] between each published line of sight and the true one (the true centre of the
    matched catalogue crater from the truth pose of its image), and its sigma_rad."""
    import json

    from atlas_sen.crater_catalogue import run_catalogue

    vn = vision_node()
    data = json.loads((Path(out) / "vehicle_data.json").read_text())
    site, omega = data["site"], data["moon"]["omega_radps"]
    cat = run_catalogue(data["sensors"]["absnav"]["catalogue"], 1, "sen", site["lat_deg"], site["lon_deg"], 0.0)
    got = read_topics(Path(out) / "bag", [T_CRATERS, "/atlas/dke/truth"])
    truth = dict(got["/atlas/dke/truth"])
    err, sig = [], []
    for t, m in got[T_CRATERS]:
        tr = truth[t]
        C_IB, C = vn.dcm(tr.q_ib), vn.C_MI(omega, t * 1e-9)
        r_C = C @ (np.asarray(tr.r_bi_i_m) + C_IB @ np.asarray(m.r_cb_b_m))
        C_MC = C @ C_IB @ vn.dcm(m.q_bc)
        cat.query(r_C / np.linalg.norm(r_C), 0.02, 100.0, 20000.0)  # draws the tiles around the view
        pool_cat, pool_r = cat.pool_cat[: cat.n_pool], cat.pool_r[: cat.n_pool]
        for los, r_cat, s in zip(np.reshape(m.los_c, (-1, 3)), np.reshape(m.r_crater_m_m, (-1, 3)), m.sigma_rad):
            k = int(np.argmin(np.linalg.norm(pool_cat - r_cat, axis=1)))
            assert np.linalg.norm(pool_cat[k] - r_cat) < 1e-6  # a crater of the map
            q = (pool_r[k] - r_C) @ C_MC
            err.append(math.acos(min(1.0, float(los @ q) / float(np.linalg.norm(q)))))
            sig.append(s)
    return np.array(err), np.array(sig)


@pytest.mark.slow
def test_the_vision_node_flies_hybrid_and_feeds_the_gnc(hybrid_run):
    s, out = hybrid_run
    assert s["mode"] == "hybrid" and s["outcome"] == "timeout" and s["t_end_s"] == pytest.approx(100.0)
    assert s["nodes"] == ["vis"]
    craters = read_topics(out / "bag", [T_CRATERS])[T_CRATERS]
    st = node_stats(out)
    # every crater message of the bag is the node's: one per image, its counts
    assert len(craters) == s["messages"][T_CRATERS] == st["images"] == 101
    assert sum(m.valid for _, m in craters) == st["valid"] and sum(m.n for _, m in craters) == st["published"]
    # the GNC judges every crater delivered by the end (latency 0.25 s) and accepts nearly all
    acc, rej = crater_counts(out / "bag")
    delivered = sum(m.n for t, m in craters if t <= 100e9 - 0.25e9)
    assert acc + rej == delivered and acc >= 0.95 * delivered


@pytest.mark.slow
def test_the_bearings_against_the_truth(hybrid_run):
    _s, out = hybrid_run
    err, sig = bearing_errors(out)
    f_px = 256.0 / math.tan(math.radians(20.0))
    assert np.median(err) * f_px < 0.6 and np.percentile(err, 95) * f_px < 2.0 and err.max() * f_px < 4.0
    chi2 = float(np.mean((err / sig) ** 2)) / 2.0  # 2 degrees of freedom per bearing
    assert 0.4 < chi2 < 1.5


@pytest.mark.slow
def test_navigation_with_the_node_is_as_good_as_with_sens_crater_model(hybrid_run, sen_model_run):
    (s, _out), (ref, _ref_out) = hybrid_run, sen_model_run
    assert s["nav_error"]["position_m"] < 1.3 * ref["nav_error"]["position_m"]
    assert s["nav_error"]["velocity_mps"] < 1.3 * ref["nav_error"]["velocity_mps"]


@pytest.mark.slow
def test_readme_figures_are_the_runs(hybrid_run, sen_model_run):
    (s, out), (ref, ref_out) = hybrid_run, sen_model_run
    st = node_stats(out)
    err, _sig = bearing_errors(out)
    f_px = 256.0 / math.tan(math.radians(20.0))
    acc, rej = crater_counts(out / "bag")
    ref_acc, ref_rej = crater_counts(ref_out / "bag")
    measured = {
        "images": st["images"],
        "valid": st["valid"],
        "detected": st["detected"] / st["images"],
        "predicted": st["predicted"] / st["images"],
        "matched": st["matched"] / st["images"],
        "published": st["published"] / st["valid"],
        "median": float(np.median(err)) * f_px,
        "p95": float(np.percentile(err, 95)) * f_px,
        "accepted": acc,
        "rejected": rej,
        "position": s["nav_error"]["position_m"],
        "velocity": s["nav_error"]["velocity_mps"],
        "ref position": ref["nav_error"]["position_m"],
        "ref velocity": ref["nav_error"]["velocity_mps"],
        "ref accepted": ref_acc,
        "ref rejected": ref_rej,
    }
    pattern = (
        r"(\d+) images, (\d+) valid fixes; per image (\S+) craters detected, (\S+) map craters in view, (\S+) "
        r"matched, (\S+) published \(max_craters\); bearing error against the truth median (\S+) px, 95 % below "
        r"(\S+) px; the GNC accepted (\d+) and rejected (\d+) of them; nav error at 100 s (\S+) m, (\S+) m/s "
        r"\(SEN's crater model on the same descent: (\S+) m, (\S+) m/s, (\d+) accepted, (\d+) rejected\)"
    )
    assert not readme_mismatches(os.path.join(EXAMPLE, "README.md"), pattern, measured)


@pytest.mark.slow
def test_the_bag_is_the_same_distributed(hybrid_run, tmp_path):
    # two independent runs of the node, hybrid and distributed: the same bag (and so the same on a rerun)
    from tests.test_protocol_hybrid import bag_messages

    s, out = hybrid_run
    dist = flown(tmp_path / "distributed", "--mode", "distributed")
    assert dist["mode"] == "distributed" and s["mode"] == "hybrid"
    assert s["digest"] == dist["digest"]
    first, other = bag_messages(out / "bag"), bag_messages(tmp_path / "distributed" / "bag")
    assert first[T_CRATERS] == other[T_CRATERS] and first == other
