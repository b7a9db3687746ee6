"""Scenario files: the YAML schema as frozen dataclasses, validated on load.

Purpose
    A scenario names the run (seed, duration, site, mission, vehicle), the module set
    (period, offset, command or Python class, params) and per-link overrides of the
    standard interface (atlas_core.interfaces). ``load``/``parse`` is the one validation
    pass that ``--plan`` and every run mode go through: it starts nothing, and every
    error names the offending entry by its dotted path (``modules.gnc.period_s``,
    ``links./atlas/sen/imu``, ``modules.gnc.params.gates.nope``).
What is checked
    - the file: at most ``FILE_MAX_BYTES``, valid YAML, no aliases (``*name``, so no
      alias bomb), no duplicate keys;
    - every number anywhere in the file is finite (no ``.nan``, ``.inf``);
    - every string is at most ``TEXT_MAX_CHARS`` long (``description``:
      ``DESCRIPTION_MAX_CHARS``), ``name`` is a short file-name-safe word;
    - ``seed`` (and ``--seed``) is an integer in 0 .. 2**64 - 1;
    - durations are whole nanoseconds, ``t_max_s`` in (0, ``T_MAX_LIMIT_S``], periods
      > 0, ``watchdog_s`` and ``handshake_timeout_s`` in (0, ``TIMEOUT_MAX_S``];
    - ``site``, ``mission`` and ``vehicle`` against their schemas (atlas_core.mission,
      atlas_core.vehicle: finite figures, masses > 0, ...);
    - the roles: one module per role of ``atlas_core.interfaces.ROLE_ORDER``, at most one per
      optional role (``vis``), whose module names a ``command:`` or a ``class:`` (atlas has no
      implementation of it) and needs the links it takes over or consumes to fly (the crater
      camera's images: ``modules.<sen>.params.camera.render: true``);
    - every module's ``params`` built against its class's schema: the class's ``Params``
      attribute, or for the reference implementation of a role its
      ``atlas_core.interfaces.REFERENCE_MODULES`` entry (no model is imported);
    - every ``command:`` (and ``--gnc-command``) resolved on PATH or as a file, and the
      script of a ``python SCRIPT`` command found;
    - the schedule (atlas_sim.run.schedule.Plan): figures that divide into a base tick.
Changes
    ``--set KEY=VALUE`` (``set_path``/``apply_sets``) changes the scenario mapping at a
    dotted path before the validation; the change is part of the scenario as run, and so
    of the bag's ``atlas.scenario_yaml``. ``load(path, sets={"modules.gnc.params.x": 1.0})``
    is the same from Python.
Limitations
    Params of a class without a ``Params`` attribute are a free mapping: only their
    numbers (finite) and strings (bounded) are checked.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import re
import shlex
import shutil
import sys
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Mapping, Sequence

import yaml

from atlas_core.config import ConfigError, as_plain, build, check_keys, finite
from atlas_core.faults import parse_faults
from atlas_core.interfaces import OPTIONAL_ROLES, REFERENCE_MODULES, ROLE_ORDER, standard_links
from atlas_core.mission import mission_from
from atlas_core.vehicle import Vehicle, vehicle_from

NS_PER_S = 1_000_000_000

#: largest ``t_max_s`` (11.6 days of simulated time); every other duration is bounded by it too
T_MAX_LIMIT_S = 1_000_000.0
#: largest ``watchdog_s`` and ``handshake_timeout_s`` [s]
TIMEOUT_MAX_S = 3600.0
#: seeds are unsigned 64-bit integers
SEED_MAX = 2**64 - 1
#: largest scenario (or campaign) file [bytes]
FILE_MAX_BYTES = 1 << 20
#: longest ``description`` [characters]
DESCRIPTION_MAX_CHARS = 16384
#: longest other string anywhere in a scenario (commands, env values, params) [characters]
TEXT_MAX_CHARS = 4096
#: deepest nesting of mappings and lists
DEPTH_MAX = 32
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")


def check_seed(value: Any, path: str = "seed") -> int:
    """``value`` as a seed (an integer in 0 .. 2**64 - 1), or ConfigError naming ``path``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{path}: expected an integer in 0 .. 2**64-1, got {value!r}")
    if not 0 <= value <= SEED_MAX:
        raise ConfigError(f"{path}: {value} is outside 0 .. 2**64-1 (seeds are unsigned 64-bit integers)")
    return int(value)


