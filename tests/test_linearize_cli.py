"""./atlas linearize and ./atlas tune as a user runs them (terminal scenario)."""

import json
import os

import pytest

from tests.helpers import atlas

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")


@pytest.fixture(scope="module")
def linearized(tmp_path_factory):
    out = tmp_path_factory.mktemp("linearize")
    r = atlas("linearize", TERMINAL, "--at", "terminal", "70", "--out", str(out), timeout=900)
    return r, out


def test_margins_json_plots_and_report(linearized):
    r, out = linearized
    assert r.returncode == 0, r.stdout + r.stderr  # the terminal descent meets the default requirements
    res = json.loads((out / "margins.json").read_text())
    assert [p["label"] for p in res["points"]] == ["terminal middle", "t = 70 s"]
    for pt in res["points"]:
        assert set(pt["loops"]) == {
            "vertical",
            "roll",
            "lateral_east_inner",
            "lateral_east_outer",
            "lateral_north_inner",
            "lateral_north_outer",
        }
        for name, lp in pt["loops"].items():
            m = lp["margins"]
            assert m["closed_loop_stable"] is True, name
            assert m["phase_margin_deg"] is not None and m["crossover_radps"] > 0.0
            assert m["delay_margin_s"] > 0.0
            assert (out / f"bode_{pt['label'].replace(' ', '_').replace('=', '')}_{name}.png").exists()
        assert pt["slosh_modes"] and pt["attitude_crossover_radps"] > 0.0
    assert (out / "report.html").exists()
    # the exit status follows the verdict
    assert r.returncode == (0 if res["pass"] else 1)
    assert "verdict" in r.stdout
    # no library warning (python-control's deprecated response property, matplotlib) on stderr
    assert r.stderr.strip() == "", r.stderr


@pytest.mark.slow
def test_the_nominal_descent_meets_the_default_margins_at_every_point():
    # every default point (each phase's middle, the first instant after each gain switch):
    # the braking and pitch-up loops once failed on a slosh resonance read as a negative phase
    # margin and on the uncontrolled translation's gravity-gradient drift read as instability
    from atlas_sim.linear.linearize import analyse
    from atlas_sim.run.scenario import load

    res = analyse(load(os.path.join(ROOT, "scenarios", "nominal.yaml")), None, None, plots=False)
    failed = [
        (pt["label"], name, lp["margins"])
        for pt in res["points"]
        for name, lp in pt["loops"].items()
        if not all(lp["pass"].values())
    ]
    assert res["pass"] and not failed, failed
    assert {pt["phase"] for pt in res["points"]} >= {"braking", "pitch_up", "approach", "terminal"}


def test_requirements_as_data_change_the_verdict(tmp_path):
    loose = atlas(
        "linearize",
        TERMINAL,
        "--at",
        "terminal",
        "--no-plots",
        "--out",
        str(tmp_path / "a"),
        "--set",
        "margins.phase_margin_min_deg=5",
        "--set",
        "margins.gain_margin_min_db=1",
        timeout=900,
    )
    strict = atlas(
        "linearize",
        TERMINAL,
        "--at",
        "terminal",
        "--no-plots",
        "--out",
        str(tmp_path / "b"),
        "--set",
        "margins.phase_margin_min_deg=89",
        timeout=900,
    )
    assert loose.returncode == 0, loose.stdout + loose.stderr
    assert strict.returncode == 1
    assert "FAIL" in strict.stdout


@pytest.mark.parametrize(
    "args,msg", [(["--at", "hover"], "neither a time"), (["--set", "margins.nope=1"], "margins.nope")]
)
def test_bad_input_is_refused(tmp_path, args, msg):
    r = atlas("linearize", TERMINAL, "--out", str(tmp_path / "x"), *args, timeout=900)
    assert r.returncode == 2 and msg in r.stderr and "Traceback" not in r.stderr


