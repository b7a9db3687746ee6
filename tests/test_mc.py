"""Monte Carlo: dispersion sampling, campaign files, seeds, intervals, and small campaigns.

The campaign tests run 3-4 short runs (tests/scenarios/falling.yaml, scenarios/terminal.yaml)
on a LocalCluster of 2 workers; the killed-worker tests live in test_mc_kill.py.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import yaml

from atlas_core.config import ConfigError
from atlas_core.frames import qconj, qmul, quat_from_rotvec, rotvec_from_quat
from atlas_sim.montecarlo import campaign as C
from atlas_sim.montecarlo.dispersions import sample
from atlas_sim.montecarlo.stats import clopper_pearson_interval, sigma_ellipse, wilson_interval
from tests.helpers import ROOT, atlas

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
FALLING = os.path.join(ROOT, "tests", "scenarios", "falling.yaml")
N = 4000


def _draws(spec, nominal, n=N):
    return np.array([sample(spec, nominal, np.random.default_rng(1000 + i)) for i in range(n)], dtype=float)


# ------------------------------------------------------------------ distributions
def test_normal_mean_and_std_within_sampling_bounds():
    # GIVEN N draws of N(10, 2); THEN mean within 4 standard errors, std within 4 of its s.e.
    x = _draws({"dist": "normal", "mean": 10.0, "std": 2.0}, 0.0)
    assert abs(x.mean() - 10.0) < 4 * 2.0 / math.sqrt(N)
    assert abs(x.std() - 2.0) < 4 * 2.0 / math.sqrt(2 * N)


def test_normal_mean_defaults_to_nominal_per_axis():
    x = _draws({"dist": "normal", "std": [1.0, 0.0, 3.0]}, [5.0, -1.0, 0.0])
    assert x.shape == (N, 3)
    np.testing.assert_allclose(x.mean(axis=0), [5.0, -1.0, 0.0], atol=4 * 3.0 / math.sqrt(N))
    np.testing.assert_allclose(x.std(axis=0), [1.0, 0.0, 3.0], rtol=0.06, atol=1e-12)


def test_relative_std_is_a_fraction_of_the_nominal():
    x = _draws({"dist": "normal", "std": 0.01, "relative": True}, 6000.0)
    assert abs(x.std() - 60.0) < 4 * 60.0 / math.sqrt(2 * N)


def test_uniform_bounds_and_moments():
    x = _draws({"dist": "uniform", "low": 2.0, "high": 5.0}, 0.0)
    assert x.min() >= 2.0 and x.max() <= 5.0
    assert abs(x.mean() - 3.5) < 4 * (3.0 / math.sqrt(12)) / math.sqrt(N)
    h = _draws({"dist": "uniform", "half_width": [1.0, 2.0]}, [10.0, 0.0])
    assert (np.abs(h - [10.0, 0.0]) <= [1.0, 2.0]).all()


def test_truncated_normal_never_outside():
    spec = {"dist": "truncnormal", "mean": 0.0, "std": 1.0, "low": -0.5, "high": 2.0}
    x = _draws(spec, 0.0)
    assert x.min() >= -0.5 and x.max() <= 2.0
    # mean of N(0,1) truncated to [-0.5, 2]: (phi(a) - phi(b)) / (Phi(b) - Phi(a))
    from scipy.stats import truncnorm

    assert abs(x.mean() - truncnorm.mean(-0.5, 2.0)) < 4 * truncnorm.std(-0.5, 2.0) / math.sqrt(N)
    k = _draws({"dist": "truncnormal", "std": 0.1, "sigma_limit": 2.0}, [1.0, 2.0])
    assert (np.abs(k - [1.0, 2.0]) <= 0.2 + 1e-12).all()


def test_attitude_dispersion_composes_a_small_rotation():
    # GIVEN a nominal rotation of 90 deg about y; WHEN dispersed by 0.5 deg per axis
    # THEN q_nom^-1 (x) q_result is a small rotation with per-axis std 0.5 deg, capped at max_deg
    nom = [0.0, 90.0, 0.0]
    spec = {"dist": "attitude", "sigma_deg": 0.5, "max_deg": 2.0}
    q_nom = quat_from_rotvec(np.radians(nom))
    deltas = []
    for i in range(2000):
        v = sample(spec, nom, np.random.default_rng(i))
        dq = qmul(qconj(q_nom), quat_from_rotvec(np.radians(v)))
        deltas.append(np.degrees(rotvec_from_quat(dq)))
    d = np.array(deltas)
    assert np.linalg.norm(d, axis=1).max() <= 2.0 + 1e-9
    np.testing.assert_allclose(d.std(axis=0), 0.5, rtol=0.08)
    np.testing.assert_allclose(d.mean(axis=0), 0.0, atol=0.05)


def test_draw_gives_the_deviation_beside_the_value():
    # GIVEN each distribution WHEN drawn THEN the deviation is the value minus the nominal
    # (per axis), the small rotation composed onto the nominal (attitude), the value (choice);
    # and sample() draws the same value from the same stream
    from atlas_sim.montecarlo.dispersions import draw

    nom = [658092.2308886304, 20.0, 97363.9]
    for spec in (
        {"dist": "normal", "std": [2.0, 2.0, 1.0]},
        {"dist": "uniform", "half_width": 3.0},
        {"dist": "truncnormal", "std": 0.05, "sigma_limit": 3.0, "relative": True},
    ):
        v, dev = draw(spec, nom, np.random.default_rng(3))
        assert dev == [a - b for a, b in zip(v, nom)] and v == sample(spec, nom, np.random.default_rng(3))
    v, dev = draw({"dist": "normal", "mean": 5.0, "std": 1.0}, 3.0, np.random.default_rng(4))
    assert dev == v - 3.0
    att = [0.0, 111.86274624130303, 0.0]
    v, dev = draw({"dist": "attitude", "sigma_deg": 0.2, "max_deg": 0.6}, att, np.random.default_rng(5))
    dq = qmul(qconj(quat_from_rotvec(np.radians(att))), quat_from_rotvec(np.radians(v)))
    np.testing.assert_allclose(np.degrees(rotvec_from_quat(dq)), dev["rotvec_deg"], atol=1e-9)
    assert dev["angle_deg"] == pytest.approx(np.linalg.norm(dev["rotvec_deg"])) and 0 < dev["angle_deg"] <= 0.6
    v, dev = draw({"dist": "choice", "values": ["a", "b"]}, None, np.random.default_rng(6))
    assert dev == v in ("a", "b")


def test_choice_frequencies():
    x = [
        sample({"dist": "choice", "values": ["a", "b"], "p": [0.25, 0.75]}, None, np.random.default_rng(i))
        for i in range(N)
    ]
    assert abs(x.count("a") / N - 0.25) < 4 * math.sqrt(0.25 * 0.75 / N)


@pytest.mark.parametrize(
    "spec, msg",
    [
        ({"dist": "gamma"}, "unknown distribution"),
        ({"dist": "normal"}, "std: required"),
        ({"dist": "normal", "std": [1.0, 2.0]}, "2 values"),
        ({"dist": "uniform", "low": 1.0}, "low and high"),
        ({"dist": "normal", "std": 1.0, "sigma": 2}, "sigma: unknown key"),
    ],
)
def test_bad_specs_refused(spec, msg):
    with pytest.raises(ConfigError, match=msg):
        sample(spec, [0.0, 0.0, 0.0], np.random.default_rng(0), "p")


# ------------------------------------------------------------------ campaign files, paths, seeds
def _campaign(tmp_path, dispersions, scenario=TERMINAL, **extra):
    doc = {"name": "t", "scenario": scenario, "seed": 5, "runs": 3, "dispersions": dispersions, **extra}
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(doc))
    return str(p)


@pytest.mark.parametrize(
    "path",
    [
        "modules.dke.params.slosh.damping",
        "vehicle.dry_mass",
        "modules.xyz.params.a",
        "modules.dke.params.slosh.damping_ratio.x",
        "nosuchkey",
    ],
)
def test_bad_path_refused_naming_it(tmp_path, path):
    with pytest.raises(ConfigError) as ei:
        C.load_campaign(_campaign(tmp_path, {path: {"dist": "normal", "std": 1.0}}))
    assert path in str(ei.value)


def test_bad_path_refused_by_the_cli_before_any_run(tmp_path):
    out = tmp_path / "out"
    r = atlas(
        "mc",
        _campaign(tmp_path, {"vehicle.dry_mas_kg": {"dist": "normal", "std": 1.0}}),
        "--runs",
        "2",
        "--out",
        str(out),
        timeout=120,
    )
    assert r.returncode == 2
    assert "vehicle.dry_mas_kg" in r.stderr
    assert not (out / "runs").exists()


def test_schema_paths_absent_from_the_scenario_are_accepted(tmp_path):
    camp = C.load_campaign(
        _campaign(
            tmp_path,
            {
                "modules.sen.params.imu.gyro_bias_deg_ph": {"dist": "normal", "std": 0.1},
                "vehicle.rcs_isp_s": {"dist": "normal", "std": 1.0},
            },
        )
    )
    raw, seed, values = C.run_mapping(camp, 2)
    assert (
        raw["modules"]["sen"]["params"]["imu"]["gyro_bias_deg_ph"] == values["modules.sen.params.imu.gyro_bias_deg_ph"]
    )
    assert raw["seed"] == seed == C.run_seed(5, 2)
    assert abs(values["vehicle.rcs_isp_s"] - 220.0) < 10.0  # around the Vehicle default


def test_a_list_element_is_dispersed_as_set_names_it(tmp_path):
    # GIVEN a dispersion and a fixed value on list elements, named by index as --set names them
    path = "vehicle.main_propellant_kg.0"
    camp = C.load_campaign(
        _campaign(tmp_path, {path: {"dist": "normal", "std": 2.0}}, set={"vehicle.main_propellant_kg.1": 150.0})
    )
    raw, _seed, values = C.run_mapping(camp, 1)
    # THEN run 1's scenario holds the drawn element and the fixed one, and the others as they were
    props = raw["vehicle"]["main_propellant_kg"]
    nominal = C.nominal_value(C.load_campaign(_campaign(tmp_path, {})).scenario_raw, path)
    assert props[0] == values[path] and abs(values[path] - nominal) < 10.0 and props[1] == 150.0
    assert C.run_draws(camp, 1)[3][path] == pytest.approx(values[path] - nominal)
    # AND an index beyond the list is refused naming the path
    with pytest.raises(ConfigError, match="main_propellant_kg.9"):
        C.load_campaign(_campaign(tmp_path, {"vehicle.main_propellant_kg.9": {"dist": "normal", "std": 1.0}}))


def test_dispersed_value_of_the_wrong_type_refused(tmp_path):
    with pytest.raises(ConfigError, match="enabled"):
        C.load_campaign(_campaign(tmp_path, {"modules.dke.params.slosh.enabled": {"dist": "choice", "values": [3]}}))


def test_seeds_stable_independent_and_per_parameter(tmp_path):
    a = C.load_campaign(_campaign(tmp_path, {"vehicle.dry_mass_kg": {"dist": "normal", "std": 10.0}}))
    seeds = [C.run_seed(a.seed, k) for k in range(50)]
    assert len(set(seeds)) == 50 and all(0 <= s < 2**31 for s in seeds)
    assert C.run_seed(a.seed, 7) == C.run_seed(a.seed, 7) != C.run_seed(a.seed + 1, 7)
    v1 = C.dispersed_values(a, 3)
    b = C.load_campaign(
        _campaign(
            tmp_path,
            {
                "vehicle.dry_mass_kg": {"dist": "normal", "std": 10.0},
                "vehicle.engine_isp_s": {"dist": "normal", "std": 1.0},
            },
        )
    )
    assert C.dispersed_values(b, 3)["vehicle.dry_mass_kg"] == v1["vehicle.dry_mass_kg"]


def test_plain_scenario_is_a_campaign_without_dispersions():
    camp = C.load_campaign(FALLING)
    assert camp.dispersions == {} and camp.seed == 7
    raw, seed, values = C.run_mapping(camp, 0)
    assert values == {} and raw["seed"] == seed


def test_shipped_campaign_files_load():
    for name in ("nominal_mc", "divert_mc", "terminal_mc"):
        camp = C.load_campaign(os.path.join(ROOT, "campaigns", f"{name}.yaml"))
        assert camp.dispersions and camp.runs >= 1


# ------------------------------------------------------------------ statistics
def test_confidence_intervals_against_known_values():
    # Wilson (1927) and Clopper-Pearson for 8 successes in 10 (textbook values)
    np.testing.assert_allclose(wilson_interval(8, 10), (0.4902, 0.9433), atol=1e-4)
    np.testing.assert_allclose(clopper_pearson_interval(8, 10), (0.4439, 0.9748), atol=1e-4)
    # all successes: CP lower bound is (alpha/2)^(1/n); none: Wilson upper is z^2 / (n + z^2)
    assert clopper_pearson_interval(10, 10) == pytest.approx((0.025**0.1, 1.0))
    z2 = 1.959963984540054**2
    assert wilson_interval(0, 10)[1] == pytest.approx(z2 / (10 + z2))


def test_sigma_ellipse_axes():
    rng = np.random.default_rng(0)
    xy = rng.standard_normal((20000, 2)) * [3.0, 1.0]
    e = sigma_ellipse(xy, 2.0)
    assert np.abs(e[:, 0]).max() == pytest.approx(6.0, rel=0.03)
    assert np.abs(e[:, 1]).max() == pytest.approx(2.0, rel=0.03)


# ------------------------------------------------------------------ small campaigns
@pytest.fixture(scope="module")
def terminal_campaign(tmp_path_factory):
    """Runs 0-2 of campaigns/terminal_mc.yaml on 2 workers (run 1's bag kept, as named in
    keep_bags)."""
    from atlas_sim.montecarlo.engine import run_campaign

    camp = C.load_campaign(os.path.join(ROOT, "campaigns", "terminal_mc.yaml"))
    out = str(tmp_path_factory.mktemp("terminal_mc") / "mc")
    s = run_campaign(camp, 3, out, workers=2, progress=False)
    import pandas as pd

    return camp, out, s, pd.read_parquet(os.path.join(out, "campaign.parquet"))


def test_campaign_table_summary_plots_retention_and_rerun(terminal_campaign):
    from atlas_sim.montecarlo.engine import rerun

    # GIVEN the terminal campaign, 3 runs on 2 workers, run 1's bag named in keep_bags
    camp, out, s, df = terminal_campaign
    for col in (
        "run",
        "seed",
        "status",
        "outcome",
        "success",
        "failure_reason",
        "td_v_vertical_mps",
        "td_v_horizontal_mps",
        "td_tilt_deg",
        "td_miss_m",
        "td_x_m",
        "td_y_m",
        "propellant_used_kg",
        "nav_position_m",
        "nav_velocity_mps",
        "nav_attitude_deg",
        "digest",
        "d:vehicle.dry_mass_kg",
        "d:modules.dke.params.dispersion.dr_L_m[2]",
    ):
        assert col in df.columns, col
    assert list(df["run"]) == [0, 1, 2]
    assert list(df["seed"]) == [C.run_seed(camp.seed, k) for k in range(3)]
    assert s["runs"] == 3 and 0.0 <= s["success_ci95_wilson"][0] <= s["success_rate"] <= s["success_ci95_wilson"][1]
    assert "td_miss_m" in s["percentiles"]
    for name in ("landing_dispersion", "touchdown_velocity", "propellant"):
        assert os.path.getsize(os.path.join(out, f"{name}.png")) > 1000
    # THEN every run's summary is kept; bags only for run 1 (named) and for failed runs
    for k in range(3):
        rd = os.path.join(out, "runs", f"run_{k:05d}")
        assert os.path.exists(os.path.join(rd, "summary.json"))
        assert os.path.isdir(os.path.join(rd, "bag")) == (k == 1 or not bool(df["success"][k]))
    # AND --rerun 2 reproduces run 2's digest
    res = rerun(camp, 2, out)
    assert res["digest"] == df["digest"][2] and res["matches"] is True


def test_table_holds_each_deviation_beside_its_value(terminal_campaign):
    # GIVEN the nominal values as the scenario file states them
    _camp, _out, _s, df = terminal_campaign
    with open(TERMINAL) as fh:
        scen = yaml.safe_load(fh)
    disp = scen["modules"]["dke"]["params"]["dispersion"]
    nominal = {
        "modules.dke.params.dispersion.dr_L_m": disp["dr_L_m"],
        "modules.dke.params.dispersion.dv_L_mps": disp["dv_L_mps"],
        "vehicle.dry_mass_kg": [scen["vehicle"]["dry_mass_kg"]],
    }
    cols = list(df.columns)
    for path, nom in nominal.items():
        for i, x in enumerate(nom):
            suffix = f"[{i}]" if len(nom) > 1 else ""
            # THEN each deviation is its absolute value minus the nominal, in the column beside it
            np.testing.assert_allclose(df[f"dev:{path}{suffix}"], df[f"d:{path}{suffix}"] - x, rtol=0, atol=1e-9)
        first_dev, last_abs = (
            (f"dev:{path}[0]", f"d:{path}[{len(nom) - 1}]") if len(nom) > 1 else (f"dev:{path}", f"d:{path}")
        )
        assert cols.index(first_dev) == cols.index(last_abs) + 1
    assert df["d:modules.dke.params.dispersion.dr_L_m[0]"].abs().min() > 6e5  # absolute
    assert df["dev:modules.dke.params.dispersion.dr_L_m[0]"].abs().max() < 20.0  # sampled: std 2 m
    # AND an attitude deviation is the rotation drawn: nominal (x) delta gives the absolute value
    att, nom = "modules.dke.params.dispersion.dattitude_B_deg", disp["dattitude_B_deg"]
    for _, r in df.iterrows():
        delta = [r[f"dev:{att}.rotvec_deg[{i}]"] for i in range(3)]
        q = qmul(quat_from_rotvec(np.radians(nom)), quat_from_rotvec(np.radians(delta)))
        np.testing.assert_allclose(np.degrees(rotvec_from_quat(q)), [r[f"d:{att}[{i}]"] for i in range(3)], atol=1e-9)
        assert r[f"dev:{att}.angle_deg"] == pytest.approx(np.linalg.norm(delta))


def test_failed_runs_end_in_the_table_with_reason_and_bag(tmp_path):
    from atlas_sim.montecarlo.engine import run_campaign

    # GIVEN a falling scenario whose DKE raises at 1 s, dispersed in its start height (raw path)
    with open(FALLING) as fh:
        raw = yaml.safe_load(fh)
    raw["modules"]["dke"]["params"]["fail_at_s"] = 1.0
    scen = tmp_path / "failing.yaml"
    scen.write_text(yaml.safe_dump(raw))
    camp = C.load_campaign(
        _campaign(
            tmp_path, {"modules.dke.params.h0_m": {"dist": "uniform", "low": 40.0, "high": 60.0}}, scenario=str(scen)
        )
    )
    out = str(tmp_path / "mc")
    s = run_campaign(camp, 3, out, workers=2, progress=False)
    import pandas as pd

    df = pd.read_csv(os.path.join(out, "campaign.csv"), keep_default_na=False)
    assert s["successes"] == 0 and list(df["outcome"]) == ["aborted"] * 3
    assert all("injected failure" in r for r in df["failure_reason"])
    assert all(os.path.isdir(b) for b in df["bag"])
    assert ((df["d:modules.dke.params.h0_m"] >= 40.0) & (df["d:modules.dke.params.h0_m"] <= 60.0)).all()


def test_a_run_flown_without_its_bag_has_the_summary_of_the_run_with_it(tmp_path):
    # GIVEN run 1 of the terminal campaign, flown as a worker flies it without a bag and with one
    from atlas_sim.montecarlo import runner
    from atlas_sim.montecarlo.engine import make_spec

    spec = make_spec(C.load_campaign(os.path.join(ROOT, "campaigns", "terminal_mc.yaml")), 1, set())
    bagless, per_step, why, _tb = runner.fly(spec, str(tmp_path / "without"), bag=False)
    with_bag, per_step_bag, _why, _tb = runner.fly(spec, str(tmp_path / "with"), bag=True)
    # THEN the run without a bag wrote nothing, and both summaries say the same but for the times
    assert not why and not (tmp_path / "without").exists()
    from atlas_sim.bag.recorder import bag_digest

    assert bag_digest(str(tmp_path / "with" / "bag")) == with_bag["digest"] == bagless["digest"]
    timed = ("wall_s", "compute_s", "bag")
    assert {k: v for k, v in bagless.items() if k not in timed} == {k: v for k, v in with_bag.items() if k not in timed}
    assert {m: len(d["compute_ns"]) for m, d in per_step.items()} == {
        m: len(d["compute_ns"]) for m, d in per_step_bag.items()
    }


def test_api_mc_is_the_campaign_the_command_line_runs(tmp_path, capsys):
    # GIVEN the falling scenario as a campaign, 2 runs in this process, through the API
    import atlas_sim.api as atlas

    table = atlas.mc(FALLING, runs=2, workers=0, out=str(tmp_path / "mc"), set={"modules.dke.params.h0_m": 50.0})
    # THEN the table comes with its summary and folder, and the API prints nothing on stdout
    assert list(table["run"]) == [0, 1] and table.attrs["out"] == str(tmp_path / "mc")
    assert table.attrs["summary"]["runs"] == 2 and table.attrs["summary"]["campaign"] == "falling"
    assert capsys.readouterr().out == ""
    # AND a refused campaign is an AtlasError that names the cause, with no folder made
    with pytest.raises(atlas.AtlasError, match="campaign refused: --runs: expected a positive number"):
        atlas.mc(FALLING, runs=0, workers=0, out=str(tmp_path / "refused"))
    assert not (tmp_path / "refused").exists()


def test_campaign_on_an_existing_scheduler(tmp_path):
    # GIVEN a Dask scheduler started elsewhere (here: a LocalCluster of this test), WHEN the
    # campaign is given its address, THEN the runs go there and the table is complete
    from distributed import LocalCluster

    from atlas_sim.montecarlo.engine import run_campaign

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        s = run_campaign(
            C.load_campaign(FALLING), 2, str(tmp_path / "mc"), scheduler=cluster.scheduler_address, progress=False
        )
    assert s["runs"] == 2 and s["scheduler"] == cluster.scheduler_address
    assert s["outcomes"] and sum(s["outcomes"].values()) == 2


def _closed_loopback_port() -> int:
    import socket

    with socket.socket() as sk:  # a port nothing listens on: connecting is refused
        sk.bind(("127.0.0.1", 0))
        return sk.getsockname()[1]


def test_unreachable_scheduler_is_named_within_the_connect_timeout(monkeypatch):
    import time

    from atlas_sim.montecarlo.runner import CONNECT_TIMEOUT_S, SchedulerError, connect, connect_timeout_s

    monkeypatch.delenv("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", raising=False)
    assert connect_timeout_s() == CONNECT_TIMEOUT_S == 10.0  # not distributed's 30 s
    # GIVEN dask's connect timeout set to 2 s in its configuration (the environment)
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "2s")
    addr = f"tcp://127.0.0.1:{_closed_loopback_port()}"
    t0 = time.perf_counter()
    with pytest.raises(SchedulerError) as ei:
        connect(addr)
    # THEN the refusal comes within the timeout, naming the scheduler, the address and the cause
    assert time.perf_counter() - t0 < 2.0 + 1.5
    msg = str(ei.value)
    assert "\n" not in msg and f"Dask scheduler {addr} unreachable: connection refused" in msg
    assert time.perf_counter() - t0 < 1.5  # a refusing host is named at once, not after retries
    assert "connect timeout 2 s" in msg and "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT" in msg
    with pytest.raises(SchedulerError, match="unknown address scheme"):
        connect("foo://127.0.0.1:1")


def test_mc_with_a_refusing_scheduler_says_so_and_leaves_no_folder(tmp_path):
    addr = f"tcp://127.0.0.1:{_closed_loopback_port()}"
    out = tmp_path / "mc"
    r = atlas(
        "mc",
        TERMINAL,
        "--runs",
        "2",
        "--scheduler",
        addr,
        "--out",
        str(out),
        timeout=120,
        env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"},
    )
    assert r.returncode == 2
    err = [x for x in r.stderr.splitlines() if x.startswith("atlas mc: Dask")]
    assert err == [
        f"atlas mc: Dask scheduler {addr} unreachable: connection refused (connect timeout 2 s: "
        "dask's distributed.comm.timeouts.connect, e.g. DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=30s)"
    ]
    assert "Traceback" not in r.stderr and "None" not in r.stderr
    assert not out.exists()


def test_progress_bar_shows_the_time_left():
    import io

    from atlas_sim.montecarlo.runner import ProgressBar

    buf = io.StringIO()
    bar = ProgressBar(4, stream=buf, width=8)
    bar.t0 -= 10.0  # 10 s elapsed after the first run ...
    bar.update(failed=True)
    line = buf.getvalue()
    assert "1/4 runs" in line and "1 failed" in line and "[##......]" in line
    assert "ETA 00:00:30" in line  # ... so 3 runs left take 30 s


def test_run_summary_filter_health_matches_the_bag(terminal_campaign):
    # GIVEN run 1's kept bag, decoded message by message with rosbags (not the summary's path)
    from tests.helpers import read_topics

    _camp, out, _s, df = terminal_campaign
    rd = os.path.join(out, "runs", "run_00001")
    with open(os.path.join(rd, "summary.json")) as fh:
        health = __import__("json").load(fh)["filter_health"]
    got = read_topics(os.path.join(rd, "bag"), ["/atlas/dke/truth", "/atlas/gnc/telemetry"])
    last = got["/atlas/gnc/telemetry"][-1][1]
    # THEN the per-sensor counts are those of the last telemetry, by name, in the summary and the table
    assert list(health["sensors"]) == list(last.sensor_names)
    for name, a, r in zip(last.sensor_names, last.accepted, last.rejected):
        assert (health["sensors"][name]["accepted"], health["sensors"][name]["rejected"]) == (a, r)
        assert (df[f"accepted:{name}"][1], df[f"rejected:{name}"][1]) == (a, r)
    # the dispersed attitude (0.2 deg against a 0.05 deg prior) does not lock the star tracker out
    st = health["sensors"]["star_tracker"]
    assert st["accepted"] > 100 and st["rejected_frac"] < 0.10
    # AND the fraction inside 3 sigma (all three axes; I for position and velocity, B for
    # attitude) is the count over the samples at equal stamps
    truth = {t: m for t, m in got["/atlas/dke/truth"]}
    inside = {"position": [], "velocity": [], "attitude": []}
    for t, m in got["/atlas/gnc/telemetry"]:
        if t not in truth:
            continue
        tr, sig = truth[t], np.sqrt(np.asarray(m.cov_diag[:9]))
        dth = rotvec_from_quat(qmul(qconj(np.asarray(m.q_ib_est)), np.asarray(tr.q_ib)))
        for key, err, s in (
            ("position", np.asarray(m.r_bi_i_est_m) - tr.r_bi_i_m, sig[0:3]),
            ("velocity", np.asarray(m.v_bi_i_est_mps) - tr.v_bi_i_mps, sig[3:6]),
            ("attitude", dth, sig[6:9]),
        ):
            inside[key].append(bool(np.all(np.abs(err) <= 3.0 * s)))
    assert health["inside_3sigma"]["samples"] == len(inside["position"]) > 100
    for key, flags in inside.items():
        assert health["inside_3sigma"][key] == pytest.approx(np.mean(flags), abs=1e-12), key
        assert df[f"nav_in3sigma_{key}"][1] == pytest.approx(np.mean(flags), abs=1e-12)


def test_campaign_warns_of_a_landing_with_a_sensor_rejected_most_of_the_time(terminal_campaign, tmp_path):
    # GIVEN runs 0-2 of terminal_mc, healthy: every run lands with each sensor mostly accepted,
    # so the campaign warns of nothing
    from atlas_sim.api import load_campaign
    from atlas_sim.montecarlo.cli import _fmt_summary
    from atlas_sim.montecarlo.engine import run_campaign

    _camp, _out, s0, df0 = terminal_campaign
    assert (df0["outcome"] == "landed").all() and s0["warnings"] == []
    # WHEN the star tracker is biased by 3 deg from 30 s on (FDIR isolates it, the vehicle
    # lands on the gyros, the craters and the ranging sensors)
    fault = [{"unit": "star_tracker", "mode": "bias", "at_s": 30.0, "magnitude": [3.0, 0.0, 0.0]}]
    camp = load_campaign(os.path.join(ROOT, "campaigns", "terminal_mc.yaml"), set={"faults": fault})
    out = str(tmp_path / "mc")
    s = run_campaign(camp, 2, out, workers=0, progress=False)
    import pandas as pd

    df = pd.read_parquet(os.path.join(out, "campaign.parquet"))
    with open(os.path.join(out, "summary.json")) as fh:
        saved = __import__("json").load(fh)
    # THEN the campaign summary names the runs that landed with it rejected, their seeds, the
    # sensor and the fraction
    expect = []
    for k in range(2):
        if df["outcome"][k] != "landed":
            continue
        n, a = int(df["rejected:star_tracker"][k]), int(df["accepted:star_tracker"][k])
        assert n > 100 and n > a
        expect.append(
            {
                "run": k,
                "seed": C.run_seed(camp.seed, k),
                "sensor": "star_tracker",
                "rejected": n,
                "updates": n + a,
                "rejected_frac": n / (n + a),
                "text": f"run {k} (seed {C.run_seed(camp.seed, k)}) landed with star_tracker rejected at {n} of "
                f"its {n + a} updates ({100 * n / (n + a):.0f} %)",
            }
        )
    assert expect, "no run landed with the biased star tracker"
    assert saved["warnings"] == s["warnings"]
    assert [{**w, "rejected_frac": pytest.approx(w["rejected_frac"])} for w in s["warnings"]] == expect
    # AND the terminal says so, one line a run
    lines = [x for x in _fmt_summary(s).splitlines() if "WARNING" in x]
    assert lines == [f"  WARNING: {e['text']}" for e in expect]


@pytest.mark.parametrize("name", ["landing_dispersion", "touchdown_velocity", "propellant"])
def test_campaign_figures_read_at_a_glance(terminal_campaign, name):
    # GIVEN the campaign table of real runs WHEN a campaign figure is drawn as mc saves it
    from atlas_sim.montecarlo import plots
    from tests.figcheck import assert_reads_at_a_glance, draw

    _camp, _out, _s, df = terminal_campaign
    fig, renderer = draw(plots.PLOTS[name](df, None))
    # THEN units, nothing cut, one legend entry per trace; the title counts the runs and failures
    assert_reads_at_a_glance(fig, renderer, name)
    failed = int((~df["success"]).sum())
    assert f"{len(df)} runs, {failed} failed" in fig.axes[0].get_title()
    if name == "landing_dispersion":
        # the touchdown points are the table's, in the unit the axis names
        ax = fig.axes[0]
        unit = ax.get_xlabel().split("[")[1].rstrip("]")
        k = {"km": 1e3, "m": 1.0, "cm": 1e-2, "mm": 1e-3}[unit]
        pts = np.vstack([np.column_stack(line.get_data()) for line in ax.lines if "touchdown" in line.get_label()])
        np.testing.assert_allclose(np.sort(pts[:, 0]), np.sort(df["td_x_m"].to_numpy() / k))
    if name == "touchdown_velocity":
        ax = fig.axes[0]
        assert ax.get_xlim()[0] == 0.0 and ax.get_xlim()[1] > 0.5 and ax.get_ylim()[1] > 1.5  # both limits shown
