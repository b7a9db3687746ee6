"""The interface control data (atlas_sim.run.icd, docs/ICD.md): what it says is what the models fly."""

import json
import math
import os

import numpy as np
import pytest
import yaml

from atlas_core import frames
from atlas_sim.run import icd
from atlas_sim.modes.composed import run_composed
from atlas_sim.run.scenario import load
from tests.helpers import FALLING, ROOT

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")


@pytest.fixture(scope="module")
def data():
    return icd.vehicle_data(load(TERMINAL))


def test_the_data_is_plain_json_and_names_its_format(data):
    text = json.dumps(data, allow_nan=False)  # no NaN/inf, no numpy types left
    assert json.loads(text)["format"] == icd.FORMAT


def test_rcs_is_a_full_control_set_of_unit_forces(data):
    # independent truth: 24 unit forces whose force/torque matrix about the initial CoM has rank 6,
    # on a circle of the stated radius at the two stated heights
    rcs = data["rcs"]
    r, d = np.array(rcs["positions_B_m"]), np.array(rcs["directions_B"])
    assert r.shape == d.shape == (rcs["count"], 3) == (24, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(r[:, 1], r[:, 2]), rcs["layout"]["radius_m"], atol=1e-12)
    assert set(np.round(r[:, 0], 12)) == {rcs["layout"]["x_low_m"], rcs["layout"]["x_high_m"]}
    c = np.array(data["vehicle"]["initial"]["com_B_m"])
    B = np.vstack([d.T, np.cross(r - c, d).T])
    assert np.linalg.matrix_rank(B) == 6


def test_engines_follow_the_scenario_vehicle_and_the_staging_rule(data):
    me = data["main_engines"]
    raw = yaml.safe_load(open(TERMINAL))
    assert me["positions_B_m"] == raw["vehicle"]["engine_positions_B_m"]
    # "the two": the pair whose thrust centre lies on the x_B axis (engines at y = +-0.6 m)
    assert me["staging"]["after_S2"] == [0, 2] and me["staging"]["before_S2"] == [0, 1, 2]
    pair = np.array(me["positions_B_m"])[me["staging"]["after_S2"]]
    np.testing.assert_allclose(pair[:, 1:].mean(axis=0), 0.0, atol=1e-12)
    assert me["mass_flow_at_full_thrust_kgps"] == pytest.approx(me["thrust_max_N"] / (me["isp_s"] * 9.80665))
    # initial mass: dry plus every tank of the scenario
    veh = data["vehicle"]
    assert veh["initial"]["mass_kg"] == pytest.approx(3700.0 + 4 * 150.0 + 250.0)


def test_scenario_sensor_parameters_reach_the_file(tmp_path):
    raw = yaml.safe_load(open(TERMINAL))
    raw["modules"]["sen"]["params"] = {
        "doppler": {"sigma_mps": 0.07},
        "laser_altimeter": {"position_b_m": [0.0, 0.1, 0.2]},
    }
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(raw))
    s = icd.vehicle_data(load(str(p)))["sensors"]
    assert s["doppler"]["sigma_mps"] == 0.07
    assert s["laser_altimeter"]["position_b_m"] == [0.0, 0.1, 0.2]
    assert s["source"] == "modules.sen.params"


def test_doppler_sign_convention_is_what_the_sensor_model_measures(data):
    # GIVEN a vehicle upright 100 m above the site, descending at 2 m/s and drifting east at 1 m/s
    # WHEN the atlas_sen Doppler model measures (noise and scale errors off)
    # THEN v_beam = beam_dir_b . v_BM_B, positive (away from the vehicle) while descending
    from atlas_sen.geometry import Pose
    from atlas_sen.params import DopplerParams
    from atlas_sen.ranging import DopplerModel

    site = frames.Site(0.0, 0.0, 0.0)
    q_LB = np.array(data["initial_state"]["q_LB"])  # +x_B up
    r_L, v_L = np.array([0.0, 0.0, 100.0]), np.array([1.0, 0.0, -2.0])
    r_I, v_I = site.site_to_inertial(0.0, r_L, v_L)
    q_IB = frames.qmul(frames.dcm_to_quat(site.C_IL(0.0)), q_LB)
    pose = Pose(0.0, r_I, v_I, q_IB, np.zeros(3), r_L, v_L, q_LB, 100.0)
    conv = data["sensors"]["doppler"]
    model = DopplerModel(
        DopplerParams(
            beams_b=tuple(map(tuple, conv["beams_b"])),
            position_b_m=tuple(conv["position_b_m"]),
            sigma_mps=0.0,
            scale_factor_ppm=0.0,
        ),
        np.random.default_rng(1),
    )
    res = model.measure(pose)
    v_B = frames.dcm(q_LB).T @ v_L
    beams = np.array(conv["beams_b"]) / np.linalg.norm(conv["beams_b"], axis=1)[:, None]
    assert res.valid
    np.testing.assert_allclose(res.v_beam_mps, beams @ v_B, atol=1e-9)
    assert (res.v_beam_mps > 0).all()
    np.testing.assert_allclose(np.linalg.lstsq(beams, res.v_beam_mps, rcond=None)[0], v_B, atol=1e-9)


