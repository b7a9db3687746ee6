"""Scenario files: the YAML schema as frozen dataclasses, validated on load.

A scenario names the run (seed, duration, site, mission, vehicle), the module set
(period, offset, command or Python class, params) and per-link overrides of the standard
interface (atlas_core.interfaces). Loading never starts anything; every error names the
offending entry by its dotted path (``modules.gnc.period_s``, ``links./atlas/sen/imu``).
"""
from __future__ import annotations

import dataclasses
import os
import shlex
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping

import yaml

from atlas_core.config import ConfigError, build
from atlas_core.interfaces import ROLE_ORDER, LinkSpec, standard_links
from atlas_core.vehicle import Vehicle, vehicle_from

NS_PER_S = 1_000_000_000

# Role -> the module class of the atlas packages.
DEFAULT_CLASSES = {
    "dke": "atlas_dke.module:DkeModule",
    "sen": "atlas_sen.module:SenModule",
    "gnc": "atlas_gnc.module:GncModule",
    "act": "atlas_act.module:ActModule",
}


def seconds_to_ns(value: float, path: str) -> int:
    """Exact conversion of a duration in seconds to integer ns, or a ConfigError naming path."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{path}: expected a duration in seconds, got {value!r}")
    ns = round(float(value) * NS_PER_S)
    if abs(float(value) * NS_PER_S - ns) > 1e-3:
        raise ConfigError(f"{path}: {value} s is not a whole number of nanoseconds")
    if ns < 0:
        raise ConfigError(f"{path}: must not be negative, got {value}")
    return ns


@dataclass(frozen=True)
class ModuleEntry:
    name: str
    role: str
    period_ns: int
    offset_ns: int
    cls: str                       # "package.module:Class" for the in-process / default node
    command: tuple[str, ...] | None  # replaces the default node process (distributed mode)
    params: Mapping[str, Any]
    env: Mapping[str, str]


@dataclass(frozen=True)
class Link:
    topic: str
    type: str
    producer: str                  # module name
    consumers: tuple[str, ...]     # module names
    period_ns: int
    offset_ns: int
    latency_ns: int


@dataclass(frozen=True)
class Scenario:
    name: str
    path: str
    seed: int
    t_max_ns: int
    tick_ns: int | None            # declared base tick, or None (GCD of every figure)
    site: Mapping[str, float]
    mission: Mapping[str, Any]
    vehicle: Vehicle
    vehicle_raw: Mapping[str, Any]
    modules: tuple[ModuleEntry, ...]
    links: tuple[Link, ...]
    watchdog_s: float
    handshake_timeout_s: float
    raw: Mapping[str, Any] = field(repr=False, default_factory=dict)

    def module(self, name: str) -> ModuleEntry:
        for m in self.modules:
            if m.name == name:
                return m
        raise KeyError(name)

    def with_seed(self, seed: int) -> "Scenario":
        return dataclasses.replace(self, seed=int(seed))


TOP_KEYS = {"name", "description", "seed", "t_max_s", "tick_s", "site", "mission", "vehicle",
            "modules", "links", "watchdog_s", "handshake_timeout_s"}
MODULE_KEYS = {"role", "period_s", "offset_s", "class", "command", "params", "env"}
LINK_KEYS = {"period_s", "offset_s", "latency_s", "enabled"}
SITE_KEYS = {"lat_deg", "lon_deg", "height_m"}


def _check_keys(mapping: Mapping, known: set, path: str) -> None:
    if not isinstance(mapping, Mapping):
        raise ConfigError(f"{path}: expected a mapping, got {type(mapping).__name__}")
    for k in mapping:
        if k not in known:
            raise ConfigError(f"{path}.{k}: unknown key (known: {', '.join(sorted(known))})")


def _command(value: Any, path: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        parts = shlex.split(value)
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        parts = list(value)
    else:
        raise ConfigError(f"{path}: expected a command string or a list of strings")
    if not parts:
        raise ConfigError(f"{path}: empty command")
    return tuple(sys.executable if p in ("python", "python3") else p for p in parts)


def parse(raw: Mapping[str, Any], path: str = "<scenario>", overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Validate a scenario mapping and build the Scenario. Raises ConfigError naming the entry."""
    _check_keys(raw, TOP_KEYS, "scenario")
    name = raw.get("name") or os.path.splitext(os.path.basename(path))[0]
    seed = raw.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed: expected a non-negative integer, got {seed!r}")
    t_max_ns = seconds_to_ns(raw.get("t_max_s", 1200.0), "t_max_s")
    if t_max_ns <= 0:
        raise ConfigError("t_max_s: must be positive")
    tick_ns = seconds_to_ns(raw["tick_s"], "tick_s") if "tick_s" in raw else None
    if tick_ns == 0:
        raise ConfigError("tick_s: must be positive")
    site = dict(raw.get("site") or {"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0})
    _check_keys(site, SITE_KEYS, "site")
    for k in SITE_KEYS:
        site.setdefault(k, 0.0)
        if isinstance(site[k], bool) or not isinstance(site[k], (int, float)):
            raise ConfigError(f"site.{k}: expected a number, got {site[k]!r}")
        site[k] = float(site[k])
    mission = dict(raw.get("mission") or {})
    vehicle_raw = dict(raw.get("vehicle") or {})
    vehicle = vehicle_from(vehicle_raw, "vehicle")

    mods_raw = raw.get("modules")
    if not isinstance(mods_raw, Mapping) or not mods_raw:
        raise ConfigError("modules: the scenario lists no modules")
    overrides = overrides or {}
    if overrides:   # e.g. --gnc-command: part of the scenario as run (and as recorded in the bag)
        mods_raw = {k: {**dict(v or {}), **overrides.get(k, {})} for k, v in mods_raw.items()}
        raw = {**raw, "modules": mods_raw}
    modules = []
    for mname, mraw in mods_raw.items():
        mpath = f"modules.{mname}"
        mraw = dict(mraw or {})
        _check_keys(mraw, MODULE_KEYS, mpath)
        role = mraw.get("role", mname)
        if role not in ROLE_ORDER:
            raise ConfigError(f"{mpath}.role: unknown role {role!r} (roles: {', '.join(ROLE_ORDER)})")
        if "period_s" not in mraw:
            raise ConfigError(f"{mpath}.period_s: required key is missing")
        period_ns = seconds_to_ns(mraw["period_s"], f"{mpath}.period_s")
        if period_ns <= 0:
            raise ConfigError(f"{mpath}.period_s: must be positive")
        offset_ns = seconds_to_ns(mraw.get("offset_s", 0.0), f"{mpath}.offset_s")
        cls = mraw.get("class", DEFAULT_CLASSES[role])
        if not isinstance(cls, str) or ":" not in cls:
            raise ConfigError(f"{mpath}.class: expected 'package.module:Class', got {cls!r}")
        params = mraw.get("params") or {}
        if not isinstance(params, Mapping):
            raise ConfigError(f"{mpath}.params: expected a mapping")
        env = mraw.get("env") or {}
        if not isinstance(env, Mapping):
            raise ConfigError(f"{mpath}.env: expected a mapping")
        modules.append(ModuleEntry(mname, role, period_ns, offset_ns, cls,
                                   _command(mraw.get("command"), f"{mpath}.command"), dict(params),
                                   {str(k): str(v) for k, v in env.items()}))
    roles = [m.role for m in modules]
    for role in ROLE_ORDER:
        if roles.count(role) == 0:
            raise ConfigError(f"modules: no module has the role {role!r} (missing module {role!r})")
        if roles.count(role) > 1:
            raise ConfigError(f"modules: more than one module has the role {role!r}")
    by_role = {m.role: m for m in modules}
    modules.sort(key=lambda m: ROLE_ORDER.index(m.role))

    links_raw = raw.get("links") or {}
    if not isinstance(links_raw, Mapping):
        raise ConfigError("links: expected a mapping of topic -> settings")
    std = standard_links()
    for topic in links_raw:
        if topic not in std:
            raise ConfigError(f"links.{topic}: unknown topic (known: {', '.join(sorted(std))})")
    links = []
    for topic, spec in std.items():
        lraw = dict(links_raw.get(topic) or {})
        lpath = f"links.{topic}"
        _check_keys(lraw, LINK_KEYS, lpath)
        enabled = lraw.get("enabled", spec.enabled)
        if not isinstance(enabled, bool):
            raise ConfigError(f"{lpath}.enabled: expected true or false")
        if not enabled:
            continue
        producer = by_role[spec.producer]
        period = lraw.get("period_s", spec.period_s)
        period_ns = producer.period_ns if period is None else seconds_to_ns(period, f"{lpath}.period_s")
        offset_ns = seconds_to_ns(lraw.get("offset_s", spec.offset_s), f"{lpath}.offset_s") + producer.offset_ns
        latency_ns = seconds_to_ns(lraw.get("latency_s", spec.latency_s), f"{lpath}.latency_s")
        links.append(Link(topic, spec.type, producer.name, tuple(by_role[r].name for r in spec.consumers),
                          period_ns, offset_ns, latency_ns))
    watchdog_s = float(raw.get("watchdog_s", 5.0))
    handshake_s = float(raw.get("handshake_timeout_s", 60.0))
    scen = Scenario(name=name, path=os.path.abspath(path) if os.path.exists(path) else path, seed=seed,
                    t_max_ns=t_max_ns, tick_ns=tick_ns, site=site, mission=mission, vehicle=vehicle,
                    vehicle_raw=vehicle_raw, modules=tuple(modules), links=tuple(links),
                    watchdog_s=watchdog_s, handshake_timeout_s=handshake_s, raw=dict(raw))
    from atlas_sim.schedule import Plan  # validate the numbers before anything starts
    Plan(scen)
    return scen


def read_yaml_mapping(path: str, what: str = "scenario") -> Mapping[str, Any]:
    """A YAML file that must hold a mapping; ConfigError naming the file otherwise."""
    if not os.path.exists(path):
        raise ConfigError(f"{what} file not found: {path}")
    with open(path) as fh:
        try:
            raw = yaml.safe_load(fh)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{path}: a {what} is a YAML mapping")
    return raw


def load(path: str, seed: int | None = None, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario file."""
    scen = parse(read_yaml_mapping(path), path, overrides)
    return scen.with_seed(seed) if seed is not None else scen


def canonical_yaml(scen: Scenario) -> str:
    """The scenario as loaded (with the effective seed), for bag metadata."""
    raw = dict(scen.raw)
    raw["seed"] = scen.seed
    return yaml.safe_dump(raw, sort_keys=True)
