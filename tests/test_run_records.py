"""What a run leaves behind and says: scenario.yaml and params.yaml (the same text as the bag's
metadata), ``--plan --params``, the events in words at the end of the run and in report.html, and
a stderr free of library warnings.

Truth for the parameters is the params dataclasses themselves (their defaults, nested defaults
included) and the scenario loader's typed params, rebuilt from the written text. Truth for the
events is the bag, read with rosbags.
"""

import json
import os

import pytest
import yaml

from atlas_core.config import build
from tests.helpers import ROOT, atlas, read_topics, run_records

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
# a change that leaves the flight as it is (a touchdown criterion of the DKE's classification)
SETS = ("--set", "modules.dke.params.touchdown.tilt_max_deg=6.0")


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``./atlas run scenarios/terminal.yaml --mode composed --set ...`` (lands), then ``./atlas analyze``."""
    out = tmp_path_factory.mktemp("records") / "run"
    run = atlas("run", TERMINAL, "--mode", "composed", "--out", str(out), "--quiet", *SETS, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    analyze = atlas("analyze", str(out), "--out", str(out / "analysis"), timeout=300)
    assert analyze.returncode == 0, analyze.stdout + analyze.stderr
    return out, run, analyze


def test_a_composed_run_writes_the_scenario_as_run(cli_run):
    out, _run, _an = cli_run
    scenario_text, _params = run_records(out)
    raw = yaml.safe_load(scenario_text)
    assert raw["modules"]["dke"]["params"]["touchdown"]["tilt_max_deg"] == 6.0  # the --set
    assert raw["seed"] == 1 and raw["name"] == "terminal"


def test_params_yaml_holds_every_default_and_the_override(cli_run):
    from atlas_dke.params import Params
    from atlas_gnc.params import Params as GncParams
    from atlas_sim.run.scenario import load

    out, _run, _an = cli_run
    _scenario, params_text = run_records(out)
    mods = yaml.safe_load(params_text)["modules"]
    assert list(mods) == ["dke", "sen", "gnc", "act"]
    assert mods["gnc"]["class"] == "atlas_gnc.module:GncModule"
    gnc = mods["gnc"]["params"]
    # a default the scenario never mentions, nested inside a default (Control.terminal's own 0.8,
    # not PhaseGains' 0.4), as the dataclass holds it
    assert gnc["control"]["terminal"]["vertical"]["kd"] == GncParams().control.terminal.vertical.kd == 0.8
    assert gnc["start_mode"] == "approach" and gnc["divert"]["enabled"] is False  # the scenario's
    dke = mods["dke"]["params"]
    assert dke["touchdown"]["tilt_max_deg"] == 6.0  # the --set
    assert dke["integrator"]["max_step_s"] == Params().integrator.max_step_s
    # the text rebuilds the very params every module was built with
    scen = load(str(out / "scenario.yaml"))
    for m in scen.modules:
        assert build(type(m.config), mods[m.name]["params"], f"modules.{m.name}.params") == m.config, m.name


def test_plan_params_prints_the_run_text_and_starts_nothing(cli_run, tmp_path):
    out, _run, _an = cli_run
    _scenario, params_text = run_records(out)
    r = atlas("run", TERMINAL, "--plan", "--params", *SETS, "--out", str(tmp_path / "nothing"), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout == params_text
    assert not (tmp_path / "nothing").exists()
    alone = atlas("run", TERMINAL, "--params", timeout=120)
    assert alone.returncode == 2
    assert len(alone.stderr.strip().splitlines()) == 1 and "--plan" in alone.stderr


def test_no_library_warning_on_stderr_of_a_run_and_its_analysis(cli_run):
    # every line on stderr is one of atlas' own (a Python warning, a traceback or a library's
    # log line would not start so)
    _out, run, analyze = cli_run
    for what, r in (("run", run), ("analyze", analyze)):
        foreign = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("atlas")]
        assert not foreign, f"{what} printed on stderr:\n" + "\n".join(foreign)


def _bag_events(out):
    return [
        (m.kind, json.loads(m.detail_json)) for _t, m in read_topics(out / "bag", ["/atlas/events"])["/atlas/events"]
    ]


def test_the_end_of_a_run_lists_the_events_with_their_detail(cli_run):
    out, run, _an = cli_run
    events = _bag_events(out)
    modes = [d for k, d in events if k == "mode"]
    assert modes, events
    for d in modes:  # the mode entered, not only "gnc mode"
        assert f"mode {d['from']} -> {d['to']}" in run.stdout
    td = next(d for k, d in events if k == "touchdown")
    assert f"touchdown {td['outcome']}: v_vertical {td['v_vertical_mps']:.2f} m/s" in run.stdout


def test_report_html_lists_the_events_in_words(cli_run):
    from atlas_sim.events import describe

    out, _run, _an = cli_run
    html = (out / "analysis" / "report.html").read_text()
    assert "<h2>Events</h2>" in html
    for kind, d in _bag_events(out):
        assert describe(kind, d).replace(">", "&gt;") in html


@pytest.mark.parametrize(
    "value",
    [
        1e-06,
        -2.5e-12,
        1e16,
        5e-324,
        -0.0,
        0.1,
        658092.2308886304,
        3,
        -7,
        2**64 - 1,
        True,
        False,
        None,
        "",
        "sh",
        "yes",
        "1.5",
        "a: b",
        'it\'s "quoted"',
        "line\nbreak\ttab",
        "Mond \u263e",
        "#not a comment",
        "del\x7f",
        "c1\x85",
        "ls\u2028",
        "bom\ufeff",
        "\U0001f600",
        [],
        [1.0, 2, "x"],
        [[1.0, 0.0], [0.0, 1.0]],
        [{"a": 1.0, "on": "off"}],
        {},
        {"b": {"c": []}},
    ],
)
def test_plain_yaml_reads_back_as_written(value):
    # independent truth: PyYAML's own safe loader (YAML 1.1: a float without a dot is a string)
    from atlas_sim.run.scenario import plain_yaml

    data = {"x": value, "on": 1, "1": 2.0, "a b": "c", "nested": {"deep": {"value": value}}}
    assert yaml.safe_load(plain_yaml(data)) == data


def test_the_params_text_of_every_scenario_reads_back():
    from atlas_sim.run.scenario import load, params_yaml, resolved_params

    for name in sorted(os.listdir(os.path.join(ROOT, "scenarios"))):
        if name.endswith(".yaml"):
            scen = load(os.path.join(ROOT, "scenarios", name))
            assert yaml.safe_load(params_yaml(scen)) == resolved_params(scen), name
