"""Visualisation topics in every bag: types, frames, and contents against the data topics
(rotations checked with scipy's Rotation, an independent quaternion implementation)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atlas_io import viz as vizmsg
from atlas_sim.bag import viz

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    from rosbags.highlevel import AnyReader

    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    out = str(tmp_path_factory.mktemp("viz") / "run")
    scen = load(TERMINAL)
    run_composed(scen, out)
    msgs = {}
    with AnyReader([Path(out, "bag")]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for c, t, raw in r.messages():
            msgs.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    return {"types": types, "msgs": msgs, "scen": scen}


def _stamp(m):
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def test_every_viz_topic_recorded_with_its_standard_type(bag):
    for topic, typename in viz.VIZ_TOPICS.items():
        assert bag["types"].get(topic) == typename, topic
        assert bag["msgs"].get(topic), f"{topic}: no message"


def test_frames(bag):
    for topic in (viz.POSE_T, viz.POSE_E, viz.PATH_T, viz.PATH_E):
        assert {m.header.frame_id for _t, m in bag["msgs"][topic]} == {"site"}, topic
    for topic in (viz.MARK_T, viz.MARK_E):
        assert {mk.header.frame_id for _t, m in bag["msgs"][topic] for mk in m.markers} == {"site"}
    tfs = {(tf.header.frame_id, tf.child_frame_id) for _t, m in bag["msgs"][viz.TF] for tf in m.transforms}
    assert tfs == {("site", "lander"), ("site", "lander_estimate")}


def test_truth_pose_is_the_truth_state(bag):
    truth = {_stamp(m): m for _t, m in bag["msgs"]["/atlas/dke/truth"]}
    poses = bag["msgs"][viz.POSE_T]
    assert len(poses) >= len(truth) // 2 - 1  # every POSE_PERIOD_NS (truth at 8 Hz)
    for _t, ps in poses[::25]:
        tr = truth[_stamp(ps)]
        p, q = ps.pose.position, ps.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z], tr.r_bl_l_m)
        np.testing.assert_array_equal([q.w, q.x, q.y, q.z], tr.q_lb)


def test_engine_arrows_and_lander_body_follow_the_pose(bag):
    veh = bag["scen"].vehicle
    truth = {_stamp(m): m for _t, m in bag["msgs"]["/atlas/dke/truth"]}
    checked = 0
    for _t, ma in bag["msgs"][viz.MARK_T][::10]:
        tr = truth[_stamp(ma.markers[0])]
        rot = Rotation.from_quat(np.roll(tr.q_lb, -1))  # scipy: scalar last
        by_ns = {}
        for mk in ma.markers:
            by_ns.setdefault(mk.ns, []).append(mk)
        body = by_ns["lander"][0]
        np.testing.assert_allclose(
            [body.pose.position.x, body.pose.position.y, body.pose.position.z],
            tr.r_bl_l_m + rot.apply([1.5, 0.0, 0.0]),
            atol=1e-9,
        )
        for i, arrow in enumerate(by_ns.get("engine_thrust", [])):
            start = np.array([arrow.points[0].x, arrow.points[0].y, arrow.points[0].z])
            np.testing.assert_allclose(start, tr.r_bl_l_m + rot.apply(veh.engine_positions_B_m[i]), atol=1e-9)
            end = np.array([arrow.points[1].x, arrow.points[1].y, arrow.points[1].z])
            plume = (end - start) / np.linalg.norm(end - start)
            # the plume leaves opposite to the thrust force on the body
            np.testing.assert_allclose(plume, -rot.apply(veh.engine_direction_B), atol=1e-9)
            checked += 1
    assert checked > 0
    assert any(len(mk.points) > 0 for _t, m in bag["msgs"][viz.MARK_T] for mk in m.markers if mk.ns == "rcs_firings")


def test_navigation_error_is_estimate_minus_truth(bag):
    truth = {_stamp(m): m for _t, m in bag["msgs"]["/atlas/dke/truth"]}
    tel = {_stamp(m): m for _t, m in bag["msgs"]["/atlas/gnc/telemetry"]}
    errs = bag["msgs"][viz.NAV_P]
    sig = {_stamp(m): m for _t, m in bag["msgs"][viz.NAV_P3]}
    assert len(errs) > 10
    for _t, e in errs:
        t = _stamp(e)
        expect = np.asarray(tel[t].r_bi_i_est_m) - np.asarray(truth[t].r_bi_i_m)
        np.testing.assert_allclose([e.vector.x, e.vector.y, e.vector.z], expect, rtol=0, atol=1e-9)
        s = sig[t].vector
        np.testing.assert_allclose([s.x, s.y, s.z], 3.0 * np.sqrt(np.asarray(tel[t].cov_diag[:3])), rtol=1e-12)


def test_flown_path_ends_at_touchdown(bag):
    paths = bag["msgs"][viz.PATH_T]
    final = paths[-1][1]
    duration_s = (_stamp(bag["msgs"]["/atlas/dke/truth"][-1][1])) / 1e9
    assert abs(len(final.poses) - duration_s) <= 2  # a pose a second
    assert len(paths[0][1].poses) < len(final.poses)  # the path grows
    last = bag["msgs"]["/atlas/dke/truth"][-1][1]
    p = final.poses[-1].pose.position
    assert np.linalg.norm(np.array([p.x, p.y, p.z]) - last.r_bl_l_m) < 5.0


def test_events_in_the_log(bag):
    events = bag["msgs"]["/atlas/events"]
    logs = bag["msgs"][viz.ROSOUT]
    assert len(logs) == len(events)
    for (_t, ev), (_t2, lg) in zip(events, logs):
        assert lg.name == ev.source and lg.msg.startswith(ev.kind)
        detail = json.loads(ev.detail_json)
        if ev.kind == "mode":  # the mode entered, in words, not the raw JSON
            assert lg.msg.startswith(f"mode {detail['from']} -> {detail['to']}"), lg.msg
        assert "{" not in lg.msg, lg.msg


@pytest.mark.parametrize(
    "builder,typename",
    [
        (
            lambda: vizmsg.pose_stamped(1_500_000_001, "site", (1.0, -2.0, 3.5), (0.5, 0.5, -0.5, 0.5)),
            "geometry_msgs/msg/PoseStamped",
        ),
        (lambda: vizmsg.path(7, "site", []), "nav_msgs/msg/Path"),
        (
            lambda: vizmsg.path(7, "a_frame", [(1, (1, 2, 3), (1, 0, 0, 0)), (2, (4, 5, 6), (0, 1, 0, 0))]),
            "nav_msgs/msg/Path",
        ),
        (
            lambda: vizmsg.path(7, "x", [(1, (1, 2, 3), (1, 0, 0, 0)), (2, (4, 5, 6), (0, 1, 0, 0))]),
            "nav_msgs/msg/Path",
        ),
        (lambda: vizmsg.transforms(9, [("site", "lander", (1, 2, 3), (1, 0, 0, 0))]), "tf2_msgs/msg/TFMessage"),
        (
            lambda: vizmsg.marker_array(
                3,
                "site",
                [
                    vizmsg.marker("a", 1, vizmsg.CUBE, (1, 2, 3), (1, 0, 0, 1), (1, 2, 3), (1, 0, 0, 0)),
                    vizmsg.marker("bb", 2, vizmsg.LINE_LIST, (0.1, 0, 0), (0, 1, 0, 1), points=[(0, 0, 0), (1, 1, 1)]),
                    vizmsg.marker("ccc", 3, vizmsg.SPHERE_LIST, (1, 1, 1), (0, 0, 1, 1), points=[]),
                ],
            ),
            "visualization_msgs/msg/MarkerArray",
        ),
        (lambda: vizmsg.log(5, 20, "dke", "touchdown {}"), "rcl_interfaces/msg/Log"),
        (lambda: vizmsg.vector3_stamped(5, "moon_inertial", (1e-3, -2.0, 3e6)), "geometry_msgs/msg/Vector3Stamped"),
    ],
)
def test_writers_produce_rosbags_canonical_cdr(builder, typename):
    # the bytes rosbags parses and writes back identically: the recorder's canonical form
    from atlas_io.typestore import typestore

    data = builder()
    st = typestore()
    msg = st.deserialize_cdr(data, typename)
    assert bytes(st.serialize_cdr(msg, typename)) == data


@pytest.mark.parametrize("frame", ["site", "a_frame", "x", ""])
def test_growing_path_is_encoded_once_and_reads_as_the_whole_path(frame):
    # GIVEN poses appended one by one to a growing path, as the recorder takes them
    from atlas_io.typestore import typestore

    rng = np.random.default_rng(3)
    enc, poses = vizmsg.PathEncoder(frame), []
    assert enc.message(5) == vizmsg.path(5, frame, [])
    for k in range(40):
        p, q = rng.normal(size=3) * 100.0, rng.normal(size=4)
        enc.append(k * 1_000_000_007, p, q)
        poses.append((k * 1_000_000_007, p, q))
        # THEN at any time the message is byte for byte the whole path encoded at once,
        # which rosbags reads and writes back identically (canonical CDR)
        t = 2_000_000_000 + k
        assert enc.message(t) == vizmsg.path(t, frame, poses)
    st = typestore()
    msg = st.deserialize_cdr(enc.message(9), "nav_msgs/msg/Path")
    assert len(msg.poses) == 40 and bytes(st.serialize_cdr(msg, "nav_msgs/msg/Path")) == enc.message(9)


@pytest.mark.parametrize("frame", ["site", "moon_inertial", "x", ""])
def test_templates_write_the_bytes_of_the_generated_encoders(frame):
    # GIVEN poses, vectors and transforms of any numbers (signed zeros, tiny and huge values)
    rng = np.random.default_rng(11)
    for k in range(300):
        t = int(rng.integers(0, 3_000_000_000_000))
        p = rng.normal(size=3) * 10.0 ** rng.integers(-8, 9)
        q = rng.normal(size=4)
        if k % 5 == 0:
            p[1], q[2] = -0.0, 0.0
        items = [(frame, "lander", p, q), (frame, "lander_estimate", -p, q[::-1])]
        # THEN the template packs byte for byte what building and encoding the message gives
        assert vizmsg.pose_stamped(t, frame, p, q) == vizmsg._pose_stamped_generic(t, frame, p, q)
        assert vizmsg.vector3_stamped(t, frame, p) == vizmsg._vector3_stamped_generic(t, frame, p)
        assert vizmsg.transforms(t, items) == vizmsg._transforms_generic(t, items)
        assert vizmsg.transforms(t, items[:1]) == vizmsg._transforms_generic(t, items[:1])


def test_a_layout_that_is_not_fixed_falls_back_to_the_encoder():
    # a number that is written twice has no single place: the encoder itself is used
    def twice(t_ns, v):
        return vizmsg._vector3_stamped_generic(t_ns, "site", (v[0], v[0], v[0]))

    fill = vizmsg.Template.of(twice, 1)
    assert fill(5, [2.5]) == twice(5, [2.5])


def test_marker_arrays_from_templates_are_the_encoded_markers():
    # GIVEN marker arrays of every shape the recorder draws: poses or none, any point counts
    rng = np.random.default_rng(5)
    for k in range(60):
        n = int(rng.integers(0, 9))
        p, q = rng.normal(size=3) * 100.0, rng.normal(size=4)
        ms = [
            vizmsg.marker("lander", 0, vizmsg.CUBE, (3.0, 3.5, 3.5), (0.75, 0.75, 0.78, 1.0), p, q),
            vizmsg.marker("site", 0, vizmsg.CYLINDER, (10.0, 10.0, 0.2), (0.2, 0.9, 0.3, 0.9)),
            vizmsg.marker(
                "rcs",
                k % 3,
                vizmsg.LINE_LIST,
                (0.15, 0.0, 0.0),
                (0.0, 0.0, 0.0, 0.0),
                points=-p * rng.normal(size=(n, 3)),
            ),
        ]

        # THEN the template writes byte for byte the generated encoder's bytes
        t = int(rng.integers(0, 10**12))
        assert vizmsg.marker_array(t, "site", ms) == vizmsg._marker_array_generic(t, "site", ms)