def test_initial_state_is_consistent_between_frames(data):
    ini = data["initial_state"]
    site = frames.Site(data["site"]["lat_deg"], data["site"]["lon_deg"], data["site"]["height_m"])
    r_L, v_L = site.inertial_to_site(0.0, np.array(ini["r_BI_I_m"]), np.array(ini["v_BI_I_mps"]))
    np.testing.assert_allclose(r_L, ini["r_BL_L_m"], atol=1e-6)
    np.testing.assert_allclose(v_L, ini["v_BL_L_mps"], atol=1e-9)
    assert np.linalg.norm(ini["r_BI_I_m"]) == pytest.approx(data["moon"]["radius_mean_m"] + 250.0, abs=20.0)
    q = frames.qmul(frames.dcm_to_quat(site.C_IL(0.0).T), np.array(ini["q_IB"]))
    assert abs(abs(float(q @ np.array(ini["q_LB"]))) - 1.0) < 1e-12
    # +x_B (thrust) is up in L at the start of the terminal scenario
    np.testing.assert_allclose(frames.dcm(np.array(ini["q_LB"]))[:, 0], [0.0, 0.0, 1.0], atol=1e-12)


def test_orbit_start_uses_the_mission_initial_state():
    from atlas_core.mission import initial_state

    scen = load(os.path.join(ROOT, "scenarios", "nominal.yaml"))
    ini = icd.vehicle_data(scen)["initial_state"]
    r, v, q, w = initial_state(scen.mission, scen.site)
    np.testing.assert_allclose(ini["r_BI_I_m"], r)
    np.testing.assert_allclose(ini["omega_BI_B_radps"], w)
    assert ini["source"].startswith("atlas_core.mission")


def test_nav_error_fields_are_real_message_fields(data):
    from atlas_msgs.msg import GncTelemetry, TruthState

    ne = data["telemetry"]["nav_error"]
    assert set(ne) == {"position_m", "velocity_mps", "attitude_deg"}
    for entry in ne.values():
        assert hasattr(GncTelemetry(), entry["estimate"].split(".")[1])
        assert hasattr(TruthState(), entry["truth"].split(".")[1])
    assert data["telemetry"]["touchdown_criteria"]["v_vertical_mps"] == 1.5


def test_interface_lists_the_enabled_topics_of_the_role(data):
    gnc = data["interface"]["gnc"]
    ins = [i["topic"] for i in gnc["inputs"]]
    assert "/atlas/sen/hda" not in ins and "/atlas/sen/lcns" not in ins  # disabled in terminal.yaml
    assert "/atlas/sen/doppler" in ins
    assert [o["topic"] for o in gnc["outputs"]] == ["/atlas/gnc/me_cmd", "/atlas/gnc/rcs_cmd", "/atlas/gnc/telemetry"]
    st = next(i for i in gnc["inputs"] if i["topic"] == "/atlas/sen/star_tracker")
    assert st["latency_s"] == 0.125 and st["period_s"] == 0.5


def test_composed_run_writes_the_file_beside_the_bag(tmp_path):
    run_composed(load(FALLING), str(tmp_path))
    on_disk = json.loads((tmp_path / icd.FILE_NAME).read_text())
    assert on_disk["format"] == icd.FORMAT and math.isfinite(on_disk["moon"]["g_surface_mps2"])
    assert (tmp_path / "bag").is_dir()


def test_distributed_run_writes_the_file_beside_the_scenario(tmp_path):
    from tests.helpers import atlas

    out = tmp_path / "run"
    r = atlas("run", FALLING, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (out / "scenario.yaml").exists()  # ATLAS_VEHICLE_DATA reaching the nodes: tests/test_*candidate*.py
    assert json.loads((out / icd.FILE_NAME).read_text()) == json.loads(json.dumps(icd.vehicle_data(load(FALLING))))
