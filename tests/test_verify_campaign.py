"""Verification campaigns end to end: early stopping on a real campaign, a worker that
cannot see the campaign folder, budgets, resumption after a kill, Ctrl-C and SIGTERM.

The runs are the terminal scenario (~90 s descents) or the falling toy scenario of the
framework tests with a longer drop (tests/scenarios/falling.yaml, ~0.3 s per run), on a
LocalCluster of 2 workers unless said otherwise.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml

from atlas_sim.montecarlo import campaign as C
from tests.helpers import FALLING, ROOT, atlas, read_topics

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")


def _write(tmp_path, name, doc) -> str:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(p)


def _falling_campaign(tmp_path, runs=10, **extra) -> str:
    """The falling scenario with a 300-400 m drop (a few tenths of a second per run)."""
    with open(FALLING) as fh:
        raw = yaml.safe_load(fh)
    raw["t_max_s"] = 600
    scen = _write(tmp_path, "fall.yaml", raw)
    doc = {
        "name": "fall",
        "scenario": scen,
        "seed": 3,
        "runs": runs,
        "dispersions": {"modules.dke.params.h0_m": {"dist": "uniform", "low": 300.0, "high": 400.0}},
        **extra,
    }
    return _write(tmp_path, "fall_mc.yaml", doc)


def _journal(out) -> list[dict]:
    path = os.path.join(out, "summaries.jsonl")
    rows = []
    if os.path.exists(path):
        for line in open(path):
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass
    return rows


# ------------------------------------------------------------------ early stopping
def test_verify_stops_early_on_a_real_campaign(tmp_path):
    from atlas_sim.montecarlo.sequential import SequentialPlan

    # GIVEN the terminal campaign with two requirements: landing within the criteria
    # at 0.5 @ 0.9 (a zero-failure demonstration needs 4 runs), and a miss below 0.5 m
    # at 0.9 @ 0.9, which no run meets; budget 40 runs
    with open(os.path.join(ROOT, "campaigns", "terminal_mc.yaml")) as fh:
        doc = yaml.safe_load(fh)
    doc.update(
        scenario=TERMINAL,
        keep_bags=[],
        max_runs=40,
        requirements=[
            {"name": "landing", "metric": "landed within criteria", "require": "0.5 @ 0.9"},
            {"name": "pinpoint", "metric": "miss_m <= 0.5", "require": "0.9 @ 0.9"},
        ],
    )
    camp_path = _write(tmp_path, "tv.yaml", doc)
    out = str(tmp_path / "v")
    r = atlas("mc", camp_path, "--verify", "--out", out, "--quiet", timeout=600)
    # THEN the plan is stated up front, pinpoint is shown violated, landing met, and the
    # campaign stops long before the budget, with exit status 1 (a requirement violated)
    assert "zero-failure demonstration needs 4 runs" in r.stderr and "needs 22 runs" in r.stderr
    assert r.returncode == 1, r.stdout + r.stderr
    ver = json.load(open(os.path.join(out, "verification.json")))
    req = {e["name"]: e for e in ver["requirements"]}
    plan = SequentialPlan(0.5, 0.9, 40)
    assert req["landing"]["verdict"] == "met" and req["landing"]["runs_used"] == plan.first_met(0)
    assert req["landing"]["lower_bound"] >= 0.5
    assert req["pinpoint"]["verdict"] == "violated" and req["pinpoint"]["failures"] == req["pinpoint"]["runs_used"]
    assert req["pinpoint"]["upper_bound"] < 0.9
    df = pd.read_csv(os.path.join(out, "campaign.csv"), keep_default_na=False)
    assert len(df) < 20  # stopped early (budget 40)
    # AND the failing runs are listed with their seeds, their bags kept, the worst ones analysed
    camp = C.load_campaign(camp_path)
    fails = req["pinpoint"]["failing_runs"]
    assert [f["seed"] for f in fails] == [C.run_seed(camp.seed, f["run"]) for f in fails]
    k = fails[0]["run"]
    assert os.path.exists(os.path.join(out, "runs", f"run_{k:05d}", "bag", "metadata.yaml"))
    worst = req["pinpoint"]["worst_runs"]
    assert worst and worst[0]["bag"] and worst[0]["report"]
    assert os.path.exists(os.path.join(out, worst[0]["report"]))
    assert os.path.getsize(os.path.join(out, req["pinpoint"]["sensitivity_plot"])) > 1000
    assert req["pinpoint"]["sensitivity"] and "report.html" in os.listdir(out)
    # AND --rerun K reproduces the failing run's digest
    rr = atlas("mc", camp_path, "--out", out, "--rerun", str(k), timeout=300)
    assert rr.returncode == 0 and json.loads(rr.stdout)["matches"] is True


def test_budget_reached_is_undecided(tmp_path):
    camp = _falling_campaign(
        tmp_path, requirements=[{"name": "landing", "metric": "landed within criteria", "require": "0.99 @ 0.9"}]
    )
    out = str(tmp_path / "b")
    r = atlas("mc", camp, "--verify", "--max-runs", "3", "--out", out, "--quiet", timeout=300)
    assert r.returncode == 3, r.stderr
    assert "230 runs" in r.stderr and "UNDECIDED AT BUDGET after 3 runs" in r.stdout
    assert len(pd.read_csv(os.path.join(out, "campaign.csv"))) == 3


def test_verify_without_requirements_is_refused(tmp_path):
    r = atlas("mc", _falling_campaign(tmp_path), "--verify", "--out", str(tmp_path / "x"), timeout=120)
    assert r.returncode == 2 and "requirements" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------ no shared storage
def test_worker_that_cannot_see_the_campaign_folder(tmp_path):
    # GIVEN a scheduler, and one worker in its own mount namespace in which the campaign
    # folder is an empty tmpfs (what a worker on another host without shared storage sees)
    from distributed import Client, LocalCluster

    from atlas_sim.montecarlo.engine import run_campaign

    out = tmp_path / "campaign"
    out.mkdir()
    (out / "marker").write_text("client side")
    camp = C.load_campaign(_falling_campaign(tmp_path, runs=5, keep_bags=[0, 3]))
    with LocalCluster(n_workers=0, processes=True, dashboard_address=":0") as cluster:
        cmd = (
            f"mount -t tmpfs tmpfs {out} && exec {sys.executable} -m distributed.cli.dask_worker "
            f"{cluster.scheduler_address} --nthreads 1 --no-nanny --no-dashboard"
        )
        worker = subprocess.Popen(
            ["unshare", "-m", "--propagation", "private", "sh", "-c", cmd],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            with Client(cluster.scheduler_address) as client:
                client.wait_for_workers(1, timeout=60)
                seen = list(client.run(os.listdir, str(out)).values())
                assert seen == [[]]  # the worker sees an empty folder
                # WHEN the campaign runs there
                s = run_campaign(camp, 5, str(out), scheduler=cluster.scheduler_address, progress=False)
                assert list(client.run(os.listdir, str(out)).values()) == [[]]  # it wrote nothing there
        finally:
            worker.terminate()
            worker.wait(timeout=30)
    # THEN every row, summary and retained bag arrived in the client's folder
    df = pd.read_csv(out / "campaign.csv", keep_default_na=False)
    assert list(df["run"]) == [0, 1, 2, 3, 4] and set(df["status"]) == {"ok"} and s["successes"] == 5
    assert all(w.split(":")[1] != str(os.getpid()) for w in df["worker"])
    for k in range(5):
        rd = out / "runs" / f"run_{k:05d}"
        assert json.load(open(rd / "summary.json"))["digest"] == df["digest"][k]
        assert (rd / "bag").is_dir() == (k in (0, 3))
    got = read_topics(str(out / "runs" / "run_00003" / "bag"), ["/atlas/dke/truth"])
    assert len(got["/atlas/dke/truth"]) > 100
    assert json.load(open(out / "runs" / "run_00003" / "timing.json"))
    assert df["bag"][0].endswith("run_00000/bag") and df["bag"][1] == ""


# ------------------------------------------------------------------ kill, interrupt, resume
def _start(args, env_extra=None):
    env = dict(os.environ, **(env_extra or {}))
    return subprocess.Popen(
        [sys.executable, "-m", "atlas_sim.cli", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
    )


def _wait_rows(out, n, proc, timeout=180):
    t0 = time.monotonic()
    while len(_journal(out)) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "campaign too slow"
        time.sleep(0.1)


def _group_gone(pgid, timeout=30) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.2)
    return False


def test_resume_after_a_kill_does_not_rerun_finished_runs(tmp_path):
    camp = _falling_campaign(tmp_path, runs=12)
    out = str(tmp_path / "k")
    args = ["mc", camp, "--out", out, "--quiet"]
    # GIVEN a campaign killed (SIGKILL, client and workers) once 3 runs have finished
    p = _start(args)
    _wait_rows(out, 3, p)
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate()
    assert _group_gone(p.pid)
    before = {r["run"]: r for r in _journal(out)}
    assert 3 <= len(before) < 12
    # WHEN the same command runs again
    r = atlas(*args, timeout=300)
    # THEN it resumes: the finished runs are kept as they were, only the others run
    assert r.returncode == 0, r.stderr
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["resumed_with"] == len(before) and s["runs_this_invocation"] == 12 - len(before)
    rows = _journal(out)
    assert sorted(x["run"] for x in rows) == list(range(12))  # each run exactly once
    for x in rows:
        if x["run"] in before:
            assert x == before[x["run"]]
    df = pd.read_csv(os.path.join(out, "campaign.csv"), keep_default_na=False)
    assert list(df["run"]) == list(range(12)) and set(df["status"]) == {"ok"}
    assert list(df["seed"]) == [C.run_seed(3, k) for k in range(12)]


def test_another_campaign_in_the_folder_is_refused(tmp_path):
    out = str(tmp_path / "o")
    assert atlas("mc", _falling_campaign(tmp_path, runs=1), "--out", out, "--quiet", timeout=300).returncode == 0
    r = atlas("mc", _falling_campaign(tmp_path, runs=1), "--seed", "9", "--out", out, "--quiet", timeout=120)
    assert r.returncode == 2 and "another campaign" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("sig, to_group", [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_interrupt_writes_what_finished_and_resumes(tmp_path, sig, to_group):
    camp = _falling_campaign(tmp_path, runs=14)
    out = str(tmp_path / "i")
    args = ["mc", camp, "--out", out, "--quiet"]
    # GIVEN a running campaign; WHEN Ctrl-C reaches the whole process group (as in a
    # terminal), or SIGTERM the client alone
    p = _start(args)
    _wait_rows(out, 2, p)
    (os.killpg if to_group else os.kill)(p.pid, sig)
    stdout, stderr = p.communicate(timeout=120)
    # THEN exit 130, no traceback (neither atlas's nor Dask's), and the table, summary and
    # plots of the finished runs are written, the others marked "not run"
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr
    assert _group_gone(p.pid)
    df = pd.read_csv(os.path.join(out, "campaign.csv"), keep_default_na=False)
    finished = {r["run"] for r in _journal(out)}
    assert list(df["run"]) == list(range(14))
    assert set(df[df["status"] == "not run"]["run"]) == set(range(14)) - finished and len(finished) < 14
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["runs"] == len(finished) and s["not_run"] == 14 - len(finished) and "interrupted" in s["stopped"]
    for name in ("landing_dispersion", "touchdown_velocity", "propellant"):
        assert os.path.getsize(os.path.join(out, f"{name}.png")) > 1000
    # AND the campaign resumes to completion
    r = atlas(*args, timeout=300)
    assert r.returncode == 0, r.stderr
    df = pd.read_csv(os.path.join(out, "campaign.csv"), keep_default_na=False)
    assert set(df["status"]) == {"ok"} and len(df) == 14


def test_max_wall_stops_and_marks_the_rest_not_run(tmp_path):
    camp = _falling_campaign(tmp_path, runs=2000)  # far more than 3 s of runs
    out = str(tmp_path / "w")
    r = atlas("mc", camp, "--out", out, "--quiet", "--max-wall", "3", timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["not_run"] > 0 and "--max-wall" in s["stopped"] and s["runs"] + s["not_run"] == 2000
