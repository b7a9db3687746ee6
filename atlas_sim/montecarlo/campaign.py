"""Campaign files: the scenario, the campaign seed, the dispersions, the bags to keep.

Format (YAML; a plain scenario file is also accepted: no dispersions, only seeds vary)::

    name: nominal_mc
    scenario: ../scenarios/nominal.yaml   # relative to the campaign file
    seed: 2026                            # campaign seed
    runs: 100                             # default of --runs
    keep_bags: [0, 7]                     # runs whose bags are kept (failed runs' always are)
    set:                                  # fixed overrides applied before the dispersions
      modules.gnc.params.divert.enabled: false
    dispersions:                          # parameter path -> distribution (dispersions.py)
      vehicle.dry_mass_kg: {dist: normal, std: 30.0}
      modules.dke.params.dispersion.dv_L_mps: {dist: normal, mean: 0.0, std: [0.5, 0.5, 0.3]}
    max_runs: 600                         # budget of --verify (default: twice the largest
    requirements:                         #   zero-failure run count); requirements.py
      - {name: landing, metric: landed within criteria, require: 0.99 @ 0.90}

Parameter paths are dotted keys of the scenario mapping (``vehicle.<field>``,
``modules.<name>.params.<...>``, ``site.lat_deg``, ``t_max_s``). A path must exist in the
schema: the Vehicle dataclass, or the params dataclass of the module's class (the four
atlas packages), or, for other module classes, the scenario file itself; anything else
is refused before a run starts, with an error naming the path.

Seeds: run k's seed and its dispersion streams come from
``numpy.random.SeedSequence(campaign_seed, spawn_key=(k, ...))``: they do not depend on
the number of runs, and each parameter has its own stream (keyed by a CRC of its path),
so adding a dispersion leaves the other draws unchanged.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
import typing
import zlib
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Mapping

import numpy as np

from atlas_core.config import ConfigError, check_keys
from atlas_sim.montecarlo.dispersions import check_spec, draw
from atlas_sim.run.scenario import default_class, params_schema, parse, read_yaml_mapping, set_path

CAMPAIGN_KEYS = {
    "name",
    "description",
    "scenario",
    "seed",
    "runs",
    "keep_bags",
    "dispersions",
    "set",
    "requirements",
    "max_runs",
    "margins",
}


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: the scenario mapping, the campaign seed, the dispersions
    (path -> spec), the fixed overrides (``set:``) and the runs whose bags are kept."""

    name: str
    scenario_path: str
    scenario_raw: Mapping[str, Any]
    seed: int
    runs: int
    keep_bags: tuple[int, ...] = ()
    dispersions: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    path: str = ""
    requirements: tuple = ()
    max_runs: int | None = None
    margins: Mapping[str, Any] | None = None  # stability-margin requirements (atlas_sim.linear)

    def fingerprint(self) -> str:
        """A hash of everything that decides the runs (scenario, seed, overrides,
        dispersions): a campaign folder resumes only a campaign of the same fingerprint."""
        import hashlib
        import json

        doc = {"scenario": self.scenario_raw, "seed": self.seed, "set": self.fixed, "dispersions": self.dispersions}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_campaign(path: str) -> Campaign:
    """Load a campaign file, or wrap a plain scenario file as a campaign without dispersions.

    Every dispersion path and spec is checked (``check_paths``) before returning.
    """
    raw = read_yaml_mapping(path, "campaign or scenario")
    if "scenario" not in raw or "modules" in raw:  # a plain scenario
        parse(raw, path)
        return Campaign(
            name=str(raw.get("name") or os.path.splitext(os.path.basename(path))[0]),
            scenario_path=os.path.abspath(path),
            scenario_raw=raw,
            seed=int(raw.get("seed", 1)),
            runs=10,
            path=os.path.abspath(path),
        )
    check_keys(raw, CAMPAIGN_KEYS, "campaign")
    scen_path = raw["scenario"]
    if not isinstance(scen_path, str):
        raise ConfigError("campaign.scenario: expected a path to a scenario file")
    if not os.path.isabs(scen_path):
        cand = os.path.join(os.path.dirname(os.path.abspath(path)), scen_path)
        scen_path = cand if os.path.exists(cand) else os.path.abspath(scen_path)
    scen_raw = read_yaml_mapping(scen_path)
    seed = raw.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"campaign.seed: expected a non-negative integer, got {seed!r}")
    runs = raw.get("runs", 10)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"campaign.runs: expected a positive integer, got {runs!r}")
    keep = raw.get("keep_bags") or []
    if not isinstance(keep, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in keep):
        raise ConfigError("campaign.keep_bags: expected a list of run indices")
    disp = raw.get("dispersions") or {}
    fixed = raw.get("set") or {}
    for key, val in (("dispersions", disp), ("set", fixed)):
        if not isinstance(val, Mapping):
            raise ConfigError(f"campaign.{key}: expected a mapping of parameter path -> value")
    from atlas_sim.montecarlo.requirements import parse_requirements

    reqs = parse_requirements(raw.get("requirements"))
    max_runs = raw.get("max_runs")
    if max_runs is not None and (isinstance(max_runs, bool) or not isinstance(max_runs, int) or max_runs < 1):
        raise ConfigError(f"campaign.max_runs: expected a positive integer, got {max_runs!r}")
    margins = raw.get("margins")
    if margins is not None:  # stability-margin requirements (./atlas linearize, tune)
        from atlas_sim.linear.requirements import requirements_from

        requirements_from(margins, "campaign.margins")
    camp = Campaign(
        name=str(raw.get("name") or os.path.splitext(os.path.basename(path))[0]),
        scenario_path=os.path.abspath(scen_path),
        scenario_raw=scen_raw,
        seed=seed,
        runs=runs,
        keep_bags=tuple(keep),
        dispersions=dict(disp),
        fixed=dict(fixed),
        path=os.path.abspath(path),
        requirements=reqs,
        max_runs=max_runs,
        margins=dict(margins) if margins else None,
    )
    check_paths(camp)
    return camp


