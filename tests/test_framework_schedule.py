"""Scheduler and scenario validation: base tick, due counts, refusals that name the entry."""

import pytest
import yaml

from atlas_core.config import ConfigError
from atlas_sim.run.scenario import load, parse
from atlas_sim.run.schedule import Plan
from tests.helpers import FALLING, atlas, write_scenario


def raw_falling():
    with open(FALLING) as fh:
        return yaml.safe_load(fh)


def test_gcd_tick_when_not_declared():
    raw = raw_falling()
    del raw["tick_s"]
    raw["links"]["/atlas/sen/radar_altimeter"]["latency_s"] = 0.0625
    plan = Plan(parse(raw))
    assert plan.tick_ns == 62_500_000


def test_due_counts_follow_latency_and_in_instant_order():
    plan = Plan(load(FALLING))
    # DKE -> SEN, latency 0, DKE first: the truth of this very instant is due
    assert plan.due_count("/atlas/dke/truth", "sen", 0) == 1
    assert plan.due_count("/atlas/dke/truth", "sen", 1_000_000_000) == 9
    # ACT -> DKE, latency 0 but ACT runs after DKE: seen at DKE's next step
    assert plan.due_count("/atlas/act/profile", "dke", 0) == 0
    assert plan.due_count("/atlas/act/profile", "dke", 125_000_000) == 1
    assert plan.due_count("/atlas/act/profile", "dke", 250_000_000) == 1
    # SEN -> GNC at 4 Hz with 0.125 s latency: the sample of t = 0 is due at 0.125 s
    assert plan.due_count("/atlas/sen/radar_altimeter", "gnc", 0) == 0
    assert plan.due_count("/atlas/sen/radar_altimeter", "gnc", 125_000_000) == 1
    assert plan.due_count("/atlas/sen/radar_altimeter", "gnc", 375_000_000) == 2


def test_stops_only_where_something_is_due():
    raw = raw_falling()
    raw["modules"]["dke"]["period_s"] = 0.25
    raw["modules"]["sen"]["period_s"] = 0.25
    raw["modules"]["gnc"]["period_s"] = 0.5
    raw["modules"]["act"]["period_s"] = 0.5
    raw["links"]["/atlas/sen/radar_altimeter"] = {"period_s": 0.5, "latency_s": 0.25}
    raw["links"]["/atlas/gnc/me_cmd"] = {"period_s": 0.5}
    raw["t_max_s"] = 10.0
    plan = Plan(parse(raw))
    stops = list(plan.stops())
    assert len(stops) == 41
    assert all(b - a == 250_000_000 for a, b in zip(stops, stops[1:]))
    assert [s.module for s in plan.instant(250_000_000)] == ["dke", "sen"]
    assert [s.module for s in plan.instant(500_000_000)] == ["dke", "sen", "gnc", "act"]


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (
            lambda r: r["links"]["/atlas/sen/radar_altimeter"].update(latency_s=0.1),
            "links./atlas/sen/radar_altimeter.latency_s",
        ),
        (lambda r: r["modules"].pop("sen"), "missing module 'sen'"),
        (lambda r: r.update(colour="red"), "scenario.colour: unknown key"),
        (lambda r: r["modules"]["gnc"].update(perod_s=1), "modules.gnc.perod_s: unknown key"),
        (lambda r: r["links"].update({"/atlas/sen/sonar": {"latency_s": 0}}), "links./atlas/sen/sonar: unknown topic"),
        (
            lambda r: r["links"]["/atlas/sen/radar_altimeter"].update(period_s=0.3),
            "links./atlas/sen/radar_altimeter.period_s",
        ),
        (lambda r: r["modules"]["act"].update(period_s="fast"), "modules.act.period_s"),
    ],
)
def test_inconsistent_scenario_is_refused_naming_the_entry(mutate, needle):
    raw = raw_falling()
    mutate(raw)
    with pytest.raises(ConfigError) as exc:
        parse(raw)
    assert needle in str(exc.value)


def test_gcd_below_minimum_is_refused():
    raw = raw_falling()
    del raw["tick_s"]
    raw["links"]["/atlas/sen/radar_altimeter"]["latency_s"] = 0.1250001
    with pytest.raises(ConfigError, match="links./atlas/sen/radar_altimeter.latency_s"):
        parse(raw)


def test_refused_scenario_starts_no_process(tmp_path):
    raw = raw_falling()
    raw["links"]["/atlas/sen/radar_altimeter"]["latency_s"] = 0.2
    path = write_scenario(tmp_path, "bad.yaml", yaml.safe_dump(raw))
    out = tmp_path / "run"
    r = atlas("run", path, "--out", str(out), timeout=60)
    assert r.returncode == 2
    assert "links./atlas/sen/radar_altimeter.latency_s" in r.stderr
    assert not out.exists()


def test_plan_dump_lists_modules_links_and_stops():
    r = atlas("run", FALLING, "--plan", timeout=60)
    assert r.returncode == 0, r.stderr
    for needle in ("dke", "sen", "gnc", "act", "/atlas/act/profile", "latency 0.125 s", "stops per second: 8"):
        assert needle in r.stdout


def test_a_partial_nested_override_keeps_the_enclosing_defaults():
    # GIVEN the terminal phase's own default gains (not PhaseGains' class defaults)
    # WHEN one gain is set THEN only that gain changes
    from atlas_core.config import build
    from atlas_gnc.params import Params

    default = build(Params, {}, "modules.gnc.params").control.terminal
    got = build(Params, {"control": {"terminal": {"lateral": {"kd": 0.45}}}}, "modules.gnc.params").control.terminal
    assert got.lateral.kd == 0.45
    assert (got.lateral.kp, got.lateral.ki, got.lateral.i_limit) == (
        default.lateral.kp,
        default.lateral.ki,
        default.lateral.i_limit,
    )
    assert got.vertical == default.vertical and got.attitude == default.attitude and got.roll == default.roll


@pytest.mark.parametrize("name", ["nominal", "divert", "terminal", "odd"])
def test_the_repeating_pattern_gives_every_instant_as_its_definition(name):
    # the pattern (one hyperperiod, counts shifted) against every instant computed from the
    # periods, offsets and latencies; "odd": offsets and latencies that are not multiples of
    # the periods, so the pattern starts late and counts cross their first message inside it
    if name == "odd":
        raw = raw_falling()
        raw["modules"]["sen"]["offset_s"] = 0.125
        raw["links"]["/atlas/sen/radar_altimeter"] = {"period_s": 0.75, "offset_s": 0.375, "latency_s": 0.625}
        raw["t_max_s"] = 30.0
        scen = parse(raw)
    else:
        scen = load(f"scenarios/{name}.yaml")
    plan = Plan(scen)
    assert plan._hyper_ns is not None
    n = 0
    for t in plan.stops():
        assert plan.instant(t) == plan._instant_direct(t), t
        n += 1
    assert len(plan._pattern) < n / 4  # the pattern repeats: far fewer templates than stops