def seconds_to_ns(value: Any, path: str) -> int:
    """Exact conversion of a duration in seconds to integer ns, or a ConfigError naming path."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{path}: expected a duration in seconds, got {value!r}")
    v = finite(value, path)
    if v < 0:
        raise ConfigError(f"{path}: must not be negative, got {value}")
    if v > T_MAX_LIMIT_S:
        raise ConfigError(f"{path}: {value} s exceeds the {T_MAX_LIMIT_S:g} s limit of every duration")
    ns = round(v * NS_PER_S)
    if abs(v * NS_PER_S - ns) > 1e-3:
        raise ConfigError(f"{path}: {value} s is not a whole number of nanoseconds")
    return ns


def _timeout(raw: Mapping, key: str, default: float) -> float:
    v = finite(raw.get(key, default), key)
    if not 0.0 < v <= TIMEOUT_MAX_S:
        raise ConfigError(f"{key}: must be in (0, {TIMEOUT_MAX_S:g}] s, got {raw.get(key)!r}")
    return v


@dataclass(frozen=True)
class ModuleEntry:
    name: str
    role: str
    period_ns: int
    offset_ns: int
    cls: str  # "package.module:Class" for the in-process / default node
    command: tuple[str, ...] | None  # replaces the default node process (distributed mode)
    params: Mapping[str, Any]  # the mapping of the scenario (what the module class is built with)
    env: Mapping[str, str]
    config: Any = None  # params built against the class's schema (None: free mapping)


@dataclass(frozen=True)
class Link:
    topic: str
    type: str
    producer: str  # module name
    consumers: tuple[str, ...]  # module names
    period_ns: int
    offset_ns: int
    latency_ns: int


@dataclass(frozen=True)
class Scenario:
    name: str
    path: str
    seed: int
    t_max_ns: int
    tick_ns: int | None  # declared base tick, or None (GCD of every figure)
    site: Mapping[str, float]
    mission: Mapping[str, Any]
    vehicle: Vehicle
    vehicle_raw: Mapping[str, Any]
    modules: tuple[ModuleEntry, ...]
    links: tuple[Link, ...]
    watchdog_s: float
    handshake_timeout_s: float
    raw: Mapping[str, Any] = field(repr=False, default_factory=dict)
    faults: tuple = ()  # atlas_core.faults.Fault, checked

    def module(self, name: str) -> ModuleEntry:
        for m in self.modules:
            if m.name == name:
                return m
        raise KeyError(name)

    @functools.cached_property
    def params_yaml(self) -> str:
        """The parameters of every module as run, as YAML (``params_yaml``); built on first use."""
        return _params_yaml(self)

    @functools.cached_property
    def scenario_yaml(self) -> str:
        """The scenario as run, as YAML (``canonical_yaml``); built on first use."""
        raw = dict(self.raw)
        raw["seed"] = self.seed
        return yaml.dump(raw, Dumper=_Dumper, sort_keys=True)

    def with_seed(self, seed: int, path: str = "--seed") -> Scenario:
        return dataclasses.replace(self, seed=check_seed(seed, path))


TOP_KEYS = {
    "name",
    "description",
    "seed",
    "t_max_s",
    "tick_s",
    "site",
    "mission",
    "vehicle",
    "modules",
    "links",
    "watchdog_s",
    "handshake_timeout_s",
    "margins",
    "faults",
}
MODULE_KEYS = {"role", "period_s", "offset_s", "class", "command", "params", "env"}
LINK_KEYS = {"period_s", "offset_s", "latency_s", "enabled"}
SITE_KEYS = {"lat_deg", "lon_deg", "height_m"}
SITE_RANGES = {"lat_deg": (-90.0, 90.0), "lon_deg": (-360.0, 360.0), "height_m": (-20000.0, 20000.0)}


def _check_keys(mapping: Mapping, known: set, path: str) -> None:
    if not isinstance(mapping, Mapping):
        raise ConfigError(f"{path}: expected a mapping, got {type(mapping).__name__}")
    check_keys(mapping, known, path)


def check_tree(value: Any, path: str = "", depth: int = 0) -> None:
    """Every number finite, every string bounded, every key a string, nesting bounded."""
    if depth > DEPTH_MAX:
        raise ConfigError(f"{path}: nested deeper than {DEPTH_MAX} levels")
    if isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError(f"{path + '.' if path else ''}{k!r}: keys are strings")
            check_tree(v, f"{path}.{k}" if path else k, depth + 1)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            check_tree(v, f"{path}[{i}]", depth + 1)
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"{path}: must be a finite number, got {value!r}")
    elif isinstance(value, str):
        limit = DESCRIPTION_MAX_CHARS if path == "description" else TEXT_MAX_CHARS
        if len(value) > limit:
            raise ConfigError(f"{path}: {len(value)} characters, more than the {limit} allowed")


def _command(value: Any, path: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        try:
            parts = shlex.split(value)
        except ValueError as exc:
            raise ConfigError(f"{path}: not a command line: {exc}") from exc
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        parts = list(value)
    else:
        raise ConfigError(f"{path}: expected a command string or a list of strings")
    if not parts:
        raise ConfigError(f"{path}: empty command")
    return tuple(sys.executable if p in ("python", "python3") else p for p in parts)


def command_cwd() -> str:
    """The working directory of node processes (the launcher's): ATLAS_ROOT, else the cwd."""
    return os.environ.get("ATLAS_ROOT", os.getcwd())


def resolve_command(cmd: Sequence[str], path: str) -> str:
    """The executable of ``cmd`` found on PATH or as a file (and a ``python SCRIPT``'s script);
    ConfigError naming ``path`` otherwise. Relative paths are taken from ``command_cwd()``."""
    exe = cmd[0]
    if os.sep in exe:
        full = exe if os.path.isabs(exe) else os.path.join(command_cwd(), exe)
        if not os.path.isfile(full):
            raise ConfigError(f"{path}: {exe}: no such file")
        if not os.access(full, os.X_OK):
            raise ConfigError(f"{path}: {exe}: not executable")
    else:
        full = shutil.which(exe)
        if full is None:
            raise ConfigError(f"{path}: {exe}: command not found on PATH")
    if os.path.basename(full).startswith("python") and len(cmd) > 1 and not cmd[1].startswith("-"):
        script = cmd[1] if os.path.isabs(cmd[1]) else os.path.join(command_cwd(), cmd[1])
        if not os.path.isfile(script):
            raise ConfigError(f"{path}: {cmd[1]}: no such file")
    return full


def _import(spec: str, path: str):
    modname, _, name = spec.partition(":")
    try:
        mod = __import__(modname, fromlist=[name])
    except ImportError as exc:
        raise ConfigError(f"{path}: cannot import {modname}: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - a module class that fails on import is a bad class
        raise ConfigError(f"{path}: importing {modname} failed: {type(exc).__name__}: {exc}") from exc
    try:
        return getattr(mod, name)
    except AttributeError as exc:
        raise ConfigError(f"{path}: {modname} has no {name}") from exc


_REFERENCE_PARAMS = {r.cls: r.params for r in REFERENCE_MODULES.values()}


def default_class(role: str) -> str:
    """The module class of ``role`` when a scenario names none (atlas_core.interfaces); "" if
    ``role`` is not a role."""
    ref = REFERENCE_MODULES.get(role)
    return ref.cls if ref else ""


def params_schema(cls_spec: str, path: str = "class") -> type | None:
    """The params dataclass of module class ``cls_spec`` (its ``Params``), or None (free mapping).

    The reference classes' schemas come from atlas_core.interfaces without importing the
    models; any other class is imported and asked for its ``Params`` attribute.
    """
    if cls_spec in _REFERENCE_PARAMS:
        return _import(_REFERENCE_PARAMS[cls_spec], path)
    schema = getattr(_import(cls_spec, path), "Params", None)
    if schema is not None and not dataclasses.is_dataclass(schema):
        raise ConfigError(f"{path}: {cls_spec}.Params is not a dataclass")
    return schema


# ------------------------------------------------------------------------ --set
def set_path(raw: dict, key: str, value: Any, label: str = "--set") -> None:
    """Set the dotted scenario path ``key`` to ``value`` in the mutable mapping ``raw``.

    Groups missing on the way are created; a list element is named by its index
    (``vehicle.main_propellant_kg.0``). Whether the result is a valid scenario is for
    ``parse`` to say: the schema types and checks the value.
    """
    parts = key.split(".")
    if not key or not all(parts):
        raise ConfigError(f"{label} {key!r}: not a dotted scenario path (e.g. modules.gnc.params.x)")
    node: Any = raw
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = ".".join(parts[:i]) or "the scenario"
        if isinstance(node, list):
            try:
                idx = int(part)
                node[idx]  # noqa: B018 - range check
            except (ValueError, IndexError) as exc:
                raise ConfigError(f"{label} {key}: {where} is a list; {part!r} is not an index in it") from exc
            if last:
                node[idx] = value
            else:
                node = node[idx]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if node.get(part) is None:
                    node[part] = {}
                elif isinstance(node[part], Mapping) and not isinstance(node[part], dict):
                    node[part] = dict(node[part])
                node = node[part]
        else:
            raise ConfigError(f"{label} {key}: {where} is a value, not a mapping")


def parse_assignment(assignment: str, label: str = "--set") -> tuple[str, Any]:
    """``"a.b.c=VALUE"`` -> ``("a.b.c", value)``, VALUE read as YAML (``0.9``, ``false``, ``[1, 2]``)."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(
            f"{label} {assignment!r}: expected KEY=VALUE, e.g. modules.gnc.params.command.throttle_max=0.9"
        )
    try:
        value = yaml.load(text, Loader=_Loader) if text.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{label} {key}: VALUE is not valid YAML: {' '.join(str(exc).split())}") from exc
    check_tree(value, key)
    return key, value


def apply_sets(raw: Mapping[str, Any], sets: Mapping[str, Any] | Sequence[str] | None, label: str = "--set") -> dict:
    """A deep copy of the scenario mapping ``raw`` with the changes ``sets``.

    ``sets`` is a mapping of dotted path -> value (the Python API's ``set=``), or a
    sequence of ``"KEY=VALUE"`` strings (the command line's ``--set``; VALUE is YAML).
    """
    out = copy.deepcopy(dict(raw))
    if not sets:
        return out
    pairs = sets.items() if isinstance(sets, Mapping) else (parse_assignment(a, label) for a in sets)
    for key, value in pairs:
        if not isinstance(key, str):
            raise ConfigError(f"{label} {key!r}: a scenario path is a string")
        set_path(out, key, copy.deepcopy(value), label)
    return out


# ------------------------------------------------------------------------ parse
def _name(raw: Mapping, path: str) -> str:
    name = raw.get("name")
    if name is None:
        name = os.path.splitext(os.path.basename(path))[0]
        return name if NAME_RE.fullmatch(name) else "scenario"
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise ConfigError(f"name: expected a word of at most 128 letters, digits, '.', '_' or '-', got {name!r:.80}")
    return name


def _site(raw: Mapping) -> dict[str, float]:
    site = raw.get("site")
    site = {"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0} if site is None else site
    _check_keys(site, SITE_KEYS, "site")
    out = {}
    for k in sorted(SITE_KEYS):
        v = finite(site.get(k, 0.0), f"site.{k}")
        lo, hi = SITE_RANGES[k]
        if not lo <= v <= hi:
            raise ConfigError(f"site.{k}: must be in [{lo:g}, {hi:g}], got {v:g}")
        out[k] = v
    return out


def _module(mname: Any, mraw: Any, overridden: Mapping[str, Any]) -> ModuleEntry:
    mpath = f"modules.{mname}"
    if not isinstance(mname, str) or not NAME_RE.fullmatch(mname):
        raise ConfigError(f"{mpath}: a module name is a short word of letters, digits, '.', '_' or '-'")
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
    cls = mraw.get("class", default_class(role))
    if "class" not in mraw and not cls:  # a role without a reference implementation (vis)
        if mraw.get("command") is None:
            raise ConfigError(
                f"{mpath}: atlas has no implementation of the role {role!r}: "
                "give a command: (an outside node) or a class:"
            )
    elif not isinstance(cls, str) or not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", cls):
        raise ConfigError(f"{mpath}.class: expected 'package.module:Class', got {cls!r}")
    params = mraw.get("params") or {}
    if not isinstance(params, Mapping):
        raise ConfigError(f"{mpath}.params: expected a mapping")
    schema = params_schema(cls, f"{mpath}.class") if cls else None
    config = build(schema, params, f"{mpath}.params") if schema is not None else None
    env = mraw.get("env") or {}
    if not isinstance(env, Mapping):
        raise ConfigError(f"{mpath}.env: expected a mapping")
    for k, v in env.items():
        if not isinstance(v, (str, int, float)) or isinstance(v, bool):
            raise ConfigError(f"{mpath}.env.{k}: expected a string or a number, got {v!r}")
    cpath = f"{mpath}.command" + (" (given on the command line)" if "command" in overridden else "")
    command = _command(mraw.get("command"), cpath)
    if command is not None:
        resolve_command(command, cpath)
    return ModuleEntry(
        mname, role, period_ns, offset_ns, cls, command, dict(params), {str(k): str(v) for k, v in env.items()}, config
    )


def _check_link_faults(faults, topics: Sequence[str]) -> None:
    """A link fault names a link the scenario flies; one delay at a time per link."""
    delayed = set()
    for f in faults:
        if f.kind != "link":
            continue
        if f.topic not in topics:
            raise ConfigError(
                f"faults[{f.index}].topic: no link {f.topic!r} in this scenario (links: {', '.join(topics)})"
            )
        if f.mode == "delayed":
            if f.topic in delayed:
                raise ConfigError(f"faults[{f.index}]: a second delay on {f.topic} (one delayed fault per link)")
            delayed.add(f.topic)


def _param_true(module, dotted: str) -> bool:
    """Whether the module's params hold true at the path ``dotted``, or the value after its
    "=" ("absnav.source=image"); "" or an absent path: False."""
    path, eq, want = dotted.partition("=")
    node: Any = module.params
    for key in path.split(".") if path else ():
        if not isinstance(node, Mapping) or key not in node:
            return False
        node = node[key]
    return bool(path) and (node == want if eq else node is True)


def _check_optional_roles(spec, enabled: bool, by_role: Mapping[str, ModuleEntry], lpath: str, lraw) -> None:
    """A module of an optional role needs the links it takes over and consumes to fly."""
    for role in (spec.taken_over_by, *spec.optional_consumers):
        m = by_role.get(role)
        if m is None or enabled:
            continue
        what = "produces" if role == spec.taken_over_by else "consumes"
        if "enabled" in lraw:
            how = f"{lpath}.enabled is false"
        elif spec.enabled_by:
            how = f"set modules.{by_role[spec.producer].name}.params.{spec.enabled_by}: true"
        else:
            how = "it is off"
        raise ConfigError(
            f"modules.{m.name}: the {role} module {what} {spec.topic}, which this scenario does not fly ({how})"
        )


def parse(
    raw: Mapping[str, Any],
    path: str = "<scenario>",
    overrides: Mapping[str, Any] | None = None,
    sets: Mapping[str, Any] | Sequence[str] | None = None,
) -> Scenario:
    """Validate a scenario mapping and build the Scenario. Raises ConfigError naming the entry.

    Parameters
    ----------
    raw : Mapping
        The scenario mapping (as read from YAML).
    path : str
        The file it came from (for the default name and for messages).
    overrides : Mapping, optional
        module name -> entries replacing the module's (e.g. ``{"gnc": {"command": ...}}``
        from ``--gnc-command``); part of the scenario as run and as recorded.
    sets : Mapping or sequence of str, optional
        Changes at dotted paths (``apply_sets``), applied before the validation.
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{path}: a scenario is a mapping, got {type(raw).__name__}")
    if sets:
        raw = apply_sets(raw, sets)
    check_tree(raw)
    _check_keys(raw, TOP_KEYS, "scenario")
    name = _name(raw, path)
    seed = check_seed(raw.get("seed", 1), "seed")
    t_max_ns = seconds_to_ns(raw.get("t_max_s", 1200.0), "t_max_s")
    if t_max_ns <= 0:
        raise ConfigError("t_max_s: must be positive")
    tick_ns = seconds_to_ns(raw["tick_s"], "tick_s") if "tick_s" in raw else None
    if tick_ns == 0:
        raise ConfigError("tick_s: must be positive")
    site = _site(raw)
    mission = raw.get("mission") or {}
    mission_from(mission, "mission")  # validated; modules get the mapping
    mission = dict(mission)
    vehicle_raw = dict(raw.get("vehicle") or {})
    vehicle = vehicle_from(vehicle_raw, "vehicle")
    if "margins" in raw:  # stability-margin requirements (./atlas linearize)
        from atlas_sim.linear.requirements import requirements_from

        requirements_from(raw.get("margins"), "margins")

    faults = parse_faults(raw.get("faults"), len(vehicle.engine_positions_B_m))

    mods_raw = raw.get("modules")
    if not isinstance(mods_raw, Mapping) or not mods_raw:
        raise ConfigError("modules: the scenario lists no modules")
    overrides = overrides or {}
    for k in overrides:
        if k not in mods_raw:
            raise ConfigError(
                f"modules.{k}: the scenario has no module {k!r} (modules: {', '.join(map(str, mods_raw))})"
            )
    if overrides:  # e.g. --gnc-command: part of the scenario as run (and as recorded in the bag)
        mods_raw = {k: {**dict(v or {}), **overrides.get(k, {})} for k, v in mods_raw.items()}
        raw = {**raw, "modules": mods_raw}
    modules = [_module(mname, mraw, overrides.get(mname, {})) for mname, mraw in mods_raw.items()]
    roles = [m.role for m in modules]
    for role in ROLE_ORDER:
        if roles.count(role) == 0 and role not in OPTIONAL_ROLES:
            raise ConfigError(f"modules: no module has the role {role!r} (missing module {role!r})")
        if roles.count(role) > 1:
            named = ", ".join(m.name for m in modules if m.role == role)
            raise ConfigError(f"modules: more than one module has the role {role!r} ({named})")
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
        enabled = lraw.get("enabled", spec.enabled or _param_true(by_role[spec.producer], spec.enabled_by))
        if not isinstance(enabled, bool):
            raise ConfigError(f"{lpath}.enabled: expected true or false")
        _check_optional_roles(spec, enabled, by_role, lpath, lraw)
        if not enabled:
            continue
        producer = by_role.get(spec.taken_over_by) or by_role[spec.producer]
        period = lraw.get("period_s", spec.period_s)
        period_ns = producer.period_ns if period is None else seconds_to_ns(period, f"{lpath}.period_s")
        if period_ns <= 0:
            raise ConfigError(f"{lpath}.period_s: must be positive")
        offset_ns = seconds_to_ns(lraw.get("offset_s", spec.offset_s), f"{lpath}.offset_s") + producer.offset_ns
        latency_ns = seconds_to_ns(lraw.get("latency_s", spec.latency_s), f"{lpath}.latency_s")
        links.append(
            Link(
                topic,
                spec.type,
                producer.name,
                tuple(by_role[r].name for r in (*spec.consumers, *spec.optional_consumers) if r in by_role),
                period_ns,
                offset_ns,
                latency_ns,
            )
        )
    _check_link_faults(faults, [ln.topic for ln in links])
    watchdog_s = _timeout(raw, "watchdog_s", 5.0)
    handshake_s = _timeout(raw, "handshake_timeout_s", 60.0)
    scen = Scenario(
        name=name,
        path=os.path.abspath(path) if os.path.exists(path) else path,
        seed=seed,
        t_max_ns=t_max_ns,
        tick_ns=tick_ns,
        site=site,
        mission=mission,
        vehicle=vehicle,
        vehicle_raw=vehicle_raw,
        modules=tuple(modules),
        links=tuple(links),
        watchdog_s=watchdog_s,
        handshake_timeout_s=handshake_s,
        raw=dict(raw),
        faults=faults,
    )
    from atlas_sim.run.schedule import Plan  # validate the numbers before anything starts

    Plan(scen)
    return scen


# ------------------------------------------------------------------------ YAML
class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses aliases (no alias bomb) and duplicate keys, and reads
    ``1e3`` as a number (YAML 1.2) rather than a string."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            ev = self.peek_event()
            raise ConfigError(
                f"line {ev.start_mark.line + 1}: YAML alias *{ev.anchor} refused "
                f"(aliases are not allowed in atlas files; write the value out)"
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
                seen.add(key)
            except TypeError:
                continue  # unhashable keys: refused by the constructor itself
            if dup:
                raise ConfigError(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"), list("-+0123456789")
)


def read_yaml_mapping(path: str, what: str = "scenario") -> Mapping[str, Any]:
    """A YAML file that must hold a mapping; ConfigError naming the file otherwise.

    The file is at most ``FILE_MAX_BYTES``, and aliases and duplicate keys are refused.
    """
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        raise ConfigError(f"{what} file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what} file: {exc.strerror}") from exc
    if os.path.isdir(path):
        raise ConfigError(f"{path}: is a directory, not a {what} file")
    if size > FILE_MAX_BYTES:
        raise ConfigError(f"{path}: {size} bytes, more than the {FILE_MAX_BYTES} allowed for a {what} file")
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read(FILE_MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what} file: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text: {exc.reason} at byte {exc.start}") from exc
    try:
        raw = yaml.load(text, Loader=_Loader)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from exc
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{path}: a {what} is a YAML mapping")
    return raw


def load(
    path: str,
    seed: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    sets: Mapping[str, Any] | Sequence[str] | None = None,
) -> Scenario:
    """Load and validate a scenario file: the one validation pass of ``--plan`` and every run.

    Parameters
    ----------
    path : str
        The scenario file.
    seed : int, optional
        Replaces the file's seed (checked as ``--seed``: 0 .. 2**64-1).
    overrides : Mapping, optional
        module name -> entries (``--gnc-command``), see ``parse``.
    sets : Mapping or sequence of str, optional
        ``{"modules.gnc.params.x": 1.0}`` or ``["modules.gnc.params.x=1.0"]`` (``--set``).
    """
    if seed is not None:
        check_seed(seed, "--seed")
    scen = parse(read_yaml_mapping(path), path, overrides, sets)
    return scen.with_seed(seed) if seed is not None else scen


class _Dumper(yaml.SafeDumper):
    def ignore_aliases(self, data):
        return True


def canonical_yaml(scen: Scenario) -> str:
    """The scenario as loaded (with the effective seed), for bag metadata (no aliases); built
    once per Scenario (``Scenario.scenario_yaml``: a run writes it to scenario.yaml and the bag)."""
    return scen.scenario_yaml


PARAMS_HEADER = """\
# The parameters of every module as run: the scenario's params over the defaults of the
# module class's Params (atlas_core.config.build), every entry written out. Each key is a
# scenario path: --set modules.gnc.params.control.terminal.vertical.kd=0.5 changes that
# entry. A module run as a command (or whose class has no Params) lists its params as the
# scenario gives them.
"""


def resolved_params(scen: Scenario) -> dict:
    """``{"modules": {name: {"class", "params"} (and "command")}}``: the parameters of every
    module as run, defaults included (the typed params ``parse`` built), in schedule order."""
    mods = {}
    for m in scen.modules:
        entry = {"class": m.cls} if m.cls else {}  # a commanded vis module has no class
        if m.command:  # as the scenario spells it (the interpreter is not resolved)
            entry["command"] = (scen.raw.get("modules") or {}).get(m.name, {}).get("command")
        entry["params"] = as_plain(m.params if m.command or m.config is None else m.config)
        mods[m.name] = entry
    return {"modules": mods}


_BARE_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_YAML_WORDS = {"y", "n", "yes", "no", "on", "off", "true", "false", "null"}


def _yaml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) and key.lower() not in _YAML_WORDS else json.dumps(key)


def _yaml_flow(v: Any) -> str:
    """A value in YAML flow style: scalars as PyYAML reads them back (YAML 1.1: a float has a dot,
    ``1.0e-06``), strings double-quoted (JSON escapes are YAML escapes)."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_yaml_key(k)}: {_yaml_flow(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_yaml_flow(x) for x in v) + "]"
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):  # finite: every params number is (atlas_core.config)
        text = repr(v)
        return text.replace("e", ".0e") if "e" in text and "." not in text else text
    if isinstance(v, int):
        return str(v)
    if not str(v).isprintable():  # control and line-separator characters: YAML's own escapes
        return yaml.safe_dump(str(v), default_style='"', width=1 << 30).rstrip("\n")
    return json.dumps(v, ensure_ascii=False)


def plain_yaml(data: Mapping[str, Any], indent: int = 0) -> str:
    """Plain data (``atlas_core.config.as_plain``) as block YAML, mappings in their order and every
    list on one line. A few lines of emitter rather than yaml.dump, which takes 5 times as long
    with libyaml and 20 times without (every run writes it); the same text either way."""
    pad, out = " " * indent, []
    for k, v in data.items():
        if isinstance(v, dict) and v:
            out.append(f"{pad}{_yaml_key(k)}:\n{plain_yaml(v, indent + 2)}")
        else:
            out.append(f"{pad}{_yaml_key(k)}: {_yaml_flow(v)}\n")
    return "".join(out)


def params_yaml(scen: Scenario) -> str:
    """``params.yaml`` of a run (and the bag's ``atlas.params_yaml``): :func:`resolved_params`
    as YAML under a comment saying what it is. Built once per Scenario (``Scenario.params_yaml``)."""
    return scen.params_yaml


def _params_yaml(scen: Scenario) -> str:
    return PARAMS_HEADER + plain_yaml(resolved_params(scen))
