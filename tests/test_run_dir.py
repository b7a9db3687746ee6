"""The run directory of a new run: one naming rule and one refusal for the command line and the API.

Truth is the rule as the README states it: ``runs/<scenario>-<YYYYmmdd-HHMMSS>-<pid>-<n>``
under ``$ATLAS_RUNS_DIR`` when set, a directory holding a run refused, ``logs/`` prepared for
every mode that starts node processes.
"""

import os
import re
import time

import pytest

import atlas_sim.api as atlas
from atlas_sim.run.rundir import RUNS_DIR, RunDirTaken, default_run_dir, new_run_dir
from tests.helpers import ROOT, atlas as atlas_cli


def test_the_default_name_is_scenario_time_pid_and_a_serial(monkeypatch, tmp_path):
    monkeypatch.delenv("ATLAS_RUNS_DIR", raising=False)
    before = time.strftime("%Y%m%d-%H%M%S")
    a, b = default_run_dir("nominal"), default_run_dir("nominal")
    after = time.strftime("%Y%m%d-%H%M%S")
    assert RUNS_DIR == os.path.join(ROOT, "runs")
    for path in (a, b):
        assert os.path.dirname(path) == RUNS_DIR
        m = re.fullmatch(r"nominal-(\d{8}-\d{6})-(\d+)-(\d+)", os.path.basename(path))
        assert m and before <= m.group(1) <= after and int(m.group(2)) == os.getpid()
    assert int(b.rsplit("-", 1)[1]) == int(a.rsplit("-", 1)[1]) + 1  # never the same directory
    monkeypatch.setenv("ATLAS_RUNS_DIR", str(tmp_path / "elsewhere"))
    assert os.path.dirname(default_run_dir("nominal")) == str(tmp_path / "elsewhere")


def test_a_new_run_dir_is_prepared_for_its_mode(monkeypatch, tmp_path):
    monkeypatch.setenv("ATLAS_RUNS_DIR", str(tmp_path / "runs"))
    out = new_run_dir(None, "terminal", "composed")
    assert os.path.dirname(out) == str(tmp_path / "runs") and os.path.isdir(out)
    assert not os.path.exists(os.path.join(out, "logs"))
    for mode in ("hybrid", "distributed"):
        assert os.path.isdir(os.path.join(new_run_dir(str(tmp_path / mode), "terminal", mode), "logs"))


def test_a_directory_holding_a_run_is_refused_by_both_front_ends(tmp_path):
    (tmp_path / "run" / "bag").mkdir(parents=True)
    with pytest.raises(RunDirTaken, match=f"^{re.escape(str(tmp_path / 'run'))} already holds a run$"):
        new_run_dir(str(tmp_path / "run"), "terminal", "composed")
    with pytest.raises(atlas.AtlasError, match="already holds a run; choose another out"):
        atlas.run("scenarios/terminal.yaml", out=str(tmp_path / "run"))
    r = atlas_cli("run", "scenarios/terminal.yaml", "--mode", "composed", "--out", str(tmp_path / "run"), timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == f"atlas: {tmp_path / 'run'} already holds a run; choose another --out"
