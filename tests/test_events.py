"""atlas_sim.events.describe: each kind of event the modules raise, in words, against lines
written out by hand from the detail the module puts in the Event."""

import pytest

from atlas_sim.events import describe

CASES = [
    # atlas_gnc: a mode entered with a new plan, with the engines of the new phase (staging 3 -> 2)
    (
        "mode",
        {
            "from": "pitch_up",
            "to": "approach",
            "t_s": 783.25,
            "altitude_m": 2904.04,
            "engines": [True, False, True],
            "t_go_plan_s": 116.0,
            "mass_est_kg": 5000.0,
        },
        "mode pitch_up -> approach, height 2904.0 m, engines 0, 2 on, new plan of 116.0 s",
    ),
    (
        "mode",
        {"from": "coast", "to": "braking", "t_s": 0.0, "engines": [True, True, True]},
        "mode coast -> braking, engines 0, 1, 2 on",
    ),
    (
        "mode",
        {
            "from": "terminal",
            "to": "touchdown",
            "altitude_m": 0.82,
            "engines": [False, False, False],
            "t_go_plan_s": 62.0,
        },
        "mode terminal -> touchdown, height 0.8 m, engines off",
    ),
    (
        "mode",
        {"from": "approach", "to": "approach", "gate": "LG", "altitude_m": 623.84, "t_go_plan_s": 62.0},
        "mode approach -> approach at gate LG, height 623.8 m, new plan of 62.0 s",
    ),
    # atlas_gnc: a divert taken and one refused, with the target in the site frame
    (
        "divert",
        {
            "divert_index": 1,
            "r_target_l_m": [-46.17, 63.59, 0.0],
            "t_go_s": 53.41,
            "tilt_max_deg": 12.96,
            "thrust_max_N": 9000.0,
            "accepted": True,
        },
        "divert 1 accepted: target E -46.2 N 63.6 U 0.0 m, t_go 53.4 s, peak tilt 13.0 deg",
    ),
    (
        "divert",
        {"divert_index": 2, "r_target_l_m": [500.0, 0.0, 0.0], "t_go_s": 4.0, "accepted": False, "reason": "too late"},
        "divert 2 refused: target E 500.0 N 0.0 U 0.0 m, t_go 4.0 s, because too late",
    ),
    # atlas_sen: an HDA target offered
    (
        "hda",
        {"altitude_m": 492.2, "divert_index": 1, "r_target_l_m": [-46.17, 63.59, 0.0]},
        "hda target 1: E -46.2 N 63.6 U 0.0 m, offered at height 492.2 m",
    ),
    # atlas_dke: the terminal events
    (
        "touchdown",
        {
            "outcome": "landed",
            "v_vertical_mps": -1.0068,
            "v_horizontal_mps": 0.0370,
            "tilt_deg": 0.3036,
            "rate_dps": 0.0923,
            "r_BL_L_m": [-0.41, -6.61, 1.51],
            "t_s": 92.9,
        },
        "touchdown landed: v_vertical -1.01 m/s, v_horizontal 0.04 m/s, tilt 0.30 deg, rate 0.09 deg/s, "
        "at E -0.4 N -6.6 U 1.5 m",
    ),
    ("propellant_depleted", {"outcome": "propellant_depleted", "tank": 2}, "propellant_depleted (tank 2)"),
    # atlas_act and atlas_sen faults
    (
        "fault",
        {"topic": "/atlas/gnc/me_cmd", "reason": "throttle out of range", "action": "hold", "fault_count": 3},
        "fault on /atlas/gnc/me_cmd: throttle out of range, action hold, fault 3",
    ),
    ("fault", {"sensor": "hda", "note": "no safe site"}, "fault of hda: no safe site"),
    # atlas_gnc: the sensor FDIR
    (
        "fdir",
        {"sensor": "star_tracker", "action": "isolate", "t_s": 3.1, "note": "still rejected 4 times in a row"},
        "fdir star_tracker isolate: still rejected 4 times in a row",
    ),
    # a kind no atlas module raises (a candidate's): every key with its value, in order
    (
        "gear_deployed",
        {"leg": 3, "load_N": 1234.5678, "ok": True, "at": [1.0, 2.0]},
        "gear_deployed: leg 3, load_N 1235, ok True, at [1, 2]",
    ),
    ("heartbeat", {}, "heartbeat"),
    ("heartbeat", None, "heartbeat"),
]


@pytest.mark.parametrize("kind, detail, line", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_describe(kind, detail, line):
    assert describe(kind, detail) == line


def test_detail_that_is_not_a_mapping_is_shown():
    # a candidate's detail_json may hold any JSON value
    assert describe("note", [1, 2]) == "note: detail [1, 2]"
