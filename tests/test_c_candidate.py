"""The C candidate GNC (examples/c_candidate_gnc): built with CMake on rcl, flies terminal.yaml as a
lockstep node, replays against its own bag, and a misbehaving build of it is caught by the master."""

import json
import os
import shutil
import subprocess

import pytest

from tests.helpers import ROOT, atlas, other_vehicle, read_topics, readme_mismatches, summary

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
EXAMPLE = os.path.join(ROOT, "examples", "c_candidate_gnc")
GNC_OUTPUTS = ("/atlas/gnc/me_cmd", "/atlas/gnc/rcs_cmd", "/atlas/gnc/telemetry")

if not (shutil.which("cc") or shutil.which("gcc")) or not shutil.which("cmake"):
    reason = "no C compiler (cc/gcc) on PATH" if not (shutil.which("cc") or shutil.which("gcc")) else "no cmake on PATH"
    print(f"tests/test_c_candidate.py skipped: {reason}")
    pytest.skip(reason, allow_module_level=True)


def build(*args):
    r = atlas("build-example", "c_candidate_gnc", *args, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    exe = r.stdout.strip().splitlines()[-1]
    assert os.access(exe, os.X_OK), exe
    return exe


@pytest.fixture(scope="module")
def exe():
    path = build()
    assert path == os.path.join(EXAMPLE, "build", "c_candidate_gnc")
    return path


@pytest.fixture(scope="module")
def c_run(exe, tmp_path_factory):
    out = tmp_path_factory.mktemp("c_candidate") / "run"
    r = atlas("run", TERMINAL, "--gnc-command", exe, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr + (out / "logs" / "gnc.log").read_text()
    return out


def test_the_node_is_a_native_program_that_runs_no_python(exe):
    with open(exe, "rb") as fh:
        assert fh.read(4) == b"\x7fELF"
    # libpython is linked (the wheels' librcl needs its symbols) but the node never starts an interpreter
    undefined = subprocess.run(["nm", "-D", "--undefined-only", exe], capture_output=True, text=True).stdout
    assert "Py_" not in undefined and "PyRun" not in undefined
    for src in ("main.c", "gnc_core.c", "vehicle_data.c", "json.c"):
        text = open(os.path.join(EXAMPLE, src)).read()
        assert "Python.h" not in text and "Py_Initialize" not in text


def test_a_missing_header_is_named_in_one_line(tmp_path):
    r = atlas(
        "build-example",
        "c_candidate_gnc",
        f"-DATLAS_MSGS_PREFIX={tmp_path / 'nowhere'}",
        "--build-dir",
        str(tmp_path / "b"),
        timeout=120,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing header atlas_msgs/msg/done.h" in lines[0], r.stderr


def test_a_missing_compiler_or_cmake_is_named_in_one_line(tmp_path):
    import sys

    env = {**os.environ, "PATH": str(tmp_path)}  # neither cmake nor cc on it
    r = subprocess.run(
        [sys.executable, "-m", "atlas_sim.cli", "build-example", "c_candidate_gnc", "--build-dir", str(tmp_path / "b")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no cmake on PATH" in lines[0], r.stderr


def test_c_candidate_lands_terminal_within_the_criteria(c_run):
    s = summary(c_run)
    assert s["mode"] == "distributed"
    assert s["outcome"] == "landed", s.get("reason")
    td = s["touchdown"]
    assert td["within_criteria"], td
    assert abs(td["v_vertical_mps"]) <= 1.5 and td["v_horizontal_mps"] <= 0.5 and td["tilt_deg"] <= 5.0
    assert td["miss_m"] < 10.0
    assert s["act_faults"] == 0 and s["lost"] == {}
    assert s["nav_error"]["position_m"] < 5.0  # from its own telemetry, against the truth
    assert (c_run / "vehicle_data.json").exists()
    log = (c_run / "logs" / "gnc.log").read_text()
    assert "c_candidate_gnc: module gnc" in log


def test_readme_figures_are_the_runs(c_run):
    from tests.test_candidate_gnc import LANDING, landing_figures

    s = summary(c_run)
    assert s["seed"] == 1 and s["mode"] == "distributed"
    pattern = r"Measured \(seed 1, distributed, `./atlas run scenarios/terminal.yaml --gnc-command ...`\): " + LANDING
    assert not readme_mismatches(os.path.join(EXAMPLE, "README.md"), pattern, landing_figures(s))


def test_c_candidate_in_hybrid_mode_gives_the_distributed_bag(exe, c_run, tmp_path):
    # hybrid: the built-in modules composed in one process, only the C node over DDS, same lockstep
    out = tmp_path / "hybrid"
    r = atlas("run", TERMINAL, "--mode", "composed", "--gnc-command", exe, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    s, d = summary(out), summary(c_run)
    assert s["mode"] == "hybrid"
    assert s["outcome"] == "landed" and s["touchdown"]["within_criteria"], s
    assert s["messages"] == d["messages"]
    # every message byte for byte, the derived visualisation topics included, and the digest
    from tests.test_protocol_hybrid import bag_messages

    h, b = bag_messages(out / "bag"), bag_messages(c_run / "bag")
    for tp in sorted(set(h) | set(b)):
        assert h.get(tp) == b.get(tp), tp
    assert s["digest"] == d["digest"]
    assert "c_candidate_gnc: module gnc" in (out / "logs" / "gnc.log").read_text()


def test_c_candidate_bag_follows_the_lockstep_contract(c_run):
    got = read_topics(c_run / "bag", (*GNC_OUTPUTS, "/clock"))
    t_end = got["/clock"][-1][0]
    me, rcs, tel = (got[t] for t in GNC_OUTPUTS)
    assert [t for t, _ in me] == list(range(0, t_end + 1, 250_000_000))  # one per due instant
    assert [t for t, _ in rcs] == [t for t, _ in me]
    assert [t for t, _ in tel] == list(range(0, t_end + 1, 125_000_000))
    for t, m in me:
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
        assert list(m.on) == [True, False, True]  # the post-staging pair of the ICD
        assert 0.5 <= m.throttle[0] <= 1.0
    assert all(0.0 <= x <= 0.25 for _, m in rcs for x in m.on_time_s)
    assert {m.mode_name for _, m in tel} == {"approach", "terminal"}


def test_c_candidate_bag_analyses(c_run, tmp_path):
    r = atlas("analyze", str(c_run), "--out", str(tmp_path / "an"), "--no-plots", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((tmp_path / "an" / "metrics.json").read_text())
    assert m["summary"]["outcome"] == "landed"
    assert set(GNC_OUTPUTS) <= set(m["topics_present"])


def test_c_candidate_replays_against_its_own_bag_without_divergence(exe, c_run, tmp_path):
    r = atlas(
        "replay",
        str(c_run / "bag"),
        "--node",
        "gnc",
        "--command",
        exe,
        "--json",
        str(tmp_path / "rep.json"),
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    rep = json.loads((tmp_path / "rep.json").read_text())
    assert rep.get("divergence") is None


def test_c_candidate_flies_another_vehicle_from_its_data_file(exe, tmp_path):
    # GIVEN the terminal scenario with engines reordered and another RCS (docs/ICD.md data change)
    # WHEN the same binary flies it THEN it fires the new post-staging pair and still lands
    out = tmp_path / "run"
    r = atlas("run", other_vehicle(tmp_path), "--gnc-command", exe, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    s = summary(out)
    assert s["outcome"] == "landed" and s["touchdown"]["within_criteria"], s
    data = json.loads((out / "vehicle_data.json").read_text())
    assert data["main_engines"]["staging"]["after_S2"] == [1, 2] and data["rcs"]["thrust_N"] == 260.0
    me = read_topics(out / "bag", ("/atlas/gnc/me_cmd",))["/atlas/gnc/me_cmd"]
    assert {tuple(m.on) for _, m in me} == {(False, True, True)}


def test_c_and_python_candidates_agree_to_rounding(c_run, tmp_path):
    # independent implementation: the Python candidate (numpy) replayed against the C node's bag
    # gives the same outputs to rounding (the two share laws, not code)
    r = atlas(
        "replay",
        str(c_run / "bag"),
        "--node",
        "gnc",
        "--command",
        "python examples/candidate_gnc/candidate_gnc.py",
        "--rtol",
        "1e-6",
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_an_extra_message_from_a_misbehaving_build_is_caught(tmp_path):
    bad = build("-DMISBEHAVE=extra", "--build-dir", str(tmp_path / "build"))
    out = tmp_path / "run"
    r = atlas("run", TERMINAL, "--gnc-command", bad, "--out", str(out), "--quiet", timeout=300)
    assert r.returncode != 0
    s = summary(out)
    assert s["outcome"] == "aborted"
    assert "gnc" in s["reason"] and "/atlas/gnc/me_cmd" in s["reason"], s["reason"]
    assert "MISBEHAVE=extra" in (out / "logs" / "gnc.log").read_text()
    read_topics(out / "bag", ("/clock",))  # the bag is closed and readable