# ------------------------------------------------------------------ parameter paths
def _schema_default(cls, parts: list[str], path: str):
    """Default of the field at ``parts`` inside dataclass ``cls``; ConfigError if no such field."""
    return copy.deepcopy(_schema_default_cached(cls, tuple(parts), path))


@functools.cache
def _schema_default_cached(cls, parts: tuple, path: str):
    obj = cls
    for i, p in enumerate(parts):
        if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)):
            raise ConfigError(
                f"{path}: no parameter {'.'.join(parts[i:])!r} below {'.'.join(parts[:i])!r} "
                f"(it is not a group of parameters)"
            )
        fields = {f.name: f for f in dataclasses.fields(obj)}
        if p not in fields:
            raise ConfigError(f"{path}: unknown parameter {p!r} (known at this level: {', '.join(sorted(fields))})")
        f = fields[p]
        hint = typing.get_type_hints(obj)[p]
        rest = parts[i + 1 :]
        if not rest or (len(rest) == 1 and rest[0].isdigit()):
            if f.default is not dataclasses.MISSING:
                v = f.default
            elif f.default_factory is not dataclasses.MISSING:
                v = f.default_factory()
                v = dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
            else:
                return None
            if not rest:
                return v
            # a list element by its index, as --set names it (vehicle.main_propellant_kg.0)
            if isinstance(v, (list, tuple)) and int(rest[0]) < len(v):
                return v[int(rest[0])]
            raise ConfigError(f"{path}: {'.'.join(parts[: i + 1])} has no element {rest[0]}")
        obj = hint
    return None


def _get(mapping: Mapping, parts: list[str]):
    """The value at ``parts`` (list elements by their index), or KeyError when there is none."""
    cur = mapping
    for p in parts:
        if isinstance(cur, (list, tuple)) and p.isdigit() and int(p) < len(cur):
            cur = cur[int(p)]
        elif isinstance(cur, Mapping) and p in cur:
            cur = cur[p]
        else:
            return KeyError
    return cur


