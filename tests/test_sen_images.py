"""Camera images in the loop: the SEN module publishes the rendered images of its two
navigation cameras (sensor_msgs/Image) with their pinholes (sensor_msgs/CameraInfo), only
where ``camera.render`` (or the scenario's links) asks for them, and the same seed gives the
same bag composed and distributed."""

import math
import os

import numpy as np
import pytest

from atlas_core.frames import R_MOON_MEAN_M, Site
from atlas_core.interfaces import T_CRATER_IMAGE, T_CRATER_INFO, T_CRATERS, T_TRUTH, T_VO_IMAGE, T_VO_INFO
from atlas_core.module import RunContext
from atlas_sen.module import SenModule
from atlas_sen.params import Params
from atlas_sen.synthetic import braking_attitude, pose_at, truth_msg
from atlas_sim.run.scenario import load
from tests.helpers import ROOT, atlas, summary

NOMINAL = os.path.join(ROOT, "scenarios", "nominal.yaml")
IMAGES = (T_CRATER_IMAGE, T_CRATER_INFO, T_VO_IMAGE, T_VO_INFO)
SITE = {"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0}


def test_images_fly_only_where_the_sen_module_renders():
    # GIVEN the nominal scenario WHEN loaded as it is, with camera.render, and with render but
    # one image link disabled by the scenario
    off = {ln.topic for ln in load(NOMINAL).links}
    on = {ln.topic: ln for ln in load(NOMINAL, sets=["modules.sen.params.camera.render=true"]).links}
    part = load(
        NOMINAL,
        sets=["modules.sen.params.camera.render=true", "links./atlas/sen/vo_camera/image={enabled: false}"],
    )
    # THEN no image link flies by default; render turns on all four, at 1 s, recorded only
    assert not off & set(IMAGES)
    assert set(IMAGES) <= set(on) and set(on) - set(IMAGES) == off
    for t in IMAGES:
        assert on[t].period_ns == 1_000_000_000 and on[t].consumers == () and on[t].producer == "sen"
    assert on[T_CRATER_IMAGE].type == "sensor_msgs/msg/Image"
    assert on[T_CRATER_INFO].type == "sensor_msgs/msg/CameraInfo"
    # AND the scenario's links: still has the last word
    assert {ln.topic for ln in part.links} & set(IMAGES) == set(IMAGES) - {T_VO_IMAGE}


def _sen(topics, params=None):
    periods = {t: 1_000_000_000 for t in topics}
    ctx = RunContext(name="sen", seed=7, period_ns=125_000_000, offset_ns=0, output_period_ns=periods, site=SITE)
    return SenModule(params or {}, ctx)


def _braking_truth(t_ns):
    site = Site(0.0, 0.0, 0.0)
    v = np.array([1500.0, 0.0, -30.0])
    pose = pose_at(site, t_ns * 1e-9, [-300e3, 0.0, 15e3], v, braking_attitude(v))
    return pose, truth_msg(pose, t_ns)


def test_sen_publishes_the_image_of_the_camera_at_the_truth_pose_and_its_pinhole():
    from atlas_sen.render.camera import CameraRenderer, sun_direction_M

    # GIVEN the SEN module with the four image topics, stepped once at a braking pose, 15 km up
    sen = _sen(IMAGES, {"camera": {"resolution_px": 128}})
    pose, truth = _braking_truth(0)
    out = sen.step(0, {T_TRUTH: [truth]}, frozenset(IMAGES)).messages
    p = Params()
    for topic, info, mount, name in (
        (T_CRATER_IMAGE, T_CRATER_INFO, p.absnav, "crater_camera"),
        (T_VO_IMAGE, T_VO_INFO, p.relnav, "vo_camera"),
    ):
        img, cam = out[topic], out[info]
        # THEN the image is mono8, 128 x 128, framed by the camera's name
        assert (img.height, img.width, img.encoding, img.step, img.is_bigendian) == (128, 128, "mono8", 128, 0)
        assert img.header.frame_id == cam.header.frame_id == name and img.data.dtype == np.uint8
        # AND it is what the renderer sees from the camera's mount (the body attitude and the
        # mount's boresight and right axes, written out here) under the run's Sun
        z = np.asarray(mount.boresight_b, float)
        x = np.asarray(mount.right_b, float) - z * np.dot(z, mount.right_b)
        x /= np.linalg.norm(x)
        C_BC = np.column_stack([x, np.cross(z, x), z])
        r_C = pose.r_BM_M + pose.C_MB @ np.asarray(mount.position_b_m)
        sun = sun_direction_M(0.0, 0.0, p.camera.sun_elevation_deg, p.camera.sun_azimuth_deg)
        own = getattr(sen, name).renderer
        ref = CameraRenderer(own.p, mount.fov_deg, R_MOON_MEAN_M, 7, own.surface.catalogue)
        np.testing.assert_array_equal(img.data.reshape(128, 128), ref.render(r_C, pose.C_MB @ C_BC, sun))
        # AND the pinhole is f = (N/2) / tan(fov/2) with its centre at N/2 - 1/2 (ROS: pixel
        # centres on integers), no distortion
        f = 64.0 / math.tan(math.radians(mount.fov_deg / 2))
        np.testing.assert_allclose(cam.k, [f, 0, 63.5, 0, f, 63.5, 0, 0, 1])
        np.testing.assert_allclose(cam.p, [f, 0, 63.5, 0, 0, f, 63.5, 0, 0, 0, 1, 0])
        assert cam.distortion_model == "plumb_bob" and not np.any(cam.d) and (cam.height, cam.width) == (128, 128)
    # AND the crater camera, looking down 15 km up in daylight, sees lit ground
    assert out[T_CRATER_IMAGE].data.mean() > 20


def test_without_image_topics_nothing_is_rendered():
    # GIVEN the SEN module with the crater measurements only (the default links)
    sen = _sen([T_CRATERS])
    # THEN it builds no camera (no renderer, no surface) and publishes no image
    assert sen.crater_camera is None and sen.vo_camera is None
    _pose, truth = _braking_truth(0)
    assert set(sen.step(0, {T_TRUTH: [truth]}, frozenset([T_CRATERS])).messages) == {T_CRATERS}


@pytest.mark.slow
def test_images_give_the_same_bag_composed_distributed_and_on_a_rerun(tmp_path):
    # GIVEN the nominal descent's first 3 s with both cameras rendering
    args = ["--set", "t_max_s=3", "--set", "modules.sen.params.camera.render=true", "--quiet"]
    digests = []
    for k, mode in enumerate(("composed", "distributed", "composed")):
        r = atlas("run", NOMINAL, "--mode", mode, "--out", str(tmp_path / f"r{k}"), *args)
        assert r.returncode == 0, r.stderr[-2000:]
        s = summary(str(tmp_path / f"r{k}"))
        digests.append(s["digest"])
        assert s["messages"][T_CRATER_IMAGE] == s["messages"][T_VO_IMAGE] == 4  # t = 0, 1, 2, 3 s
    # THEN the three bags hold the same messages, images included
    assert digests[0] == digests[1] == digests[2]


def test_the_flight_software_navigates_on_craters_found_in_the_images(tmp_path):
    # GIVEN the first 60 s of braking (30 km up) with the crater fixes from the crater camera's
    # rendered images instead of the performance model
    r = atlas(
        "run",
        os.path.join(ROOT, "scenarios", "nominal_images.yaml"),
        "--mode",
        "composed",
        "--out",
        str(tmp_path / "run"),
        "--set",
        "t_max_s=60",
        "--set",
        "modules.sen.params.absnav.source=image",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr[-2000:]
    s = summary(str(tmp_path / "run"))
    # THEN SEN publishes both paths, and the filter takes the image path's craters: nearly all
    # pass its gate and its position stays inside 3 sigma
    assert s["messages"]["/atlas/sen/craters"] == s["messages"]["/atlas/sen/craters_model"] == 61
    c = s["filter_health"]["sensors"]["craters"]
    assert c["accepted"] > 900 and c["rejected_frac"] < 0.15, c
    assert s["filter_health"]["inside_3sigma"]["position"] >= 0.95
    # AND the analysis compares the two paths on the same fixes
    from atlas_sim.analysis.cli import analyze_bag

    m = analyze_bag(str(tmp_path / "run" / "bag"), str(tmp_path / "analysis"), plots=False)
    img, model = m["camera_nav"]["craters"]["image"], m["camera_nav"]["craters"]["model"]
    assert img["fixes"] == model["fixes"] == 61 and img["valid_fixes"] >= 55
    assert img["craters_per_fix_median"] >= 10 and img["false_match_frac"] < 0.02