def test_unknown_phase_refused_before_flying(tmp_path):
    # GIVEN a phase the GNC has not (landing): refused in one line, before any flight:
    # no output folder, so no reference run directory
    import time

    t0 = time.perf_counter()
    r = atlas("linearize", TERMINAL, "--at", "landing", "--out", str(tmp_path / "x"), timeout=900)
    wall = time.perf_counter() - t0
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "--at landing" in r.stderr and "terminal" in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()
    assert wall < 10.0, wall  # a flight of the terminal descent alone takes longer under load
    r = atlas(
        "tune",
        TERMINAL,
        "--loop",
        "vertical",
        "--param",
        "modules.gnc.params.control.terminal.vertical.kd",
        "--values",
        "0.8",
        "--at",
        "landing",
        "--out",
        str(tmp_path / "t"),
        timeout=900,
    )
    assert r.returncode == 2 and "--at landing" in r.stderr and not (tmp_path / "t").exists()


def test_tune_exits_1_when_no_value_meets_the_requirements(tmp_path):
    camp = tmp_path / "camp.yaml"
    camp.write_text(f"name: c\nscenario: {TERMINAL}\nruns: 2\nmargins: {{phase_margin_min_deg: 89.0}}\n")
    r = atlas(
        "tune",
        TERMINAL,
        "--loop",
        "vertical",
        "--param",
        "modules.gnc.params.control.terminal.vertical.kd",
        "--values",
        "0.8",
        "--runs",
        "0",
        "--at",
        "terminal",
        "--campaign",
        str(camp),
        "--out",
        str(tmp_path / "o"),
        timeout=900,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    assert "PM >= 89 deg" in r.stdout and "no value meets the requirements" in r.stdout
    (row,) = json.loads((tmp_path / "o" / "tune.json").read_text())["rows"]
    assert row["meets"] is False and row["phase_margin_deg"] < 89.0
    assert "Warning" not in r.stderr, r.stderr


@pytest.mark.slow
def test_tune_sweeps_a_gain_with_margins_and_monte_carlo(tmp_path):
    r = atlas(
        "tune",
        TERMINAL,
        "--loop",
        "lateral_east_outer",
        "--param",
        "modules.gnc.params.control.terminal.lateral.kd",
        "--values",
        "0.3,0.6",
        "--runs",
        "2",
        "--workers",
        "1",
        "--at",
        "terminal",
        "--out",
        str(tmp_path),
        timeout=1500,
    )
    res = json.loads((tmp_path / "tune.json").read_text())
    rows = res["rows"]
    assert r.returncode == (0 if any(row["meets"] for row in rows) else 1), r.stdout + r.stderr
    assert [row["value"] for row in rows] == [0.3, 0.6]
    # more rate gain on the outer lateral loop: a higher crossover there
    assert rows[1]["crossover_radps"] > rows[0]["crossover_radps"]
    # each row's margins are linearize's for that value
    from atlas_sim.linear.linearize import analyse
    from atlas_sim.linear.tune import worst
    from atlas_sim.run.scenario import load

    again = worst(
        analyse(
            load(TERMINAL, sets=["modules.gnc.params.control.terminal.lateral.kd=0.6"]), ["terminal"], None, plots=False
        ),
        "lateral_east_outer",
    )
    assert rows[1]["phase_margin_deg"] == pytest.approx(again["phase_margin_deg"], rel=1e-9)
    for row in rows:
        assert row["runs"] == 2 and 0.0 <= row["success_rate"] <= 1.0
    assert (tmp_path / "tune.png").exists()


def test_a_campaign_states_the_requirements(tmp_path):
    camp = tmp_path / "camp.yaml"
    camp.write_text(f"name: c\nscenario: {TERMINAL}\nruns: 2\nmargins: {{phase_margin_min_deg: 89.0}}\n")
    r = atlas("linearize", str(camp), "--at", "terminal", "--no-plots", "--out", str(tmp_path / "o"), timeout=900)
    assert r.returncode == 1, r.stdout + r.stderr
    res = json.loads((tmp_path / "o" / "margins.json").read_text())
    assert res["requirements"]["phase_margin_min_deg"] == 89.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"name: c\nscenario: {TERMINAL}\nmargins: {{gain_margin_min_db: -1}}\n")
    r = atlas("linearize", str(bad), "--out", str(tmp_path / "p"), timeout=900)
    assert r.returncode == 2 and "margins.gain_margin_min_db" in r.stderr