def nominal_value(scen_raw: Mapping, path: str):
    """The value of ``path`` in the scenario, else its schema default; ConfigError if the
    path names no parameter."""
    parts = path.split(".")
    if not parts or not all(parts):
        raise ConfigError(f"{path}: not a dotted parameter path")
    val = _get(scen_raw, parts)
    head = parts[0]
    if head == "vehicle":
        from atlas_core.vehicle import Vehicle

        default = _schema_default(Vehicle, parts[1:], path) if len(parts) > 1 else None
        return default if val is KeyError else val
    if head == "modules":
        mods = scen_raw.get("modules") or {}
        if len(parts) < 2 or parts[1] not in mods:
            raise ConfigError(
                f"{path}: the scenario has no module {parts[1] if len(parts) > 1 else ''!r} "
                f"(modules: {', '.join(mods)})"
            )
        mraw = mods[parts[1]] or {}
        if len(parts) >= 4 and parts[2] == "params":
            role = mraw.get("role", parts[1])
            cls = mraw.get("class", default_class(role))
            schema = params_schema(cls, f"modules.{parts[1]}.class") if isinstance(cls, str) and cls else None
            if schema is not None:
                default = _schema_default(schema, parts[3:], path)
                return default if val is KeyError else val
        if val is KeyError:
            raise ConfigError(
                f"{path}: not in the scenario, and module {parts[1]!r} "
                f"(class {mraw.get('class', '?')}) has no known params schema to check it against"
            )
        return val
    if val is KeyError:
        raise ConfigError(f"{path}: no such entry in the scenario")
    return val


def check_paths(camp: Campaign) -> None:
    """Refuse (ConfigError) any dispersion or fixed path that is not a parameter, any bad spec,
    and a dispersed scenario that does not validate (run 0 is built and validated)."""
    for path in list(camp.fixed) + list(camp.dispersions):
        nominal_value(camp.scenario_raw, path)
    for path, spec in camp.dispersions.items():
        check_spec(spec, path)
    validate_run(camp, 0)


# ------------------------------------------------------------------ seeds and runs
def run_seed(campaign_seed: int, k: int) -> int:
    """Seed of run k (a non-negative 31-bit integer), from SeedSequence(campaign_seed, (k, 1))."""
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(k), 1))
    return int(ss.generate_state(1, np.uint32)[0] & 0x7FFFFFFF)


def param_rng(campaign_seed: int, k: int, path: str) -> np.random.Generator:
    """The stream of run k for the dispersion of ``path``."""
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(k), 0, zlib.crc32(path.encode())))
    return np.random.Generator(np.random.PCG64(ss))


def dispersed_draws(camp: Campaign, k: int) -> dict[str, tuple[Any, Any]]:
    """Parameter path -> (the value run k uses, its deviation from the nominal)
    (atlas_sim.montecarlo.dispersions.draw)."""
    base = copy.deepcopy(dict(camp.scenario_raw))
    for path, v in camp.fixed.items():
        set_path(base, path, v, "campaign set:")
    return {
        path: draw(spec, nominal_value(base, path), param_rng(camp.seed, k, path), path)
        for path, spec in camp.dispersions.items()
    }


def dispersed_values(camp: Campaign, k: int) -> dict[str, Any]:
    """Parameter path -> the value run k uses (the campaign's dispersions, drawn)."""
    return {path: v for path, (v, _dev) in dispersed_draws(camp, k).items()}


def run_draws(camp: Campaign, k: int) -> tuple[dict, int, dict, dict]:
    """(scenario mapping of run k, its seed, its dispersed values, their deviations)."""
    raw = copy.deepcopy(dict(camp.scenario_raw))
    for path, v in camp.fixed.items():
        set_path(raw, path, v, "campaign set:")
    draws = dispersed_draws(camp, k)
    for path, (v, _dev) in draws.items():
        set_path(raw, path, v, "dispersion")
    seed = run_seed(camp.seed, k)
    raw["seed"] = seed
    return raw, seed, {p: v for p, (v, _d) in draws.items()}, {p: d for p, (_v, d) in draws.items()}


def run_mapping(camp: Campaign, k: int) -> tuple[dict, int, dict]:
    """(scenario mapping of run k, its seed, its dispersed values)."""
    return run_draws(camp, k)[:3]


def validate_run(camp: Campaign, k: int):
    """The validated Scenario of run k (parse builds the module params against their schema)."""
    raw, seed, _ = run_mapping(camp, k)
    return parse(raw, camp.scenario_path)
