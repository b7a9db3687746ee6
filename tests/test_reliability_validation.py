"""One validation pass before anything starts: every bad scenario entry, seed, command and file
is refused by ``load`` (so by ``--plan`` and every run mode) naming the key, with exit 2, one
line, and no process started; the scenario is the schema of every module's params; ``--set``.

Most cases change scenarios/terminal.yaml at one entry (issue 13 item 3, issue 10, issue 17).
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import math
import os
from pathlib import Path

import pytest
import yaml

from atlas_core.config import ConfigError, build
from atlas_core.interfaces import REFERENCE_MODULES
from atlas_core.module import Module, StepResult
from atlas_sim.run.scenario import SEED_MAX, T_MAX_LIMIT_S, apply_sets, canonical_yaml, load, parse, read_yaml_mapping
from atlas_sim.run.schedule import Plan
from tests.helpers import FALLING, ROOT, atlas

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")


def terminal_raw() -> dict:
    with open(TERMINAL) as fh:
        return yaml.safe_load(fh)


def write(tmp_path, raw, name="bad.yaml") -> str:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    return str(p)


def assert_refused(result, needle: str, out: Path | None = None) -> None:
    """Exit 2, one line on stderr naming ``needle``, no traceback, and no run directory."""
    assert result.returncode == 2, result.stdout + result.stderr
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, result.stderr
    assert needle in lines[0], lines[0]
    assert "Traceback" not in result.stderr + result.stdout
    if out is not None:
        assert not out.exists(), "a refused scenario created its run directory"


# ------------------------------------------------------------------ numbers, keys and ranges
def _set(path: str, value):
    def mutate(raw):
        node = raw
        parts = path.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {}) if isinstance(node, dict) else node[int(p)]
        node[parts[-1]] = value

    return mutate


BAD = [
    # issue 10 / 13.3: unknown or wrongly shaped module param keys
    ("modules.gnc.params.gates.nope", 1, "modules.gnc.params.gates.nope: unknown key"),
    ("modules.gnc.params.gates", 5, "modules.gnc.params.gates: expected a mapping"),
    ("modules.dke.params.dispersion.dr_L_m", [1.0, 2.0], "modules.dke.params.dispersion.dr_L_m: expected 3 values"),
    ("modules.act.params.rcs.modulashun", "pwm", "modules.act.params.rcs.modulashun: unknown key"),
    ("modules.sen.params.imu.gyro_bias_deg_ph", "high", "modules.sen.params.imu.gyro_bias_deg_ph: expected a number"),
    # NaN and inf in periods, durations, timeouts
    ("modules.gnc.period_s", math.nan, "modules.gnc.period_s: must be a finite number"),
    ("modules.dke.period_s", math.inf, "modules.dke.period_s: must be a finite number"),
    ("t_max_s", math.nan, "t_max_s: must be a finite number"),
    ("t_max_s", math.inf, "t_max_s: must be a finite number"),
    ("watchdog_s", math.nan, "watchdog_s: must be a finite number"),
    ("watchdog_s", -math.inf, "watchdog_s: must be a finite number"),
    ("handshake_timeout_s", math.inf, "handshake_timeout_s: must be a finite number"),
    ("tick_s", math.inf, "tick_s: must be a finite number"),
    ("links./atlas/sen/star_tracker.latency_s", math.nan, "links./atlas/sen/star_tracker.latency_s: must be a finite"),
    # ranges
    ("modules.gnc.period_s", 0.0, "modules.gnc.period_s: must be positive"),
    ("modules.gnc.period_s", -0.125, "modules.gnc.period_s: must not be negative"),
    ("watchdog_s", -1.0, "watchdog_s: must be in (0, 3600]"),
    ("watchdog_s", 0.0, "watchdog_s: must be in (0, 3600]"),
    ("handshake_timeout_s", 0, "handshake_timeout_s: must be in (0, 3600]"),
    ("t_max_s", 1e12, "t_max_s: 1000000000000.0 s exceeds the 1e+06 s limit"),
    ("t_max_s", 0.0, "t_max_s: must be positive"),
    ("t_max_s", -5.0, "t_max_s: must not be negative"),
    ("seed", -1, "seed: -1 is outside 0 .. 2**64-1"),
    ("seed", 2**64, "seed: 18446744073709551616 is outside 0 .. 2**64-1"),
    ("seed", 1.5, "seed: expected an integer"),
    ("seed", True, "seed: expected an integer"),
    # vehicle floats and masses
    ("vehicle.dry_mass_kg", math.nan, "vehicle.dry_mass_kg: must be a finite number"),
    ("vehicle.engine_thrust_max_N", math.inf, "vehicle.engine_thrust_max_N: must be a finite number"),
    ("vehicle.dry_mass_kg", 0.0, "vehicle.dry_mass_kg: must be > 0"),
    ("vehicle.dry_mass_kg", -3700.0, "vehicle.dry_mass_kg: must be > 0"),
    ("vehicle.main_propellant_kg", [150.0, -1.0, 150.0, 150.0], "vehicle.main_propellant_kg[1]: must be >= 0"),
    ("vehicle.dry_inertia_B_kgm2", [9000.0, 0.0, 7000.0], "vehicle.dry_inertia_B_kgm2[1]: must be > 0"),
    ("vehicle.engine_isp_s", 0.0, "vehicle.engine_isp_s: must be > 0"),
    ("vehicle.engine_positions_B_m", [[0.0, math.nan, 0.0]], "vehicle.engine_positions_B_m[0][1]: must be a finite"),
    # a NaN in a GNC init figure (used to fly to slosh_limit with exit 0)
    ("modules.gnc.params.init.position_m", math.nan, "modules.gnc.params.init.position_m: must be a finite number"),
    (
        "modules.gnc.params.init.start_r_L_m",
        [-60.0, math.nan, 250.0],
        "modules.gnc.params.init.start_r_L_m[1]: must be a finite number",
    ),
    # mission and site
    ("mission.periselene_alt_m", math.nan, "mission.periselene_alt_m: must be a finite number"),
    ("mission.periselene_alt_m", -1.0, "mission.periselene_alt_m: must be > 0"),
    ("mission.nope", 1, "mission.nope: unknown key"),
    ("site.lat_deg", 91.0, "site.lat_deg: must be in [-90, 90]"),
    ("site.height_m", math.inf, "site.height_m: must be a finite number"),
    # text fields and names
    ("description", "x" * 20000, "description: 20000 characters, more than the 16384 allowed"),
    ("modules.gnc.env.NOTE", "y" * 5000, "modules.gnc.env.NOTE: 5000 characters"),
    ("name", "../../etc", "name: expected a word"),
    ("name", 42, "name: expected a word"),
    # module entries
    ("modules.gnc.class", "no colon", "modules.gnc.class: expected 'package.module:Class'"),
    ("modules.gnc.class", "atlas_nothere.module:Gnc", "modules.gnc.class: cannot import atlas_nothere.module"),
    ("modules.gnc.class", "atlas_gnc.module:Nope", "modules.gnc.class: atlas_gnc.module has no Nope"),
    (
        "modules.gnc.command",
        "atlas-no-such-program --flag",
        "modules.gnc.command: atlas-no-such-program: command not found on PATH",
    ),
    ("modules.gnc.command", "./no/such/file", "modules.gnc.command: ./no/such/file: no such file"),
    (
        "modules.gnc.command",
        "python examples/no_such_candidate.py",
        "modules.gnc.command: examples/no_such_candidate.py: no such file",
    ),
    ("modules.gnc.command", "", "modules.gnc.command: empty command"),
    ("modules.gnc.command", "'unterminated", "modules.gnc.command: not a command line"),
]


@pytest.mark.parametrize("path, value, needle", BAD, ids=[f"{p}={str(v)[:20]}" for p, v, _ in BAD])
def test_bad_entry_is_refused_naming_the_key(path, value, needle):
    raw = terminal_raw()
    _set(path, value)(raw)
    with pytest.raises(ConfigError) as exc:
        parse(raw, TERMINAL)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_accepted_extremes():
    # GIVEN the largest seed, t_max_s at the documented limit and a 1e3-style number
    raw = terminal_raw()
    raw["seed"] = SEED_MAX
    raw["t_max_s"] = T_MAX_LIMIT_S
    scen = parse(raw, TERMINAL)
    assert scen.seed == 2**64 - 1
    # THEN the plan counts every stop analytically: 8 Hz from 0 to 1e6 s inclusive
    assert Plan(scen).count_stops() == 8 * 1_000_000 + 1
    assert load(TERMINAL, seed=0).seed == 0


def test_plan_counts_stops_like_the_enumeration():
    # GIVEN module periods and offsets that do not line up; THEN the analytic count of stops
    # equals the count of the enumerated stops at every horizon
    raw = terminal_raw()
    raw["t_max_s"] = 7.0
    raw["modules"]["dke"]["period_s"] = 0.125
    raw["modules"]["sen"].update(period_s=0.375, offset_s=0.25)
    raw["modules"]["gnc"].update(period_s=0.25, offset_s=0.125)
    raw["modules"]["act"].update(period_s=0.5, offset_s=0.375)
    raw["links"] = {
        "/atlas/sen/hda": {"enabled": False},
        "/atlas/sen/star_tracker": {"period_s": 0.75},
        "/atlas/sen/craters": {"period_s": 0.75},
        "/atlas/sen/vo": {"period_s": 0.75},
        "/atlas/sen/radar_altimeter": {"period_s": 0.375},
        "/atlas/sen/laser_altimeter": {"period_s": 0.375},
        "/atlas/sen/doppler": {"period_s": 0.375},
        "/atlas/gnc/me_cmd": {"period_s": 0.25},
        "/atlas/gnc/rcs_cmd": {"period_s": 0.25},
    }
    plan = Plan(parse(raw, TERMINAL))
    stops = list(plan.stops())
    for t in (0, 1, 124_999_999, 125_000_000, 3_000_000_000, 6_999_999_999, 7_000_000_000):
        assert plan.count_stops(t) == sum(1 for s in stops if s <= t)


def test_seed_of_the_command_line_goes_through_the_same_checks():
    for bad in (-1, 2**64, 2**70):
        with pytest.raises(ConfigError, match=r"--seed: .* is outside 0 \.\. 2\*\*64-1"):
            load(TERMINAL, seed=bad)


# ------------------------------------------------------------------ the YAML file itself
def test_alias_bomb_is_refused(tmp_path):
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    # GIVEN the billion-laughs file (9**9 strings once expanded) under the key mission
    text = "\n".join(lines) + "\n" + open(TERMINAL).read().replace("mission: {", "mission_: {") + "mission: *a8\n"
    p = tmp_path / "bomb.yaml"
    p.write_text(text)
    # THEN the first alias is refused: nothing is expanded
    with pytest.raises(ConfigError, match=r"bomb\.yaml: line 2: YAML alias \*a0 refused"):
        read_yaml_mapping(str(p))


def test_merge_key_alias_and_duplicate_key_are_refused(tmp_path):
    p = tmp_path / "merge.yaml"
    p.write_text("base: &b {period_s: 0.125}\nmodules:\n  dke: {<<: *b}\n")
    with pytest.raises(ConfigError, match="YAML alias"):
        read_yaml_mapping(str(p))
    p.write_text(open(TERMINAL).read() + "\nseed: 7\n")
    with pytest.raises(ConfigError, match=r"line \d+: duplicate key 'seed'"):
        read_yaml_mapping(str(p))


def test_huge_file_is_refused_before_it_is_parsed(tmp_path):
    # the 10 MB description of issue 13: refused by the file size, naming the file
    path = tmp_path / "huge.yaml"
    path.write_text(open(TERMINAL).read() + '\ndescription: "' + "z" * (10 << 20) + '"\n')
    path = str(path)
    with pytest.raises(ConfigError, match=r"huge\.yaml: \d+ bytes, more than the 1048576 allowed"):
        load(path)


def test_yaml_1_2_exponents_are_numbers(tmp_path):
    p = tmp_path / "exp.yaml"
    p.write_text(open(TERMINAL).read().replace("t_max_s: 200", "t_max_s: 2e2"))
    assert load(str(p)).t_max_ns == 200 * 10**9


def test_unreadable_or_odd_files_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="scenario file not found"):
        load(str(tmp_path / "nope.yaml"))
    with pytest.raises(ConfigError, match="is a directory"):
        load(str(tmp_path))
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load(str(tmp_path / "bin.yaml"))
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="a scenario is a YAML mapping"):
        load(str(tmp_path / "list.yaml"))


def test_canonical_yaml_has_no_aliases_and_loads_back(tmp_path):
    # GIVEN a scenario whose mapping holds the same object twice (as Python code may build it)
    raw = terminal_raw()
    shared = [1.0, 2.0, 3.0]
    raw["modules"]["gnc"]["params"]["init"]["start_r_L_m"] = shared
    raw["modules"]["dke"]["params"]["dispersion"]["domega_B_dps"] = shared
    text = canonical_yaml(parse(raw, TERMINAL))
    assert "&id" not in text and "*id" not in text
    p = tmp_path / "again.yaml"
    p.write_text(text)
    assert load(str(p)).raw == parse(raw, TERMINAL).raw


# ------------------------------------------------------------------ the scenario is the schema
def test_every_module_params_block_is_built_against_its_schema():
    scen = load(TERMINAL)
    for m in scen.modules:
        ref = REFERENCE_MODULES[m.role]
        assert m.cls == ref.cls
        assert dataclasses.is_dataclass(m.config)
        assert m.config == build(type(m.config), m.params, f"modules.{m.name}.params")
    assert scen.module("gnc").config.start_mode == "approach"


def test_reference_registry_names_each_class_params():
    # the registry lets a scenario be validated without importing the models; it must say
    # what the class itself declares
    from atlas_sim.run.runtime import load_class

    for role, ref in REFERENCE_MODULES.items():
        cls = load_class(ref.cls)
        mod, _, name = ref.params.partition(":")
        assert cls.role == role
        assert cls.Params is getattr(__import__(mod, fromlist=[name]), name)


def test_framework_names_no_adapter_or_params_class():
    for rel in ("atlas_sim/run/scenario.py", "atlas_sim/montecarlo/campaign.py"):
        text = Path(ROOT, rel).read_text()
        for pkg in ("atlas_dke", "atlas_sen", "atlas_gnc", "atlas_act"):
            assert pkg not in text, f"{rel} names {pkg}"


@dataclasses.dataclass(frozen=True)
class ProbeParams:
    gain: float = 1.0
    label: str = "probe"


class ProbeModule(Module):
    """A module class of this test file that declares its schema."""

    role = "act"
    Params = ProbeParams

    def step(self, t_ns, inbox, due):
        return StepResult()


def test_a_class_named_in_the_scenario_declares_its_params():
    raw = terminal_raw()
    raw["modules"]["act"]["class"] = "tests.test_reliability_validation:ProbeModule"
    raw["modules"]["act"]["params"] = {"gain": 2}
    assert parse(raw, TERMINAL).module("act").config == ProbeParams(gain=2.0)
    raw["modules"]["act"]["params"] = {"gian": 2}
    with pytest.raises(ConfigError, match=r"modules\.act\.params\.gian: unknown key \(known: gain, label\)"):
        parse(raw, TERMINAL)
    # a class without Params keeps a free mapping (numbers still finite)
    with open(FALLING) as fh:
        fall = yaml.safe_load(fh)
    assert parse(fall, FALLING).module("dke").config is None
    fall["modules"]["dke"]["params"]["h0_m"] = math.nan
    with pytest.raises(ConfigError, match=r"modules\.dke\.params\.h0_m: must be a finite number"):
        parse(fall, FALLING)


# ------------------------------------------------------------------ the command line
@pytest.mark.parametrize(
    "args, needle",
    [
        (("--set", "modules.gnc.params.gates.nope=1"), "modules.gnc.params.gates.nope: unknown key"),
        (("--set", "t_max_s=.nan"), "t_max_s: must be a finite number"),
        (("--set", "t_max_s=1e12"), "t_max_s: 1000000000000.0 s exceeds"),
        (("--set", "watchdog_s=-2"), "watchdog_s: must be in (0, 3600]"),
        (("--set", "vehicle.engine_thrust_max_N=.inf"), "vehicle.engine_thrust_max_N: must be a finite number"),
        (("--set", "modules.gnc.params.init.attitude_deg=.nan"), "modules.gnc.params.init.attitude_deg"),
        (("--set", "modules.gnc.command=atlas-no-such-gnc"), "atlas-no-such-gnc: command not found on PATH"),
        (
            ("--gnc-command", "atlas-no-such-gnc --x"),
            "modules.gnc.command (given on the command line): atlas-no-such-gnc",
        ),
        (("--seed", "-1"), "--seed: -1 is outside 0 .. 2**64-1"),
        (("--seed", str(2**64)), "--seed: 18446744073709551616 is outside"),
        (("--seed", "abc"), "argument --seed: invalid int value: 'abc'"),
        (("--set", "nokey"), "--set 'nokey': expected KEY=VALUE"),
        (("--set", "modules.gnc.params.x=[1,"), "--set modules.gnc.params.x: VALUE is not valid YAML"),
    ],
)
@pytest.mark.parametrize("mode", ["plan", "distributed"])
def test_cli_refuses_in_one_line_and_starts_nothing(tmp_path, args, needle, mode):
    out = tmp_path / "run"
    extra = ("--plan",) if mode == "plan" else ("--mode", "distributed", "--out", str(out), "--quiet")
    r = atlas("run", TERMINAL, *args, *extra, timeout=60)
    assert_refused(r, needle, out)


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (_set("modules.gnc.params.gates.nope", 1), "modules.gnc.params.gates.nope"),
        (_set("modules.gnc.command", "atlas-no-such-gnc"), "modules.gnc.command: atlas-no-such-gnc"),
        (_set("vehicle.dry_mass_kg", math.nan), "vehicle.dry_mass_kg"),
        (_set("description", "d" * 20000), "description: 20000 characters"),
    ],
)
def test_cli_refuses_a_bad_file_in_every_mode(tmp_path, mutate, needle):
    raw = terminal_raw()
    mutate(raw)
    path = write(tmp_path, raw)
    for mode in ("composed", "distributed"):
        out = tmp_path / f"run-{mode}"
        assert_refused(atlas("run", path, "--mode", mode, "--out", str(out), "--quiet", timeout=60), needle, out)
    assert_refused(atlas("run", path, "--plan", timeout=60), needle)


def test_plan_of_the_longest_accepted_scenario_answers(tmp_path):
    # 8e6 stops: counted, not enumerated (the enumeration took minutes)
    r = atlas("run", TERMINAL, "--plan", "--set", f"t_max_s={T_MAX_LIMIT_S}", timeout=30)
    assert r.returncode == 0, r.stderr
    assert "stops up to t_max: 8000001" in r.stdout


def test_mc_refuses_bad_set_and_seed(tmp_path):
    camp = os.path.join(ROOT, "campaigns", "terminal_mc.yaml")
    for args, needle in (
        (("--set", "modules.gnc.params.gates.nope=1"), "modules.gnc.params.gates.nope"),
        (("--seed", "-1"), "--seed: -1 is outside"),
        (("--set", "vehicle.dry_mass_kg=.nan"), "vehicle.dry_mass_kg: must be a finite"),
    ):
        out = tmp_path / "mc"
        r = atlas("mc", camp, *args, "--runs", "1", "--workers", "0", "--out", str(out), "--quiet", timeout=60)
        assert_refused(r, needle, out)


# ------------------------------------------------------------------ --set
def test_set_changes_typed_values_and_lists():
    scen = load(
        TERMINAL,
        sets=[
            "modules.gnc.params.divert.enabled=true",
            "vehicle.main_propellant_kg.1=100",
            "t_max_s=50",
            "modules.gnc.params.init.start_r_L_m=[-50, 20, 240.5]",
        ],
    )
    assert scen.module("gnc").config.divert.enabled is True
    assert scen.vehicle.main_propellant_kg == (150.0, 100.0, 150.0, 150.0)
    assert isinstance(scen.vehicle.main_propellant_kg[1], float)  # typed by the schema
    assert scen.t_max_ns == 50 * 10**9
    assert scen.module("gnc").config.init.start_r_L_m == (-50.0, 20.0, 240.5)
    # the change is in the scenario as run (what the bag records)
    rec = yaml.safe_load(canonical_yaml(scen))
    assert rec["modules"]["gnc"]["params"]["divert"]["enabled"] is True
    assert rec["vehicle"]["main_propellant_kg"][1] == 100


def test_set_from_python_is_a_dict_and_leaves_the_input_alone():
    raw = terminal_raw()
    before = copy.deepcopy(raw)
    scen = parse(raw, TERMINAL, sets={"modules.gnc.params.init.position_m": 4.0, "seed": 99})
    assert scen.module("gnc").config.init.position_m == 4.0 and scen.seed == 99
    assert raw == before
    assert apply_sets(raw, {"modules.sen.params.imu": {}})["modules"]["sen"]["params"]["imu"] == {}


@pytest.mark.parametrize(
    "sets, needle",
    [
        ({"modules.gnc.params.init.position_m": "far"}, "modules.gnc.params.init.position_m: expected a number"),
        ({"modules.gnc.params.nosuch": 1.0}, "modules.gnc.params.nosuch: unknown key"),
        (
            {"vehicle.main_propellant_kg.9": 1.0},
            "--set vehicle.main_propellant_kg.9: vehicle.main_propellant_kg is a list",
        ),
        ({"t_max_s.x": 1.0}, "--set t_max_s.x: t_max_s is a value, not a mapping"),
        ({"modules..x": 1.0}, "not a dotted scenario path"),
        ({"colour": "red"}, "scenario.colour: unknown key"),
    ],
)
def test_set_is_validated_by_the_schema(sets, needle):
    with pytest.raises(ConfigError) as exc:
        load(TERMINAL, sets=sets)
    assert needle in str(exc.value)


def test_replay_set_is_the_scenario_set():
    from atlas_sim.replay import ReplayError, apply_set

    raw = terminal_raw()
    apply_set(raw, "vehicle.main_propellant_kg.2=120.0")
    assert raw["vehicle"]["main_propellant_kg"][2] == 120.0
    with pytest.raises(ReplayError, match="is a value, not a mapping"):
        apply_set(raw, "t_max_s.x=1")
    tree = ast.parse(Path(ROOT, "atlas_sim", "replay", "bag.py").read_text())
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "apply_set")
    assert "set_path" in ast.unparse(fn)  # one implementation, in atlas_sim.run.scenario


def test_set_is_recorded_in_the_bag(tmp_path):
    out = tmp_path / "run"
    r = atlas(
        "run",
        TERMINAL,
        "--mode",
        "composed",
        "--out",
        str(out),
        "--quiet",
        "--set",
        "t_max_s=0.5",
        "--set",
        "modules.gnc.params.init.position_m=3.5",
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    with open(out / "bag" / "metadata.yaml") as fh:
        meta = yaml.safe_load(fh)["rosbag2_bagfile_information"]["custom_data"]
    recorded = yaml.safe_load(meta["atlas.scenario_yaml"])
    assert recorded["t_max_s"] == 0.5
    assert recorded["modules"]["gnc"]["params"]["init"]["position_m"] == 3.5


def test_validation_imports_no_model_and_compiles_nothing():
    # what keeps --plan under a second: the schemas come without the models and their kernels
    import subprocess
    import sys

    code = (
        "import sys; from atlas_sim.run.scenario import load; from atlas_sim.run.schedule import Plan; "
        f"Plan(load({TERMINAL!r}, sets={{'t_max_s': 1e6}})).describe(); "
        "bad = [m for m in ('numba', 'atlas_gnc.module', 'atlas_dke.module', 'atlas_sen.module', "
        "'atlas_act.module', 'rclpy') if m in sys.modules]; print(bad)"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.slow
def test_mc_set_reaches_every_run_and_its_bag(tmp_path):
    out = tmp_path / "mc"
    r = atlas(
        "mc",
        os.path.join(ROOT, "campaigns", "terminal_mc.yaml"),
        "--set",
        "t_max_s=1",
        "--set",
        "modules.gnc.params.init.position_m=3.25",
        "--runs",
        "1",
        "--workers",
        "0",
        "--out",
        str(out),
        "--quiet",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    with open(out / "runs" / "run_00000" / "bag" / "metadata.yaml") as fh:  # a timeout: the bag is kept
        meta = yaml.safe_load(fh)["rosbag2_bagfile_information"]["custom_data"]
    recorded = yaml.safe_load(meta["atlas.scenario_yaml"])
    assert recorded["t_max_s"] == 1
    assert recorded["modules"]["gnc"]["params"]["init"]["position_m"] == 3.25
