"""The camera-navigation errors of ./atlas analyze measure against the truth of the bag: the
performance models' own noise comes out at the sigma they report, and an exact VO direction
comes out exact."""

import dataclasses
import os

import numpy as np
import pytest

from atlas_sim.analysis import camera_nav as cn
from atlas_sim.analysis.bagread import CAMERA_TOPICS, TOPIC_FIELDS, read_bag
from atlas_sim.modes.composed import run_composed
from atlas_sim.run.scenario import load
from tests.helpers import ROOT

NO_MAP_ERROR = [
    "modules.sen.params.absnav.catalogue.map_tie_near_m=0",
    "modules.sen.params.absnav.catalogue.map_tie_far_m=0",
    "modules.sen.params.absnav.catalogue.position_sigma_frac=0",
]


def _fly(tmp_path, scenario, sets, t_s):
    scen = load(os.path.join(ROOT, "scenarios", scenario), sets=sets)
    run_composed(dataclasses.replace(scen, t_max_ns=int(t_s * 1e9)), str(tmp_path / "run"))
    # the measurements as a run with an image path has them read (here: the models' own)
    return read_bag(str(tmp_path / "run" / "bag"), {**TOPIC_FIELDS, **CAMERA_TOPICS})


def test_crater_bearing_errors_are_the_models_noise_when_the_map_is_exact(tmp_path):
    # GIVEN 30 s of braking at 30 km with an exact crater map (no map tie, no centre errors)
    bag = _fly(tmp_path, "nominal.yaml", NO_MAP_ERROR, 30.0)
    e = cn.crater_errors(bag["topics"]["/atlas/dke/truth"], bag["topics"]["/atlas/sen/craters"])
    s = cn._stats(e, "craters")
    # THEN every fix is measured, and the true matches' angles have the RMS of a 2-D Gaussian
    # of the reported per-axis sigma (sqrt(2) sigma), within the sampling error of ~1200 craters
    assert s["valid_fixes"] == s["fixes"] == 31 and s["samples"] > 1000
    assert s["error_over_sigma_rms"] == pytest.approx(1.0, abs=0.1)
    # AND a false match is far off its sigma (another crater of the image)
    fm = e["false_match"]
    assert 0 < fm.sum() < 0.05 * fm.size
    assert np.median(e["error_rad"][fm] / e["sigma_rad"][fm]) > 10


def test_vo_direction_errors_vanish_with_a_noiseless_tracker(tmp_path):
    # GIVEN the terminal descent with the VO pixel noise near zero
    bag = _fly(tmp_path, "terminal.yaml", ["modules.sen.params.relnav.pixel_sigma_px=0.0001"], 60.0)
    truth, vo = bag["topics"]["/atlas/dke/truth"], bag["topics"]["/atlas/sen/vo"]
    # THEN the direction of motion is the true camera's, key-frame to key-frame, to a few urad
    # with the camera's lever arm (from the run's parameters), and not without it
    lever = cn.vo_lever_arm(bag)
    np.testing.assert_allclose(lever, [-0.2, 0.0, 1.0])
    e = cn.vo_errors(truth, vo, lever)
    assert e["error_rad"].size > 50 and np.median(e["error_rad"]) < 5e-6
    assert np.median(cn.vo_errors(truth, vo)["error_rad"]) > 1e-4


def test_no_image_path_no_comparison(tmp_path):
    bag = _fly(tmp_path, "terminal.yaml", [], 2.0)
    assert cn.camera_nav(bag) is None and cn.camera_nav_lines(None) == []
